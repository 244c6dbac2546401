"""The walk's numerics: converged by default, the reduced Newton matrix, the dense output, the
vectorized post-processing (issue: walking at 500x real time, converged)."""
import numpy as np
import pytest

from gaitsim.studies.bench import _walk_errors, _walk_signals
from gaitsim.studies.drop import drop_system, output_times
from gaitsim.walking.walker import Walker, load_walk_settings


@pytest.fixture(scope="module")
def walker():
    return Walker()


def test_the_default_walk_agrees_with_a_tight_reference(walker):
    """The default walk, row by row against the same walk at rtol 1e-9 with a fresh Jacobian every
    step (about 2 s): the hip's path within 1 mm, the ground reactions within 2 % BW RMS (the
    plotting accuracy the issue asks for; measured 0.03 mm and 0.13 % BW). At the earlier default
    (rtol 1e-4, a Jacobian kept 20 steps, cubic Hermite output) the hip was 1.3-2.6 mm off and the
    horizontal reaction 24 % BW, chattering between the steps."""
    walk = walker.simulate(steps=10)
    tight = Walker(load_walk_settings(overrides={"integration": {"rtol": 1e-9, "atol": 1e-10, "jacobian_max_age": 1,
                                                                 "max_wall_s": 300.0}}))
    ref = tight.simulate(duration_s=float(walk.time_s[-1]))
    n = min(len(ref.time_s), len(walk.time_s))
    np.testing.assert_allclose(ref.time_s[:n], walk.time_s[:n])
    hip_mm, grf_pct = _walk_errors(walker, walk.states[:n], _walk_signals(walker, ref.states[:n]))
    assert hip_mm < 1.0, hip_mm
    assert grf_pct < 2.0, grf_pct
    assert walk.clean
    # The reference stops at the default's last heel strike, so it may count that one or not.
    strikes = [t for t, _ in walk.gait.steps][:ref.steps]
    assert ref.steps >= 9 and np.max(np.abs(np.array(strikes) - [t for t, _ in ref.gait.steps])) < 2e-3


def test_the_error_estimate_sees_a_reused_jacobian(walker):
    """A Jacobian kept 20 steps: the error estimate, filtered only through a Jacobian of the step's
    own state, still holds the walk's hip within 1 mm of the reference at rtol 5e-5 (0.4 mm
    measured). Filtered through the reused Jacobian as well, the estimate was met at every step
    while the hip ended 2.6 mm off."""
    y0 = walker.initial_state()
    t = np.arange(0.0, 5.3, 0.005)
    ref = walker.kernel.integrate(0.0, y0, t, rtol=1e-9, atol=1e-10, h_max=0.01, jacobian_max_age=1,
                                  max_wall_s=300.0)[0]
    Y = walker.kernel.integrate(0.0, y0, t, rtol=5e-5, atol=5e-6, h_max=0.01, jacobian_max_age=20)[0]
    hip_mm, grf_pct = _walk_errors(walker, Y, _walk_signals(walker, ref))
    assert hip_mm < 1.0 and grf_pct < 2.0, (hip_mm, grf_pct)


def test_the_reduced_newton_matrix_gives_the_full_matrix_solution(walker):
    """Solving the stages for the rates alone (q' = u gives the positions' part) is the same method:
    at a tight tolerance both end where the other does, on a walk (1.5 s) and on the drop test."""
    y0 = walker.initial_state()
    t = np.arange(0.0, 1.5, 0.005)
    runs = [walker.kernel.integrate(0.0, y0, t, rtol=1e-8, atol=1e-9, jacobian_max_age=1, reduced_newton=r)[0]
            for r in (True, False)]
    assert np.all(np.isfinite(runs[0])) and np.all(np.isfinite(runs[1]))
    assert np.max(np.abs(runs[0][:, :2] - runs[1][:, :2])) < 2e-6  # m, the hip
    system, y = drop_system(normal="impact")
    t = output_times(1.0)
    drops = [system.kernel.integrate(0.0, y, t, rtol=1e-9, atol=1e-9, reduced_newton=r)[0] for r in (True, False)]
    assert np.max(np.abs(drops[0] - drops[1])) < 1e-5


def test_the_reduced_matrix_saves_factorization_work(walker):
    """The same walk at the default tolerance: as many steps within a few per cent either way (the
    step sizes follow the same error estimate), so the saving is the smaller matrix, not fewer steps."""
    y0 = walker.initial_state()
    t = np.arange(0.0, 2.0, 0.005)
    stats = [walker.kernel.integrate(0.0, y0, t, rtol=5e-5, atol=5e-6, jacobian_max_age=5, reduced_newton=r)[1]
             for r in (True, False)]
    assert abs(stats[0]["steps"] - stats[1]["steps"]) <= 0.05 * stats[1]["steps"]


def test_rates_in_the_output_follow_the_positions(walker):
    """The dense output's rates are the time derivative of its positions' cubic, so between the
    steps the rates integrate to the positions: over the walk's output the trapezoid of the
    rates matches the change of the positions to the output step's second order."""
    walk = walker.simulate(steps=4)
    nq = walker.model.nq
    q, u, t = walk.states[:, :nq], walk.states[:, nq:2 * nq], walk.time_s
    dq = np.diff(q, axis=0)
    trapezoid = 0.5 * (u[1:] + u[:-1]) * np.diff(t)[:, None]
    # At 5 ms the trapezoid's own error, h^3 u'' / 12, allows a few tenths of a mm per row in a swing.
    assert np.percentile(np.abs(dq - trapezoid)[:, :2], 99) < 5e-4


def test_contact_kinematics_along_rows_is_the_row_by_row_kernel(walker):
    model, params = walker.model, walker.params
    walk = walker.simulate(steps=2)
    X = walk.states[::7, :model.nx]
    batch = model.kernel.contact_kinematics_along(X, params)
    for i in range(len(X)):
        np.testing.assert_array_equal(batch[i], model.contact_kinematics(X[i], params))
    with pytest.raises(ValueError, match="rows of 18 floats"):
        model.kernel.contact_kinematics_along(X[:, :5], params)
    with pytest.raises(ValueError, match="complex"):
        model.kernel.contact_kinematics_along(X + 0j, params)
    assert model.kernel.contact_kinematics_along(X[:0], params).shape == (0, model.kernel.ncontact, model.kernel.nkin)


def test_the_strongest_pydy_peer_integrates_the_same_drop(tmp_path):
    """The drop race's PyDy peer with the contact laws inside the symbolic equations (modelgen.bench,
    mode drop-symbolic: derive, PyDy's Cython generator, LSODA; about 15 s) follows the same drop as
    our integrator at a tight tolerance: the race compares equal systems."""
    import json
    import subprocess
    import sys

    pytest.importorskip("pydy")
    from gaitsim.studies.bench import ROOT, drop_peer_request
    from gaitsim.studies.drop import reference_run, relative_error, signals

    system, y0 = drop_system(normal="impact", friction="coulomb")
    t = np.linspace(0.0, 0.6, 301)  # the first touchdowns are within it
    npz = tmp_path / "peer.npz"
    request = drop_peer_request(system, y0, t, "drop-symbolic", [1e-9], 1, npz)
    proc = subprocess.run([sys.executable, "-m", "modelgen.bench"], input=json.dumps(request), capture_output=True,
                          text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    peer = json.loads(proc.stdout.strip().splitlines()[-1])
    assert peer["runs"][0]["ok"]
    theirs = signals(system, np.load(npz)["1e-09"])
    ours = signals(system, reference_run(system, y0, t).y)
    assert ours["heel_r_force"].max() > 100.0  # the heel did land in the window
    for key in ours:
        assert relative_error(theirs[key], ours[key]) < 1e-5, key


def test_the_walk_bench_splits_the_time_before_and_after_the_analytic_jacobian():
    """gaitsim bench walk without its race (four walks on the pool, one repeat; about 10 s): the
    default walk's split counts no Jacobian columns among its right-hand sides, the same walk with
    its Jacobian by differences (the before) counts 22 per Jacobian, and both take the same steps
    within a few percent."""
    from gaitsim.studies.bench import bench_walk, format_walk

    r = bench_walk(repeats=1, walks=4, with_peers=False, progress=False)
    now, before = r["time_split"], r["time_split_differences"]
    assert now["jacobian"] == "analytic" and before["jacobian"] == "differences"
    assert now["rhs_evals_jacobian"] == 0 and now["jacobian_us"] > 0
    assert before["rhs_evals_jacobian"] == before["jacobians"] * 22
    assert now["rhs_evals"] < 0.5 * before["rhs_evals"]
    assert abs(now["steps"] - before["steps"]) <= 0.05 * before["steps"]
    assert r["walk_error_mm"] < 1.0 and r["walks_fell"] == 0
    assert "by differences (before)" in format_walk(r)
