"""Multi-step walking: the gait model on its own contact forces, its joints tracking Fourier
trajectories at a phase variable, balance on the phase rate, speed on the lean (gaitsim_walk.h).

One call integrates the whole walk in C; heel strikes, toe-offs and falls are integrator events
(falls stop it). Settings live in data/walk.toml; a user file overrides any of its fields.
"""
from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import _sim
from ..core.contact import ContactSystem, load_settings
from ..core.model import load_model
from ..core.tomlfiles import finite_number, overlay, read_toml
from .steps import GaitEvents, StepRules, add_clearances, classify, contacts, is_clean
from .trajectories import FAST_FILE, JOINTS, SLOW_FILE, START_FILE, Trajectories, load_trajectories

DEFAULTS_FILE = Path(__file__).resolve().parent.parent / "data" / "walk.toml"
SIDES = ("r", "l")


MAX_DT_OUT_S = 0.05


class WalkSettingsError(ValueError):
    """A walk settings file or value is malformed; the message names the file and the field."""


def _non_negative_number(x) -> bool:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(float(x)) and x >= 0
    except OverflowError:  # an int beyond any float
        return False


def _check(settings: dict, where: str) -> None:
    def num(table, key, positive=False, nonneg=False):
        finite_number(settings[table][key], where, f"{table}.{key}", WalkSettingsError, positive, nonneg)

    for key in ("kp", "kd", "tau_max"):
        v = settings["joints"][key]
        if not (isinstance(v, list) and len(v) == 3 and all(_non_negative_number(x) for x in v)):
            raise WalkSettingsError(f"{where}: field 'joints.{key}' must be 3 non-negative numbers "
                                    f"(hip, knee, ankle), got {v!r}")
    for key in ("gain", "rate_gain"):
        num("balance", key)
    for key in ("rate_min", "rate_max"):
        num("balance", key, positive=True)
    if settings["balance"]["rate_min"] > settings["balance"]["rate_max"]:
        raise WalkSettingsError(f"{where}: field 'balance.rate_min' exceeds 'balance.rate_max'")
    for key in ("speed_target", "pitch_set0", "gain", "pitch_set_min", "pitch_set_max"):
        num("velocity", key)
    num("velocity", "tau", positive=True)
    num("velocity", "integral_gain")
    if settings["velocity"]["pitch_set_min"] > settings["velocity"]["pitch_set_max"]:
        raise WalkSettingsError(f"{where}: field 'velocity.pitch_set_min' exceeds 'velocity.pitch_set_max'")
    for key in ("kp", "kd"):
        num("trunk", key, nonneg=True)
    num("placement", "gain")
    num("phase_reset", "rate", nonneg=True)
    num("speed_scaling", "stride_exponent", nonneg=True)
    num("speed_scaling", "pitch_per_speed")
    num("phase_reset", "window", nonneg=True)
    if not settings["phase_reset"]["window"] < 1:
        raise WalkSettingsError(f"{where}: field 'phase_reset.window' must be a phase below 1")
    num("trunk", "swing_world", nonneg=True)
    st = settings["standing"]
    if not (isinstance(st["posture"], list) and len(st["posture"]) == 3
            and all(not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) for v in st["posture"])):
        raise WalkSettingsError(f"{where}: field 'standing.posture' must be 3 angles in rad (hip, knee, ankle), "
                                f"got {st['posture']!r}")
    num("standing", "lean")
    num("standing", "ramp_s", positive=True)
    for key in ("quiet_s", "com_gain", "speed_gain"):
        num("standing", key, nonneg=True)
    num("standing", "start_lean")
    num("standing", "ramp_rate_floor", nonneg=True)
    if not st["ramp_rate_floor"] <= 1:
        raise WalkSettingsError(f"{where}: field 'standing.ramp_rate_floor' must be 0 to 1 (a share of the phase rate)")
    num("standing", "start_phase", nonneg=True)
    if not st["start_phase"] < 1:
        raise WalkSettingsError(f"{where}: field 'standing.start_phase' must be a phase below 1 (cycles)")
    for key in ("start_gait_hold", "start_gait_fade"):
        num("standing", key, nonneg=True)
    if not st["start_gait_fade"] > st["start_gait_hold"]:
        raise WalkSettingsError(f"{where}: field 'standing.start_gait_fade' must be a phase after "
                                f"'standing.start_gait_hold' (cycles)")
    for key in ("ramp_s", "rest_speed_m_s", "duration_s"):
        num("stopping", key, positive=True)
    num("fall", "hip_min", positive=True)
    num("fall", "pitch_limit", positive=True)
    if not isinstance(settings["fall"]["watch"], list):
        raise WalkSettingsError(f"{where}: field 'fall.watch' must be a list of model point names")
    num("initial", "speed")
    num("initial", "penetration", nonneg=True)
    num("initial", "trunk_pitch_rate")
    for key in ("rtol", "atol"):
        num("integration", key, positive=True)
    for key in ("h_max", "max_wall_s"):
        num("integration", key, nonneg=True)
    num("integration", "jacobian_max_age", positive=True)
    if settings["integration"]["jacobian"] not in ("analytic", "differences"):
        raise WalkSettingsError(f"{where}: field 'integration.jacobian' must be \"analytic\" or \"differences\", "
                                f"got {settings['integration']['jacobian']!r}")
    num("integration", "h_event", nonneg=True)
    for key in ("body_mass_kg", "height_m"):
        num("subject", key, positive=True)
    for key in ("min_swing_s", "min_stance_s", "min_clearance_m", "max_flight_s"):
        num("steps", key, nonneg=True)
    st = settings["steps"]["step_time_s"]
    if not (isinstance(st, list) and len(st) == 2 and all(_non_negative_number(v) for v in st) and st[0] < st[1]):
        raise WalkSettingsError(f"{where}: field 'steps.step_time_s' must be [shortest, longest] seconds, "
                                f"0 <= shortest < longest, got {st!r}")
    if settings["contact"]["normal"] not in ("impact", "volumetric"):
        raise WalkSettingsError(f"{where}: field 'contact.normal' must be 'impact' or 'volumetric'")
    if settings["contact"]["friction"] not in ("none", "coulomb", "bristle"):
        raise WalkSettingsError(f"{where}: field 'contact.friction' must be 'none', 'coulomb' or 'bristle'")


def load_walk_settings(path: str | Path | None = None, overrides: dict | None = None) -> dict:
    """The defaults, updated with a user file's tables and then `overrides` ({table: {field: v}})."""
    settings = tomllib.loads(DEFAULTS_FILE.read_text())
    where = str(DEFAULTS_FILE)
    if path is not None:
        where = str(path)
        overlay(settings, read_toml(path, WalkSettingsError, "walk settings"), where, WalkSettingsError)
    if overrides:
        overlay(settings, overrides, where, WalkSettingsError)
    _check(settings, where)
    return settings


@dataclass
class WalkResult:
    time_s: np.ndarray
    states: np.ndarray              # (n, ny): model state, bristle deflections, phase, speed estimate
    state_names: tuple
    torques_Nm: np.ndarray          # (n, 6): hip, knee, ankle right, then left
    phase_rate: np.ndarray          # cycles/s
    pitch_set: np.ndarray           # rad forward
    grf: dict                       # per side: fx, fy (N), cop_x (m)
    compression_mm: dict            # per contact sphere (n,)
    gait: GaitEvents                # steps (alternating heel strikes), toe-offs and faults (steps.py)
    fell: bool
    fall_reason: str
    stats: dict
    body_mass_kg: float
    steps_requested: int | None = None  # None: a walk of a set duration
    wall_s: float = 0.0
    notes: list = field(default_factory=list)
    push: object = None             # the Push applied, if any
    from_standing: bool = False     # started from quiet standing
    start_s: float = 0.0            # when the walk began (from standing: the end of the quiet standing)
    stop: dict | None = None        # simulate(stop=True): the stop after the last step (stopping.StopResult.summary)

    @property
    def heel_strikes(self) -> list:
        """The steps: (time, side) of alternating heel strikes (scuffs, bounces, stutters not among them)."""
        return self.gait.steps

    @property
    def toe_offs(self) -> list:
        return self.gait.toe_offs

    @property
    def steps(self) -> int:
        return len(self.gait.steps)

    @property
    def clean(self) -> bool:
        """No fall, the steps asked for, and no scuff, bounce, stutter, off-rhythm step or shuffle."""
        return is_clean(self.gait, self.fell, self.steps_requested)[0]

    def not_clean_because(self) -> list[str]:
        return is_clean(self.gait, self.fell, self.steps_requested)[1]

    def rows_mapped(self, f, *others: "WalkResult") -> dict:
        """Every row-wise field (time, states, torques, phase rate, set lean, ground reactions,
        compressions) as f(this walk's array, the other walks' arrays...): the fields to replace."""
        out = {k: f(getattr(self, k), *(getattr(o, k) for o in others))
               for k in ("time_s", "states", "torques_Nm", "phase_rate", "pitch_set")}
        out["grf"] = {side: {k: f(v, *(o.grf[side][k] for o in others)) for k, v in g.items()}
                      for side, g in self.grf.items()}
        out["compression_mm"] = {k: f(v, *(o.compression_mm[k] for o in others)) for k, v in self.compression_mm.items()}
        return out

    def walking_part(self) -> "WalkResult":
        """The walk without its stop's rows (itself when it has no stop): what the walk's own figures
        (speed, cost of transport, peaks, strides) are taken over."""
        if self.stop is None:
            return self
        n = self._walking_rows()
        return replace(self, **self.rows_mapped(lambda v: v[:n]), stop=None)

    def _walking_rows(self) -> int:
        """Rows of the walk itself: a stop's rows after the last heel strike are not walking."""
        if self.stop is None:
            return len(self.time_s)
        return int(np.searchsorted(self.time_s, self.stop["t_start_s"], side="right"))

    def distance_m(self) -> float:
        """The hip's travel while walking (a stop's own is stop["distance_m"])."""
        n = self._walking_rows()
        return float(self.states[n - 1, 0] - self.states[0, 0])

    def speed_m_s(self) -> float:
        n = self._walking_rows()
        d = self.time_s[n - 1] - self.time_s[0]
        return self.distance_m() / d if d > 0 else float("nan")


@dataclass(frozen=True)
class Push:
    """A push on the trunk (the HAT's centre of mass): a half-sine force pulse starting at onset_s,
    lasting duration_s, carrying impulse_Ns (N s) horizontally: > 0 forward, < 0 backward. Pulses
    of 0.1-0.2 s at the pelvis or trunk are the usual perturbation of push-recovery experiments."""
    impulse_Ns: float
    onset_s: float
    duration_s: float = 0.1

    def __post_init__(self):
        for name in ("impulse_Ns", "onset_s", "duration_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
                raise ValueError(f"Push: {name} must be a finite number, got {v!r}")
        if self.onset_s < 0 or not 0.005 <= self.duration_s <= 2.0:
            raise ValueError(f"Push: onset_s must be >= 0 and duration_s 0.005-2 s, got {self.onset_s}, {self.duration_s}")
        if abs(self.impulse_Ns) > 1000:
            raise ValueError(f"Push: |impulse_Ns| at most 1000 N s (a car, not a push), got {self.impulse_Ns}")

    @property
    def peak_force_N(self) -> float:
        return math.pi * self.impulse_Ns / (2.0 * self.duration_s)  # impulse of a half sine: 2 F d / pi

    def force_N(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        inside = (t > self.onset_s) & (t < self.onset_s + self.duration_s)
        return np.where(inside, self.peak_force_N * np.sin(np.pi * (t - self.onset_s) / self.duration_s), 0.0)


class Walker:
    """The walking system: the gait model, contact laws, the trajectories and the C controller.

    Thread safety: one Walker may be shared between threads, and their walks run in parallel (the
    C releases the GIL). Nothing a walk changes is held here: simulate() keeps its state in locals,
    and each C run has its own copy of the controller (see gaitsim._sim.Walk)."""

    def __init__(self, settings: dict | None = None, trajectories: Trajectories | None = None, params=None,
                 contact_settings: dict | None = None, speed_m_s: float | None = None,
                 start_trajectories: Trajectories | None = None):
        """settings are those of the subject in their [subject] table (data/walk.toml: the 75 kg,
        1.8 m subject the defaults were tuned for); `params` of another subject (a different body
        mass or leg length) scale them by dynamic similarity (subject.py), so any subject walks at
        their Froude-similar speed, or at `speed_m_s` when given (period and stride by subject.for_speed).
        start_trajectories: the start gait of a walk from standing (starting.py), searched for the
        walking gait given (or the committed one): it acts as its change from that gait. By default
        the committed start gait (trajectories_start.toml) with the committed gait, none with a gait
        of the caller's own (the committed one's change did not carry over to other gaits: measured,
        starting.py)."""
        from .subject import companion_share, for_speed, scale_settings

        settings = copy.deepcopy(settings) if settings is not None else load_walk_settings()
        traj = trajectories or load_trajectories()
        if start_trajectories is None and trajectories is None and START_FILE.exists():
            start_trajectories = load_trajectories(START_FILE)
        # The start gait acts as its change from the walking gait it was searched for, both at the
        # reference subject and speed: any subject at any speed adds that change to its own gait
        self.start_delta = (None if start_trajectories is None else
                            np.array([start_trajectories.series[j].vector() - traj.series[j].vector()
                                      for j in JOINTS]))
        # The committed gait walks faster or slower than its own speed by blending into the fast or
        # slow gait searched for these settings (subject.py); a gait of the caller's own is scaled alone.
        companions = trajectories is None and speed_m_s is not None
        faster = load_trajectories(FAST_FILE) if companions else None
        slower = load_trajectories(SLOW_FILE) if companions else None
        self.model = load_model("gait2d")
        m = self.model
        self.params = m.default_parameters() if params is None else params
        contact_settings = contact_settings or load_settings()
        c = settings["contact"]
        self.mass_ratio, self.size_ratio = self._subject_ratios(settings)
        if abs(self.mass_ratio - 1) > 1e-9 or abs(self.size_ratio - 1) > 1e-9:
            exponent = 2.0 if c["normal"] == "volumetric" else float(contact_settings["impact"]["e"])
            ref = settings["subject"]
            settings = scale_settings(settings, ref["body_mass_kg"] * self.mass_ratio,
                                      ref["height_m"] * self.size_ratio, exponent)
            traj = _with_period(traj, traj.period_s * math.sqrt(self.size_ratio))
            faster, slower = (None if g is None else _with_period(g, g.period_s * math.sqrt(self.size_ratio))
                              for g in (faster, slower))
        self.preferred_speed_m_s = float(settings["velocity"]["speed_target"])
        # of the committed gait's fast and slow companions in this walk's gait (subject.py)
        self.fast_gait_share = self.slow_gait_share = 0.0
        if speed_m_s is not None:
            r = speed_m_s / self.preferred_speed_m_s
            self.fast_gait_share, self.slow_gait_share = companion_share(traj, faster, r), companion_share(traj, slower, r)
            settings, traj = for_speed(settings, traj, speed_m_s, self.preferred_speed_m_s, faster, slower)
        self.settings, self.traj = settings, traj
        self.system = ContactSystem(m, self.params, c["normal"], c["friction"], contact_settings, passive_joints=False)
        fourier = np.array([self.traj.series[j].vector() for j in JOINTS])
        names = [f"{j}_{s}" for s in SIDES for j in JOINTS]
        joint_q = [m.coordinate_names.index(n) for n in names]
        joint_input = [m.input_names.index(f"tau_{n}") for n in names]
        point_names = list(m.point_names)
        for p in self.settings["fall"]["watch"]:
            if p not in point_names:
                raise WalkSettingsError(f"walk settings: field 'fall.watch' names {p!r}, not a point of the model "
                                        f"({', '.join(point_names)})")
        watch = [point_names.index(p) for p in self.settings["fall"]["watch"]]
        j, b, v, f, st = (self.settings[k] for k in ("joints", "balance", "velocity", "fall", "standing"))
        ctrl = {"period": self.traj.period_s, "kp": j["kp"], "kd": j["kd"], "tau_max": j["tau_max"],
                "balance_gain": b["gain"], "balance_rate_gain": b["rate_gain"], "rate_min": b["rate_min"],
                "rate_max": b["rate_max"], "pitch_set0": v["pitch_set0"], "pitch_set_min": v["pitch_set_min"],
                "pitch_set_max": v["pitch_set_max"], "speed_target": v["speed_target"], "speed_gain": v["gain"], "speed_igain": v["integral_gain"],
                "speed_tau": v["tau"], "hip_min": f["hip_min"], "pitch_limit": f["pitch_limit"],
                "trunk_kp": self.settings["trunk"]["kp"], "trunk_kd": self.settings["trunk"]["kd"],
                "swing_world": self.settings["trunk"]["swing_world"],
                "placement_gain": self.settings["placement"]["gain"],
                "strike_window": self.settings["phase_reset"]["window"], "strike_rate": self.settings["phase_reset"]["rate"],
                "stand": st["posture"], "pitch_stand": st["lean"], "ramp_s": st["ramp_s"],
                "ramp_rate_floor": st["ramp_rate_floor"], "start_lean": st["start_lean"],
                "stand_com_gain": st["com_gain"], "stand_speed_gain": st["speed_gain"],
                "com_point": point_names.index("com"),
                "feet_points": [point_names.index(c) for c in m.contact_names]}
        ctrl["stand_com_offset"] = self._standing_com_offset(ctrl)
        contact_side = [0 if c.endswith("_r") else 1 for c in m.contact_names]
        kernel_args = (self.system.kernel, fourier, joint_q, joint_input, m.coordinate_names.index("trunk_pitch"),
                       m.nq + m.coordinate_names.index("hip_x"), m.coordinate_names.index("hip_y"), watch,
                       contact_side, ctrl, m.input_names.index("ext_hat_fx"))
        self.kernel = _sim.Walk(*kernel_args)
        # A walk from standing runs on a kernel with the start gait's change in it (off after its fade)
        self.start_kernel = (self.kernel if self.start_delta is None else
                             _sim.Walk(*kernel_args, start_delta=self.start_delta, start_hold=st["start_gait_hold"],
                                       start_fade=st["start_gait_fade"]))
        self.joint_names = tuple(names)
        self.watch = tuple(self.settings["fall"]["watch"])
        self.state_names = self.system.state_names + ("phase", "speed_estimate", "speed_error_integral", "walk_ramp")
        self.phase_index = self.state_names.index("phase")
        self.step_rules = StepRules.from_settings(self.settings)

    def _standing_com_offset(self, ctrl) -> float:
        """Where the standing posture holds the centre of mass: its distance ahead of the mean of
        the feet's points, feet flat (the standing balance's set point)."""
        x = self._standing_posture()
        pts = self.model.points(x, self.params).reshape(-1, 2)
        return float(pts[ctrl["com_point"], 0] - pts[ctrl["feet_points"], 0].mean())

    def _subject_ratios(self, settings: dict) -> tuple[float, float]:
        """(mass, size) of self.params against the settings' subject; size by leg length (thigh +
        shank), the length that sets a walker's Froude number."""
        ref = self.model.default_parameters(settings["subject"]["body_mass_kg"], settings["subject"]["height_m"])

        def leg(p):
            return p["l_thigh_r"] + p["l_shank_r"] + p["l_thigh_l"] + p["l_shank_l"]

        return self.model.body_mass(self.params) / self.model.body_mass(ref), leg(self.params) / leg(ref)

    def event_names(self) -> list[str]:
        return ([f"clearance {c}" for c in self.model.contact_names] + ["hip below hip_min", "HAT pitch beyond its limit"]
                + [f"{p} touched the floor" for p in self.watch] + ["the phase reached the last step"])

    def initial_state(self) -> np.ndarray:
        """At right heel contact (phase 0): joints on the trajectories, the whole body pitched so that
        the leading right heel and the trailing left foot touch together (DESIGN.md section 7), the
        lowest spheres `penetration` into the floor, forward at `speed`."""
        from scipy.optimize import brentq

        m, ini = self.model, self.settings["initial"]
        values = {"hip_y": 1.0}
        rates = {"hip_x": ini["speed"], "trunk_pitch": ini["trunk_pitch_rate"]}
        for side, name in (("right", "r"), ("left", "l")):
            ang = self.traj.angles(0.0, side)
            dang = self.traj.angles(0.0, side, derivative=1)
            for jn in JOINTS:
                values[f"{jn}_{name}"] = float(ang[jn])
                rates[f"{jn}_{name}"] = float(dang[jn]) / self.traj.period_s
        x = m.state(**values)
        for k, val in rates.items():
            x[m.nq + m.coordinate_names.index(k)] = val
        pitch = m.coordinate_names.index("trunk_pitch")
        heel_r = m.contact_names.index("heel_r")
        left = [m.contact_names.index(c) for c in ("heel_l", "metatarsal_l")]

        def gap(angle):  # the leading heel's height above the trailing foot's lowest sphere
            x[pitch] = angle
            c = m.sphere_clearances(x, self.params)
            return c[heel_r] - c[left].min()

        x[pitch] = brentq(gap, -0.5, 0.5, xtol=1e-10)
        x[m.coordinate_names.index("hip_y")] -= m.sphere_clearances(x, self.params).min() + ini["penetration"]
        y = np.zeros(self.kernel.ny)
        y[:m.nx] = x
        y[self.state_names.index("speed_estimate")] = ini["speed"]  # phase 0, no speed error yet
        y[self.state_names.index("walk_ramp")] = 1.0  # walking
        return y

    def standing_state(self) -> np.ndarray:
        """Quiet standing: both legs in the standing posture ([standing] of the settings), both feet
        flat (the HAT pitched to make them so), the spheres `initial.penetration` into the floor, at
        rest; the walk ramp at 0 (standing) and the phase at `standing.start_phase`, where the gait
        will grow from."""
        m, st = self.model, self.settings["standing"]
        x = self._standing_posture()
        y = np.zeros(self.kernel.ny)
        y[:m.nx] = x
        y[self.phase_index] = st["start_phase"]
        return y

    def _standing_posture(self) -> np.ndarray:
        """The model state of quiet standing (standing_state())."""
        from scipy.optimize import brentq

        m, st = self.model, self.settings["standing"]
        values = {"hip_y": 1.0}
        for name in SIDES:
            for jn, angle in zip(JOINTS, st["posture"]):
                values[f"{jn}_{name}"] = float(angle)
        x = m.state(**values)
        pitch = m.coordinate_names.index("trunk_pitch")
        heel, toe = m.contact_names.index("heel_r"), m.contact_names.index("metatarsal_r")

        def tilt(angle):  # the heel's height above the metatarsal head
            x[pitch] = angle
            c = m.sphere_clearances(x, self.params)
            return c[heel] - c[toe]

        x[pitch] = brentq(tilt, -0.5, 0.5, xtol=1e-10)
        x[m.coordinate_names.index("hip_y")] -= (m.sphere_clearances(x, self.params).min()
                                                 + self.settings["initial"]["penetration"])
        return x

    def simulate(self, steps: int = 10, duration_s: float | None = None, y0=None, dt_out: float = 0.005,
                 push: Push | None = None, from_standing: bool = False, stop: bool = False) -> WalkResult:
        """Walk until `steps` heel strikes after the start (or for `duration_s`), or a fall.

        Steps are counted strictly (steps.py: alternating heel strikes; scuffs, bounces and stutters
        are counted apart). A walk of so many steps stops at the phase where its last heel strike is
        due and confirmed (steps / 2 cycles after the starting phase, plus a fifth); if that strike
        has not come yet, it goes on half a cycle at a time, for at most 2 `steps` periods in all, so
        no time is spent past the last step.

        from_standing: start from quiet standing (standing_state(): `standing.quiet_s` of standing
        first), the gait growing in over `standing.ramp_s`; the steps are counted from the first.
        stop: after the last step, come back to quiet standing (stopping.py): its rows follow the
        walk's, and `result.stop` says whether and when the body came to rest.

        Refused with a ValueError naming the argument: steps not a whole number >= 1; dt_out or
        duration_s not positive and finite (duration_s must exceed dt_out; dt_out at most 0.05 s); y0
        not a finite state of the walk (state_names), or given with from_standing; more than
        gaitsim._sim.MAX_OUTPUT_ROWS output rows (a dt_out too fine for the walk: refused, not
        truncated); push not a Push. The settings' integration.max_wall_s caps the whole
        walk, continuations included (0: gaitsim._sim.DEFAULT_MAX_WALL_S)."""
        import time

        if isinstance(steps, (bool, np.bool_)) or not isinstance(steps, (int, np.integer)) or steps < 1:
            raise ValueError(f"steps must be a positive whole number, got {steps!r}")
        steps = int(steps)
        dt_out = _sim.positive("dt_out", dt_out)
        if dt_out > MAX_DT_OUT_S:  # the steps are found between output rows: coarser rows hide them
            raise ValueError(f"dt_out = {dt_out:g} s: at most {MAX_DT_OUT_S:g} s (a stance lasts about 0.6 s, and "
                             "heel strikes are found between output rows)")
        if duration_s is not None:
            duration_s = _sim.positive("duration_s", duration_s)
            if not duration_s > dt_out:
                raise ValueError(f"duration_s must exceed dt_out ({dt_out} s), got {duration_s!r}")
        if push is not None and not isinstance(push, Push):
            raise ValueError(f"push must be a gaitsim.walking.walker.Push, got {type(push).__name__}")
        if not isinstance(from_standing, (bool, np.bool_)):
            raise ValueError(f"from_standing must be True or False, got {from_standing!r}")
        if from_standing and y0 is not None:
            raise ValueError("y0 and from_standing: give one (from_standing starts from standing_state())")
        if not isinstance(stop, (bool, np.bool_)):
            raise ValueError(f"stop must be True or False, got {stop!r}")
        if stop and duration_s is not None:
            raise ValueError("stop and duration_s: a stop follows the last of `steps`, not a set duration")
        pulse = None if push is None else (push.onset_s, push.duration_s, push.peak_force_N, 0.0)
        m, st = self.model, self.settings["standing"]
        from_heel_strike = y0 is None and not from_standing  # the default start: the right heel strike
        if from_standing:
            y = self.standing_state()
        else:
            y = self.initial_state() if y0 is None else _sim.state_vector("y0", y0, self.state_names)
        y_start = y.copy()
        kernel = self.start_kernel if from_standing else self.kernel
        nc = len(m.contact_names)
        names = self.event_names()
        phase_event = self.kernel.nevents - 1
        terminal = np.ones(self.kernel.nevents, dtype=int)
        terminal[:nc] = 0
        ig = self.settings["integration"]
        quiet = st["quiet_s"] if from_standing else 0.0
        # A start needs its ramp's time and a cycle on top of the steps.
        t_walk = steps * self.traj.period_s * 2.0 + (st["ramp_s"] + self.traj.period_s if from_standing else 0.0)
        t_max = duration_s if duration_s is not None else quiet + t_walk
        n_rows = math.ceil((t_max + 1e-12) / dt_out)  # what np.arange below makes, at most
        if n_rows > _sim.MAX_OUTPUT_ROWS:
            raise ValueError(f"dt_out = {dt_out:g} s over the walk's {t_max:g} s would be {n_rows} output rows, more "
                             f"than the {_sim.MAX_OUTPUT_ROWS} allowed: use a coarser dt_out")
        # The last step's phase: from a heel strike (phase 0 by default) steps / 2 cycles on; from
        # standing, the first strike is the next half cycle's.
        s0 = float(y[self.phase_index])
        last_strike = math.floor(2 * s0) / 2 + steps / 2 if from_standing else s0 + steps / 2
        # A fifth of a cycle past the last strike: time for that stance to outlast a scuff.
        phase_stop = 1e300 if duration_s is not None else last_strike + 0.2
        wall_budget = ig["max_wall_s"] or _sim.DEFAULT_MAX_WALL_S
        t0_wall = time.perf_counter()
        times, rows, events = [], [], [[], [], []]
        totals = dict.fromkeys(("steps", "rejected", "rhs_evals", "jacobians", "factorizations"), 0)

        def run(t_from, y_from, t_to, stop_at, goal):
            """Integrate one stretch, appending its rows and events; (stats, rows filled, t_out)."""
            t_out = t_from + np.arange(0.0, t_to - t_from + 1e-12, dt_out)
            # One budget for the whole walk: each stretch gets what the earlier ones left.
            wall_left = wall_budget - (time.perf_counter() - t0_wall)
            Y, stats, (ev_t, ev_i, ev_d) = kernel.integrate(
                t_from, y_from, t_out, rtol=ig["rtol"], atol=ig["atol"], h_max=ig["h_max"],
                max_wall_s=max(wall_left, 1e-9), terminal=terminal, jacobian_max_age=ig["jacobian_max_age"],
                h_event=ig["h_event"], phase_stop=stop_at, push=pulse, ramp_goal=goal,
                analytic_jacobian=ig["jacobian"] == "analytic")
            if stats["status"] == 5:  # the C knows only what was left of the budget: name the budget
                stats["message"] = (f"wall-time limit ({wall_budget:g} s for the walk) reached at "
                                    f"t = {stats['t_reached']:.3f} s")
            for k in totals:
                totals[k] += stats[k]
            n = stats["nout_filled"]
            skip = 1 if times else 0  # a stretch repeats the row it starts from
            times.append(t_out[skip:n])
            rows.append(Y[skip:n])
            for store, new in zip(events, (ev_t, ev_i, ev_d)):
                store.extend(new.tolist())
            return stats, n, t_out, Y

        def resume_from(t_out, Y, n):
            """Go on from the last output row (just before a stop): events after it are found again."""
            nonlocal events
            t_from = float(t_out[n - 1])
            keep = [i for i, t in enumerate(events[0]) if t <= t_from]
            events = [[e[i] for i in keep] for e in events]
            return t_from, Y[n - 1].copy()

        t_start, stood = 0.0, True
        if quiet > 0:
            stats, n, t_out, Y = run(0.0, y, quiet, 1e300, 0.0)
            stood = stats["status"] == 0  # else it fell standing, or the integration failed
            if stood:
                t_start, y = resume_from(t_out, Y, n)
        while stood:
            stats, n, t_out, Y = run(t_start, y, t_max, phase_stop, 1.0)
            stopped_by_phase = stats["status"] == 8 and stats["stop_event"] == phase_event
            t_data = float(t_out[n - 1]) if n else t_start
            strikes = self._gait(events, y_start, t_data, from_heel_strike).steps
            if not stopped_by_phase or len(strikes) >= steps or n == 0 or t_out[n - 1] >= t_max - 1e-9:
                break
            if time.perf_counter() - t0_wall >= wall_budget:
                stats.update(status=5, status_name="wall-time limit",
                             message=f"wall-time limit ({wall_budget:g} s for the walk) reached at "
                                     f"t = {t_out[n - 1]:.3f} s")
                break
            # The last strike is late: go on half a cycle further.
            t_start, y = resume_from(t_out, Y, n)
            phase_stop += 0.5
        stats.update(totals)
        wall = time.perf_counter() - t0_wall
        fell, reason = fall_of(stats, names, phase_event)
        t = np.concatenate(times)
        Y = np.concatenate(rows)
        t_cut = t[-1] if len(t) else 0.0
        gait = self._gait(events, y_start, t_cut, from_heel_strike)
        if not fell and duration_s is None and len(gait.steps) >= steps:
            t_cut = gait.steps[steps - 1][0]
        keep = t <= t_cut + 1e-12
        result = self._result(t[keep], Y[keep], gait.cut(t_cut), fell, reason, stats, wall,
                              None if duration_s is not None else steps, kernel)
        result.push = push
        result.from_standing = bool(from_standing)
        result.start_s = float(quiet)
        if stop and not fell and len(gait.steps) >= steps:
            result = self._with_stop(result, dt_out, pulse)
        return result

    def _with_stop(self, walk: WalkResult, dt_out: float, pulse) -> WalkResult:
        """The walk with its stop (stopping.stop_from from its last row, the last heel strike)
        appended: rows, torques and ground reactions of the stopping walker."""
        from .stopping import stop_from, stop_walker

        ws = stop_walker(self)
        st = stop_from(self, float(walk.time_s[-1]), walk.states[-1].copy(), dt_out=dt_out, stopper=ws, push=pulse)
        # a copy of the gait: _result adds clearances to it, and the walk's own are already there
        after = ws._result(st.time_s[1:], st.states[1:], copy.deepcopy(walk.gait), st.fell, st.fall_reason, walk.stats,
                           0.0, None)
        out = replace(walk, **walk.rows_mapped(lambda a, b: np.concatenate([a, b]), after),
                      fell=st.fell, fall_reason=st.fall_reason)
        out.stop = {"t_start_s": float(walk.time_s[-1]), **st.summary()}
        return out

    def _gait(self, events, y_start, t_end: float, from_heel_strike: bool) -> GaitEvents:
        """The strict step count of the contact events so far (the phase-stop events are ignored)."""
        touching0 = self.system.clearance(y_start[:self.system.ny]) < 0
        stays = contacts(self.model.contact_names, *events, touching0)
        # The default start is the right heel strike at phase 0, so the first step is the left foot's.
        return classify(stays, t_end, self.step_rules, "r" if from_heel_strike else None)

    def _result(self, t, Y, gait, fell, reason, stats, wall, steps_requested, kernel=None) -> WalkResult:
        m = self.model
        tau, rate, pset = (kernel or self.kernel).control(Y)
        system_states = Y[:, :self.system.ny]
        out = self.system.contact_outputs(system_states)
        grf = {s: self.system.ground_reaction(system_states, out, [c for c in m.contact_names if c.endswith(f"_{s}")],
                                              min_load_n=1.0) for s in SIDES}
        comp = {c: 1e3 * np.maximum(out["penetration"][:, i], 0.0) for i, c in enumerate(m.contact_names)}
        foot_clearance = {s: -np.max(out["penetration"][:, [i for i, c in enumerate(m.contact_names)
                                                            if c.endswith(f"_{s}")]], axis=1) for s in SIDES}
        add_clearances(gait, t, foot_clearance, self.step_rules)
        return WalkResult(t, Y, self.state_names, tau, rate, pset, grf, comp, gait, fell, reason,
                          stats, m.body_mass(self.params), steps_requested, wall)


def fall_of(stats: dict, event_names: list, phase_event: int = -1) -> tuple[bool, str]:
    """(fell, why) of a walk's run from its integrator statistics: a terminal event other than the
    phase stop (a fall event), or a failed integration."""
    if stats["status"] == 8 and stats["stop_event"] != phase_event:
        return True, f"{event_names[stats['stop_event']]} at t = {stats['t_reached']:.3f} s"
    if stats["status"] not in (0, 8):
        return True, f"integration failed: {stats['message']}"
    return False, ""


def _with_period(traj: Trajectories, period_s: float) -> Trajectories:
    from dataclasses import replace

    return replace(traj, period_s=float(period_s))
