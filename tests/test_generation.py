"""Model specs, generation, the drift check and the build: bad input fails clearly."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "modelgen" / "specs" / "gait2d.toml"
sympy = pytest.importorskip("sympy", reason="generation tests need the [generate] extra (sympy)")

from modelgen.spec import SpecError, load_spec  # noqa: E402  (needs sympy's extra installed alongside)


def _spec_with(tmp_path, old, new, count=1):
    text = SPEC.read_text()
    assert old in text, old
    path = tmp_path / "broken.toml"
    path.write_text(text.replace(old, new, count))
    return path


@pytest.mark.parametrize("old, new, field", [
    ('parent = "thigh_r"', 'parent = "thigh_right"', "parent"),
    ("mass_fraction = 0.100", "mass_fraction = -0.100", "mass_fraction"),
    ("length_fraction = 0.246", "length_fraction = 0.0", "length_fraction"),
    ("gyration_fraction = 0.475", 'gyration_fraction = "big"', "gyration_fraction"),
    ('coordinates = ["knee_r"]', 'coordinates = ["hip_r"]', "coordinates"),
    ("radius = 0.1096", "radius = -0.1", "radius"),
])
def test_bad_spec_fails_naming_file_segment_and_field(tmp_path, old, new, field):
    path = _spec_with(tmp_path, old, new)
    with pytest.raises(SpecError) as info:
        load_spec(path)
    message = str(info.value)
    assert str(path) in message and f"'{field}'" in message, message


def test_unknown_segment_names_the_known_ones(tmp_path):
    path = _spec_with(tmp_path, 'parent = "shank_l"', 'parent = "shin_l"')
    with pytest.raises(SpecError, match=r"segment 'foot_l': field 'parent' names unknown segment 'shin_l'.*shank_l"):
        load_spec(path)


def test_generator_cli_reports_a_bad_spec_without_a_traceback(tmp_path):
    path = _spec_with(tmp_path, "mass_fraction = 0.0465", "mass_fraction = -1", 1)
    proc = subprocess.run([sys.executable, "-m", "modelgen", "--spec", str(path), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    assert "segment 'shank_r': field 'mass_fraction' must be positive, got -1" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_manifest_records_spec_hash_sympy_version_and_file_hashes():
    import hashlib

    folder = ROOT / "generated" / "gait2d"
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["spec_sha256"] == hashlib.sha256(SPEC.read_bytes()).hexdigest()
    assert manifest["sympy_version"] == manifest["sympy_pinned"] == "1.14.0"
    for name, digest in manifest["files"].items():
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == digest, name
    text = "".join((folder / n).read_text() for n in manifest["files"])
    assert str(ROOT) not in text  # no absolute paths in the artifact


def test_drift_check_catches_a_hand_edit(tmp_path):
    """`make check-generated` (python -m modelgen --check) fails and names the edited file."""
    copy = tmp_path / "generated"
    shutil.copytree(ROOT / "generated", copy)
    c_file = copy / "gait2d" / "gait2d.c"
    c_file.write_text(c_file.read_text().replace("return 0;", "return 0; ", 1))
    env = {**os.environ, "PYTHONHASHSEED": "12345"}  # the generator pins its own seed
    proc = subprocess.run([sys.executable, "-m", "modelgen", "--check", "--against", str(copy)],
                          capture_output=True, text=True, cwd=ROOT, env=env)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert f"differs: {c_file}" in proc.stderr


def test_build_failure_shows_the_compilers_own_message(tmp_path):
    from modelgen.build import BuildError, compile_model

    copy = tmp_path / "gait2d"
    shutil.copytree(ROOT / "generated" / "gait2d", copy)
    c_file = copy / "gait2d.c"
    c_file.write_text(c_file.read_text().replace("#include <math.h>", "#include <math.h>\nthis is not C;", 1))
    with pytest.raises(BuildError) as info:
        compile_model(copy, tmp_path / "build")
    message = str(info.value)
    assert "gait2d.c:3" in message and "error:" in message, message  # gcc's file:line: error: ...


def test_on_demand_build_matches_the_installed_kernel(tmp_path, model, params):
    """The same committed C built outside pip gives bit-identical right-hand sides."""
    import numpy as np

    from gaitsim._kernels import Kernel
    from modelgen.build import compile_model, import_extension

    path, _ = compile_model(ROOT / "generated" / "gait2d", tmp_path / "build")
    kernel = Kernel(import_extension(path).model)
    x = model.state(hip_y=1.0, hip_r=0.4, knee_l=-0.7, hip_x_rate=1.2, knee_r_rate=2.0)
    np.testing.assert_array_equal(kernel.rhs(0.0, x, model.inputs(tau_hip_r=5.0), params),
                                  model.rhs(0.0, x, model.inputs(tau_hip_r=5.0), params))


def test_a_joint_at_a_point_of_its_parent_becomes_two_run_time_parameters(tmp_path):
    """attach = "point" (the toes' MTP joint on the foot): joint_x_/joint_y_ parameters, scaled."""
    from modelgen.derive import derive

    d = derive(load_spec(ROOT / "modelgen" / "specs" / "foot_toe.toml"))
    names = [q.name for q in d.parameters]
    assert "joint_x_toe" in names and "joint_y_toe" in names
    defaults = dict((n, m) for n, m, _ in d.parameter_defaults)
    assert defaults["joint_x_toe"] == pytest.approx(0.4971 * 0.152)
    path = _spec_with(tmp_path, 'attach = "distal"            # knee at (0, -length) of the thigh', 'attach = "point"')
    with pytest.raises(SpecError, match="segment 'shank_r': missing field 'joint_position'"):
        load_spec(path)
