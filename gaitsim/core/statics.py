"""Static equilibrium: the joint torques and vertical ground forces that hold a pose at rest."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from .model import Model


@dataclass
class Equilibrium:
    state: np.ndarray  # the pose, with zero rates
    inputs: np.ndarray  # joint torques and contact forces that hold it
    joint_torques: dict[str, float]  # N m
    ground_forces: dict[str, float]  # N, vertical, per contact
    residual: float  # max |u'| left by the solution, rad/s^2 or m/s^2


def standing_pose(model: Model, params, trunk_pitch: float = 0.0, hip_x: float = 0.0, **joints: float) -> np.ndarray:
    """A pose at rest with both feet flat and the lowest contact sphere just touching the floor.

    Joint angles not given are zero; the ankles are set so each foot's sole is level, whatever the
    trunk, hip and knee angles (foot angle = trunk_pitch + hip + knee + ankle = 0).
    """
    x = model.state(hip_x=hip_x, trunk_pitch=trunk_pitch, **joints)
    for side in "rl":
        chain = ("hip", "knee")
        x[model.index("state", f"ankle_{side}")] = -(trunk_pitch + sum(joints.get(f"{j}_{side}", 0.0) for j in chain))
    x[model.index("state", "hip_y")] = -min(model.sphere_clearances(x, params))
    return x


class NoEquilibrium(ValueError):
    """No non-negative vertical ground forces can hold the pose (COM outside the support)."""


def equilibrium(model: Model, x, params, contacts=None) -> Equilibrium:
    """Joint torques and vertical, compressive contact forces that give u' = 0 at rest.

    The floor must carry the weight and the moment about the hip (the base rows of M u' = f);
    among the non-negative force sets that do, the one of least squared force is taken. The joint
    torques then follow exactly from the joint rows. The forcing is linear in the inputs, so the
    input matrix is exact from unit inputs.
    """
    x = np.array(x, dtype=float)
    x[model.nq:] = 0.0
    if contacts is None:  # the spheres touching the floor (within 1 mm)
        contacts = [c for c, h in zip(model.contact_names, model.sphere_clearances(x, params)) if abs(h) < 1e-3]
    contacts = list(contacts)
    torques = [n for n in model.input_names if n.startswith("tau_")]
    forces = [f"{c}_fy" for c in contacts]
    _, f0 = model.dynamics(x, model.inputs(), params)

    def column(name):
        return model.dynamics(x, model.inputs(**{name: 1.0}), params)[1] - f0

    B_force = np.array([column(n) for n in forces]).T
    B_torque = np.array([column(n) for n in torques]).T
    # Joint torques do no work on the base coordinates; of those, vertical forces reach only the
    # rows they load (not hip_x, which gravity does not load either).
    joints = slice(model.nq - len(torques), model.nq)
    base = [i for i in range(joints.start) if np.any(B_force[i])]
    unloadable = [i for i in range(joints.start) if i not in base and abs(f0[i]) > 1e-9]
    if unloadable:
        raise NoEquilibrium(f"{model.name}: vertical ground forces cannot balance the load on "
                            f"{[model.coordinate_names[i] for i in unloadable]}")

    weight = -f0[1]
    start = np.full(len(forces), weight / len(forces))
    result = minimize(lambda F: F @ F / weight**2, start, jac=lambda F: 2 * F / weight**2, method="SLSQP",
                      bounds=[(0.0, None)] * len(forces),
                      constraints=[{"type": "eq", "fun": lambda F: (B_force[base] @ F + f0[base]) / weight,
                                    "jac": lambda F: B_force[base] / weight}],
                      options={"ftol": 1e-15, "maxiter": 200})
    F = result.x
    if not result.success or np.max(np.abs(B_force[base] @ F + f0[base])) > 1e-6 * weight:
        raise NoEquilibrium(f"{model.name}: no compressive ground forces on {', '.join(contacts)} hold this pose "
                            f"(is the centre of mass over the feet?): {result.message}")
    tau = np.linalg.solve(B_torque[joints], -(f0 + B_force @ F)[joints])
    inputs = model.inputs(**dict(zip(torques + forces, np.concatenate([tau, F]))))
    residual = float(np.max(np.abs(model.accelerations(x, inputs, params))))
    return Equilibrium(x, inputs, dict(zip(torques, map(float, tau))),
                       {c: float(v) for c, v in zip(contacts, F)}, residual)
