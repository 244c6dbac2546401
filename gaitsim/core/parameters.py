"""Model parameters: named run-time vectors, Winter anthropometric defaults, parameter files.

Defaults are computed from body mass and height with the ratios in the model spec
(modelgen/specs/<model>.toml, Winter 2009 Table 4.1), carried into the compiled module's metadata.
A parameter file (TOML) may set the subject and override single parameters by name:

    [subject]
    body_mass_kg = 68.0
    height_m = 1.72

    [parameters]          # SI units, names as in generated/<model>/GLOSSARY.md
    m_foot_r = 1.3        # e.g. a heavier prosthetic foot
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .tomlfiles import locate, read_toml

# Which parameters must be positive, by unit and name. Every mass (kg), inertia (kg m^2) and
# stiffness is; of the lengths (m) only segment lengths and sphere radii, since sphere centres and
# COM offsets are signed positions in a frame; g is the magnitude of gravity (it acts along -y).
_POSITIVE_UNITS = ("kg", "kg m^2", "N/m", "N/m^3", "N m/rad")
_POSITIVE_PREFIXES = ("m_", "l_", "I_")
_POSITIVE_SUFFIXES = ("_radius",)


class ParameterFileError(ValueError):
    """A parameter file or value is malformed; the message names the file and the field."""


class Parameters:
    """A model's parameter vector with names and units; behaves as a float64 array."""

    def __init__(self, names, units, values, source: str = "defaults"):
        self.names = tuple(names)
        self.units = tuple(units)
        self.values = np.array(values, dtype=np.float64)
        self.source = source
        self._index = {n: i for i, n in enumerate(self.names)}

    def __array__(self, dtype=None, copy=None):
        return self.values if dtype is None else self.values.astype(dtype)

    def __len__(self):
        return len(self.values)

    def __getitem__(self, name: str) -> float:
        return float(self.values[self.index(name)])

    def index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"unknown parameter {name!r}; known: {', '.join(self.names)}") from None

    def replace(self, source: str | None = None, **values: float) -> "Parameters":
        """A copy with some parameters changed (by name, SI units)."""
        new = self.values.copy()
        for name, value in values.items():
            new[self.index(name)] = value
        out = Parameters(self.names, self.units, new, source or self.source)
        out.validate()
        return out

    def validate(self, where: str | None = None, file: str | None = None) -> None:
        """Refuse values that are not finite, or not positive where physics wants them positive
        (must_be_positive); `file` (a TOML file) lets the message point at the value's line."""
        where = where or self.source
        for name, unit, value in zip(self.names, self.units, self.values):
            if not math.isfinite(value):
                problem = f"parameter '{name}' must be finite, got {value}"
            elif must_be_positive(name, unit) and not value > 0:
                problem = f"parameter '{name}' must be positive, got {value} {unit}"
            else:
                continue
            at = f"{locate(file, f'parameters.{name}')}: [parameters]" if file else where
            raise ParameterFileError(f"{at}: {problem}")

    def to_dict(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, self.values)}

    def __repr__(self):
        return f"Parameters({len(self)} values from {self.source})"


def must_be_positive(name: str, unit: str) -> bool:
    return (unit in _POSITIVE_UNITS or name == "g" or name.startswith(_POSITIVE_PREFIXES)
            or name.endswith(_POSITIVE_SUFFIXES))


def anthropometric(metadata: dict, body_mass_kg: float | None = None, height_m: float | None = None,
                   source: str | None = None) -> Parameters:
    """Parameters of a subject of the given mass and height (defaults: the spec's subject)."""
    mass = metadata["defaults"]["body_mass_kg"] if body_mass_kg is None else float(body_mass_kg)
    height = metadata["defaults"]["height_m"] if height_m is None else float(height_m)
    where = source or "subject"
    for field, value in (("body_mass_kg", mass), ("height_m", height)):
        if not (math.isfinite(value) and value > 0):
            raise ParameterFileError(f"{where}: field '{field}' must be a positive number, got {value}")
    # height * height, not height**2: a float power overflows with an OverflowError, a product to inf
    scale = {"1": 1.0, "body_mass": mass, "height": height, "body_mass*height^2": mass * height * height}
    rows = metadata["parameters"]
    values = [r["default_multiplier"] * scale[r["default_of"]] for r in rows]
    label = source or f"Winter anthropometrics, {mass:g} kg, {height:g} m"
    out = Parameters([r["name"] for r in rows], [r["unit"] for r in rows], values, label)
    out.validate(f"{source}: [subject]" if source else label)  # e.g. a mass and height whose product overflows
    return out


def load_parameter_file(metadata: dict, path: str | Path) -> Parameters:
    """Read a parameter file (see module docstring); every error names the file, the line and the field."""
    path = Path(path)
    data = read_toml(path, ParameterFileError, "parameter file")
    unknown = set(data) - {"subject", "parameters"}
    if unknown:
        raise ParameterFileError(f"{locate(path, sorted(unknown)[0])}: unknown table(s) {sorted(unknown)}; "
                                 "expected [subject] and [parameters]")
    for table in ("subject", "parameters"):
        if not isinstance(data.get(table, {}), dict):
            raise ParameterFileError(f"{locate(path, table)}: [{table}] must be a table, got {data[table]!r}")
    subject = data.get("subject", {})
    extra = set(subject) - {"body_mass_kg", "height_m"}
    if extra:
        raise ParameterFileError(f"{locate(path, 'subject.' + sorted(extra)[0])}: [subject]: unknown field(s) "
                                 f"{sorted(extra)}; expected body_mass_kg, height_m")
    for field, value in subject.items():
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ParameterFileError(f"{locate(path, 'subject.' + field)}: [subject]: field '{field}' must be a "
                                     f"number, got {value!r}")
        if not value > 0:
            raise ParameterFileError(f"{locate(path, 'subject.' + field)}: [subject]: field '{field}' must be a "
                                     f"positive number, got {value!r}")
    params = anthropometric(metadata, subject.get("body_mass_kg"), subject.get("height_m"), source=str(path))
    overrides = data.get("parameters", {})
    values = params.values.copy()
    for name, value in overrides.items():
        if name not in params.names:
            raise ParameterFileError(f"{locate(path, 'parameters.' + name)}: [parameters]: unknown parameter "
                                     f"'{name}' (see generated/{metadata['model']}/GLOSSARY.md)")
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ParameterFileError(f"{locate(path, 'parameters.' + name)}: [parameters]: field '{name}' must be "
                                     f"a number, got {value!r}")
        values[params.index(name)] = value
    out = Parameters(params.names, params.units, values, str(path))
    out.validate(f"{path}: [parameters]", file=str(path))
    return out
