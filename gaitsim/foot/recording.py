"""Foot recordings: one stance of measured ankle kinematics and ground reactions, in one format.

The format (gaitsim foot recording v1) is a CSV per stance, comment lines first, then a header row:

    # gaitsim foot recording v1
    # body_mass_kg: 56.7
    # side: right
    # source: free text
    time_s,ankle_x_m,ankle_y_m,foot_angle_rad,grf_x_N,grf_y_N,cop_x_m

SI units; x forward (walking direction), y up. A column may instead declare another unit in its
name's suffix (grf_y_kN, ankle_x_mm, ankle_x_cm, time_ms, foot_angle_deg): it is converted to the
SI column on load, with a note. `foot_angle_rad` is the angle of the line from the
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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.datafolder import RecordingError, csv_rows, parse_float, read_text

FORMAT_LINE = "# gaitsim foot recording v1"
REQUIRED = ("time_s", "ankle_x_m", "ankle_y_m", "foot_angle_rad", "grf_x_N", "grf_y_N")
OPTIONAL = ("cop_x_m",)
MAX_FORCE_N_PER_KG = 30.0  # about 3 body weights: walking and running stay well below
MAX_POSITION_M = 20.0  # a lab; centimetres would read as hundreds
# Labs leave the COP blank where the vertical force is too small to define it (it is a moment
# divided by that force). Blanks are accepted below this share of body weight and refused above,
# where a missing COP is a lost sample, not an undefined one.
COP_UNDEFINED_BELOW_BW = 0.2
MAX_BELT_SPEED_M_S = 15.0  # a sprint
KNOWN_HEADERS = ("body_mass_kg", "side", "source", "subject", "ground_velocity_x_m_s")
# A stance carries the body: walking peaks at 1-1.3 body weights. A recording that never reaches
# this share is no stance, or its forces are not newtons (kN reads as a thousandth of a body weight).
MIN_STANCE_LOAD_BW = 0.2
MIN_SAMPLES = 10
SAMPLE_INTERVAL_S = (1e-4, 0.1)
MAX_DURATION_S = 60.0  # a stance with its swing margins lasts about a second; milliseconds read as minutes
UNIT_ALTERNATIVES = {"N": {"kN": 1e3}, "m": {"mm": 1e-3, "cm": 1e-2}, "s": {"ms": 1e-3}, "rad": {"deg": math.pi / 180}}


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
    cop_x_m: np.ndarray | None = None  # NaN where the vertical force is too small to define it
    extra: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)  # what the loader did (gaps filled, rows dropped, ...)
    ground_velocity_x_m_s: float = 0.0  # a treadmill belt's velocity (negative: moving backwards)
    subject: str = ""  # stances of one subject share physics in a fit; empty: the recording is its own
    meta: dict = field(default_factory=dict)  # other header lines, kept as text (e.g. the lab's chain: chain.py)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def subject_key(self) -> str:
        """The subject this stance belongs to: the `# subject:` header, else the recording itself."""
        return self.subject or self.name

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
            if self.subject:
                f.write(f"# subject: {self.subject}\n")
            if self.ground_velocity_x_m_s:
                f.write(f"# ground_velocity_x_m_s: {self.ground_velocity_x_m_s:.6g}\n")
            for key, value in self.meta.items():
                f.write(f"# {key}: {value}\n")
            for note in self.notes:
                f.write(f"# note: {note}\n")
            w = csv.writer(f)
            w.writerow(list(cols))
            for row in zip(*cols.values()):
                w.writerow([f"{v:.9g}" if math.isfinite(v) else "" for v in row])
        return path


def _where_rows(where: str, rows: np.ndarray, row_lines: np.ndarray | None) -> str:
    """'FILE, line 12' (or 'NAME, data row 3' when the file's lines are not known) for the first
    offending row, with how many more there are."""
    first = int(rows[0])
    at = f"line {int(row_lines[first])}" if row_lines is not None else f"data row {first + 1}"
    more = f" (and {rows.size - 1} more row(s))" if rows.size > 1 else ""
    return f"{where}, {at}{more}"


def validate_columns(cols: dict[str, np.ndarray], body_mass_kg: float, where: str,
                     row_lines: np.ndarray | None = None) -> None:
    """Refuse what cannot be a stance in SI units; row_lines (the file's line number of each data
    row) lets the messages point at a line of the file."""
    for name in REQUIRED:
        if name not in cols:
            raise RecordingError(f"{where}: missing column '{name}' (required: {', '.join(REQUIRED)})")
    n = len(cols["time_s"])
    if n < MIN_SAMPLES:  # the fits' splines and filters need a handful of samples per stance
        raise RecordingError(f"{where}: column 'time_s' has {n} rows; a stance needs at least {MIN_SAMPLES}")
    if not (math.isfinite(body_mass_kg) and 20.0 <= body_mass_kg <= 300.0):
        raise RecordingError(f"{where}: header 'body_mass_kg' = {body_mass_kg} is not a plausible body mass (20-300 kg)")
    weight = 9.81 * body_mass_kg
    for name, values in cols.items():
        bad = ~np.isfinite(values)
        if name == "cop_x_m":
            bad &= ~(cols["grf_y_N"] < COP_UNDEFINED_BELOW_BW * weight)  # blank where the COP is undefined
            if bad.any():
                rows = np.flatnonzero(bad)
                raise RecordingError(
                    f"{_where_rows(where, rows, row_lines)}: column 'cop_x_m' is blank or not finite under load "
                    f"(grf_y_N = {cols['grf_y_N'][rows[0]]:.4g} N); blanks are accepted only below "
                    f"{COP_UNDEFINED_BELOW_BW:g} body weights, where the COP is undefined")
            continue
        if bad.any():
            raise RecordingError(f"{_where_rows(where, np.flatnonzero(bad), row_lines)}: column '{name}' is blank, "
                                 "NaN or infinite")
    t = cols["time_s"]
    if np.any(t[1:] <= t[:-1]):  # not np.diff: huge times would overflow it
        i = int(np.argmax(t[1:] <= t[:-1])) + 1
        raise RecordingError(f"{_where_rows(where, np.array([i]), row_lines)}: column 'time_s' must increase, "
                             f"but goes from {t[i - 1]:.9g} to {t[i]:.9g}")
    if float(t[-1]) - float(t[0]) > MAX_DURATION_S:  # Python floats: no overflow warning
        raise RecordingError(f"{where}: column 'time_s' spans {t[0]:.6g} to {t[-1]:.6g}: a stance lasts about a "
                             f"second (at most {MAX_DURATION_S:g} s here): time in ms? The format wants seconds; "
                             "name the column 'time_ms' to have it converted")
    dt = float(np.median(np.diff(t)))
    if not SAMPLE_INTERVAL_S[0] <= dt <= SAMPLE_INTERVAL_S[1]:
        raise RecordingError(f"{where}: column 'time_s' is sampled every {dt:.3g} s; a lab samples a stance every "
                             f"{SAMPLE_INTERVAL_S[0]:g} to {SAMPLE_INTERVAL_S[1]:g} s (10 kHz to 10 Hz): time in other "
                             "units? The format wants seconds")
    for name in ("grf_x_N", "grf_y_N"):
        peak = float(np.max(np.abs(cols[name])))
        if peak > MAX_FORCE_N_PER_KG * body_mass_kg:
            raise RecordingError(f"{where}: column '{name}' peaks at {peak:.4g} N, {peak / body_mass_kg:.1f} N/kg for "
                                 f"{body_mass_kg:g} kg: implausible for walking (wrong units, or kN per kg?)")
    for name in ("ankle_x_m", "ankle_y_m", "cop_x_m"):
        if name in cols:
            peak = float(np.nanmax(np.abs(cols[name]))) if np.isfinite(cols[name]).any() else 0.0
            if peak > MAX_POSITION_M:
                raise RecordingError(f"{where}: column '{name}' reaches {peak:.4g} m: positions in cm or mm? "
                                     f"The format wants metres; name the column '{name[:-2]}_mm' (or _cm) to "
                                     "have it converted")
    if float(np.max(np.abs(cols["foot_angle_rad"]))) > math.pi:
        raise RecordingError(f"{where}: column 'foot_angle_rad' exceeds pi: degrees? The format wants radians; "
                             "name the column 'foot_angle_deg' to have it converted")
    top = int(np.argmax(cols["grf_y_N"]))
    peak, low = float(cols["grf_y_N"][top]), float(np.min(cols["grf_y_N"]))
    if peak < MIN_STANCE_LOAD_BW * weight:
        hint = ("is +y up? The format wants the ground's force on the foot, upward positive" if -low > peak else
                "forces in kN? The format wants newtons; name the column 'grf_y_kN' to have it converted")
        raise RecordingError(f"{_where_rows(where, np.array([top]), row_lines)}: column 'grf_y_N' peaks at "
                             f"{peak:.4g} N (lowest {low:.4g} N), {peak / weight:.2g} body weights for "
                             f"{body_mass_kg:g} kg; a stance loads the foot with about one body weight "
                             f"({weight:.0f} N) and at least {MIN_STANCE_LOAD_BW:g}: {hint}")


def read_recording(path: str | Path) -> FootRecording:
    """Read a gaitsim foot recording v1; every problem names the file, the line or header and the column."""
    path = Path(path)
    lines = read_text(path, RecordingError, "a recording in the gaitsim format").splitlines()
    if not lines or lines[0].strip() != FORMAT_LINE:
        raise RecordingError(f"{path}, line 1: the first line must be '{FORMAT_LINE}'")
    header: dict[str, str] = {}
    header_line: dict[str, int] = {}
    notes = []
    i = 0
    while i < len(lines) and lines[i].startswith("#"):
        text = lines[i][1:].strip()
        if ":" in text:
            key, value = (s.strip() for s in text.split(":", 1))
            if key == "note":
                notes.append(value)
            elif key in header and header[key] != value:
                raise RecordingError(f"{path}, line {i + 1}: header '{key}' given again ({value!r}; line "
                                     f"{header_line[key]} says {header[key]!r})")
            else:
                header[key], header_line[key] = value, i + 1
        i += 1
    for key in ("body_mass_kg", "side"):
        if key not in header:
            raise RecordingError(f"{path}: missing header line '# {key}: ...'")
    try:
        mass = parse_float(header["body_mass_kg"])
    except ValueError:
        raise RecordingError(f"{path}: header 'body_mass_kg' must be a number, got {header['body_mass_kg']!r}") from None
    if header["side"] not in ("left", "right"):
        raise RecordingError(f"{path}: header 'side' must be 'left' or 'right', got {header['side']!r}")
    try:
        ground_v = parse_float(header.get("ground_velocity_x_m_s", "0"))
    except ValueError:
        raise RecordingError(f"{path}: header 'ground_velocity_x_m_s' must be a number") from None
    if not abs(ground_v) <= MAX_BELT_SPEED_M_S:
        raise RecordingError(f"{path}: header 'ground_velocity_x_m_s' = {ground_v:g} m/s: a treadmill belt runs at "
                             f"most {MAX_BELT_SPEED_M_S:g} m/s (finite)")
    rows = csv_rows(lines[i:], path, first_line=i + 1)
    if not rows:
        raise RecordingError(f"{path}: no header row after the comment lines")
    names = [n.strip() for n in rows[0]]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise RecordingError(f"{path}, line {i + 1}: column(s) {', '.join(map(repr, repeated))} appear more than once")
    data = {n: [] for n in names}
    row_lines = []
    for r, row in enumerate(rows[1:], start=1):
        line = i + 1 + r  # rows[0] is the header row, at line i + 1
        if not row:
            continue
        if len(row) != len(names):
            raise RecordingError(f"{path}, line {line}: {len(row)} fields, the header row has {len(names)}")
        for n, v in zip(names, row):
            try:
                data[n].append(parse_float(v) if v.strip() else math.nan)
            except ValueError:
                raise RecordingError(f"{path}, line {line}: column '{n}': {v!r} is not a number") from None
        row_lines.append(line)
    cols = {n: np.array(v) for n, v in data.items()}
    for si in REQUIRED + OPTIONAL:
        base, unit = si.rsplit("_", 1)
        for other, factor in UNIT_ALTERNATIVES.get(unit, {}).items():
            if f"{base}_{other}" not in cols:
                continue
            if si in cols:
                raise RecordingError(f"{path}, line {i + 1}: both '{si}' and '{base}_{other}': one quantity, "
                                     "two columns")
            cols[si] = cols.pop(f"{base}_{other}") * factor
            notes.append(f"column '{base}_{other}' converted to '{si}' on load")
    validate_columns({k: v for k, v in cols.items() if k in REQUIRED + OPTIONAL}, mass, str(path), np.array(row_lines))
    extra = {k: v for k, v in cols.items() if k not in REQUIRED + OPTIONAL}
    return FootRecording(path.stem, mass, header["side"], header.get("source", ""), *(cols[k] for k in REQUIRED),
                         cols.get("cop_x_m"), extra, notes, ground_v, header.get("subject", ""),
                         {k: v for k, v in header.items() if k not in KNOWN_HEADERS})


def recording_paths(paths) -> list[Path]:
    """Files and folders to recording files: a folder gives its *.csv files, sorted by name; a
    missing path, or a folder without recordings, is an error naming it."""
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(p.glob("*.csv"))
            if not found:
                raise RecordingError(f"{p}: folder holds no recordings (*.csv)")
            out += found
        elif p.exists():
            out.append(p)
        else:
            raise RecordingError(f"{p}: no such file or folder")
    return out


def read_recordings(paths) -> list[FootRecording]:
    """Every recording in the given files and folders."""
    return [read_recording(p) for p in recording_paths(paths)]


def by_subject(recordings: list[FootRecording]) -> dict[str, list[FootRecording]]:
    """Stances grouped by their `# subject:` header (a recording without one is its own subject),
    in the order first met."""
    groups: dict[str, list[FootRecording]] = {}
    for rec in recordings:
        groups.setdefault(rec.subject_key, []).append(rec)
    return groups
