"""The errors-in-variables foot fit (gaitsim.foot.eiv) on SYNTHETIC stances (gaitsim.foot.synth):
the truth is the base class (foot_rigid2, volumetric, Coulomb) driven by a real ankle path from
../shared/data/csu-hmc-leg2d-treadmill-walk, recorded through a simulated lab."""
import json

import numpy as np
import pytest
from scipy.stats import chi2

from gaitsim.core.datafolder import RecordingError, data_dir
from gaitsim.foot import eiv
from gaitsim.foot.chain import MeasurementChain
from gaitsim.foot.recording import FootRecording, read_recording

needs_data = pytest.mark.skipif(not data_dir().is_dir(), reason=f"recordings folder {data_dir()} absent (set GAITSIM_DATA)")


@pytest.fixture(scope="module")
def null_case():
    from gaitsim.foot import synth

    return synth.null_case("csu1", 0)


@needs_data
def test_the_fit_finds_the_truth_of_a_null_case(null_case):
    rec, truth = null_case
    true = truth["physics"]
    assert rec.source.startswith("SYNTHETIC")
    # The problem: the true physics driven by the recorded (noisy, filtered) path misses by far.
    m = eiv.StanceModel(eiv.StanceData.from_recording(rec), eiv.EIVOptions())
    fx, fy, *_ = m.predict(true, m.start(truth["offsets_N"]))  # the recorded path as it is
    assert 100 * np.sqrt(np.mean((fy - rec.grf_y_N) ** 2)) / m.d.weight_n > 5.0
    res = eiv.fit_stances([rec])
    row, ph = res.stances[0], res.physics
    assert res.converged
    assert row["normal_rmse_pct_bw"] <= 1.5 * truth["normal_noise_rms_pct_bw"]
    assert row["friction_rmse_pct_bw"] <= 1.5 * truth["friction_noise_rms_pct_bw"]
    for fitted, real in ((ph.heel, true.heel), (ph.meta, true.meta)):
        assert np.hypot(fitted[0] - real[0], fitted[1] - real[1]) <= 5e-3
    # The fit against the truth itself, its corrections refitted with the true physics held: the
    # fit is no worse, and the truth lies inside the fit's 99.9 % likelihood-ratio region (both
    # within half the chi-square quantile of the free physics, 12.2). A fit left in a valley fails
    # the first (measured: unpolished, the fit stopped at cost 134; the truth's is 110).
    at_truth = eiv.staged_fit([m], true, eiv.EIVOptions(), hold_physics=True)
    allowance = 0.5 * chi2.ppf(0.999, len(res.physics.names) - len(eiv.EIVOptions().fixed))
    assert res.cost <= at_truth.cost + allowance
    assert at_truth.cost - res.cost <= allowance
    # The heel's peak compression is well determined; the metatarsal's not always. synth makes one
    # of two truths of csu1, by the machine's BLAS (synth.make_truth); on one, the converged fit
    # started from the truth itself ends 1.55 mm from its 5.26 mm (log k_meta 0.48 below) at a
    # cost 5.4 below the truth's. So no millimetre claim is made for it here.
    assert abs(row["peak_heel_compression_mm"] - truth["peak_heel_compression_mm"]) <= 1.0
    assert row["correction_rms_mm"] < 2.0 and not res.at_bounds
    # This stance sticks: mu is only bounded, and the fit must say so rather than claim a value.
    assert not res.mu_identified and res.mu_lower_bound <= true.mu


@needs_data
def test_the_hand_built_jacobian_agrees_with_finite_differences(null_case):
    rec, truth = null_case
    m = eiv.StanceModel(eiv.StanceData.from_recording(rec), eiv.EIVOptions())
    ph = truth["physics"]
    system = eiv.contact_system(ph)
    rng = np.random.default_rng(3)
    local = np.concatenate([m.offset0, [0.01], rng.normal(0, 2e-4, 3 * m.K)])  # belt error 1 cm/s
    jac = m.force_jacobian(ph, local, system)
    r0 = m.force_residual(ph, local, system)
    for col in [0, 1, 2, *rng.choice(np.arange(eiv.HEAD, m.n_unknown), 12, replace=False)]:
        h = 1e-7 if col >= 2 else 1e-3
        step = local.copy()
        step[col] += h
        fd = (m.force_residual(ph, step, system) - r0) / h
        # a column of a spline that sits in swing is zero up to rounding: judge it against the Jacobian's size
        scale = max(np.abs(fd).max(), 1e-6 * np.abs(jac).max())
        assert np.abs(jac[:, col] - fd).max() <= 2e-2 * scale, col


@needs_data
def test_fit_foot_estimates_kinematics_on_a_folder_and_prints_json(null_case, tmp_path, capsys):
    from gaitsim.cli import main

    rec, _ = null_case
    folder = tmp_path / "stances"
    folder.mkdir()
    rec.write(folder / "stance.csv")
    assert main(["fit-foot", str(folder), "--json", "--out", str(tmp_path / "out")]) == 0
    (report,) = json.loads(capsys.readouterr().out)
    assert report["kinematics"] == "estimated" and report["stances"] == ["stance"]
    assert report["normal_rmse_pct_bw"] < 1.0 and report["params_at_bounds"] == []
    assert any("mu not identified" in n for n in report["notes"])
    assert (tmp_path / "out" / "fit_foot_rigid2_stance_estimated.png").exists()


def test_the_lab_chain_travels_in_the_header(tmp_path):
    chain = MeasurementChain(marker_rate_hz=150.0, marker_cutoff_hz=7.5, plate_rate_hz=1000.0, force_cutoff_hz=40.0)
    n = 40
    t = np.linspace(0, 0.6, n)  # a made-up stance (synthetic, not a measurement)
    meta = chain.header()
    rec = FootRecording("chain", 70.0, "right", "synthetic", t, 0.1 * t, 0.08 + 0 * t, 0 * t, 0 * t,
                        700 * np.sin(np.pi * t / 0.6) + 1, meta=meta)
    back = read_recording(rec.write(tmp_path / "chain.csv"))
    assert MeasurementChain.from_recording(back) == chain
    back.meta.pop("plate_filter_hz")
    with pytest.raises(RecordingError, match="stated only in part: header\\(s\\) plate_filter_hz missing"):
        MeasurementChain.from_recording(back)
    back.meta.update(plate_filter_hz="600")
    with pytest.raises(RecordingError, match="force_cutoff_hz = 600.0 must lie between 0 and half of plate_rate_hz"):
        MeasurementChain.from_recording(back)


def test_the_chain_filters_like_a_lab():
    chain = MeasurementChain(marker_rate_hz=100.0, marker_cutoff_hz=6.0)
    t = np.arange(0, 2, 0.01)
    slow, fast = np.sin(2 * np.pi * 1.0 * t), np.sin(2 * np.pi * 25.0 * t)
    out = chain.filter_markers(np.column_stack([slow, fast]))
    assert np.abs(out[50:-50, 0] - slow[50:-50]).max() < 0.01  # 1 Hz passes
    assert np.abs(out[50:-50, 1]).max() < 0.01  # 25 Hz is gone
    assert 0.2 < chain.filtered_noise_std(1.0) < 0.5  # about sqrt(2 * 6 / 100) of white noise survives


@needs_data
def test_validate_foot_holds_out_stances_of_a_subject_from_a_folder(null_case, tmp_path, capsys):
    """Two synthetic stances of one truth (csu1 path), two labs, one '# subject:' header: the
    physics of one carried over to the other, two ways."""
    from gaitsim.cli import main
    from gaitsim.foot import synth

    first, first_truth = null_case
    second, second_truth = synth.null_case("csu1", 1)
    for rec in (first, second):
        rec.subject = "synthetic-subject"
        rec.write(tmp_path / f"{rec.name}.csv")
    (tmp_path / "README.txt").write_text("not a recording")  # a folder may hold other files
    assert main(["validate-foot", str(tmp_path), "--json", "--models", "foot_rigid2"]) == 0
    (row,) = json.loads(capsys.readouterr().out)["rows"]
    assert row["subject"] == "synthetic-subject" and row["folds"] == 2 and row["kinematics"] == "estimated"
    for key in ("heldout_normal_rmse_pct_bw", "heldout_friction_rmse_pct_bw", "heldout_cop_rmse_cm", "correction_rms_mm",
                "predicted_friction_rmse_pct_bw", "predicted_cop_rmse_cm", "peak_heel_compression_mm",
                "peak_meta_compression_mm", "params_at_bounds"):
        assert key in row, key
    # the same truth seen by two labs: held out at the noise level, with sub-millimetre corrections
    assert row["heldout_normal_rmse_pct_bw"] < 0.5 and row["heldout_cop_rmse_cm"] < 0.5
    # and no parameter at a bound but where the truth itself lies on one (on some machines the
    # truth's own fit pins its heel x to the bound: synth.make_truth)
    assert row["correction_rms_mm"] < 1.5
    truth_at_bounds = {n for t in (first_truth, second_truth) for n in eiv.near_bounds(t["physics"], eiv.PHYSICS_NAMES)}
    assert set(row["params_at_bounds"]) <= truth_at_bounds


@needs_data
def test_the_toe_models_jacobian_agrees_with_finite_differences(null_case):
    """foot_toe's fourth channel (the toe angle) and the MTP joint's balance rows, by the same
    per-sample chain rule as the hindfoot's."""
    rec, truth = null_case
    m = eiv.StanceModel(eiv.StanceData.from_recording(rec), eiv.EIVOptions(model="foot_toe"))
    ph = truth["physics"].with_toes(5e8, 10.0)
    system = eiv.contact_system(ph)
    rng = np.random.default_rng(5)
    local = eiv.toe_init(m, ph, np.concatenate([m.offset0, [0.0], rng.normal(0, 2e-4, 4 * m.K)]))
    theta = m.toe_angle(local)
    assert theta.max() > 0.3  # the toe bends up under load in push-off
    jac = m.force_jacobian(ph, local, system)
    r0 = m.force_residual(ph, local, system)
    toe_cols = np.arange(eiv.HEAD + 3 * m.K, m.n_unknown)
    for col in [*rng.choice(np.arange(eiv.HEAD, eiv.HEAD + 3 * m.K), 6, replace=False), *rng.choice(toe_cols, 8, replace=False)]:
        step = local.copy()
        step[col] += 1e-7
        fd = (m.force_residual(ph, step, system) - r0) / 1e-7
        scale = max(np.abs(fd).max(), 1e-6 * np.abs(jac).max())
        assert np.abs(jac[:, col] - fd).max() <= 2e-2 * scale, col


@needs_data
def test_foot_toe_fits_at_least_as_well_as_the_rigid_foot_it_contains(null_case):
    """The truth is a rigid foot: the toe model, started from the rigid foot's fit, must not do worse,
    must say it started there, and must stop on convergence."""
    rec, truth = null_case
    opt = eiv.EIVOptions(model="foot_toe", mtp_stiffness_grid=(0.01, 10.0))
    res = eiv.fit_stances([rec], opt)
    assert res.physics.toes and res.rigid is not None and not res.rigid.physics.toes
    assert res.cost <= res.rigid.cost * 1.001
    assert res.stances[0]["normal_rmse_pct_bw"] <= res.rigid.stances[0]["normal_rmse_pct_bw"] * 1.05
    assert "ftol" in res.message or "xtol" in res.message or "gtol" in res.message, res.message
    assert res.stances[0]["toe_balance_rms_N_m"] < 0.2


@needs_data
def test_a_wrong_belt_speed_is_found_as_a_drift(null_case):
    """The null stance as a treadmill file whose stated belt speed is 4 cm/s off: the path and the
    COP, moved into the belt's frame with it, drift alike; the fit estimates the error."""
    import copy

    rec, truth = null_case
    belt = copy.deepcopy(rec)
    belt.ground_velocity_x_m_s = 0.04  # the lab's frame is the ground's here: all of it is error
    res = eiv.fit_stances([belt])
    row = res.stances[0]
    assert row["belt_velocity_error_m_s"] == pytest.approx(0.04, abs=0.01)
    assert row["normal_rmse_pct_bw"] <= 1.5 * truth["normal_noise_rms_pct_bw"]
    assert row["correction_rms_mm"] < 2.0


@needs_data
def test_validate_foot_says_which_models_the_estimated_fit_takes(null_case, tmp_path, capsys):
    from gaitsim.cli import main

    rec, _ = null_case
    rec.write(tmp_path / "stance.csv")
    assert main(["validate-foot", str(tmp_path), "--models", "foot_rigid3"]) == 2
    err = capsys.readouterr().err
    assert "fits foot_rigid2 and foot_toe" in err and "--kinematics prescribed for foot_rigid3" in err


@needs_data
def test_the_plate_filter_as_a_matrix_is_the_labs_filter():
    """through_plate filters the fine grid's forces with the lab's zero-lag filter as a matrix: the same
    as filtfilt on the forces to rounding, with and without a plate lag (SYNTHETIC stance)."""
    from gaitsim.foot import eiv, synth

    rec, _ = synth.null_case("csu1", 3)
    m = eiv.StanceModel(eiv.StanceData.from_recording(rec), eiv.EIVOptions())
    rng = np.random.default_rng(0)
    g = rng.standard_normal((len(m.tf), 3, 5)).cumsum(axis=0)  # smooth-ish, like forces
    filtered = m.ch.filter_forces(g, axis=0)
    assert np.allclose(m.through_plate(g), filtered[m.iout], rtol=0, atol=1e-10 * np.abs(filtered).max())
    lag = 0.0123
    at = np.clip(m.iout - lag * m.ch.plate_rate_hz, 0, len(m.tf) - 1)
    i0 = np.minimum(np.floor(at).astype(int), len(m.tf) - 2)
    w = (at - i0)[:, None, None]
    expected = filtered[i0] * (1 - w) + filtered[i0 + 1] * w
    assert np.allclose(m.through_plate(g, lag), expected, rtol=0, atol=1e-10 * np.abs(filtered).max())
    assert m.through_plate(g[:, 0, 0], lag).shape == (len(m.iout),)
