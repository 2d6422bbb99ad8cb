"""Symbolic gray-box models $\\dot x = f(x, u, \\theta)$ and their regressions.

A [`GrayBoxModel`][hopfield_id.model.GrayBoxModel] holds states, inputs, uncertain parameters and
equations as SymPy
expressions. For models affine in the parameters,
[`GrayBoxModel.linear_regression`][hopfield_id.model.GrayBoxModel.linear_regression]
extracts, for every regressed equation $i$,

$$
y_i = \\dot x_i - b_i(x, u) = A_i(x, u)\\,\\theta ,
$$

and compiles $A$ and $y$ once into numeric functions of the measured signals
(states, inputs and the measured derivatives). Estimators only ever see the resulting
samples $(A_k, y_k)$.

Symbolic work is bounded, because equations may come from untrusted model files. How an
equation depends on the parameters is read off its structure (its additive terms, and for
each term whether a parameter occurs only as a factor), never with ``simplify``.
``expand`` is applied only when the number of terms it would produce, predicted from the
structure beforehand, is at most `MAX_EXPANDED_TERMS`; larger equations are analysed
as written, which is exact for every affine expression built from sums and products (an
equation that is affine only after cancellation, like ``a*(a + 1) - a**2``, then counts as
not affine). Models are limited to `MAX_PARAMETERS` parameters, `MAX_REGRESSOR_ENTRIES`
entries of $A$ and `MAX_EQUATION_SIZE` operations per equation.
"""

from __future__ import annotations

import math
import unicodedata
import warnings
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import sympy

from ..errors import (
    DataError,
    ExpressionError,
    IdentifiabilityWarning,
    ModelError,
    NonlinearParameterError,
)
from .codegen import CompiledExpressions, compile_expressions
from .expressions import substitute
from .parameters import Parameter, ParameterReadouts

__all__ = [
    "MAX_EQUATION_SIZE",
    "MAX_EXPANDED_TERMS",
    "MAX_PARAMETERS",
    "MAX_REGRESSOR_ENTRIES",
    "GrayBoxModel",
    "LinearRegression",
    "RegressionSamples",
    "affine_in",
    "default_derivative_name",
]

#: Most parameters of one model.
MAX_PARAMETERS = 10_000
#: Most entries (regressed equations x parameters) of the regressor matrix :math:`A`;
#: each entry is one line of generated code and one number per sample.
MAX_REGRESSOR_ENTRIES = 20_000
#: Most operations (nodes of the SymPy tree) in one equation.
MAX_EQUATION_SIZE = 20_000
#: Most terms ``sympy.expand`` may produce for one regressed equation; larger equations
#: are analysed without expanding them.
MAX_EXPANDED_TERMS = 1_000
#: Most terms the expansions of all the regressed equations of a model make together;
#: equations beyond it are analysed as written (each term costs SymPy about 10 ms of
#: expanding and differentiating).
MAX_MODEL_EXPANDED_TERMS = 300


def default_derivative_name(state: str) -> str:
    """Name of the measured derivative of ``state``: ``x -> xdot``, ``xdot -> xddot``."""
    if state.endswith("dot"):
        return state[: -len("dot")] + "ddot"
    return state + "dot"


def _symbol(name: str) -> sympy.Symbol:
    return sympy.Symbol(name, real=True)


class GrayBoxModel(ParameterReadouts):
    """A physical model $\\dot x = f(x, u, \\theta)$ with uncertain parameters.

    Parameters
    ----------
    name : str
        Short identifier.
    states, inputs : sequence of str
        Names of the state and input signals.
    parameters : sequence of Parameter
        Uncertain parameters with nominal values and bounds, in estimation order.
    equations : mapping of str to sympy.Expr
        For every state, the right-hand side of its derivative. Symbols are matched by name
        against states, inputs, parameters and constants.
    constants : mapping of str to float, optional
        Known constants substituted into the equations.
    derivative_names : mapping of str to str, optional
        Names of the measured derivatives (default `default_derivative_name`).
    outputs : mapping of str to sympy.Expr, optional
        Measured outputs given by equations in the signals and parameters (the inverse
        dynamics a robot identification uses: ``tau = M*qddot + Fv*qdot + ...``). An
        output equation may use states, inputs, constants, parameters and the measured
        derivatives of states. Each output is a measured signal; an output named like an
        input predicts that (measured) input, as inverse dynamics predict the torque.
    regressed : sequence of str, optional
        Equations used for estimation: states (their derivatives must be measured) and/or
        outputs. Default: the outputs when there are any, else every state whose
        equation depends on a parameter.
    description : str
        Free text.

    Raises
    ------
    ModelError
        Duplicate names, a state without an equation, an undefined symbol, ...
    """

    def __init__(
        self,
        *,
        name: str,
        states: Sequence[str],
        inputs: Sequence[str],
        parameters: Sequence[Parameter],
        equations: Mapping[str, sympy.Expr],
        constants: Mapping[str, float] | None = None,
        derivative_names: Mapping[str, str] | None = None,
        outputs: Mapping[str, sympy.Expr] | None = None,
        regressed: Sequence[str] | None = None,
        description: str = "",
    ) -> None:
        self.name = str(name)
        self.description = description
        self.states = tuple(states)
        self.inputs = tuple(inputs)
        self.parameters = tuple(parameters)
        self.constants = {k: float(v) for k, v in (constants or {}).items()}
        if not self.states:
            raise ModelError(f"model {name!r}: states must not be empty")
        if not self.parameters:
            raise ModelError(f"model {name!r}: parameters must not be empty")
        for p in self.parameters:
            if not isinstance(p, Parameter):
                raise ModelError(
                    f"model {name!r}: parameters must be Parameter objects, got {type(p).__name__}"
                )
        if len(self.parameters) > MAX_PARAMETERS:
            raise ModelError(
                f"model {name!r} has {len(self.parameters)} parameters; at most "
                f"{MAX_PARAMETERS} are supported"
            )
        output_exprs = dict(outputs or {})
        # An output may be a measured input: inverse dynamics predict the applied torque.
        names = [*self.states, *self.inputs, *(p.name for p in self.parameters), *self.constants,
                 *(o for o in output_exprs if o not in self.inputs)]
        for n in names:
            if not str(n).isidentifier():
                raise ModelError(f"model {name!r}: {n!r} is not a valid identifier")
            folded = unicodedata.normalize("NFKC", n)
            if folded != n:
                # Parsed expressions (and Python code) read the name as its NFKC form,
                # so 'ａ' would silently become 'a'.
                raise ModelError(
                    f"model {name!r}: name {n!r} is written {folded!r} after Unicode NFKC "
                    f"normalisation, which Python applies to identifiers; use {folded!r} "
                    "or another name"
                )
        counts = Counter(names)
        dupes = sorted(n for n, k in counts.items() if k > 1)
        if dupes:
            raise ModelError(f"model {name!r}: names used twice: {', '.join(dupes)}")

        derivative_names = dict(derivative_names or {})
        unknown = set(derivative_names) - set(self.states)
        if unknown:
            raise ModelError(
                f"model {name!r}: derivative_names has keys that are not states: "
                f"{', '.join(sorted(unknown))}"
            )
        self.derivative_names = {
            s: derivative_names.get(s, default_derivative_name(s)) for s in self.states
        }
        clash = set(self.derivative_names.values()) & (
            set(self.inputs) | {p.name for p in self.parameters} | set(self.constants)
            | set(output_exprs)
        )
        if clash:
            raise ModelError(
                f"model {name!r}: derivative names clash with other names: "
                f"{', '.join(sorted(clash))}; set derivative_names explicitly"
            )

        missing = [s for s in self.states if s not in equations]
        if missing:
            raise ModelError(
                f"model {name!r}: no equation for state(s) {', '.join(missing)}; "
                "give equations[state] = right-hand side of its derivative"
            )
        extra = [k for k in equations if k not in self.states]
        if extra:
            raise ModelError(
                f"model {name!r}: equations for unknown state(s) {', '.join(map(str, extra))}; "
                f"states are {', '.join(self.states)}"
            )
        allowed = set(names) - {o for o in output_exprs if o not in self.inputs}
        const_subs = {_symbol(k): v for k, v in self.constants.items()}
        self.equations: dict[str, sympy.Expr] = {
            state: self._checked_expression(f"equation for {state!r}", equations[state],
                                            allowed, const_subs)
            for state in self.states
        }
        measured_derivatives = {d for s, d in self.derivative_names.items()
                                if d not in self.states}
        self.outputs: dict[str, sympy.Expr] = {
            o: self._checked_expression(f"output equation for {o!r}", expr,
                                        (allowed | measured_derivatives) - {o}, const_subs)
            for o, expr in output_exprs.items()
        }

        params = set(self.parameter_symbols)
        if regressed is None:
            regressed = list(self.outputs) if self.outputs else [
                s for s in self.states if self.equations[s].free_symbols & params]
        self.regressed = tuple(regressed)
        bad = [s for s in self.regressed if s not in self.states and s not in self.outputs]
        if bad:
            raise ModelError(f"model {name!r}: regressed names neither states nor outputs: "
                             f"{bad}; states are {list(self.states)}, outputs "
                             f"{list(self.outputs)}")
        if len(set(self.regressed)) != len(self.regressed):
            raise ModelError(f"model {name!r}: regressed lists a name twice: "
                             f"{list(self.regressed)}")
        if not self.regressed:
            raise ModelError(f"model {name!r}: no equation depends on a parameter")
        if len(self.regressed) * len(self.parameters) > MAX_REGRESSOR_ENTRIES:
            raise ModelError(
                f"model {name!r}: {len(self.regressed)} regressed equations x "
                f"{len(self.parameters)} parameters make a regressor matrix of "
                f"{len(self.regressed) * len(self.parameters)} entries; at most "
                f"{MAX_REGRESSOR_ENTRIES} are supported"
            )
        self._warn_unidentifiable()

    def _checked_expression(self, what: str, expr: Any, allowed: set[str],
                            const_subs: dict[sympy.Symbol, float]) -> sympy.Expr:
        """A user's equation as a bounded SymPy expression over known names, with the
        constants substituted."""
        name = self.name
        if not isinstance(expr, sympy.Basic):
            if isinstance(expr, (int, float)):
                expr = sympy.Float(expr)
            else:
                raise ModelError(
                    f"model {name!r}: {what} must be a SymPy expression, got "
                    f"{type(expr).__name__}; parse strings with "
                    "hopfield_id.model.expressions.parse_expression"
                )
        size = _tree_size(expr, MAX_EQUATION_SIZE)
        if size > MAX_EQUATION_SIZE:
            raise ModelError(
                f"model {name!r}: the {what} has more than {MAX_EQUATION_SIZE} operations; "
                "split it or simplify it by hand"
            )
        # Symbols are matched by name so users may build them with any assumptions.
        expr = expr.xreplace({s: _symbol(s.name) for s in expr.free_symbols})
        undefined = sorted(s.name for s in expr.free_symbols if s.name not in allowed)
        if undefined:
            raise ModelError(
                f"model {name!r}: {what} uses undefined symbol(s) {', '.join(undefined)}; "
                "declare them as states, inputs, parameters or constants"
            )
        try:
            return substitute(expr, const_subs)
        except ExpressionError as exc:
            raise ModelError(f"model {name!r}: in the {what}, {exc.reason}") from None

    # -- symbols -----------------------------------------------------------------------
    @cached_property
    def state_symbols(self) -> tuple[sympy.Symbol, ...]:
        """State symbols in order."""
        return tuple(_symbol(s) for s in self.states)

    @cached_property
    def input_symbols(self) -> tuple[sympy.Symbol, ...]:
        """Input symbols in order."""
        return tuple(_symbol(s) for s in self.inputs)

    @cached_property
    def parameter_symbols(self) -> tuple[sympy.Symbol, ...]:
        """Parameter symbols in estimation order."""
        return tuple(_symbol(p.name) for p in self.parameters)

    @cached_property
    def signals(self) -> tuple[str, ...]:
        """Measured signal names: states, inputs, the derivatives of regressed states and
        those output equations use, then the outputs."""
        out: list[str] = [*self.states, *self.inputs]
        used = set().union(*(e.free_symbols for e in self.outputs.values()))
        used_names = {s.name for s in used}
        for s in self.states:
            d = self.derivative_names[s]
            if (s in self.regressed or d in used_names) and d not in out:
                out.append(d)
        out.extend(o for o in self.outputs if o not in out)
        return tuple(out)

    @property
    def measured_derivatives(self) -> dict[str, str]:
        """The state derivatives that are measured signals (not states themselves):
        derivative name -> its state (``{"xddot": "xdot"}``)."""
        return {self.derivative_names[s]: s for s in self.states
                if self.derivative_names[s] in self.signals
                and self.derivative_names[s] not in self.states}

    @property
    def regression_equations(self) -> dict[str, sympy.Expr]:
        """Each regressed equation's right-hand side: $f_i$ for a state, the output
        equation's for an output."""
        return {r: self.equations[r] if r in self.states else self.outputs[r]
                for r in self.regressed}

    @property
    def regression_outputs(self) -> tuple[str, ...]:
        """The measured quantity each regressed equation predicts: the derivative of a
        regressed state (``xddot``), or the output itself (``tau``)."""
        return tuple(self.derivative_names[r] if r in self.states else r
                     for r in self.regressed)

    @cached_property
    def signal_symbols(self) -> tuple[sympy.Symbol, ...]:
        """Symbols of [`signals`][hopfield_id.model.GrayBoxModel.signals]."""
        return tuple(_symbol(s) for s in self.signals)

    # -- structure -----------------------------------------------------------------------
    @cached_property
    def _structure(self) -> dict[str, _Dependence]:
        """How each regressed equation depends on the parameters (bounded analysis)."""
        # The expansions of all the equations share one budget: forty equations of
        # 990 terms each would otherwise cost minutes of expanding and printing.
        remaining = MAX_MODEL_EXPANDED_TERMS
        out = {}
        for s, expr in self.regression_equations.items():
            limit = min(MAX_EXPANDED_TERMS, remaining)
            predicted = _expanded_terms(expr, limit) if limit > 0 else None
            out[s] = _dependence(self.name, s, expr, self.parameter_symbols,
                                 limit if predicted is not None else 0)
            if predicted is not None:
                remaining -= predicted
        return out

    def nonlinear_parameters(self) -> list[tuple[str, str, str]]:
        """Where parameters enter regressed equations non-affinely.

        Returns
        -------
        list of (state, parameter, how)
            Parameters that do not occur only as a factor of their terms come first (they
            are the ones "inside a nonlinearity"); then parameters whose coefficient
            depends on another parameter (products such as $\\theta_1 e^{\\theta_2 x}$).
        """
        curved, products = [], []
        for s, dependence in self._structure.items():
            for p in dependence.curved:
                curved.append((s, p.name, "enters nonlinearly"))
            for p, others in dependence.products.items():
                listing = ", ".join(q.name for q in others)
                products.append((s, p.name, f"is multiplied by a function of {listing}"))
        return curved + products

    @property
    def is_affine(self) -> bool:
        """Whether every regressed equation is affine in the parameters."""
        return not self.nonlinear_parameters()

    def _warn_unidentifiable(self) -> None:
        """Warn about parameters the regression cannot determine (identical, proportional
        or zero columns of $A$), naming them."""
        used: set[sympy.Symbol] = set()
        for expr in self.regression_equations.values():
            used |= expr.free_symbols
        unused = [p.name for p in self.parameters if _symbol(p.name) not in used]
        if unused:
            if len(unused) == 1:
                subject = f"parameter {unused[0]!r} appears"
            else:
                subject = f"{len(unused)} parameters appear"
                listing = ", ".join(map(repr, unused[:10]))
                if len(unused) > 10:
                    listing += f", ... and {len(unused) - 10} more"
                subject += f" ({listing})"
            warnings.warn(
                f"model {self.name!r}: {subject} in no regressed equation (regressed: "
                f"{', '.join(self.regressed)}); the data carry no information about "
                f"{'it' if len(unused) == 1 else 'them'}, so estimates stay at their "
                "initial values. Use them in an equation or remove them.",
                IdentifiabilityWarning,
                stacklevel=3,
            )
        if not self.is_affine:
            return
        for group in _proportional_columns(self._structure, self.parameter_symbols):
            names = ", ".join(repr(p.name) for p in group)
            warnings.warn(
                f"model {self.name!r}: parameters {names} have identical or proportional "
                "regressor columns; the data determine only a combination of them, not "
                "each one. Merge them into one parameter or fix all but one.",
                IdentifiabilityWarning,
                stacklevel=3,
            )

    def linear_regression(self) -> LinearRegression:
        """Extract and compile $y - b = A\\theta$ for an affine model.

        Raises
        ------
        NonlinearParameterError
            Naming the first equation and parameter that enter non-affinely.
        """
        bad = self.nonlinear_parameters()
        if bad:
            name, param, how = bad[0]
            equation = (f"d{name}/dt = {self.equations[name]}" if name in self.states
                        else f"{name} = {self.outputs[name]}")
            raise NonlinearParameterError(
                f"model {self.name!r} is not affine in its parameters: in the equation "
                f"{equation}, parameter {param!r} {how}; estimate it with the signal "
                "family (highorder_hopfield, nonlinear_gradient, ekf), or write the model "
                "in a form affine in its parameters (an output equation, e.g. the inverse "
                "dynamics)"
            )
        return LinearRegression(self)

    @cached_property
    def discontinuities(self) -> tuple[str, ...]:
        """The discontinuous functions in the equations (``sign``, ``Abs``, ``Min``,
        ``Max``, ``Heaviside``, ``floor``, ``ceiling``, ``Piecewise``), by name: their
        right-hand side is not smooth, so adaptive integrators stall at a sticking point
        (see [`hopfield_id.simulation.simulate_plant`][])."""
        kinds = (sympy.sign, sympy.Abs, sympy.Min, sympy.Max, sympy.Heaviside, sympy.floor,
                 sympy.ceiling, sympy.Piecewise)
        found = set()
        for expr in self.equations.values():
            for kind in kinds:
                if expr.has(kind):
                    found.add(kind.__name__)
        return tuple(sorted(found))

    def with_parameters(
        self,
        *,
        nominal: Sequence[float] | None = None,
        lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None,
        name: str | None = None,
    ) -> GrayBoxModel:
        """The same model with other nominal values and/or bounds.

        The equations, signals and parameter names are unchanged (so compiled functions
        are shared); each given vector replaces the corresponding value of every
        parameter, in estimation order.

        Raises
        ------
        ModelError
            A vector of the wrong length, or bounds that do not contain the nominal value.
        """
        n = self.n_parameters
        values = {}
        for key, given in (("nominal", nominal), ("lower", lower), ("upper", upper)):
            if given is None:
                continue
            vec = [float(v) for v in given]
            if len(vec) != n:
                raise ModelError(f"model {self.name!r}: {key} needs {n} values "
                                 f"({', '.join(self.parameter_names)}); got {len(vec)}")
            values[key] = vec
        params = [
            Parameter(p.name, values.get("nominal", [q.nominal for q in self.parameters])[j],
                      values.get("lower", [q.lower for q in self.parameters])[j],
                      values.get("upper", [q.upper for q in self.parameters])[j],
                      p.unit, p.description)
            for j, p in enumerate(self.parameters)
        ]
        return GrayBoxModel(
            name=self.name if name is None else name, states=self.states, inputs=self.inputs,
            parameters=params, equations=self.equations, constants=self.constants,
            derivative_names=self.derivative_names, outputs=self.outputs,
            regressed=self.regressed, description=self.description,
        )

    @cached_property
    def rhs(self) -> CompiledExpressions:
        """Compiled $f(x, u, \\theta)$: arguments are states, inputs, parameters."""
        args = [*self.state_symbols, *self.input_symbols, *self.parameter_symbols]
        return compile_expressions(args, [self.equations[s] for s in self.states])

    @cached_property
    def output_function(self) -> CompiledExpressions | None:
        """Compiled output equations: arguments are states, inputs, the state derivatives
        (``derivative_names`` order), parameters; None without outputs."""
        if not self.outputs:
            return None
        derivs = [_symbol(self.derivative_names[s]) for s in self.states]
        args = [*self.state_symbols, *self.input_symbols, *derivs, *self.parameter_symbols]
        return compile_expressions(args, list(self.outputs.values()))

    def __repr__(self) -> str:
        return (
            f"GrayBoxModel(name={self.name!r}, states={self.states}, inputs={self.inputs}, "
            f"parameters={self.parameter_names})"
        )


@dataclass(frozen=True)
class RegressionSamples:
    """Regression samples $y_k = A_k \\theta$ over a record.

    Attributes
    ----------
    A : ndarray, shape (N, m, n)
    y : ndarray, shape (N, m)
    """

    A: np.ndarray
    y: np.ndarray

    def __len__(self) -> int:
        return int(self.A.shape[0])


class LinearRegression:
    """Compiled regression of an affine model (see
    [`GrayBoxModel.linear_regression`][hopfield_id.model.GrayBoxModel.linear_regression]).

    Attributes
    ----------
    model : GrayBoxModel
    A_symbolic : sympy.Matrix, shape (m, n)
    b_symbolic : sympy.Matrix, shape (m, 1)
        The parameter-free part $b(x, u)$.
    y_symbolic : sympy.Matrix, shape (m, 1)
        $\\dot x_i - b_i$ (a state) or $o_i - b_i$ (an output) over the signal
        symbols.
    """

    def __init__(self, model: GrayBoxModel) -> None:
        self.model = model
        thetas = model.parameter_symbols
        zero = sympy.S.Zero
        rows_A, rows_b, rows_y = [], [], []
        for s, measured in zip(model.regressed, model.regression_outputs, strict=True):
            # The coefficients and offset of the bounded analysis: d f/d theta_j and
            # f(theta = 0) of the (expanded, when small) equation.
            dependence = model._structure[s]
            rows_A.append([dependence.coefficients.get(p, zero) for p in thetas])
            b = dependence.offset
            rows_b.append(b)
            rows_y.append(_symbol(measured) - b)
        self.A_symbolic = sympy.Matrix(rows_A)
        self.b_symbolic = sympy.Matrix(rows_b)
        self.y_symbolic = sympy.Matrix(rows_y)
        self.m = len(rows_A)
        self.n = len(thetas)
        exprs = list(self.A_symbolic) + list(self.y_symbolic)
        self.compiled = compile_expressions(model.signal_symbols, exprs)

    @property
    def signals(self) -> tuple[str, ...]:
        """Signal names, the column order of the sample matrix."""
        return self.model.signals

    def samples(self, signals: np.ndarray) -> RegressionSamples:
        """Regression samples for a record of signals.

        Parameters
        ----------
        signals : ndarray, shape (N, p)
            Columns in the order of [`signals`][hopfield_id.model.LinearRegression.signals].

        Returns
        -------
        RegressionSamples
        """
        Z = np.asarray(signals, dtype=float)
        p = len(self.signals)
        if Z.ndim != 2 or Z.shape[1] != p:
            raise DataError(
                f"signals must have shape (N, {p}) with columns {', '.join(self.signals)}; "
                f"got shape {Z.shape}"
            )
        if Z.shape[0] == 0:
            raise DataError("signals is empty: need at least one sample")
        if not np.all(np.isfinite(Z)):
            row, col = np.argwhere(~np.isfinite(Z))[0]
            raise DataError(
                f"signals contain a non-finite value at sample {row}, signal "
                f"{self.signals[col]!r}; clean or drop such samples first"
            )
        # The compiled row loop, not the vectorised NumPy function: a streamed sample
        # (OnlineEstimator) is evaluated by the same compiled ``row``, so replaying a
        # record gives the stream's samples bit for bit (NumPy's vectorised sin, exp, ...
        # may round differently from the C library's in the last bit).
        Z = np.ascontiguousarray(Z)
        out = np.empty((Z.shape[0], len(self.compiled.expressions)))
        self.compiled.rows(Z, out)
        mn = self.m * self.n
        A = np.ascontiguousarray(out[:, :mn].reshape(-1, self.m, self.n))
        y = np.ascontiguousarray(out[:, mn:])
        return RegressionSamples(A=A, y=y)


# -- bounded symbolic analysis ---------------------------------------------------------------
def _tree_size(expr: sympy.Basic, limit: int) -> int:
    """Number of nodes of ``expr`` (counting shared sub-trees again), or ``limit + 1``."""
    count = 0
    stack = [expr]
    while stack:
        node = stack.pop()
        count += 1
        if count > limit:
            return limit + 1
        stack.extend(node.args)
    return count


def _expanded_terms(expr: sympy.Basic, limit: int) -> int | None:
    """Upper bound on the terms ``sympy.expand(expr)`` makes, also inside function
    arguments and denominators, or None if some sub-expression would exceed ``limit``.

    A sum has the terms of its summands, a product the product of its factors' terms,
    an integer power ``(t_1 + ... + t_k)**n`` the ``C(n + k - 1, k - 1)`` monomials of
    the multinomial theorem; any other node is one term after expansion.
    """
    memo: dict[sympy.Basic, int] = {}

    def terms(node: sympy.Basic) -> int:
        known = memo.get(node)
        if known is not None:
            return known
        if not node.args:
            result = 1
        elif node.is_Add:
            result = sum(terms(a) for a in node.args)
        elif node.is_Mul:
            result = 1
            for a in node.args:
                result *= terms(a)
                if result > limit:
                    break
        elif node.is_Pow:
            k = terms(node.base)
            terms(node.exp)
            exponent = node.exp
            result = 1
            if k > 1 and exponent.is_Rational:
                # x**(7/2) expands as x**3 * sqrt(x): the integer part counts.
                n = abs(int(exponent.p)) // int(exponent.q)
                # The multinomial is expanded in denominators too (1/(x+1)**2).
                work = math.comb(n + k - 1, k - 1) if n <= limit else limit + 1
                if work > limit:
                    raise _TooLarge
                result = work if exponent > 0 else 1
        else:
            for a in node.args:
                terms(a)
            result = 1
        if result > limit:
            raise _TooLarge
        memo[node] = result
        return result

    try:
        return terms(expr)
    except (_TooLarge, RecursionError):
        return None


class _TooLarge(Exception):
    """An expansion would exceed its bound."""


@dataclass(frozen=True)
class _Dependence:
    """How one equation depends on the parameters.

    ``coefficients[p]`` is $\\partial f/\\partial p$ for every parameter in
    ``f``, ``offset`` is $f$ at $\\theta = 0$ (only when ``f`` is affine),
    ``curved`` lists the parameters that enter non-affinely, ``products`` maps a
    parameter to the other parameters its coefficient contains.
    """

    coefficients: dict[sympy.Symbol, sympy.Expr]
    offset: sympy.Expr
    curved: tuple[sympy.Symbol, ...]
    products: dict[sympy.Symbol, tuple[sympy.Symbol, ...]]


def affine_in(expr: sympy.Basic, p: sympy.Symbol) -> bool:
    """Whether ``expr`` is affine in ``p`` by its structure: ``p`` occurs only in sums,
    and in products as the factor of an affine sub-expression.

    Time linear in the size of ``expr`` (no ``simplify``), so it is safe on equations
    from untrusted files; an expression affine only after cancellation counts as not
    affine.
    """
    if expr == p or p not in expr.free_symbols:
        return True
    if expr.is_Add:
        return all(affine_in(a, p) for a in expr.args)
    if expr.is_Mul:
        dependent = [a for a in expr.args if p in a.free_symbols]
        return len(dependent) == 1 and affine_in(dependent[0], p)
    return False


def _dependence(
    model: str, state: str, expr: sympy.Expr, parameters: tuple[sympy.Symbol, ...],
    limit: int = MAX_EXPANDED_TERMS,
) -> _Dependence:
    """Coefficients and offset of ``expr`` in the parameters, within the bounds
    (``expand`` only when it makes at most ``limit`` terms)."""
    params = frozenset(parameters)
    try:
        if limit > 0 and _expanded_terms(expr, limit) is not None:
            # Small enough: expanded, the form the regression always had.
            expr = sympy.expand(expr)
        terms = sympy.Add.make_args(expr)
        by_parameter: dict[sympy.Symbol, list[sympy.Expr]] = {}
        for term in terms:
            for p in term.free_symbols & params:
                by_parameter.setdefault(p, []).append(term)
        coefficients: dict[sympy.Symbol, sympy.Expr] = {}
        curved: list[sympy.Symbol] = []
        products: dict[sympy.Symbol, tuple[sympy.Symbol, ...]] = {}
        for p in parameters:
            containing = by_parameter.get(p)
            if not containing:
                continue
            if not all(affine_in(t, p) for t in containing):
                curved.append(p)
                continue
            # d/dp of a sum is the sum of the derivatives of the terms that contain p:
            # the same expression sympy.diff(expr, p) gives, in time linear in the terms.
            coefficient = sympy.Add(*[t.diff(p) for t in containing])
            others = coefficient.free_symbols & params
            if others:
                products[p] = tuple(sorted(others, key=lambda q: q.name))
            coefficients[p] = coefficient
        offset = sympy.S.Zero
        if not curved and not products:
            offset = expr.xreplace(dict.fromkeys(by_parameter, sympy.S.Zero))
    except RecursionError:
        raise ModelError(
            f"model {model!r}: the equation for {state!r} is nested too deeply to analyse"
        ) from None
    return _Dependence(coefficients, offset, tuple(curved), products)


def _column_key(
    entries: Sequence[sympy.Expr],
) -> tuple[tuple[object, ...], sympy.Expr] | None:
    """``(shape, scale)`` of a regressor column: two columns are exactly proportional
    when their shapes are equal; None for a zero column."""
    shape: list[object] = []
    scale = None
    for entry in entries:
        if entry == 0:
            shape.append(None)
            continue
        monomials = []
        for term in sympy.Add.make_args(entry):
            coefficient, monomial = term.as_coeff_Mul()
            if scale is None:
                scale = coefficient
            monomials.append((monomial, coefficient / scale))
        shape.append(frozenset(monomials))
    if scale is None:
        return None
    return tuple(shape), scale


def _proportional_columns(
    structure: Mapping[str, _Dependence], parameters: tuple[sympy.Symbol, ...]
) -> list[list[sympy.Symbol]]:
    """Groups of at least two parameters whose columns of A are exactly proportional."""
    groups: dict[tuple[object, ...], list[sympy.Symbol]] = {}
    for p in parameters:
        key = _column_key([d.coefficients.get(p, sympy.S.Zero) for d in structure.values()])
        if key is not None:
            groups.setdefault(key[0], []).append(p)
    return [group for group in groups.values() if len(group) > 1]
