# cython: language_level=3, boundscheck=False, wraparound=False
"""Python face of the contact-augmented system and the C integrator (src/contact.c, src/integrator.c).

A System owns copies of everything the C reads (parameters, inputs, contact settings), so nothing
it points to can be freed or changed under it. One integrate() call runs entirely in C.
"""
import numpy as np

from cpython.pycapsule cimport PyCapsule_GetPointer, PyCapsule_IsValid
from libc.string cimport memset

cdef extern from "gaitsim_model.h" nogil:
    ctypedef struct gs_model:
        int abi
        const char *name
        int nq, nx, ninput, nparam, ncontact, npoint, nkin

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
    void gs_bristle_along(const gs_bristle *b, int n, const double *t, const double *slip, const double *fn,
                          double z0, double h_max, double *z)
    int gs_system_rhs(const gs_system *s, double t, const double *y, double *ydot)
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
        double period
        int joint_q[6]
        int joint_input[6]
        double kp[3]
        double kd[3]
        double tau_max[3]
        int pitch_q, speed_u
        double balance_gain, balance_rate_gain, rate_min, rate_max
        double pitch_set0, pitch_set_min, pitch_set_max, speed_target, speed_gain, speed_tau
        double trunk_kp, trunk_kd, swing_world
        int contact_side[16]
        int hip_y_q
        double hip_min, pitch_limit
        int nwatch
        int watch_point[8]
        double phase_stop
    void gs_walk_control_at(const gs_walk *w, const double *y, double *tau, double *phase_rate, double *pitch_set)
    int gs_walk_rhs(const gs_walk *w, double t, const double *y, double *ydot)
    int gs_walk_nevents(const gs_walk *w)
    void gs_walk_events(const gs_walk *w, const double *y, double *g)


cdef extern from "gaitsim_integrator.h" nogil:
    ctypedef int (*gs_rhs_fn)(void *ctx, double t, const double *y, double *ydot) noexcept nogil
    ctypedef void (*gs_event_fn)(void *ctx, double t, const double *y, double *g) noexcept nogil
    ctypedef struct gs_options:
        int method
        double rtol, atol, h_init, h_max, h_event
        long max_steps
        double max_wall_s
        int jacobian_max_age, restart_on_events
        const int *terminal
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
    cdef double[::1] d = np.ascontiguousarray(depth, dtype=np.float64)
    cdef double[::1] r = np.ascontiguousarray(rate, dtype=np.float64)
    if d.shape[0] != r.shape[0]:
        raise ValueError(f"depth has {d.shape[0]} samples but rate has {r.shape[0]}")
    out = np.empty(d.shape[0])
    cdef double[::1] f = out
    cdef Py_ssize_t i
    with nogil:
        for i in range(d.shape[0]):
            f[i] = gs_volumetric_force(radius, d[i], r[i], k_v, a)
    return out


cdef gs_bristle _bristle(dict p):
    cdef gs_bristle b
    b.mu_s, b.mu_d, b.v_stribeck = p["mu_s"], p["mu_d"], p["v_stribeck"]
    b.sigma0, b.sigma1, b.sigma2 = p["sigma0"], p["sigma1"], p["sigma2"]
    b.beta, b.tau_release = p["beta"], p["tau_release"]
    return b


def bristle_zdot(dict p, double z, double v):
    cdef gs_bristle b = _bristle(p)
    return gs_bristle_zdot(&b, z, v)


def bristle_mu(dict p, double z, double v, double zdot):
    cdef gs_bristle b = _bristle(p)
    return gs_bristle_mu(&b, z, v, zdot)


def bristle_along(dict p, t, slip, fn, double z0=0.0, double h_max=1e-3):
    """Deflection history (n,) for a prescribed slip and normal-force history (see the header)."""
    cdef gs_bristle b = _bristle(p)
    ta, sa, fa = (np.ascontiguousarray(a, dtype=np.float64) for a in (t, slip, fn))
    if not (ta.ndim == sa.ndim == fa.ndim == 1 and ta.shape[0] == sa.shape[0] == fa.shape[0] >= 1):
        raise ValueError("t, slip and fn must be vectors of one length")
    if not h_max > 0:
        raise ValueError("h_max must be positive")
    out = np.empty(ta.shape[0])
    cdef const double[::1] tv = ta
    cdef const double[::1] sv = sa
    cdef const double[::1] fv = fa
    cdef double[::1] ov = out
    gs_bristle_along(&b, <int> ta.shape[0], &tv[0], &sv[0], &fv[0], z0, h_max, &ov[0])
    return out


def _event_buffers(int max_events):
    """Room for the integrator's event log: times, event indices, directions."""
    n = max(max_events, 1)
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


cdef void _clearance(void *ctx, double t, const double *y, double *g) noexcept nogil:
    gs_system_clearance(<const gs_system *> ctx, y, g)


cdef int _driven_rhs(void *ctx, double t, const double *y, double *ydot) noexcept nogil:
    return gs_driven_rhs(<const gs_driven *> ctx, t, y, ydot)


cdef void _driven_clearance(void *ctx, double t, const double *y, double *g) noexcept nogil:
    gs_driven_clearance(<const gs_driven *> ctx, t, y, g)


cdef class System:
    """Model + contact laws + passive joints; state y = [model state x, bristle deflections z]."""
    cdef gs_system s
    cdef object _capsule, _params, _inputs
    cdef readonly int ny, nx, nz, ncontact

    def __cinit__(self, capsule, params, inputs, list contacts, joint_input, double joint_stiffness=0.0,
                  double joint_damping=0.0, joint_rest=None):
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
        self._params = np.array(params, dtype=np.float64, order="C")
        self._inputs = np.array(inputs, dtype=np.float64, order="C")
        if self._params.shape != (m.nparam,) or self._inputs.shape != (m.ninput,):
            raise ValueError(f"params must have {m.nparam} and inputs {m.ninput} entries")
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
        ji = np.asarray(joint_input, dtype=int)
        rest = np.zeros(m.nq) if joint_rest is None else np.asarray(joint_rest, dtype=float)
        if ji.shape != (m.nq,) or np.any(ji < -1) or np.any(ji >= m.ninput):
            raise ValueError(f"joint_input must hold {m.nq} input indices in [-1, {m.ninput})")
        if rest.shape != (m.nq,) or not np.all(np.isfinite(rest)):
            raise ValueError(f"joint_rest must hold {m.nq} finite angles")
        for i in range(m.nq):
            self.s.joint_input[i] = ji[i]
            self.s.joint_rest[i] = rest[i]
        self.s.joint_stiffness = joint_stiffness
        self.s.joint_damping = joint_damping
        self.nx, self.nz, self.ny, self.ncontact = m.nx, nz, m.nx + nz, m.ncontact

    cdef object _y(self, y):
        arr = np.ascontiguousarray(y, dtype=np.float64)
        if arr.shape != (self.ny,):
            raise ValueError(f"system state must have {self.ny} entries (model state, then {self.nz} bristle "
                             f"deflections); got shape {arr.shape}")
        return arr

    def rhs(self, double t, y):
        """y' as a new array; ArithmeticError if the model's mass matrix is not positive definite."""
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

    def contact_outputs(self, Y):
        """(n, ncontact, 8) for states Y (n, ny): penetration, its rate, normal and tangential
        force, fx, fy, mz (about the sphere centre) and slip velocity."""
        Ya = np.ascontiguousarray(np.atleast_2d(Y), dtype=np.float64)
        if Ya.ndim != 2 or Ya.shape[1] != self.ny:
            raise ValueError(f"states must have {self.ny} columns; got shape {Ya.shape}")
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

    def integrate(self, double t0, y0, t_out, str method="ros34pw2", double rtol=1e-6, double atol=1e-6,
                  double h_init=0.0, double h_max=0.0, double h_event=0.0, long max_steps=0,
                  double max_wall_s=0.0, int jacobian_max_age=20, bint events=True, int max_events=4096):
        """Integrate in C; returns (y_out (nout, ny), stats dict, events (times, contact, direction))."""
        ya = self._y(y0)
        ta = np.ascontiguousarray(t_out, dtype=np.float64)
        if ta.ndim != 1 or ta.shape[0] < 1 or ta.shape[0] > 2**31 - 1:
            raise ValueError("t_out must be a non-empty vector of output times")
        if not (rtol > 0 and atol > 0):
            raise ValueError(f"rtol and atol must be positive, got {rtol}, {atol}")
        if method not in METHODS:
            raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}")
        y_out = np.empty((ta.shape[0], self.ny))
        ev_t, ev_i, ev_d = _event_buffers(max_events)
        cdef const double[::1] yv = ya
        cdef const double[::1] tv = ta
        cdef double[:, ::1] ov = y_out
        cdef double[::1] etv = ev_t
        cdef int[::1] eiv = ev_i
        cdef int[::1] edv = ev_d
        cdef gs_options opt
        cdef gs_stats st
        opt.method = METHODS[method]
        opt.rtol, opt.atol, opt.h_init, opt.h_max, opt.h_event = rtol, atol, h_init, h_max, h_event
        opt.max_steps, opt.max_wall_s, opt.jacobian_max_age = max_steps, max_wall_s, jacobian_max_age
        opt.restart_on_events = 1
        opt.terminal = NULL
        cdef int nev = self.ncontact if events else 0
        cdef int nout = ta.shape[0]
        with nogil:
            gs_integrate(self.ny, _rhs, &self.s, _clearance, nev, t0, &yv[0], nout, &tv[0], &ov[0, 0],
                         &opt, &st, max_events, &etv[0], &eiv[0], &edv[0])
        return y_out, _stats(&st), _logged_events(ev_t, ev_i, ev_d, st.events, max_events)


    def integrate_driven(self, free, t_sample, q, u, a, y0, t_out, double rtol=1e-6, double atol=1e-8,
                         double h_max=0.0, long max_steps=0, double max_wall_s=0.0, int max_events=4096):
        """Integrate the coordinates `free` while the others follow sampled histories q, u, a
        (nsample, nq) at times t_sample; y0 = [q_free, u_free, z]. Returns (full states (nout, ny)
        at t_out, stats dict, events). See gs_driven in gaitsim_contact.h."""
        fi = np.asarray(free, dtype=int)
        nq = self.s.model.nq
        if fi.ndim != 1 or fi.size < 1 or np.any(fi < 0) or np.any(fi >= nq) or len(set(fi.tolist())) != fi.size:
            raise ValueError(f"free must list distinct coordinate indices in [0, {nq})")
        ts = np.ascontiguousarray(t_sample, dtype=np.float64)
        if ts.ndim != 1 or ts.shape[0] < 2 or np.any(np.diff(ts) <= 0):
            raise ValueError("t_sample must hold at least 2 increasing times")
        arrays = []
        for name, arr in (("q", q), ("u", u), ("a", a)):
            arr = np.ascontiguousarray(arr, dtype=np.float64)
            if arr.shape != (ts.shape[0], nq):
                raise ValueError(f"{name} must have shape ({ts.shape[0]}, {nq}); got {arr.shape}")
            arrays.append(arr)
        ny = 2 * fi.size + self.nz
        ya = np.ascontiguousarray(y0, dtype=np.float64)
        if ya.shape != (ny,):
            raise ValueError(f"y0 must hold {ny} entries (free q, free u, {self.nz} bristle deflections)")
        ta = np.ascontiguousarray(t_out, dtype=np.float64)
        if ta.ndim != 1 or ta.shape[0] < 1:
            raise ValueError("t_out must be a non-empty vector of output times")
        if not (rtol > 0 and atol > 0):
            raise ValueError(f"rtol and atol must be positive, got {rtol}, {atol}")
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
        cdef const double[::1] yv = ya
        cdef const double[::1] tv = ta
        cdef double[:, ::1] rv = reduced
        cdef double[::1] etv = ev_t
        cdef int[::1] eiv = ev_i
        cdef int[::1] edv = ev_d
        cdef gs_options opt
        cdef gs_stats st
        opt.method = METHODS["ros34pw2"]
        opt.rtol, opt.atol, opt.h_init, opt.h_max, opt.h_event = rtol, atol, 0.0, h_max, 0.0
        opt.max_steps, opt.max_wall_s, opt.jacobian_max_age = max_steps, max_wall_s, 20
        opt.restart_on_events = 1
        opt.terminal = NULL
        cdef int nout = ta.shape[0]
        cdef int nyc = ny
        with nogil:
            gs_integrate(nyc, _driven_rhs, &d, _driven_clearance, self.ncontact, tv[0],
                         &yv[0], nout, &tv[0], &rv[0, 0], &opt, &st, max_events, &etv[0], &eiv[0], &edv[0])
        full = np.full((ta.shape[0], self.ny), np.nan)
        cdef double[:, ::1] fv = full
        cdef Py_ssize_t i
        cdef int filled = st.nout_filled
        with nogil:
            for i in range(filled):
                gs_driven_full_state(&d, tv[i], &rv[i, 0], &fv[i, 0])
        return full, _stats(&st), _logged_events(ev_t, ev_i, ev_d, st.events, max_events)


def _check_contact(int i, dict c, int ninput):
    """Reject settings the C would read out of bounds or divide by."""
    where = f"contact {i}"
    if c["normal"] not in NORMAL_LAWS or c["friction"] not in FRICTION_LAWS:
        raise ValueError(f"{where}: normal must be one of {sorted(NORMAL_LAWS)}, friction one of {sorted(FRICTION_LAWS)}")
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


cdef void _walk_events(void *ctx, double t, const double *y, double *g) noexcept nogil:
    gs_walk_events(<const gs_walk *> ctx, y, g)


WALK_FIELDS = ("period", "kp", "kd", "tau_max", "balance_gain", "balance_rate_gain", "rate_min", "rate_max",
               "pitch_set0", "pitch_set_min", "pitch_set_max", "speed_target", "speed_gain", "speed_tau",
               "hip_min", "pitch_limit", "trunk_kp", "trunk_kd", "swing_world")


cdef class Walk:
    """A System with the walking controller in its right-hand side (gaitsim_walk.h);
    state y = [model state x, bristle deflections z, phase s (cycles), speed estimate (m/s)]."""
    cdef gs_walk w
    cdef object _system
    cdef readonly int ny, nevents, nx

    def __cinit__(self, System system not None, fourier, joint_q, joint_input, int pitch_q, int speed_u,
                  int hip_y_q, watch_points, contact_side, dict c not None):
        memset(&self.w, 0, sizeof(gs_walk))
        self._system = system  # owns the parameter and input arrays the C points at
        self.w.system = system.s
        cdef const gs_model *m = system.s.model
        f = np.asarray(fourier, dtype=float)
        if f.shape != (3, 11) or not np.all(np.isfinite(f)):
            raise ValueError(f"fourier must be 3 x 11 finite coefficients (hip, knee, ankle), got shape {f.shape}")
        for i in range(3):
            for k in range(11):
                self.w.fourier[i][k] = f[i, k]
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
            if k in ("kp", "kd", "tau_max"):
                continue
            v = c[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ValueError(f"controller setting {k} must be a finite number, got {v!r}")
        for k in ("kp", "kd", "tau_max"):
            v = np.asarray(c[k], dtype=float)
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
        self.w.speed_target, self.w.speed_gain = c["speed_target"], c["speed_gain"]
        self.w.hip_min, self.w.pitch_limit = c["hip_min"], c["pitch_limit"]
        self.w.trunk_kp, self.w.trunk_kd, self.w.swing_world = c["trunk_kp"], c["trunk_kd"], c["swing_world"]
        cs = np.asarray(contact_side, dtype=int)
        if cs.shape != (m.ncontact,) or np.any((cs != 0) & (cs != 1)):
            raise ValueError(f"contact_side must give 0 (right) or 1 (left) for each of the {m.ncontact} contacts")
        for k in range(m.ncontact):
            self.w.contact_side[k] = cs[k]
        self.w.phase_stop = 1e300
        self.nx = m.nx
        self.ny = m.nx + system.s.nz + 2
        self.nevents = gs_walk_nevents(&self.w)

    cdef object _y(self, y):
        arr = np.ascontiguousarray(y, dtype=np.float64)
        if arr.shape != (self.ny,):
            raise ValueError(f"walk state must have {self.ny} entries (model state, bristle deflections, "
                             f"phase, speed estimate); got shape {arr.shape}")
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

    def events(self, y):
        ya = self._y(y)
        out = np.empty(self.nevents)
        cdef const double[::1] yv = ya
        cdef double[::1] ov = out
        gs_walk_events(&self.w, &yv[0], &ov[0])
        return out

    def control(self, Y):
        """Joint torques (n, 6), phase rate (n,) and pitch set angle (n,) along states Y (n, ny)."""
        Ya = np.ascontiguousarray(np.atleast_2d(Y), dtype=np.float64)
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

    def integrate(self, double t0, y0, t_out, double rtol=1e-5, double atol=1e-6, double h_max=0.0,
                  long max_steps=0, double max_wall_s=0.0, terminal=None, int max_events=4096,
                  int jacobian_max_age=20, double h_event=0.0, double phase_stop=1e300):
        """Integrate in C until t_out[-1] or a terminal event (status 8; the last event is the phase
        reaching phase_stop); returns (y_out, stats, events (times, index, direction)). Rows past
        the stop are NaN."""
        ya = self._y(y0)
        ta = np.ascontiguousarray(t_out, dtype=np.float64)
        if ta.ndim != 1 or ta.shape[0] < 1:
            raise ValueError("t_out must be a non-empty vector of output times")
        if not (rtol > 0 and atol > 0):
            raise ValueError(f"rtol and atol must be positive, got {rtol}, {atol}")
        term = np.zeros(self.nevents, dtype=np.intc) if terminal is None else np.ascontiguousarray(terminal, dtype=np.intc)
        if term.shape != (self.nevents,):
            raise ValueError(f"terminal must flag each of the {self.nevents} events")
        y_out = np.full((ta.shape[0], self.ny), np.nan)
        ev_t, ev_i, ev_d = _event_buffers(max_events)
        cdef const double[::1] yv = ya
        cdef const double[::1] tv = ta
        cdef double[:, ::1] ov = y_out
        cdef double[::1] etv = ev_t
        cdef int[::1] eiv = ev_i
        cdef int[::1] edv = ev_d
        cdef int[::1] termv = term
        cdef gs_options opt
        cdef gs_stats st
        memset(&opt, 0, sizeof(gs_options))
        opt.method = METHODS["ros34pw2"]
        opt.rtol, opt.atol, opt.h_max, opt.h_event = rtol, atol, h_max, h_event
        opt.max_steps, opt.max_wall_s, opt.jacobian_max_age = max_steps, max_wall_s, jacobian_max_age
        opt.restart_on_events = 1
        opt.terminal = &termv[0]
        self.w.phase_stop = phase_stop
        cdef int nout = ta.shape[0]
        cdef int ny = self.ny
        cdef int nev = self.nevents
        with nogil:
            gs_integrate(ny, _walk_rhs, &self.w, _walk_events, nev, t0, &yv[0], nout, &tv[0], &ov[0, 0],
                         &opt, &st, max_events, &etv[0], &eiv[0], &edv[0])
        self.w.phase_stop = 1e300  # events() outside a run: no phase stop
        return y_out, _stats(&st), _logged_events(ev_t, ev_i, ev_d, st.events, max_events)
