r"""Computed-torque tracking on a gray-box model: certainty equivalence or fixed parameters.

For a mechanical model $\ddot q = \varphi(q, \dot q, \theta) + G(q, \dot q,
\theta)\,u$ ([`MechanicalStructure`][hopfield_id.control.MechanicalStructure]), the law

$$
u = \hat M\,(\ddot q_d - K_d\dot e - K_p e) + \hat h, \qquad
\hat M = G(q, \dot q, \hat\theta)^{-1}, \quad \hat h = -\hat M\varphi(q, \dot q,
\hat\theta), \qquad e = q - q_d,
$$

is the computed torque $u = \hat M(q)(\ddot q_d - K_d\dot e - K_p e) + \hat h(q,
\dot q)$ written with the model's own parameters. When $\hat\theta = \theta$
(and the input were applied continuously), the error obeys
$\ddot e + K_d\dot e + K_p e = 0$; with $K_p = \omega^2$,
$K_d = 2\zeta\omega$ its poles have natural frequency $\omega$ (the
*bandwidth*, rad/s) and damping ratio $\zeta$.

**The single-link manipulator.** With $\theta = (-g/l, -v/(ml^2), 1/(ml^2))$,
$G = \hat\theta_3$ and $\varphi = \hat\theta_1\sin q + \hat\theta_2\dot q$, so
$\hat M = 1/\hat\theta_3 = \widehat{ml^2}$ and
$\hat h = -(\hat\theta_1\sin q + \hat\theta_2\dot q)/\hat\theta_3
= \widehat{mgl}\sin q + \hat v\dot q$.

**When** $\hat\theta_3 \to 0$. The law divides by the estimated input gain. With
the true gain $\theta_3$ the closed loop is
$\ddot e = (\theta_3/\hat\theta_3)(-K_d\dot e - K_p e) + \text{(model error)}$:

* $\hat\theta_3 \downarrow 0$: the loop gain $\theta_3/\hat\theta_3$ grows
  without bound; the torque explodes and, sampled at $T_s$, the loop is unstable
  once $(\theta_3/\hat\theta_3) K_d T_s$ is of order 2 (the discrete poles leave
  the unit circle);
* $\hat\theta_3 = 0$: the law is undefined (a non-finite input; the closed-loop
  simulator stops with status ``"diverged"``);
* $\hat\theta_3 < 0$: the feedback changes sign; the error grows exponentially
  (positive feedback) and the loop is lost.

**Robots.** On a [`RobotModel`][hopfield_id.robots.RobotModel] the same law is computed through the
model's own regressor, with no inverse: $\hat M\ddot q_r + \hat h =
Y(q, \dot q, \ddot q_r)\,\bar\theta$ with $\ddot q_r = \ddot q_d + K_d(\dot q_d -
\dot q) + K_p(q_d - q)$ and $\bar\theta$ the full parameters (the URDF's
inertial parameters and friction; from a base estimate $\hat\theta$,
$\bar\theta$ = [`RobotModel.full_from_base`][hopfield_id.robots.RobotModel.full_from_base]
$(\hat\theta)$, for which
$Y\bar\theta = Y_b\hat\theta$). The Coulomb columns are taken at the *desired*
velocity, the usual friction feed-forward: with $\mathrm{sign}(\dot q)$ a joint at
rest would get no Coulomb compensation and stay stuck until the PD term alone exceeds
$F_c$ (errors of $F_c/(M_{jj}K_p)$, 0.2 rad on the Panda's wrist). The gains
may be one per joint (``kp``, ``kd``).

An estimator whose estimate stays in a box with $\hat\theta_3 \ge \ell_3 > 0$
bounds the loop gain by $\theta_3/\ell_3$; an unbounded estimator gives no such
guarantee. This controller does not clip or guard the estimate on purpose: guarding it
is the estimator's job, and the adaptive-control study measures which estimators do.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SettingError
from ..estimators.base import internal_field, positive_float, set_field
from ..model.graybox import GrayBoxModel
from ..simulation.closed_loop import AbstractController, ModelSignalNames
from ..simulation.measure import joint_vector
from .structure import MechanicalStructure

__all__ = ["ComputedTorque", "pd_gains"]

_NO_ROWS = np.zeros(0, dtype=np.int64)
_NO_ROWS.flags.writeable = False


def pd_gains(bandwidth: float, damping: float) -> tuple[float, float]:
    r"""$(K_p, K_d) = (\omega^2, 2\zeta\omega)$ for natural frequency
    ``bandwidth`` $\omega$ (rad/s) and damping ratio ``damping`` $\zeta$."""
    w = positive_float(bandwidth, "bandwidth")
    z = positive_float(damping, "damping")
    return w * w, 2.0 * z * w


def _reference_checked(reference: Any, r: int) -> Any:
    if not callable(getattr(reference, "evaluate", None)):
        raise SettingError("trajectory must have a method evaluate(t) -> (q_d, qdot_d, qddot_d)"
                           f", got {type(reference).__name__}")
    out = reference.evaluate(0.0)
    if len(out) != 3 or any(np.shape(a) != (r,) for a in out):
        raise SettingError(f"trajectory.evaluate(t) must return three arrays of shape ({r},) "
                           f"(one value per tracked position); got shapes "
                           f"{[np.shape(a) for a in out]}")
    return reference


def _is_robot(model: Any) -> bool:
    """Whether ``model`` is a [`RobotModel`][hopfield_id.robots.RobotModel] (read without
    importing the robots extra, which needs Pinocchio)."""
    return not isinstance(model, GrayBoxModel) and callable(
        getattr(model, "full_regressor", None))


@dataclass(frozen=True, eq=False)
class ComputedTorque(ModelSignalNames, AbstractController):
    r"""Computed-torque tracking (module docs) on the loop's estimate, fixed parameters or
    a known schedule.

    Parameters
    ----------
    model : GrayBoxModel or RobotModel
        A mechanical model (position/velocity pairs, accelerations affine in the inputs,
        fully actuated), or a robot (states ``q1..qN, qd1..qN``, inputs ``tau1..tauN``).
    trajectory : object with ``evaluate(t) -> (q_d, qdot_d, qddot_d)``
        The reference, e.g. [`MultisineReference`][hopfield_id.control.MultisineReference]; one
        value
        per position (a robot's ``FourierTrajectory`` has the same method).
    bandwidth : float
        $\omega$ (rad/s), natural frequency of the nominal error dynamics. Keep
        $\omega T_s \ll 1$ (a digital loop adds about half a sample of delay).
    damping : float
        $\zeta$ (1: critically damped).
    theta : None, array_like or callable
        None: certainty equivalence, $\hat\theta$ is the loop's estimate (an
        estimator is required); in
        [`simulate_robot`][hopfield_id.simulation.robot_plant.simulate_robot], which runs no
        estimator, the plant's own parameters at each sample (the payload's once
        attached). An array: a fixed controller on these parameters (e.g. the nominal
        values: the lower bar). A callable ``theta(t)``: the controller knows
        the parameters over time (e.g. the true schedule: the upper bar). For a robot the
        array or schedule gives the *full* parameters (``model.n_full``, e.g.
        ``model.theta_full_nominal``); the loop's estimate is in base parameters.
    label : str, optional
        Default ``"ce"``, ``"fixed"`` or ``"scheduled"``.
    kp, kd : float or array_like (N,), optional
        Instead of ``bandwidth`` and ``damping``: the gains $K_p$ (1/s²) and
        $K_d$ (1/s), > 0; one per joint for a robot.
    """

    model: Any
    trajectory: Any
    _: dataclasses.KW_ONLY
    bandwidth: float | None = None
    damping: float | None = None
    theta: Any = None
    label: str | None = None
    kp: Any = None
    kd: Any = None

    #: Whether ``model`` is a robot (the law goes through its regressor).
    _robot: bool = internal_field(False)
    #: A robot's Coulomb columns of the full regressor (None without Coulomb friction)
    #: and the joint of each.
    _coulomb: np.ndarray | None = internal_field(None)
    _rows: np.ndarray = internal_field(_NO_ROWS)
    #: A gray-box model's structure (None for a robot), whether it has one degree of
    #: freedom, and then the state indices of its position and velocity.
    _structure: MechanicalStructure | None = internal_field(None)
    _one: bool = internal_field(False)
    _ij: tuple[int, int] = internal_field((0, 0))
    _positions: tuple[str, ...] = internal_field(())
    #: The checked gains (floats for a gray-box model, one per joint for a robot).
    _kp: float | np.ndarray = internal_field(0.0)
    _kd: float | np.ndarray = internal_field(0.0)
    #: The parameters the law uses when they are not the loop's estimate.
    _fixed: np.ndarray | None = internal_field(None)
    _schedule: Callable[[float], Any] | None = internal_field(None)

    def __post_init__(self) -> None:
        robot = _is_robot(self.model)
        set_field(self, "_robot", robot)
        if robot:
            N = self.model.n_joints
            structure = None
            positions = self.model.signals[:N]
            coulomb = self.model.friction_columns("coulomb")
            # A model without Coulomb friction has nothing to feed forward.
            set_field(self, "_coulomb", coulomb if coulomb.size else None)
            set_field(self, "_rows", np.arange(N))
        else:
            structure = MechanicalStructure.of(self.model)
            positions = structure.positions
            set_field(self, "_one", len(structure.positions) == 1)
            set_field(self, "_ij", (int(structure.position_index[0]),
                                    int(structure.velocity_index[0])))
        set_field(self, "_structure", structure)
        set_field(self, "_positions", tuple(positions))
        _reference_checked(self.trajectory, len(positions))
        kp, kd = self._gains_checked(len(positions))
        set_field(self, "_kp", kp)
        set_field(self, "_kd", kd)
        n = self.model.n_full if robot else self.model.n_parameters
        fixed: np.ndarray | None = None
        schedule: Callable[[float], Any] | None = None
        if self.theta is None:
            default = "ce"
        elif callable(self.theta):
            schedule = self.theta
            default = "scheduled"
            th = np.asarray(schedule(0.0), dtype=float).reshape(-1)
            if th.shape != (n,):
                raise SettingError(f"theta(t) must return {n} values; got {th.shape}")
        else:
            fixed = np.asarray(self.theta, dtype=float).reshape(-1)
            if fixed.shape != (n,) or not np.all(np.isfinite(fixed)):
                what = ("the robot's full parameters" if robot
                        else ", ".join(self.model.parameter_names))
                raise SettingError(f"theta must be {n} finite values ({what}); got "
                                   f"{np.asarray(self.theta).tolist()}")
            fixed.flags.writeable = False
            set_field(self, "theta", fixed)
            default = "fixed"
        set_field(self, "_fixed", fixed)
        set_field(self, "_schedule", schedule)
        if self.label is None:
            set_field(self, "label", default)
        elif not isinstance(self.label, str) or not self.label:
            raise SettingError(f"label must be a non-empty string, got {self.label!r}")

    def _gains_checked(self, r: int) -> tuple[float | np.ndarray, float | np.ndarray]:
        """$(K_p, K_d)$ from exactly one of (bandwidth, damping) and (kp, kd)."""
        bandwidth, damping = self.bandwidth, self.damping
        no_band = bandwidth is None and damping is None
        no_gain = self.kp is None and self.kd is None
        if bandwidth is not None and damping is not None and no_gain:
            kp, kd = pd_gains(bandwidth, damping)
            set_field(self, "bandwidth", float(bandwidth))
            set_field(self, "damping", float(damping))
            if self._robot:
                return joint_vector(kp, r, "kp"), joint_vector(kd, r, "kd")
            return kp, kd
        if self.kp is None or self.kd is None or not no_band:
            raise SettingError("give the gains as bandwidth= and damping=, or as kp= and kd=")
        if not self._robot:
            return positive_float(self.kp, "kp"), positive_float(self.kd, "kd")
        kp_j, kd_j = joint_vector(self.kp, r, "kp"), joint_vector(self.kd, r, "kd")
        if np.any(kp_j <= 0) or np.any(kd_j <= 0):
            raise SettingError(f"kp and kd must be > 0, got kp={kp_j}, kd={kd_j}")
        set_field(self, "kp", kp_j)
        set_field(self, "kd", kd_j)
        return kp_j, kd_j

    # -- the interface ------------------------------------------------------------------
    @property
    def structure(self) -> MechanicalStructure | None:
        """Positions, velocities and the affine input structure of the model (None for a
        robot, whose law goes through its regressor)."""
        return self._structure

    @property
    def state_names(self) -> tuple[str, ...]:
        """The model's states (``q1..qN, qd1..qN`` for a robot)."""
        if self._robot:
            return tuple(self.model.signals[: 2 * self.model.n_joints])
        return tuple(self.model.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        """The model's inputs (``tau1..tauN`` for a robot)."""
        if self._robot:
            return tuple(self.model.signals[3 * self.model.n_joints:])
        return tuple(self.model.inputs)

    @property
    def gains(self) -> tuple[Any, Any]:
        """$(K_p, K_d)$ in 1/s² and 1/s (arrays, one per joint, for a robot)."""
        return self._kp, self._kd

    @property
    def tracked(self) -> tuple[str, ...]:
        """The positions."""
        return self._positions

    @property
    def needs_estimate(self) -> bool:
        """True for certainty equivalence (``theta=None``)."""
        return self._fixed is None and self._schedule is None

    def reference(self, t: float | np.ndarray) -> np.ndarray:
        """Desired positions at ``t``."""
        return np.asarray(self.trajectory.evaluate(t)[0], dtype=float)

    def init(self) -> np.ndarray:
        """Empty: the law is static."""
        return np.empty(0)

    def fixed_parameters(self) -> np.ndarray | None:
        """``theta`` when it is an array (a robot's full parameters), else None."""
        return self._fixed

    def parameters_at(self, t: float, theta_hat: np.ndarray | None) -> np.ndarray:
        """The parameters the law uses at ``t`` (a robot's full parameters)."""
        if theta_hat is not None and self._fixed is None and self._schedule is None:
            if self._robot:
                full: np.ndarray = self.model.full_from_base(theta_hat)
                return full
            return theta_hat
        if self._fixed is not None:
            return self._fixed
        if self._schedule is not None:
            return np.asarray(self._schedule(t), dtype=float).reshape(-1)
        if theta_hat is None:
            raise SettingError(f"controller {self.label!r} needs the loop's estimate")
        return np.asarray(theta_hat, dtype=float)

    def command(self, state: np.ndarray, t: float, x: np.ndarray,
                theta_hat: np.ndarray | None, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """$u = \\hat M(\\ddot q_d - K_d\\dot e - K_p e) + \\hat h$ (module docs)."""
        if self._robot:
            N = self.model.n_joints
            return self.torque(t, x[:N], x[N:], self.parameters_at(t, theta_hat)), state
        st = self.structure
        assert st is not None
        q_d, qd_d, qdd_d = self.trajectory.evaluate(t)
        theta = self.parameters_at(t, theta_hat)
        kp, kd = self._kp, self._kd
        if self._one:
            # One degree of freedom, in Python floats (the per-sample cost matters).
            i, j = self._ij
            a = float(qdd_d[0]) - kd * (x[j] - qd_d[0]) - kp * (x[i] - q_d[0])
            phi, g = st.affine_terms_1dof(x, theta)
            # G = 0 (e.g. theta3_hat = 0) has no inverse: report a non-finite input instead
            # of raising, so the loop records where it was lost.
            u = np.array([(a - phi) / g if g != 0.0 else math.nan])
        else:
            phi_v, G = st.affine_terms(x, theta)
            a_v = qdd_d - kd * (x[st.velocity_index] - qd_d) - kp * (x[st.position_index] - q_d)
            try:
                u = np.linalg.solve(G, a_v - phi_v)
            except np.linalg.LinAlgError:
                u = np.full(G.shape[0], math.nan)
        return u, state

    def torque(self, t: float, q: np.ndarray, qd: np.ndarray,
               theta_full: np.ndarray) -> np.ndarray:
        r"""A robot's torque $Y(q, \dot q, \ddot q_r)\,\bar\theta$ with the full
        parameters ``theta_full`` (n_full,) and the Coulomb columns at the desired velocity
        (module docs): the per-sample path of a certainty-equivalence loop whose estimate
        changes every sample (``model.full_from_base(theta_hat)``)."""
        if not self._robot:
            raise SettingError("torque(t, q, qd, theta_full) is the law of a RobotModel; "
                               "use command() for a gray-box model")
        q_d, qd_d, qdd_d = self.trajectory.evaluate(t)
        qdd_r = qdd_d + self._kd * (qd_d - qd) + self._kp * (q_d - q)
        Y: np.ndarray = self.model.full_regressor(q, qd, qdd_r)
        if self._coulomb is not None:
            Y[self._rows, self._coulomb] = np.sign(qd_d)
        tau: np.ndarray = Y @ theta_full
        return tau

    def describe(self) -> dict[str, Any]:
        """Settings, JSON-serialisable."""
        kp, kd = self.gains
        if self._robot:
            kp, kd = kp.tolist(), kd.tolist()
        th: Any = None
        if self._fixed is not None:
            th = self._fixed.tolist()
        elif self._schedule is not None:
            sch = self._schedule
            th = sch.describe() if hasattr(sch, "describe") else repr(sch)
        reference = self.trajectory
        return {"controller": "ComputedTorque", "label": self.label,
                "law": "u = M_hat (qdd_d - Kd e_dot - Kp e) + h_hat",
                "model": self.model.name, "bandwidth_rad_s": self.bandwidth,
                "damping": self.damping, "kp": kp, "kd": kd,
                "parameters": "loop estimate (certainty equivalence)" if th is None else th,
                "reference": reference.describe() if hasattr(reference, "describe")
                else repr(reference)}
