"""The gaitsim command line: walk (the main job), fit-trajectories, the drop test, foot validation,
heel pad, benchmarks, mjcf, parameters."""
from __future__ import annotations

import argparse
import json
import sys


def _passive(args) -> int:
    from .passive import run

    run(args.out, duration=args.duration)
    return 0


def _bench(args) -> int:
    from .bench import bench_kernels, format_kernels

    if args.what == "drop":
        from pathlib import Path

        from .bench import bench_drop, format_drop, work_precision_figure

        if not args.json:
            print("gaitsim bench drop: the drop test with every backend at 6 tolerances, median of "
                  f"{args.repeats} runs, and PyDy + LSODA (a few minutes)...", file=sys.stderr)
        result = bench_drop(repeats=args.repeats, with_pydy=not args.no_pydy, progress=not args.json)
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        work_precision_figure(result, out / "work_precision.png")
        (out / "bench_drop.json").write_text(json.dumps(result, indent=2))
        print(json.dumps(result, indent=2) if args.json else format_drop(result)
              + f"\nwrote {out / 'bench_drop.json'} and {out / 'work_precision.png'}")
        return 0
    if args.what == "walk":
        from .bench import bench_walk, format_walk

        if not args.json:
            print(f"gaitsim bench walk: one ten-step walk {args.repeats} times, then {args.walks} on all cores ...",
                  file=sys.stderr)
        result = bench_walk(repeats=args.repeats, walks=args.walks)
        print(json.dumps(result, indent=2) if args.json else format_walk(result))
        return 0
    if args.what == "kernels":
        if not args.json:
            print("gaitsim bench kernels: timing the C kernels, then deriving, emitting and compiling "
                  "ours and PyDy's (about 15 s)...", file=sys.stderr)
        result = bench_kernels(with_generation=not args.no_generation, symbolic_solve_s=args.symbolic_solve)
        print(json.dumps(result, indent=2) if args.json else format_kernels(result))
    return 0


def _mjcf(args) -> int:
    from .mjcf import to_mjcf
    from .model import load_model

    model = load_model(args.model)
    params = model.load_parameters(args.params) if args.params else model.default_parameters()
    text = to_mjcf(model, params)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
        print(f"wrote {args.out}")
    else:
        print(text)
    return 0


def _data_root():
    """The recordings folder, or None after saying it is missing."""
    from .recordings import data_dir

    root = data_dir()
    if not root.is_dir():
        print(f"gaitsim: the recordings folder {root} does not exist (set GAITSIM_DATA)", file=sys.stderr)
        return None
    return root


def _warnings_as_lines(fn, *args):
    """fn(*args), with the loaders' warnings (stances skipped, gaps filled) as one-line messages."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = fn(*args)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    return result


def _recordings(args) -> int:
    from .recordings import export_all, load_all, read_recording, regions_figure

    root = _data_root()
    if root is None:
        return 2
    if args.action == "regions":
        from pathlib import Path

        recs = [r for stances in _warnings_as_lines(load_all, root).values() for r in stances]
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        rows = regions_figure(recs, out / "cop_regions.png")
        print("| recording | stance (s) | heel | mid-foot | metatarsal | toe |\n|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['recording']} | {r['stance_s']:.2f} | {r['heel']:.2f} | {r['mid-foot']:.2f} | "
                  f"{r['metatarsal']:.2f} | {r['toe']:.2f} |")
        print(f"wrote {out / 'cop_regions.png'}")
        return 0
    for path in _warnings_as_lines(export_all, args.out, root):
        rec = read_recording(path)
        print(f"{path}: {len(rec.time_s)} samples, {rec.duration_s:.3f} s, peak vertical force "
              f"{rec.grf_y_N.max() / (9.81 * rec.body_mass_kg):.2f} BW" + (f"; {'; '.join(rec.notes)}" if rec.notes else ""))
    return 0


def _fit_foot(args) -> int:
    from pathlib import Path

    from .footfit import DrivenFoot, figure
    from .recordings import read_recording

    recordings = [read_recording(p) for p in args.recordings]
    foot = DrivenFoot(args.model, args.contact, friction=args.friction)
    groups = [recordings] if args.joint else [[r] for r in recordings]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print("| stances | model | contact | normal RMSE (% BW) | friction RMSE (% BW) | COP RMSE (cm) | "
          "peak compression (mm) | fit (s) |\n|---|---|---|---|---|---|---|---|")
    reports = []
    for group in groups:
        res = foot.fit(group, limits=args.limits)
        label = "+".join(r.name for r in group)
        peaks = ", ".join(f"{c} {v:.1f}" for c, v in res.peak_compression_mm.items())
        print(f"| {label} | {res.model} | {res.normal} | {res.normal_rmse_pct_bw:.1f} | {res.friction_rmse_pct_bw:.1f} | "
              f"{res.cop_rmse_cm:.2f} | {peaks} | {res.fit_s:.1f} |")
        figure(res, group, out / f"fit_{res.model}_{res.normal}_{label}.png")
        reports.append({"stances": res.recordings, "model": res.model, "contact": res.normal,
                        "normal_rmse_pct_bw": res.normal_rmse_pct_bw, "friction_rmse_pct_bw": res.friction_rmse_pct_bw,
                        "cop_rmse_cm": res.cop_rmse_cm, "peak_compression_mm": res.peak_compression_mm,
                        "parameters": res.parameters.__dict__, "fit_s": res.fit_s, "message": res.message})
    (out / "fit_foot.json").write_text(json.dumps(reports, indent=2, default=float))
    print(f"wrote {out / 'fit_foot.json'} and the figures in {out}")
    return 0


def _validate_foot(args) -> int:
    from .footfit import FOOT_MODELS, DrivenFoot, held_out
    from .recordings import load_all

    root = _data_root()
    if root is None:
        return 2
    subjects = _warnings_as_lines(load_all, root)
    rows = []
    for model in [m for m in FOOT_MODELS if m in args.models]:
        foot = DrivenFoot(model, args.contact, friction=args.friction)
        for subject, stances in subjects.items():
            if len(stances) < 2:
                print(f"note: {subject}: {len(stances)} usable stance(s), none to hold out: skipped", file=sys.stderr)
                continue
            if not args.json:
                print(f"[{model}] {subject}: {len(stances)} folds ...", file=sys.stderr, flush=True)
            rows.append({"model": model, "subject": subject, "contact": args.contact, "friction": args.friction,
                         **held_out(foot, stances, limits=not args.no_limits)})
    if args.json:
        print(json.dumps({"rows": rows}, indent=2))
        return 0
    print("| model | subject | folds | held-out normal RMSE (% BW) | friction RMSE (% BW) | COP RMSE (cm) | "
          "peak heel / meta compression (mm) |\n|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['model']} | {r['subject']} | {r['folds']} | {r['heldout_normal_rmse_pct_bw']:.1f} | "
              f"{r['heldout_friction_rmse_pct_bw']:.1f} | {r['heldout_cop_rmse_cm']:.2f} | "
              f"{r['peak_heel_compression_mm']:.1f} / {r['peak_meta_compression_mm']:.1f} |")
    print("targets for the best model: normal <= 5 % BW, COP <= 1.5 cm, heel <= 10 mm, metatarsal <= 7 mm")
    return 0


def _heel_pad(args) -> int:
    from pathlib import Path

    from . import heelpad

    root = _data_root()
    if root is None:
        return 2
    cal, strikes = heelpad.load_heel_strikes(root / heelpad.DATASET)
    for h in strikes:
        for note in h.notes:
            print(f"warning: {h.label}: {note}", file=sys.stderr)
    result = heelpad.fit(strikes, cal.body_weight_n)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    heelpad.figure(result, strikes, out / "heel_pad_loops.png")
    summary = {"dataset": heelpad.DATASET, "gain_z_n_per_v": cal.gain_z_n_per_v, "body_weight_n": cal.body_weight_n,
               "params": result.params.__dict__, "grid_best": result.grid_best.__dict__,
               "grid_points": result.grid_points, "at_bounds": result.at_bounds(), "fit_s": result.fit_s,
               "rows": result.rows, "heldout": result.heldout}
    (out / "heel_pad.json").write_text(json.dumps(summary, indent=2, default=float))
    if args.json:
        print(json.dumps(summary, indent=2, default=float))
    else:
        print(heelpad.report(result))
        print(f"wrote {out / 'heel_pad.json'} and {out / 'heel_pad_loops.png'}")
    return 0


def _walk(args) -> int:
    from .walkjob import run_walk

    print(f"gaitsim walk: {args.steps} steps of the default gait (trajectories fitted to Winter, "
          "controllers in C) ...", file=sys.stderr, flush=True)
    summary = run_walk(args.out, args.settings, args.trajectories, steps=args.steps, animate=not args.no_animation)
    return 1 if summary["fell"] else 0


def _tune_walk(args) -> int:
    from pathlib import Path

    from .walktune import settings_text, tune

    print(f"gaitsim tune-walk: {args.samples} random walks, then {args.iterations} pattern-search sweeps "
          "(minutes) ...", file=sys.stderr, flush=True)
    result = tune(args.seed, args.samples, args.iterations, progress=lambda m: print(m, file=sys.stderr, flush=True))
    command = f"gaitsim tune-walk --seed {args.seed} --samples {args.samples} --iterations {args.iterations}"
    Path(args.out).write_text(settings_text(result, command))
    print(f"score {result['score']:.3f}; wrote {args.out} (use it with gaitsim walk --settings {args.out})")
    return 0


def _fit_trajectories(args) -> int:
    from .trajectories import DEFAULT_FILE, fit_trajectories

    traj, report = fit_trajectories(args.source, clearance_m=args.clearance_mm / 1000.0)
    out = args.out or DEFAULT_FILE
    command = f"gaitsim fit-trajectories --source {args.source} --clearance-mm {args.clearance_mm:g}"
    traj.write(out, command)
    print(f"fitted {report['samples']} samples of {args.source}: RMS error hip {report['fit_rms_deg']['hip']:.2f}, "
          f"knee {report['fit_rms_deg']['knee']:.2f}, ankle {report['fit_rms_deg']['ankle']:.2f} deg; swing ankle "
          f"bump {report['swing_ankle_bump_deg']:.1f} deg for {report['swing_clearance_mm']:.1f} mm of swing clearance")
    print(f"wrote {out}")
    return 0


def _parameters(args) -> int:
    from .model import load_model

    model = load_model(args.model)
    params = model.load_parameters(args.params) if args.params else model.default_parameters(args.mass, args.height)
    print(f"# {model.name} parameters: {params.source}")
    for name, unit, value in zip(params.names, params.units, params.values):
        print(f"{name:<22} {value:>12.6g}  {unit}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="gaitsim", description="Predictive forward-dynamic gait simulation.")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("drop", help="the drop test with contact")
    p.add_argument("--out", default="out/drop", help="output folder (default: out/drop)")
    p.add_argument("--contact", default="volumetric", choices=["impact", "volumetric"])
    p.add_argument("--friction", default="bristle", choices=["none", "coulomb", "bristle"])
    p.add_argument("--rtol", type=float, default=1e-6)
    p.set_defaults(func=lambda a: __import__("gaitsim.drop", fromlist=["x"]).run_job(
        a.out, a.contact, a.friction, a.rtol) and 0)

    p = sub.add_parser("passive", help="passive flight of the gait model without contact")
    p.add_argument("--out", default="out/passive", help="output folder (default: out/passive)")
    p.add_argument("--duration", type=float, default=2.0, help="longest flight, s (ends at first touch)")
    p.set_defaults(func=_passive)

    p = sub.add_parser("bench", help="benchmarks with their peers measured in the same run")
    p.add_argument("what", choices=["kernels", "drop", "walk"])
    p.add_argument("--walks", type=int, default=1000, help="walk: how many ten-step walks to run on all cores")
    p.add_argument("--repeats", type=int, default=5, help="drop: runs per point, the median is reported")
    p.add_argument("--no-pydy", action="store_true", help="drop: skip the PyDy + LSODA peer")
    p.add_argument("--out", default="out/bench", help="drop: folder for the JSON and the work-precision figure")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--no-generation", action="store_true", help="kernel timings only (no sympy or PyDy needed)")
    p.add_argument("--symbolic-solve", type=float, default=0.0, metavar="SECONDS",
                   help="also try a fully symbolic M^-1 f with sympy for at most SECONDS (default: skip)")
    p.set_defaults(func=_bench)

    p = sub.add_parser("convergence", help="the seed's Table 1: drop test at 1e-5, 1e-7, 1e-9 for every backend")
    p.add_argument("--contact", nargs="+", default=["impact", "volumetric"], choices=["impact", "volumetric"])
    p.add_argument("--backends", nargs="+", default=["gaitsim", "cvode", "scipy-bdf", "scipy-lsoda"],
                   choices=["gaitsim", "gaitsim-rodas3", "cvode", "scipy-bdf", "scipy-lsoda", "scipy-radau"])
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds (default 10, as the seed)")
    p.add_argument("--out", default="out/convergence", help="output folder for the JSON and the figure")
    p.add_argument("--json", action="store_true", help="print JSON instead of Markdown")
    p.set_defaults(func=lambda a: __import__("gaitsim.convergence", fromlist=["x"]).main_convergence(a))

    p = sub.add_parser("recordings", help="foot recordings from ../shared/data in the gaitsim format")
    p.add_argument("action", choices=["export", "regions"],
                   help="export: write the CSVs; regions: COP share per foot region (figure and table)")
    p.add_argument("--out", default="out/recordings", help="output folder (default: out/recordings)")
    p.set_defaults(func=_recordings)

    p = sub.add_parser("fit-foot", help="fit a driven-foot model to recorded stances (gaitsim recordings format)")
    p.add_argument("recordings", nargs="+", help="recording CSV files (see `gaitsim recordings export`)")
    p.add_argument("--model", default="foot_rigid2", choices=["foot_rigid2", "foot_rigid3", "foot_toe"],
                   help="foot_toe integrates its toe angle in C along the stance")
    p.add_argument("--contact", default="volumetric", choices=["impact", "volumetric"])
    p.add_argument("--limits", action="store_true", help="penalize pad compression beyond heel 10 mm, metatarsal 7 mm")
    p.add_argument("--friction", default="coulomb", choices=["coulomb", "bristle"])
    p.add_argument("--joint", action="store_true", help="one fit across all stances (default: each stance alone)")
    p.add_argument("--out", default="out/fit-foot")
    p.set_defaults(func=_fit_foot)

    p = sub.add_parser("validate-foot", help="leave-one-stance-out validation of every foot model on every subject")
    p.add_argument("--contact", default="volumetric", choices=["impact", "volumetric"])
    p.add_argument("--no-limits", action="store_true", help="do not penalize pad compression beyond the limits")
    p.add_argument("--friction", default="coulomb", choices=["coulomb", "bristle"],
                   help="bristle integrates a deflection per sphere along each stance")
    p.add_argument("--models", nargs="+", default=["foot_rigid2", "foot_rigid3", "foot_toe"],
                   choices=["foot_rigid2", "foot_rigid3", "foot_toe"],
                   help="foot models to validate (default: all)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_validate_foot)

    p = sub.add_parser("heel-pad", help="heel pad load-compression from in-vivo heel strikes, and a sphere fitted to it")
    p.add_argument("--out", default="out/heel-pad", help="output folder (default: out/heel-pad)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_heel_pad)

    p = sub.add_parser("walk", help="the main job: walk ten steps with the default gait (make run)")
    p.add_argument("--out", default="out/walk", help="output folder (default: out/walk)")
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--settings", help="walk settings file (TOML) overriding gaitsim/data/walk.toml")
    p.add_argument("--trajectories", help="trajectory file (default: gaitsim/data/trajectories.toml)")
    p.add_argument("--no-animation", action="store_true", help="skip the stick-figure GIF")
    p.set_defaults(func=_walk)

    p = sub.add_parser("tune-walk", help="search the walking gains and initial condition (how the defaults were found)")
    p.add_argument("--seed", type=int, default=2)
    p.add_argument("--samples", type=int, default=600)
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument("--out", default="out/walk_tuned.toml", help="settings file to write")
    p.set_defaults(func=_tune_walk)

    p = sub.add_parser("fit-trajectories", help="fit the Fourier joint trajectories to Winter's angles")
    p.add_argument("--source", default="winter-normative-gait", choices=["winter-normative-gait", "winter-appendix-a"])
    p.add_argument("--clearance-mm", type=float, default=15.0, help="swing-foot clearance the ankle rule must reach")
    p.add_argument("--out", help="file to write (default: the committed gaitsim/data/trajectories.toml)")
    p.set_defaults(func=_fit_trajectories)

    p = sub.add_parser("mjcf", help="write the model as MuJoCo MJCF (same parameters)")
    p.add_argument("--model", default="gait2d")
    p.add_argument("--params", help="parameter file (TOML)")
    p.add_argument("--out", help="output file (default: stdout)")
    p.set_defaults(func=_mjcf)

    p = sub.add_parser("parameters", help="print a model's parameters with units")
    p.add_argument("--model", default="gait2d")
    p.add_argument("--params", help="parameter file (TOML)")
    p.add_argument("--mass", type=float, help="body mass, kg (default 75)")
    p.add_argument("--height", type=float, help="height, m (default 1.8)")
    p.set_defaults(func=_parameters)

    args = ap.parse_args(argv)
    from .parameters import ParameterFileError

    try:
        return args.func(args)
    except (ParameterFileError, FileNotFoundError, ValueError) as exc:  # settings errors are ValueErrors
        print(f"gaitsim: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
