"""Gait initiation: quiet standing that stays quiet, and a walk that starts from it (the walk ramp and
the standing balance of gaitsim_walk.h)."""
import json
import re

import numpy as np
import pytest

from gaitsim.walking.walker import Walker, WalkSettingsError, load_walk_settings

G = 9.81


@pytest.fixture(scope="module")
def walker():
    return Walker()


@pytest.fixture(scope="module")
def start(walker):
    return walker.simulate(steps=10, from_standing=True)


def _stand(walker, seconds=3.0):
    """Quiet standing: the ramp's goal left at standing, for `seconds`."""
    t = np.arange(0.0, seconds + 1e-9, 0.01)
    Y, stats, _ = walker.kernel.integrate(0.0, walker.standing_state(), t, rtol=1e-4, atol=1e-5, h_max=0.01,
                                          ramp_goal=0.0)
    assert stats["status"] == 0, stats["message"]
    return t, Y


def test_the_standing_state_is_at_rest_on_both_flat_feet(walker):
    y = walker.standing_state()
    m = walker.model
    assert np.all(y[m.nq:m.nx] == 0.0) and y[walker.state_names.index("walk_ramp")] == 0.0
    assert np.all(m.sphere_clearances(y[:m.nx], walker.params) < 0)  # all four spheres on the floor


def test_quiet_standing_stays_quiet_and_without_its_balance_tips_over(walker):
    t, Y = _stand(walker)
    u = walker.model.nq  # hip_x rate
    last = t > t[-1] - 1.0
    assert np.max(np.abs(Y[last, u])) < 0.005 and abs(Y[-1, 0] - Y[0, 0]) < 0.01
    out = walker.system.contact_outputs(Y[-1:, :walker.system.ny])
    grf = {s: walker.system.ground_reaction(Y[-1:, :walker.system.ny], out,
                                            [c for c in walker.model.contact_names if c.endswith(f"_{s}")])
           for s in ("r", "l")}
    weight = walker.model.body_mass(walker.params) * G
    assert all(grf[s]["fy"][0] > 0.3 * weight for s in grf)  # both feet carry the body
    # PD joints alone at the standing posture: the body tips forward at the ankles.
    loose = Walker(load_walk_settings(overrides={"standing": {"com_gain": 0.0, "speed_gain": 0.0}}))
    t, Y = _stand(loose, 5.0)
    assert Y[-1, 0] - Y[0, 0] > 0.1 or not np.all(np.isfinite(Y[-1]))


def test_a_walk_starts_from_standing_cleanly_with_the_centre_of_pressure_back_first(walker, start):
    from gaitsim.walking.job import start_summary, stride_table

    assert start.clean, start.not_clean_because()
    assert start.from_standing and start.start_s == walker.settings["standing"]["quiet_s"]
    assert start.states[0, walker.model.nq] == 0.0  # at rest at the start
    assert start.heel_strikes[0][0] > start.start_s  # the first step after the start, not before
    rows = stride_table(walker, start)
    st = start_summary(walker, start, rows)
    # The anticipatory adjustment: the centre of pressure moves back before the swing foot leaves.
    assert st["cop_shift_back_mm"] > 20 and st["cop_shift_at_s"] <= st["first_toe_off_s"] + 1e-9
    assert 0.5 < st["first_heel_strike_s"] < 1.5
    speeds = st["step_speeds_m_s"]
    assert speeds[0] < speeds[1] < speeds[2]  # speeding up, step by step
    target = walker.settings["velocity"]["speed_target"]
    assert st["steps_to_target"] is not None and abs(np.mean(speeds[-4:]) - target) < 0.05


def test_the_walk_ramp_leaves_a_walk_at_full_amplitude_exactly_as_it_was(walker):
    other = Walker(load_walk_settings(overrides={"standing": {"posture": [0.1, -0.2, 0.1], "com_gain": 50.0,
                                                              "start_lean": 0.3, "ramp_rate_floor": 0.1}}))
    a, b = walker.simulate(steps=3), other.simulate(steps=3)
    np.testing.assert_array_equal(a.states, b.states)


def test_a_small_subject_starts_from_standing_too():
    from gaitsim.core.model import load_model

    w = Walker(params=load_model("gait2d").default_parameters(50.0, 1.5))
    assert w.settings["standing"]["ramp_s"] < load_walk_settings()["standing"]["ramp_s"]  # times x sqrt(L)
    r = w.simulate(steps=6, from_standing=True)
    assert r.clean, r.not_clean_because()


@pytest.mark.parametrize("field, value, says", [
    ("ramp_rate_floor", 1.5, "standing.ramp_rate_floor"),
    ("posture", [0.0, 0.1], "standing.posture"),
    ("start_phase", 1.0, "standing.start_phase"),
    ("ramp_s", 0.0, "standing.ramp_s"),
])
def test_bad_standing_settings_are_refused_by_name(field, value, says):
    with pytest.raises(WalkSettingsError, match=says):
        load_walk_settings(overrides={"standing": {field: value}})


def test_from_standing_takes_no_starting_state(walker):
    with pytest.raises(ValueError, match="from_standing"):
        walker.simulate(steps=2, y0=walker.initial_state(), from_standing=True)
    with pytest.raises(ValueError, match="from_standing"):
        walker.simulate(steps=2, from_standing="yes")


def test_gaitsim_walk_from_standing_writes_how_it_started(tmp_path, capsys):
    from gaitsim.cli import main

    assert main(["walk", "--from-standing", "--steps", "4", "--no-animation", "--out", str(tmp_path / "w")]) == 0
    data = json.loads((tmp_path / "w" / "walk_summary.json").read_text())
    assert {"cop_shift_back_mm", "first_toe_off_s", "first_heel_strike_s", "steps_to_target",
            "step_speeds_m_s"} <= set(data["start"]) and data["start"]["start_gait"] is True
    assert data["steps"] == 4 and "start from standing" in capsys.readouterr().out


def test_the_starts_study_walks_the_grid_and_the_speeds_from_standing():
    from gaitsim.walking import studies

    cases = studies.start_cases()
    assert len(cases) == 25 + 9 and all(c.from_standing for c in cases)
    rows = [studies.run_case(c, steps=4) for c in (cases[0], cases[-1])]
    for r in rows:
        assert {"cop_shift_back_mm", "first_heel_strike_s", "steps_to_target", "clean", "speed_m_s"} <= set(r)
    result = studies.summary("starts", rows)
    assert 0.0 <= result["target_within_3_steps_fraction"] <= 1.0
    assert "from_standing" in studies.format_table(result)


# --- the start gait (starting.py): a change from the walking gait that fades out by the third step ---

def test_the_start_gait_reaches_the_target_speed_by_the_third_step(walker, start):
    from gaitsim.walking.job import start_summary, stride_table
    from gaitsim.walking.trajectories import START_FILE

    assert START_FILE.exists() and walker.start_delta is not None and np.any(walker.start_delta != 0.0)
    st = start_summary(walker, start, stride_table(walker, start))
    assert st["steps_to_target"] is not None and st["steps_to_target"] <= 3, st["step_speeds_m_s"]
    # and on cases the search never walked: a heavy short subject (it scuffed on the walking gait
    # alone) and the fast end of the speeds
    from gaitsim.walking import studies

    for case in (studies.Case(body_mass_kg=95.0, height_m=1.625, from_standing=True),
                 studies.Case(target_speed_m_s=1.6, from_standing=True)):
        row = studies.run_case(case)
        assert row["clean"] and row["steps_to_target"] <= 3, row


def test_the_start_gait_acts_only_from_standing_and_only_until_its_fade(walker, start):
    from gaitsim.walking.trajectories import load_trajectories

    plain = Walker(trajectories=load_trajectories())  # the same gait given by the caller: no start gait
    assert plain.start_delta is None
    # a walk from a heel strike never sees the start gait
    np.testing.assert_array_equal(walker.simulate(steps=3).states, plain.simulate(steps=3).states)
    # from standing: the joint torques differ before the change's hold phase and not after its fade
    phase = start.states[:, walker.phase_index]
    st = walker.settings["standing"]
    tau_start, _, _ = walker.start_kernel.control(start.states)
    tau_plain, _, _ = walker.kernel.control(start.states)
    after = phase >= st["start_gait_fade"]
    moving = (phase < st["start_gait_hold"]) & (start.states[:, walker.state_names.index("walk_ramp")] > 0.2)
    assert after.any() and moving.any()
    np.testing.assert_array_equal(tau_start[after], tau_plain[after])
    assert np.max(np.abs(tau_start[moving] - tau_plain[moving])) > 1.0  # N m


@pytest.mark.parametrize("phase", [0.9, 1.6, 1.75, 1.95])  # held, then fading
def test_the_phase_slopes_of_the_analytic_jacobian_hold_with_the_start_gait(walker, start, phase):
    y = start.states[len(start.states) // 3].copy()
    y[walker.phase_index] = phase
    e = walker.state_names.index("speed_error_integral")
    y[walker.state_names.index("speed_estimate")] = 0.5  # slow of the target: the speed integral's rate is not 0
    k, i = walker.start_kernel, walker.phase_index
    J = k.jacobian(0.0, y)
    h = 1e-6
    up, down = y.copy(), y.copy()
    up[i] += h
    down[i] -= h
    numeric = (k.rhs(0.0, up) - k.rhs(0.0, down)) / (2 * h)
    assert np.max(np.abs(J[:, i] - numeric)) <= 1e-6 * np.max(np.abs(numeric))
    # the speed integral waits for the start gait (its rate x (1 - weight)): its own slope by the phase
    assert J[e, i] == pytest.approx(numeric[e], rel=1e-6, abs=1e-9)
    assert (abs(J[e, i]) > 0.1) == (1.5 < phase < 2.0)
    share = k.rhs(0.0, y)[e] / walker.kernel.rhs(0.0, y)[e]  # of the rate without a start gait
    assert share == 0.0 if phase <= 1.5 else 0.0 < share < 1.0


def test_a_start_gait_fade_before_its_hold_is_refused_by_name():
    with pytest.raises(WalkSettingsError, match="standing.start_gait_fade"):
        load_walk_settings(overrides={"standing": {"start_gait_hold": 1.5, "start_gait_fade": 1.5}})


def test_the_training_starts_are_no_case_of_the_starts_study():
    from gaitsim.walking import starting, studies

    study = {tuple(sorted(c.inputs().items())) for c in studies.start_cases()}
    training = [tuple(sorted(c.inputs().items())) for c in starting.training_starts()]
    assert all(c.from_standing for c in starting.training_starts())
    assert len(training) == len(set(training)) and not set(training) & study


def test_tune_start_writes_a_start_gait_that_loads_and_scores_what_it_says(tmp_path, capsys):
    from gaitsim.cli import main
    from gaitsim.walking import starting
    from gaitsim.walking.studies import walker_for

    out = tmp_path / "start.toml"
    assert main(["tune-start", "--generations", "1", "--popsize", "2", "--processes", "1", "--out", str(out)]) == 0
    assert "Reproduce: gaitsim tune-start --seed 1 --generations 1" in out.read_text()
    said = capsys.readouterr().out
    score = float(re.search(r"score ([0-9.]+);", said).group(1))
    traj = starting.load_start_trajectories(out)
    again = np.mean([starting.start_score(w, w.simulate(steps=starting.TRAINING_STEPS, from_standing=True))
                     for w in (walker_for(c, start_trajectories=traj) for c in starting.training_starts())])
    assert again == pytest.approx(score, abs=1e-4)


def test_a_start_gait_is_searched_with_the_walking_gaits_own_settings(tmp_path, capsys):
    """tune-start --trajectories FILE --settings FILE: the Winter fit walked with its own gains
    (walk_winter_fit.toml); the score it prints is that of its starts with those settings."""
    from gaitsim.cli import main
    from gaitsim.walking import starting
    from gaitsim.walking.studies import walker_for
    from gaitsim.walking.trajectories import DEFAULT_FILE, load_trajectories
    from gaitsim.walking.walker import load_walk_settings

    own, gains = DEFAULT_FILE.with_name("trajectories_winter_fit.toml"), DEFAULT_FILE.with_name("walk_winter_fit.toml")
    out = tmp_path / "start.toml"
    assert main(["tune-start", "--trajectories", str(own), "--settings", str(gains), "--generations", "1",
                 "--popsize", "2", "--processes", "1", "--out", str(out)]) == 0
    assert f"--trajectories {own} --settings {gains}" in out.read_text()
    score = float(re.search(r"score ([0-9.]+);", capsys.readouterr().out).group(1))
    start, gait, settings = starting.load_start_trajectories(out), load_trajectories(own), load_walk_settings(gains)
    walkers = [walker_for(c, settings, gait, start_trajectories=start) for c in starting.training_starts()]
    again = np.mean([starting.start_score(w, w.simulate(steps=starting.TRAINING_STEPS, from_standing=True))
                     for w in walkers])
    assert again == pytest.approx(score, abs=1e-4)
    default_gains = [walker_for(c, None, gait, start_trajectories=start) for c in starting.training_starts()]
    assert [w.settings["joints"]["kp"] for w in walkers] != [w.settings["joints"]["kp"] for w in default_gains]


def test_the_winter_fit_reaches_its_speed_within_three_steps_on_its_own_start_gait(tmp_path, capsys):
    """trajectories_winter_fit_start.toml (the default start gait before the human-like gait became
    the default), through the starts study's plumbing (gaitsim study starts
    --trajectories --settings --start-gait): the default subject at the target by step 3, which
    the gait alone is not; --start-gait without --trajectories is refused by name."""
    from gaitsim.cli import main
    from gaitsim.walking import studies
    from gaitsim.walking.trajectories import DEFAULT_FILE, load_trajectories

    data = DEFAULT_FILE.parent
    gait, gains = load_trajectories(data / "trajectories_winter_fit.toml"), load_walk_settings(data / "walk_winter_fit.toml")
    start = load_trajectories(data / "trajectories_winter_fit_start.toml")
    case = studies.Case(from_standing=True)
    with_start = studies.run_case(case, gains, gait, start_trajectories=start)
    alone = studies.run_case(case, gains, gait)
    assert with_start["clean"] and with_start["steps_to_target"] <= 3
    assert alone["steps_to_target"] is None or alone["steps_to_target"] > 3
    assert main(["study", "starts", "--start-gait", str(data / "trajectories_winter_fit_start.toml"),
                 "--out", str(tmp_path / "s")]) == 2
    assert "give --trajectories too" in capsys.readouterr().err


def test_a_gait_of_ones_own_gets_its_own_start_gait(tmp_path, capsys):
    """tune-start --trajectories searches a start gait for that walking gait (its change from it), and
    gaitsim walk --trajectories --start-gait walks it; a bad combination is refused by name."""
    from gaitsim.cli import main
    from gaitsim.walking.starting import load_start_trajectories
    from gaitsim.walking.trajectories import DEFAULT_FILE, load_trajectories

    own = DEFAULT_FILE.with_name("trajectories_robust_search.toml")
    out = tmp_path / "start.toml"
    assert main(["tune-start", "--trajectories", str(own), "--generations", "1", "--popsize", "2",
                 "--processes", "1", "--out", str(out)]) == 0
    assert f"--trajectories {own}" in out.read_text()
    start = load_start_trajectories(out)
    w = Walker(trajectories=load_trajectories(own), start_trajectories=start)
    base = load_trajectories(own)
    np.testing.assert_allclose(w.start_delta[0], start.series["hip"].vector() - base.series["hip"].vector())
    assert main(["walk", "--trajectories", str(own), "--start-gait", str(out), "--from-standing", "--steps", "2",
                 "--no-animation", "--out", str(tmp_path / "w")]) == 0
    data = json.loads((tmp_path / "w" / "walk_summary.json").read_text())
    assert data["start"]["start_gait"] is True
    capsys.readouterr()
    assert main(["walk", "--start-gait", str(out), "--steps", "2", "--no-animation", "--out", str(tmp_path / "x")]) == 2
    assert "--from-standing" in capsys.readouterr().err
