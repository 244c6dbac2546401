"""Heel pad: the port of Baines et al.'s heel-point method, the volumetric pad law, and its fit."""
import shutil

import numpy as np
import pytest

from gaitsim.foot import heelpad
from gaitsim._sim import volumetric_force
from gaitsim.core.datafolder import RecordingError, data_dir

ROOT = data_dir() / heelpad.DATASET
needs_data = pytest.mark.skipif(not ROOT.is_dir(), reason=f"{ROOT} absent (set GAITSIM_DATA)")


def test_volumetric_force_is_the_documented_law():
    R, k_v, a = 0.04, 2e7, 0.8
    d = np.array([-0.002, 0.0, 0.003, 0.010, 0.010, 0.012])
    rate = np.array([0.5, 0.5, 0.4, 0.0, -2.0, 0.3])
    volume = np.pi * np.clip(d, 0, None) ** 2 * (3 * R - d) / 3
    expected = np.maximum(0.0, k_v * volume * (1 + a * rate))
    np.testing.assert_allclose(volumetric_force(R, d, rate, k_v, a), expected, rtol=1e-14, atol=0)
    assert volumetric_force(R, d, rate, k_v, a)[4] == 0.0  # separating fast enough: never tensile
    with pytest.raises(ValueError, match="depth has 6 samples but rate has 2"):
        volumetric_force(R, d, rate[:2], k_v, a)


def test_tibia_frame_transforms_are_inverse():
    rng = np.random.default_rng(3)
    n = 50
    p1 = rng.normal(0, 0.3, (n, 3))
    p1[:, 2] = np.abs(p1[:, 2]) + 0.1
    psi, phi = rng.uniform(-0.4, 0.4, n), rng.uniform(-0.4, 0.4, n)
    cop_x, cop_y = rng.normal(0, 0.1, n), rng.normal(0, 0.1, n)
    local = heelpad._to_tibia(p1, psi, phi, cop_x, cop_y)
    for i in range(n):
        back = heelpad._from_tibia(p1[i:i + 1], psi[i:i + 1], phi[i:i + 1], local[i])[0]
        np.testing.assert_allclose(back, [cop_x[i], cop_y[i], 0.0], atol=1e-14)


def _synthetic_strike(trial, speed, depth_m, duration_s, truth):
    """A made-up heel strike (synthetic, not a measurement): smooth compression, the law's force."""
    t = np.linspace(0.0, duration_s, 150)
    d = depth_m * (1 - np.cos(np.pi * t / duration_s)) / 2
    rate = depth_m * np.pi / duration_s * np.sin(np.pi * t / duration_s) / 2
    return heelpad.HeelStrike(trial, speed, t, truth.force(d, rate), d, rate, impact_peak_index=75,
                              max_compression_index=len(t) - 1, heel_point_tibia_m=np.zeros(3))


def test_fit_recovers_a_known_pad_off_the_grid():
    truth = heelpad.PadParameters(k_v=2.7e7, a=0.63, radius=0.047)  # between grid points
    strikes = [_synthetic_strike(1, "normal", 0.012, 0.040, truth),
               _synthetic_strike(2, "slow", 0.009, 0.030, truth)]
    res = heelpad.fit(strikes, body_weight_n=600.0)
    assert res.grid_points == 41 * 21 * 19
    assert res.grid_best != truth
    for name in ("k_v", "a", "radius"):
        assert getattr(res.params, name) == pytest.approx(getattr(truth, name), rel=1e-3), name
    assert max(r["rmse_pct_bw"] for r in res.rows) < 1e-3
    assert res.heldout["rmse_pct_bw"] < 1e-3
    assert res.at_bounds() == []


def test_loop_energy_against_hand_computation():
    elastic = heelpad.PadParameters(k_v=3e7, a=0.0, radius=0.04)
    strike = _synthetic_strike(1, "normal", 0.010, 0.04, elastic)
    e = heelpad.loop_energy(elastic, strike)
    # elastic: work in = integral k_v V dd = k_v pi (R d^3 - d^4/4)/3, all of it returned
    d, R = 0.010, 0.04
    assert e["simulated_work_in_J"] == pytest.approx(3e7 * np.pi * (R * d ** 3 - d ** 4 / 4) / 3, rel=1e-4)
    assert e["recorded_work_J"] == pytest.approx(e["simulated_work_in_J"], rel=1e-12)
    assert abs(e["simulated_loss_pct"]) < 1e-9
    damped = heelpad.loop_energy(heelpad.PadParameters(3e7, 1.0, 0.04), strike)
    assert 0.0 < damped["simulated_loss_pct"] < 100.0


@needs_data
def test_calibration_and_loads_match_the_provenance():
    cal = heelpad.calibrate(ROOT)
    assert cal.gain_z_n_per_v == pytest.approx(133.36, abs=0.01)  # PROVENANCE.md: 133.36 N/V (trial 2)
    assert cal.body_weight_n == pytest.approx(635.0, abs=1.0)      # PROVENANCE.md: about 635 N
    peaks = {7: 690.0, 8: 693.0, 12: 731.0, 13: 869.0}             # PROVENANCE.md, derived there
    for trial, peak in peaks.items():
        cells, notes, _ = heelpad.vertical_load_cells(ROOT, trial, cal)
        assert cells.sum(axis=1).max() == pytest.approx(peak, abs=1.5), trial
        assert notes == []


@needs_data
def test_heel_strikes_are_physically_plausible():
    cal, strikes = heelpad.load_heel_strikes(ROOT)
    assert [h.trial for h in strikes] == [7, 8, 12, 13]
    for h in strikes:
        # the heel point sits about a tibia-marker height below the lower marker
        assert -0.25 < h.heel_point_tibia_m[2] < -0.15
        assert 0.0 < h.impact_peak_index < h.max_compression_index
        d_max = h.compression_m[h.max_compression_index]
        assert 0.005 < d_max < 0.020  # a heel pad is about 16 mm thick (DESIGN.md section 4)
        assert abs(h.compression_m[0]) < 5e-4  # measured from touchdown
        assert np.all(np.diff(h.time_s) > 0)


def _copy_trials(tmp_path, trials=(2, 4, 7)):
    for n in trials:
        for kind in ("forceplate_raw", "optotrak_markers_mm"):
            shutil.copy(ROOT / f"S02_TN{n:06d}_{kind}.csv", tmp_path)
    return tmp_path


@needs_data
def test_missing_plate_column_names_file_and_column(tmp_path):
    root = _copy_trials(tmp_path)
    path = root / "S02_TN000007_forceplate_raw.csv"
    lines = path.read_text().splitlines()
    path.write_text("\n".join(line.rsplit(",", 2)[0] for line in lines[:200]) + "\n")  # drop ch8, ch9
    cal = heelpad.calibrate(root)
    with pytest.raises(RecordingError, match=r"S02_TN000007_forceplate_raw\.csv: missing column\(s\) ch8_z4_V"):
        heelpad.heel_strike(7, cal, root)


@needs_data
def test_markers_in_metres_are_refused(tmp_path):
    root = _copy_trials(tmp_path)
    path = root / "S02_TN000007_optotrak_markers_mm.csv"
    lines = path.read_text().splitlines()
    rows = [lines[0]] + [",".join([c.split(",")[0]] + [f"{float(v) / 1000:.6f}" if v else "" for v in c.split(",")[1:]])
                         for c in lines[1:]]
    path.write_text("\n".join(rows) + "\n")
    cal = heelpad.calibrate(root)
    with pytest.raises(RecordingError, match=r"optotrak_markers_mm\.csv: column m1_z_mm: .*millimetres"):
        heelpad.heel_strike(7, cal, root)


@needs_data
def test_non_numeric_cell_names_line_and_column(tmp_path):
    root = _copy_trials(tmp_path)
    path = root / "S02_TN000007_forceplate_raw.csv"
    lines = path.read_text().splitlines()
    cells = lines[10].split(",")
    cells[5] = "1.2.3"
    lines[10] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordingError, match=r"line 11, column ch5_z1_V: not a number"):
        heelpad.read_plate(root, 7)


def test_a_heel_strike_file_that_is_not_utf8_text_or_csv_is_named(tmp_path):
    from gaitsim.foot.heelpad import _read_columns

    path = tmp_path / "plate.csv"
    path.write_bytes(b"time,z\n0,\xff\xfe\n")
    with pytest.raises(RecordingError, match=r"plate.csv: not a text file in UTF-8"):
        _read_columns(path, ("time", "z"))
    path.write_bytes(b"time,z\n0,1\x00\n")
    with pytest.raises(RecordingError, match=r"plate.csv: (not a readable CSV file|line 2, column z)"):
        _read_columns(path, ("time", "z"))
    path.write_text("\ufefftime,z\n0,1\n")  # a byte-order mark is fine
    assert _read_columns(path, ("time", "z"))["z"].tolist() == [1.0]
