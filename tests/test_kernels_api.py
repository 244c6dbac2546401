"""The Python face of the kernels: layouts, memory layouts, fresh outputs, clear errors."""
import numpy as np
import pytest

from gaitsim import ParameterFileError


def test_wrong_sizes_raise_value_error_naming_the_layout(model, params):
    x, u = model.state(hip_y=1.0), model.inputs()
    with pytest.raises(ValueError, match=r"state x must be a vector of 18 floats in the layout \(hip_x, hip_y, "
                                         r"trunk_pitch.*ankle_l_rate\); got shape \(17,\)"):
        model.rhs(0.0, x[:-1], u, params)
    with pytest.raises(ValueError, match=r"params must be a vector of 48 floats in the layout \(g, m_hat"):
        model.rhs(0.0, x, u, np.asarray(params)[:40])
    with pytest.raises(ValueError, match=rf"inputs must be a vector of {len(model.input_names)} floats.*ext_hat_fx.*tau_hip_r"):
        model.dynamics(x, u[:, None], params)
    with pytest.raises(ValueError, match="state x must be numeric"):
        model.energy(["a"] * 18, params)


def test_any_memory_layout_and_dtype_gives_the_same_answer(model, params):
    x = model.state(hip_y=1.0, hip_r=0.3, knee_r=-0.5, hip_x_rate=1.0)
    u = model.inputs(tau_knee_r=10.0)
    p = np.asarray(params)
    expected = model.rhs(0.0, x, u, p)
    strided = np.zeros((18, 3))
    strided[:, 1] = x  # a non-contiguous column view
    fortran = np.asfortranarray(np.tile(p, (2, 1)))[0]
    np.testing.assert_array_equal(model.rhs(0.0, strided[:, 1], u, p), expected)
    np.testing.assert_array_equal(model.rhs(0.0, list(x), u.astype(np.float32).astype(object), fortran), expected)
    np.testing.assert_array_equal(model.rhs(0.0, x, np.zeros(len(u), dtype=int) + u.astype(int), p),
                                  model.rhs(0.0, x, u.astype(int), p))


def test_outputs_are_fresh_arrays_never_overwritten_by_a_later_call(model, params):
    x1, x2 = model.state(hip_y=1.0, hip_r=0.2), model.state(hip_y=1.0, hip_r=-0.6)
    u = model.inputs()
    for fn in (lambda x: model.rhs(0.0, x, u, params), lambda x: model.dynamics(x, u, params)[0],
               lambda x: model.contact_jacobian(x, params), lambda x: model.points(x, params)):
        first = fn(x1)
        kept = first.copy()
        second = fn(x2)
        assert second is not first and not np.shares_memory(first, second)
        np.testing.assert_array_equal(first, kept)
    # Inputs are never written either (the C reads them as const).
    before = x1.copy()
    model.kernel.time_rhs(x1, u, params, repeats=10)
    np.testing.assert_array_equal(x1, before)


def test_non_positive_definite_mass_matrix_is_an_arithmetic_error(model, params):
    bad = np.asarray(params).copy()
    bad[model.param_names.index("I_foot_r")] = -1.0
    with pytest.raises(ArithmeticError, match="not positive definite.*check masses and inertias"):
        model.rhs(0.0, model.state(hip_y=1.0), model.inputs(), bad)


def test_named_state_and_input_builders_refuse_unknown_names(model):
    with pytest.raises(KeyError, match="unknown state 'hip_z'"):
        model.state(hip_z=1.0)
    with pytest.raises(KeyError, match="unknown input 'tau_toe_r'"):
        model.inputs(tau_toe_r=1.0)


def test_winter_anthropometrics_of_the_default_subject(model, params):
    """shared/DESIGN.md section 4: the checked values for 75 kg, 1.8 m."""
    expected = {"m_thigh_r": 7.5, "l_thigh_r": 0.441, "I_thigh_r": 0.1522, "m_shank_l": 3.4875,
                "l_shank_l": 0.4428, "I_shank_r": 0.0624, "m_foot_r": 1.0875, "I_foot_l": 0.0184, "m_hat": 50.85}
    for name, value in expected.items():
        assert params[name] == pytest.approx(value, rel=2e-3), name
    assert model.body_mass(params) == pytest.approx(75.0, rel=1e-12)
    light = model.default_parameters(body_mass_kg=56.7, height_m=1.6)
    assert light["m_thigh_r"] == pytest.approx(5.67) and light["l_thigh_r"] == pytest.approx(0.392)


def test_parameter_file_overrides_and_subject(tmp_path, model):
    path = tmp_path / "subject.toml"
    path.write_text("[subject]\nbody_mass_kg = 68.0\nheight_m = 1.72\n\n[parameters]\nm_foot_r = 1.3\n")
    p = model.load_parameters(path)
    assert p["m_foot_r"] == 1.3 and p["m_foot_l"] == pytest.approx(0.0145 * 68.0)
    assert p["l_thigh_l"] == pytest.approx(0.245 * 1.72)


@pytest.mark.parametrize("text, message", [
    ("[parameters]\nm_foot_x = 1.0\n", r"\[parameters\]: unknown parameter 'm_foot_x'"),
    ("[parameters]\nm_foot_r = -1.0\n", r"parameter 'm_foot_r' must be positive, got -1.0"),
    ("[parameters]\nl_thigh_r = 'long'\n", r"field 'l_thigh_r' must be a number"),
    ("[subject]\nbody_mass_kg = 0\n", r"field 'body_mass_kg' must be a positive number"),
    ("[subject]\nweight = 70\n", r"\[subject\]: unknown field\(s\) \['weight'\]"),
    ("[subjects]\n", r"unknown table\(s\) \['subjects'\]"),
    ("[parameters\n", r"not valid TOML"),
])
def test_malformed_parameter_file_names_file_and_field(tmp_path, model, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ParameterFileError, match=message) as info:
        model.load_parameters(path)
    assert str(path) in str(info.value)


def test_missing_parameter_file(tmp_path, model):
    with pytest.raises(ParameterFileError, match="cannot read parameter file"):
        model.load_parameters(tmp_path / "nope.toml")
