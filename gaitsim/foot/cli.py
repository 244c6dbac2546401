"""Foot commands: the recordings in the gaitsim format, driven-foot fits and their validation, the heel pad."""
from __future__ import annotations

import json
import sys

TITLE = "foot (gaitsim/foot): recordings, driven-foot fits, the heel pad"


def _data_root():
    """The recordings folder, or None after saying it is missing."""
    from ..core.datafolder import data_dir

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
    from .datasets import export_all, load_all
    from .recording import read_recording
    from .regions import regions_figure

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

    from .fit import DrivenFoot, figure
    from .recording import read_recording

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
    from .datasets import load_all
    from .fit import FOOT_MODELS, DrivenFoot, held_out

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


def add_commands(sub) -> None:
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
