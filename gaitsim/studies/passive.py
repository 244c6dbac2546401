"""A passive (unactuated) flight of the gait model, without contact: a physics check of the kernels.

The model is launched into the air and flails under gravity until a contact sphere first reaches
the floor. The flight is a physics check anyone can read off the figure: total
energy is constant and the whole-body centre of mass follows the parabola of a thrown point.
The reference integrator here is scipy's DOP853 (non-stiff, high order, adequate without contact).
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from .. import _sim
from ..core.model import Model, load_model

# A mid-stride pose (right leg forward, left knee bent), thrown forward and up. Ours, documented.
DEFAULT_LAUNCH = dict(hip_x=0.0, hip_y=1.05, trunk_pitch=-0.05, hip_r=0.35, knee_r=-0.15, ankle_r=0.1,
                      hip_l=-0.25, knee_l=-0.6, ankle_l=-0.2, hip_x_rate=1.3, hip_y_rate=1.8,
                      trunk_pitch_rate=0.2, hip_r_rate=-1.5, knee_r_rate=-1.0, hip_l_rate=1.2,
                      knee_l_rate=1.5, ankle_l_rate=1.0)


def simulate_unconstrained(model: Model, x0, duration: float, params, inputs=None, rtol=1e-10,
                           atol=1e-12, n_out=201, stop_at_touchdown=False, max_wall_s=600.0):
    """Integrate with constant inputs (no contact laws) and return (t, states (n, nx), stats).

    With stop_at_touchdown, the flight ends when a contact sphere first reaches the floor.
    Refused with a ValueError naming the argument: x0, params, inputs not real, of their layout's
    size and finite; duration, rtol, atol not positive and finite; n_out not a whole number in
    [2, gaitsim._sim.MAX_OUTPUT_ROWS]; max_wall_s negative (0: 600 s). A run past max_wall_s
    raises RuntimeError, like any failed run.
    """
    x0 = _sim.state_vector("x0", x0, model.state_names)
    p = _sim.state_vector("params", params, model.param_names, "parameters")
    inputs = model.inputs() if inputs is None else _sim.state_vector("inputs", inputs, model.input_names, "inputs")
    duration = _sim.positive("duration", duration)
    rtol, atol = _sim.tolerances(rtol, atol)
    n_out = _sim.count("n_out", n_out, minimum=2, maximum=_sim.MAX_OUTPUT_ROWS)
    max_wall_s = _sim.non_negative("max_wall_s", max_wall_s, "600 s") or 600.0
    t_eval = np.linspace(0.0, duration, n_out)
    start = time.perf_counter()
    deadline = start + max_wall_s
    calls = [0]

    def rhs(t, x):
        calls[0] += 1
        if calls[0] % 1000 == 0 and time.perf_counter() > deadline:
            raise TimeoutError
        return model.rhs(t, x, inputs, p)

    events = None
    if stop_at_touchdown:
        def touchdown(t, x):
            return float(model.sphere_clearances(x, p).min())
        touchdown.terminal, touchdown.direction = True, -1
        events = [touchdown]
    try:
        sol = solve_ivp(rhs, (0.0, duration), x0, method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval, events=events)
    except TimeoutError:
        raise RuntimeError(f"passive simulation: wall-time limit ({max_wall_s:g} s) reached after {calls[0]} "
                           "right-hand sides") from None
    wall = time.perf_counter() - start
    if sol.status >= 0 and not np.isfinite(sol.y).all():
        raise RuntimeError("passive simulation: the state became non-finite (overflow from the initial state or "
                           "the parameters)")
    if sol.status == 1:  # touchdown: keep the exact event state as the last sample
        return (np.append(sol.t, sol.t_events[0]), np.vstack([sol.y.T, sol.y_events[0]]),
                {"rhs_evaluations": int(sol.nfev), "wall_s": wall, "touchdown_s": float(sol.t_events[0][0])})
    if sol.status != 0:
        raise RuntimeError(f"passive simulation failed at t = {sol.t[-1]:.4g} s: {sol.message}")
    return sol.t, sol.y.T, {"rhs_evaluations": int(sol.nfev), "wall_s": wall}


def run(out_dir: str | Path = "out/passive", duration: float = 2.0, quiet: bool = False) -> dict:
    """Simulate the default launch, write trajectory.npz, summary.json and passive_flight.png."""
    from ..plots import draw_stick_figure, plot_angles, save, use_agg

    from ..core.outputs import check_target, output_folder
    from ..core.reports import plain

    target = check_target(out_dir)
    model = load_model("gait2d")
    params = model.default_parameters()
    x0 = model.state(**DEFAULT_LAUNCH)
    t, xs, stats = simulate_unconstrained(model, x0, duration, params, n_out=401, stop_at_touchdown=True)
    duration = float(t[-1])

    energy = np.array([model.energy(x, params) for x in xs])
    total = energy.sum(axis=1)
    com = np.array([model.points(x, params)[model.index("point", "com")] for x in xs])
    g = params["g"]
    # The COM of a free body under gravity alone: x linear, y a parabola. Its initial velocity is
    # J_com u, taken by a central difference of the COM position along u (exact to O(h^2)).
    h, i_com = 1e-6, model.index("point", "com")
    dq = np.concatenate([x0[model.nq:], np.zeros(model.nq)]) * h
    com_v0 = (model.points(x0 + dq, params)[i_com] - model.points(x0 - dq, params)[i_com]) / (2 * h)
    parabola = com[0] + np.outer(t, com_v0) + np.outer(0.5 * t**2, [0.0, -g])
    summary = {
        "job": "passive flight (no contact), to first touch",
        "model": model.name,
        "duration_s": duration,
        "ended_by": "first touch of a contact sphere" if "touchdown_s" in stats else "end time",
        "rhs_evaluations": stats["rhs_evaluations"],
        "wall_s": round(stats["wall_s"], 4),
        "energy_J_initial": float(total[0]),
        "energy_relative_drift_max": float(np.max(np.abs(total - total[0])) / abs(total[0])),
        "com_parabola_deviation_max_m": float(np.max(np.abs(com - parabola))),
        "com_apex_height_m": float(com[:, 1].max()),
    }
    with output_folder(target, job="gaitsim.studies.passive.run") as out:
        np.savez(out / "trajectory.npz", t=t, states=xs, state_names=np.array(model.state_names),
                 energy=energy, com=com)
        (out / "summary.json").write_text(json.dumps(plain(summary), indent=2) + "\n")

        plt = use_agg()
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), gridspec_kw={"width_ratios": [1.6, 1, 1]})
        ax = axes[0]
        for k in np.linspace(0, len(t) - 1, 9).astype(int):
            draw_stick_figure(ax, model, xs[k], params, alpha=0.25 + 0.75 * k / (len(t) - 1))
        ax.plot(com[:, 0], com[:, 1], "k:", lw=1, label="whole-body COM")
        ax.plot(parabola[:, 0], parabola[:, 1], "g--", lw=0.8, label="free-fall parabola")
        ax.axhline(0, color="0.5", lw=0.8)
        ax.set_aspect("equal")
        ax.set(xlabel="x (m)", ylabel="y (m)", title=f"passive flight to first touch, {duration:.3f} s (right red, left blue)")
        ax.legend(loc="lower right", fontsize=8)
        plot_angles(axes[1], model, t, xs, ("hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l", "trunk_pitch"),
                    "joint angles (unactuated)")
        ax = axes[2]
        ax.plot(t, energy[:, 0], label="kinetic")
        ax.plot(t, energy[:, 1], label="potential")
        ax.plot(t, total, "k", label=f"total (drift {summary['energy_relative_drift_max']:.1e})")
        ax.set(xlabel="time (s)", ylabel="energy (J)", title="energy is conserved")
        ax.legend(fontsize=8)
        save(fig, out / "passive_flight.png")
    if not quiet:
        print(f"passive flight of {model.name} to first touch: {duration:.3f} s in {stats['wall_s'] * 1e3:.0f} ms "
              f"({stats['rhs_evaluations']} right-hand sides)")
        print(f"  energy drift (relative, max): {summary['energy_relative_drift_max']:.2e}")
        print(f"  COM deviation from the free-fall parabola: {summary['com_parabola_deviation_max_m']:.2e} m")
        print(f"  wrote {target / 'trajectory.npz'}, {target / 'summary.json'}, {target / 'passive_flight.png'}, {target / 'run.json'}")
    return summary
