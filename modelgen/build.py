"""Compile a generated model folder into an importable extension, outside the package build.

`pip install` compiles the committed models through setuptools (pyproject.toml); this helper runs
the same compile (the model's C and its module init, Python's compiler, the same flags) for
on-demand variants and for the `gaitsim bench kernels` timing. A failure raises BuildError carrying
the compiler's own message.
"""
from __future__ import annotations

import importlib.util
import subprocess
import sysconfig
import time
from pathlib import Path

CFLAGS = ["-O3", "-fno-math-errno", "-fPIC"]  # as in pyproject.toml's extra-compile-args
# The model-table type; a header, not gaitsim's simulation code (modelgen imports none of that).
GAITSIM_INCLUDE = Path(__file__).resolve().parent.parent / "gaitsim" / "include"


class BuildError(RuntimeError):
    """The C compile failed; the message is the compiler's own output."""


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"{what} failed (exit {proc.returncode}): {' '.join(cmd)}\n{proc.stderr}{proc.stdout}")


def compile_model(model_dir: Path, build_dir: Path) -> tuple[Path, float]:
    """Build generated/<name>/ into build_dir/_<name><ext>; return (path, compile seconds)."""
    model_dir, build_dir = Path(model_dir), Path(build_dir)
    name = model_dir.name
    build_dir.mkdir(parents=True, exist_ok=True)
    target = build_dir / f"_{name}{sysconfig.get_config_var('EXT_SUFFIX')}"
    cc = (sysconfig.get_config_var("CC") or "gcc").split()
    start = time.perf_counter()
    _run([*cc, "-shared", *CFLAGS, f"-I{sysconfig.get_paths()['include']}", f"-I{model_dir}",
          f"-I{GAITSIM_INCLUDE}", str(model_dir / f"{name}.c"), str(model_dir / f"_{name}_module.c"),
          "-o", str(target), "-lm"], "C compile")
    return target, time.perf_counter() - start


def import_extension(path: Path):
    """Import a compiled model from its file (not the installed gaitsim._<name>)."""
    name = Path(path).name.split(".")[0]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
