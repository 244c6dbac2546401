"""The trust-region solver of the foot fits, with its SVD taken through the Gram matrix.

scipy's least_squares (method "trf", tr_solver "exact") factors the scaled Jacobian J (about
1400 x 290 for one stance of the EIV fit) by a dense SVD at every iteration: half of a diagnosis's
time (measured: 1258 SVDs, 79 of 161 s on one core). It uses the factors only as s, V and U^T f,
so the eigen-decomposition of J^T J = V diag(s^2) V^T gives the same step: U = J V / s. That is
J^T J (3.5 ms), eigh (8 ms) and J V (7 ms) against 50 ms for the SVD (one core, 1700 x 290).

What the Gram matrix loses is the small singular values: below sqrt(n eps) of the largest they are
rounding. Those directions are dropped (s = 0, U's column 0): the step is then the minimum-norm
one, and scipy's rank test sees the drop and takes its damped (Levenberg-Marquardt) branch. Their
share of the gradient, s_k u_k^T f, is below that size too. The iterates are trf's own; nothing
else of the algorithm changes.

Used as a context manager around least_squares (`with gram_svd():`). It replaces the function
scipy's trf module calls by name; if a scipy release no longer has it there, the context does
nothing and the fit runs on scipy's own SVD, slower and the same.
"""
from __future__ import annotations

import threading
from contextlib import contextmanager

import numpy as np
from scipy.linalg import eigh

try:
    from scipy.optimize._lsq import trf as _trf
except ImportError:  # a scipy that moved its solver: fall back to its own SVD
    _trf = None

_lock = threading.Lock()
_users = 0
_exact = 0  # inside scipy_svd(): trf takes scipy's own SVD, also inside gram_svd()
_scipy_svd = getattr(_trf, "svd", None)


def svd_by_gram(a: np.ndarray, full_matrices: bool = False, **_ignored):
    """U, s, V^T of a tall matrix through its Gram matrix, s descending, as scipy.linalg.svd returns
    them with full_matrices=False; the singular values that the Gram matrix cannot resolve are 0."""
    a = np.asarray(a, dtype=float)
    m, n = a.shape
    if full_matrices or m < n:
        return _scipy_svd(a, full_matrices=full_matrices)
    lam, v = eigh(a.T @ a, driver="evd")
    lam, v = lam[::-1], v[:, ::-1]
    s = np.sqrt(np.clip(lam, 0.0, None))
    keep = s > np.sqrt(n * np.finfo(float).eps) * s[0] if s[0] > 0 else np.zeros(n, dtype=bool)
    s = np.where(keep, s, 0.0)
    u = np.zeros((m, n))
    u[:, keep] = (a @ v[:, keep]) / s[keep]
    return u, s, v.T


def _for_trf(a, full_matrices=False, **options):
    """What trf calls as its svd while gram_svd() is on."""
    if _exact:
        return _scipy_svd(a, full_matrices=full_matrices, **options)
    return svd_by_gram(a, full_matrices)


@contextmanager
def scipy_svd():
    """While inside, the foot fits take scipy's own SVD again. For the SYNTHETIC truths
    (synth.make_truth): their fits stop on an evaluation limit, unconverged, at a point that hangs
    on the last bits of every step, so another SVD is another truth; the truths, and what the tests
    and the bench measure on them, stay the ones scipy's SVD makes."""
    global _exact
    with _lock:
        _exact += 1
    try:
        yield
    finally:
        with _lock:
            _exact -= 1


@contextmanager
def gram_svd():
    """While inside, scipy's trust-region-reflective solver takes its SVDs through the Gram matrix.
    Nested and threaded uses share one replacement; the last to leave puts scipy's back."""
    global _users
    if _scipy_svd is None:
        yield
        return
    with _lock:
        _users += 1
        _trf.svd = _for_trf
    try:
        yield
    finally:
        with _lock:
            _users -= 1
            if _users == 0:
                _trf.svd = _scipy_svd
