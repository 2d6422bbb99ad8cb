"""The measured record: what the estimators are replayed on.

A [`Record`][hopfield_id.data.Record] holds the sampled signals of a model (states, inputs, measured
derivatives), its regression samples when the model is affine in its parameters, and,
for simulated data, the true parameters. Both sources produce one:
`hopfield_id.simulation.measure` (a simulated plant plus noise) and
[`hopfield_id.data.assemble.record_from_recording`][] (a data file), so every driver
replays the same kind of object.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import DataError
from ..model.graybox import RegressionSamples

__all__ = ["Record"]


@dataclass(frozen=True)
class Record:
    """Sampled measurements of a model.

    Attributes
    ----------
    model : GrayBoxModel or any model with the same regression interface
        Whose signals these are.
    t : ndarray (N,)
        Sample times.
    signals : ndarray (N, p)
        Measured signals (noise included), columns ``model.signals``.
    sample_period : float
        Hold time of each sample (the estimators' ``dt``).
    regression : RegressionSamples or None
        The regression samples the regression family is fed (``A (N, m, n)``,
        ``y (N, m)``); None when the model is not affine in its parameters.
    theta : ndarray (N, n) or None
        True parameters (known for simulated records only).
    noise_std : dict of str to float
        Standard deviation of the noise added to each signal.
    warmup : int
        Leading samples that carry no information (a filter's start-up), left out of
        error statistics.
    info : dict
        How the record was made (derivative method, filter settings, source file).
    """

    model: Any
    t: np.ndarray
    signals: np.ndarray
    sample_period: float
    regression: RegressionSamples | None = None
    theta: np.ndarray | None = None
    noise_std: dict[str, float] = field(default_factory=dict)
    warmup: int = 0
    info: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def signal_names(self) -> tuple[str, ...]:
        """Column names of `signals`."""
        return tuple(self.model.signals)

    def signal(self, name: str) -> np.ndarray:
        """One measured signal by name."""
        try:
            return self.signals[:, self.signal_names.index(name)]
        except ValueError:
            raise DataError(f"no signal {name!r}; the record has "
                            f"{', '.join(self.signal_names)}") from None

    @property
    def A(self) -> np.ndarray | None:
        """Regressors, shape (N, m, n), or None."""
        return None if self.regression is None else self.regression.A

    @property
    def y(self) -> np.ndarray | None:
        """Regression outputs, shape (N, m), or None."""
        return None if self.regression is None else self.regression.y
