"""The analytic Jacobian (issue 11): the generated model derivatives, the contact laws' derivatives
in C and the walk's assembly against central differences of the right-hand side, at 200 random
states per model and law; and integrations that end where the finite-difference Jacobian's do."""
import numpy as np
import pytest

from gaitsim.core.contact import ContactSystem, load_settings
from gaitsim.core.model import load_model
from gaitsim.walking.walker import Walker, load_walk_settings

STATES = 200
AGREEMENT = 1e-6  # relative to the column's largest entry (relative_error)


def central_jacobian(rhs, y, rel=1e-4):
    """Central differences at steps h, h/2, h/4, Richardson-extrapolated in pairs: the Jacobian
    (error of order h^4, round-off about 1e-12 of the column), and a mask of the columns whose two
    extrapolations agree within 1e-8 (a law's switch inside the step spoils a difference, not the
    analytic slope). Plain central differences are too noisy to check 1e-6: 1e-5 of the column at
    worst, measured."""
    n = len(y)
    J = np.empty((n, n))
    smooth = np.ones(n, dtype=bool)
    for j in range(n):
        h = rel * max(abs(y[j]), 1e-2)
        d = []
        for step in (h, h / 2, h / 4):
            yp, ym = y.copy(), y.copy()
            yp[j] += step
            ym[j] -= step
            d.append((rhs(0.0, yp) - rhs(0.0, ym)) / (2 * step))
        coarse, fine = (4 * d[1] - d[0]) / 3, (4 * d[2] - d[1]) / 3
        J[:, j] = fine
        smooth[j] = np.abs(coarse - fine).max() <= 1e-8 * (np.abs(fine).max() + 1e-300)
    return J, smooth


def relative_error(Ja, Jf, smooth):
    """Largest |analytic - differences| over the smooth columns, each relative to its column's
    largest entry (a column is the response to one state)."""
    scale = np.abs(Jf[:, smooth]).max(axis=0) + 1e-300
    return float((np.abs(Ja - Jf)[:, smooth] / scale).max())


def random_states(system, model, rng, n):
    """States with some spheres in the floor: random posture and rates, then the base lowered so
    that a random sphere penetrates 0-5 mm (a tenth of the states clear of the floor)."""
    out = []
    params = system.params
    for _ in range(n):
        x = np.zeros(model.nx)
        nq = model.nq
        x[:nq] = rng.uniform(-0.4, 0.4, nq)
        x[0] = rng.uniform(-0.5, 0.5)
        x[1] = 0.0
        x[nq:] = rng.uniform(-1.5, 1.5, nq)
        kin = model.kernel.contact_kinematics_along(x[None, :], params)[0].reshape(-1, 6)
        radius = np.array([params[model.param_names.index(f"{c}_radius")] for c in model.contact_names])
        c = rng.integers(len(radius))
        depth = rng.uniform(0.0, 5e-3) if rng.random() > 0.1 else -0.05
        x[1] = radius[c] - kin[c, 1] - depth  # the sphere's centre at radius - depth above the floor
        y = np.concatenate([x, rng.uniform(-4e-4, 4e-4, system.ny - model.nx)])
        out.append(y)
    return out


LAWS = [("impact", "coulomb", {}), ("volumetric", "coulomb", {}), ("volumetric", "bristle", {}),
        ("impact", "none", {}), ("volumetric", "coulomb", {"restitution_excess": 3.0, "rolling_arm": 0.01})]


@pytest.mark.parametrize("model_name", ["gait2d", "foot_rigid2", "foot_rigid3", "foot_toe"])
@pytest.mark.parametrize("normal,friction,options", LAWS, ids=[f"{n}-{f}{'-options' if o else ''}" for n, f, o in LAWS])
def test_the_analytic_jacobian_agrees_with_central_differences(model_name, normal, friction, options):
    model = load_model(model_name)
    settings = load_settings()
    settings[normal].update(options)
    system = ContactSystem(model, model.default_parameters(), normal, friction, settings, passive_joints=True)
    rng = np.random.default_rng(11)
    worst, used, touching = 0.0, 0, 0
    for y in random_states(system, model, rng, STATES):
        Ja = system.kernel.jacobian(0.0, y)
        Jf, smooth = central_jacobian(system.kernel.rhs, y)
        used += smooth.sum()
        touching += bool(np.any(system.kernel.clearance(y) < 0))
        worst = max(worst, relative_error(Ja, Jf, smooth))
    assert used >= 0.9 * STATES * system.ny, used  # a switch inside the step is rare
    assert touching >= 0.5 * STATES, touching
    assert worst < AGREEMENT, worst


def walk_states(walker, rng, n):
    """States along the default walk, perturbed: posture by 0.05 rad, rates by 0.3, and the
    controller's states (phase, speed estimate, integral) moved too."""
    walk = walker.simulate(steps=4)
    rows = walk.states[rng.integers(len(walk.states), size=n)].copy()
    nq = walker.model.nq
    rows[:, 2:nq] += rng.normal(0, 0.05, (n, nq - 2))
    rows[:, nq:2 * nq] += rng.normal(0, 0.3, (n, nq))
    iz = walker.model.nx
    rows[:, iz] = rng.uniform(0, 3, n)
    rows[:, iz + 1] += rng.normal(0, 0.1, n)
    rows[:, iz + 2] += rng.normal(0, 0.05, n)
    rows[:, iz + 3] = np.where(rng.random(n) < 0.3, rng.uniform(0.05, 0.95, n), 1.0)  # some while starting
    return rows


@pytest.mark.parametrize("normal,friction,states", [("volumetric", "coulomb", STATES), ("volumetric", "bristle", 60),
                                                    ("impact", "coulomb", 60)])
def test_the_walk_jacobian_agrees_with_central_differences(normal, friction, states):
    """The walk's assembly (the model, the contacts and the controller, all analytic) against
    central differences of the whole walk right-hand side; the default feet at 200 states, the
    bristle's extra states and the IMPACT law at 60."""
    walker = Walker(load_walk_settings(overrides={"contact": {"normal": normal, "friction": friction}}))
    rng = np.random.default_rng(12)
    worst, used = 0.0, 0
    for y in walk_states(walker, rng, states):
        Ja = walker.kernel.jacobian(0.0, y)
        Jf, smooth = central_jacobian(walker.kernel.rhs, y)
        used += smooth.sum()
        worst = max(worst, relative_error(Ja, Jf, smooth))
    assert used >= 0.8 * states * walker.kernel.ny, used
    assert worst < AGREEMENT, worst


def test_the_finite_difference_fallback_walks_the_same_walk():
    """The same walk with the Jacobian by differences (integration.jacobian = "differences") at a
    tight tolerance: the two meet within a tenth of a millimetre at every output row."""
    tight = {"rtol": 1e-8, "atol": 1e-9, "jacobian_max_age": 1, "max_wall_s": 120.0}
    ours = Walker(load_walk_settings(overrides={"integration": tight})).simulate(duration_s=2.0)
    fd = Walker(load_walk_settings(overrides={"integration": {**tight, "jacobian": "differences"}})).simulate(duration_s=2.0)
    n = min(len(ours.states), len(fd.states))
    hip = slice(0, 2)
    assert np.abs(ours.states[:n, hip] - fd.states[:n, hip]).max() < 1e-4
    assert ours.stats["rhs_evals"] < 0.5 * fd.stats["rhs_evals"]


def test_a_bad_jacobian_setting_is_refused():
    from gaitsim.walking.walker import WalkSettingsError
    with pytest.raises(WalkSettingsError, match="integration.jacobian"):
        load_walk_settings(overrides={"integration": {"jacobian": "symbolic"}})
