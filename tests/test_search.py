"""The gait search (gaitsim/search): its space file, objective, optimizers, executors, and a run that
loses nothing (kill -9, then --resume, ends where an uninterrupted run does)."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gaitsim.search import optimizers
from gaitsim.search.space import SearchSpaceError, load_space

ROOT = Path(__file__).resolve().parent.parent
GAITSIM = [sys.executable, "-m", "gaitsim.cli"]

# Three coefficients that matter to the cost (found by the greedy search's first moves), so short
# searches do move.
SMALL_SPACE = """
[parameters]
"knee.C0" = { lower = -0.55, upper = -0.30, scale = 0.02 }
"hip.B1" = { lower = 0.15, upper = 0.40, scale = 0.02 }
"ankle.A1" = { lower = 0.0, upper = 0.25, scale = 0.02 }
"""


@pytest.fixture
def small_space(tmp_path):
    path = tmp_path / "space.toml"
    path.write_text(SMALL_SPACE)
    return path


@pytest.fixture(scope="module")
def problem_small(tmp_path_factory):
    from gaitsim.search.objective import Problem
    from gaitsim.walking.trajectories import load_trajectories
    from gaitsim.walking.walker import load_walk_settings

    path = tmp_path_factory.mktemp("space") / "space.toml"
    path.write_text(SMALL_SPACE)
    traj, settings = load_trajectories(), load_walk_settings()
    return Problem(load_space(path, traj, settings), traj, settings)


# --- the space file -------------------------------------------------------------------------------

def test_the_default_space_is_every_fourier_coefficient_starting_at_the_committed_gait():
    from gaitsim.walking.trajectories import load_trajectories

    space = load_space()
    traj = load_trajectories()
    assert space.size == 33 and space.names[0] == "hip.C0"
    x_traj, _ = space.apply(space.start, traj, {})
    for j in ("hip", "knee", "ankle"):
        assert np.array_equal(x_traj.series[j].vector(), traj.series[j].vector())
    assert np.all(space.lower < space.start) and np.all(space.start < space.upper)


@pytest.mark.parametrize("entry, field, words", [
    ('"hip.D1" = { lower = 0.0, upper = 1.0, scale = 0.1 }', "parameters.hip.D1", "unknown parameter name"),
    ('"hip.A6" = { lower = 0.0, upper = 1.0, scale = 0.1 }', "parameters.hip.A6", "unknown parameter name"),
    ('"hip.C0" = { lower = 0.3, upper = 0.1, scale = 0.1 }', "parameters.hip.C0", "is not below the upper bound"),
    ('"hip.C0" = { lower = 0.0, upper = 0.3 }', "parameters.hip.C0.scale", "is missing"),
    ('"hip.C0" = { lower = 0.0, upper = 0.3, scale = -1.0 }', "parameters.hip.C0.scale", "must be positive"),
    ('"hip.C0" = { lower = 0.2, upper = 0.3, scale = 0.1 }', "parameters.hip.C0", "lies outside"),
    ('"hip.C0" = { lower = 0.0, upper = 0.3, scale = 0.1, step = 2 }', "parameters.hip.C0.step", "unknown key"),
    ('"settings.trunk.gain" = { lower = 0.0, upper = 1.0, scale = 0.1 }', "parameters.settings.trunk.gain",
     "no number trunk.gain"),
    ('"hip.C0" = { lower = "low", upper = 0.3, scale = 0.1 }', "parameters.hip.C0.lower", "must be a finite number"),
])
def test_a_bad_space_file_names_the_file_the_line_and_the_field(tmp_path, entry, field, words):
    path = tmp_path / "space.toml"
    path.write_text("# a space\n[parameters]\n" + entry + "\n")
    with pytest.raises(SearchSpaceError) as err:
        load_space(path)
    message = str(err.value)
    assert str(path) in message and "line 3" in message and f"'{field}'" in message and words in message


def test_an_empty_space_or_a_stray_table_is_refused(tmp_path):
    path = tmp_path / "space.toml"
    path.write_text("[parameters]\n")
    with pytest.raises(SearchSpaceError, match="'parameters': missing or empty"):
        load_space(path)
    path.write_text('[parameter]\n"hip.C0" = { lower = 0.0, upper = 0.3, scale = 0.1 }\n')
    with pytest.raises(SearchSpaceError, match="'parameter': unknown table"):
        load_space(path)


def test_a_settings_parameter_is_written_into_the_walk_settings(tmp_path):
    from gaitsim.walking.trajectories import load_trajectories
    from gaitsim.walking.walker import load_walk_settings

    path = tmp_path / "space.toml"
    path.write_text('[parameters]\n"settings.joints.kp[1]" = { lower = 500.0, upper = 1500.0, scale = 50.0 }\n'
                    '"settings.trunk.kp" = { lower = 500.0, upper = 2500.0, scale = 50.0, start = 1000.0 }\n')
    settings = load_walk_settings()
    space = load_space(path, load_trajectories(), settings)
    assert space.start[0] == settings["joints"]["kp"][1] and space.start[1] == 1000.0
    _, s = space.apply([700.0, 1200.0], load_trajectories(), settings)
    assert s["joints"]["kp"][1] == 700.0 and s["trunk"]["kp"] == 1200.0
    assert settings["joints"]["kp"][1] != 700.0  # the base is not changed


def test_the_cli_turns_a_bad_space_into_one_line(tmp_path):
    path = tmp_path / "space.toml"
    path.write_text('[parameters]\n"hip.C0" = { lower = 0.3, upper = 0.1, scale = 0.1 }\n')
    out = subprocess.run(GAITSIM + ["optimize", "--space", str(path), "--budget", "2", "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and str(path) in out.stderr and "lower bound" in out.stderr


# --- the optimizers, on a function whose minimum is known (no walks) ------------------------------

def _drive(opt, f, budget):
    n, best = 0, math.inf
    while n < budget and not opt.done:
        Z = opt.ask()
        values = [f(z) for z in Z]
        best = min(best, *values)
        n += len(Z)
        opt.tell(values)
    return n, best


def _bowl(z):  # separable, minimum 0 at (1.5, -2.25, 0.75)
    return float(np.sum((np.asarray(z) - np.array([1.5, -2.25, 0.75])) ** 2 * np.array([1.0, 3.0, 0.5])))


@pytest.mark.parametrize("method", ["pattern", "greedy"])
def test_the_pattern_searches_reach_the_minimum_of_a_bowl(method):
    lo, hi = np.full(3, -5.0), np.full(3, 5.0)
    opt = optimizers.make(method, np.zeros(3), lo, hi, delta=1.0, tolerance=1e-3)
    n, best = _drive(opt, _bowl, 5000)
    assert opt.done and best < 1e-5 and np.allclose(opt.z, [1.5, -2.25, 0.75], atol=1e-3)


def test_cmaes_reaches_the_minimum_of_a_bowl_and_keeps_its_bounds():
    lo, hi = np.full(3, -5.0), np.array([5.0, -2.5, 5.0])  # the minimum's second coordinate lies beyond a bound
    opt = optimizers.make("cma", np.zeros(3), lo, hi, seed=3, sigma=1.0)
    seen = []
    n, best = _drive(opt, lambda z: seen.append(np.array(z)) or _bowl(z), 3000)
    assert np.all(np.array(seen) >= lo - 1e-12) and np.all(np.array(seen) <= hi + 1e-12)
    assert best == pytest.approx(3 * 0.25 ** 2, abs=1e-4)  # on the bound: (0.25)^2 times its weight


def test_the_original_pattern_search_moves_all_improvements_together_the_greedy_one_at_once():
    # From the origin on the bowl, the first probe improves every coordinate: the original search
    # asks the combined point next; the greedy search has already moved the first coordinate.
    lo, hi = np.full(3, -5.0), np.full(3, 5.0)
    original = optimizers.make("pattern", np.zeros(3), lo, hi, delta=1.0)
    original.tell([_bowl(z) for z in original.ask()])
    probes = original.ask()
    assert len(probes) == 6
    original.tell([_bowl(z) for z in probes])
    combined = original.ask()
    assert len(combined) == 1 and np.array_equal(combined[0], [1.0, -1.0, 1.0])
    greedy = optimizers.make("greedy", np.zeros(3), lo, hi, delta=1.0)
    greedy.tell([_bowl(z) for z in greedy.ask()])
    trial = greedy.ask()
    greedy.tell([_bowl(z) for z in trial])
    assert np.array_equal(greedy.z, [1.0, 0.0, 0.0])  # taken at once
    push = greedy.ask()  # and pushed: the next two moves along it
    assert [p[0] for p in push] == [2.0, 3.0]


def test_a_bad_method_is_refused():
    with pytest.raises(ValueError, match="method must be one of"):
        optimizers.make("nelder", np.zeros(2), -np.ones(2), np.ones(2))


# --- the objective -------------------------------------------------------------------------------

def test_the_start_is_feasible_and_a_gait_that_falls_is_a_graded_record_not_an_exception():
    from gaitsim.search.objective import FELL, Problem, evaluate
    from gaitsim.walking.trajectories import load_trajectories
    from gaitsim.walking.walker import load_walk_settings

    problem = Problem(load_space(), load_trajectories(), load_walk_settings())
    start = evaluate(problem, problem.space.start)
    assert start["feasible"] and start["clean"] and start["reason"] == "feasible"
    assert 3.0 < start["cost_J_kg_m"] < 12.0 and start["objective"] >= start["cost_J_kg_m"]
    x = problem.space.start.copy()
    x[problem.space.names.index("hip.A1")] = problem.space.upper[problem.space.names.index("hip.A1")]
    bad = evaluate(problem, x)  # the hip's first harmonic at its bound: the gait pitches over
    assert bad["fell"] and not bad["feasible"] and bad["reason"].startswith("fell:")
    walker = problem.walker(x)
    asked = 10 * walker.settings["velocity"]["speed_target"] * walker.traj.period_s / 2
    assert bad["objective"] == pytest.approx(FELL + FELL * (1 - min(bad["distance_m"] / asked, 1.0)))
    assert FELL < bad["objective"] < 2 * FELL


def test_a_gait_outside_the_speed_band_is_recorded_with_its_reason(problem_small):
    import dataclasses

    from gaitsim.search.objective import UNFIT, evaluate

    narrow = dataclasses.replace(problem_small, speed_band_m_s=(1.4, 1.45))
    rec = evaluate(narrow, narrow.space.start)
    assert not rec["feasible"] and not rec["fell"] and "outside 1.4-1.45 m/s" in rec["reason"]
    assert rec["objective"] > UNFIT + rec["cost_J_kg_m"]


def test_the_loading_rate_is_recorded_and_held_only_when_asked(problem_small):
    import dataclasses

    from gaitsim.search.objective import evaluate

    free = evaluate(problem_small, problem_small.space.start)
    rate = free["peak_loading_rate_bw_s"]
    assert free["feasible"] and 5.0 < rate < 500.0 and free["loading_rate_bw_s"] > 0
    below = evaluate(dataclasses.replace(problem_small, loading_limit_bw_s=rate + 1.0), problem_small.space.start)
    assert below["objective"] == pytest.approx(free["objective"])  # under its limit: no term
    held = dataclasses.replace(problem_small, loading_limit_bw_s=rate - 10.0)
    rec = evaluate(held, held.space.start)
    assert rec["feasible"] and rec["objective"] == pytest.approx(free["objective"] + 10.0 * held.loading_weight)


def test_robustness_walks_make_a_gait_that_fails_them_infeasible_and_name_the_walk(problem_small):
    import dataclasses

    from gaitsim.search.objective import ROBUST_SETS, UNFIT, RobustWalk, evaluate

    robust = dataclasses.replace(problem_small, robust_walks=ROBUST_SETS["all"])
    start = evaluate(robust, robust.space.start)  # the committed gait walks them all (issue 9's studies)
    assert start["feasible"] and start["robust_failed"] == []
    shoved = dataclasses.replace(problem_small, robust_walks=(RobustWalk("shoved 150 N s", push_Ns=150.0, push_onset_s=2.1),))
    rec = evaluate(shoved, shoved.space.start)
    assert not rec["feasible"] and rec["reason"].startswith("not robust: shoved 150 N s: fell")
    assert rec["objective"] > UNFIT + rec["cost_J_kg_m"]


def _found(name, **problem):
    """The problem of the default space (options `problem`) and the point of a committed search result
    in it, found from the Winter fit with its gains (walk_winter_fit.toml), as its header's command says."""
    from gaitsim.search.objective import Problem
    from gaitsim.search.space import DEFAULT_FILE, base_value
    from gaitsim.walking.trajectories import WINTER_FIT_FILE, load_trajectories
    from gaitsim.walking.walker import load_walk_settings

    found = load_trajectories(DEFAULT_FILE.parent / name)
    base = load_trajectories(WINTER_FIT_FILE)
    gains = load_walk_settings(DEFAULT_FILE.parent / "walk_winter_fit.toml")
    problem = Problem(load_space(None, base, gains), base, gains, **problem)
    return problem, [base_value(n, found, problem.settings, "") for n in problem.space.names]


def test_the_committed_least_cost_gait_walks_cheaper_than_winter_and_lands_softer():
    from gaitsim.search.objective import evaluate

    problem, x = _found("trajectories_least_cost.toml")
    rec = evaluate(problem, x)
    assert rec["feasible"] and rec["clean"]
    assert rec["cost_J_kg_m"] < 4.48 and rec["peak_grf_y_bw"] <= 1.3  # Winter's own gait: 4.48 (report.winter_cost)
    assert evaluate(problem, problem.space.start)["cost_J_kg_m"] > 7.0  # the Winter fit's


def test_the_committed_robust_search_gait_is_cheaper_softer_and_walks_its_robustness_walks():
    from gaitsim.search.objective import ROBUST_SETS, evaluate

    problem, x = _found("trajectories_robust_search.toml", robust_walks=ROBUST_SETS["all"])
    rec = evaluate(problem, x)
    assert rec["feasible"] and rec["robust_failed"] == []
    assert rec["cost_J_kg_m"] < 6.5 and rec["peak_grf_y_bw"] <= 1.3  # the Winter fit: 7.66 and 2.27 BW


def test_the_committed_soft_landing_gait_lands_as_winter_at_its_target_speed():
    from gaitsim.search.objective import ROBUST_SETS, evaluate

    problem, x = _found("trajectories_soft_landing.toml", robust_walks=ROBUST_SETS["all"],
                        speed_band_m_s=(1.275, 1.375), loading_limit_bw_s=30.0, peak_weight=20.0)
    rec = evaluate(problem, x)
    assert rec["feasible"] and rec["robust_failed"] == []
    assert abs(rec["speed_m_s"] - 1.325) < 0.05 and rec["peak_grf_y_bw"] <= 1.3
    start = evaluate(problem, problem.space.start)  # the Winter fit
    assert rec["peak_loading_rate_bw_s"] < 0.5 * start["peak_loading_rate_bw_s"]
    assert rec["loading_rate_bw_s"] < start["loading_rate_bw_s"] and rec["cost_J_kg_m"] < start["cost_J_kg_m"] - 0.5


def test_the_committed_gait_meets_issue_9s_loading_targets_where_its_last_search_found_it():
    """The human-like gait, the default one: its header's last command, with its gains (walk.toml's
    since it is the default; they override every field that walk_winter_fit.toml does): the same robustness walks
    and soft terms score it feasible, and it lands as issue 9 asks (peaks at most 1.3 BW, loading
    rates at most 30 BW/s, stance 58-64 %, double support at least 15 %, joint angles within 6 deg
    RMS of Winter's)."""
    from gaitsim.core.datafolder import data_dir
    from gaitsim.search.objective import ROBUST_SETS, Problem, evaluate, reference_angles
    from gaitsim.search.space import DEFAULT_FILE, base_value
    from gaitsim.walking.trajectories import WINTER_FIT_FILE, load_trajectories
    from gaitsim.walking.walker import load_walk_settings

    if not (data_dir() / "winter-normative-gait").is_dir():
        pytest.skip("winter-normative-gait absent (set GAITSIM_DATA)")
    found = load_trajectories()
    soft = dict(speed_band_m_s=(1.275, 1.375), loading_limit_bw_s=25.0, loading_weight=0.2, peak_weight=40.0,
                stance_limit_pct=60.0, double_support_limit_pct=17.0, reference_angles=reference_angles())
    settings = load_walk_settings()
    problem = Problem(load_space(None, found, settings), found, settings, robust_walks=ROBUST_SETS["perturbed"], **soft)
    rec = evaluate(problem, [base_value(n, found, settings, "") for n in problem.space.names])
    assert rec["feasible"] and rec["robust_failed"] == [], rec["reason"]
    assert rec["peak_grf_y_bw"] <= 1.3 and rec["peak_loading_rate_bw_s"] <= 30.0 and rec["loading_rate_bw_s"] <= 30.0
    assert 58.0 <= rec["stride_stance_pct"] <= 64.0 and rec["double_support_pct"] >= 15.0
    assert rec["angle_rms_deg"] <= 6.0
    # the Winter fit with its gains (the default before): a foot slap, short stance
    committed, defaults = load_trajectories(WINTER_FIT_FILE), load_walk_settings(DEFAULT_FILE.parent / "walk_winter_fit.toml")
    start = evaluate(Problem(load_space(None, committed, defaults), committed, defaults, **soft),
                     [base_value(n, committed, defaults, "") for n in load_space(None, committed, defaults).names])
    assert start["peak_grf_y_bw"] > 2.0 and start["double_support_pct"] < 10.0
    # short of its limits, so the timing term is part of its objective; the Winter fit pays more of it
    assert 0.0 < rec["realism_penalty"] < start["realism_penalty"]


def test_the_timing_terms_cost_per_percentage_point_below_their_limits():
    from gaitsim.search.objective import Problem, timing_shortfall

    problem = Problem(None, None, {}, stance_limit_pct=60.0, double_support_limit_pct=17.0)
    assert timing_shortfall(problem, {"stride_stance_pct": 58.5, "double_support_pct": 18.0}) == pytest.approx(1.5)
    assert timing_shortfall(problem, {"stride_stance_pct": float("nan"), "double_support_pct": 10.0}) == pytest.approx(67.0)
    assert timing_shortfall(Problem(None, None, {}), {"stride_stance_pct": 40.0, "double_support_pct": 0.0}) == 0.0


@pytest.mark.parametrize("name, speed, peak_weight", [("trajectories_slow.toml", 0.8, 20.0),
                                                      ("trajectories_fast.toml", 1.6, 40.0)])
def test_the_committed_gaits_companions_are_what_their_search_commands_score_feasible(name, speed, peak_weight):
    """gaitsim optimize --speed V --robust pushes-perturbed with the human-like limits (their
    headers' last command): the start scaled to V, the band V -/+ 0.05; the companion walks in it
    cleanly, through the pushes and perturbed, and lands as issue 9 asks of the default walk, where
    the committed gait scaled to V alone does not."""
    import argparse

    from gaitsim.core.datafolder import data_dir
    from gaitsim.search.cli import problem_from
    from gaitsim.search.objective import evaluate
    from gaitsim.search.space import base_value
    from gaitsim.walking.trajectories import DEFAULT_FILE, load_trajectories

    if not (data_dir() / "winter-normative-gait").is_dir():
        pytest.skip("winter-normative-gait absent (set GAITSIM_DATA)")
    args = argparse.Namespace(trajectories=None, settings=None, space=None, speed_band=None, speed=speed,
                              cost="margaria", steps=10, robust="pushes-perturbed", loading_limit=25.0,
                              peak_weight=peak_weight, loading_weight=0.2, stance_min=60.0, double_support_min=17.0)
    problem = problem_from(args)
    assert problem.speed_band_m_s == pytest.approx((speed - 0.05, speed + 0.05))
    assert problem.trajectories.speed_m_s == speed and problem.settings["velocity"]["speed_target"] == speed
    found = load_trajectories(DEFAULT_FILE.with_name(name))
    assert problem.trajectories.period_s == found.period_s  # the search keeps the scaled period
    rec = evaluate(problem, [base_value(n, found, problem.settings, "") for n in problem.space.names])
    assert rec["feasible"] and rec["robust_failed"] == [], rec["reason"]
    assert abs(rec["speed_m_s"] - speed) < 0.05
    assert rec["peak_loading_rate_bw_s"] <= 31.0 and rec["double_support_pct"] >= 15.0
    assert 58.0 <= rec["stride_stance_pct"] <= 64.0 and rec["peak_grf_y_bw"] <= 1.35
    start = evaluate(problem, problem.space.start)  # the committed gait scaled to V alone
    assert not start["feasible"]


def test_winters_own_gait_costs_about_4_5_J_per_kg_m_under_margaria_and_basal():
    from gaitsim.core.datafolder import data_dir
    from gaitsim.search.report import winter_cost

    if not (data_dir() / "winter-normative-gait").is_dir():
        pytest.skip("winter-normative-gait absent (set GAITSIM_DATA)")
    w = winter_cost()
    assert 4.2 < w["cost_J_kg_m"] < 4.8  # measured outside the package: about 4.5


# --- executors and runs --------------------------------------------------------------------------

def _search(problem, executor, out=None, budget=14, method="greedy"):
    from gaitsim.search.run import optimize

    try:
        return optimize(problem, method, budget, out, executor, seed=2, progress=False, write_outputs=False)
    finally:
        executor.close()


def test_the_same_search_gives_the_same_result_on_every_executor(problem_small):
    from gaitsim.search.executors import DaskExecutor, ProcessExecutor, SerialExecutor

    serial = _search(problem_small, SerialExecutor())
    processes = _search(problem_small, ProcessExecutor(2))
    dask = _search(problem_small, DaskExecutor(workers=2))
    key = [(r["index"], r["params_vector"], r["objective"]) for r in serial.evaluations]
    assert len(key) == 14 and serial.best["objective"] < serial.evaluations[0]["objective"]  # it moved
    assert [(r["index"], r["params_vector"], r["objective"]) for r in processes.evaluations] == key
    assert [(r["index"], r["params_vector"], r["objective"]) for r in dask.evaluations] == key


def _dies_once(problem, x, marker=None):
    """An evaluation whose worker process dies the first time (a lost worker), then walks."""
    from gaitsim.search.objective import evaluate

    marker = Path(os.environ["GAITSIM_TEST_MARKER"])
    if not marker.exists():
        marker.write_text("died")
        os._exit(1)
    return evaluate(problem, x)


def test_a_lost_worker_process_is_retried_not_lost(problem_small, tmp_path, monkeypatch, capsys):
    from gaitsim.search.executors import ProcessExecutor

    monkeypatch.setenv("GAITSIM_TEST_MARKER", str(tmp_path / "marker"))
    ex = ProcessExecutor(2)
    points = [problem_small.space.start] * 3
    try:
        got = dict(ex.completed(_dies_once, problem_small, points))
    finally:
        ex.close()
    assert sorted(got) == [0, 1, 2] and all(r["feasible"] for r in got.values())
    assert "worker process was lost" in capsys.readouterr().err


def test_a_lost_dask_worker_is_replaced_and_its_walks_run_again(problem_small, tmp_path, monkeypatch):
    import cloudpickle

    from gaitsim.search.executors import DaskExecutor

    monkeypatch.setenv("GAITSIM_TEST_MARKER", str(tmp_path / "marker"))  # before the workers start: they inherit it
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers need not import the tests
    try:
        ex = DaskExecutor(workers=2)
        try:
            got = dict(ex.completed(_dies_once, problem_small, [problem_small.space.start] * 3))
        finally:
            ex.close()
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert (tmp_path / "marker").is_file()  # a worker did die
    assert sorted(got) == [0, 1, 2] and all(r["feasible"] for r in got.values())


def test_a_run_folder_is_not_overwritten_and_a_resume_must_match(problem_small, tmp_path):
    import dataclasses

    from gaitsim.search.executors import SerialExecutor
    from gaitsim.search.run import SearchRunError, optimize

    out = tmp_path / "run"
    _search(problem_small, SerialExecutor(), out, budget=3)
    with pytest.raises(SearchRunError, match="holds a search; pass --resume"):
        optimize(problem_small, "greedy", 3, out, SerialExecutor(), seed=2, progress=False)
    other = dataclasses.replace(problem_small, speed_band_m_s=(1.0, 1.5))
    with pytest.raises(SearchRunError, match="field 'speed_band_m_s'"):
        optimize(other, "greedy", 3, out, SerialExecutor(), seed=2, resume=True, progress=False)
    softer = dataclasses.replace(problem_small, loading_limit_bw_s=30.0)  # another objective, another search
    with pytest.raises(SearchRunError, match="field 'soft_terms'"):
        optimize(softer, "greedy", 3, out, SerialExecutor(), seed=2, resume=True, progress=False)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(SearchRunError, match="files that no search wrote"):
        optimize(problem_small, "greedy", 3, foreign, SerialExecutor(), progress=False)


def test_a_search_killed_with_kill_9_and_resumed_ends_as_an_uninterrupted_one(small_space, tmp_path):
    args = ["optimize", "--method", "cma", "--popsize", "6", "--budget", "37", "--executor", "serial",
            "--space", str(small_space), "--seed", "5", "--json"]
    whole = tmp_path / "whole"
    done = subprocess.run(GAITSIM + args + ["--out", str(whole)], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    cut = tmp_path / "cut"
    proc = subprocess.Popen(GAITSIM + args + ["--out", str(cut)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            cwd=ROOT)
    log = cut / "evaluations.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and (not log.is_file() or len(log.read_text().splitlines()) < 16):
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    logged = len(log.read_text().splitlines())
    assert 16 <= logged < 37, "the search was not killed mid-way"
    again = subprocess.run(GAITSIM + args + ["--out", str(cut), "--resume"], capture_output=True, text=True, cwd=ROOT)
    assert again.returncode == 0, again.stderr
    a = json.loads((whole / "result.json").read_text())
    b = json.loads((cut / "result.json").read_text())
    assert a["evaluations"] == b["evaluations"] == 37
    assert a["best"]["params_vector"] == b["best"]["params_vector"] and a["best"]["objective"] == b["best"]["objective"]
    lines = [json.loads(x) for x in (cut / "evaluations.jsonl").read_text().splitlines()]
    assert [r["index"] for r in lines] == list(range(37))  # nothing lost, nothing twice
    assert (cut / "best_trajectories.toml").is_file() and (cut / "best_walk" / "ground_reactions.png").is_file()


def test_the_best_files_walk_as_the_search_scored_them(problem_small, tmp_path):
    from gaitsim.search.executors import SerialExecutor
    from gaitsim.search.run import write_best_files
    from gaitsim.walking.trajectories import load_trajectories
    from gaitsim.walking.walker import Walker, load_walk_settings

    r = _search(problem_small, SerialExecutor(), budget=10)
    tpath, spath = write_best_files(problem_small, r.best, tmp_path, "test")
    walk = Walker(load_walk_settings(spath), load_trajectories(tpath)).simulate(steps=10)
    assert walk.clean and walk.speed_m_s() == pytest.approx(r.best["speed_m_s"], rel=1e-6)


def test_compare_search_reports_every_method_from_the_same_start(tmp_path):
    out = subprocess.run(GAITSIM + ["compare-search", "--budget", "8", "--executor", "serial", "--json",
                                    "--space", str(_write(tmp_path / "s.toml", SMALL_SPACE)),
                                    "--out", str(tmp_path / "cmp")], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert [m["name"] for m in report["methods"]] == ["pattern", "greedy", "cma"]
    for m in report["methods"]:
        assert set(m) >= {"name", "cost_reduction_pct", "evaluations_to_best", "fall_fraction", "best_cost_J_kg_m",
                          "speed_m_s", "peak_grf_y_bw", "stance_fraction", "angle_rms_deg", "loading_rate_bw_s",
                          "peak_loading_rate_bw_s"}
        assert m["evaluations"] == 8
    assert 4.0 < report["winter_cost_J_kg_m"] < 5.0
    assert (tmp_path / "cmp" / "compare.png").is_file()


def _write(path, text):
    path.write_text(text)
    return path
