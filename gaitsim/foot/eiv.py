"""Errors in variables: the rigid two-sphere foot fitted with its kinematics (shared/DESIGN.md section 8).

A stiff contact driven by measured kinematics turns sub-millimetre marker error into tens of
per cent of body weight of force error, so the fit estimates the kinematics too: smooth
corrections to the recorded ankle path (x, y) and foot angle of every stance, jointly with the
physics that the stances of a subject share (the heel and metatarsal stiffness, the damping, the
friction coefficient and the two sphere centres in the foot frame).

Model of one stance, on a fine grid at the plate rate:

    path(t)  = base(t) + B(t) c     base: cubic interpolant of the recorded path; B: cubic B-splines,
               [+ dv (t - t_mid)]   knots every 10 ms (20 ms cannot follow what the lab's filter
                                    removed at heel strike and push-off; measured); on a treadmill,
                                    dv is the error of the belt velocity that was removed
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
the physics columns are forward differences. The pipeline (fit_stances) is: a start from the
data (data_guess), a small global stage over pad depths (global_stage), then a staged local fit
(vertical force and COP with mu held; the x corrections re-initialised from the recorded friction
by slip_init; then everything).

foot_toe (EIVOptions(model="foot_toe")) adds a toe segment on a spring-damper MTP joint at the
metatarsal sphere's centre: a toe sphere whose stiffness and centre in the toe frame are fitted,
the MTP stiffness, and a fourth channel per stance, the toe angle, which no marker sees. It is
held instead by the joint's moment balance at every fine sample (the toe's inertia neglected), a
residual block beside the forces. Its fit starts from the rigid foot's (toe_stage): it contains it.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
from scipy.interpolate import BSpline, CubicSpline
from scipy.optimize import least_squares

from ..core.datafolder import parse_float
from .chain import MeasurementChain
from .fit import STATIC_EXCESS, TOE_JOINT, G, DrivenFoot, FootParameters
from .recording import FootRecording, RecordingError

HEAD = 3  # a stance's local unknowns start with the Fx and Fy zero offsets and the belt velocity error
PHYSICS_NAMES = ("log_k_heel", "log_k_meta", "log_a", "mu", "heel_x", "heel_y", "meta_x", "meta_y")
# Physical ranges, absolute (so that "at a bound" means something): stiffness 1e7-1e10 N/m^3,
# damping 0.01-5 s/m, mu 0.05-1.5, sphere centres in the foot frame (m; origin at the driving
# ankle point, x along the heel-to-metatarsal line).
LOWER = np.array([np.log(1e7), np.log(1e7), np.log(0.01), 0.05, -0.14, -0.12, 0.04, -0.13])
UPPER = np.array([np.log(1e10), np.log(1e10), np.log(5.0), 1.5, 0.02, 0.0, 0.26, 0.0])
PHYSICS_STEPS = np.array([1e-4, 1e-4, 1e-4, 1e-5, 1e-6, 1e-6, 1e-6, 1e-6])
# foot_toe adds a toe sphere's stiffness (down to 1e5 N/m^3: a toe that carries under a newton, the
# rigid foot again), the MTP joint's spring (N m/rad) and the toe sphere's centre in the toe frame
# (m from the MTP joint, x along the toe: 2-10 cm ahead)
TOE_NAMES = ("log_k_toe", "log_k_mtp", "toe_x", "toe_y")
TOE_LOWER = np.array([np.log(1e5), np.log(0.01), 0.02, -0.03])
TOE_UPPER = np.array([np.log(1e10), np.log(500.0), 0.10, 0.01])
TOE_STEPS = np.array([1e-4, 1e-4, 1e-6, 1e-6])
# State steps of the per-sample Jacobian: ankle x, y (m), foot angle (rad)[, toe angle (rad)], then the rates
POSITION_STEPS, RATE_STEPS = np.array([1e-7, 1e-7, 1e-6, 1e-6]), np.array([1e-5, 1e-5, 1e-4, 1e-4])
# The toes' inertia (4.7e-5 kg m^2, foot_toe.toml) is neglected: the MTP spring-damper holds the toe
# contact's moment at every sample, a residual at this scale (N m). Its scale is what the toe
# angle's spline (the corrections' knots) can hold: a toe moved by its joint (integrated in C along
# a stance) and then fitted by the basis violates the balance by 0.4-2.4 N m RMS, mostly where the
# toe lands and its stiff response is faster than the knots (three SYNTHETIC toe truths, peak toe
# moments 7-31 N m). At 0.05 N m the fit could not reach such a toe: from its truth's own physics
# and kinematics it ended above the rigid foot (3400 against 1215). The toe angle has no marker: a
# ridge at SIGMA_TOE_RAD only keeps it bounded (a tighter one costs a toe flat on the floor under a
# foot pitched 60 degrees: the rigid foot's start).
TOE_BALANCE_SIGMA_NM = 0.5
SIGMA_TOE_RAD = 5.0
EIV_MODELS = ("foot_rigid2", "foot_toe")  # what fit-foot and validate-foot fit with estimated kinematics
# foot_rigid3 adds a mid-foot sphere under the lateral arch (only the diagnosis adds it, to a fitted
# rigid foot: gaitsim.diagnose): its stiffness (down to 1e5 N/m^3: a sphere that carries nothing, the rigid foot again) and its centre in the foot
# frame, between the heel and the metatarsal head and at most 2 cm above the sole's line.
MID_NAMES = ("log_k_mid", "mid_x", "mid_y")
MID_LOWER = np.array([np.log(1e5), -0.06, -0.13])
MID_UPPER = np.array([np.log(1e10), 0.14, 0.0])
MID_STEPS = np.array([1e-4, 1e-6, 1e-6])
# A time lag of the plate behind the markers (a measurement, not physics): the plate's record at t
# holds the force of t - lag. Labs synchronise to a frame (5-10 ms) or not at all (tens of ms).
LAG_NAMES = ("plate_lag_s",)
LAG_LOWER, LAG_UPPER, LAG_STEPS = np.array([-0.05]), np.array([0.05]), np.array([1e-5])
# Two options of the volumetric law (gaitsim_contact.h; only the diagnosis adds them, shared by every
# sphere): the damping while a sphere recovers as a ratio to the compressing damping (0.2-5: heel-pad
# tissue dissipates far more on the way back than a symmetric law allows, or less), and a
# rolling-resistance arm (0-3 cm: where a soft layer's pressure shifts ahead of a rolling sphere).
RESTITUTION_NAMES = ("log_restitution_ratio",)
RESTITUTION_LOWER, RESTITUTION_UPPER = np.array([np.log(0.2)]), np.array([np.log(20.0)])
RESTITUTION_STEPS = np.array([1e-4])
ROLLING_NAMES = ("rolling_arm_m",)
ROLLING_LOWER, ROLLING_UPPER, ROLLING_STEPS = np.array([0.0]), np.array([0.03]), np.array([1e-6])
ROLLING_RATE = 1.0  # rad/s: the moment's tanh scale, held (gaitsim/data/contact.toml)
LOADED = 0.1  # share of body weight above which the COP (as a moment) is compared
UNLOADED = 0.02  # below this share of body weight a sample is swing: force noise and zero offsets
DEFAULT_MARKER_NOISE_M = 0.75e-3  # per coordinate, when the recording does not state it
MARKER_BASELINE_M = 0.17  # heel-to-metatarsal marker distance: angle noise from marker noise
SLIDING_FOR_MU_S = 0.020  # loaded sliding time below which mu is only bounded from below
MU_PROFILE_RISE = 2.0  # cost rise on both sides of the fitted mu before it counts as identified

_FEET: dict[str, DrivenFoot] = {}


def foot(model: str = "foot_rigid2") -> DrivenFoot:
    """A model of the fit, volumetric contact and Coulomb friction: foot_rigid2 (the base) or
    foot_toe (the base with a toe segment on a spring-damper MTP joint at the metatarsal sphere)."""
    if model not in EIV_MODELS + ("foot_rigid3",):
        raise ValueError(f"the estimated-kinematics fit takes {EIV_MODELS}, got {model!r}")
    if model not in _FEET:
        _FEET[model] = DrivenFoot(model, "volumetric")
    return _FEET[model]


def contact_system(ph: "Physics"):
    """The ContactSystem of these physics' model (foot_toe when they have toes)."""
    return foot(ph.model)._system(ph.foot_parameters(), ph.k_mtp, ph.law_options())


def radii() -> tuple[float, float]:
    p = foot().base_params
    return p["heel_radius"], p["metatarsal_radius"]


@dataclass
class Physics:
    """What the stances of a subject share. Sphere centres in the foot frame, m. The optional groups
    (a toe, a mid-foot sphere, a plate lag) are what the diagnosis adds to the base; each is None when
    absent, and the vector holds the base, then the groups present, in that order."""
    k_heel: float
    k_meta: float
    a: float
    mu: float
    heel: tuple
    meta: tuple
    k_toe: float | None = None  # foot_toe: the toe sphere's stiffness, N/m^3
    k_mtp: float | None = None  # and the MTP joint's, N m/rad
    toe: tuple | None = None  # and the toe sphere's centre in the toe frame, m from the MTP joint
    k_mid: float | None = None  # foot_rigid3: the mid-foot sphere's stiffness, N/m^3
    mid: tuple | None = None  # and its centre in the foot frame, m
    restitution_ratio: float | None = None  # the recovering damping over the compressing one
    rolling_arm: float | None = None  # the rolling-resistance arm, m
    lag_s: float | None = None  # the plate's time lag behind the markers, s (a measurement)

    def __post_init__(self):
        if self.toes and self.mids:
            raise ValueError("no foot model has both a toe segment and a mid-foot sphere")

    @property
    def toes(self) -> bool:
        return self.k_toe is not None

    @property
    def mids(self) -> bool:
        return self.k_mid is not None

    @property
    def lagged(self) -> bool:
        return self.lag_s is not None

    @property
    def model(self) -> str:
        return "foot_toe" if self.toes else "foot_rigid3" if self.mids else "foot_rigid2"

    def _groups(self) -> list:
        groups = [(PHYSICS_NAMES, LOWER, UPPER, PHYSICS_STEPS)]
        if self.toes:
            groups.append((TOE_NAMES, TOE_LOWER, TOE_UPPER, TOE_STEPS))
        if self.mids:
            groups.append((MID_NAMES, MID_LOWER, MID_UPPER, MID_STEPS))
        if self.restitution_ratio is not None:
            groups.append((RESTITUTION_NAMES, RESTITUTION_LOWER, RESTITUTION_UPPER, RESTITUTION_STEPS))
        if self.rolling_arm is not None:
            groups.append((ROLLING_NAMES, ROLLING_LOWER, ROLLING_UPPER, ROLLING_STEPS))
        if self.lagged:
            groups.append((LAG_NAMES, LAG_LOWER, LAG_UPPER, LAG_STEPS))
        return groups

    @property
    def names(self) -> tuple:
        return tuple(n for g in self._groups() for n in g[0])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        groups = self._groups()
        return np.concatenate([g[1] for g in groups]), np.concatenate([g[2] for g in groups])

    def steps(self) -> np.ndarray:
        return np.concatenate([g[3] for g in self._groups()])

    def vector(self) -> np.ndarray:
        v = [np.log(self.k_heel), np.log(self.k_meta), np.log(self.a), self.mu, *self.heel, *self.meta]
        if self.toes:
            v += [np.log(self.k_toe), np.log(self.k_mtp), *self.toe]
        if self.mids:
            v += [np.log(self.k_mid), *self.mid]
        if self.restitution_ratio is not None:
            v += [np.log(self.restitution_ratio)]
        if self.rolling_arm is not None:
            v += [self.rolling_arm]
        if self.lagged:
            v += [self.lag_s]
        return np.array(v, dtype=float)

    def with_vector(self, v) -> "Physics":
        """Physics with these groups from a vector laid out as vector()'s."""
        v = [float(x) for x in v]
        out = {"k_heel": np.exp(v[0]), "k_meta": np.exp(v[1]), "a": np.exp(v[2]), "mu": v[3], "heel": (v[4], v[5]),
               "meta": (v[6], v[7])}
        i = 8
        if self.toes:
            out.update(k_toe=np.exp(v[i]), k_mtp=np.exp(v[i + 1]), toe=(v[i + 2], v[i + 3]))
            i += 4
        if self.mids:
            out.update(k_mid=np.exp(v[i]), mid=(v[i + 1], v[i + 2]))
            i += 3
        if self.restitution_ratio is not None:
            out.update(restitution_ratio=np.exp(v[i]))
            i += 1
        if self.rolling_arm is not None:
            out.update(rolling_arm=v[i])
            i += 1
        if self.lagged:
            out.update(lag_s=v[i])
        return replace(self, **{k: float(x) if isinstance(x, np.floating) else x for k, x in out.items()})

    @classmethod
    def from_vector(cls, v) -> "Physics":
        """Base physics (8 numbers) or with a toe (12)."""
        template = cls(1.0, 1.0, 1.0, 0.5, (0.0, 0.0), (0.0, 0.0))
        if len(v) > 8:
            template = template.with_toes(1.0, 1.0)
        return template.with_vector(v)

    def with_toes(self, k_toe: float, k_mtp: float, toe: tuple | None = None) -> "Physics":
        """These physics with a toe (its sphere where the model puts it, unless given)."""
        return replace(self, k_toe=float(k_toe), k_mtp=float(k_mtp), toe=tuple(toe or default_toe()[0]))

    def with_midfoot(self, k_mid: float, mid: tuple) -> "Physics":
        return replace(self, k_mid=float(k_mid), mid=(float(mid[0]), float(mid[1])))

    def with_lag(self, lag_s: float = 0.0) -> "Physics":
        return replace(self, lag_s=float(lag_s))

    def with_restitution(self, ratio: float = 1.0) -> "Physics":
        return replace(self, restitution_ratio=float(ratio))

    def with_rolling(self, arm_m: float = 0.0) -> "Physics":
        return replace(self, rolling_arm=float(arm_m))

    def law_options(self) -> dict:
        """The volumetric law's options these physics set (empty: Gonthier's law as written)."""
        out = {}
        if self.restitution_ratio is not None:
            out["restitution_excess"] = self.restitution_ratio - 1.0
        if self.rolling_arm is not None:
            out.update(rolling_arm=max(0.0, self.rolling_arm), rolling_rate=ROLLING_RATE)
        return out

    def base(self) -> "Physics":
        """The rigid two-sphere foot of these physics, with Gonthier's law as written and no lag."""
        return replace(self, k_toe=None, k_mtp=None, toe=None, k_mid=None, mid=None, restitution_ratio=None,
                       rolling_arm=None, lag_s=None)

    def spheres(self) -> list[tuple]:
        """(contact name, centre in the foot frame) of the spheres on the hindfoot, in the model's order."""
        return [("heel", self.heel)] + ([("midfoot", self.mid)] if self.mids else []) + [("metatarsal", self.meta)]

    def contact_index(self, name: str) -> int:
        """The column of a hindfoot sphere among the model's contacts (penetrations, contact outputs)."""
        return [n for n, _ in self.spheres()].index(name)

    def midfoot_under_sole(self, along: float, below_sole_m: float) -> tuple:
        """A mid-foot sphere's centre `along` the way from the heel sphere to the metatarsal one, its
        lowest point below_sole_m under the line that touches the bottoms of the two."""
        rh, rm = radii()
        rmid = foot("foot_rigid3").base_params["midfoot_radius"]
        x = self.heel[0] + along * (self.meta[0] - self.heel[0])
        sole = (1 - along) * (self.heel[1] - rh) + along * (self.meta[1] - rm)
        return x, sole + rmid - below_sole_m

    def foot_parameters(self) -> FootParameters:
        p = foot(self.model).base_params
        stiffness = {"heel": self.k_heel, "metatarsal": self.k_meta}
        dx = {"heel": self.heel[0] - p["heel_x"], "metatarsal": self.meta[0] - p["metatarsal_x"]}
        dy = {"heel": self.heel[1] - p["heel_y"], "metatarsal": self.meta[1] - p["metatarsal_y"]}
        if self.toes:  # the toe rides on the MTP joint, which DrivenFoot moves with the metatarsal sphere
            stiffness["toe_tip"] = self.k_toe
            dx["toe_tip"], dy["toe_tip"] = self.toe[0] - p["toe_tip_x"], self.toe[1] - p["toe_tip_y"]
        if self.mids:
            stiffness["midfoot"] = self.k_mid
            dx["midfoot"], dy["midfoot"] = self.mid[0] - p["midfoot_x"], self.mid[1] - p["midfoot_y"]
        return FootParameters(stiffness, self.a, self.mu, dx, dy)

    def as_dict(self) -> dict:
        out = {"model": self.model, "k_heel_N_m3": self.k_heel, "k_meta_N_m3": self.k_meta, "damping_s_m": self.a,
               "mu": self.mu, "heel_centre_m": list(self.heel), "meta_centre_m": list(self.meta)}
        if self.toes:
            out.update({"k_toe_N_m3": self.k_toe, "k_mtp_N_m_rad": self.k_mtp, "mtp_damping_N_m_s_rad": MTP_DAMPING,
                        "toe_centre_from_mtp_m": list(self.toe)})
        if self.mids:
            out.update({"k_mid_N_m3": self.k_mid, "mid_centre_m": list(self.mid)})
        if self.restitution_ratio is not None:
            out["restitution_damping_ratio"] = self.restitution_ratio
        if self.rolling_arm is not None:
            out["rolling_arm_m"] = self.rolling_arm
        if self.lagged:
            out["plate_lag_s"] = self.lag_s
        return out


MTP_DAMPING = TOE_JOINT["damping"]  # N m s/rad, held (DrivenFoot's)


def default_toe() -> tuple[tuple, float]:
    """The model's toe sphere: its centre in the toe frame (from the MTP joint, m) and its radius."""
    p = foot("foot_toe").base_params
    return (p["toe_tip_x"], p["toe_tip_y"]), p["toe_tip_radius"]


def contact_forces(ph: Physics, states: np.ndarray, system=None) -> tuple[np.ndarray, np.ndarray]:
    """Per sample [Fx, Fy, M] (n, 3), M the moment of the contact forces about the world origin
    (so COP = M / Fy on the floor), and the sphere penetrations (n, contacts), from foot states
    (foot_rigid2: n, 6: ankle x, y, foot angle and their rates; foot_toe: n, 8, the toe angle and
    its rate after the foot angle's). With toes a fourth column: the moment of the toe sphere's
    force about the MTP joint. The C laws, with no loop over samples."""
    system = system or contact_system(ph)
    out = system.kernel.contact_outputs(states)  # (n, contacts, 8)
    c, s = np.cos(states[:, 2]), np.sin(states[:, 2])
    fx, fy, mz = out[:, :, 4], out[:, :, 5], out[:, :, 6]
    m = np.zeros(len(states))
    for i, (_, (lx, ly)) in enumerate(ph.spheres()):
        cx = states[:, 0] + c * lx - s * ly
        cy = states[:, 1] + s * lx + c * ly
        m += cx * fy[:, i] - cy * fx[:, i] + mz[:, i]
    if not ph.toes:
        return np.column_stack([fx.sum(1), fy.sum(1), m]), out[:, :, 0]
    tx, ty = ph.toe
    jx = states[:, 0] + c * ph.meta[0] - s * ph.meta[1]  # the MTP joint: at the metatarsal sphere's centre
    jy = states[:, 1] + s * ph.meta[0] + c * ph.meta[1]
    ct, st = np.cos(states[:, 2] + states[:, 3]), np.sin(states[:, 2] + states[:, 3])
    ox, oy = ct * tx - st * ty, st * tx + ct * ty  # toe sphere centre from the joint
    torque = ox * fy[:, 2] - oy * fx[:, 2] + mz[:, 2]
    m += (jx + ox) * fy[:, 2] - (jy + oy) * fx[:, 2] + mz[:, 2]
    return np.column_stack([fx.sum(1), fy.sum(1), m, torque]), out[:, :, 0]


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
    treadmill: bool = False  # a belt's velocity was removed: its error is estimated with the corrections

    @classmethod
    def from_recording(cls, rec: FootRecording) -> "StanceData":
        t = rec.time_s
        drift = rec.ground_velocity_x_m_s * (t - t[0])
        cop = None if rec.cop_x_m is None else rec.cop_x_m - drift

        def number(key, default):
            if key not in rec.meta:
                return default
            try:
                value = parse_float(rec.meta[key])
            except ValueError:
                raise RecordingError(f"{rec.name}: header '{key}' must be a number, got {rec.meta[key]!r}") from None
            if not math.isfinite(value):
                raise RecordingError(f"{rec.name}: header '{key}' must be finite, got {rec.meta[key]!r}")
            if key == "marker_noise_m" and not 0.0 < value <= 0.05:
                raise RecordingError(f"{rec.name}: header 'marker_noise_m' = {value:g} m: a marker's noise lies in "
                                     "(0, 0.05] m")
            return value

        return cls(rec.name, t, rec.ankle_x_m - drift, rec.ankle_y_m, rec.foot_angle_rad, rec.grf_x_N, rec.grf_y_N,
                   cop, rec.body_mass_kg * G, MeasurementChain.from_recording(rec),
                   number("marker_noise_m", DEFAULT_MARKER_NOISE_M), number("plate_origin_x_m", None),
                   rec.ground_velocity_x_m_s != 0.0)


@dataclass
class EIVOptions:
    knot_spacing_s: float = 0.010
    knot_phase_s: float = 0.0  # shift of the knot grid (the synthetic truths use another grid than the fit)
    force_sigma_n: tuple | None = None  # (Fx, Fy) noise levels; None: estimated from swing
    sigma_correction_m: float = 2e-3  # ridge on the corrections: skin-motion size
    sigma_correction_rad: float = 0.02
    # The belt velocity of a treadmill recording is estimated (from a marker in mid-stance, or stated
    # without its error); a wrong one makes the path in the belt's frame drift linearly, which no marker
    # sees. Its error is an unknown of each stance, with this prior; overground, the floor stands still.
    sigma_belt_m_s: float = 0.05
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
    model: str = "foot_rigid2"  # or foot_toe (EIV_MODELS)
    mtp_stiffness_grid: tuple = (0.01, 3.0, 10.0, 30.0)  # N m/rad the toe stage starts from; 0.01: the rigid foot
    toe_final_nfev: int = 200  # the toe stage's last fit runs to convergence
    # A fit stops when a step lowers the cost by less than this share of it: at the cost of two real
    # stances (about 3000) that is 0.03, far below one sigma of the cost (a change of 0.5)
    ftol: float = 1e-5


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
        # Which recorded samples of Fy, Fx and the moment the fit sees (the diagnosis's cross-validation holds some out)
        self.row_weight = np.ones((3, len(d.t)))
        self.loaded = d.fy > LOADED * d.weight_n
        if d.cop is not None:
            self.loaded &= np.isfinite(d.cop)
        self.x0 = d.plate_origin_x
        if self.x0 is None:
            self.x0 = float(np.median(d.cop[self.loaded])) if d.cop is not None and self.loaded.any() else 0.0
        self.m_rec = np.where(self.loaded, (np.nan_to_num(d.cop) if d.cop is not None else 0.0) - self.x0, 0.0) * d.fy
        self.msig = opt.cop_sigma_m * d.weight_n
        self.t_mid = 0.5 * (d.t[0] + d.t[-1])
        self.sigma_belt = opt.sigma_belt_m_s
        # foot_toe: a fourth channel, the toe angle, with no marker, held by the MTP joint's balance
        self.toes = opt.model == "foot_toe"
        self.nch = 4 if self.toes else 3
        if self.toes:
            zero = np.zeros((len(self.tf), 1))
            self.base = np.hstack([self.base[:, :3], zero, self.base[:, 3:], zero])
        self.balance_w = np.sqrt(record_rate / ch.plate_rate_hz) / TOE_BALANCE_SIGMA_NM  # per recorded sample
        self.n_unknown = HEAD + self.nch * self.K  # zero offsets (Fx, Fy), the belt velocity error, the corrections
        self.moving = np.ones(self.n_unknown, dtype=bool)  # the local unknowns a fit moves: overground, no belt
        self.moving[2] = d.treadmill

    def start(self, offsets=None) -> np.ndarray:
        """The local unknowns of the recorded path as it is: no belt error, no corrections, and zero
        offsets as read in swing (or as given)."""
        return np.concatenate([self.offset0 if offsets is None else offsets, [0.0], np.zeros(self.nch * self.K)])

    def states(self, local: np.ndarray) -> np.ndarray:
        """Foot states on the fine grid: the recorded path, the belt's drift and the corrections
        (and the toe angle, all of it estimated)."""
        s, n = self.base.copy(), self.nch
        s[:, 0] += local[2] * (self.tf - self.t_mid)
        s[:, n] += local[2]
        for j, cc in enumerate(local[HEAD:].reshape(n, self.K)):
            s[:, j] += self.B @ cc
            s[:, j + n] += self.dB @ cc
        return s

    def corrections(self, local: np.ndarray) -> np.ndarray:
        """The corrections of ankle x, y and foot angle on the fine grid (n, 3), without the belt's
        drift: that is not an error of the markers."""
        return np.column_stack([self.B @ cc for cc in local[HEAD:].reshape(self.nch, self.K)[:3]])

    def toe_angle(self, local: np.ndarray) -> np.ndarray:
        return self.B @ local[HEAD + 3 * self.K:]

    def through_plate(self, g: np.ndarray, lag_s: float | None = None) -> np.ndarray:
        """Fine-grid forces as the plate records them: filtered, at the recording's times, and (with
        a lag) the force of lag_s earlier, interpolated linearly between fine samples."""
        if not lag_s:
            def at_record(a):
                return a[self.iout]
        else:
            at = np.clip(self.iout - lag_s * self.ch.plate_rate_hz, 0, len(self.tf) - 1)
            i0 = np.minimum(np.floor(at).astype(int), len(self.tf) - 2)

            def at_record(a):  # rows of a (fine samples first) interpolated at the lagged times
                w = (at - i0).reshape((-1,) + (1,) * (a.ndim - 1))
                return a[i0] * (1 - w) + a[i0 + 1] * w
        if self.d.chain is None:
            return at_record(g)
        rows = at_record(self.plate_filter)
        return (rows @ g.reshape(len(g), -1)).reshape((len(rows),) + g.shape[1:])

    @cached_property
    def plate_filter(self) -> np.ndarray:
        """The lab's zero-lag force filter over this stance's fine grid as a matrix F: F g is
        filter_forces(g) to rounding (filtfilt, its odd padding and initial conditions included, is
        linear in g). The Jacobian's columns pass the filter at every iteration; as the rows of F at
        the recorded samples that is one matrix product, not two filter passes over every fine
        sample of which one in five is kept (1000 Hz plate, 200 Hz record). Measured under cProfile
        on one diagnosis: 34.9 s of 161 in the filter before, 14.4 s in the product after."""
        return self.ch.filter_forces(np.eye(len(self.tf)), axis=0)

    def signals(self, ph: Physics, local: np.ndarray, system=None):
        """Model signals at the recording's times (Fx, Fy with offsets, moment about the plate's
        origin), the penetrations and the states on the fine grid, and with toes the toe contact's
        moment about the MTP joint there (else None)."""
        s = self.states(local)
        g, pen = contact_forces(ph, s, system)
        torque = g[:, 3] if self.toes else None
        g[:, 2] -= self.x0 * g[:, 1]
        out = self.through_plate(g[:, :3], ph.lag_s)
        return out[:, 0] + local[0], out[:, 1] + local[1], out[:, 2], pen, s, torque

    def predict(self, ph: Physics, local: np.ndarray, system=None):
        """signals without the toe's moment."""
        return self.signals(ph, local, system)[:5]

    def toe_balance(self, ph: Physics, s: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """The MTP joint's moment balance on the fine grid (N m): the toe contact's moment about the
        joint against the spring-damper's, which is zero for a massless toe."""
        return torque - ph.k_mtp * s[:, 3] - MTP_DAMPING * s[:, 7]

    def force_residual(self, ph: Physics, local: np.ndarray, system=None) -> np.ndarray:
        fx, fy, m, _, s, torque = self.signals(ph, local, system)
        d, w = self.d, self.force_w * self.row_weight
        r = [w[0] * (fy - d.fy) / self.fsig[1]]
        if self.opt.use_friction:
            r.append(w[1] * (fx - d.fx) / self.fsig[0])
        if self.opt.use_cop and d.cop is not None:
            m_rec = self.m_rec + local[2] * (d.t - self.t_mid) * d.fy  # the belt's error moves the recorded COP too
            r.append(w[2] * np.where(self.loaded, m - m_rec, 0.0) / self.msig)
        if self.toes:
            r.append(self.balance_w * self.toe_balance(ph, s, torque))
        return np.concatenate(r)

    def recorded_cop(self, local: np.ndarray) -> np.ndarray | None:
        """The recorded COP in the belt's frame as the fit estimates it: a belt speed that was off by
        dv moved the recorded COP by the same drift as the recorded path (both were in the lab)."""
        return None if self.d.cop is None else self.d.cop + local[2] * (self.d.t - self.t_mid)

    def _ridge(self) -> np.ndarray:
        ridge = [self.opt.sigma_correction_m, self.opt.sigma_correction_m, self.opt.sigma_correction_rad]
        return np.array(ridge + ([SIGMA_TOE_RAD] if self.toes else []))

    def prior_residual(self, local: np.ndarray) -> np.ndarray:
        """The corrections against the markers and their ridge, and the belt error against its prior
        (the markers were recorded in the lab: they do not see the belt; no marker sees the toes)."""
        cc = local[HEAD:].reshape(self.nch, self.K)
        r = [self.prior_w * self.prior_mask * (self.P @ cc[j] + self.p0[:, j]) / self.prior_sigma[j] for j in range(3)]
        ridge = self._ridge()
        belt = [[local[2] / self.sigma_belt]] if self.d.treadmill else []  # overground: no belt, no row
        return np.concatenate(r + [cc[j] / ridge[j] for j in range(self.nch)] + belt)

    def prior_jacobian(self) -> np.ndarray:
        k, n, nch = self.K, len(self.d.t), self.nch
        jac = np.zeros((3 * n + nch * k + int(self.d.treadmill), self.n_unknown))
        if self.d.treadmill:
            jac[-1, 2] = 1.0 / self.sigma_belt
        ridge = self._ridge()
        for j in range(nch):
            cols = slice(HEAD + j * k, HEAD + (j + 1) * k)
            if j < 3:
                jac[j * n:(j + 1) * n, cols] = (self.prior_w * self.prior_mask / self.prior_sigma[j])[:, None] * self.P
            jac[3 * n + j * k: 3 * n + (j + 1) * k, cols] = np.eye(k) / ridge[j]
        return jac

    def force_jacobian(self, ph: Physics, local: np.ndarray, system) -> np.ndarray:
        """d(force residual)/d(offsets, belt, corrections), by the per-sample chain rule: the forces
        at a sample depend on the state there, so 2 nch perturbed evaluations give every column."""
        s, nch = self.states(local), self.nch
        g0, _ = contact_forces(ph, s, system)
        steps = np.concatenate([POSITION_STEPS[:nch], RATE_STEPS[:nch]])
        dg = []
        for k in range(2 * nch):
            sp = s.copy()
            sp[:, k] += steps[k]
            dk = (contact_forces(ph, sp, system)[0] - g0) / steps[k]
            dk[:, 2] -= self.x0 * dk[:, 1]
            dg.append(dk)
        if self.toes:  # the spring-damper's own share of the balance
            dg[3][:, 3] -= ph.k_mtp
            dg[7][:, 3] -= MTP_DAMPING
        drift = dg[0] * (self.tf - self.t_mid)[:, None] + dg[nch]  # the belt error's column, fine grid
        fine = [drift[:, :, None]]
        for j in range(nch):  # position column j, rate column j + nch of the state
            fine.append(dg[j][:, :, None] * self.B[:, None, :] + dg[j + nch][:, :, None] * self.dB[:, None, :])
        fine = np.concatenate(fine, axis=2)  # (fine samples, outputs, 1 + nch K)
        jc = self.through_plate(fine[:, :3, :], ph.lag_s)
        n, w = len(self.d.t), self.force_w * self.row_weight
        rows = [w[0][:, None] * jc[:, 1, :] / self.fsig[1]]
        off = [np.column_stack([np.zeros(n), w[0] / self.fsig[1]])]
        if self.opt.use_friction:
            rows.append(w[1][:, None] * jc[:, 0, :] / self.fsig[0])
            off.append(np.column_stack([w[1] / self.fsig[0], np.zeros(n)]))
        if self.opt.use_cop and self.d.cop is not None:
            block = (w[2] * self.loaded)[:, None] * jc[:, 2, :] / self.msig
            block[:, 0] -= w[2] * self.loaded * (self.d.t - self.t_mid) * self.d.fy / self.msig  # the recorded COP's drift
            rows.append(block)
            off.append(np.zeros((n, 2)))
        if self.toes:
            rows.append(self.balance_w * fine[:, 3, :])
            off.append(np.zeros((len(self.tf), 2)))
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
    converged: bool = False  # the solver stopped on a tolerance, not on its evaluation limit
    jac: np.ndarray | None = field(default=None, repr=False)  # at the solution: free physics, then the locals
    free: tuple = ()  # the names of the free physics, the Jacobian's first columns

    def standard_errors(self) -> dict:
        """Each free physics number's standard error (vector units: logs for stiffness) in noise
        units, the stances' corrections free with it: sqrt of the diagonal of (J^T J)^-1. Multiply
        by the residual's standard deviation (in noise units) for the error at that residual."""
        if self.jac is None or not self.free:
            return {}
        # columns scaled to unit norm first: positions in metres against a stiff contact make the raw
        # information matrix so ill-conditioned that a pseudo-inverse drops the weak directions, which
        # are the ones that matter here (measured: a damping ratio's error 3000x too small)
        scale = np.linalg.norm(self.jac, axis=0)
        scale[scale == 0] = 1.0
        js = self.jac / scale
        cov = np.linalg.pinv(js.T @ js, rcond=1e-12, hermitian=True)
        var = np.diag(cov)[:len(self.free)] / scale[:len(self.free)] ** 2
        return {n: float(np.sqrt(max(c, 0.0))) for n, c in zip(self.free, var)}


def local_fit(models: list[StanceModel], opt: EIVOptions, start: Physics, locals0: list | None = None) -> LocalFit:
    """One bounded least-squares fit of the free physics and every stance's offsets and corrections."""
    names, (lo, hi), steps = start.names, start.bounds(), start.steps()
    free = [i for i, n in enumerate(names) if n not in opt.fixed]
    v0 = np.clip(start.vector(), lo + 1e-9, hi - 1e-9)
    if locals0 is None:
        locals0 = [m.start() for m in models]
    z0 = np.concatenate([v0[free], *(loc[m.moving] for m, loc in zip(models, locals0))])
    nf = len(free)
    unbounded = np.full(len(z0) - nf, np.inf)
    lower, upper = np.concatenate([lo[free], -unbounded]), np.concatenate([hi[free], unbounded])
    for m in models:  # the models' residuals follow the options of this fit
        m.opt = opt
    prior_jacs = [m.prior_jacobian() for m in models]

    def split(z):
        v = v0.copy()
        v[free] = z[:nf]
        out, i = [], nf
        for m, loc0 in zip(models, locals0):
            loc = loc0.copy()
            n = int(m.moving.sum())
            loc[m.moving] = z[i:i + n]
            out.append(loc)
            i += n
        return start.with_vector(v), v, out

    def fun(z):
        ph, _, locs = split(z)
        system = contact_system(ph)
        return np.concatenate([np.concatenate([m.force_residual(ph, loc, system), m.prior_residual(loc)])
                               for m, loc in zip(models, locs)])

    def jac(z):
        ph, v, locs = split(z)
        system = contact_system(ph)
        base = [m.force_residual(ph, loc, system) for m, loc in zip(models, locs)]
        physics_cols = []
        for k in free:
            vp = v.copy()
            vp[k] += steps[k]
            php = start.with_vector(vp)
            sp = contact_system(php)
            physics_cols.append([(m.force_residual(php, loc, sp) - b) / steps[k]
                                 for m, loc, b in zip(models, locs, base)])
        nrows = [len(b) + pj.shape[0] for b, pj in zip(base, prior_jacs)]
        out = np.zeros((sum(nrows), len(z)))
        r0, c0 = 0, nf
        for i, (m, loc, b, pj) in enumerate(zip(models, locs, base, prior_jacs)):
            nfr = len(b)
            for kk in range(nf):
                out[r0:r0 + nfr, kk] = physics_cols[kk][i]
            n = int(m.moving.sum())
            out[r0:r0 + nfr, c0:c0 + n] = m.force_jacobian(ph, loc, system)[:, m.moving]
            out[r0 + nfr:r0 + nrows[i], c0:c0 + n] = pj[:, m.moving]
            r0 += nrows[i]
            c0 += n
        return out

    def finite(f):
        # A trial step can push a sphere metres into the floor; a non-finite residual or Jacobian
        # would end the fit in LAPACK, so it becomes a large finite one the step control refuses.
        return lambda z: np.nan_to_num(f(z), nan=1e6, posinf=1e6, neginf=-1e6)

    try:
        sol = least_squares(finite(fun), z0, jac=finite(jac), bounds=(lower, upper), method="trf", x_scale="jac",
                            max_nfev=opt.max_nfev, ftol=opt.ftol)
    except np.linalg.LinAlgError:
        # the dense SVD of a badly scaled step failed to converge: the iterative solver has no SVD
        sol = least_squares(finite(fun), z0, jac=finite(jac), bounds=(lower, upper), method="trf", x_scale="jac",
                            max_nfev=opt.max_nfev, ftol=opt.ftol, tr_solver="lsmr")
    ph, v, locs = split(sol.x)
    at = near_bounds(ph, [names[k] for k in free])
    return LocalFit(ph, locs, models, float(sol.cost), int(sol.nfev), at, str(sol.message), bool(sol.status > 0),
                    sol.jac if isinstance(sol.jac, np.ndarray) else None, tuple(names[k] for k in free))


def near_bounds(ph: Physics, names) -> list[str]:
    """Those of `names` whose value lies within a thousandth of its range of a bound: what a fit
    reports as at a bound (a SYNTHETIC truth can sit there too)."""
    (lo, hi), v = ph.bounds(), ph.vector()
    return [n for k, n in enumerate(ph.names) if n in names and min(v[k] - lo[k], hi[k] - v[k]) < 1e-3 * (hi[k] - lo[k])]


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
    s = m.states(local)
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
    local[HEAD:HEAD + k] += np.linalg.solve(lhs, a.T @ (v_star - current)[contact])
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
    cost: float = float("nan")  # half the sum of squared scaled residuals at the solution
    rigid: "EIVResult | None" = field(default=None, repr=False)  # foot_toe: the rigid foot's fit it started from
    converged: bool = False  # the last fit stopped on a tolerance, not on its evaluation limit

    def parameters(self) -> FootParameters:
        return self.physics.foot_parameters()


def staged_fit(models: list[StanceModel], start: Physics, opt: EIVOptions, hold_physics: bool = False,
               locals0: list | None = None) -> LocalFit:
    """Stage 1: vertical force and COP, mu held; then slip_init; stage 2: everything.
    hold_physics: only offsets and corrections move (held-out stances)."""
    fixed = start.names if hold_physics else opt.fixed
    locals0 = locals0 or [m.start() for m in models]
    if start.toes:  # the toe angle starts from the toe's own motion
        locals0 = [toe_init(m, start, loc) for m, loc in zip(models, locals0)]
    o1 = replace(opt, use_friction=False, fixed=tuple(set(fixed) | {"mu"}), max_nfev=opt.stage_nfev[0])
    first = local_fit(models, o1, start, locals0)
    unfriction(first, locals0)
    if not opt.use_friction:
        return first
    return friction_stage(models, first, replace(opt, fixed=tuple(fixed), max_nfev=opt.stage_nfev[1]))


def unfriction(fit: LocalFit, before: list) -> None:
    """After a fit without friction rows: the Fx offset and the belt error put back where they were
    (nothing held them: the solver drifts them along their null space; measured, a belt error of
    0.2 m/s, and a predicted friction of 36 BW from a drifted offset)."""
    for loc, loc0 in zip(fit.locals, before):
        loc[0], loc[2] = loc0[0], loc0[2]


def friction_stage(models: list[StanceModel], first: LocalFit, opt: EIVOptions) -> LocalFit:
    """After a fit of the vertical force and COP alone (unfriction done): the x corrections set by
    slip_init, then the fit of everything."""
    locs = [slip_init(m, first.physics, loc) for m, loc in zip(models, first.locals)]
    second = local_fit(models, opt, first.physics, locs)
    second.nfev += first.nfev
    return second


def sliding_time(m: StanceModel, ph: Physics, local: np.ndarray) -> float:
    """Seconds of the stance in which a loaded sphere slides faster than v_d (Coulomb's dynamic
    regime): only there does the force ratio equal mu rather than bound it."""
    s = m.states(local)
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
        trial = local_fit(models, held, res.physics.with_vector(v), [loc.copy() for loc in res.locals])
        rises.append(trial.cost - res.cost)
    return rises


def stance_report(m: StanceModel, ph: Physics, local: np.ndarray) -> dict:
    """Errors of one stance against its recording, and the size of its corrections."""
    fx, fy, mom, pen, s, torque = m.signals(ph, local)
    d, w = m.d, m.d.weight_n
    with np.errstate(invalid="ignore", divide="ignore"):
        cop = m.x0 + mom / fy
    recorded = m.recorded_cop(local)
    correction = m.corrections(local)
    loaded_fine = np.interp(m.tf, d.t, d.fy) > LOADED * w
    row = {"stance": d.name,
           "normal_rmse_pct_bw": 100 * float(np.sqrt(np.mean((fy - d.fy) ** 2))) / w,
           "friction_rmse_pct_bw": 100 * float(np.sqrt(np.mean((fx - d.fx) ** 2))) / w,
           "cop_rmse_cm": (100 * float(np.sqrt(np.mean((cop - recorded)[m.loaded] ** 2)))
                           if recorded is not None and m.loaded.any() else float("nan")),
           "correction_rms_mm": 1e3 * float(np.sqrt(np.mean(correction[loaded_fine, :2] ** 2))),
           "correction_angle_rms_deg": float(np.degrees(np.sqrt(np.mean(correction[loaded_fine, 2] ** 2)))),
           "peak_heel_compression_mm": 1e3 * float(pen[:, 0].max()),
           "peak_meta_compression_mm": 1e3 * float(pen[:, ph.contact_index("metatarsal")].max()),
           "force_noise_pct_bw": [100 * float(v) / w for v in m.fsig],
           "offsets_N": [float(local[0]), float(local[1])],
           "belt_velocity_error_m_s": float(local[2]) if d.treadmill else None,
           "chain": "stated" if d.chain is not None else "unknown (white prior)",
           "by_phase": phase_errors(d, fx, fy, cop, recorded, m.loaded)}
    if ph.mids:
        row["peak_mid_compression_mm"] = 1e3 * float(pen[:, ph.contact_index("midfoot")].max())
    if m.toes:
        theta = m.toe_angle(local)
        toe_fy = contact_system(ph).kernel.contact_outputs(s)[:, 2, 5]
        row.update({"peak_toe_compression_mm": 1e3 * float(pen[:, 2].max()),
                    "toe_angle_range_deg": [float(np.degrees(theta.min())), float(np.degrees(theta.max()))],
                    "peak_toe_load_pct_bw": 100 * float(toe_fy.max()) / w,
                    "toe_balance_rms_N_m": float(np.sqrt(np.mean(m.toe_balance(ph, s, torque) ** 2)))})
    return row


STANCE_PHASES = (("loading", 0.0, 0.2), ("mid-stance", 0.2, 0.6), ("push-off", 0.6, 1.0))  # shares of loaded time


def phase_errors(d: StanceData, fx, fy, cop, recorded_cop, loaded) -> dict:
    """Where in the stance the model misses: force RMSE (% BW) and COP RMSE and mean error (cm,
    model minus recording) per phase of the loaded stance (STANCE_PHASES)."""
    idx = np.flatnonzero(loaded)
    out = {}
    if len(idx) < 3:
        return out
    share = (d.t[idx] - d.t[idx[0]]) / max(d.t[idx[-1]] - d.t[idx[0]], 1e-9)
    for name, a, b in STANCE_PHASES:
        sel = idx[(share >= a) & (share <= b)]
        if len(sel) == 0:
            continue
        row = {"normal_rmse_pct_bw": 100 * float(np.sqrt(np.mean((fy - d.fy)[sel] ** 2))) / d.weight_n,
               "friction_rmse_pct_bw": 100 * float(np.sqrt(np.mean((fx - d.fx)[sel] ** 2))) / d.weight_n}
        if recorded_cop is not None:
            err = (cop - recorded_cop)[sel]
            row.update({"cop_rmse_cm": 100 * float(np.sqrt(np.mean(err ** 2))), "cop_mean_error_cm": 100 * float(np.mean(err))})
        out[name] = row
    return out


def fit_stances(recordings: list[FootRecording], opt: EIVOptions | None = None, start: Physics | None = None,
                progress=None, polish: bool = True) -> EIVResult:
    """The errors-in-variables fit of one subject's stances (physics shared, corrections per stance):
    data_guess, global_stage, staged_fit, then (polish) polished. `start` skips the first two.

    Without the polish the staged fit mostly stops on its evaluation limit (measured on a
    SYNTHETIC null stance, csu1 seed 0: at cost 134, above the 110 of the true physics with its
    corrections refitted; polished, converged at 107, and 106 when started from the truth itself).
    polish=False leaves it to the caller (the diagnosis polishes its base itself)."""
    opt = opt or EIVOptions()
    say = progress or (lambda message: None)
    t0 = time.perf_counter()
    stances = [StanceData.from_recording(r) for r in recordings]
    guess, rigid = None, None
    if opt.model == "foot_toe":
        if start is not None and not start.toes:
            raise ValueError("a foot_toe fit starts from foot_toe physics (or from none: the rigid foot's fit)")
        if start is None:
            # the toe stage starts from the rigid foot's staged fit and runs to convergence itself
            rigid = fit_stances(recordings, replace(opt, model="foot_rigid2"), progress=progress, polish=False)
            guess = rigid.guess
        models = [StanceModel(d, opt) for d in stances]
        res = toe_stage(models, rigid, opt, say) if start is None else staged_fit(models, start, opt)
    else:
        if start is None:
            guess, _ = data_guess(stances, damping=opt.damping_s_m)
            say(f"start from the data: heel at {1e3 * guess.heel[0]:.0f}, {1e3 * guess.heel[1]:.0f} mm, metatarsal at "
                f"{1e3 * guess.meta[0]:.0f}, {1e3 * guess.meta[1]:.0f} mm in the foot frame; global stage ...")
            start, _ = global_stage(stances, guess, opt)
        models = [StanceModel(d, opt) for d in stances]
        say("staged local fit ...")
        res = staged_fit(models, start, opt)
        if polish:
            say("polishing to convergence ...")
            done = polished(models, res, opt)
            if done.cost < res.cost:  # else the staged fit itself won, with its own record
                done.nfev += res.nfev
                res = done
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
                     time.perf_counter() - t0, res.nfev, res.message, mu_profile, res.cost, rigid, res.converged)


def total_cost(models: list[StanceModel], ph: Physics, locals_: list) -> float:
    """Half the sum of the squared scaled residuals (force, balance, prior) of these stances."""
    system = contact_system(ph)
    return 0.5 * float(sum(np.sum(m.force_residual(ph, loc, system) ** 2) + np.sum(m.prior_residual(loc) ** 2)
                           for m, loc in zip(models, locals_)))


POLISH_NFEV = 300  # polished(): the last refinement runs to convergence
POLISH_MU_RESTARTS = (0.9,)  # and the friction stage starts again from these friction coefficients


def polished(models: list, fit: EIVResult, opt: EIVOptions) -> LocalFit:
    """A fit as well as we can make it: run on to convergence, and its friction stage
    started again from a high friction coefficient (a stance that sticks only bounds mu from
    below, and a fit whose friction stage began below the stance's force ratio stays in a valley
    where the foot slides; measured on a null case: cost 246 -> 63 from mu = 0.9)."""
    runs = [LocalFit(fit.physics, fit.locals, models, fit.cost),
            local_fit(models, replace(opt, max_nfev=POLISH_NFEV), fit.physics, [loc.copy() for loc in fit.locals])]
    for mu in POLISH_MU_RESTARTS:
        if mu > fit.physics.mu:
            start = LocalFit(replace(fit.physics, mu=mu), [loc.copy() for loc in fit.locals], models, 0.0)
            runs.append(friction_stage(models, start, replace(opt, max_nfev=opt.stage_nfev[1])))
    return min(runs, key=lambda r: r.cost)


def toe_init(m: StanceModel, ph: Physics, local: np.ndarray) -> np.ndarray:
    """The toe angle's coefficients set from the toe's own motion: the MTP row of the model's
    equations integrated in C along the stance with the hindfoot's path prescribed (gs_driven, as
    DrivenFoot moves its toes), from rest, then fitted by the spline basis. The toe's motion is a
    stiff first-order law (its inertia is tiny): a balance solved sample by sample ignores the
    damper and starts the fit far off (measured: ten times the rigid foot's cost)."""
    local = local.copy()
    full = toe_motion(ph, m.tf, m.states(local), m.d.name)
    k = m.K
    local[HEAD + 3 * k:] = np.linalg.solve(m.B.T @ m.B + 1e-9 * np.eye(k), m.B.T @ full[:, 3])
    return local


def toe_motion(ph: Physics, t: np.ndarray, states: np.ndarray, name: str = "stance") -> np.ndarray:
    """foot_toe states (n, 8) on the grid t: the hindfoot's columns of `states` prescribed, the toe
    angle and rate integrated in C from rest (gs_driven)."""
    system = contact_system(ph)
    s = states if states.shape[1] == 8 else np.column_stack([states[:, :3], np.zeros(len(t)), states[:, 3:6],
                                                             np.zeros(len(t))])
    a = np.gradient(s[:, 4:8], t, axis=0)
    full, stats, _ = system.kernel.integrate_driven([3], t, s[:, :4], s[:, 4:8], a, np.zeros(2 + system.kernel.nz),
                                                    t, rtol=1e-6, atol=1e-8)
    if stats["status"] != 0:
        raise RuntimeError(f"{name}: the toe did not integrate: {stats['message']}")
    return full[:, :8]


def toe_stage(models: list[StanceModel], rigid: "EIVResult", opt: EIVOptions, say) -> LocalFit:
    """foot_toe from the rigid foot's fit, from two kinds of start, the lower final cost wins:
    (a) the rigid foot itself: its physics and corrections, the softest toe (it carries under a
        newton) on the softest MTP joint of the grid, the toe angle from the toe's own motion
        (toe_init), then the fit of everything: it descends from the rigid foot's cost, so foot_toe
        fits at least as well as the foot it contains;
    (b) each stiffer MTP joint of the grid, a toe as stiff as the metatarsal sphere, a short fit
        of the vertical force and COP (a loaded toe needs the hindfoot to rise: from the rigid
        corrections alone it presses too hard); the best of them goes through friction_stage.
    The winner is refined until it converges (opt.toe_final_nfev). The rigid foot's physics stay
    as fitted and only the toe's and the corrections move: freed, a single stance's fit moved the
    heel sphere 5 cm for a small gain, and the held-out stance of the other foot missed by 33 % BW
    at heel strike (opensim-gait2354-subject01-walk). (The diagnosis's toe entry, which frees the
    hindfoot, has its own starts: gaitsim.diagnose.catalog.)"""
    opt = replace(opt, fixed=tuple(set(opt.fixed) | set(PHYSICS_NAMES)))
    softest, *stiffer = opt.mtp_stiffness_grid
    ph = rigid.physics.with_toes(float(np.exp(TOE_LOWER[0])), softest)  # a toe that carries under a newton
    locs = [toe_init(m, ph, np.concatenate([loc, np.zeros(m.K)])) for m, loc in zip(models, rigid.locals)]
    say(f"toe stage (a): from the rigid foot, a toe that carries nothing on a {softest:g} N m/rad joint, cost "
        f"{total_cost(models, ph, locs):.1f} (rigid foot: {rigid.cost:.1f}) ...")
    finals = [("rigid foot", local_fit(models, replace(opt, max_nfev=opt.stage_nfev[1]), ph, locs))]
    short = replace(opt, use_friction=False, fixed=tuple(set(opt.fixed) | {"mu"}), max_nfev=opt.global_nfev)
    tried = []
    for k_mtp in stiffer:
        ph = rigid.physics.with_toes(rigid.physics.k_meta, k_mtp)
        locs = [toe_init(m, ph, np.concatenate([loc, np.zeros(m.K)])) for m, loc in zip(models, rigid.locals)]
        res = local_fit(models, short, ph, locs)
        unfriction(res, locs)
        tried.append((k_mtp, res))
    if tried:
        k_mtp, best = min(tried, key=lambda row: row[1].cost)
        say(f"toe stage (b): the loaded toe from {k_mtp:g} N m/rad goes on ...")
        finals.append((f"a loaded toe ({k_mtp:g} N m/rad)",
                       friction_stage(models, best, replace(opt, max_nfev=opt.stage_nfev[1]))))
    for name, res in finals:
        say(f"toe stage: from {name}: cost {res.cost:.1f}, MTP stiffness {res.physics.k_mtp:.3g} N m/rad")
    name, win = min(finals, key=lambda row: row[1].cost)
    final = local_fit(models, replace(opt, max_nfev=opt.toe_final_nfev), win.physics, win.locals)
    final.nfev += sum(res.nfev for _, res in finals) + sum(res.nfev for _, res in tried)
    return final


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
                                                      (m.recorded_cop(loc), cop, "COP x, ground frame (m)"))):
            if measured is None:
                continue
            axes[i, j].plot(t, measured, "k", label="recorded")
            axes[i, j].plot(t, model, "r--", label="fitted")
            axes[i, j].set_ylabel(label)
        correction = m.corrections(loc)
        tf = m.tf - m.tf[0]
        axes[3, j].plot(tf, 1e3 * correction[:, 0], label="ankle x (mm)")
        axes[3, j].plot(tf, 1e3 * correction[:, 1], label="ankle y (mm)")
        axes[3, j].plot(tf, np.degrees(correction[:, 2]), label="foot angle (deg)")
        axes[3, j].set_ylabel("kinematic correction")
        axes[3, j].set_xlabel("time (s)")
        axes[0, j].set_title(rec.name, fontsize=9)
    axes[0, 0].legend(fontsize=8)
    axes[3, 0].legend(fontsize=8)
    fig.suptitle(f"{res.physics.model}, kinematics estimated with the physics", fontsize=10)
    save(fig, path)


def rms_over_stances(rows: list[dict], key: str) -> float:
    """The root mean square of one stance_report figure over stances."""
    return float(np.sqrt(np.mean([r[key] ** 2 for r in rows])))


def pooled_by_phase(rows: list[dict]) -> dict:
    """The RMS over stances of each phase's errors (stance_report's by_phase)."""
    out = {}
    for name, _, _ in STANCE_PHASES:
        parts = [r["by_phase"][name] for r in rows if name in r["by_phase"]]
        out[name] = {key: rms_over_stances(parts, key) for key in ("normal_rmse_pct_bw", "cop_rmse_cm")
                     if parts and all(key in p for p in parts)}
    return out


def refit_corrections(recording: FootRecording, physics: Physics, opt: EIVOptions | None = None,
                      signals: str = "all") -> tuple[dict, StanceModel, np.ndarray]:
    """A held-out stance: the physics carried over, only its offsets and corrections re-estimated
    under their prior. signals = "vertical" fits them to the vertical force alone, so that friction
    and COP are predictions. Returns its stance_report (errors against all signals)."""
    opt = opt or EIVOptions()
    fitted = replace(opt, use_friction=signals == "all", use_cop=signals == "all", model=physics.model)
    m = StanceModel(StanceData.from_recording(recording), fitted)
    res = staged_fit([m], physics, fitted, hold_physics=True)
    if physics.toes:
        # Also from the rigid foot's refit (the same hindfoot without the toe), as the toe's own fit
        # starts: measured, a toe carrying under 1 % BW otherwise ended in another valley of the
        # corrections, 0.9-5 % BW worse than the rigid foot on the same held-out stance.
        rigid = replace(physics, k_toe=None, k_mtp=None, toe=None)
        mr = StanceModel(m.d, replace(fitted, model="foot_rigid2"))
        base = staged_fit([mr], rigid, replace(fitted, model="foot_rigid2"), hold_physics=True)
        start = toe_init(m, physics, np.concatenate([base.locals[0], np.zeros(m.K)]))
        hold = replace(fitted, fixed=physics.names, max_nfev=fitted.stage_nfev[1])
        nested = local_fit([m], hold, physics, [start])
        if not hold.use_friction:
            unfriction(nested, [start])
        res = min((res, nested), key=lambda r: r.cost)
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
            "heldout_by_phase": pooled_by_phase(rows_a),
            "params_at_bounds": sorted(at_bounds), "folds": len(stances), "per_fold": folds}
