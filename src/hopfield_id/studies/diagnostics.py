r"""Identifiability and uncertainty of an estimation run: what the record can tell apart.

An estimate is only as good as the excitation behind it: a parameter the data never
excite keeps its start value and looks estimated. These diagnostics say, from the record
and the estimators' runs:

**Identifiability of the record.** With the sensitivities :math:`S_k = \partial\hat
y_k/\partial\theta` (the regressors :math:`A_k` of a model affine in :math:`\theta`; the
Jacobian :math:`\partial f/\partial\theta` of the regressed equations at a stated point
otherwise) and the box map :math:`\theta = c + D s`, :math:`D = \operatorname{diag}(d)`
the half widths, the box-scaled information matrix is

.. math::  \bar R = D\,\Big(\frac1N\sum_k S_k^\top S_k\Big)\,D ,

the Hessian of the mean squared prediction error in unit-box coordinates :math:`s` (what
the Hopfield network's gain acts on). Reported: its eigenvalues, its numerical rank
(eigenvalues above ``rank_rtol`` times the largest), its condition number
:math:`\lambda_{max}/\lambda_{min}`, the weakest eigen-directions with the parameters that
dominate them, the same over sliding windows, the relative excitation of each parameter
:math:`\sqrt{\bar R_{jj}/\max_i \bar R_{ii}}`, and the pairs of columns whose cosine
:math:`|\bar R_{jk}|/\sqrt{\bar R_{jj}\bar R_{kk}}` exceeds ``collinearity`` (scale free:
equal to the cosine of the unscaled columns). An :class:`~hopfield_id.errors.IdentifiabilityWarning`
names each parameter that is not excited and each collinear pair.

**Uncertainty of each estimate** (its standard deviation), from the estimator's own
covariance where it has one, otherwise from the Fisher information of the record:

Which case applies is declared by the estimator class (``covariance_meaning``).

* :class:`~hopfield_id.estimators.RecursiveLeastSquares` (and
  :class:`~hopfield_id.estimators.ProjectedRLS`, the same recursion clipped): with
  :math:`\lambda = 1` and a large :math:`P_0`,
  :math:`P_N \approx (\sum_k A_k^\top A_k)^{-1}` is the *normalised* covariance:
  the least-squares estimate has covariance :math:`\sigma^2 P`, with the
  noise variance estimated from the residuals at the final estimate,
  :math:`\hat\sigma^2 = \sum_k \|y_k - A_k\hat\theta\|^2/(Nm - n)` (MATLAB's
  ``ParameterCovariance`` of ``recursiveLS`` is P for the same reason: it assumes unit
  noise variance). With forgetting, :math:`P` weighs the last :math:`\approx 1/(1-\lambda)`
  samples and :math:`\sigma^2 P` is the covariance of that memory's estimate (slightly
  pessimistic: the exact value of exponentially weighted least squares is
  :math:`\sigma^2 P (\sum\lambda^{2(N-k)}A_k^\top A_k) P`).
* :class:`~hopfield_id.estimators.ContinuousLS`, :class:`~hopfield_id.estimators.BoundedGainLS`:
  :math:`P^{-1} \approx h\sum_k A_k^\top A_k` (h the sample period), so the covariance is
  :math:`\sigma^2 h P`.
* :class:`~hopfield_id.estimators.KalmanFilter`,
  :class:`~hopfield_id.estimators.ExtendedKalmanFilter`: :math:`P` itself is the
  covariance under the filter's noise model, valid when ``measurement_noise`` is the true
  noise variance; the ratio of the residual variance to it is reported to check that.
* every other estimator (the Hopfield family, the gradient laws, NLMS, the sliding
  window, the filtered network): the Cramér-Rao covariance of the record,
  :math:`(\sum_k S_k^\top \Sigma^{-1} S_k)^{-1}` with :math:`S_k` at the final estimate
  and :math:`\Sigma` the per-output noise variances, labelled ``fisher_information``. The
  noise variances are those of the record's own least-squares fit for an affine model
  (the record's noise, whatever the estimator reached), of the residuals at the final
  estimate otherwise (an upper bound if it has not converged). It says how well the record
  determines the parameters, not how much this estimator's output scatters (a slow
  network averages more, a fast one less). Parameters in a direction of numerically zero
  information get no finite value (None).

**Saturation** of each estimate: the fraction of samples within ``saturation_margin``
(1 %) of the box width from a bound, per parameter, against the estimator's own box if it
has one (the model's box otherwise), and a flag when that fraction reaches
``saturation_flag`` or the final estimate is at a bound (the network's gain vanishes
there, so a saturated estimate says "the box is wrong", not "this is the value").

The thresholds are one :class:`Thresholds` object, written into every output.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..data.record import Record
from ..errors import DataError, IdentifiabilityWarning, SettingError
from ..estimators import (
    AbstractEstimator,
    AbstractSignalEstimator,
    EstimatorRun,
)
from ..model.nonlinear import model_functions
from ..simulation.results import output_names as model_output_names

__all__ = [
    "THRESHOLDS",
    "Diagnostics",
    "Direction",
    "EstimatorDiagnostics",
    "Identifiability",
    "Thresholds",
    "WindowDiagnostics",
    "check_window",
    "diagnose",
    "diagnose_regression",
    "estimator_diagnostics",
    "identifiability",
    "sensitivities",
]

Estimator = AbstractEstimator | AbstractSignalEstimator


@dataclass(frozen=True)
class Thresholds:
    """The stated thresholds of the diagnostics (all relative, so unit free).

    Attributes
    ----------
    rank_rtol : float
        An eigenvalue of the box-scaled information matrix counts towards the rank when it
        exceeds ``rank_rtol`` times the largest (1e-10: singular values of the scaled
        regressor above 1e-5 of the largest).
    excitation_rtol : float
        A parameter is *not excited* when its relative excitation
        :math:`\\sqrt{\\bar R_{jj}/\\max_i\\bar R_{ii}}` is below this (1e-3: its box-scaled
        regressor is a thousand times weaker than the strongest).
    collinearity : float
        Two columns are *collinear* when the cosine between them exceeds this in
        magnitude (0.999, an angle of 2.6 degrees).
    weak_component : float
        A parameter is named in a weak direction when its component (of a unit vector in
        box coordinates) is at least this in magnitude.
    saturation_margin : float
        "At a bound": within this fraction of the box width from it (1 %).
    saturation_flag : float
        Saturation is flagged from this fraction of the samples on (5 %), or when the
        final estimate is at a bound.
    windows : int
        Sliding windows: the record is cut into windows of ``1/windows`` of its length,
        each starting half a window after the previous one (unless a window length is
        given).
    """

    rank_rtol: float = 1e-10
    excitation_rtol: float = 1e-3
    collinearity: float = 0.999
    weak_component: float = 0.2
    saturation_margin: float = 0.01
    saturation_flag: float = 0.05
    windows: int = 10


#: The defaults used by every command.
THRESHOLDS = Thresholds()


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True)
class Direction:
    """An eigen-direction of the box-scaled information matrix.

    Attributes
    ----------
    eigenvalue : float
        Its information (mean squared prediction-error curvature per unit of :math:`s`).
    components : dict of str to float
        The unit vector in box coordinates :math:`s`, by parameter (sign fixed so that the
        largest component is positive).
    """

    eigenvalue: float
    components: dict[str, float]

    def dominant(self, threshold: float) -> list[tuple[str, float]]:
        """Parameters with a component of at least ``threshold``, largest first."""
        items = sorted(self.components.items(), key=lambda kv: -abs(kv[1]))
        out = [(k, v) for k, v in items if abs(v) >= threshold]
        return out or items[:1]

    def to_dict(self, threshold: float) -> dict[str, Any]:
        """JSON form."""
        return {"eigenvalue": self.eigenvalue, "unit_box_components": self.components,
                "dominant": [k for k, _ in self.dominant(threshold)]}


@dataclass(frozen=True)
class WindowDiagnostics:
    """Rank and conditioning of one sliding window."""

    t_start: float
    t_end: float
    rank: int
    condition_number: float
    weakest: Direction


@dataclass(frozen=True)
class Identifiability:
    """What the record can tell apart (see the module docs).

    Attributes
    ----------
    parameter_names : tuple of str
    samples : int
        Samples used (after a filter's warm-up).
    evaluated_at : str
        ``"regressors"`` (affine model) or where the Jacobian was taken.
    information : ndarray (n, n)
        The box-scaled information matrix :math:`\\bar R`.
    eigenvalues : ndarray (n,)
        Ascending.
    rank : int
    condition_number : float
        :math:`\\lambda_{max}/\\lambda_{min}` (inf when singular).
    weakest : tuple of Direction
        The directions outside the numerical rank, or the single weakest one.
    excitation : dict of str to float
        Relative excitation of each parameter.
    not_excited : tuple of str
    collinear : tuple of (str, str, float)
        Pairs of parameters and the cosine between their columns.
    windows : tuple of WindowDiagnostics
    window_seconds : float or None
    thresholds : Thresholds
    """

    parameter_names: tuple[str, ...]
    samples: int
    evaluated_at: str
    information: np.ndarray
    eigenvalues: np.ndarray
    rank: int
    condition_number: float
    weakest: tuple[Direction, ...]
    excitation: dict[str, float]
    not_excited: tuple[str, ...]
    collinear: tuple[tuple[str, str, float], ...]
    windows: tuple[WindowDiagnostics, ...]
    window_seconds: float | None
    thresholds: Thresholds = THRESHOLDS

    @property
    def identified(self) -> bool:
        """Full rank, every parameter excited, no collinear pair."""
        return (self.rank == len(self.parameter_names) and not self.not_excited
                and not self.collinear)

    def problems(self) -> list[str]:
        """One sentence per problem found (empty when identified)."""
        th = self.thresholds
        out = []
        for p in self.not_excited:
            out.append(f"parameter {p} is not excited by this record (relative excitation "
                       f"{self.excitation[p]:.2g} < {th.excitation_rtol:g}): its estimate "
                       "stays near its start value")
        for a, b, c in self.collinear:
            out.append(f"the regressor columns of {a} and {b} are collinear (|cos| = "
                       f"{abs(c):.6f} > {th.collinearity:g}): the record determines only a "
                       "combination of the two")
        n = len(self.parameter_names)
        if self.rank < n and not out:
            names = ", ".join(f"{k} {v:+.2f}" for k, v in
                              self.weakest[0].dominant(th.weak_component))
            out.append(f"the information matrix has numerical rank {self.rank} of {n}: the "
                       f"direction ({names}) is not determined")
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON form (non-finite numbers as None)."""
        th = self.thresholds
        wins = [{"t_start": w.t_start, "t_end": w.t_end, "rank": w.rank,
                 "condition_number": _finite_or_none(w.condition_number),
                 "weakest_eigenvalue": w.weakest.eigenvalue,
                 "weakest_dominant": [k for k, _ in w.weakest.dominant(th.weak_component)]}
                for w in self.windows]
        worst = max(self.windows, key=lambda w: w.condition_number, default=None)
        return {
            "samples": self.samples,
            "evaluated_at": self.evaluated_at,
            "information_matrix": "D R D, R = mean of S_k^T S_k, D = box half widths",
            "information": self.information.tolist(),
            "eigenvalues": self.eigenvalues.tolist(),
            "rank": self.rank,
            "parameters": len(self.parameter_names),
            "condition_number": _finite_or_none(self.condition_number),
            "weakest_directions": [d.to_dict(th.weak_component) for d in self.weakest],
            "excitation": self.excitation,
            "not_excited": list(self.not_excited),
            "collinear": [{"parameters": [a, b], "cosine": c} for a, b, c in self.collinear],
            "identified": self.identified,
            "problems": self.problems(),
            "windows": {
                "window_s": self.window_seconds,
                "count": len(self.windows),
                "min_rank": min((w.rank for w in self.windows), default=None),
                "max_condition_number": None if worst is None else _finite_or_none(
                    worst.condition_number),
                "worst": None if worst is None else wins[self.windows.index(worst)],
                "all": wins,
            },
            "thresholds": asdict(th),
        }


@dataclass(frozen=True)
class EstimatorDiagnostics:
    """Uncertainty and saturation of one estimator's result (see the module docs).

    Attributes
    ----------
    name : str
    final : dict of str to float
        The estimate after the last sample.
    std : dict of str to float or None
        Standard deviation of each parameter (None: not determined by the record).
    std_source : str
        ``sigma2_P`` (RLS), ``sigma2_h_P`` (continuous-time LS), ``filter_covariance``
        (KF, EKF) or ``fisher_information``.
    fisher_std : dict of str to float or None
        The Fisher-information standard deviations, for every estimator (equal to
        ``std`` when that is their source).
    residual_rms : dict of str to float
        RMS of the residuals at the final estimate, per output (predicted - measured).
    residual_dof : int
        :math:`Nm - n`, the degrees of freedom of :math:`\\hat\\sigma^2`.
    noise_ratio : dict of str to float
        Filters only: residual variance over ``measurement_noise``, per output (near 1
        when the filter's noise model is right).
    saturation_fraction : dict of str to float
    at_bound_final : dict of str to bool
    saturated : dict of str to bool
    box : str
        ``"estimator"`` (its own box) or ``"model"``.
    """

    name: str
    final: dict[str, float]
    std: dict[str, float | None]
    std_source: str
    fisher_std: dict[str, float | None]
    residual_rms: dict[str, float]
    residual_dof: int
    noise_ratio: dict[str, float] = field(default_factory=dict)
    saturation_fraction: dict[str, float] = field(default_factory=dict)
    at_bound_final: dict[str, bool] = field(default_factory=dict)
    saturated: dict[str, bool] = field(default_factory=dict)
    box: str = "model"

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        out = asdict(self)
        out["std_note"] = STD_SOURCES[self.std_source]
        return out


#: What each source of a standard deviation means (written next to the numbers).
STD_SOURCES = {
    "sigma2_P": "sqrt(sigma^2 diag P): RLS's P is the covariance for unit noise variance; "
                "sigma^2 from the residuals at the final estimate",
    "sigma2_h_P": "sqrt(sigma^2 h diag P): continuous-time LS, P^-1 ~ h sum A^T A; "
                  "sigma^2 from the residuals at the final estimate",
    "filter_covariance": "sqrt(diag P): the filter's covariance, valid if measurement_noise "
                         "is the true noise variance (see noise_ratio)",
    "fisher_information": "Fisher information of the record at the final estimate "
                          "(the least-squares covariance), not the estimator's own",
}


@dataclass(frozen=True)
class Diagnostics:
    """Identifiability of a record and the uncertainty of each estimator on it."""

    identifiability: Identifiability
    estimators: dict[str, EstimatorDiagnostics]

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Parameter names, in estimation order."""
        return self.identifiability.parameter_names

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``record`` (identifiability) and ``estimators``."""
        return {"record": self.identifiability.to_dict(),
                "estimators": {k: v.to_dict() for k, v in self.estimators.items()}}


# -- the record ---------------------------------------------------------------------------


def _unit_direction(v: np.ndarray, names: Sequence[str], eigenvalue: float) -> Direction:
    j = int(np.argmax(np.abs(v)))
    v = v * np.sign(v[j]) if v[j] != 0 else v
    return Direction(float(eigenvalue), {p: float(x) for p, x in zip(names, v, strict=True)})


def _spectrum(R: np.ndarray, names: Sequence[str], th: Thresholds
              ) -> tuple[np.ndarray, int, float, tuple[Direction, ...]]:
    lam, vec = np.linalg.eigh(0.5 * (R + R.T))
    lam = np.clip(lam, 0.0, None)  # R is positive semi-definite: negatives are rounding
    top = float(lam[-1])
    if top <= 0:  # nothing excited at all
        return lam, 0, math.inf, tuple(_unit_direction(vec[:, i], names, lam[i])
                                       for i in range(len(names)))
    keep = lam > th.rank_rtol * top
    rank = int(keep.sum())
    cond = top / float(lam[0]) if lam[0] > th.rank_rtol * top else math.inf
    weak = [i for i in range(len(lam)) if not keep[i]] or [0]
    return lam, rank, cond, tuple(_unit_direction(vec[:, i], names, lam[i]) for i in weak)


def _information(S: np.ndarray, d: np.ndarray) -> np.ndarray:
    flat = S.reshape(-1, S.shape[-1]) * d
    return flat.T @ flat / S.shape[0]


def check_window(window: float | None) -> None:
    """Refuse a sliding-window length that is not a finite positive number of seconds.

    Parameters
    ----------
    window : float or None
        The length in seconds; None (the default length) passes.

    Raises
    ------
    SettingError
        ``window`` is NaN, infinite, zero or negative (NaN would otherwise fail inside
        ``round`` with a bare ValueError, and a non-positive one silently drop the
        windows).
    """
    if window is None:
        return
    try:
        value = float(window)
    except (TypeError, ValueError):
        raise SettingError(f"the diagnostics window must be a number of seconds; "
                           f"got {window!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise SettingError(f"the diagnostics window must be a finite positive number of "
                           f"seconds; got {window!r}")


def identifiability(
    S: np.ndarray,
    parameter_names: Sequence[str],
    lower: Any,
    upper: Any,
    *,
    sample_period: float,
    t0: float = 0.0,
    window: float | None = None,
    evaluated_at: str = "regressors",
    thresholds: Thresholds = THRESHOLDS,
    warn: bool = True,
) -> Identifiability:
    """Identifiability of a record from its sensitivities (see the module docs).

    Parameters
    ----------
    S : ndarray (N, m, n)
        Sensitivities :math:`\\partial\\hat y_k/\\partial\\theta` (the regressors of an
        affine model).
    parameter_names : sequence of str
    lower, upper : array_like (n,)
        The box; its half widths scale the information.
    sample_period : float
        Seconds per sample (window times).
    t0 : float
        Time of the first sample.
    window : float, optional
        Sliding-window length in seconds, finite and positive (default:
        ``1/thresholds.windows`` of the record); windows start every half window. No
        windows (``window_seconds`` is None) when it spans fewer than ``2 n`` samples or
        the whole record: a window cannot be rank ``n`` with fewer samples, and one as long
        as the record says nothing the whole-record figures do not.
    evaluated_at : str
        Where the sensitivities were taken (for the report).
    thresholds : Thresholds
    warn : bool
        Issue an :class:`~hopfield_id.errors.IdentifiabilityWarning` per problem.

    Raises
    ------
    DataError
        No samples, or non-finite sensitivities.
    SettingError
        ``window`` is not a finite positive number of seconds.
    """
    check_window(window)
    S = np.asarray(S, dtype=float)
    if S.ndim == 2:
        S = S[:, None, :]
    names = tuple(parameter_names)
    N, _, n = S.shape
    if N == 0:
        raise DataError("identifiability needs at least one sample")
    if n != len(names):
        raise DataError(f"S has {n} columns for {len(names)} parameter names")
    if not np.all(np.isfinite(S)):
        raise DataError("the sensitivities hold non-finite values")
    th = thresholds
    d = 0.5 * (np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float))
    R = _information(S, d)
    lam, rank, cond, weakest = _spectrum(R, names, th)
    diag = np.clip(np.diag(R), 0.0, None)
    strongest = float(diag.max())
    rel = np.sqrt(diag / strongest) if strongest > 0 else np.zeros(n)
    excitation = {p: float(r) for p, r in zip(names, rel, strict=True)}
    not_excited = tuple(p for p, r in excitation.items() if r < th.excitation_rtol)
    collinear = []
    for j in range(n):
        for k in range(j + 1, n):
            if names[j] in not_excited or names[k] in not_excited:
                continue
            c = R[j, k] / math.sqrt(R[j, j] * R[k, k])
            if abs(c) > th.collinearity:
                collinear.append((names[j], names[k], float(c)))
    W = round(window / sample_period) if window is not None else N // th.windows
    windows = []
    if W >= 2 * n and W < N:
        for a in range(0, N - W + 1, max(1, W // 2)):
            _, rw, cw, weak_w = _spectrum(_information(S[a:a + W], d), names, th)
            windows.append(WindowDiagnostics(t0 + a * sample_period,
                                             t0 + (a + W) * sample_period, rw, cw, weak_w[0]))
    out = Identifiability(
        parameter_names=names, samples=N, evaluated_at=evaluated_at, information=R,
        eigenvalues=lam, rank=rank, condition_number=cond, weakest=weakest,
        excitation=excitation, not_excited=not_excited, collinear=tuple(collinear),
        windows=tuple(windows), window_seconds=None if not windows else W * sample_period,
        thresholds=th)
    if warn:
        for problem in out.problems():
            warnings.warn(problem, IdentifiabilityWarning, stacklevel=2)
    return out


# -- the estimators -----------------------------------------------------------------------


def _fisher_std(S: np.ndarray, r: np.ndarray, d: np.ndarray, dof: int, th: Thresholds
                ) -> np.ndarray:
    """Standard deviations from :math:`(\\sum S^\\top \\Sigma^{-1} S)^{-1}`, inf along
    directions of numerically zero information."""
    n = S.shape[-1]
    var = _output_variances(r, dof)
    flat = (S * d / np.sqrt(var)[None, :, None]).reshape(-1, n)
    F = flat.T @ flat  # D I D, the information in box coordinates
    lam, vec = np.linalg.eigh(0.5 * (F + F.T))
    top = lam[-1] if lam.size and lam[-1] > 0 else 0.0
    good = lam > th.rank_rtol * top if top > 0 else np.zeros(n, bool)
    cov_s = (vec[:, good] / lam[good]) @ vec[:, good].T
    std = d * np.sqrt(np.clip(np.diag(cov_s), 0.0, None))
    lost = np.any(np.abs(vec[:, ~good]) > 1e-6, axis=1) if (~good).any() else np.zeros(n, bool)
    return np.where(lost, np.inf, std)


def _output_variances(r: np.ndarray, dof: int) -> np.ndarray:
    """Per-output noise variances from residuals ``r`` (N, m), the degrees of freedom
    :math:`Nm - n` spread evenly over the outputs (a zero variance is floored, so an
    exact fit gives a tiny, not an undefined, uncertainty)."""
    var = r.shape[1] * np.sum(r**2, axis=0) / max(dof, 1)
    return np.where(var > 0, var, np.finfo(float).tiny)


def _as_named(values: np.ndarray, names: Sequence[str]) -> dict[str, float | None]:
    return {p: _finite_or_none(float(v)) for p, v in zip(names, values, strict=True)}


def estimator_diagnostics(
    name: str,
    estimator: Estimator,
    run: EstimatorRun,
    S: np.ndarray,
    residuals: np.ndarray,
    *,
    parameter_names: Sequence[str],
    output_names: Sequence[str],
    lower: Any,
    upper: Any,
    sample_period: float,
    warmup: int = 0,
    record_residuals: tuple[np.ndarray, int] | None = None,
    thresholds: Thresholds = THRESHOLDS,
) -> EstimatorDiagnostics:
    """Uncertainty and saturation of one estimator (see the module docs).

    Parameters
    ----------
    name : str
    estimator : estimator
        What produced ``run`` (its class decides the source of the standard deviation).
    run : EstimatorRun
    S : ndarray (N, m, n)
        Sensitivities at the final estimate (the regressors of an affine model).
    residuals : ndarray (N, m)
        Prediction errors of the final estimate over the record (predicted - measured).
    parameter_names, output_names : sequence of str
    lower, upper : array_like (n,)
        The model's box (used when the estimator has none).
    sample_period : float
    warmup : int
        Leading samples of ``run`` to leave out of the saturation fractions.
    record_residuals : (ndarray (N, m), int), optional
        Residuals of the record's own least-squares fit and their degrees of freedom: the
        noise level of the Fisher route (default: ``residuals``, an upper bound when the
        estimate has not converged).
    thresholds : Thresholds
    """
    th = thresholds
    names = tuple(parameter_names)
    S = np.asarray(S, dtype=float)
    r = np.asarray(residuals, dtype=float)
    N, m, n = S.shape
    final = estimator.theta(run.final_state)
    dof = N * m - n
    sigma2 = float(np.sum(r**2) / max(dof, 1))
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    box = "model"
    if estimator.box is not None:
        lo, hi, box = estimator.box.lower, estimator.box.upper, "estimator"
    d_model = 0.5 * (np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float))
    r_rec, dof_rec = record_residuals if record_residuals is not None else (r, dof)
    fisher = _fisher_std(S, r_rec, d_model, dof_rec, th)
    noise_ratio: dict[str, float] = {}
    # The estimator declares what its covariance means (no list of classes here).
    meaning = type(estimator).covariance_meaning
    if meaning == "sigma2_P":
        std = np.sqrt(sigma2 * np.clip(np.diag(estimator.covariance(run.final_state)), 0, None))
        source = "sigma2_P"
    elif meaning == "sigma2_h_P":
        P = estimator.covariance(run.final_state)
        std = np.sqrt(sigma2 * sample_period * np.clip(np.diag(P), 0, None))
        source = "sigma2_h_P"
    elif meaning == "filter_covariance":
        std = np.sqrt(np.clip(np.diag(estimator.covariance(run.final_state)), 0, None))
        source = "filter_covariance"
        R2 = estimator.measurement_noise
        noise_var = np.full(m, float(R2)) if np.ndim(R2) == 0 else np.diag(np.atleast_2d(R2))
        per_output = _output_variances(r, dof)
        noise_ratio = {o: float(v / w) for o, v, w in zip(output_names, per_output, noise_var,
                                                          strict=True)}
    else:
        std = fisher
        source = "fisher_information"
    theta = run.theta[warmup:]
    margin = th.saturation_margin * (hi - lo)
    near = (theta <= lo + margin) | (theta >= hi - margin)
    frac = near.mean(axis=0) if theta.shape[0] else np.zeros(n)
    at_end = (final <= lo + margin) | (final >= hi - margin)
    return EstimatorDiagnostics(
        name=name,
        final={p: float(v) for p, v in zip(names, final, strict=True)},
        std=_as_named(std, names),
        std_source=source,
        fisher_std=_as_named(fisher, names),
        residual_rms={o: float(np.sqrt(np.mean(r[:, i] ** 2)))
                      for i, o in enumerate(output_names)},
        residual_dof=int(dof),
        noise_ratio=noise_ratio,
        saturation_fraction={p: float(f) for p, f in zip(names, frac, strict=True)},
        at_bound_final={p: bool(a) for p, a in zip(names, at_end, strict=True)},
        saturated={p: bool(f >= th.saturation_flag or a)
                   for p, f, a in zip(names, frac, at_end, strict=True)},
        box=box,
    )


def diagnose_regression(
    A: np.ndarray,
    y: np.ndarray,
    runs: Mapping[str, EstimatorRun],
    estimators: Mapping[str, Estimator],
    *,
    parameter_names: Sequence[str],
    lower: Any,
    upper: Any,
    sample_period: float,
    output_names: Sequence[str],
    t0: float = 0.0,
    warmup: int = 0,
    window: float | None = None,
    thresholds: Thresholds = THRESHOLDS,
    warn: bool = True,
) -> Diagnostics:
    """:func:`diagnose` for regression samples :math:`y_k = A_k\\theta` given as arrays.

    Parameters
    ----------
    A : ndarray (N, m, n) or (N, n)
    y : ndarray (N, m) or (N,)
    runs, estimators : mappings by the same names
    parameter_names : sequence of str
    lower, upper : array_like (n,)
        The box of the parameters.
    sample_period : float
    output_names : sequence of str
        One name per output (e.g. ``("force",)``).
    t0 : float
        Time of the first sample.
    warmup : int
        Leading samples carrying no information (left out).
    window : float, optional
        Sliding-window length in seconds.
    thresholds : Thresholds
    warn : bool
        Warn (:class:`~hopfield_id.errors.IdentifiabilityWarning`) about problems.
    """
    A = np.asarray(A, dtype=float)
    y = np.asarray(y, dtype=float)
    if A.ndim == 2:
        A = A[:, None, :]
    if y.ndim == 1:
        y = y[:, None]
    m = A.shape[1]
    onames = tuple(output_names)
    if len(onames) != m:
        raise DataError(f"{m} outputs need {m} output names; got {len(onames)}")
    A_used, y_used = A[warmup:], y[warmup:]
    N, m, n = A_used.shape
    # The record's noise level for the Fisher route: least squares on the whole record
    # (what an efficient estimator reaches), not an estimator that may not have converged.
    flat = A_used.reshape(-1, n)
    theta_ls, _, rank_ls, _ = np.linalg.lstsq(flat, y_used.reshape(-1), rcond=None)
    record_residuals = (A_used @ theta_ls - y_used, N * m - int(rank_ls))
    ident = identifiability(A_used, parameter_names, lower, upper,
                            sample_period=sample_period, t0=t0 + warmup * sample_period,
                            window=window, thresholds=thresholds, warn=warn)
    out = {}
    for name, run in runs.items():
        est = estimators[name]
        final = est.theta(run.final_state)
        residuals = A_used @ final - y_used
        out[name] = estimator_diagnostics(
            name, est, run, A_used, residuals, parameter_names=parameter_names,
            output_names=onames, lower=lower, upper=upper, sample_period=sample_period,
            warmup=warmup, record_residuals=record_residuals, thresholds=thresholds)
    return Diagnostics(ident, out)


def sensitivities(model: Any, signals: np.ndarray, theta: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian :math:`\\partial f/\\partial\\theta` of the regressed equations and the
    prediction error :math:`f(x, u, \\theta) - \\dot x` at ``theta``, for every sample.

    Returns
    -------
    S : ndarray (N, m, n)
    e : ndarray (N, m)
    """
    fns = model_functions(model)
    N = signals.shape[0]
    n = model.n_parameters
    m = len(model.regressed)
    Z = np.column_stack([signals, np.broadcast_to(np.asarray(theta, dtype=float), (N, n))])
    out = fns.jac(Z)
    return out[:, m:].reshape(N, m, n), out[:, :m]


def diagnose(
    record: Record,
    runs: Mapping[str, EstimatorRun],
    estimators: Mapping[str, Estimator],
    *,
    at: Any = None,
    at_name: str = "given point",
    window: float | None = None,
    thresholds: Thresholds = THRESHOLDS,
    warn: bool = True,
) -> Diagnostics:
    """Identifiability of ``record`` and the uncertainty of each run on it.

    For a model affine in its parameters the sensitivities are the record's regressors;
    otherwise the Jacobian of the regressed equations, at ``at`` for the record (default
    the model's nominal values) and at each estimator's final estimate for its
    uncertainty.

    Parameters
    ----------
    record : Record
    runs : mapping of str to EstimatorRun
        E.g. ``result.estimates`` of :func:`~hopfield_id.simulation.replay`.
    estimators : mapping of str to estimator
        The estimators of ``runs``, by the same names.
    at : array_like (n,), optional
        Where the record's identifiability of a non-affine model is evaluated.
    at_name : str
        What ``at`` is, for the report (e.g. ``"final estimate"``).
    window : float, optional
        Sliding-window length in seconds (default a tenth of the record).
    thresholds : Thresholds
    warn : bool
        Warn (:class:`~hopfield_id.errors.IdentifiabilityWarning`) about problems.

    Examples
    --------
    >>> from hopfield_id import get_model, simulate_plant, measure, replay, Multisine
    >>> from hopfield_id import RecursiveLeastSquares, PiecewiseConstant
    >>> model = get_model("manipulator")
    >>> plant = simulate_plant(model, theta=PiecewiseConstant((), ((-9.0, -0.5, 1.3),)),
    ...                        inputs={"u": Multisine((0.3, 0.7, 1.5), 3.0)},
    ...                        x0=[0.0, 0.0], t_end=10.0, sample_period=1e-3)
    >>> record = measure(plant, snr_db=30.0, seed=1)
    >>> rls = RecursiveLeastSquares(forgetting_factor=1.0, initial_covariance=1e4,
    ...                             covariance_bound=None, theta0=model.theta_nominal)
    >>> result = replay({"rls": rls}, record)
    >>> diag = diagnose(record, result.estimates, {"rls": rls})
    >>> diag.identifiability.rank, diag.estimators["rls"].std_source
    (3, 'sigma2_P')
    """
    model = record.model
    names = tuple(model.parameter_names)
    lower, upper = model.box.lower, model.box.upper
    w = record.warmup
    t0 = float(record.t[0]) if len(record) else 0.0
    onames = model_output_names(model)
    if record.regression is not None:
        return diagnose_regression(
            record.regression.A, record.regression.y, runs, estimators,
            parameter_names=names, lower=lower, upper=upper,
            sample_period=record.sample_period, output_names=onames, t0=t0, warmup=w,
            window=window, thresholds=thresholds, warn=warn)
    point = np.asarray(model.theta_nominal if at is None else at, dtype=float)
    Z = record.signals[w:]
    S0, _ = sensitivities(model, Z, point)
    where = "nominal values" if at is None else at_name
    ident = identifiability(
        S0, names, lower, upper, sample_period=record.sample_period,
        t0=t0 + w * record.sample_period, window=window,
        evaluated_at="Jacobian df/dtheta at the " + where + " (" + ", ".join(
            f"{p} = {v:.6g}" for p, v in zip(names, point, strict=True)) + ")",
        thresholds=thresholds, warn=warn)
    out = {}
    for name, run in runs.items():
        est = estimators[name]
        S, e = sensitivities(model, Z, est.theta(run.final_state))
        out[name] = estimator_diagnostics(
            name, est, run, S, e, parameter_names=names, output_names=onames,
            lower=lower, upper=upper, sample_period=record.sample_period, warmup=w,
            thresholds=thresholds)
    return Diagnostics(ident, out)
