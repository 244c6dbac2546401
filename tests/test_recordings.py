"""Foot recordings: the format, its validation, and the loaders of ../shared/data."""
import numpy as np
import pytest

from gaitsim.core.datafolder import RecordingError, data_dir
from gaitsim.foot.recording import FORMAT_LINE, FootRecording, read_recording
from gaitsim.foot.datasets import SWING_MARGIN_S

DATA = data_dir()
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"recordings folder {DATA} absent (set GAITSIM_DATA)")


def _synthetic(n=50):
    """A made-up stance (synthetic, not a measurement): half a sine of vertical force."""
    t = np.linspace(0, 0.6, n)
    return FootRecording("synthetic", 70.0, "right", "synthetic test stance", t, 0.1 * t, 0.08 + 0 * t,
                         np.linspace(0.3, -0.9, n), -50 * np.sin(2 * np.pi * t / 0.6), 700 * np.sin(np.pi * t / 0.6),
                         np.linspace(-0.05, 0.15, n))


def test_round_trip(tmp_path):
    rec = _synthetic()
    rec.write(tmp_path / "a.csv")
    back = read_recording(tmp_path / "a.csv")
    assert back.body_mass_kg == 70.0 and back.side == "right" and back.source == "synthetic test stance"
    for k, v in rec.columns().items():
        np.testing.assert_allclose(getattr(back, k), v, rtol=1e-8)


def _write(tmp_path, header_lines, columns, rows):
    path = tmp_path / "bad.csv"
    text = "\n".join(header_lines + [",".join(columns)] + [",".join(map(str, r)) for r in rows]) + "\n"
    path.write_text(text)
    return path


GOOD_HEADER = [FORMAT_LINE, "# body_mass_kg: 70", "# side: right", "# source: synthetic"]
COLUMNS = ["time_s", "ankle_x_m", "ankle_y_m", "foot_angle_rad", "grf_x_N", "grf_y_N", "cop_x_m", "marker_extra"]


def _rows(changes=None):
    rows = [[0.01 * i, 0.1, 0.08, 0.1, -10.0, 600.0, 0.05, 7.0] for i in range(10)]
    for (r, c), v in (changes or {}).items():
        rows[r][COLUMNS.index(c)] = v
    return rows


# Data row r (0-based) of a file written by _write with GOOD_HEADER stands at line r + 6.
@pytest.mark.parametrize("header, columns, rows, message", [
    (GOOD_HEADER, [c for c in COLUMNS if c != "grf_y_N"], [r[:5] + r[6:] for r in _rows()], "missing column 'grf_y_N'"),
    (GOOD_HEADER, COLUMNS, _rows({(4, "time_s"): 0.01}), "line 10: column 'time_s' must increase, but goes from 0.03 to 0.01"),
    (GOOD_HEADER, COLUMNS, _rows({(3, "ankle_y_m"): "nan"}), "line 9: column 'ankle_y_m' is blank, NaN or infinite"),
    (GOOD_HEADER, COLUMNS, _rows({(3, "ankle_y_m"): ""}), "line 9: column 'ankle_y_m' is blank"),
    (GOOD_HEADER, COLUMNS, _rows({(3, "grf_y_N"): 600000.0}), "column 'grf_y_N' peaks at 6e\\+05 N"),
    (GOOD_HEADER, COLUMNS, [r[:1] + [10.0 * (r[0] * 100 + 1), 8.0] + r[3:] for r in _rows()], "column 'ankle_x_m' .* cm or mm"),
    (GOOD_HEADER, COLUMNS, _rows({(2, "foot_angle_rad"): 25.0}), "column 'foot_angle_rad' exceeds pi: degrees"),
    (GOOD_HEADER, COLUMNS, _rows({(2, "grf_x_N"): "ten"}), "line 8: column 'grf_x_N': 'ten' is not a number"),
    (GOOD_HEADER, COLUMNS, _rows({(2, "cop_x_m"): ""}), "line 8: column 'cop_x_m' is blank or not finite under load"),
    (GOOD_HEADER, COLUMNS[:-1] + ["cop_x_m"], _rows(), "line 5: column\\(s\\) 'cop_x_m' appear more than once"),
    (GOOD_HEADER, COLUMNS, [r + [1.0] for r in _rows()], "line 6: 9 fields, the header row has 8"),
    (GOOD_HEADER[:1] + ["# side: right"], COLUMNS, _rows(), "missing header line '# body_mass_kg"),
    (["# some other csv"] + GOOD_HEADER[1:], COLUMNS, _rows(), "line 1: the first line must be"),
    (GOOD_HEADER[:1] + ["# body_mass_kg: 7000", "# side: right"], COLUMNS, _rows(), "not a plausible body mass"),
])
def test_malformed_recordings_name_the_file_the_line_and_the_column(tmp_path, header, columns, rows, message):
    path = _write(tmp_path, header, columns, rows)
    with pytest.raises(RecordingError, match=message) as info:
        read_recording(path)
    assert str(path) in str(info.value)


def test_blank_cop_is_accepted_where_the_vertical_force_cannot_define_it(tmp_path):
    # Synthetic rows: light load (under 0.2 body weights of 70 kg, 137 N) at both ends of the stance.
    rows = _rows({(0, "grf_y_N"): 30.0, (0, "cop_x_m"): "", (9, "grf_y_N"): 100.0, (9, "cop_x_m"): ""})
    rec = read_recording(_write(tmp_path, GOOD_HEADER, COLUMNS, rows))
    assert np.isnan(rec.cop_x_m[[0, 9]]).all() and np.isfinite(rec.cop_x_m[1:9]).all()
    back = read_recording(rec.write(tmp_path / "again.csv"))  # written blank again, read the same
    np.testing.assert_array_equal(np.isnan(back.cop_x_m), np.isnan(rec.cop_x_m))


def test_a_file_with_a_bom_and_a_binary_file(tmp_path):
    path = _write(tmp_path, GOOD_HEADER, COLUMNS, _rows())
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert read_recording(path).body_mass_kg == 70.0
    path.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe")
    with pytest.raises(RecordingError, match="bad.csv: not UTF-8 text"):
        read_recording(path)


def test_subject_header_groups_stances_and_folders_expand(tmp_path):
    from gaitsim.foot.recording import by_subject, read_recordings

    for name, subject in (("a", "S01"), ("b", "S01"), ("c", "")):
        header = GOOD_HEADER + ([f"# subject: {subject}"] if subject else [])
        _write(tmp_path, header, COLUMNS, _rows()).rename(tmp_path / f"{name}.csv")
    (tmp_path / "notes.txt").write_text("not a recording")
    recs = read_recordings([tmp_path])
    assert [r.name for r in recs] == ["a", "b", "c"]
    groups = by_subject(recs)
    assert list(groups) == ["S01", "c"] and [r.name for r in groups["S01"]] == ["a", "b"]
    assert read_recording(recs[0].write(tmp_path / "out.csv")).subject == "S01"
    with pytest.raises(RecordingError, match="no such file or folder"):
        read_recordings([tmp_path / "missing"])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(RecordingError, match="empty: folder holds no recordings"):
        read_recordings([empty])


@needs_data
def test_winter_appendix_a_stance():
    from gaitsim.foot.datasets import load_winter_appendix_a

    (rec,) = load_winter_appendix_a()
    swing = int(round(SWING_MARGIN_S * 69.9))
    assert len(rec.time_s) == 42 + 2 * swing and rec.body_mass_kg == 56.7  # frames 28-69 and swing either side
    assert np.all(rec.grf_y_N[:swing] == 0) and np.all(rec.grf_y_N[-swing:] == 0)
    assert np.isnan(rec.cop_x_m[:swing]).all()  # blank where no load defines it
    assert rec.grf_y_N.max() == pytest.approx(612.1)  # PROVENANCE.md: peak vertical GRF in A5
    assert 1.2 < np.nanmin(rec.cop_x_m) < np.nanmax(rec.cop_x_m) < 1.5  # heel to toe, forward
    # toe up at heel strike, heel up at push-off
    assert rec.foot_angle_rad[swing] > 0.2 and rec.foot_angle_rad[-swing - 1] < -0.5


@needs_data
def test_csu_treadmill_stances_and_gap_report():
    from gaitsim.foot.datasets import load_csu_treadmill

    with pytest.warns(UserWarning, match="gap of 4 samples: stance skipped"):
        assert len(load_csu_treadmill(max_gap=3)) == 1
    recs = load_csu_treadmill()  # gaps up to 5 samples filled: both complete stances
    assert len(recs) == 2 and any("filled linearly" in n for n in recs[0].notes)
    rec = recs[1]
    stance = rec.grf_y_N > 50.0
    assert 0.6 < np.ptp(rec.time_s[stance]) < 0.8 and rec.body_mass_kg == 67.2
    assert rec.duration_s == pytest.approx(np.ptp(rec.time_s[stance]) + 2 * SWING_MARGIN_S, abs=0.015)
    assert rec.ankle_x_m[-1] < rec.ankle_x_m[0]  # on a treadmill the stance foot travels backwards
    cop = rec.cop_x_m[stance]
    assert np.isnan(rec.cop_x_m[~stance]).all() and np.all(np.diff(cop[5:-5]) < 0.02)  # heel to toe with the foot
    assert -1.05 < rec.ground_velocity_x_m_s < -0.95  # PROVENANCE.md: heel speed in mid-stance 0.95-1.0 m/s


@needs_data
def test_export_writes_readable_files(tmp_path):
    from gaitsim.foot.datasets import export_all

    paths = export_all(tmp_path)
    assert len(paths) >= 8
    for p in paths:
        rec = read_recording(p)
        if "csu" in p.name or "rajagopal" in p.name or "winter" in p.name:
            # the malleolus marker rides along as extra columns beside the foot-fixed ankle
            gap = np.hypot(rec.extra["ankle_marker_x_m"] - rec.ankle_x_m, rec.extra["ankle_marker_y_m"] - rec.ankle_y_m)
            assert 0.0 < np.median(gap) < 0.03, p.name


@needs_data
def test_rajagopal_walk_stances_of_both_feet():
    from gaitsim.foot.datasets import load_rajagopal_walk

    recs = load_rajagopal_walk()
    assert [r.side for r in recs] == ["right", "right", "left"]  # PROVENANCE.md: two right, one left contact
    for r in recs:
        stance = r.grf_y_N > 20.0
        assert 0.7 < np.ptp(r.time_s[stance]) < 0.8 and 60 < r.body_mass_kg < 100
        assert r.time_s[stance][0] - r.time_s[0] >= SWING_MARGIN_S - 0.011  # swing kept before the strike
        assert r.ankle_x_m[-1] - r.ankle_x_m[0] > 0.1  # overground: the ankle rolls forward over the foot
        cop = r.cop_x_m[stance]
        assert cop[-1] > cop[0]  # heel to toe
        assert 1.0 < r.grf_y_N.max() / (9.81 * r.body_mass_kg) < 1.3


@needs_data
def test_gait2354_walk_stances_with_a_functional_ankle():
    from gaitsim.foot.datasets import load_gait2354_walk

    recs = load_gait2354_walk()
    assert [r.side for r in recs] == ["right", "left"]  # the only complete stances in the 2.5 s
    for r in recs:
        assert 0.7 < np.ptp(r.time_s[r.grf_y_N > 20.0]) < 0.85 and 60 < r.body_mass_kg < 90
        assert -1.2 < r.ground_velocity_x_m_s < -1.0  # PROVENANCE.md: belt about 1.1 m/s
        assert r.ankle_x_m[-1] < r.ankle_x_m[0]  # treadmill: the stance foot travels backwards
        assert 0.06 < np.median(r.ankle_y_m) < 0.14  # an ankle joint height, not a marker's
        assert 1.0 < r.grf_y_N.max() / (9.81 * r.body_mass_kg) < 1.3
        assert any("SCoRE" in n for n in r.notes)


def _cluster(points, angle, origin):
    c, s = np.cos(angle), np.sin(angle)
    return np.einsum("nij,kj->nki", np.array([[c, -s], [s, c]]).transpose(2, 0, 1), points) + origin[:, None, :]


def test_functional_joint_centre_recovers_a_hinge():
    """Synthetic: a shank and a foot marker cluster hinged at a known point (not a measurement)."""
    from gaitsim.foot.datasets import functional_joint_centre

    rng = np.random.default_rng(5)
    n = 120
    t = np.linspace(0, 2 * np.pi, n)
    hinge = np.stack([0.3 * t, 0.08 + 0.02 * np.sin(t)], axis=1)  # the joint centre's true track
    shank_angle, foot_angle = 0.4 * np.sin(t), 0.4 * np.sin(t) - 0.35 * np.sin(2 * t + 0.3)
    shank = _cluster(np.array([[0.02, 0.30], [0.06, 0.22], [-0.03, 0.18]]), shank_angle, hinge)
    foot = _cluster(np.array([[-0.06, -0.01], [0.08, 0.0], [0.18, -0.05]]), foot_angle, hinge)
    track, residual = functional_joint_centre(shank, foot)
    np.testing.assert_allclose(track, hinge, atol=1e-10)
    assert residual < 1e-10
    noisy, residual = functional_joint_centre(shank + rng.normal(0, 0.002, shank.shape),
                                              foot + rng.normal(0, 0.002, foot.shape))
    assert np.sqrt(np.mean(np.sum((noisy - hinge) ** 2, axis=1))) < 0.01 and 0.001 < residual < 0.01


def test_foot_fixed_point_moves_with_the_foot():
    from gaitsim.foot.datasets import foot_fixed_point, foot_local

    angle = np.linspace(0.3, -0.9, 30)
    heel = np.stack([np.linspace(0, 0.1, 30), 0.05 + 0.1 * np.maximum(0, -angle)], axis=1)
    meta = heel + 0.18 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    ankle = foot_fixed_point(heel, meta, np.array([0.05, 0.04]))
    np.testing.assert_allclose(np.linalg.norm(ankle - heel, axis=1), np.hypot(0.05, 0.04), rtol=1e-12)
    np.testing.assert_allclose(foot_local(ankle, heel, meta), [0.05, 0.04], atol=1e-14)


def test_cop_regions_of_a_synthetic_roll_over():
    """Synthetic: the COP moves steadily from 3 cm behind to 20 cm ahead of a still, flat ankle."""
    from gaitsim.foot.regions import cop_regions

    n = 2301
    t = np.linspace(0, 0.7, n)
    rec = FootRecording("roll", 70.0, "right", "synthetic", t, 0 * t, 0.08 + 0 * t, 0 * t, 0 * t, 700 + 0 * t,
                        np.linspace(-0.03, 0.20, n))
    shares = cop_regions(rec)
    expected = {"heel": 5 / 23, "mid-foot": 8 / 23, "metatarsal": 6 / 23, "toe": 4 / 23}
    for k, v in expected.items():
        assert shares[k] == pytest.approx(v, abs=2e-3), k
    assert sum(shares.values()) == pytest.approx(1.0)
