"""The published IDIM-LS recipe of the EMPS benchmark, on the general regression path.

The model is the built-in ``emps`` model file: its output equation, the inverse dynamics
$\\tau = M\\ddot q + F_v\\dot q + F_c\\operatorname{sign}\\dot q + \\text{offset}$,
gives the regression
([`GrayBoxModel.linear_regression`][hopfield_id.model.GrayBoxModel.linear_regression]) and the
record is assembled by
[`hopfield_id.data.assemble.record_from_recording`][] with the recipe's derivatives
(zero-phase 4th-order Butterworth at 100 Hz on ``qm``, central differences; the force is
not low-passed, as in the published script). What stays specific to the benchmark is the
recipe's edges and decimation, and the published numbers it reproduces.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Literal

import numpy as np

from ..data.assemble import DerivativeSettings, record_from_recording
from ..data.emps import (
    EMPS_CHANNELS,
    EMPS_PARAMETERS,
    RECIPE_BUTTERWORTH_CUTOFF_HZ,
    RECIPE_BUTTERWORTH_ORDER,
    RECIPE_EDGES,
)
from ..data.recordings import Recording
from ..errors import DataError, SettingError
from ..model.builtin import get_model

__all__ = ["emps_idim_ls", "emps_regression", "emps_validation_error"]

Convention = Literal["matlab", "scipy"]


def _decimate(x: np.ndarray, factor: int, convention: Convention) -> np.ndarray:
    """Low-pass and keep one sample in ``factor``, as MATLAB ``decimate`` or scipy does."""
    if factor == 1:
        return x
    if convention == "scipy":
        import scipy.signal  # imported when used: it costs about a second at start-up

        return scipy.signal.decimate(x, factor, ftype="iir", zero_phase=True)
    # MATLAB decimate: Chebyshev-I, order 8, 0.05 dB ripple, edge 0.8/factor, run through
    # filtfilt (padding 3*(nfilt-1)) and sampled so that the *last* input sample is kept.
    import scipy.signal

    b, a = scipy.signal.cheby1(8, 0.05, 0.8 / factor)
    filtered = scipy.signal.filtfilt(b, a, x, padlen=3 * (max(len(a), len(b)) - 1))
    n_out = -(-x.size // factor)
    first = factor - (factor * n_out - x.size) - 1
    return filtered[first::factor]


def _check_processing(decimate: object, convention: object, edges: object) -> tuple[int, int]:
    if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or decimate < 1:
        raise SettingError(f"decimate must be an integer >= 1, got {decimate!r}")
    if convention not in ("matlab", "scipy"):
        raise SettingError(f"convention must be 'matlab' or 'scipy', got {convention!r}")
    if (
        not isinstance(edges, Sequence)
        or len(edges) != 2
        or not all(isinstance(e, (int, np.integer)) and e >= 0 for e in edges)
    ):
        raise SettingError(f"edges must be two non-negative integers (start, end), got {edges!r}")
    return int(edges[0]), int(edges[1])


def emps_regression(
    recording: Recording,
    *,
    decimate: int = 10,
    convention: Convention = "matlab",
    edges: tuple[int, int] = RECIPE_EDGES,
) -> tuple[np.ndarray, np.ndarray]:
    """Observation matrix and force vector of the published IDIM-LS recipe.

    Steps (EMPS_Description.pdf §3.1--3.2, ``Script_IDIM_LS.m``):

    1. $q_f$ = ``qm`` through a 4th-order Butterworth low-pass at 100 Hz, forward and
       backward ([`butterworth_derivatives`][hopfield_id.data.butterworth_derivatives]);
    2. $\\dot q_f, \\ddot q_f$ by central differences, twice;
    3. drop ``edges`` = (start, end) samples (the script drops the first 49 only);
    4. $X = [\\ddot q_f,\\ \\dot q_f,\\ \\operatorname{sign}\\dot q_f,\\ 1]$,
       $y = g_\\tau v_{ir}$: the regression of the ``emps`` model's output equation;
    5. low-pass and decimate every column of $X$ and $y$ by ``decimate``.

    Parameters
    ----------
    recording : Recording
        Needs channels ``qm`` and ``force`` (as from `load_emps`).
    decimate : int, default 10
        Decimation factor; 1 skips step 5.
    convention : {"matlab", "scipy"}, default ``"matlab"``
        ``"matlab"`` mimics MATLAB's ``decimate`` (8th-order Chebyshev-I through filtfilt with
        MATLAB's padding, samples aligned to the last one), which reproduces the published
        numbers; ``"scipy"`` uses ``scipy.signal.decimate(x, q, ftype="iir",
        zero_phase=True)``, which keeps samples aligned to the first one.
    edges : tuple of int, default (49, 0)
        Samples dropped at the start and the end after differentiation.

    Returns
    -------
    X : numpy.ndarray, shape (n, 4)
    y : numpy.ndarray, shape (n,)

    Notes
    -----
    The decimation filter (Chebyshev-I of even order, 0.05 dB ripple, applied forward and
    backward) has DC gain $10^{-0.1/20} \approx 0.98855$, so the decimated constant
    column is 0.98855 rather than 1. $X$ and $y$ are scaled alike, which leaves
    $\theta$ and the relative error unchanged.
    """
    start, end = _check_processing(decimate, convention, edges)
    n = recording.n_samples
    if start + end + 2 >= n:
        raise DataError(f"{recording.source}: {n} samples are too few for edges={edges}")
    record = record_from_recording(
        get_model("emps"), recording, channels=EMPS_CHANNELS,
        derivatives=DerivativeSettings(
            method="butterworth", cutoff_hz=RECIPE_BUTTERWORTH_CUTOFF_HZ,
            butterworth_order=RECIPE_BUTTERWORTH_ORDER, filter_all=False))
    assert record.regression is not None
    keep = slice(start, n - end)
    raw = record.regression.A[keep, 0, :]
    X = np.column_stack([_decimate(column, int(decimate), convention) for column in raw.T])
    y = _decimate(record.regression.y[keep, 0], int(decimate), convention)
    return X, y


def emps_idim_ls(
    recording: Recording,
    *,
    decimate: int = 10,
    convention: Convention = "matlab",
    edges: tuple[int, int] = RECIPE_EDGES,
) -> dict[str, object]:
    """Inverse-dynamic-identification least squares (IDIM-LS) on an EMPS record.

    Solves $\\hat\\theta = \\arg\\min_\\theta \\lVert y - X\\theta \\rVert_2$ with
    `numpy.linalg.lstsq` on the regression of `emps_regression`.

    Parameters
    ----------
    recording : Recording
        EMPS record (channels ``qm`` and ``force``), e.g. ``load_emps()``.
    decimate, convention, edges
        As in `emps_regression`.

    Returns
    -------
    dict
        ``M``, ``Fv``, ``Fc``, ``offset`` (floats); ``theta`` (array in that order);
        ``std`` (array of standard deviations
        $\\hat\\sigma_e \\sqrt{\\operatorname{diag}(X^\\top X)^{-1}}$, with the
        unbiased error deviation, as the published script); ``relative_error``
        $\\lVert y - X\\hat\\theta\\rVert / \\lVert y \\rVert$ (a fraction);
        ``error_norm``; ``condition_number`` (2-norm condition number of $X$);
        ``n_rows``.

    Notes
    -----
    On ``load_emps("DATA_EMPS")`` with the defaults this gives M = 95.10894,
    Fv = 203.50344, Fc = 20.39345, offset = -3.16481, relative error 4.0834 %,
    condition number 25.9883: the published values (95.1089, 203.5034, 20.3935, -3.1648,
    4.0834 %, 25.9883) to all published digits. With ``convention="scipy"``: 95.1007,
    203.5474, 20.3882, -3.1632, 4.137 % (within 0.05 % of published). The cross-test
    `emps_validation_error` on ``DATA_EMPS_PULSES`` is 5.9824 % (published 5.9824 %);
    6.017 % with ``convention="scipy"``.
    """
    X, y = emps_regression(recording, decimate=decimate, convention=convention, edges=edges)
    theta, *_ = np.linalg.lstsq(X, y, rcond=None)
    residual = y - X @ theta
    error_norm = float(np.linalg.norm(residual))
    std = np.std(residual, ddof=1) * np.sqrt(np.diag(np.linalg.inv(X.T @ X)))
    result: dict[str, object] = dict(zip(EMPS_PARAMETERS, map(float, theta), strict=True))
    result.update(
        theta=theta,
        std=std,
        relative_error=error_norm / float(np.linalg.norm(y)),
        error_norm=error_norm,
        condition_number=float(np.linalg.cond(X)),
        n_rows=int(y.size),
    )
    return result


def emps_validation_error(
    recording: Recording,
    theta: Mapping[str, float] | Sequence[float] | np.ndarray,
    *,
    decimate: int = 10,
    convention: Convention = "matlab",
    edges: tuple[int, int] = RECIPE_EDGES,
) -> float:
    """Relative force prediction error of given parameters on an EMPS record.

    $$
    e = \\frac{\\lVert y - X\\theta \\rVert_2}{\\lVert y \\rVert_2},
    $$

    with $X, y$ built by `emps_regression` with the same options as the fit.

    Parameters
    ----------
    recording : Recording
        EMPS record, typically ``load_emps("DATA_EMPS_PULSES")``.
    theta : mapping or sequence of float
        ``{"M": .., "Fv": .., "Fc": .., "offset": ..}`` (e.g. the result of
        `emps_idim_ls`) or the four values in that order.
    decimate, convention, edges
        As in `emps_regression`.

    Returns
    -------
    float
        The relative error as a fraction (0.0598 for the published values on PULSES).
    """
    if isinstance(theta, Mapping):
        missing = [name for name in EMPS_PARAMETERS if name not in theta]
        if missing:
            raise SettingError(f"theta is missing {', '.join(missing)}")
        vector = np.array([float(theta[name]) for name in EMPS_PARAMETERS])
    else:
        vector = np.asarray(theta, dtype=float).reshape(-1)
    if vector.shape != (len(EMPS_PARAMETERS),) or not np.all(np.isfinite(vector)):
        raise SettingError(
            f"theta must be four finite values {EMPS_PARAMETERS}, got {np.asarray(theta)!r}"
        )
    X, y = emps_regression(recording, decimate=decimate, convention=convention, edges=edges)
    return float(np.linalg.norm(y - X @ vector) / np.linalg.norm(y))
