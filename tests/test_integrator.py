"""The C integrator: accuracy against references, events, failure modes, memory, backends."""
import tracemalloc

import numpy as np
import pytest

from gaitsim.core.contact import ContactSystem
from gaitsim.studies.drop import drop_system, output_times, relative_error, signals
from gaitsim.core.simulate import BACKENDS, simulate


@pytest.fixture(scope="module")
def drop():
    return drop_system(normal="impact")


@pytest.fixture(scope="module")
def drop_reference(drop):
    system, y0 = drop
    t = output_times(2.0)
    return t, simulate(system, y0, t, "gaitsim", rtol=1e-12, atol=1e-12)


def test_free_flight_matches_a_high_order_explicit_reference(model, params):
    """No contact (launched upward): compare with scipy's DOP853 at 1e-13 on the bare model."""
    from scipy.integrate import solve_ivp

    system = ContactSystem(model, params, passive_joints=False)
    x0 = model.state(hip_y=2.0, hip_y_rate=1.0, hip_r=0.3, knee_r=-0.4, hip_r_rate=2.0, knee_l_rate=-3.0)
    t = np.linspace(0, 0.5, 51)
    p = np.asarray(params)
    ref = solve_ivp(lambda _, x: model.rhs(0, x, model.inputs(), p), (0, 0.5), x0, method="DOP853",
                    rtol=1e-13, atol=1e-13, t_eval=t).y.T
    for rtol, bound in ((1e-6, 1e-4), (1e-9, 1e-7)):
        r = simulate(system, x0, t, "gaitsim", rtol=rtol, atol=rtol)
        assert r.ok and not r.events
        err = np.max(np.abs(r.y - ref))
        assert err < bound, (rtol, err)


def test_drop_agrees_with_cvode_at_tight_tolerance(drop, drop_reference):
    system, y0 = drop
    t, ref = drop_reference
    assert ref.ok, ref.message
    cv = simulate(system, y0, t, "cvode", rtol=1e-11, atol=1e-11)
    assert cv.ok, cv.message
    ours, theirs = signals(system, ref.y), signals(system, cv.y)
    for name in ours:
        assert relative_error(theirs[name], ours[name]) < 1e-7, name


def test_error_falls_with_the_tolerance(drop, drop_reference):
    system, y0 = drop
    t, ref = drop_reference
    errors = []
    for rtol in (1e-5, 1e-7, 1e-9):
        r = simulate(system, y0, t, "gaitsim", rtol=rtol, atol=rtol)
        assert r.ok
        errors.append(relative_error(signals(system, r.y)["hip_x"], signals(system, ref.y)["hip_x"]))
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-5, errors


def test_contact_onsets_and_losses_are_located_events(drop, drop_reference):
    system, y0 = drop
    t, ref = drop_reference
    assert ref.events, "the drop must touch down"
    first_time, first_contact, kind = ref.events[0]
    assert kind == "onset"
    # At a located event the sphere's lowest point is at the floor, to round-off.
    dense = simulate(system, y0, [0.0, first_time], "gaitsim", rtol=1e-12, atol=1e-12)
    assert abs(system.clearance(dense.y[-1])[system.model.index("contact", first_contact)]) < 1e-9
    # Each contact alternates onset, loss, onset, ...
    for c in system.model.contact_names:
        kinds = [k for _, name, k in ref.events if name == c]
        assert all(a != b for a, b in zip(kinds, kinds[1:])), (c, kinds)


def test_statistics_are_reported(drop):
    system, y0 = drop
    r = simulate(system, y0, output_times(1.0), "gaitsim", rtol=1e-6)
    for key in ("steps", "rejected", "rhs_evals", "jacobians", "factorizations", "events"):
        assert r.stats[key] >= 0
    assert r.stats["rhs_evals"] > r.stats["steps"] > 0 and r.stats["factorizations"] > 0


@pytest.mark.parametrize("limits, status", [({"max_steps": 50}, "step limit"), ({"max_wall_s": 1e-7}, "wall-time limit")])
def test_caps_end_the_run_with_a_status_not_a_hang(drop, limits, status):
    system, y0 = drop
    y, stats, _ = system.kernel.integrate(0.0, y0, output_times(10.0), rtol=1e-12, atol=1e-12, **limits)
    assert stats["status_name"] == status and "reached at t =" in stats["message"]
    assert stats["t_reached"] < 10.0
    assert np.isnan(y[-1]).all() and np.isfinite(y[0]).all()


def test_bad_parameters_fail_with_a_message(model, params):
    bad = np.asarray(params).copy()
    bad[model.param_names.index("I_foot_r")] = -1.0  # mass matrix not positive definite
    system = ContactSystem(model, bad)
    r = simulate(system, system.initial_state(model.state(hip_y=1.0)), [0.0, 1.0], "gaitsim")
    assert not r.ok and "right-hand side failed" in r.message and "not positive definite" in r.message
    nan = np.asarray(params).copy()
    nan[model.param_names.index("m_hat")] = np.nan
    with pytest.raises(ValueError, match=r"params\[1\] \(m_hat\) is nan: parameters must be finite"):
        ContactSystem(model, nan)


def test_bad_requests_are_value_errors(drop):
    system, y0 = drop
    with pytest.raises(ValueError, match="backend must be one of"):
        simulate(system, y0, [0, 1], "euler")
    with pytest.raises(ValueError, match="strictly increasing"):
        simulate(system, y0, [0, 1, 1], "gaitsim")
    with pytest.raises(ValueError, match="y0 must have 18 entries"):
        simulate(system, y0[:5], [0, 1], "gaitsim")


def test_memory_grows_with_outputs_not_steps(drop):
    """A 10-s run at 1e-11 takes ~4e4 steps: its memory is the output array and the (fixed-size,
    4096-entry) event log, never a per-step record."""
    system, y0 = drop
    peaks = {}
    for n in (11, 10001):
        tracemalloc.start()
        r = simulate(system, y0, np.linspace(0, 10, n), "gaitsim", rtol=1e-11, atol=1e-11)
        peaks[n] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert r.ok and r.stats["steps"] > 20000
    assert peaks[11] < 128 * 1024, peaks
    assert peaks[10001] < 10001 * (system.ny + 2) * 8 + 128 * 1024, peaks  # states and output times


@pytest.mark.parametrize("backend", [b for b in BACKENDS if b != "gaitsim"])
def test_every_backend_runs_the_same_system(drop, drop_reference, backend):
    system, y0 = drop
    t_ref, ref = drop_reference
    t = t_ref[:501]  # 0.5 s: landing and the first bounce
    r = simulate(system, y0, t, backend, rtol=1e-8, atol=1e-8)
    assert r.ok, r.message
    assert relative_error(signals(system, r.y)["hip_x"], signals(system, ref.y[:501])["hip_x"]) < 1e-4


def test_the_make_run_job_writes_its_files_and_comes_to_rest_on_its_feet(tmp_path):
    from gaitsim.studies.drop import run_job

    summary = run_job(tmp_path, quiet=True)
    for name in ("trajectory.npz", "summary.json", "drop.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert summary["final_total_vertical_force_bw"] == pytest.approx(1.0, abs=0.01)  # at rest: the floor carries the weight
    assert summary["first_touch_s"] == pytest.approx(np.sqrt(2 * 0.05 / 9.81), rel=1e-6)  # free fall from 5 cm
    assert summary["peak_total_vertical_force_bw"] > 1.5
    assert 0.9 < summary["final_hip_height_m"] < 1.0


def test_convergence_table_rows_have_the_published_keys():
    from gaitsim.studies.convergence import markdown, run_convergence

    result = run_convergence(contacts=("impact",), backends=("gaitsim", "scipy-lsoda"), tolerances=(1e-5, 1e-7),
                             duration=0.5, progress=False)
    keys = {"backend", "contact", "rtol", "wall_s", "err_hip_x", "err_ankle_angle", "err_heel_force"}
    assert len(result["rows"]) == 4 and all(keys <= set(r) for r in result["rows"])
    gs = [r for r in result["rows"] if r["backend"] == "gaitsim"]
    assert gs[1]["err_hip_x"] < gs[0]["err_hip_x"]
    assert "| impact | gaitsim | 1e-05 |" in markdown(result)


def test_simultaneous_touchdowns_are_each_an_event(sled):
    """A sled dropped flat: both spheres touch at the same instant; both onsets are logged."""
    system = ContactSystem(sled, sled.default_parameters(), passive_joints=False)
    y0 = system.initial_state(sled.state(sled_y=0.1 + sled.default_parameters()["front_radius"]))
    _, stats, (times, index, direction) = system.kernel.integrate(0.0, y0, [0.0, 0.2], rtol=1e-9, atol=1e-9)
    assert stats["status"] == 0
    assert sorted(index[:2]) == [0, 1] and np.all(direction[:2] < 0)
    assert times[0] == pytest.approx(times[1], abs=1e-12) == pytest.approx(np.sqrt(2 * 0.1 / 9.81), rel=1e-8)


def test_a_fixed_step_cap_still_ends_exactly_at_the_last_output(sled):
    system = ContactSystem(sled, sled.default_parameters(), passive_joints=False)
    y0 = system.initial_state(sled.state(sled_y=50.0, sled_x_rate=1.0))  # in flight all along (falls 19.6 m)
    y, stats, _ = system.kernel.integrate(0.0, y0, [0.0, 1.0, 2.0], rtol=1e-9, atol=1e-9, h_init=0.025, h_max=0.025)
    assert stats["status"] == 0, stats["message"]
    np.testing.assert_allclose(y[-1, 0], 2.0, rtol=1e-9)  # x = v t


def test_an_event_that_starts_exactly_on_the_floor_is_found_at_the_start(sled):
    system = ContactSystem(sled, sled.default_parameters(), passive_joints=False)
    y0 = system.initial_state(sled.state(sled_y=sled.default_parameters()["front_radius"]))  # touching, falling
    _, stats, (times, index, direction) = system.kernel.integrate(0.0, y0, [0.0, 0.2], rtol=1e-8, atol=1e-8)
    assert stats["status"] == 0
    assert len(times) >= 2 and times[0] < 1e-6 and direction[0] < 0


def test_non_positive_tolerances_are_refused(drop):
    system, y0 = drop
    with pytest.raises(ValueError, match="rtol and atol must be positive"):
        simulate(system, y0, [0, 1], "gaitsim", rtol=1e-6, atol=0.0)
