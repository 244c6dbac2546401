"""Foot commands: the recordings in the gaitsim format, driven-foot fits and their validation, the heel pad."""
from __future__ import annotations

import json
import sys

from ..core.reports import plain, write_report

from ..core.argtypes import path_arg

TITLE = "foot (gaitsim/foot): recordings, driven-foot fits, the heel pad"


FOOT_MODEL_NAMES = ["foot_rigid2", "foot_rigid3", "foot_toe"]  # fit.FOOT_MODELS, without importing the fit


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
    from ..core.outputs import check_target, output_folder
    from .datasets import LOADERS, load_all
    from .recording import read_recording
    from .regions import regions_figure

    root = _data_root()
    if root is None:
        return 2
    target = check_target(args.out)
    subjects = _warnings_as_lines(load_all, root)
    inputs = [root / folder for folder in LOADERS]
    if args.action == "regions":
        recs = [r for stances in subjects.values() for r in stances]
        with output_folder(target, inputs) as out:
            rows = regions_figure(recs, out / "cop_regions.png")
        print("| recording | stance (s) | heel | mid-foot | metatarsal | toe |\n|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['recording']} | {r['stance_s']:.2f} | {r['heel']:.2f} | {r['mid-foot']:.2f} | "
                  f"{r['metatarsal']:.2f} | {r['toe']:.2f} |")
        print(f"wrote {target / 'cop_regions.png'} and {target / 'run.json'}")
        return 0
    with output_folder(target, inputs) as out:
        names = [rec.write(out / f"{rec.name}.csv").name for recs in subjects.values() for rec in recs]
    for path in (target / name for name in names):
        rec = read_recording(path)
        print(f"{path}: {len(rec.time_s)} samples, {rec.duration_s:.3f} s, peak vertical force "
              f"{rec.grf_y_N.max() / (9.81 * rec.body_mass_kg):.2f} BW" + (f"; {'; '.join(rec.notes)}" if rec.notes else ""))
    return 0


def _fit_foot(args) -> int:
    from ..core.outputs import check_target, output_folder
    from .eiv import EIV_MODELS
    from .recording import by_subject, read_recordings

    recordings = read_recordings(args.recordings)
    if args.kinematics == "estimated" and args.model not in EIV_MODELS:
        print(f"gaitsim: --kinematics estimated fits {' and '.join(EIV_MODELS)}; use --kinematics prescribed for "
              f"{args.model}", file=sys.stderr)
        return 2
    groups = list(by_subject(recordings).values()) if args.joint else [[r] for r in recordings]
    target = check_target(args.out)
    fit_one = _fit_estimated if args.kinematics == "estimated" else _fit_prescribed
    if not args.json:
        print("| stances | model | kinematics | normal RMSE (% BW) | friction RMSE (% BW) | COP RMSE (cm) | "
              "correction (mm RMS) | peak heel / meta compression (mm) | at bounds | fit (s) |\n"
              "|---|---|---|---|---|---|---|---|---|---|")
    reports = []
    with output_folder(target, args.recordings) as out:
        for group in groups:
            report = fit_one(args, group, out)
            reports.append(report)
            if not args.json:
                print(f"| {'+'.join(report['stances'])} | {report['model']} | {args.kinematics} | "
                      f"{report['normal_rmse_pct_bw']:.2f} | {report['friction_rmse_pct_bw']:.2f} | "
                      f"{report['cop_rmse_cm']:.2f} | {report.get('correction_rms_mm', float('nan')):.2f} | "
                      f"{report['peak_heel_compression_mm']:.1f} / {report['peak_meta_compression_mm']:.1f} | "
                      f"{', '.join(report['params_at_bounds']) or 'none'} | {report['fit_s']:.1f} |")
                for note in report.get("notes", []):
                    print(f"note: {'+'.join(report['stances'])}: {note}")
        write_report(out / "fit_foot.json", reports, args.json,
                     f"wrote {target / 'fit_foot.json'}, {target / 'run.json'} and the figures in {target}")
    return 0


def _fit_prescribed(args, group, out) -> dict:
    from .fit import DrivenFoot, figure

    foot = DrivenFoot(args.model, args.contact, friction=args.friction)
    res = foot.fit(group, limits=args.limits)
    figure(res, group, out / f"fit_{res.model}_{res.normal}_{'+'.join(r.name for r in group)}.png")
    return {"stances": res.recordings, "model": res.model, "contact": res.normal, "kinematics": "prescribed",
            "normal_rmse_pct_bw": res.normal_rmse_pct_bw, "friction_rmse_pct_bw": res.friction_rmse_pct_bw,
            "cop_rmse_cm": res.cop_rmse_cm, "peak_heel_compression_mm": res.peak_compression_mm.get("heel"),
            "peak_meta_compression_mm": res.peak_compression_mm.get("metatarsal"),
            "peak_compression_mm": res.peak_compression_mm, "params_at_bounds": [],
            "parameters": res.parameters.__dict__, "fit_s": res.fit_s, "message": res.message}


def _fit_estimated(args, group, out) -> dict:
    from .eiv import SLIDING_FOR_MU_S, EIVOptions, figure, fit_stances, rms_over_stances

    if args.contact != "volumetric" or args.friction != "coulomb":
        raise ValueError("--kinematics estimated fits the base model (volumetric contact, Coulomb friction) only so far")
    opt = EIVOptions(model=args.model)
    res = fit_stances(group, opt, progress=None if args.json else lambda m: print(f"  {m}", file=sys.stderr, flush=True))
    rows = res.stances
    pooled = {k: rms_over_stances(rows, k) for k in
              ("normal_rmse_pct_bw", "friction_rmse_pct_bw", "cop_rmse_cm", "correction_rms_mm")}
    notes = []
    if res.at_bounds:
        notes.append(f"parameters at a bound (not found, only limited): {', '.join(res.at_bounds)}")
    if not res.mu_identified:
        why = (f"the stances slide under load for {1e3 * res.sliding_s:.0f} ms only"
               if res.sliding_s < SLIDING_FOR_MU_S else "the lab's filters are not stated, or the profile of the cost over mu is flat")
        notes.append(f"mu not identified: {why}; the data bound it from below (mu >= {res.mu_lower_bound:.2f}) and "
                     f"the fitted {res.physics.mu:.2f} is one value among many")
    if "log_a" in opt.fixed:
        notes.append(f"damping held at {res.physics.a:g} s/m: the kinematic corrections absorb it (not identifiable here)")
    if any(r["chain"] != "stated" for r in rows):
        notes.append("the lab's filters are not stated in the header (chain.py): the prior compares unfiltered "
                     "model markers with the recorded ones")
    if res.rigid is not None:
        notes.append(f"foot_toe started from the rigid foot's fit (cost {res.rigid.cost:.1f}); its own: {res.cost:.1f}")
    if not res.converged:
        notes.append(f"the last fit stopped on: {res.message}")
    figure(res, group, out / f"fit_{res.physics.model}_{'+'.join(r.name for r in group)}_estimated.png")
    return {"stances": [r.name for r in group], "model": res.physics.model, "contact": "volumetric", "friction": "coulomb",
            "kinematics": "estimated", **pooled,
            "peak_heel_compression_mm": max(r["peak_heel_compression_mm"] for r in rows),
            "peak_meta_compression_mm": max(r["peak_meta_compression_mm"] for r in rows),
            "params_at_bounds": res.at_bounds, "mu_identified": res.mu_identified,
            "mu_lower_bound": res.mu_lower_bound, "physics": res.physics.as_dict(),
            "held": list(opt.fixed), "per_stance": rows, "fit_s": res.wall_s,
            "evaluations": res.nfev, "message": res.message, "converged": res.converged, "cost": res.cost,
            "rigid_cost": res.rigid.cost if res.rigid is not None else None, "notes": notes}


def _validate_foot(args) -> int:
    from .fit import FOOT_MODELS, DrivenFoot, held_out
    from .recording import by_subject, read_recordings

    if args.recordings:
        subjects = by_subject(read_recordings(args.recordings))
    else:
        from .datasets import load_all

        root = _data_root()
        if root is None:
            return 2
        subjects = _warnings_as_lines(load_all, root)
    say = (lambda m: None) if args.json else (lambda m: print(f"  {m}", file=sys.stderr, flush=True))
    if args.kinematics == "estimated":
        from .eiv import EIV_MODELS

        others = [m for m in args.models if m not in EIV_MODELS]
        if others and len(others) == len(args.models):
            print(f"gaitsim: --kinematics estimated fits {' and '.join(EIV_MODELS)}; use --kinematics prescribed for "
                  f"{', '.join(others)}", file=sys.stderr)
            return 2
        if others:
            print(f"note: {', '.join(others)}: fitted with --kinematics prescribed only; skipped", file=sys.stderr)
    rows = []
    for subject, stances in subjects.items():
        if len(stances) < 2:
            print(f"note: {subject}: {len(stances)} usable stance(s), none to hold out: skipped", file=sys.stderr)
            continue
        if args.kinematics == "estimated":
            from .eiv import EIVOptions
            from .eiv import held_out as held_out_estimated

            for model in [m for m in EIV_MODELS if m in args.models]:
                say(f"[{model}, kinematics estimated] {subject}: {len(stances)} folds ...")
                rows.append({"model": model, "kinematics": "estimated", "subject": subject, "contact": "volumetric",
                             "friction": "coulomb", **held_out_estimated(stances, EIVOptions(model=model), progress=say)})
            continue
        for model in [m for m in FOOT_MODELS if m in args.models]:
            say(f"[{model}, kinematics prescribed] {subject}: {len(stances)} folds ...")
            foot = DrivenFoot(model, args.contact, friction=args.friction)
            rows.append({"model": model, "kinematics": "prescribed", "subject": subject, "contact": args.contact,
                         "friction": args.friction, **held_out(foot, stances, limits=not args.no_limits)})
    if not rows:
        print("gaitsim: no subject has two stances to hold one out (group stances with a '# subject:' header)",
              file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(plain({"rows": rows}), indent=2))
        return 0
    if args.kinematics == "estimated":
        print("| model | subject | folds | held-out normal (% BW) | friction (% BW) | COP (cm) | correction (mm / deg) | "
              "predicted from the vertical force: friction (% BW) / COP (cm) | peak heel / meta (mm) | at bounds |\n"
              "|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['model']} | {r['subject']} | {r['folds']} | {r['heldout_normal_rmse_pct_bw']:.1f} | "
                  f"{r['heldout_friction_rmse_pct_bw']:.1f} | {r['heldout_cop_rmse_cm']:.2f} | {r['correction_rms_mm']:.2f} / "
                  f"{r['correction_angle_rms_deg']:.2f} | {r['predicted_friction_rmse_pct_bw']:.1f} / "
                  f"{r['predicted_cop_rmse_cm']:.2f} | {r['peak_heel_compression_mm']:.1f} / "
                  f"{r['peak_meta_compression_mm']:.1f} | {', '.join(r['params_at_bounds']) or 'none'} |")
        print("targets: held-out normal <= 5 % BW with a correction of at most 2 mm RMS, COP <= 1.5 cm, "
              "heel <= 10 mm, metatarsal <= 7 mm")
        print("\nwhere in the stance, held out (a): normal force (% BW) / COP (cm) RMSE per phase of the loaded stance")
        for r in rows:
            where = "; ".join(f"{name} {v.get('normal_rmse_pct_bw', float('nan')):.1f} / {v.get('cop_rmse_cm', float('nan')):.2f}"
                              for name, v in r["heldout_by_phase"].items())
            print(f"  {r['model']}, {r['subject']}: {where}")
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
    from ..core.outputs import check_target, output_folder
    from . import heelpad

    root = _data_root()
    if root is None:
        return 2
    target = check_target(args.out)
    cal, strikes = heelpad.load_heel_strikes(root / heelpad.DATASET)
    for h in strikes:
        for note in h.notes:
            print(f"warning: {h.label}: {note}", file=sys.stderr)
    result = heelpad.fit(strikes, cal.body_weight_n)
    summary = {"dataset": heelpad.DATASET, "gain_z_n_per_v": cal.gain_z_n_per_v, "body_weight_n": cal.body_weight_n,
               "params": result.params.__dict__, "grid_best": result.grid_best.__dict__,
               "grid_points": result.grid_points, "at_bounds": result.at_bounds(), "fit_s": result.fit_s,
               "rows": result.rows, "heldout": result.heldout}
    with output_folder(target, [root / heelpad.DATASET]) as out:
        heelpad.figure(result, strikes, out / "heel_pad_loops.png")
        (out / "heel_pad.json").write_text(json.dumps(plain(summary), indent=2, default=float))
    if args.json:
        print(json.dumps(plain(summary), indent=2, default=float))
    else:
        print(heelpad.report(result))
        print(f"wrote {target / 'heel_pad.json'}, {target / 'heel_pad_loops.png'} and {target / 'run.json'}")
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("recordings", help="foot recordings from ../shared/data in the gaitsim format")
    p.add_argument("action", choices=["export", "regions"],
                   help="export: write the CSVs; regions: COP share per foot region (figure and table)")
    p.add_argument("--out", type=path_arg, default="out/recordings", help="output folder (default: out/recordings)")
    p.set_defaults(func=_recordings)

    p = sub.add_parser("fit-foot", help="fit a driven-foot model to recorded stances (gaitsim recordings format)")
    p.add_argument("recordings", type=path_arg, nargs="+", metavar="RECORDING",
                   help="recording files or folders of them (see `gaitsim recordings export`)")
    p.add_argument("--kinematics", default="estimated", choices=["estimated", "prescribed"],
                   help="estimated (default): smooth corrections to the recorded path fitted with the physics "
                        "(foot_rigid2, or foot_toe started from it); prescribed: the foot follows the smoothed recording")
    p.add_argument("--json", action="store_true", help="print the JSON report instead of a table")
    p.add_argument("--model", default="foot_rigid2", choices=FOOT_MODEL_NAMES,
                   help="foot_toe: estimated, its toe angle is fitted under the MTP joint's balance; prescribed, "
                        "it is integrated in C along the stance")
    p.add_argument("--contact", default="volumetric", choices=["impact", "volumetric"])
    p.add_argument("--limits", action="store_true", help="penalize pad compression beyond heel 10 mm, metatarsal 7 mm")
    p.add_argument("--friction", default="coulomb", choices=["coulomb", "bristle"])
    p.add_argument("--joint", action="store_true",
                   help="one fit per subject (the '# subject:' header; default: each stance alone)")
    p.add_argument("--out", type=path_arg, default="out/fit-foot")
    p.set_defaults(func=_fit_foot)

    p = sub.add_parser("validate-foot", help="leave-one-stance-out validation of every foot model on every subject")
    p.add_argument("recordings", type=path_arg, nargs="*", metavar="RECORDING",
                   help="recording files or folders, grouped into subjects by their '# subject:' header "
                        "(default: the recordings of ../shared/data, one subject per data folder)")
    p.add_argument("--kinematics", default="estimated", choices=["estimated", "prescribed"],
                   help="estimated (default): foot_rigid2 and foot_toe (of --models) with their kinematics fitted, "
                        "two ways of holding out; prescribed: every --models model following the smoothed recording")
    p.add_argument("--contact", default="volumetric", choices=["impact", "volumetric"])
    p.add_argument("--no-limits", action="store_true", help="do not penalize pad compression beyond the limits")
    p.add_argument("--friction", default="coulomb", choices=["coulomb", "bristle"],
                   help="bristle integrates a deflection per sphere along each stance")
    p.add_argument("--models", nargs="+", default=list(FOOT_MODEL_NAMES),
                   choices=FOOT_MODEL_NAMES, help="foot models to validate (default: all)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_validate_foot)

    p = sub.add_parser("heel-pad", help="heel pad load-compression from in-vivo heel strikes, and a sphere fitted to it")
    p.add_argument("--out", type=path_arg, default="out/heel-pad", help="output folder (default: out/heel-pad)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_heel_pad)
