"""The command line as a hostile user meets it: every mistake is one line naming what was wrong."""
import numpy as np
import pytest

from gaitsim.cli import main
from gaitsim.core.model import ModelNotFound, compiled_models, load_model


@pytest.mark.parametrize("name, says", [
    ("nosuch", "compiled model 'nosuch' not found"),
    ("../../etc/passwd", "must be a Python identifier"),
    ("sim", "gaitsim._sim is not a compiled model"),
])
def test_an_unknown_model_is_one_line_listing_the_models_there_are(name, says, capsys):
    with pytest.raises(ModelNotFound, match=says):
        load_model(name)
    assert main(["parameters", "--model", name]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gaitsim: ") and says in err and len(err.strip().splitlines()) == 1
    assert {"gait2d", "foot_rigid2", "foot_toe"} <= set(compiled_models())


def test_diagnose_says_when_catalog_swallowed_the_recordings(capsys):
    assert main(["diagnose", "--catalog", "midfoot", "stance.csv"]) == 2
    assert "--catalog took every word after it: midfoot stance.csv" in capsys.readouterr().err


def test_a_device_as_an_input_file_is_refused_not_read_for_ever():
    from gaitsim.walking.walker import WalkSettingsError, load_walk_settings

    with pytest.raises(WalkSettingsError, match="/dev/zero: not a regular file"):
        load_walk_settings("/dev/zero")


def test_model_vectors_refuse_unknown_names_and_non_finite_values(model):
    with pytest.raises(ValueError, match="unknown state 'nosuch'"):
        model.state(nosuch=1.0)
    with pytest.raises(KeyError):  # still a KeyError for lookups
        model.index("state", "nosuch")
    with pytest.raises(ValueError, match="state hip_y = nan: it must be a finite float"):
        model.state(hip_y=float("nan"))
    with pytest.raises(ValueError, match="must be a real number"):
        model.inputs(tau_knee_r="20")


@pytest.mark.parametrize("kwargs, says", [
    ({"rtol": 1e300}, "rtol must lie in"),
    ({"rtol": 1e-300}, "rtol must lie in"),  # scipy would raise it with only a warning
    ({"rtol": 1e-6, "atol": 1e300}, "atol be at most"),
    ({"t_out": np.linspace(0.0, 1e300, 3)}, "t_out spans"),  # ran to the wall-time cap
    ({"t_out": [0.0, 1e-300]}, "closer than"),  # LSODA did not return
    ({"speed": 1e200}, r"y0\[9\] \(hip_x_rate\) = 1e\+200: beyond"),
])
def test_simulate_refuses_requests_no_solver_can_meet(model, params, kwargs, says):
    from gaitsim.core.contact import ContactSystem
    from gaitsim.core.simulate import simulate

    system = ContactSystem(model, params)
    y0 = system.initial_state(model.state(hip_y=1.0, hip_x_rate=kwargs.pop("speed", 0.0)))
    t_out = kwargs.pop("t_out", [0.0, 0.1])
    for backend in ("gaitsim", "scipy-lsoda", "cvode"):
        with pytest.raises(ValueError, match=says):
            simulate(system, y0, t_out, backend, **kwargs)


def test_contact_overrides_meet_the_settings_rules(model, params):
    from gaitsim.core.contact import ContactSettingsError, ContactSystem

    with pytest.raises(ContactSettingsError, match=r"per_contact\['heel_r'\].*'mu_s' must be positive"):
        ContactSystem(model, params, friction="coulomb", per_contact={"heel_r": {"mu_s": -1.0, "mu_d": -5.0}})
    with pytest.raises(ValueError, match="per_contact must be"):
        ContactSystem(model, params, per_contact={"heel_r": 5})
    with pytest.raises(ValueError, match="settings must be"):
        ContactSystem(model, params, settings=[1, 2])


def test_a_coarse_walk_output_that_would_hide_the_steps_is_refused():
    from gaitsim.walking.walker import Walker

    with pytest.raises(ValueError, match="dt_out = 10 s: at most 0.05 s"):
        Walker().simulate(steps=2, dt_out=10.0)


def test_a_kernel_blames_the_non_finite_entry_not_the_masses(model, params):
    from gaitsim._kernels import NonFiniteInput

    x = model.state(hip_y=1.0)
    x[3] = np.nan
    with pytest.raises(NonFiniteInput, match=r"state x\[3\] \(hip_r\) is nan: it must be finite") as info:
        model.rhs(0.0, x, model.inputs(), params)
    assert isinstance(info.value, ArithmeticError)  # solvers that stop on ArithmeticError still do


def test_bristle_deflection_that_overflows_is_refused_not_nan():
    from gaitsim import _sim
    from gaitsim.core.contact import load_settings

    huge = np.full(5, 1e300)
    with pytest.raises(ValueError, match="the deflection overflows"):
        _sim.bristle_along(load_settings()["bristle"], np.linspace(0, 1, 5), huge, huge)


def test_every_command_prints_its_help():
    """`gaitsim COMMAND --help` formats each help text with argparse's % expansion: a bare '%' in one
    (optimize's '% of the stride') made `gaitsim optimize --help` a TypeError traceback."""
    import argparse

    from gaitsim.cli import build_parser

    commands = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    assert {"walk", "optimize", "study", "tune-walk", "diagnose"} <= set(commands)
    for name, parser in commands.items():
        assert parser.format_help().startswith("usage: "), name
