"""Walking a researcher can trust: the strict step count (synthetic contact timelines), subject and
speed scaling, pushes, the studies' plumbing and the command line."""
import json
import math

import numpy as np
import pytest

from gaitsim.walking.steps import StepRules, add_clearances, classify, is_clean
from gaitsim.walking.walker import Push, Walker, load_walk_settings

RULES = StepRules(min_swing_s=0.2, min_stance_s=0.1, step_time_s=(0.3, 0.9), min_clearance_m=0.005,
                  max_flight_s=0.001)


def walking_stays(n_steps=6, step=0.55, stance=0.66):
    """Synthetic: a walk starting at the right heel strike (t = 0, left foot down behind), each foot
    in stance for `stance` s, heel strikes every `step` s alternating: double support, no faults."""
    stays = {"r": [[-np.inf, stance]], "l": [[-np.inf, stance - step]]}
    for k in range(1, n_steps + 1):
        side = "l" if k % 2 else "r"
        stays[side].append([k * step, k * step + stance])
    return stays


# --- the strict count on synthetic timelines ---------------------------------------------------------

def test_alternating_heel_strikes_are_steps_and_nothing_else():
    ev = classify(walking_stays(), t_end=10.0, rules=RULES)
    assert [s for _, s in ev.steps] == ["l", "r", "l", "r", "l", "r"]
    assert [round(t, 3) for t, _ in ev.steps] == [0.55, 1.1, 1.65, 2.2, 2.75, 3.3]
    assert sum(ev.faults().values()) == 0
    assert is_clean(ev, fell=False, steps_requested=6) == (True, [])
    assert is_clean(ev, fell=False, steps_requested=7) == (False, ["6 of 7 steps"])


def test_a_late_swing_scuff_is_a_scuff_and_the_strike_after_it_still_a_step():
    stays = walking_stays()
    stays["r"].insert(2, [1.0, 1.03])  # the right foot brushes the floor 0.1 s before its strike at 1.1
    ev = classify(stays, t_end=10.0, rules=RULES)
    assert ev.scuffs == [(1.0, "r")]
    assert (1.1, "r") in [(round(t, 3), s) for t, s in ev.steps] and len(ev.steps) == 6  # swing counted from the stance
    assert is_clean(ev, False, 6) == (False, ["1 scuffs"])


def test_a_heel_that_lifts_and_lands_again_is_a_bounce_not_a_second_step():
    stays = walking_stays()
    strike = stays["l"][1]          # the left stance from 0.55
    stays["l"][1] = [0.55, 0.70]    # lifts after 0.15 s ...
    stays["l"].insert(2, [0.75, strike[1]])  # ... and is back 0.05 s later
    ev = classify(stays, t_end=10.0, rules=RULES)
    assert ev.bounces == [(0.75, "l")]
    assert len(ev.steps) == 6 and not ev.stutters


def test_the_same_foot_twice_is_a_stutter():
    stays = walking_stays()
    stays["r"][1] = [1.1, 1.22]     # the right stance ends early ...
    stays["r"].insert(2, [1.45, 1.76])  # ... and the right foot steps again before the left one does
    stays["l"][2] = [1.65, 2.31]
    ev = classify(stays, t_end=10.0, rules=RULES)
    assert ev.stutters == [(1.45, "r")]
    assert [s for _, s in ev.steps][:3] == ["l", "r", "l"]


def test_steps_too_far_apart_are_off_rhythm_and_both_feet_up_is_a_flight():
    stays = walking_stays()
    ev = classify(stays, t_end=10.0, rules=StepRules(0.2, 0.1, (0.3, 0.5), 0.005, 0.001))
    assert len(ev.off_rhythm) == 6  # every step 0.55 s after the last: slower than 0.5 s
    running = walking_stays(stance=0.45)  # each stance shorter than the step: both feet up 0.1 s
    ev = classify(running, t_end=10.0, rules=RULES)
    assert len(ev.flights) >= 5 and all(abs(d - 0.1) < 1e-9 for _, d in ev.flights[1:])
    assert "flights" in " ".join(is_clean(ev, False, 6)[1])


def test_a_short_contact_still_open_at_the_end_is_undecided():
    stays = walking_stays(n_steps=2)
    stays["l"].append([1.65, None])
    ev = classify(stays, t_end=1.7, rules=RULES)  # 0.05 s into it: not yet a stance, not a scuff
    assert len(ev.steps) == 2 and not ev.scuffs
    ev = classify(stays, t_end=1.8, rules=RULES)
    assert len(ev.steps) == 3


def test_a_swing_that_never_clears_the_floor_shuffles():
    ev = classify(walking_stays(n_steps=2), t_end=10.0, rules=RULES)
    t = np.linspace(0, 2, 401)
    clearance = {"r": np.where((t > 0.66) & (t < 1.1), 0.003, -0.001), "l": np.where((t > 0.11) & (t < 0.55), 0.02, -0.001)}
    add_clearances(ev, t, clearance, RULES)
    assert [round(c, 4) for c in ev.swing_clearance_m] == [0.02, 0.003]
    assert [(round(tt, 2), s) for tt, s, _ in ev.shuffles] == [(1.1, "r")]


# --- the walker ----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def walker():
    return Walker()


@pytest.fixture(scope="module")
def walk(walker):
    return walker.simulate(steps=10)


def test_the_default_walk_is_clean_and_its_summary_says_so(walker, walk):
    from gaitsim.walking.job import summarize

    assert walk.clean, walk.not_clean_because()
    s = summarize(walker, walk)
    assert (s["fell"], s["steps"], s["scuffs"], s["clean"]) == (False, 10, 0, True)
    assert len(s["strides"]) == 10 and [r["side"] for r in s["strides"]][:2] == ["l", "r"]
    complete = [r for r in s["strides"] if r["stance_pct"] is not None]
    assert len(complete) >= 7
    for r in complete:  # a walk: each stance longer than half the stride, so both feet share the floor
        assert 50 < r["stance_pct"] < 75 and 0 < r["double_support_pct"] < 30
        assert 0.3 < r["step_length_m"] < 1.0 and r["first_peak_bw"] > 0.8 and r["loading_rate_bw_s"] > 0
        assert r["peak_loading_rate_bw_s"] >= r["loading_rate_bw_s"] * (1 - 1e-9)  # the steepest 10 ms: at least the mean


def test_the_peak_loading_rate_sees_a_heel_transient_that_the_average_rate_does_not():
    from gaitsim.walking.job import _crossing, steepest_rise

    # SYNTHETIC vertical force (BW) on a 5 ms grid: a transient to 0.95 BW in 15 ms (63 BW/s), a dip to
    # 0.7, and the first peak of 1.25 BW 150 ms after the strike.
    t = np.arange(0.0, 0.3, 0.005)
    f = np.interp(t, [0.0, 0.015, 0.05, 0.15, 0.3], [0.0, 0.95, 0.7, 1.25, 0.9])
    j = int(np.argmax(f))
    t20, t80 = _crossing(t, f, 0.2 * f[j], 0, j + 1), _crossing(t, f, 0.8 * f[j], 0, j + 1)
    assert 0.6 * f[j] / (t80 - t20) < 10.0  # the 20-80 % average: as slow as the rise to the first peak
    assert steepest_rise(t, f, 0, j + 1) == pytest.approx(0.95 / 0.015, rel=1e-9)
    assert steepest_rise(t, f, 0, 2) != steepest_rise(t, f, 0, 2)  # shorter than the window: nan


def test_settings_scale_by_dynamic_similarity():
    from gaitsim.walking.subject import scale_settings

    s = load_walk_settings()
    M, L = 50 / 75, 1.5 / 1.8
    out = scale_settings(s, 50.0, 1.5, contact_exponent=2.0)
    assert out["joints"]["kp"][1] == pytest.approx(s["joints"]["kp"][1] * M * L)
    assert out["joints"]["kd"][2] == pytest.approx(s["joints"]["kd"][2] * M * L ** 1.5)
    assert out["velocity"]["speed_target"] == pytest.approx(s["velocity"]["speed_target"] * math.sqrt(L))
    assert out["initial"]["penetration"] == pytest.approx(s["initial"]["penetration"] * math.sqrt(M / L))
    assert out["steps"]["step_time_s"][1] == pytest.approx(s["steps"]["step_time_s"][1] * math.sqrt(L))
    assert out["fall"]["hip_min"] == pytest.approx(s["fall"]["hip_min"] * L)
    assert out["subject"] == {"body_mass_kg": 50.0, "height_m": 1.5}


def test_the_settings_subject_walks_unscaled_and_another_subject_scaled(walker):
    from gaitsim.core.model import load_model

    same = Walker(params=load_model("gait2d").default_parameters(75.0, 1.8))
    assert (same.mass_ratio, same.size_ratio) == (pytest.approx(1.0), pytest.approx(1.0))
    assert same.settings["joints"] == walker.settings["joints"] and same.traj.period_s == walker.traj.period_s
    small = Walker(params=load_model("gait2d").default_parameters(50.0, 1.5))
    assert small.size_ratio == pytest.approx(1.5 / 1.8) and small.mass_ratio == pytest.approx(50 / 75)
    assert small.traj.period_s == pytest.approx(walker.traj.period_s * math.sqrt(1.5 / 1.8))
    r = small.simulate(steps=10)
    assert r.clean, r.not_clean_because()
    assert abs(r.speed_m_s() - small.preferred_speed_m_s) < 0.15


def test_a_speed_changes_the_period_and_the_hip_excursion_as_documented(walker):
    """A gait of the caller's own (here the committed one, passed in) is scaled alone."""
    from gaitsim.walking.trajectories import load_trajectories

    fast = Walker(trajectories=load_trajectories(), speed_m_s=1.5)
    r = 1.5 / walker.preferred_speed_m_s
    e = walker.settings["speed_scaling"]["stride_exponent"]
    assert fast.traj.period_s == pytest.approx(walker.traj.period_s * r ** (e - 1))
    np.testing.assert_allclose(fast.traj.series["hip"].a, walker.traj.series["hip"].a * r ** e)
    np.testing.assert_allclose(fast.traj.series["knee"].a, walker.traj.series["knee"].a)
    assert fast.settings["velocity"]["speed_target"] == 1.5
    with pytest.raises(ValueError, match="speed must be 0.2 to 3 m/s"):
        Walker(speed_m_s=7.0)


@pytest.mark.parametrize("which", ["fast", "slow"])
def test_the_committed_gait_blends_into_its_companions_beyond_its_speed(walker, which):
    """Between the reference speed and a companion's (the fast one above, the slow one below), the
    committed gait's coefficients and period go over into the companion's in proportion; at the
    companion's speed it is that gait; on the other side of the reference speed that companion is
    not used at all, and at the reference speed neither is."""
    from gaitsim.walking.subject import blend, for_speed
    from gaitsim.walking.trajectories import FAST_FILE, SLOW_FILE, load_trajectories

    base, companion = load_trajectories(), load_trajectories(FAST_FILE if which == "fast" else SLOW_FILE)
    share = f"{which}_gait_share"
    v_ref = walker.preferred_speed_m_s
    assert (companion.speed_m_s > base.speed_m_s) == (which == "fast") and base.speed_m_s == pytest.approx(v_ref)
    at_companion = Walker(speed_m_s=companion.speed_m_s)
    assert getattr(at_companion, share) == 1.0
    for j in ("hip", "knee", "ankle"):
        np.testing.assert_allclose(at_companion.traj.series[j].vector(), companion.series[j].vector(), rtol=0, atol=1e-15)
    assert at_companion.traj.period_s == pytest.approx(companion.period_s, rel=1e-14)
    v = 0.5 * (v_ref + companion.speed_m_s)
    mid_walker = Walker(speed_m_s=v)
    mid = mid_walker.traj
    assert getattr(mid_walker, share) == pytest.approx(0.5) and getattr(walker, share) == 0.0
    s = walker.settings
    _, alone = for_speed(s, base, v, v_ref)
    _, there = for_speed(s, companion, v, companion.speed_m_s)
    expected = blend(alone, there, 0.5)
    for j in ("hip", "knee", "ankle"):
        np.testing.assert_allclose(mid.series[j].vector(), expected.series[j].vector(), rtol=1e-12)
        assert not np.allclose(mid.series[j].vector(), alone.series[j].vector())
    other_side = Walker(speed_m_s=v_ref - 0.2 if which == "fast" else v_ref + 0.2)
    assert getattr(other_side, share) == 0.0
    at_reference = Walker(speed_m_s=v_ref)
    assert at_reference.fast_gait_share == at_reference.slow_gait_share == 0.0
    for j in ("hip", "knee", "ankle"):
        assert np.array_equal(at_reference.traj.series[j].vector(), base.series[j].vector())


def test_a_companion_on_the_wrong_side_of_the_reference_speed_is_refused_by_name():
    from gaitsim.walking.subject import for_speed
    from gaitsim.walking.trajectories import FAST_FILE, SLOW_FILE, load_trajectories

    base, s = load_trajectories(), Walker().settings
    with pytest.raises(ValueError, match="faster gait .* not above"):
        for_speed(s, base, 1.5, base.speed_m_s, faster=load_trajectories(SLOW_FILE))
    with pytest.raises(ValueError, match="slower gait .* not below"):
        for_speed(s, base, 1.0, base.speed_m_s, slower=load_trajectories(FAST_FILE))


@pytest.mark.parametrize("speed", [0.85, 1.45, 1.6])
def test_slow_and_fast_walks_are_clean_and_keep_their_target_speed(speed):
    """Issue 9's speed tracking at its ends (the committed gait alone, scaled, walked 0.67 m/s with
    a scuff at 0.8 and 1.49 m/s at 1.6): 0.85 and 1.45 m/s lie between the gait and a companion,
    off the speeds study's grid."""
    r = Walker(speed_m_s=speed).simulate(steps=10)
    assert r.clean, r.not_clean_because()
    assert abs(r.speed_m_s() - speed) <= 0.05


def test_a_push_delivers_its_impulse_to_the_centre_of_mass(walker):
    """In the air (no contact, only internal joint torques beside gravity), the body's horizontal
    momentum changes by exactly the push's impulse: the external-force input at the HAT."""
    m = walker.model
    y = walker.initial_state()
    y[m.coordinate_names.index("hip_y")] += 2.0  # far above the floor
    push = Push(15.0, onset_s=0.05, duration_s=0.1)
    t = np.linspace(0.0, 0.2, 201)
    Y, stats, _ = walker.kernel.integrate(0.0, y, t, rtol=1e-9, atol=1e-10,
                                          push=(push.onset_s, push.duration_s, push.peak_force_N, 0.0))
    assert stats["status"] == 0
    com_x = np.array([m.points(row[:m.nx], walker.params)[m.point_names.index("com")][0] for row in Y])
    v = np.gradient(com_x, t)
    mass = m.body_mass(walker.params)
    assert mass * (v[-5] - v[5]) == pytest.approx(15.0, rel=2e-3)
    tt = np.linspace(0, 0.3, 30001)
    assert np.sum(push.force_N(tt)) * (tt[1] - tt[0]) == pytest.approx(15.0, rel=1e-4)


def test_push_arguments_are_checked():
    with pytest.raises(ValueError, match="duration_s 0.005-2 s"):
        Push(10.0, 1.0, duration_s=0.0)
    with pytest.raises(ValueError, match="impulse_Ns must be a finite number"):
        Push(float("nan"), 1.0)
    with pytest.raises(ValueError, match="push must be a gaitsim.walking.walker.Push"):
        Walker().simulate(steps=2, push=(10, 1))


def test_a_forward_push_speeds_the_walk_up_and_a_backward_one_slows_it(walker, walk):
    i = np.searchsorted(walk.time_s, 2.4)
    v0 = walk.states[i, walk.state_names.index("hip_x_rate")]
    for impulse, sign in ((15.0, 1), (-15.0, -1)):
        r = walker.simulate(steps=10, push=Push(impulse, 2.2))
        v = r.states[np.searchsorted(r.time_s, 2.4), r.state_names.index("hip_x_rate")]
        assert sign * (v - v0) > 0.05


# --- studies and the command line ------------------------------------------------------------------------

def test_perturbed_trajectories_are_reproducible_and_within_the_fraction(walker):
    from gaitsim.walking.studies import perturb_cases, perturbed

    a, b = perturbed(walker.traj, 7, 0.1), perturbed(walker.traj, 7, 0.1)
    for j in ("hip", "knee", "ankle"):
        np.testing.assert_array_equal(a.series[j].vector(), b.series[j].vector())
        ratio = a.series[j].vector() / walker.traj.series[j].vector()
        assert np.all(np.abs(ratio - 1) <= 0.1 + 1e-12) and np.any(np.abs(ratio - 1) > 0.01)
    assert perturb_cases(5, 0.1, 0) == perturb_cases(5, 0.1, 0) != perturb_cases(5, 0.1, 1)


def test_study_json_has_the_issue_keys(tmp_path, capsys):
    from gaitsim.cli import main

    assert main(["study", "perturb", "--draws", "3", "--processes", "1", "--json", "--out", str(tmp_path / "s")]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["study"] == "perturb" and len(result["cases"]) == 3
    for case in result["cases"]:
        assert {"perturbation_seed", "perturbation_fraction", "clean", "fell", "scuffs", "speed_m_s"} <= set(case)
    assert result["clean_fraction"] == pytest.approx(np.mean([c["clean"] for c in result["cases"]]))
    assert (tmp_path / "s" / "study_perturb.png").is_file() and (tmp_path / "s" / "run.json").is_file()


def test_a_study_walks_a_gait_of_ones_own(tmp_path, capsys):
    """--trajectories FILE: the study walks that gait (alone, as `gaitsim walk --trajectories` does),
    and its JSON names the file."""
    from gaitsim.cli import main
    from gaitsim.walking import studies
    from gaitsim.walking.trajectories import DEFAULT_FILE, load_trajectories
    from gaitsim.walking.walker import load_walk_settings

    own = DEFAULT_FILE.with_name("trajectories_winter_fit.toml")
    assert main(["study", "perturb", "--draws", "2", "--processes", "1", "--json", "--trajectories", str(own),
                 "--out", str(tmp_path / "s")]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["trajectories"] == str(own)
    expected = studies.run_cases(studies.perturb_cases(2), trajectories=load_trajectories(own), processes=1)
    committed = studies.run_cases(studies.perturb_cases(2), processes=1)
    assert [c["speed_m_s"] for c in result["cases"]] == [r["speed_m_s"] for r in expected]
    assert [r["speed_m_s"] for r in expected] != [r["speed_m_s"] for r in committed]
    gains = tmp_path / "gains.toml"
    gains.write_text("[velocity]\ngain = 0.2\n")
    assert main(["study", "perturb", "--draws", "2", "--processes", "1", "--json", "--settings", str(gains),
                 "--out", str(tmp_path / "g")]) == 0
    result = json.loads(capsys.readouterr().out)
    tuned = studies.run_cases(studies.perturb_cases(2), settings=load_walk_settings(gains), processes=1)
    assert result["settings"] == str(gains) and "trajectories" not in result
    assert [c["speed_m_s"] for c in result["cases"]] == [r["speed_m_s"] for r in tuned] != [
        r["speed_m_s"] for r in committed]
    bad = tmp_path / "bad.toml"
    bad.write_text("period_s = 1.0\n")
    assert main(["study", "speeds", "--trajectories", str(bad), "--out", str(tmp_path / "b")]) == 2
    assert main(["tune-walk", "--trajectories", str(bad), "--out", str(tmp_path / "t.toml")]) == 2
    assert main(["tune-walk", "--method", "compass", "--training", "starts", "--out", str(tmp_path / "t.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count(str(bad)) == 2 and "Traceback" not in err and not (tmp_path / "t.toml").exists()
    assert "--training starts is for --method cma" in err


def test_the_speeds_study_says_where_a_walk_settles_beside_its_mean():
    """A ten-step mean holds the start's transient; the last four steps are where the walk settles.
    The study reports both, and counts each against the tolerance."""
    from gaitsim.walking import studies
    from gaitsim.walking.job import stride_table

    case = studies.Case(target_speed_m_s=0.8)
    row = studies.run_case(case)
    walker = studies.walker_for(case)
    speeds = [s["speed_m_s"] for s in stride_table(walker, walker.simulate(steps=10))]
    assert row["steady_speed_m_s"] == pytest.approx(np.mean(speeds[-4:]), abs=1e-12)
    off = {**row, "steady_speed_m_s": row["target_speed_m_s"] + 0.06}
    on = {**row, "steady_speed_m_s": row["target_speed_m_s"] - 0.04}
    result = studies.summary("speeds", [off, on])
    assert [r["steady_tracked"] for r in result["cases"]] == [False, row["clean"]]
    assert result["steady_tracked_fraction"] == pytest.approx(0.5 if row["clean"] else 0.0)


@pytest.mark.parametrize("argv, says", [
    (["walk", "--push", "15"], "give IMPULSE@ONSET"),
    (["walk", "--push", "15@nan"], "must be finite"),
    (["walk", "--speed", "9"], "--speed"),
    (["walk", "--mass", "60", "--params", "p.toml"], "give either --params or --mass/--height"),
])
def test_walk_flags_are_checked(argv, says, capsys, tmp_path):
    from gaitsim.cli import main

    try:
        rc = main(argv + ["--out", str(tmp_path / "w")])
    except SystemExit as e:  # argparse's own refusal
        rc = e.code
    assert rc == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err


def test_walk_for_a_subject_writes_its_scaling(tmp_path):
    from gaitsim.walking.job import run_walk

    s = run_walk(tmp_path / "w", steps=4, animate=False, body_mass_kg=60.0, height_m=1.6, push=Push(5.0, 1.0))
    data = json.loads((tmp_path / "w" / "walk_summary.json").read_text())
    assert data["subject"]["leg_length_ratio"] == pytest.approx(1.6 / 1.8)
    assert data["push"]["impulse_Ns"] == 5.0 and {"fell", "steps", "scuffs", "clean", "strides"} <= set(data)
    assert s["target_speed_m_s"] == pytest.approx(load_walk_settings()["velocity"]["speed_target"] * math.sqrt(1.6 / 1.8))


def test_the_tuning_walks_are_not_the_studies_walks():
    """The search scores training walks that no study walks (speeds off the grid, other perturbation seeds)."""
    from gaitsim.walking import studies, tune

    train = tune.training_cases()
    study = studies.speed_cases() + studies.perturb_cases() + studies.subject_cases() + studies.start_cases()
    assert not ({c for c in train if c != studies.Case()} & set(study))
    seeds = {c.perturbation_seed for c in studies.perturb_cases()}
    assert not seeds & set(tune.TRAINING_PERTURBATIONS)
    with_starts = tune.training_cases("starts")
    assert with_starts[:len(train)] == train and not ({c for c in with_starts if c != studies.Case()} & set(study))
    assert sum(bool(c.from_standing) for c in with_starts) == 4 and not seeds & set(tune.TRAINING_MORE_PERTURBATIONS)
    with pytest.raises(ValueError, match="training set 'all'"):
        tune.training_cases("all")


def test_a_walk_scores_its_steps_cleanliness_speed_and_loading():
    from gaitsim.walking.tune import walk_score

    row = {"steps": 10, "clean": True, "speed_m_s": 1.3, "target_speed_m_s": 1.3, "scuffs": 0, "bounces": 0,
           "stutters": 0, "off_rhythm": 0, "shuffles": 0, "flights": 0, "first_peak_bw": 1.2, "stance_pct": 60.0,
           "double_support_pct": 20.0}
    assert walk_score(row) == pytest.approx(2.0)
    # a start's mean speed holds the start itself: not scored against the target
    assert walk_score({**row, "from_standing": True, "speed_m_s": 1.0}) == pytest.approx(2.0)
    assert walk_score({**row, "speed_m_s": 1.4}) == pytest.approx(1.0 - 4 * 0.07)  # outside the band: not clean
    assert walk_score({**row, "scuffs": 2, "clean": False}) == pytest.approx(0.8)
    assert walk_score({**row, "first_peak_bw": 2.3}) == pytest.approx(1.7)
    pushed = {**row, "push_impulse_Ns": 12.0, "speed_m_s": 1.0}
    assert walk_score(pushed) == pytest.approx(2.0)  # a pushed walk may go at its own speed


def test_the_footslap_study_softens_the_feet_it_says():
    from gaitsim.walking.studies import Case, footslap_cases, walker_for

    w = walker_for(Case(contact_damping_s_m=2.0, contact_stiffness_scale=0.25))
    default = Walker()
    assert w.system.settings["volumetric"]["a"] == 2.0
    assert w.system.settings["volumetric"]["k_v"] == pytest.approx(default.system.settings["volumetric"]["k_v"] / 4)
    assert w.settings["initial"]["penetration"] == pytest.approx(default.settings["initial"]["penetration"] * 2)
    assert len(footslap_cases()) == 12
