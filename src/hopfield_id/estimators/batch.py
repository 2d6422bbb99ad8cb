"""Many estimator runs in one call, over a leading batch axis, in parallel threads.

A batch is ``B`` independent replays: one estimator (or ``B`` estimators of the same type
and size, e.g. a gain sweep), ``B`` start states (initial conditions) and either ``B``
records (noise realisations, seeds) or one record shared by all. Every replay runs the
same compiled step as [`AbstractEstimator.run`][hopfield_id.estimators.AbstractEstimator.run]
(through
`hopfield_id.estimators._engine.run_batch`), so ``batch[b]`` equals the single run
bit for bit; the batch axis is split over Numba's worker threads. For the Hopfield network
and the gradient law with one output, blocks of trajectories share vector instructions
(`hopfield_id.estimators._kernels_batch`, the same operations on every trajectory,
so the same bits).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
import pandas as pd

from ..errors import DataError, SettingError
from . import _engine
from .base import AbstractEstimator, EstimatorRun, sample_periods

__all__ = ["BatchRun", "run_batch"]


@dataclass(frozen=True)
class BatchRun:
    """Outcome of [`run_batch`][hopfield_id.estimators.run_batch].

    Attributes
    ----------
    labels : tuple of str
        Label of the estimator of each trajectory.
    theta : ndarray, shape (B, R, n)
        Estimate available at each recorded sample, before the sample is used
        (``R = N`` unless ``record_every`` thinned the record; see `sample_index`).
    prediction_error : ndarray, shape (B, R, m)
    final_state : ndarray, shape (B, state size)
    failed_at : ndarray of int, shape (B,)
        ``-1`` for a trajectory that completed, else the sample whose step failed (its
        estimates are valid up to that sample; later rows are undefined).
    prediction_error_rms : ndarray, shape (B, m)
        RMS over *every* sample of each output's prediction error (also when the record
        was thinned).
    sample_index : ndarray of int, shape (R,)
        Which samples the rows of `theta` hold.
    """

    labels: tuple[str, ...]
    theta: np.ndarray
    prediction_error: np.ndarray
    final_state: np.ndarray
    failed_at: np.ndarray
    prediction_error_rms: np.ndarray
    sample_index: np.ndarray

    @property
    def success(self) -> bool:
        """Whether every trajectory completed."""
        return bool(np.all(self.failed_at < 0))

    @property
    def message(self) -> str:
        """What went wrong, if anything."""
        bad = np.flatnonzero(self.failed_at >= 0)
        if bad.size == 0:
            return f"all {len(self)} trajectories completed"
        b = int(bad[0])
        return (f"{bad.size} of {len(self)} trajectories became non-finite; first: "
                f"trajectory {b} at sample {int(self.failed_at[b])}")

    def __len__(self) -> int:
        return int(self.theta.shape[0])

    def __getitem__(self, b: int) -> EstimatorRun:
        """Trajectory ``b`` as an [`EstimatorRun`][hopfield_id.estimators.EstimatorRun] (refused
        when it failed or when
        the record was thinned)."""
        if self.sample_index.size != self.theta.shape[1] or (
            self.sample_index.size > 1 and self.sample_index[1] != 1
        ):
            raise DataError("a thinned batch (record_every > 1) has no per-sample runs")
        if self.failed_at[b] >= 0:
            raise DataError(f"trajectory {b} became non-finite at sample {self.failed_at[b]}")
        return EstimatorRun(self.labels[b], self.theta[b], self.prediction_error[b],
                            self.final_state[b])

    def to_pandas(
        self,
        time: np.ndarray | None = None,
        *,
        parameter_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
    ) -> pd.DataFrame:
        """The recorded rows, one per kept sample, in the names of
        [`EstimationResult.to_pandas`][hopfield_id.simulation.EstimationResult.to_dataframe] with
        the trajectory
        as the prefix.

        Columns: ``sample`` (`sample_index`), ``t`` (``time[sample]``, when the
        record's ``time`` is given), then per trajectory ``<trajectory>.<parameter>`` and
        ``<trajectory>.prediction_error.<output>``, where a trajectory is named by its
        label, with ``[b]`` appended when labels repeat. Names default to ``theta[<j>]``
        and the 0-based output index, as
        [`EstimatorRun.to_pandas`][hopfield_id.estimators.EstimatorRun.to_dataframe].
        """
        B, _, n = self.theta.shape
        m = self.prediction_error.shape[2]
        pnames = (list(parameter_names) if parameter_names is not None
                  else [f"theta[{j}]" for j in range(n)])
        onames = (list(output_names) if output_names is not None
                  else [str(i) for i in range(m)])
        if len(pnames) != n or len(onames) != m:
            raise SettingError(f"need {n} parameter names and {m} output names; got "
                               f"{len(pnames)} and {len(onames)}")
        unique = len(set(self.labels)) == B
        data: dict[str, np.ndarray] = {"sample": self.sample_index}
        if time is not None:
            data["t"] = np.asarray(time)[self.sample_index]
        for b, label in enumerate(self.labels):
            name = label if unique else f"{label}[{b}]"
            for j, p in enumerate(pnames):
                data[f"{name}.{p}"] = self.theta[b, :, j]
            for i, o in enumerate(onames):
                data[f"{name}.prediction_error.{o}"] = self.prediction_error[b, :, i]
        return pd.DataFrame(data)

    to_dataframe = to_pandas


def _batch_samples(A: Any, y: Any, n: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(B, N, m, n)`` and ``(B, N, m)`` arrays; ``shared`` when one record was given."""
    A = np.asarray(A, dtype=float)
    y = np.asarray(y, dtype=float)
    if A.ndim >= 1 and A.shape[-1] != n:
        raise DataError(f"A's last axis must hold the {n} parameters; got shape {A.shape}")
    # A shared one-output record may drop the output axis: A (N, n) with y (N,). A batch
    # must keep it, since (B, N, n) could not be told apart from a shared (N, m, n).
    if A.ndim == 2 and y.ndim == 1:
        A = A[:, None, :]
        y = y[:, None]
    if A.ndim not in (3, 4) or y.shape != A.shape[:-1]:
        raise DataError(
            "A and y must have shapes (B, N, m, n) and (B, N, m), or (N, m, n) and (N, m) "
            "for one record shared by the batch ((N, n) and (N,) for one output); got "
            f"A {A.shape}, y {y.shape}"
        )
    shared = A.ndim == 3
    if A.shape[-3] == 0:
        raise DataError("the record is empty: A and y need at least one sample")
    for arr, label in ((A, "A"), (y, "y")):
        # A NaN or inf anywhere makes the sum non-finite; the sum needs no temporary
        # (np.isfinite(arr) would allocate, and page-fault, a boolean of the whole
        # record). Only a finite record whose sum overflows is scanned element-wise.
        if not np.isfinite(arr.sum()) and not np.all(np.isfinite(arr)):
            raise DataError(f"{label} holds a non-finite value (NaN or inf)")
    return np.ascontiguousarray(A), np.ascontiguousarray(y), shared


def run_batch(
    estimators: AbstractEstimator | Sequence[AbstractEstimator],
    A: Any,
    y: Any,
    dt: float | Sequence[float] | np.ndarray,
    *,
    states: Any = None,
    size: int | None = None,
    threads: int | None = None,
    record_every: int = 1,
) -> BatchRun:
    """Replay ``B`` trajectories in parallel.

    Parameters
    ----------
    estimators : AbstractEstimator or sequence of B of them
        One estimator for every trajectory, or one per trajectory (same type and number
        of parameters, e.g. different gains).
    A : array_like, shape (B, N, m, n), or (N, m, n) or (N, n) shared by every trajectory
    y : array_like, shape (B, N, m), or (N, m) or (N,)
    dt : float or array of shape (N,)
        Hold time of each sample, common to the batch.
    states : array_like of shape (B, state size), optional
        Start states (initial conditions); default each estimator's `init`.
    size : int, optional
        Batch size when nothing else fixes it (one estimator, a shared record, no states).
    threads : int, optional
        Worker threads (default: Numba's current setting, normally every core).
    record_every : int
        Keep the estimate and prediction error of every ``record_every``-th sample only
        (samples 0, k, 2k, ...). Large batches then do not hold B x N x n floats; the
        RMS prediction error still covers every sample. The integration is the same.

    Returns
    -------
    BatchRun
    """
    ests = [estimators] if isinstance(estimators, AbstractEstimator) else list(estimators)
    if not ests or not all(isinstance(e, AbstractEstimator) for e in ests):
        raise SettingError("estimators must be an estimator or a non-empty sequence of them")
    first = ests[0]
    for e in ests[1:]:
        if type(e) is not type(first) or e.n != first.n or e._hp.shape != first._hp.shape:
            raise SettingError(
                "every estimator of a batch must have the same type and size; got "
                f"{type(first).__name__}(n={first.n}) and {type(e).__name__}(n={e.n})"
            )
    As, ys, shared = _batch_samples(A, y, first.n)
    candidates = {len(ests)} - {1}
    if not shared:
        candidates.add(As.shape[0])
    if states is not None:
        states = np.asarray(states, dtype=float)
        if states.ndim != 2:
            raise SettingError(f"states must have shape (B, state size); got {states.shape}")
        candidates.add(states.shape[0])
    if size is not None:
        candidates.add(int(size))
    if len(candidates) > 1:
        raise SettingError(f"inconsistent batch sizes from estimators/A/states/size: "
                           f"{sorted(candidates)}")
    B = candidates.pop() if candidates else 1
    if B < 1:
        raise SettingError(f"the batch must hold at least one trajectory; got {B}")
    if len(ests) == 1:
        ests = ests * B
    N, m, n = As.shape[-3:]
    if shared:
        # A stride-0 view: the shared record is not copied B times.
        As = np.broadcast_to(As, (B, N, m, n))
        ys = np.broadcast_to(ys, (B, N, m))
    dts = sample_periods(dt, N)
    hp = np.ascontiguousarray(np.stack([e._hp for e in ests]))
    if states is None:
        z = np.stack([e.init() for e in ests])
    else:
        z = np.array(states, dtype=float)
        expected = first.init().shape[0]
        if z.shape != (B, expected):
            raise SettingError(f"states must have shape ({B}, {expected}); got {z.shape}")
    z = np.ascontiguousarray(z)
    if int(record_every) != record_every or record_every < 1:
        raise SettingError(f"record_every must be an integer >= 1; got {record_every!r}")
    every = int(record_every)
    index = np.arange(0, N, every)
    thetas = np.empty((B, index.size, n))
    errors = np.empty((B, index.size, m))
    sq = np.empty((B, m))
    failed = np.empty(B, dtype=np.int64)
    previous = numba.get_num_threads()
    if threads is not None:
        if not 1 <= int(threads) <= numba.config.NUMBA_NUM_THREADS:
            raise SettingError(
                f"threads must be between 1 and {numba.config.NUMBA_NUM_THREADS}; got {threads}"
            )
        numba.set_num_threads(int(threads))
    try:
        if every == 1:
            _engine.run_batch(first.kind, hp, z, As, ys, dts, thetas, errors, failed)
            sq = np.sum(errors**2, axis=1)
        else:
            _engine.run_batch_every(first.kind, hp, z, As, ys, dts, every, thetas, errors,
                                    sq, failed)
    finally:
        numba.set_num_threads(previous)
    return BatchRun(tuple(e.label for e in ests), thetas, errors, z, failed,
                    np.sqrt(sq / N), index)
