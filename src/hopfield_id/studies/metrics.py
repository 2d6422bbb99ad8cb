"""Metrics for comparing parameter estimators on a record with known truth.

All functions take plain arrays: sample times ``t`` (N,), estimates ``theta`` (N, n),
truth ``truth`` (N, n) and, where needed, the event times that split the record into
segments (parameter changes, excitation returning). Nothing here knows about a model or
an estimator, so the same metrics serve simulations, replays of recordings and tests.

Conventions
-----------
* A *segment* runs from one event to the next: ``[0, e_1), [e_1, e_2), ..., [e_k, t_end]``.
* Bands are relative to the true value, ``|theta - truth| <= band * |truth|``; a true
  value of zero would give an empty band, so the band never drops below ``band * 1e-3 *
  floor`` with ``floor`` a per-parameter scale (default: the mean absolute truth).
* Undefined results (no change to overshoot, never settled) are ``nan``, never a made-up
  number.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

__all__ = [
    "band_scale",
    "integral_abs_error",
    "overshoot",
    "saturation_fraction",
    "segment_bounds",
    "segment_rms",
    "settling_time",
]


def segment_bounds(t: np.ndarray, events: Sequence[float]) -> list[tuple[int, int]]:
    """Index ranges ``[a, b)`` of the segments between ``events``.

    Events outside ``(t[0], t[-1]]`` are ignored; every segment is non-empty.
    """
    t = np.asarray(t, dtype=float)
    cuts = [0]
    for e in sorted(events):
        k = int(np.searchsorted(t, e, side="left"))
        if cuts[-1] < k < t.size:
            cuts.append(k)
    cuts.append(t.size)
    return list(itertools.pairwise(cuts))


def segment_rms(theta: np.ndarray, truth: np.ndarray, t: np.ndarray,
                events: Sequence[float]) -> np.ndarray:
    """RMS parameter error per segment and parameter, shape (n_segments, n)."""
    err = np.asarray(theta, dtype=float) - np.asarray(truth, dtype=float)
    return np.array([np.sqrt(np.mean(err[a:b] ** 2, axis=0))
                     for a, b in segment_bounds(t, events)])


def band_scale(truth: np.ndarray) -> np.ndarray:
    """Per-parameter floor of the relative band: mean absolute truth (1 where zero)."""
    s = np.mean(np.abs(np.asarray(truth, dtype=float)), axis=0)
    return np.where(s > 0, s, 1.0)


def settling_time(theta: np.ndarray, truth: np.ndarray, t: np.ndarray, start: int, stop: int,
                  *, band: float = 0.05, floor: np.ndarray | None = None) -> float:
    """Time after ``t[start]`` from which every estimate stays within the band until
    ``stop`` (exclusive).

    Returns 0 if the estimates never leave the band and ``nan`` if they are outside it
    at the end of the window (not settled).
    """
    th = np.asarray(theta, dtype=float)[start:stop]
    tr = np.asarray(truth, dtype=float)[start:stop]
    fl = band_scale(truth) if floor is None else np.asarray(floor, dtype=float)
    tol = band * np.maximum(np.abs(tr), fl * 1e-3)
    outside = np.any(np.abs(th - tr) > tol, axis=1)
    if not outside.any():
        return 0.0
    last = int(np.flatnonzero(outside)[-1])
    if last == outside.size - 1:
        return float("nan")
    return float(t[start + last + 1] - t[start])


def overshoot(theta: np.ndarray, truth: np.ndarray, start: int, stop: int,
              *, min_step: float = 0.01) -> float:
    """Largest overshoot past the target, relative to the distance still to go at
    ``start``, over parameters that must move (max over parameters, as a fraction).

    For parameter j the target is ``truth[stop - 1, j]`` and the initial gap
    ``g = target - theta[start, j]``; its overshoot is
    ``max(0, max_k sign(g) (theta[k, j] - target)) / |g|``. Parameters whose gap is below
    ``min_step * |target|`` are skipped (nothing to overshoot); ``nan`` if all are.
    """
    th = np.asarray(theta, dtype=float)[start:stop]
    target = np.asarray(truth, dtype=float)[stop - 1]
    gap = target - th[0]
    worst = float("nan")
    for j in range(th.shape[1]):
        if abs(gap[j]) <= min_step * max(abs(target[j]), 1e-12):
            continue
        past = np.max(np.sign(gap[j]) * (th[:, j] - target[j]))
        value = max(0.0, float(past)) / abs(gap[j])
        worst = value if np.isnan(worst) else max(worst, value)
    return worst


def integral_abs_error(errors: np.ndarray, dt: float | np.ndarray) -> float:
    """$\\int \\sum_i |e_i|\\,dt$ with rectangle (zero-order-hold) weights."""
    e = np.abs(np.asarray(errors, dtype=float))
    e = e.reshape(e.shape[0], -1).sum(axis=1)
    return float(np.sum(e * np.broadcast_to(np.asarray(dt, dtype=float), e.shape)))


def saturation_fraction(theta: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                        *, margin: float = 0.02) -> float:
    """Fraction of samples at which any estimate lies within ``margin`` of the box width
    from (or beyond) one of its bounds."""
    th = np.asarray(theta, dtype=float)
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    w = margin * (hi - lo)
    near = (th <= lo + w) | (th >= hi - w)
    return float(np.mean(np.any(near, axis=1)))
