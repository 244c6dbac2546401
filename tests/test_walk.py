"""Walking: the trajectory fit, the controllers' signs, events and falls, the cost, bad inputs."""
import numpy as np
import pytest

from gaitsim.walking import cost
from gaitsim.core.datafolder import data_dir
from gaitsim.walking.trajectories import (FourierSeries, TrajectoryFileError, fit_trajectories, load_reference,
                                  load_trajectories)
from gaitsim.walking.walker import Walker, WalkSettingsError, load_walk_settings

needs_data = pytest.mark.skipif(not data_dir().is_dir(), reason=f"recordings folder {data_dir()} absent")


@pytest.fixture(scope="module")
def walker():
    return Walker()


@pytest.fixture(scope="module")
def default_walk(walker):
    return walker.simulate(steps=10)


# --- trajectories ---------------------------------------------------------------------------------

def test_fourier_series_fits_and_differentiates_a_known_signal():
    """Synthetic: a signal that is exactly a 5-term series is recovered, and its derivatives match."""
    s = np.linspace(0, 1, 60, endpoint=False)
    truth = FourierSeries(0.2, np.array([0.3, -0.1, 0.05, 0.0, 0.01]), np.array([0.1, 0.2, 0.0, -0.02, 0.0]))
    fit = FourierSeries.fit(s, truth(s))
    np.testing.assert_allclose(fit.vector(), truth.vector(), atol=1e-12)
    h = 1e-6
    np.testing.assert_allclose(fit(s, 1), (fit(s + h) - fit(s - h)) / (2 * h), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(fit(s, 2), (fit(s + h, 1) - fit(s - h, 1)) / (2 * h), rtol=1e-5, atol=1e-4)


@needs_data
@pytest.mark.parametrize("source", ["winter-normative-gait", "winter-appendix-a"])
def test_trajectories_fit_winter_in_our_signs(source):
    traj, report = fit_trajectories(source, clearance_m=0.015)
    assert max(report["fit_rms_deg"].values()) < 1.0  # five terms follow Winter's curves to under a degree
    assert report["swing_clearance_mm"] >= 15.0 and report["swing_ankle_bump_deg"] > 0
    ref = load_reference(source)
    assert np.degrees(ref.angles["knee"]).min() < -55 and np.degrees(ref.angles["knee"]).max() < 5  # flexion negative
    assert np.degrees(ref.angles["hip"]).max() > 15  # hip flexed at heel contact
    s = np.linspace(0, 1, 200)
    assert np.degrees(traj.series["knee"](s)).min() < -55


@needs_data
def test_committed_trajectories_are_the_fit():
    from gaitsim.walking.trajectories import WINTER_FIT_FILE

    committed = load_trajectories(WINTER_FIT_FILE)
    fresh, _ = fit_trajectories(committed.source, clearance_m=0.015)
    for j in ("hip", "knee", "ankle"):
        np.testing.assert_allclose(committed.series[j].vector(), fresh.series[j].vector(), atol=1e-8)
    assert committed.swing_ankle_bump_deg == fresh.swing_ankle_bump_deg


# --- controllers ----------------------------------------------------------------------------------

def _airborne(walker, pitch_forward=0.0, speed=1.3, phase=0.2):
    """A state high above the floor (no contact), on the trajectories at `phase`."""
    m = walker.model
    y = np.zeros(walker.kernel.ny)
    for side, name in (("right", "r"), ("left", "l")):
        ang = walker.traj.angles(phase, side)
        for j in ("hip", "knee", "ankle"):
            y[m.coordinate_names.index(f"{j}_{name}")] = float(ang[j])
    y[m.coordinate_names.index("hip_y")] = 3.0
    y[m.coordinate_names.index("trunk_pitch")] = -pitch_forward
    y[walker.state_names.index("phase")], y[walker.state_names.index("speed_estimate")] = phase, speed
    y[walker.state_names.index("walk_ramp")] = 1.0  # walking
    return y


def test_forward_pitch_speeds_the_phase_and_backward_slows_it(walker):
    v = walker.settings["velocity"]
    nominal = 1.0 / walker.traj.period_s
    set_angle = v["pitch_set0"] + v["gain"] * (v["speed_target"] - 1.3)
    _, ahead, _ = walker.kernel.control(_airborne(walker, set_angle + 0.05))
    _, level, _ = walker.kernel.control(_airborne(walker, set_angle))
    _, behind, _ = walker.kernel.control(_airborne(walker, set_angle - 0.05))
    assert behind[0] < level[0] < ahead[0]
    assert level[0] == pytest.approx(nominal)
    b = walker.settings["balance"]
    assert ahead[0] == pytest.approx(nominal * min(b["rate_max"], 1 + b["gain"] * 0.05))


def test_too_slow_leans_forward_and_too_fast_leans_back(walker):
    _, _, slow = walker.kernel.control(_airborne(walker, speed=0.8))
    _, _, fast = walker.kernel.control(_airborne(walker, speed=1.8))
    v = walker.settings["velocity"]
    assert slow[0] > fast[0]
    assert slow[0] == pytest.approx(np.clip(v["pitch_set0"] + v["gain"] * (v["speed_target"] - 0.8),
                                            v["pitch_set_min"], v["pitch_set_max"]))


def test_pd_torque_against_hand_computation(walker):
    """In the air (no load: no trunk term), on the trajectory at rest except the right knee 0.05 rad
    more flexed: tau_knee_r = K_p 0.05 + K_d (dref/ds s' - 0); the unloaded hip's target moves by the
    foot-placement term c_v (v_est - v_target)."""
    y = _airborne(walker)
    m = walker.model
    y[m.coordinate_names.index("knee_r")] -= 0.05
    tau, rate, _ = walker.kernel.control(y)
    j = walker.settings["joints"]
    dref = walker.traj.series["knee"](0.2, 1) * rate[0]
    assert tau[0, 1] == pytest.approx(j["kp"][1] * 0.05 + j["kd"][1] * dref, rel=1e-9)
    dref_hip = walker.traj.series["hip"](0.2, 1) * rate[0]
    placement = walker.settings["placement"]["gain"] * (1.3 - walker.settings["velocity"]["speed_target"])
    assert tau[0, 0] == pytest.approx(j["kp"][0] * placement + j["kd"][0] * dref_hip, rel=1e-9)
    y[walker.state_names.index("speed_estimate")] = walker.settings["velocity"]["speed_target"]
    tau, rate, _ = walker.kernel.control(y)
    assert tau[0, 0] == pytest.approx(j["kd"][0] * walker.traj.series["hip"](0.2, 1) * rate[0], rel=1e-9)


# --- events, walking, falls -----------------------------------------------------------------------

def test_default_gait_walks_ten_steps_in_the_target_speed_range(default_walk):
    r = default_walk
    assert not r.fell, r.fall_reason
    assert r.steps == 10
    assert 1.1 <= r.speed_m_s() <= 1.6
    sides = [s for _, s in r.heel_strikes]
    assert all(a != b for a, b in zip(sides, sides[1:]))  # heel strikes alternate feet
    assert len(r.toe_offs) >= 8


def test_heel_strike_events_are_located_where_the_foot_touches(walker, default_walk):
    """At each heel strike the landing foot's lowest sphere is at the floor (event location)."""
    m = walker.model
    for t, side in default_walk.heel_strikes[1:4]:
        i = int(np.argmin(np.abs(default_walk.time_s - t)))
        clear = m.sphere_clearances(default_walk.states[i, :m.nx], walker.params)
        foot = [m.contact_names.index(f"{c}_{side}") for c in ("heel", "metatarsal")]
        assert abs(clear[foot].min()) < 0.01  # within an output step (5 ms) of touchdown


def test_a_fall_is_detected_and_stops_the_walk():
    weak = Walker(load_walk_settings(overrides={"joints": {"kp": [50.0, 50.0, 50.0], "kd": [1.0, 1.0, 1.0]},
                                                "trunk": {"kp": 0.0, "kd": 0.0}}))
    r = weak.simulate(steps=10)
    assert r.fell and r.stats["status"] == 8
    assert any(k in r.fall_reason for k in ("hip below", "pitch", "touched the floor"))
    assert r.time_s[-1] < 3.0 and r.steps < 10


def test_walk_summary_has_the_issue_keys(walker, default_walk):
    from gaitsim.walking.job import SUMMARY_KEYS, summarize

    s = summarize(walker, default_walk)
    assert set(SUMMARY_KEYS) <= set(s)
    assert s["steps"] == 10 and not s["fell"]
    assert 80 < s["cadence_steps_min"] < 140 and 0.9 < s["stride_length_m"] < 1.8
    assert s["cost_of_transport_J_kg_m"] > 0 and s["peak_grf_y_bw"] > 1.0


# --- cost -----------------------------------------------------------------------------------------

def test_margaria_cost_against_hand_computation():
    t = np.linspace(0, 2, 201)
    tau = np.column_stack([np.full_like(t, 10.0), np.full_like(t, 5.0)])
    omega = np.column_stack([np.full_like(t, 2.0), np.full_like(t, -4.0)])  # +20 W and -20 W
    c = cost.margaria(t, tau, omega, body_mass_kg=70.0, distance_m=3.0)
    energy = (20 / 0.25 + 20 / 1.20 + 1.2 * 70) * 2
    assert c["energy_J"] == pytest.approx(energy, rel=1e-12)
    assert c["cost_of_transport_J_kg_m"] == pytest.approx(energy / (70 * 3), rel=1e-12)
    assert c["cost_of_transport"] == pytest.approx(energy / (70 * 9.81 * 3), rel=1e-12)
    assert c["positive_work_J"] == pytest.approx(40.0) and c["negative_work_J"] == pytest.approx(40.0)
    e = cost.torque_squared(t, tau, omega, 70.0, 3.0)
    assert e["energy_J"] == pytest.approx((100 + 25) * 2, rel=1e-12)


# --- bad inputs -----------------------------------------------------------------------------------

@pytest.mark.parametrize("text, message", [
    ("[joints]\nkp = [1.0, 2.0]\n", "field 'joints.kp' must be 3 non-negative numbers"),
    ("[balance]\ngain = 'fast'\n", "field 'balance.gain' must be a finite number"),
    ("[velocity]\ntau = 0\n", "field 'velocity.tau' must be positive"),
    ("[trunk]\nstiffness = 3\n", "unknown field 'stiffness'"),
    ("[fall]\nwatch = ['elbow']\n", None),
    ("[joints\nkp = 1\n", "not valid TOML"),
])
def test_malformed_walk_settings_name_the_field(tmp_path, text, message):
    path = tmp_path / "walk.toml"
    path.write_text(text)
    if message is None:  # a point the model does not have: found when the walker is built
        with pytest.raises(WalkSettingsError, match="field 'fall.watch' names 'elbow'"):
            Walker(load_walk_settings(path))
        return
    with pytest.raises(WalkSettingsError, match=str(path).replace(".", r"\.") + ".*" + message.replace("[", r"\[")
                       .replace("]", r"\]").replace("(", r"\(").replace(")", r"\)")):
        load_walk_settings(path)


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("[knee]", "[kne]"), "missing table \\[knee\\]"),
    (lambda s: s.replace("period_s = ", "period_s = -"), "field 'period_s' must be positive"),
    (lambda s: s.replace("A = [", "A = [0.1, ", 1), "field 'hip.A' must be a list of 5 numbers"),
    (lambda s: s.replace("C0 = ", "C0 = 'x' #", 1), "field 'hip.C0' must be a finite number"),
])
def test_malformed_trajectory_file_names_the_field(tmp_path, edit, message):
    from gaitsim.walking.trajectories import DEFAULT_FILE

    path = tmp_path / "traj.toml"
    path.write_text(edit(DEFAULT_FILE.read_text()))
    with pytest.raises(TrajectoryFileError, match=message):
        load_trajectories(path)


def test_cli_walk_with_a_bad_settings_file_fails_cleanly(tmp_path, capsys):
    from gaitsim.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text("[joints]\nkd = [1, 2, -3]\n")
    assert main(["walk", "--settings", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "joints.kd" in err


def test_a_walk_that_starts_fallen_stops_at_once():
    r = Walker(load_walk_settings(overrides={"fall": {"hip_min": 5.0}})).simulate(steps=10)
    assert r.fell and r.fall_reason.startswith("hip below hip_min at t = 0.000") and len(r.time_s) == 1


def test_walk_kernel_refuses_bad_arguments(walker):
    from gaitsim import _sim

    with pytest.raises(TypeError):
        _sim.Walk(None, np.zeros((3, 11)), range(6), range(6), 2, 9, 1, [], [0, 0, 1, 1], {})
    with pytest.raises(ValueError, match="steps must be a positive whole number"):
        walker.simulate(steps=0)
    with pytest.raises(ValueError, match="dt_out must be positive"):
        walker.simulate(dt_out=0.0)


@needs_data
def test_a_cut_winter_kinetics_file_names_the_file_line_and_column(tmp_path):
    from gaitsim.core.datafolder import RecordingError, data_dir
    from gaitsim.walking.job import load_winter_kinetics

    text = (data_dir() / "winter-normative-gait" / "Winter_normal.csv").read_text(encoding="utf-8-sig")
    (tmp_path / "winter-normative-gait").mkdir()
    cut = tmp_path / "winter-normative-gait" / "Winter_normal.csv"
    lines = text.splitlines()
    cut.write_text("\n".join(lines[:20]) + "\n" + lines[20][:12])  # cut in the middle of line 21
    with pytest.raises(RecordingError, match=r"Winter_normal.csv: line 21, column .*: missing or not a number"):
        load_winter_kinetics(tmp_path)
    cut.write_text("\n".join(lines[:12]))
    with pytest.raises(RecordingError, match="6 data rows; a gait cycle needs at least 20"):
        load_winter_kinetics(tmp_path)
    cut.write_text("\n".join(lines[:40]) + "\n")  # cut at a line end, half a cycle
    with pytest.raises(RecordingError, match="the gait cycle ends at 66 %"):
        load_winter_kinetics(tmp_path)
    cut.write_bytes(b"\xff\xfe" + text.encode("utf-16-le"))
    with pytest.raises(RecordingError, match="not UTF-8 text"):
        load_winter_kinetics(tmp_path)


def test_a_foot_loaded_in_late_swing_advances_the_phase(walker):
    """Phase resetting: with the right foot on the floor at right-leg phase 0.9 (its heel strike due
    at 1.0), the phase runs faster by rate x share x sin(pi (0.9 - window) / (1 - window))."""
    m = walker.model
    y = _airborne(walker, phase=0.9)
    y[m.coordinate_names.index("knee_l")] = -1.5  # the left foot tucked up, off the floor
    clear = m.sphere_clearances(y[:m.nx], walker.params)
    right = [m.contact_names.index(c) for c in ("heel_r", "metatarsal_r")]
    y[m.coordinate_names.index("hip_y")] -= clear[right].min() + 0.003  # the right foot 3 mm into the floor
    assert m.sphere_clearances(y[:m.nx], walker.params)[[m.contact_names.index(c) for c in ("heel_l", "metatarsal_l")]].min() > 0
    _, rate, _ = walker.kernel.control(y)
    off = Walker(load_walk_settings(overrides={"phase_reset": {"rate": 0.0}}))
    _, rate_off, _ = off.kernel.control(y)
    pr = walker.settings["phase_reset"]
    assert rate[0] - rate_off[0] == pytest.approx(pr["rate"] * np.sin(np.pi * (0.9 - pr["window"]) / (1 - pr["window"])),
                                                  rel=1e-9)
    y_early = y.copy()
    y_early[walker.state_names.index("phase")] = 0.5  # loaded before the window opens: no advance
    _, a, _ = walker.kernel.control(y_early)
    _, b, _ = off.kernel.control(y_early)
    assert a[0] == pytest.approx(b[0], rel=1e-12)
