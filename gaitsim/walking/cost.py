"""Metabolic cost of a simulated walk, pluggable.

Every cost takes the joint torques tau (n, j) in N m and joint angular rates omega (n, j) in rad/s
at times t (n,), the body mass (kg) and the distance walked (m), and returns the energy (J), the
cost of transport in J/(kg m) and dimensionless (energy / (m g d)).

- `margaria` (the default; DESIGN.md section 4): the Margaria joint-work model with a basal rate,
  Edot = sum_j [max(P_j, 0) / 0.25 + max(-P_j, 0) / 1.20] + basal * m, P_j = tau_j omega_j:
  positive work at 25 % efficiency, negative work at 120 %, basal 1.2 W/kg (OpenSim's probes).
- `torque_squared`: the effort integral of sum_j tau_j^2 dt, reported per kg and metre in
  N^2 m s / (kg m) (not an energy; the cost of transport fields carry it for ranking only).
"""
from __future__ import annotations

import numpy as np

G = 9.81


def _integral(t: np.ndarray, rate: np.ndarray) -> float:
    from scipy.integrate import trapezoid

    return float(trapezoid(rate, t)) if len(t) > 1 else 0.0


def margaria(t, tau, omega, body_mass_kg: float, distance_m: float, positive_efficiency: float = 0.25,
             negative_efficiency: float = 1.20, basal_w_kg: float = 1.2) -> dict:
    power = np.asarray(tau) * np.asarray(omega)
    rate = (np.maximum(power, 0.0) / positive_efficiency + np.maximum(-power, 0.0) / negative_efficiency).sum(axis=1)
    rate = rate + basal_w_kg * body_mass_kg
    energy = _integral(np.asarray(t), rate)
    return _per_distance("margaria", energy, body_mass_kg, distance_m,
                         positive_work_J=_integral(np.asarray(t), np.maximum(power, 0.0).sum(axis=1)),
                         negative_work_J=_integral(np.asarray(t), np.maximum(-power, 0.0).sum(axis=1)),
                         basal_J=basal_w_kg * body_mass_kg * (float(t[-1] - t[0]) if len(t) > 1 else 0.0))


def torque_squared(t, tau, omega, body_mass_kg: float, distance_m: float) -> dict:
    effort = _integral(np.asarray(t), (np.asarray(tau) ** 2).sum(axis=1))
    return _per_distance("torque_squared", effort, body_mass_kg, distance_m)


def _per_distance(name, energy, mass, distance, **extra) -> dict:
    ok = distance > 0
    return {"cost": name, "energy_J": energy,
            "cost_of_transport_J_kg_m": energy / (mass * distance) if ok else float("nan"),
            "cost_of_transport": energy / (mass * G * distance) if ok else float("nan"), **extra}


COSTS = {"margaria": margaria, "torque_squared": torque_squared}


def cost_of_walk(result, name: str = "margaria", joint_names=None, **options) -> dict:
    """A cost of a WalkResult: its six joint torques against the joints' angular rates."""
    if name not in COSTS:
        raise ValueError(f"cost must be one of {sorted(COSTS)}, got {name!r}")
    names = list(result.state_names)
    joints = joint_names or [f"{j}_{s}" for s in ("r", "l") for j in ("hip", "knee", "ankle")]
    omega = result.states[:, [names.index(f"{j}_rate") for j in joints]]
    return COSTS[name](result.time_s, result.torques_Nm, omega, result.body_mass_kg, result.distance_m(), **options)
