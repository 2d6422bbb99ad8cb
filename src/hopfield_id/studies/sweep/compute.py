"""The computation of one chunk of runs: the only code that produces a sweep's numbers.

Both executors (local and Dask) call [`compute_chunk`][hopfield_id.studies.sweep.compute_chunk] with
the same
[`ChunkTask`][hopfield_id.studies.sweep.ChunkTask], so a run gives the same bits wherever it ran.
The function is pure:
its result depends on its argument only (records are rebuilt from the scenario
specification and per-run seeds, noise comes from ``numpy.random.default_rng(seed)``),
so a task retried after its worker died computes exactly the same rows.

Every record goes through the one pipeline (the scenario's plant, simulated once per
process and scenario point, then `hopfield_id.simulation.measure`), and inside a
chunk the runs that share a record and an estimator type go to one
[`hopfield_id.estimators.run_batch`][] call (Numba threads over the batch). Signal-family
estimators (models not affine in their parameters) replay one run at a time through their
own compiled loop.
Every run is then scored on its own contiguous slice, so its metrics do not depend on
which other runs shared its chunk (a resumed sweep cuts chunks differently).
"""

from __future__ import annotations

import json
import math
import re
import threading
import traceback
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np

from ...data.record import Record
from ...errors import DataError, SettingError
from ...estimators.batch import run_batch
from ...estimators.registry import get_entry
from ...simulation.plant import PlantRecord
from .. import metrics as mx
from ..scenarios import Scenario
from .design import Run, run_id
from .features import compute_features
from .setups import build_scenario

__all__ = ["ChunkTask", "build_estimator", "centre_gain_to_beta",
           "compute_chunk", "measure_run", "run_metrics"]

# Floats held at once by one run_batch call (trajectories and the copied samples).
MAX_BATCH_VALUES = 4_000_000
_ENGINE_LOCK = threading.Lock()  # Numba's workqueue layer forbids concurrent launches
_CACHE: OrderedDict[str, tuple[Scenario, PlantRecord]] = OrderedDict()
_CACHE_SIZE = 4


@dataclass(frozen=True)
class ChunkTask:
    """What a worker needs: the scenario specification, the runs, how many Numba
    threads to use (None: the process default) and the design's features."""

    scenario: dict[str, Any]
    runs: tuple[Run, ...]
    threads: int | None = None
    features: dict[str, dict[str, Any]] = field(default_factory=dict)


# ---------------------------------------------------------------- scenarios and records


def _scenario_and_plant(spec: dict[str, Any]) -> tuple[Scenario, PlantRecord]:
    """Scenario and its noise-free plant trajectory, cached per process."""
    key = run_id(spec)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    s = build_scenario(spec)
    plant = s.plant()
    _CACHE[key] = (s, plant)
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return s, plant


def measure_run(s: Scenario, plant: PlantRecord, snr_db: float, seed: int) -> Record:
    """The measured record at ``snr_db`` (inf: noise free) for ``seed``: the scenario's
    own measurement ([`Scenario.measure`][hopfield_id.studies.scenarios.Scenario.measure]), so a
    built-in noisy scenario's record is
    reproduced bit for bit while the plant is simulated once per process."""
    return s.measure(plant, seed, snr_db)


# ---------------------------------------------------------------- estimators


def mean_square_half_width(lower: np.ndarray, upper: np.ndarray) -> float:
    """$\\bar d^2$, the geometric mean of the squared half widths of the box."""
    d = 0.5 * (np.asarray(upper, float) - np.asarray(lower, float))
    return float(np.exp(np.mean(np.log(d**2))))


def centre_gain_to_beta(gain: float, lower: np.ndarray, upper: np.ndarray) -> float:
    """β whose gain at the centre of the box, $\\bar d^2/(2\\beta)$, is ``gain``."""
    return mean_square_half_width(lower, upper) / (2.0 * float(gain))


def build_estimator(s: Scenario, run: Run) -> Any:
    """The estimator of ``run``: the registry entry's estimator for the scenario, with the
    run's settings (declared setting names) replacing the entry's."""
    entry = get_entry(run.method)
    base = entry.build(s.problem())
    user = dict(run.settings)
    if "centre_gain" in user:
        user["beta"] = centre_gain_to_beta(user.pop("centre_gain"), s.lower, s.upper)
    names = {f.name for f in base.settings()}
    unknown = sorted(set(user) - names)
    if unknown:
        settable = sorted(n for n in names if n not in ("theta0", "lower", "upper"))
        raise SettingError(f"{type(base).__name__} has no setting {unknown}; its settings "
                           f"are {settable}")
    return base.replace(**user, label=run.estimator)


def start_estimate(s: Scenario, run: Run, truth0: np.ndarray) -> np.ndarray:
    """Initial estimate: nominal, or the truth at t = 0 moved ``initial_error`` box half
    widths along a direction drawn from ``default_rng([seed, 1])`` (a stream separate
    from the noise)."""
    if run.initial_error == "nominal":
        return np.asarray(s.theta0, float).copy()
    d = 0.5 * (s.upper - s.lower)
    u = np.random.default_rng([run.seed, 1]).standard_normal(truth0.size)
    u /= np.linalg.norm(u)
    return truth0 + float(run.initial_error) * d * u


# ---------------------------------------------------------------- metrics


def run_metrics(theta: np.ndarray, errors: np.ndarray, rec: Record,
                s: Scenario) -> dict[str, float]:
    """Metrics of one run (every error normalised by the box half width ``d``).

    ``param_error``: mean over parameters of RMS_t(θ̂ − θ)/d over the whole record (the
    tuning objective of `hopfield_id.comparison`); ``param_error_seg{i}`` the same
    over segment i; ``final_error`` max |θ̂ − θ|/d at the last sample;
    ``settling_s_ev{i}`` as in ``compare`` (±5 % band, nan: not settled);
    ``iae_prediction`` ∫Σ|e|dt; ``saturation_fraction`` as in ``compare``.
    """
    d = 0.5 * (s.upper - s.lower)
    err = theta - rec.theta
    out = {"param_error": float(np.mean(np.sqrt(np.mean(err**2, axis=0)) / d))}
    rms = mx.segment_rms(theta, rec.theta, rec.t, s.events)
    bounds = mx.segment_bounds(rec.t, s.events)
    floor = mx.band_scale(rec.theta)
    for i, (a, b) in enumerate(bounds):
        out[f"param_error_seg{i}"] = float(np.mean(rms[i] / d))
        out[f"settling_s_ev{i}"] = mx.settling_time(theta, rec.theta, rec.t, a, b,
                                                    band=0.05, floor=floor)
    out["final_error"] = float(np.max(np.abs(err[-1]) / d))
    out["iae_prediction"] = mx.integral_abs_error(errors, s.sample_period)
    out["saturation_fraction"] = mx.saturation_fraction(theta, s.lower, s.upper)
    return out


# ---------------------------------------------------------------- the chunk


def _row(run: Run, status: str, message: str = "", failed_at: int = -1,
         extra: dict[str, Any] | None = None) -> dict[str, Any]:
    row: dict[str, Any] = {
        "run_id": run.run_id, "estimator": run.estimator, "method": run.method,
        "settings": json.dumps(run.settings, sort_keys=True),
        "snr_db": run.snr_db, "seed": run.seed,
        "start": "nominal" if run.initial_error == "nominal" else "random",
        "initial_error": math.nan, "status": status, "message": message,
        "failed_at": failed_at,
    }
    for k in run.varied:
        row[k] = float(run.settings[k])
    for k, v in run.scenario_point.items():
        row[k] = float(v)
    if extra:
        row.update(extra)
    return row


def _describe(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}"
    if not isinstance(exc, SettingError | ValueError):
        text += " | " + "".join(traceback.format_exception(exc, limit=-3)).strip()[-600:]
    return text


def _batches(items: list[Any], size: int) -> list[list[Any]]:
    return [items[i:i + size] for i in range(0, len(items), size)]


def _point_spec(spec: dict[str, Any], run: Run) -> dict[str, Any]:
    """The specification of ``run``'s scenario point (the base one without axes)."""
    return {**spec, "point": run.scenario_point} if run.scenario_point else spec


def _signal_run(est: Any, rec: Record, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Replay a signal-family estimator; ``failed_at`` >= 0 when its state became
    non-finite (the estimator reports the sample in its message)."""
    try:
        run = est.run(rec.signals, rec.sample_period, state=z)
    except DataError as exc:
        found = re.search(r"at sample (\d+)", str(exc))
        return np.empty(0), np.empty(0), int(found.group(1)) if found else 0
    return run.theta, run.prediction_error, -1


def _score(task: ChunkTask, s: Scenario, rec: Record, r: Run, est: Any,
           theta: np.ndarray, errors: np.ndarray, failed: int,
           base: dict[str, Any]) -> dict[str, Any]:
    if failed >= 0:
        return _row(r, "diverged", f"the state became non-finite at sample {failed} "
                    f"(t = {rec.t[min(failed, len(rec.t) - 1)]:.6g} s)", failed, base)
    try:
        base.update(run_metrics(theta, errors, rec, s))
        if task.features:
            base.update(compute_features(
                task.features, t=rec.t, theta=theta, truth=rec.theta,
                prediction_error=errors, signals=rec.signals,
                signal_names=rec.signal_names, parameter_names=s.parameter_names,
                sample_period=s.sample_period, lower=s.lower, upper=s.upper))
    except Exception as exc:
        return _row(r, "error", "metrics: " + _describe(exc), -1, base)
    return _row(r, "ok", "", -1, base)


def compute_chunk(task: ChunkTask) -> list[dict[str, Any]]:
    """Rows (one per run of ``task``) with settings, status and metrics.

    A run that cannot be built or started (bad setting, start outside the box) gets
    ``status = "error"`` with the exception text; one whose state becomes non-finite
    gets ``status = "diverged"`` and ``failed_at``; the other runs go on.
    """
    if task.threads is not None:
        numba.set_num_threads(max(1, min(int(task.threads), numba.config.NUMBA_NUM_THREADS)))
    rows: list[dict[str, Any]] = []
    by_record: dict[Any, list[Run]] = {}
    for r in task.runs:
        by_record.setdefault((r.point_key, r.record_key), []).append(r)
    for (_, (snr, _)), runs in by_record.items():
        try:
            s, plant = _scenario_and_plant(_point_spec(task.scenario, runs[0]))
        except Exception as exc:  # every run of the group is recorded with the reason
            rows += [_row(r, "error", "scenario: " + _describe(exc)) for r in runs]
            continue
        truth0 = plant.theta[0]
        d = 0.5 * (s.upper - s.lower)
        try:
            rec = measure_run(s, plant, snr, runs[0].seed)
        except Exception as exc:
            rows += [_row(r, "error", "record: " + _describe(exc)) for r in runs]
            continue
        groups: dict[tuple, list[tuple[Run, Any, np.ndarray, float]]] = {}
        for r in runs:
            try:
                est = build_estimator(s, r)
                th0 = start_estimate(s, r, truth0)
                z = est.init(th0)
            except Exception as exc:
                rows.append(_row(r, "error", _describe(exc)))
                continue
            ie = float(np.linalg.norm((th0 - truth0) / d))
            groups.setdefault(est.batch_key, []).append((r, est, z, ie))
        for members in groups.values():
            if members[0][1].family == "signals":
                for r, est, z, ie in members:
                    try:
                        theta, errors, failed = _signal_run(est, rec, z)
                    except Exception as exc:
                        rows.append(_row(r, "error", "engine: " + _describe(exc)))
                        continue
                    rows.append(_score(task, s, rec, r, est, theta, errors, failed,
                                       _base(r, est, ie)))
                continue
            assert rec.regression is not None
            N, m, n = rec.regression.A.shape
            per_call = max(1, MAX_BATCH_VALUES // max(1, N * (n + m + m * n + m)))
            for batch in _batches(members, per_call):
                try:
                    with _ENGINE_LOCK:
                        out = run_batch([e for _, e, _, _ in batch], rec.regression.A,
                                        rec.regression.y, s.sample_period,
                                        states=np.stack([z for _, _, z, _ in batch]))
                except Exception as exc:
                    rows += [_row(r, "error", "engine: " + _describe(exc))
                             for r, _, _, _ in batch]
                    continue
                for b, (r, est, _, ie) in enumerate(batch):
                    rows.append(_score(task, s, rec, r, est, out.theta[b],
                                       out.prediction_error[b], int(out.failed_at[b]),
                                       _base(r, est, ie)))
    return rows


def _base(r: Run, est: Any, ie: float) -> dict[str, Any]:
    base: dict[str, Any] = {"initial_error": ie}
    if "centre_gain" in r.settings:
        base["beta"] = est.beta
    return base


def chunk_id(runs: Sequence[Run]) -> str:
    """Stable name of a chunk (hash of its run ids)."""
    return run_id([r.run_id for r in runs])
