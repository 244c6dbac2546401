"""How a found gait compares with Winter's: the figures a search reports for its best gait, and the
cost of Winter's own recorded gait under the same cost model.

- `winter_cost()`: Winter's normal-cadence joint moments (N m/kg) times the joint angular rates of
  his angles (central differences over the periodic cycle), through the same cost model as the
  simulated walks (cost.py: Margaria + basal by default), both legs (the left half a cycle later),
  per metre of his stride (speed x period). Data: ../shared/data/winter-normative-gait.
- `angle_rms_deg()`: the RMS difference, in degrees, of the walk's right hip, knee and ankle over
  its complete strides (each normalized to 101 points, then averaged) from Winter's angles.
- `gait_report()`: the best gait walked into a folder as `gaitsim walk` walks it (files, its joint
  angles and ground reactions against Winter's), with the figures above.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..walking.trajectories import JOINTS


def winter_cost(cost: str = "margaria") -> dict:
    from ..walking.cost import COSTS
    from ..walking.job import load_winter_kinetics
    from ..walking.trajectories import load_reference

    ref = load_reference("winter-normative-gait")
    kin = load_winter_kinetics()
    phase = np.asarray(ref.phase)
    keep = phase < 1.0 - 1e-9  # the cycle once: 100 % is 0 % again
    period = ref.period_s
    tau, omega = [], []
    for j in JOINTS:
        angle = np.asarray(ref.angles[j])[keep]
        dphase = float(np.mean(np.diff(phase[keep])))
        rate = (np.roll(angle, -1) - np.roll(angle, 1)) / (2 * dphase * period)
        moment = np.interp(phase[keep], kin["phase"], kin["torque_n_kg"][j])
        tau.append(moment)
        omega.append(rate)
    tau, omega = np.array(tau).T, np.array(omega).T
    half = len(tau) // 2
    tau = np.hstack([tau, np.roll(tau, -half, axis=0)])      # the left leg, half a cycle on
    omega = np.hstack([omega, np.roll(omega, -half, axis=0)])
    tau, omega = np.vstack([tau, tau[:1]]), np.vstack([omega, omega[:1]])  # close the cycle
    t = np.append(phase[keep], 1.0) * period
    out = COSTS[cost](t, tau, omega, 1.0, ref.speed_m_s * period)  # per kg
    return {"cost_J_kg_m": out["cost_of_transport_J_kg_m"], "cost_model": cost, "speed_m_s": ref.speed_m_s,
            "period_s": period, "source": "winter-normative-gait"}


def angle_rms_deg(result) -> dict:
    from ..walking.job import _normalized, _strides
    from ..walking.trajectories import load_reference

    ref = load_reference("winter-normative-gait")
    names = list(result.state_names)
    strides = [(a, b) for a, b in _strides(result, "r") if b - a > 10]
    if not strides:
        return {**{j: math.nan for j in JOINTS}, "all": math.nan}
    grid = np.linspace(0, 1, 101)
    out = {}
    sq = []
    for j in JOINTS:
        col = result.states[:, names.index(f"{j}_r")]
        mean = np.mean([_normalized(col, a, b) for a, b in strides], axis=0)
        target = np.interp(grid, np.asarray(ref.phase), np.asarray(ref.angles[j]))
        d = np.degrees(mean - target)
        out[j] = float(np.sqrt(np.mean(d ** 2)))
        sq.append(d ** 2)
    out["all"] = float(np.sqrt(np.mean(sq)))
    return out


def gait_report(settings_path, trajectories_path, out_dir, steps: int = 10) -> dict:
    """Walk the gait of these files into out_dir (figures against Winter's) and say how it compares."""
    from ..walking.job import run_walk
    from ..walking.trajectories import load_trajectories
    from ..walking.walker import Walker, load_walk_settings

    summary = run_walk(Path(out_dir), settings_path, trajectories_path, steps=steps, animate=False)
    walker = Walker(load_walk_settings(settings_path), load_trajectories(trajectories_path))
    result = walker.simulate(steps=steps)
    stance = summary.get("stance_pct")
    return {"clean": summary["clean"], "fell": summary["fell"], "steps": summary["steps"],
            "speed_m_s": summary["speed_m_s"], "cost_J_kg_m": summary["cost_of_transport_J_kg_m"],
            "peak_grf_y_bw": summary["peak_grf_y_bw"], "first_peak_bw": summary.get("first_peak_bw"),
            "stance_fraction": stance / 100.0 if stance is not None and math.isfinite(stance) else math.nan,
            "double_support_pct": summary.get("double_support_pct"),
            "loading_rate_bw_s": summary.get("loading_rate_bw_s"),
            "peak_loading_rate_bw_s": summary.get("peak_loading_rate_bw_s"), "angle_rms_deg": angle_rms_deg(result),
            "folder": str(out_dir)}
