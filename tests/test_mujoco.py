"""Independent engine: the same chain built in MuJoCo from the same parameters (gaitsim.mjcf)."""
import numpy as np
import pytest

from gaitsim.core.mjcf import to_mjcf

from .conftest import random_states

mujoco = pytest.importorskip("mujoco", reason="the MuJoCo cross-check needs `pip install mujoco` ([test] extra)")


@pytest.fixture(scope="module")
def engine(model, params):
    mj_model = mujoco.MjModel.from_xml_string(to_mjcf(model, params))
    assert [mj_model.joint(i).name for i in range(mj_model.njnt)] == list(model.coordinate_names)
    return mj_model, mujoco.MjData(mj_model)


def _site(mj_model, name):
    return mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, name)


def _load(model, engine, x, inputs):
    """Set MuJoCo's state and apply our inputs as generalized and Cartesian loads."""
    mj_model, data = engine
    data.qpos[:], data.qvel[:] = x[: model.nq], x[model.nq:]
    data.qfrc_applied[:] = 0.0
    mujoco.mj_kinematics(mj_model, data)
    mujoco.mj_comPos(mj_model, data)  # mj_applyFT needs subtree centres of mass
    for i, name in enumerate(model.input_names):
        if name.startswith("tau_"):
            data.qfrc_applied[model.index("state", name[len("tau_"):])] += inputs[i]
    for seg in {n[len("ext_"):-len("_fx")] for n in model.input_names if n.startswith("ext_") and n.endswith("_fx")}:
        body = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, seg)
        force = np.array([inputs[model.input_names.index(f"ext_{seg}_fx")], 0.0,
                          inputs[model.input_names.index(f"ext_{seg}_fy")]])
        mujoco.mj_applyFT(mj_model, data, force, np.zeros(3), data.xipos[body].copy(), body, data.qfrc_applied)
    for c in model.contact_names:
        sid = _site(mj_model, c)
        force = np.array([inputs[model.input_names.index(f"{c}_fx")], 0.0, inputs[model.input_names.index(f"{c}_fy")]])
        torque = np.array([0.0, -inputs[model.input_names.index(f"{c}_mz")], 0.0])  # our +z is MuJoCo's -y
        mujoco.mj_applyFT(mj_model, data, force, torque, data.site_xpos[sid].copy(), mj_model.site_bodyid[sid],
                          data.qfrc_applied)
    mujoco.mj_forward(mj_model, data)


def test_accelerations_match_mujoco_free_floating(model, params, engine):
    """Unactuated, gravity only: u' agrees with MuJoCo at 200 random states to 1e-8 relative."""
    worst = 0.0
    for x in random_states(model, 200, seed=2):
        _load(model, engine, x, model.inputs())
        ours = model.accelerations(x, model.inputs(), params)
        theirs = engine[1].qacc
        worst = max(worst, np.max(np.abs(ours - theirs)) / np.max(np.abs(theirs)))
    assert worst < 1e-8, worst


def test_accelerations_match_mujoco_with_torques_and_contact_loads(model, params, engine):
    """Joint torques and contact forces/moments as inputs: the same loads through MuJoCo's mj_applyFT."""
    rng = np.random.default_rng(3)
    worst = 0.0
    for x in random_states(model, 150, seed=4):
        inputs = rng.normal(0.0, 80.0, len(model.input_names))
        _load(model, engine, x, inputs)
        ours = model.accelerations(x, inputs, params)
        theirs = engine[1].qacc
        worst = max(worst, np.max(np.abs(ours - theirs)) / np.max(np.abs(theirs)))
    assert worst < 1e-8, worst


def test_contact_kinematics_and_jacobian_match_mujoco_sites(model, params, engine):
    mj_model, data = engine
    jac_p, jac_r = np.zeros((3, model.nq)), np.zeros((3, model.nq))
    for x in random_states(model, 50, seed=5):
        _load(model, engine, x, model.inputs())
        kin = model.contact_kinematics(x, params)
        jac = model.contact_jacobian(x, params)
        for i, c in enumerate(model.contact_names):
            sid = _site(mj_model, c)
            mujoco.mj_jacSite(mj_model, data, jac_p, jac_r, sid)
            np.testing.assert_allclose(kin[i, :2], data.site_xpos[sid][[0, 2]], atol=1e-12)
            np.testing.assert_allclose(jac[i, 0], jac_p[0], atol=1e-12)
            np.testing.assert_allclose(jac[i, 1], jac_p[2], atol=1e-12)
            np.testing.assert_allclose(jac[i, 2], -jac_r[1], atol=1e-12)
            u = x[model.nq:]
            np.testing.assert_allclose(kin[i, 2:4], [jac_p[0] @ u, jac_p[2] @ u], atol=1e-11)
            np.testing.assert_allclose(kin[i, 5], -jac_r[1] @ u, atol=1e-11)
