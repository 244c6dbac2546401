"""Walking commands: the ten-step walk (make run), the search that tuned it, and the trajectory fit."""
from __future__ import annotations

import sys

from ..core.argtypes import integer, number, path_arg

TITLE = "walking (gaitsim/walking): the 9-dof model walks on its own contact forces"


def _walk(args) -> int:
    from ..core.outputs import check_target
    from .job import run_walk

    check_target(args.out)
    if args.params and (args.mass or args.height):
        raise ValueError("give either --params or --mass/--height: a parameter file names its own subject")
    if args.start_gait and not args.from_standing:
        raise ValueError("--start-gait is the start of a walk from standing: give --from-standing too")
    push = None
    if args.push:
        from .walker import Push

        push = Push(*args.push)
    if args.stop_after is not None:
        if args.steps is not None and args.steps != args.stop_after:
            raise ValueError(f"--steps {args.steps} and --stop-after {args.stop_after}: the walk stops after "
                             "its last step, give one")
        args.steps = args.stop_after
    elif args.steps is None:
        args.steps = 10
    gait = (f"the gait of {args.trajectories}" if args.trajectories else
            "the default gait (the human-like gait searched from the fit to Winter's angles)")
    print(f"gaitsim walk: {args.steps} steps of {gait}, controllers in C"
          + (", then a stop" if args.stop_after is not None else "") + " ...", file=sys.stderr, flush=True)
    summary = run_walk(args.out, args.settings, args.trajectories, steps=args.steps, animate=not args.no_animation,
                       params_path=args.params, body_mass_kg=args.mass, height_m=args.height, speed_m_s=args.speed,
                       push=push, from_standing=args.from_standing, stop=args.stop_after is not None,
                       start_gait_path=args.start_gait)
    if not summary["fell"] and summary["steps"] < args.steps:
        print(f"gaitsim walk: {summary['fall_reason']}", file=sys.stderr)
    stopped = args.stop_after is None or summary.get("stop", {}).get("at_rest", False)
    if not stopped and summary["steps"] >= args.steps:
        sp = summary.get("stop", {})
        print("gaitsim walk: the stop did not come to rest on both feet: "
              + (sp.get("fall_reason") or f"still moving at {sp.get('final_speed_m_s', float('nan')):.2f} m/s at its "
                 "end, or on one foot"), file=sys.stderr)
    return 1 if summary["fell"] or summary["steps"] < args.steps or not stopped else 0


def _push_arg(text: str):
    """IMPULSE@ONSET[/DURATION]: N s (+ forward) at s, lasting s (default 0.1)."""
    import argparse
    import math

    try:
        impulse, rest = text.split("@")
        onset, _, duration = rest.partition("/")
        values = [float(impulse), float(onset)] + ([float(duration)] if duration else [])
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give IMPULSE@ONSET[/DURATION], e.g. 15@2.0 or -20@2.3/0.2 "
                                         "(N s, forward +; s; s)") from None
    if not all(map(math.isfinite, values)):
        raise argparse.ArgumentTypeError(f"{text!r}: the numbers must be finite")
    return values


def _study(args) -> int:
    import json

    from ..core.outputs import check_target, in_target, output_folder
    from . import studies

    from .trajectories import load_trajectories

    check_target(args.out)
    traj = None  # the committed gait, with its fast companion, start gait and stopping gait
    if args.trajectories is not None:
        traj = load_trajectories(args.trajectories)  # walked alone: no fast companion, no start gait
    settings = None  # data/walk.toml
    if args.settings is not None:
        from .walker import load_walk_settings

        settings = load_walk_settings(args.settings)
    start = None
    if args.start_gait is not None:
        if args.trajectories is None:
            raise ValueError("--start-gait is the start gait of a gait of one's own: give --trajectories too "
                             "(the committed gait has its own)")
        start = load_trajectories(args.start_gait)
    if args.study == "subjects":
        cases = studies.subject_cases()
    elif args.study == "speeds":
        cases = studies.speed_cases()
    elif args.study == "pushes":
        cases = studies.push_cases(settings, traj)
    elif args.study == "footslap":
        cases = studies.footslap_cases()
    elif args.study == "starts":
        cases = studies.start_cases()
    elif args.study == "stops":
        cases = studies.stop_cases()
    else:
        cases = studies.perturb_cases(args.draws, args.fraction, args.seed)
    steps = studies.STOP_AFTER_STEPS if args.study == "stops" else 10
    print(f"gaitsim study {args.study}: {len(cases)} walks of {steps} steps"
          + (", each followed by a stop" if args.study == "stops" else "") + " ...", file=sys.stderr, flush=True)
    rows = studies.run_cases(cases, settings, traj, steps=steps, processes=args.processes, label=args.study,
                             start_trajectories=start)
    result = studies.summary(args.study, rows)
    for key in ("trajectories", "settings", "start_gait"):
        if getattr(args, key) is not None:
            result[key] = str(getattr(args, key))
    extra = studies.push_recovery_series(settings, traj) if args.study == "pushes" else None
    with output_folder(args.out, job=f"gaitsim.walking.studies {args.study}") as out:
        (out / "study.json").write_text(json.dumps(_json_safe(result), indent=1, allow_nan=False))
        studies.figure(result, out / f"study_{args.study}.png", extra)
        files = [in_target(out / f, out, args.out) for f in ("study.json", f"study_{args.study}.png")]
    if args.json:
        print(json.dumps(_json_safe(result), indent=1, allow_nan=False))
    else:
        print(studies.format_table(result))
        print("wrote " + ", ".join(map(str, files)))
    return 0


def _study_defaults(args) -> int:
    if args.out is None:
        args.out = f"out/study_{args.study}"
    return _study(args)


def _json_safe(v):
    from .job import _finite

    return _finite(v)


def _tune_walk(args) -> int:
    from ..core.outputs import check_file_target, write_file_atomically
    from .tune import settings_text, tune, tune_cma

    check_file_target(args.out)  # before a search of minutes, not after it
    if args.method != "cma" and args.training != "default":
        raise ValueError(f"tune-walk --training {args.training} is for --method cma")
    if args.trajectories is not None:
        from .trajectories import load_trajectories

        load_trajectories(args.trajectories)  # a bad gait file is refused now, not in every worker

    def say(m):
        print(m, file=sys.stderr, flush=True)

    if args.method == "cma":
        say(f"gaitsim tune-walk: CMA-ES, {args.generations} generations of {args.popsize} candidates, each scored on "
            "the training walks (minutes) ...")
        result = tune_cma(args.seed, args.generations, args.popsize, args.sigma, progress=say,
                          trajectories_path=args.trajectories, training=args.training)
        command = (f"gaitsim tune-walk --method cma --seed {args.seed} --generations {args.generations} "
                   f"--popsize {args.popsize} --sigma {args.sigma:g}")
        if args.training != "default":
            command += f" --training {args.training}"
    else:
        say(f"gaitsim tune-walk: {args.samples} random walks, then {args.iterations} pattern-search sweeps "
            "(minutes) ...")
        result = tune(args.seed, args.samples, args.iterations, progress=say, start_from_defaults=False,
                      trajectories_path=args.trajectories)
        command = f"gaitsim tune-walk --method compass --seed {args.seed} --samples {args.samples} " \
                  f"--iterations {args.iterations}"
    if args.trajectories is not None:
        command += f" --trajectories {args.trajectories}"
    write_file_atomically(args.out, settings_text(result, command))
    print(f"score {result['score']:.3f}; wrote {args.out} (use it with gaitsim walk --settings {args.out})")
    return 0


def _gait_search(args, name: str, what: str, search, trailer, options: str = "") -> dict:
    """Run one of the gait searches (tune-stop, tune-start) with the CLI's arguments, its progress on
    stderr, and write the gait it found with the command that reproduces it; trailer(result): what
    the file's header and the last line add about the result; options: the command's further options."""
    from ..core.outputs import check_file_target

    check_file_target(args.out)  # before a search of minutes, not after it

    def say(m):
        print(m, file=sys.stderr, flush=True)

    say(f"gaitsim {name}: CMA-ES, {args.generations} generations of {args.popsize} {what}, each scored on "
        "the training walks (minutes) ...")
    result = search(args.generations, args.popsize, args.sigma, args.seed, args.processes, progress=say)
    command = (f"gaitsim {name} --seed {args.seed} --generations {args.generations} --popsize {args.popsize} "
               f"--sigma {args.sigma:g}{options}")
    result["trajectories"].write(args.out, f"{command} ({trailer(result)})", digits=17)
    print(f"{trailer(result)}; wrote {args.out}")
    return result


def _tune_stop(args) -> int:
    from .stopping import search_stop

    _gait_search(args, "tune-stop", "stopping gaits", search_stop,
                 lambda r: f"score {r['score']:.4f}; its ramp time: [stopping] ramp_s = {r['ramp_s']!r}")
    return 0


def _tune_start(args) -> int:
    from functools import partial

    from .starting import search_start
    from .trajectories import load_trajectories
    from .walker import load_walk_settings

    # bad files fail before the search
    gait = load_trajectories(args.trajectories) if args.trajectories else None
    settings = load_walk_settings(args.settings) if args.settings else None
    _gait_search(args, "tune-start", "start gaits", partial(search_start, trajectories=gait, settings=settings),
                 lambda r: f"score {r['score']:.4f}; the walking gait alone {r['baseline_score']:.4f}",
                 (f" --trajectories {args.trajectories}" if args.trajectories else "")
                 + (f" --settings {args.settings}" if args.settings else ""))
    return 0


def _fit_trajectories(args) -> int:
    from ..core.outputs import check_file_target
    from .trajectories import WINTER_FIT_FILE, fit_trajectories

    check_file_target(args.out or WINTER_FIT_FILE)
    traj, report = fit_trajectories(args.source, clearance_m=args.clearance_mm / 1000.0)
    out = args.out or WINTER_FIT_FILE
    command = f"gaitsim fit-trajectories --source {args.source} --clearance-mm {args.clearance_mm:g}"
    traj.write(out, command)
    print(f"fitted {report['samples']} samples of {args.source}: RMS error hip {report['fit_rms_deg']['hip']:.2f}, "
          f"knee {report['fit_rms_deg']['knee']:.2f}, ankle {report['fit_rms_deg']['ankle']:.2f} deg; swing ankle "
          f"bump {report['swing_ankle_bump_deg']:.1f} deg for {report['swing_clearance_mm']:.1f} mm of swing clearance")
    print(f"wrote {out}")
    return 0


def add_commands(sub) -> None:
    from .tune import TRAINING_SETS

    p = sub.add_parser("walk", help="the main job: walk ten steps with the default gait (make run)")
    p.add_argument("--out", type=path_arg, default="out/walk", help="output folder (default: out/walk)")
    p.add_argument("--steps", type=integer(1, 500), default=None, help="heel strikes to walk (1..500; default 10)")
    p.add_argument("--settings", type=path_arg, help="walk settings file (TOML) overriding gaitsim/data/walk.toml")
    p.add_argument("--trajectories", type=path_arg, help="trajectory file (default: gaitsim/data/trajectories.toml)")
    p.add_argument("--no-animation", action="store_true", help="skip the stick-figure GIF")
    p.add_argument("--params", type=path_arg, help="the subject's parameter file (TOML, `gaitsim parameters`): the "
                   "walk settings scale to its mass and leg length by dynamic similarity")
    p.add_argument("--mass", type=number(30.0, 200.0), help="body mass of a Winter-proportioned subject, kg (30..200)")
    p.add_argument("--height", type=number(1.0, 2.3), help="height of a Winter-proportioned subject, m (1.0..2.3)")
    p.add_argument("--speed", type=number(0.2, 3.0), help="target speed, m/s (default: the subject's preferred speed, "
                   "Froude-similar to 1.325 m/s at 1.8 m)")
    p.add_argument("--from-standing", action="store_true",
                   help="start from quiet standing (both feet down, at rest; walk.toml [standing]) instead of a heel strike "
                        "at walking speed; the summary's 'start' says how the walk began")
    p.add_argument("--start-gait", type=path_arg, metavar="FILE",
                   help="with --from-standing: the start gait (a trajectory file from gaitsim tune-start) searched for "
                        "the walking gait (--trajectories, or the committed one, whose start gait is the default)")
    p.add_argument("--stop-after", type=integer(1, 500), metavar="N",
                   help="walk N steps, then come back to quiet standing (walk.toml [stopping], the stopping gait "
                        "trajectories_stop.toml); the summary's 'stop' says when the body came to rest")
    p.add_argument("--push", type=_push_arg, metavar="IMPULSE@ONSET[/DURATION]",
                   help="a half-sine push on the trunk: N s (+ forward) at s, lasting s (default 0.1)")
    p.set_defaults(func=_walk)

    p = sub.add_parser("study", help="walking studies counted strictly: subjects, speeds, pushes, perturbed gaits")
    p.add_argument("study", choices=["subjects", "speeds", "pushes", "perturb", "footslap", "starts", "stops"],
                   help="subjects: 5 x 5 grid 50-110 kg x 1.5-2.0 m; speeds: 0.8-1.6 m/s; pushes: +-5 to 40 N s at "
                        "8 phases; perturb: Fourier coefficients x (1 + U(-f, f)); footslap: softer, more damped feet; "
                        "starts: from quiet standing, the subjects' grid and the speeds; stops: the same grid and "
                        "speeds, six steps from a heel strike and then a stop")
    p.add_argument("--out", type=path_arg, help="output folder (default: out/study_STUDY)")
    p.add_argument("--json", action="store_true", help="print the result as JSON (cases, clean_fraction)")
    p.add_argument("--processes", type=integer(1, 256), help="worker processes (default: all cores)")
    p.add_argument("--draws", type=integer(1, 100_000), default=200, help="perturb: walks (default 200)")
    p.add_argument("--fraction", type=number(0.0, 0.5), default=0.10, help="perturb: f (default 0.10)")
    p.add_argument("--seed", type=integer(0, 2**32 - 1), default=0, help="perturb: seed (default 0)")
    p.add_argument("--trajectories", type=path_arg,
                   help="walk this gait instead of the committed one (alone at every speed: no fast companion, "
                        "and from standing no start gait)")
    p.add_argument("--settings", type=path_arg, help="walk settings overriding gaitsim/data/walk.toml")
    p.add_argument("--start-gait", type=path_arg, metavar="FILE",
                   help="with --trajectories: its start gait (gaitsim tune-start --trajectories), for walks from standing")
    p.set_defaults(func=_study_defaults)

    p = sub.add_parser("tune-walk", help="search the walking gains and initial condition (how the defaults were found)")
    p.add_argument("--method", choices=["cma", "compass"], default="cma",
                   help="cma: CMA-ES from the previous defaults (how walk.toml was found); compass: random search, "
                        "then a compass search")
    p.add_argument("--seed", type=integer(0, 2**32 - 1), default=1)
    p.add_argument("--generations", type=integer(1, 10_000), default=40, help="cma: generations (default 40)")
    p.add_argument("--popsize", type=integer(2, 1000), default=12, help="cma: candidates per generation (default 12)")
    p.add_argument("--sigma", type=number(0.001, 1.0), default=0.1, help="cma: first step, in units of the box (0.1)")
    p.add_argument("--samples", type=integer(1, 100_000), default=600, help="compass: random walks first (default 600)")
    p.add_argument("--iterations", type=integer(0, 1000), default=10, help="compass: sweeps then (default 10)")
    p.add_argument("--trajectories", type=path_arg,
                   help="the gait the gains are tuned for (default: the committed gait)")
    p.add_argument("--training", choices=TRAINING_SETS, default="default",
                   help="cma: the training walks; 'starts' adds four starts from quiet standing and eight more "
                        "perturbed draws (default: as walk.toml was found)")
    p.add_argument("--out", type=path_arg, default="out/walk_tuned.toml", help="settings file to write")
    p.set_defaults(func=_tune_walk)

    p = sub.add_parser("tune-stop", help="search the stopping gait and its ramp time (how trajectories_stop.toml was found)")
    p.add_argument("--seed", type=integer(0, 2**32 - 1), default=1)
    p.add_argument("--generations", type=integer(2, 10_000), default=40,
                   help="generations (2 or more: a quarter on one stop, the rest on all; default 40)")
    p.add_argument("--popsize", type=integer(2, 1000), default=16, help="candidates per generation (default 16)")
    p.add_argument("--sigma", type=number(0.001, 100.0), default=3.0,
                   help="first step, in units of 0.02 rad per coefficient and 0.3 s of ramp time (default 3)")
    p.add_argument("--processes", type=integer(1, 256), help="worker processes (default: all cores)")
    p.add_argument("--out", type=path_arg, default="out/trajectories_stop.toml", help="trajectory file to write")
    p.set_defaults(func=_tune_stop)

    p = sub.add_parser("tune-start", help="search the start gait of a walk from standing (how trajectories_start.toml "
                       "was found)")
    p.add_argument("--seed", type=integer(0, 2**32 - 1), default=1)
    p.add_argument("--generations", type=integer(1, 10_000), default=30, help="generations (default 30)")
    p.add_argument("--popsize", type=integer(2, 1000), default=16, help="candidates per generation (default 16)")
    p.add_argument("--sigma", type=number(0.001, 100.0), default=3.0,
                   help="first step, in units of 0.02 rad per coefficient (default 3)")
    p.add_argument("--processes", type=integer(1, 256), help="worker processes (default: all cores)")
    p.add_argument("--trajectories", type=path_arg, help="the walking gait to search a start gait for (default: the "
                   "committed one); walk with the result by gaitsim walk --trajectories FILE --start-gait OUT")
    p.add_argument("--settings", type=path_arg, help="the walking gait's settings, overriding gaitsim/data/walk.toml "
                   "(walk with the result by adding --settings FILE)")
    p.add_argument("--out", type=path_arg, default="out/trajectories_start.toml", help="trajectory file to write")
    p.set_defaults(func=_tune_start)

    p = sub.add_parser("fit-trajectories", help="fit the Fourier joint trajectories to Winter's angles")
    p.add_argument("--source", default="winter-normative-gait", choices=["winter-normative-gait", "winter-appendix-a"])
    p.add_argument("--clearance-mm", type=number(0.0, 200.0), default=15.0, help="swing-foot clearance the ankle rule must reach")
    p.add_argument("--out", type=path_arg, help="file to write (default: the committed gaitsim/data/trajectories_winter_fit.toml)")
    p.set_defaults(func=_fit_trajectories)
