"""modelgen's input boundary: it writes only where it owns, and refuses a bad spec with a message.

Every refusal is a SpecError (or, for the output folder, an OutputFolderError) naming the file and the
field; `python -m modelgen` turns it into one line on stderr and exit code 2.
"""
import copy
import datetime
import hashlib
import json
import math
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SLED = ROOT / "tests" / "specs" / "sled.toml"
sympy = pytest.importorskip("sympy", reason="modelgen tests need the [generate] extra (sympy)")

from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from modelgen.emit import OutputFolderError, emit  # noqa: E402
from modelgen.spec import MAX_NAME, ModelSpec, SpecError, load_spec, reserved  # noqa: E402

# The sled with an arm on a distal joint (with a hand sphere) and a finger on a point of the arm, driven
# at both joints: every kind of attachment and an actuated joint, still quick to derive.
LINKED = SLED.read_text().replace("mass_fraction = 1.0", "mass_fraction = 0.8") + """
[[segment]]
name = "arm"
parent = "sled"
attach = "distal"
coordinates = ["elbow"]
mass_fraction = 0.15
length_fraction = 0.5
com = [0.0, -0.5]
gyration_fraction = 0.3

[[segment.contact]]
name = "hand"
position = [0.0, -1.0]
radius = 0.1

[[segment]]
name = "finger"
parent = "arm"
attach = "point"
joint_position = [0.1, -0.9]
coordinates = ["knuckle"]
mass_fraction = 0.05
length_fraction = 0.1
com = [0.5, 0.0]
gyration_fraction = 0.3

[actuation]
joint_torques = ["elbow", "knuckle"]
"""


def _write(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() if p.is_file() else None for p in folder.rglob("*")}


def _modelgen(*args, cwd):
    # modelgen is installed with gaitsim (editable); PYTHONPATH keeps this working in a bare checkout too.
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    return subprocess.run([sys.executable, "-m", "modelgen", *args], capture_output=True, text=True, cwd=cwd, env=env)


@pytest.fixture(scope="module")
def sled_derivation():
    from modelgen.derive import derive

    return derive(load_spec(SLED))


# -- where modelgen writes ------------------------------------------------------------------------

@pytest.mark.parametrize("contents", [
    {"notes.txt": b"a week of work"},
    {"manifest.json": b'{"model": "sled", "author": "me"}', "sled.c": b"/* mine */"},  # someone else's manifest
    {"manifest.json": b"\xff not json"},
])
def test_emit_refuses_a_folder_it_did_not_write_and_leaves_it_untouched(tmp_path, sled_derivation, contents):
    folder = tmp_path / "sled"
    folder.mkdir()
    for name, data in contents.items():
        (folder / name).write_bytes(data)
    before = _snapshot(folder)
    with pytest.raises(OutputFolderError, match=re.escape(str(folder))):
        emit(sled_derivation, tmp_path, spec_rel="tests/specs/sled.toml")
    assert _snapshot(folder) == before


def test_emit_refuses_a_file_of_the_models_name(tmp_path, sled_derivation):
    (tmp_path / "sled").write_text("not a folder")
    with pytest.raises(OutputFolderError, match="is not a folder that modelgen wrote"):
        emit(sled_derivation, tmp_path, spec_rel="tests/specs/sled.toml")
    assert (tmp_path / "sled").read_text() == "not a folder"


def test_emit_fills_an_empty_folder(tmp_path, sled_derivation):
    (tmp_path / "sled").mkdir()
    emit(sled_derivation, tmp_path, spec_rel="tests/specs/sled.toml")
    assert (tmp_path / "sled" / "sled.c").is_file()


def test_emit_replaces_its_own_output_and_drops_files_it_no_longer_writes(tmp_path, sled_derivation):
    hashes = emit(sled_derivation, tmp_path, spec_rel="tests/specs/sled.toml")
    folder = tmp_path / "sled"
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["files"]["sled.pyx"] = "0" * 64  # as an older generator would have written it
    (folder / "manifest.json").write_text(json.dumps(manifest))
    (folder / "sled.pyx").write_text("# old")
    (folder / "sled.c").write_text("/* stale */")
    assert emit(sled_derivation, tmp_path, spec_rel="tests/specs/sled.toml") == hashes
    assert sorted(p.name for p in folder.iterdir()) == sorted([*hashes, "manifest.json"])
    assert hashlib.sha256((folder / "sled.c").read_bytes()).hexdigest() == hashes["sled.c"]


def test_emit_refuses_its_own_output_with_a_file_added(tmp_path, sled_derivation):
    emit(sled_derivation, tmp_path, spec_rel="tests/specs/sled.toml")
    (tmp_path / "sled" / "harness.c").write_text("/* a benchmark someone wrote here */")
    with pytest.raises(OutputFolderError, match="holds 'harness.c', which modelgen did not write"):
        emit(sled_derivation, tmp_path, spec_rel="tests/specs/sled.toml")
    assert (tmp_path / "sled" / "harness.c").exists()


def test_emit_failing_mid_write_leaves_the_previous_model_whole(tmp_path, sled_derivation, monkeypatch):
    emit(sled_derivation, tmp_path, spec_rel="tests/specs/sled.toml")
    before = _snapshot(tmp_path)
    written = []

    def full_disk(self, text, *args, **kwargs):
        if written:
            raise OSError(28, "No space left on device")
        written.append(self)
        return Path.write_bytes(self, text.encode())

    monkeypatch.setattr(Path, "write_text", full_disk)
    with pytest.raises(OSError, match="No space left"):
        emit(sled_derivation, tmp_path, spec_rel="tests/specs/sled.toml")
    monkeypatch.undo()
    assert _snapshot(tmp_path) == before  # the old model, and no staging folder beside it


def test_cli_refuses_a_foreign_folder_in_one_line_from_another_folder(tmp_path):
    out = tmp_path / "out"
    (out / "sled").mkdir(parents=True)
    (out / "sled" / "notes.txt").write_text("keep me")
    proc = _modelgen("--spec", str(SLED), "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert f"modelgen: {out / 'sled'} is not modelgen output" in proc.stderr
    assert (out / "sled" / "notes.txt").read_text() == "keep me"
    assert sorted(p.name for p in (out / "sled").iterdir()) == ["notes.txt"]


def test_cli_help_works_from_any_folder(tmp_path):
    proc = _modelgen("--help", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "--out" in proc.stdout


def test_cli_refuses_a_bad_spec_in_one_line_before_writing(tmp_path):
    path = _write(tmp_path, SLED.read_text() + "\n[actuation]\njoint_torques = 5\n")
    proc = _modelgen("--spec", str(path), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr == (f"modelgen: {path}: [actuation]: field 'joint_torques' must be a list of joint "
                           "coordinates, got 5\n")
    assert not (tmp_path / "out").exists()


# -- what a spec may say --------------------------------------------------------------------------

_BAD_SPECS = [  # (replace this, with this, the field the message must name)
    ("\n[[segment]]", "\n[actuation]\njoint_torques = 5\n\n[[segment]]", "joint_torques"),
    ("\n[[segment]]", "\n[actuation]\njoint_torques = [5]\n\n[[segment]]", "joint_torques"),
    ("\n[[segment]]", "\n[actuation]\njoint_torques = [\"sled_x\"]\n\n[[segment]]", "joint_torques"),
    ("\n[[segment]]", "\n[actuation]\nexternal_forces = [\"wing\"]\n\n[[segment]]", "external_forces"),
    ("\n[[segment]]", "\n[actuation]\nexternal_forces = [\"sled\", \"sled\"]\n\n[[segment]]", "external_forces"),
    ("\n[[segment]]", "\n[actuation]\nexternal_forces = \"sled\"\n\n[[segment]]", "external_forces"),
    ('name = "sled"', f'name = "{"s" * 300}"', "name"),
    ('name = "front"', f'name = "{"f" * (MAX_NAME + 1)}"', "name"),
    ('name = "sled"', 'name = "gs"', "name"),  # gaitsim_model.h's type is gs_model
    ('"sled_x"', '"t"', "coordinates"),
    ('"sled_x"', '"x"', "coordinates"),
    ('"sled_x"', '"p"', "coordinates"),
    ('"sled_x"', '"xdot"', "coordinates"),
    ('"sled_x"', '"inputs"', "coordinates"),
    ('"sled_x"', '"w3"', "coordinates"),  # a CSE temporary
    ('"sled_x"', '"int"', "coordinates"),
    ('"sled_x"', '"sqrt"', "coordinates"),
    ('"sled_x"', '"Sled_x"', "coordinates"),
    ('"sled_x"', '"g"', "coordinates"),  # would merge with gravity
    ('"sled_x"', '"m_sled"', "coordinates"),  # would merge with the sled's mass
    ('"sled_x"', '"sled_angle_rate"', "coordinates"),  # would merge with a rate
    ('"sled_x"', '"front_y"', "name"),  # the contact 'front' then names a second front_y
    ('name = "front"', 'name = "com"', "name"),  # a point of that name exists
    ('name = "front"', 'name = "ground"', "name"),
    ("description = \"rigid", "description = \"rigid */ sled", "description"),
    ("description = \"rigid", "description = \"rigid\\n#error broken\\n", "description"),
    ("citation = \"none", "citation = \"none\\u0000", "citation"),
    ("gyration_fraction = 0.3", "gyration_fraction = nan", "gyration_fraction"),
    ("gyration_fraction = 0.3", "gyration_fraction = inf", "gyration_fraction"),
    ("height_m = 0.1", "height_m = -inf", "height_m"),
    ("gravity_m_s2 = 9.81", "gravity_m_s2 = nan", "gravity_m_s2"),
    ("com = [0.0, 0.0]", "com = [nan, 0.0]", "com"),
    ("position = [0.5, 0.0]", "position = [0.5, inf]", "position"),
    ("length_fraction = 1.0", "length_fraction = 1e300", "length_fraction"),
    ("body_mass_kg = 1.0", "body_mass_kg = 100000000000000000000000", "body_mass_kg"),
    ("body_mass_kg = 1.0", "body_mass_kg = true", "body_mass_kg"),
    ("radius = 0.1", "radius = 0", "radius"),
    ("mass_fraction = 1.0", "mass_fraction = 1.5", "mass_fraction"),
    ("gyration_fraction = 0.3", "gyration_fraction = 0.3\ncolour = \"red\"", "colour"),
    ("radius = 0.1", "radius = 0.1\nstiffness = 1e8", "stiffness"),
    ("gravity_m_s2 = 9.81", "gravity_m_s2 = 9.81\nbody_mass = 2.0", "body_mass"),
    ("[model]", "[modle]\n[model]", "modle"),
    ("length_fraction = 1.0", "length_fraction = 1.0\nattach = \"distal\"", "attach"),
    ("length_fraction = 1.0", "length_fraction = 1.0\njoint_position = [0.0, 0.0]", "joint_position"),
]


@pytest.mark.parametrize("old, new, field", _BAD_SPECS)
def test_a_bad_spec_is_refused_naming_the_file_and_the_field(tmp_path, old, new, field):
    text = SLED.read_text()
    assert old in text, old
    path = _write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(SpecError) as info:
        load_spec(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ") and f"'{field}'" in message, message
    assert "\n" not in message and len(message) < 400, message


@pytest.mark.parametrize("path", sorted((ROOT / "modelgen" / "specs").glob("*.toml")) + [SLED], ids=lambda p: p.stem)
def test_the_committed_specs_and_the_sled_pass(path):
    assert load_spec(path).name == path.stem


def test_text_with_quotes_backslashes_and_accents_compiles(tmp_path):
    """What the text check lets through is escaped where it lands: a C comment and a C string literal."""
    from modelgen.build import compile_model
    from modelgen.derive import derive

    text = SLED.read_text().replace('description = "rigid', 'description = "a \\"rigid\\" \\\\ sled é /*')
    spec = load_spec(_write(tmp_path, text))
    emit(derive(spec), tmp_path / "out", spec_rel="spec.toml")
    compile_model(tmp_path / "out" / "sled", tmp_path / "build")  # raises BuildError if the C broke
    assert 'a "rigid" \\ sled é /*' in (tmp_path / "out" / "sled" / "sled.h").read_text(encoding="utf-8")


def test_a_utf8_bom_is_accepted(tmp_path):
    data = b"\xef\xbb\xbf" + SLED.read_bytes()
    path = tmp_path / "bom.toml"
    path.write_bytes(data)
    spec = load_spec(path)
    assert (spec.name, spec.segments) == (load_spec(SLED).name, load_spec(SLED).segments)
    assert spec.sha256 == hashlib.sha256(data).hexdigest()


def test_a_spec_that_is_not_utf8_is_named(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(SLED.read_text().replace("rigid sled", "rigid sléd").encode("latin-1"))
    with pytest.raises(SpecError, match=re.escape(f"{path}: not UTF-8 text (byte 0xe9 at offset")):
        load_spec(path)


def test_derived_names_are_the_ones_the_spec_checks(tmp_path):
    """spec.c_symbols and spec.point_names (what the clash check sees) are derive.py's names."""
    from modelgen.derive import derive
    from modelgen.spec import c_symbols, point_names

    spec = load_spec(_write(tmp_path, LINKED))
    d = derive(spec)
    derived = [q.name for q in d.states + d.parameters + d.inputs] + [a.name for a in d.accelerations]
    assert sorted(derived) == sorted(n for n, _, _ in c_symbols(spec.segments, spec.joint_torques,
                                                                spec.external_forces))
    assert sorted(d.point_names) == sorted(n for n, _, _ in point_names(spec.segments))


def test_an_external_force_is_an_input_at_the_segment_com(tmp_path):
    """external_forces = ["arm"]: inputs ext_arm_fx, ext_arm_fy that enter the forcing, named as the
    clash check expects (their generalized forces are checked against MuJoCo's for gait2d in test_mujoco)."""
    import sympy as sm

    from modelgen.derive import derive
    from modelgen.spec import c_symbols

    spec = load_spec(_write(tmp_path, LINKED.replace('joint_torques = ["elbow", "knuckle"]',
                                                     'joint_torques = ["elbow", "knuckle"]\nexternal_forces = ["arm"]')))
    d = derive(spec)
    names = [q.name for q in d.inputs]
    assert {"ext_arm_fx", "ext_arm_fy"} <= set(names)
    fx = sm.Symbol("ext_arm_fx", real=True)
    dq = d.forcing.diff(fx)  # the generalized force per newton of fx
    assert any(e != 0 for e in dq)
    assert sorted(n for n, _, _ in c_symbols(spec.segments, spec.joint_torques, spec.external_forces)) == sorted(
        [q.name for q in d.states + d.parameters + d.inputs] + [a.name for a in d.accelerations])


def test_reserved_names_cover_every_argument_and_local_beside_the_symbols(tmp_path, sled_derivation):
    """A function that declares the spec's symbols as locals declares no other name that a spec may use."""
    emit(sled_derivation, tmp_path, spec_rel="tests/specs/sled.toml")
    source = (tmp_path / "sled" / "sled.c").read_text()
    symbols = {q.name for q in sled_derivation.states + sled_derivation.parameters + sled_derivation.inputs}
    symbols |= {a.name for a in sled_derivation.accelerations}  # <coordinate>_accel, checked unique by the spec
    functions = re.findall(r"^\w[^\n]*?\w+\(([^)]*)\)\n\{\n(.*?)^\}", source, re.S | re.M)
    declaring = [(args, body) for args, body in functions if re.search(r"= (x|p|inputs)\[", body)]
    assert len(declaring) >= 5
    for args, body in declaring:
        names = {a.split()[-1].lstrip("*") for a in args.split(",")}
        names |= set(re.findall(r"(?:double|int)\s+\*?(\w+)", body)) - symbols
        assert all(reserved(n) for n in names), sorted(n for n in names if not reserved(n))


# -- the loader, fuzzed ---------------------------------------------------------------------------

_VALID = [tomllib.loads(SLED.read_text()), tomllib.loads(LINKED),
          tomllib.loads((ROOT / "modelgen" / "specs" / "gait2d.toml").read_text())]
_FIELDS = ["model", "segment", "actuation", "name", "description", "citation", "body_mass_kg", "height_m",
           "gravity_m_s2", "parent", "attach", "joint_position", "coordinates", "mass_fraction",
           "length_fraction", "com", "gyration_fraction", "contact", "position", "radius", "joint_torques"]
_names = st.one_of(
    st.from_regex(r"[a-z][a-z0-9_]{0,44}", fullmatch=True),
    st.sampled_from(["x", "p", "t", "g", "int", "w0", "sin", "ground", "com", "hip", "shoulder", "m_sled",
                     "sled_x", "sled_x_rate", "front_x", "tau_elbow", "elbow", "arm", "hand", "sled", "gs"]),
)
_strings = st.one_of(_names, st.text(st.characters(codec="utf-8"), max_size=12),
                     st.sampled_from(["origin", "distal", "point", "a */ b", 'say "hi"', "back\\slash"]))
_numbers = st.one_of(st.floats(), st.floats(-2, 2), st.integers(-2**63, 2**63 - 1))
_values = st.recursive(st.one_of(_numbers, _strings, st.booleans(), st.dates()),
                       lambda inner: st.lists(inner, max_size=4)
                       | st.dictionaries(st.sampled_from(_FIELDS) | _names, inner, max_size=3), max_leaves=8)


def _like(value):
    """Values of the same kind as `value`: a number for a number, names for a list of names, ..."""
    if isinstance(value, bool):
        return st.booleans()
    if isinstance(value, (int, float)):
        return _numbers
    if isinstance(value, str):
        return _strings
    if isinstance(value, list) and value and not isinstance(value[0], dict):
        return st.lists(_like(value[0]), max_size=len(value) + 1)
    return _values


def _tables(value) -> list[dict]:
    if isinstance(value, dict):
        return [value] + [t for v in value.values() for t in _tables(v)]
    if isinstance(value, list):
        return [t for v in value for t in _tables(v)]
    return []


def _toml(value) -> str:
    """TOML for any value built of tables, arrays, strings, numbers, booleans and dates: inline only."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml(str(k))} = {_toml(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, str):
        escape = {'"': '\\"', "\\": "\\\\"}
        return '"' + "".join(escape.get(c) or (f"\\u{ord(c):04x}" if ord(c) < 0x20 or ord(c) == 0x7F else c)
                             for c in value) + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # nan, inf and -inf are TOML as Python writes them
    if isinstance(value, datetime.date):
        return value.isoformat()
    return str(value)


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@pytest.mark.fuzz
@given(data=st.data())
def test_a_mutated_spec_loads_or_is_refused_with_a_spec_error(fuzz_dir, data):
    raw = copy.deepcopy(data.draw(st.sampled_from(_VALID)))
    for _ in range(data.draw(st.integers(1, 4), label="mutations")):
        table = data.draw(st.sampled_from(_tables(raw)), label="table")
        how = data.draw(st.sampled_from(["alike", "anything", "delete", "add"] if table else ["add"]), label="how")
        key = data.draw(st.sampled_from(sorted(table)) if how != "add" else st.sampled_from(_FIELDS) | _names,
                        label="field")
        if how == "delete":
            del table[key]
        else:
            table[key] = data.draw(_like(table[key]) if how == "alike" else _values, label="value")
    text = "\n".join(f"{_toml(str(k))} = {_toml(v)}" for k, v in raw.items()) + "\n"
    tomllib.loads(text)  # the test's own writer must give valid TOML, or the fuzz would test nothing
    path = fuzz_dir / "mutated.toml"
    path.write_text(text, encoding="utf-8")
    try:
        spec = load_spec(path)
    except SpecError as exc:
        message = str(exc)
        assert message.startswith(f"{path}: ") and "\n" not in message, message
        return
    assert isinstance(spec, ModelSpec)
    assert all(len(n) <= MAX_NAME and not reserved(n) for n in spec.coordinates)
    numbers = [spec.body_mass_kg, spec.height_m, spec.gravity_m_s2]
    for s in spec.segments:
        numbers += [s.mass_fraction, s.length_fraction, s.gyration_fraction, *s.com, *(s.joint_position or ())]
        numbers += [v for c in s.contacts for v in (*c.position, c.radius)]
    assert all(math.isfinite(v) for v in numbers)
    assert spec.description.isprintable() and "*/" not in spec.description
