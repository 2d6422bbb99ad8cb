"""Where a model's regression stops being finite on measured signals.

A square root of a negative level, a logarithm of zero or a division by a zero signal
makes a regression sample NaN or infinite; an estimator then only sees "a non-finite
value at sample k". [`first_nonfinite_sample`][hopfield_id.model.nonfinite.first_nonfinite_sample]
names what went wrong instead: the equation, the innermost sub-expression that is not
finite although its arguments are (``sqrt(h1)``), and the signal values it was given.

The parts checked are the ones that do not depend on the parameters, so that a
non-finite value is a property of the data, whatever the estimate:

* for a model affine in its parameters, every regressor entry $A_{ij}(z)$ and measured
  side $y_i(z)$;
* for any other model, the largest sub-expressions of each regressed equation free of
  parameters (in $a_1\\sqrt{2 g h_1}/A_1$, the factor $\\sqrt{h_1}$). A sample is reported
  only if the whole equation at the nominal parameters is not finite there too, since a
  function such as ``sign`` or ``exp(-1/x**2)`` may turn a non-finite part into a finite
  value.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy

from .graybox import GrayBoxModel

__all__ = ["NonFiniteSample", "first_nonfinite_sample", "innermost_nonfinite"]

# Rows of a non-affine model checked against its whole equation; beyond them the
# estimator's own refusal (at the sample where its state stops being finite) remains.
_MAX_CONFIRMED_ROWS = 1_000

_UNARY: dict[str, Callable[[Any], Any]] = {
    "sin": np.sin, "cos": np.cos, "tan": np.tan, "asin": np.arcsin, "acos": np.arccos,
    "atan": np.arctan, "sinh": np.sinh, "cosh": np.cosh, "tanh": np.tanh, "exp": np.exp,
    "log": np.log, "Abs": np.abs, "sign": np.sign,
}


@dataclass(frozen=True)
class NonFiniteSample:
    """The first sample where a parameter-free part of a model's regression is not finite.

    Attributes
    ----------
    sample : int
        Row of the record.
    entry : str
        The part of the regression, in words (``"the regressor of 'k1' in the equation
        for 'h1'"``).
    expression : str
        The innermost sub-expression whose value is not finite while its arguments are
        (``"sqrt(h1)"``).
    value : float
        Its value (NaN or an infinity).
    arguments : tuple of (str, float)
        The signals it reads and their values at the sample.
    """

    sample: int
    entry: str
    expression: str
    value: float
    arguments: tuple[tuple[str, float], ...]

    def describe(self) -> str:
        """``sqrt(h1) = nan for h1 = -0.02 (in the equation for 'h1')``."""
        given = ", ".join(f"{name} = {value:.6g}" for name, value in self.arguments)
        return (f"{self.expression} = {self.value} " + (f"for {given} " if given else "")
                + f"(in {self.entry})")


def _evaluate(node: sympy.Basic, values: Mapping[str, float],
              memo: dict[sympy.Basic, float]) -> float:
    """``node`` at ``values`` in floating point (NumPy's rules; the caller silences its
    warnings), every sub-expression's value kept in ``memo``."""
    known = memo.get(node)
    if known is not None:
        return known
    if node.is_Symbol:
        value = float(values[node.name])
        memo[node] = value
        return value
    if node.is_Number or node.is_NumberSymbol:
        try:
            value = float(node)
        except (TypeError, ValueError):  # zoo, nan: not a real float
            value = math.nan
        memo[node] = value
        return value
    args = [_evaluate(a, values, memo) for a in node.args]
    name = type(node).__name__
    x = np.float64
    if node.is_Add:
        out = x(0.0)
        for a in args:
            out = out + x(a)
    elif node.is_Mul:
        out = x(1.0)
        for a in args:
            out = out * x(a)
    elif node.is_Pow:
        out = np.power(x(args[0]), x(args[1]))
    elif name in _UNARY and len(args) == 1:
        out = _UNARY[name](x(args[0]))
    elif name == "atan2":
        out = np.arctan2(x(args[0]), x(args[1]))
    elif name == "Heaviside":
        out = np.heaviside(x(args[0]), 0.5)
    elif name in ("Max", "Min"):
        fold = np.maximum if name == "Max" else np.minimum
        out = x(args[0])
        for a in args[1:]:
            out = fold(out, x(a))
    else:
        # A function the table does not know: SymPy's own value (a non-real one is NaN,
        # as NumPy would give).
        at = node.xreplace({s: sympy.Float(values[s.name]) for s in node.free_symbols}).evalf()
        try:
            out = x(float(at)) if at.is_real else x(math.nan)
        except (TypeError, ValueError):
            out = x(math.nan)
    value = float(out)
    memo[node] = value
    return value


def innermost_nonfinite(expr: sympy.Basic,
                        values: Mapping[str, float]) -> tuple[sympy.Basic, float] | None:
    """The innermost sub-expression of ``expr`` that is not finite at ``values`` while its
    arguments are, and its value; None if ``expr`` is finite there.

    The search descends from ``expr`` into a non-finite argument as long as there is
    one, so a non-finite part that a function turns finite again (``exp(-1/x**2)`` at
    ``x = 0``) is not reported as the cause of another one.

    Parameters
    ----------
    expr : sympy.Basic
        An expression over symbols named in ``values``.
    values : mapping of str to float
        A value for every free symbol.
    """
    memo: dict[sympy.Basic, float] = {}
    with np.errstate(all="ignore"):
        value = _evaluate(expr, values, memo)
    if math.isfinite(value):
        return None
    node = expr
    while True:
        bad = next((a for a in node.args if not math.isfinite(memo[a])), None)
        if bad is None:
            return node, memo[node]
        node = bad


def _parameter_free_parts(expr: sympy.Basic, parameters: frozenset[sympy.Symbol],
                          out: dict[sympy.Basic, None]) -> None:
    """The largest sub-expressions of ``expr`` that read a signal and no parameter."""
    free = expr.free_symbols
    if not free:
        return
    if not free & parameters:
        out[expr] = None
        return
    for a in expr.args:
        _parameter_free_parts(a, parameters, out)


def _checked_parts(model: GrayBoxModel) -> tuple[list[tuple[str, str, sympy.Expr]], Any]:
    """(regressed name, entry in words, parameter-free expression over the signals) of
    each checked part, and the compiled expressions that evaluate them in that order."""
    from .codegen import compile_expressions

    def equation(r: str) -> str:
        return f"the equation for {r!r}" if r in model.states else \
            f"the output equation for {r!r}"

    parts: list[tuple[str, str, sympy.Expr]] = []
    if model.is_affine:
        # The regression's own compiled entries (A row-major, then y): no second module.
        reg = model.linear_regression()
        for i, r in enumerate(model.regressed):
            for j, p in enumerate(model.parameter_names):
                parts.append((r, f"the regressor of {p!r} in {equation(r)}",
                              reg.A_symbolic[i, j]))
        for i, r in enumerate(model.regressed):
            parts.append((r, f"the known part of {equation(r)}", reg.y_symbolic[i]))
        return parts, reg.compiled
    parameters = frozenset(model.parameter_symbols)
    for r, expr in model.regression_equations.items():
        found: dict[sympy.Basic, None] = {}
        _parameter_free_parts(expr, parameters, found)
        parts.extend((r, equation(r), e) for e in found)
    if not parts:
        return parts, None
    return parts, compile_expressions(model.signal_symbols, [e for _, _, e in parts])


def first_nonfinite_sample(model: GrayBoxModel, signals: np.ndarray) -> NonFiniteSample | None:
    """The first sample of a record whose regression is not finite, and why.

    Parameters
    ----------
    model : GrayBoxModel
    signals : ndarray, shape (N, p)
        Finite measured signals, columns in the order of ``model.signals``.

    Returns
    -------
    NonFiniteSample or None
        None when every parameter-free part of the regression is finite on every sample
        (for a model not affine in its parameters: or when the whole equation stays finite
        at the nominal parameters where a part is not).
    """
    parts, compiled = _checked_parts(model)
    if compiled is None:
        return None
    Z = np.ascontiguousarray(signals, dtype=float)
    evaluated = np.asarray(compiled(Z), dtype=float)
    bad_rows = np.flatnonzero(~np.all(np.isfinite(evaluated), axis=1))
    nominal = {p.name: p.nominal for p in model.parameters}
    for k in bad_rows[:_MAX_CONFIRMED_ROWS]:
        row = {s: float(v) for s, v in zip(model.signals, Z[k], strict=True)}
        failing = set(model.regressed)
        if not model.is_affine:
            at = {**row, **nominal}
            failing = {r for r, e in model.regression_equations.items()
                       if innermost_nonfinite(e, at) is not None}
        for j in np.flatnonzero(~np.isfinite(evaluated[k])):
            r, entry, expr = parts[j]
            if r not in failing:
                continue
            located = innermost_nonfinite(expr, row)
            if located is None:  # the vectorised and the float evaluation disagree
                node, value = expr, float(evaluated[k, j])
            else:
                node, value = located
            names = sorted(s.name for s in node.free_symbols)
            return NonFiniteSample(sample=int(k), entry=entry, expression=str(node),
                                   value=value, arguments=tuple((n, row[n]) for n in names))
    return None
