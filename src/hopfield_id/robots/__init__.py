"""Robots from URDF via Pinocchio: the regression model, base parameters, exciting
trajectories.

Needs the optional extra ``robots`` (PyPI ``pin`` and ``example-robot-data``); the names
are also reachable from `hopfield_id` itself, imported on first use. The robot plant
is [`hopfield_id.simulation.robot_plant.RobotPlant`][], its measurement
[`hopfield_id.simulation.measure.MeasurementNoise`][], its controller
[`hopfield_id.control.ComputedTorque`][], and robot files are read by
[`hopfield_id.data.robot_files`][].
"""

from .model import FRICTION_KINDS, JointLimits, PayloadBounds, RobotLinearRegression, RobotModel
from .trajectories import ExcitationResult, FourierTrajectory, JointTrajectory, optimise_excitation
from .urdfs import example_robot_names, example_robot_urdf

__all__ = [
    "FRICTION_KINDS",
    "ExcitationResult",
    "FourierTrajectory",
    "JointLimits",
    "JointTrajectory",
    "PayloadBounds",
    "RobotLinearRegression",
    "RobotModel",
    "example_robot_names",
    "example_robot_urdf",
    "optimise_excitation",
]
