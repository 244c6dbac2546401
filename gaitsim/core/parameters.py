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

from .tomlfiles import read_toml

_POSITIVE = ("m_", "l_", "I_", "g")  # masses, lengths, inertias and gravity must be > 0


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

    def validate(self, where: str | None = None) -> None:
        where = where or self.source
        for name, value in zip(self.names, self.values):
            if not math.isfinite(value):
                raise ParameterFileError(f"{where}: parameter '{name}' must be finite, got {value}")
            if name.startswith(_POSITIVE) and not value > 0:
                raise ParameterFileError(f"{where}: parameter '{name}' must be positive, got {value}")

    def to_dict(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, self.values)}

    def __repr__(self):
        return f"Parameters({len(self)} values from {self.source})"


def anthropometric(metadata: dict, body_mass_kg: float | None = None, height_m: float | None = None,
                   source: str | None = None) -> Parameters:
    """Parameters of a subject of the given mass and height (defaults: the spec's subject)."""
    mass = metadata["defaults"]["body_mass_kg"] if body_mass_kg is None else float(body_mass_kg)
    height = metadata["defaults"]["height_m"] if height_m is None else float(height_m)
    where = source or "subject"
    for field, value in (("body_mass_kg", mass), ("height_m", height)):
        if not (math.isfinite(value) and value > 0):
            raise ParameterFileError(f"{where}: field '{field}' must be a positive number, got {value}")
    scale = {"1": 1.0, "body_mass": mass, "height": height, "body_mass*height^2": mass * height**2}
    rows = metadata["parameters"]
    values = [r["default_multiplier"] * scale[r["default_of"]] for r in rows]
    label = source or f"Winter anthropometrics, {mass:g} kg, {height:g} m"
    return Parameters([r["name"] for r in rows], [r["unit"] for r in rows], values, label)


def load_parameter_file(metadata: dict, path: str | Path) -> Parameters:
    """Read a parameter file (see module docstring); every error names the file and the field."""
    path = Path(path)
    data = read_toml(path, ParameterFileError, "parameter file")
    unknown = set(data) - {"subject", "parameters"}
    if unknown:
        raise ParameterFileError(f"{path}: unknown table(s) {sorted(unknown)}; expected [subject] and [parameters]")
    subject = data.get("subject", {})
    extra = set(subject) - {"body_mass_kg", "height_m"}
    if extra:
        raise ParameterFileError(f"{path}: [subject]: unknown field(s) {sorted(extra)}; expected body_mass_kg, height_m")
    for field, value in subject.items():
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ParameterFileError(f"{path}: [subject]: field '{field}' must be a number, got {value!r}")
    params = anthropometric(metadata, subject.get("body_mass_kg"), subject.get("height_m"), source=str(path))
    overrides = data.get("parameters", {})
    values = params.values.copy()
    for name, value in overrides.items():
        if name not in params.names:
            raise ParameterFileError(f"{path}: [parameters]: unknown parameter '{name}' "
                                     f"(see generated/{metadata['model']}/GLOSSARY.md)")
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ParameterFileError(f"{path}: [parameters]: field '{name}' must be a number, got {value!r}")
        values[params.index(name)] = value
    out = Parameters(params.names, params.units, values, str(path))
    out.validate(f"{path}: [parameters]")
    return out
