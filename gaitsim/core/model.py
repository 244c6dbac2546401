"""A compiled model at run time: named layouts, parameters and the C entry points.

The kernels (gaitsim._<model>, compiled from generated/<model>/) do the arithmetic; this class
gives them names. Layouts never change with flags: one model, one state layout.
"""
from __future__ import annotations

import importlib
from pathlib import Path
from functools import cached_property

import numpy as np

from .._kernels import Kernel
from .parameters import Parameters, anthropometric, load_parameter_file


class Model:
    def __init__(self, kernel: Kernel):
        self.kernel = kernel
        self.name: str = kernel.name
        self.metadata: dict = kernel.metadata
        self.state_names: tuple[str, ...] = kernel.state_names
        self.input_names: tuple[str, ...] = kernel.input_names
        self.param_names: tuple[str, ...] = kernel.param_names
        self.contact_names: tuple[str, ...] = kernel.contact_names
        self.point_names: tuple[str, ...] = kernel.point_names
        self.nx = len(self.state_names)
        self.nq = self.nx // 2
        self.coordinate_names = self.state_names[: self.nq]
        # The C functions, re-exported unchanged: each returns a new array.
        self.rhs = kernel.rhs
        self.dynamics = kernel.dynamics
        self.contact_kinematics = kernel.contact_kinematics
        self.contact_jacobian = kernel.contact_jacobian
        self.energy = kernel.energy
        self.points = kernel.points

    def __repr__(self):
        return (f"Model({self.name!r}: {self.nq} coordinates, {len(self.input_names)} inputs, "
                f"{len(self.param_names)} parameters, contacts {', '.join(self.contact_names)})")

    # -- layouts ---------------------------------------------------------------------------
    @cached_property
    def _index(self) -> dict[str, dict[str, int]]:
        return {
            "state": {n: i for i, n in enumerate(self.state_names)},
            "input": {n: i for i, n in enumerate(self.input_names)},
            "point": {n: i for i, n in enumerate(self.point_names)},
            "contact": {n: i for i, n in enumerate(self.contact_names)},
        }

    def index(self, kind: str, name: str) -> int:
        try:
            return self._index[kind][name]
        except KeyError:
            known = ", ".join(self._index.get(kind, {}))
            raise UnknownName(f"{self.name}: unknown {kind} {name!r}; known: {known}") from None

    def _vector(self, kind: str, names, values: dict) -> np.ndarray:
        out = np.zeros(len(names))
        for name, value in values.items():
            k = self.index(kind, name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ValueError(f"{self.name}: {kind} {name} must be a real number, got {value!r}")
            try:
                finite = np.isfinite(float(value))
            except OverflowError:  # an int beyond any float
                finite = False
            if not finite:
                raise ValueError(f"{self.name}: {kind} {name} = {value!r:.40}: it must be a finite float")
            out[k] = value
        return out

    def state(self, **values: float) -> np.ndarray:
        """A state vector, zero except the named entries (e.g. hip_y=1.0, knee_r=-0.3)."""
        return self._vector("state", self.state_names, values)

    def inputs(self, **values: float) -> np.ndarray:
        """An input vector, zero except the named entries (e.g. tau_knee_r=20, heel_r_fy=300)."""
        return self._vector("input", self.input_names, values)

    # -- parameters ------------------------------------------------------------------------
    def default_parameters(self, body_mass_kg: float | None = None, height_m: float | None = None) -> Parameters:
        """Winter anthropometrics for a subject (defaults from the spec: 75 kg, 1.8 m)."""
        return anthropometric(self.metadata, body_mass_kg, height_m)

    def load_parameters(self, path) -> Parameters:
        """Parameters from a TOML file ([subject] and [parameters] overrides)."""
        return load_parameter_file(self.metadata, path)

    @property
    def total_mass_param_names(self) -> list[str]:
        return [n for n in self.param_names if n.startswith("m_")]

    def body_mass(self, params) -> float:
        p = np.asarray(params, dtype=float)
        return float(sum(p[self.param_names.index(n)] for n in self.total_mass_param_names))

    def sphere_clearances(self, x, params) -> np.ndarray:
        """Per contact, the height of the sphere's lowest point above the floor (m); < 0 penetrates."""
        p = np.asarray(params, dtype=float)
        radii = p[[self.param_names.index(f"{c}_radius") for c in self.contact_names]]
        return self.contact_kinematics(x, p)[:, 1] - radii

    def accelerations(self, x, inputs, params) -> np.ndarray:
        """Generalized accelerations u' (the second half of rhs)."""
        return self.rhs(0.0, x, inputs, params)[self.nq:]


class UnknownName(KeyError, ValueError):
    """A state, input, parameter or point name the model does not have (a KeyError for lookups, a
    ValueError for the command line's one-line errors)."""

    def __str__(self):  # KeyError would print the message in quotes
        return str(self.args[0])


class ModelNotFound(ValueError):
    """No compiled model of that name: the message lists the models there are."""


def compiled_models() -> list[str]:
    """The models compiled into this installation (gaitsim/_<name>.so beside this package)."""
    import importlib.machinery

    root = Path(__file__).resolve().parent.parent
    suffixes = sorted(importlib.machinery.EXTENSION_SUFFIXES, key=len, reverse=True)
    names = set()
    for p in root.glob("_*"):
        suffix = next((x for x in suffixes if p.name.endswith(x)), None)
        if suffix:
            names.add(p.name[1:-len(suffix)])
    return sorted(names - {"kernels", "sim"})


def load_model(name: str = "gait2d") -> Model:
    """The compiled model `name` (committed in generated/, built by `pip install`)."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ModelNotFound(f"model name must be a Python identifier such as 'gait2d', got {name!r}")
    try:
        module = importlib.import_module(f"gaitsim._{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"gaitsim._{name}":
            raise
        raise ModelNotFound(
            f"compiled model {name!r} not found (gaitsim._{name}); this installation has "
            f"{', '.join(compiled_models()) or 'none'}. Build new ones with `make setup` (or `pip install -e .`).") from None
    if not hasattr(module, "model") or name in ("kernels", "sim"):
        raise ModelNotFound(f"gaitsim._{name} is not a compiled model; this installation has {', '.join(compiled_models())}")
    return Model(Kernel(module.model))
