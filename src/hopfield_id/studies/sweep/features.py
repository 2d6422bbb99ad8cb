"""Per-run features: window statistics of one run's estimates and prediction errors.

A sweep's standard metrics (`run_metrics`)
summarise a run in a few numbers normalised by the box. Claims about a trajectory need
other numbers: when one parameter's error settles into a band, how much it moves, how
large it is in a given window. A design's ``[features]`` table names such statistics;
each becomes one column of the run table. The same `compute_features` serves a
direct replay (`hopfield_id.paper` computes its claims with it), so a sweep row and
a direct run at the same settings give the same numbers bit for bit.

Windows are half-open in time, ``start <= t < end`` (``start`` defaults to 0, ``end`` to
past the last sample). The error of parameter ``p`` is
$\\tilde\\theta_p = \\hat\\theta_p - \\theta_p$; the prediction error ``e`` is the
estimator's (predicted minus measured).

* ``settling`` (parameter, band; start, end): the first time from which abs error
  <= band until the end of the window (the window's first time if never outside; nan if
  outside at its last sample: not settled);
* ``max_abs_error``, ``rms_error`` (parameter; start, end): of the parameter's error;
* ``total_variation`` (parameter; start, end): sum of abs steps of the estimate;
* ``oscillation`` (parameter, mean_window; start, end): the amplitude of the estimate's
  oscillation about its own moving mean (`oscillation_amplitude`): how far it swings, with
  its trend over ``mean_window`` seconds removed;
* ``near_bound`` (parameter; margin, start, end): fraction of samples at which the
  estimate lies within ``margin`` (default 0.02) of the box width from one of its bounds
  (as ``saturation_fraction``, for one parameter; needs the box);
* ``iae`` (start, end): sum over samples and outputs of abs e, times the sample period;
* ``mean_abs_prediction`` (start, end): mean over samples of the sum over outputs of
  abs e;
* ``prediction_rms`` (start, end): RMS of e over samples and outputs;
* ``signal_rms`` (signal; start, end): RMS of a measured signal.

>>> import numpy as np
>>> t = np.arange(0.0, 10.0, 1.0)
>>> theta = np.c_[np.exp(-t)]; truth = np.zeros_like(theta)
>>> compute_features({"s": {"type": "settling", "parameter": "a", "band": 0.05}},
...                  t=t, theta=theta, truth=truth, prediction_error=theta, signals=theta,
...                  signal_names=("y",), parameter_names=("a",), sample_period=1.0)
{'s': 3.0}
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ...errors import SettingError

__all__ = ["FEATURE_TYPES", "compute_features", "oscillation_amplitude", "parse_features"]

#: Feature type -> (required keys, optional keys).
FEATURE_TYPES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "settling": (("parameter", "band"), ("start", "end")),
    "max_abs_error": (("parameter",), ("start", "end")),
    "rms_error": (("parameter",), ("start", "end")),
    "total_variation": (("parameter",), ("start", "end")),
    "oscillation": (("parameter", "mean_window"), ("start", "end")),
    "near_bound": (("parameter",), ("margin", "start", "end")),
    "iae": ((), ("start", "end")),
    "mean_abs_prediction": ((), ("start", "end")),
    "prediction_rms": ((), ("start", "end")),
    "signal_rms": (("signal",), ("start", "end")),
}

# Column names the standard row already uses (a feature may not shadow them).
_RESERVED = {"run_id", "estimator", "method", "settings", "snr_db", "seed", "start",
             "initial_error", "status", "message", "failed_at", "param_error",
             "final_error", "iae_prediction", "saturation_fraction"}


def parse_features(table: Any, source: str = "<dict>") -> dict[str, dict[str, Any]]:
    """Check a ``[features]`` table: ``name = {type = ..., ...}`` per feature.

    Returns the features with numbers as floats, in the given order.

    Raises
    ------
    SettingError
        An unknown type or key, a missing key, a non-numeric window or band, or a name
        that shadows a standard column.
    """
    if not isinstance(table, Mapping):
        raise SettingError(f"{source}: [features] must be a table of name = {{type = ...}}")
    out: dict[str, dict[str, Any]] = {}
    for name, spec in table.items():
        where = f"{source}: features.{name}"
        if name in _RESERVED or name.startswith(("param_error_seg", "settling_s_ev")):
            raise SettingError(f"{where}: the name is a standard column; choose another")
        if not isinstance(spec, Mapping) or spec.get("type") not in FEATURE_TYPES:
            raise SettingError(f"{where}: needs type = one of {sorted(FEATURE_TYPES)}; "
                               f"got {spec!r}")
        required, optional = FEATURE_TYPES[spec["type"]]
        keys = set(spec) - {"type"}
        unknown = sorted(keys - set(required) - set(optional))
        missing = sorted(set(required) - keys)
        if unknown or missing:
            raise SettingError(f"{where} ({spec['type']}): "
                               + (f"unknown key(s) {unknown}; " if unknown else "")
                               + (f"missing {missing}; " if missing else "")
                               + f"keys are {list(required) + list(optional)}")
        clean: dict[str, Any] = {"type": spec["type"]}
        for k in (*required, *optional):
            if k not in spec:
                continue
            v = spec[k]
            if k in ("parameter", "signal"):
                if not isinstance(v, str):
                    raise SettingError(f"{where}: {k} must be a name; got {v!r}")
                clean[k] = v
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or math.isnan(v):
                raise SettingError(f"{where}: {k} must be a number; got {v!r}")
            if k in ("band", "margin", "mean_window") and not v > 0:
                raise SettingError(f"{where}: {k} must be > 0; got {v!r}")
            clean[k] = float(v)
        if clean.get("start", 0.0) >= clean.get("end", math.inf):
            raise SettingError(f"{where}: start must be before end")
        out[str(name)] = clean
    return out


def _window(t: np.ndarray, spec: Mapping[str, Any]) -> np.ndarray:
    return (t >= spec.get("start", -math.inf)) & (t < spec.get("end", math.inf))


def _settling(err: np.ndarray, t: np.ndarray, band: float) -> float:
    outside = np.abs(err) > band
    if t.size == 0:
        return math.nan
    if not outside.any():
        return float(t[0])
    last = int(np.flatnonzero(outside)[-1])
    if last == outside.size - 1:
        return math.nan
    return float(t[last + 1])


def oscillation_amplitude(x: np.ndarray, half_width: int) -> float:
    """The amplitude of the oscillation of ``x`` about its centred moving mean.

    For $N$ samples $x_i$ and the moving mean over $2h + 1$ of them ($h$ =
    ``half_width``),

    $$
    \\bar x_i = \\frac{1}{2h + 1} \\sum_{j=-h}^{h} x_{i+j},
    \\qquad
    a = \\sqrt{2}\\,\\sqrt{\\frac{1}{N - 2h} \\sum_{i=h}^{N-h-1} (x_i - \\bar x_i)^2},
    $$

    evaluated only where the whole moving window lies inside ``x`` (no padding). The
    factor $\\sqrt 2$ makes $a$ the amplitude of a sinusoid: for
    $x = r(t) + A\\sin(2\\pi t/P)$ with $r$ linear and $2h + 1$ samples spanning a
    whole number of periods $P$, $\\bar x = r$ exactly and $a = A$ (over a whole number
    of periods of evaluation). A smooth trend passes into $\\bar x$: for a curve of
    curvature $\\ddot x$ the residue is about $W^2 \\ddot x/24$, $W$ the window's span,
    so a convergence slower than $W$ gives $a \\approx 0$.

    Returns nan when ``x`` is shorter than the moving window.

    >>> t = np.arange(0.0, 20.0, 0.01)
    >>> x = 0.3 * t + 0.5 * np.sin(2 * np.pi * t / 2.01)   # 201 samples = one period
    >>> round(oscillation_amplitude(x, 100), 3)
    0.5
    """
    x = np.asarray(x, dtype=float)
    n = 2 * half_width + 1
    if x.size < n:
        return math.nan
    # Centred on its mean so the cumulative sum keeps the digits of small swings.
    y = x - np.mean(x)
    c = np.concatenate(([0.0], np.cumsum(y)))
    moving = (c[n:] - c[:-n]) / n
    dev = y[half_width:x.size - half_width] - moving
    return float(math.sqrt(2.0 * np.mean(dev**2)))


def compute_features(
    features: Mapping[str, Mapping[str, Any]],
    *,
    t: np.ndarray,
    theta: np.ndarray,
    truth: np.ndarray,
    prediction_error: np.ndarray,
    signals: np.ndarray,
    signal_names: Sequence[str],
    parameter_names: Sequence[str],
    sample_period: float,
    lower: Sequence[float] | None = None,
    upper: Sequence[float] | None = None,
) -> dict[str, float]:
    """The value of every feature for one run (see the module docs).

    Parameters
    ----------
    features : mapping
        As returned by `parse_features`.
    t : ndarray (N,)
    theta, truth : ndarray (N, n)
        Estimates (available before each sample is used) and true parameters.
    prediction_error : ndarray (N, m)
    signals : ndarray (N, p)
        Measured signals, columns ``signal_names``.
    parameter_names, signal_names : sequence of str
    sample_period : float
    lower, upper : sequence of float, optional
        The box (``near_bound`` features only).

    Returns
    -------
    dict of str to float
        nan where a window holds no sample.

    Raises
    ------
    SettingError
        A feature names a parameter or signal the model does not have, or needs the box
        and none was given.
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(prediction_error, dtype=float).reshape(t.size, -1)
    out: dict[str, float] = {}
    for name, spec in features.items():
        sel = _window(t, spec)
        kind = spec["type"]
        if "parameter" in spec:
            if spec["parameter"] not in parameter_names:
                raise SettingError(f"feature {name!r}: no parameter {spec['parameter']!r}; "
                                   f"the parameters are {', '.join(parameter_names)}")
            j = list(parameter_names).index(spec["parameter"])
            est = np.asarray(theta, dtype=float)[sel, j]
            err = est - np.asarray(truth, dtype=float)[sel, j]
        if not sel.any():
            out[name] = math.nan
        elif kind == "settling":
            out[name] = _settling(err, t[sel], float(spec["band"]))
        elif kind == "max_abs_error":
            out[name] = float(np.max(np.abs(err)))
        elif kind == "rms_error":
            out[name] = float(np.sqrt(np.mean(err**2)))
        elif kind == "total_variation":
            out[name] = float(np.sum(np.abs(np.diff(est))))
        elif kind == "oscillation":
            # 2h + 1 samples span the moving window (to the nearest sample).
            h = max(1, round(0.5 * float(spec["mean_window"]) / sample_period))
            out[name] = oscillation_amplitude(est, h)
        elif kind == "near_bound":
            if lower is None or upper is None:
                raise SettingError(f"feature {name!r} (near_bound) needs the box; this "
                                   "estimator has none")
            lo, hi = float(lower[j]), float(upper[j])
            w = spec.get("margin", 0.02) * (hi - lo)
            out[name] = float(np.mean((est <= lo + w) | (est >= hi - w)))
        elif kind == "iae":
            out[name] = float(np.sum(np.abs(e[sel])) * sample_period)
        elif kind == "mean_abs_prediction":
            out[name] = float(np.mean(np.sum(np.abs(e[sel]), axis=1)))
        elif kind == "prediction_rms":
            out[name] = float(np.sqrt(np.mean(e[sel] ** 2)))
        else:  # signal_rms
            if spec["signal"] not in signal_names:
                raise SettingError(f"feature {name!r}: no signal {spec['signal']!r}; the "
                                   f"signals are {', '.join(signal_names)}")
            col = np.asarray(signals, dtype=float)[sel, list(signal_names).index(
                spec["signal"])]
            out[name] = float(np.sqrt(np.mean(col**2)))
    return out
