"""Gait termination (issue 9): a walk comes back to quiet standing after its last step, through the
stopping gait (gaitsim/walking/stopping.py, trajectories_stop.toml)."""
import json

import numpy as np
import pytest

from gaitsim.walking.walker import Walker, WalkSettingsError, load_walk_settings


@pytest.fixture(scope="module")
def walker():
    return Walker()


@pytest.fixture(scope="module")
def stopped(walker):
    return walker.simulate(steps=6, stop=True)


def test_a_walk_comes_back_to_quiet_standing_on_both_feet(walker, stopped):
    sp = stopped.stop
    assert sp is not None and sp["at_rest"] and not stopped.fell, sp
    assert 0.0 < sp["at_rest_s"] < walker.settings["stopping"]["duration_s"]
    assert min(sp["foot_loads_bw"].values()) >= 0.1 and sum(sp["foot_loads_bw"].values()) == pytest.approx(1.0, abs=0.05)
    t, vx = stopped.time_s, stopped.states[:, walker.state_names.index("hip_x_rate")]
    quiet = t >= sp["t_start_s"] + sp["at_rest_s"]
    assert np.all(np.abs(vx[quiet]) < walker.settings["stopping"]["rest_speed_m_s"])
    assert abs(vx[np.searchsorted(t, sp["t_start_s"])]) > 1.0  # it was walking at the last heel strike
    assert 0.1 < sp["distance_m"] < 1.5  # a step's length or so, not a slide
    # the stop's rows follow the walk's, with their torques and ground reactions
    n = len(t)
    assert stopped.torques_Nm.shape == (n, 6) and stopped.grf["r"]["fy"].shape == (n,)
    assert t[-1] == pytest.approx(sp["t_start_s"] + walker.settings["stopping"]["duration_s"], abs=0.01)


def test_the_walk_before_the_stop_is_the_walk_without_it(walker, stopped):
    from gaitsim.walking.job import summarize

    plain = walker.simulate(steps=6)
    n = len(plain.time_s)
    assert np.array_equal(stopped.states[:n], plain.states) and stopped.time_s[n - 1] == plain.time_s[-1]
    assert stopped.speed_m_s() == plain.speed_m_s() and stopped.steps == plain.steps == 6 and stopped.clean
    assert plain.stop is None
    # the walk's figures are the walking part's; the stop's are its own
    a, b = summarize(walker, plain), summarize(walker, stopped)
    for key in ("cost_of_transport_J_kg_m", "peak_grf_y_bw", "positive_work_J", "speed_m_s", "duration_s"):
        assert a[key] == b[key], key
    assert "stop" in b and np.isfinite(b["stop"]["peak_grf_y_bw"])


def test_a_push_during_the_stop_reaches_it(walker, stopped):
    from gaitsim.walking.walker import Push

    t_stop = stopped.stop["t_start_s"]
    pushed = walker.simulate(steps=6, stop=True, push=Push(10.0, onset_s=t_stop + 0.3))
    n = np.searchsorted(pushed.time_s, t_stop + 0.3)
    assert np.array_equal(pushed.states[:n], stopped.states[:n])
    assert not np.allclose(pushed.states[n + 40:, 0], stopped.states[n + 40:len(pushed.states), 0])


def test_from_quiet_standing_to_quiet_standing(walker):
    """Issue 9's item 5 whole: at rest, four steps, at rest again."""
    r = walker.simulate(steps=4, from_standing=True, stop=True)
    v = r.states[:, walker.state_names.index("hip_x_rate")]
    assert abs(v[0]) < 1e-9 and r.clean and r.stop["at_rest"], r.stop
    assert r.states[-1, 0] - r.states[0, 0] > 1.5  # it walked
    assert abs(v[-1]) < walker.settings["stopping"]["rest_speed_m_s"]


def test_a_small_subject_stops_with_its_times_scaled():
    from gaitsim.core.model import load_model

    small = Walker(params=load_model("gait2d").default_parameters(50.0, 1.5))
    ref = load_walk_settings()["stopping"]
    assert small.settings["stopping"]["ramp_s"] == pytest.approx(ref["ramp_s"] * (1.5 / 1.8) ** 0.5)
    r = small.simulate(steps=6, stop=True)
    assert r.stop["at_rest"], r.stop


def test_stop_arguments_and_settings_are_checked(walker):
    with pytest.raises(ValueError, match="stop must be True or False"):
        walker.simulate(steps=2, stop="yes")
    with pytest.raises(ValueError, match="stop and duration_s"):
        walker.simulate(duration_s=1.0, stop=True)
    with pytest.raises(WalkSettingsError, match="stopping.ramp_s"):
        load_walk_settings(overrides={"stopping": {"ramp_s": -1.0}})


def test_the_cli_walks_then_stops_and_says_how(tmp_path, capsys):
    from gaitsim.cli import main

    assert main(["walk", "--stop-after", "4", "--no-animation", "--out", str(tmp_path / "w")]) == 0
    data = json.loads((tmp_path / "w" / "walk_summary.json").read_text())
    assert data["steps"] == 4 and data["stop"]["at_rest"] and "at rest" in capsys.readouterr().out
    assert main(["walk", "--steps", "5", "--stop-after", "4", "--out", str(tmp_path / "x")]) == 2
    assert "--stop-after" in capsys.readouterr().err


def test_the_stops_study_walks_the_grid_and_the_speeds_then_stops():
    from gaitsim.walking import studies

    cases = studies.stop_cases()
    assert len(cases) == 25 + 9 and all(c.stop for c in cases)
    at_1_2 = next(c for c in cases if c.target_speed_m_s == 1.2)
    rows = [studies.run_case(c, steps=studies.STOP_AFTER_STEPS) for c in (cases[0], at_1_2)]  # 50 kg / 1.5 m; 1.2 m/s
    for r in rows:
        assert {"at_rest", "at_rest_s", "stop_distance_m", "feet_apart_m", "clean"} <= set(r)
        assert r["clean"] and r["at_rest"] and r["steps"] == studies.STOP_AFTER_STEPS, r
    result = studies.summary("stops", rows + [{**rows[0], "at_rest": False}])
    assert result["at_rest_fraction"] == pytest.approx(2 / 3) and "at rest" in studies.format_table(result)


def test_the_training_stops_are_not_the_studys():
    from gaitsim.walking import stopping, studies

    study = {(c.body_mass_kg, c.height_m, c.target_speed_m_s) for c in studies.stop_cases()}
    for steps, c in stopping.training_stops():
        key = (c.body_mass_kg, c.height_m, c.target_speed_m_s)
        assert key not in study or steps != studies.STOP_AFTER_STEPS or c.perturbation_seed is not None


def test_tune_stop_writes_a_stopping_gait_that_loads_and_the_same_seed_repeats(tmp_path, capsys):
    """The search's plumbing on a budget of two candidates (the committed gait took 6880 stops)."""
    from gaitsim.cli import main
    from gaitsim.walking.stopping import search_stop
    from gaitsim.walking.trajectories import load_trajectories

    out = tmp_path / "stop.toml"
    assert main(["tune-stop", "--generations", "2", "--popsize", "2", "--processes", "1", "--out", str(out)]) == 0
    traj = load_trajectories(out)
    assert "Reproduce: gaitsim tune-stop --seed 1 --generations 2" in out.read_text()
    printed = capsys.readouterr().out
    assert "[stopping] ramp_s" in printed and "score inf" not in printed and "score nan" not in printed
    again = search_stop(generations=2, popsize=2, processes=1, progress=lambda m: None)
    assert np.isfinite(again["score"])
    for j in ("hip", "knee", "ankle"):
        np.testing.assert_array_equal(again["trajectories"].series[j].vector(), traj.series[j].vector())
