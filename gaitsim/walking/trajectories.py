"""Joint trajectories for walking: Fourier series fitted to Winter's hip, knee and ankle angles.

theta(s) = C0 + sum over k = 1..5 of A_k sin(2 pi k s) + B_k cos(2 pi k s), with s the gait phase in
cycles (0 at right heel contact). Both legs use the same coefficients, the left half a cycle later.

Sign conventions (ours, README): hip = thigh relative to the HAT, flexion positive (as Winter);
knee = shank relative to thigh, flexion NEGATIVE (Winter's is flexion positive: negated on load);
ankle = foot relative to shank, dorsiflexion positive (as Winter).

The swing-phase ankle rule (ours): a planar model has no hip abduction or pelvic drop to lift the
swing foot, so Winter's swing ankle can scuff. The ankle target gets a dorsiflexion bump
A sin^2(pi (s - s_to) / (1 - s_to)) over the swing (toe-off phase s_to to the next heel contact),
and A is the smallest multiple of `amplitude_step_deg` that gives the swing foot's spheres
`clearance_m` above the stance foot's lowest sphere through mid-swing (the middle 80 % of the
swing), checked with the model's own kinematics with the HAT upright (trunk_pitch 0). Heel contact itself is
untouched (the bump is zero there).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..core.datafolder import RecordingError, consecutive_frames, csv_rows, data_dir, read_table, read_text
from ..core.tomlfiles import finite_number, locate, read_toml

JOINTS = ("hip", "knee", "ankle")
HARMONICS = 5
DEFAULT_FILE = Path(__file__).resolve().parent.parent / "data" / "trajectories.toml"
# The default gait's companion for walks faster than its own speed (subject.for_speed, Walker)
FAST_FILE = DEFAULT_FILE.with_name("trajectories_fast.toml")
SLOW_FILE = DEFAULT_FILE.with_name("trajectories_slow.toml")  # and slower (searched for 0.8 m/s)
START_FILE = DEFAULT_FILE.with_name("trajectories_start.toml")  # the start gait (starting.py)
# The Fourier fit to Winter's angles (`gaitsim fit-trajectories`): the default gait until the
# human-like gait searched from it became the default (issue 9); walked with walk_winter_fit.toml
WINTER_FIT_FILE = DEFAULT_FILE.with_name("trajectories_winter_fit.toml")
SOURCES = ("winter-normative-gait", "winter-appendix-a")


# Physical ranges a gait cycle's figures must lie in, wide enough for any human gait: a stride lasts
# 1.0-1.2 s in normal walking (Winter's 1.14 s), about 2.5 s in the slowest walks and 0.6 s (0.45 s
# sprinting) in running. Beyond them a period is a unit slip (ms) or a typo, and the walker would
# run (1e-9 s: a walk over before its first step, reported as not fallen). Speeds: no human gait
# exceeds 13 m/s.
PERIOD_RANGE_S = (0.3, 3.0)
SPEED_MAX_M_S = 13.0


class TrajectoryFileError(ValueError):
    """A trajectory file is malformed; the message names the file and the field."""


@dataclass
class ReferenceGait:
    """Joint angles over one cycle (ours, rad) at phases s in [0, 1), with the cycle's timing."""
    source: str
    phase: np.ndarray
    angles: dict[str, np.ndarray]
    period_s: float
    speed_m_s: float
    toe_off_phase: float


def load_reference(source: str = "winter-normative-gait", root: Path | None = None) -> ReferenceGait:
    root = Path(root) if root is not None else data_dir()
    if source == "winter-normative-gait":
        path = root / source / "Winter_normal.csv"
        phase, hip, knee, ankle, period, speed = read_winter_normal(path)
        toe_off = 0.62  # Winter's normal cadence: toe-off at about 62 % of the cycle
    elif source == "winter-appendix-a":
        path = root / source / "A4_joint_angular_kinematics.csv"
        a, lines = read_table(path, ("frame", "time_s") + tuple(f"{j}_theta_deg" for j in JOINTS),
                              "a table of Winter's Appendix A")
        consecutive_frames(a["frame"], lines, path, last=97)
        # One right stride, heel contact frame 28 to heel contact frame 97 (PROVENANCE.md).
        sel = (a["frame"] >= 28) & (a["frame"] < 97)
        t = a["time_s"][sel]
        period = float(a["time_s"][96] - t[0])
        if not PERIOD_RANGE_S[0] <= period <= PERIOD_RANGE_S[1]:
            raise RecordingError(f"{path}: column 'time_s': frames 28 to 97 span {period:g} s, not a stride "
                                 f"({PERIOD_RANGE_S[0]:g}-{PERIOD_RANGE_S[1]:g} s)")
        phase = (t - t[0]) / period
        hip, knee, ankle = (a[f"{j}_theta_deg"][sel] for j in JOINTS)
        speed = 1.42  # DESIGN.md section 4: about 1.41 m per 0.99 s stride
        toe_off = float((a["time_s"][69] - t[0]) / period)  # TOR frame 70
    else:
        raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
    if np.any(np.diff(phase) <= 0):
        raise RecordingError(f"{path}: the gait phase (time) must increase through the cycle")
    angles = {"hip": np.radians(hip), "knee": -np.radians(knee), "ankle": np.radians(ankle)}
    return ReferenceGait(source, phase, angles, period, speed, toe_off)


def read_winter_normal(path: Path):
    """Winter's normal-cadence table (winter-normative-gait/Winter_normal.csv): the phase (cycles,
    0 to 0.98), hip, knee and ankle angles (Winter's signs, deg), the cycle's period (s) and speed
    (m/s). A copy cut short, a row short of fields or a value that is not a number is refused,
    naming the line."""
    text = read_text(path, RecordingError, "Winter's normal-cadence table")
    lines = text.splitlines()
    if text and not text.endswith(("\n", "\r")):
        raise RecordingError(f"{path}, line {len(lines)}: the last line has no line end: is the file cut short?")
    rows = csv_rows(lines, path)
    if len(rows) < 7:
        raise RecordingError(f"{path}: {len(rows)} lines; the table has 6 header lines, then the cycle")

    def header_value(n, label, unit, low, high):
        row = rows[n - 1]
        if not row or not row[0].strip().startswith(label) or len(row) < 3:
            raise RecordingError(f"{path}, line {n}: expected '{label} ..., value' in the third field")
        try:
            v = float(row[2])
        except ValueError:
            raise RecordingError(f"{path}, line {n}: {label}: {row[2]!r} is not a number") from None
        if not low <= v <= high:
            raise RecordingError(f"{path}, line {n}: {label} {v:g} {unit} lies outside {low:g}-{high:g} {unit}")
        return v

    period = header_value(2, "Gait cycle duration", "s", *PERIOD_RANGE_S)
    speed = header_value(3, "Walking speed", "m/s", 1e-3, SPEED_MAX_M_S)
    width = len(rows[4])
    table = []
    for n, row in enumerate(rows[6:], start=7):
        if not "".join(row).strip(", "):
            continue
        if len(row) != width:
            raise RecordingError(f"{path}, line {n}: {len(row)} fields, the header row has {width}: "
                                 "is the file cut short?")
        values = []
        for i, name in ((1, "%gait cycle"), (4, "hip angle"), (5, "knee angle"), (6, "ankle angle")):
            try:
                values.append(float(row[i]))
            except ValueError:
                raise RecordingError(f"{path}, line {n}: column '{name}': {row[i]!r} is not a number") from None
            if not np.isfinite(values[-1]):
                raise RecordingError(f"{path}, line {n}: column '{name}': {row[i]!r} is not a finite number")
        table.append(values)
    table = np.array(table).reshape(-1, 4)
    # The table ends at 100 %, a repeat of 0 %: without it the cycle is cut short.
    if len(table) < 3 or table[0, 0] != 0.0 or table[-1, 0] != 100.0:
        span = f"{table[0, 0]:g} to {table[-1, 0]:g} %" if len(table) else "no rows"
        raise RecordingError(f"{path}: the gait cycle runs {span}; the table holds 0 to 100 %: is the file cut short?")
    table = table[:-1]
    return table[:, 0] / 100.0, table[:, 1], table[:, 2], table[:, 3], period, speed


def design_matrix(phase: np.ndarray, harmonics: int = HARMONICS) -> np.ndarray:
    cols = [np.ones_like(phase)]
    for k in range(1, harmonics + 1):
        cols += [np.sin(2 * np.pi * k * phase), np.cos(2 * np.pi * k * phase)]
    return np.column_stack(cols)


@dataclass
class FourierSeries:
    """C0, then (A_k, B_k) for k = 1..n, in radians."""
    c0: float
    a: np.ndarray
    b: np.ndarray

    @classmethod
    def fit(cls, phase: np.ndarray, values: np.ndarray, harmonics: int = HARMONICS) -> "FourierSeries":
        coef = np.linalg.lstsq(design_matrix(phase, harmonics), values, rcond=None)[0]
        return cls(float(coef[0]), coef[1::2].copy(), coef[2::2].copy())

    def __call__(self, phase, derivative: int = 0) -> np.ndarray:
        """theta(s), or its derivative d^n theta / ds^n (per cycle^n)."""
        s = np.asarray(phase, dtype=float)
        out = np.full_like(s, self.c0 if derivative == 0 else 0.0)
        for k, (a, b) in enumerate(zip(self.a, self.b), start=1):
            w = 2 * np.pi * k
            sin, cos = np.sin(w * s), np.cos(w * s)
            if derivative == 0:
                out = out + a * sin + b * cos
            elif derivative == 1:
                out = out + w * (a * cos - b * sin)
            elif derivative == 2:
                out = out - w * w * (a * sin + b * cos)
            else:
                raise ValueError("derivative must be 0, 1 or 2")
        return out

    def vector(self) -> np.ndarray:
        """[C0, A1, B1, ..., A5, B5]: the layout the C controller reads."""
        v = [self.c0]
        for a, b in zip(self.a, self.b):
            v += [a, b]
        return np.array(v)


@dataclass
class Trajectories:
    series: dict[str, FourierSeries]
    period_s: float
    speed_m_s: float
    toe_off_phase: float
    source: str
    swing_ankle_bump_deg: float = 0.0

    @property
    def coefficient_count(self) -> int:
        """How many Fourier coefficients the three joints hold together (33 for five harmonics)."""
        return sum(1 + 2 * len(s.a) for s in self.series.values())

    def changed(self, x, scale: float) -> "Trajectories":
        """These trajectories with every coefficient moved by scale x (x in the C layout, joint by
        joint: C0, A1, B1, ...; the searches for the start and stopping gaits move them so)."""
        series, i = {}, 0
        for j in JOINTS:
            s = self.series[j]
            n = 1 + 2 * len(s.a)
            v = s.vector() + scale * np.asarray(x[i:i + n], dtype=float)
            series[j] = replace(s, c0=float(v[0]), a=v[1::2].copy(), b=v[2::2].copy())
            i += n
        return replace(self, series=series)

    def angles(self, phase, side: str = "right", derivative: int = 0) -> dict[str, np.ndarray]:
        shift = 0.0 if side == "right" else 0.5
        return {j: self.series[j](np.asarray(phase) + shift, derivative) for j in JOINTS}

    def write(self, path: str | Path, command: str, digits: int = 9) -> Path:
        """The file `load_trajectories` reads; digits=17 keeps every float exactly (a search's result)."""
        path = Path(path)
        lines = [
            "# Joint trajectories for walking: five-term Fourier series in radians over the gait phase s",
            "# (cycles, 0 at right heel contact); theta(s) = C0 + sum_k A_k sin(2 pi k s) + B_k cos(2 pi k s).",
            "# Our signs: hip flexion +, knee flexion -, ankle dorsiflexion +. Left leg: s + 0.5.",
            f"# Reproduce: {command}",
            "",
            f'source = "{self.source}"',
            f"period_s = {self.period_s:.{17 if digits >= 17 else 6}g}",  # a search's start may be a scaled period
            f"speed_m_s = {self.speed_m_s:.6g}",
            f"toe_off_phase = {self.toe_off_phase:.6g}",
            f"swing_ankle_bump_deg = {self.swing_ankle_bump_deg:.6g}  # the swing-phase ankle rule's amplitude",
            "",
        ]
        for j in JOINTS:
            s = self.series[j]
            lines += [f"[{j}]", f"C0 = {s.c0:.{digits}g}",
                      "A = [" + ", ".join(f"{v:.{digits}g}" for v in s.a) + "]",
                      "B = [" + ", ".join(f"{v:.{digits}g}" for v in s.b) + "]", ""]
        from ..core.outputs import write_file_atomically

        return write_file_atomically(path, "\n".join(lines))


def load_trajectories(path: str | Path | None = None) -> Trajectories:
    """Read a trajectory file (default: the committed fit); every problem names the file, the line
    and the field."""
    path = Path(path) if path is not None else DEFAULT_FILE
    data = read_toml(path, TrajectoryFileError, "trajectories")

    def number(table, key, where, positive=False, nonneg=False):
        if key not in table:
            raise TrajectoryFileError(f"{path}: missing field '{where}{key}'")
        return finite_number(table[key], str(path), f"{where}{key}", TrajectoryFileError, positive, nonneg)

    series = {}
    for j in JOINTS:
        t = data.get(j)
        if t is None:
            raise TrajectoryFileError(f"{path}: missing table [{j}]")
        if not isinstance(t, dict):
            raise TrajectoryFileError(f"{locate(path, j)}: [{j}] must be a table, got {t!r}")
        extra = sorted(set(t) - {"C0", "A", "B"})
        if extra:
            raise TrajectoryFileError(f"{locate(path, f'{j}.{extra[0]}')}: [{j}]: unknown field(s) {extra}; "
                                      "expected C0, A, B")
        c0 = number(t, "C0", f"{j}.")
        ab = []
        for key in ("A", "B"):
            v = t.get(key)
            if not isinstance(v, list) or len(v) != HARMONICS:
                raise TrajectoryFileError(f"{locate(path, f'{j}.{key}')}: field '{j}.{key}' must be a list of "
                                          f"{HARMONICS} numbers, got {v!r}")
            for i, x in enumerate(v):
                finite_number(x, str(path), f"{j}.{key}[{i}]", TrajectoryFileError)
            ab.append(np.array(v, dtype=float))
        series[j] = FourierSeries(c0, *ab)
        # Relative joint angles beyond half a turn are no gait: coefficients in degrees, or a typo.
        s = np.linspace(0.0, 1.0, 200, endpoint=False)
        with np.errstate(over="ignore", invalid="ignore"):  # a coefficient of 1e308 overflows: said below
            theta = series[j](s)
        worst = int(np.argmax(np.nan_to_num(np.abs(theta), nan=np.inf)))
        if not abs(theta[worst]) <= np.pi:
            with np.errstate(over="ignore"):
                deg = np.degrees(theta[worst])
            raise TrajectoryFileError(f"{locate(path, j)}: [{j}]: the series reaches {theta[worst]:.4g} rad "
                                      f"({deg:.4g} deg) at phase {s[worst]:.3f}; a joint angle "
                                      "stays within +-pi rad: coefficients in degrees? The file wants radians")
    known = set(JOINTS) | {"source", "period_s", "speed_m_s", "toe_off_phase", "swing_ankle_bump_deg"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise TrajectoryFileError(f"{locate(path, unknown[0])}: unknown field(s) {unknown}; expected {sorted(known)}")
    toe_off = number(data, "toe_off_phase", "")
    if not 0.3 < toe_off < 0.9:
        raise TrajectoryFileError(f"{locate(path, 'toe_off_phase')}: field 'toe_off_phase' must lie in (0.3, 0.9), "
                                  f"got {toe_off}")
    period = number(data, "period_s", "", positive=True)
    low, high = PERIOD_RANGE_S
    if not low <= period <= high:
        raise TrajectoryFileError(f"{locate(path, 'period_s')}: field 'period_s' = {period:g} s is not a gait cycle: "
                                  f"a stride lasts {low:g} to {high:g} s (normal walking: about 1.1 s)")
    speed = number(data, "speed_m_s", "", positive=True)
    if speed > SPEED_MAX_M_S:
        raise TrajectoryFileError(f"{locate(path, 'speed_m_s')}: field 'speed_m_s' = {speed:g} m/s exceeds any "
                                  f"human gait ({SPEED_MAX_M_S:g} m/s)")
    source = data.get("source", "")
    if not isinstance(source, str):
        raise TrajectoryFileError(f"{locate(path, 'source')}: field 'source' must be a string, got {source!r}")
    bump = number(data, "swing_ankle_bump_deg", "", nonneg=True)  # a dorsiflexion by the rule's definition
    return Trajectories(series, period, speed, toe_off, source, bump)


def swing_bump(phase: np.ndarray, toe_off: float) -> np.ndarray:
    """0 in stance, sin^2 rising and falling over the swing (the swing-phase ankle rule's shape)."""
    s = np.mod(phase, 1.0)
    w = (s - toe_off) / (1.0 - toe_off)
    return np.where(s >= toe_off, np.sin(np.pi * np.clip(w, 0, 1)) ** 2, 0.0)


def swing_clearance(traj: Trajectories, model, params, trunk_pitch: float = 0.0, n: int = 80) -> float:
    """Least height (m) of the swing foot's spheres above the stance foot's lowest sphere through
    mid-swing (middle 80 % of the right swing), from the model's kinematics."""
    s = traj.toe_off_phase + (1 - traj.toe_off_phase) * np.linspace(0.1, 0.9, n)
    right, left = traj.angles(s, "right"), traj.angles(s, "left")
    lowest = np.inf
    heel = {side: [model.contact_names.index(f"{c}_{side}") for c in ("heel", "metatarsal")] for side in "rl"}
    for i in range(n):
        x = model.state(trunk_pitch=trunk_pitch, hip_y=1.0,
                        hip_r=right["hip"][i], knee_r=right["knee"][i], ankle_r=right["ankle"][i],
                        hip_l=left["hip"][i], knee_l=left["knee"][i], ankle_l=left["ankle"][i])
        clear = model.sphere_clearances(x, params)
        lowest = min(lowest, clear[heel["r"]].min() - clear[heel["l"]].min())
    return float(lowest)


def fit_trajectories(source: str = "winter-normative-gait", model=None, params=None, clearance_m: float = 0.01,
                     amplitude_step_deg: float = 0.5, max_amplitude_deg: float = 30.0,
                     trunk_pitch: float = 0.0, root: Path | None = None) -> tuple[Trajectories, dict]:
    """Fourier fit of the reference gait with the swing-phase ankle rule; returns the trajectories
    and a report (fit RMS per joint in degrees, the bump amplitude, the clearance reached)."""
    from ..core.model import load_model

    ref = load_reference(source, root)
    model = model or load_model("gait2d")
    params = params if params is not None else model.default_parameters()
    bump = swing_bump(ref.phase, ref.toe_off_phase)
    amplitude, traj = 0.0, None
    for step in range(int(max_amplitude_deg / amplitude_step_deg) + 1):
        amplitude = step * amplitude_step_deg
        series = {j: FourierSeries.fit(ref.phase, ref.angles[j] + (np.radians(amplitude) * bump if j == "ankle" else 0))
                  for j in JOINTS}
        traj = Trajectories(series, ref.period_s, ref.speed_m_s, ref.toe_off_phase, source, amplitude)
        reached = swing_clearance(traj, model, params, trunk_pitch)
        if reached >= clearance_m:
            break
    else:
        raise RuntimeError(f"no ankle bump up to {max_amplitude_deg} deg gives {clearance_m * 1e3:.0f} mm of swing "
                           f"clearance (reached {reached * 1e3:.1f} mm)")
    rms = {}
    for j in JOINTS:
        target = ref.angles[j] + (np.radians(amplitude) * bump if j == "ankle" else 0)
        rms[j] = float(np.degrees(np.sqrt(np.mean((traj.series[j](ref.phase) - target) ** 2))))
    report = {"source": source, "samples": int(len(ref.phase)), "fit_rms_deg": rms,
              "swing_ankle_bump_deg": amplitude, "swing_clearance_mm": 1e3 * reached,
              "period_s": ref.period_s, "speed_m_s": ref.speed_m_s}
    return traj, report
