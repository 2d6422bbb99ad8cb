r"""Identifiability and uncertainty of an estimation run: what the record can tell apart.

An estimate is only as good as the excitation behind it: a parameter the data never
excite keeps its start value and looks estimated. These diagnostics say, from the record
and the estimators' runs:

**Identifiability of the record.** With the sensitivities $S_k = \partial\hat
y_k/\partial\theta$ (the regressors $A_k$ of a model affine in $\theta$; the
Jacobian $\partial f/\partial\theta$ of the regressed equations at a stated point
otherwise) and the box map $\theta = c + D s$, $D = \operatorname{diag}(d)$
the half widths, the box-scaled information matrix is

$$
\bar R = D\,\Big(\frac1N\sum_k S_k^\top S_k\Big)\,D ,
$$

the Hessian of the mean squared prediction error in unit-box coordinates $s$ (what
the Hopfield network's gain acts on). Reported: its eigenvalues, its numerical rank
(eigenvalues above ``rank_rtol`` times the largest), its condition number
$\lambda_{max}/\lambda_{min}$, the weakest eigen-directions with the parameters that
dominate them, the same over sliding windows, the relative excitation of each parameter
$\sqrt{\bar R_{jj}/\max_i \bar R_{ii}}$, and the pairs of columns whose cosine
$|\bar R_{jk}|/\sqrt{\bar R_{jj}\bar R_{kk}}$ exceeds ``collinearity`` (scale free:
equal to the cosine of the unscaled columns). An
[`IdentifiabilityWarning`][hopfield_id.errors.IdentifiabilityWarning]
names each parameter that is not excited and each collinear pair.

**Uncertainty of each estimate** (its standard deviation). Which case applies is declared
by the estimator class (``covariance_meaning``):

* ``"least_squares"``: the final estimate is, at least approximately, a least-squares
  solution $\hat\theta = \arg\min\sum_k w_k\|y_k - A_k\theta\|^2$ over the samples
  its memory holds, with the weights $w_k$ the class states
  (``least_squares_weights``): all 1 for infinite memory, $\lambda^{N-1-k}$ for
  RLS and projected RLS, $e^{-\lambda h(N-1-k)}$ for continuous-time LS, the last
  $L$ samples for the sliding window, the memory since the last detected change for
  the recommended [`BoxLeastSquares`][hopfield_id.estimators.BoxLeastSquares]. Its covariance is the
  heteroskedasticity-and-autocorrelation-consistent sandwich of
  [`hac_covariance`][hopfield_id.studies.diagnostics.hac_covariance],

  $\displaystyle \frac{N_e}{N_e-n}\,B^{-1}\hat\Omega B^{-1}, \qquad B = \sum_k w_k A_k^\top A_k ,$

  $\hat\Omega$ the Newey-West long-run covariance of the scores
  $w_k A_k^\top e_k$ at the final estimate (Bartlett kernel, Andrews' AR(1) plug-in
  bandwidth), labelled ``hac_newey_west``. Unlike $\sigma^2 P$ (white noise of
  constant variance, a right model) it stays calibrated when the residual is coloured or
  the model slightly wrong: $\sigma^2 P$ is then overconfident by the square root of
  the ratio of the scores' long-run to short-run variance (4.4 for AR(1) noise with
  $\phi = 0.9$ on an offset).
* ``"filter_covariance"`` ([`KalmanFilter`][hopfield_id.estimators.KalmanFilter],
  [`ExtendedKalmanFilter`][hopfield_id.estimators.ExtendedKalmanFilter]): $P$ itself is the
  covariance under the filter's noise model, valid when ``measurement_noise`` is the true
  noise variance; the ratio of the residual variance to it is reported to check that.
* None (the Hopfield family, the gradient laws, NLMS, the filtered network): their
  estimate is no least-squares solution before it converges, and its scatter depends on
  the gain and the time since the last change; no standard deviation is reported
  (``std`` None, source ``not_available``).

For every estimator, ``fisher_std`` is the Cramér-Rao standard deviation of the record,
$(\sum_k S_k^\top \Sigma^{-1} S_k)^{-1}$ with $S_k$ at the final estimate and
$\Sigma$ the per-output noise variances (of the record's own least-squares fit for
an affine model, of the residuals at the final estimate otherwise): how well the record
determines the parameters with white noise, not how much this estimator's output
scatters. Parameters in a direction of numerically zero information get no finite value
(None) in either.

**Saturation** of each estimate: the fraction of samples within ``saturation_margin``
(1 %) of the box width from a bound, per parameter, against the estimator's own box if it
has one (the model's box otherwise), and whether the final estimate is there. A
parameter is *held at a bound*
([`BoxBoundWarning`][hopfield_id.studies.diagnostics.BoxBoundWarning], one
[`BoxWarning`][hopfield_id.errors.BoxWarning] each) only when the estimator has a box of its
own, its final estimate is within the margin of a bound, and the record's unconstrained
least-squares optimum over the same weighted samples,
$\hat\theta - B^{+}\sum_k w_k S_k^\top e_k$ (one Gauss-Newton step from the final
estimate for a model not affine in $\theta$), lies beyond that bound: the data then
ask for a value the box excludes. A transient at a bound, a final value inside, or an
estimator without a box never warn.

The thresholds are one [`Thresholds`][hopfield_id.studies.diagnostics.Thresholds] object, written
into every output.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..data.record import Record
from ..errors import BoxWarning, DataError, IdentifiabilityWarning, SettingError
from ..estimators import (
    AbstractEstimator,
    AbstractSignalEstimator,
    EstimatorRun,
)
from ..model.nonlinear import model_functions
from ..simulation.results import output_names as model_output_names

__all__ = [
    "THRESHOLDS",
    "BoxBoundWarning",
    "Diagnostics",
    "Direction",
    "EstimatorDiagnostics",
    "HACCovariance",
    "Identifiability",
    "Thresholds",
    "WindowDiagnostics",
    "check_window",
    "diagnose",
    "diagnose_regression",
    "estimator_diagnostics",
    "hac_covariance",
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
        $\\sqrt{\\bar R_{jj}/\\max_i\\bar R_{ii}}$ is below this (1e-3: its box-scaled
        regressor is a thousand times weaker than the strongest).
    collinearity : float
        Two columns are *collinear* when the cosine between them exceeds this in
        magnitude (0.999, an angle of 2.6 degrees).
    weak_component : float
        A parameter is named in a weak direction when its component (of a unit vector in
        box coordinates) is at least this in magnitude.
    saturation_margin : float
        "At a bound": within this fraction of the box width from it (1 %).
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
        Its information (mean squared prediction-error curvature per unit of $s$).
    components : dict of str to float
        The unit vector in box coordinates $s$, by parameter (sign fixed so that the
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
        The box-scaled information matrix $\\bar R$.
    eigenvalues : ndarray (n,)
        Ascending.
    rank : int
    condition_number : float
        $\\lambda_{max}/\\lambda_{min}$ (inf when singular).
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
class BoxBoundWarning:
    """A parameter whose final estimate is held at a bound of the estimator's own box while
    the record's unconstrained least-squares optimum lies beyond that bound.

    Attributes
    ----------
    estimator : str
    parameter : str
    bound : str
        ``"lower"`` or ``"upper"``.
    value : float
        The bound.
    final : float
        The final estimate (within the margin of the bound).
    unconstrained_optimum : float
        The record's unconstrained least-squares optimum of this parameter (over the
        samples the estimate uses).
    outside_by : float
        How far the optimum lies beyond the bound, in the parameter's units (> 0).
    outside_percent : float
        The same in % of the box width.
    """

    estimator: str
    parameter: str
    bound: str
    value: float
    final: float
    unconstrained_optimum: float
    outside_by: float
    outside_percent: float

    def message(self) -> str:
        """One sentence: which parameter, which bound, how far outside the optimum is."""
        side = "below" if self.bound == "lower" else "above"
        return (f"estimator {self.estimator!r}: {self.parameter} ends at its {self.bound} "
                f"bound {self.value:.6g} of the box; the record's unconstrained least-squares "
                f"optimum {self.unconstrained_optimum:.6g} lies {self.outside_by:.3g} "
                f"{side} it ({self.outside_percent:.3g} % of the box width): the estimate "
                "is the bound, not a value the data determined (check the box and the "
                "units of the data)")

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return asdict(self)


@dataclass(frozen=True)
class EstimatorDiagnostics:
    """Uncertainty and saturation of one estimator's result (see the module docs).

    Attributes
    ----------
    name : str
    final : dict of str to float
        The estimate after the last sample.
    std : dict of str to float or None
        Standard deviation of each parameter; None when the record does not determine
        it, or for every parameter when ``std_source`` is ``"not_available"``.
    std_source : str
        ``"hac_newey_west"`` (least-squares estimators: the sandwich covariance of
        [`hac_covariance`][hopfield_id.studies.diagnostics.hac_covariance]), ``"filter_covariance"``
        (KF, EKF) or
        ``"not_available"`` (estimators whose estimate is no least-squares solution).
    fisher_std : dict of str to float or None
        The Cramér-Rao standard deviations of the record (its Fisher information with
        white noise), for every estimator: what the record could determine, not the
        scatter of this estimator's output.
    residual_rms : dict of str to float
        RMS of the residuals at the final estimate, per output (predicted - measured).
    residual_dof : int
        $Nm - n$.
    noise_ratio : dict of str to float
        Filters only: residual variance over ``measurement_noise``, per output (near 1
        when the filter's noise model is right).
    hac_bandwidth : float or None
        Least-squares estimators: the Bartlett bandwidth of the long-run covariance, in
        samples (1: white scores).
    effective_samples : float or None
        Least-squares estimators: $(\\sum w_k)^2/\\sum w_k^2$ of their weights.
    saturation_fraction : dict of str to float
        Share of the samples within the margin of a bound.
    at_bound_final : dict of str to bool
        The final estimate within the margin of a bound.
    box_warnings : tuple of BoxBoundWarning
        Parameters held at a bound of the estimator's own box with the unconstrained
        optimum beyond it (never for an estimator without a box).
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
    hac_bandwidth: float | None = None
    effective_samples: float | None = None
    saturation_fraction: dict[str, float] = field(default_factory=dict)
    at_bound_final: dict[str, bool] = field(default_factory=dict)
    box_warnings: tuple[BoxBoundWarning, ...] = ()
    box: str = "model"

    @property
    def box_warned(self) -> tuple[str, ...]:
        """The parameters with a box warning."""
        return tuple(w.parameter for w in self.box_warnings)

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        out = asdict(self)
        out["box_warnings"] = [w.to_dict() for w in self.box_warnings]
        out["std_note"] = STD_SOURCES[self.std_source]
        return out


#: What each source of a standard deviation means (written next to the numbers).
STD_SOURCES = {
    "hac_newey_west": "sandwich covariance B^-1 S B^-1 of the least-squares estimate over "
                      "the estimator's memory, S the Newey-West (Bartlett, Andrews AR(1) "
                      "bandwidth) long-run covariance of the scores A_k^T e_k: valid for "
                      "coloured and heteroskedastic residuals",
    "filter_covariance": "sqrt(diag P): the filter's covariance, valid if measurement_noise "
                         "is the true noise variance (see noise_ratio)",
    "not_available": "none: this estimator's output is not a least-squares solution before "
                     "it converges, so no covariance describes it (fisher_std: what the "
                     "record could determine)",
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
        Sensitivities $\\partial\\hat y_k/\\partial\\theta$ (the regressors of an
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
        Issue an [`IdentifiabilityWarning`][hopfield_id.errors.IdentifiabilityWarning] per problem.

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


@dataclass(frozen=True)
class HACCovariance:
    """A heteroskedasticity-and-autocorrelation-consistent covariance
    ([`hac_covariance`][hopfield_id.studies.diagnostics.hac_covariance]).

    Attributes
    ----------
    covariance : ndarray (n, n)
        $\\frac{N_e}{N_e-n} B^{+} \\hat\\Omega B^{+}$ (zero rows and columns for
        the parameters the samples do not determine).
    std : ndarray (n,)
        Standard deviations, inf for a parameter the samples do not determine.
    bandwidth : float
        The Andrews AR(1) plug-in bandwidth $\\hat S_N$ in samples (before rounding).
    lags : int
        $L = \\max(1, \\operatorname{round}\\hat S_N)$: the Bartlett weights
        $1 - j/L$ of the lags $j < L$.
    effective_samples : float
        $N_e = (\\sum_k w_k)^2/\\sum_k w_k^2$.
    """

    covariance: np.ndarray
    std: np.ndarray
    bandwidth: float
    lags: int
    effective_samples: float


#: Andrews (1991), eq. (6.2): the Bartlett kernel's optimal bandwidth constant.
_ANDREWS_BARTLETT = 1.1447
#: Largest AR(1) coefficient the bandwidth rule takes from the scores: keeps the plug-in
#: finite for a unit-root score (the bandwidth is capped at the record length anyway).
_RHO_MAX = 0.999


def _andrews_bandwidth(G: np.ndarray, samples: float) -> float:
    """Andrews' (1991) AR(1) plug-in bandwidth of the Bartlett kernel for the scores ``G``.

    Each component $a$ of the scores is fitted an AR(1), $\\hat\\rho_a =
    \\sum_k g_{k,a}g_{k-1,a}/\\sum_k g_{k-1,a}^2$, and weighted by the inverse of its
    long-run variance (so the rule is free of the parameters' units):
    $\\hat\\alpha = \\operatorname{mean}_a 4\\hat\\rho_a^2/(1-\\hat\\rho_a^2)^2$,
    $\\hat S_N = 1.1447\\,(\\hat\\alpha N)^{1/3}$.
    """
    if G.shape[0] < 3:
        return 1.0
    x0, x1 = G[:-1], G[1:]
    den = np.sum(x0 * x0, axis=0)
    ok = den > 0
    if not ok.any():
        return 1.0
    rho = np.clip(np.sum(x0 * x1, axis=0)[ok] / den[ok], -_RHO_MAX, _RHO_MAX)
    alpha = float(np.mean(4.0 * rho**2 / (1.0 - rho**2) ** 2))
    return float(_ANDREWS_BARTLETT * (alpha * samples) ** (1.0 / 3.0))


def _bartlett_long_run(G: np.ndarray, L: int) -> np.ndarray:
    """$\\hat\\Omega = \\sum_{|j|<L} (1 - |j|/L)\\,\\Gamma_j$,
    $\\Gamma_j = \\sum_k g_k g_{k+j}^\\top$, in $O(N n^2)$ whatever ``L``.

    The Bartlett weights are the overlap of two windows of length $L$: with the
    scores padded by $L-1$ zeros on both sides and the window sums
    $b_t = \\sum_{i=0}^{L-1} g_{t+i}$, each pair of samples $j$ apart lies in
    $L - |j|$ windows, so $\\hat\\Omega = \\frac1L\\sum_t b_t b_t^\\top$
    exactly (the window sums by one cumulative sum).
    """
    n = G.shape[1]
    if L <= 1:
        return G.T @ G
    pad = np.zeros((L - 1, n))
    c = np.concatenate([np.zeros((1, n)), np.cumsum(np.concatenate([pad, G, pad]), axis=0)])
    blocks = c[L:] - c[:-L]
    return blocks.T @ blocks / L


def hac_covariance(S: np.ndarray, e: np.ndarray, weights: Any = None, *,
                   rank_rtol: float = THRESHOLDS.rank_rtol) -> HACCovariance:
    r"""Heteroskedasticity-and-autocorrelation-consistent covariance of a least-squares
    estimate, from its own regression samples.

    For the (weighted) least-squares estimate $\hat\theta = \arg\min \sum_k w_k
    \|y_k - S_k\theta\|^2$ with residuals $e_k$ at $\hat\theta$ (either sign),

    $$
    \widehat{\mathrm{Cov}}\,\hat\theta = \frac{N_e}{N_e - n}\, B^{-1}\hat\Omega B^{-1},
    \qquad B = \sum_k w_k S_k^\top S_k ,
    $$

    with $\hat\Omega$ the Newey-West (1987) long-run covariance of the scores
    $g_k = w_k S_k^\top e_k$ (all outputs of a sample in one score):
    $\hat\Omega = \sum_{|j|<L} (1 - |j|/L)\,\sum_k g_k g_{k+j}^\top$, the Bartlett
    kernel with Andrews' (1991) AR(1) plug-in bandwidth $\hat S_N = 1.1447
    (\hat\alpha N_e)^{1/3}$ ($L$ its rounded value, at most the number of samples),
    and $N_e = (\sum w_k)^2/\sum w_k^2$ the effective number of samples
    ($N$ for equal weights). For white residuals of constant variance
    $\hat\Omega \to \sigma^2 B$ and the sandwich is the textbook
    $\sigma^2 B^{-1}$; for coloured or heteroskedastic residuals, or a slightly
    wrong model (the estimate then converges to the population least-squares
    projection), it stays consistent where $\sigma^2 B^{-1}$ is overconfident by
    the ratio of the scores' long-run to short-run variance.

    Cost $O(N n^2)$ ($O(Nmn)$ for the scores), whatever the bandwidth (see
    `_bartlett_long_run`); no $N \times N$ matrix.

    Parameters
    ----------
    S : ndarray (N, m, n) or (N, n)
        Regressors (sensitivities) of the samples.
    e : ndarray (N, m) or (N,)
        Residuals at the estimate.
    weights : array_like (N,), optional
        The least-squares weights $w_k \ge 0$ (default all 1). Leading samples of
        negligible weight (below 1e-12 of the largest) are left out.
    rank_rtol : float
        Directions of $B$ (scaled to unit diagonal) with an eigenvalue below this
        times the largest count as not determined: their parameters get an infinite
        standard deviation.

    Returns
    -------
    HACCovariance

    Raises
    ------
    DataError
        Shapes that do not match, negative or non-finite weights.

    References
    ----------
    W. K. Newey, K. D. West, "A simple, positive semi-definite, heteroskedasticity and
    autocorrelation consistent covariance matrix", Econometrica 55 (1987) 703-708.
    D. W. K. Andrews, "Heteroskedasticity and autocorrelation consistent covariance matrix
    estimation", Econometrica 59 (1991) 817-858.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> A = np.column_stack([rng.normal(size=5000), np.ones(5000)])
    >>> y = A @ [2.0, 0.5] + 0.1 * rng.normal(size=5000)
    >>> theta = np.linalg.lstsq(A, y, rcond=None)[0]
    >>> hac = hac_covariance(A, A @ theta - y)
    >>> np.round(hac.std / (0.1 / np.sqrt(5000)), 1)  # white noise: sigma/sqrt(N)
    array([1., 1.])
    """
    S = np.asarray(S, dtype=float)
    e = np.asarray(e, dtype=float)
    if S.ndim == 2:
        S = S[:, None, :]
    if e.ndim == 1:
        e = e[:, None]
    N, m, n = S.shape
    if e.shape != (N, m):
        raise DataError(f"residuals of shape {e.shape} for regressors of shape {S.shape}")
    w = np.ones(N) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (N,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise DataError(f"weights must be {N} finite values >= 0")
    top = float(w.max()) if N else 0.0
    if top <= 0:
        return HACCovariance(np.zeros((n, n)), np.full(n, np.inf), 1.0, 1, 0.0)
    first = int(np.argmax(w > 1e-12 * top))
    S, e, w = S[first:], e[first:], w[first:]
    n_eff = float(w.sum() ** 2 / np.sum(w**2))
    G = w[:, None] * np.einsum("kmi,km->ki", S, e)
    root = (S * np.sqrt(w)[:, None, None]).reshape(-1, n)
    B = root.T @ root
    bandwidth = _andrews_bandwidth(G, n_eff)
    L = int(min(S.shape[0], max(1, round(bandwidth))))
    omega = _bartlett_long_run(G, L)
    # Unit-diagonal scaling: the rank test and the inverse do not depend on the units.
    diag = np.diag(B)
    d = np.where(diag > 0, 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0)), 1.0)
    lam, vec = np.linalg.eigh(d[:, None] * B * d[None, :])
    big = lam[-1] if lam.size and lam[-1] > 0 else 0.0
    good = lam > rank_rtol * big if big > 0 else np.zeros(n, bool)
    inv = (vec[:, good] / lam[good]) @ vec[:, good].T
    dof = n_eff / (n_eff - n) if n_eff > n else np.inf
    cov_s = dof * inv @ (d[:, None] * omega * d[None, :]) @ inv
    cov = d[:, None] * cov_s * d[None, :]
    lost = np.any(np.abs(vec[:, ~good]) > 1e-6, axis=1) if (~good).any() else np.zeros(n, bool)
    std = np.where(lost, np.inf, np.sqrt(np.clip(np.diag(cov), 0.0, None)))
    cov[lost, :] = 0.0
    cov[:, lost] = 0.0
    return HACCovariance(covariance=cov, std=std, bandwidth=bandwidth, lags=L,
                         effective_samples=n_eff)


def _fisher_std(S: np.ndarray, r: np.ndarray, d: np.ndarray, dof: int, th: Thresholds
                ) -> np.ndarray:
    """Standard deviations from $(\\sum S^\\top \\Sigma^{-1} S)^{-1}$, inf along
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
    $Nm - n$ spread evenly over the outputs (a zero variance is floored, so an
    exact fit gives a tiny, not an undefined, uncertainty)."""
    var = r.shape[1] * np.sum(r**2, axis=0) / max(dof, 1)
    return np.where(var > 0, var, np.finfo(float).tiny)


def _as_named(values: np.ndarray, names: Sequence[str]) -> dict[str, float | None]:
    return {p: _finite_or_none(float(v)) for p, v in zip(names, values, strict=True)}


def _unconstrained_optimum(S: np.ndarray, r: np.ndarray, w: np.ndarray, final: np.ndarray,
                           th: Thresholds) -> np.ndarray:
    """$\\hat\\theta - B^{+}\\sum_k w_k S_k^\\top e_k$: the minimiser of
    $\\sum_k w_k\\|e_k\\|^2$ without the box (exact for an affine model, one
    Gauss-Newton step from the final estimate otherwise); NaN in directions the samples
    do not determine."""
    n = S.shape[-1]
    root = (S * np.sqrt(w)[:, None, None]).reshape(-1, n)
    B = root.T @ root
    g = np.einsum("k,kmi,km->i", w, S, r)
    diag = np.diag(B)
    d = np.where(diag > 0, 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0)), 1.0)
    lam, vec = np.linalg.eigh(d[:, None] * B * d[None, :])
    big = lam[-1] if lam.size and lam[-1] > 0 else 0.0
    good = lam > th.rank_rtol * big if big > 0 else np.zeros(n, bool)
    step = d * ((vec[:, good] / lam[good]) @ (vec[:, good].T @ (d * g)))
    lost = np.any(np.abs(vec[:, ~good]) > 1e-6, axis=1) if (~good).any() else np.zeros(n, bool)
    return np.where(lost, np.nan, final - step)


def _box_warnings(name: str, names: Sequence[str], final: np.ndarray, optimum: np.ndarray,
                  lo: np.ndarray, hi: np.ndarray, margin: np.ndarray
                  ) -> tuple[BoxBoundWarning, ...]:
    """The parameters whose final estimate is within ``margin`` of a bound with the
    unconstrained optimum beyond that bound."""
    out = []
    width = hi - lo
    for j, p in enumerate(names):
        if not math.isfinite(optimum[j]):
            continue
        if final[j] <= lo[j] + margin[j] and optimum[j] < lo[j]:
            bound, value, by = "lower", lo[j], lo[j] - optimum[j]
        elif final[j] >= hi[j] - margin[j] and optimum[j] > hi[j]:
            bound, value, by = "upper", hi[j], optimum[j] - hi[j]
        else:
            continue
        out.append(BoxBoundWarning(
            estimator=name, parameter=p, bound=bound, value=float(value),
            final=float(final[j]), unconstrained_optimum=float(optimum[j]),
            outside_by=float(by), outside_percent=float(100.0 * by / width[j])))
    return tuple(out)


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
        What produced ``run`` (its class declares the source of the standard deviation,
        ``covariance_meaning``, and the weights of its least-squares problem).
    run : EstimatorRun
    S : ndarray (N, m, n)
        Sensitivities at the final estimate (the regressors of an affine model), the
        samples after the record's warm-up.
    residuals : ndarray (N, m)
        Prediction errors of the final estimate over the same samples (predicted -
        measured).
    parameter_names, output_names : sequence of str
    lower, upper : array_like (n,)
        The model's box (used when the estimator has none).
    sample_period : float
    warmup : int
        Leading samples of ``run`` to leave out of the saturation fractions.
    record_residuals : (ndarray (N, m), int), optional
        Residuals of the record's own least-squares fit and their degrees of freedom: the
        noise level of the Fisher standard deviations (default: ``residuals``, an upper
        bound when the estimate has not converged).
    thresholds : Thresholds
    """
    th = thresholds
    names = tuple(parameter_names)
    S = np.asarray(S, dtype=float)
    r = np.asarray(residuals, dtype=float)
    N, m, n = S.shape
    final = estimator.theta(run.final_state)
    dof = N * m - n
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    box = "model"
    if estimator.box is not None:
        lo, hi, box = estimator.box.lower, estimator.box.upper, "estimator"
    d_model = 0.5 * (np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float))
    r_rec, dof_rec = record_residuals if record_residuals is not None else (r, dof)
    fisher = _fisher_std(S, r_rec, d_model, dof_rec, th)
    noise_ratio: dict[str, float] = {}
    bandwidth: float | None = None
    n_eff: float | None = None
    # The estimator declares what its covariance means (no list of classes here).
    meaning = type(estimator).covariance_meaning
    weights = np.ones(N)
    if meaning == "least_squares":
        weights = np.asarray(estimator.least_squares_weights(run.final_state, N,
                                                             sample_period), dtype=float)
        hac = hac_covariance(S, r, weights, rank_rtol=th.rank_rtol)
        std = hac.std
        source = "hac_newey_west"
        bandwidth, n_eff = hac.bandwidth, hac.effective_samples
    elif meaning == "filter_covariance":
        std = np.sqrt(np.clip(np.diag(estimator.covariance(run.final_state)), 0, None))
        source = "filter_covariance"
        R2 = estimator.measurement_noise
        noise_var = np.full(m, float(R2)) if np.ndim(R2) == 0 else np.diag(np.atleast_2d(R2))
        per_output = _output_variances(r, dof)
        noise_ratio = {o: float(v / w) for o, v, w in zip(output_names, per_output, noise_var,
                                                          strict=True)}
    else:
        std = np.full(n, np.nan)
        source = "not_available"
    theta = run.theta[warmup:]
    margin = th.saturation_margin * (hi - lo)
    near = (theta <= lo + margin) | (theta >= hi - margin)
    frac = near.mean(axis=0) if theta.shape[0] else np.zeros(n)
    at_end = (final <= lo + margin) | (final >= hi - margin)
    warned: tuple[BoxBoundWarning, ...] = ()
    if box == "estimator" and at_end.any() and N:
        optimum = _unconstrained_optimum(S, r, weights, final, th)
        warned = _box_warnings(name, names, final, optimum, lo, hi, margin)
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
        hac_bandwidth=bandwidth,
        effective_samples=n_eff,
        saturation_fraction={p: float(f) for p, f in zip(names, frac, strict=True)},
        at_bound_final={p: bool(a) for p, a in zip(names, at_end, strict=True)},
        box_warnings=warned,
        box=box,
    )


def _warn_boxes(estimators: Mapping[str, EstimatorDiagnostics]) -> None:
    """One [`BoxWarning`][hopfield_id.errors.BoxWarning] per parameter held at a bound."""
    for e in estimators.values():
        for w in e.box_warnings:
            warnings.warn(w.message(), BoxWarning, stacklevel=3)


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
    """[`diagnose`][hopfield_id.studies.diagnostics.diagnose] for regression samples $y_k =
    A_k\\theta$ given as arrays.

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
        Warn ([`IdentifiabilityWarning`][hopfield_id.errors.IdentifiabilityWarning]) about problems
        of the
        record, and ([`BoxWarning`][hopfield_id.errors.BoxWarning]) once per parameter an
        estimator holds at a bound of its box that the record's unconstrained optimum
        lies beyond.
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
    if warn:
        _warn_boxes(out)
    return Diagnostics(ident, out)


def sensitivities(model: Any, signals: np.ndarray, theta: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian $\\partial f/\\partial\\theta$ of the regressed equations and the
    prediction error $f(x, u, \\theta) - \\dot x$ at ``theta``, for every sample.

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
        E.g. ``result.estimates`` of [`replay`][hopfield_id.simulation.replay].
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
        Warn ([`IdentifiabilityWarning`][hopfield_id.errors.IdentifiabilityWarning]) about problems
        of the
        record, and ([`BoxWarning`][hopfield_id.errors.BoxWarning]) once per parameter held at
        a bound (see [`BoxBoundWarning`][hopfield_id.studies.diagnostics.BoxBoundWarning]).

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
    (3, 'hac_newey_west')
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
    if warn:
        _warn_boxes(out)
    return Diagnostics(ident, out)
