"""Contact laws on the model's foot spheres: settings, validation, and the system they make.

The laws themselves are C (src/contact.c); this module reads their parameters (data/contact.toml,
or a file of the user's that overrides some), checks them, and builds the contact-augmented
system y' = f(y) whose state is the model state followed by one bristle deflection per contact
with bristle friction.
"""
from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import numpy as np

from .. import _sim
from .model import Model
from .tomlfiles import locate, overlay, read_toml

DEFAULTS_FILE = Path(__file__).resolve().parent.parent / "data" / "contact.toml"
NORMAL_LAWS = ("impact", "volumetric")
FRICTION_LAWS = ("none", "coulomb", "bristle")
_REQUIRED = {
    "impact": ("k", "e", "c_max", "d_max"),
    "volumetric": ("k_v", "a", "restitution_excess", "rolling_arm", "rolling_rate"),
    "coulomb": ("mu_s", "mu_d", "v_s", "v_d"),
    "bristle": ("mu_s", "mu_d", "v_stribeck", "sigma0", "sigma1", "sigma2", "beta", "tau_release"),
    "passive_joints": ("stiffness", "damping"),
}
_MAY_BE_ZERO = {"sigma1", "sigma2", "stiffness", "damping", "c_max", "a", "restitution_excess", "rolling_arm"}
_MAY_BE_NEGATIVE = {"restitution_excess": -1.0}  # fields with a lower bound other than zero (exclusive)


class ContactSettingsError(ValueError):
    """A contact settings file or value is malformed; the message names the file and the field."""


def load_settings(path: str | Path | None = None) -> dict:
    """The defaults, updated table by table with the file at `path` (if given), validated."""
    settings = tomllib.loads(DEFAULTS_FILE.read_text())
    where = str(DEFAULTS_FILE)
    if path is not None:
        where = str(path)
        overlay(settings, read_toml(path, ContactSettingsError, "contact settings"), where, ContactSettingsError)
    validate_settings(settings, where)
    return settings


def validate_settings(settings: dict, where: str = "contact settings") -> None:
    if not isinstance(settings, dict) or not all(isinstance(settings.get(t, {}), dict) for t in _REQUIRED):
        raise ContactSettingsError(f"{where}: settings must be {{table: {{field: value}}}} with the tables "
                                   f"{sorted(_REQUIRED)}, got {settings!r:.80}")
    for table, keys in _REQUIRED.items():
        for key in keys:
            value = settings.get(table, {}).get(key)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                problem = "must be a finite number"
            elif key in _MAY_BE_NEGATIVE:
                problem = None if value > _MAY_BE_NEGATIVE[key] else f"must exceed {_MAY_BE_NEGATIVE[key]}"
            else:
                problem = "must be positive" if value < 0 or (value == 0 and key not in _MAY_BE_ZERO) else None
            if problem:
                raise ContactSettingsError(f"{locate(where, f'{table}.{key}', value)}: [{table}]: field '{key}' "
                                           f"{problem}, got {value!r}")
    for table in ("coulomb", "bristle"):
        t = settings[table]
        if t["mu_s"] < t["mu_d"]:
            raise ContactSettingsError(f"{where}: [{table}]: field 'mu_s' ({t['mu_s']}) must be at least mu_d ({t['mu_d']})")
    if not settings["coulomb"]["v_s"] < settings["coulomb"]["v_d"]:
        raise ContactSettingsError(f"{where}: [coulomb]: field 'v_s' must be below v_d")
    if not 0 < settings["bristle"]["beta"] < 1:
        raise ContactSettingsError(f"{where}: [bristle]: field 'beta' must lie strictly between 0 and 1")


def _copy_tables(settings):
    """A copy of {table: {field: value}} settings that the caller's later edits cannot reach: what
    copy.deepcopy gives, at a fifth of its cost for tables of numbers (8 against 40 us for the
    defaults; a foot fit builds a system per physics column of its Jacobian, over 10 000 per
    diagnosis). Anything else is deep-copied."""
    if not isinstance(settings, dict):
        return copy.deepcopy(settings)
    return {t: ({k: v if isinstance(v, (int, float)) else copy.deepcopy(v) for k, v in fields.items()}
                if isinstance(fields, dict) else copy.deepcopy(fields)) for t, fields in settings.items()}


class ContactSystem:
    """The model with contact laws on every sphere and passive joints; y = [x, z].

    Parameters, inputs and rest angles must be real and finite (a ValueError names the entry).
    Nothing here changes after construction, and the C system it holds is never written either,
    so one ContactSystem may be shared between threads."""

    def __init__(self, model: Model, params, normal: str = "impact", friction: str = "coulomb",
                 settings: dict | None = None, inputs=None, passive_joints: bool = True, joint_rest=None,
                 per_contact: dict[str, dict] | None = None):
        """per_contact: {contact name: {law field: value}} overrides for single spheres (e.g. a
        stiffer heel); the fields are those of the chosen normal and friction tables."""
        if normal not in NORMAL_LAWS:
            raise ValueError(f"normal contact law must be one of {NORMAL_LAWS}, got {normal!r}")
        if friction not in FRICTION_LAWS:
            raise ValueError(f"friction law must be one of {FRICTION_LAWS}, got {friction!r}")
        self.model, self.normal, self.friction = model, normal, friction
        self.settings = _copy_tables(settings if settings is not None else load_settings())
        validate_settings(self.settings)
        self.params = _sim.state_vector("params", params, model.param_names, "parameters").copy()
        p = dict(zip(model.param_names, self.params))
        contacts = []
        if per_contact is not None and not (isinstance(per_contact, dict)
                                            and all(isinstance(v, dict) for v in per_contact.values())):
            raise ValueError(f"per_contact must be {{contact name: {{law field: value}}}}, got {per_contact!r:.80}")
        for c, fields in (per_contact or {}).items():  # one sphere's values meet the same rules as everyone's
            own = _copy_tables(self.settings)
            for table in (normal, friction):
                own.get(table, {}).update({k: v for k, v in fields.items() if k in own.get(table, {})})
            validate_settings(own, f"per_contact[{c!r}]")
        for c in model.contact_names:
            entry = {"normal": normal, "friction": friction, "radius": p[f"{c}_radius"],
                     "input_fx": model.input_names.index(f"{c}_fx")}
            entry.update(self.settings[normal])
            if friction == "coulomb":
                entry.update(self.settings["coulomb"])
            elif friction == "bristle":
                entry["bristle"] = dict(self.settings["bristle"])
            for key, value in (per_contact or {}).get(c, {}).items():
                if key not in self.settings[normal] and key not in self.settings.get(friction, {}):
                    raise ValueError(f"per_contact[{c!r}]: {key!r} is not a field of [{normal}] or [{friction}]")
                if friction == "bristle" and key in self.settings["bristle"]:
                    entry["bristle"][key] = value
                else:
                    entry[key] = value
            contacts.append(entry)
        unknown = set(per_contact or {}) - set(model.contact_names)
        if unknown:
            raise ValueError(f"per_contact names unknown contacts {sorted(unknown)}; known: {model.contact_names}")
        joint_input = [model.input_names.index(f"tau_{q}") if f"tau_{q}" in model.input_names else -1
                       for q in model.coordinate_names]
        pj = self.settings["passive_joints"] if passive_joints else {"stiffness": 0.0, "damping": 0.0}
        self.inputs = (model.inputs() if inputs is None
                       else _sim.state_vector("inputs", inputs, model.input_names, "inputs").copy())
        rest = (np.zeros(model.nq) if joint_rest is None
                else _sim.state_vector("joint_rest", joint_rest, model.coordinate_names, "rest angles"))
        self.kernel = _sim.System(model.kernel.capsule, self.params, self.inputs, contacts, joint_input,
                                  pj["stiffness"], pj["damping"], rest)
        self.bristle_names = tuple(f"z_{c}" for c in model.contact_names) if friction == "bristle" else ()
        self.state_names = model.state_names + self.bristle_names
        self.ny = self.kernel.ny
        self.rhs = self.kernel.rhs
        self.clearance = self.kernel.clearance

    def __repr__(self):
        return f"ContactSystem({self.model.name}, {self.normal} contact, {self.friction} friction, {self.ny} states)"

    @property
    def label(self) -> str:
        return f"{self.normal}+{self.friction}"

    def initial_state(self, x) -> np.ndarray:
        """A system state from a model state (bristles undeflected)."""
        return np.concatenate([np.asarray(x, dtype=float), np.zeros(self.ny - self.model.nx)])

    def contact_outputs(self, Y) -> dict[str, np.ndarray]:
        """Per output name (penetration, normal_force, ...), an (n, ncontact) array."""
        out = self.kernel.contact_outputs(Y)
        return {name: out[:, :, k] for k, name in enumerate(_sim.CONTACT_OUTPUTS)}

    def ground_reaction(self, Y, outputs: dict, contacts=None, min_load_n: float = 0.0) -> dict[str, np.ndarray]:
        """The summed ground reaction fx, fy (N) of the named contacts (default: all) at states Y,
        given their `outputs` (contact_outputs(Y)), and its centre of pressure cop_x (m): where on
        the floor (y = 0) the contact forces, acting at the sphere centres with their moments, have
        the same moment. NaN while fy <= min_load_n."""
        m = self.model
        idx = [m.contact_names.index(c) for c in (contacts or m.contact_names)]
        Y = np.atleast_2d(Y)
        centres = m.kernel.contact_kinematics_along(Y[:, :m.nx], self.params)[:, :, :2]
        fx, fy, mz = (outputs[k][:, idx] for k in ("fx", "fy", "mz"))
        moment = (centres[:, idx, 0] * fy - centres[:, idx, 1] * fx + mz).sum(axis=1)
        total_y = fy.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            cop = np.where(total_y > min_load_n, moment / total_y, np.nan)
        return {"fx": fx.sum(axis=1), "fy": total_y, "cop_x": cop}
