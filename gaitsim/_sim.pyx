# cython: language_level=3, boundscheck=False, wraparound=False
"""Python face of the contact-augmented system and the C integrator (src/contact.c, src/integrator.c).

A System owns copies of everything the C reads (parameters, inputs, contact settings), so nothing
it points to can be freed or changed under it. One integrate() call runs entirely in C.

The boundary: every entry point checks its arguments once per call, before any C runs, and
refuses with a ValueError naming the argument: complex or non-numeric values, wrong shapes,
non-finite states, times and parameters, output times that are infinite or do not increase
strictly, non-positive or non-finite tolerances, negative caps. The caps always apply: a
max_steps or max_wall_s of 0 means DEFAULT_MAX_STEPS or DEFAULT_MAX_WALL_S, never unbounded; at
most MAX_OUTPUT_ROWS output times per call. The C checks the same again (a C caller is held to it
too) and its refusal also comes back as a ValueError.

Threads: a System or Walk is never written after construction (a run's settings live on its own
stack), so one may be shared between threads, and runs release the GIL and proceed in parallel.
"""
import json
import math

import numpy as np

from cpython.pycapsule cimport PyCapsule_GetPointer, PyCapsule_IsValid
from libc.math cimport ceil, isfinite
from libc.string cimport memset

cdef extern from "gaitsim_model.h" nogil:
    ctypedef struct gs_model:
        int abi
        const char *name
        int nq, nx, ninput, nparam, ncontact, npoint, nkin
        const char *(*metadata)() noexcept nogil

cdef extern from "gaitsim_model.h" nogil:
    int GS_MODEL_ABI

cdef extern from "gaitsim_contact.h" nogil:
    int GS_MAX_CONTACTS, GS_MAX_INPUTS, GS_MAX_Q, GS_NCONTACT_OUT
    ctypedef struct gs_bristle:
        double mu_s, mu_d, v_stribeck, sigma0, sigma1, sigma2, beta, tau_release
    ctypedef struct gs_cap:
        double volume, centroid_depth, area, second_moment
    ctypedef struct gs_contact:
        int normal, friction
        double radius, k, e, c_max, d_max, k_v, a, mu_s, mu_d, v_s, v_d
        double restitution_excess, rolling_arm, rolling_rate
        gs_bristle bristle
        int z_index, input_fx
    ctypedef struct gs_system:
        const gs_model *model
        const double *params
        const double *inputs
        int ncontact
        gs_contact contact[16]
        int nz
        int joint_input[64]
        double joint_stiffness, joint_damping
        double joint_rest[64]
    double gs_step(double x, double x0, double h0, double x1, double h1)
    double gs_impact_force(double d, double ddot, double k, double e, double c_max, double d_max)
    double gs_coulomb_mu(double v, double mu_s, double mu_d, double v_s, double v_d)
    gs_cap gs_sphere_cap(double R, double d)
    double gs_volumetric_force(double R, double d, double ddot, double k_v, double a)
    double gs_bristle_zdot(const gs_bristle *b, double z, double v)
    double gs_bristle_mu(const gs_bristle *b, double z, double v, double zdot)
    int gs_bristle_check(const gs_bristle *b)
    double GS_BRISTLE_MAX_SUBSTEPS
    int gs_bristle_along(const gs_bristle *b, int n, const double *t, const double *slip, const double *fn,
                         double z0, double h_max, double *z)
    int gs_system_rhs(const gs_system *s, double t, const double *y, double *ydot)
    int gs_system_jacobian(const gs_system *s, double t, const double *y, const double *ydot, double *J)
    void gs_system_contact_outputs(const gs_system *s, const double *y, double *out)
    void gs_system_clearance(const gs_system *s, const double *y, double *g)
    ctypedef struct gs_driven:
        const gs_system *system
        int nfree
        int free_q[64]
        int nsample
        const double *t
        const double *q
        const double *u
        const double *a
    int gs_driven_rhs(const gs_driven *d, double t, const double *y, double *ydot)
    void gs_driven_clearance(const gs_driven *d, double t, const double *y, double *g)
    void gs_driven_full_state(const gs_driven *d, double t, const double *y, double *full)

cdef extern from "gaitsim_walk.h" nogil:
    ctypedef struct gs_walk:
        gs_system system
        double fourier[3][11]
        double start_delta[3][11]
        double start_hold, start_fade
        double period
        int joint_q[6]
        int joint_input[6]
        double kp[3]
        double kd[3]
        double tau_max[3]
        int pitch_q, speed_u
        double balance_gain, balance_rate_gain, rate_min, rate_max
        double pitch_set0, pitch_set_min, pitch_set_max, speed_target, speed_gain, speed_igain, speed_tau
        double trunk_kp, trunk_kd, swing_world, placement_gain, strike_window, strike_rate
        double stand[3]
        double pitch_stand, ramp_s, ramp_rate_floor, start_lean
        double stand_com_gain, stand_speed_gain, stand_com_offset
        int com_point, nfeet_points
        int feet_point[4]
        double ramp_goal
        int contact_side[16]
        int hip_y_q
        double hip_min, pitch_limit
        int nwatch
        int watch_point[8]
        double phase_stop
        int push_input
        double push_t0, push_duration, push_fx, push_fy
    void gs_walk_control_at(const gs_walk *w, const double *y, double *tau, double *phase_rate, double *pitch_set)
    int gs_walk_rhs(const gs_walk *w, double t, const double *y, double *ydot)
    int gs_walk_jacobian(const gs_walk *w, double t, const double *y, const double *ydot, double *J)
    int gs_walk_nevents(const gs_walk *w)
    void gs_walk_events(const gs_walk *w, const double *y, double *g)


cdef extern from "gaitsim_integrator.h" nogil:
    long GS_DEFAULT_MAX_STEPS
    double GS_DEFAULT_MAX_WALL_S
    ctypedef int (*gs_rhs_fn)(void *ctx, double t, const double *y, double *ydot) noexcept nogil
    ctypedef void (*gs_event_fn)(void *ctx, double t, const double *y, double *g) noexcept nogil
    ctypedef int (*gs_jac_fn)(void *ctx, double t, const double *y, const double *f, double *J) noexcept nogil
    ctypedef struct gs_options:
        int method
        double rtol, atol, h_init, h_max, h_event
        long max_steps
        double max_wall_s
        int jacobian_max_age, restart_on_events
        const int *terminal
        int second_order
        gs_jac_fn jacobian
        int filter_fresh_only
    ctypedef struct gs_stats:
        long steps, rejected, rhs_evals, jacobians, factorizations, events
        int status
        double t_reached
        int nout_filled
        int stop_event
        char message[256]
    int gs_integrate(int n, gs_rhs_fn f, void *ctx, gs_event_fn events, int nevents, double t0,
                     const double *y0, int nout, const double *t_out, double *y_out, const gs_options *opt,
                     gs_stats *stats, int max_events, double *event_t, int *event_index, int *event_dir)

NORMAL_LAWS = {"impact": 0, "volumetric": 1}
FRICTION_LAWS = {"none": 0, "coulomb": 1, "bristle": 2}
METHODS = {"ros34pw2": 0, "rodas3": 1}
STATUS = {0: "success", 1: "step size underflow", 2: "right-hand side failure", 3: "non-finite state",
          4: "step limit", 5: "wall-time limit", 6: "singular iteration matrix", 7: "bad input",
          8: "stopped at a terminal event"}
CONTACT_OUTPUTS = ("penetration", "penetration_rate", "normal_force", "tangential_force", "fx", "fy", "mz", "slip")
GS_BAD_INPUT = 7

DEFAULT_MAX_STEPS = GS_DEFAULT_MAX_STEPS    # accepted + rejected steps when max_steps is 0
DEFAULT_MAX_WALL_S = GS_DEFAULT_MAX_WALL_S  # s, when max_wall_s is 0
# Output rows per call: 1e6 rows of the 18-state system are 144 MB. A request for more is
# refused, not truncated, so that no caller gets fewer rows than it asked for without knowing.
MAX_OUTPUT_ROWS = 1_000_000
MAX_EVENTS = 1_000_000                      # the event log is allocated up front (16 B each)
MAX_BRISTLE_SUBSTEPS = int(GS_BRISTLE_MAX_SUBSTEPS)
_MAX_COUNT = 2**62                          # fits a C long


# --- the argument checks every entry point shares (also used by gaitsim.core, walking, studies) ---

_F64 = np.dtype(np.float64)


cdef Py_ssize_t _first_nonfinite(const double[::1] v) noexcept nogil:
    cdef Py_ssize_t i
    for i in range(v.shape[0]):
        if not isfinite(v[i]):
            return i
    return -1


cdef Py_ssize_t _first_not_increasing(const double[::1] v) noexcept nogil:
    cdef Py_ssize_t i
    for i in range(1, v.shape[0]):
        if not v[i] > v[i - 1]:
            return i
    return -1


def real_array(name, value):
    """value as a C-contiguous float64 array (no copy if it is one); ValueError naming `name` if it
    is complex (checked before the cast, which would drop the imaginary part) or not numeric."""
    if type(value) is np.ndarray and value.dtype is _F64 and value.flags.c_contiguous:
        return value  # the common case, and the hot path of rhs(): nothing to convert
    if isinstance(value, (str, bytes)) or np.iscomplexobj(value):
        kind = "complex" if np.iscomplexobj(value) else "text"
        raise ValueError(f"{name} is {kind}: it must hold real numbers")
    try:
        arr = np.asarray(value)
        if arr.dtype.kind in "USV":
            raise TypeError(f"dtype {arr.dtype}")
        return np.ascontiguousarray(arr, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must hold real numbers ({exc})") from None


cpdef double real_number(name, value) except? -1.0:
    """value as a float; ValueError naming `name` for complex, boolean, text or array values."""
    if type(value) is float:
        return value
    if (isinstance(value, (bool, np.bool_, str, bytes, complex, np.complexfloating))
            or (isinstance(value, np.ndarray) and value.ndim != 0)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None


cpdef double positive(name, value) except? -1.0:
    """A finite number > 0 (tolerances, step sizes that must be given)."""
    cdef double v = real_number(name, value)
    if not (isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be positive and finite, got {v!r}")
    return v


cpdef double non_negative(name, value, zero_means=None) except? -1.0:
    """A finite number >= 0; zero_means says what 0 stands for, in the message."""
    cdef double v = real_number(name, value)
    if not (isfinite(v) and v >= 0.0):
        extra = f" (0: {zero_means})" if zero_means else ""
        raise ValueError(f"{name} must be finite and not negative{extra}, got {v!r}")
    return v


def count(name, value, minimum=0, maximum=_MAX_COUNT, zero_means=None):
    """A whole number in [minimum, maximum] (an integral float is accepted)."""
    if type(value) is int:
        v = value
    elif isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a whole number, got {value!r}")
    elif isinstance(value, (int, np.integer)):
        v = int(value)
    elif isinstance(value, (float, np.floating)) and math.isfinite(value) and float(value).is_integer():
        v = int(value)
    else:
        raise ValueError(f"{name} must be a whole number, got {value!r}")
    if not minimum <= v <= maximum:
        extra = f" (0: {zero_means})" if zero_means else ""
        raise ValueError(f"{name} must be a whole number in [{minimum}, {maximum}]{extra}, got {v}")
    return v


def require_finite(name, arr, names=None, what="values"):
    """ValueError at the first non-finite entry of the float64 array arr, e.g. "y0[3] (hip_r) is
    inf: the state must be finite"; names label the last axis. One pass in C."""
    if arr.size == 0:
        return
    flat = arr if arr.ndim == 1 and arr.dtype is _F64 and arr.flags.c_contiguous else (
        np.ascontiguousarray(arr, dtype=np.float64).reshape(-1))
    cdef Py_ssize_t k = _first_nonfinite(flat)
    if k < 0:
        return
    idx = tuple(int(i) for i in np.unravel_index(k, arr.shape))
    last = idx[len(idx) - 1]  # (no negative indices: this module is compiled with wraparound=False)
    label = f" ({names[last]})" if names is not None and len(names) == arr.shape[arr.ndim - 1] else ""
    raise ValueError(f"{name}[{', '.join(map(str, idx))}]{label} is {float(flat[k])!r}: {what} must be finite")


def all_finite(arr) -> bool:
    """Whether every entry of arr is finite (one pass in C, no temporary array)."""
    flat = np.ascontiguousarray(arr, dtype=np.float64).reshape(-1)
    return flat.shape[0] == 0 or _first_nonfinite(flat) < 0


def state_vector(name, value, names, what="the state"):
    """A finite real vector with one entry per name."""
    arr = real_array(name, value)
    if arr.ndim != 1 or arr.shape[0] != len(names):
        raise ValueError(f"{name} must have {len(names)} entries ({', '.join(names)}); got shape {arr.shape}")
    require_finite(name, arr, names, what)
    return arr


def increasing(name, ta, what="output times"):
    """ValueError naming the first entry of the vector ta that does not exceed the one before."""
    cdef Py_ssize_t i = _first_not_increasing(ta)
    if i > 0:
        raise ValueError(f"{name}[{i}] = {float(ta[i])!r} s does not follow {name}[{i - 1}] = {float(ta[i - 1])!r} "
                         f"s: {what} must be strictly increasing")


def output_times(name, value, t0=None, int minimum=1):
    """Finite, strictly increasing output times (at least `minimum`, at most MAX_OUTPUT_ROWS), none
    before t0."""
    ta = real_array(name, value)
    if ta.ndim != 1 or ta.shape[0] < minimum:
        raise ValueError(f"{name} must be a vector of at least {minimum} output time(s); got shape {ta.shape}")
    if ta.shape[0] > MAX_OUTPUT_ROWS:
        raise ValueError(f"{name} holds {ta.shape[0]} output times, more than the {MAX_OUTPUT_ROWS} allowed per "
                         "call: sample more coarsely or split the run")
    require_finite(name, ta, what="output times")
    increasing(name, ta)
    if t0 is not None and not ta[0] >= t0:
        raise ValueError(f"{name}[0] = {float(ta[0])!r} s is before t0 = {float(t0)!r} s")
    return ta


def tolerances(rtol, atol):
    """(rtol, atol), both positive and finite."""
    r, a = real_number("rtol", rtol), real_number("atol", atol)
    if not (math.isfinite(r) and r > 0.0 and math.isfinite(a) and a > 0.0):
        raise ValueError(f"rtol and atol must be positive and finite; got rtol = {r!r}, atol = {a!r}")
    return r, a


_STEPS_ZERO = f"the default {DEFAULT_MAX_STEPS}"
_WALL_ZERO = f"the default {DEFAULT_MAX_WALL_S:g} s"


def caps(max_steps, max_wall_s):
    """(max_steps, max_wall_s) as validated; 0 stands for DEFAULT_MAX_STEPS / DEFAULT_MAX_WALL_S."""
    return count("max_steps", max_steps, zero_means=_STEPS_ZERO), non_negative("max_wall_s", max_wall_s, _WALL_ZERO)


def _step_cap(h_max, t0, t_end, max_steps):
    """A fixed h_max that cannot reach t_end within the step cap would only run into it: refuse now."""
    cap = max_steps or DEFAULT_MAX_STEPS
    if h_max > 0 and (t_end - t0) / h_max > cap:
        raise ValueError(f"h_max = {h_max:g} s needs at least {(t_end - t0) / h_max:.3g} steps from t0 = {t0:g} s to "
                         f"t_out[-1] = {t_end:g} s, more than max_steps = {cap}: raise h_max or max_steps")


cdef _options(gs_options *opt, method, rtol, atol, h_init, h_max, h_event, max_steps, max_wall_s,
              jacobian_max_age, double t0, double t_end):
    """Fill opt from validated arguments (terminal and restart_on_events are the caller's)."""
    memset(opt, 0, sizeof(gs_options))
    opt.method = method
    opt.rtol, opt.atol = tolerances(rtol, atol)
    opt.h_init = non_negative("h_init", h_init, "estimated")
    opt.h_max = non_negative("h_max", h_max, "unlimited")
    opt.h_event = non_negative("h_event", h_event, "1e-5 s")
    opt.max_steps, opt.max_wall_s = caps(max_steps, max_wall_s)
    opt.jacobian_max_age = count("jacobian_max_age", jacobian_max_age, maximum=2**31 - 1, zero_means="every step")
    opt.restart_on_events = 1
    opt.terminal = NULL
    _step_cap(opt.h_max, t0, t_end, opt.max_steps)


cdef _check_run(const gs_stats *st):
    """The C's own refusal (a check the Python side missed) as the same ValueError."""
    if st.status == GS_BAD_INPUT:
        message = st.message.decode("utf-8", "replace")
        if message.startswith("out of memory"):
            raise MemoryError(message)
        raise ValueError(message)


# Scalar laws, for tests against numpy (the C the system uses, unchanged).
def step(double x, double x0, double h0, double x1, double h1):
    return gs_step(x, x0, h0, x1, h1)


def impact_force(double d, double ddot, double k, double e, double c_max, double d_max):
    return gs_impact_force(d, ddot, k, e, c_max, d_max)


def coulomb_mu(double v, double mu_s, double mu_d, double v_s, double v_d):
    return gs_coulomb_mu(v, mu_s, mu_d, v_s, v_d)


def sphere_cap(double radius, double depth):
    cdef gs_cap c = gs_sphere_cap(radius, depth)
    return {"volume": c.volume, "centroid_depth": c.centroid_depth, "area": c.area,
            "second_moment": c.second_moment}


def volumetric_force(double radius, depth, rate, double k_v, double a):
    """Volumetric normal force (N) along arrays of penetration depth (m) and rate (m/s)."""
    cdef double[::1] d = real_array("depth", depth)
    cdef double[::1] r = real_array("rate", rate)
    if d.shape[0] != r.shape[0]:
        raise ValueError(f"depth has {d.shape[0]} samples but rate has {r.shape[0]}")
    out = np.empty(d.shape[0])
    cdef double[::1] f = out
    cdef Py_ssize_t i
    with nogil:
        for i in range(d.shape[0]):
            f[i] = gs_volumetric_force(radius, d[i], r[i], k_v, a)
    return out


BRISTLE_FIELDS = ("mu_s", "mu_d", "v_stribeck", "sigma0", "sigma1", "sigma2", "beta", "tau_release")


cdef gs_bristle _bristle(dict p, str where="bristle") except *:
    missing = [k for k in BRISTLE_FIELDS if k not in p]
    if missing:
        raise ValueError(f"{where} settings lack {', '.join(missing)}")
    cdef double v[8]
    cdef int i
    for i, k in enumerate(BRISTLE_FIELDS):
        x = p[k]
        v[i] = x if type(x) is float else real_number(f"{where} {k}", x)  # the name only when needed
        if not isfinite(v[i]):
            raise ValueError(f"{where} {k} is {v[i]!r}: it must be finite")
    cdef gs_bristle b
    b.mu_s, b.mu_d, b.v_stribeck, b.sigma0 = v[0], v[1], v[2], v[3]
    b.sigma1, b.sigma2, b.beta, b.tau_release = v[4], v[5], v[6], v[7]
    if gs_bristle_check(&b):
        got = {k: v[i] for i, k in enumerate(BRISTLE_FIELDS)}
        raise ValueError(f"{where}: mu_d, v_stribeck, sigma0 and tau_release must be positive, mu_s, sigma1 and "
                         f"sigma2 not negative, beta in (0, 1); got {got}")
    return b


cdef double _substeps(const double[::1] t, double h_max) noexcept nogil:
    """The backward-Euler substeps gs_bristle_along will take (as a double: it may exceed an int)."""
    cdef double total = 0.0, sub
    cdef Py_ssize_t i
    for i in range(1, t.shape[0]):
        sub = ceil((t[i] - t[i - 1]) / h_max)
        total += sub if sub > 1.0 else 1.0
    return total


def bristle_zdot(dict p, double z, double v):
    cdef gs_bristle b = _bristle(p)
    return gs_bristle_zdot(&b, z, v)


def bristle_mu(dict p, double z, double v, double zdot):
    cdef gs_bristle b = _bristle(p)
    return gs_bristle_mu(&b, z, v, zdot)


def bristle_along(dict p, t, slip, fn, z0=0.0, h_max=1e-3):
    """Deflection history (n,) for a prescribed slip and normal-force history (see the header):
    t finite and strictly increasing, slip, fn and z0 finite, h_max positive, at most
    MAX_BRISTLE_SUBSTEPS backward-Euler substeps in all."""
    cdef gs_bristle b = _bristle(p)
    ta, sa, fa = real_array("t", t), real_array("slip", slip), real_array("fn", fn)
    if not (ta.ndim == sa.ndim == fa.ndim == 1 and ta.shape[0] == sa.shape[0] == fa.shape[0] >= 1):
        raise ValueError(f"t, slip and fn must be vectors of one length; got shapes {ta.shape}, {sa.shape}, {fa.shape}")
    if ta.shape[0] > 2**31 - 1:
        raise ValueError(f"t holds {ta.shape[0]} samples, more than a C int counts")
    cdef double h = positive("h_max", h_max)
    cdef double z_start = real_number("z0", z0)
    if not isfinite(z_start):
        raise ValueError(f"z0 is {z_start!r}: the deflection must be finite")
    require_finite("t", ta, what="times")
    increasing("t", ta, "times")
    require_finite("slip", sa, what="slip velocities")
    require_finite("fn", fa, what="normal forces")
    cdef double substeps = _substeps(ta, h)
    if substeps > MAX_BRISTLE_SUBSTEPS:
        span = ta[ta.shape[0] - 1] - ta[0]
        raise ValueError(f"h_max = {h:g} s over {span:g} s of samples needs {substeps:.3g} backward-Euler substeps, "
                         f"more than the {MAX_BRISTLE_SUBSTEPS} allowed: raise h_max")
    out = np.empty(ta.shape[0])
    cdef const double[::1] tv = ta
    cdef const double[::1] sv = sa
    cdef const double[::1] fv = fa
    cdef double[::1] ov = out
    cdef int status, n = ta.shape[0]
    with nogil:
        status = gs_bristle_along(&b, n, &tv[0], &sv[0], &fv[0], z_start, h, &ov[0])
    if status:  # the checks above should have caught it; the C refuses the same (gaitsim_contact.h)
        raise ValueError(f"bristle_along: refused by the C (gs_bristle_status {status})")
    if not all_finite(out):  # slips or forces of 1e300 overflow the deflection: say so, never return NaN
        k = int(np.argmax(~np.isfinite(out)))
        raise ValueError(f"bristle_along: the deflection overflows at t[{k}] = {ta[k]:g} s (slip {sa[k]:g} m/s, "
                         f"fn {fa[k]:g} N): slips and normal forces must be of a physical size")
    return out


def _event_buffers(max_events):
    """Room for the integrator's event log: times, event indices, directions."""
    n = max(count("max_events", max_events, maximum=MAX_EVENTS), 1)
    return np.empty(n), np.empty(n, dtype=np.intc), np.empty(n, dtype=np.intc)


def _logged_events(ev_t, ev_i, ev_d, long events, int max_events):
    """The logged part of the event buffers (at most max_events), as fresh arrays."""
    n = max(0, min(events, max_events))
    return ev_t[:n].copy(), ev_i[:n].copy(), ev_d[:n].copy()


cdef dict _stats(const gs_stats *st):
    return {"status": st.status, "status_name": STATUS.get(st.status, "?"),
            "message": st.message.decode("utf-8", "replace"), "t_reached": st.t_reached,
            "steps": st.steps, "rejected": st.rejected, "rhs_evals": st.rhs_evals, "jacobians": st.jacobians,
            "factorizations": st.factorizations, "events": st.events, "nout_filled": st.nout_filled,
            "stop_event": st.stop_event}


cdef int _rhs(void *ctx, double t, const double *y, double *ydot) noexcept nogil:
    return gs_system_rhs(<const gs_system *> ctx, t, y, ydot)


cdef int _jac(void *ctx, double t, const double *y, const double *f, double *J) noexcept nogil:
    return gs_system_jacobian(<const gs_system *> ctx, t, y, f, J)


cdef _jacobian_matrix(gs_jac_fn jac, void *ctx, double t, y, f):
    """The Jacobian the integrator's callback `jac` gives at y (whose y' is f), as a new array."""
    cdef Py_ssize_t n = y.shape[0]
    J = np.empty((n, n))
    cdef const double[::1] yv = y
    cdef const double[::1] fv = f
    cdef double[:, ::1] jv = J
    cdef int status
    with nogil:
        status = jac(ctx, t, &yv[0], &fv[0], &jv[0, 0])
    if status:
        raise ArithmeticError(f"mass matrix not positive definite (pivot {status})")
    return J


cdef void _clearance(void *ctx, double t, const double *y, double *g) noexcept nogil:
    gs_system_clearance(<const gs_system *> ctx, y, g)


cdef int _driven_rhs(void *ctx, double t, const double *y, double *ydot) noexcept nogil:
    return gs_driven_rhs(<const gs_driven *> ctx, t, y, ydot)


cdef void _driven_clearance(void *ctx, double t, const double *y, double *g) noexcept nogil:
    gs_driven_clearance(<const gs_driven *> ctx, t, y, g)


cdef class System:
    """Model + contact laws + passive joints; state y = [model state x, bristle deflections z].

    Never written after construction: one System may be shared between threads (see the module)."""
    cdef gs_system s
    cdef object _capsule, _params, _inputs
    cdef readonly int ny, nx, nz, ncontact
    cdef readonly tuple state_names, param_names, input_names

    def __cinit__(self, capsule, params, inputs, list contacts, joint_input, joint_stiffness=0.0,
                  joint_damping=0.0, joint_rest=None):
        if not PyCapsule_IsValid(capsule, "gaitsim.gs_model"):
            raise TypeError("System() takes the `model` capsule of a compiled gaitsim model")
        memset(&self.s, 0, sizeof(gs_system))
        cdef const gs_model *m = <const gs_model *> PyCapsule_GetPointer(capsule, "gaitsim.gs_model")
        self._capsule = capsule
        if m.abi != GS_MODEL_ABI:
            raise ImportError(f"compiled model has model ABI {m.abi}, gaitsim expects {GS_MODEL_ABI}: rebuild")
        if m.ncontact != len(contacts) or m.ncontact > GS_MAX_CONTACTS or m.nkin != 6:
            raise ValueError(f"{m.name.decode()}: {m.ncontact} contacts need {m.ncontact} contact settings, "
                             f"got {len(contacts)}")
        if m.ninput > GS_MAX_INPUTS or m.nq > GS_MAX_Q:
            raise ValueError(f"{m.name.decode()} is larger than the system supports")
        meta = json.loads(m.metadata().decode("utf-8"))
        self.param_names = tuple([q["name"] for q in meta["parameters"]])
        self.input_names = tuple([q["name"] for q in meta["inputs"]])
        model_states = tuple([q["name"] for q in meta["states"]])
        contact_names = [c["name"] for c in meta["contacts"]]
        # Private copies: the C keeps pointers into them, so nobody else may hold them.
        self._params = state_vector("params", params, self.param_names, "parameters").copy()
        self._inputs = state_vector("inputs", inputs, self.input_names, "inputs").copy()
        cdef double[::1] pv = self._params
        cdef double[::1] iv = self._inputs
        self.s.model = m
        self.s.params = &pv[0]
        self.s.inputs = &iv[0]
        self.s.ncontact = m.ncontact
        nz = 0
        for i, c in enumerate(contacts):
            _check_contact(i, c, m.ninput)
            self.s.contact[i].normal = NORMAL_LAWS[c["normal"]]
            self.s.contact[i].friction = FRICTION_LAWS[c["friction"]]
            self.s.contact[i].radius = c["radius"]
            self.s.contact[i].input_fx = c["input_fx"]
            self.s.contact[i].restitution_excess = 0.0
            self.s.contact[i].rolling_arm = 0.0
            self.s.contact[i].rolling_rate = 1.0
            for key in ("k", "e", "c_max", "d_max", "k_v", "a", "restitution_excess", "rolling_arm", "rolling_rate",
                        "mu_s", "mu_d", "v_s", "v_d"):
                if key in c:
                    _set_field(&self.s.contact[i], key, c[key])
            if c["friction"] == "bristle":
                self.s.contact[i].bristle = _bristle(c["bristle"])
                self.s.contact[i].z_index = nz
                nz += 1
            else:
                self.s.contact[i].z_index = -1
        self.s.nz = nz
        ji = np.asarray(joint_input)
        if ji.shape != (m.nq,) or ji.dtype.kind not in "iu" or np.any(ji < -1) or np.any(ji >= m.ninput):
            raise ValueError(f"joint_input must hold {m.nq} input indices in [-1, {m.ninput})")
        rest = np.zeros(m.nq) if joint_rest is None else state_vector("joint_rest", joint_rest,
                                                                      model_states[:m.nq], "rest angles")
        for i in range(m.nq):
            self.s.joint_input[i] = ji[i]
            self.s.joint_rest[i] = rest[i]
        for name, v in (("joint_stiffness", joint_stiffness), ("joint_damping", joint_damping)):
            if not math.isfinite(real_number(name, v)):
                raise ValueError(f"{name} is {v!r}: it must be finite")
        self.s.joint_stiffness = real_number("joint_stiffness", joint_stiffness)
        self.s.joint_damping = real_number("joint_damping", joint_damping)
        self.nx, self.nz, self.ny, self.ncontact = m.nx, nz, m.nx + nz, m.ncontact
        self.state_names = model_states + tuple([f"z_{contact_names[i]}" for i, c in enumerate(contacts)
                                                 if c["friction"] == "bristle"])

    cdef object _y(self, y, str name="y"):
        arr = real_array(name, y)
        if arr.shape != (self.ny,):
            raise ValueError(f"system state must have {self.ny} entries (model state, then {self.nz} bristle "
                             f"deflections); got shape {arr.shape}")
        return arr

    def rhs(self, double t, y):
        """y' as a new array; ArithmeticError if the model's mass matrix is not positive definite.
        Any state is evaluated (NaN in, NaN out): this is the inner loop of the reference backends,
        whose solvers try states of their own; integrate() is where states are checked."""
        ya = self._y(y)
        out = np.empty(self.ny)
        cdef const double[::1] yv = ya
        cdef double[::1] ov = out
        cdef int status
        with nogil:
            status = gs_system_rhs(&self.s, t, &yv[0], &ov[0])
        if status:
            raise ArithmeticError(f"mass matrix not positive definite (pivot {status})")
        return out

    def jacobian(self, double t, y):
        """dy'/dy (ny, ny) at y, as the integrator takes it (analytic_jacobian=True): the model,
        the contact kinematics and the contact laws differentiated analytically."""
        ya = self._y(y)
        return _jacobian_matrix(_jac, &self.s, t, ya, self.rhs(t, ya))

    def contact_outputs(self, Y):
        """(n, ncontact, 8) for states Y (n, ny): penetration, its rate, normal and tangential
        force, fx, fy, mz (about the sphere centre) and slip velocity."""
        Ya = np.atleast_2d(real_array("Y", Y))
        if Ya.ndim != 2 or Ya.shape[1] != self.ny:
            raise ValueError(f"states must have {self.ny} columns; got shape {Ya.shape}")
        require_finite("Y", Ya, self.state_names, "states")
        out = np.empty((Ya.shape[0], self.ncontact, GS_NCONTACT_OUT))
        cdef const double[:, ::1] yv = Ya
        cdef double[:, :, ::1] ov = out
        cdef Py_ssize_t i
        with nogil:
            for i in range(yv.shape[0]):
                gs_system_contact_outputs(&self.s, &yv[i, 0], &ov[i, 0, 0])
        return out

    def clearance(self, y):
        """Per contact, the height of the sphere's lowest point above the floor (m)."""
        ya = self._y(y)
        out = np.empty(self.ncontact)
        cdef const double[::1] yv = ya
        cdef double[::1] ov = out
        gs_system_clearance(&self.s, &yv[0], &ov[0])
        return out

    def integrate(self, t0, y0, t_out, method="ros34pw2", rtol=1e-6, atol=1e-6, h_init=0.0, h_max=0.0,
                  h_event=0.0, max_steps=0, max_wall_s=0.0, jacobian_max_age=20, bint events=True,
                  max_events=4096, bint reduced_newton=True, bint fresh_filter=True, bint analytic_jacobian=True):
        """Integrate in C; returns (y_out (nout, ny), stats dict, events (times, contact, direction)).
        max_steps / max_wall_s 0: DEFAULT_MAX_STEPS / DEFAULT_MAX_WALL_S (see the module).
        reduced_newton: solve the stages' Newton matrix in the rates and bristles only (q' = u
        gives the positions' part; the same solution, less work), else the full matrix.
        fresh_filter: filter the error estimate through the Newton matrix only when its Jacobian
        is this step's (a reused one hides error), else always.
        analytic_jacobian: the Newton matrix from the system's analytic Jacobian (jacobian()),
        else from forward differences of the right-hand side."""
        cdef double t_start = real_number("t0", t0)
        if not math.isfinite(t_start):
            raise ValueError(f"t0 is {t_start!r}: the start time must be finite")
        ya = state_vector("y0", y0, self.state_names)
        ta = output_times("t_out", t_out, t_start)
        if method not in METHODS:
            raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}")
        cdef gs_options opt
        _options(&opt, METHODS[method], rtol, atol, h_init, h_max, h_event, max_steps, max_wall_s,
                 jacobian_max_age, t_start, ta[ta.shape[0] - 1])
        opt.second_order = self.s.model.nq if reduced_newton else 0
        opt.filter_fresh_only = 1 if fresh_filter else 0
        if analytic_jacobian:  # else NULL (memset by _options): forward differences
            opt.jacobian = _jac
        y_out = np.empty((ta.shape[0], self.ny))
        ev_t, ev_i, ev_d = _event_buffers(max_events)
        cdef int nmax = max_events
        cdef const double[::1] yv = ya
        cdef const double[::1] tv = ta
        cdef double[:, ::1] ov = y_out
        cdef double[::1] etv = ev_t
        cdef int[::1] eiv = ev_i
        cdef int[::1] edv = ev_d
        cdef gs_stats st
        cdef int nev = self.ncontact if events else 0
        cdef int nout = ta.shape[0]
        with nogil:
            gs_integrate(self.ny, _rhs, &self.s, _clearance, nev, t_start, &yv[0], nout, &tv[0], &ov[0, 0],
                         &opt, &st, nmax, &etv[0], &eiv[0], &edv[0])
        _check_run(&st)
        return y_out, _stats(&st), _logged_events(ev_t, ev_i, ev_d, st.events, nmax)


    def integrate_driven(self, free, t_sample, q, u, a, y0, t_out, rtol=1e-6, atol=1e-8, h_max=0.0, max_steps=0,
                         max_wall_s=0.0, max_events=4096):
        """Integrate the coordinates `free` while the others follow sampled histories q, u, a
        (nsample, nq) at times t_sample; y0 = [q_free, u_free, z], at t_out[0]. Returns (full states
        (nout, ny) at t_out, stats dict, events). See gs_driven in gaitsim_contact.h. The driven
        system lives on this call's stack: concurrent calls on one System do not meet."""
        fi = np.asarray(free)
        nq = self.s.model.nq
        if (fi.ndim != 1 or fi.size < 1 or fi.dtype.kind not in "iu" or np.any(fi < 0) or np.any(fi >= nq)
                or len(set(fi.tolist())) != fi.size):
            raise ValueError(f"free must list distinct coordinate indices in [0, {nq})")
        ts = real_array("t_sample", t_sample)
        if ts.ndim != 1 or ts.shape[0] < 2 or ts.shape[0] > 2**31 - 1:
            raise ValueError("t_sample must hold at least 2 increasing times")
        require_finite("t_sample", ts, what="sample times")
        try:
            increasing("t_sample", ts, "sample times")
        except ValueError as exc:
            raise ValueError(f"t_sample must hold at least 2 increasing times ({exc})") from None
        coordinates = self.state_names[:nq]
        arrays = []
        for name, arr in (("q", q), ("u", u), ("a", a)):
            arr = real_array(name, arr)
            if arr.shape != (ts.shape[0], nq):
                raise ValueError(f"{name} must have shape ({ts.shape[0]}, {nq}); got {arr.shape}")
            require_finite(name, arr, coordinates, "sampled histories")
            arrays.append(arr)
        ny = 2 * fi.size + self.nz
        names = (tuple(self.state_names[k] for k in fi) + tuple(self.state_names[nq + k] for k in fi)
                 + self.state_names[self.nx:])
        ya = real_array("y0", y0)
        if ya.shape != (ny,):
            raise ValueError(f"y0 must hold {ny} entries (free q, free u, {self.nz} bristle deflections)")
        require_finite("y0", ya, names, "the state")
        ta = output_times("t_out", t_out)
        cdef gs_options opt
        _options(&opt, METHODS["ros34pw2"], rtol, atol, 0.0, h_max, 0.0, max_steps, max_wall_s, 20,
                 ta[0], ta[ta.shape[0] - 1])
        cdef gs_driven d
        memset(&d, 0, sizeof(gs_driven))
        cdef const double[::1] tsv = ts
        cdef const double[:, ::1] qv = arrays[0]
        cdef const double[:, ::1] uv = arrays[1]
        cdef const double[:, ::1] av = arrays[2]
        d.system = &self.s
        d.nfree = fi.size
        for k in range(fi.size):
            d.free_q[k] = fi[k]
        d.nsample = ts.shape[0]
        d.t, d.q, d.u, d.a = &tsv[0], &qv[0, 0], &uv[0, 0], &av[0, 0]
        reduced = np.empty((ta.shape[0], ny))
        ev_t, ev_i, ev_d = _event_buffers(max_events)
        cdef int nmax = max_events
        cdef const double[::1] yv = ya
        cdef const double[::1] tv = ta
        cdef double[:, ::1] rv = reduced
        cdef double[::1] etv = ev_t
        cdef int[::1] eiv = ev_i
        cdef int[::1] edv = ev_d
        cdef gs_stats st
        cdef int nout = ta.shape[0]
        cdef int nyc = ny
        with nogil:
            gs_integrate(nyc, _driven_rhs, &d, _driven_clearance, self.ncontact, tv[0],
                         &yv[0], nout, &tv[0], &rv[0, 0], &opt, &st, nmax, &etv[0], &eiv[0], &edv[0])
        _check_run(&st)
        full = np.full((ta.shape[0], self.ny), np.nan)
        cdef double[:, ::1] fv = full
        cdef Py_ssize_t i
        cdef int filled = st.nout_filled
        with nogil:
            for i in range(filled):
                gs_driven_full_state(&d, tv[i], &rv[i, 0], &fv[i, 0])
        return full, _stats(&st), _logged_events(ev_t, ev_i, ev_d, st.events, nmax)


def _check_contact(int i, dict c, int ninput):
    """Reject settings the C would read out of bounds or divide by."""
    where = f"contact {i}"
    if c["normal"] not in NORMAL_LAWS or c["friction"] not in FRICTION_LAWS:
        raise ValueError(f"{where}: normal must be one of {sorted(NORMAL_LAWS)}, friction one of {sorted(FRICTION_LAWS)}")
    for key in ("radius", "k", "e", "c_max", "d_max", "k_v", "a", "restitution_excess", "rolling_arm",
                "rolling_rate", "mu_s", "mu_d", "v_s", "v_d"):
        if key in c and not math.isfinite(real_number(f"{where}: {key}", c[key])):
            raise ValueError(f"{where}: {key} is {c[key]!r}: it must be finite")
    count(f"{where}: input_fx", c["input_fx"])
    if not (0 <= c["input_fx"] <= ninput - 3):
        raise ValueError(f"{where}: input_fx {c['input_fx']} leaves no room for fx, fy, mz among {ninput} inputs")
    if not c["radius"] > 0:
        raise ValueError(f"{where}: radius must be positive")
    positive = {"impact": ("k", "e", "d_max"), "volumetric": ("k_v",)}[c["normal"]]
    if c["normal"] == "volumetric" and "rolling_rate" in c:
        positive += ("rolling_rate",)
    if c.get("restitution_excess", 0.0) <= -1.0 or c.get("rolling_arm", 0.0) < 0.0:
        raise ValueError(f"{where}: restitution_excess must exceed -1 and rolling_arm must not be negative")
    if c["friction"] == "coulomb":
        positive += ("v_s", "v_d")
    for key in positive:
        if not c.get(key, 0) > 0:
            raise ValueError(f"{where}: {key} must be positive, got {c.get(key)}")
    if c["friction"] == "bristle":
        b = c["bristle"]
        _bristle(b, f"{where}: bristle")
        for key in ("sigma0", "v_stribeck", "tau_release", "mu_d"):
            if not b[key] > 0:
                raise ValueError(f"{where}: bristle {key} must be positive, got {b[key]}")
        if not 0 < b["beta"] < 1:
            raise ValueError(f"{where}: bristle beta must lie in (0, 1), got {b['beta']}")


cdef void _set_field(gs_contact *c, str key, double v):
    if key == "k": c.k = v
    elif key == "e": c.e = v
    elif key == "c_max": c.c_max = v
    elif key == "d_max": c.d_max = v
    elif key == "k_v": c.k_v = v
    elif key == "a": c.a = v
    elif key == "restitution_excess": c.restitution_excess = v
    elif key == "rolling_arm": c.rolling_arm = v
    elif key == "rolling_rate": c.rolling_rate = v
    elif key == "mu_s": c.mu_s = v
    elif key == "mu_d": c.mu_d = v
    elif key == "v_s": c.v_s = v
    elif key == "v_d": c.v_d = v


cdef int _walk_rhs(void *ctx, double t, const double *y, double *ydot) noexcept nogil:
    return gs_walk_rhs(<const gs_walk *> ctx, t, y, ydot)


cdef int _walk_jac(void *ctx, double t, const double *y, const double *f, double *J) noexcept nogil:
    return gs_walk_jacobian(<const gs_walk *> ctx, t, y, f, J)


cdef void _walk_events(void *ctx, double t, const double *y, double *g) noexcept nogil:
    gs_walk_events(<const gs_walk *> ctx, y, g)


WALK_FIELDS = ("period", "kp", "kd", "tau_max", "balance_gain", "balance_rate_gain", "rate_min", "rate_max",
               "pitch_set0", "pitch_set_min", "pitch_set_max", "speed_target", "speed_gain", "speed_igain", "speed_tau",
               "hip_min", "pitch_limit", "trunk_kp", "trunk_kd", "swing_world", "placement_gain",
               "strike_window", "strike_rate", "stand", "pitch_stand", "ramp_s", "ramp_rate_floor", "start_lean",
               "stand_com_gain", "stand_speed_gain", "stand_com_offset", "com_point", "feet_points")


cdef class Walk:
    """A System with the walking controller in its right-hand side (gaitsim_walk.h);
    state y = [model state x, bristle deflections z, phase s (cycles), speed estimate (m/s), integral
    of the speed error (m), walk ramp c (0 standing .. 1 walking)].

    Never written after construction: each integrate() runs on its own copy of the controller (the
    phase stop is per run), so one Walk may be shared between threads. It once set the phase stop
    on the shared struct and reset it after the run, so a run that ended first switched off the
    stop of another one still running (wrong stop times in most of 80 threaded runs)."""
    cdef gs_walk w
    cdef object _system
    cdef readonly int ny, nevents, nx
    cdef readonly tuple state_names

    def __cinit__(self, System system not None, fourier, joint_q, joint_input, int pitch_q, int speed_u,
                  int hip_y_q, watch_points, contact_side, dict c not None, int push_input=-1,
                  start_delta=None, double start_hold=0.0, double start_fade=0.0):
        memset(&self.w, 0, sizeof(gs_walk))
        self._system = system  # owns the parameter and input arrays the C points at
        self.w.system = system.s
        cdef const gs_model *m = system.s.model
        f = real_array("fourier", fourier)
        if f.shape != (3, 11) or not np.all(np.isfinite(f)):
            raise ValueError(f"fourier must be 3 x 11 finite coefficients (hip, knee, ankle), got shape {f.shape}")
        for i in range(3):
            for k in range(11):
                self.w.fourier[i][k] = f[i, k]
        # The start gait's change (gaitsim_walk.h): weight 1 to phase start_hold, 0 from start_fade
        if start_delta is not None:
            d = real_array("start_delta", start_delta)
            if d.shape != (3, 11) or not np.all(np.isfinite(d)):
                raise ValueError(f"start_delta must be 3 x 11 finite coefficients (hip, knee, ankle), got shape {d.shape}")
            if not (np.isfinite(start_hold) and np.isfinite(start_fade) and start_fade > start_hold):
                raise ValueError(f"start_fade ({start_fade}) must be a finite phase after start_hold ({start_hold})")
            for i in range(3):
                for k in range(11):
                    self.w.start_delta[i][k] = d[i, k]
            self.w.start_hold, self.w.start_fade = start_hold, start_fade
        jq, ji, wp = (np.asarray(v, dtype=int) for v in (joint_q, joint_input, watch_points))
        if jq.shape != (6,) or np.any(jq < 0) or np.any(jq >= m.nq):
            raise ValueError(f"joint_q must hold 6 coordinate indices in [0, {m.nq})")
        if ji.shape != (6,) or np.any(ji < 0) or np.any(ji >= m.ninput):
            raise ValueError(f"joint_input must hold 6 input indices in [0, {m.ninput})")
        if wp.ndim != 1 or wp.size > 8 or np.any(wp < 0) or np.any(wp >= m.npoint) or m.npoint > 64:
            raise ValueError(f"watch_points must hold at most 8 point indices in [0, {m.npoint})")
        for name, q in (("pitch_q", pitch_q), ("hip_y_q", hip_y_q)):
            if not 0 <= q < m.nq:
                raise ValueError(f"{name} = {q} is outside the coordinate indices [0, {m.nq})")
        if not 0 <= speed_u < m.nx:
            raise ValueError(f"speed_u {speed_u} outside [0, {m.nx})")
        for j in range(6):
            self.w.joint_q[j] = jq[j]
            self.w.joint_input[j] = ji[j]
        self.w.nwatch = wp.size
        for k in range(wp.size):
            self.w.watch_point[k] = wp[k]
        self.w.pitch_q, self.w.speed_u, self.w.hip_y_q = pitch_q, speed_u, hip_y_q
        missing = [k for k in WALK_FIELDS if k not in c]
        if missing:
            raise ValueError(f"controller settings lack {', '.join(missing)}")
        for k in WALK_FIELDS:
            if k in ("kp", "kd", "tau_max", "stand", "feet_points"):
                continue
            v = c[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ValueError(f"controller setting {k} must be a finite number, got {v!r}")
        for k in ("kp", "kd", "tau_max"):
            v = real_array(k, c[k])
            if v.shape != (3,) or np.any(v < 0) or not np.all(np.isfinite(v)):
                raise ValueError(f"{k} must hold 3 non-negative numbers (hip, knee, ankle)")
        for i in range(3):
            self.w.kp[i], self.w.kd[i], self.w.tau_max[i] = c["kp"][i], c["kd"][i], c["tau_max"][i]
        for k in ("period", "speed_tau", "rate_max"):
            if not c[k] > 0:
                raise ValueError(f"{k} must be positive, got {c[k]}")
        if not c["rate_min"] <= c["rate_max"]:
            raise ValueError(f"rate_min {c['rate_min']} exceeds rate_max {c['rate_max']}")
        if not c["pitch_set_min"] <= c["pitch_set_max"]:
            raise ValueError(f"pitch_set_min {c['pitch_set_min']} exceeds pitch_set_max {c['pitch_set_max']}")
        self.w.period, self.w.speed_tau = c["period"], c["speed_tau"]
        self.w.balance_gain, self.w.balance_rate_gain = c["balance_gain"], c["balance_rate_gain"]
        self.w.rate_min, self.w.rate_max = c["rate_min"], c["rate_max"]
        self.w.pitch_set0, self.w.pitch_set_min, self.w.pitch_set_max = c["pitch_set0"], c["pitch_set_min"], c["pitch_set_max"]
        self.w.speed_target, self.w.speed_gain, self.w.speed_igain = c["speed_target"], c["speed_gain"], c["speed_igain"]
        self.w.hip_min, self.w.pitch_limit = c["hip_min"], c["pitch_limit"]
        self.w.trunk_kp, self.w.trunk_kd, self.w.swing_world = c["trunk_kp"], c["trunk_kd"], c["swing_world"]
        self.w.placement_gain = c["placement_gain"]
        if not 0.0 <= c["strike_window"] < 1.0 or c["strike_rate"] < 0.0:
            raise ValueError("strike_window must be in [0, 1) and strike_rate >= 0")
        self.w.strike_window, self.w.strike_rate = c["strike_window"], c["strike_rate"]
        stand = real_array("stand", c["stand"])
        if stand.shape != (3,) or not np.all(np.isfinite(stand)):
            raise ValueError("stand must hold 3 finite angles (hip, knee, ankle; rad)")
        for i in range(3):
            self.w.stand[i] = stand[i]
        if not c["ramp_s"] > 0 or not 0.0 <= c["ramp_rate_floor"] <= 1.0:
            raise ValueError(f"ramp_s must be positive and ramp_rate_floor 0 to 1, got {c['ramp_s']}, {c['ramp_rate_floor']}")
        self.w.pitch_stand, self.w.ramp_s, self.w.ramp_rate_floor = c["pitch_stand"], c["ramp_s"], c["ramp_rate_floor"]
        self.w.start_lean, self.w.stand_com_gain = c["start_lean"], c["stand_com_gain"]
        self.w.stand_speed_gain, self.w.stand_com_offset = c["stand_speed_gain"], c["stand_com_offset"]
        feet = np.asarray(c["feet_points"], dtype=int)
        com = int(c["com_point"])
        if feet.ndim != 1 or feet.size > 4 or np.any(feet < 0) or np.any(feet >= m.npoint) or not -1 <= com < m.npoint:
            raise ValueError(f"feet_points: at most 4 point indices and com_point one (or -1: no standing balance), "
                             f"in [0, {m.npoint})")
        self.w.com_point, self.w.nfeet_points = com, feet.size
        for k in range(feet.size):
            self.w.feet_point[k] = feet[k]
        self.w.ramp_goal = 1.0
        cs = np.asarray(contact_side, dtype=int)
        if cs.shape != (m.ncontact,) or np.any((cs != 0) & (cs != 1)):
            raise ValueError(f"contact_side must give 0 (right) or 1 (left) for each of the {m.ncontact} contacts")
        for k in range(m.ncontact):
            self.w.contact_side[k] = cs[k]
        self.w.phase_stop = 1e300
        if not (push_input == -1 or 0 <= push_input < m.ninput - 1):
            raise ValueError(f"push_input {push_input}: -1 (none) or the index of an external force's x input")
        self.w.push_input = push_input
        self.nx = m.nx
        self.ny = m.nx + system.s.nz + 4
        self.state_names = system.state_names + ("phase", "speed_estimate", "speed_error_integral", "walk_ramp")
        self.nevents = gs_walk_nevents(&self.w)

    cdef object _y(self, y, str name="y"):
        arr = real_array(name, y)
        if arr.shape != (self.ny,):
            raise ValueError(f"walk state must have {self.ny} entries (model state, bristle deflections, "
                             f"phase, speed estimate, speed error integral, walk ramp); got shape {arr.shape}")
        return arr

    def rhs(self, double t, y):
        ya = self._y(y)
        out = np.empty(self.ny)
        cdef const double[::1] yv = ya
        cdef double[::1] ov = out
        cdef int status = gs_walk_rhs(&self.w, t, &yv[0], &ov[0])
        if status:
            raise ArithmeticError(f"mass matrix not positive definite (pivot {status})")
        return out

    def jacobian(self, double t, y):
        """dy'/dy (ny, ny) at y, as the integrator takes it (analytic_jacobian=True)."""
        ya = self._y(y)
        return _jacobian_matrix(_walk_jac, &self.w, t, ya, self.rhs(t, ya))

    def time_jacobian(self, y, long repeats=2000):
        """Mean wall time (s) of one analytic walk Jacobian in a C loop."""
        import time
        ya = np.array(self._y(y))
        f = self.rhs(0.0, ya)
        J = np.empty((self.ny, self.ny))
        cdef double[::1] yv = ya
        cdef const double[::1] fv = f
        cdef double[:, ::1] jv = J
        cdef long i
        cdef int nq = self.w.system.model.nq
        start = time.perf_counter()
        with nogil:
            for i in range(repeats):
                yv[nq] += 1e-12 * jv[0, 0]
                gs_walk_jacobian(&self.w, 0.0, &yv[0], &fv[0], &jv[0, 0])
        return (time.perf_counter() - start) / repeats

    def time_rhs(self, y, long repeats=20000):
        """Mean wall time (s) of one walk right-hand side (contacts, controller, model) in a C loop."""
        import time
        ya = np.array(self._y(y))
        out = np.zeros(self.ny)
        cdef double[::1] yv = ya  # a copy: the loop perturbs it so that no call is the same
        cdef double[::1] ov = out
        cdef long i
        cdef int nq = self.w.system.model.nq
        start = time.perf_counter()
        with nogil:
            for i in range(repeats):
                yv[nq] += 1e-12 * ov[nq]
                gs_walk_rhs(&self.w, 0.0, &yv[0], &ov[0])
        return (time.perf_counter() - start) / repeats

    def events(self, y):
        ya = self._y(y)
        out = np.empty(self.nevents)
        cdef const double[::1] yv = ya
        cdef double[::1] ov = out
        gs_walk_events(&self.w, &yv[0], &ov[0])
        return out

    def control(self, Y):
        """Joint torques (n, 6), phase rate (n,) and pitch set angle (n,) along states Y (n, ny)."""
        Ya = np.atleast_2d(real_array("Y", Y))
        if Ya.ndim != 2 or Ya.shape[1] != self.ny:
            raise ValueError(f"states must have {self.ny} columns; got shape {Ya.shape}")
        n = Ya.shape[0]
        tau, rate, pset = np.empty((n, 6)), np.empty(n), np.empty(n)
        cdef const double[:, ::1] yv = Ya
        cdef double[:, ::1] tv = tau
        cdef double[::1] rv = rate
        cdef double[::1] pv = pset
        cdef Py_ssize_t i, nrow = n
        with nogil:
            for i in range(nrow):
                gs_walk_control_at(&self.w, &yv[i, 0], &tv[i, 0], &rv[i], &pv[i])
        return tau, rate, pset

    def integrate(self, t0, y0, t_out, rtol=1e-5, atol=1e-6, h_max=0.0, max_steps=0, max_wall_s=0.0,
                  terminal=None, max_events=4096, jacobian_max_age=20, h_event=0.0, phase_stop=1e300,
                  push=None, ramp_goal=1.0, bint reduced_newton=True, bint fresh_filter=True,
                  bint analytic_jacobian=True):
        """Integrate in C until t_out[-1] or a terminal event (status 8; the last event is the phase
        reaching phase_stop); returns (y_out, stats, events (times, index, direction)). Rows past
        the stop are NaN. max_steps / max_wall_s 0: DEFAULT_MAX_STEPS / DEFAULT_MAX_WALL_S.
        push: None or (t0 s, duration s, peak fx N, peak fy N), a half-sine pulse on the push input.
        ramp_goal: the walk ramp's goal in this run (1: walk, 0: stand). reduced_newton,
        fresh_filter, analytic_jacobian: as in System.integrate."""
        cdef double t_start = real_number("t0", t0)
        if not math.isfinite(t_start):
            raise ValueError(f"t0 is {t_start!r}: the start time must be finite")
        ya = self._y(y0, "y0")
        require_finite("y0", ya, self.state_names, "the state")
        ta = output_times("t_out", t_out, t_start)
        cdef double stop = real_number("phase_stop", phase_stop)
        if math.isnan(stop):
            raise ValueError("phase_stop is nan: give a phase in cycles (1e300: none)")
        cdef gs_options opt
        _options(&opt, METHODS["ros34pw2"], rtol, atol, 0.0, h_max, h_event, max_steps, max_wall_s,
                 jacobian_max_age, t_start, ta[ta.shape[0] - 1])
        opt.second_order = self.w.system.model.nq if reduced_newton else 0
        opt.filter_fresh_only = 1 if fresh_filter else 0
        if analytic_jacobian:
            opt.jacobian = _walk_jac
        term = (np.zeros(self.nevents, dtype=np.intc) if terminal is None
                else np.ascontiguousarray(real_array("terminal", terminal) != 0, dtype=np.intc))
        if term.shape != (self.nevents,):
            raise ValueError(f"terminal must flag each of the {self.nevents} events")
        y_out = np.full((ta.shape[0], self.ny), np.nan)
        ev_t, ev_i, ev_d = _event_buffers(max_events)
        cdef int nmax = max_events
        cdef const double[::1] yv = ya
        cdef const double[::1] tv = ta
        cdef double[:, ::1] ov = y_out
        cdef double[::1] etv = ev_t
        cdef int[::1] eiv = ev_i
        cdef int[::1] edv = ev_d
        cdef int[::1] termv = term
        cdef gs_stats st
        opt.terminal = &termv[0]
        # This run's own controller: the phase stop is per run, and self.w is shared (see the class).
        cdef gs_walk run = self.w
        run.phase_stop = stop
        run.ramp_goal = real_number("ramp_goal", ramp_goal)
        if not 0.0 <= run.ramp_goal <= 1.0:
            raise ValueError(f"ramp_goal must be 0 to 1, got {ramp_goal!r}")

        if push is not None:
            if self.w.push_input < 0:
                raise ValueError("push: this walk was built without a push input (push_input = -1)")
            pv_ = real_array("push", push)
            if pv_.shape != (4,) or not np.all(np.isfinite(pv_)) or pv_[1] <= 0:
                raise ValueError("push must be (t0, duration > 0, peak fx, peak fy), finite numbers")
            run.push_t0, run.push_duration, run.push_fx, run.push_fy = pv_[0], pv_[1], pv_[2], pv_[3]
        cdef int nout = ta.shape[0]
        cdef int ny = self.ny
        cdef int nev = self.nevents
        with nogil:
            gs_integrate(ny, _walk_rhs, &run, _walk_events, nev, t_start, &yv[0], nout, &tv[0], &ov[0, 0],
                         &opt, &st, nmax, &etv[0], &eiv[0], &edv[0])
        _check_run(&st)
        return y_out, _stats(&st), _logged_events(ev_t, ev_i, ev_d, st.events, nmax)
