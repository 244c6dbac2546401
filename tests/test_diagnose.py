"""The mismatch diagnosis (gaitsim.diagnose) on SYNTHETIC stances with a concealed effect
(gaitsim.foot.synth.effect_case): truths richer than the base, driven by a real ankle path from
../shared/data/csu-hmc-leg2d-treadmill-walk, recorded through a simulated lab. Each case is
diagnosed from its recording alone; the key is only read to check the answer. The cases are the
first seed tried for each effect (seed 1 on csu1), not picked by their outcome."""
import json

import numpy as np
import pytest

from gaitsim import diagnose
from gaitsim.core.datafolder import data_dir
from gaitsim.diagnose import decide
from gaitsim.foot import eiv, synth

needs_data = pytest.mark.skipif(not data_dir().is_dir(), reason=f"recordings folder {data_dir()} absent (set GAITSIM_DATA)")
# The cheap part of the catalog; the toe (its fit the slowest) has a test of its own.
QUICK = ("plate_lag", "midfoot")


@pytest.fixture(scope="module")
def cases():
    # without the generator's base refit (tested below on its own): the diagnosis fits the base anyway
    return {effect: synth.effect_case(effect, "csu1", 1, refit_check=False) for effect in ("none", "midfoot", "plate_lag")}


@needs_data
def test_synthetic_files_never_say_their_effect(cases, tmp_path):
    for effect, (rec, key) in cases.items():
        assert key["effect"] == effect
        path = rec.write(tmp_path / f"{rec.name}.csv")
        text = path.read_text()
        assert "SYNTHETIC" in text
        for name in ("midfoot", "plate_lag", "toe", "lag", "effect"):
            assert name not in text.lower(), f"{effect}: the recording mentions {name!r}"
    sizes = {e: k["effect_on_truth"] for e, (_, k) in cases.items()}
    assert sizes["none"]["normal_rms_pct_bw"] == 0.0
    assert sizes["midfoot"]["normal_rms_pct_bw"] > 3.0 and sizes["plate_lag"]["cop_rms_mm"] > 5.0


@needs_data
def test_the_null_case_is_left_alone(cases):
    rec, _ = cases["none"]
    d = diagnose.diagnose([rec], catalog=QUICK)
    assert d.added == [] and d.undetermined == []
    assert d.residual_variance < 1.5
    assert "nothing passed" in d.text()


@needs_data
def test_a_concealed_midfoot_is_named_added_and_validated(cases):
    rec, key = cases["midfoot"]
    d = diagnose.diagnose([rec], catalog=QUICK)
    assert d.added == ["midfoot"], d.text()
    mid = next(c for c in d.candidates if c.name == "midfoot" and c.accepted)
    assert mid.statistic > mid.threshold and mid.validation_gain > decide.VALIDATION_SE
    # held out, the COP and friction the fit did not see are predicted better with the mid-foot
    assert mid.validation_after["cop_rmse_cm"] < mid.validation_before["cop_rmse_cm"]
    assert d.final_errors["cop_rmse_cm"] < d.base_errors["cop_rmse_cm"]
    assert d.final_physics["model"] == "foot_rigid3"


@needs_data
def test_a_plate_lag_is_named_as_measurement_with_its_size(cases):
    rec, key = cases["plate_lag"]
    d = diagnose.diagnose([rec], catalog=QUICK)
    assert d.added[:1] == ["plate_lag"], d.text()
    lag = next(c for c in d.candidates if c.name == "plate_lag" and c.accepted)
    assert lag.kind == "measurement"
    assert abs(d.final_physics["plate_lag_s"] - key["size"]["plate_lag_s"]) < 0.004


@needs_data
def test_a_recording_with_gaps_is_diagnosed(cases):
    rec, _ = cases["none"]
    keep = np.ones(len(rec.time_s), dtype=bool)
    n = len(keep)
    keep[n // 3: n // 3 + 6] = False  # 30 ms of stance lost, and a dropped sample in swing
    keep[5] = False
    cut = type(rec)(rec.name + "_gaps", rec.body_mass_kg, rec.side, rec.source,
                    *(getattr(rec, k)[keep] for k in ("time_s", "ankle_x_m", "ankle_y_m", "foot_angle_rad", "grf_x_N",
                                                       "grf_y_N", "cop_x_m")), meta=dict(rec.meta))
    d = diagnose.diagnose([cut], catalog=("midfoot",))
    assert d.added == []
    assert np.isfinite(d.base_errors["normal_rmse_pct_bw"]) and d.base_errors["normal_rmse_pct_bw"] < 1.0


def test_a_malformed_recording_fails_naming_file_and_line(tmp_path, capsys):
    from gaitsim.cli import main

    bad = tmp_path / "bad.csv"
    bad.write_text("# gaitsim foot recording v1\n# body_mass_kg: 70\n# side: right\n"
                   "time_s,ankle_x_m,ankle_y_m,foot_angle_rad,grf_x_N,grf_y_N\n0,0,0.1,0,0,0\n0.01,0,0.1,zero,0,0\n")
    assert main(["diagnose", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "line 6" in err and "foot_angle_rad" in err


def test_the_catalog_lists_every_entry_with_its_explanation(capsys):
    from gaitsim.cli import main
    from gaitsim.diagnose.cli import SYNTH_EFFECTS

    assert main(["diagnose", "--list-catalog"]) == 0
    out = capsys.readouterr().out
    for entry in diagnose.CATALOG:
        assert f"{entry.name} ({entry.kind})" in out
    assert tuple(SYNTH_EFFECTS) == synth.EFFECTS
    assert set(synth.EFFECTS) - {"none"} == {e.name for e in diagnose.CATALOG}


def test_an_unknown_catalog_entry_is_refused():
    with pytest.raises(ValueError, match="not in the catalog"):
        diagnose.diagnose([], catalog=("rolling",))


@needs_data
def test_synth_writes_recordings_and_keys_apart(tmp_path, capsys):
    from gaitsim.cli import main

    out = tmp_path / "cases"
    assert main(["synth", "--effect", "plate_lag", "--seed", "3", "--out", str(out), "--no-refit-check"]) == 0
    (csv,) = out.glob("*.csv")
    (key,) = [p for p in (tmp_path / "cases_keys").glob("*.json") if p.name != "run.json"]
    runs = [json.loads((folder / "run.json").read_text()) for folder in (out, tmp_path / "cases_keys")]
    assert runs[0]["run_id"] == runs[1]["run_id"] and runs[0]["complete"]  # one run wrote both folders
    truth = json.loads(key.read_text())
    assert csv.stem == key.stem and truth["effect"] == "plate_lag" and "left_after_refit" not in truth
    assert "plate_lag" not in csv.read_text()


def test_physics_groups_round_trip_through_their_vector():
    ph = eiv.Physics(2e8, 5e8, 0.5, 0.6, (-0.01, -0.07), (0.17, -0.05))
    for extended in (ph.with_midfoot(1e8, (0.08, -0.06)).with_lag(0.01), ph.with_toes(1e8, 20.0).with_lag(-0.02), ph,
                     ph.with_restitution(3.0).with_rolling(0.01).with_lag(0.005)):
        back = extended.with_vector(extended.vector())
        assert back.names == extended.names and np.allclose(back.vector(), extended.vector())
        lo, hi = extended.bounds()
        assert len(lo) == len(hi) == len(extended.names) == len(extended.steps())
    with pytest.raises(ValueError, match="both a toe"):
        ph.with_toes(1e8, 20.0).with_midfoot(1e8, (0.08, -0.06))


@needs_data
def test_a_concealed_rolling_resistance_is_named_as_physics():
    rec, key = synth.effect_case("rolling_resistance", "csu1", 1)  # the generator's base refit leaves it above threshold
    assert key["effect_on_truth"]["cop_rms_mm"] > synth.DETECTABLE["cop_rms_mm"]
    assert key["left_after_refit"]["cop_rms_mm"] >= synth.DETECTABLE_AFTER_REFIT["cop_rms_mm"]
    assert 0 <= key["absorbed_pct"]["cop_rms_mm"] < 100
    d = diagnose.diagnose([rec], catalog=("plate_lag", "rolling_resistance"))  # the lag: its nearest rival (a COP shift)
    assert d.added[:1] == ["rolling_resistance"], d.text()
    assert d.final_errors["cop_rmse_cm"] < d.base_errors["cop_rmse_cm"]
    assert abs(d.final_physics["rolling_arm_m"] - 1e-3 * key["size"]["rolling_arm_mm"]) < 0.004


@needs_data
def test_a_damping_asymmetry_the_corrections_absorb_is_not_misnamed():
    """A recovering damping twelve times the compressing one moves the truth's normal force by 4 %
    BW, and the base's kinematic corrections take all of it up (the prototype's finding): the
    diagnosis must not name anything else for it."""
    rec, key = synth.effect_case("damping_asymmetry", "csu1", 1, refit_check=False)
    assert key["effect_on_truth"]["normal_rms_pct_bw"] > synth.DETECTABLE["normal_rms_pct_bw"]
    d = diagnose.diagnose([rec], catalog=("damping_asymmetry", "rolling_resistance", "plate_lag"))
    assert d.added in ([], ["damping_asymmetry"]), d.text()
    if not d.added:  # it says how large an asymmetry this recording could have shown
        damp = next(c for c in d.candidates if c.name == "damping_asymmetry")
        assert "recovering damping" in damp.resolves and "could have shown" in d.text()


@needs_data
def test_a_concealed_toe_is_named_against_its_rival_the_midfoot():
    """A toe on an MTP spring of 37 N m/rad (SYNTHETIC, csu1 seed 1) leaves the COP behind in
    toe-off; a mid-foot sphere also lowers the cost there (the base's nearest rival for it), but
    the toe's fit, started from the recorded path too, must lower it more and validate. The
    damping asymmetry's solution refits the base lower (541 -> 516), and from that base the toe
    fit ends in another valley of friction: the toe must still be fitted from the first base."""
    rec, key = synth.effect_case("toe", "csu1", 1, refit_check=False)
    d = diagnose.diagnose([rec], catalog=("damping_asymmetry", "midfoot", "toe"))
    assert d.added[:1] == ["toe"], d.text()
    toe = next(c for c in d.candidates if c.name == "toe")
    assert toe.validation_after["cop_rmse_cm"] < toe.validation_before["cop_rmse_cm"]
    assert d.final_errors["cop_rmse_cm"] < d.base_errors["cop_rmse_cm"]


@needs_data
def test_the_generator_refuses_an_effect_the_base_refit_takes_up(monkeypatch):
    """The same damping asymmetry, checked as the generator checks every case: the base refitted
    to it leaves less than the detectability threshold after the refit, so no such case is made."""
    monkeypatch.setattr(synth, "REFIT_DRAWS", 1)
    # On csu2, whose truth comes out the same whatever the BLAS, the refit leaves 0.10 % BW and
    # 0.73 mm of the 9.9x asymmetry drawn (measured on two OpenBLAS kernels), well below 2 mm. csu1's
    # truth stops in a valley that hangs on the BLAS (synth.make_truth): the same seed leaves 1.80 mm
    # on one truth and 2.7 mm on another, a refusal by 0.2 mm or none.
    with pytest.raises(synth.Undetectable, match="taken up by the base's refit") as refused:
        synth.effect_case("damping_asymmetry", "csu2", 1)
    assert "absorbed" in str(refused.value)


@needs_data
def test_a_subject_of_two_stances_is_validated_one_stance_out(tmp_path):
    """Two SYNTHETIC stances of one subject (one foot with a rolling resistance, driven along CSU
    stances 1 and 2, each through its own lab): the entry is checked on each stance left out in
    turn, its COP predicted by physics fitted on the other."""
    recs, key = synth.subject_case("rolling_resistance", ["csu1", "csu2"], 1, refit_check=False)
    assert len({r.subject for r in recs}) == 1 and len({r.name for r in recs}) == 2
    assert all("rolling" not in r.write(tmp_path / f"{r.name}.csv").read_text() for r in recs)
    d = diagnose.diagnose(recs, catalog=("rolling_resistance",))
    assert "left out in turn" in d.validation
    roll = next(c for c in d.candidates if c.name == "rolling_resistance")
    assert d.added == ["rolling_resistance"], d.text()
    assert roll.validation_after["cop_rmse_cm"] < roll.validation_before["cop_rmse_cm"]
