"""gaitsim: predictive forward-dynamic gait simulation.

Run time only: numpy, scipy, matplotlib and the compiled kernels (never sympy; see modelgen/).

    >>> import gaitsim
    >>> model = gaitsim.load_model()            # the planar 9-dof gait model
    >>> params = model.default_parameters()     # Winter anthropometrics, 75 kg, 1.8 m
    >>> x = model.state(hip_y=1.0, hip_r=0.3)
    >>> xdot = model.rhs(0.0, x, model.inputs(), params)

The code is grouped by capability: gaitsim.core (the engine), gaitsim.walking, gaitsim.foot and
gaitsim.studies; the README's layout table says what each holds and which may import which.
"""
import importlib
import importlib.abc
import importlib.util
import sys
import warnings

from .core.model import Model, load_model
from .core.parameters import ParameterFileError, Parameters

__all__ = ["Model", "load_model", "Parameters", "ParameterFileError"]
__version__ = "0.1.0"

# Where the modules of the flat layout (gaitsim 0.1 before the split by capability) live now, so that
# scripts and notebooks written against them keep working, with a DeprecationWarning naming the new
# home. The foot's recordings module was split in three; its old name gathers all of them.
MOVED = {
    **{f"gaitsim.{m}": (f"gaitsim.core.{m}",)
       for m in ("model", "parameters", "contact", "simulate", "statics", "mjcf", "tomlfiles")},
    "gaitsim.walk": ("gaitsim.walking.walker",),
    "gaitsim.trajectories": ("gaitsim.walking.trajectories",),
    "gaitsim.cost": ("gaitsim.walking.cost",),
    "gaitsim.walktune": ("gaitsim.walking.tune",),
    "gaitsim.walkjob": ("gaitsim.walking.job",),
    "gaitsim.recordings": ("gaitsim.core.datafolder", "gaitsim.foot.recording", "gaitsim.foot.datasets",
                           "gaitsim.foot.regions"),
    "gaitsim.footfit": ("gaitsim.foot.fit",),
    "gaitsim.heelpad": ("gaitsim.foot.heelpad",),
    **{f"gaitsim.{m}": (f"gaitsim.studies.{m}",) for m in ("drop", "passive", "convergence", "bench")},
}


class _MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports an old module name as its new module (the same object, when it moved whole)."""

    def find_spec(self, fullname, path=None, target=None):
        return importlib.util.spec_from_loader(fullname, self) if fullname in MOVED else None

    def create_module(self, spec):
        targets = MOVED[spec.name]
        where = targets[0] if len(targets) == 1 else ", ".join(targets[:-1]) + " and " + targets[-1]
        warnings.warn(f"{spec.name} has moved to {where}; import from there", DeprecationWarning, stacklevel=2)
        return importlib.import_module(targets[0]) if len(targets) == 1 else None

    def exec_module(self, module):
        # A module that moved whole arrives here already executed under its new name; a split one
        # is a fresh module under the old name, filled with the names of its parts.
        targets = MOVED.get(module.__name__, ())
        if len(targets) > 1:
            for target in targets:
                module.__dict__.update({k: v for k, v in vars(importlib.import_module(target)).items()
                                        if not k.startswith("__")})


if not any(isinstance(f, _MovedModuleFinder) for f in sys.meta_path):
    sys.meta_path.append(_MovedModuleFinder())
