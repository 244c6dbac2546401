"""The search space: named parameters of a walk, each with bounds and a scale, read from TOML.

A name is either a Fourier coefficient of the joint trajectories, `JOINT.C0`, `JOINT.Ak` or
`JOINT.Bk` (JOINT hip, knee or ankle; k = 1..5; radians, trajectories.py), or a number of the walk
settings, `settings.TABLE.FIELD` or `settings.TABLE.FIELD[i]` for a list (data/walk.toml). The file:

    [parameters]
    "hip.C0" = { lower = -0.03, upper = 0.27, scale = 0.02 }
    "settings.trunk.kp" = { lower = 600.0, upper = 2000.0, scale = 100.0, start = 1200.0 }

`start` is optional (default: the value in the base trajectories or settings). The scale is the
parameter's natural step: the pattern searches' first delta and CMA-ES's unit of step size, so
the optimizers work in the dimensionless z = (x - start) / scale.
"""
from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.tomlfiles import locate, read_toml
from ..walking.trajectories import HARMONICS, JOINTS

DEFAULT_FILE = Path(__file__).resolve().parent.parent / "data" / "search_space.toml"
ENTRY_KEYS = ("lower", "upper", "scale", "start")
_COEFFICIENT = re.compile(r"^(hip|knee|ankle)\.(C0|[AB]([1-9][0-9]*))$")
_SETTING = re.compile(r"^settings\.([A-Za-z_]\w*)\.([A-Za-z_]\w*)(?:\[(\d+)\])?$")


class SearchSpaceError(ValueError):
    """A search-space file is malformed; the message names the file, the line and the field."""


@dataclass(frozen=True)
class SearchSpace:
    names: tuple
    lower: np.ndarray
    upper: np.ndarray
    scale: np.ndarray
    start: np.ndarray
    source: str = ""

    @property
    def size(self) -> int:
        return len(self.names)

    def to_z(self, x) -> np.ndarray:
        return (np.asarray(x, float) - self.start) / self.scale

    def to_x(self, z) -> np.ndarray:
        return np.clip(self.start + self.scale * np.asarray(z, float), self.lower, self.upper)

    def z_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.to_z(self.lower), self.to_z(self.upper)

    def as_dict(self, x) -> dict:
        return dict(zip(self.names, (float(v) for v in x)))

    def apply(self, x, trajectories, settings: dict):
        """Copies of the trajectories and settings with the point x written in."""
        traj, settings = copy.deepcopy(trajectories), copy.deepcopy(settings)
        for name, value in zip(self.names, x):
            kind, a, b, i = parse_name(name)
            if kind == "coefficient":
                series = traj.series[a]
                if b == "C0":
                    series.c0 = float(value)
                else:
                    arr = series.a if b[0] == "A" else series.b
                    arr[int(b[1:]) - 1] = float(value)
            elif i is None:
                settings[a][b] = float(value)
            else:
                settings[a][b][i] = float(value)
        return traj, settings

    def write(self, path, command: str = "", starts: bool = True) -> Path:
        """The space as a TOML file; without `starts` each start is left to the base's value."""
        from ..core.outputs import write_file_atomically

        lines = ["# A gait search space (gaitsim/search/space.py): bounds and scale of each parameter.",
                 *([f"# Written by: {command}"] if command else []), "", "[parameters]"]
        for n, lo, hi, s, x0 in zip(self.names, self.lower, self.upper, self.scale, self.start):
            start = f", start = {x0:.9g}" if starts else ""
            lines.append(f'"{n}" = {{ lower = {lo:.9g}, upper = {hi:.9g}, scale = {s:.9g}{start} }}')
        return write_file_atomically(path, "\n".join(lines) + "\n")


def parse_name(name: str):
    """('coefficient', joint, 'C0'|'Ak'|'Bk', None) or ('setting', table, field, index or None);
    None when the name is neither."""
    m = _COEFFICIENT.match(name)
    if m and (m.group(3) is None or 1 <= int(m.group(3)) <= HARMONICS):
        return "coefficient", m.group(1), m.group(2), None
    m = _SETTING.match(name)
    if m:
        return "setting", m.group(1), m.group(2), None if m.group(3) is None else int(m.group(3))
    return None


def _at(where: str, name: str) -> str:
    """'FILE, line N' of the parameter `name`'s entry (its key is quoted: it holds dots)."""
    try:
        lines = Path(where).read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError):
        return where
    for n, line in enumerate(lines, start=1):
        key = line.split("=", 1)[0].strip()
        if key.strip("\"'") == name and "=" in line:
            return f"{where}, line {n}"
    return where


def _number(entry: dict, key: str, at: str, field: str, positive: bool = False) -> float:
    value = entry[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SearchSpaceError(f"{at}: field '{field}.{key}' must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise SearchSpaceError(f"{at}: field '{field}.{key}' must be positive, got {value!r}")
    return float(value)


def base_value(name: str, trajectories, settings: dict, where: str) -> float:
    parsed = parse_name(name)
    field = f"parameters.{name}"
    if parsed is None:
        raise SearchSpaceError(
            f"{_at(where, name)}: field '{field}': unknown parameter name; a name is JOINT.C0, JOINT.Ak or "
            f"JOINT.Bk (JOINT one of {', '.join(JOINTS)}; k 1..{HARMONICS}) or settings.TABLE.FIELD[i] of the walk settings")
    kind, a, b, i = parsed
    if kind == "coefficient":
        series = trajectories.series[a]
        return float(series.c0 if b == "C0" else (series.a if b[0] == "A" else series.b)[int(b[1:]) - 1])
    table = settings.get(a)
    value = table.get(b) if isinstance(table, dict) else None
    if i is not None:
        value = value[i] if isinstance(value, list) and i < len(value) else None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SearchSpaceError(f"{_at(where, name)}: field '{field}': the walk settings have no number "
                               f"{a}.{b}{'' if i is None else f'[{i}]'} to search")
    return float(value)


def load_space(path=None, trajectories=None, settings: dict | None = None) -> SearchSpace:
    """Read a search-space file (default: data/search_space.toml) against the base trajectories and
    settings (default: the committed ones); every problem names the file, the line and the field."""
    from ..walking.trajectories import load_trajectories
    from ..walking.walker import load_walk_settings

    path = Path(path) if path is not None else DEFAULT_FILE
    where = str(path)
    data = read_toml(path, SearchSpaceError, "search space")
    trajectories = trajectories or load_trajectories()
    settings = settings or load_walk_settings()
    unknown = sorted(set(data) - {"parameters"})
    if unknown:
        raise SearchSpaceError(f"{locate(where, unknown[0])}: field '{unknown[0]}': unknown table; a search space "
                               "holds one table, [parameters]")
    params = data.get("parameters")
    if not isinstance(params, dict) or not params:
        raise SearchSpaceError(f"{where}: field 'parameters': missing or empty; give at least one parameter")
    names, lo, hi, sc, x0 = [], [], [], [], []
    for name, entry in params.items():
        field = f"parameters.{name}"
        at = _at(where, name)
        base = base_value(name, trajectories, settings, where)
        if not isinstance(entry, dict):
            raise SearchSpaceError(f"{at}: field '{field}' must be a table "
                                   "{ lower = ..., upper = ..., scale = ... }")
        extra = sorted(set(entry) - set(ENTRY_KEYS))
        if extra:
            raise SearchSpaceError(f"{at}: field '{field}.{extra[0]}': unknown key; an entry holds "
                                   f"{', '.join(ENTRY_KEYS)}")
        for key in ("lower", "upper", "scale"):
            if key not in entry:
                raise SearchSpaceError(f"{at}: field '{field}.{key}' is missing")
        lower, upper = _number(entry, "lower", at, field), _number(entry, "upper", at, field)
        scale = _number(entry, "scale", at, field, positive=True)
        start = _number(entry, "start", at, field) if "start" in entry else base
        if lower >= upper:
            raise SearchSpaceError(f"{at}: field '{field}': lower bound {lower:g} is not below the "
                                   f"upper bound {upper:g}")
        if not lower <= start <= upper:
            what = "start" if "start" in entry else "base value (from the trajectories or settings)"
            raise SearchSpaceError(f"{at}: field '{field}': the {what} {start:g} lies outside "
                                   f"[{lower:g}, {upper:g}]")
        names.append(name)
        lo.append(lower)
        hi.append(upper)
        sc.append(scale)
        x0.append(start)
    return SearchSpace(tuple(names), np.array(lo), np.array(hi), np.array(sc), np.array(x0), where)


def coefficient_space(trajectories, half_width: float = 0.15, scale: float = 0.02) -> SearchSpace:
    """Every Fourier coefficient of the three joints, bounds start +- half_width rad (how
    data/search_space.toml was written: `gaitsim optimize --write-space FILE`)."""
    names, x0 = [], []
    for j in JOINTS:
        s = trajectories.series[j]
        names.append(f"{j}.C0")
        x0.append(s.c0)
        for k in range(1, HARMONICS + 1):
            names += [f"{j}.A{k}", f"{j}.B{k}"]
            x0 += [float(s.a[k - 1]), float(s.b[k - 1])]
    x0 = np.array(x0)
    n = len(names)
    return SearchSpace(tuple(names), x0 - half_width, x0 + half_width, np.full(n, scale), x0, "coefficient_space")
