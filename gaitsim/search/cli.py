"""Gait search commands: `gaitsim optimize` (one search, resumable) and `gaitsim compare-search`
(the seed's two pattern searches against CMA-ES from the same start)."""
from __future__ import annotations

import json
import sys

from ..core.argtypes import integer, number, path_arg

TITLE = "search (gaitsim/search): the gait of least metabolic cost"
SPEED_HALF_BAND_M_S = 0.05  # --speed V: a feasible gait walks V within this (issue 9's speed tracking)


def problem_from(args):
    """The search problem of the command line: space, base gait, cost model and speed band."""
    from ..core.datafolder import data_dir
    from ..walking.trajectories import load_trajectories
    from ..walking.walker import load_walk_settings
    from .objective import ROBUST_SETS, SPEED_BAND_M_S, Problem, reference_angles
    from .space import load_space

    trajectories = load_trajectories(args.trajectories)
    settings = load_walk_settings(args.settings)
    band = args.speed_band or SPEED_BAND_M_S
    if getattr(args, "speed", None) is not None:
        # a gait for another speed: the start scaled to it (subject.for_speed), the band around it
        from ..walking.subject import for_speed

        settings, trajectories = for_speed(settings, trajectories, args.speed, settings["velocity"]["speed_target"])
        band = args.speed_band or (args.speed - SPEED_HALF_BAND_M_S, args.speed + SPEED_HALF_BAND_M_S)
    space = load_space(args.space, trajectories, settings)
    lo, hi = band
    reference = None
    if (data_dir() / "winter-normative-gait").is_dir():
        reference = reference_angles()
    else:
        print("note: winter-normative-gait not found (set GAITSIM_DATA): the joint-angle term of the objective "
              "is off", file=sys.stderr)
    return Problem(space, trajectories, settings, cost=args.cost, speed_band_m_s=(lo, hi), steps=args.steps,
                   reference_angles=reference, robust_walks=ROBUST_SETS[args.robust] if args.robust else (),
                   loading_limit_bw_s=args.loading_limit, loading_weight=args.loading_weight, peak_weight=args.peak_weight,
                   stance_limit_pct=args.stance_min, double_support_limit_pct=args.double_support_min)


def _band(text: str):
    import argparse

    try:
        lo, hi = (float(v) for v in text.replace(",", "-", 1).split("-", 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW-HIGH in m/s (e.g. 1.2-1.45), got {text!r}") from None
    if not 0.1 <= lo < hi <= 5.0:
        raise argparse.ArgumentTypeError(f"the band must be 0.1 <= LOW < HIGH <= 5 m/s, got {text!r}")
    return lo, hi


def _options(args) -> dict:
    if args.method == "cma":
        return {"sigma": args.sigma, **({"popsize": args.popsize} if args.popsize else {})}
    return {"delta": args.delta, "tolerance": args.tolerance}


def _optimize(args) -> int:
    from .executors import make
    from .run import optimize, summarize

    if args.write_space:
        from ..walking.trajectories import load_trajectories
        from .space import coefficient_space

        path = coefficient_space(load_trajectories(args.trajectories)).write(
            args.write_space, "gaitsim optimize --write-space " + str(args.write_space)
            + (f" --trajectories {args.trajectories}" if args.trajectories else ""), starts=False)
        print(f"wrote {path}")
        return 0
    problem = problem_from(args)
    executor = make(args.executor, args.processes, args.scheduler)
    try:
        result = optimize(problem, args.method, args.budget, args.out, executor, seed=args.seed, resume=args.resume,
                          progress=not args.json, options=_options(args))
    except KeyboardInterrupt:
        print(f"gaitsim optimize: interrupted; every walk so far is in {args.out}/evaluations.jsonl and the last "
              f"iteration in its checkpoint: add --resume to go on", file=sys.stderr)
        return 130
    finally:
        executor.close()
    summary = summarize(result)
    if args.json:
        from .run import _json_safe

        print(json.dumps(_json_safe({k: v for k, v in summary.items() if k != "best"}), indent=1))
        return 0
    print(format_search(summary))
    print(f"wrote {args.out}/: evaluations.jsonl, checkpoint.pkl, result.json, cost_history.png, best_trajectories.toml, "
          f"best_settings.toml, best_walk/ (walk it: gaitsim walk --trajectories {args.out}/best_trajectories.toml "
          f"--settings {args.out}/best_settings.toml)")
    return 0


def format_search(s: dict) -> str:
    def f(v, fmt):
        return "-" if v is None or v != v else format(v, fmt)

    return (f"{s['method']} search: {s['evaluations']} evaluations ({s['stopped_because']}), {s['failed']} failed "
            f"({f(100 * s['fail_fraction'], '.1f')} %), {s['fell']} fell; cost {f(s['start_cost_J_kg_m'], '.3f')} -> "
            f"{f(s['best_cost_J_kg_m'], '.3f')} J/(kg m) ({f(s['cost_reduction_pct'], '.1f')} % less) at evaluation "
            f"{s['evaluations_to_best']}; {s['wall_s']:.1f} s")


def _compare(args) -> int:
    from .compare import compare, format_table

    problem = problem_from(args)
    report = compare(problem, args.budget, args.out, seed=args.seed, executor_kind=args.executor,
                     processes=args.processes, scheduler=args.scheduler, resume=args.resume, progress=not args.json)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(format_table(report))
        print(f"wrote {args.out}/ (one folder per method, and compare.json, compare.png)")
    return 0


def _bench(args) -> int:
    from .bench import bench_executors

    say = (lambda m: print(m, file=sys.stderr)) if args.json else print
    out = bench_executors(args.evaluations, args.workers, progress=say)
    if args.json:
        print(json.dumps(out, indent=1))
    return 0


def _common(p, out_default: str) -> None:
    p.add_argument("--out", type=path_arg, default=out_default, help=f"run folder (default: {out_default})")
    p.add_argument("--resume", action="store_true", help="continue the search in --out from its checkpoint")
    p.add_argument("--budget", type=integer(1, 1_000_000), default=700, help="evaluations (walks) at most (default 700)")
    p.add_argument("--seed", type=integer(0, 2**32 - 1), default=1, help="the random seed of CMA-ES (default 1)")
    p.add_argument("--executor", choices=["serial", "processes", "dask"], default="processes",
                   help="where walks run (default: processes on all cores)")
    p.add_argument("--processes", type=integer(1, 1024), help="worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="dask: the scheduler (default: a local cluster)")
    p.add_argument("--space", type=path_arg, help="search space (TOML; default: gaitsim/data/search_space.toml)")
    p.add_argument("--trajectories", type=path_arg, help="the start's trajectories (default: the committed ones)")
    p.add_argument("--settings", type=path_arg, help="the start's walk settings (overriding gaitsim/data/walk.toml)")
    p.add_argument("--cost", choices=["margaria", "torque_squared"], default="margaria", help="cost model (cost.py)")
    p.add_argument("--speed-band", type=_band, metavar="LOW-HIGH",
                   help="the mean speed a feasible gait keeps, m/s (default 1.2-1.45; with --speed V, V -/+ 0.05)")
    p.add_argument("--steps", type=integer(2, 100), default=10, help="steps of each walk (default 10)")
    from .objective import ROBUST_SETS, Problem

    p.add_argument("--robust", nargs="?", const="speeds-pushes", choices=list(ROBUST_SETS),
                   help="a feasible gait must also walk cleanly at 0.95 and 1.45 m/s and through two 12 N s pushes "
                        "(five walks a candidate); 'all': also with two perturbed trajectories and from standing; "
                        "'start-pushes' (for --speed): from standing and through the two pushes; 'perturbed': 'all' and "
                        "four more perturbed draws; 'pushes-perturbed' (for --speed): the two pushes and two "
                        "perturbed draws")
    p.add_argument("--loading-limit", type=number(1.0, 10_000.0), metavar="BW_PER_S",
                   help="also hold the heel strikes' peak loading rate (steepest 10 ms rise) below this "
                        "(--loading-weight J/(kg m) per BW/s above; default: not held)")
    load = Problem.__dataclass_fields__["loading_weight"].default
    p.add_argument("--loading-weight", type=number(0.0, 10_000.0), default=load, metavar="J_PER_KG_M_PER_BW_PER_S",
                   help=f"the soft term of --loading-limit, J/(kg m) per BW/s above it (default {load:g})")
    p.add_argument("--stance-min", type=number(30.0, 90.0), metavar="PCT",
                   help="also hold the strides' mean stance above this, %% of the stride (0.2 J/(kg m) per "
                        "percentage point below; issue 9: 58-64; default: not held)")
    p.add_argument("--double-support-min", type=number(0.0, 50.0), metavar="PCT",
                   help="also hold the strides' mean double support above this, %% of the stride (0.2 J/(kg m) "
                        "per percentage point below; issue 9: at least 15; default: not held)")
    peak = Problem.__dataclass_fields__["peak_weight"].default
    p.add_argument("--peak-weight", type=number(0.0, 10_000.0), default=peak, metavar="J_PER_KG_M_PER_BW",
                   help=f"the soft term of peak vertical ground reaction above 1.25 BW, J/(kg m) per BW (default {peak:g})")
    p.add_argument("--json", action="store_true", help="print the result as JSON (no progress bar)")


def add_commands(sub) -> None:
    from .optimizers import DELTA, SIGMA

    p = sub.add_parser("optimize", help="search the gait of least cost of transport (pattern, greedy or CMA-ES)")
    p.add_argument("--method", choices=["pattern", "greedy", "cma"], default="greedy",
                   help="the seed's pattern search, its greedy variant, or CMA-ES (default greedy)")
    _common(p, "out/optimize")
    p.add_argument("--delta", type=number(1e-6, 100.0), default=DELTA,
                   help=f"pattern/greedy: first step, in scales ({DELTA:g})")
    p.add_argument("--tolerance", type=number(1e-9, 100.0), default=1 / 16,
                   help="pattern/greedy: stop when the step is below this, in scales (1/16)")
    p.add_argument("--sigma", type=number(1e-6, 100.0), default=SIGMA, help=f"cma: first step size, in scales ({SIGMA:g})")
    p.add_argument("--popsize", type=integer(2, 10_000), help="cma: population (default: cma's 4 + 3 ln n)")
    p.add_argument("--speed", type=number(0.2, 3.0), metavar="V",
                   help="search a gait for V m/s: the start's trajectories and settings scaled to V as a walk at V "
                        "scales them (gaitsim/walking/subject.py), the speed band V -/+ 0.05 unless given")
    p.add_argument("--write-space", type=path_arg, metavar="FILE",
                   help="write the default search space (every Fourier coefficient) to FILE and stop")
    p.set_defaults(func=_optimize)
    p = sub.add_parser("compare-search", help="the seed's comparison: pattern vs greedy vs CMA-ES, same start and budget")
    _common(p, "out/compare_search")
    p.set_defaults(func=_compare)
    p = sub.add_parser("bench-search", help="each executor's cost per walk beyond the walk (serial, processes, dask)")
    p.add_argument("--evaluations", type=integer(2, 1_000_000), default=1000, help="walks per executor (default 1000)")
    p.add_argument("--workers", type=integer(1, 1024), default=2, help="processes / Dask workers (default 2)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(func=_bench)
