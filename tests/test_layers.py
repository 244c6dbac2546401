"""Layers import downward only (shared/DESIGN.md section 1)."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _modules_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys; print(' '.join(sys.modules))"],
                         capture_output=True, text=True, cwd=ROOT, check=True).stdout
    return set(out.split())


def test_gaitsim_never_imports_sympy_at_run_time():
    mods = _modules_after("import gaitsim, gaitsim.passive, gaitsim.statics, gaitsim.mjcf, gaitsim.cli, gaitsim.bench\n"
                          "import gaitsim.contact, gaitsim.simulate, gaitsim.drop, gaitsim.convergence\n"
                          "m = gaitsim.load_model(); m.rhs(0, m.state(hip_y=1), m.inputs(), m.default_parameters())")
    assert not any(m == "sympy" or m.startswith("sympy.") for m in mods)
    assert not any(m == "modelgen" or m.startswith("modelgen.") for m in mods)


def test_modelgen_never_imports_gaitsim():
    mods = _modules_after("import modelgen.spec, modelgen.derive, modelgen.emit, modelgen.build, modelgen.bench")
    assert not any(m == "gaitsim" or m.startswith("gaitsim.") for m in mods)
