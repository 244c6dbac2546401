"""Study commands: the drop test, passive flight, the seed's Table 1 and the benchmarks."""
from __future__ import annotations

import json
import sys

from ..core.argtypes import integer, number, path_arg
from ..core.reports import plain

TITLE = "studies (gaitsim/studies): drop test, passive flight, Table 1, benchmarks"


def _drop(args) -> int:
    from .drop import run_job

    run_job(args.out, args.contact, args.friction, args.rtol)
    return 0


def _convergence(args) -> int:
    from .convergence import main_convergence

    return main_convergence(args)


def _passive(args) -> int:
    from .passive import run

    run(args.out, duration=args.duration)
    return 0


def _bench(args) -> int:
    from .bench import bench_kernels, format_kernels

    if args.what == "drop":
        from ..core.outputs import check_target, output_folder
        from .bench import bench_drop, format_drop, work_precision_figure

        if not args.json:
            print("gaitsim bench drop: the drop test with every backend at 6 tolerances, median of "
                  f"{args.repeats} runs, and PyDy + LSODA (a few minutes)...", file=sys.stderr)
        target = check_target(args.out)
        result = bench_drop(repeats=args.repeats, with_pydy=not args.no_pydy, progress=not args.json)
        with output_folder(target, job="gaitsim bench drop") as out:
            work_precision_figure(result, out / "work_precision.png")
            (out / "bench_drop.json").write_text(json.dumps(plain(result), indent=2))
        print(json.dumps(plain(result), indent=2) if args.json else format_drop(result)
              + f"\nwrote {target / 'bench_drop.json'}, {target / 'work_precision.png'} and {target / 'run.json'}")
        return 0
    if args.what == "walk":
        from ..core.outputs import check_target, output_folder
        from .bench import bench_walk, format_walk, walk_work_precision_figure

        if not args.json:
            print(f"gaitsim bench walk: one ten-step walk {args.repeats} times, {args.walks} on all cores, then the "
                  "work-precision race against LSODA and CVODE (about a minute) ...", file=sys.stderr)
        target = check_target(args.out)
        result = bench_walk(repeats=args.repeats, walks=args.walks, progress=not args.json)
        with output_folder(target, job="gaitsim bench walk") as out:
            walk_work_precision_figure(result, out / "walk_work_precision.png")
            (out / "bench_walk.json").write_text(json.dumps(plain(result), indent=2))
        print(json.dumps(plain(result), indent=2) if args.json else format_walk(result)
              + f"\nwrote {target / 'bench_walk.json'}, {target / 'walk_work_precision.png'} and {target / 'run.json'}")
        return 0
    if args.what == "foot-recovery":
        from .bench import bench_foot_recovery, format_foot_recovery

        if not args.json:
            print(f"gaitsim bench foot-recovery: synthetic null stances on {len(args.paths)} real ankle paths x "
                  f"{args.seeds} labs, each fitted with its kinematics estimated (about a minute) ...", file=sys.stderr)
        result = bench_foot_recovery(tuple(args.paths), tuple(range(args.seeds)), with_prescribed=not args.no_prescribed,
                                     hide_chain=args.hide_chain,
                                     progress=None if args.json else lambda m: print(m, file=sys.stderr, flush=True))
        print(json.dumps(plain(result), indent=2) if args.json else format_foot_recovery(result))
        return 0
    if args.what == "diagnose":
        from .bench import bench_diagnose, format_diagnose

        seeds = tuple(range(1, args.seeds + 1))
        if not args.json:
            print(f"gaitsim bench diagnose: SYNTHETIC stances, every effect and the null case on {len(args.paths)} real "
                  f"ankle paths x {len(seeds)} seeds, diagnosed blind on {args.jobs} processes (two to four minutes each) ...",
                  file=sys.stderr)
        # progress goes to stderr also with --json: a run of many minutes is never silent, and stdout stays JSON
        result = bench_diagnose(paths=tuple(args.paths), seeds=seeds, jobs=args.jobs,
                                progress=lambda m: print(m, file=sys.stderr, flush=True))
        print(json.dumps(plain(result), indent=2) if args.json else format_diagnose(result))
        return 0
    if args.what == "kernels":
        if not args.json:
            print("gaitsim bench kernels: timing the C kernels, then deriving, emitting and compiling "
                  "ours and PyDy's (about 15 s)...", file=sys.stderr)
        result = bench_kernels(with_generation=not args.no_generation, symbolic_solve_s=args.symbolic_solve)
        print(json.dumps(plain(result), indent=2) if args.json else format_kernels(result))
    return 0


def add_commands(sub) -> None:
    p = sub.add_parser("drop", help="the drop test with contact")
    p.add_argument("--out", type=path_arg, default="out/drop", help="output folder (default: out/drop)")
    p.add_argument("--contact", default="volumetric", choices=["impact", "volumetric"])
    p.add_argument("--friction", default="bristle", choices=["none", "coulomb", "bristle"])
    p.add_argument("--rtol", type=number(1e-12, 0.1), default=1e-6, help="relative and absolute tolerance (1e-12..0.1)")
    p.set_defaults(func=_drop)

    p = sub.add_parser("passive", help="passive flight of the gait model without contact")
    p.add_argument("--out", type=path_arg, default="out/passive", help="output folder (default: out/passive)")
    p.add_argument("--duration", type=number(0.0, 60.0, open_low=True), default=2.0,
                   help="longest flight, s (0..60; ends at first touch)")
    p.set_defaults(func=_passive)

    p = sub.add_parser("bench", help="benchmarks with their peers measured in the same run")
    p.add_argument("what", choices=["kernels", "drop", "walk", "foot-recovery", "diagnose"])
    p.add_argument("--seeds", type=integer(1, 1000), default=2,
                   help="foot-recovery: labs (seeds 0..N-1) per real ankle path; diagnose: seeds 1..N per effect and path")
    p.add_argument("--jobs", type=integer(1, 256), default=2, help="diagnose: cases run at once (one process each)")
    p.add_argument("--paths", nargs="+", default=["csu1", "csu2", "winter"], choices=["csu1", "csu2", "winter"],
                   help="foot-recovery, diagnose: the real ankle paths the synthetic truths are driven by")
    p.add_argument("--no-prescribed", action="store_true", help="foot-recovery: skip the prescribed-kinematics peer")
    p.add_argument("--hide-chain", action="store_true",
                   help="foot-recovery: drop the lab's filters from the headers, as an unseen lab's files come")
    p.add_argument("--walks", type=integer(1, 1_000_000), default=1000, help="walk: how many ten-step walks to run on all cores")
    p.add_argument("--repeats", type=integer(1, 1000), default=5, help="drop, walk: runs per point, the median is reported")
    p.add_argument("--no-pydy", action="store_true", help="drop: skip the PyDy + LSODA peer")
    p.add_argument("--out", type=path_arg, default="out/bench", help="drop, walk: folder for the JSON and the work-precision figure")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--no-generation", action="store_true", help="kernel timings only (no sympy or PyDy needed)")
    p.add_argument("--symbolic-solve", type=number(0.0, 86400.0), default=0.0, metavar="SECONDS",
                   help="also try a fully symbolic M^-1 f with sympy for at most SECONDS (default: skip)")
    p.set_defaults(func=_bench)

    p = sub.add_parser("convergence", help="the seed's Table 1: drop test at 1e-5, 1e-7, 1e-9 for every backend")
    p.add_argument("--contact", nargs="+", default=["impact", "volumetric"], choices=["impact", "volumetric"])
    p.add_argument("--backends", nargs="+", default=["gaitsim", "cvode", "scipy-bdf", "scipy-lsoda"],
                   choices=["gaitsim", "gaitsim-rodas3", "cvode", "scipy-bdf", "scipy-lsoda", "scipy-radau"])
    p.add_argument("--duration", type=number(0.0, 100.0, open_low=True), default=10.0,
                   help="simulated seconds (0..100; default 10, as the seed)")
    p.add_argument("--out", type=path_arg, default="out/convergence", help="output folder for the JSON and the figure")
    p.add_argument("--json", action="store_true", help="print JSON instead of Markdown")
    p.set_defaults(func=_convergence)
