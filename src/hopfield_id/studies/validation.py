r"""Fit of an estimate on a record it was not estimated from (held-out validation).

For each regressed output, with $y$ the measured and $\hat y$ the predicted
output over the $N$ samples,

$$
\text{RMS} = \sqrt{\tfrac1N \|y - \hat y\|^2}, \qquad
\text{NRMSE} = \frac{\|y - \hat y\|}{\|y - \bar y\|}, \qquad
\text{fit} = 100\,(1 - \text{NRMSE})\ \%,
$$

the fit being MATLAB's ``compare`` (System Identification Toolbox; ``goodnessOfFit`` with
cost ``'NRMSE'``): 100 % is a perfect prediction, 0 % is no better than the mean of the
data, and it is negative when worse. Also reported: $\|y - \hat y\|/\|y\|$, the
relative error of the EMPS benchmark's validation.

What "the output" is: for a model affine in its parameters the regressed output
$y = \dot x - b(x, u)$ of $y = A\theta$ (the measured derivative on the
measured-derivative paths, its filtered counterpart on the state-variable-filter path),
predicted by $A\hat\theta$; otherwise the measured derivative $\dot x$ of
each regressed state, predicted by $f(x, u, \hat\theta)$. The prediction is the
one-step (equation-error) prediction of the regression with a fixed estimate, not a
free-run simulation of the model.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..data.record import Record
from ..errors import DataError
from ..simulation.results import output_names, predicted_outputs

__all__ = ["fit_metrics", "validate"]


def fit_metrics(measured: Any, predicted: Any, names: Sequence[str]) -> dict[str, dict[str, float]]:
    """RMS error, NRMSE, fit % and relative error per output (see the module docs).

    Parameters
    ----------
    measured, predicted : array_like (N, m) or (N,)
    names : sequence of str
        One name per output.

    Returns
    -------
    dict
        ``{output: {"rms_error", "nrmse", "fit_percent", "relative_error"}}``; NRMSE and
        fit are None for a constant output (no variation to explain).
    """
    y = np.asarray(measured, dtype=float)
    yh = np.asarray(predicted, dtype=float)
    if y.ndim == 1:
        y, yh = y[:, None], yh[:, None]
    if y.shape != yh.shape or y.shape[1] != len(names):
        raise DataError(f"measured {y.shape} and predicted {yh.shape} must have the same "
                        f"shape (N, {len(names)})")
    if y.shape[0] == 0:
        raise DataError("no samples to validate on")
    out: dict[str, dict[str, float]] = {}
    for i, name in enumerate(names):
        err = float(np.linalg.norm(y[:, i] - yh[:, i]))
        spread = float(np.linalg.norm(y[:, i] - y[:, i].mean()))
        size = float(np.linalg.norm(y[:, i]))
        nrmse = err / spread if spread > 0 else None
        out[name] = {
            "rms_error": err / np.sqrt(y.shape[0]),
            "nrmse": nrmse,
            "fit_percent": None if nrmse is None else 100.0 * (1.0 - nrmse),
            "relative_error": err / size if size > 0 else None,
        }
    return out


def validate(record: Record, theta: Any) -> dict[str, Any]:
    """The fit of the fixed estimate ``theta`` on ``record`` (see the module docs).

    Parameters
    ----------
    record : Record
        The held-out record (its warm-up samples are left out).
    theta : array_like (n,)
        The estimate, e.g. the final estimate of a run on another record.

    Returns
    -------
    dict
        ``samples``, ``output`` (what was predicted), ``source`` and ``outputs``
        ([`fit_metrics`][hopfield_id.studies.validation.fit_metrics]).
    """
    model = record.model
    theta = np.asarray(theta, dtype=float).reshape(-1)
    if theta.shape != (model.n_parameters,):
        raise DataError(f"theta must have {model.n_parameters} values; got {theta.shape}")
    w = record.warmup
    names = output_names(model)
    if record.regression is not None:
        y = record.regression.y[w:]
        yh = record.regression.A[w:] @ theta
        what = "regressed output y of y = A theta, predicted by A theta_hat"
    else:
        sig = list(model.signals)
        y = np.column_stack([record.signals[w:, sig.index(o)] for o in names])
        yh = predicted_outputs(model, record.signals[w:],
                               np.broadcast_to(theta, (len(record) - w, theta.size)))
        what = "measured derivative, predicted by f(x, u, theta_hat)"
    return {"samples": int(y.shape[0]), "output": what,
            "source": record.info.get("source"), "outputs": fit_metrics(y, yh, names)}
