r"""The recommended bounded estimator: exact box-constrained least squares, no tuning.

[`BoxLeastSquares`][hopfield_id.estimators.BoxLeastSquares] is what
[`recommended_estimator`][hopfield_id.estimators.recommended_estimator] returns. Its one setting
is physical, the ``memory`` in seconds; everything else follows from the box, the sample
period and the data by the rules documented in ``docs/estimators/recommended.md`` (each
constant below names its rule).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from ..errors import Arg, SettingError
from ..model.parameters import ParameterBox
from . import _engine
from . import _kernels_recommended as KR
from ._settings import exponential_weights
from .base import AbstractEstimator, parameter_vector, require_in_closed_box, setting

__all__ = ["BoxLeastSquares", "outputs_of", "recommended_estimator"]

# Derived settings (rules and derivations: docs/estimators/recommended.md, "Rules").
PRIOR = 1.0
"""Start weight of the isotropic prior, in samples of unit-scale information per output:
the first samples (fewer than n) leave the estimate near the start instead of at the
box's corners."""
PRIOR_FLOOR = 1e-9
"""Final weight of the prior, in the same units: it keeps unexcited directions well posed
and moves an estimate by ~1e-9/(N e) of its distance to the anchor after N samples whose
excitation in its direction is e (relative to the output's scale)."""
NOISE_FLOOR = 1e-8
"""Smallest residual variance (normalised units): residuals below 1e-5 of the output
scale (100 dB) count as exact data."""
RESTART_KEEP = 1.0
"""At a detected change the old information keeps the weight of this many samples: one,
the smallest weight at which its shape still holds every direction at the scale of one new
sample (its pull, K/(K + N) of the jump after N new samples, is the bias a memory of the
whole segment keeps)."""
WINDOW_SAMPLES = 32.0
"""Shortest window of the change test, in samples, whatever n: the statistic is normalised
by the window's own leverage sum, so a window that sees fewer directions than n is still a
fair test, and a short first window lets the test arm after 8 windows (256 samples)."""
ALARM_DEVIATES = 5.5
"""Alarm level in standard normal deviates of the statistic's learnt distribution
(one-sided p = 2.9e-7 per evaluation)."""
ARM_FACTOR = 8.0
"""A window is armed once the memory holds this many window lengths (the fit then moves
by ~1/8 of a window's evidence, so its a-priori residual is a fair null)."""
LEARN_RATE = 1.0 / 64.0
"""Slowest learning rate of each window's null distribution, per evaluation."""
RESIDUAL_CLIP = 5.0
"""Residuals count in the test up to this many standard deviations."""
JUMP_RATIO = 16.0
"""A regressor entry that changes by more than this many times its mean absolute change
per sample is a jump (a switched term); the test skips it and the guard after it."""
GUARD_WINDOWS = 0.5
"""Samples skipped after a jump, in shortest windows."""
SCALE_CAP = 100.0
"""A sample counts at most SCALE_CAP times the running power in an output's powers."""
SCALE_RENEW = 4.0
"""The output weights in force are renewed when one is this many times off its target."""


def _memory_seconds(memory: Any, sample_period: float) -> float:
    """The memory in seconds (inf for None: no forgetting), checked against the period."""
    if memory is None:
        return math.inf
    if isinstance(memory, bool) or not isinstance(
            memory, int | float | np.integer | np.floating):
        raise SettingError(Arg("memory"), f" must be a time in seconds (a number) or None, got "
                           f"{memory!r}")
    T = float(memory)
    if math.isnan(T) or T <= 0.0:
        raise SettingError(Arg("memory"), f" must be > 0 seconds (or None for no forgetting), got "
                           f"{memory!r}")
    if T < sample_period:
        raise SettingError(
            Arg("memory"), f" = {T:g} s is shorter than the sample period {sample_period:g} s: "
            "the estimator would forget each sample before the next one arrives; use a "
            "memory of many sample periods (or None)")
    return T


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class BoxLeastSquares(AbstractEstimator):
    r"""Exact box-constrained weighted least squares with forgetting and a change test.

    In box coordinates $\theta = c + D s$, $s \in [-1, 1]^n$, with output
    $i$ weighted by $w_i$ (its weight in force: relative to its own power), the estimate
    after every sample is the exact minimiser

    $$
    s_k = \arg\min_{s \in [-1,1]^n} \tfrac12 s^\top H_k s - g_k^\top s, \quad
    H_k = \sum_i w_i R_{i,k} + \rho_k I, \quad
    g_k = \sum_i w_i r_{i,k} + \rho_k a_k,
    $$

    $R_{i,k} = \lambda R_{i,k-1} + h D A_i^\top A_i D$,
    $r_{i,k} = \lambda r_{i,k-1} + h D A_i^\top (y_i - A_i c)$,
    $\lambda = e^{-h/T}$ ($T$ = ``memory``), over the information since the
    last detected change, with an isotropic prior anchored at $a_k$ whose weight
    follows $\rho^*_N = \max(\rho_f, \rho_0 e^{-N/n})$ within a factor 2
    after N samples ($\rho_0$ = ``PRIOR``, $\rho_f$ = ``PRIOR_FLOOR`` samples of
    information). $H = LDL^\top$ is updated by rank-one modifications (O(mn²) per
    sample), refactored only when the prior steps along its schedule (O(log N) times);
    the box is handled by an active-set method on the Schur complement of the held
    coordinates (O(|B| n²) with |B| of them at a bound).

    A change test compares, over a bank of windows, the score of the *unconstrained*
    fit's a-priori residuals with its null distribution, which each window learns (so
    coloured noise and a small model error do not raise alarms, and a box that excludes
    the truth does not either). At an alarm the information keeps the weight of
    ``RESTART_KEEP`` samples and the estimate follows the new data. The derivations are
    in ``docs/estimators/recommended.md``.

    Properties (tested in ``tests/test_recommended.py`` and
    ``tests/test_recommended_exact.py``):

    * Estimates never leave the box.
    * The estimate is the minimiser of the objective above to the rounding of the
      factorisation (checked against an independent QP solver).
    * Units: rescaling a parameter and its box, or an output, leaves the trajectory in
      box coordinates unchanged.

    Parameters
    ----------
    lower, upper : array_like (n,)
        The box (full values).
    theta0 : array_like (n,)
        Default initial estimate, inside the closed box (the prior's anchor).
    sample_period : float
        The nominal sample period in seconds (> 0); ``memory`` must not be shorter.
    memory : float or None
        Forgetting time constant $T$ in seconds, or None (the default) for no
        forgetting: least squares over everything since the last detected change.
    outputs : int
        Number of outputs $m$ per sample (each has its own scale).
    detect_changes : bool
        Run the change test (default True). With False the estimate is the box-LS
        optimum over the whole record (with its forgetting).
    label : str, optional
    """

    name: ClassVar[str] = "recommended"
    kernel: ClassVar[_engine.Kernel] = _engine.kernel("recommended")
    covariance_meaning: ClassVar[Literal["least_squares"]] = "least_squares"
    notes: ClassVar[dict[str, Any]] = {
        "derived": {
            "prior_samples": PRIOR,
            "prior_floor_samples": PRIOR_FLOOR,
            "noise_floor": NOISE_FLOOR,
            "restart_keep_samples": RESTART_KEEP,
            "window_samples": WINDOW_SAMPLES,
            "alarm_deviates": ALARM_DEVIATES,
            "arm_factor": ARM_FACTOR,
            "learn_rate": LEARN_RATE,
            "residual_clip": RESIDUAL_CLIP,
            "jump_ratio": JUMP_RATIO,
            "guard_windows": GUARD_WINDOWS,
            "scale_cap": SCALE_CAP,
            "scale_renew": SCALE_RENEW,
        },
        "integration": "exact box-constrained minimiser per sample (updated LDL factor, "
                       "active set on its Schur complement)",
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
    detect_changes: bool = setting(default=True, doc="run the change test (restart the "
                                   "information at a detected parameter change)")

    def _validate(self) -> int:
        box = ParameterBox(lower=self.lower, upper=self.upper)
        self._set_box(box)
        self._set("lower", box.lower)
        self._set("upper", box.upper)
        sample_period = self.sample_period
        if isinstance(sample_period, bool) or not isinstance(
                sample_period, int | float | np.integer | np.floating):
            raise SettingError(Arg("sample_period"), f" must be a number of seconds, got "
                               f"{sample_period!r}")
        h = float(sample_period)
        if not (math.isfinite(h) and h > 0.0):
            raise SettingError(Arg("sample_period"), f" must be finite and > 0 seconds, got "
                               f"{sample_period!r}")
        self._set("sample_period", h)
        self._set("memory", _memory_seconds(self.memory, h))
        outputs = self.outputs
        if isinstance(outputs, bool) or not isinstance(outputs, int | float | np.integer) \
                or int(outputs) != outputs or outputs < 1:
            raise SettingError(Arg("outputs"), f" must be an integer >= 1, got {outputs!r}")
        self._set("outputs", int(outputs))
        if not isinstance(self.detect_changes, bool | np.bool_):
            raise SettingError(Arg("detect_changes"), f" must be True or False, got "
                               f"{self.detect_changes!r}")
        self._set("detect_changes", bool(self.detect_changes))
        theta0 = parameter_vector(self.theta0, box.size, "theta0")
        require_in_closed_box(box, theta0, "theta0")
        self._set("theta0", theta0)
        return box.size

    def _pack(self) -> np.ndarray:
        box = self._box_checked()
        n, m, h = box.size, self.outputs, self.sample_period
        window0 = WINDOW_SAMPLES
        head = np.empty(KR.HP_HEAD)
        head[KR.HP_INV_MEMORY] = 0.0 if math.isinf(self.memory) else 1.0 / self.memory
        head[KR.HP_OUTPUTS] = m
        head[KR.HP_DETECT] = 1.0 if self.detect_changes else 0.0
        head[KR.HP_PRIOR] = PRIOR * m * h
        head[KR.HP_FLOOR] = NOISE_FLOOR
        head[KR.HP_KEEP] = RESTART_KEEP
        head[KR.HP_WINDOW0] = window0
        head[KR.HP_ZALARM] = ALARM_DEVIATES
        head[KR.HP_ARM] = ARM_FACTOR
        head[KR.HP_LEARN] = LEARN_RATE
        head[KR.HP_CLIP] = RESIDUAL_CLIP
        head[KR.HP_JUMP] = JUMP_RATIO
        head[KR.HP_GUARD] = max(8.0, GUARD_WINDOWS * window0)
        head[KR.HP_SCALE_CAP] = SCALE_CAP
        head[KR.HP_RENEW] = SCALE_RENEW
        head[KR.HP_PERIOD] = h
        head[KR.HP_PRIOR_FLOOR] = PRIOR_FLOOR * m * h
        head[KR.HP_PRIOR_SAMPLES] = float(n)
        return np.concatenate([head, box.center, box.half_width, box.lower, box.upper])

    def _box_checked(self) -> ParameterBox:
        box = self.box
        assert box is not None
        return box

    def init(self, theta0: Any = None) -> np.ndarray:
        """State with the estimate (and the prior's anchor) at ``theta0``."""
        theta = parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")
        require_in_closed_box(self._box_checked(), theta, "theta0")
        s0 = np.clip(self._box_checked().to_unit(theta), -1.0, 1.0)
        return KR.init_state(self._pack(), self.n, self.outputs, s0)

    # -- diagnostics -------------------------------------------------------------------
    def restarts(self, state: np.ndarray) -> int:
        """Number of detected changes (the information was restarted that often)."""
        return int(self._checked_state(state)[self.n + KR.Z_RESTARTS])

    def memory_shrinks(self, state: np.ndarray) -> int:
        """Number of times the drift rule shortened the memory (all information
        multiplied by a factor in [1/4, 1) because the young change statistic stayed
        above its alarm level); 0 on a record whose parameters it found constant."""
        return int(self._checked_state(state)[self.n + KR.Z_HALVINGS])

    def information(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """$(H, g, W)$ of the objective $J(s) = \tfrac12 s^\top H s - g^\top s$
        (box units, prior included) and the memory filled so far in seconds."""
        z = self._checked_state(state)
        n, m = self.n, self.outputs
        offs = KR._offsets(n, m)
        o_w, o_R = offs[3], offs[8]
        lazy = z[n + KR.Z_LAZY]
        H = np.zeros((n, n))
        for i in range(m):
            Ri = np.triu(z[o_R + i * n * n:o_R + (i + 1) * n * n].reshape(n, n))
            H += z[o_w + i] * lazy * Ri
        H = np.triu(H) + np.triu(H, 1).T
        H[np.diag_indices(n)] += z[n + KR.Z_RHO]
        g = np.empty(n)
        KR._gradient_rhs(z, n, m, g)
        return H, g, float(z[n + KR.Z_W])

    def energy(self, state: np.ndarray, s: Any) -> float:
        """$J(s) = \tfrac12 s^\top H s - g^\top s$ of the information in ``state``."""
        H, g, _ = self.information(state)
        s = np.asarray(s, dtype=float)
        return float(0.5 * s @ H @ s - g @ s)

    def unconstrained(self, state: np.ndarray) -> np.ndarray:
        """The unconstrained minimiser $c + D H^{-1} g$ (full units; it may lie
        outside the box: then the box excludes what the data say)."""
        z = self._checked_state(state)
        box = self._box_checked()
        o_su = KR._offsets(self.n, self.outputs)[1]
        return box.center + box.half_width * z[o_su:o_su + self.n]

    def least_squares_weights(self, state: np.ndarray, samples: int, sample_period: float
                              ) -> np.ndarray:
        r"""Weights of the last ``samples`` samples in the problem the final estimate
        solves: $q^{N-1-k}$, $q = e^{-h/T}$ (1 without forgetting), over the
        $K$ most recent samples that the memory $W$ of the state holds
        ($W = h\sum_{j<K} q^j$: $K = W/h$ for $q = 1$, else
        $K = \ln(1 - W(1-q)/h)/\ln q$).

        Approximations, exact for one output, an estimate inside the box and no detected
        change: the outputs' weights are left out (each output is weighted by
        $w_i$ inside the estimator), a restart keeps the old
        information with the weight of ``RESTART_KEEP`` samples (left out) and a shrunk
        memory is read as that many recent samples.
        """
        h = float(sample_period)
        q = 1.0 if math.isinf(self.memory) else math.exp(-h / self.memory)
        W = float(self._checked_state(state)[self.n + KR.Z_W])
        if q == 1.0:
            K = W / h
        else:
            inner = 1.0 - W * (1.0 - q) / h
            K = math.inf if inner <= 0.0 else math.log(inner) / math.log(q)
        K = int(min(samples, max(0, round(K))))
        w = np.zeros(int(samples))
        if K:
            w[samples - K:] = exponential_weights(q, K)
        return w

    def residual_variance(self, state: np.ndarray) -> float:
        r"""$\hat\sigma^2$ of the fit in normalised units (floored at
        ``NOISE_FLOOR``; inf until there are more samples than parameters)."""
        v = float(self._checked_state(state)[self.n + KR.Z_SIGMA2])
        return v if v > 0.0 else math.inf


def outputs_of(model: Any) -> int:
    """Outputs per regression sample of ``model``: the number of its regression outputs
    (``model.regression_outputs`` of a [`GrayBoxModel`][hopfield_id.model.GrayBoxModel],
    one per regressed equation, or of a robot model, one per joint), else
    ``model.n_outputs``, else 1. Plain attributes only: estimators never inspect a
    model's equations."""
    outputs = getattr(model, "regression_outputs", None)
    if outputs is not None:
        return max(1, len(outputs))
    return int(getattr(model, "n_outputs", 1))


def recommended_estimator(model: Any, *, sample_period: float,
                          memory: float | None = None,
                          detect_changes: bool = True) -> BoxLeastSquares:
    """The recommended bounded estimator for ``model``.

    Parameters
    ----------
    model
        Anything with ``.box`` (a [`ParameterBox`][hopfield_id.model.ParameterBox]),
        ``.theta_nominal`` (the start) and ``.n_parameters``; a
        [`GrayBoxModel`][hopfield_id.model.GrayBoxModel] also gives the number of outputs
        (its regressed equations; otherwise ``model.n_outputs`` or 1).
    sample_period : float
        Seconds between samples.
    memory : float or None
        Forgetting time constant in seconds; None (default) keeps everything since the
        last detected change.
    detect_changes : bool
        Run the change test (default True); False gives the box-LS optimum of the
        whole record.

    Returns
    -------
    BoxLeastSquares

    Examples
    --------
    A mass-spring-damper model file (as ``examples/msd.toml``), a simulated record of it,
    and the estimate of (k, c, b) from the record's regression samples:

    >>> import numpy as np
    >>> from hopfield_id import (Multisine, PiecewiseConstant, measure, model_from_toml_text,
    ...                          simulate_plant)
    >>> model = model_from_toml_text('''
    ... name = "msd"
    ... states = ["q", "qdot"]
    ... inputs = ["F"]
    ... [parameters]
    ... k = {nominal = 4.0, lower = 1.0, upper = 10.0}
    ... c = {nominal = 0.5, lower = 0.0, upper = 2.0}
    ... b = {nominal = 1.0, lower = 0.2, upper = 3.0}
    ... [equations]
    ... q = "qdot"
    ... qdot = "-k*q - c*qdot + b*F"
    ... ''')
    >>> plant = simulate_plant(model, theta=PiecewiseConstant((), ((5.0, 0.8, 1.5),)),
    ...                        inputs={"F": Multisine((0.2, 0.5, 1.1, 2.3), 2.0)},
    ...                        x0=[0.0, 0.0], t_end=20.0, sample_period=0.01)
    >>> record = measure(plant, snr_db=None)
    >>> est = recommended_estimator(model, sample_period=record.sample_period)
    >>> run = est.run(record.A, record.y, record.sample_period)
    >>> np.round(est.theta(run.final_state), 3)
    array([5. , 0.8, 1.5])
    """
    box = model.box
    theta0 = np.asarray(model.theta_nominal, dtype=float)
    if theta0.shape != (int(model.n_parameters),):
        raise SettingError(f"model.theta_nominal has shape {theta0.shape}; expected "
                           f"({model.n_parameters},)")
    return BoxLeastSquares(lower=box.lower, upper=box.upper, theta0=theta0,
                           sample_period=sample_period, memory=memory,
                           outputs=outputs_of(model), detect_changes=detect_changes)
