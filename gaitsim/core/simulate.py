"""Simulation through one API, with the integrator chosen by name.

`gaitsim` is ours (C, Rosenbrock-W ROS34PW2, events restart the step); `gaitsim-rodas3` is the
same engine with the RODAS3 tableau. The reference backends call the same C system through its
Python face: `cvode` (SUNDIALS CVODE, BDF, via scikit-sundae) and scipy's `solve_ivp` with BDF,
LSODA or Radau. Failures come back in the result (status, message), never as a crash or a hang;
a request that cannot be run (see simulate) is a ValueError naming the argument. `ok` is True only
when every output row is finite.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .. import _sim
from .contact import ContactSystem

RTOL_RANGE = (1e-14, 0.1)
MAX_SPAN_S = 1e6  # 11 days of simulated time
MIN_OUTPUT_STEP_S = 1e-9
MAX_STATE = 1e6
BACKENDS = ("gaitsim", "gaitsim-rodas3", "cvode", "scipy-bdf", "scipy-lsoda", "scipy-radau")
DEFAULT_MAX_WALL_S = 600.0  # s, what max_wall_s = 0 stands for


@dataclass
class SimulationResult:
    backend: str
    t: np.ndarray
    y: np.ndarray  # (len(t), ny); NaN rows past a failure
    ok: bool
    message: str
    wall_s: float
    rtol: float
    atol: float
    stats: dict = field(default_factory=dict)
    events: list = field(default_factory=list)  # (time, contact name, "onset" | "loss")


def simulate(system: ContactSystem, y0, t_out, backend: str = "gaitsim", rtol: float = 1e-6,
             atol: float | None = None, max_wall_s: float = 600.0, max_steps: int = 0) -> SimulationResult:
    """Integrate the system from y0 at t_out[0] and return it at every time of t_out.

    Refused with a ValueError naming the argument: y0 not real, of the wrong size or not finite;
    t_out not at least two finite, strictly increasing times (at most _sim.MAX_OUTPUT_ROWS);
    rtol outside 1e-14..0.1, atol not positive or above 0.1; a span of more than 1e6 s or output
    times closer than 1e-9 s; a state entry beyond 1e6; max_wall_s, max_steps negative. The caps always apply:
    max_wall_s 0 is 600 s, max_steps 0 is _sim.DEFAULT_MAX_STEPS (the C backends; scipy's solvers
    have only the wall-time cap, CVODE both)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    t_out = _sim.output_times("t_out", t_out, minimum=2)
    y0 = _sim.state_vector("y0", y0, system.state_names)
    rtol, atol = _sim.tolerances(rtol, rtol if atol is None else atol)
    # Beyond these no backend means what it is asked: below 1e-14 double precision cannot follow
    # (scipy would quietly raise rtol), above 0.1 there is no error control left.
    if not (RTOL_RANGE[0] <= rtol <= RTOL_RANGE[1] and atol <= RTOL_RANGE[1]):
        raise ValueError(f"rtol = {rtol:g}, atol = {atol:g}: rtol must lie in {RTOL_RANGE[0]:g}..{RTOL_RANGE[1]:g} "
                         f"and atol be at most {RTOL_RANGE[1]:g}")
    if t_out[-1] - t_out[0] > MAX_SPAN_S:
        raise ValueError(f"t_out spans {t_out[-1] - t_out[0]:g} s, more than {MAX_SPAN_S:g} s: no gait simulation "
                         "is that long (are the times in ms?)")
    if np.min(np.diff(t_out)) < MIN_OUTPUT_STEP_S:
        k = int(np.argmin(np.diff(t_out)))
        raise ValueError(f"t_out[{k + 1}] - t_out[{k}] = {t_out[k + 1] - t_out[k]:g} s: output times closer than "
                         f"{MIN_OUTPUT_STEP_S:g} s are below what the solvers resolve")
    if np.max(np.abs(y0)) > MAX_STATE:
        k = int(np.argmax(np.abs(y0)))
        raise ValueError(f"y0[{k}] ({system.state_names[k]}) = {y0[k]:g}: beyond {MAX_STATE:g} (m, rad, m/s or "
                         "rad/s): not a state of a body on the ground")
    max_steps, max_wall_s = _sim.caps(max_steps, max_wall_s)
    max_wall_s = max_wall_s or DEFAULT_MAX_WALL_S
    max_steps = max_steps or _sim.DEFAULT_MAX_STEPS
    run = {"gaitsim": _native, "gaitsim-rodas3": _native, "cvode": _cvode}.get(backend, _scipy)
    result = run(system, y0, t_out, backend, rtol, atol, max_wall_s, max_steps)
    if result.ok and not _sim.all_finite(result.y):  # no backend may call NaN a success
        row = int(np.argmax(~np.isfinite(result.y).all(axis=1)))
        result.ok = False
        result.message = f"{result.message}; but the state at t = {t_out[row]:g} s is not finite"
    return result


def _native(system, y0, t_out, backend, rtol, atol, max_wall_s, max_steps):
    method = "rodas3" if backend.endswith("rodas3") else "ros34pw2"
    start = time.perf_counter()
    y, stats, (ev_t, ev_i, ev_d) = system.kernel.integrate(t_out[0], y0, t_out, method=method, rtol=rtol, atol=atol,
                                                            max_wall_s=max_wall_s, max_steps=max_steps)
    wall = time.perf_counter() - start
    names = system.model.contact_names
    events = [(float(t), names[i], "onset" if d < 0 else "loss") for t, i, d in zip(ev_t, ev_i, ev_d)]
    message = stats["message"]
    if stats["status_name"] == "right-hand side failure":  # the C integrator knows only a code: say why
        filled = stats["nout_filled"]
        try:
            system.rhs(stats["t_reached"], y[filled - 1] if filled else y0)
        except ArithmeticError as exc:
            message += f": {exc}"
    return SimulationResult(backend, t_out, y, stats["status"] == 0, message, wall, rtol, atol, stats, events)


def _scipy(system, y0, t_out, backend, rtol, atol, max_wall_s, max_steps):
    from scipy.integrate import solve_ivp

    method = {"scipy-bdf": "BDF", "scipy-lsoda": "LSODA", "scipy-radau": "Radau"}[backend]
    deadline = time.perf_counter() + max_wall_s
    calls = [0]

    def rhs(t, y):
        calls[0] += 1
        if calls[0] % 1000 == 0 and time.perf_counter() > deadline:
            raise TimeoutError
        return system.rhs(t, y)

    start = time.perf_counter()
    try:
        # The implicit peers are given our analytic Jacobian (the same one our integrator uses).
        sol = solve_ivp(rhs, (t_out[0], t_out[-1]), y0, method=method, t_eval=t_out, rtol=rtol, atol=atol,
                        jac=system.kernel.jacobian)
    except TimeoutError:
        return _failed(system, t_out, backend, rtol, atol, time.perf_counter() - start,
                       f"wall-time limit ({max_wall_s:g} s) reached", calls[0])
    except ArithmeticError as exc:
        return _failed(system, t_out, backend, rtol, atol, time.perf_counter() - start, str(exc), calls[0])
    wall = time.perf_counter() - start
    y = np.full((len(t_out), system.ny), np.nan)
    y[: sol.y.shape[1]] = sol.y.T
    stats = {"rhs_evals": int(sol.nfev), "jacobians": int(sol.njev), "factorizations": int(sol.nlu)}
    return SimulationResult(backend, t_out, y, sol.status == 0, sol.message, wall, rtol, atol, stats)


def _cvode(system, y0, t_out, backend, rtol, atol, max_wall_s, max_steps):
    try:
        from sksundae.cvode import CVODE
    except ImportError as exc:
        raise ImportError("the cvode backend needs scikit-sundae (pip install scikit-sundae; in the [test] extra)") from exc
    deadline = time.perf_counter() + max_wall_s
    calls = [0]
    timed_out = [False]

    failure = []

    def rhs(t, y, yp):
        calls[0] += 1
        if calls[0] % 1000 == 0 and time.perf_counter() > deadline:
            timed_out[0] = True
            yp[:] = np.nan  # makes CVODE stop with a failure we report as the time limit
            return
        try:
            yp[:] = system.rhs(t, y)
        except ArithmeticError as exc:  # must not escape through CVODE's callback: stop with a failure
            failure.append(str(exc))
            yp[:] = np.nan

    def jacfn(t, y, yp, JJ):  # our analytic Jacobian, as our integrator's
        try:
            JJ[:, :] = system.kernel.jacobian(t, y)
        except ArithmeticError as exc:
            failure.append(str(exc))
            JJ[:, :] = np.nan

    solver = CVODE(rhs, method="BDF", rtol=rtol, atol=atol, max_num_steps=max_steps, jacfn=jacfn)
    start = time.perf_counter()
    sol = solver.solve(t_out, y0)
    wall = time.perf_counter() - start
    y = np.full((len(t_out), system.ny), np.nan)
    n = min(len(sol.t), len(t_out))
    y[:n] = np.asarray(sol.y)[:n]
    ok = bool(sol.success) and n == len(t_out)
    message = (f"wall-time limit ({max_wall_s:g} s) reached" if timed_out[0]
               else f"right-hand side failed: {failure[0]}" if failure else str(sol.message))
    ok = ok and not failure
    stats = {"rhs_evals": calls[0]}
    for key in ("nfev", "njev", "nsteps"):
        if hasattr(sol, key):
            stats[key] = int(getattr(sol, key))
    return SimulationResult(backend, t_out, y, ok, message, wall, rtol, atol, stats)


def _failed(system, t_out, backend, rtol, atol, wall, message, calls):
    y = np.full((len(t_out), system.ny), np.nan)
    return SimulationResult(backend, t_out, y, False, message, wall, rtol, atol, {"rhs_evals": calls})
