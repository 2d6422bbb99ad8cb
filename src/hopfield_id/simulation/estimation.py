"""Replay a measured record through estimators: the last stage of the pipeline.

``simulate_plant -> measure -> replay``: every estimator sees the same
[`Record`][hopfield_id.data.Record] (noise included) with a zero-order hold. The
estimator's class-level ``family`` decides what it is fed: regression samples
$(A_k, y_k)$ or the measured signals. [`cosimulate`][hopfield_id.simulation.cosimulate] chains the
three stages
for an open-loop experiment.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..data.record import Record
from ..errors import SettingError
from ..estimators.base import AbstractEstimator, AbstractSignalEstimator, EstimatorRun
from ..model.graybox import GrayBoxModel
from ..progress import Progress, tracking
from .measure import measure
from .plant import SignalLike, simulate_plant
from .results import EstimationResult, output_names, predicted_outputs, warn_if_outside_boxes

__all__ = ["PROGRESS_CHUNK", "cosimulate", "replay"]

Estimator = AbstractEstimator | AbstractSignalEstimator


#: Samples per chunk when a replay reports progress (chunks continue from the previous
#: final state, so the result is the same as one run).
PROGRESS_CHUNK = 20_000


def _run_chunked(est: Estimator, record: Record, state: np.ndarray | None,
                 bar: Progress) -> EstimatorRun:
    """One estimator over the record in chunks, updating the progress ``bar``."""
    N = len(record)
    thetas, errors = [], []
    z = state
    for start in range(0, N, PROGRESS_CHUNK):
        stop = min(N, start + PROGRESS_CHUNK)
        if isinstance(est, AbstractEstimator):  # the regression family
            assert record.regression is not None
            run = est.run(record.regression.A[start:stop], record.regression.y[start:stop],
                          record.sample_period, state=z)
        else:
            run = est.run(record.signals[start:stop], record.sample_period, state=z)
        thetas.append(run.theta)
        errors.append(run.prediction_error)
        z = run.final_state
        bar.update(stop - start)
    return EstimatorRun(str(est.label), np.concatenate(thetas), np.concatenate(errors),
                        np.asarray(z))


def replay(estimators: Mapping[str, Estimator], record: Record, *,
           states: Mapping[str, np.ndarray] | None = None,
           progress: bool = False) -> EstimationResult:
    """Run every estimator over ``record`` (the same samples for all).

    Parameters
    ----------
    estimators : mapping of str to estimator
        Labels to estimators of either family; each starts from its own ``init()``
        unless ``states`` gives a start state.
    record : Record
    states : mapping of str to ndarray, optional
        Start states by label.
    progress : bool
        Show a progress bar with an ETA on standard error, or plain lines in a log (the
        record is replayed in chunks of `PROGRESS_CHUNK` samples, with the same
        result). Without it, an active [`Progress`][hopfield_id.progress.Progress] of the
        caller still counts the samples.

    Warns
    -----
    BoxWarning
        When a true parameter leaves the box of a bounded estimator.
    """
    n = record.model.n_parameters
    for label, est in estimators.items():
        if est.n != n:
            raise SettingError(f"estimator {label!r} has {est.n} parameters; the model "
                               f"{record.model.name!r} has {n}")
    warn_if_outside_boxes(record, estimators)
    runs: dict[str, EstimatorRun] = {}
    outputs: dict[str, np.ndarray] = {}
    dt = record.sample_period
    for label, est in estimators.items():
        if est.family == "regression" and record.regression is None:
            raise SettingError(
                f"estimator {label!r} needs regression samples, but the model "
                f"{record.model.name!r} is not affine in its parameters; use a signal "
                "estimator (highorder_hopfield, nonlinear_gradient, ekf)")
    pnames = tuple(record.model.parameter_names)
    onames = output_names(record.model)
    with tracking(progress if progress else None, len(record) * len(estimators),
                  "estimating", unit="sample") as bar:
        for label, est in estimators.items():
            state = None if states is None else states.get(label)
            if progress:
                run = _run_chunked(est, record, state, bar)
            elif isinstance(est, AbstractEstimator):  # the regression family
                assert record.regression is not None
                run = est.run(record.regression.A, record.regression.y, dt, state=state)
                bar.update(len(record))
            else:
                run = est.run(record.signals, dt, state=state)
                bar.update(len(record))
            runs[label] = run.with_names(pnames, onames)
            if est.family == "signals":
                outputs[label] = predicted_outputs(record.model, record.signals, run.theta)
    return EstimationResult(record=record, estimates=runs, outputs=outputs)


def cosimulate(
    model: GrayBoxModel,
    estimators: Mapping[str, Estimator],
    *,
    theta: SignalLike,
    inputs: Mapping[str, SignalLike],
    x0: Sequence[float],
    t_end: float,
    sample_period: float,
    noise_std: Mapping[str, float] | None = None,
    snr_db: float | None = None,
    noisy_signals: Sequence[str] | None = None,
    seed: int | None = None,
    solver: str = "DOP853",
    fused_substeps: int | None = None,
) -> EstimationResult:
    """``simulate_plant -> measure -> replay`` for an open-loop experiment.

    Parameters
    ----------
    model : GrayBoxModel
    estimators : mapping of str to estimator
        Each starts from its own default initial state.
    theta, inputs, x0, t_end, sample_period, solver
        See [`simulate_plant`][hopfield_id.simulation.simulate_plant].
    noise_std, snr_db, noisy_signals, seed
        See `measure`.
    fused_substeps : int, optional
        Run plant and regression estimators in one compiled loop instead, the plant
        advanced by this many classical Runge-Kutta 4 steps per sample (global error
        $O((T_s/\\text{substeps})^4)$; see `hopfield_id.simulation._fused`).
        The noise is drawn the same way, so both paths feed the same measurements.

    Warns
    -----
    BoxWarning
        When a true parameter leaves the box of a bounded estimator.
    """
    if fused_substeps is not None:
        from ._fused import fused_cosimulate

        if snr_db is not None:
            raise SettingError("fused_substeps needs noise_std (an SNR needs the clean "
                               "signal's power before the run)")
        return fused_cosimulate(model, estimators, theta=theta, inputs=inputs, x0=x0,
                                t_end=t_end, sample_period=sample_period,
                                substeps=fused_substeps, noise_std=noise_std, seed=seed)
    plant = simulate_plant(model, theta=theta, inputs=inputs, x0=x0, t_end=t_end,
                           sample_period=sample_period, solver=solver)
    record = measure(plant, noise_std=noise_std, snr_db=snr_db, noisy_signals=noisy_signals,
                     seed=seed)
    result = replay(estimators, record)
    return EstimationResult(record=result.record, estimates=result.estimates,
                            outputs=result.outputs, plant=plant)
