r"""The robot plant: a [`RobotModel`][hopfield_id.robots.RobotModel] with true parameters, friction
and a payload change, integrated and sampled.

[`RobotPlant`][hopfield_id.simulation.robot_plant.RobotPlant] is an
[`AbstractPlant`][hopfield_id.simulation.closed_loop.AbstractPlant]: bound
to the sample times of a run
([`RobotPlant.sample`][hopfield_id.simulation.robot_plant.RobotPlant.sample]) it records a sample
and advances
the state one sample with the torque held, as
[`simulate_closed_loop`][hopfield_id.simulation.closed_loop.simulate_closed_loop] asks of every
plant.
[`simulate_robot`][hopfield_id.simulation.robot_plant.simulate_robot] is the open-loop driver over
the same sampled plant (a torque law
of time, or a digital controller held between samples); its measurement is
[`MeasurementNoise`][hopfield_id.simulation.measure.MeasurementNoise].

The plant is

$$
M(q)\ddot q + C(q, \dot q)\dot q + g(q) + \tau_f = \tau, \qquad
\tau_{f,j} = F_{v,j}\dot q_j + F_{c,j}\,\mathrm{sign}(\dot q_j) + o_j ,
$$

with $\ddot q$ from Pinocchio's articulated-body algorithm (``pinocchio.aba``) while
every joint slides.

**Coulomb friction: event treatment, with stiction.** The sign is a *mode*, held fixed
during an integration step, so the right-hand side is smooth there and the step keeps its
order. After each step the simulator checks for mode changes, locates the earliest one to
1e-13 of the step by root finding (`scipy.optimize.brentq` on re-integrated
sub-steps), integrates exactly to it, switches and continues:

* a sliding joint whose velocity reaches 0 is set to $\dot q_j = 0$ and then either
  sticks or slides on in the direction of the net torque. It sticks when the friction torque
  needed to hold it, $\lambda_j$, satisfies $|\lambda_j| \le F_{c,j}$;
* a stuck joint has $\dot q_j = \ddot q_j = 0$; the other joints follow
  $M_{FF}\ddot q_F = (\tau - h - \tau_f)_F$ ($h$ from ``pinocchio.nle``,
  $M$ from ``pinocchio.crba``), and the joint breaks away when $|\lambda_j|$
  exceeds $F_{c,j}$, with
  $\lambda_S = (\tau - h - o)_S - M_{SF}\ddot q_F$.

This was chosen over a smooth $\tanh(\dot q/v_s)$: a smooth law would make the
simulated torques differ from the regression model $F_c\,\mathrm{sign}(\dot q)$ near
every reversal, and would make the ODE stiff (slope $F_c/v_s$) exactly where small
links have small inertia. With events, every *sliding* sample of a record satisfies
$\tau_k = Y(q_k, \dot q_k, \ddot q_k)\,\theta$ exactly; samples of stuck joints do not
(their friction is $\lambda_j$, not $F_c\,\mathrm{sign}(0) = 0$) and are flagged in
`RobotRecord.stuck`.

**Integrator: classical RK4 with a fixed step.** Samples are needed on a fixed grid and
the rigid-body dynamics of an arm without joint elasticity is not stiff, so an explicit
fixed-step method is adequate; RK4 is fourth order (shown in the tests by the fitted slope
of error against step) where semi-implicit Euler is first order, at four ABA calls
(about 4 µs each) per step. ``substeps`` steps are taken per sample period.

**Torques.** Either an open-loop law ``torque(t)``, evaluated at every RK4 stage, or a
feedback ``controller(t, q, qd)``, evaluated at the sample instants and held until the next
one (a digital controller with a zero-order hold): a callable, or an
[`AbstractController`][hopfield_id.simulation.closed_loop.AbstractController] such as
[`hopfield_id.control.ComputedTorque`][] on fixed parameters. The controller sees the
exact state; the measurement noise
([`MeasurementNoise`][hopfield_id.simulation.measure.MeasurementNoise])
is a model of the recorded signals.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize

from ..errors import DataError, SettingError
from ..robots._pinocchio import require_pinocchio
from ..robots.model import RobotModel
from .closed_loop import AbstractController, AbstractPlant, AbstractSampledPlant
from .measure import MeasurementNoise, joint_vector
from .plant import sample_times
from .robot_record import RobotRecord

pin = require_pinocchio()

__all__ = [
    "PayloadChange",
    "RobotPlant",
    "RobotRecord",
    "simulate_robot",
]

# Event location: relative tolerance on the step fraction, and the budget of mode changes
# within one step, 4 per joint with Coulomb friction and shared by them, before the
# simulation is declared Zeno-like. A joint's genuine sequence within a step is a
# breakaway, a stop and a stick or a reversal; a joint that sticks or breaks away
# changes the holding torques of the others, so a cascade from rest involves every joint
# (more than 16 changes within one 0.25 ms step of the Panda's warm closed loop at
# 1 kHz), while chatter never ends.
_EVENT_XTOL = 1e-13
_MAX_EVENTS_PER_JOINT = 4


@dataclass(frozen=True)
class PayloadChange:
    r"""A rigid payload grasped by the last link at ``time``.

    Attributes
    ----------
    time : float
        $t_c$ (s); the payload is attached from then on.
    mass : float
        Mass (kg), > 0.
    com : array_like (3,)
        Centre of mass in the last joint's frame (m).
    inertia : array_like (3, 3)
        Rotational inertia about the centre of mass (kg m²), symmetric positive
        semi-definite with the triangle inequalities of a physical body.
    """

    time: float
    mass: float
    com: Any
    inertia: Any

    def __post_init__(self) -> None:
        for field in ("time", "mass"):
            v = getattr(self, field)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise SettingError(f"PayloadChange.{field} must be a finite number, got {v!r}")
        if not self.mass > 0:
            raise SettingError(f"PayloadChange.mass must be > 0, got {self.mass!r}")
        com = np.asarray(self.com, dtype=float).reshape(-1)
        inertia = np.asarray(self.inertia, dtype=float)
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise SettingError(f"PayloadChange.com must be 3 finite numbers, got {self.com!r}")
        if inertia.shape != (3, 3) or not np.allclose(inertia, inertia.T, atol=1e-12):
            raise SettingError("PayloadChange.inertia must be a symmetric 3x3 matrix")
        ev = np.linalg.eigvalsh(inertia)
        tol = 1e-12 * max(1.0, ev.max())
        if ev.min() < -tol or 2 * ev.max() > ev.sum() + tol:
            raise SettingError(
                f"PayloadChange.inertia has principal moments {ev}; a body needs them >= 0 and "
                "each at most the sum of the other two"
            )
        object.__setattr__(self, "com", com)
        object.__setattr__(self, "inertia", inertia)

    def spatial_inertia(self) -> Any:
        """The payload as a ``pinocchio.Inertia`` in the last joint's frame."""
        return pin.Inertia(float(self.mass), self.com, self.inertia)

    def parameters(self) -> np.ndarray:
        """Its 10 inertial parameters (Pinocchio's order) in the last joint's frame."""
        return np.asarray(self.spatial_inertia().toDynamicParameters(), dtype=float)



class RobotPlant(AbstractPlant):
    """The simulated robot: a [`RobotModel`][hopfield_id.robots.RobotModel]'s kinematics with true
    parameters.

    States are the joint positions and velocities (``q1..qN, qd1..qN``), inputs the joint
    torques (``tau1..tauN``); measured signals are the model's ``signals``.

    Parameters
    ----------
    model : RobotModel
        Kinematics, joint layout and the parameter layout of the truth.
    links : array_like (N, 10), optional
        True inertial parameters per link (Pinocchio's order), default the URDF's. They must
        describe physical bodies (``pinocchio.Inertia.FromDynamicParameters``).
    viscous, coulomb, offset : float or array_like (N,), optional
        True friction; default the URDF's ``damping``, ``friction`` and 0. A kind the model
        does not carry must be left at None (the truth would not be representable).
    substeps : int, optional
        RK4 steps per sample period of
        [`sample`][hopfield_id.simulation.robot_plant.RobotPlant.sample] (the closed loop's plant);
        required
        there, [`simulate_robot`][hopfield_id.simulation.robot_plant.simulate_robot] takes its own.
    payload : PayloadChange, optional
        The payload [`sample`][hopfield_id.simulation.robot_plant.RobotPlant.sample] attaches
        ([`simulate_robot`][hopfield_id.simulation.robot_plant.simulate_robot] takes its own).
    """

    def __init__(
        self,
        model: RobotModel,
        *,
        links: Any = None,
        viscous: Any = None,
        coulomb: Any = None,
        offset: Any = None,
        substeps: int | None = None,
        payload: PayloadChange | None = None,
    ) -> None:
        if not isinstance(model, RobotModel):
            raise SettingError(f"model must be a RobotModel, got {type(model).__name__}")
        self.model = model
        N = model.n_joints
        given = {"viscous": viscous, "coulomb": coulomb, "offset": offset}
        values = {}
        for kind, v in given.items():
            if kind not in model.friction:
                if v is not None:
                    raise SettingError(
                        f"{kind}= was given but the model has no {kind} friction "
                        f"(friction={model.friction}); add it to the model"
                    )
                values[kind] = np.zeros(N)
            else:
                default = model.friction_nominal[kind]
                values[kind] = joint_vector(default if v is None else v, N, kind,
                                             nonnegative=kind != "offset")
        self.viscous, self.coulomb, self.offset = (values[k] for k in
                                                   ("viscous", "coulomb", "offset"))
        self.links = np.array(model.link_parameters_nominal if links is None else links,
                              dtype=float)
        if self.links.shape != (N, 10):
            raise SettingError(f"links must have shape ({N}, 10), got {self.links.shape}")
        self._before = pin.Model(model.pinocchio_model)
        for i in range(N):
            self._before.inertias[i + 1] = pin.Inertia.FromDynamicParameters(self.links[i])
        self._has_coulomb = self.coulomb > 0
        if substeps is not None:
            _check_substeps(substeps)
        if payload is not None and not isinstance(payload, PayloadChange):
            raise SettingError(f"payload must be a PayloadChange, got {type(payload).__name__}")
        self.substeps = substeps
        self.payload = payload

    @property
    def state_names(self) -> tuple[str, ...]:
        """``q1..qN, qd1..qN``, the order of the state ``x``."""
        return self.model.signals[: 2 * self.model.n_joints]

    @property
    def input_names(self) -> tuple[str, ...]:
        """``tau1..tauN``."""
        return self.model.signals[3 * self.model.n_joints:]

    def sample(self, t: np.ndarray) -> AbstractSampledPlant:
        """Bind the plant to the regular sample times ``t`` (``t_k = k T_s``), with
        `substeps` and `payload`."""
        if self.substeps is None:
            raise SettingError("RobotPlant.sample needs the plant's substeps; give "
                               "RobotPlant(..., substeps=<RK4 steps per sample>)")
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or t.size < 2 or t[0] != 0.0:
            raise SettingError("sample times must be a 1-D regular grid k * T_s from 0")
        Ts = float(t[1] - t[0])
        if not np.array_equal(t, np.arange(t.size) * Ts):
            raise SettingError("sample times must be a regular grid k * T_s from 0")
        return _SampledRobot(self, Ts, t.size, self.substeps, self.payload)

    def regression_sample(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(Y_b(q, qd, qdd), tau)`` of one measured row ``z = (q, qd, qdd, tau)``."""
        N = self.model.n_joints
        return self.model.regressor(z[:N], z[N:2 * N], z[2 * N:3 * N]), z[3 * N:].copy()

    def describe(self) -> dict[str, Any]:
        """Settings, JSON-serialisable."""
        return {"plant": "RobotPlant", "model": self.model.name, "substeps": self.substeps,
                "integrator": "classical RK4 with Coulomb friction events",
                "payload_time": None if self.payload is None else self.payload.time}

    def theta_full(self, payload: PayloadChange | None = None) -> np.ndarray:
        """True full parameter vector in the model's layout (with ``payload`` attached)."""
        kw = {k: getattr(self, k) for k in self.model.friction}
        return self.model.full_parameters(
            links=self.links, payload=None if payload is None else payload.parameters(), **kw)

    def _with_payload(self, payload: PayloadChange) -> Any:
        m = pin.Model(self._before)
        last = m.njoints - 1
        m.inertias[last] = m.inertias[last] + payload.spatial_inertia()
        return m


class _Integrator:
    """RK4 with friction modes and event location (see the module docstring)."""

    def __init__(self, plant: RobotPlant) -> None:
        self.plant = plant
        self.model = plant.model
        self.set_model(plant._before)
        self.fv, self.fc, self.off = plant.viscous, plant.coulomb, plant.offset
        self.coulomb = plant._has_coulomb

    def set_model(self, pm: Any) -> None:
        self.pm = pm
        self.pd = pm.createData()

    def accel(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, s: np.ndarray,
              stuck: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Acceleration and, with stuck joints, the holding friction on all joints."""
        f = tau - self.fv * qd - self.fc * s - self.off
        qp = self.model.pin_configuration(q)
        if not stuck.any():
            return pin.aba(self.pm, self.pd, qp, qd, f), None
        M = pin.crba(self.pm, self.pd, qp)
        # Older Pinocchio releases fill only the upper triangle; a no-op on a full matrix.
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nle(self.pm, self.pd, qp, qd)
        free = ~stuck
        qdd = np.zeros_like(q)
        rhs = f - h
        if free.any():
            qdd[free] = np.linalg.solve(M[np.ix_(free, free)], rhs[free])
        lam = rhs - M @ qdd  # on stuck joints: the friction that holds them
        return qdd, lam

    def rk4(self, t: float, q: np.ndarray, qd: np.ndarray, h: float, law: Callable,
            s: np.ndarray, stuck: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a1, _ = self.accel(q, qd, law(t), s, stuck)
        q2, v2 = q + 0.5 * h * qd, qd + 0.5 * h * a1
        a2, _ = self.accel(q2, v2, law(t + 0.5 * h), s, stuck)
        q3, v3 = q + 0.5 * h * v2, qd + 0.5 * h * a2
        a3, _ = self.accel(q3, v3, law(t + 0.5 * h), s, stuck)
        q4, v4 = q + h * v3, qd + h * a3
        a4, _ = self.accel(q4, v4, law(t + h), s, stuck)
        qn = q + h / 6.0 * (qd + 2 * v2 + 2 * v3 + v4)
        vn = qd + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        vn[stuck] = 0.0
        return qn, vn

    def event_values(self, t: float, q: np.ndarray, qd: np.ndarray, law: Callable,
                     s: np.ndarray, stuck: np.ndarray) -> np.ndarray:
        """One value per joint, >= 0 while its mode holds: s_j qd_j (sliding) or
        F_c - |lambda_j| (stuck); +inf for joints without Coulomb friction."""
        g = np.full(q.shape, np.inf)
        sliding = self.coulomb & ~stuck
        g[sliding] = s[sliding] * qd[sliding]
        if stuck.any():
            _, lam = self.accel(q, qd, law(t), s, stuck)
            g[stuck] = self.fc[stuck] - np.abs(lam[stuck])
        return g

    def decide(self, t: float, q: np.ndarray, qd: np.ndarray, law: Callable, s: np.ndarray,
               stuck: np.ndarray, j: int, *, force_stick: bool = False) -> None:
        """New mode of joint ``j`` at zero velocity: stick if friction can hold it."""
        qd[j] = 0.0
        trial = stuck.copy()
        trial[j] = True
        s[j] = 0.0
        _, lam = self.accel(q, qd, law(t), s, trial)
        if force_stick or abs(lam[j]) <= self.fc[j]:
            stuck[j] = True
        else:
            stuck[j] = False
            s[j] = math.copysign(1.0, lam[j])

    def initial_mode(self, t: float, q: np.ndarray, qd: np.ndarray,
                     law: Callable) -> tuple[np.ndarray, np.ndarray]:
        s = np.where(self.coulomb, np.sign(qd), 0.0)
        stuck = np.zeros(q.shape, dtype=bool)
        for j in np.flatnonzero(self.coulomb & (qd == 0)):
            self.decide(t, q, qd, law, s, stuck, int(j))
        return s, stuck

    def _event_at(self, t: float, q: np.ndarray, qd: np.ndarray, span: float, law: Callable,
                  s: np.ndarray, stuck: np.ndarray, j: int, frac: float) -> float:
        """Event value of joint ``j`` after a sub-step of ``frac * span`` from ``(q, qd)``."""
        if frac == 0.0:
            return float(self.event_values(t, q, qd, law, s, stuck)[j])
        qq, vv = self.rk4(t, q, qd, frac * span, law, s, stuck)
        return float(self.event_values(t + frac * span, qq, vv, law, s, stuck)[j])

    @staticmethod
    def _crossing(g: Callable[[float], float], *, sliding: bool) -> tuple[float, bool]:
        """First zero of ``g`` on [0, 1] given ``g(1) < 0``, and whether to force a stick.

        For a sliding joint, ``g(0) == 0`` happens right after it was set sliding from rest:
        the root sought is the later one, bracketed from the first positive value near 0. If
        there is none, the joint does not leave zero velocity in that direction and is held
        instead. For a stuck joint, ``g(0) <= 0`` means it breaks away at once.
        """
        g0 = g(0.0)
        if g0 < 0.0 or (g0 == 0.0 and not sliding):
            return 0.0, False
        left = 0.0
        if g0 == 0.0:
            for k in range(1, 40):
                if g(2.0**-k) > 0.0:
                    left = 2.0**-k
                    break
            else:
                return 0.0, True
        return float(scipy.optimize.brentq(g, left, 1.0, xtol=_EVENT_XTOL)), False

    def step(self, t: float, q: np.ndarray, qd: np.ndarray, h: float, law: Callable,
             s: np.ndarray, stuck: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance by ``h`` (modes updated in place)."""
        remaining = h
        most = _MAX_EVENTS_PER_JOINT * max(1, int(np.count_nonzero(self.coulomb)))
        for _ in range(most):
            qn, vn = self.rk4(t, q, qd, remaining, law, s, stuck)
            if not self.coulomb.any():
                return qn, vn
            g_end = self.event_values(t + remaining, qn, vn, law, s, stuck)
            hit = np.flatnonzero(g_end < 0)
            if hit.size == 0:
                return qn, vn
            # Earliest crossing among the joints whose mode ends within the step.
            best, j_best, force = 1.0, int(hit[0]), False
            for j in hit:
                g = functools.partial(self._event_at, t, q, qd, remaining, law, s, stuck, int(j))
                frac, stick = self._crossing(g, sliding=not stuck[j])
                if frac < best or (frac == best and stick):
                    best, j_best, force = frac, int(j), stick
            dt_event = best * remaining
            if dt_event > 0:
                q, qd = self.rk4(t, q, qd, dt_event, law, s, stuck)
            else:
                q, qd = q.copy(), qd.copy()
            t += dt_event
            remaining -= dt_event
            if stuck[j_best] and not force:
                # Breakaway: |lambda| has just reached F_c, so re-deciding would stick it
                # again at the root; it slides in the direction of the holding torque.
                _, lam = self.accel(q, qd, law(t), s, stuck)
                stuck[j_best] = False
                s[j_best] = math.copysign(1.0, lam[j_best])
            else:
                self.decide(t, q, qd, law, s, stuck, j_best, force_stick=force)
            if remaining <= 0:
                return q, qd
        raise DataError(
            f"more than {most} friction mode changes within one step at "
            f"t = {t:.6g} s (stick-slip chatter); reduce the step (more substeps) or the "
            "Coulomb friction"
        )


def _check_substeps(substeps: Any) -> int:
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise SettingError(f"substeps must be an integer >= 1, got {substeps!r}")
    return int(substeps)


def _as_torque(value: Any, t: float, N: int) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != (N,) or not np.all(np.isfinite(a)):
        raise DataError(f"the torque at t = {t:.6g} s must be {N} finite numbers, got {a}")
    return a


class _SampledRobot(AbstractSampledPlant):
    """A [`RobotPlant`][hopfield_id.simulation.robot_plant.RobotPlant] bound to the samples ``k
    T_s``, ``k < S``: the friction modes
    and the payload's attachment advance with the run (one object per run)."""

    def __init__(self, plant: RobotPlant, Ts: float, S: int, substeps: int,
                 payload: PayloadChange | None) -> None:
        model = plant.model
        self.N = model.n_joints
        self.Ts, self.S, self.substeps, self.payload = Ts, S, substeps, payload
        self.h = Ts / substeps
        self.integ = _Integrator(plant)
        self.after = None if payload is None else plant._with_payload(payload)
        self.theta_before = plant.theta_full()
        self.theta_after = None if payload is None else plant.theta_full(payload)
        self.attached = payload is not None and payload.time <= 0.0
        if self.attached:
            self.integ.set_model(self.after)
        # The modes are set at k = 0: the initial mode depends on the first torque.
        self.s = self.stuck = np.zeros(0)
        t = np.arange(S) * Ts
        on = np.zeros(S, dtype=bool) if payload is None else t >= payload.time
        before = model.to_base(self.theta_before)
        after = before if self.theta_after is None else model.to_base(self.theta_after)
        self.theta = np.where(on[:, None], after[None, :], before[None, :])

    def record(self, k: int, q: np.ndarray, qd: np.ndarray,
               law: Callable[[float], np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Torque, acceleration and stuck flags at sample ``k`` (``qd`` may be set to an
        exact 0 where a joint starts at rest)."""
        t = k * self.Ts
        integ = self.integ
        if k == 0:
            # A joint starting at rest sticks or not depending on the first torque.
            self.s, self.stuck = integ.initial_mode(t, q, qd, law)
        tau_k = law(t)
        qdd_k, _ = integ.accel(q, qd, tau_k, self.s, self.stuck)
        # At zero velocity the Coulomb torque is not F_c sign(0) = 0 (stuck, or starting to
        # slide from rest): such samples are flagged.
        return tau_k, qdd_k, self.stuck | (integ.coulomb & (qd == 0.0))

    def theta_full_now(self) -> np.ndarray:
        """The plant's full parameters now (the payload once attached)."""
        after = self.theta_after
        return after if self.attached and after is not None else self.theta_before

    def step(self, k: int, q: np.ndarray, qd: np.ndarray,
             law: Callable[[float], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """The state at sample ``k + 1`` from sample ``k`` under ``law``."""
        t, Ts, h, substeps = k * self.Ts, self.Ts, self.h, self.substeps
        payload, integ, s, stuck = self.payload, self.integ, self.s, self.stuck
        for i in range(substeps):
            t0 = t + i * h
            t1 = t + (i + 1) * h if i + 1 < substeps else (k + 1) * Ts
            if payload is not None and not self.attached and t0 < payload.time < t1:
                q, qd = integ.step(t0, q, qd, payload.time - t0, law, s, stuck)
                integ.set_model(self.after)
                self.attached = True
                q, qd = integ.step(payload.time, q, qd, t1 - payload.time, law, s, stuck)
            else:
                q, qd = integ.step(t0, q, qd, t1 - t0, law, s, stuck)
                if payload is not None and not self.attached and payload.time <= t1:
                    integ.set_model(self.after)
                    self.attached = True
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise DataError(
                f"the simulation diverged before t = {(k + 1) * Ts:.6g} s; check the "
                "torque law or reduce the step"
            )
        return q, qd

    def _held(self, k: int, u: np.ndarray) -> Callable[[float], np.ndarray]:
        held = _as_torque(u, k * self.Ts, self.N)

        def law(_t: float) -> np.ndarray:
            return held
        return law

    def signals(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``q, qd, qdd, tau`` at sample ``k`` for the state ``x = (q, qd)`` and torque
        ``u``."""
        N = self.N
        q, qd = x[:N].copy(), x[N:].copy()
        tau, qdd, _ = self.record(k, q, qd, self._held(k, u))
        return np.concatenate((q, qd, qdd, tau))

    def advance(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The state at sample ``k + 1`` with ``u`` held."""
        N = self.N
        q, qd = self.step(k, x[:N].copy(), x[N:].copy(), self._held(k, u))
        return np.concatenate((q, qd))


def simulate_robot(
    plant: RobotPlant,
    *,
    t_end: float,
    sample_period: float,
    substeps: int,
    q0: Any,
    qd0: Any = None,
    torque: Callable[[float], Any] | None = None,
    controller: Callable[[float, np.ndarray, np.ndarray], Any] | AbstractController | None = None,
    payload: PayloadChange | None = None,
    noise: MeasurementNoise | None = None,
) -> RobotRecord:
    """Simulate the plant and record it at a fixed sample period.

    Parameters
    ----------
    plant : RobotPlant
    t_end : float
        Horizon (s); samples at $t_k = k T_s$, $k = 0..\\lfloor t_{end}/T_s\\rfloor$.
    sample_period : float
        $T_s$ (s).
    substeps : int
        RK4 steps per sample period (>= 1); the step is $T_s/$ ``substeps``.
    q0, qd0 : array_like (N,)
        Initial state (``qd0`` default zero).
    torque : callable ``t -> tau``, optional
        Open-loop torque, evaluated at every RK4 stage.
    controller : callable ``(t, q, qd) -> tau`` or AbstractController, optional
        Feedback law, evaluated at the sample instants and held (zero-order hold); an
        [`AbstractController`][hopfield_id.simulation.closed_loop.AbstractController] (e.g.
        [`hopfield_id.control.ComputedTorque`][] on fixed parameters) is asked for its
        ``command`` on the exact state ``(q, qd)``. Exactly one of ``torque`` and
        ``controller`` must be given.
    payload : PayloadChange, optional
        Payload attached at ``payload.time`` (the step containing it is split there).
    noise : MeasurementNoise, optional
        Measurement model of ``q_measured`` and ``tau_measured``.

    Returns
    -------
    RobotRecord

    Raises
    ------
    SettingError
        Bad settings; DataError if the state becomes non-finite or friction chatters.
    """
    if not isinstance(plant, RobotPlant):
        raise SettingError(f"plant must be a RobotPlant, got {type(plant).__name__}")
    model = plant.model
    N = model.n_joints
    Ts = float(sample_period)
    if not 0 < Ts < math.inf:
        raise SettingError(f"sample_period must be finite and > 0, got {sample_period!r}")
    T = float(t_end)
    if not Ts <= T < math.inf:
        raise SettingError(f"t_end must be finite and >= sample_period, got {t_end!r}")
    substeps = _check_substeps(substeps)
    if (torque is None) == (controller is None):
        raise SettingError("give exactly one of torque=(t -> tau) and controller=(t, q, qd -> tau)")
    if payload is not None and not isinstance(payload, PayloadChange):
        raise SettingError(f"payload must be a PayloadChange, got {type(payload).__name__}")
    if noise is not None and not isinstance(noise, MeasurementNoise):
        raise SettingError(f"noise must be a MeasurementNoise, got {type(noise).__name__}")
    q = joint_vector(q0, N, "q0")
    qd = joint_vector(0.0 if qd0 is None else qd0, N, "qd0")
    S = sample_times(T, Ts).size
    sampled = _SampledRobot(plant, Ts, S, substeps, payload)
    feedback: Callable[[float, np.ndarray, np.ndarray], Any] | None
    if isinstance(controller, AbstractController):
        feedback = _feedback_of(controller, plant, Ts, sampled.theta)
    else:
        feedback = controller
    open_loop = None if torque is None else _open_loop(torque, N)
    out = {k: np.empty((S, N)) for k in ("q", "qd", "qdd", "tau")}
    stuck_rec = np.zeros((S, N), dtype=bool)
    theta_rec = np.empty((S, model.n_full))
    for k in range(S):
        t = k * Ts
        if feedback is not None:
            law = _held(_as_torque(feedback(t, q.copy(), qd.copy()), t, N))
        else:
            assert open_loop is not None  # exactly one of torque and controller (above)
            law = open_loop
        tau_k, qdd_k, stuck_rec[k] = sampled.record(k, q, qd, law)
        out["q"][k], out["qd"][k], out["qdd"][k], out["tau"][k] = q, qd, qdd_k, tau_k
        theta_rec[k] = sampled.theta_full_now()
        if k == S - 1:
            break
        try:
            q, qd = sampled.step(k, q, qd, law)
        except DataError as exc:
            if not isinstance(controller, AbstractController):
                raise
            mismatch = _parameter_mismatch(controller, plant)
            if mismatch is None:
                raise
            # The step is not the cause (more substeps diverge alike): the law is.
            raise DataError(f"the simulation diverged before t = {(k + 1) * Ts:.6g} s; "
                            f"{mismatch}") from exc
    q_m, tau_m = (out["q"], out["tau"]) if noise is None else noise.apply(out["q"], out["tau"])
    return RobotRecord(
        t=np.arange(S) * Ts,
        q=out["q"], qd=out["qd"], qdd=out["qdd"], tau=out["tau"],
        q_measured=q_m, tau_measured=tau_m, stuck=stuck_rec, theta_full=theta_rec,
        signal_names=model.signals,
    )


def _held(tau: np.ndarray) -> Callable[[float], np.ndarray]:
    """The law holding ``tau`` over a sample (zero-order hold)."""
    def law(_t: float) -> np.ndarray:
        return tau
    return law


def _open_loop(torque: Callable[[float], Any], N: int) -> Callable[[float], np.ndarray]:
    """The law evaluating the open-loop ``torque`` at every RK4 stage."""
    def law(_t: float) -> np.ndarray:
        return _as_torque(torque(_t), _t, N)
    return law


def _feedback_of(controller: AbstractController, plant: RobotPlant, Ts: float,
                 theta_base: np.ndarray) -> Callable[[float, np.ndarray, np.ndarray], np.ndarray]:
    """``(t, q, qd) -> tau`` of a static controller (a controller with state runs in
    [`simulate_closed_loop`][hopfield_id.simulation.closed_loop.simulate_closed_loop]).

    A controller that takes the loop's estimate gets the plant's own base parameters of
    each sample, ``theta_base`` (S, n): no estimator runs here, and any other default
    would drive the plant on parameters it does not have.
    """
    if tuple(controller.state_names) != plant.state_names or tuple(
            controller.input_names) != plant.input_names:
        raise SettingError(f"controller {controller.label!r} reads states "
                           f"{controller.state_names} and writes inputs "
                           f"{controller.input_names}; the plant has states "
                           f"{plant.state_names} and inputs {plant.input_names}")
    if controller.init().size:
        raise SettingError(f"controller {controller.label!r} has a state (an adaptation "
                           "law): run it in simulate_closed_loop")
    state = controller.init()
    known = controller.needs_estimate

    def feedback(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        theta = theta_base[round(t / Ts)] if known else None
        return controller.command(state, t, np.concatenate((q, qd)), theta, Ts)[0]
    return feedback


def _parameter_mismatch(controller: AbstractController, plant: RobotPlant) -> str | None:
    """The differences between a fixed controller's parameters and the plant's, in words,
    or None when it has no fixed parameters or they are the plant's."""
    fixed = controller.fixed_parameters()
    model = plant.model
    if fixed is None or np.shape(fixed) != (model.n_full,):
        return None
    truth = plant.theta_full()
    names = model.full_parameter_names
    differ = np.flatnonzero(~np.isclose(fixed, truth, rtol=1e-9, atol=1e-12))
    if differ.size == 0:
        return None
    worst = differ[np.argsort(-np.abs(fixed[differ] - truth[differ]), kind="stable")][:6]
    listing = ", ".join(f"{names[j]} {fixed[j]:.4g} (plant {truth[j]:.4g})" for j in worst)
    more = f" and {differ.size - worst.size} more" if differ.size > worst.size else ""
    return (f"controller {controller.label!r} runs on parameters that differ from the "
            f"plant's: {listing}{more}. A computed-torque law on other friction or inertia "
            "than the plant's feeds the difference back (over-compensated viscous friction "
            "acts as negative damping, divided by a light link's inertia); drive the plant "
            "on its own parameters (leave theta out, or theta=plant.theta_full())")
