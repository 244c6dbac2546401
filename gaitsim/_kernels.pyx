# cython: language_level=3, boundscheck=False, wraparound=False
"""The Python face of every compiled model (hand-written; models are tables, gaitsim_model.h).

Every method accepts array-likes of any memory layout and any dtype convertible to float64, checks
sizes against the model's layout (a ValueError names the expected layout), and returns freshly
allocated arrays: never a buffer that a later call overwrites, so finite-difference Jacobians and
stored trajectories stay valid.
"""
import json

import numpy as np

from cpython.pycapsule cimport PyCapsule_GetPointer, PyCapsule_IsValid
from posix.time cimport CLOCK_MONOTONIC, clock_gettime, timespec

cdef extern from "gaitsim_model.h" nogil:
    int GS_MODEL_ABI
    ctypedef struct gs_model:
        int abi
        const char *name
        int nq, nx, ninput, nparam, ncontact, npoint, nkin
        void (*dynamics)(const double *x, const double *inputs, const double *p, double *mass_matrix,
                         double *forcing) noexcept nogil
        int (*rhs)(double t, const double *x, const double *inputs, const double *p, double *xdot) noexcept nogil
        void (*contact_kinematics)(const double *x, const double *p, double *kinematics) noexcept nogil
        void (*contact_jacobian)(const double *x, const double *p, double *jacobian) noexcept nogil
        void (*energy)(const double *x, const double *p, double *energy) noexcept nogil
        void (*points)(const double *x, const double *p, double *points) noexcept nogil
        const char *(*metadata)() noexcept nogil


cdef enum:
    X = 0
    INPUTS = 1
    PARAMS = 2
_WHAT = ("state x", "inputs", "params")


class NonFiniteInput(ArithmeticError, ValueError):
    """A kernel met a non-finite state, input or parameter: an ArithmeticError to the solvers that
    stop on one, a ValueError naming the entry to everyone else."""


cdef class Kernel:
    """A compiled model's kernels, from the capsule in gaitsim._<model>.model."""
    cdef const gs_model *m
    cdef readonly object metadata, name, state_names, input_names, param_names, contact_names, point_names
    cdef readonly int nq, nx, ninput, nparam, ncontact, npoint, nkin
    cdef tuple _layouts
    cdef readonly object capsule  # the model table (keeps its module alive as long as this face)

    def __cinit__(self, capsule):
        if not PyCapsule_IsValid(capsule, "gaitsim.gs_model"):
            raise TypeError("Kernel() takes the `model` capsule of a compiled gaitsim model")
        self.m = <const gs_model *> PyCapsule_GetPointer(capsule, "gaitsim.gs_model")
        self.capsule = capsule
        if self.m.abi != GS_MODEL_ABI:
            raise ImportError(f"compiled model {self.m.name.decode()} has model ABI {self.m.abi}, gaitsim "
                              f"expects {GS_MODEL_ABI}: rebuild with `make setup`")
        self.metadata = json.loads(self.m.metadata().decode("utf-8"))
        self.name = self.metadata["model"]
        self.state_names = tuple([q["name"] for q in self.metadata["states"]])
        self.input_names = tuple([q["name"] for q in self.metadata["inputs"]])
        self.param_names = tuple([q["name"] for q in self.metadata["parameters"]])
        self.contact_names = tuple([c["name"] for c in self.metadata["contacts"]])
        self.point_names = tuple(self.metadata["points"])
        self.nq, self.nx, self.ninput, self.nparam = self.m.nq, self.m.nx, self.m.ninput, self.m.nparam
        self.ncontact, self.npoint, self.nkin = self.m.ncontact, self.m.npoint, self.m.nkin
        self._layouts = (self.state_names, self.input_names, self.param_names)
        if (len(self.state_names), len(self.input_names), len(self.param_names)) != (self.nx, self.ninput, self.nparam):
            raise ImportError(f"compiled model {self.name}: metadata and table sizes disagree")

    cdef object _vector(self, int which, value):
        """value as a C-contiguous float64 vector (no copy if it is one), or a ValueError naming
        the layout. The kernels only read it (const), so no copy is needed."""
        if np.iscomplexobj(value):  # a cast would drop the imaginary part with only a warning
            raise ValueError(f"{self.name}: {_WHAT[which]} is complex: it must hold real numbers")
        try:
            arr = np.ascontiguousarray(value, dtype=np.float64)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"{self.name}: {_WHAT[which]} must be numeric ({exc})") from None
        names = self._layouts[which]
        if arr.ndim != 1 or arr.shape[0] != len(names):
            raise ValueError(f"{self.name}: {_WHAT[which]} must be a vector of {len(names)} floats in the "
                             f"layout ({', '.join(names)}); got shape {arr.shape}")
        return arr

    def rhs(self, double t, x, inputs, params):
        """x' = f(t, x, inputs, params) as a new array of nx floats."""
        xa, ia, pa = self._vector(X, x), self._vector(INPUTS, inputs), self._vector(PARAMS, params)
        out = np.empty(self.nx)
        cdef const double[::1] xv_ = xa
        cdef const double[::1] iv_ = ia
        cdef const double[::1] pv_ = pa
        cdef double[::1] ov_ = out
        cdef int status
        with nogil:
            status = self.m.rhs(t, &xv_[0], &iv_[0], &pv_[0], &ov_[0])
        if status:  # only here, off the hot path: say which input is to blame
            for which, arr in ((X, xa), (INPUTS, ia), (PARAMS, pa)):
                bad = np.flatnonzero(~np.isfinite(arr))
                if len(bad):
                    raise NonFiniteInput(f"{self.name}: {_WHAT[which]}[{bad[0]}] ({self._layouts[which][bad[0]]}) is "
                                     f"{arr[bad[0]]}: it must be finite")
            raise ArithmeticError(f"{self.name}: mass matrix not positive definite at pivot {status} "
                                  f"({self.state_names[status - 1]}): check masses and inertias in params")
        return out

    def dynamics(self, x, inputs, params):
        """(mass_matrix (nq, nq), forcing (nq,)) with mass_matrix @ u' = forcing."""
        xa, ia, pa = self._vector(X, x), self._vector(INPUTS, inputs), self._vector(PARAMS, params)
        mass = np.empty((self.nq, self.nq))
        forcing = np.empty(self.nq)
        cdef const double[::1] xv_ = xa
        cdef const double[::1] iv_ = ia
        cdef const double[::1] pv_ = pa
        cdef double[::1] mv_ = mass.reshape(-1)
        cdef double[::1] fv_ = forcing
        with nogil:
            self.m.dynamics(&xv_[0], &iv_[0], &pv_[0], &mv_[0], &fv_[0])
        return mass, forcing

    cdef object _of_state(self, int which, x, params, shape):
        xa, pa = self._vector(X, x), self._vector(PARAMS, params)
        out = np.empty(shape)  # reshape(-1) below is a view of it, not a copy
        cdef const double[::1] xv_ = xa
        cdef const double[::1] pv_ = pa
        cdef double[::1] ov_ = out.reshape(-1)
        with nogil:
            if which == 0:
                self.m.contact_kinematics(&xv_[0], &pv_[0], &ov_[0])
            elif which == 1:
                self.m.contact_jacobian(&xv_[0], &pv_[0], &ov_[0])
            elif which == 2:
                self.m.energy(&xv_[0], &pv_[0], &ov_[0])
            else:
                self.m.points(&xv_[0], &pv_[0], &ov_[0])
        return out

    def contact_kinematics(self, x, params):
        """(ncontact, nkin): centre x, y, vx, vy and the carrying segment's angle and angular rate."""
        return self._of_state(0, x, params, (self.ncontact, self.nkin))

    def contact_kinematics_along(self, X, params):
        """contact_kinematics at every row of the states X (n, nx): (n, ncontact, nkin), in one C loop."""
        if np.iscomplexobj(X):
            raise ValueError(f"{self.name}: the states are complex: they must hold real numbers")
        try:
            xa = np.ascontiguousarray(X, dtype=np.float64)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"{self.name}: the states must be numeric ({exc})") from None
        if xa.ndim != 2 or xa.shape[1] != self.nx:
            raise ValueError(f"{self.name}: the states must be rows of {self.nx} floats; got shape {xa.shape}")
        pa = self._vector(PARAMS, params)
        out = np.empty((xa.shape[0], self.ncontact, self.nkin))
        cdef const double[:, ::1] xv_ = xa
        cdef const double[::1] pv_ = pa
        cdef double[:, :, ::1] ov_ = out
        cdef Py_ssize_t i
        if xa.shape[0] == 0 or self.ncontact == 0:
            return out
        with nogil:
            for i in range(xv_.shape[0]):
                self.m.contact_kinematics(&xv_[i, 0], &pv_[0], &ov_[i, 0, 0])
        return out

    def contact_jacobian(self, x, params):
        """(ncontact, 3, nq): rows x, y, rotation; [vx, vy, omega] = J @ u."""
        return self._of_state(1, x, params, (self.ncontact, 3, self.nq))

    def energy(self, x, params):
        """(kinetic, potential) in J; potential is gravitational, zero at y = 0."""
        return self._of_state(2, x, params, (2,))

    def points(self, x, params):
        """(npoint, 2): positions of point_names (joints, contact centres, whole-body COM)."""
        return self._of_state(3, x, params, (self.npoint, 2))

    def time_rhs(self, x, inputs, params, long repeats=200000):
        """Mean wall time (s) of one C right-hand side, timed in a C loop (no Python per call)."""
        xa, ia, pa = np.array(self._vector(X, x)), self._vector(INPUTS, inputs), self._vector(PARAMS, params)
        out = np.zeros(self.nx)
        cdef double[::1] xv_ = xa  # a copy: the timing loop perturbs it
        cdef const double[::1] iv_ = ia
        cdef const double[::1] pv_ = pa
        cdef double[::1] ov_ = out
        cdef timespec start, stop
        cdef long i
        cdef int nq = self.nq
        with nogil:
            clock_gettime(CLOCK_MONOTONIC, &start)
            for i in range(repeats):
                # Feed the result back (scaled down) so each call depends on the previous one.
                xv_[nq] += 1e-12 * ov_[nq]
                self.m.rhs(0.0, &xv_[0], &iv_[0], &pv_[0], &ov_[0])
            clock_gettime(CLOCK_MONOTONIC, &stop)
        return ((stop.tv_sec - start.tv_sec) + 1e-9 * (stop.tv_nsec - start.tv_nsec)) / repeats
