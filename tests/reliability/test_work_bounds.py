"""The work of building and evaluating a model, and of its symbolic steps, is bounded.

Dense cases at the documented limits (every regressor entry non-zero, the file's
syntax-tree budget spent on the most expensive functions) build and evaluate within
:data:`~._guard.TIME_LIMIT` seconds and :data:`~._guard.MEMORY_LIMIT` bytes, with values
checked against NumPy; cases beyond a limit are refused, naming it, before the work.
"""

from __future__ import annotations

import numpy as np
import pytest

from hopfield_id.errors import ModelError, ModelFileError, SettingError
from hopfield_id.estimators.hopfield import MAX_SUBSTEPS, Hopfield
from hopfield_id.model.codegen import MAX_COMPILED_ROW_NODES, MAX_SCALAR_NODES
from hopfield_id.model.expansion import ExpansionTooLargeError
from hopfield_id.model.modelfile import MAX_MODEL_NODES, model_from_toml_text
from hopfield_id.model.weights import network_weights

from ._guard import MEMORY_LIMIT, TIME_LIMIT, run_guarded

RTOL = 1e-12


def _file(states: list[str], parameters: int, equations: dict[str, str]) -> str:
    lines = ['name = "dense"', "states = [" + ", ".join(f'"{s}"' for s in states) + "]",
             'inputs = ["u"]', ""]
    for k in range(parameters):
        lines += [f"[parameters.p{k}]", "nominal = 1.0", "lower = 0.0", "upper = 2.0", ""]
    lines.append("[equations]")
    lines += [f'{s} = "{e}"' for s, e in equations.items()]
    return "\n".join(lines) + "\n"


def _exp_terms(n: int, x: str) -> str:
    return " + ".join(f"p{k}*exp({k + 1}*{x} - u)" for k in range(n))


def _sin_terms(n: int, x: str, start: int = 0) -> str:
    return " + ".join(f"p{k}*sin({k + 1}*{x} + u)" for k in range(start, start + n))


# p*exp(k*x - u) is 10 syntax-tree nodes with its "+": 199 terms fill the file's budget.
DENSE: dict[str, tuple[str, int]] = {
    "199 exp terms, one equation (the node budget)": (
        _file(["x"], 199, {"x": _exp_terms(199, "x")}), 199),
    "two equations of 99 sin terms, all entries non-zero": (
        _file(["x0", "x1"], 99, {"x0": _sin_terms(99, "x0"), "x1": _sin_terms(99, "x1")}),
        198),
    "10^4 parameters, 2 equations (20 000 entries, the entry limit)": (
        _file(["x0", "x1"], 10_000, {"x0": _sin_terms(99, "x0"),
                                     "x1": _sin_terms(99, "x1", start=9_900)}), 198),
}


def _dense_build(text: str) -> dict[str, object]:
    model = model_from_toml_text(text, source="dense.toml")
    regression = model.linear_regression()
    rng = np.random.default_rng(0)
    Z = rng.uniform(-0.5, 0.5, size=(4, len(regression.signals)))
    samples = regression.samples(Z)
    row = np.empty(len(regression.compiled.expressions))
    regression.compiled.row(Z[1], row)
    return {"Z": Z, "A": samples.A, "y": samples.y, "row": row, "signals": regression.signals,
            "nodes": regression.compiled.nodes, "m": regression.m, "n": regression.n}


@pytest.mark.parametrize("case", list(DENSE))
def test_a_dense_model_at_the_limits_builds_and_evaluates_within_bounds(case: str) -> None:
    text, nonzero = DENSE[case]
    outcome = run_guarded(_dense_build, text)
    assert outcome.kind == "returned", outcome.describe()
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT
    print(f"{case}: {outcome.seconds:.2f} s, {outcome.peak_bytes / 2**20:.0f} MiB")
    r = outcome.value
    Z, signals, A = r["Z"], list(r["signals"]), r["A"]
    u = Z[:, signals.index("u")]
    assert int(np.count_nonzero(A[0])) == nonzero
    # Independent values: every entry is p_k's function of its state.
    for i in range(r["m"]):
        x = Z[:, signals.index(f"x{i}" if r["m"] > 1 else "x")]
        for k in np.flatnonzero(A[0, i]):
            f = np.exp((k + 1) * x - u) if "exp" in case else np.sin((k + 1) * x + u)
            np.testing.assert_allclose(A[:, i, k], f, rtol=RTOL)
    # Above MAX_COMPILED_ROW_NODES the rows are NumPy's: a streamed row is the record's.
    assert r["nodes"] > MAX_COMPILED_ROW_NODES
    flat = np.concatenate([A[1].ravel(), r["y"][1]])
    np.testing.assert_array_equal(r["row"], flat)


def _load(text: str) -> str:
    return model_from_toml_text(text, source="big.toml").name


def test_a_file_beyond_the_node_budget_is_refused_before_sympy() -> None:
    third = _sin_terms(80, "x2")
    text = _file(["x0", "x1", "x2"], 80, {"x0": _sin_terms(80, "x0"),
                                          "x1": _sin_terms(80, "x1"), "x2": third})
    outcome = run_guarded(_load, text)
    assert outcome.kind == "raised" and issubclass(outcome.error_type, ModelFileError), \
        outcome.describe()
    assert f"more than {MAX_MODEL_NODES} syntax-tree nodes" in outcome.message
    assert outcome.message.startswith("big.toml:")
    assert "\n" not in outcome.message
    assert outcome.seconds < 3.0


def _scalar_of_a_large_model() -> str:
    # -x**k is 4 syntax-tree nodes and 5 SymPy nodes (Mul(-1, Pow(x, k))): beyond the
    # loop's node limit within the file's budget.
    powers = range(2, 451)
    text = _file(["x"], 1, {"x": "p0*(u - " + " - ".join(f"x**{k}" for k in powers) + ")"})
    regression = model_from_toml_text(text, source="s.toml").linear_regression()
    samples = regression.samples(np.array([[0.5, 0.2, 0.0]]))
    expected = 0.2 - sum(0.5**k for k in powers)
    np.testing.assert_allclose(samples.A[0, 0, 0], expected, rtol=RTOL)
    assert regression.compiled.nodes > MAX_SCALAR_NODES
    regression.compiled.scalar  # noqa: B018 - the access is the refusal
    return "compiled"


def test_the_scalar_loop_of_a_large_model_is_refused_instead_of_compiled() -> None:
    outcome = run_guarded(_scalar_of_a_large_model)
    assert outcome.kind == "raised" and outcome.error_type is ModelError, outcome.describe()
    assert f"more than {MAX_SCALAR_NODES} operations" in outcome.message
    assert outcome.seconds <= TIME_LIMIT


MSD = _file(["q", "qdot"], 3, {"q": "qdot"}).replace(
    "[parameters.p0]", "[parameters.k]").replace("[parameters.p1]", "[parameters.c]").replace(
    "[parameters.p2]", "[parameters.b]").replace('states = ["q", "qdot"]\ninputs = ["u"]',
                                                 'states = ["q", "qdot"]\ninputs = ["F"]')

POWERS = {
    "(q+F+qdot+1)**1000": "k*(q+F+qdot+1)**1000",
    "(q+F+qdot+1)**60, times c": "k*(q+F+qdot+1)**60*c",
    "order-r products of six sums": "k*c*b*(q+F)*(qdot+1)*(q+2)*(F+3)*(qdot+q)",
    "a product of two 300-term sums": "k*(" + " + ".join(f"{j}*q**{j % 7}*F**{j % 5}" for j in
                                             range(1, 40)) + ")**2",
}


def _weights(equation: str, order: int) -> int:
    text = MSD + f'qdot = "-k*q - c*qdot + b*F + {equation}"\n'
    model = model_from_toml_text(text, source="msd.toml")
    return len(network_weights(model, order=order).weights)


@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize("power", list(POWERS))
def test_weights_of_a_high_power_are_refused_before_expanding(power: str, order: int) -> None:
    outcome = run_guarded(_weights, POWERS[power], order)
    if outcome.kind == "returned":  # small enough to expand: it must be quick
        assert outcome.seconds <= TIME_LIMIT, outcome.describe()
        return
    assert outcome.kind == "raised" and outcome.error_type is ExpansionTooLargeError, \
        outcome.describe()
    assert "more than" in outcome.message and "exact variant" in outcome.message
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT


def _expanding_equations() -> tuple[int, float]:
    # Forty equations of 990 terms each once expanded: they share one expansion budget.
    text = _file([f"x{i}" for i in range(40)], 1,
                 {f"x{i}": f"p0*(x{i} + u + 1)**43" for i in range(40)})
    regression = model_from_toml_text(text, source="e.toml").linear_regression()
    Z = np.full((2, len(regression.signals)), 0.01)
    return regression.m, float(regression.samples(Z).A[0, 5, 0])


def test_many_equations_that_expand_share_one_budget() -> None:
    outcome = run_guarded(_expanding_equations)
    assert outcome.kind == "returned", outcome.describe()
    assert outcome.value[0] == 40
    np.testing.assert_allclose(outcome.value[1], 1.02**43, rtol=RTOL)
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT


def test_weights_of_the_power_1000_are_refused() -> None:
    outcome = run_guarded(_weights, POWERS["(q+F+qdot+1)**1000"], 1)
    assert outcome.kind == "raised" and outcome.error_type is ExpansionTooLargeError
    assert outcome.seconds < 2.0


@pytest.mark.parametrize(("setting", "value"), [
    ("max_substeps", 1_000_000_000), ("max_substeps", MAX_SUBSTEPS + 1),
    ("substeps", MAX_SUBSTEPS + 1), ("step_tolerance", 1e-300), ("step_tolerance", 0.0),
])
def test_a_sub_step_setting_beyond_its_range_is_refused(setting: str, value: float) -> None:
    settings = {"beta": 0.1, "lower": [0.0], "upper": [2.0], "theta0": [1.0], setting: value}
    with pytest.raises(SettingError, match=setting):
        Hopfield(**settings)
