"""The main job: `gaitsim walk` (and `make run`) simulates the default gait for ten steps and writes
the time series, a JSON summary, the figures against Winter's data and a stick-figure animation."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from .cost import cost_of_walk
from .steps import FAULTS
from .trajectories import JOINTS, load_reference
from .walker import SIDES, WalkResult, Walker

G = 9.81
SUMMARY_KEYS = ("fell", "steps", "scuffs", "clean", "distance_m", "speed_m_s", "cadence_steps_min", "stride_length_m",
                "cost_of_transport_J_kg_m", "peak_grf_y_bw", "peak_heel_compression_mm", "peak_meta_compression_mm")


def load_winter_kinetics(root: Path | None = None) -> dict:
    """Winter's normal-cadence ground reactions (N/kg) and joint moments (N m/kg, converted to our
    torque signs: hip flexion +, knee extension +, ankle dorsiflexion +) over one cycle."""
    from ..core.datafolder import data_dir

    from ..core.datafolder import RecordingError, read_text

    path = (Path(root) if root is not None else data_dir()) / "winter-normative-gait" / "Winter_normal.csv"
    lines = read_text(path, RecordingError, "Winter's normal-cadence table").splitlines()
    values = []
    for line_no, line in enumerate(lines[6:], start=7):
        if not line.strip(", "):
            continue
        cells = line.split(",")
        try:
            row = [float(cells[k]) for k in WINTER_KINETICS_COLUMNS.values()]
        except (ValueError, IndexError):
            bad = next(name for name, k in WINTER_KINETICS_COLUMNS.items()
                       if k >= len(cells) or not _is_number(cells[k]))
            raise RecordingError(f"{path}: line {line_no}, column {bad}: missing or not a number") from None
        if not all(map(math.isfinite, row)):
            raise RecordingError(f"{path}: line {line_no}: a value is not finite")
        values.append(row)
    if len(values) < 20:  # one cycle at 2 % steps is 51 rows: a cut file, not a cycle
        raise RecordingError(f"{path}: {len(values)} data rows; a gait cycle needs at least 20 (is the file cut short?)")
    a = np.array(values)
    if a[-1, 0] < 95.0:
        raise RecordingError(f"{path}: the gait cycle ends at {a[-1, 0]:g} %; the table holds 0 to 100 %: "
                             "is the file cut short?")
    # Winter: hip and knee moments extensor-positive, ankle plantarflexor-positive.
    return {"phase": a[:, 0] / 100.0, "grf_x_n_kg": a[:, 1], "grf_y_n_kg": a[:, 2],
            "torque_n_kg": {"hip": -a[:, 3], "knee": a[:, 4], "ankle": -a[:, 5]}}


# Columns of Winter_normal.csv that the kinetics read (0-based; the file's header names them).
WINTER_KINETICS_COLUMNS = {"%gait cycle": 1, "horizontal GRF": 7, "vertical GRF": 8, "hip moment": 9,
                           "knee moment": 10, "ankle moment": 11}


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def winter_reference_values() -> dict:
    """Winter's normal-cadence figures for the summary (winter-normative-gait and DESIGN.md)."""
    ref = load_reference("winter-normative-gait")
    kin = load_winter_kinetics()
    cadence = 120.0 / ref.period_s
    return {"speed_m_s": ref.speed_m_s, "cadence_steps_min": cadence, "stride_length_m": ref.speed_m_s * ref.period_s,
            "peak_grf_y_bw": float(kin["grf_y_n_kg"].max() / G)}


def _crossing(t, f, level, a, b):
    """The first time in rows a..b where f rises through level (linear between rows)."""
    above = np.nonzero(f[a:b] >= level)[0]
    if not len(above) or above[0] == 0:
        return float(t[a])
    i = a + int(above[0])
    return float(t[i - 1] + (level - f[i - 1]) / (f[i] - f[i - 1]) * (t[i] - t[i - 1]))


# The window of the peak loading rate: short enough to see a heel-strike transient (a rise of 15-20
# ms), long enough that the 5 ms output grid resolves it.
PEAK_RATE_WINDOW_S = 0.010


def steepest_rise(t, f, a, b, window_s: float = PEAK_RATE_WINDOW_S) -> float:
    """The steepest rise of f over `window_s` in rows a..b (f per s; f linear between rows)."""
    if t[b - 1] - t[a] < window_s:
        return float("nan")
    grid = np.arange(t[a], t[b - 1] - window_s + 1e-12, window_s / 10)
    return float(np.max((np.interp(grid + window_s, t[a:b], f[a:b]) - np.interp(grid, t[a:b], f[a:b])) / window_s))


def stride_table(walker: Walker, result: WalkResult) -> list[dict]:
    """One row per step: its foot, time since the previous step, step length (heel to the other
    heel at the strike), speed over the step, peak swing clearance; and of the stance it begins:
    duration, its first peak of vertical ground reaction and the loading rate up to it (20 to 80 % of
    the peak, the usual average loading rate), the peak loading rate (the steepest 10 ms rise up to
    that peak: a heel-strike transient that stays below 80 % of the first peak rises inside the
    average's window unseen, not inside this one), the stance and double support as % of the stride
    (to the same foot's next step; null for the last two steps, whose strides are not complete)."""
    m, t, Y = walker.model, result.time_s, result.states
    w = result.body_mass_kg * G
    steps = result.heel_strikes
    x = result.states[:, 0]
    both_down = (result.grf["r"]["fy"] > 1.0) & (result.grf["l"]["fy"] > 1.0)
    rows = []
    for k, ((ts, side), clearance) in enumerate(zip(steps, result.gait.swing_clearance_m)):
        t_prev = steps[k - 1][0] if k else result.start_s  # the first step: from the start of walking
        i = min(int(np.searchsorted(t, ts)), len(t) - 1)
        pts = dict(zip(m.point_names, m.points(Y[i, :m.nx], walker.params)))
        other = "l" if side == "r" else "r"
        i_prev = int(np.searchsorted(t, t_prev))
        row = {"time_s": round(ts, 4), "side": side, "step_time_s": ts - t_prev,
               "step_length_m": float(pts[f"heel_{side}"][0] - pts[f"heel_{other}"][0]),
               "speed_m_s": float((x[i] - x[i_prev]) / (t[i] - t[i_prev])) if t[i] > t[i_prev] else float("nan"),
               "swing_clearance_mm": 1e3 * clearance, "stance_s": None, "first_peak_bw": None,
               "loading_rate_bw_s": None, "peak_loading_rate_bw_s": None, "stance_pct": None,
               "double_support_pct": None}
        off = next((to for to, s in result.toe_offs if s == side and to > ts), None)
        nxt = next((tn for tn, s in steps[k + 1:] if s == side), None)
        if off is not None:
            a, b = i, int(np.searchsorted(t, off))
            fy = result.grf[side]["fy"] / w
            row["stance_s"] = off - ts
            half = a + max(1, (b - a) // 2)
            j = a + int(np.argmax(fy[a:half]))
            peak = float(fy[j])
            row["first_peak_bw"] = peak
            t20, t80 = _crossing(t, fy, 0.2 * peak, a, j + 1), _crossing(t, fy, 0.8 * peak, a, j + 1)
            row["loading_rate_bw_s"] = 0.6 * peak / (t80 - t20) if t80 > t20 else float("nan")
            row["peak_loading_rate_bw_s"] = steepest_rise(t, fy, max(a - 1, 0), j + 1)
            if nxt is not None:
                stride = nxt - ts
                c = int(np.searchsorted(t, nxt))
                row["stance_pct"] = 100.0 * (off - ts) / stride
                row["double_support_pct"] = 100.0 * float(np.mean(both_down[a:c]))
        rows.append(row)
    return rows


def _mean_of(rows, key):
    v = [r[key] for r in rows if r[key] is not None and math.isfinite(r[key])]
    return float(np.mean(v)) if v else float("nan")


# The stride table's columns that a walk's summary and a study's row report as means over the steps.
STRIDE_MEANS = ("stance_pct", "double_support_pct", "first_peak_bw", "loading_rate_bw_s", "peak_loading_rate_bw_s")


def stride_means(strides: list[dict], keys=STRIDE_MEANS) -> dict:
    """The mean of each column over the steps that have it (nan where none has)."""
    return {k: _mean_of(strides, k) for k in keys}


def start_summary(walker: Walker, result: WalkResult, strides: list[dict]) -> dict:
    """How a walk from standing started: the anticipatory shift of the centre of pressure (both feet
    together) backwards from where it stood, before the first toe-off (the human pattern: Breniere,
    Do & Bouisset 1987; Crenna & Frigo 1991: 2-5 cm back before the swing heel rises); the first
    toe-off and heel strike after the start; the step at which the step speed first comes within
    SPEED_TOLERANCE of the target (issue 9: within three steps); and whether the walk started on the
    start gait (starting.py). Times from the start of walking."""
    from .studies import SPEED_TOLERANCE_M_S

    t, onset = result.time_s, result.start_s
    fy = {s: result.grf[s]["fy"] for s in SIDES}
    total = fy["r"] + fy["l"]
    moment = sum(np.where(fy[s] > 0, fy[s] * np.nan_to_num(result.grf[s]["cop_x"]), 0.0) for s in SIDES)
    cop = np.where(total > 1.0, moment / np.maximum(total, 1.0), np.nan)
    first_off = next((to for to, _ in result.toe_offs if to > onset), None)
    quiet = (t >= onset - 0.1) & (t <= onset)
    window = (t > onset) & (t <= (first_off if first_off is not None else onset))
    shift = at = float("nan")
    if quiet.any() and window.any() and np.isfinite(cop[window]).any():
        k = int(np.nanargmin(np.where(window, cop, np.nan)))
        shift, at = 1e3 * float(np.nanmean(cop[quiet]) - cop[k]), float(t[k] - onset)
    target = walker.settings["velocity"]["speed_target"]
    speeds = [r["speed_m_s"] for r in strides]
    reached = next((k + 1 for k, v in enumerate(speeds) if v >= target - SPEED_TOLERANCE_M_S), None)
    strike = result.heel_strikes[0][0] - onset if result.heel_strikes else float("nan")
    return {"onset_s": onset, "cop_shift_back_mm": shift, "cop_shift_at_s": at,
            "first_toe_off_s": (first_off - onset) if first_off is not None else float("nan"),
            "first_heel_strike_s": strike, "target_speed_m_s": target, "steps_to_target": reached,
            "step_speeds_m_s": speeds, "start_gait": walker.start_delta is not None}


def summarize(walker: Walker, result: WalkResult) -> dict:
    # The walk's figures are the walking part's: a stop's rows (its own figures in `stop`) would add
    # their work to the cost of transport and their landing to the peaks
    stop, result = result.stop, result.walking_part()
    strikes = [t for t, _ in result.heel_strikes]
    cadence = stride = float("nan")
    if len(strikes) >= 3:
        step_time = (strikes[-1] - strikes[0]) / (len(strikes) - 1)
        cadence = 60.0 / step_time
        stride = result.speed_m_s() * 2 * step_time
    w = result.body_mass_kg * G
    heel = [c for c in walker.model.contact_names if c.startswith("heel")]
    meta = [c for c in walker.model.contact_names if c.startswith("metatarsal")]
    peak_grf = max(float(np.max(result.grf[s]["fy"], initial=0.0)) for s in SIDES) / w
    margaria = cost_of_walk(result, "margaria")
    effort = cost_of_walk(result, "torque_squared")
    strides = stride_table(walker, result)
    faults = result.gait.faults()
    summary = {
        "fell": bool(result.fell), "steps": int(result.steps), **faults, "clean": bool(result.clean),
        "not_clean_because": result.not_clean_because(), "distance_m": result.distance_m(),
        "speed_m_s": result.speed_m_s(), "cadence_steps_min": cadence, "stride_length_m": stride,
        "cost_of_transport_J_kg_m": margaria["cost_of_transport_J_kg_m"], "peak_grf_y_bw": peak_grf,
        "peak_heel_compression_mm": max(float(np.max(result.compression_mm[c], initial=0.0)) for c in heel),
        "peak_meta_compression_mm": max(float(np.max(result.compression_mm[c], initial=0.0)) for c in meta),
        "fall_reason": result.fall_reason, "duration_s": float(result.time_s[-1]) if len(result.time_s) else 0.0,
        "cost_of_transport": margaria["cost_of_transport"], "cost_model": "margaria (DESIGN.md section 4)",
        "positive_work_J": margaria["positive_work_J"], "negative_work_J": margaria["negative_work_J"],
        "torque_squared_per_kg_m": effort["cost_of_transport_J_kg_m"],
        **stride_means(strides),
        "heel_strikes": [[round(t, 4), s] for t, s in result.heel_strikes],
        "faults": {"scuffs": [[round(t, 4), s] for t, s in result.gait.scuffs],
                   "bounces": [[round(t, 4), s] for t, s in result.gait.bounces],
                   "stutters": [[round(t, 4), s] for t, s in result.gait.stutters],
                   "off_rhythm": [[round(t, 4), s, round(d, 4)] for t, s, d in result.gait.off_rhythm],
                   "shuffles": [[round(t, 4), s, round(1e3 * c, 2)] for t, s, c in result.gait.shuffles],
                   "flights": [[round(t, 4), round(d, 4)] for t, d in result.gait.flights]},
        "strides": strides,
        "wall_s": result.wall_s, "integrator": {k: result.stats[k] for k in ("steps", "rejected", "rhs_evals", "status_name")},
    }
    if result.from_standing:
        summary["start"] = start_summary(walker, result, strides)
    if stop is not None:
        summary["stop"] = stop
    return summary


def write_timeseries(result: WalkResult, out: Path) -> tuple[Path, Path]:
    npz = out / "walk_timeseries.npz"
    cols = {"time_s": result.time_s}
    for k, name in enumerate(result.state_names):
        cols[name] = result.states[:, k]
    for k, j in enumerate(f"{j}_{s}" for s in SIDES for j in JOINTS):
        cols[f"tau_{j}_Nm"] = result.torques_Nm[:, k]
    cols["phase_rate_per_s"] = result.phase_rate
    cols["pitch_set_rad"] = result.pitch_set
    for s in SIDES:
        cols[f"grf_x_{s}_N"] = result.grf[s]["fx"]
        cols[f"grf_y_{s}_N"] = result.grf[s]["fy"]
        cols[f"cop_x_{s}_m"] = result.grf[s]["cop_x"]
    for c, v in result.compression_mm.items():
        cols[f"compression_{c}_mm"] = v
    np.savez_compressed(npz, **cols)
    path = out / "walk_timeseries.csv"
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(cols))
        for row in zip(*cols.values()):
            w.writerow([f"{v:.7g}" for v in row])
    return npz, path


def _strides(result: WalkResult, side: str = "r"):
    """Index ranges of complete strides of one side (heel strike to heel strike)."""
    t = result.time_s
    hs = [tt for tt, s in result.heel_strikes if s == side]
    return [(int(np.searchsorted(t, a)), int(np.searchsorted(t, b))) for a, b in zip(hs, hs[1:])]


def _normalized(values, a, b, n=101):
    x = np.linspace(0, 1, b - a)
    return np.interp(np.linspace(0, 1, n), x, values[a:b])


def winter_available() -> bool:
    from ..core.datafolder import data_dir

    return (data_dir() / "winter-normative-gait" / "Winter_normal.csv").is_file()


def figures(walker: Walker, result: WalkResult, out: Path, reference: bool = True) -> list[Path]:
    """The figures; with reference=False (no ../shared/data) without Winter's curves."""
    from ..plots import save, use_agg

    plt = use_agg()
    ref = load_reference("winter-normative-gait") if reference else None
    kin = load_winter_kinetics() if reference else None
    strides = _strides(result, "r")
    names = list(result.state_names)
    mass = result.body_mass_kg
    pct = np.linspace(0, 100, 101)
    paths = []

    fig, axes = plt.subplots(2, 3, figsize=(14, 7))
    for k, j in enumerate(JOINTS):
        ang, tq = axes[0, k], axes[1, k]
        col = names.index(f"{j}_r")
        for i, (a, b) in enumerate(strides):
            ang.plot(pct, np.degrees(_normalized(result.states[:, col], a, b)), color="tab:red", alpha=0.35,
                     label="simulated (each stride)" if i == 0 else None)
            tq.plot(pct, _normalized(result.torques_Nm[:, k], a, b), color="tab:red", alpha=0.35,
                    label="simulated" if i == 0 else None)
        if reference:
            ang.plot(100 * ref.phase, np.degrees(ref.angles[j]), "k", lw=2, label="Winter (normal cadence)")
            tq.plot(100 * kin["phase"], kin["torque_n_kg"][j] * mass, "k", lw=2, label=f"Winter x {mass:.0f} kg")
        ang.plot(pct, np.degrees(walker.traj.series[j](pct / 100)), "k:", lw=1, label="tracked trajectory")
        ang.set(title=f"right {j} angle", xlabel="% gait cycle", ylabel="deg")
        tq.set(title=f"right {j} torque", xlabel="% gait cycle", ylabel="N m")
    axes[0, 0].legend(fontsize=7)
    axes[1, 0].legend(fontsize=7)
    fig.suptitle("Joint angles and torques against Winter (seed Fig. 2); our signs: knee flexion negative", fontsize=10)
    path = out / "joint_angles_torques.png"
    save(fig, path)
    paths.append(path)

    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    w = mass * G
    for i, (a, b) in enumerate(strides):
        axes[0].plot(pct, _normalized(result.grf["r"]["fy"], a, b) / w, color="tab:red", alpha=0.35,
                     label="simulated (each stride)" if i == 0 else None)
        axes[1].plot(pct, _normalized(result.grf["r"]["fx"], a, b) / w, color="tab:red", alpha=0.35)
    if reference:
        axes[0].plot(100 * kin["phase"], kin["grf_y_n_kg"] / G, "k", lw=2, label="Winter (normal cadence)")
        axes[1].plot(100 * kin["phase"], kin["grf_x_n_kg"] / G, "k", lw=2)
    axes[0].set(title="right vertical ground reaction", xlabel="% gait cycle", ylabel="body weights")
    axes[1].set(title="right horizontal ground reaction", xlabel="% gait cycle", ylabel="body weights")
    axes[0].legend(fontsize=8)
    fig.suptitle("Ground reactions against Winter (seed Fig. 3)", fontsize=10)
    path = out / "ground_reactions.png"
    save(fig, path)
    paths.append(path)

    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    t = result.time_s
    axes[0].plot(t, -np.degrees(result.states[:, names.index("trunk_pitch")]), label="HAT forward pitch")
    axes[0].plot(t, np.degrees(result.pitch_set), "--", label="set angle")
    axes[0].set(ylabel="deg")
    axes[0].legend(fontsize=8)
    axes[1].plot(t, result.phase_rate * walker.traj.period_s)
    axes[1].set(ylabel="relative phase rate")
    axes[2].plot(t, result.states[:, names.index("hip_x_rate")], label="hip forward velocity")
    axes[2].plot(t, result.states[:, names.index("speed_estimate")], label="speed estimate")
    axes[2].set(xlabel="time (s)", ylabel="m/s")
    axes[2].legend(fontsize=8)
    for tt, s in result.heel_strikes:
        for ax in axes:
            ax.axvline(tt, color="tab:red" if s == "r" else "tab:blue", lw=0.5, alpha=0.5)
    fig.suptitle("Controller: pitch, phase rate and speed (heel strikes: red right, blue left)"
                 + (f" — FELL: {result.fall_reason}" if result.fell else ""), fontsize=10)
    path = out / "controller.png"
    save(fig, path)
    paths.append(path)
    return paths


def animation(walker: Walker, result: WalkResult, path: Path, fps: int = 20) -> Path:
    from matplotlib.animation import FuncAnimation, PillowWriter

    from ..plots import draw_stick_figure, use_agg

    plt = use_agg()
    m = walker.model
    t = result.time_s
    stride = max(1, int(round(1.0 / (fps * (t[1] - t[0]))))) if len(t) > 1 else 1
    frames = np.arange(0, len(t), stride)
    fig, ax = plt.subplots(figsize=(8, 3.2))
    x_all = result.states[:, 0]

    def draw(i):
        ax.clear()
        ax.axhline(0, color="0.5", lw=1)
        draw_stick_figure(ax, m, result.states[i, :m.nx], walker.params)
        ax.set_xlim(x_all[i] - 1.2, x_all[i] + 1.2)
        ax.set_ylim(-0.05, 1.9)
        ax.set_aspect("equal")
        ax.set_title(f"t = {t[i]:.2f} s", fontsize=9)
        return []

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path


def _ref(winter: dict, key: str, fmt: str) -> str:
    return fmt.format(winter[key]) if key in winter else "(no ../shared/data)"


def _defined(value: float, fmt: str) -> str:
    return fmt.format(value) if math.isfinite(value) else "n/a (fewer than three heel strikes)"


def format_summary(summary: dict, winter: dict) -> str:
    faults = ", ".join(f"{summary[k]} {k.replace('_', ' ')}" for k in FAULTS)
    rows = [("fell", "no" if not summary["fell"] else f"YES: {summary['fall_reason']}", ""),
            ("steps", f"{summary['steps']} (alternating heel strikes)", ""),
            ("clean", "yes" if summary["clean"] else "NO: " + "; ".join(summary["not_clean_because"]), ""),
            ("faults", faults, ""),
            ("distance", f"{summary['distance_m']:.2f} m", ""),
            ("speed", f"{summary['speed_m_s']:.3f} m/s" + (f" (target {summary['target_speed_m_s']:.3f})"
                                                            if "target_speed_m_s" in summary else "")
             + (f", {100 * summary['fast_gait_share']:.0f} % fast gait" if summary.get("fast_gait_share") else "")
             + (f", {100 * summary['slow_gait_share']:.0f} % slow gait" if summary.get("slow_gait_share") else ""),
             _ref(winter, "speed_m_s", "{:.3f} m/s")),
            ("cadence", _defined(summary["cadence_steps_min"], "{:.1f} steps/min"),
             _ref(winter, "cadence_steps_min", "{:.1f} steps/min")),
            ("stride length", _defined(summary["stride_length_m"], "{:.3f} m"), _ref(winter, "stride_length_m", "{:.3f} m")),
            ("cost of transport", f"{summary['cost_of_transport_J_kg_m']:.2f} J/(kg m) "
                                  f"({summary['cost_of_transport']:.3f})", ""),
            ("peak vertical GRF", f"{summary['peak_grf_y_bw']:.2f} BW", _ref(winter, "peak_grf_y_bw", "{:.2f} BW")),
            ("loading rate", _defined(summary["loading_rate_bw_s"], "{:.0f} BW/s") + " (20-80 % of the first peak)",
             "about 10 BW/s (issue 9)"),
            ("peak loading rate", _defined(summary["peak_loading_rate_bw_s"], "{:.0f} BW/s") + " (steepest 10 ms)", ""),
            ("stance", _defined(summary["stance_pct"], "{:.1f} % of the stride"), "60-62 %"),
            ("double support", _defined(summary["double_support_pct"], "{:.1f} % of the stride"), "about 20-24 %"),
            ("peak heel compression", f"{summary['peak_heel_compression_mm']:.1f} mm", "7-10 mm (DESIGN.md)"),
            ("peak metatarsal compression", f"{summary['peak_meta_compression_mm']:.1f} mm", "about 7 mm (DESIGN.md)"),
            ("wall time", f"{summary['wall_s'] * 1e3:.0f} ms", "")]
    if "stop" in summary:
        sp = summary["stop"]
        how = (f"at rest {sp['at_rest_s']:.2f} s after the last heel strike, {sp['distance_m']:.2f} m on; feet "
               f"{100 * sp['feet_apart_m']:.0f} cm apart carrying {sp['foot_loads_bw']['r']:.2f} / "
               f"{sp['foot_loads_bw']['l']:.2f} BW (right / left); peak vertical GRF {sp['peak_grf_y_bw']:.2f} BW"
               if sp["at_rest"]
               else f"NOT at rest: {sp['fall_reason'] or 'still moving at %.2f m/s' % sp['final_speed_m_s']}")
        rows.insert(5, ("stop", how, "quiet standing on both feet"))
    if "start" in summary:
        st = summary["start"]
        reached = (f"step {st['steps_to_target']}" if st["steps_to_target"] is not None
                   else "not within the walk")
        rows[5:5] = [("start from standing", f"COP {st['cop_shift_back_mm']:.0f} mm back at {st['cop_shift_at_s']:.2f} s; "
                                             f"first toe-off {st['first_toe_off_s']:.2f} s, heel strike "
                                             f"{st['first_heel_strike_s']:.2f} s; target speed at {reached}",
                      "COP 20-50 mm back; target within 3 steps")]
    width = max(len(r[0]) for r in rows)
    lines = [f"{'':<{width}}  {'gaitsim':<34} Winter (normal cadence)"]
    lines += [f"{name:<{width}}  {ours:<34} {theirs}" for name, ours, theirs in rows]
    return "\n".join(lines) + "\n\n" + format_strides(summary["strides"])


def format_strides(strides: list[dict]) -> str:
    """The stride-by-stride table (one row per step; '-' where the stride is not complete)."""
    cols = [("step", None, "{}"), ("foot", "side", "{}"), ("t s", "time_s", "{:.3f}"), ("dt s", "step_time_s", "{:.3f}"),
            ("length m", "step_length_m", "{:.3f}"), ("speed m/s", "speed_m_s", "{:.3f}"),
            ("clear mm", "swing_clearance_mm", "{:.0f}"), ("stance %", "stance_pct", "{:.1f}"),
            ("double %", "double_support_pct", "{:.1f}"), ("peak BW", "first_peak_bw", "{:.2f}"),
            ("load BW/s", "loading_rate_bw_s", "{:.0f}"), ("max BW/s", "peak_loading_rate_bw_s", "{:.0f}")]
    lines = ["  ".join(f"{c[0]:>9}" for c in cols)]
    for k, r in enumerate(strides, start=1):
        cells = []
        for _, key, fmt in cols:
            v = k if key is None else r[key]
            ok = v is not None and (not isinstance(v, float) or math.isfinite(v))
            cells.append(f"{fmt.format(v) if ok else '-':>9}")
        lines.append("  ".join(cells))
    return "steps, one per row:\n" + "\n".join(lines)


def _finite(v):
    """JSON has no NaN: undefined figures (a cadence of fewer than three strikes) become null."""
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def run_walk(out_dir: str | Path = "out/walk", settings_path=None, trajectories_path=None, steps: int = 10,
             animate: bool = True, params_path=None, body_mass_kg: float | None = None, height_m: float | None = None,
             speed_m_s: float | None = None, push=None, from_standing: bool = False, stop: bool = False,
             start_gait_path=None) -> dict:
    """Walk and write the run into `out_dir` whole (core/outputs.py: a reader sees this run or the
    previous one, and no file of the previous one survives beside this one's). A subject other than
    the settings' (params_path, or a Winter-proportioned body_mass_kg / height_m) gets the settings
    scaled by dynamic similarity (subject.py); speed_m_s replaces the preferred speed; from_standing
    starts from quiet standing (Walker.simulate), and the summary's `start` says how, on the start
    gait in start_gait_path when given (searched for this walking gait: gaitsim tune-start); stop comes
    back to quiet standing after the last step, and the summary's `stop` says how."""
    from ..core.model import load_model
    from ..core.outputs import check_target, in_target, output_folder
    from .trajectories import DEFAULT_FILE, load_trajectories
    from .walker import DEFAULTS_FILE, load_walk_settings

    target = check_target(out_dir)  # before the walk: a bad --out costs nothing
    model = load_model("gait2d")
    params = None
    if params_path is not None:
        params = model.load_parameters(params_path)
    elif body_mass_kg is not None or height_m is not None:
        params = model.default_parameters(body_mass_kg, height_m)
    # the committed gait (None) walks faster than its own speed with its fast companion (subject.py)
    walker = Walker(load_walk_settings(settings_path), load_trajectories(trajectories_path) if trajectories_path else None,
                    params, speed_m_s=speed_m_s,
                    start_trajectories=load_trajectories(start_gait_path) if start_gait_path else None)
    result = walker.simulate(steps=steps, push=push, from_standing=from_standing, stop=stop)
    summary = summarize(walker, result)
    summary["steps_requested"] = steps
    summary["subject"] = {"body_mass_kg": result.body_mass_kg, "mass_ratio": walker.mass_ratio,
                          "leg_length_ratio": walker.size_ratio, "parameters": walker.params.source}
    summary["target_speed_m_s"] = walker.settings["velocity"]["speed_target"]
    summary["period_s"] = walker.traj.period_s
    summary["fast_gait_share"] = walker.fast_gait_share  # of trajectories_fast.toml, blended in above the reference speed
    summary["slow_gait_share"] = walker.slow_gait_share  # of trajectories_slow.toml, below it
    if push is not None:
        summary["push"] = {"impulse_Ns": push.impulse_Ns, "onset_s": push.onset_s, "duration_s": push.duration_s,
                           "peak_force_N": push.peak_force_N}
    if not summary["fell"] and summary["steps"] < steps:  # no fall, but not the walk asked for either
        summary["fall_reason"] = (f"walked {summary['steps']} of {steps} steps in the {summary['duration_s']:.2f} s "
                                  "allowed (two cycles a step) without a fall being detected")
    reference = winter_available()
    if not reference:
        print("note: winter-normative-gait not found (set GAITSIM_DATA): figures and summary without Winter's values")
    winter = winter_reference_values() if reference else {}
    inputs = [DEFAULTS_FILE, *([settings_path] if settings_path else []), trajectories_path or DEFAULT_FILE,
              *([params_path] if params_path else []), *([start_gait_path] if start_gait_path else [])]
    with output_folder(target, inputs, job="gaitsim.walking.job.run_walk") as out:
        files = list(write_timeseries(result, out))
        (out / "walk_summary.json").write_text(json.dumps(_finite({**summary, "winter": winter}), indent=2,
                                                          allow_nan=False))
        files.append(out / "walk_summary.json")
        files += figures(walker, result, out, reference)
        if animate and len(result.time_s) > 1:
            files.append(animation(walker, result, out / "walk.gif"))
        files = [in_target(f, out, target) for f in files]
    print(format_summary(summary, winter))
    print("wrote " + ", ".join(str(f) for f in files) + f" and {target / 'run.json'}")
    return summary
