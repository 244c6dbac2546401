"""Multi-step walking: the gait model on its own contact forces, its joints tracking Fourier
trajectories at a phase variable, balance on the phase rate, speed on the lean (gaitsim_walk.h).

One call integrates the whole walk in C; heel strikes, toe-offs and falls are integrator events
(falls stop it). Settings live in data/walk.toml; a user file overrides any of its fields.
"""
from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import _sim
from ..core.contact import ContactSystem, load_settings
from ..core.model import load_model
from ..core.tomlfiles import finite_number, overlay, read_toml
from .trajectories import JOINTS, Trajectories, load_trajectories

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
    if settings["velocity"]["pitch_set_min"] > settings["velocity"]["pitch_set_max"]:
        raise WalkSettingsError(f"{where}: field 'velocity.pitch_set_min' exceeds 'velocity.pitch_set_max'")
    for key in ("kp", "kd"):
        num("trunk", key, nonneg=True)
    num("trunk", "swing_world", nonneg=True)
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
    num("integration", "h_event", nonneg=True)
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
    heel_strikes: list              # (time, side)
    toe_offs: list                  # (time, side)
    fell: bool
    fall_reason: str
    stats: dict
    body_mass_kg: float
    wall_s: float = 0.0
    notes: list = field(default_factory=list)

    @property
    def steps(self) -> int:
        return len(self.heel_strikes)

    def distance_m(self) -> float:
        return float(self.states[-1, 0] - self.states[0, 0])

    def speed_m_s(self) -> float:
        d = self.time_s[-1] - self.time_s[0]
        return self.distance_m() / d if d > 0 else float("nan")


class Walker:
    """The walking system: the gait model, contact laws, the trajectories and the C controller.

    Thread safety: one Walker may be shared between threads, and their walks run in parallel (the
    C releases the GIL). Nothing a walk changes is held here: simulate() keeps its state in locals,
    and each C run has its own copy of the controller (see gaitsim._sim.Walk)."""

    def __init__(self, settings: dict | None = None, trajectories: Trajectories | None = None, params=None,
                 contact_settings: dict | None = None):
        self.settings = copy.deepcopy(settings) if settings is not None else load_walk_settings()
        self.traj = trajectories or load_trajectories()
        self.model = load_model("gait2d")
        m = self.model
        self.params = m.default_parameters() if params is None else params
        c = self.settings["contact"]
        self.system = ContactSystem(m, self.params, c["normal"], c["friction"], contact_settings or load_settings(),
                                    passive_joints=False)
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
        j, b, v, f = (self.settings[k] for k in ("joints", "balance", "velocity", "fall"))
        ctrl = {"period": self.traj.period_s, "kp": j["kp"], "kd": j["kd"], "tau_max": j["tau_max"],
                "balance_gain": b["gain"], "balance_rate_gain": b["rate_gain"], "rate_min": b["rate_min"],
                "rate_max": b["rate_max"], "pitch_set0": v["pitch_set0"], "pitch_set_min": v["pitch_set_min"],
                "pitch_set_max": v["pitch_set_max"], "speed_target": v["speed_target"], "speed_gain": v["gain"],
                "speed_tau": v["tau"], "hip_min": f["hip_min"], "pitch_limit": f["pitch_limit"],
                "trunk_kp": self.settings["trunk"]["kp"], "trunk_kd": self.settings["trunk"]["kd"],
                "swing_world": self.settings["trunk"]["swing_world"]}
        contact_side = [0 if c.endswith("_r") else 1 for c in m.contact_names]
        self.kernel = _sim.Walk(self.system.kernel, fourier, joint_q, joint_input,
                                m.coordinate_names.index("trunk_pitch"), m.nq + m.coordinate_names.index("hip_x"),
                                m.coordinate_names.index("hip_y"), watch, contact_side, ctrl)
        self.joint_names = tuple(names)
        self.watch = tuple(self.settings["fall"]["watch"])
        self.state_names = self.system.state_names + ("phase", "speed_estimate")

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
        y[-1] = ini["speed"]  # speed estimate; phase 0
        return y

    def simulate(self, steps: int = 10, duration_s: float | None = None, y0=None, dt_out: float = 0.005) -> WalkResult:
        """Walk until `steps` heel strikes after the start (or for `duration_s`), or a fall.

        A walk of so many steps stops at the phase where its last heel strike is due (steps / 2
        cycles after the starting phase, plus a tenth); if that strike has not come yet, it goes on
        half a cycle at a time, for at most 2 `steps` periods in all, so no time is spent past the
        last step.

        Refused with a ValueError naming the argument: steps not a whole number >= 1; dt_out or
        duration_s not positive and finite (duration_s must exceed dt_out; dt_out at most 0.05 s); y0 not a finite state
        of the walk (state_names); more than gaitsim._sim.MAX_OUTPUT_ROWS output rows (a dt_out
        too fine for the walk: refused, not truncated). The settings' integration.max_wall_s caps
        the whole walk, continuations included (0: gaitsim._sim.DEFAULT_MAX_WALL_S)."""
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
        m = self.model
        y = self.initial_state() if y0 is None else _sim.state_vector("y0", y0, self.state_names)
        y_start = y.copy()
        nc = len(m.contact_names)
        names = self.event_names()
        phase_event = self.kernel.nevents - 1
        terminal = np.ones(self.kernel.nevents, dtype=int)
        terminal[:nc] = 0
        ig = self.settings["integration"]
        t_max = duration_s if duration_s is not None else steps * self.traj.period_s * 2.0
        n_rows = math.ceil((t_max + 1e-12) / dt_out)  # what np.arange below makes, at most
        if n_rows > _sim.MAX_OUTPUT_ROWS:
            raise ValueError(f"dt_out = {dt_out:g} s over the walk's {t_max:g} s would be {n_rows} output rows, more "
                             f"than the {_sim.MAX_OUTPUT_ROWS} allowed: use a coarser dt_out")
        phase_stop = 1e300 if duration_s is not None else float(y[-2]) + steps / 2 + 0.1
        wall_budget = ig["max_wall_s"] or _sim.DEFAULT_MAX_WALL_S
        t0_wall = time.perf_counter()
        t_start, times, rows, events = 0.0, [], [], [[], [], []]
        totals = dict.fromkeys(("steps", "rejected", "rhs_evals", "jacobians", "factorizations"), 0)
        while True:
            t_out = t_start + np.arange(0.0, t_max - t_start + 1e-12, dt_out)
            # One budget for the whole walk: each continuation gets what the earlier runs left.
            wall_left = wall_budget - (time.perf_counter() - t0_wall)
            Y, stats, (ev_t, ev_i, ev_d) = self.kernel.integrate(
                t_start, y, t_out, rtol=ig["rtol"], atol=ig["atol"], h_max=ig["h_max"],
                max_wall_s=max(wall_left, 1e-9), terminal=terminal, jacobian_max_age=ig["jacobian_max_age"],
                h_event=ig["h_event"], phase_stop=phase_stop)
            if stats["status"] == 5:  # the C knows only what was left of the budget: name the budget
                stats["message"] = (f"wall-time limit ({wall_budget:g} s for the walk) reached at "
                                    f"t = {stats['t_reached']:.3f} s")
            for k in totals:
                totals[k] += stats[k]
            n = stats["nout_filled"]
            skip = 1 if times else 0  # a continuation repeats its start row
            times.append(t_out[skip:n])
            rows.append(Y[skip:n])
            for store, new in zip(events, (ev_t, ev_i, ev_d)):
                store.extend(new.tolist())
            stopped_by_phase = stats["status"] == 8 and stats["stop_event"] == phase_event
            strikes, _ = _steps(m.contact_names, *events, y_start, self.system)
            if not stopped_by_phase or len(strikes) >= steps or n == 0 or t_out[n - 1] >= t_max - 1e-9:
                break
            if time.perf_counter() - t0_wall >= wall_budget:
                stats.update(status=5, status_name="wall-time limit",
                             message=f"wall-time limit ({wall_budget:g} s for the walk) reached at "
                                     f"t = {t_out[n - 1]:.3f} s")
                break
            # The last strike is late: go on from the last output row (just before the stop), half a
            # cycle further. Events after that row are found again, so drop them here.
            t_start, y = float(t_out[n - 1]), Y[n - 1].copy()
            keep = [i for i, t in enumerate(events[0]) if t <= t_start]
            events = [[e[i] for i in keep] for e in events]
            phase_stop += 0.5
        stats.update(totals)
        wall = time.perf_counter() - t0_wall
        ev_t, ev_i, ev_d = (np.array(e) for e in events)
        fell, reason = False, ""
        if stats["status"] == 8 and stats["stop_event"] != phase_event:
            fell = True
            reason = f"{names[stats['stop_event']]} at t = {stats['t_reached']:.3f} s"
        elif stats["status"] not in (0, 8):
            fell = True
            reason = f"integration failed: {stats['message']}"
        keep_events = ev_i != phase_event if len(ev_i) else np.zeros(0, dtype=bool)
        heel_strikes, toe_offs = _steps(m.contact_names, ev_t[keep_events], ev_i[keep_events], ev_d[keep_events],
                                        y_start, self.system)
        t = np.concatenate(times)
        Y = np.concatenate(rows)
        t_cut = t[-1] if len(t) else 0.0
        if not fell and duration_s is None and len(heel_strikes) >= steps:
            t_cut = heel_strikes[steps - 1][0]
        heel_strikes = [h for h in heel_strikes if h[0] <= t_cut + 1e-12]
        toe_offs = [h for h in toe_offs if h[0] <= t_cut + 1e-12]
        keep = t <= t_cut + 1e-12
        return self._result(t[keep], Y[keep], heel_strikes, toe_offs, fell, reason, stats, wall)

    def _result(self, t, Y, heel_strikes, toe_offs, fell, reason, stats, wall) -> WalkResult:
        m = self.model
        tau, rate, pset = self.kernel.control(Y)
        system_states = Y[:, :self.system.ny]
        out = self.system.contact_outputs(system_states)
        grf = {s: self.system.ground_reaction(system_states, out, [c for c in m.contact_names if c.endswith(f"_{s}")],
                                              min_load_n=1.0) for s in SIDES}
        comp = {c: 1e3 * np.maximum(out["penetration"][:, i], 0.0) for i, c in enumerate(m.contact_names)}
        return WalkResult(t, Y, self.state_names, tau, rate, pset, grf, comp, heel_strikes, toe_offs, fell, reason,
                          stats, m.body_mass(self.params), wall)


def _steps(contact_names, ev_t, ev_i, ev_d, y0, system):
    """Heel strikes (a foot touching down after being fully off the floor) and toe-offs (a foot
    leaving the floor entirely), from the contact events; (time, side) each."""
    touching = {i: system.clearance(y0[:system.ny])[i] < 0 for i in range(len(contact_names))}
    foot = {s: [i for i, c in enumerate(contact_names) if c.endswith(f"_{s}")] for s in SIDES}
    down = {s: any(touching[i] for i in foot[s]) for s in SIDES}
    strikes, offs = [], []
    for t, k, d in zip(ev_t, ev_i, ev_d):
        k = int(k)
        if k >= len(contact_names):
            continue
        touching[k] = d < 0
        for s in SIDES:
            now = any(touching[i] for i in foot[s])
            if now and not down[s]:
                strikes.append((float(t), s))
            elif down[s] and not now:
                offs.append((float(t), s))
            down[s] = now
    return strikes, offs
