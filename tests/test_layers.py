"""Layers import downward only (shared/DESIGN.md sections 1 and 9): no sympy at run time, modelgen
never imports gaitsim, and inside gaitsim each capability imports only the engine and what lies
below it. The rule is read from the source (every import, also those inside functions), so a lazy
import that climbs a layer fails here, not at a user's first run of a rare command."""
import ast
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "gaitsim"

# Which rooms of gaitsim each room may import. "compiled" is gaitsim._kernels, gaitsim._sim and the
# generated gaitsim._<model>; "plots" is gaitsim.plots; "top" is gaitsim/__init__.py and gaitsim/cli.py.
ALLOWED = {
    "core": {"core", "compiled"},
    "plots": set(),
    "walking": {"walking", "core", "plots", "compiled"},
    "foot": {"foot", "core", "plots", "compiled"},
    "diagnose": {"diagnose", "foot", "core", "plots", "compiled"},
    "search": {"search", "walking", "core", "plots", "compiled"},
    "studies": {"studies", "walking", "foot", "diagnose", "core", "plots", "compiled"},
    "top": {"top", "core", "walking", "search", "foot", "diagnose", "studies", "plots", "compiled"},
}


def _room(module: str) -> str:
    parts = module.split(".")
    if parts[0] != "gaitsim":
        raise ValueError(module)
    if len(parts) == 1 or parts[1] == "cli":
        return "top"
    if parts[1].startswith("_"):
        return "compiled"
    return parts[1]


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _gaitsim_imports(path: Path, name: str | None = None) -> list[tuple[int, str]]:
    """(line, module) of every import of a gaitsim module in the file, relative ones resolved
    against its module name (by default, where it lies in the package)."""
    name = name or _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "gaitsim"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "gaitsim":
                continue
            # `from .. import _sim` imports a module; `from .x import name` imports from one.
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.append((node.lineno, sub if (node.module is None or _is_module(sub)) else target))
    return found


def _is_module(dotted: str) -> bool:
    path = ROOT.joinpath(*dotted.split("."))
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists() or path.with_suffix(".pyx").exists()


def _sources() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if ".venv" not in p.parts)


def test_every_module_lives_in_a_known_room():
    rooms = {_room(_module_name(p)) for p in _sources()}
    assert rooms <= set(ALLOWED), f"modules outside the rooms of the layout: {rooms - set(ALLOWED)}"
    flat = [p.name for p in PACKAGE.glob("*.py") if p.name not in ("__init__.py", "cli.py", "plots.py")]
    assert not flat, f"new modules belong in a capability's folder, not at gaitsim/: {flat}"


def test_each_room_imports_only_downward():
    broken = []
    for path in _sources():
        room = _room(_module_name(path))
        for line, target in _gaitsim_imports(path):
            if _room(target) not in ALLOWED[room]:
                broken.append(f"{path.relative_to(ROOT)}:{line} ({room}) imports {target} ({_room(target)})")
    assert not broken, "imports that climb a layer:\n" + "\n".join(broken)


def test_the_checker_sees_a_lazy_import_that_climbs(tmp_path):
    # The rule must be able to fail: an engine module that imports walking inside a function.
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from ..walking import walker\n    from ..plots import save\n")
    targets = [t for _, t in _gaitsim_imports(probe, "gaitsim.core.probe")]
    assert {_room(t) for t in targets} == {"walking", "plots"}
    assert not {_room(t) for t in targets} <= ALLOWED["core"]


def test_readme_layout_table_matches_the_folders():
    readme = (ROOT / "README.md").read_text()
    listed = set(re.findall(r"^\| `gaitsim/(\w+)/` \|", readme, flags=re.M))
    folders = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert folders <= listed, f"subpackages missing from the README's layout table: {folders - listed}"
    assert listed - {"data", "include", "src", "diagnose"} <= folders, \
        f"the README lists folders that do not exist: {listed - folders}"


def _modules_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys; print(' '.join(sys.modules))"],
                         capture_output=True, text=True, cwd=ROOT, check=True).stdout
    return set(out.split())


def test_gaitsim_never_imports_sympy_at_run_time():
    mods = _modules_after("import gaitsim, gaitsim.cli\n"
                          "import gaitsim.core.contact, gaitsim.core.simulate, gaitsim.core.statics, gaitsim.core.mjcf\n"
                          "import gaitsim.studies.drop, gaitsim.studies.passive, gaitsim.studies.convergence\n"
                          "import gaitsim.studies.bench, gaitsim.walking.job, gaitsim.foot.fit, gaitsim.foot.heelpad\n"
                          "gaitsim.cli.build_parser()\n"
                          "m = gaitsim.load_model(); m.rhs(0, m.state(hip_y=1), m.inputs(), m.default_parameters())")
    assert not any(m == "sympy" or m.startswith("sympy.") for m in mods)
    assert not any(m == "modelgen" or m.startswith("modelgen.") for m in mods)


def test_the_engine_loads_without_walking_foot_or_figures():
    mods = _modules_after("import gaitsim.core.contact, gaitsim.core.simulate, gaitsim.core.statics, gaitsim.core.mjcf")
    assert not [m for m in mods if m.startswith(("gaitsim.walking", "gaitsim.foot", "gaitsim.studies", "matplotlib"))]


def test_modelgen_never_imports_gaitsim():
    mods = _modules_after("import modelgen.spec, modelgen.derive, modelgen.emit, modelgen.build, modelgen.bench")
    assert not any(m == "gaitsim" or m.startswith("gaitsim.") for m in mods)


@pytest.mark.parametrize("old, new, name", [
    ("gaitsim.contact", "gaitsim.core.contact", "ContactSystem"),
    ("gaitsim.walk", "gaitsim.walking.walker", "Walker"),
    ("gaitsim.footfit", "gaitsim.foot.fit", "DrivenFoot"),
    ("gaitsim.recordings", "gaitsim.foot.datasets", "load_winter_appendix_a"),
    ("gaitsim.recordings", "gaitsim.core.datafolder", "data_dir"),
])
def test_modules_of_the_flat_layout_still_import(old, new, name):
    import importlib

    sys.modules.pop(old, None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        module = importlib.import_module(old)
    assert getattr(module, name) is getattr(importlib.import_module(new), name)
    assert any(issubclass(w.category, DeprecationWarning) and new in str(w.message) for w in caught)
