r"""Robot scenarios for ``compare``, and the Panda setup they share with ``example panda``.

[`PandaSetup`][hopfield_id.studies.robot_scenarios.PandaSetup] holds every choice of the Franka
Panda experiment: the
model (`ROBOTS` ``["panda"]``: 7 arm joints, fingers
locked, viscous, Coulomb and offset friction, a payload slot of 3 kg within 0.2 m), the true
robot, the exciting trajectory, the controller, the payload grasped mid-run, the torque
noise and the validation trajectory. None of the values is measured on a real Panda; each is
a stated choice:

* **True robot.** The URDF's inertial parameters are the nominal (prior) values; the truth
  differs from them link by link, seeded: mass times U(0.85, 1.15), centre of mass moved by
  U(-1, 1) cm per axis, rotational inertia about the centre of mass times U(0.85, 1.15) (a
  uniform scaling keeps it a physical body). Friction (the URDF's values are placeholders):
  viscous 0.6 ... 0.2 N m s/rad, Coulomb 0.8 ... 0.2 N m and offsets of up to 0.1 N m from
  the shoulder to the wrist (larger joints, larger gears, more friction).
* **Trajectory.** A Fourier series of 5 harmonics per joint with period 5 s, optimised for
  the condition number of the base regressor within 90 % of the position, speed and torque
  limits ([`optimise_excitation`][hopfield_id.robots.optimise_excitation], 60 SLSQP iterations;
  iterations,
  not seconds, bound it, so the result does not depend on the machine). The period is the
  5 s in which the payload must be found: every 5 s window after the grasp holds one
  whole optimised period (a 1 s window of it does not determine the 64 parameters:
  cond = 4e19).
* **Controller.** Computed torque with the *nominal* model (the controller does not know
  the truth or the payload), $K_p = 400$, $K_d = 40$ (critically damped), at
  the sample rate with a zero-order hold.
* **Payload.** 2.0 kg grasped at 10 s, its centre of mass 0.15 m along the last joint's
  axis (beyond the hand), the inertia of a 10 x 10 x 6 cm box.
* **Horizon and sampling.** 20 s at 1 kHz (two periods before the grasp, two after); the
  quick version 12 s at 500 Hz with the grasp at 5 s and 15 SLSQP iterations (7 s after the
  grasp: with the 1 s memory of RLS, the pre-grasp data still weigh e^-7 at the end).
* **Noise.** 1 % of each joint's RMS torque (white, Gaussian, seeded); positions,
  velocities and accelerations exact (velocities and accelerations are the simulator's).
* **Validation.** A separate trajectory (4 harmonics, period 4 s, seed 1, 5 SLSQP
  iterations), 8 s (quick 4 s), with the payload held from the start.

[`RobotScenario`][hopfield_id.studies.robot_scenarios.RobotScenario] is the ``compare`` face of such
a setup. ``compare`` was written for
[`Scenario`][hopfield_id.studies.scenarios.Scenario], whose plant is a gray-box model
integrated by [`simulate_plant`][hopfield_id.simulation.simulate_plant]; a robot scenario has the
same
attributes and methods that ``compare`` and its report use (``problem()``, ``record(seed,
input_shift=...)``, ``describe()``, ``events``, the box, ...) but its record comes from
[`simulate_robot`][hopfield_id.simulation.robot_plant.simulate_robot] through
[`robot_record`][hopfield_id.simulation.robot_record.robot_record], with the torques scaled per
joint by
their RMS (``torque_scale="rms"``: prediction errors are then relative to each joint's
torque). A tuning record (``input_shift``) starts the trajectory later, from its state there.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..data.record import Record
from ..data.robot_files import ROBOTS, RobotSpec
from ..estimators.registry import Problem
from ..simulation.robot_record import robot_record

if TYPE_CHECKING:  # the robots layer needs Pinocchio, an optional extra: imported on use
    from ..robots import ExcitationResult, RobotModel
    from ..simulation.measure import MeasurementNoise
    from ..simulation.robot_plant import PayloadChange, RobotPlant
    from ..simulation.robot_record import RobotRecord

__all__ = ["ROBOT_SCENARIOS", "PandaSetup", "RobotScenario", "ShiftedTrajectory",
           "panda_scenario", "start_inside"]


def start_inside(model: Any, fraction: float = 0.5) -> np.ndarray:
    r"""The model's nominal values moved into the middle ``fraction`` of each box:
    $\theta_0 = c + D\,\mathrm{clip}((\theta_n - c)/D, -f, f)$.

    A bounded network's gain is $1 - s^2$ of its peak at the box coordinate
    $s$; the Panda's URDF viscous friction (0.003 N m s/rad in a box [0, 2]) sits at
    $s = -0.997$, where that gain is 0.006, and a start there stalls. Within the middle
    half the gain is at least 3/4. Every estimator of a comparison starts here.
    """
    box = model.box
    c, d = box.center, box.half_width
    s = np.clip((np.asarray(model.theta_nominal, float) - c) / d, -fraction, fraction)
    return c + d * s


@dataclass(frozen=True)
class ShiftedTrajectory:
    """A joint trajectory started ``shift`` seconds into it: ``evaluate(t)`` is the base's
    ``evaluate(t + shift)``."""

    base: Any
    shift: float

    def evaluate(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and accelerations at ``t``."""
        q, qd, qdd = self.base.evaluate(np.asarray(t, dtype=float) + self.shift)
        return q, qd, qdd


@dataclass(frozen=True)
class PandaSetup:
    """Every choice of the Panda experiment (module docs); ``quick()`` shortens it.

    Lengths are in s, masses in kg, distances in m, torques in N m.
    """

    robot: RobotSpec = ROBOTS["panda"]
    truth_seed: int = 3
    mass_spread: float = 0.15
    com_spread: float = 0.01
    inertia_spread: float = 0.15
    viscous: tuple[float, ...] = (0.6, 0.6, 0.5, 0.5, 0.3, 0.3, 0.2)
    coulomb: tuple[float, ...] = (0.8, 0.8, 0.6, 0.6, 0.4, 0.3, 0.2)
    offset: tuple[float, ...] = (0.1, -0.1, 0.05, -0.05, 0.02, -0.02, 0.01)
    harmonics: int = 5
    period: float = 5.0
    excitation_seed: int = 0
    excitation_iterations: int = 60
    kp: float = 400.0
    kd: float = 40.0
    sample_period: float = 1e-3
    t_end: float = 20.0
    payload_time: float = 10.0
    payload_mass: float = 2.0
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.15)
    payload_size: tuple[float, float, float] = (0.10, 0.10, 0.06)
    torque_noise: float = 0.01
    validation_harmonics: int = 4
    validation_period: float = 4.0
    validation_seed: int = 1
    validation_iterations: int = 5
    validation_t_end: float = 8.0
    tracking_window: float = 5.0

    def quick(self) -> PandaSetup:
        """12 s at 500 Hz, payload at 5 s, 15 SLSQP iterations, 4 s of validation."""
        return replace(self, t_end=12.0, payload_time=5.0, sample_period=2e-3,
                       excitation_iterations=15, validation_t_end=4.0)

    # -- the pieces --------------------------------------------------------------------
    def model(self) -> RobotModel:
        """The estimation model (built once per process)."""
        return self.robot.build()

    def true_links(self) -> np.ndarray:
        """True inertial parameters per link, shape (7, 10) (module docs)."""
        from ..robots._pinocchio import require_pinocchio

        pin = require_pinocchio()
        rng = np.random.default_rng(self.truth_seed)
        out = []
        for row in self.model().link_parameters_nominal:
            body = pin.Inertia.FromDynamicParameters(np.array(row))
            mass = body.mass * rng.uniform(1 - self.mass_spread, 1 + self.mass_spread)
            com = body.lever + rng.uniform(-self.com_spread, self.com_spread, 3)
            inertia = body.inertia * rng.uniform(1 - self.inertia_spread,
                                                 1 + self.inertia_spread)
            out.append(pin.Inertia(mass, com, inertia).toDynamicParameters())
        return np.array(out)

    def plant(self, *, substeps: int | None = None,
              payload: PayloadChange | None = None) -> RobotPlant:
        """The true robot (with the closed loop's ``substeps`` and ``payload``, if given)."""
        from ..simulation.robot_plant import RobotPlant

        return RobotPlant(self.model(), links=self.true_links(), viscous=self.viscous,
                          coulomb=self.coulomb, offset=self.offset, substeps=substeps,
                          payload=payload)

    def payload(self, time: float | None = None) -> PayloadChange:
        """The payload, grasped at ``time`` (default `payload_time`)."""
        from ..simulation.robot_plant import PayloadChange

        a, b, c = self.payload_size
        m = self.payload_mass
        inertia = np.diag([m * (b**2 + c**2) / 12, m * (a**2 + c**2) / 12,
                           m * (a**2 + b**2) / 12])
        return PayloadChange(time=self.payload_time if time is None else time, mass=m,
                             com=list(self.payload_com), inertia=inertia)

    def excitation(self) -> ExcitationResult:
        """The optimised exciting trajectory (computed once per process)."""
        return _excitation(self.robot, self.harmonics, self.period, self.excitation_seed,
                           self.excitation_iterations)

    def validation_excitation(self) -> ExcitationResult:
        """The validation trajectory (computed once per process)."""
        return _excitation(self.robot, self.validation_harmonics, self.validation_period,
                           self.validation_seed, self.validation_iterations)

    def noise(self, seed: int) -> MeasurementNoise:
        """The torque noise, drawn from ``seed``."""
        from ..simulation.measure import MeasurementNoise

        return MeasurementNoise(seed=seed, torque_relative=self.torque_noise)

    def run(self, *, shift: float = 0.0) -> RobotRecord:
        """The exact (noise-free) estimation run, the trajectory started ``shift`` s into
        it (computed once per process and shift)."""
        return _simulate(self, "estimation", float(shift))

    def validation_run(self) -> RobotRecord:
        """The exact validation run, payload held from the start."""
        return _simulate(self, "validation", 0.0)

    def describe(self) -> dict[str, Any]:
        """Every setting, JSON-serialisable."""
        out = asdict(self)
        out["robot"] = self.robot.describe()
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in out.items()}


@functools.lru_cache(maxsize=8)
def _excitation(robot: RobotSpec, harmonics: int, period: float, seed: int,
                iterations: int) -> ExcitationResult:
    from ..robots import optimise_excitation

    # Bounded by iterations only (max_seconds far away): the result is machine independent.
    return optimise_excitation(robot.build(), harmonics=harmonics, period=period, seed=seed,
                               max_iterations=iterations, max_seconds=3600.0)


@functools.lru_cache(maxsize=4)
def _simulate(setup: PandaSetup, which: str, shift: float) -> RobotRecord:
    from ..control.computed_torque import ComputedTorque
    from ..simulation.robot_plant import simulate_robot

    model = setup.model()
    if which == "estimation":
        traj: Any = setup.excitation().trajectory
        t_end, payload = setup.t_end, setup.payload()
    else:
        traj = setup.validation_excitation().trajectory
        t_end, payload = setup.validation_t_end, setup.payload(0.0)
    if shift:
        traj = ShiftedTrajectory(traj, shift)
    q0, qd0, _ = traj.evaluate(0.0)
    return simulate_robot(setup.plant(), t_end=t_end, sample_period=setup.sample_period,
                          substeps=1, q0=q0, qd0=qd0,
                          controller=ComputedTorque(model, traj, kp=setup.kp, kd=setup.kd,
                                                    theta=model.theta_full_nominal),
                          payload=payload)


@dataclass(frozen=True)
class RobotScenario:
    """A robot scenario for [`compare`][hopfield_id.studies.comparison.compare] (module docs).

    Attributes
    ----------
    name, description : str
    setup : PandaSetup
    model : RobotModel
    theta0, lower, upper : ndarray (n,)
        Start ([`start_inside`][hopfield_id.studies.robot_scenarios.start_inside]) and box (the
        model's).
    sample_period, t_end : float
    events, event_labels : tuple
        The payload grasp.
    estimator_settings : dict
        Study settings by registry name (none: the registry's comparison settings).
    """

    name: str
    description: str
    setup: PandaSetup
    model: Any
    theta0: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    sample_period: float
    t_end: float
    events: tuple[float, ...]
    event_labels: tuple[str, ...]
    estimator_settings: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the base parameters."""
        return tuple(self.model.parameter_names)

    @property
    def input_factory(self) -> Callable[[float], Mapping[str, Any]]:
        """The desired joint trajectory, started ``shift`` seconds later (what
        ``compare --tune`` shifts)."""
        traj = self.setup.excitation().trajectory
        return lambda shift: {"trajectory": ShiftedTrajectory(traj, shift) if shift
                              else traj}

    def problem(self) -> Problem:
        """What an estimator is built for (box, start, sample period)."""
        return Problem(model=self.model, lower=np.asarray(self.lower, float),
                       upper=np.asarray(self.upper, float),
                       theta0=np.asarray(self.theta0, float),
                       sample_period=self.sample_period, settings=self.estimator_settings)

    def record(self, seed: int, *, input_shift: float = 0.0) -> Record:
        """Simulate the robot (trajectory started ``input_shift`` s later) and measure its
        torques with the setup's noise drawn from ``seed``."""
        run = self.setup.run(shift=input_shift).with_noise(self.setup.noise(seed))
        return robot_record(run, self.model, torque_scale="rms")

    def describe(self) -> dict[str, Any]:
        """Every setting, JSON-serialisable."""
        ex = self.setup.excitation()
        return {
            "name": self.name, "description": self.description, "model": self.model.name,
            "parameters": list(self.parameter_names), "setup": self.setup.describe(),
            "trajectory": ex.trajectory.to_dict(),
            "trajectory_condition_number": ex.condition_number,
            "t_end": self.t_end, "sample_period": self.sample_period,
            "events": list(self.events), "event_labels": list(self.event_labels),
            "theta0": self.theta0.tolist(), "lower": self.lower.tolist(),
            "upper": self.upper.tolist(), "torque_scale": "rms per joint",
            "estimator_settings": dict(self.estimator_settings),
        }


def panda_scenario(quick: bool, setup: PandaSetup | None = None) -> RobotScenario:
    """The ``panda`` scenario: the setup of ``example panda``
    ([`PandaSetup`][hopfield_id.studies.robot_scenarios.PandaSetup])."""
    cfg = setup if setup is not None else PandaSetup()
    cfg = cfg.quick() if quick else cfg
    model = cfg.model()
    box = model.box
    return RobotScenario(
        name="panda",
        description=(f"Franka Panda, 7 joints, {model.n_parameters} base parameters; "
                     f"{cfg.payload_mass:g} kg grasped at {cfg.payload_time:g} s; torque "
                     f"noise {100 * cfg.torque_noise:g} % of each joint's RMS; equations "
                     "scaled by each joint's RMS torque"),
        setup=cfg, model=model, theta0=start_inside(model),
        lower=np.array(box.lower), upper=np.array(box.upper),
        sample_period=cfg.sample_period, t_end=cfg.t_end, events=(cfg.payload_time,),
        event_labels=("payload grasped",))


#: Robot scenarios by name, for ``hopfield_id.studies.scenarios.SCENARIOS``.
ROBOT_SCENARIOS: dict[str, Callable[[bool], RobotScenario]] = {"panda": panda_scenario}
