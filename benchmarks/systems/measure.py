"""The suite's one measurement step: clean record -> measured regression samples."""

from __future__ import annotations

import numpy as np
from systems import RegressionRecord

from hopfield_id.simulation import measure as measure_plant
from hopfield_id.simulation import noise_std_for_snr
from hopfield_id.simulation.plant import PlantRecord

__all__ = ["measure"]


def measure(record: PlantRecord | RegressionRecord, snr_db: float | None,
            seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Regression samples ``(A, y)`` as measured at ``snr_db`` (None: noise free).

    Seeded white Gaussian noise, each measured signal at ``snr_db`` below its own power:
    for a plant every state and state derivative (not the inputs, which the test bench
    commands) through the project's pipeline (:func:`hopfield_id.simulation.measure`), the
    regression then built from the noisy signals; for a directly generated regression the
    output ``y`` only, with the same generator convention.
    """
    if isinstance(record, RegressionRecord):
        y = record.y.copy()
        if snr_db is not None:
            rng = np.random.default_rng(seed)
            for i in range(y.shape[1]):
                y[:, i] += rng.normal(0.0, noise_std_for_snr(y[:, i], snr_db), size=y.shape[0])
        return record.A, y
    measured = measure_plant(record, snr_db=snr_db, seed=seed)
    s = measured.regression
    return s.A, s.y
