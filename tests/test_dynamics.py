"""Physics of the free model: energy, momentum, statics."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gaitsim.core.statics import NoEquilibrium, equilibrium, standing_pose

from .conftest import random_states


def _flight(model, params, x0, inputs, duration, rtol=1e-12, atol=1e-12, t_eval=None):
    p = np.asarray(params)
    sol = solve_ivp(lambda t, x: model.rhs(t, x, inputs, p), (0.0, duration), x0, method="DOP853",
                    rtol=rtol, atol=atol, t_eval=t_eval)
    assert sol.status == 0, sol.message
    return sol


def test_energy_is_conserved_over_5_s(model, params):
    """Unactuated, no contact, no damping: total mechanical energy drifts < 1e-9 relative over 5 s.

    Gravity is on and the limbs spin and tumble (rates of several rad/s), so kinetic and potential
    energy exchange thousands of joules; relative means |E(t) - E(0)| / |E(0)|.
    """
    x0 = model.state(hip_y=1.0, trunk_pitch=0.2, hip_r=0.5, knee_r=-0.8, ankle_r=0.2, hip_l=-0.4, knee_l=-0.3,
                     hip_x_rate=1.2, hip_y_rate=3.0, trunk_pitch_rate=1.0, hip_r_rate=-4.0, knee_r_rate=6.0,
                     ankle_r_rate=-3.0, hip_l_rate=5.0, knee_l_rate=-5.0, ankle_l_rate=4.0)
    sol = _flight(model, params, x0, model.inputs(), 5.0, t_eval=np.linspace(0, 5, 501))
    energy = np.array([model.energy(x, params).sum() for x in sol.y.T])
    drift = np.max(np.abs(energy - energy[0])) / abs(energy[0])
    kinetic = np.array([model.energy(x, params)[0] for x in sol.y.T])
    assert kinetic.max() - kinetic.min() > 1000.0  # a real exchange, not a resting body
    assert drift < 1e-9, drift


def test_energy_changes_by_the_work_of_joint_torques(model, params):
    """A constant knee torque does work tau * (change of knee angle); the energy books balance."""
    tau = 15.0
    x0 = model.state(hip_y=1.0, knee_r=-0.5)
    sol = _flight(model, params, x0, model.inputs(tau_knee_r=tau), 0.5)
    x1 = sol.y[:, -1]
    k = model.index("state", "knee_r")
    work = tau * (x1[k] - x0[k])
    gain = model.energy(x1, params).sum() - model.energy(x0, params).sum()
    assert abs(work) > 1.0
    np.testing.assert_allclose(gain, work, rtol=1e-9)


def test_centre_of_mass_falls_freely_whatever_the_joint_torques(model, params):
    """Internal torques cannot move the whole-body COM: it follows the free-fall parabola."""
    rng = np.random.default_rng(7)
    inputs = model.inputs(**{n: rng.normal(0, 30) for n in model.input_names if n.startswith("tau_")})
    x0 = random_states(model, 1, seed=8)[0]
    i_com = model.index("point", "com")
    h = 1e-6
    dq = np.concatenate([x0[model.nq:], np.zeros(model.nq)]) * h
    v0 = (model.points(x0 + dq, params)[i_com] - model.points(x0 - dq, params)[i_com]) / (2 * h)
    t = np.linspace(0, 0.6, 13)
    sol = _flight(model, params, x0, inputs, 0.6, t_eval=t)
    com = np.array([model.points(x, params)[i_com] for x in sol.y.T])
    expected = model.points(x0, params)[i_com] + np.outer(t, v0) + np.outer(0.5 * t**2, [0, -params["g"]])
    np.testing.assert_allclose(com, expected, atol=1e-8)


def test_mass_matrix_is_symmetric_positive_definite(model, params):
    for x in random_states(model, 20, seed=9):
        mass, _ = model.dynamics(x, model.inputs(), params)
        np.testing.assert_array_equal(mass, mass.T)
        assert np.linalg.eigvalsh(mass).min() > 0
        # Total mass in the translational block: the model weighs what the subject weighs.
        np.testing.assert_allclose(mass[0, 0], 75.0, rtol=1e-12)


def _fastest_growth_rate(model, x, inputs, params):
    """Largest real part of the eigenvalues of d(rhs)/dx at x (central differences)."""
    h, jac = 1e-7, np.zeros((model.nx, model.nx))
    for i in range(model.nx):
        dx = np.zeros(model.nx)
        dx[i] = h
        jac[:, i] = (model.rhs(0, x + dx, inputs, params) - model.rhs(0, x - dx, inputs, params)) / (2 * h)
    return float(np.linalg.eigvals(jac).real.max())


def test_crouched_standing_pose_with_equilibrium_inputs_stays_at_rest(model, params):
    """Statics: gravity-compensating joint torques and ground forces hold a crouch at rest.

    With no contact law yet the ground forces are world-fixed inputs, so the pose is an unstable
    equilibrium (a light foot tips under a fixed force in about 1/30 s). The test holds it for six
    e-folding times of the fastest unstable mode, measured here, and asks it not to move.
    """
    x = standing_pose(model, params, trunk_pitch=-0.1, hip_r=0.5, knee_r=-0.9, hip_l=0.5, knee_l=-0.9)
    eq = equilibrium(model, x, params)
    assert sorted(eq.ground_forces) == sorted(model.contact_names)  # both feet flat on the floor
    assert eq.residual < 1e-10
    # A crouch needs real joint torques (knee extensors), the floor carries the body weight, and
    # only pushes (no contact pulls).
    assert eq.joint_torques["tau_knee_r"] > 10.0
    np.testing.assert_allclose(sum(eq.ground_forces.values()), 75.0 * params["g"], rtol=1e-9)
    assert min(eq.ground_forces.values()) >= 0.0
    rate = _fastest_growth_rate(model, eq.state, eq.inputs, params)
    assert rate > 0  # the claim above: it is unstable
    sol = _flight(model, params, eq.state, eq.inputs, 6.0 / rate)
    drift = np.max(np.abs(sol.y - eq.state[:, None]))
    assert drift < 1e-8, drift


def test_equilibrium_refuses_a_pose_with_the_centre_of_mass_off_the_feet(model, params):
    x = standing_pose(model, params, trunk_pitch=-0.9)  # bent far forward: COM ahead of the toes
    with pytest.raises(NoEquilibrium, match="centre of mass"):
        equilibrium(model, x, params)
