"""Foot recordings: one stance of measured ankle kinematics and ground reactions, in one format.

The format (gaitsim foot recording v1) is a CSV per stance, comment lines first, then a header row:

    # gaitsim foot recording v1
    # body_mass_kg: 56.7
    # side: right
    # source: free text
    time_s,ankle_x_m,ankle_y_m,foot_angle_rad,grf_x_N,grf_y_N,cop_x_m

SI units; x forward (walking direction), y up. `foot_angle_rad` is the angle of the line from the
heel to the metatarsal head above the horizontal, counter-clockwise positive (toe up is positive).
`grf_*` is the ground's force on the foot. `cop_x_m` is optional; extra columns are kept and
ignored. An optional header `# ground_velocity_x_m_s: v` gives a treadmill belt's velocity in the
recording's frame (negative when it runs backwards): contact laws need the slip against the belt.
The loaders in datasets.py turn the recordings in ../shared/data into this format (each loader's
docstring says how its stances are cut); `gaitsim recordings export` writes them out.
"""
from __future__ import annotations

import csv
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.datafolder import RecordingError

FORMAT_LINE = "# gaitsim foot recording v1"
REQUIRED = ("time_s", "ankle_x_m", "ankle_y_m", "foot_angle_rad", "grf_x_N", "grf_y_N")
OPTIONAL = ("cop_x_m",)
MAX_FORCE_N_PER_KG = 30.0  # about 3 body weights: walking and running stay well below
MAX_POSITION_M = 20.0  # a lab; centimetres would read as hundreds


@dataclass
class FootRecording:
    name: str
    body_mass_kg: float
    side: str
    source: str
    time_s: np.ndarray
    ankle_x_m: np.ndarray
    ankle_y_m: np.ndarray
    foot_angle_rad: np.ndarray
    grf_x_N: np.ndarray
    grf_y_N: np.ndarray
    cop_x_m: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)  # what the loader did (gaps filled, rows dropped, ...)
    ground_velocity_x_m_s: float = 0.0  # a treadmill belt's velocity (negative: moving backwards)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    def columns(self) -> dict[str, np.ndarray]:
        cols = {k: getattr(self, k) for k in REQUIRED}
        if self.cop_x_m is not None:
            cols["cop_x_m"] = self.cop_x_m
        return cols

    def validate(self, where: str | None = None) -> None:
        validate_columns(self.columns(), self.body_mass_kg, where or self.name)

    def write(self, path: str | Path) -> Path:
        path = Path(path)
        self.validate(str(path))
        cols = {**self.columns(), **self.extra}
        with path.open("w", newline="") as f:
            f.write(f"{FORMAT_LINE}\n# body_mass_kg: {self.body_mass_kg:g}\n# side: {self.side}\n"
                    f"# source: {self.source}\n")
            if self.ground_velocity_x_m_s:
                f.write(f"# ground_velocity_x_m_s: {self.ground_velocity_x_m_s:.6g}\n")
            for note in self.notes:
                f.write(f"# note: {note}\n")
            w = csv.writer(f)
            w.writerow(list(cols))
            for row in zip(*cols.values()):
                w.writerow([f"{v:.9g}" for v in row])
        return path


def validate_columns(cols: dict[str, np.ndarray], body_mass_kg: float, where: str) -> None:
    for name in REQUIRED:
        if name not in cols:
            raise RecordingError(f"{where}: missing column '{name}' (required: {', '.join(REQUIRED)})")
    n = len(cols["time_s"])
    if n < 3:
        raise RecordingError(f"{where}: column 'time_s' has {n} rows; a stance needs at least 3")
    for name, values in cols.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            rows = ", ".join(str(i + 1) for i in bad[:5]) + (" ..." if bad.size > 5 else "")
            raise RecordingError(f"{where}: column '{name}' has {bad.size} NaN or infinite value(s), at data rows {rows}")
    steps = np.diff(cols["time_s"])
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0)) + 2
        raise RecordingError(f"{where}: column 'time_s' must increase, but does not at data row {i}")
    if not (math.isfinite(body_mass_kg) and 20.0 <= body_mass_kg <= 300.0):
        raise RecordingError(f"{where}: header 'body_mass_kg' = {body_mass_kg} is not a plausible body mass (20-300 kg)")
    for name in ("grf_x_N", "grf_y_N"):
        peak = float(np.max(np.abs(cols[name])))
        if peak > MAX_FORCE_N_PER_KG * body_mass_kg:
            raise RecordingError(f"{where}: column '{name}' peaks at {peak:.4g} N, {peak / body_mass_kg:.1f} N/kg for "
                                 f"{body_mass_kg:g} kg: implausible for walking (wrong units, or kN per kg?)")
    for name in ("ankle_x_m", "ankle_y_m", "cop_x_m"):
        if name in cols:
            peak = float(np.max(np.abs(cols[name])))
            if peak > MAX_POSITION_M:
                raise RecordingError(f"{where}: column '{name}' reaches {peak:.4g} m: positions in cm or mm? "
                                     "The format wants metres")
    if float(np.max(np.abs(cols["foot_angle_rad"]))) > math.pi:
        raise RecordingError(f"{where}: column 'foot_angle_rad' exceeds pi: degrees? The format wants radians")
    if float(np.max(cols["grf_y_N"])) < 0.2 * 9.81 * body_mass_kg:
        warnings.warn(f"{where}: column 'grf_y_N' never reaches 0.2 body weights: is this a stance, and is +y up?",
                      stacklevel=3)


def read_recording(path: str | Path) -> FootRecording:
    """Read a gaitsim foot recording v1; every problem names the file and the column."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read recording: {exc.strerror}") from None
    if not lines or lines[0].strip() != FORMAT_LINE:
        raise RecordingError(f"{path}: first line must be '{FORMAT_LINE}'")
    header: dict[str, str] = {}
    notes = []
    i = 0
    while i < len(lines) and lines[i].startswith("#"):
        text = lines[i][1:].strip()
        if ":" in text:
            key, value = (s.strip() for s in text.split(":", 1))
            if key == "note":
                notes.append(value)
            else:
                header[key] = value
        i += 1
    for key in ("body_mass_kg", "side"):
        if key not in header:
            raise RecordingError(f"{path}: missing header line '# {key}: ...'")
    try:
        mass = float(header["body_mass_kg"])
    except ValueError:
        raise RecordingError(f"{path}: header 'body_mass_kg' must be a number, got {header['body_mass_kg']!r}") from None
    if header["side"] not in ("left", "right"):
        raise RecordingError(f"{path}: header 'side' must be 'left' or 'right', got {header['side']!r}")
    try:
        ground_v = float(header.get("ground_velocity_x_m_s", 0.0))
    except ValueError:
        raise RecordingError(f"{path}: header 'ground_velocity_x_m_s' must be a number") from None
    rows = list(csv.reader(lines[i:]))
    if not rows:
        raise RecordingError(f"{path}: no header row after the comment lines")
    names = [n.strip() for n in rows[0]]
    data = {n: [] for n in names}
    for r, row in enumerate(rows[1:], start=1):
        if not row:
            continue
        if len(row) != len(names):
            raise RecordingError(f"{path}: data row {r} has {len(row)} fields, the header {len(names)}")
        for n, v in zip(names, row):
            try:
                data[n].append(float(v) if v.strip() else math.nan)
            except ValueError:
                raise RecordingError(f"{path}: column '{n}', data row {r}: {v!r} is not a number") from None
    cols = {n: np.array(v) for n, v in data.items()}
    validate_columns({k: v for k, v in cols.items() if k in REQUIRED + OPTIONAL}, mass, str(path))
    extra = {k: v for k, v in cols.items() if k not in REQUIRED + OPTIONAL}
    return FootRecording(path.stem, mass, header["side"], header.get("source", ""), *(cols[k] for k in REQUIRED),
                         cols.get("cop_x_m"), extra, notes, ground_v)
