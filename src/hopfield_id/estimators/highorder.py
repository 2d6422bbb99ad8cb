r"""High-order Hopfield estimator (paper Sections 4 and 5.2) and a nonlinear gradient law.

The network state is $\mu$, its output $s = \tanh(\mu/\beta)$ and the estimate
$\theta = c + D s$ (box $[\ell, u]$, centre $c$, half widths $D$), so
estimates never leave the box. The dynamics are

$$
\dot\mu = \mathrm{net}(s) = -\frac{\partial V}{\partial s},
$$

with, for the Taylor variant of order $r$ around $\theta_0$,
$V = \kappa\|e_r\|^2$ written through the weights of Eq. 5-6 (see
[`hopfield_id.model.weights`][]), and for the exact variant $V = \kappa\|e\|^2$
with $e = f(x, u, c + Ds) - \dot x$. A sample is held for its period (zero-order
hold); each held sample is integrated with ``substeps`` exponential Rosenbrock-Euler steps
with the exact Jacobian $\partial\,\mathrm{net}/\partial\mu =
-\nabla^2_s V\,\mathrm{diag}((1 - s_i^2)/\beta)$ (see
`hopfield_id.estimators._numerics`). With a *moving*
expansion point the Taylor polynomial is rebuilt around the current estimate at every
sample (numerically: the same compiled coefficient function evaluated at
$\theta_0 = \hat\theta_k$).

For a model affine in $\theta$, order 1 with $\kappa = 1/2$ is exactly the
first-order network [`hopfield_id.estimators.Hopfield`][].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import SettingError
from ..model.expansion import DEFAULT_MAX_TERMS, check_kappa
from ..model.nonlinear import CompiledTaylorEnergy, compiled_taylor_energy, model_functions
from ..model.parameters import ParameterBox
from ..model.weights import NetworkWeights, network_weights
from . import _signal_kernels
from ._numerics import poly_gradient_hessian
from .base import (
    AbstractSignalEstimator,
    integer_setting,
    internal_field,
    parameter_vector,
    positive_float,
    setting,
)

__all__ = ["HighOrderHopfield", "NonlinearGradient"]

_VARIANTS = ("taylor", "exact")
_EXPANSIONS = ("fixed", "moving")


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class HighOrderHopfield(AbstractSignalEstimator):
    r"""High-order Hopfield network minimising the (truncated) squared prediction error.

    Parameters
    ----------
    model : GrayBoxModel
        Any model; parameters may enter nonlinearly. Only its compiled functions are
        used (`hopfield_id.model.nonlinear`).
    beta : float
        Slope $\beta > 0$ of $\tanh(\mu/\beta)$. Near the centre of the box
        the network behaves like the gradient law $\dot\theta = -k\nabla\|e\|^2$
        with $k_j = \kappa d_j^2/\beta$; smaller $\beta$ is faster.
    variant : {"taylor", "exact"}
        Truncated Taylor energy (the paper) or the exact squared error.
    order : int, optional
        Taylor order $r \ge 1$; required for ``"taylor"``, must be omitted for
        ``"exact"``.
    expansion : {"fixed", "moving"}
        Expand around ``expansion_point`` once, or around the current estimate at every
        sample. Only for ``"taylor"``.
    expansion_point : array_like, optional
        $\theta_0$ for a fixed expansion; default the nominal values.
    lyapunov_scale : float
        $\kappa$ in $V = \kappa\|e\|^2$: 1/2 (default, the convention of the
        first-order network) or 1 (paper Eq. 12).
    lower, upper : array_like, optional
        Box; default the model's parameter bounds.
    theta0 : array_like, optional
        Default initial estimate; default the nominal values.
    substeps : int
        Exponential Rosenbrock-Euler steps per sample.
    max_terms : int
        Size guard of the Taylor expansion (see
        `taylor_energy`).
    label : str, optional
    """

    name: ClassVar[str] = "highorder_hopfield"
    notes: ClassVar[dict[str, str]] = {
        "integration": "exponential Rosenbrock-Euler (exact Jacobian)"}

    beta: float = setting(doc="slope parameter beta of tanh(mu/beta)")
    variant: str = setting(doc="taylor (the paper) or exact")
    order: int | None = setting(default=None, doc="Taylor order r (taylor variant)")
    expansion: str = setting(default="fixed", doc="fixed or moving expansion point")
    expansion_point: Any = setting(default=None, doc="theta0 of a fixed expansion")
    lyapunov_scale: float = setting(default=0.5, doc="kappa in V = kappa |e|^2 (1/2 or 1)")
    lower: Any = setting(default=None, doc="lower bounds (default: the model's)")
    upper: Any = setting(default=None, doc="upper bounds (default: the model's)")
    theta0: Any = setting(default=None, doc="default initial estimate (default nominal)")
    substeps: int = setting(default=4, doc="integration sub-steps per sample")
    max_terms: int = setting(default=DEFAULT_MAX_TERMS, doc="size guard of the expansion")
    #: The compiled Taylor energy (taylor variant), else None.
    _energy: CompiledTaylorEnergy | None = internal_field(None)

    def _validate(self) -> int:
        model = self.model
        variant, expansion, order = self.variant, self.expansion, self.order
        if variant not in _VARIANTS:
            raise SettingError(f"variant must be one of {_VARIANTS}, got {variant!r}")
        if expansion not in _EXPANSIONS:
            raise SettingError(f"expansion must be one of {_EXPANSIONS}, got {expansion!r}")
        if variant == "exact" and order is not None:
            raise SettingError("order must be omitted for variant='exact' (no truncation)")
        if variant == "exact" and (expansion != "fixed" or self.expansion_point is not None):
            raise SettingError("expansion settings only apply to variant='taylor'")
        if variant == "taylor" and order is None:
            raise SettingError("variant='taylor' needs order (an integer >= 1)")
        n = model.n_parameters
        self._set("lyapunov_scale", check_kappa(self.lyapunov_scale))
        self._set("beta", positive_float(self.beta, "beta"))
        self._set("substeps", integer_setting(self.substeps, "substeps", 1))
        size = self._set_bounded_start(
            model.box.lower if self.lower is None else self.lower,
            model.box.upper if self.upper is None else self.upper,
            model.theta_nominal if self.theta0 is None else self.theta0)
        if size != n:
            raise SettingError(f"lower/upper must have {n} entries, got {size}")
        if variant == "taylor":
            point = model.theta_nominal if self.expansion_point is None else \
                self.expansion_point
            self._set("expansion_point", parameter_vector(point, n, "expansion_point"))
            self._set("order", integer_setting(order, "order", 1))
        fns = model_functions(model)
        if variant == "taylor":
            energy = compiled_taylor_energy(model, self.order, kappa=self.lyapunov_scale,
                                            max_terms=self.max_terms)
            self._set("_energy", energy)
            self._set("_module", _signal_kernels.loop_module(
                "hopfield_taylor", fns, energy.coefficients))
            self._set("_expo", energy.exponents)
        else:
            self._set("_energy", None)
            self._set("_module", _signal_kernels.loop_module(
                "hopfield_exact", fns))
            self._set("_expo", np.zeros((0, n), dtype=np.int64))
        if self.label is None:
            self._set("label", "hopfield_exact" if variant == "exact" else
                      f"hopfield_order{self.order}" + ("_moving" if expansion == "moving"
                                                       else ""))
        return n

    def _pack(self) -> np.ndarray:
        box = self._box_checked()
        # The exact variant's step ignores the point; nominal keeps the packing uniform.
        point = (self.expansion_point if self.expansion_point is not None
                 else self.model.theta_nominal)
        return np.concatenate([
            [self.beta, float(self.substeps), self.lyapunov_scale,
             1.0 if self.expansion == "moving" else 0.0],
            box.center, box.half_width, point,
        ])

    def _box_checked(self) -> ParameterBox:
        box = self.box
        assert box is not None
        return box

    @property
    def energy(self) -> CompiledTaylorEnergy | None:
        """The compiled Taylor energy (None for the exact variant)."""
        return self._energy

    def init(self, theta0: Any = None) -> np.ndarray:
        r"""State $\mu = \beta\,\mathrm{artanh}(D^{-1}(\theta_0 - c))$."""
        box = self._box_checked()
        theta = parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")
        box.require_inside(theta, "theta0")
        return box.network_state(theta, self.beta)

    # -- numeric views of the network, for tests and notebooks ---------------------------
    def weights(self, *, scaled: bool = False) -> NetworkWeights:
        """Symbolic weights at the fixed expansion point (Taylor variant only)."""
        if self.energy is None:
            raise SettingError("the exact variant has no weight tensors; it uses -dV/ds of "
                               "the exact squared error")
        box = self._box_checked()
        return network_weights(self.model, order=self.energy.order,
                               kappa=self.lyapunov_scale,
                               expansion_point=self.expansion_point, scaled=scaled,
                               lower=box.lower, upper=box.upper)

    def energy_coefficients(self, z: Any, theta0: Any = None) -> np.ndarray:
        r"""Compiled coefficients of $V_r(\delta)$ for sample ``z`` (table order of
        ``energy.exponents``)."""
        if self.energy is None:
            raise SettingError("the exact variant has no Taylor coefficients")
        point = self.expansion_point if theta0 is None else np.asarray(theta0, dtype=float)
        arg = np.concatenate([np.asarray(z, dtype=float), point])
        out = np.empty(self._expo.shape[0])
        self.energy.coefficients.scalar(arg, out)
        return out

    def lyapunov(self, s: Any, z: Any, theta0: Any = None) -> float:
        """$V(s)$ (without constant) the network descends for sample ``z``."""
        box = self._box_checked()
        s = np.asarray(s, dtype=float)
        theta = box.from_unit(s)
        if self.energy is None:
            e = np.empty(self.m)
            model_functions(self.model).pred.scalar(
                np.concatenate([np.asarray(z, dtype=float), theta]), e)
            return float(self.lyapunov_scale * e @ e)
        point = self.expansion_point if theta0 is None else np.asarray(theta0, dtype=float)
        delta = theta - point
        coef = self.energy_coefficients(z, point)
        expo = self._expo
        return float(sum(c * np.prod(delta ** a) for c, a in zip(coef, expo, strict=True)))

    def net(self, s: Any, z: Any, theta0: Any = None) -> np.ndarray:
        r"""$\mathrm{net}(s) = -\partial V/\partial s$ as the compiled step computes it."""
        box = self._box_checked()
        s = np.asarray(s, dtype=float)
        d = box.half_width
        if self.energy is None:
            buf = np.empty(self.m + self.m * self.n)
            theta = box.from_unit(s)
            model_functions(self.model).jac.scalar(
                np.concatenate([np.asarray(z, dtype=float), theta]), buf)
            e = buf[: self.m]
            Jf = buf[self.m:].reshape(self.m, self.n)
            return -2.0 * self.lyapunov_scale * d * (Jf.T @ e)
        point = self.expansion_point if theta0 is None else np.asarray(theta0, dtype=float)
        expo = self._expo
        coef = self.energy_coefficients(z, point) * np.prod(d ** expo, axis=1)
        sigma = s - box.to_unit(point)
        grad = np.empty(self.n)
        hess = np.empty((self.n, self.n))
        poly_gradient_hessian(coef, expo, sigma, grad, hess)
        return -grad


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class NonlinearGradient(AbstractSignalEstimator):
    r"""Gradient law $\dot{\hat\theta} = -k\nabla\|e\|^2 = -2K J_f^\top e$ on the exact
    error of a nonlinear model (the paper's Eq. 3 without the LIP form).

    Integrated per held sample with ``substeps`` exponential Rosenbrock-Euler steps with the
    Jacobian $-2K(J_f^\top J_f + \sum_i e_i\nabla^2 f_i)$. Unbounded.

    Parameters
    ----------
    model : GrayBoxModel
    gain : float or array_like (n,)
        $k > 0$.
    theta0 : array_like, optional
        Default initial estimate (default nominal).
    substeps : int
    label : str, optional
    """

    name: ClassVar[str] = "nonlinear_gradient"
    notes: ClassVar[dict[str, str]] = {
        "integration": "exponential Rosenbrock-Euler (exact Jacobian)"}

    gain: Any = setting(doc="gradient gain k > 0 (scalar or one per parameter)", unit="1/s")
    theta0: Any = setting(default=None, doc="default initial estimate (default nominal)")
    substeps: int = setting(default=4, doc="integration sub-steps per sample")

    def _validate(self) -> int:
        model = self.model
        n = model.n_parameters
        gain = parameter_vector(self.gain, n, "gain")
        if np.any(gain <= 0):
            raise SettingError(f"gain must be > 0, got {gain}")
        self._set("gain", gain)
        self._set("substeps", integer_setting(self.substeps, "substeps", 1))
        self._set("theta0", parameter_vector(
            model.theta_nominal if self.theta0 is None else self.theta0, n, "theta0"))
        if self.label is None:
            self._set("label", "gradient")
        self._set("_module", _signal_kernels.loop_module(
            "gradient", model_functions(model)))
        self._set("_expo", np.zeros((0, n), dtype=np.int64))
        return n

    def _pack(self) -> np.ndarray:
        return np.concatenate([[float(self.substeps)], self.gain])

    def init(self, theta0: Any = None) -> np.ndarray:
        """The state is the estimate itself."""
        return parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")
