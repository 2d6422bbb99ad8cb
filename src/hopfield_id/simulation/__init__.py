"""Simulation: the pipeline ``simulate_plant -> measure -> replay``, batches and streaming.

* :func:`simulate_plant` integrates the true plant and samples it (:class:`PlantRecord`);
* :func:`measure` adds the seeded measurement noise (a :class:`~hopfield_id.data.Record`);
* :func:`replay` runs estimators of either family over a record
  (:class:`EstimationResult`); :func:`cosimulate` chains the three;
* :class:`OnlineEstimator` consumes one measurement at a time, with checkpoints;
* :func:`~hopfield_id.simulation.closed_loop.simulate_closed_loop` runs plant, measurement,
  estimator and controller one sample at a time on any
  :class:`~hopfield_id.simulation.closed_loop.AbstractPlant`, among them the robot plant
  :class:`~hopfield_id.simulation.robot_plant.RobotPlant` (needs the ``robots`` extra, so it
  is imported from its module; :func:`~hopfield_id.simulation.robot_plant.simulate_robot`
  is its open-loop driver).
"""

from .estimation import cosimulate, replay
from .measure import measure, noise_std_for_snr
from .online import OnlineEstimator
from .plant import PlantRecord, simulate_plant
from .results import EstimationResult

__all__ = [
    "EstimationResult",
    "OnlineEstimator",
    "PlantRecord",
    "cosimulate",
    "measure",
    "noise_std_for_snr",
    "replay",
    "simulate_plant",
]
