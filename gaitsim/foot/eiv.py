"""Errors in variables: the rigid two-sphere foot fitted with its kinematics (shared/DESIGN.md section 8).

A stiff contact driven by measured kinematics turns sub-millimetre marker error into tens of
per cent of body weight of force error, so the fit estimates the kinematics too: smooth
corrections to the recorded ankle path (x, y) and foot angle of every stance, jointly with the
physics that the stances of a subject share (the heel and metatarsal stiffness, the damping, the
friction coefficient and the two sphere centres in the foot frame).

Model of one stance, on a fine grid at the plate rate:

    path(t)  = base(t) + B(t) c     base: cubic interpolant of the recorded path; B: cubic B-splines,
                                    knots every 10 ms (20 ms cannot follow what the lab's filter
                                    removed at heel strike and push-off; measured)
    forces   = plate chain (contact laws in C (path, path')), at the recording's times, + zero offsets
    markers  = marker chain (path at the marker rate), at the recording's times    (linear in c)

and the residual blocks, each divided by its noise level and by the square root of its
correlation length (filtered signals are correlated over about rate / (2 f_c) samples):

    force:  model minus recorded Fy, Fx, and the moment about the plate's origin where loaded
    prior:  filtered model markers minus the recorded ones (the chain's filtered marker noise)
    ridge:  the coefficients themselves, at skin-motion size (what the filter removed and the
            forces do not see stays near the recorded path)

With the lab's chain unknown (no header lines, chain.py) the prior compares unfiltered model
markers with the recorded ones at the raw marker noise.

The Jacobian is built by hand: the force at a fine sample depends only on the state there, so six
perturbed evaluations of the contact laws give d(force)/d(state) at every sample, and the chain
rule through the spline basis and the (linear) plate filter gives every correction column at once;
the eight physics columns are forward differences. The pipeline (fit_stances) is: a start from the
data (data_guess), a small global stage over pad depths (global_stage), then a staged local fit
(vertical force and COP with mu held; the x corrections re-initialised from the recorded friction
by slip_init; then everything).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.interpolate import BSpline, CubicSpline
from scipy.optimize import least_squares

from .chain import MeasurementChain
from .fit import STATIC_EXCESS, G, DrivenFoot, FootParameters
from .recording import FootRecording, RecordingError

PHYSICS_NAMES = ("log_k_heel", "log_k_meta", "log_a", "mu", "heel_x", "heel_y", "meta_x", "meta_y")
# Physical ranges, absolute (so that "at a bound" means something): stiffness 1e7-1e10 N/m^3,
# damping 0.01-5 s/m, mu 0.05-1.5, sphere centres in the foot frame (m; origin at the driving
# ankle point, x along the heel-to-metatarsal line).
LOWER = np.array([np.log(1e7), np.log(1e7), np.log(0.01), 0.05, -0.14, -0.12, 0.04, -0.13])
UPPER = np.array([np.log(1e10), np.log(1e10), np.log(5.0), 1.5, 0.02, 0.0, 0.26, 0.0])
STATE_STEPS = np.array([1e-7, 1e-7, 1e-6, 1e-5, 1e-5, 1e-4])  # m, m, rad, m/s, m/s, rad/s
PHYSICS_STEPS = np.array([1e-4, 1e-4, 1e-4, 1e-5, 1e-6, 1e-6, 1e-6, 1e-6])
LOADED = 0.1  # share of body weight above which the COP (as a moment) is compared
UNLOADED = 0.02  # below this share of body weight a sample is swing: force noise and zero offsets
DEFAULT_MARKER_NOISE_M = 0.75e-3  # per coordinate, when the recording does not state it
MARKER_BASELINE_M = 0.17  # heel-to-metatarsal marker distance: angle noise from marker noise
SLIDING_FOR_MU_S = 0.020  # loaded sliding time below which mu is only bounded from below
MU_PROFILE_RISE = 2.0  # cost rise on both sides of the fitted mu before it counts as identified

_FOOT: DrivenFoot | None = None


def foot() -> DrivenFoot:
    """The base model of the fit: foot_rigid2, volumetric contact, Coulomb friction."""
    global _FOOT
    if _FOOT is None:
        _FOOT = DrivenFoot("foot_rigid2", "volumetric")
    return _FOOT


def contact_system(ph: "Physics"):
    """The base model's ContactSystem with these physics."""
    return foot()._system(ph.foot_parameters())


def radii() -> tuple[float, float]:
    p = foot().base_params
    return p["heel_radius"], p["metatarsal_radius"]


@dataclass
class Physics:
    """What the stances of a subject share. Sphere centres in the foot frame, m."""
    k_heel: float
    k_meta: float
    a: float
    mu: float
    heel: tuple
    meta: tuple

    def vector(self) -> np.ndarray:
        return np.array([np.log(self.k_heel), np.log(self.k_meta), np.log(self.a), self.mu, *self.heel, *self.meta])

    @classmethod
    def from_vector(cls, v) -> "Physics":
        return cls(float(np.exp(v[0])), float(np.exp(v[1])), float(np.exp(v[2])), float(v[3]),
                   (float(v[4]), float(v[5])), (float(v[6]), float(v[7])))

    def foot_parameters(self) -> FootParameters:
        p = foot().base_params
        return FootParameters({"heel": self.k_heel, "metatarsal": self.k_meta}, self.a, self.mu,
                              {"heel": self.heel[0] - p["heel_x"], "metatarsal": self.meta[0] - p["metatarsal_x"]},
                              {"heel": self.heel[1] - p["heel_y"], "metatarsal": self.meta[1] - p["metatarsal_y"]})

    def as_dict(self) -> dict:
        return {"k_heel_N_m3": self.k_heel, "k_meta_N_m3": self.k_meta, "damping_s_m": self.a, "mu": self.mu,
                "heel_centre_m": list(self.heel), "meta_centre_m": list(self.meta)}


def contact_forces(ph: Physics, states: np.ndarray, system=None) -> tuple[np.ndarray, np.ndarray]:
    """Per sample [Fx, Fy, M] (n, 3), M the moment of the contact forces about the world origin
    (so COP = M / Fy on the floor), and the sphere penetrations (n, 2), from hindfoot states
    (n, 6: ankle x, y, foot angle and their rates). The C laws, with no loop over samples."""
    system = system or contact_system(ph)
    out = system.kernel.contact_outputs(states)  # (n, 2 contacts, 8)
    c, s = np.cos(states[:, 2]), np.sin(states[:, 2])
    fx, fy, mz = out[:, :, 4], out[:, :, 5], out[:, :, 6]
    m = np.zeros(len(states))
    for i, (lx, ly) in enumerate((ph.heel, ph.meta)):
        cx = states[:, 0] + c * lx - s * ly
        cy = states[:, 1] + s * lx + c * ly
        m += cx * fy[:, i] - cy * fx[:, i] + mz[:, i]
    return np.column_stack([fx.sum(1), fy.sum(1), m]), out[:, :, 0]


def bspline_basis(t: np.ndarray, t0: float, t1: float, spacing: float, phase: float = 0.0):
    """Cubic B-splines with uniform knots every `spacing` s over [t0, t1] (shifted by `phase`):
    values and first derivatives at t, dense (n, K), and each function's peak time."""
    k = 3
    start = t0 - phase
    inner = start + spacing * np.arange(int(np.ceil((t1 - start) / spacing)) + 1)
    knots = np.concatenate([inner[0] - spacing * np.arange(k, 0, -1), inner, inner[-1] + spacing * np.arange(1, k + 1)])
    n = len(knots) - k - 1
    spl = BSpline(knots, np.eye(n), k, extrapolate=False)
    return np.nan_to_num(spl(t)), np.nan_to_num(spl.derivative()(t)), knots[2:2 + n]


@dataclass
class StanceData:
    """A stance as the fit sees it: the recorded path in the ground's frame (a treadmill belt's
    motion removed), plate signals, the lab's chain if known."""
    name: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    fx: np.ndarray
    fy: np.ndarray
    cop: np.ndarray | None
    weight_n: float
    chain: MeasurementChain | None
    marker_sigma_m: float = DEFAULT_MARKER_NOISE_M
    plate_origin_x: float | None = None  # where the plate's moment is taken: zero offsets scale with distance

    @classmethod
    def from_recording(cls, rec: FootRecording) -> "StanceData":
        t = rec.time_s
        drift = rec.ground_velocity_x_m_s * (t - t[0])
        cop = None if rec.cop_x_m is None else rec.cop_x_m - drift

        def number(key, default):
            if key not in rec.meta:
                return default
            try:
                return float(rec.meta[key])
            except ValueError:
                raise RecordingError(f"{rec.name}: header '{key}' must be a number, got {rec.meta[key]!r}") from None

        return cls(rec.name, t, rec.ankle_x_m - drift, rec.ankle_y_m, rec.foot_angle_rad, rec.grf_x_N, rec.grf_y_N,
                   cop, rec.body_mass_kg * G, MeasurementChain.from_recording(rec),
                   number("marker_noise_m", DEFAULT_MARKER_NOISE_M), number("plate_origin_x_m", None))


@dataclass
class EIVOptions:
    knot_spacing_s: float = 0.010
    knot_phase_s: float = 0.0  # shift of the knot grid (the synthetic truths use another grid than the fit)
    force_sigma_n: tuple | None = None  # (Fx, Fy) noise levels; None: estimated from swing
    sigma_correction_m: float = 2e-3  # ridge on the corrections: skin-motion size
    sigma_correction_rad: float = 0.02
    force_sigma_floor_bw: float = 1e-3  # the force noise is estimated from swing, never below this
    cop_sigma_m: float = 0.005  # moment residual scale: 5 mm of COP at one body weight
    use_friction: bool = True
    use_cop: bool = True
    fixed: tuple = ("log_a",)  # held at the start: the corrections absorb the damping (measured flat profile)
    damping_s_m: float = 0.5  # the held damping (gaitsim/data/contact.toml)
    max_nfev: int = 60
    stage_nfev: tuple = (60, 80)  # evaluations of stage 1 (Fy and COP) and stage 2 (everything)
    global_depths_mm: tuple = (3.0, 5.5, 8.0)  # pad depths the global stage tries for each sphere
    global_nfev: int = 25


class StanceModel:
    """One stance, precomputed: fine grid, base path, bases, prior operator, noise levels."""

    def __init__(self, d: StanceData, opt: EIVOptions):
        self.d, self.opt = d, opt
        ch = d.chain or MeasurementChain()  # unknown chain: only its plate rate, for the fine grid
        self.ch = ch
        dt = 1.0 / ch.plate_rate_hz
        self.tf = d.t[0] + dt * np.arange(int(round((d.t[-1] - d.t[0]) / dt)) + 1)
        self.iout = np.clip(np.round((d.t - d.t[0]) / dt).astype(int), 0, len(self.tf) - 1)
        record_rate = 1.0 / float(np.median(np.diff(d.t)))
        base = [CubicSpline(d.t, v) for v in (d.x, d.y, d.phi)]
        self.base = np.column_stack([b(self.tf) for b in base] + [b.derivative()(self.tf) for b in base])
        self.B, self.dB, _ = bspline_basis(self.tf, d.t[0], d.t[-1], opt.knot_spacing_s, opt.knot_phase_s)
        self.K = self.B.shape[1]
        recorded = np.column_stack([d.x, d.y, d.phi])
        if d.chain is None:
            self.P, _, _ = bspline_basis(d.t, d.t[0], d.t[-1], opt.knot_spacing_s, opt.knot_phase_s)
            self.p0 = np.zeros_like(recorded)
            self.prior_w = 1.0
            noise = d.marker_sigma_m
        else:
            tm = d.t[0] + np.arange(int(np.floor((d.t[-1] - d.t[0]) * ch.marker_rate_hz)) + 1) / ch.marker_rate_hz
            bm, _, _ = bspline_basis(tm, d.t[0], d.t[-1], opt.knot_spacing_s, opt.knot_phase_s)
            self.P = ch.markers_to_record(tm, bm, d.t)
            self.p0 = ch.markers_to_record(tm, np.column_stack([b(tm) for b in base]), d.t) - recorded
            noise = ch.filtered_noise_std(d.marker_sigma_m, "marker")
            self.prior_w = np.sqrt(min(1.0, 2 * ch.marker_cutoff_hz / record_rate))
        self.prior_sigma = np.array([noise, noise, np.sqrt(2.0) * noise / MARKER_BASELINE_M])
        # The lab filtered a longer trial; our filter sees this window only: its ends are not compared.
        self.prior_mask = ((d.t - d.t[0]) > 0.05) & ((d.t[-1] - d.t) > 0.05)
        # Force noise and zero offsets from swing, where the plate should read nothing.
        swing = d.fy < UNLOADED * d.weight_n
        floor = opt.force_sigma_floor_bw * d.weight_n
        if opt.force_sigma_n is not None:
            self.offset0 = np.zeros(2)
            self.fsig = np.maximum(np.array(opt.force_sigma_n, dtype=float), floor)
        elif swing.sum() >= 10:
            self.offset0 = np.array([np.median(d.fx[swing]), np.median(d.fy[swing])])
            self.fsig = np.maximum(np.array([d.fx[swing].std(), d.fy[swing].std()]), floor)
        else:  # no swing in the recording: no offsets estimated, and a modelling-error floor of 1 % BW
            self.offset0 = np.zeros(2)
            self.fsig = np.full(2, max(floor, 0.01 * d.weight_n))
        self.force_w = np.sqrt(min(1.0, 2 * ch.force_cutoff_hz / record_rate)) if d.chain is not None else 1.0
        self.loaded = d.fy > LOADED * d.weight_n
        if d.cop is not None:
            self.loaded &= np.isfinite(d.cop)
        self.x0 = d.plate_origin_x
        if self.x0 is None:
            self.x0 = float(np.median(d.cop[self.loaded])) if d.cop is not None and self.loaded.any() else 0.0
        self.m_rec = np.where(self.loaded, (np.nan_to_num(d.cop) if d.cop is not None else 0.0) - self.x0, 0.0) * d.fy
        self.msig = opt.cop_sigma_m * d.weight_n
        self.n_unknown = 2 + 3 * self.K  # zero offsets (Fx, Fy) and the corrections

    def states(self, c: np.ndarray) -> np.ndarray:
        s = self.base.copy()
        for j, cc in enumerate(c.reshape(3, self.K)):
            s[:, j] += self.B @ cc
            s[:, j + 3] += self.dB @ cc
        return s

    def through_plate(self, g: np.ndarray) -> np.ndarray:
        return (self.ch.filter_forces(g, axis=0) if self.d.chain is not None else g)[self.iout]

    def predict(self, ph: Physics, local: np.ndarray, system=None):
        """Model signals at the recording's times (Fx, Fy with offsets, moment about the plate's
        origin), the penetrations and the states on the fine grid."""
        s = self.states(local[2:])
        g, pen = contact_forces(ph, s, system)
        g[:, 2] -= self.x0 * g[:, 1]
        out = self.through_plate(g)
        return out[:, 0] + local[0], out[:, 1] + local[1], out[:, 2], pen, s

    def force_residual(self, ph: Physics, local: np.ndarray, system=None) -> np.ndarray:
        fx, fy, m, _, _ = self.predict(ph, local, system)
        d, w = self.d, self.force_w
        r = [w * (fy - d.fy) / self.fsig[1]]
        if self.opt.use_friction:
            r.append(w * (fx - d.fx) / self.fsig[0])
        if self.opt.use_cop and d.cop is not None:
            r.append(w * np.where(self.loaded, m - self.m_rec, 0.0) / self.msig)
        return np.concatenate(r)

    def _ridge(self) -> np.ndarray:
        return np.array([self.opt.sigma_correction_m, self.opt.sigma_correction_m, self.opt.sigma_correction_rad])

    def prior_residual(self, c: np.ndarray) -> np.ndarray:
        cc = c.reshape(3, self.K)
        r = [self.prior_w * self.prior_mask * (self.P @ cc[j] + self.p0[:, j]) / self.prior_sigma[j] for j in range(3)]
        return np.concatenate(r + [cc[j] / self._ridge()[j] for j in range(3)])

    def prior_jacobian(self) -> np.ndarray:
        k, n = self.K, len(self.d.t)
        jac = np.zeros((3 * n + 3 * k, self.n_unknown))
        for j in range(3):
            cols = slice(2 + j * k, 2 + (j + 1) * k)
            jac[j * n:(j + 1) * n, cols] = (self.prior_w * self.prior_mask / self.prior_sigma[j])[:, None] * self.P
            jac[3 * n + j * k: 3 * n + (j + 1) * k, cols] = np.eye(k) / self._ridge()[j]
        return jac

    def force_jacobian(self, ph: Physics, local: np.ndarray, system) -> np.ndarray:
        """d(force residual)/d(offsets, corrections), by the per-sample chain rule."""
        s = self.states(local[2:])
        g0, _ = contact_forces(ph, s, system)
        dg = []
        for k in range(6):
            sp = s.copy()
            sp[:, k] += STATE_STEPS[k]
            dk = (contact_forces(ph, sp, system)[0] - g0) / STATE_STEPS[k]
            dk[:, 2] -= self.x0 * dk[:, 1]
            dg.append(dk)
        blocks = []
        for j in range(3):  # position column j, rate column j + 3 of the state
            col = dg[j][:, :, None] * self.B[:, None, :] + dg[j + 3][:, :, None] * self.dB[:, None, :]
            blocks.append(self.through_plate(col))  # (n, 3 outputs, K)
        jc = np.concatenate(blocks, axis=2)
        n, w = len(self.d.t), self.force_w
        rows = [w * jc[:, 1, :] / self.fsig[1]]
        off = [np.column_stack([np.zeros(n), np.full(n, w / self.fsig[1])])]
        if self.opt.use_friction:
            rows.append(w * jc[:, 0, :] / self.fsig[0])
            off.append(np.column_stack([np.full(n, w / self.fsig[0]), np.zeros(n)]))
        if self.opt.use_cop and self.d.cop is not None:
            rows.append(w * self.loaded[:, None] * jc[:, 2, :] / self.msig)
            off.append(np.zeros((n, 2)))
        return np.hstack([np.vstack(off), np.vstack(rows)])


@dataclass
class LocalFit:
    physics: Physics
    locals: list  # per stance: [offset Fx, offset Fy, corrections (3 K)]
    models: list = field(repr=False)
    cost: float = float("nan")
    nfev: int = 0
    at_bounds: list = field(default_factory=list)
    message: str = ""


def local_fit(models: list[StanceModel], opt: EIVOptions, start: Physics, locals0: list | None = None) -> LocalFit:
    """One bounded least-squares fit of the free physics and every stance's offsets and corrections."""
    free = [i for i, n in enumerate(PHYSICS_NAMES) if n not in opt.fixed]
    v0 = np.clip(start.vector(), LOWER + 1e-9, UPPER - 1e-9)
    if locals0 is None:
        locals0 = [np.concatenate([m.offset0, np.zeros(3 * m.K)]) for m in models]
    z0 = np.concatenate([v0[free], *locals0])
    nf = len(free)
    unbounded = np.full(len(z0) - nf, np.inf)
    lower, upper = np.concatenate([LOWER[free], -unbounded]), np.concatenate([UPPER[free], unbounded])
    for m in models:  # the models' residuals follow the options of this fit
        m.opt = opt
    prior_jacs = [m.prior_jacobian() for m in models]

    def split(z):
        v = v0.copy()
        v[free] = z[:nf]
        out, i = [], nf
        for m in models:
            out.append(z[i:i + m.n_unknown])
            i += m.n_unknown
        return Physics.from_vector(v), v, out

    def fun(z):
        ph, _, locs = split(z)
        system = contact_system(ph)
        return np.concatenate([np.concatenate([m.force_residual(ph, loc, system), m.prior_residual(loc[2:])])
                               for m, loc in zip(models, locs)])

    def jac(z):
        ph, v, locs = split(z)
        system = contact_system(ph)
        base = [m.force_residual(ph, loc, system) for m, loc in zip(models, locs)]
        physics_cols = []
        for k in free:
            vp = v.copy()
            vp[k] += PHYSICS_STEPS[k]
            php = Physics.from_vector(vp)
            sp = contact_system(php)
            physics_cols.append([(m.force_residual(php, loc, sp) - b) / PHYSICS_STEPS[k]
                                 for m, loc, b in zip(models, locs, base)])
        nrows = [len(b) + pj.shape[0] for b, pj in zip(base, prior_jacs)]
        out = np.zeros((sum(nrows), len(z)))
        r0, c0 = 0, nf
        for i, (m, loc, b, pj) in enumerate(zip(models, locs, base, prior_jacs)):
            nfr = len(b)
            for kk in range(nf):
                out[r0:r0 + nfr, kk] = physics_cols[kk][i]
            out[r0:r0 + nfr, c0:c0 + m.n_unknown] = m.force_jacobian(ph, loc, system)
            out[r0 + nfr:r0 + nrows[i], c0:c0 + m.n_unknown] = pj
            r0 += nrows[i]
            c0 += m.n_unknown
        return out

    def finite(f):
        # A trial step can push a sphere metres into the floor; a non-finite residual or Jacobian
        # would end the fit in LAPACK, so it becomes a large finite one the step control refuses.
        return lambda z: np.nan_to_num(f(z), nan=1e6, posinf=1e6, neginf=-1e6)

    try:
        sol = least_squares(finite(fun), z0, jac=finite(jac), bounds=(lower, upper), method="trf", x_scale="jac",
                            max_nfev=opt.max_nfev)
    except np.linalg.LinAlgError:
        # the dense SVD of a badly scaled step failed to converge: the iterative solver has no SVD
        sol = least_squares(finite(fun), z0, jac=finite(jac), bounds=(lower, upper), method="trf", x_scale="jac",
                            max_nfev=opt.max_nfev, tr_solver="lsmr")
    ph, v, locs = split(sol.x)
    at = [PHYSICS_NAMES[k] for k in free if min(v[k] - LOWER[k], UPPER[k] - v[k]) < 1e-3 * (UPPER[k] - LOWER[k])]
    return LocalFit(ph, locs, models, float(sol.cost), int(sol.nfev), at, str(sol.message))


def slip_init(m: StanceModel, ph: Physics, local: np.ndarray, ridge: float = 1e-3) -> np.ndarray:
    """The x corrections re-initialised so that the Coulomb law reproduces the recorded friction.

    Adams friction has mu(0) = 0 and rises over |v| < v_s: in contact, a recorded ratio Fx / Fy
    needs the force point to slip at v* = mu^-1(Fx / Fy) on that monotone branch (the ratio
    clipped to 0.95 mu_s). Slip is linear in the ankle's x velocity with unit slope, so the change
    of the x coefficients is one linear least-squares solve on their derivative (with a small
    ridge on the position change). Without it, a start that slides where the recording sticks
    (or the reverse) has no gradient through the saturated law, and the friction stage stalls."""
    local = local.copy()
    k = m.K
    s = m.states(local[2:])
    out = contact_system(ph).kernel.contact_outputs(s)
    fn, slip = out[:, :, 2], out[:, :, 7]
    v_s = foot().settings["coulomb"]["v_s"]
    mu_s = ph.mu + STATIC_EXCESS  # DrivenFoot ties the static coefficient to the dynamic one
    d = m.d
    ratio = np.interp(m.tf, d.t, (d.fx - local[0]) / np.maximum(d.fy - local[1], 1e-9))
    # STEP(v, -v_s, mu_s, v_s, -mu_s) / mu_s = 1 - 2 D^2 (3 - 2 D), D = (v + v_s) / (2 v_s): decreasing in D
    grid = np.linspace(0.0, 1.0, 2001)
    mu_over_mu_s = 1 - 2 * grid**2 * (3 - 2 * grid)
    target = np.clip(ratio / mu_s, -0.95, 0.95)
    v_star = (2 * np.interp(-target, -mu_over_mu_s, grid) - 1) * v_s
    load = fn.sum(1)
    contact = load > 0.05 * d.weight_n
    current = (fn * slip).sum(1) / np.maximum(load, 1e-9)
    a = m.dB[contact]
    lhs = a.T @ a + ridge * (m.B.T @ m.B) / len(m.tf) * a.shape[0] + 1e-12 * np.eye(k)
    local[2:2 + k] += np.linalg.solve(lhs, a.T @ (v_star - current)[contact])
    return local


def _cap_volume(radius: float, depth: np.ndarray) -> np.ndarray:
    depth = np.clip(depth, 0.0, 2 * radius)
    return np.pi * depth**2 * (3 * radius - depth) / 3


def data_guess(stances: list[StanceData], damping: float = 0.5, phase_share: float = 0.12,
               mu_default: float = 0.5) -> tuple[Physics, dict]:
    """Physics read off the data, before any fit.

    Early in stance only the heel is loaded and late only the metatarsal head: there the COP is
    that sphere's contact point, x_ankle + cos(phi) lx - sin(phi) ly = COP, and the foot rotates
    through the phase (about 20 degrees), which separates lx from ly; the sphere just touches at
    the first (last) loaded sample, which adds its height. Linear least squares, load-weighted.
    Stiffness: Fy = k V(depth) where one sphere alone is in the floor. mu: the force ratio where
    the recorded path slides (> 5 cm/s) under load."""
    rh, rm = radii()
    rows = {"heel": ([], []), "meta": ([], [])}
    for d in stances:
        if d.cop is None:
            raise RecordingError(f"{d.name}: the errors-in-variables fit starts from the COP; this stance has none")
        w = d.weight_n
        loaded = np.flatnonzero((d.fy > LOADED * w) & np.isfinite(d.cop))
        if len(loaded) < 6:
            raise RecordingError(f"{d.name}: fewer than 6 samples above {LOADED:g} body weights with a COP")
        on, off = loaded[0], loaded[-1]
        n_phase = max(3, int(phase_share * (off - on)))
        for key, idx, radius, first in (("heel", loaded[:n_phase], rh, on), ("meta", loaded[-n_phase:], rm, off)):
            a, b = rows[key]
            for i in idx:
                weight = d.fy[i] / w
                a.append(weight * np.array([np.cos(d.phi[i]), -np.sin(d.phi[i])]))
                b.append(weight * (d.cop[i] - d.x[i]))
            a.append(np.array([np.sin(d.phi[first]), np.cos(d.phi[first])]))
            b.append(radius - 1e-3 - d.y[first])  # 1 mm in at the first (last) loaded sample
    (hx, hy), (mx, my) = (np.linalg.lstsq(np.array(a), np.array(b), rcond=None)[0] for a, b in rows.values())
    sums = np.zeros(4)
    mus = []
    for d in stances:
        c, s = np.cos(d.phi), np.sin(d.phi)
        dh, dm = rh - (d.y + s * hx + c * hy), rm - (d.y + s * mx + c * my)
        vh, vm = _cap_volume(rh, dh), _cap_volume(rm, dm)
        loaded = d.fy > LOADED * d.weight_n
        only_h, only_m = loaded & (dh > 0) & (dm <= 0), loaded & (dm > 0) & (dh <= 0)
        sums += [np.sum(d.fy[only_h] * vh[only_h]), np.sum(vh[only_h] ** 2),
                 np.sum(d.fy[only_m] * vm[only_m]), np.sum(vm[only_m] ** 2)]
        vx, om = CubicSpline(d.t, d.x).derivative()(d.t), CubicSpline(d.t, d.phi).derivative()(d.t)
        for (lx, ly), pen in (((hx, hy), dh), ((mx, my), dm)):
            # the lowest point of the sphere moves with the centre plus omega times its height
            slip = vx - om * (s * lx + c * ly) + om * (d.y + s * lx + c * ly)
            sliding = loaded & (pen > 0) & (np.abs(slip) > 0.05)
            mus += list(np.abs(d.fx[sliding]) / d.fy[sliding])
    k_heel = sums[0] / sums[1] if sums[1] > 0 else 2e8
    k_meta = sums[2] / sums[3] if sums[3] > 0 else 4e8
    mu = float(np.median(mus)) if len(mus) >= 3 else mu_default
    notes = {"mu_from_sliding_samples": len(mus)}
    return Physics(float(np.clip(k_heel, 2e7, 5e9)), float(np.clip(k_meta, 2e7, 5e9)), damping,
                   float(np.clip(mu, 0.1, 1.2)), (float(hx), float(hy)), (float(mx), float(my))), notes


def pads_to(ph: Physics, d: StanceData, depth_heel: float, depth_meta: float) -> Physics:
    """Each sphere moved along the foot's normal so that the recorded path pushes it depth_* into
    the floor at most, and stiffened so that the peak force of its phase (the first and last 40 %
    of stance) is carried there."""
    rh, rm = radii()
    c, s = np.cos(d.phi), np.sin(d.phi)
    loaded = np.flatnonzero(d.fy > LOADED * d.weight_n)
    on, off = loaded[0], loaded[-1]
    n = off - on
    out = {}
    for key, (lx, ly), radius, depth, sl in (("heel", ph.heel, rh, depth_heel, slice(on, on + max(2, int(0.4 * n)))),
                                             ("meta", ph.meta, rm, depth_meta, slice(off - max(2, int(0.4 * n)), off + 1))):
        pen = radius - (d.y[sl] + s[sl] * lx + c[sl] * ly)
        out[key] = ((lx, ly + float(pen.max() - depth)), float(d.fy[sl].max() / _cap_volume(radius, depth)))
    return Physics(out["heel"][1], out["meta"][1], ph.a, ph.mu, out["heel"][0], out["meta"][0])


def global_stage(stances: list[StanceData], guess: Physics, opt: EIVOptions) -> tuple[Physics, list]:
    """Pad depths on a grid for both spheres (pads_to), each followed by a short vertical-force and
    COP fit on 20 ms knots with mu held; the lowest cost wins. From the data guess alone the local
    fit can land in a valley where stiffness trades against pad depth (measured)."""
    coarse = replace(opt, knot_spacing_s=0.020, use_friction=False, fixed=tuple(set(opt.fixed) | {"mu"}),
                     max_nfev=opt.global_nfev)
    models = [StanceModel(d, coarse) for d in stances]
    tried = []
    for depth_heel in opt.global_depths_mm:
        for depth_meta in opt.global_depths_mm:
            start = pads_to(guess, stances[0], 1e-3 * depth_heel, 1e-3 * depth_meta)
            res = local_fit(models, coarse, start)
            tried.append((depth_heel, depth_meta, res.cost, res.physics))
    best = min(tried, key=lambda row: row[2])
    return best[3], tried


@dataclass
class EIVResult:
    """A fit of one subject's stances: the shared physics, every stance's corrections, per-stance
    errors (stance_report) and what the fit could not decide."""
    physics: Physics
    locals: list
    models: list = field(repr=False)
    stances: list = field(default_factory=list)  # stance_report rows
    at_bounds: list = field(default_factory=list)
    mu_identified: bool = False  # did any stance slide under load long enough to fix mu?
    sliding_s: float = 0.0
    mu_lower_bound: float = 0.0  # what a sticking stance says of mu: the largest recorded |Fx| / Fy, less 0.1
    guess: Physics | None = None
    wall_s: float = 0.0
    nfev: int = 0
    message: str = ""
    mu_profile_rise: list = field(default_factory=list)  # cost rise with mu held 0.1 below and above the fit

    def parameters(self) -> FootParameters:
        return self.physics.foot_parameters()


def staged_fit(models: list[StanceModel], start: Physics, opt: EIVOptions, hold_physics: bool = False,
               locals0: list | None = None) -> LocalFit:
    """Stage 1: vertical force and COP, mu held; then slip_init; stage 2: everything.
    hold_physics: only offsets and corrections move (held-out stances)."""
    fixed = PHYSICS_NAMES if hold_physics else opt.fixed
    o1 = replace(opt, use_friction=False, fixed=tuple(set(fixed) | {"mu"}), max_nfev=opt.stage_nfev[0])
    first = local_fit(models, o1, start, locals0)
    for loc, m in zip(first.locals, models):
        loc[0] = m.offset0[0]  # the Fx offset had no rows in stage 1: the solver may drift it along its null space
    locs = [loc.copy() for loc in first.locals]
    if not opt.use_friction:
        return first
    locs = [slip_init(m, first.physics, loc) for m, loc in zip(models, locs)]
    o2 = replace(opt, fixed=tuple(fixed), max_nfev=opt.stage_nfev[1])
    second = local_fit(models, o2, first.physics, locs)
    second.nfev += first.nfev
    return second


def sliding_time(m: StanceModel, ph: Physics, local: np.ndarray) -> float:
    """Seconds of the stance in which a loaded sphere slides faster than v_d (Coulomb's dynamic
    regime): only there does the force ratio equal mu rather than bound it."""
    s = m.states(local[2:])
    out = contact_system(ph).kernel.contact_outputs(s)
    fn, slip = out[:, :, 2], out[:, :, 7]
    v_d = foot().settings["coulomb"]["v_d"]
    sliding = ((fn > 0.05 * m.d.weight_n) & (np.abs(slip) > v_d)).any(axis=1)
    return float(sliding.sum() / m.ch.plate_rate_hz)


def mu_profile_rise(models: list[StanceModel], opt: EIVOptions, res: LocalFit, step: float = 0.1) -> list[float]:
    """How much the cost rises when mu is held `step` below and above the fitted value and the rest
    refitted: a profile of the likelihood. Sliding in the fitted path is not enough to claim mu
    (a white prior lets the corrections make the foot slide); only a profile that rises on both
    sides is (cost = half the sum of squared scaled residuals: a rise of 2 is about 2 sigma)."""
    rises = []
    held = replace(opt, fixed=tuple(set(opt.fixed) | {"mu"}), max_nfev=30)
    for delta in (-step, step):
        v = res.physics.vector()
        v[3] = float(np.clip(v[3] + delta, LOWER[3], UPPER[3]))
        if v[3] == res.physics.mu:
            rises.append(0.0)
            continue
        trial = local_fit(models, held, Physics.from_vector(v), [loc.copy() for loc in res.locals])
        rises.append(trial.cost - res.cost)
    return rises


def stance_report(m: StanceModel, ph: Physics, local: np.ndarray) -> dict:
    """Errors of one stance against its recording, and the size of its corrections."""
    fx, fy, mom, pen, s = m.predict(ph, local)
    d, w = m.d, m.d.weight_n
    with np.errstate(invalid="ignore", divide="ignore"):
        cop = m.x0 + mom / fy
    correction = s[:, :3] - m.base[:, :3]
    loaded_fine = np.interp(m.tf, d.t, d.fy) > LOADED * w
    row = {"stance": d.name,
           "normal_rmse_pct_bw": 100 * float(np.sqrt(np.mean((fy - d.fy) ** 2))) / w,
           "friction_rmse_pct_bw": 100 * float(np.sqrt(np.mean((fx - d.fx) ** 2))) / w,
           "cop_rmse_cm": (100 * float(np.sqrt(np.mean((cop - d.cop)[m.loaded] ** 2)))
                           if d.cop is not None and m.loaded.any() else float("nan")),
           "correction_rms_mm": 1e3 * float(np.sqrt(np.mean(correction[loaded_fine, :2] ** 2))),
           "correction_angle_rms_deg": float(np.degrees(np.sqrt(np.mean(correction[loaded_fine, 2] ** 2)))),
           "peak_heel_compression_mm": 1e3 * float(pen[:, 0].max()),
           "peak_meta_compression_mm": 1e3 * float(pen[:, 1].max()),
           "force_noise_pct_bw": [100 * float(v) / w for v in m.fsig],
           "offsets_N": [float(local[0]), float(local[1])],
           "chain": "stated" if d.chain is not None else "unknown (white prior)"}
    return row


def fit_stances(recordings: list[FootRecording], opt: EIVOptions | None = None, start: Physics | None = None,
                progress=None) -> EIVResult:
    """The errors-in-variables fit of one subject's stances (physics shared, corrections per stance):
    data_guess, global_stage, staged_fit. `start` skips the first two."""
    opt = opt or EIVOptions()
    say = progress or (lambda message: None)
    t0 = time.perf_counter()
    stances = [StanceData.from_recording(r) for r in recordings]
    guess = None
    if start is None:
        guess, _ = data_guess(stances, damping=opt.damping_s_m)
        say(f"start from the data: heel at {1e3 * guess.heel[0]:.0f}, {1e3 * guess.heel[1]:.0f} mm, metatarsal at "
            f"{1e3 * guess.meta[0]:.0f}, {1e3 * guess.meta[1]:.0f} mm in the foot frame; global stage ...")
        start, _ = global_stage(stances, guess, opt)
    models = [StanceModel(d, opt) for d in stances]
    say("staged local fit ...")
    res = staged_fit(models, start, opt)
    sliding = max(sliding_time(m, res.physics, loc) for m, loc in zip(models, res.locals))
    # mu is claimed only where the stance slides, the profile rises on both sides, and the lab's
    # filters are stated: with a white prior the filter's distortion of the x path poses as slip
    # (measured: a hidden-chain stance gave a profile rising by 11-13 on both sides 0.22 from the truth).
    chain_known = all(d.chain is not None for d in stances)
    mu_profile = (mu_profile_rise(models, opt, res) if sliding >= SLIDING_FOR_MU_S and chain_known else [0.0, 0.0])
    # mu_s = mu + STATIC_EXCESS (DrivenFoot), and a sticking foot's force ratio stays below mu_s; read where
    # the foot carries a fifth of the body weight at least (below, noise and offsets rule the ratio)
    ratios = [np.abs(d.fx - loc[0]) / np.maximum(d.fy - loc[1], 1e-9) for d, loc in zip(stances, res.locals)]
    ratio = max((float(np.max(r[d.fy > 0.2 * d.weight_n])) for d, r in zip(stances, ratios)
                 if (d.fy > 0.2 * d.weight_n).any()), default=0.0)
    return EIVResult(res.physics, res.locals, models, [stance_report(m, res.physics, loc) for m, loc in zip(models, res.locals)],
                     res.at_bounds, min(mu_profile) > MU_PROFILE_RISE, sliding, max(0.0, ratio - STATIC_EXCESS), guess,
                     time.perf_counter() - t0, res.nfev, res.message, mu_profile)


def figure(res: EIVResult, recordings: list[FootRecording], path) -> None:
    """Recorded and fitted forces and COP, and the kinematic corrections, per stance."""
    from ..plots import save, use_agg

    plt = use_agg()
    fig, axes = plt.subplots(4, len(recordings), figsize=(5 * len(recordings), 10), squeeze=False, sharex="col")
    for j, (rec, m, loc) in enumerate(zip(recordings, res.models, res.locals)):
        fx, fy, mom, _, s = m.predict(res.physics, loc)
        w = m.d.weight_n
        t = rec.time_s - rec.time_s[0]
        with np.errstate(invalid="ignore", divide="ignore"):
            cop = np.where(m.loaded, m.x0 + mom / fy, np.nan)
        for i, (measured, model, label) in enumerate(((m.d.fy / w, fy / w, "normal force (BW)"),
                                                      (m.d.fx / w, fx / w, "friction force (BW)"),
                                                      (m.d.cop, cop, "COP x, ground frame (m)"))):
            if measured is None:
                continue
            axes[i, j].plot(t, measured, "k", label="recorded")
            axes[i, j].plot(t, model, "r--", label="fitted")
            axes[i, j].set_ylabel(label)
        correction = s[:, :3] - m.base[:, :3]
        tf = m.tf - m.tf[0]
        axes[3, j].plot(tf, 1e3 * correction[:, 0], label="ankle x (mm)")
        axes[3, j].plot(tf, 1e3 * correction[:, 1], label="ankle y (mm)")
        axes[3, j].plot(tf, np.degrees(correction[:, 2]), label="foot angle (deg)")
        axes[3, j].set_ylabel("kinematic correction")
        axes[3, j].set_xlabel("time (s)")
        axes[0, j].set_title(rec.name, fontsize=9)
    axes[0, 0].legend(fontsize=8)
    axes[3, 0].legend(fontsize=8)
    fig.suptitle("foot_rigid2, kinematics estimated with the physics", fontsize=10)
    save(fig, path)


def rms_over_stances(rows: list[dict], key: str) -> float:
    """The root mean square of one stance_report figure over stances."""
    return float(np.sqrt(np.mean([r[key] ** 2 for r in rows])))


def refit_corrections(recording: FootRecording, physics: Physics, opt: EIVOptions | None = None,
                      signals: str = "all") -> tuple[dict, StanceModel, np.ndarray]:
    """A held-out stance: the physics carried over, only its offsets and corrections re-estimated
    under their prior. signals = "vertical" fits them to the vertical force alone, so that friction
    and COP are predictions. Returns its stance_report (errors against all signals)."""
    opt = opt or EIVOptions()
    fitted = replace(opt, use_friction=signals == "all", use_cop=signals == "all")
    m = StanceModel(StanceData.from_recording(recording), fitted)
    res = staged_fit([m], physics, fitted, hold_physics=True)
    return stance_report(m, physics, res.locals[0]), m, res.locals[0]


def held_out(stances: list[FootRecording], opt: EIVOptions | None = None, progress=None) -> dict:
    """Leave one stance out, two ways. (a) The physics fitted on the other stances jointly is
    carried over and only the held-out stance's offsets and corrections are re-estimated under
    their prior: the errors of all signals, beside the size of correction that needed. (b) Its
    corrections fitted to the vertical force alone: friction and COP are then predictions (a
    Coulomb law's friction on a sticking foot hangs on mm/s of slip that no marker resolves, so
    (b)'s friction is a diagnostic, not a target). RMSEs pool the held-out samples of every fold."""
    if len(stances) < 2:
        raise ValueError("held-out validation needs at least two stances of a subject")
    opt = opt or EIVOptions()
    say = progress or (lambda message: None)
    rows_a, rows_b, at_bounds, folds = [], [], set(), []
    for i, test in enumerate(stances):
        train = [s for j, s in enumerate(stances) if j != i]
        say(f"fold {i + 1}/{len(stances)}: fit on {', '.join(r.name for r in train)}, hold out {test.name}")
        fit = fit_stances(train, opt)
        at_bounds |= set(fit.at_bounds)
        a, _, _ = refit_corrections(test, fit.physics, opt)
        b, _, _ = refit_corrections(test, fit.physics, opt, signals="vertical")
        rows_a.append(a)
        rows_b.append(b)
        folds.append({"held_out": test.name, "fitted_on": [r.name for r in train], "physics": fit.physics.as_dict(),
                      "fit": fit.stances, "all_signals": a, "vertical_only": b, "params_at_bounds": fit.at_bounds,
                      "mu_identified": fit.mu_identified, "fit_s": fit.wall_s})

    return {"heldout_normal_rmse_pct_bw": rms_over_stances(rows_a, "normal_rmse_pct_bw"),
            "heldout_friction_rmse_pct_bw": rms_over_stances(rows_a, "friction_rmse_pct_bw"),
            "heldout_cop_rmse_cm": rms_over_stances(rows_a, "cop_rmse_cm"),
            "correction_rms_mm": rms_over_stances(rows_a, "correction_rms_mm"),
            "correction_angle_rms_deg": rms_over_stances(rows_a, "correction_angle_rms_deg"),
            "predicted_normal_rmse_pct_bw": rms_over_stances(rows_b, "normal_rmse_pct_bw"),
            "predicted_friction_rmse_pct_bw": rms_over_stances(rows_b, "friction_rmse_pct_bw"),
            "predicted_cop_rmse_cm": rms_over_stances(rows_b, "cop_rmse_cm"),
            "predicted_correction_rms_mm": rms_over_stances(rows_b, "correction_rms_mm"),
            "peak_heel_compression_mm": max(r["peak_heel_compression_mm"] for r in rows_a),
            "peak_meta_compression_mm": max(r["peak_meta_compression_mm"] for r in rows_a),
            "params_at_bounds": sorted(at_bounds), "folds": len(stances), "per_fold": folds}
