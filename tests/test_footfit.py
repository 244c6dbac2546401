"""Driven-foot models: a hand-computed static case and recovery of known parameters (synthetic)."""
import numpy as np
import pytest

from gaitsim.core.contact import load_settings
from gaitsim.foot.fit import DrivenFoot, FootParameters, foot_states
from gaitsim.core.datafolder import data_dir
from gaitsim.foot.recording import FootRecording

needs_data = pytest.mark.skipif(not data_dir().is_dir(), reason=f"recordings folder {data_dir()} absent (set GAITSIM_DATA)")


def _static_recording(height, n=40):
    """Synthetic, not measured: the foot held level and still at a given ankle height."""
    t = np.linspace(0, 0.4, n)
    z = np.zeros(n)
    return FootRecording("static", 70.0, "right", "synthetic static foot", t, z + 1.0, z + height, z,
                         z, z + 700.0, z + 1.0)


@pytest.mark.parametrize("model", ["foot_rigid2", "foot_rigid3"])
def test_a_level_foot_at_rest_pushes_with_k_d_to_the_e(model):
    foot = DrivenFoot(model, "impact")
    p = foot.base_params
    heel_bottom = p["heel_y"] - p["heel_radius"]  # below the ankle, foot level
    depth = 0.002
    rec = _static_recording(-heel_bottom - depth)
    sim = foot.simulate(rec, foot.defaults())
    k, e = load_settings()["impact"]["k"], load_settings()["impact"]["e"]
    # Every default sphere is tangent to the sole, so all of them are 2 mm in (to the spec's rounding).
    pen = sim["penetration_m"][len(rec.time_s) // 2]
    np.testing.assert_allclose(pen, depth, atol=5e-5)
    expected = sum(k * d**e for d in pen)
    assert sim["grf_y_N"][len(rec.time_s) // 2] == pytest.approx(expected, rel=1e-9)
    assert abs(sim["grf_x_N"]).max() < 1e-6  # no slip, no friction
    # COP: the force-weighted mean of the sphere positions.
    xs = np.array([p[f"{c}_x"] for c in foot.contacts]) + 1.0
    forces = k * pen**e
    assert sim["cop_x_m"][len(rec.time_s) // 2] == pytest.approx(float(forces @ xs / forces.sum()), rel=1e-9)


def _synthetic_stance(foot, truth):
    """Synthetic, not measured: a foot that rolls from heel to toe, its lowest sphere 2-5 mm into the
    floor, sliding slightly forward; its ground reaction is what `truth` makes of that motion."""
    t = np.linspace(0, 0.6, 61)
    phi = 0.25 * np.cos(np.pi * t / 0.6) - 0.05  # heel strike toe-up, push-off heel-up
    params = foot._system(truth).params
    radii = np.array([params[foot.model.param_names.index(f"{c}_radius")] for c in foot.contacts])
    lowest = np.array([(foot.model.contact_kinematics(foot.model.state(foot_angle=a), params)[:, 1] - radii).min()
                       for a in phi])
    ankle_y = -lowest - (0.002 + 0.003 * np.sin(np.pi * t / 0.6))
    rec = FootRecording("synthetic", 70.0, "right", "synthetic stance", t, 1.0 + 0.02 * t, ankle_y, phi,
                        np.zeros_like(t), np.zeros_like(t), np.zeros_like(t))
    sim = foot.simulate(rec, truth)
    rec.grf_x_N, rec.grf_y_N, rec.cop_x_m = sim["grf_x_N"], sim["grf_y_N"], np.nan_to_num(sim["cop_x_m"])
    return rec


def _truth(foot):
    d = foot.defaults()
    return FootParameters({"heel": 1.6 * d.stiffness["heel"], "metatarsal": 0.7 * d.stiffness["metatarsal"]},
                          1.3 * d.damping, 0.6, {"heel": 0.004, "metatarsal": -0.003},
                          {"heel": -0.002, "metatarsal": 0.003})


@pytest.mark.parametrize("normal", ["impact", "volumetric"])
def test_fit_recovers_known_contact_laws_from_a_synthetic_stance(normal):
    """Geometry known, laws unknown: stiffness per sphere, damping and friction come back."""
    foot = DrivenFoot("foot_rigid2", normal)
    truth = _truth(foot)
    rec = _synthetic_stance(foot, truth)
    assert rec.grf_y_N.max() > 300  # a real load, on both spheres
    pen = foot.simulate(rec, truth)["penetration_m"]
    assert (pen > 0).any(axis=0).all()
    start = FootParameters({c: v * 2.0 for c, v in truth.stiffness.items()}, truth.damping * 0.5, 0.9,
                           dict(truth.dx), dict(truth.dy))
    result = foot.fit([rec], start=start, geometry=False)
    assert result.normal_rmse_pct_bw < 0.01 and result.friction_rmse_pct_bw < 0.01
    got = result.parameters
    for c in foot.contacts:
        assert got.stiffness[c] == pytest.approx(truth.stiffness[c], rel=1e-3)
    assert got.mu == pytest.approx(0.6, rel=1e-3) and got.damping == pytest.approx(truth.damping, rel=1e-2)


def test_fit_with_free_geometry_reproduces_the_forces():
    """All free: sphere depth and stiffness trade against each other on one stance, but the fit
    must still find forces and COP that match (a joint fit over stances separates them)."""
    foot = DrivenFoot("foot_rigid2", "volumetric")
    truth = _truth(foot)
    rec = _synthetic_stance(foot, truth)
    start = FootParameters({c: v * 1.5 for c, v in truth.stiffness.items()}, truth.damping * 0.7, 0.8,
                           {c: v + 0.004 for c, v in truth.dx.items()}, {c: v - 0.002 for c, v in truth.dy.items()})
    result = foot.fit([rec], start=start)
    assert len(result.traces) == 1 and len(result.traces[0]["grf_y_N"]) == len(rec.time_s)
    assert result.normal_rmse_pct_bw < 0.1 and result.friction_rmse_pct_bw < 0.1 and result.cop_rmse_cm < 0.1
    for c in foot.contacts:  # within the bounds
        assert abs(result.parameters.dx[c] - start.dx[c]) <= 0.02 + 1e-12


def test_smoothing_differentiates_a_known_motion():
    t = np.linspace(0, 1, 101)
    rec = FootRecording("s", 70.0, "right", "synthetic", t, np.sin(t), 0.1 + 0 * t, 0.2 * t, 0 * t, 0 * t + 700)
    y = foot_states(rec)
    np.testing.assert_allclose(y[10:-10, 3], np.cos(t[10:-10]), atol=2e-3)
    np.testing.assert_allclose(y[:, 5], 0.2, atol=1e-3)


def test_on_a_treadmill_the_slip_is_against_the_belt(tmp_path):
    """A foot carried backwards by the belt at belt speed does not slip: no friction."""
    foot = DrivenFoot("foot_rigid2", "impact")
    p = foot.base_params
    rec = _static_recording(-(p["heel_y"] - p["heel_radius"]) - 0.002)
    rec.ankle_x_m = 1.0 - 1.1 * (rec.time_s - rec.time_s[0])
    moving = foot.simulate(rec, foot.defaults())
    assert np.abs(moving["grf_x_N"][5:-5]).min() > 100  # against a static floor it slides
    rec.ground_velocity_x_m_s = -1.1
    belt = foot.simulate(rec, foot.defaults())
    assert np.abs(belt["grf_x_N"][5:-5]).max() < 1e-3
    # and the header survives a round trip
    rec.write(tmp_path / "t.csv")
    from gaitsim.foot.recording import read_recording

    assert read_recording(tmp_path / "t.csv").ground_velocity_x_m_s == -1.1


def test_held_out_validation_on_synthetic_stances_of_one_subject():
    """Three synthetic stances of one made-up foot: fitted on two, the third is predicted."""
    from gaitsim.foot.fit import held_out

    foot = DrivenFoot("foot_rigid2", "impact")
    truth = _truth(foot)
    stances = []
    for speed in (0.0, 0.02, 0.04):
        rec = _synthetic_stance(foot, truth)
        rec.ankle_x_m = rec.ankle_x_m + speed * rec.time_s  # each slides differently
        sim = foot.simulate(rec, truth)
        rec.grf_x_N, rec.grf_y_N, rec.cop_x_m = sim["grf_x_N"], sim["grf_y_N"], np.nan_to_num(sim["cop_x_m"])
        stances.append(rec)
    row = held_out(foot, stances, limits=False)
    assert row["folds"] == 3
    assert row["heldout_normal_rmse_pct_bw"] < 1.0 and row["heldout_cop_rmse_cm"] < 0.5
    with pytest.raises(ValueError, match="at least two stances"):
        held_out(foot, stances[:1])


def test_bristle_driven_foot_sticks_then_slides():
    """Held still, the bristles carry no load; dragged steadily, friction settles at mu_d F_n."""
    foot = DrivenFoot("foot_rigid2", "impact", friction="bristle")
    p = foot.base_params
    rec = _static_recording(-(p["heel_y"] - p["heel_radius"]) - 0.002, n=60)
    still = foot.simulate(rec, foot.defaults())
    # The smoothing spline differentiates a constant to ~4e-8 m/s, not to zero: a trace of friction.
    assert np.abs(still["grf_x_N"]).max() < 1e-4 * still["grf_y_N"].max()
    rec.ankle_x_m = 1.0 + 0.2 * (rec.time_s - rec.time_s[0])  # dragged forwards at 0.2 m/s
    dragged = foot.simulate(rec, foot.defaults())
    mu_d = load_settings()["bristle"]["mu_d"]
    np.testing.assert_allclose(dragged["grf_x_N"][-10:], -mu_d * dragged["grf_y_N"][-10:], rtol=1e-3)
    # It starts from undeflected bristles (no force at once), and never exceeds static friction.
    assert abs(dragged["grf_x_N"][0]) < 0.1 * abs(dragged["grf_x_N"][-1])
    mu_s = load_settings()["bristle"]["mu_s"]
    assert np.all(np.abs(dragged["grf_x_N"]) <= mu_s * dragged["grf_y_N"] * (1 + 1e-9))


def test_toe_model_hangs_its_toes_on_the_mtp_spring():
    """Foot held still in the air: the toes sag until the MTP spring holds their weight,
    theta = -m g c / k (small angle, hand-computed), and no ground force acts."""
    from gaitsim.foot.fit import TOE_JOINT

    foot = DrivenFoot("foot_toe", "impact")
    p = foot.base_params
    rec = _static_recording(0.5, n=41)  # half a metre up
    rec.grf_y_N = rec.grf_y_N * 0  # nothing to compare with: only the motion matters here
    system = foot._system(foot.defaults())
    y = foot._with_toes(rec, system, foot_states(rec))
    theta = y[-1, foot.model.coordinate_names.index("mtp")]
    expected = -p["m_toe"] * p["g"] * p["com_x_toe"] / TOE_JOINT["stiffness"]
    assert theta == pytest.approx(expected, rel=0.02)
    assert np.all(foot.simulate(rec, foot.defaults())["grf_y_N"] == 0)


def test_toe_model_on_the_floor_carries_load_on_all_three_spheres():
    foot = DrivenFoot("foot_toe", "impact")
    p = foot.base_params
    rec = _static_recording(-(p["heel_y"] - p["heel_radius"]) - 0.003, n=21)
    sim = foot.simulate(rec, foot.defaults())
    pen = sim["penetration_m"][-1]
    assert pen[foot.contacts.index("heel")] == pytest.approx(0.003, abs=1e-4)
    # The toe sphere sits 1.6 mm above the default sole, so a rigid toe would press 1.4 mm. On its
    # soft MTP spring the toe is pushed up (dorsiflexed) and presses less, but still carries load.
    toe = foot._with_toes(rec, foot._system(foot.defaults()), foot_states(rec))
    assert toe[-1, foot.model.coordinate_names.index("mtp")] > 0
    assert 0 < pen[foot.contacts.index("toe_tip")] < 0.0014
    assert sim["grf_y_N"][-1] > 0


@needs_data
def test_toe_integrated_in_c_matches_an_independent_python_integration():
    """Winter's stance: the C driven integration (gs_driven) against scipy Radau on a Python
    right-hand side built from the model's M and f, the toe's row solved by hand."""
    from scipy.integrate import solve_ivp

    from gaitsim.foot.fit import TOE_JOINT, base_splines
    from gaitsim.foot.datasets import load_winter_appendix_a

    (rec,) = load_winter_appendix_a()
    foot = DrivenFoot("foot_toe", "volumetric")
    fp = foot.initial_guess([rec])
    system = foot._system(fp)
    m, p = foot.model, system.params
    splines = base_splines(rec)
    i = m.coordinate_names.index("mtp")
    slots = [m.input_names.index(f"{c}_fx") for c in foot.contacts]

    def rhs(t, toe):
        x = np.array([*(sp(t) for sp in splines), toe[0], *(sp.derivative()(t) for sp in splines), toe[1]])
        out = system.kernel.contact_outputs(x[None])[0]
        inputs = np.zeros(m.kernel.ninput)
        for c, slot in enumerate(slots):
            inputs[slot:slot + 3] = out[c, 4:7]
        inputs[m.input_names.index("tau_mtp")] = -TOE_JOINT["stiffness"] * toe[0] - TOE_JOINT["damping"] * toe[1]
        mass, forcing = m.dynamics(x, inputs, p)
        prescribed = np.array([sp.derivative(2)(t) for sp in splines])
        return [toe[1], (forcing[i] - mass[i, :i] @ prescribed) / mass[i, i]]

    t = rec.time_s
    ref = solve_ivp(rhs, (t[0], t[-1]), [0.0, 0.0], method="Radau", t_eval=t, rtol=1e-8, atol=1e-10, max_step=1e-3)
    ours = foot._with_toes(rec, system, foot_states(rec))[:, i]
    assert np.abs(ref.y[0]).max() > 0.05  # the toes do move in push-off
    np.testing.assert_allclose(ours, ref.y[0], atol=2e-3)


def test_driven_integration_rejects_bad_inputs():
    foot = DrivenFoot("foot_toe", "volumetric", friction="bristle")
    kernel = foot._system(foot.defaults()).kernel
    nq = foot.model.nq
    t = np.linspace(0, 0.1, 11)
    q = np.zeros((11, nq))
    y0 = np.zeros(2 + kernel.nz)  # free q, free u, one bristle deflection per sphere
    with pytest.raises(ValueError, match="distinct coordinate indices"):
        kernel.integrate_driven([3, 3], t, q, q, q, np.zeros(4 + kernel.nz), t)
    with pytest.raises(ValueError, match=r"u must have shape \(11, 4\)"):
        kernel.integrate_driven([3], t, q, q[:5], q, y0, t)
    with pytest.raises(ValueError, match="y0 must hold 5 entries"):
        kernel.integrate_driven([3], t, q, q, q, np.zeros(2), t)
    with pytest.raises(ValueError, match="increasing times"):
        kernel.integrate_driven([3], t[::-1], q, q, q, y0, t)
    q[:, 1] = 0.5  # held half a metre up: the toe sags on its spring, every deflection stays zero
    full, stats, _ = kernel.integrate_driven([3], t, q, 0 * q, 0 * q, y0, t)
    assert stats["status"] == 0 and full.shape == (11, kernel.ny)
    assert np.all(full[:, 1] == 0.5) and full[-1, 3] < 0 and np.all(full[:, foot.model.nx:] == 0)


def test_the_cli_names_the_foot_models_the_fit_has():
    from gaitsim.foot import cli, fit

    assert cli.FOOT_MODEL_NAMES == list(fit.FOOT_MODELS)  # the CLI keeps its own copy to start fast
