"""Named results of replaying estimators over a record
([`EstimationResult`][hopfield_id.simulation.EstimationResult])."""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from ..data.record import Record
from ..errors import BoxWarning
from ..estimators.base import AbstractEstimator, AbstractSignalEstimator, EstimatorRun
from ..model.graybox import GrayBoxModel
from .plant import PlantRecord

__all__ = ["EstimationResult", "output_names", "predicted_outputs", "warn_if_outside_boxes"]

Estimator = AbstractEstimator | AbstractSignalEstimator


def output_names(model: Any) -> tuple[str, ...]:
    """Names of the regressed outputs: the measured derivatives of the regressed states
    (``xddot`` for ``xdot' = ...``), or the model's own output names."""
    return tuple(model.regression_outputs)


def predicted_outputs(model: GrayBoxModel, signals: np.ndarray, theta: np.ndarray
                      ) -> np.ndarray:
    """What each regressed equation predicts with the estimates, shape (N, m):
    $f(x_k, u_k, \\hat\\theta_k)$ for a state, the output equation for an output."""
    sig = list(model.signals)
    N = signals.shape[0]

    def column(name: str) -> np.ndarray:
        return signals[:, sig.index(name)] if name in sig else np.zeros(N)

    base = [column(s) for s in (*model.states, *model.inputs)]
    f = model.rhs(np.column_stack([*base, theta]))
    g = None
    if model.output_function is not None:
        derivs = [column(model.derivative_names[s]) for s in model.states]
        g = model.output_function(np.column_stack([*base, *derivs, theta]))
    outputs = list(model.outputs)
    columns = []
    for r in model.regressed:
        if r in model.states:
            columns.append(f[:, model.states.index(r)])
        else:
            assert g is not None  # a regressed output: the model has an output function
            columns.append(g[:, outputs.index(r)])
    return np.column_stack(columns)


def warn_if_outside_boxes(record: Record, estimators: Mapping[str, Estimator]) -> None:
    """Warn ([`BoxWarning`][hopfield_id.errors.BoxWarning]) when a true parameter leaves a bounded
    estimator's box."""
    if record.theta is None:
        return
    names = record.model.parameter_names
    for label, est in estimators.items():
        box = est.box
        if box is None:
            continue
        inside = box.contains(record.theta)
        if not np.all(inside):
            k, j = np.argwhere(~inside)[0]
            warnings.warn(
                f"true parameter {names[j]} = {record.theta[k, j]:.6g} at "
                f"t = {record.t[k]:.6g} leaves the box of estimator {label!r} "
                f"({box.lower[j]:.6g}, {box.upper[j]:.6g}); its estimate cannot follow",
                BoxWarning,
                stacklevel=3,
            )


@dataclass(frozen=True)
class EstimationResult:
    """Estimators replayed over one record.

    Attributes
    ----------
    record : Record
        What the estimators saw (measured signals, regression samples, truth if known).
    estimates : dict of str to EstimatorRun
    outputs : dict of str to ndarray (N, m)
        Predicted outputs $f(x_k, u_k, \\hat\\theta_k)$ of the signal-family
        estimators (the regression family's are ``y + e``).
    plant : PlantRecord or None
        The noise-free plant, for simulated records.
    """

    record: Record
    estimates: dict[str, EstimatorRun]
    outputs: dict[str, np.ndarray] = field(default_factory=dict)
    plant: PlantRecord | None = None

    @property
    def model(self) -> Any:
        """The model of the record."""
        return self.record.model

    @property
    def t(self) -> np.ndarray:
        """Sample times."""
        return self.record.t

    @property
    def signals(self) -> np.ndarray:
        """Measured signals, columns ``model.signals``."""
        return self.record.signals

    @property
    def theta_true(self) -> np.ndarray | None:
        """True parameters at the samples (None for real data)."""
        return self.record.theta

    def measured(self, name: str) -> np.ndarray:
        """One measured signal by name."""
        return self.record.signal(name)

    def to_dataframe(self) -> pd.DataFrame:
        """One wide table, one row per sample, every column named.

        Columns: ``t``; the measured signals by name; ``true.<parameter>`` (simulated
        records); for each estimator ``<estimator>.<parameter>``,
        ``<estimator>.prediction_error.<output>`` (predicted minus measured) and, for the
        signal family, ``<estimator>.predicted.<output>`` (the predicted output). Outputs
        are named after the regressed measured derivative (``xddot``). The names follow
        the package's one scheme, ``[<estimator>.][<quantity>.]<name>`` (see
        ``docs/conventions.md``), shared by ``estimates.csv`` and every ``to_pandas``.
        """
        model = self.model
        data: dict[str, np.ndarray] = {"t": self.t}
        for i, s in enumerate(model.signals):
            data[s] = self.signals[:, i]
        pnames = model.parameter_names
        if self.theta_true is not None:
            for j, p in enumerate(pnames):
                data[f"true.{p}"] = self.theta_true[:, j]
        onames = output_names(model)
        for name, run in self.estimates.items():
            for j, p in enumerate(pnames):
                data[f"{name}.{p}"] = run.theta[:, j]
            for i, o in enumerate(onames):
                if name in self.outputs:
                    data[f"{name}.predicted.{o}"] = self.outputs[name][:, i]
                data[f"{name}.prediction_error.{o}"] = run.prediction_error[:, i]
        return pd.DataFrame(data)

    to_pandas = to_dataframe


