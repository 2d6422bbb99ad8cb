"""The first-order Hopfield network estimator (paper Eq. 4-8)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import Arg, SettingError
from ..model.parameters import ParameterBox
from . import _engine
from .base import AbstractEstimator, integer_setting, parameter_vector, positive_float, setting

__all__ = ["MAX_SUBSTEPS", "MIN_STEP_TOLERANCE", "Hopfield"]

#: Most integration sub-steps per sample (``substeps`` and ``max_substeps``): the work
#: of one sample is at most this many Rosenbrock-Euler steps.
MAX_SUBSTEPS = 4_096
#: Smallest ``step_tolerance``; below it every sample would take ``max_substeps``
#: sub-steps for no measurable accuracy.
MIN_STEP_TOLERANCE = 1e-12


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class Hopfield(AbstractEstimator):
    r"""Continuous Hopfield network whose Lyapunov function is the prediction error.

    The box $[\ell, u]$ is mapped onto the hypercube, $\theta = c + D s$, and

    $$
    \dot\mu = W s - I, \qquad s = \tanh(\mu/\beta), \\
    W = -D A^\top A D, \qquad I = D A^\top (A c - y),
    $$

    which is Eq. 8 of the paper for $D = I$, $c = \theta_n$. Then
    $\dot\mu = -D A^\top e$ with $e = A\theta - y$, and
    $V = -\tfrac12 s^\top W s + I^\top s = \tfrac12\|e\|^2 - \tfrac12\|Ac - y\|^2$.
    In parameter space the network is a gradient law with a state-dependent gain that
    vanishes at the bounds:
    $\dot\theta = -\beta^{-1} D^2\,\mathrm{diag}(1 - s_i^2)\,A^\top e$, so near the
    centre it matches a gradient law of gain $k$ when
    $\beta = d^2/(2k)$. Estimates never leave the box.

    Each held sample is integrated with exponential Rosenbrock-Euler sub-steps (second
    order, exact on the linearisation, stable at any gain; see
    `hopfield_id.estimators._kernels`): at least ``substeps`` of them, and more where
    one sub-step would move a tanh argument $\mu_j/\beta$ by more than
    ``step_tolerance`` (so the error is controlled where tanh bends, at no cost where it
    does not), at most ``max_substeps``. ``step_tolerance=inf`` gives exactly
    ``substeps`` uniform sub-steps.

    Parameters
    ----------
    beta : float
        Slope parameter $\beta > 0$ of $\tanh(\mu/\beta)$.
    lower, upper : array_like of shape (n,)
        The box the true parameters are known to stay in (full values).
    theta0 : array_like of shape (n,)
        Default initial estimate, strictly inside the box (the paper starts at nominal).
    substeps : int
        Minimum integration sub-steps per sample (>= 1).
    step_tolerance : float
        Largest change of $\mu_j/\beta$ in one sub-step before the sample is split
        further (>= `MIN_STEP_TOLERANCE`; ``inf`` disables the refinement). The
        default 0.02 keeps the
        trajectory within 5e-5 of a 256-sub-step reference on the Section 5.1 experiment
        for every β from 0.005 to 5 with on average 1.001 sub-steps per sample.
    max_substeps : int
        Cap on the refined sub-step count (from ``substeps`` to `MAX_SUBSTEPS`).
    label : str, optional
        Name used in results.
    """

    name: ClassVar[str] = "hopfield"
    kernel: ClassVar[_engine.Kernel] = _engine.kernel("hopfield")
    notes: ClassVar[dict[str, str]] = {
        "integration": "exponential Rosenbrock-Euler, adaptive sub-steps"}

    beta: float = setting(doc="slope parameter beta of tanh(mu/beta)")
    lower: Any = setting(doc="lower bounds of the box")
    upper: Any = setting(doc="upper bounds of the box")
    theta0: Any = setting(doc="default initial estimate, inside the box")
    substeps: int = setting(default=1, doc="minimum integration sub-steps per sample")
    step_tolerance: float = setting(
        default=0.02, doc="largest change of a tanh argument in one sub-step")
    max_substeps: int = setting(default=256, doc="cap on the refined sub-step count")

    def _validate(self) -> int:
        n = self._set_bounded_start(self.lower, self.upper, self.theta0)
        self._set("beta", positive_float(self.beta, "beta"))
        substeps = integer_setting(self.substeps, "substeps", 1)
        # Sub-steps are the work per sample: bounded, so a run's time is too.
        if substeps > MAX_SUBSTEPS:
            raise SettingError(Arg("substeps"), f" must be at most {MAX_SUBSTEPS}, got {substeps}")
        self._set("substeps", substeps)
        tol = float(self.step_tolerance)
        if not tol >= MIN_STEP_TOLERANCE or np.isnan(tol):
            raise SettingError(Arg("step_tolerance"), f" must be >= {MIN_STEP_TOLERANCE} "
                               f"(inf disables it), got {tol!r}")
        self._set("step_tolerance", tol)
        if isinstance(self.max_substeps, bool) or int(self.max_substeps) != self.max_substeps \
                or not substeps <= self.max_substeps <= MAX_SUBSTEPS:
            raise SettingError(
                Arg("max_substeps"), f" must be an integer from substeps = {substeps} to "
                f"{MAX_SUBSTEPS}, got {self.max_substeps!r}"
            )
        self._set("max_substeps", int(self.max_substeps))
        return n

    def _pack(self) -> np.ndarray:
        box = self._box_checked()
        return np.concatenate([
            [self.beta, float(self.substeps)], box.center, box.half_width, box.lower,
            box.upper, [self.step_tolerance, float(self.max_substeps)],
        ])

    def _box_checked(self) -> ParameterBox:
        box = self.box
        assert box is not None
        return box

    def init(self, theta0: Any = None) -> np.ndarray:
        """State $\\mu = \\beta\\,\\mathrm{artanh}(D^{-1}(\\theta_0 - c))$."""
        box = self._box_checked()
        theta = parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")
        box.require_inside(theta, "theta0")
        return box.network_state(theta, self.beta)

    def weights(self, A: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Weight matrix $W$ and bias $I$ for the sample ``(A, y)``."""
        box = self._box_checked()
        A = np.atleast_2d(np.asarray(A, dtype=float))
        y = np.atleast_1d(np.asarray(y, dtype=float))
        AD = A * box.half_width
        W = -AD.T @ AD
        I = AD.T @ (A @ box.center - y)  # noqa: E741 - the paper's name for the bias
        return W, I

    def lyapunov(self, s: Any, A: Any, y: Any) -> float:
        """$V(s) = -\\tfrac12 s^\\top W s + I^\\top s$ (Eq. 6 with q = 2)."""
        W, I = self.weights(A, y)  # noqa: E741
        s = np.asarray(s, dtype=float)
        return float(-0.5 * s @ W @ s + I @ s)

    def vector_field(self, mu: Any, A: Any, y: Any) -> np.ndarray:
        """$\\dot\\mu = W s - I$ at state ``mu`` for the sample ``(A, y)``."""
        W, I = self.weights(A, y)  # noqa: E741
        s = np.tanh(np.asarray(mu, dtype=float) / self.beta)
        return W @ s - I
