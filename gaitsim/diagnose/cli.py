"""Diagnosis commands: the mismatch diagnosis of foot fits, and the SYNTHETIC concealed-effect stances that prove it."""
from __future__ import annotations

import json
import os
import sys
import time

from ..core.argtypes import integer, path_arg
from ..core.reports import plain, write_report

TITLE = "diagnose (gaitsim/diagnose): where a foot model misses, which physics it left out"
SYNTH_EFFECTS = ["none", "midfoot", "toe", "damping_asymmetry", "rolling_resistance", "plate_lag"]  # foot.synth.EFFECTS, without importing it


def _diagnose(args) -> int:
    from ..core.outputs import check_target, in_target, output_folder
    from ..foot.recording import by_subject, read_recordings
    from .catalog import list_catalog
    from .decide import diagnose
    from .figures import figures

    if args.list_catalog:
        print(list_catalog())
        return 0
    if not args.recordings:
        hint = (f" (--catalog took every word after it: {' '.join(args.catalog)}; put the recordings first)"
                if args.catalog else "")
        print(f"gaitsim: diagnose needs recording files or folders (or --list-catalog){hint}", file=sys.stderr)
        return 2
    target = check_target(args.out)
    recordings = read_recordings(args.recordings)
    groups = list(by_subject(recordings).values())
    say = (lambda m: None) if args.json else (lambda m: print(f"  {m}", file=sys.stderr, flush=True))
    reports = []
    with output_folder(target, args.recordings) as out:
        for group in groups:
            bar = None
            if not args.json:
                from tqdm import tqdm

                def bar(items):
                    return tqdm(items, desc="candidates", unit="entry", file=sys.stderr, leave=False)
            d = diagnose(group, base=args.base, catalog=args.catalog, progress=say, candidates_bar=bar)
            stem = "+".join(r.name for r in group)
            d.figures = [str(in_target(f, out, target)) for f in figures(d, group, out, stem)]
            report = d.as_dict()
            reports.append(report)
            if not args.json:
                print(d.text())
                print(f"figures: {', '.join(d.figures)}")
        write_report(out / "diagnosis.json", reports if len(reports) > 1 else reports[0], args.json,
                     f"wrote {target / 'diagnosis.json'} and {target / 'run.json'}")
    return 0


def _synth(args) -> int:
    from contextlib import ExitStack
    from pathlib import Path

    from ..core.outputs import check_target, output_folder
    from ..foot.synth import Undetectable, effect_case, subject_case

    target = check_target(args.out)
    keys_target = check_target(Path(args.keys) if args.keys else target.parent / f"{target.name}_keys")
    k, r = keys_target.resolve(), target.resolve()
    if k == r or r in k.parents or k in r.parents:  # one folder's swap would delete the other
        raise ValueError(f"--keys {keys_target}: the truth files must sit apart from the recordings they describe "
                         f"({target}), neither folder inside the other")
    paths = list(dict.fromkeys(args.path))
    written = 0
    # Two folders, each replaced whole, but not both in one rename: their run.json files carry the
    # same run id, so a scorer can tell recordings and keys of one run from a mixture.
    run_id = f"synth-{os.getpid()}-{time.time_ns()}"
    try:
        with ExitStack() as stack:
            out = stack.enter_context(output_folder(target, extra={"run_id": run_id, "keys": str(keys_target)}))
            keys = stack.enter_context(output_folder(keys_target, extra={"run_id": run_id, "recordings": str(target)}))
            written = _synth_cases(args, paths, out, keys, target, keys_target, effect_case, subject_case, Undetectable)
            if not written:
                raise _NothingWritten
    except _NothingWritten:
        print(f"gaitsim synth: no case passed; {target} and {keys_target} are left as they were", file=sys.stderr)
        return 1
    return 0


class _NothingWritten(Exception):
    """No case passed: leave the previous folders as they were."""


def _synth_cases(args, paths, out, keys, target, keys_target, effect_case, subject_case, Undetectable) -> int:
    written = 0
    for seed in range(args.seed, args.seed + args.count):
        print(f"seed {seed}: drawing {args.effect} on {', '.join(paths)}"
              + ("" if args.no_refit_check else " (each size checked by a base refit, about a minute)"), flush=True)
        try:
            if len(paths) == 1:
                rec, key = effect_case(args.effect, paths[0], seed, refit_check=not args.no_refit_check)
                recs, stem = [rec], rec.name
            else:  # one subject, a stance on each path
                recs, key = subject_case(args.effect, paths, seed, refit_check=not args.no_refit_check)
                stem = key["subject"]
        except Undetectable as e:
            print(f"seed {seed}: nothing written: {e}", file=sys.stderr)
            continue
        written += 1
        for rec in recs:
            rec.write(out / f"{rec.name}.csv")
            print(f"wrote {target / (rec.name + '.csv')} (SYNTHETIC)")
        (keys / f"{stem}.json").write_text(json.dumps(plain(key), indent=2))
        print(f"  its truth: {keys_target / (stem + '.json')}")
    return written


def add_commands(sub) -> None:
    p = sub.add_parser("diagnose", help="where a foot model misses a recording, which physics it left out, added and validated")
    p.add_argument("recordings", type=path_arg, nargs="*", metavar="RECORDING",
                   help="recording files or folders in the gaitsim foot format; stances of one '# subject:' are "
                        "diagnosed together")
    p.add_argument("--base", default="foot_rigid2", choices=["foot_rigid2"],
                   help="the model the catalog's entries are added to (volumetric contact, Coulomb friction)")
    p.add_argument("--catalog", nargs="+", default=None, metavar="ENTRY",
                   help="only these catalog entries (default: all; see --list-catalog)")
    p.add_argument("--list-catalog", action="store_true", help="print each catalog entry and its explanation")
    p.add_argument("--json", action="store_true", help="print the JSON report (stdout stays JSON only)")
    p.add_argument("--out", type=path_arg, default="out/diagnose", help="folder for the JSON report and the figures")
    p.set_defaults(func=_diagnose)

    p = sub.add_parser("synth", help="SYNTHETIC stances with a concealed effect of the diagnosis catalog (or none)")
    p.add_argument("--effect", required=True, choices=SYNTH_EFFECTS)
    p.add_argument("--seed", type=integer(0, 2**32 - 1), default=0, help="first seed: laws, effect size and lab are drawn from it")
    p.add_argument("--count", type=integer(1, 10_000), default=1, help="how many stances (seeds seed .. seed + count - 1)")
    p.add_argument("--path", nargs="+", default=["csu1"], choices=["csu1", "csu2", "winter"],
                   help="the real ankle path of ../shared/data that drives the truth; several: one subject with a "
                        "stance on each (diagnosed with each stance left out in turn)")
    p.add_argument("--out", type=path_arg, default="out/synth", help="folder for the recordings (they never say their effect)")
    p.add_argument("--keys", type=path_arg, default=None, help="folder for the truth files (default: OUT_keys beside OUT)")
    p.add_argument("--no-refit-check", action="store_true",
                   help="skip the base refit that shows each effect is left above the detectability threshold "
                        "after it (fast; sizes then meet only the threshold on the truth's own path)")
    p.set_defaults(func=_synth)
