r"""The recommended bounded estimator: box-constrained least squares that needs no tuning.

:class:`BoxLeastSquares` is what :func:`recommended_estimator` returns. Its one setting
is physical, the ``memory`` in seconds; everything else follows from the box, the sample
period and the data by the rules documented in ``docs/choosing-an-estimator.md`` (each
constant below names its rule).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import SettingError
from ..model.parameters import ParameterBox
from . import _engine
from . import _kernels_recommended as KR
from .base import AbstractEstimator, parameter_vector, require_in_closed_box, setting

__all__ = ["BoxLeastSquares", "outputs_of", "recommended_estimator"]

# Derived settings (rules and derivations: docs/choosing-an-estimator.md, "Rules").
PROXIMAL_EPS = 1e-9
"""Proximal weight floor as a fraction of the information an output brings per second:
keeps cond(R + rho I) <= 1e9, where a Cholesky solve still has 7 correct digits."""
NOISE_FLOOR = 1e-8
"""Smallest noise level (normalised units): residuals below 1e-4 of the output scale
(80 dB) count as exact data."""
CHANGE_RATIO = 10.0
"""kappa: the windowed a-priori error energy must rise 10 dB above the noise level."""
WINDOW_FACTOR = 10.0
"""The change test averages over ten correlation times of the residual."""
ARM_DOF = 100.0
"""Degrees of freedom behind the noise level before the test is armed (+-14 %); also the
prior, in white samples, of the residual's lag-one autocorrelation."""
LONG_WINDOW = 10.0
"""The second window of the change test is ten times longer ..."""
CHANGE_RATIO_LONG = 2.0
"""... and trips at a 3 dB rise."""
DETECT_CLIP = 3.0
"""One sample adds at most DETECT_CLIP * kappa * sigma^2 to the test's average, so an
alarm needs large residuals over at least a third of the window."""
STEP_DELTA = 0.1
"""Random-walk prior of the proximal step: about 5 % of the box width per sample."""
SCALE_CAP = 10.0
"""A sample counts at most SCALE_CAP times the running RMS in the output scale."""


def _memory_seconds(memory: Any, sample_period: float) -> float:
    """The memory in seconds (inf for None: no forgetting), checked against the period."""
    if memory is None:
        return math.inf
    if isinstance(memory, bool):
        raise SettingError(f"memory must be a time in seconds or None, got {memory!r}")
    try:
        T = float(memory)
    except (TypeError, ValueError) as exc:
        raise SettingError(f"memory must be a time in seconds or None, got {memory!r}"
                           ) from exc
    if math.isnan(T) or T <= 0.0:
        raise SettingError(f"memory must be > 0 seconds (or None for no forgetting), got "
                           f"{memory!r}")
    if T < sample_period:
        raise SettingError(
            f"memory = {T:g} s is shorter than the sample period {sample_period:g} s: "
            "the estimator would forget each sample before the next one arrives; use a "
            "memory of many sample periods (or None)")
    return T


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class BoxLeastSquares(AbstractEstimator):
    r"""Box-constrained exponentially forgetting least squares with a change test.

    In box coordinates :math:`\theta = c + D s`, :math:`s \in [-1, 1]^n`, with each output
    divided by its running scale :math:`\sigma_i` (:math:`\tilde a_i = D A_i^\top/\sigma_i`,
    :math:`\tilde y_i = (y_i - A_i c)/\sigma_i`):

    .. math::

        R_k = \lambda R_{k-1} + h\sum_i \tilde a_i \tilde a_i^\top, \quad
        r_k = \lambda r_{k-1} + h\sum_i \tilde a_i \tilde y_i, \quad
        \lambda = e^{-h/T}, \\
        s_k = \arg\min_{s \in [-1,1]^n}\ \tfrac12 s^\top R_k s - r_k^\top s
              + \tfrac{\rho_k}{2}\|s - s_{k-1}\|^2 ,

    one proximal (implicit-Euler) step of the projected gradient flow of the forgetting
    least-squares energy :math:`J_k(s) = \tfrac12 s^\top R_k s - r_k^\top s` per sample,
    solved exactly by an active-set method; :math:`T` is ``memory``. It is the
    :math:`\beta \to 0` limit of :class:`~hopfield_id.estimators.FilteredHopfield`
    reached without integrating the stiff network.

    A change test compares the recent a-priori prediction error with the noise level it
    has learnt (both normalised by the predicted variance); when the error over the last
    ten residual-correlation times is 10 dB above the noise, the information is emptied
    and the estimate restarts from where it is on the new data only. Between changes the
    memory grows (``memory=None``) or forgets with time constant ``memory``.

    Properties (tested in ``tests/test_recommended.py``):

    * Estimates never leave the box (they are the solution of a box-constrained problem,
      clipped once more against rounding).
    * Frozen data: with :math:`(R, r)` fixed, :math:`J(s_k)` decreases at every sample
      (:math:`J(s_k) + \tfrac{\rho}{2}\|s_k - s_{k-1}\|^2 \le J(s_{k-1})`); for one sample
      held, the squared prediction error of that sample does.
    * Exact data from a constant :math:`\theta^*` in the box: the distance
      :math:`\|s_k - s^*\|` never increases, for any regressor sequence, forgetting or
      restart, because the proximal map of a convex function is non-expansive and
      :math:`s^*` is its fixed point. This is the Euclidean counterpart of the Bregman
      divergence that the continuous network decreases.
    * Units: rescaling a parameter and its box, or an output, leaves the trajectory in
      box coordinates unchanged (all quantities are in box units, normalised outputs and
      seconds).

    The settings are normalised when the estimator is made: ``memory=None`` is stored
    as ``inf`` (what the kernel reads) and reported as None by ``hyperparameters()``;
    the derived constants of the module (``PROXIMAL_EPS`` ... ``SCALE_CAP``) are reported
    under ``"derived"``.

    Parameters
    ----------
    lower, upper : array_like (n,)
        The box (full values).
    theta0 : array_like (n,)
        Default initial estimate, inside the closed box.
    sample_period : float
        The sample period in seconds (> 0); ``memory`` must not be shorter.
    memory : float or None
        Forgetting time constant :math:`T` in seconds, or None (the default) for no
        forgetting: least squares over everything since the last detected change. Set it
        for parameters that drift or change by less than the test can see (a rise of the
        prediction error below 10 dB).
    outputs : int
        Number of outputs :math:`m` per sample (each has its own scale).
    detect_changes : bool
        Keep the change test on (the default; :func:`recommended_estimator` always does).
    label : str, optional
    """

    name: ClassVar[str] = "recommended"
    kind: ClassVar[int] = _engine.RECOMMENDED
    notes: ClassVar[dict[str, Any]] = {
        "derived": {
            "proximal_eps": PROXIMAL_EPS,
            "noise_floor": NOISE_FLOOR,
            "change_ratio": CHANGE_RATIO,
            "window_correlation_times": WINDOW_FACTOR,
            "arm_degrees_of_freedom": ARM_DOF,
            "long_window_factor": LONG_WINDOW,
            "change_ratio_long": CHANGE_RATIO_LONG,
            "detect_clip": DETECT_CLIP,
            "step_delta": STEP_DELTA,
            "scale_cap": SCALE_CAP,
        },
        "integration": "exact proximal step (active-set box QP) per sample",
    }

    lower: Any = setting(doc="lower bounds of the box")
    upper: Any = setting(doc="upper bounds of the box")
    theta0: Any = setting(doc="default initial estimate, inside the closed box")
    sample_period: float = setting(doc="seconds between samples", unit="s")
    memory: float | None = setting(
        default=None, unit="s",
        doc="forgetting time constant; None: no forgetting (all data since the last "
            "detected change)",
        to_json=lambda v: None if math.isinf(v) else float(v))
    outputs: int = setting(default=1, doc="outputs per sample (each has its own scale)")
    detect_changes: bool = setting(default=True, doc="empty the memory on a detected change")

    def _validate(self) -> int:
        box = ParameterBox(lower=self.lower, upper=self.upper)
        self._set_box(box)
        self._set("lower", box.lower)
        self._set("upper", box.upper)
        sample_period = self.sample_period
        if isinstance(sample_period, bool):
            raise SettingError(f"sample_period must be a number of seconds, got "
                               f"{sample_period!r}")
        try:
            h = float(sample_period)
        except (TypeError, ValueError) as exc:
            raise SettingError(f"sample_period must be a number of seconds, got "
                               f"{sample_period!r}") from exc
        if not (math.isfinite(h) and h > 0.0):
            raise SettingError(f"sample_period must be finite and > 0 seconds, got "
                               f"{sample_period!r}")
        self._set("sample_period", h)
        self._set("memory", _memory_seconds(self.memory, h))
        outputs = self.outputs
        if isinstance(outputs, bool) or not isinstance(outputs, int | float | np.integer) \
                or int(outputs) != outputs or outputs < 1:
            raise SettingError(f"outputs must be an integer >= 1, got {outputs!r}")
        self._set("outputs", int(outputs))
        if not isinstance(self.detect_changes, bool | np.bool_):
            raise SettingError(f"detect_changes must be True or False, got "
                               f"{self.detect_changes!r}")
        self._set("detect_changes", bool(self.detect_changes))
        theta0 = parameter_vector(self.theta0, box.size, "theta0")
        require_in_closed_box(box, theta0, "theta0")
        self._set("theta0", theta0)
        return box.size

    def _pack(self) -> np.ndarray:
        box = self._box_checked()
        head = np.empty(KR.HP_HEAD)
        head[KR.HP_INV_MEMORY] = 0.0 if math.isinf(self.memory) else 1.0 / self.memory
        head[KR.HP_EPS] = PROXIMAL_EPS
        head[KR.HP_FLOOR] = NOISE_FLOOR
        head[KR.HP_KAPPA] = CHANGE_RATIO
        head[KR.HP_WINDOW] = WINDOW_FACTOR
        head[KR.HP_ARM] = ARM_DOF
        head[KR.HP_OUTPUTS] = self.outputs
        head[KR.HP_DETECT] = 1.0 if self.detect_changes else 0.0
        head[KR.HP_CLIP_NOISE] = CHANGE_RATIO
        head[KR.HP_LONG] = LONG_WINDOW
        head[KR.HP_KAPPA_LONG] = CHANGE_RATIO_LONG
        head[KR.HP_CLIP_DETECT] = DETECT_CLIP * CHANGE_RATIO
        head[KR.HP_DELTA] = STEP_DELTA
        head[KR.HP_SCALE_CAP] = SCALE_CAP * SCALE_CAP
        return np.concatenate([head, box.center, box.half_width, box.lower, box.upper])

    def _box_checked(self) -> ParameterBox:
        box = self.box
        assert box is not None
        return box

    def init(self, theta0: Any = None) -> np.ndarray:
        """State with the estimate at ``theta0``, no information and no noise level yet."""
        theta = parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")
        require_in_closed_box(self._box_checked(), theta, "theta0")
        n, m = self.n, self.outputs
        z = np.zeros(KR.state_size(n, m))
        z[:n] = np.clip(self._box_checked().to_unit(theta), -1.0, 1.0)
        _, _, o_L, o_F, _, _, _ = KR._offsets(n, m)
        z[o_F:o_F + n] = 1.0
        # A vanishing factor of H: the first samples have unbounded leverage, so they
        # neither count towards the noise level nor towards the test.
        z[o_L:o_L + n * n].reshape(n, n)[np.diag_indices(n)] = 1e-100
        return z

    # -- diagnostics -------------------------------------------------------------------
    def restarts(self, state: np.ndarray) -> int:
        """Number of detected changes (the information was emptied that often)."""
        return int(self._checked_state(state)[self.n + KR.Z_RESTARTS])

    def information(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """:math:`(R, r, W)`: information matrix, vector (box units, seconds) and memory."""
        z = self._checked_state(state)
        n = self.n
        R = np.empty((n, n))
        r = np.empty(n)
        KR.combined_information(z, n, self.outputs, R, r)
        return R, r, float(z[n + KR.Z_W])

    def unit_estimate(self, state: np.ndarray) -> np.ndarray:
        """The estimate in box coordinates :math:`s = D^{-1}(\\theta - c)`."""
        return self._checked_state(state)[: self.n].copy()

    def energy(self, state: np.ndarray, s: Any) -> float:
        """:math:`J(s) = \\tfrac12 s^\\top R s - r^\\top s` of the information in ``state``."""
        R, r, _ = self.information(state)
        s = np.asarray(s, dtype=float)
        return float(0.5 * s @ R @ s - r @ s)

    def noise_level(self, state: np.ndarray) -> float:
        """Learnt noise variance :math:`\\hat\\sigma^2` (normalised units); inf until armed."""
        z = self._checked_state(state)
        NW = z[self.n + KR.Z_NW]
        if self.outputs * NW < ARM_DOF:
            return math.inf
        return max(z[self.n + KR.Z_U] / NW, NOISE_FLOOR)


def outputs_of(model: Any) -> int:
    """Outputs per regression sample of ``model``: the number of its regression outputs
    (``model.regression_outputs`` of a :class:`~hopfield_id.model.graybox.GrayBoxModel`,
    one per regressed equation, or of a robot model, one per joint), else
    ``model.n_outputs``, else 1. Plain attributes only: estimators never inspect a
    model's equations."""
    outputs = getattr(model, "regression_outputs", None)
    if outputs is not None:
        return max(1, len(outputs))
    return int(getattr(model, "n_outputs", 1))


def recommended_estimator(model: Any, *, sample_period: float,
                          memory: float | None = None) -> BoxLeastSquares:
    """The recommended bounded estimator for ``model``.

    Parameters
    ----------
    model
        Anything with ``.box`` (a :class:`~hopfield_id.model.parameters.ParameterBox`),
        ``.theta_nominal`` (the start) and ``.n_parameters``; a
        :class:`~hopfield_id.model.graybox.GrayBoxModel` also gives the number of outputs
        (its regressed equations; otherwise ``model.n_outputs`` or 1).
    sample_period : float
        Seconds between samples.
    memory : float or None
        Forgetting time constant in seconds; None (default) keeps everything since the
        last detected change.

    Returns
    -------
    BoxLeastSquares

    Examples
    --------
    >>> import numpy as np
    >>> from hopfield_id.model.parameters import ParameterBox
    >>> class Model:
    ...     box = ParameterBox(lower=[0.0, -1.0], upper=[4.0, 1.0])
    ...     theta_nominal = np.array([2.0, 0.0])
    ...     n_parameters = 2
    >>> est = recommended_estimator(Model(), sample_period=0.01)
    >>> t = np.arange(2000) * 0.01
    >>> A = np.stack([np.sin(t), np.cos(3 * t)], axis=-1)
    >>> run = est.run(A, A @ [3.0, -0.5], 0.01)
    >>> np.round(est.theta(run.final_state), 6)
    array([ 3. , -0.5])
    """
    box = model.box
    theta0 = np.asarray(model.theta_nominal, dtype=float)
    if theta0.shape != (int(model.n_parameters),):
        raise SettingError(f"model.theta_nominal has shape {theta0.shape}; expected "
                           f"({model.n_parameters},)")
    return BoxLeastSquares(lower=box.lower, upper=box.upper, theta0=theta0,
                           sample_period=sample_period, memory=memory,
                           outputs=outputs_of(model))
