r"""Physically consistent least squares: every estimate is a set of realisable bodies.

[`PhysicallyConsistentLS`][hopfield_id.estimators.consistent.PhysicallyConsistentLS] estimates the
*full* inertial parameters of a set of rigid
bodies (10 per body, Pinocchio's order
$\pi = (m, h_x, h_y, h_z, I_{xx}, I_{xy}, I_{yy}, I_{xz}, I_{yz}, I_{zz})$, inertia about
the body frame's origin) and any further bounded coordinates (friction), online. Its
estimate after $N$ samples is the minimiser of

$$
F_N(\theta) = \tfrac12\sum_{k\le N}\lambda^{N-k}\,\|W^{1/2}(y_k - A_k\theta)\|^2
  + \gamma\sum_b D_{\log\det}\big(J_b(\theta)\,\|\,J_b(\theta^0)\big)
  + \gamma\sum_{j\ \text{bounded}} D_{\phi}(\theta_j\,\|\,\theta^0_j)
  + \tfrac\gamma2\sum_{j\ \text{free}}(\theta_j - \theta^0_j)^2,
$$

* $J_b$ the 4 × 4 pseudo-inertia of body $b$ (Wensing, Kim and Slotine, 2017):
  $J_b \succeq 0$ exactly when the body is physically realisable (a non-negative
  mass distribution), which implies mass $\ge 0$ and the triangle inequalities of
  the principal moments;
* $D_{\log\det}(J\|J^0) = -\log\det(J^{0\,-1}J) + \operatorname{tr}(J^{0\,-1}J) - 4$, the
  Bregman divergence of $-\log\det$ (the entropic prior of Lee, Wensing and Park,
  2020), and $D_\phi$ that of the log barrier
  $\phi(x) = -\log(x - \ell) - \log(u - x)$ of a bounded coordinate;
* $\theta^0$ the prior (for a robot: the URDF's links), $\gamma$ its weight, in
  the units of the squared weighted outputs (one sample's $\|W^{1/2}y\|^2$ is
  $\gamma$ = one sample's worth of prior at a relative deviation of order one).

Both divergences are zero with zero gradient at the prior and infinite outside the
feasible set, so $F_N$ is strictly convex with its minimiser strictly inside:
$J_b \succ 0$ and $\ell < \theta_j < u$ at every estimate, not only in the limit.
Directions the data determine are decided by the data (their curvature grows as
$N$), the others by the prior, which keeps the unidentifiable combinations of a
robot's links at physically meaningful values.

**Computation.** The information $H = \sum\lambda^{N-k}A_k^\top WA_k$ and
$g = \sum\lambda^{N-k}A_k^\top Wy_k$ are accumulated at every sample
($O(mn^2)$); every ``solve_every`` samples, a damped Newton method started from the
previous estimate minimises $F_N$ to its rounding level (the Newton decrement, which
estimates $F_N(\hat\theta) - \min F_N$, below $10^{-13}(\gamma + |F_N|)$, a test that
means the same in any units), at $O(n^3)$ per iteration. Between solves the estimate is
held, so it is the exact minimiser for the information of up to ``solve_every - 1``
samples earlier.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import DataError, SettingError
from . import _kernels_consistent as _k
from ._kernels_consistent import (
    _ALARMS,
    _BURST,
    _DECREMENT,
    _DETECT,
    _FIRST_ALARM,
    _ITERATIONS,
    _LAST_ALARM,
    _SAMPLES,
    _SINCE,
    _SOLVES,
    _TAIL,
    _UNCONVERGED,
    ALARM,
    DONE,
    MAX_NEWTON,
    run_samples,
    run_samples_detect,
    step_sample,
)
from ._refusals import nonfinite_update_error, overflow_run_error
from .base import EstimatorRun, _as_float_array, sample_periods

__all__ = ["FALSE_ALARM", "LEVEL_WINDOWS", "MAX_WINDOW_RESIDUALS", "PhysicallyConsistentLS",
           "pseudo_inertia"]

#: Default probability per sample of a false alarm of the change detector
#: (``PhysicallyConsistentLS.changeable``): the upper tail of a normal distribution beyond
#: 5.5 standard deviations, 1.9e-8 (one false alarm in 1.7 years of white Gaussian residuals
#: at 1 kHz).
FALSE_ALARM = 0.5 * math.erfc(5.5 / math.sqrt(2.0))
#: The change detector's noise level is the running mean of this many windows of samples,
#: and alarms wait until it averages as many: it follows a falling residual (an estimate
#: still converging) within 10 windows, and its own sampling error is in the threshold (an
#: F quantile, ``PhysicallyConsistentLS.changeable``).
LEVEL_WINDOWS = 10
#: Largest ``change_window * outputs``: the detector's state and its threshold table (one F
#: quantile per residual count, about 50 µs each) stay within a few megabytes and seconds.
MAX_WINDOW_RESIDUALS = 100_000


def _is_real(value: Any) -> bool:
    """A real number (Python or NumPy), not a bool."""
    return not isinstance(value, bool | np.bool_) and isinstance(
        value, int | float | np.integer | np.floating)


def _is_integer(value: Any, low: int, high: int) -> bool:
    """An integer (Python or NumPy, not a bool) in ``[low, high]``."""
    return (not isinstance(value, bool | np.bool_) and isinstance(value, int | np.integer)
            and low <= value <= high)


def _indices(value: Any, n: int, name: str) -> np.ndarray:
    """``value`` as distinct coordinate indices in ``[0, n)``, or a SettingError naming
    ``name``."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raw = np.asarray(None)
    if raw.dtype.kind not in "iu" or raw.ndim != 1 or raw.size == 0:
        raise SettingError(f"{name} must be a non-empty 1-D array of integer indices, got "
                           f"{value!r:.60}")
    out = raw.astype(np.int64)
    if out.min() < 0 or out.max() >= n or np.unique(out).size != out.size:
        raise SettingError(f"{name} must be distinct indices in [0, {n}), got {value!r:.60}")
    return out


def pseudo_inertia(parameters: Any) -> np.ndarray:
    r"""The 4 × 4 pseudo-inertia of bodies given by their 10 inertial parameters.

    $$
    J = \begin{pmatrix} \tfrac12\operatorname{tr}(I)\,\mathbb{1} - I & h \\
        h^\top & m \end{pmatrix},
    $$

    $m$ the mass, $h$ the first moment and $I$ the rotational inertia about the body
    frame's origin; $J \succeq 0$ exactly when the body is physically realisable.

    Parameters
    ----------
    parameters : array_like, shape (..., 10)
        Each body's $\pi = (m, h_x, h_y, h_z, I_{xx}, I_{xy}, I_{yy}, I_{xz}, I_{yz},
        I_{zz})$, Pinocchio's order (module docs).

    Returns
    -------
    ndarray, shape (..., 4, 4)

    Raises
    ------
    SettingError
        When the values are not real numbers or the last axis does not have 10 entries.
    """
    try:
        pi = np.asarray(parameters, dtype=float)
    except (TypeError, ValueError):
        raise SettingError(f"parameters must be real numbers, 10 per body; got "
                           f"{parameters!r:.60}") from None
    if pi.shape[-1:] != (10,):
        raise SettingError(f"parameters must have 10 entries per body, got shape {pi.shape}")
    return np.einsum("...k,kij->...ij", pi, _k.pseudo_inertia_basis())


def _reals(value: Any, name: str) -> np.ndarray:
    """``value`` as a 1-D float array, or a SettingError naming ``name``."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raise SettingError(f"{name} must be an array of numbers") from None
    # NumPy would read True as 1.0, "1.5" as 1.5 and drop an imaginary part.
    if raw.dtype.kind in "bUSczmMV":
        raise SettingError(f"{name} must hold real numbers, got an array of dtype {raw.dtype}")
    try:
        return np.array(raw, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise SettingError(f"{name} must be an array of numbers") from None


def _vector(value: Any, n: int, name: str) -> np.ndarray:
    out = _reals(value, name)
    if out.shape != (n,):
        raise SettingError(f"{name} must have {n} entries, got {out.size}")
    return out


@dataclass(frozen=True, eq=False)
class PhysicallyConsistentLS:
    r"""Online least squares whose every estimate is a set of physically realisable bodies.

    Parameters
    ----------
    bodies : array_like of int, shape (n_b, 10)
        For each body, the indices in $\theta$ of its 10 inertial parameters in
        Pinocchio's order (module docs).
    prior : array_like, shape (n,)
        $\theta^0$: every body's pseudo-inertia must be positive definite there and
        every bounded coordinate strictly inside its bounds.
    prior_weight : float
        $\gamma > 0$, in the units of the squared weighted outputs. As a Bayesian prior
        for outputs with noise of standard deviation $\sigma$ and bodies whose relative
        error has the standard deviation $s$, the maximum-a-posteriori weight is
        $\sigma^2/(4s^2)$: near the prior $D_{\log\det}(J\|J^0) = \tfrac12
        \operatorname{tr}((J^{0\,-1}\Delta J)^2)$, $2\delta^2$ for a body scaled by
        $1 + \delta$, against $\delta^2/(2s^2)$ for the Gaussian prior, with the data
        term multiplied by $\sigma^2$.
    lower, upper : array_like, shape (n,), optional
        Bounds of the coordinates outside the bodies (``±inf`` where unbounded; default all
        unbounded). Body coordinates must be left unbounded: their feasible set is
        $J_b \succeq 0$.
    output_weights : array_like, shape (m,), optional
        $W$ (diagonal), default ones.
    memory : float, optional
        Forgetting time constant in seconds, $\lambda = e^{-\Delta t/T}$ per sample;
        default None, no forgetting.
    solve_every : int, default 10
        Samples between Newton solves (the information is accumulated at every sample).
    changeable : array_like of int, optional
        Coordinates that may change unannounced (e.g. ``bodies[-1]``, the last body, which a
        grasped payload joins): the estimator then tests its a-priori prediction errors
        for a change and, at an alarm, releases them
        ([`release`][hopfield_id.estimators.consistent.PhysicallyConsistentLS.release])
        before it adds the sample that raised it.
        Default None: no test. The test, on the weighted squared residuals $w_i
        e_{k,i}^2$ of the outputs whose row of $A_k$ is not zero: output $i$'s sum $R_i$
        over the last ``change_window`` samples, divided by $\hat\sigma^2$, the running
        mean of the squared residual per output over $L$ = `LEVEL_WINDOWS` windows of the
        samples that raised no alarm (learned from the residuals, assuming the weights
        whiten the outputs); $\sum_i R_i/\hat\sigma^2$ is $\nu F_{\nu, Lm}$, $\nu$ the
        active residuals summed and $m$ the outputs, for white Gaussian residuals (a
        $\chi^2_\nu$ over the level's own $\chi^2_{Lm}/(Lm)$). A change of the bodies
        moves several outputs together, an event of one output (a friction reversal or
        stiction of one joint) only that one: the output of the largest $R_i$ is left out,
        and an alarm is raised when the others' sum exceeds the $1 -$
        ``change_false_alarm`` quantile of its own $\nu$ (a conservative test: a sum less
        its largest term is below the sum of the others), once the level averages $L$
        samples. A sample that alone exceeds its quantile, or whose squared residual
        overflows, does not move the level.
        Needs ``outputs``.
        After an alarm the window restarts and ``solve_every**2`` samples (the release's
        burst of solves) are neither tested nor averaged. ``solver_report`` gives the
        alarms and the samples of the first and the last.
    change_window : int, default 10
        The samples the test sums: the detection delay it is built for (a change whose
        residuals exceed the threshold within that many samples is found within them).
        ``change_window * outputs`` is at most `MAX_WINDOW_RESIDUALS`.
    change_false_alarm : float, default `FALSE_ALARM`
        The probability per sample of a false alarm for white Gaussian residuals, in
        $(0, 1)$.
    outputs : int, optional
        The outputs per sample, $m \ge 2$ (the size of the detector's window); required
        with ``changeable``, ignored without.
    """

    bodies: Any
    prior: Any
    prior_weight: float
    lower: Any = None
    upper: Any = None
    output_weights: Any = None
    memory: float | None = None
    solve_every: int = 10
    changeable: Any = None
    change_window: int = 10
    change_false_alarm: float = FALSE_ALARM
    outputs: int | None = None
    _arrays: dict[str, Any] = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        try:
            raw = np.asarray(self.bodies)
        except (TypeError, ValueError):
            raw = np.asarray(None)
        # int64 conversion would truncate 2.5 to 2 and read True as 1: refused, not rounded.
        if raw.dtype.kind not in "iuf" or (raw.dtype.kind == "f" and not np.all(
                np.isfinite(raw) & (raw == np.round(raw)) & (np.abs(raw) < 2.0**62))):
            raise SettingError("bodies must be integer indices, shape (n_b, 10)")
        bodies = raw.astype(np.int64)
        if bodies.ndim != 2 or bodies.shape[1] != 10 or bodies.shape[0] < 1:
            raise SettingError(f"bodies must have shape (n_b, 10), got {bodies.shape}")
        prior = _reals(self.prior, "prior")
        n = prior.size
        if not np.all(np.isfinite(prior)):
            raise SettingError("prior must be finite")
        if bodies.min() < 0 or bodies.max() >= n or np.unique(bodies).size != bodies.size:
            raise SettingError(f"bodies must be distinct indices in [0, {n})")
        lower = np.full(n, -np.inf) if self.lower is None else _vector(self.lower, n, "lower")
        upper = np.full(n, np.inf) if self.upper is None else _vector(self.upper, n, "upper")
        if np.any(np.isnan(lower)) or np.any(np.isnan(upper)):
            raise SettingError("lower and upper must not be NaN (use ±inf for no bound)")
        in_body = np.zeros(n, dtype=bool)
        in_body[bodies.ravel()] = True
        if np.any(np.isfinite(lower[in_body])) or np.any(np.isfinite(upper[in_body])):
            raise SettingError(
                "lower/upper must be ±inf on body coordinates: their feasible set is the "
                "pseudo-inertia's positive semidefinite cone")
        outside = ~((lower < prior) & (prior < upper))
        if outside.any():
            j = int(np.flatnonzero(outside)[0])
            raise SettingError(
                f"prior[{j}] = {prior[j]:g} is not strictly inside its bounds "
                f"({lower[j]:g}, {upper[j]:g})")
        E = _k.pseudo_inertia_basis()
        J0inv = np.empty((bodies.shape[0], 4, 4))
        for b, idx in enumerate(bodies):
            J0 = np.einsum("k,kij->ij", prior[idx], E)
            if np.linalg.eigvalsh(J0).min() <= 0:
                raise SettingError(
                    f"prior: body {b}'s pseudo-inertia is not positive definite (minimum "
                    f"eigenvalue {np.linalg.eigvalsh(J0).min():.3g}); a prior must be a "
                    "physically realisable body with a mass distribution of full extent")
            J0inv[b] = np.linalg.inv(J0)
        phi0, dphi0 = np.zeros(n), np.zeros(n)
        for j in np.flatnonzero(np.isfinite(lower) | np.isfinite(upper)):
            x = prior[j]
            if np.isfinite(lower[j]):
                phi0[j] -= math.log(x - lower[j])
                dphi0[j] -= 1.0 / (x - lower[j])
            if np.isfinite(upper[j]):
                phi0[j] -= math.log(upper[j] - x)
                dphi0[j] += 1.0 / (upper[j] - x)
        weight = self.prior_weight
        if not _is_real(weight) or not (math.isfinite(weight) and weight > 0):
            raise SettingError(f"prior_weight must be a positive number, got {weight!r}")
        if self.memory is not None and not (_is_real(self.memory) and math.isfinite(
                self.memory) and self.memory > 0):
            raise SettingError(f"memory must be a positive number of seconds or None, "
                               f"got {self.memory!r}")
        k = self.solve_every
        if not _is_integer(k, 1, 2**62 - 1):
            raise SettingError(f"solve_every must be a positive integer below 2**62, got {k!r}")
        free = ~in_body & np.isinf(lower) & np.isinf(upper)
        changeable = self._changeable(n)
        for key, value in dict(bodies=bodies, prior=prior, lower=lower, upper=upper, E=E,
                               J0inv=J0inv, phi0=phi0, dphi0=dphi0, free=free,
                               changeable=changeable).items():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
            self._arrays[key] = value
        self._arrays["n"] = n
        self._arrays["quantiles"] = {}

    def _changeable(self, n: int) -> np.ndarray | None:
        """``changeable`` checked (None or distinct indices in [0, n)), with the detector's
        window and false-alarm rate."""
        if self.changeable is None:
            return None
        out = _indices(self.changeable, n, "changeable")
        w = self.change_window
        if not _is_integer(w, 1, 10**6):
            raise SettingError(f"change_window must be an integer number of samples in "
                               f"[1, 10**6], got {w!r}")
        a = self.change_false_alarm
        if not (_is_real(a) and 0.0 < a < 1.0):
            raise SettingError(f"change_false_alarm must be a probability in (0, 1), got "
                               f"{a!r}")
        m = self.outputs
        if not _is_integer(m, 2, 10**6):
            raise SettingError(f"outputs must be the number of outputs per sample, an "
                               f"integer in [2, 10**6], with changeable; got {m!r}")
        # The state holds two windows of residuals and the threshold table one quantile per
        # residual summed: both grow as change_window * outputs.
        if int(w) * int(m) > MAX_WINDOW_RESIDUALS:
            raise SettingError(
                f"change_window * outputs must be at most {MAX_WINDOW_RESIDUALS} (the "
                f"detector's window and threshold table hold that many values); got "
                f"{int(w)} * {int(m)} = {int(w) * int(m)}: use a shorter change_window")
        return out

    @property
    def _window(self) -> int:
        """Samples in the change detector's window (0 without one)."""
        return 0 if self._arrays["changeable"] is None else int(self.change_window)

    def _quantiles(self, m: int) -> np.ndarray:
        r"""The detector's thresholds for ``m`` outputs: the $1 -$ ``change_false_alarm``
        quantile of $\nu F_{\nu, Lm}$ ($L$ = `LEVEL_WINDOWS` ``change_window``, the
        samples of the level) for every $\nu \le$ ``change_window`` $m$ (entry 0
        infinite)."""
        table: dict[int, np.ndarray] = self._arrays["quantiles"]
        if m not in table:
            q = np.empty(self._window * m + 1)
            q[0] = np.inf
            level_dof = float(LEVEL_WINDOWS * self._window * m)
            for nu in range(1, q.size):
                q[nu] = nu * _k.f_upper_quantile(float(self.change_false_alarm), float(nu),
                                                 level_dof)
            q.flags.writeable = False
            table[m] = q
        return table[m]

    @classmethod
    def for_robot(cls, model: Any, *, prior_weight: float,
                  output_weights: Any = None, memory: float | None = None,
                  solve_every: int = 10, changeable: Any = None, change_window: int = 10,
                  change_false_alarm: float = FALSE_ALARM) -> PhysicallyConsistentLS:
        """The estimator of a [`RobotModel`][hopfield_id.robots.RobotModel]'s full parameters.

        Bodies are the model's links (their URDF values are the prior), friction columns
        are bounded by the model's ``friction_bounds`` where given, else viscous and
        Coulomb friction by $[0, \\infty)$ and the offset not at all. The friction
        prior is the model's nominal value where it is strictly inside its bounds, else
        the middle of finite bounds, else 1 (in the parameter's unit). Feed it the
        *full* regressor (``model.regressors(q, qd, qdd, full=True)``, its first
        ``estimator.n`` columns when the model has a payload slot, whose parameters then
        join the last link) and read base parameters with ``model.to_base(theta)`` (with
        10 zeros appended for a payload slot). ``changeable``, ``change_window`` and
        ``change_false_alarm`` are the class's (an unannounced change of those
        coordinates, e.g. ``estimator.bodies[-1]``), with ``outputs`` the joints.
        """
        needed = ("n_joints", "n_full", "theta_full_nominal", "friction", "friction_columns",
                  "friction_bounds")
        if not all(hasattr(model, name) for name in needed):
            raise SettingError(f"model must be a RobotModel (hopfield_id.robots), got "
                               f"{type(model).__name__}")
        n_links = int(model.n_joints)
        # A payload slot has no realisable prior (zero mass); its columns equal the last
        # link's, so the estimator leaves them out and the payload joins the last link:
        # feed the first n columns of the full regressor (``n_estimated``).
        n = int(model.n_full) - (10 if getattr(model, "payload", None) is not None else 0)
        bodies = np.arange(10 * n_links).reshape(n_links, 10)
        prior = np.array(model.theta_full_nominal, dtype=float)[:n]
        lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
        for kind in model.friction:
            cols = model.friction_columns(kind)
            if kind in model.friction_bounds:
                lo, hi = model.friction_bounds[kind]
            elif kind == "offset":
                lo, hi = np.full(n_links, -np.inf), np.full(n_links, np.inf)
            else:
                lo, hi = np.zeros(n_links), np.full(n_links, np.inf)
            lower[cols], upper[cols] = lo, hi
            x = prior[cols]
            inside = (lo < x) & (x < hi)
            finite = np.isfinite(lo) & np.isfinite(hi)
            fallback = np.where(finite, 0.5 * (np.where(finite, lo, 0) + np.where(finite, hi, 0)),
                                np.where(np.isfinite(lo), lo + 1.0, np.where(np.isfinite(hi),
                                                                              hi - 1.0, 0.0)))
            prior[cols] = np.where(inside, x, fallback)
        return cls(bodies=bodies, prior=prior, prior_weight=prior_weight, lower=lower,
                   upper=upper, output_weights=output_weights, memory=memory,
                   solve_every=solve_every, changeable=changeable, change_window=change_window,
                   change_false_alarm=change_false_alarm,
                   outputs=None if changeable is None else n_links)

    # -- sizes and state -------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of parameters."""
        return int(self._arrays["n"])

    @property
    def label(self) -> str:
        """Name in tables."""
        return "consistent"

    def init(self, theta0: Any = None) -> np.ndarray:
        """Start state: no information, estimate ``theta0`` (default the prior; it must be
        feasible)."""
        n = self.n
        z = np.zeros(self.state_size)
        z[:n] = self._arrays["prior"] if theta0 is None else self._feasible(theta0)
        if self._window:
            d = z[2 * n + n * n + _TAIL:]
            d[_FIRST_ALARM] = d[_LAST_ALARM] = -1.0
        return z

    def _feasible(self, theta: Any, name: str = "theta0") -> np.ndarray:
        theta = _vector(theta, self.n, name)
        a = self._arrays
        if not np.isfinite(_k.objective(theta, np.zeros((self.n, self.n)), np.zeros(self.n),
                                        a["bodies"], a["E"], a["J0inv"], a["lower"],
                                        a["upper"], a["phi0"], a["dphi0"], a["prior"],
                                        a["free"], 1.0)):
            raise SettingError(f"{name} must be feasible: every body's pseudo-inertia positive "
                               "definite and every bounded coordinate strictly inside")
        return theta

    @property
    def state_size(self) -> int:
        """Length of a state: the estimate, $H$, $g$, the solver counters and, with
        ``changeable``, the change detector's level, counters and window."""
        w = self._window
        return 2 * self.n + self.n * self.n + _TAIL + (
            _DETECT + 2 * w * int(self.outputs or 0) if w else 0)

    def _state(self, state: Any, *, in_place: bool, full: bool) -> np.ndarray:
        """``state`` checked: its shape (and, for ``in_place``, a writeable float64 array);
        with ``full`` also finite information and a feasible estimate."""
        size = self.state_size
        if in_place:
            if not (isinstance(state, np.ndarray) and state.dtype == np.float64
                    and state.shape == (size,) and state.flags.writeable
                    and state.flags.c_contiguous):
                raise DataError(
                    f"state must be a writeable 1-D float64 array of {size} entries, as made "
                    f"by init(); got {type(state).__name__} of shape "
                    f"{getattr(state, 'shape', None)}")
        else:
            state = np.array(_reals(state, "state"), dtype=float)
            if state.shape != (size,):
                raise DataError(f"state must have {size} entries, as made by init(); got "
                                f"{state.size}")
        if full:
            n = self.n
            if not np.all(np.isfinite(state[n:])):
                raise DataError("state holds non-finite information (H, g or counters); "
                                "start from init()")
            self._feasible(state[:n], "the estimate in state")
        return state

    def theta(self, state: np.ndarray) -> np.ndarray:
        """The estimate held in ``state``."""
        return np.array(self._state(state, in_place=False, full=False)[: self.n])

    def information(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """$(H, g)$ accumulated in ``state`` (the prior not included)."""
        n = self.n
        state = self._state(state, in_place=False, full=False)
        return (state[n:n + n * n].reshape(n, n).copy(), state[n + n * n:2 * n + n * n].copy())

    def solver_report(self, state: np.ndarray) -> dict[str, float]:
        r"""Samples, solves, mean Newton iterations per solve, unconverged solves and the last
        half Newton decrement; with ``changeable`` also the change detector's ``alarms``,
        the samples (0-based) of the ``first_alarm`` and ``last_alarm`` (-1: none) and its
        ``noise_level`` $\hat\sigma^2$."""
        tail = self._state(state, in_place=False, full=False)[2 * self.n + self.n * self.n:]
        solves = max(tail[_SOLVES], 1.0)
        out = {"samples": float(tail[_SAMPLES]), "solves": float(tail[_SOLVES]),
               "iterations_per_solve": float(tail[_ITERATIONS] / solves),
               "unconverged_solves": float(tail[_UNCONVERGED]),
               "last_decrement": float(tail[_DECREMENT])}
        if self._window:
            d = tail[_TAIL:]
            out.update(alarms=float(d[_ALARMS]), first_alarm=float(d[_FIRST_ALARM]),
                       last_alarm=float(d[_LAST_ALARM]), noise_level=float(d[_k._LEVEL]))
        return out

    def solve(self, state: np.ndarray) -> np.ndarray:
        """Minimise $F_N$ for the information in ``state`` now (in place), whatever
        ``solve_every`` says; returns ``state``."""
        a, n = self._arrays, self.n
        state = self._state(state, in_place=True, full=True)
        theta = state[:n]
        H, g = state[n:n + n * n].reshape(n, n), state[n + n * n:2 * n + n * n]
        _k.newton_solve(theta, H, g, a["bodies"], a["E"], a["J0inv"], a["lower"], a["upper"],
                        a["phi0"], a["dphi0"], a["prior"], a["free"], float(self.prior_weight),
                        0.0, MAX_NEWTON)
        return state

    def release(self, state: np.ndarray, coordinates: Any) -> np.ndarray:
        r"""An announced change of the coordinates $l$ (e.g. a grasped payload, which
        changes only the last body): forget what the data said about them, keep what
        they said about the others; in place, returns ``state``.

        With $o$ the other coordinates, the data term
        $\tfrac12\theta^\top H\theta - g^\top\theta$ is minimised over the old
        values of $\theta_l$ (the samples so far are of the robot before the change,
        whose $\theta_l$ is no longer the one estimated), which leaves on $\theta_o$

        $$
        H_{oo} - H_{ol}H_{ll}^{+}H_{lo}, \qquad g_o - H_{ol}H_{ll}^{+}g_l ,
        $$

        the Schur complement (exact also where the data left $H_{ll}$ singular, by the
        pseudo-inverse of $H_{ll}$ scaled to a unit diagonal, so that the units of the
        coordinates do not matter), and no information on $\theta_l$: only the prior holds them
        until new samples come. The estimate is solved now (counted in ``solver_report``),
        and at each of the next
        ``solve_every**2`` samples, after which the cadence resumes: a solve held over
        ``solve_every`` samples then lags by at most $1/$``solve_every`` of the
        information gathered since the change (right after it, a held estimate would lag
        by all of it). With ``changeable`` the change test restarts too: its window is
        emptied and the next ``solve_every**2`` samples are neither tested nor averaged.

        Parameters
        ----------
        state : ndarray
            A state of this estimator (changed in place).
        coordinates : array_like of int
            The indices in $\theta$ that changed (e.g. ``bodies[-1]``, the last body's 10).

        Returns
        -------
        ndarray
            ``state``.
        """
        n = self.n
        changed = _indices(coordinates, n, "coordinates")
        state = self._state(state, in_place=True, full=True)
        H = state[n:n + n * n].reshape(n, n)
        g = state[n + n * n:2 * n + n * n]
        o = np.setdiff1d(np.arange(n), changed)
        Hll, Hol = H[np.ix_(changed, changed)], H[np.ix_(o, changed)]
        # Scaled to a unit diagonal first: a coordinate in small units would otherwise fall
        # below the cut-off relative to the others, or lose its digits in the
        # eigendecomposition, and the complement come out indefinite.
        diag = np.diag(Hll).copy()
        scale = np.where(diag > 0, 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0)), 0.0)
        S = scale[:, None] * Hll * scale[None, :]
        vals, vecs = np.linalg.eigh(0.5 * (S + S.T))
        keep = vals > n * np.finfo(float).eps * max(float(vals.max(initial=0.0)), 0.0)
        pinv = scale[:, None] * ((vecs[:, keep] / vals[keep]) @ vecs[:, keep].T) * scale[None, :]
        Hoo = H[np.ix_(o, o)] - Hol @ pinv @ Hol.T
        go = g[o] - Hol @ (pinv @ g[changed])
        # The complement of a positive semidefinite matrix is positive semidefinite; what
        # rounding leaves below zero is cut.
        w, V = np.linalg.eigh(0.5 * (Hoo + Hoo.T))
        H[:] = 0.0
        H[np.ix_(o, o)] = (V * np.maximum(w, 0.0)) @ V.T
        g[:] = 0.0
        g[o] = go
        tail = state[2 * n + n * n:]
        tail[_SINCE] = 0.0
        tail[_BURST] = float(int(self.solve_every) ** 2)
        if self._window:
            # Announced or detected, a release starts the change test anew: the residuals
            # of the released estimate are the burst's, not a change, and are neither
            # tested nor averaged for solve_every**2 samples.
            d = tail[_TAIL:]
            d[_k._HOLD] = float(int(self.solve_every) ** 2)
            d[_k._HEAD] = 0.0
            d[_DETECT:] = 0.0
        a = self._arrays
        _k.counted_solve(state, n, a["bodies"], a["E"], a["J0inv"], a["lower"], a["upper"],
                         a["phi0"], a["dphi0"], a["prior"], a["free"], float(self.prior_weight))
        return state

    def _weights(self, m: int) -> np.ndarray:
        if self.output_weights is None:
            return np.ones(m)
        w = _vector(self.output_weights, m, "output_weights")
        if not np.all(np.isfinite(w) & (w >= 0)):
            raise SettingError("output_weights must be finite and >= 0")
        return w

    def _forget(self, dt: np.ndarray) -> np.ndarray:
        if self.memory is None:
            return np.ones_like(dt)
        return np.exp(-dt / float(self.memory))

    def _checked(self, A: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        A = np.ascontiguousarray(_as_float_array(A, "A"))
        y = np.ascontiguousarray(_as_float_array(y, "y"))
        if A.ndim != 3 or A.shape[2] != self.n or y.shape != A.shape[:2]:
            raise DataError(f"A must have shape (N, m, {self.n}) and y (N, m); got "
                            f"{A.shape} and {y.shape}")
        return A, y

    # -- stepping ----------------------------------------------------------------------
    def update(self, state: np.ndarray, A: Any, y: Any, dt: float) -> np.ndarray:
        """One sample (``A`` (m, n), ``y`` (m,)); returns the a-priori prediction error
        $A\\hat\\theta - y$ and advances ``state`` in place."""
        A3, y2 = self._checked(_as_float_array(A, "A")[None], _as_float_array(y, "y")[None])
        self._outputs_match(A3.shape[1])
        if not (np.all(np.isfinite(A3)) and np.all(np.isfinite(y2))):
            raise DataError("update: A and y must be finite")
        state = self._state(state, in_place=True, full=False)
        forget = self._forget(sample_periods(dt, 1))
        a = self._arrays
        err = np.empty(A3.shape[1])
        if self._window:
            if self._run_detect(state, A3, y2, forget, np.empty((1, self.n)), err[None]) >= 0:
                raise nonfinite_update_error()
            return err
        if not step_sample(state, self.n, A3[0], y2[0], self._weights(A3.shape[1]),
                           float(forget[0]), a["bodies"], a["E"], a["J0inv"], a["lower"],
                           a["upper"], a["phi0"], a["dphi0"], a["prior"], a["free"],
                           float(self.prior_weight), int(self.solve_every), err):
            raise nonfinite_update_error()
        return err

    def _outputs_match(self, m: int) -> None:
        if self._window and m != self.outputs:
            raise DataError(f"the change detector was set for outputs = {self.outputs} per "
                            f"sample; the data have {m}")

    def _run_detect(self, z: np.ndarray, A: np.ndarray, y: np.ndarray, forget: np.ndarray,
                    thetas: np.ndarray, errors: np.ndarray) -> int:
        """The samples through the change detector, releasing ``changeable`` at each alarm
        before the sample that raised it is added; the first sample that is not finite or
        would overflow, or -1."""
        a = self._arrays
        _, m, n = A.shape
        w = self._weights(m)
        window, k = self._window, 0
        args = (a["bodies"], a["E"], a["J0inv"], a["lower"], a["upper"], a["phi0"],
                a["dphi0"], a["prior"], a["free"], float(self.prior_weight),
                int(self.solve_every))
        scratch = np.empty(m)
        while True:
            k, code = run_samples_detect(z, n, A, y, w, forget, *args, thetas, errors, k,
                                         window, LEVEL_WINDOWS * window,
                                         int(self.solve_every) ** 2, self._quantiles(m))
            if code == DONE:
                return -1
            if code != ALARM:
                return k
            self.release(z, a["changeable"])
            if not step_sample(z, n, A[k], y[k], w, float(forget[k]), *args, scratch):
                return k
            k += 1

    def run(self, A: Any, y: Any, dt: Any, *, state: np.ndarray | None = None
            ) -> EstimatorRun:
        """Replay a record (``A`` (N, m, n), ``y`` (N, m), ``dt`` a number or (N,)); the
        same compiled step as
        [`update`][hopfield_id.estimators.consistent.PhysicallyConsistentLS.update]."""
        A, y = self._checked(A, y)
        N, m, n = A.shape
        self._outputs_match(m)
        dts = sample_periods(dt, N)
        z = self.init() if state is None else self._state(state, in_place=False, full=True)
        thetas, errors = np.empty((N, n)), np.empty((N, m))
        a = self._arrays
        if self._window:
            failed = self._run_detect(z, A, y, self._forget(dts), thetas, errors)
        else:
            failed = run_samples(z, n, A, y, self._weights(m), self._forget(dts), a["bodies"],
                                 a["E"], a["J0inv"], a["lower"], a["upper"], a["phi0"],
                                 a["dphi0"], a["prior"], a["free"], float(self.prior_weight),
                                 int(self.solve_every), thetas, errors)
        if failed >= 0:
            if not (np.all(np.isfinite(A[failed])) and np.all(np.isfinite(y[failed]))):
                raise DataError(f"sample {failed} is not finite (A or y); clean the record "
                                "first")
            raise overflow_run_error(self.label, failed, float(max(
                np.max(np.abs(A[failed])), np.max(np.abs(y[failed])))))
        return EstimatorRun(self.label, thetas, errors, z)

    def pseudo_inertia_eigenvalues(self, theta: Any) -> np.ndarray:
        """Smallest eigenvalue of each body's pseudo-inertia at ``theta``, shape (n_b,)."""
        theta = _vector(theta, self.n, "theta")
        a = self._arrays
        return np.array([np.linalg.eigvalsh(np.einsum("k,kij->ij", theta[idx], a["E"])).min()
                         for idx in a["bodies"]])
