"""Walking commands: the ten-step walk (make run), the search that tuned it, and the trajectory fit."""
from __future__ import annotations

import sys

from ..core.argtypes import integer, number, path_arg

TITLE = "walking (gaitsim/walking): the 9-dof model walks on its own contact forces"


def _walk(args) -> int:
    from ..core.outputs import check_target
    from .job import run_walk

    check_target(args.out)
    print(f"gaitsim walk: {args.steps} steps of the default gait (trajectories fitted to Winter, "
          "controllers in C) ...", file=sys.stderr, flush=True)
    summary = run_walk(args.out, args.settings, args.trajectories, steps=args.steps, animate=not args.no_animation)
    if not summary["fell"] and summary["steps"] < args.steps:
        print(f"gaitsim walk: {summary['fall_reason']}", file=sys.stderr)
    return 1 if summary["fell"] or summary["steps"] < args.steps else 0


def _tune_walk(args) -> int:
    from ..core.outputs import check_file_target, write_file_atomically
    from .tune import settings_text, tune

    check_file_target(args.out)  # before a search of minutes, not after it
    print(f"gaitsim tune-walk: {args.samples} random walks, then {args.iterations} pattern-search sweeps "
          "(minutes) ...", file=sys.stderr, flush=True)
    result = tune(args.seed, args.samples, args.iterations, progress=lambda m: print(m, file=sys.stderr, flush=True))
    command = f"gaitsim tune-walk --seed {args.seed} --samples {args.samples} --iterations {args.iterations}"
    write_file_atomically(args.out, settings_text(result, command))
    print(f"score {result['score']:.3f}; wrote {args.out} (use it with gaitsim walk --settings {args.out})")
    return 0


def _fit_trajectories(args) -> int:
    from ..core.outputs import check_file_target
    from .trajectories import DEFAULT_FILE, fit_trajectories

    check_file_target(args.out or DEFAULT_FILE)
    traj, report = fit_trajectories(args.source, clearance_m=args.clearance_mm / 1000.0)
    out = args.out or DEFAULT_FILE
    command = f"gaitsim fit-trajectories --source {args.source} --clearance-mm {args.clearance_mm:g}"
    traj.write(out, command)
    print(f"fitted {report['samples']} samples of {args.source}: RMS error hip {report['fit_rms_deg']['hip']:.2f}, "
          f"knee {report['fit_rms_deg']['knee']:.2f}, ankle {report['fit_rms_deg']['ankle']:.2f} deg; swing ankle "
          f"bump {report['swing_ankle_bump_deg']:.1f} deg for {report['swing_clearance_mm']:.1f} mm of swing clearance")
    print(f"wrote {out}")
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("walk", help="the main job: walk ten steps with the default gait (make run)")
    p.add_argument("--out", type=path_arg, default="out/walk", help="output folder (default: out/walk)")
    p.add_argument("--steps", type=integer(1, 500), default=10, help="heel strikes to walk (1..500; default 10)")
    p.add_argument("--settings", type=path_arg, help="walk settings file (TOML) overriding gaitsim/data/walk.toml")
    p.add_argument("--trajectories", type=path_arg, help="trajectory file (default: gaitsim/data/trajectories.toml)")
    p.add_argument("--no-animation", action="store_true", help="skip the stick-figure GIF")
    p.set_defaults(func=_walk)

    p = sub.add_parser("tune-walk", help="search the walking gains and initial condition (how the defaults were found)")
    p.add_argument("--seed", type=integer(0, 2**32 - 1), default=2)
    p.add_argument("--samples", type=integer(1, 100_000), default=600, help="random walks first (default 600)")
    p.add_argument("--iterations", type=integer(0, 1000), default=10, help="pattern-search sweeps then (default 10)")
    p.add_argument("--out", type=path_arg, default="out/walk_tuned.toml", help="settings file to write")
    p.set_defaults(func=_tune_walk)

    p = sub.add_parser("fit-trajectories", help="fit the Fourier joint trajectories to Winter's angles")
    p.add_argument("--source", default="winter-normative-gait", choices=["winter-normative-gait", "winter-appendix-a"])
    p.add_argument("--clearance-mm", type=number(0.0, 200.0), default=15.0, help="swing-foot clearance the ankle rule must reach")
    p.add_argument("--out", type=path_arg, help="file to write (default: the committed gaitsim/data/trajectories.toml)")
    p.set_defaults(func=_fit_trajectories)
