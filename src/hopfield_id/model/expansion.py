r"""Symbolic construction of the high-order network's energy, done once per model.

For a model $\dot x_i = f_i(x, u, \theta)$ with measured derivatives $\dot x_i$
(the regressed states), the prediction error is $e_i(\theta) = f_i(x, u, \theta) - \dot x_i$
and the network minimises $V = \kappa \|e\|^2$ with $\kappa \in \{1, \tfrac12\}$.

Taylor variant (paper Eq. 9)
    $f$ is replaced by its Taylor polynomial of order $r$ in the deviation
    $\delta = \theta - \theta_0$ from an expansion point $\theta_0$,

    $$
    f_r(\delta) = \sum_{|\alpha| \le r} \frac{\partial^\alpha f(\theta_0)}{\alpha!}
    \delta^\alpha ,
    $$

    so $e_r$ and $V_r = \kappa\|e_r\|^2$ are polynomials in $\delta$ whose
    coefficients are functions of the signals (and of $\theta_0$). $\theta_0$ is
    the nominal point (the paper's choice) or, per sample, the current estimate (a *moving*
    expansion point). The coefficients are kept as functions of a symbolic $\theta_0$
    so the same compiled code serves both.

Exact variant
    No truncation: the network integrates $\dot\mu = -\partial V/\partial s$ of the
    exact $V$, using $e$, the Jacobian $\partial f/\partial\theta$ and the
    Hessians $\partial^2 f_i/\partial\theta^2$.

The number of monomials of $V_r$ in $n$ parameters is at most
$\binom{n + 2r}{n} - 1$, i.e. $O(n^{2r})$; `taylor_energy` refuses
expansions above ``max_terms`` before doing any symbolic work.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import sympy

from ..errors import SettingError
from .graybox import GrayBoxModel, _expanded_terms

__all__ = [
    "DEFAULT_MAX_TERMS",
    "MAX_EXPANDED_WEIGHT_TERMS",
    "MAX_TOTAL_WEIGHT_TERMS",
    "ExpansionBudget",
    "ExpansionTooLargeError",
    "TaylorEnergy",
    "bounded_expand",
    "count_energy_terms",
    "exact_residuals",
    "multi_indices",
    "taylor_energy",
    "taylor_residuals",
]

DEFAULT_MAX_TERMS = 1000
#: Most terms one ``sympy.expand`` of a weight, coefficient or energy may produce,
#: predicted from the expression's structure before expanding (``(x + u + 1)**1000``
#: would make half a million, and ``expand`` would run for hours).
MAX_EXPANDED_WEIGHT_TERMS = 2_000
#: Most terms all the expansions of one weights or energy computation make together.
MAX_TOTAL_WEIGHT_TERMS = 3_000
"""Largest number of monomials of $V_r$ built without being asked explicitly."""


class ExpansionTooLargeError(SettingError):
    """A Taylor expansion would produce more weight terms than allowed."""


class ExpansionBudget:
    """The terms the expansions of one symbolic computation may still make.

    Each ``expand`` is predicted from the expression's structure before it runs and
    refused above `MAX_EXPANDED_WEIGHT_TERMS`; the predictions of all of them
    together are refused above `MAX_TOTAL_WEIGHT_TERMS`, since many expansions just
    under the first bound would still run for minutes.
    """

    def __init__(self, total: int = 0) -> None:
        self.remaining = total or MAX_TOTAL_WEIGHT_TERMS

    def expand(self, expr: sympy.Expr, what: str) -> sympy.Expr:
        """``sympy.expand(expr)`` within the budget.

        Raises
        ------
        ExpansionTooLargeError
            Naming ``what`` was being expanded and the limit.
        """
        limit = min(MAX_EXPANDED_WEIGHT_TERMS, self.remaining)
        predicted = _expanded_terms(expr, limit)
        if predicted is None:
            total = limit < MAX_EXPANDED_WEIGHT_TERMS
            raise ExpansionTooLargeError(
                f"expanding {what} would give more than "
                + (f"the {MAX_TOTAL_WEIGHT_TERMS} terms all expansions may make together"
                   if total else f"{MAX_EXPANDED_WEIGHT_TERMS} terms")
                + " (a high power of a sum in an equation?); use the exact variant "
                "(variant='exact', --variant exact), a lower order, or write the equation "
                "with smaller powers"
            )
        self.remaining -= predicted
        return sympy.expand(expr)


def bounded_expand(expr: sympy.Expr, what: str,
                   budget: ExpansionBudget | None = None) -> sympy.Expr:
    """``sympy.expand(expr)`` within ``budget`` (default a fresh one): see
    `ExpansionBudget`."""
    return (budget if budget is not None else ExpansionBudget()).expand(expr, what)


def multi_indices(n: int, max_degree: int, min_degree: int = 0) -> list[tuple[int, ...]]:
    """Exponent vectors $\\alpha \\in \\mathbb N^n$ with ``min <= |alpha| <= max``.

    Sorted by total degree, then lexicographically descending (``(2,0) < (1,1) < (0,2)``),
    the order every table of this package uses.
    """
    out: list[tuple[int, ...]] = []
    for deg in range(min_degree, max_degree + 1):
        for combo in itertools.combinations_with_replacement(range(n), deg):
            alpha = [0] * n
            for j in combo:
                alpha[j] += 1
            out.append(tuple(alpha))
    return out


def count_energy_terms(n: int, order: int) -> int:
    """Upper bound on the non-constant monomials of $V_r$: $\\binom{n+2r}{n} - 1$."""
    return math.comb(n + 2 * order, n) - 1


def deviation_symbols(model: GrayBoxModel) -> tuple[sympy.Symbol, ...]:
    """Symbols $\\delta_j = \\theta_j - \\theta_{0,j}$ (named ``delta_<param>``)."""
    return tuple(sympy.Symbol(f"delta_{p}", real=True) for p in model.parameter_names)


def point_symbols(model: GrayBoxModel) -> tuple[sympy.Symbol, ...]:
    """Symbols of the expansion point $\\theta_0$ (named ``<param>_0``)."""
    return tuple(sympy.Symbol(f"{p}_0", real=True) for p in model.parameter_names)


def _regressed_residuals(model: GrayBoxModel) -> list[sympy.Expr]:
    return [expr - sympy.Symbol(measured, real=True)
            for expr, measured in zip(model.regression_equations.values(),
                                      model.regression_outputs, strict=True)]


def exact_residuals(model: GrayBoxModel) -> list[sympy.Expr]:
    """$e_i(\\theta) = f_i(x, u, \\theta) - \\dot x_i$ for every regressed state, and
    $g_i(\\theta) - o_i$ for every regressed output equation."""
    return _regressed_residuals(model)


def taylor_residuals(
    model: GrayBoxModel, order: int, budget: ExpansionBudget | None = None
) -> list[dict[tuple[int, ...], sympy.Expr]]:
    r"""Taylor polynomial of each residual in $\delta$, around a symbolic $\theta_0$.

    Returns
    -------
    list of dict
        One dict per regressed state mapping exponent $\alpha$ to
        $\partial^\alpha e_i(\theta_0)/\alpha!$ (a function of the signals and of the
        symbols `point_symbols`); zero coefficients are omitted.
    """
    thetas = model.parameter_symbols
    point = dict(zip(thetas, point_symbols(model), strict=True))
    budget = budget if budget is not None else ExpansionBudget()
    out = []
    for e in _regressed_residuals(model):
        cache: dict[tuple[int, ...], sympy.Expr] = {(0,) * len(thetas): e}
        poly: dict[tuple[int, ...], sympy.Expr] = {}
        for alpha in multi_indices(len(thetas), order):
            if alpha not in cache:
                # Differentiate the cached parent (one fewer derivative on the last index).
                j = max(k for k, a in enumerate(alpha) if a > 0)
                parent = tuple(a - (k == j) for k, a in enumerate(alpha))
                cache[alpha] = sympy.diff(cache[parent], thetas[j])
            d = cache[alpha]
            if d == 0:
                continue
            fact = math.prod(math.factorial(a) for a in alpha)
            coeff = budget.expand(d.xreplace(point) / fact, "a Taylor coefficient")
            if coeff != 0:
                poly[alpha] = coeff
        out.append(poly)
    return out


@dataclass(frozen=True)
class TaylorEnergy:
    r"""The truncated energy $V_r(\delta) = \kappa\|e_r(\delta)\|^2$ without its constant.

    Attributes
    ----------
    model : GrayBoxModel
    order : int
        Taylor order $r$.
    kappa : float
        Scale of the Lyapunov function, 1 or 1/2.
    residuals : list of dict
        `taylor_residuals` of the model.
    coefficients : dict of tuple to sympy.Expr
        Exponent $\alpha$ (``1 <= |alpha| <= 2r``) to the coefficient of
        $\delta^\alpha$ in $V_r$, a function of the signals and of
        $\theta_0$ (`point_symbols`). Only non-zero entries.
    """

    model: GrayBoxModel
    order: int
    kappa: float
    residuals: list[dict[tuple[int, ...], sympy.Expr]]
    coefficients: dict[tuple[int, ...], sympy.Expr]

    @property
    def exponents(self) -> list[tuple[int, ...]]:
        """Exponents of `coefficients`, in table order."""
        return list(self.coefficients)

    def polynomial(self, delta: Sequence[sympy.Expr] | None = None) -> sympy.Expr:
        """$V_r$ as an expression in ``delta`` (default `deviation_symbols`)."""
        d = deviation_symbols(self.model) if delta is None else tuple(delta)
        return sympy.Add(
            *(c * sympy.Mul(*(x**a for x, a in zip(d, alpha, strict=True)))
              for alpha, c in self.coefficients.items())
        )

    def residual_polynomials(self, delta: Sequence[sympy.Expr] | None = None) -> list[sympy.Expr]:
        """Each $e_{r,i}$ as an expression in ``delta``."""
        d = deviation_symbols(self.model) if delta is None else tuple(delta)
        return [
            sympy.Add(*(c * sympy.Mul(*(x**a for x, a in zip(d, alpha, strict=True)))
                        for alpha, c in poly.items()))
            for poly in self.residuals
        ]


def check_kappa(kappa: float) -> float:
    """Validate $\\kappa \\in \\{1, 1/2\\}$."""
    k = float(kappa)
    if k not in (1.0, 0.5):
        raise SettingError(
            f"lyapunov_scale (kappa) must be 1 (V = ||e||^2, the paper's Eq. 12) or 0.5 "
            f"(V = ||e||^2 / 2, the first-order network's convention); got {kappa!r}"
        )
    return k


def taylor_energy(
    model: GrayBoxModel, order: int, *, kappa: float, max_terms: int = DEFAULT_MAX_TERMS,
    budget: ExpansionBudget | None = None,
) -> TaylorEnergy:
    """Build `TaylorEnergy` for ``model`` at Taylor order ``order``.

    Parameters
    ----------
    model : GrayBoxModel
    order : int
        $r \\ge 1$.
    kappa : float
        1 or 1/2.
    max_terms : int
        Refuse when `count_energy_terms` exceeds this.
    budget : ExpansionBudget, optional
        Shared with the caller's own expansions (default a fresh one).

    Raises
    ------
    ExpansionTooLargeError
        When the expansion would exceed ``max_terms`` monomials.
    """
    if int(order) != order or order < 1:
        raise SettingError(f"order must be an integer >= 1, got {order!r}")
    order = int(order)
    kappa = check_kappa(kappa)
    n = model.n_parameters
    size = count_energy_terms(n, order)
    if size > max_terms:
        raise ExpansionTooLargeError(
            f"a Taylor expansion of order {order} in {n} parameters gives up to {size} "
            f"weight terms (binomial(n + 2r, n) - 1), more than max_terms = {max_terms}; "
            "use a lower order, the exact variant (variant='exact', no weight tensors), "
            "or raise max_terms deliberately"
        )
    budget = budget if budget is not None else ExpansionBudget()
    residuals = taylor_residuals(model, order, budget)
    coeffs: dict[tuple[int, ...], sympy.Expr] = {}
    for poly in residuals:
        items = list(poly.items())
        for (a, ca), (b, cb) in itertools.product(items, items):
            g = tuple(x + y for x, y in zip(a, b, strict=True))
            if sum(g) == 0:
                continue  # the constant term does not move the minimum
            coeffs[g] = coeffs.get(g, sympy.Integer(0)) + ca * cb
    scale = sympy.Rational(1, 2) if kappa == 0.5 else sympy.Integer(1)
    table: dict[tuple[int, ...], sympy.Expr] = {}
    for alpha in multi_indices(n, 2 * order, 1):
        if alpha in coeffs:
            c = budget.expand(scale * coeffs[alpha], "an energy coefficient")
            if c != 0:
                table[alpha] = c
    return TaylorEnergy(model=model, order=order, kappa=kappa, residuals=residuals,
                        coefficients=table)
