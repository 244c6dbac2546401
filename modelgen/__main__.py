"""`python -m modelgen [--out DIR] [--check]`: regenerate the committed models into generated/."""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODELS = ["gait2d", "foot_rigid2", "foot_rigid3", "foot_toe"]  # canonical specs, committed in generated/


def _pin_hash_seed() -> None:
    # sympy's CSE walks sets of expressions; fixing the hash seed makes the output byte-stable.
    if os.environ.get("PYTHONHASHSEED") != "0":
        os.environ["PYTHONHASHSEED"] = "0"
        os.execv(sys.executable, [sys.executable, "-m", "modelgen", *sys.argv[1:]])


def generate(out: Path, models=MODELS, verbose=True, spec_paths=None) -> None:
    import sympy

    from . import SYMPY_VERSION
    from .derive import derive
    from .emit import check_output, emit
    from .spec import SPECS_DIR, SpecError, load_spec

    if sympy.__version__ != SYMPY_VERSION:
        sys.exit(f"modelgen: sympy {sympy.__version__} is installed but generated/ is pinned to "
                 f"sympy=={SYMPY_VERSION}; run `make setup` (pip install -e '.[generate]')")
    # Every spec and every output folder is checked first: a refusal comes before minutes of
    # derivation, and before any model of the batch is written.
    paths = [Path(p).resolve() for p in spec_paths or [SPECS_DIR / f"{name}.toml" for name in models]]
    specs = [load_spec(path) for path in paths]
    for i, spec in enumerate(specs):
        same = next((p for p, other in zip(paths, specs[:i]) if other.name == spec.name), None)
        if same is not None:
            raise SpecError(f"{spec.source}: [model]: field 'name' = {spec.name!r} is also the name in {same}; "
                            f"both would be written to {out / spec.name}")
        check_output(out, spec.name)
    for path, spec in zip(paths, specs):
        t0 = time.perf_counter()
        name = spec.name
        d = derive(spec)
        t1 = time.perf_counter()
        rel = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else path.name
        emit(d, out, spec_rel=rel)
        t2 = time.perf_counter()
        if verbose:
            print(f"modelgen: {name}: derived in {t1 - t0:.1f} s, emitted in {t2 - t1:.1f} s -> {out / name}")


def _differences(fresh: Path, committed: Path) -> list[str]:
    """Files that differ byte for byte, or exist on one side only."""
    def files(root: Path) -> set[str]:
        return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()} if root.is_dir() else set()

    new, old = files(fresh), files(committed)
    out = [f"missing from {committed}: {n}" for n in sorted(new - old)]
    out += [f"not produced by modelgen: {committed / n}" for n in sorted(old - new)]
    out += [f"differs: {committed / n}" for n in sorted(new & old)
            if (fresh / n).read_bytes() != (committed / n).read_bytes()]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m modelgen", description=__doc__)
    ap.add_argument("--out", type=Path, default=ROOT / "generated", help="output folder (default: generated/)")
    ap.add_argument("--check", action="store_true",
                    help="regenerate into a temporary folder and byte-compare with generated/")
    ap.add_argument("--against", type=Path, default=ROOT / "generated",
                    help="with --check: the folder to compare with (default: generated/)")
    ap.add_argument("--spec", type=Path, action="append",
                    help="generate this spec file instead of the committed models (repeatable)")
    args = ap.parse_args(argv)
    from .emit import OutputFolderError
    from .spec import SpecError

    try:
        if not args.check:
            generate(args.out, spec_paths=args.spec)
            return 0
        with tempfile.TemporaryDirectory() as tmp:
            generate(Path(tmp), verbose=False)
            diffs = []
            for name in MODELS:
                diffs += _differences(Path(tmp) / name, args.against / name)
        if diffs:
            print(f"check-generated: {args.against} does not match what modelgen produces:", *diffs,
                  "run `make generate` and commit the result", sep="\n  ", file=sys.stderr)
            return 1
        print(f"check-generated: {args.against} matches modelgen output byte for byte ({', '.join(MODELS)})")
        return 0
    except (SpecError, OutputFolderError, OSError) as exc:
        print(f"modelgen: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    _pin_hash_seed()
    sys.exit(main())
