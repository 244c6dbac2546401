"""The drop test: the seed's convergence study (Table 1), redone and raced.

The unactuated 9-dof model with heel and metatarsal contacts on both feet is dropped onto the floor
and simulated for 10 s. Documented initial condition (ours): a staggered standing pose (right hip
flexed 0.15 rad with the knee bent 0.15 rad, left hip extended 0.10 rad with the knee bent 0.05 rad,
trunk upright, both soles level), released at rest with the lowest sphere 5 cm above the floor.
Leg joints carry passive spring-dampers about that pose (gaitsim/data/contact.toml), no muscles or
motors: without them a model whose only contacts are its feet folds up through the floor.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.contact import ContactSystem, load_settings
from ..core.model import Model, load_model
from ..core.simulate import simulate
from ..core.statics import standing_pose

DROP_HEIGHT_M = 0.05
DURATION_S = 10.0
OUTPUT_RATE_HZ = 1000
STAGGER = dict(hip_r=0.15, knee_r=-0.15, hip_l=-0.10, knee_l=-0.05)
TOLERANCES = (1e-5, 1e-7, 1e-9)
REFERENCE_RTOL = 1e-12
# The seed's Table 1, wall seconds for 10 simulated seconds (DynaFlexPro ode15s; MSC Adams).
SEED_TABLE_1 = {"dynaflexpro_ode15s": {1e-5: 4.1, 1e-7: 7.3, 1e-9: 30.0},
                "adams": {1e-5: None, 1e-7: 33.0, 1e-9: 36.0}}  # Adams failed to converge at 1e-5
SIGNALS = ("hip_x", "ankle_r", "heel_r_force")


def drop_system(model: Model | None = None, normal: str = "impact", friction: str = "coulomb",
                settings: dict | None = None) -> tuple[ContactSystem, np.ndarray]:
    """The drop-test system and its documented initial state."""
    model = model or load_model("gait2d")
    params = model.default_parameters()
    x0 = standing_pose(model, params, **STAGGER)
    x0[model.index("state", "hip_y")] += DROP_HEIGHT_M
    system = ContactSystem(model, params, normal, friction, settings or load_settings(),
                           joint_rest=x0[: model.nq])
    return system, system.initial_state(x0)


def output_times(duration: float = DURATION_S, rate_hz: int = OUTPUT_RATE_HZ) -> np.ndarray:
    return np.linspace(0.0, duration, int(round(duration * rate_hz)) + 1)


def signals(system: ContactSystem, y: np.ndarray) -> dict[str, np.ndarray]:
    """The three signals of the seed's study: hip x (the hips coincide in a planar model, so this is
    the left hip's horizontal position), the right ankle angle and the right heel's normal force."""
    m = system.model
    forces = system.contact_outputs(np.nan_to_num(y))["normal_force"][:, m.index("contact", "heel_r")]
    forces[np.isnan(y[:, 0])] = np.nan
    return {"hip_x": y[:, m.index("state", "hip_x")], "ankle_r": y[:, m.index("state", "ankle_r")],
            "heel_r_force": forces}


def relative_error(signal: np.ndarray, reference: np.ndarray) -> float:
    """The seed's measure: largest absolute difference over the largest absolute reference value."""
    if np.any(~np.isfinite(signal)):
        return float("nan")
    return float(np.max(np.abs(signal - reference)) / np.max(np.abs(reference)))


def reference_run(system, y0, t, rtol=REFERENCE_RTOL, backend="gaitsim"):
    ref = simulate(system, y0, t, backend, rtol=rtol, atol=rtol)
    if not ref.ok:
        raise RuntimeError(f"the reference run ({backend}, rtol {rtol:g}) failed: {ref.message}")
    return ref


def run_job(out_dir: str | Path = "out/drop", normal: str = "volumetric", friction: str = "bristle",
            rtol: float = 1e-6, quiet: bool = False) -> dict:
    """The `make run` job until walking exists: the drop test with contact, files and a figure."""
    from ..plots import draw_stick_figure, plot_angles, save, use_agg

    from ..core.outputs import check_target, output_folder
    from ..core.reports import plain

    target = check_target(out_dir)
    system, y0 = drop_system(normal=normal, friction=friction)
    model, params = system.model, system.params
    t = output_times()
    r = simulate(system, y0, t, "gaitsim", rtol=rtol, atol=rtol)
    if not r.ok:
        raise RuntimeError(f"drop test failed: {r.message}")
    contacts = system.contact_outputs(r.y)
    weight = model.body_mass(params) * params[model.param_names.index("g")]
    fy = contacts["fy"]
    summary = {
        "job": f"drop test ({normal} contact, {friction} friction), {DURATION_S:g} s",
        "initial_condition": "staggered standing pose, at rest, lowest sphere 5 cm above the floor; passive joints",
        "wall_s": round(r.wall_s, 4), "steps": r.stats["steps"], "rejected": r.stats["rejected"],
        "rhs_evaluations": r.stats["rhs_evals"], "contact_events": len(r.events),
        "first_touch_s": r.events[0][0] if r.events else None,
        "peak_total_vertical_force_bw": float(fy.sum(axis=1).max() / weight),
        "final_total_vertical_force_bw": float(fy[-1].sum() / weight),
        "final_penetration_mm": {c: float(1000 * contacts["penetration"][-1, i]) for i, c in enumerate(model.contact_names)},
        "final_hip_height_m": float(r.y[-1, model.index("state", "hip_y")]),
    }
    with output_folder(target, job="gaitsim.studies.drop.run_job") as out:
        np.savez(out / "trajectory.npz", t=t, states=r.y, state_names=np.array(system.state_names),
                 contact_names=np.array(model.contact_names),
                 **{f"contact_{k}": v for k, v in contacts.items()})
        (out / "summary.json").write_text(json.dumps(plain(summary), indent=2) + "\n")

        plt = use_agg()
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), gridspec_kw={"width_ratios": [1.0, 1.4, 1.4]})
        ax = axes[0]
        for k, tk in enumerate((0.0, 0.1, 0.3, 10.0)):
            i = int(np.searchsorted(t, tk))
            draw_stick_figure(ax, model, r.y[i, : model.nx], params, alpha=0.3 + 0.7 * k / 3)
        ax.axhline(0, color="0.4", lw=1)
        ax.set_aspect("equal")
        ax.set(xlabel="x (m)", ylabel="y (m)", title="at 0, 0.1, 0.3 and 10 s")
        ax = axes[1]
        early = t <= 1.0
        for i, c in enumerate(model.contact_names):
            ax.plot(t[early], fy[early, i] / weight, label=c)
        ax.plot(t[early], fy[early].sum(axis=1) / weight, "k", lw=1.5, label="total")
        ax.set(xlabel="time (s)", ylabel="vertical ground force (body weights)", title="landing: ground reactions")
        ax.legend(fontsize=8)
        plot_angles(axes[2], model, t, r.y, ("hip_r", "knee_r", "ankle_r", "trunk_pitch"),
                    "joint angles settle (passive joints)")
        save(fig, out / "drop.png")
    if not quiet:
        print(f"drop test ({normal} + {friction}): {DURATION_S:g} s simulated in {r.wall_s * 1e3:.1f} ms, "
              f"{r.stats['steps']} steps, {len(r.events)} contact events")
        print(f"  peak vertical ground force {summary['peak_total_vertical_force_bw']:.2f} BW, "
              f"at rest {summary['final_total_vertical_force_bw']:.3f} BW")
        print(f"  wrote {target / 'trajectory.npz'}, {target / 'summary.json'}, {target / 'drop.png'}, {target / 'run.json'}")
    return summary
