"""The API boundary ("nothing lost, nothing silent"): every entry point refuses what it cannot run
with a ValueError naming the argument, caps always apply so nothing runs for ever, and objects
holding C state are safe to share between threads. Each finding of the issue has a test here."""
import multiprocessing
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import event, given
from hypothesis import strategies as st

from gaitsim import _sim
from gaitsim.core.contact import ContactSystem
from gaitsim.core.model import load_model
from gaitsim.core.simulate import simulate


@pytest.fixture(scope="module")
def foot():
    """A free rigid foot (6 states) dropped 5 cm onto volumetric contact: a few hundred cheap steps."""
    model = load_model("foot_rigid2")
    system = ContactSystem(model, model.default_parameters(), "volumetric", "coulomb", passive_joints=False)
    return system, system.initial_state(model.state(ankle_y=0.12, ankle_x_rate=0.5))


@pytest.fixture(scope="module")
def toe():
    """foot_toe with bristle friction: the driven-foot integrator's system."""
    model = load_model("foot_toe")
    return ContactSystem(model, model.default_parameters(), "volumetric", "bristle")


@pytest.fixture(scope="module")
def walker():
    from gaitsim.walking.walker import Walker

    return Walker()


def _bounded(fn, seconds=20.0):
    """fn() in a forked child, killed if it is still running after `seconds` (so a test of a hang
    cannot hang itself). Returns ("returned", "") or ("raised", exception type, message)."""
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()

    def child():
        try:
            fn()
            queue.put(("returned", ""))
        except Exception as exc:  # reported to the parent, which judges it
            queue.put(("raised", type(exc).__name__, str(exc)))

    proc = ctx.Process(target=child, daemon=True)
    start = time.perf_counter()
    proc.start()
    proc.join(seconds)
    if proc.is_alive():
        proc.kill()
        proc.join()
        pytest.fail(f"still running after {seconds:g} s: the call hangs")
    outcome = queue.get(timeout=5)
    assert time.perf_counter() - start < seconds
    return outcome


# --- silent wrong results -------------------------------------------------------------------------

def test_a_state_holding_inf_is_refused_naming_the_entry(foot):
    system, y0 = foot
    y = y0.copy()
    y[1] = np.inf
    with pytest.raises(ValueError, match=r"^y0\[1\] \(ankle_y\) is inf: the state must be finite$"):
        simulate(system, y, [0.0, 0.1])
    with pytest.raises(ValueError, match=r"^y0\[1\] \(ankle_y\) is inf: the state must be finite$"):
        system.kernel.integrate(0.0, y, [0.0, 0.1])


def test_ok_is_true_only_with_finite_states(foot):
    """A finite state whose motion overflows is a failure, never ok with NaN rows."""
    system, y0 = foot
    y = y0.copy()
    y[5] = 1e200  # the foot's spin: its centripetal terms (omega^2) overflow
    with pytest.raises(ValueError, match=r"y0\[5\] \(foot_angle_rate\) = 1e\+200: beyond 1e\+06"):
        simulate(system, y, [0.0, 0.1], max_wall_s=5.0)  # no body on the ground spins so
    out, stats, _ = system.kernel.integrate(0.0, y, [0.0, 0.1], max_wall_s=5.0)  # the C entry, unguarded by that
    assert stats["status"] != 0 and np.isnan(out[1:]).all(), stats["message"]


def test_a_complex_state_is_refused_not_cast(foot):
    system, y0 = foot
    with pytest.raises(ValueError, match=r"^y0 is complex: it must hold real numbers$"):
        simulate(system, y0 + 0j, [0.0, 0.1])
    with pytest.raises(ValueError, match="t_out is complex"):
        simulate(system, y0, np.array([0.0, 0.1]) + 1e-3j)
    with pytest.raises(ValueError, match="rtol must be a real number"):
        simulate(system, y0, [0.0, 0.1], rtol=1e-6 + 0j)
    with pytest.raises(ValueError, match="y0 is complex"):
        system.kernel.integrate(0.0, y0.astype(complex), [0.0, 0.1])


def test_the_driven_foot_refuses_an_infinite_output_time(toe):
    kernel, nq = toe.kernel, toe.model.nq
    t = np.linspace(0, 0.1, 11)
    q = np.zeros((11, nq))
    q[:, 1] = 0.5
    y0 = np.zeros(2 + kernel.nz)
    with pytest.raises(ValueError, match=r"^t_out\[1\] is inf: output times must be finite$"):
        kernel.integrate_driven([3], t, q, 0 * q, 0 * q, y0, [0.0, np.inf])
    with pytest.raises(ValueError, match=r"t_out\[1\] = 0.0 s does not follow t_out\[0\] = 0.1 s"):
        kernel.integrate_driven([3], t, q, 0 * q, 0 * q, y0, [0.1, 0.0])
    bad = q.copy()
    bad[4, 2] = np.nan
    with pytest.raises(ValueError, match=r"^q\[4, 2\] \(foot_angle\) is nan: sampled histories must be finite$"):
        kernel.integrate_driven([3], t, bad, 0 * q, 0 * q, y0, t)
    with pytest.raises(ValueError, match=r"^y0\[0\] \(mtp\) is inf: the state must be finite$"):
        kernel.integrate_driven([3], t, q, 0 * q, 0 * q, np.r_[np.inf, y0[1:]], t)
    full, stats, _ = kernel.integrate_driven([3], t, q, 0 * q, 0 * q, y0, t)  # still runs when asked right
    assert stats["status"] == 0 and np.isfinite(full).all()


def _signature(result):
    return (result.stats["t_reached"], result.stats["status"], len(result.time_s), float(result.time_s[-1]),
            tuple(result.heel_strikes))


def test_threads_sharing_one_walker_get_the_serial_stop_times(walker):
    """The phase stop was set on the C struct the threads share and reset after each run, so a run
    that ended first switched off the stop of another (55 of 80 wrong before the fix)."""
    serial = {steps: _signature(walker.simulate(steps=steps)) for steps in (2, 3)}
    assert serial[2] != serial[3]
    plan = [2, 3] * 8
    with ThreadPoolExecutor(4) as pool:
        threaded = list(pool.map(lambda steps: _signature(walker.simulate(steps=steps)), plan))
    wrong = [i for i, (steps, sig) in enumerate(zip(plan, threaded)) if sig != serial[steps]]
    assert not wrong, f"{len(wrong)} of {len(plan)} threaded walks differ from the serial ones"


def test_threads_sharing_one_contact_system_get_the_serial_result(foot):
    system, y0 = foot
    t = np.linspace(0.0, 0.2, 21)
    serial = simulate(system, y0, t).y
    barrier = threading.Barrier(4)

    def run(_):
        barrier.wait()
        return simulate(system, y0, t).y

    with ThreadPoolExecutor(4) as pool:
        for y in pool.map(run, range(4)):
            np.testing.assert_array_equal(y, serial)


def test_bristle_along_refuses_a_tiny_h_max_and_decreasing_times(foot):
    b = foot[0].settings["bristle"]
    t = np.linspace(0.0, 1.0, 3)
    slip, fn = np.full(3, 0.1), np.full(3, 100.0)
    with pytest.raises(ValueError, match=r"^h_max = 1e-12 s over 1 s of samples needs 1e\+12 backward-Euler substeps, "
                                         r"more than the 10000000 allowed: raise h_max$"):
        _sim.bristle_along(b, t, slip, fn, h_max=1e-12)
    with pytest.raises(ValueError, match=r"^t\[1\] = 0.5 s does not follow t\[0\] = 1.0 s: times must be strictly "
                                         r"increasing$"):
        _sim.bristle_along(b, t[::-1], slip, fn)
    with pytest.raises(ValueError, match=r"^fn\[2\] is nan"):
        _sim.bristle_along(b, t, slip, np.r_[fn[:2], np.nan])
    with pytest.raises(ValueError, match="h_max must be positive and finite"):
        _sim.bristle_along(b, t, slip, fn, h_max=np.nan)
    with pytest.raises(ValueError, match="bristle sigma0 is inf"):
        _sim.bristle_along(dict(b, sigma0=np.inf), t, slip, fn)
    z = _sim.bristle_along(b, t, slip, fn, h_max=1e-6)  # a fine grid still runs: 1e6 substeps
    assert np.isfinite(z).all() and z[-1] > 0


# --- hangs: every test here is bounded by _bounded -----------------------------------------------

def test_a_tiny_h_max_without_a_wall_cap_is_refused_not_run_for_ever(foot):
    system, y0 = foot

    def call():
        system.kernel.integrate(0.0, y0, [0.0, 1.0], h_max=1e-9, max_wall_s=0.0)

    outcome = _bounded(call)
    assert outcome == ("raised", "ValueError", "h_max = 1e-09 s needs at least 1e+09 steps from t0 = 0 s to "
                       "t_out[-1] = 1 s, more than max_steps = 10000000: raise h_max or max_steps")


def test_simulating_to_an_infinite_time_is_refused(foot):
    system, y0 = foot
    outcome = _bounded(lambda: simulate(system, y0, [0.0, np.inf], max_wall_s=0.0))
    assert outcome == ("raised", "ValueError", "t_out[1] is inf: output times must be finite")


def test_a_walk_sampled_too_finely_is_refused(walker):
    outcome = _bounded(lambda: walker.simulate(steps=2, dt_out=1e-7))
    assert outcome[:2] == ("raised", "ValueError")
    assert outcome[2].startswith("dt_out = 1e-07 s over the walk's") and "output rows, more than the 1000000 " \
        "allowed: use a coarser dt_out" in outcome[2]


def test_the_wall_cap_covers_the_whole_walk():
    from gaitsim.walking.walker import Walker, load_walk_settings

    r = Walker(load_walk_settings(overrides={"integration": {"max_wall_s": 1e-6}})).simulate(steps=2)
    assert r.fell and r.fall_reason.startswith("integration failed: wall-time limit (1e-06 s for the walk) reached at")


def test_a_cap_of_zero_is_the_documented_default_never_unbounded(foot):
    system, y0 = foot
    assert _sim.DEFAULT_MAX_STEPS == 10_000_000 and _sim.DEFAULT_MAX_WALL_S == 600.0
    # The step cap the h_max check uses is the default one when max_steps is 0.
    with pytest.raises(ValueError, match="more than max_steps = 10000000"):
        system.kernel.integrate(0.0, y0, [0.0, 1.0], h_max=1e-8, max_steps=0)
    y, stats, _ = system.kernel.integrate(0.0, y0, [0.0, 1.0], h_max=1e-3, max_steps=0, max_wall_s=0.0)
    assert stats["status"] == 0 and np.isfinite(y).all()
    _, stats, _ = system.kernel.integrate(0.0, y0, [0.0, 1.0], rtol=1e-12, atol=1e-12, max_steps=7)
    assert stats["status_name"] == "step limit"


@pytest.mark.parametrize("kwargs, message", [
    ({"max_steps": -1}, r"max_steps must be a whole number in \[0, "),
    ({"max_steps": 1.5}, "max_steps must be a whole number, got 1.5"),
    ({"max_wall_s": -1.0}, "max_wall_s must be finite and not negative"),
    ({"max_wall_s": np.inf}, "max_wall_s must be finite and not negative"),
    ({"rtol": 0.0}, "rtol and atol must be positive and finite; got rtol = 0.0"),
    ({"atol": np.nan}, "rtol and atol must be positive and finite; got rtol = 1e-06, atol = nan"),
    ({"rtol": np.inf}, "rtol and atol must be positive and finite"),
])
def test_caps_and_tolerances_are_checked_naming_the_argument(foot, kwargs, message):
    system, y0 = foot
    with pytest.raises(ValueError, match=message):
        simulate(system, y0, [0.0, 0.1], **kwargs)
    with pytest.raises(ValueError, match=message):
        system.kernel.integrate(0.0, y0, [0.0, 0.1], **kwargs)


def test_more_output_rows_than_allowed_are_refused(foot):
    system, y0 = foot
    t = np.linspace(0.0, 1.0, _sim.MAX_OUTPUT_ROWS + 1)
    with pytest.raises(ValueError, match=r"t_out holds 1000001 output times, more than the 1000000 allowed"):
        simulate(system, y0, t)


def test_walker_simulate_checks_its_arguments(walker):
    for kwargs, message in (({"steps": True}, "steps must be a positive whole number"),
                            ({"dt_out": np.nan}, "dt_out must be positive and finite, got nan"),
                            ({"duration_s": np.inf}, "duration_s must be positive and finite, got inf"),
                            ({"y0": np.full(walker.kernel.ny, np.nan)}, r"y0\[0\] \(hip_x\) is nan"),
                            ({"y0": np.zeros(3)}, "y0 must have")):
        with pytest.raises(ValueError, match=message):
            walker.simulate(**kwargs)
    with pytest.raises(ValueError, match=r"phase_stop is nan"):
        y0 = walker.initial_state()
        walker.kernel.integrate(0.0, y0, [0.0, 0.01], phase_stop=np.nan)


def test_the_passive_flight_checks_its_arguments(model, params):
    from gaitsim.studies.passive import simulate_unconstrained

    x0 = model.state(hip_y=2.0)
    cases = ((dict(x0=np.r_[x0[:4], np.inf, x0[5:]]), r"x0\[4\] \(knee_r\) is inf: the state must be finite"),
             (dict(x0=x0 + 0j), "x0 is complex"),
             (dict(duration=np.inf), "duration must be positive and finite, got inf"),
             (dict(n_out=10**7), r"n_out must be a whole number in \[2, 1000000\]"),
             (dict(rtol=-1.0), "rtol and atol must be positive and finite"),
             (dict(params=np.full(len(model.param_names), np.nan)), r"params\[0\] \(g\) is nan"))
    for change, message in cases:
        args = dict(x0=x0, duration=0.1, params=params) | change
        with pytest.raises(ValueError, match=message):
            simulate_unconstrained(model, args.pop("x0"), args.pop("duration"), args.pop("params"), **args)
    t, xs, _ = simulate_unconstrained(model, x0, 0.05, params, n_out=6, rtol=1e-8, atol=1e-10)
    assert xs.shape == (6, model.nx) and np.isfinite(xs).all()


def test_parameters_inputs_and_states_are_checked_where_the_system_is_built(foot):
    system, y0 = foot
    model = system.model
    p = np.asarray(model.default_parameters())
    bad = p.copy()
    bad[model.param_names.index("heel_radius")] = np.inf
    with pytest.raises(ValueError, match=r"params\[\d+\] \(heel_radius\) is inf: parameters must be finite"):
        ContactSystem(model, bad, "volumetric", "coulomb")
    with pytest.raises(ValueError, match="params is complex"):
        ContactSystem(model, p + 0j, "volumetric", "coulomb")
    with pytest.raises(ValueError, match=r"inputs\[1\] \(heel_fy\) is nan"):
        ContactSystem(model, p, "volumetric", "coulomb", inputs=[0, np.nan, 0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"per_contact\['heel'\]: \[volumetric\]: field 'k_v' must be a finite number"):
        ContactSystem(model, p, "volumetric", "coulomb", per_contact={"heel": {"k_v": np.inf}})
    Y = np.tile(y0, (3, 1))
    Y[2, 4] = np.nan
    with pytest.raises(ValueError, match=r"^Y\[2, 4\] \(ankle_y_rate\) is nan: states must be finite$"):
        system.contact_outputs(Y)


# --- the whole boundary, at random -----------------------------------------------------------------

_SPECIAL = [np.nan, np.inf, -np.inf, 1e300, -1e300, 1e10, 0.0]
_NOT_A_NUMBER = ["1e-6", None, True, 1j, 1 + 0j, [1e-6], np.array([1e-6, 1e-6])]


def _mostly(valid, invalid):
    """valid five times in six: with five arguments at random, whole requests that run stay common."""
    return st.integers(0, 5).flatmap(lambda k: invalid if k == 0 else valid)


@st.composite
def _states(draw, base):
    kind = draw(_mostly(st.just("good"), st.sampled_from(["special", "complex", "shape", "other"])))
    y = base.copy()
    if kind == "good":
        y[:3] += draw(st.floats(-0.02, 0.02))
        y[3:6] += draw(st.floats(-5.0, 5.0))
        return y
    if kind == "special":
        for _ in range(draw(st.integers(1, 3))):
            y[draw(st.integers(0, len(y) - 1))] = draw(st.sampled_from(_SPECIAL))
        return y
    if kind == "complex":
        return y + 1j * draw(st.sampled_from([0.0, 1e-9, 1.0]))
    if kind == "shape":
        return draw(st.sampled_from([y[:-1], y[None, :], np.append(y, 0.0), y.reshape(2, -1), np.array([])]))
    return draw(st.sampled_from([list(y), "state", None, np.array(["a"] * len(y)), y.astype(object)]))


@st.composite
def _times(draw):
    kind = draw(_mostly(st.sampled_from(["good", "good", "huge"]), st.sampled_from(["special", "order", "shape"])))
    t = np.sort(draw(st.lists(st.floats(0.0, 0.2), min_size=2, max_size=12, unique=True)))
    if kind == "special":
        t = t.copy()
        t[draw(st.integers(0, len(t) - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    elif kind == "order":
        t = draw(st.sampled_from([t[::-1], np.r_[t, t[-1]], np.r_[t[0], t]]))
    elif kind == "shape":
        t = draw(st.sampled_from([t[:1], t[None, :], np.array([]), t + 0j, list(t)]))
    elif kind == "huge":
        t = np.array([0.0, draw(st.sampled_from([1.0, 1e6, 1e300]))])
    return t


_tolerance = _mostly(st.one_of(st.floats(1e-12, 1e-2), st.sampled_from([1e-300, 1e300])),
                     st.sampled_from([0.0, -1e-6, np.nan, np.inf] + _NOT_A_NUMBER))
_max_steps = _mostly(st.one_of(st.integers(1, 2000), st.just(0)),
                     st.sampled_from([-1, 1.5, np.nan, np.inf, "10", True, 2**70]))
_max_wall_s = _mostly(st.one_of(st.floats(0.01, 0.3), st.just(0.0)),
                      st.sampled_from([-1.0, np.nan, np.inf, 1j, "1", None]))


@pytest.mark.fuzz
@given(data=st.data(), t_out=_times(), rtol=_tolerance, atol=st.one_of(st.none(), _tolerance),
       max_steps=_max_steps, max_wall_s=_max_wall_s)
def test_simulate_either_refuses_with_a_value_error_or_returns_honestly(foot, data, t_out, rtol, atol, max_steps,
                                                                       max_wall_s):
    """Random y0 / t_out / tolerances / caps into simulate(): a ValueError, or a result whose ok is
    True only with finite states; no other exception, and back within the caps."""
    system, base = foot
    # Both caps at their defaults (1e7 steps, 600 s) is a legal request that may take long: the
    # defaults are tested above; here one cap is always short.
    if isinstance(max_steps, int) and max_steps == 0 and isinstance(max_wall_s, float) and max_wall_s == 0.0:
        max_wall_s = 0.3
    y0 = data.draw(_states(base))
    start = time.perf_counter()
    try:
        r = simulate(system, y0, t_out, rtol=rtol, atol=atol, max_wall_s=max_wall_s, max_steps=max_steps)
    except ValueError:
        event("refused")
        return
    finally:
        assert time.perf_counter() - start < 5.0
    event("ran: ok" if r.ok else "ran: failed")
    assert r.y.shape == (len(r.t), system.ny)
    assert not r.ok or np.isfinite(r.y).all(), r.message
