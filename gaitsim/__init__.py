"""gaitsim: predictive forward-dynamic gait simulation.

Run time only: numpy, scipy, matplotlib and the compiled kernels (never sympy; see modelgen/).

    >>> import gaitsim
    >>> model = gaitsim.load_model()            # the planar 9-dof gait model
    >>> params = model.default_parameters()     # Winter anthropometrics, 75 kg, 1.8 m
    >>> x = model.state(hip_y=1.0, hip_r=0.3)
    >>> xdot = model.rhs(0.0, x, model.inputs(), params)
"""
from .model import Model, load_model
from .parameters import Parameters, ParameterFileError

__all__ = ["Model", "load_model", "Parameters", "ParameterFileError"]
__version__ = "0.1.0"
