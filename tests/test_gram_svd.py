"""The foot fits' trust-region steps through the Gram matrix (gaitsim/foot/gram_svd.py), and the
plate filter as a matrix (eiv.StanceModel.plate_filter): both must give what scipy gives."""
import numpy as np
import pytest
import scipy.linalg as sl
from scipy.optimize import least_squares
from scipy.optimize._lsq.common import solve_lsq_trust_region

from gaitsim.foot import gram_svd as gs


def _badly_scaled(m=400, n=60, smallest=1e-10, seed=1):
    rng = np.random.default_rng(seed)
    u, _ = np.linalg.qr(rng.standard_normal((m, n)))
    v, _ = np.linalg.qr(rng.standard_normal((n, n)))
    s = np.logspace(0, np.log10(smallest), n) if smallest > 0 else np.r_[np.logspace(0, -3, n - 5), np.zeros(5)]
    return (u * s) @ v.T, rng.standard_normal(m)


@pytest.mark.parametrize("smallest", [1e-3, 1e-10, 0.0])
def test_the_trust_region_step_is_scipys_at_every_radius(smallest):
    """The steps that trf takes from the factors (Levenberg-Marquardt at radius Delta) agree with those
    from scipy's SVD, also when the matrix is rank-deficient (smallest singular value 0) or nearly so."""
    j, f = _badly_scaled(smallest=smallest)
    m, n = j.shape
    factors = {}
    for name, svd in (("scipy", lambda a: sl.svd(a, full_matrices=False)), ("gram", gs.svd_by_gram)):
        u, s, vt = svd(j)
        factors[name] = (u.T @ f, s, vt.T)
    for delta in (1e-3, 1e-1, 10.0, 1e3):
        steps = {k: solve_lsq_trust_region(n, m, uf, s, v, delta)[0] for k, (uf, s, v) in factors.items()}
        model = {k: 0.5 * np.sum((j @ p + f) ** 2) for k, p in steps.items()}
        assert np.linalg.norm(steps["gram"]) <= delta * (1 + 1e-9)
        # the model cost each step reaches: the Gram matrix's step is at least as good, to rounding
        assert model["gram"] <= model["scipy"] + 1e-9 * model["scipy"]
        assert model["gram"] == pytest.approx(model["scipy"], rel=1e-8)


def test_the_singular_values_it_can_resolve_are_scipys_and_the_rest_are_dropped():
    j, _ = _badly_scaled(smallest=1e-12)
    u, s, vt = gs.svd_by_gram(j)
    s_ref = sl.svd(j, compute_uv=False)
    resolved = s > 0
    assert 0 < resolved.sum() < len(s)  # 1e-12 lies below what a Gram matrix resolves
    # a Gram matrix's eigenvalue is good to about n eps s_0^2: relative error n eps (s_0 / s)^2
    bound = 10 * len(s) * np.finfo(float).eps * (s_ref[0] / s_ref[resolved]) ** 2
    assert np.all(np.abs(s[resolved] - s_ref[resolved]) <= bound * s_ref[resolved])
    assert s_ref[~resolved].max() < 1e-6 * s_ref[0]
    assert np.all(s[~resolved] == 0) and np.all(u[:, ~resolved] == 0)
    assert np.allclose((u[:, resolved] * s[resolved]) @ vt[resolved], j, atol=1e-6 * s_ref[0])
    # U's columns lose orthogonality as eps (s_0 / s)^2 (trf needs only s u^T f = v^T J^T f, which
    # does not), so it is checked where that is small
    strong = s > 1e-4 * s[0]
    assert np.allclose(u[:, strong].T @ u[:, strong], np.eye(strong.sum()), atol=1e-6)


def test_a_bounded_fit_ends_where_scipys_own_ends_and_scipy_gets_its_svd_back():
    """A small bounded nonlinear least-squares problem (a damped oscillation, one bound active) solved
    inside gram_svd() lands on scipy's own solution, and leaving the context restores scipy's SVD."""
    from scipy.optimize._lsq import trf

    t = np.linspace(0, 4, 200)
    data = 2.0 * np.exp(-0.7 * t) * np.cos(3.1 * t + 0.2) + 0.01 * np.sin(37 * t)

    def residual(z):
        return z[0] * np.exp(-z[1] * t) * np.cos(z[2] * t + z[3]) - data

    lo, hi = [0, 0, 0, 0.3], [5, 5, 5, 1]  # the phase's lower bound is active at the solution
    own = least_squares(residual, [1, 1, 3, 0.5], bounds=(lo, hi), x_scale="jac", ftol=1e-12, xtol=1e-12)
    before = trf.svd
    with gs.gram_svd():
        assert trf.svd is gs._for_trf
        with gs.gram_svd():  # nested: still replaced on the inner exit
            pass
        assert trf.svd is gs._for_trf
        with gs.scipy_svd():
            exact = least_squares(residual, [1, 1, 3, 0.5], bounds=(lo, hi), x_scale="jac", ftol=1e-12, xtol=1e-12)
        gram = least_squares(residual, [1, 1, 3, 0.5], bounds=(lo, hi), x_scale="jac", ftol=1e-12, xtol=1e-12)
    assert trf.svd is before
    assert own.active_mask[3] == -1 and gram.active_mask[3] == -1
    assert np.allclose(gram.x, own.x, rtol=1e-7, atol=1e-9)
    assert gram.cost == pytest.approx(own.cost, rel=1e-9)
    assert np.array_equal(exact.x, own.x)  # scipy_svd(): scipy's own iterates, to the last bit


def test_the_plate_filter_as_a_matrix_is_the_labs_filter(tmp_path):
    """through_plate filters the fine grid's forces with the lab's zero-lag filter as a matrix: the same
    as filtfilt on the forces to rounding, with and without a plate lag (SYNTHETIC stance)."""
    from gaitsim.foot import eiv, synth

    rec, _ = synth.null_case("csu1", 3)
    m = eiv.StanceModel(eiv.StanceData.from_recording(rec), eiv.EIVOptions())
    rng = np.random.default_rng(0)
    g = rng.standard_normal((len(m.tf), 3, 5)).cumsum(axis=0)  # smooth-ish, like forces
    filtered = m.ch.filter_forces(g, axis=0)
    assert np.allclose(m.through_plate(g), filtered[m.iout], rtol=0, atol=1e-10 * np.abs(filtered).max())
    lag = 0.0123
    at = np.clip(m.iout - lag * m.ch.plate_rate_hz, 0, len(m.tf) - 1)
    i0 = np.minimum(np.floor(at).astype(int), len(m.tf) - 2)
    w = (at - i0)[:, None, None]
    expected = filtered[i0] * (1 - w) + filtered[i0 + 1] * w
    assert np.allclose(m.through_plate(g, lag), expected, rtol=0, atol=1e-10 * np.abs(filtered).max())
    assert m.through_plate(g[:, 0, 0], lag).shape == (len(m.iout),)
