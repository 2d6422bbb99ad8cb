"""Scores of one estimate trajectory against the truth (all in % of the box width)."""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["LATE_FRACTION", "scores"]

LATE_FRACTION = 0.2  # the last 20 % of every constant segment


def _segments(t: np.ndarray, changes: tuple[float, ...]) -> list[tuple[int, int]]:
    cuts = [0, *[int(np.searchsorted(t, c)) for c in changes], t.size]
    return [(a, b) for a, b in itertools.pairwise(cuts) if b > a]


def scores(t: np.ndarray, theta: np.ndarray, truth: np.ndarray, lower: np.ndarray,
           upper: np.ndarray, changes: tuple[float, ...], band: float) -> dict:
    """Late error, re-convergence time and excursion of one run.

    Parameters
    ----------
    t : (N,) sample times
    theta, truth : (N, n) estimate available at each sample and the true value
    lower, upper : (n,) the box
    changes : change times (segment boundaries)
    band : re-convergence band in % of the box width

    Returns
    -------
    dict with
    ``late_rms`` (per segment: max over parameters of the RMS error over the segment's
    last 20 %), ``late_max`` (per segment: largest error over those samples and
    parameters), ``reconvergence`` (per change: seconds from the change until the error
    of every parameter stays below ``band`` to the end of the segment; NaN if it never
    does), ``excursion`` (largest error of any parameter after the first change) and
    ``outside`` (largest distance outside the box, % of width, over the whole record).
    Non-finite estimates count as an infinite error.
    """
    width = upper - lower
    err = 100.0 * np.abs(theta - truth) / width
    err = np.where(np.isfinite(err), err, np.inf)
    worst = err.max(axis=1)
    segs = _segments(t, changes)
    late_rms, late_max, recon = [], [], []
    for i, (a, b) in enumerate(segs):
        k0 = a + int(np.floor((1.0 - LATE_FRACTION) * (b - a)))
        late_rms.append(float(np.sqrt(np.mean(err[k0:b] ** 2, axis=0)).max()))
        late_max.append(float(worst[k0:b].max()))
        if i > 0:
            above = np.flatnonzero(worst[a:b] >= band)
            if above.size == 0:
                recon.append(0.0)
            elif above[-1] == b - a - 1:
                recon.append(float("nan"))
            else:
                recon.append(float(t[a + above[-1] + 1] - t[a]))
    first = segs[1][0] if len(segs) > 1 else 0
    excursion = float(worst[first:].max())
    with np.errstate(invalid="ignore"):
        gap = 100.0 * np.maximum(np.maximum(lower - theta, theta - upper), 0.0) / width
    gap = np.where(np.isfinite(gap), gap, np.inf)
    return {"late_rms": late_rms, "late_max": late_max, "reconvergence": recon,
            "excursion": excursion, "outside": float(gap.max())}
