"""Online estimation of the EMPS parameters, with the evidence behind the result.

Regression (Janot, Gautier and Brunot, 2019):
$g_\\tau v_{ir} = M\\ddot q + F_v\\dot q + F_c\\operatorname{sign}(\\dot q) + \\text{offset}$,
i.e. $y_k = A_k\\theta$ with $A_k = [\\ddot q, \\dot q, \\operatorname{sign}\\dot q, 1]$
and $y_k$ the force. $\\dot q, \\ddot q$ come from the published recipe
(zero-phase 4th-order Butterworth at 100 Hz on ``qm`` and central differences, via
`hopfield_id.studies.emps_idim.emps_regression` with ``decimate=1``,
the inverse-dynamics output equation of the built-in ``emps`` model), i.e. the estimators
are fed the 1 kHz samples one at a time, with ``edges`` samples dropped at both ends.

Choices (documented in ``docs/emps.md``; none uses the published values):

* Box: the bounds of the built-in ``emps`` model (M 50-150, Fv 50-400, Fc 0-50, offset -20..20).
* Start: the centre of the box (uninformative), for every estimator.
* Hopfield $\\beta$: near the centre the network is a gradient law of gain
  $D^2/\\beta$, whose slowest mode has rate $\\lambda_{min}(D\\hat R D)/\\beta$,
  $\\hat R = \\tfrac1N\\sum A_k^\\top A_k$ (regressors only, not the force). We take
  $\\beta = \\lambda_{min} T / 5$ so that the slowest mode settles (five time constants)
  within the record of length $T$.
* RLS: no forgetting (the parameters are constant), $P_0 = 10^4 I$.
* Recommended ([`BoxLeastSquares`][hopfield_id.estimators.BoxLeastSquares]): the same box
  and start, the record's sample period, its default memory (none: least squares since
  the last detected change); nothing else to choose.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..data.emps import EMPS_PARAMETERS, EMPS_PUBLISHED, load_emps
from ..estimators import BoxLeastSquares, Hopfield, RecursiveLeastSquares
from ..progress import tracking
from .diagnostics import diagnose_regression
from .emps_idim import emps_regression, emps_validation_error
from .validation import fit_metrics

__all__ = ["BETA_SWEEP", "BOX_LOWER", "BOX_UPPER", "EDGES", "EMPS_PARAMETERS",
           "IDENTIFIABILITY_WINDOW_S", "TARGETS", "estimators", "excitation", "run_emps"]

BOX_LOWER = np.array([50.0, 50.0, 0.0, -20.0])
BOX_UPPER = np.array([150.0, 400.0, 50.0, 20.0])
EDGES = (49, 49)
SETTLING_TIME_CONSTANTS = 5.0
RLS_INITIAL_COVARIANCE = 1e4
TARGETS = {"M": ("relative", 0.02), "Fv": ("relative", 0.02), "Fc": ("relative", 0.05),
           "offset": ("absolute", 0.5)}
#: Sliding windows of the identifiability diagnostics: the 5 s of the windowed least squares.
IDENTIFIABILITY_WINDOW_S = 5.0
#: The beta values of the diagnostics' sweep (each from three starts).
BETA_SWEEP = (10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0)
_STARTS = 3
#: How many estimators ``estimators`` builds (progress steps).
_ESTIMATORS = 3


def excitation(A: np.ndarray) -> dict[str, Any]:
    """Eigenvalues of $D\\hat R D$ (the Hopfield gain directions) and cond(A)."""
    D = np.diag((BOX_UPPER - BOX_LOWER) / 2)
    R = A.T @ A / A.shape[0]
    ev = np.linalg.eigvalsh(D @ R @ D)
    return {"eigenvalues_DRD": ev.tolist(), "eigenvalue_spread": float(ev[-1] / ev[0]),
            "condition_number_A": float(np.linalg.cond(A))}


def estimators(A: np.ndarray, duration: float, sample_period: float) -> dict[str, Any]:
    """The three online estimators, with the settings described in the module docstring."""
    ev = excitation(A)["eigenvalues_DRD"]
    beta = ev[0] * duration / SETTLING_TIME_CONSTANTS
    theta0 = (BOX_LOWER + BOX_UPPER) / 2
    return {
        "recommended": BoxLeastSquares(lower=BOX_LOWER, upper=BOX_UPPER, theta0=theta0,
                                       sample_period=sample_period),
        "hopfield": Hopfield(beta=beta, lower=BOX_LOWER, upper=BOX_UPPER, theta0=theta0),
        "rls": RecursiveLeastSquares(forgetting_factor=1.0,
                                     initial_covariance=RLS_INITIAL_COVARIANCE,
                                     covariance_bound=None, theta0=theta0),
    }


def _as_dict(theta: np.ndarray) -> dict[str, float]:
    return {p: float(v) for p, v in zip(EMPS_PARAMETERS, theta, strict=True)}


def _meets(final: dict[str, float]) -> dict[str, bool]:
    out = {}
    for p, (kind, tol) in TARGETS.items():
        diff = final[p] - EMPS_PUBLISHED[p]
        out[p] = bool(abs(diff / EMPS_PUBLISHED[p]) <= tol if kind == "relative"
                      else abs(diff) <= tol)
    return out


def run_emps(*, diagnostics: bool = True, progress: Any = None) -> dict[str, Any]:
    """Run the estimators over DATA_EMPS; validate on DATA_EMPS_PULSES.

    Parameters
    ----------
    diagnostics : bool
        Also compute the evidence of ``summary["diagnostics"]`` (windowed least squares,
        the beta sweep). The identifiability and uncertainty diagnostics
        ([`hopfield_id.studies.diagnostics`][], ``summary["identifiability"]``) are
        always computed.
    progress : bool, text stream or Progress, optional
        Report progress ([`hopfield_id.progress.tracking`][]).

    Returns
    -------
    dict
        ``time``, ``A``, ``y``, ``runs`` (EstimatorRun by name), ``estimators``,
        ``identifiability`` (a [`Diagnostics`][hopfield_id.studies.diagnostics.Diagnostics]) and
        ``summary`` (the JSON content).
    """
    # regression, one replay per estimator, validation, identifiability (+ diagnostics)
    steps = 3 + _ESTIMATORS + (len(BETA_SWEEP) * _STARTS + 1 if diagnostics else 0)
    with tracking(progress, steps, "example emps") as bar:
        return _run_emps(diagnostics, bar)


def _run_emps(diagnostics: bool, bar: Any) -> dict[str, Any]:
    bar.set_note("loading DATA_EMPS, DATA_EMPS_PULSES")
    rec = load_emps("DATA_EMPS")
    pulses = load_emps("DATA_EMPS_PULSES")
    A, y = emps_regression(rec, decimate=1, edges=EDGES)
    ts = rec.sample_period
    time = rec.time[EDGES[0]: rec.n_samples - EDGES[1]]
    duration = float(A.shape[0] * ts)
    ests = estimators(A, duration, ts)
    assert len(ests) == _ESTIMATORS
    bar.update(1, "regression built")
    runs = {}
    for name, est in ests.items():
        runs[name] = est.run(A, y, ts).with_names(EMPS_PARAMETERS, ("force",))
        bar.update(1, f"{name} replayed")
    reference = {p: EMPS_PUBLISHED[p] for p in EMPS_PARAMETERS}
    summary: dict[str, Any] = {"estimators": {}, "reference": reference, "validation": {}}
    # The validation regression of emps_validation_error (the published recipe).
    Xv, yv = emps_regression(pulses)
    for name, run in runs.items():
        # final estimate = after the last sample: one more step from the last state
        final = _as_dict(ests[name].theta(run.final_state))
        rel = {p: (final[p] - reference[p]) / reference[p] for p in EMPS_PARAMETERS}
        summary["estimators"][name] = {
            "final": final,
            "relative_difference": rel,
            "meets_target": _meets(final),
            "hyperparameters": ests[name].hyperparameters(),
        }
        summary["validation"][name] = {
            "force_relative_error": emps_validation_error(
                pulses, [final[p] for p in EMPS_PARAMETERS]),
            **_fit(Xv, yv, [final[p] for p in EMPS_PARAMETERS]),
        }
    summary["validation"]["published_idim_ls"] = {
        "force_relative_error": emps_validation_error(pulses, reference),
        **_fit(Xv, yv, [reference[p] for p in EMPS_PARAMETERS])}
    bar.update(1, "validated on DATA_EMPS_PULSES")
    batch, *_ = np.linalg.lstsq(A, y, rcond=None)
    summary["batch_ls_same_samples"] = _as_dict(batch)
    summary["samples"] = int(A.shape[0])
    summary["sample_period"] = ts
    summary["targets"] = {p: {"kind": k, "tolerance": tol} for p, (k, tol) in TARGETS.items()}
    ident = diagnose_regression(
        A, y, runs, ests, parameter_names=EMPS_PARAMETERS, lower=BOX_LOWER, upper=BOX_UPPER,
        sample_period=ts, output_names=("force",), t0=float(time[0]),
        window=IDENTIFIABILITY_WINDOW_S)
    summary["identifiability"] = ident.to_dict()
    bar.update(1, "identifiability and uncertainty")
    if diagnostics:
        summary["diagnostics"] = _diagnostics(A, y, ts, duration, bar)
    return {"time": time, "A": A, "y": y, "runs": runs, "estimators": ests,
            "identifiability": ident, "summary": summary}


def _fit(X: np.ndarray, y: np.ndarray, theta: list[float]) -> dict[str, float | None]:
    """MATLAB ``compare``'s fit and the NRMSE of the force predicted by ``theta``."""
    m = fit_metrics(y, X @ np.asarray(theta), ("force",))["force"]
    return {"force_fit_percent": m["fit_percent"], "force_nrmse": m["nrmse"]}


def _diagnostics(A: np.ndarray, y: np.ndarray, ts: float, duration: float,
                 bar: Any) -> dict[str, Any]:
    """Evidence for what limits a constant-gain estimator on this record."""
    out: dict[str, Any] = {"excitation": excitation(A)}
    # 1. Least squares on consecutive 5 s windows: how much the "local truth" moves.
    win = round(5.0 / ts)
    windows = []
    for start in range(0, A.shape[0] - win + 1, win):
        th, *_ = np.linalg.lstsq(A[start:start + win], y[start:start + win], rcond=None)
        windows.append({"t_start": start * ts, "t_end": (start + win) * ts, **_as_dict(th),
                        "condition_number": float(np.linalg.cond(A[start:start + win]))})
    out["windowed_ls_5s"] = windows
    bar.update(1, "windowed least squares")
    # 2. Hopfield beta sweep from two starts: the speed/averaging trade-off.
    ev = out["excitation"]["eigenvalues_DRD"]
    half = (BOX_UPPER - BOX_LOWER) / 2
    D = np.diag(half)
    _, vecs = np.linalg.eigh(D @ (A.T @ A / A.shape[0]) @ D)
    slow = vecs[:, 0] * np.sign(vecs[1, 0])  # slowest direction, Fv component positive
    out["excitation"]["slowest_direction_unit_coordinates"] = slow.tolist()
    centre = (BOX_LOWER + BOX_UPPER) / 2
    starts = (("box_centre", centre),
              ("model_file_nominal", np.array([90.0, 200.0, 20.0, 0.0])),
              # a quarter of the box along the least excited direction
              ("centre_plus_slow_direction", centre + 0.25 * half * slow))
    sweep = []
    assert len(starts) == _STARTS
    for beta in BETA_SWEEP:
        for start_name, th0 in starts:
            h = Hopfield(beta=beta, lower=BOX_LOWER, upper=BOX_UPPER, theta0=th0)
            run = h.run(A, y, ts)
            last = run.theta[-round(5.0 / ts):]
            final = _as_dict(h.theta(run.final_state))
            sweep.append({
                "beta": beta, "start": start_name,
                "slowest_time_constant_s": beta / ev[0], "fastest_time_constant_s": beta / ev[-1],
                "final": final,
                "relative_difference": {p: (final[p] - EMPS_PUBLISHED[p]) / EMPS_PUBLISHED[p]
                                        for p in EMPS_PARAMETERS},
                "std_last_5s": _as_dict(last.std(axis=0)),
            })
            bar.update(1, f"beta sweep: beta = {beta:g}, start {start_name}")
    out["hopfield_beta_sweep"] = sweep
    out["record_duration_s"] = duration
    return out
