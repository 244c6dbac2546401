"""A compiled model at run time: named layouts, parameters and the C entry points.

The kernels (gaitsim._<model>, compiled from generated/<model>/) do the arithmetic; this class
gives them names. Layouts never change with flags: one model, one state layout.
"""
from __future__ import annotations

import importlib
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
            raise KeyError(f"{self.name}: unknown {kind} {name!r}; known: {known}") from None

    def _vector(self, kind: str, names, values: dict) -> np.ndarray:
        out = np.zeros(len(names))
        for name, value in values.items():
            out[self.index(kind, name)] = value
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


def load_model(name: str = "gait2d") -> Model:
    """The compiled model `name` (committed in generated/, built by `pip install`)."""
    try:
        module = importlib.import_module(f"gaitsim._{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"gaitsim._{name}":
            raise
        raise ModuleNotFoundError(
            f"gaitsim: compiled model {name!r} not found (gaitsim._{name}). Build it with "
            "`make setup` (or `pip install -e .`); known models are the folders of generated/.") from None
    return Model(Kernel(module.model))
