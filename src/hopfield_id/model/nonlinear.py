"""Compiled functions of a model whose parameters may enter nonlinearly.

The signal-sample estimators (`hopfield_id.estimators.highorder`,
`hopfield_id.estimators.ekf`) never touch SymPy: everything symbolic about a model
(residuals, their parameter Jacobians and Hessians, Taylor energies) is derived here once
and compiled to numeric functions (`hopfield_id.model.codegen.compile_expressions`).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import sympy

from ..errors import ModelError
from .codegen import CompiledExpressions, compile_expressions
from .expansion import DEFAULT_MAX_TERMS, exact_residuals, point_symbols, taylor_energy
from .graybox import MAX_REGRESSOR_ENTRIES, GrayBoxModel

__all__ = ["CompiledTaylorEnergy", "ModelFunctions", "compiled_taylor_energy",
           "model_functions"]


@dataclass
class ModelFunctions:
    """Compiled numeric functions of one model, built once.

    Every function takes the sample ``z`` (columns ``model.signals``) followed by a
    parameter vector, packed in one argument vector.

    Attributes
    ----------
    pred : CompiledExpressions
        $e = f(\\theta) - \\dot x$ (m values).
    jac : CompiledExpressions
        $e$, then $\\partial f/\\partial\\theta$ row-major (m n values).
    hess : CompiledExpressions
        $e$, $\\partial f/\\partial\\theta$, then the Hessians
        $\\partial^2 f_i/\\partial\\theta_j\\partial\\theta_k$ (m n n values).
    """

    model: GrayBoxModel
    pred: CompiledExpressions
    jac: CompiledExpressions
    hess: CompiledExpressions


_CACHE: weakref.WeakKeyDictionary[GrayBoxModel, ModelFunctions] = weakref.WeakKeyDictionary()


def model_functions(model: GrayBoxModel) -> ModelFunctions:
    """Residual, Jacobian and Hessian of ``model`` compiled once (cached per model)."""
    if model in _CACHE:
        return _CACHE[model]
    thetas = model.parameter_symbols
    args = [*model.signal_symbols, *thetas]
    e = exact_residuals(model)
    # The Hessians are m n^2 derivatives: bounded like the regressor before any is taken.
    second = len(e) * len(thetas) ** 2
    if second > MAX_REGRESSOR_ENTRIES:
        raise ModelError(
            f"model {model.name!r}: {len(e)} residuals x {len(thetas)}^2 parameters make "
            f"{second} second derivatives; at most {MAX_REGRESSOR_ENTRIES} are supported "
            "for a model that is not affine in its parameters"
        )
    J = [sympy.diff(ei, t) for ei in e for t in thetas]
    H = [sympy.diff(ei, a, b) for ei in e for a in thetas for b in thetas]
    out = ModelFunctions(
        model=model,
        pred=compile_expressions(args, e),
        jac=compile_expressions(args, [*e, *J]),
        hess=compile_expressions(args, [*e, *J, *H]),
    )
    _CACHE[model] = out
    return out


@dataclass(frozen=True)
class CompiledTaylorEnergy:
    """The Taylor energy $V_r(\\delta)$ of order ``order``, compiled.

    Attributes
    ----------
    order : int
    kappa : float
    exponents : ndarray of int, shape (T, n)
        Exponent $\\alpha_t$ of each monomial $\\delta^{\\alpha_t}$.
    coefficients : CompiledExpressions
        The T coefficients as functions of (sample, expansion point $\\theta_0$).
    """

    order: int
    kappa: float
    exponents: np.ndarray
    coefficients: CompiledExpressions


def compiled_taylor_energy(
    model: GrayBoxModel, order: int, *, kappa: float, max_terms: int = DEFAULT_MAX_TERMS
) -> CompiledTaylorEnergy:
    """`taylor_energy`, compiled for the estimators."""
    energy = taylor_energy(model, order, kappa=kappa, max_terms=max_terms)
    coef = compile_expressions([*model.signal_symbols, *point_symbols(model)],
                               list(energy.coefficients.values()))
    expo = np.array(energy.exponents, dtype=np.int64).reshape(-1, model.n_parameters)
    return CompiledTaylorEnergy(order=energy.order, kappa=energy.kappa,
                                exponents=np.ascontiguousarray(expo), coefficients=coef)
