"""The file readers' boundary: bad input gets the reader's own error naming the file, the line and
the field, never a traceback from inside numpy or tomllib, and nothing implausible loads silently.
Every file here is written in tmp_path; the real recordings are only read (or copied to tmp_path
and cut) when $GAITSIM_DATA is present."""
import json
import math
import re
import shutil
import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gaitsim.core.contact import DEFAULTS_FILE as CONTACT_DEFAULTS
from gaitsim.core.contact import ContactSettingsError, load_settings
from gaitsim.core.datafolder import RecordingError, data_dir
from gaitsim.core.parameters import ParameterFileError, load_parameter_file
from gaitsim.foot.recording import FootRecording, read_recording
# The fit to Winter's angles: a gait file of round numbers (period_s = 1.1396) to edit
from gaitsim.walking.trajectories import WINTER_FIT_FILE as TRAJECTORIES_DEFAULTS
from gaitsim.walking.trajectories import TrajectoryFileError, load_reference, load_trajectories
from gaitsim.walking.walker import DEFAULTS_FILE as WALK_DEFAULTS
from gaitsim.walking.walker import WalkSettingsError, load_walk_settings

DATA = data_dir()
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"recordings folder {DATA} absent (set GAITSIM_DATA)")
HUGE = 10**400


def _stance(n=30, **columns) -> FootRecording:
    """A made-up stance (synthetic, not a measurement): half a sine of vertical force, 70 kg."""
    t = np.linspace(0, 0.6, n)
    cols = dict(time_s=t, ankle_x_m=0.1 * t, ankle_y_m=0.08 + 0 * t, foot_angle_rad=np.linspace(0.3, -0.9, n),
                grf_x_N=-50 * np.sin(2 * np.pi * t / 0.6), grf_y_N=700 * np.sin(np.pi * t / 0.6),
                cop_x_m=np.linspace(-0.05, 0.15, n))
    cols.update(columns)
    return FootRecording("synthetic", 70.0, "right", "synthetic test stance", **cols)


def _recording_text(tmp_path) -> str:
    return _stance().write(tmp_path / "good.csv").read_text()


# --- the TOML readers -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def metadata():
    from gaitsim import load_model

    return load_model("gait2d").metadata


def _readers(metadata):
    return {"parameters": (lambda p: load_parameter_file(metadata, p), ParameterFileError),
            "contact": (load_settings, ContactSettingsError), "walk": (load_walk_settings, WalkSettingsError),
            "trajectories": (load_trajectories, TrajectoryFileError)}


# A field of each reader's and a valid document around it, to put a bad value in.
FIELD = {"parameters": ("[parameters]\nm_hat = {}\n", "parameters.m_hat"),
         "contact": ("[impact]\nk = {}\n", "impact.k"),
         "walk": ("[joints]\nkp = [1.0, 2.0, {}]\n", "joints.kp[2]"),
         "trajectories": (None, "hip.C0")}


def _with_value(reader, value_text):
    template, _ = FIELD[reader]
    if template is None:
        return TRAJECTORIES_DEFAULTS.read_text().replace("C0 = ", "C0 = " + value_text + " #", 1)
    return template.format(value_text)


@pytest.mark.parametrize("reader", list(FIELD))
@pytest.mark.parametrize("value, problem", [(str(HUGE), "beyond the 64-bit range"), ("1e400", "finite number")])
def test_huge_numbers_name_the_file_the_line_and_the_field(tmp_path, metadata, reader, value, problem):
    path = tmp_path / "bad.toml"
    path.write_text(_with_value(reader, value))
    load, error = _readers(metadata)[reader]
    with pytest.raises(error, match=problem) as info:
        load(path)
    message = str(info.value)
    assert re.search(re.escape(str(path)) + r", line \d+: field '" + re.escape(FIELD[reader][1]), message), message


@pytest.mark.parametrize("text, message", [
    ("parameters = 3\n", r"line 1: \[parameters\] must be a table, got 3"),
    ("subject = 3\n", r"line 1: \[subject\] must be a table, got 3"),
    ("[subject]\nbody_mass_kg = 1e200\nheight_m = 1e200\n", r"\[subject\]: parameter 'I_hat' must be finite, got inf"),
    ("[parameters]\nheel_r_radius = -0.01\n", r"line 2: \[parameters\]: parameter 'heel_r_radius' must be positive, got -0.01 m"),
    ("[parameters]\nI_foot_l = 0\n", r"line 2: .*'I_foot_l' must be positive, got 0.0 kg m\^2"),
])
def test_parameter_files_refuse_what_is_not_a_body(tmp_path, metadata, text, message):
    path = tmp_path / "p.toml"
    path.write_text(text)
    with pytest.raises(ParameterFileError, match=message) as info:
        load_parameter_file(metadata, path)
    assert str(path) in str(info.value)


def test_every_models_defaults_pass_the_physical_checks():
    from gaitsim import load_model

    for name in ("gait2d", "foot_rigid2", "foot_rigid3", "foot_toe"):
        model = load_model(name)
        model.default_parameters().validate()


def test_a_negative_radius_never_reaches_the_mjcf(tmp_path, metadata):
    from gaitsim import load_model
    from gaitsim.core.mjcf import to_mjcf

    path = tmp_path / "p.toml"
    path.write_text("[parameters]\nmetatarsal_l_radius = -0.02\n")
    with pytest.raises(ParameterFileError, match="metatarsal_l_radius"):
        to_mjcf(load_model("gait2d"), load_model("gait2d").load_parameters(path))


@pytest.mark.parametrize("reader", list(FIELD))
def test_toml_readers_accept_a_bom_and_name_a_file_that_is_not_utf8(tmp_path, metadata, reader):
    load, error = _readers(metadata)[reader]
    source = {"parameters": "[parameters]\nm_hat = 50.0\n", "contact": CONTACT_DEFAULTS.read_text(),
              "walk": WALK_DEFAULTS.read_text(), "trajectories": TRAJECTORIES_DEFAULTS.read_text()}[reader]
    path = tmp_path / "s.toml"
    path.write_bytes(b"\xef\xbb\xbf" + source.encode())
    load(path)
    path.write_bytes(source.encode() + b"# \xff\n")
    lines = source.count("\n") + 1
    with pytest.raises(error, match=re.escape(f"{path}: not UTF-8 text (byte {len(source.encode()) + 2}, "
                                              f"line {lines})")):
        load(path)


_FIT_LINES = TRAJECTORIES_DEFAULTS.read_text().split("\n")
PERIOD_LINE, HIP_LINE = _FIT_LINES.index("period_s = 1.1396") + 1, _FIT_LINES.index("[hip]") + 1


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("period_s = 1.1396", "period_s = 1e-9"),
     rf"line {PERIOD_LINE}: field 'period_s' = 1e-09 s is not a gait cycle: a stride lasts 0.3 to 3 s"),
    (lambda s: s.replace("period_s = 1.1396", "period_s = 1139.6"), "field 'period_s' = 1139.6 s is not a gait cycle"),
    (lambda s: s.replace("speed_m_s = 1.325", "speed_m_s = 1325"), "field 'speed_m_s' = 1325 m/s exceeds"),
    (lambda s: s.replace("[hip]\nC0 = ", "[hip]\nC0 = 10"),
     rf"line {HIP_LINE}: \[hip\]: the series reaches .* coefficients in degrees"),
    (lambda s: "hip = 3\n" + s.split("\n[hip]")[0], r"line 1: \[hip\] must be a table, got 3"),
    (lambda s: s.replace('source = "winter-normative-gait"', "source = 3"), "field 'source' must be a string"),
    (lambda s: s.replace("swing_ankle_bump_deg = 3.5", "swing_ankle_bump_deg = -3.5"),
     "field 'swing_ankle_bump_deg' must not be negative"),
])
def test_trajectories_refuse_what_is_not_a_gait(tmp_path, edit, message):
    path = tmp_path / "traj.toml"
    path.write_text(edit(TRAJECTORIES_DEFAULTS.read_text()))
    with pytest.raises(TrajectoryFileError, match=message) as info:
        load_trajectories(path)
    assert str(path) in str(info.value)


def test_settings_of_another_kind_are_refused_where_they_are_written(tmp_path):
    path = tmp_path / "walk.toml"
    path.write_text("[contact]\nnormal = 'volumetric'\n\n[joints]\nkp = 3\n")
    with pytest.raises(WalkSettingsError, match=re.escape(f"{path}, line 5: field 'joints.kp' must be a list, got 3")):
        load_walk_settings(path)
    path.write_text("[coulomb]\nmu_s = 0.9\nmu_d = -0.8\n")
    with pytest.raises(ContactSettingsError, match=re.escape(f"{path}, line 3: [coulomb]: field 'mu_d' must be positive")):
        load_settings(path)


# --- the foot recording reader --------------------------------------------------------------------

def _edit_rows(text, fn):
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if not line.startswith("#")) + 1
    return "\n".join(lines[:start] + [fn(i, line) for i, line in enumerate(lines[start:])]) + "\n"


def test_forces_in_kn_are_refused_naming_the_file_the_column_and_the_values(tmp_path):
    rec = _stance()
    path = tmp_path / "kn.csv"
    text = rec.write(tmp_path / "n.csv").read_text()
    names = text.splitlines()[4].split(",")
    fy, fx = names.index("grf_y_N"), names.index("grf_x_N")

    def to_kn(i, line):
        v = line.split(",")
        v[fy], v[fx] = (f"{float(v[k]) / 1000:.6g}" for k in (fy, fx))
        return ",".join(v)

    path.write_text(_edit_rows(text, to_kn))
    with pytest.raises(RecordingError, match=re.escape(str(path)) + r", line \d+: column 'grf_y_N' peaks at 0\.\d+ N "
                       r"\(lowest 0 N\), 0.001 body weights for 70 kg; a stance loads the foot with about one body "
                       r"weight \(687 N\) and at least 0.2: forces in kN\?"):
        read_recording(path)
    # declared, they are converted
    path.write_text(_edit_rows(text, to_kn).replace("grf_x_N", "grf_x_kN").replace("grf_y_N", "grf_y_kN"))
    back = read_recording(path)
    np.testing.assert_allclose(back.grf_y_N, rec.grf_y_N, atol=0.5)
    assert "column 'grf_y_kN' converted to 'grf_y_N' on load" in back.notes


def test_declared_units_are_converted_and_two_units_of_one_quantity_refused(tmp_path):
    rec = _stance()
    text = rec.write(tmp_path / "a.csv").read_text()
    names = text.splitlines()[4].split(",")
    t, x = names.index("time_s"), names.index("ankle_x_m")

    def scaled(i, line):
        v = line.split(",")
        v[t], v[x] = f"{1e3 * float(v[t]):.9g}", f"{1e3 * float(v[x]):.9g}"
        return ",".join(v)

    path = tmp_path / "mm.csv"
    path.write_text(_edit_rows(text, scaled))
    with pytest.raises(RecordingError, match=r"column 'time_s' spans 0 to 600: .* time in ms\?"):
        read_recording(path)
    path.write_text(_edit_rows(text, scaled).replace("time_s", "time_ms").replace("ankle_x_m", "ankle_x_mm"))
    back = read_recording(path)
    np.testing.assert_allclose(back.time_s, rec.time_s, rtol=1e-8)
    np.testing.assert_allclose(back.ankle_x_m, rec.ankle_x_m, rtol=1e-8, atol=1e-12)
    path.write_text(_edit_rows(text.replace("cop_x_m", "cop_x_m,cop_x_cm"), lambda i, line: line + ",1"))
    with pytest.raises(RecordingError, match="line 5: both 'cop_x_m' and 'cop_x_cm'"):
        read_recording(path)


def test_recording_header_given_twice_with_two_values_is_refused(tmp_path):
    path = tmp_path / "h.csv"
    path.write_text(_recording_text(tmp_path).replace("# side: right\n", "# side: right\n# body_mass_kg: 80\n"))
    with pytest.raises(RecordingError, match=re.escape(f"{path}, line 4: header 'body_mass_kg' given again ('80'; "
                                                       "line 2 says '70')")):
        read_recording(path)


def test_duplicated_recording_column_is_named(tmp_path):
    path = tmp_path / "dup.csv"
    path.write_text(_edit_rows(_recording_text(tmp_path).replace("grf_y_N", "grf_y_N,grf_y_N", 1),
                               lambda i, line: line + ",1"))
    with pytest.raises(RecordingError, match=re.escape(f"{path}, line 5: column(s) 'grf_y_N' appear more than once")):
        read_recording(path)


# --- the real-data loaders --------------------------------------------------------------------------

def _copy(tmp_path, folder):
    shutil.copytree(DATA / folder, tmp_path / folder)
    return tmp_path / folder


def _cut_mid_line(b: bytes) -> bytes:
    return b[: len(b) // 2 - 7]


def _cut_at_a_line(b: bytes) -> bytes:
    return b"".join(b.splitlines(True)[:60])


def _cut_inside_a_line(b: bytes) -> bytes:
    lines = b.splitlines(True)
    return b"".join(lines[:60]) + lines[60][:9] + b"\n"


@needs_data
@pytest.mark.parametrize("name", ["A1_raw_marker_coordinates.csv", "A2_filtered_marker_kinematics.csv",
                                  "A5_reaction_forces_moments.csv"])
@pytest.mark.parametrize("cut, message", [(_cut_mid_line, r"line \d+: the last line has no line end: is the file cut short\?"),
                                          (_cut_at_a_line, r"the frames end at 59; this table needs frames up to 106"),
                                          (_cut_inside_a_line, r"line 61: \d+ fields, the header row has \d+: is the file cut")])
def test_a_cut_copy_of_winter_appendix_a_is_refused(tmp_path, name, cut, message):
    from gaitsim.foot.datasets import load_winter_appendix_a

    path = _copy(tmp_path, "winter-appendix-a") / name
    path.write_bytes(cut(path.read_bytes()))
    with pytest.raises(RecordingError, match=re.escape(str(path)) + ".*" + message):
        load_winter_appendix_a(tmp_path)


@needs_data
def test_winter_appendix_a_with_a_repeated_column_or_a_word_for_a_number(tmp_path):
    from gaitsim.foot.datasets import load_winter_appendix_a

    path = _copy(tmp_path, "winter-appendix-a") / "A5_reaction_forces_moments.csv"
    text = path.read_text()
    path.write_text(text.replace("foot_ankle_Rx_N", "foot_ground_Ry_N", 1))
    with pytest.raises(RecordingError, match=r"line 1: column\(s\) 'foot_ground_Ry_N' appear more than once"):
        load_winter_appendix_a(tmp_path)
    lines = text.splitlines(True)
    lines[40] = lines[40].replace(",", ",x", 4)
    path.write_text("".join(lines))
    with pytest.raises(RecordingError, match=r"line 41: column '.*': 'x.*' is not a number"):
        load_winter_appendix_a(tmp_path)


@needs_data
@pytest.mark.parametrize("cut, message", [(lambda b: b"".join(b.splitlines(True)[:30]), "the gait cycle runs 0 to 46 %"),
                                          (_cut_mid_line, "the last line has no line end"),
                                          (lambda b: b[:3] + b[3:].replace(b"1.1396", b"1139.6"),
                                           "line 2: Gait cycle duration 1139.6 s lies outside 0.3-3 s")])
def test_a_cut_copy_of_winters_normal_gait_is_refused(tmp_path, cut, message):
    path = _copy(tmp_path, "winter-normative-gait") / "Winter_normal.csv"
    path.write_bytes(cut(path.read_bytes()))
    with pytest.raises(RecordingError, match=re.escape(str(path)) + ".*" + message):
        load_reference("winter-normative-gait", tmp_path)


@needs_data
def test_a_cut_copy_of_winters_joint_angles_is_refused(tmp_path):
    path = _copy(tmp_path, "winter-appendix-a") / "A4_joint_angular_kinematics.csv"
    path.write_bytes(b"".join(path.read_bytes().splitlines(True)[:50]))
    with pytest.raises(RecordingError, match="frames end at 49; this table needs frames up to 97"):
        load_reference("winter-appendix-a", tmp_path)


@needs_data
def test_the_other_loaders_name_a_file_that_is_not_utf8_or_is_cut(tmp_path):
    from gaitsim.foot.datasets import load_csu_treadmill, load_rajagopal_walk

    path = _copy(tmp_path, "csu-hmc-leg2d-treadmill-walk") / "rawdata.txt"
    data = path.read_bytes()
    path.write_bytes(data[:2000] + b"\xff" + data[2000:])
    with pytest.raises(RecordingError, match=re.escape(f"{path}: not UTF-8 text (byte 2000, line ")):
        load_csu_treadmill(tmp_path)
    path.write_bytes(_cut_mid_line(data))
    with pytest.raises(RecordingError, match=re.escape(str(path))):
        load_csu_treadmill(tmp_path)
    path = _copy(tmp_path, "opensim-rajagopal-walk-run") / "grf_walk.mot"
    path.write_text(path.read_text().replace("endheader", "end"))
    with pytest.raises(RecordingError, match="no 'endheader' line"):
        load_rajagopal_walk(tmp_path)


# --- property-based: anything in, the reader's error or a recording out -------------------------------

NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**30), 10**30),
                    st.sampled_from(["nan", "inf", "-inf", "1e400", "-1e400", str(HUGE), "", " ", "1_0", "0x10"]))


def _number_text(v) -> str:
    return v if isinstance(v, str) else repr(v)


@st.composite
def mutated_recording(draw, base: str) -> bytes:
    lines = base.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["delete", "duplicate", "swap", "number", "header", "field", "scale", "rename"]))
        i = draw(st.integers(0, len(lines) - 1))
        data_rows = [k for k, line in enumerate(lines) if line[:1].isdigit() or line[:1] == "-"]
        if kind == "delete" and len(lines) > 1:
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        elif kind == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "number" and "," in lines[i]:
            fields = lines[i].split(",")
            fields[draw(st.integers(0, len(fields) - 1))] = _number_text(draw(NUMBERS))
            lines[i] = ",".join(fields)
        elif kind == "header":
            key = draw(st.sampled_from(["body_mass_kg", "side", "ground_velocity_x_m_s", "subject", "note", "x"]))
            value = draw(st.one_of(NUMBERS.map(_number_text), st.text(max_size=8)))
            lines.insert(draw(st.integers(1, 5)), f"# {key}: {value}")
        elif kind == "scale" and data_rows:  # a whole column in other units, or flipped
            column, factor = draw(st.integers(0, 6)), draw(st.sampled_from([1e-3, 1e-2, 1e3, -1.0, 0.0, 1e300]))
            for k in data_rows:
                fields = lines[k].split(",")
                try:
                    fields[column] = repr(float(fields[column]) * factor)
                except (IndexError, ValueError):  # a row already mutated
                    pass
                lines[k] = ",".join(fields)
        elif kind == "rename":
            header = next((k for k, line in enumerate(lines) if line.startswith("time_s")), None)
            if header is not None:
                fields = lines[header].split(",")
                fields[draw(st.integers(0, len(fields) - 1))] = draw(st.one_of(
                    st.sampled_from(["grf_y_kN", "grf_x_kN", "time_ms", "ankle_x_mm", "ankle_y_cm", "foot_angle_deg",
                                     "cop_x_mm", "cop_x_m", "time_s", ""]), st.text(max_size=6)))
                lines[header] = ",".join(fields)
        elif kind == "field":
            fields = lines[i].split(",")
            fields.insert(draw(st.integers(0, len(fields))), draw(st.text(max_size=6)))
            lines[i] = ",".join(fields)
    data = ("\n".join(lines) + "\n").encode("utf-8", "surrogatepass")
    if draw(st.booleans()):
        at = draw(st.integers(0, len(data)))
        data = data[:at] + draw(st.binary(min_size=1, max_size=8)) + data[at:]
    if draw(st.booleans()):
        data = data[: draw(st.integers(0, len(data)))]
    return data


@pytest.fixture(scope="module")
def valid_recording(tmp_path_factory):
    return _stance().write(tmp_path_factory.mktemp("rec") / "good.csv")


@pytest.mark.fuzz
@given(data=st.data())
def test_fuzz_recording_reader_loads_or_names_the_problem(valid_recording, data):
    path = valid_recording.with_name("mutated.csv")
    path.write_bytes(data.draw(mutated_recording(valid_recording.read_text())))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy overflow or a warning is not an answer either
        try:
            rec = read_recording(path)
        except RecordingError as exc:
            assert str(path) in str(exc)
            return
    rec.validate()
    for name, values in rec.columns().items():
        assert values.dtype == float and len(values) == len(rec.time_s), name


KEYS = st.one_of(st.sampled_from(["parameters", "subject", "m_hat", "heel_r_radius", "body_mass_kg", "height_m",
                                  "impact", "k", "e", "coulomb", "mu_s", "mu_d", "bristle", "beta", "joints", "kp",
                                  "balance", "gain", "fall", "watch", "contact", "normal", "integration", "rtol",
                                  "hip", "C0", "A", "B", "period_s", "speed_m_s", "toe_off_phase", "source",
                                  "swing_ankle_bump_deg"]),
                 st.text(st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=6))
SCALARS = st.one_of(st.booleans(), st.integers(-(2**70), 2**70), st.just(HUGE), st.floats(),
                    st.text(st.characters(blacklist_categories=("Cs",)), max_size=6))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=6),
                                                       st.dictionaries(KEYS, inner, max_size=4)), max_leaves=12)


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k, ensure_ascii=False)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else "inf" if v > 0 else "-inf"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(map(_toml_value, v)) + "]"
    return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"


def _toml(doc: dict) -> str:
    top = [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    tables = [f"[{_toml_key(k)}]\n" + "".join(f"{_toml_key(f)} = {_toml_value(x)}\n" for f, x in v.items())
              for k, v in doc.items() if isinstance(v, dict)]
    return "\n".join(top + tables) + "\n"


def _defaults(reader):
    import tomllib

    if reader == "parameters":
        return {"subject": {"body_mass_kg": 70.0, "height_m": 1.75}, "parameters": {"m_hat": 50.0, "heel_r_radius": 0.02}}
    return tomllib.loads({"contact": CONTACT_DEFAULTS, "walk": WALK_DEFAULTS,
                          "trajectories": TRAJECTORIES_DEFAULTS}[reader].read_text())


@st.composite
def toml_document(draw, reader) -> str:
    """Mostly a reader's own document with a few fields changed, added or dropped; sometimes any."""
    if draw(st.integers(0, 4)) == 0:
        return _toml(draw(st.dictionaries(KEYS, VALUES, max_size=5)))
    doc = _defaults(reader)
    for _ in range(draw(st.integers(1, 4))):
        table = doc.get(draw(st.sampled_from(sorted(doc) or ["x"])))
        target = table if isinstance(table, dict) and draw(st.booleans()) else doc
        key = draw(st.one_of(st.sampled_from(sorted(target) or ["x"]), KEYS))
        if draw(st.integers(0, 5)) == 0:
            target.pop(key, None)
        else:
            target[key] = draw(VALUES)
    return _toml(doc)


@pytest.mark.fuzz
@given(data=st.data())
def test_fuzz_toml_readers_load_or_name_the_problem(metadata, tmp_path_factory, data):
    reader = data.draw(st.sampled_from(list(FIELD)))
    load, error = _readers(metadata)[reader]
    path = tmp_path_factory.getbasetemp() / f"fuzz_{reader}.toml"
    text = data.draw(toml_document(reader))
    path.write_bytes(text.encode("utf-8"))
    try:
        load(path)
    except error as exc:
        assert str(path) in str(exc), str(exc)


# --- found by a hostile probe after the first round ----------------------------------------------

def test_digit_separators_are_not_numbers_in_a_recording(tmp_path):
    text = _recording_text(tmp_path)
    bad = tmp_path / "sep.csv"
    bad.write_text(_edit_rows(text, lambda i, line: line.replace(line.split(",")[2], "1_0", 1) if i == 3 else line))
    with pytest.raises(RecordingError, match=r"sep.csv, line \d+: column 'ankle_y_m': '1_0' is not a number"):
        read_recording(bad)
    bad.write_text(text.replace("# body_mass_kg: 70", "# body_mass_kg: 7_0"))
    with pytest.raises(RecordingError, match="header 'body_mass_kg' must be a number"):
        read_recording(bad)


@pytest.mark.parametrize("header, says", [
    ("# ground_velocity_x_m_s: 1e5", "a treadmill belt runs at most 15 m/s"),
    ("# marker_noise_m: nan", "header 'marker_noise_m' must be finite"),
    ("# marker_noise_m: 3", "a marker's noise lies in"),
    ("# plate_origin_x_m: inf", "header 'plate_origin_x_m' must be finite"),
])
def test_lab_headers_are_finite_and_plausible(tmp_path, header, says):
    from gaitsim.foot.eiv import StanceData

    path = tmp_path / "lab.csv"
    path.write_text(_recording_text(tmp_path).replace("# side: right", f"# side: right\n{header}"))
    with pytest.raises(RecordingError, match=says):
        StanceData.from_recording(read_recording(path))


@pytest.mark.parametrize("n, scale, says", [
    (5, 1.0, "has 5 rows; a stance needs at least 10"),  # the fit's splines failed in scipy's words
    (30, 1e-6, "sampled every 2.07e-08 s"),  # scipy: "the problem is ill-posed"
])
def test_a_stance_too_short_or_sampled_too_fast_is_refused(tmp_path, n, scale, says):
    rec = _stance(n)
    rec.time_s = rec.time_s * scale
    with pytest.raises(RecordingError, match=says):
        read_recording(rec.write(tmp_path / "short.csv"))
