"""Symbolic models: LIP detection, regression extraction, compiled evaluation, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import sympy

from hopfield_id import GrayBoxModel, ModelError, NonlinearParameterError, Parameter
from hopfield_id.paper.manipulator import ManipulatorConfig

x, xdot, u, t1, t2, t3 = sympy.symbols("x xdot u theta1 theta2 theta3")


def test_manipulator_regression_is_sin_x_xdot_u() -> None:
    reg = ManipulatorConfig().model().linear_regression()
    assert reg.A_symbolic == sympy.Matrix([[sympy.sin(sympy.Symbol("x", real=True)),
                                            sympy.Symbol("xdot", real=True),
                                            sympy.Symbol("u", real=True)]])
    assert reg.signals == ("x", "xdot", "u", "xddot")
    Z = np.array([[0.3, -1.2, 2.5, 0.7], [1.1, 0.4, -3.0, -2.0]])
    s = reg.samples(Z)
    np.testing.assert_allclose(s.A[:, 0, :], np.column_stack([np.sin(Z[:, 0]), Z[:, 1], Z[:, 2]]),
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal(s.y[:, 0], Z[:, 3])


def test_compiled_scalar_equals_vectorized(rng: np.random.Generator) -> None:
    reg = ManipulatorConfig().model().linear_regression()
    Z = rng.normal(size=(50, 4))
    vec = reg.compiled(Z)
    out = np.empty(vec.shape[1])
    for k in range(50):
        reg.compiled.scalar(Z[k], out)
        np.testing.assert_allclose(out, vec[k], rtol=1e-15, atol=1e-15)


def test_affine_part_goes_to_y_and_multi_output_works() -> None:
    # Two regressed states, a known input term b(x, u) = u and a constant.
    x1, x2 = sympy.symbols("x1 x2")
    a, b, c = sympy.symbols("a b c")
    model = GrayBoxModel(
        name="two", states=["x1", "x2"], inputs=["u"],
        parameters=[Parameter("a", 1, 0, 2), Parameter("b", -1, -2, 0), Parameter("c", 0.5, 0, 1)],
        equations={"x1": a * x2 + u + 3, "x2": b * x1 + c * sympy.cos(x1) * u},
    )
    reg = model.linear_regression()
    assert reg.m == 2 and reg.n == 3
    assert model.signals == ("x1", "x2", "u", "x1dot", "x2dot")
    Z = np.array([[0.5, 2.0, 1.5, 10.0, -4.0]])
    s = reg.samples(Z)
    np.testing.assert_allclose(s.A[0], [[2.0, 0, 0], [0, 0.5, np.cos(0.5) * 1.5]], atol=1e-15)
    np.testing.assert_allclose(s.y[0], [10.0 - 1.5 - 3.0, -4.0], atol=1e-15)
    theta = np.array([1.2, -0.7, 0.3])
    # Consistency with the right-hand side: y = A theta when derivatives come from f.
    f = model.rhs(np.array([[0.5, 2.0, 1.5, *theta]]))[0]
    s2 = reg.samples(np.array([[0.5, 2.0, 1.5, *f]]))
    np.testing.assert_allclose(s2.A[0] @ theta, s2.y[0], atol=1e-13)


def test_lip_detection_rejects_exp_model_naming_theta2() -> None:
    model = GrayBoxModel(
        name="exp", states=["x"], inputs=[],
        parameters=[Parameter("theta1", 1, 0, 2), Parameter("theta2", 0.5, 0, 1)],
        equations={"x": t1 * sympy.exp(t2 * x)},
    )
    assert not model.is_affine
    with pytest.raises(NonlinearParameterError, match=r"parameter 'theta2' enters nonlinearly"):
        model.linear_regression()
    with pytest.raises(NonlinearParameterError, match=r"dx/dt = theta1\*exp\(theta2\*x\)"):
        model.linear_regression()


def test_product_of_parameters_is_rejected() -> None:
    model = GrayBoxModel(
        name="prod", states=["x"], inputs=["u"],
        parameters=[Parameter("a", 1, 0, 2), Parameter("b", 1, 0, 2)],
        equations={"x": a_times_b(x, u)},
    )
    with pytest.raises(NonlinearParameterError, match="multiplied by a function of"):
        model.linear_regression()


def a_times_b(xs: sympy.Symbol, us: sympy.Symbol) -> sympy.Expr:
    a, b = sympy.symbols("a b")
    return a * b * xs + us


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"equations": {"x": t1 * x + sympy.Symbol("q")}}, "undefined symbol.*q"),
        ({"equations": {}}, "no equation for state"),
        ({"equations": {"x": t1 * x, "z": x}}, "unknown state"),
        ({"equations": {"x": "theta1*x"}}, "must be a SymPy expression"),
        ({"states": []}, "states must not be empty"),
        ({"inputs": ["x"]}, "names used twice"),
    ],
)
def test_bad_models_raise_model_error(kwargs: dict, match: str) -> None:
    base = dict(name="bad", states=["x"], inputs=["u"],
                parameters=[Parameter("theta1", 1, 0, 2)], equations={"x": t1 * x})
    base.update(kwargs)
    with pytest.raises(ModelError, match=match):
        GrayBoxModel(**base)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("p", 1.0, 2.0, 0.0), "lower must be < upper"),
        (("p", 5.0, 0.0, 2.0), "nominal=5.0 must lie strictly inside"),
        (("p", float("nan"), 0.0, 2.0), "nominal must be a finite number"),
        (("1p", 1.0, 0.0, 2.0), "valid identifier"),
        (("p", 0.0, -1e308, 1e308), r"upper - lower = 1e\+308 - \(-1e\+308\) overflows"),
        (("p", 1.75e308, 1.7e308, 1.79e308), r"centre .* is not finite"),
    ],
)
def test_bad_parameters(args: tuple, match: str) -> None:
    with pytest.raises(ModelError, match=match):
        Parameter(*args)


def test_samples_reject_nan_and_wrong_shape() -> None:
    from hopfield_id import DataError

    reg = ManipulatorConfig().model().linear_regression()
    with pytest.raises(DataError, match=r"shape \(N, 4\)"):
        reg.samples(np.zeros((3, 3)))
    Z = np.zeros((3, 4))
    Z[1, 2] = np.nan
    with pytest.raises(DataError, match="sample 1, signal 'u'"):
        reg.samples(Z)
    with pytest.raises(DataError, match="empty"):
        reg.samples(np.zeros((0, 4)))


# -- issue 11: bounds, names, constants, min/max, bounded symbolic work -----------------
def test_parameter_box_refuses_overflowing_bounds() -> None:
    from hopfield_id import SettingError
    from hopfield_id.model.parameters import ParameterBox

    with pytest.raises(SettingError, match=r"lower\[1\], upper\[1\]: upper - lower"):
        ParameterBox(lower=[0.0, -1e308], upper=[1.0, 1e308])


def _one_state(**kwargs: object) -> GrayBoxModel:
    base: dict = dict(name="m", states=["x"], inputs=["u"],
                      parameters=[Parameter("a", 1, 0, 2)], equations={"x": sympy.Symbol("a") * u})
    base.update(kwargs)
    return GrayBoxModel(**base)


def test_names_must_be_nfkc_normal() -> None:
    # 'ａ' (fullwidth) is read as 'a' by Python's parser: two declared names, one symbol.
    with pytest.raises(ModelError, match=r"name 'ａ' is written 'a' after Unicode NFKC"):
        _one_state(parameters=[Parameter("a", 1, 0, 2), Parameter("ａ", 1, 0, 2)])


def test_constants_are_substituted_within_bounds() -> None:
    c = sympy.Symbol("c")
    with pytest.raises(ModelError, match=r"argument of exp\(\) too large"):
        _one_state(constants={"c": 1e300},
                   equations={"x": sympy.Symbol("a") * u + sympy.exp(sympy.exp(c))})
    with pytest.raises(ModelError, match="evaluates to zoo"):
        _one_state(constants={"c": 1.0}, equations={"x": sympy.Symbol("a") * u / (c - 1)})
    model = _one_state(constants={"c": 2.0}, equations={"x": sympy.Symbol("a") * u * c})
    assert model.equations["x"] == 2.0 * sympy.Symbol("a", real=True) * sympy.Symbol("u", real=True)


def test_min_and_max_compile_like_numpy(rng: np.random.Generator) -> None:
    # sympy.Max/Min through the API; both compiled paths against numpy.maximum/minimum.
    a = sympy.Symbol("a")
    model = _one_state(equations={"x": a * sympy.Max(x, u, 0) + sympy.Min(x, 2 * u)})
    reg = model.linear_regression()
    Z = rng.normal(size=(200, 3))
    Z[:10, 1] = Z[:10, 0]  # ties
    s = reg.samples(Z)
    X, U, XD = Z.T
    np.testing.assert_array_equal(s.A[:, 0, 0], np.maximum(np.maximum(X, U), 0))
    np.testing.assert_array_equal(s.y[:, 0], XD - np.minimum(X, 2 * U))
    vec = reg.compiled(Z)
    out = np.empty(vec.shape[1])
    for k in range(len(Z)):
        reg.compiled.scalar(Z[k], out)
        np.testing.assert_array_equal(out, vec[k])
    f = model.rhs(np.column_stack([X, U, np.full(len(Z), 1.5)]))[:, 0]
    np.testing.assert_allclose(f, 1.5 * np.maximum(np.maximum(X, U), 0) + np.minimum(X, 2 * U),
                               rtol=1e-15, atol=1e-15)


def test_nan_rule_of_compiled_min_max_is_numpy_s() -> None:
    from hopfield_id.model.codegen import compile_expressions

    p, q = sympy.symbols("p q", real=True)
    compiled = compile_expressions([p, q], [sympy.Max(p, q), sympy.Min(p, q)])
    for row in ([np.nan, 1.0], [1.0, np.nan], [-0.0, 0.0]):
        z = np.array(row)
        out = np.empty(2)
        compiled.scalar(z, out)
        expected = [np.maximum(*z), np.minimum(*z)]
        np.testing.assert_array_equal(out, expected)
        np.testing.assert_array_equal(compiled(z), expected)


def test_large_affine_equations_are_analysed_without_expanding() -> None:
    # (x + u + 1)**2000 would expand to two million terms; its coefficient stays as written.
    a, b = sympy.symbols("a b")
    model = _one_state(parameters=[Parameter("a", 1, 0, 2), Parameter("b", 1, 0, 2)],
                       equations={"x": a * (x + u + 1) ** 2000 + b * u})
    reg = model.linear_regression()
    xs, us = sympy.Symbol("x", real=True), sympy.Symbol("u", real=True)
    assert reg.A_symbolic[0, 0] == (xs + us + 1) ** 2000
    A = reg.samples(np.array([[1e-4, -2e-4, 0.0]])).A
    np.testing.assert_allclose(A[0, 0], [(1 - 1e-4) ** 2000, -2e-4], rtol=1e-12)
    # Within the expansion bound, equations that are affine after cancellation still are.
    small = _one_state(equations={"x": a * (a + 1) - a**2 + a * u})
    assert small.is_affine
    assert small.linear_regression().A_symbolic[0, 0] == 1 + sympy.Symbol("u", real=True)
    # Beyond it, products of parameter-dependent factors count as non-affine.
    big = _one_state(equations={"x": a * (a + (x + u + 1) ** 2000) - a**2})
    assert big.nonlinear_parameters() == [("x", "a", "enters nonlinearly")]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"parameters": [Parameter(f"p{k}", 1, 0, 2) for k in range(10_001)],
          "equations": {"x": sympy.Symbol("p0") * u}}, "10001 parameters; at most 10000"),
        ({"equations": {"x": sympy.Symbol("a") * u + sympy.Add(*(x**k for k in range(1, 7000)))}},
         "more than 20000 operations"),
        ({"states": [f"x{i}" for i in range(3)],
          "parameters": [Parameter(f"p{k}", 1, 0, 2) for k in range(7000)],
          "equations": {f"x{i}": sympy.Symbol("p0") * sympy.Symbol(f"x{i}") for i in range(3)}},
         "regressor matrix of 21000 entries; at most 20000"),
    ],
    ids=["parameters", "equation size", "regressor entries"],
)
def test_size_limits(kwargs: dict, match: str) -> None:
    import warnings

    from hopfield_id.errors import IdentifiabilityWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        with pytest.raises(ModelError, match=match):
            _one_state(**kwargs)


def test_expressions_too_large_to_compile_raise_model_error() -> None:
    # 3000 terms: Python's compiler recurses once per '+' of the generated line.
    a = sympy.Symbol("a")
    model = _one_state(equations={"x": a * u + sympy.Add(*(x**k for k in range(1, 3001)))})
    with pytest.raises(ModelError, match="too large or too deeply nested to compile"):
        model.linear_regression()


def test_samples_go_through_the_compiled_row_function(rng: np.random.Generator) -> None:
    # samples() and one row through compiled.row (OnlineEstimator's path) agree bit for
    # bit, whatever the record's memory layout.
    reg = ManipulatorConfig().model().linear_regression()
    Z = rng.normal(size=(200, 4)) * 10
    s = reg.samples(np.asfortranarray(Z))
    out = np.empty(len(reg.compiled.expressions))
    for k in range(Z.shape[0]):
        reg.compiled.row(Z[k].copy(), out)
        np.testing.assert_array_equal(out[:3], s.A[k, 0])
        np.testing.assert_array_equal(out[3:], s.y[k])
    assert s.A.flags.c_contiguous and s.y.flags.c_contiguous


def test_a_division_by_zero_in_samples_is_non_finite_not_an_exception() -> None:
    # NumPy's rule in samples (an infinity the estimators then refuse), not Numba's
    # default ZeroDivisionError.
    th, v = sympy.symbols("th v")
    model = GrayBoxModel(name="div", states=["x"], inputs=["v"],
                         parameters=[Parameter("th", 1, 0, 2)], equations={"x": th / v})
    assert model.signals == ("x", "v", "xdot")
    with np.errstate(divide="ignore"):
        s = model.linear_regression().samples(np.array([[1.0, 0.0, 2.0], [1.0, 2.0, 2.0]]))
    assert np.isinf(s.A[0, 0, 0]) and s.A[1, 0, 0] == 0.5


def test_integer_constants_beyond_int64_compile_and_match_the_vectorised_function(
        rng: np.random.Generator) -> None:
    # Numba refuses an int64-overflowing literal (found by the model-file fuzz test: a
    # constant (-5)**30); the compiled row prints it as the float Python would use, so the
    # record path (compiled rows) and the vectorised function agree bit for bit.
    x, xdot, u, a = sympy.symbols("x xdot u a")
    model = GrayBoxModel(
        name="big", states=["x", "xdot"], inputs=["u"],
        parameters=[Parameter("a", 0.5, -2.0, 3.0)],
        equations={"x": xdot, "xdot": a * x + (-5) ** 30 + u / sympy.Integer(7) ** 40})
    reg = model.linear_regression()
    Z = rng.normal(size=(64, len(model.signals)))
    s = reg.samples(Z)
    vec = np.asarray(reg.compiled.vectorized(Z))
    np.testing.assert_array_equal(np.column_stack([s.A[:, 0, :], s.y]), vec)
    assert s.y[0, 0] != 0.0 and np.all(np.isfinite(s.y))
