"""Contact laws: the C against plain numpy, signs, continuity, dissipation, and true stiction."""
import numpy as np
import pytest

from gaitsim import _sim
from gaitsim.core.contact import ContactSettingsError, ContactSystem, load_settings

# --- plain numpy versions of shared/DESIGN.md section 4, written independently of src/contact.c ---


def np_step(x, x0, h0, x1, h1):
    d = np.clip((x - x0) / (x1 - x0), 0.0, 1.0)
    return h0 + (h1 - h0) * d**2 * (3 - 2 * d)


def np_impact(d, ddot, k, e, c_max, d_max):
    f = k * np.maximum(d, 0) ** e + np_step(d, 0, 0, d_max, c_max) * ddot
    return np.where(d > 0, np.maximum(f, 0.0), 0.0)


def np_mu(v, mu_s, mu_d, v_s, v_d):
    a = np.abs(v)
    return np.where(a <= v_s, np_step(v, -v_s, mu_s, v_s, -mu_s),
                    np.where(a < v_d, -np.sign(v) * np_step(a, v_s, mu_s, v_d, mu_d), -np.sign(v) * mu_d))


def test_step_impact_and_coulomb_match_numpy():
    rng = np.random.default_rng(1)
    s = load_settings()
    imp, cou = s["impact"], s["coulomb"]
    for x in rng.uniform(-1, 2, 200):
        assert _sim.step(x, 0.0, 1.0, 1.0, 3.0) == pytest.approx(np_step(x, 0.0, 1.0, 1.0, 3.0), rel=1e-14, abs=1e-14)
    for d, ddot in zip(rng.uniform(-0.002, 0.01, 300), rng.normal(0, 0.5, 300)):
        args = (imp["k"], imp["e"], imp["c_max"], imp["d_max"])
        assert _sim.impact_force(d, ddot, *args) == pytest.approx(float(np_impact(d, ddot, *args)), rel=1e-13, abs=1e-12)
    for v in np.concatenate([rng.normal(0, 0.02, 300), [0.0, cou["v_s"], -cou["v_d"], 1.0]]):
        args = (cou["mu_s"], cou["mu_d"], cou["v_s"], cou["v_d"])
        assert _sim.coulomb_mu(v, *args) == pytest.approx(float(np_mu(v, *args)), rel=1e-13, abs=1e-15)


def test_sphere_cap_matches_numpy_and_integrates_to_its_volume():
    R = 0.03
    for d in (1e-4, 0.003, 0.01, 0.03, 0.05):
        cap = _sim.sphere_cap(R, d)
        # Numerical slices: at height h above the sphere's lowest point the disk has radius^2
        # R^2 - (R - h)^2; the cap spans 0 <= h <= d, the surface is at h = d.
        h = np.linspace(0, d, 20001)
        area = np.pi * (R**2 - (R - h) ** 2)
        volume = np.trapezoid(area, h)
        assert cap["volume"] == pytest.approx(np.pi * d**2 * (3 * R - d) / 3, rel=1e-14)
        assert cap["volume"] == pytest.approx(volume, rel=1e-6)
        centroid_height = np.trapezoid(area * h, h) / volume
        assert cap["centroid_depth"] == pytest.approx(d - centroid_height, rel=1e-6)
        assert cap["area"] == pytest.approx(np.pi * (2 * R * d - d * d), rel=1e-14)
        # J = integral of x^2 dV over the cap: a disk of radius r contributes pi r^4 / 4 per unit height.
        assert cap["second_moment"] == pytest.approx(np.trapezoid(np.pi * (R**2 - (R - h) ** 2) ** 2 / 4, h), rel=1e-6)


def test_bristle_law_matches_numpy():
    b = load_settings()["bristle"]
    z_ba = b["beta"] * b["mu_d"] / b["sigma0"]

    def np_zdot(z, v):
        f_ss = b["mu_d"] + (b["mu_s"] - b["mu_d"]) * np.exp(-((v / b["v_stribeck"]) ** 2))
        z_ss = f_ss / b["sigma0"]
        a = abs(z)
        if z * v <= 0 or a <= z_ba:
            alpha = 0.0
        elif a >= z_ss:
            alpha = 1.0
        else:
            alpha = 0.5 * np.sin(np.pi * (a - 0.5 * (z_ss + z_ba)) / (z_ss - z_ba)) + 0.5
        return v * (1 - alpha * a / z_ss)

    rng = np.random.default_rng(2)
    for z, v in zip(rng.uniform(-6e-4, 6e-4, 400), rng.normal(0, 0.02, 400)):
        zd = _sim.bristle_zdot(b, z, v)
        assert zd == pytest.approx(np_zdot(z, v), rel=1e-12, abs=1e-18)
        sigma1 = b["sigma1"] * np.exp(-((v / b["v_stribeck"]) ** 2))
        assert _sim.bristle_mu(b, z, v, zd) == pytest.approx(-(b["sigma0"] * z + sigma1 * zd) - b["sigma2"] * v,
                                                            rel=1e-13, abs=1e-15)


def test_laws_are_continuous_at_first_touch():
    imp, vol = load_settings()["impact"], load_settings()["volumetric"]
    for ddot in (0.0, 1.0, 5.0):  # even touching down fast, the force starts from zero
        f = _sim.impact_force(1e-9, ddot, imp["k"], imp["e"], imp["c_max"], imp["d_max"])
        assert 0 <= f < 1e-6
    cap = _sim.sphere_cap(0.03, 1e-9)
    assert vol["k_v"] * cap["volume"] * (1 + vol["a"] * 5.0) < 1e-6


def test_settings_errors_name_file_table_and_field(tmp_path):
    path = tmp_path / "contact.toml"
    for text, message in [("[impact]\nk = -1.0\n", r"\[impact\]: field 'k' must be positive"),
                          ("[impact]\nstiffness = 1.0\n", r"\[impact\]: unknown field 'stiffness'"),
                          ("[sticky]\n", r"unknown table \[sticky\]"),
                          ("[coulomb]\nmu_s = 0.5\n", r"field 'mu_s' \(0.5\) must be at least mu_d"),
                          ("[bristle]\nbeta = 1.5\n", r"field 'beta' must lie strictly between 0 and 1")]:
        path.write_text(text)
        with pytest.raises(ContactSettingsError, match=message) as info:
            load_settings(path)
        assert str(path) in str(info.value)


# --- the laws in motion, on a 1 kg sled with a sphere under each end (tests/specs/sled.toml) ---


def sled_settings():
    """The defaults with damping scaled to a 1 kg body (the gait values would stop it dead)."""
    s = load_settings()
    s["impact"]["c_max"] = 20.0
    s["volumetric"]["a"] = 0.05
    return s


def _drop(sled, normal, friction="none", height=0.1, duration=1.0, rate=20000, inputs=None, settings=None):
    settings = settings or sled_settings()
    params = sled.default_parameters()
    system = ContactSystem(sled, params, normal, friction, settings=settings, inputs=inputs, passive_joints=False)
    y0 = system.initial_state(sled.state(sled_y=height + params["front_radius"]))
    t = np.linspace(0, duration, int(duration * rate) + 1)
    y, stats, events = system.kernel.integrate(0.0, y0, t, rtol=1e-10, atol=1e-12)
    assert stats["status"] == 0, stats["message"]
    return system, t, y, events


@pytest.mark.parametrize("normal", ["impact", "volumetric"])
def test_a_dropped_sled_rebounds_and_is_never_pulled_down(sled, normal):
    system, t, y, events = _drop(sled, normal)
    out = system.contact_outputs(y)
    fn, pen = out["normal_force"], out["penetration"]
    assert fn.max() > 20.0  # it did land
    assert np.all(fn >= 0.0)  # never tensile
    assert np.all(fn[pen <= 0] == 0.0)  # no force out of contact
    vy = y[:, sled.nq + 1]
    first_contact = np.argmax(fn[:, 0] > 0)
    assert vy[first_contact] < -1.0 and vy[first_contact:].max() > 0.3  # it came back up
    # The first touch is where free fall says it is: t = sqrt(2 h / g).
    onsets = events[0][events[2] < 0]
    assert onsets[0] == pytest.approx(np.sqrt(2 * 0.1 / 9.81), rel=1e-8)


@pytest.mark.parametrize("normal", ["impact", "volumetric"])
def test_energy_lost_in_the_bounce_is_the_work_of_the_damping(sled, normal):
    """Mechanical energy lost over the first bounce equals the integral of the damping power."""
    s = sled_settings()
    system, t, y, _ = _drop(sled, normal, duration=0.3, rate=200000)
    p = sled.default_parameters()
    energy = np.array([sled.energy(x, p).sum() for x in y[:, : sled.nx]])
    out = system.contact_outputs(y)
    d, ddot = out["penetration"], out["penetration_rate"]
    if normal == "impact":
        imp = s["impact"]
        damping_force = np_step(d, 0, 0, imp["d_max"], imp["c_max"]) * ddot * (d > 0)
    else:
        vol = s["volumetric"]
        R = p["front_radius"]
        dd = np.clip(d, 0, None)
        damping_force = vol["k_v"] * np.pi * dd**2 * (3 * R - dd) / 3 * vol["a"] * ddot
    # Where the law clips a tensile total to zero, the whole elastic force is "lost" with it.
    clipped = (d > 0) & (out["normal_force"] == 0)
    assert not clipped.any()  # not reached with these settings: the books below are exact
    power = (damping_force * ddot).sum(axis=1)
    lost = energy[0] - energy[-1]
    assert lost > 1e-3  # J: the bounce did dissipate
    np.testing.assert_allclose(np.trapezoid(power, t), lost, rtol=2e-3)


def test_bristle_friction_holds_a_sub_breakaway_load_without_creep(sled):
    """True stiction: a steady push at half the breakaway force; Coulomb (mu(0) = 0) creeps.

    With the default (gait-scale, heavy) damping the sled settles at once; a normal load that keeps
    oscillating would ratchet the bristles forward, as the elasto-plastic model intends.
    """
    s = load_settings()
    push = 0.5 * s["bristle"]["mu_d"] * 9.81  # N, the sled weighs 9.81 N
    inputs = sled.inputs(front_fx=push / 2, back_fx=push / 2)
    creep = {}
    for friction in ("bristle", "coulomb"):
        system, t, y, _ = _drop(sled, "impact", friction, height=0.0, duration=3.0, rate=100, inputs=inputs,
                                settings=s)
        x = y[:, 0]
        creep[friction] = x[-1] - x[100]  # from 1 s (settled) to 3 s
    assert abs(creep["bristle"]) < 1e-9, creep
    assert creep["coulomb"] > 1e-4, creep  # the Adams law has no true stiction: it slides slowly


def test_bristle_slides_above_breakaway_at_the_coulomb_level(sled):
    s = load_settings()
    push = 1.5 * s["bristle"]["mu_s"] * 9.81
    inputs = sled.inputs(front_fx=push / 2, back_fx=push / 2)
    system, t, y, _ = _drop(sled, "impact", "bristle", height=0.0, duration=1.0, rate=100, inputs=inputs,
                            settings=s)
    ax = np.gradient(y[:, sled.nq], t)[50:]  # steady sliding: (push - mu_d m g) / m
    np.testing.assert_allclose(ax.mean(), push - s["bristle"]["mu_d"] * 9.81, rtol=2e-2)


def test_bristle_deflection_along_a_prescribed_slip_history():
    b = load_settings()["bristle"]
    t = np.linspace(0, 0.5, 51)
    steady = b["mu_d"] + (b["mu_s"] - b["mu_d"]) * np.exp(-((0.1 / b["v_stribeck"]) ** 2))
    z = _sim.bristle_along(b, t, np.full(51, 0.1), np.full(51, 100.0))
    assert z[-1] == pytest.approx(steady / b["sigma0"], rel=1e-6)  # sliding: the steady deflection
    z = _sim.bristle_along(b, t, np.zeros(51), np.full(51, 100.0), z0=1e-4)
    assert np.all(z == 1e-4)  # no slip, loaded: the bristle holds (true stiction)
    z = _sim.bristle_along(b, t, np.zeros(51), np.zeros(51), z0=1e-4)
    assert z[-1] < 1e-4 * 1e-6  # unloaded: released (tau_release = 1 ms)
    with pytest.raises(ValueError, match="one length"):
        _sim.bristle_along(b, t, np.zeros(5), np.zeros(51))


def test_volumetric_options_restitution_damping_and_rolling_resistance_match_numpy():
    """The diagnosis's two law options (off by default): the damping while a sphere recovers,
    a (1 + restitution_excess), and a rolling-resistance moment -arm fn tanh(omega / rate)."""
    from gaitsim.core.model import load_model

    model = load_model("foot_rigid2")
    p = model.default_parameters()
    s = load_settings()
    rng = np.random.default_rng(3)
    n = 400
    # free foot states: ankle x, y, foot angle, then their rates; both spheres in or near contact
    Y = np.column_stack([rng.uniform(-0.1, 0.1, n), rng.uniform(0.062, 0.074, n), rng.uniform(-0.03, 0.03, n),
                         rng.normal(0, 0.3, n), rng.normal(0, 0.2, n), rng.normal(0, 3.0, n)])
    plain = ContactSystem(model, np.asarray(p), "volumetric", "coulomb", s).contact_outputs(Y)
    s["volumetric"].update(restitution_excess=1.5, rolling_arm=0.01, rolling_rate=0.5)
    out = ContactSystem(model, np.asarray(p), "volumetric", "coulomb", s).contact_outputs(Y)
    vol = s["volumetric"]
    d, ddot = out["penetration"], out["penetration_rate"]
    inside = d > 0
    assert inside.sum() > 100 and (inside & (ddot < 0)).sum() > 50 and (inside & (ddot > 0)).sum() > 50
    radius = np.array([p[f"{c}_radius"] for c in model.contact_names])
    dd = np.clip(d, 0, 2 * radius)
    volume = np.pi * dd ** 2 * (3 * radius - dd) / 3
    a = np.where(ddot < 0, vol["a"] * (1 + vol["restitution_excess"]), vol["a"])
    fn = np.where(inside, np.maximum(0.0, vol["k_v"] * volume * (1 + a * ddot)), 0.0)
    np.testing.assert_allclose(out["normal_force"], fn, rtol=1e-12, atol=1e-9)
    compressing = ddot >= 0  # compressing, the law is Gonthier's as written
    np.testing.assert_allclose(out["normal_force"][compressing], plain["normal_force"][compressing], rtol=1e-14)
    # The moment about the centre: the plain law's (friction at the centroid, the damping's rolling
    # term with the recovering damping) and the rolling resistance on top
    omega = Y[:, 5:6]
    second = np.pi * dd ** 3 * (20 * radius ** 2 - 15 * radius * dd + 3 * dd ** 2) / 60
    roll_plain = np.where(plain["normal_force"] > 0, -vol["k_v"] * vol["a"] * second * omega, 0.0)
    roll = np.where(out["normal_force"] > 0, -vol["k_v"] * a * second * omega
                    - vol["rolling_arm"] * out["normal_force"] * np.tanh(omega / vol["rolling_rate"]), 0.0)
    lever_plain = (plain["mz"] - roll_plain)
    lever = (out["mz"] - roll)
    # what is left is the friction's moment: lever * ft, the same lever in both
    both = (out["tangential_force"] != 0) & (plain["tangential_force"] != 0)
    assert both.sum() > 50
    np.testing.assert_allclose((lever / np.where(both, out["tangential_force"], 1.0))[both],
                               (lever_plain / np.where(both, plain["tangential_force"], 1.0))[both], rtol=1e-9)
    bad = dict(s)
    bad["volumetric"] = dict(vol, restitution_excess=-1.0)
    with pytest.raises(ContactSettingsError, match="restitution_excess"):
        ContactSystem(model, np.asarray(p), "volumetric", "coulomb", bad)
