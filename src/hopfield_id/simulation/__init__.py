"""Simulation: the pipeline ``simulate_plant -> measure -> replay``, batches and streaming.

* [`simulate_plant`][hopfield_id.simulation.simulate_plant] integrates the true plant and samples it
  ([`PlantRecord`][hopfield_id.simulation.PlantRecord]);
* `measure` adds the seeded measurement noise (a [`Record`][hopfield_id.data.Record]);
* [`replay`][hopfield_id.simulation.replay] runs estimators of either family over a record
  ([`EstimationResult`][hopfield_id.simulation.EstimationResult]);
  [`cosimulate`][hopfield_id.simulation.cosimulate] chains the three;
* [`OnlineEstimator`][hopfield_id.simulation.OnlineEstimator] consumes one measurement at a time,
  with checkpoints;
* [`simulate_closed_loop`][hopfield_id.simulation.closed_loop.simulate_closed_loop] runs plant,
  measurement,
  estimator and controller one sample at a time on any
  [`AbstractPlant`][hopfield_id.simulation.closed_loop.AbstractPlant], among them the robot plant
  [`RobotPlant`][hopfield_id.simulation.robot_plant.RobotPlant] (needs the ``robots`` extra, so it
  is imported from its module; [`simulate_robot`][hopfield_id.simulation.robot_plant.simulate_robot]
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
