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

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.datafolder import RecordingError, data_dir
from ..core.tomlfiles import finite_number, read_toml

JOINTS = ("hip", "knee", "ankle")
HARMONICS = 5
DEFAULT_FILE = Path(__file__).resolve().parent.parent / "data" / "trajectories.toml"
SOURCES = ("winter-normative-gait", "winter-appendix-a")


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
        lines = path.read_text(encoding="utf-8-sig").splitlines()
        period = float(lines[1].split(",")[2])
        speed = float(lines[2].split(",")[2])
        rows = [r.split(",") for r in lines[6:] if r.strip(", ")]
        table = np.array([[float(r[1]), float(r[4]), float(r[5]), float(r[6])] for r in rows])
        table = table[table[:, 0] < 100.0]  # 100 % repeats 0 %: one period, no duplicate
        phase, hip, knee, ankle = table[:, 0] / 100.0, table[:, 1], table[:, 2], table[:, 3]
        toe_off = 0.62  # Winter's normal cadence: toe-off at about 62 % of the cycle
    elif source == "winter-appendix-a":
        path = root / source / "A4_joint_angular_kinematics.csv"
        a = np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
        # One right stride, heel contact frame 28 to heel contact frame 97 (PROVENANCE.md).
        sel = (a["frame"] >= 28) & (a["frame"] < 97)
        t = a["time_s"][sel].astype(float)
        t_next = float(a["time_s"][a["frame"] == 97][0])
        period = t_next - t[0]
        phase = (t - t[0]) / period
        hip, knee, ankle = (a[f"{j}_theta_deg"][sel].astype(float) for j in JOINTS)
        speed = 1.42  # DESIGN.md section 4: about 1.41 m per 0.99 s stride
        toe_off = float((a["time_s"][a["frame"] == 70][0] - t[0]) / period)  # TOR frame 70
    else:
        raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
    angles = {"hip": np.radians(hip), "knee": -np.radians(knee), "ankle": np.radians(ankle)}
    for name, v in angles.items():
        if not np.all(np.isfinite(v)):
            raise RecordingError(f"{path}: {name} angle has missing values")
    return ReferenceGait(source, phase, angles, period, speed, toe_off)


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

    def angles(self, phase, side: str = "right", derivative: int = 0) -> dict[str, np.ndarray]:
        shift = 0.0 if side == "right" else 0.5
        return {j: self.series[j](np.asarray(phase) + shift, derivative) for j in JOINTS}

    def write(self, path: str | Path, command: str) -> Path:
        path = Path(path)
        lines = [
            "# Joint trajectories for walking: five-term Fourier series in radians over the gait phase s",
            "# (cycles, 0 at right heel contact); theta(s) = C0 + sum_k A_k sin(2 pi k s) + B_k cos(2 pi k s).",
            "# Our signs: hip flexion +, knee flexion -, ankle dorsiflexion +. Left leg: s + 0.5.",
            f"# Reproduce: {command}",
            "",
            f'source = "{self.source}"',
            f"period_s = {self.period_s:.6g}",
            f"speed_m_s = {self.speed_m_s:.6g}",
            f"toe_off_phase = {self.toe_off_phase:.6g}",
            f"swing_ankle_bump_deg = {self.swing_ankle_bump_deg:.6g}  # the swing-phase ankle rule's amplitude",
            "",
        ]
        for j in JOINTS:
            s = self.series[j]
            lines += [f"[{j}]", f"C0 = {s.c0:.9g}",
                      "A = [" + ", ".join(f"{v:.9g}" for v in s.a) + "]",
                      "B = [" + ", ".join(f"{v:.9g}" for v in s.b) + "]", ""]
        path.write_text("\n".join(lines))
        return path


def load_trajectories(path: str | Path | None = None) -> Trajectories:
    """Read a trajectory file (default: the committed fit); every problem names the file and field."""
    path = Path(path) if path is not None else DEFAULT_FILE
    data = read_toml(path, TrajectoryFileError, "trajectories")

    def number(table, key, where, positive=False):
        if key not in table:
            raise TrajectoryFileError(f"{path}: missing field '{where}{key}'")
        return finite_number(table[key], str(path), f"{where}{key}", TrajectoryFileError, positive)

    series = {}
    for j in JOINTS:
        t = data.get(j)
        if not isinstance(t, dict):
            raise TrajectoryFileError(f"{path}: missing table [{j}]")
        c0 = number(t, "C0", f"{j}.")
        ab = []
        for key in ("A", "B"):
            v = t.get(key)
            if not isinstance(v, list) or len(v) != HARMONICS:
                raise TrajectoryFileError(f"{path}: field '{j}.{key}' must be a list of {HARMONICS} numbers, got {v!r}")
            for i, x in enumerate(v):
                finite_number(x, str(path), f"{j}.{key}[{i}]", TrajectoryFileError)
            ab.append(np.array(v, dtype=float))
        series[j] = FourierSeries(c0, *ab)
    toe_off = number(data, "toe_off_phase", "")
    if not 0.3 < toe_off < 0.9:
        raise TrajectoryFileError(f"{path}: field 'toe_off_phase' must lie in (0.3, 0.9), got {toe_off}")
    return Trajectories(series, number(data, "period_s", "", True), number(data, "speed_m_s", "", True),
                        toe_off, str(data.get("source", "")), number(data, "swing_ankle_bump_deg", ""))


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
