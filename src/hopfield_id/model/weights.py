r"""Weights and biases of the high-order network in the convention of paper Eq. 5-6.

With states $s$ (deviations $\delta$ or hypercube coordinates), Eq. 6 reads

$$
V = -\sum_{j=2}^{q} \frac{1}{j!} \sum_{i_1 \dots i_j} w_{i_1 \dots i_j}
    s_{i_1} \cdots s_{i_j} + \sum_i I_i s_i ,
\qquad \mathrm{net}_i = -\frac{\partial V}{\partial s_i} .
$$

The tensors $w$ are fully symmetric, so they are stored sparsely, one entry per
multiset of indices. A multiset with multiplicities $\alpha$ ($|\alpha| = j$)
appears $j!/\alpha!$ times in the ordered sum, so matching Eq. 6 with the polynomial
$V = \sum_\alpha v_\alpha s^\alpha$ gives

$$
I_i = v_{e_i}, \qquad w_\alpha = -\alpha!\, v_\alpha \quad (|\alpha| \ge 2).
$$

For Eq. 11 at order 2 and $\kappa = 1$ this yields $I_1 = 2ux - 2x\dot x$,
$w_{11} = -2x^2$, $w_{12} = -(2ux^2 - 2x^2\dot x)$, $w_{112} = -4x^3$,
$w_{1122} = -4x^4$ (expansion at $\theta = 0$); the printed Eq. 13 differs in the
sign of $w_{11}$ and in the factors of $w_{112}$ and $w_{1122}$
(see ``docs/high-order.md``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy

from ..errors import SettingError
from .expansion import (
    DEFAULT_MAX_TERMS,
    ExpansionBudget,
    TaylorEnergy,
    deviation_symbols,
    exact_residuals,
    point_symbols,
    taylor_energy,
)
from .graybox import GrayBoxModel

__all__ = ["NetworkWeights", "exact_network", "network_weights"]


def _nice(value: float) -> sympy.Expr:
    """A short exact number for display (0.5 -> 1/2), else the float."""
    r = sympy.nsimplify(value, rational=True, tolerance=1e-12)
    if isinstance(r, sympy.Rational) and abs(r.q) <= 1000:
        return r
    return sympy.Float(value)


@dataclass(frozen=True)
class NetworkWeights:
    r"""Symbolic weights and biases of one high-order network.

    Attributes
    ----------
    parameters : tuple of str
        Parameter names, the index order of the tensors.
    signals : tuple of str
        Signal names the expressions are written in.
    kappa : float
        The weights realise $V = \kappa\|e_r\|^2$ (minus its constant).
    coordinates : {"deviation", "hypercube"}
        States $\delta = \theta - \theta_0$ (the paper's) or $s$ with
        $\theta = c + D s$.
    expansion_point : dict of str to float
        $\theta_0$ (full values).
    order : int
        Taylor order $r$.
    bias : dict of int to sympy.Expr
        Non-zero $I_i$.
    weights : dict of tuple of int to sympy.Expr
        Non-zero $w$ per sorted multiset of parameter indices (length 2 to 2r).
    states : tuple of sympy.Symbol
        The state symbols the weights act on.
    """

    parameters: tuple[str, ...]
    signals: tuple[str, ...]
    kappa: float
    coordinates: str
    expansion_point: dict[str, float]
    order: int
    bias: dict[int, sympy.Expr]
    weights: dict[tuple[int, ...], sympy.Expr]
    states: tuple[sympy.Symbol, ...]

    # -- Eq. 5-6 rebuilt from the tensors -------------------------------------------------
    def lyapunov(self, states: Sequence[sympy.Expr] | None = None) -> sympy.Expr:
        """$V$ rebuilt through Eq. 6 by summing over every ordered index tuple."""
        s = self.states if states is None else tuple(states)
        V = sympy.Add(*(c * s[i] for i, c in self.bias.items()))
        for M, w in self.weights.items():
            j = len(M)
            perms = math.factorial(j) // math.prod(
                math.factorial(M.count(k)) for k in set(M)
            )
            V -= sympy.Rational(perms, math.factorial(j)) * w * sympy.Mul(*(s[k] for k in M))
        return V

    def net(self, states: Sequence[sympy.Expr] | None = None) -> list[sympy.Expr]:
        """$\\mathrm{net}_i$ through Eq. 5 (equal to $-\\partial V/\\partial s_i$)."""
        s = self.states if states is None else tuple(states)
        V = self.lyapunov(s)
        return [-sympy.diff(V, x) for x in s]

    # -- display ----------------------------------------------------------------------------
    def key(self, M: tuple[int, ...]) -> str:
        """JSON key of a multiset: parameter names joined by commas."""
        return ",".join(self.parameters[k] for k in M)

    def to_json_dict(self) -> dict[str, Any]:
        """The ``hopfield-id weights --json`` document."""
        return {
            "parameters": list(self.parameters),
            "signals": list(self.signals),
            "lyapunov_scale": self.kappa,
            "expansion_point": dict(self.expansion_point),
            "bias": {self.parameters[i]: str(e) for i, e in sorted(self.bias.items())},
            "weights": {self.key(M): str(e) for M, e in self.weights.items()},
        }

    def table(self) -> str:
        """Readable table, one line per non-zero bias and weight."""
        coords = "deviations delta = theta - theta_0" if self.coordinates == "deviation" else (
            "hypercube coordinates s, theta = c + D s")
        point = ", ".join(f"{k} = {v:g}" for k, v in self.expansion_point.items())
        lines = [
            f"Taylor order {self.order}, V = {'' if self.kappa == 1 else '1/2 '}||e||^2, "
            f"states: {coords}",
            f"expansion point: {point}",
            "",
        ]
        rows = [(f"I[{self.parameters[i]}]", str(e)) for i, e in sorted(self.bias.items())]
        rows += [(f"w[{self.key(M)}]", str(e)) for M, e in self.weights.items()]
        width = max((len(a) for a, _ in rows), default=0)
        lines += [f"{a.ljust(width)}  =  {b}" for a, b in rows]
        return "\n".join(lines)

    def pretty(self) -> str:
        """Unicode rendering of every entry (SymPy's pretty printer)."""
        out = []
        for i, e in sorted(self.bias.items()):
            out.append(f"I_{i + 1} =\n{sympy.pretty(e)}")
        for M, e in self.weights.items():
            out.append(f"w_{''.join(str(k + 1) for k in M)} =\n{sympy.pretty(e)}")
        return "\n\n".join(out)

    def latex(self) -> str:
        """LaTeX ``aligned`` block of every entry."""
        rows = [f"I_{{{i + 1}}} &= {sympy.latex(e)}" for i, e in sorted(self.bias.items())]
        rows += [f"w_{{{''.join(str(k + 1) for k in M)}}} &= {sympy.latex(e)}"
                 for M, e in self.weights.items()]
        return "\\begin{aligned}\n" + " \\\\\n".join(rows) + "\n\\end{aligned}"

    def _repr_latex_(self) -> str:
        return "$$" + self.latex() + "$$"


def _weights_from_polynomial(
    coeffs: Mapping[tuple[int, ...], sympy.Expr], budget: ExpansionBudget,
) -> tuple[dict[int, sympy.Expr], dict[tuple[int, ...], sympy.Expr]]:
    bias: dict[int, sympy.Expr] = {}
    weights: dict[tuple[int, ...], sympy.Expr] = {}
    for alpha, v in coeffs.items():
        v = budget.expand(v, "a weight")
        if v == 0:
            continue
        deg = sum(alpha)
        if deg == 1:
            bias[alpha.index(1)] = v
        else:
            M = tuple(k for k, a in enumerate(alpha) for _ in range(a))
            weights[M] = budget.expand(-math.prod(math.factorial(a) for a in alpha) * v,
                                       "a weight")
    weights = dict(sorted(weights.items(), key=lambda kv: (len(kv[0]), kv[0])))
    return bias, weights


def network_weights(
    model: GrayBoxModel,
    *,
    order: int,
    kappa: float = 1.0,
    expansion_point: Sequence[float] | None = None,
    scaled: bool = False,
    lower: Sequence[float] | None = None,
    upper: Sequence[float] | None = None,
    max_terms: int = DEFAULT_MAX_TERMS,
    energy: TaylorEnergy | None = None,
) -> NetworkWeights:
    """Weights and biases of the order-``order`` network of ``model``.

    Parameters
    ----------
    model : GrayBoxModel
    order : int
        Taylor order $r \\ge 1$.
    kappa : float
        1 (paper Eq. 12) or 1/2.
    expansion_point : sequence of float, optional
        $\\theta_0$ (full values); default the nominal values.
    scaled : bool
        Give the weights in hypercube coordinates $s$ ($\\theta = c + Ds$,
        box ``lower``/``upper``, default the model's) instead of deviations.
    max_terms : int
        Size guard, see `taylor_energy`.
    energy : TaylorEnergy, optional
        Reuse an already built expansion.
    """
    budget = ExpansionBudget()
    if energy is None:
        energy = taylor_energy(model, order, kappa=kappa, max_terms=max_terms,
                               budget=budget)
    theta0 = model.theta_nominal if expansion_point is None else np.asarray(
        expansion_point, dtype=float)
    if not np.all(np.isfinite(theta0)):
        # A NaN or an infinity would be printed as weights (nan, zoo), not refused later.
        raise SettingError(f"expansion_point must be finite numbers, got "
                           f"{[float(v) for v in np.ravel(theta0)]}")
    point = {p: _nice(float(v)) for p, v in zip(point_symbols(model), theta0, strict=True)}
    delta = deviation_symbols(model)
    if not scaled:
        coeffs = {a: budget.expand(c.xreplace(point), "a weight")
                  for a, c in energy.coefficients.items()}
        states = delta
        coordinates = "deviation"
    else:
        box = model.box
        lo = box.lower if lower is None else np.asarray(lower, dtype=float)
        hi = box.upper if upper is None else np.asarray(upper, dtype=float)
        c = 0.5 * (lo + hi)
        d = 0.5 * (hi - lo)
        states = tuple(sympy.Symbol(f"s_{p}", real=True) for p in model.parameter_names)
        subs = {
            dj: _nice(float(dd)) * sj + _nice(float(cc)) - point[pj]
            for dj, sj, dd, cc, pj in zip(delta, states, d, c, point_symbols(model), strict=True)
        }
        V = budget.expand(energy.polynomial().xreplace(point).xreplace(subs),
                          "the energy in hypercube coordinates")
        poly = sympy.Poly(V, *states)
        coeffs = {tuple(m): co for m, co in poly.terms() if sum(m) > 0}
        coordinates = "hypercube"
    bias, weights = _weights_from_polynomial(coeffs, budget)
    return NetworkWeights(
        parameters=model.parameter_names,
        signals=model.signals,
        kappa=energy.kappa,
        coordinates=coordinates,
        expansion_point={p: float(v) for p, v in zip(model.parameter_names, theta0, strict=True)},
        order=energy.order,
        bias=bias,
        weights=weights,
        states=tuple(states),
    )


def exact_network(model: GrayBoxModel, kappa: float) -> dict[str, Any]:
    """The exact variant's energy $V = \\kappa\\|e\\|^2$ in the deviations
    $\\delta = \\theta - \\theta_n$ and its $\\mathrm{net} = -\\partial V/\\partial
    \\delta$, as text (what ``hopfield-id weights --variant exact`` prints)."""
    delta = [sympy.Symbol(f"delta_{p}", real=True) for p in model.parameter_names]
    subs = {t: p.nominal + d for t, p, d in
            zip(model.parameter_symbols, model.parameters, delta, strict=True)}
    e = [r.xreplace(subs) for r in exact_residuals(model)]
    V = sympy.Rational(1, 2) * sum(x**2 for x in e) if kappa == 0.5 else sum(x**2 for x in e)
    return {
        "parameters": list(model.parameter_names),
        "signals": list(model.signals),
        "lyapunov_scale": kappa,
        "variant": "exact",
        "expansion_point": {p.name: p.nominal for p in model.parameters},
        "lyapunov": str(V),
        # As differentiated, not simplified: simplify's time has no bound (17 operations
        # with a power of 30 took minutes), and the equations come from users' files.
        "net": {p: str(-sympy.diff(V, d))
                for p, d in zip(model.parameter_names, delta, strict=True)},
    }
