r"""``hopfield-id example panda --closed-loop``: certainty-equivalence computed torque on the
Franka Panda with a payload grasped mid-run, the controller using the *current* online
estimate. The outputs are `hopfield_id.report.robot_closed_loop`.

**The loop** is [`simulate_closed_loop`][hopfield_id.simulation.closed_loop.simulate_closed_loop] on
the
true robot, [`RobotPlant`][hopfield_id.simulation.robot_plant.RobotPlant] (RK4 with friction
events, the payload attached at $t_c$). At each sample $t_k = kT_s$ the digital
controller reads the exact joint state $(q_k, \dot q_k)$ and

1. forms the regression row of the *last* sample interval (below) and updates the
   estimator's [`Stream`][hopfield_id.estimators._stream.Stream] with it;
2. computes the torque with the estimate $\hat\theta_k$ it now holds (or, with the
   inertia guard below, the last one that passed it),

   $\displaystyle \tau_k = Y(q_k, \dot q_k, \ddot q_{r,k})\,\bar\theta_k, \qquad \ddot q_{r,k} =
   \ddot q_d + K_d(\dot q_d - \dot q_k) + K_p(q_d - q_k),$

   through [`ComputedTorque.torque`][hopfield_id.control.ComputedTorque.torque] (the
   Coulomb columns at the desired velocity), where $\bar\theta_k$ =
   [`RobotModel.full_from_base`][hopfield_id.robots.RobotModel.full_from_base]
   $(\hat\theta_k)$ is the model's own embedding of the base estimate
   ($Y\bar\theta = Y_b\hat\theta$);
3. the loop holds $\tau_k$ over $[t_k, t_{k+1})$ (zero-order hold) and the
   plant integrates the true robot. Nothing else is integrated here: the controller is an
   [`AbstractController`][hopfield_id.simulation.closed_loop.AbstractController] owning the
   estimator
   stream (its rows are the midpoint rows below, not the loop's exact-acceleration rows,
   so the loop itself runs no estimator) and logging what it saw.

**Acceleration, honestly.** The controller never sees $\ddot q$. Over the interval
$[t_{k-1}, t_k]$ the torque $\tau_{k-1}$ was held exactly, so the equation of
motion holds at every instant of it; the row at the interval's midpoint is

$$
\tilde\tau_{k-1} \approx Y_b\Big(\tfrac{q_{k-1} + q_k}{2},\,
\tfrac{\dot q_{k-1} + \dot q_k}{2},\, \tfrac{\dot q_k - \dot q_{k-1}}{T_s}\Big)\,\theta ,
$$

a central difference of the measured velocities (second-order accurate:
$O(T_s^2)$ residual, measured in ``summary["row_residual"]``), with
$\tilde\tau_{k-1}$ the held torque plus the measurement noise of
[`PandaSetup`][hopfield_id.studies.robot_scenarios.PandaSetup] (1 % of each joint's RMS torque,
seeded; the state is exact, as in the open-loop example). The row becomes available at
$t_k$: the estimate used for $\tau_k$ holds every interval up to
$t_k$, i.e. the data lag the torque by one sample (half a sample on average).
A joint whose velocity is 0 at either end of the interval or changes sign within it
(a reversal or stiction: Coulomb friction is not $F_c\,\mathrm{sign}(\dot q)$ over
it) gets a zero row, as [`robot_record`][hopfield_id.simulation.robot_record.robot_record] zeroes
stuck
joints. Filtered offline derivatives (``butterworth``, ``savgol``) are zero-phase, i.e.
non-causal, and cannot be used in a loop.

**Estimators.** Those of ``example panda``
([`design_estimators`][hopfield_id.studies.robot_example.design_estimators], every setting by its
rule),
designed from the open-loop estimation run of the same setup (the nominal computed-torque
controller: an identification experiment before the loop is closed); the equations are
scaled by that run's RMS torque per joint, as there. All start at
[`start_inside`][hopfield_id.studies.robot_scenarios.start_inside].

**Controllers compared** (`CONTROLLERS`): ``fixed_nominal``, the URDF parameters,
no payload (the lower bar, the controller of the open-loop example); ``fixed_true``, the
true parameters, switched to the true ones with the payload at the grasp (the upper bar:
its error is the zero-order hold's and the friction feed-forward's, no parameter error);
``ce_recommended``, ``ce_rls`` and ``ce_hopfield``, certainty equivalence with the
recommended estimator ([`recommended_estimator`][hopfield_id.estimators.recommended_estimator], the
registry's ``recommended``), RLS and the Hopfield network, warm and ``_cold``, each with
the inertia guard and ``_unguarded`` without it; ``ce_consistent_unguarded`` and
``ce_consistent_cold_unguarded``, the physically consistent estimator
([`ConsistentEquivalence`][hopfield_id.studies.robot_closed_loop.ConsistentEquivalence]:
every estimate a realisable robot, no guard; told of the grasp, when it forgets the
last link and keeps the rest (`PandaClosedLoop.announce_grasp`; not told, it forgets
with the memory `CONSISTENT_MEMORY`); prior weight
[`consistent_prior_weight`][hopfield_id.studies.robot_closed_loop.consistent_prior_weight]);
``ce_consistent_detect_unguarded`` and ``ce_consistent_detect_cold_unguarded``, the same
estimator never told of the grasp and without forgetting, which finds it from its
residuals and releases the last link at the alarm
([`PhysicallyConsistentLS`][hopfield_id.estimators.consistent.PhysicallyConsistentLS]'s
``changeable``, a window of `DETECTION_DELAY`).

**Inertia guard**
([`CertaintyEquivalence`][hopfield_id.studies.robot_closed_loop.CertaintyEquivalence],
``inertia_margin``): step 2 uses the
newest estimate only if its inertia matrix at $q_k$ passes
$\mathrm{sym}\,\hat M(q_k) - \mu M_0(q_k) \succ 0$
([`inertia_passes`][hopfield_id.studies.robot_closed_loop.inertia_passes],
$M_0$ the URDF's, $\mu$ = `INERTIA_MARGIN`), else the last accepted
estimate if it passes there, else the URDF parameters; the estimator is not changed.

**Metrics** ([`loop_metrics`][hopfield_id.studies.robot_closed_loop.loop_metrics]), per joint and
overall (the RMS over all joints):
tracking RMS of $e = q - q_d$ before $[0, t_c)$ and after
$[t_c, t_{end}]$ the grasp and over the last $T_w$ seconds; peak
$|e|$ after the grasp; control effort $\mathrm{RMS}(\tau)$; payload mass from
the estimate's change since the grasp
([`payload_mass_track`][hopfield_id.studies.robot_example.payload_mass_track]) and its relative
error at
the end; box-normalised parameter error at the end; the fraction of samples with an
estimate outside the box; the smallest eigenvalue of $M^{-1}\hat M$ and that of
$\mathrm{sym}\,\hat M = \tfrac12(\hat M + \hat M^\top)$ (kg m², > 0 exactly when the
controller's inertia is positive definite) of what the controller used and of the
estimates, over the run; the guard's counts; ``stable``: the run completed
with finite signals and $\max|e|$ below `PandaClosedLoop.error_bound`.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from ..errors import DataError, SettingError
from ..estimators.consistent import PhysicallyConsistentLS, pseudo_inertia
from ..progress import tracking
from ..simulation.closed_loop import AbstractController, simulate_closed_loop
from ..simulation.measure import draw_noise
from ..simulation.robot_record import robot_record
from .robot_example import design_estimators, payload_mass_track
from .robot_scenarios import PandaSetup

__all__ = [
    "CONTROLLERS",
    "INERTIA_MARGIN",
    "CertaintyEquivalence",
    "ConsistentEquivalence",
    "FixedParameters",
    "LoopRun",
    "PandaClosedLoop",
    "PandaClosedLoopResult",
    "consistent_prior_weight",
    "inertia_passes",
    "inertia_regressor",
    "loop_metrics",
    "run_loop",
    "run_panda_closed_loop",
]

#: The estimators in the loop, by the controller's stem: the recommended bounded estimator,
#: RLS, the Hopfield network.
_ESTIMATOR_OF = {"ce_recommended": "recommended", "ce_rls": "rls", "ce_hopfield": "hopfield",
                 "ce_consistent": "consistent", "ce_consistent_detect": "consistent_detect"}
_CE = tuple(f"{stem}{cold}" for cold in ("", "_cold") for stem in _ESTIMATOR_OF
            if not stem.startswith("ce_consistent"))
#: The physically consistent estimator's controllers: no guard (every estimate is a robot).
_CONSISTENT = ("ce_consistent_unguarded", "ce_consistent_cold_unguarded")
#: The same estimator never told of the grasp, finding it from its residuals
#: (``PhysicallyConsistentLS.changeable``, the last link).
_DETECTING = ("ce_consistent_detect_unguarded", "ce_consistent_detect_cold_unguarded")
#: The estimators of the consistent controllers.
_CONSISTENT_ESTIMATORS = ("consistent", "consistent_detect")

def _estimator_of(name: str) -> str:
    """Registry name of the estimator of controller ``name`` (``""`` for a fixed one)."""
    stem = name.removesuffix("_unguarded").removesuffix("_cold")
    return _ESTIMATOR_OF.get(stem, "")


#: The controllers compared, in the order of the report: fixed URDF parameters (lower bar),
#: fixed true parameters (upper bar), then certainty equivalence with the recommended
#: estimator, RLS and the Hopfield network, warm (started from the open-loop
#: identification before the grasp) and ``_cold`` (from the box start), each with the
#: inertia guard (``CertaintyEquivalence``) and ``_unguarded`` without it.
CONTROLLERS: tuple[str, ...] = ("fixed_nominal", "fixed_true", *_CE,
                                 *(f"{c}_unguarded" for c in _CE), *_CONSISTENT, *_DETECTING)

#: Memory of the physically consistent estimator in a loop not told of the grasp [s]: the
#: RLS memory of the estimator design (a fifth of the 5 s window in which the payload
#: must be found).
CONSISTENT_MEMORY = 1.0
#: The detection delay the change detector of the ``ce_consistent_detect`` controllers is
#: built for [s]: its window is this many seconds of samples. A controller given the exact
#: payload this late tracks at 1.54x the true-parameter controller's (``--quick``,
#: docs/real-robot.md): about the 1.5x the loop must stay within.
DETECTION_DELAY = 0.02


#: Draws of the setup's link perturbation averaged by `consistent_prior_weight` (fixed
#: seed: the weight is a function of the setup).
PRIOR_DRAWS = 4000


def consistent_prior_weight(panda: PandaSetup) -> float:
    r"""The physically consistent estimator's prior weight $\gamma$ in the loop: the URDF
    prior's weight matched to the setup's noise and to how far its links are from the
    true ones.

    The equations are scaled per joint by the RMS torque $s_j$, so the measured torque's
    noise has the standard deviation $\sigma$ = ``panda.torque_noise`` in every scaled
    output: the objective $\tfrac12\sum_k\|y_k - A_k\theta\|^2 + \gamma\sum_b
    D_{\log\det}(J_b\|J^0_b)$ is $\sigma^2$ times the negative log-posterior of a prior
    $\propto \exp(-\tfrac{\gamma}{\sigma^2}\sum_b D_b)$. The true links differ from the
    URDF's by $P = 5$ independent draws per link (`PandaSetup.true_links`): the mass
    times $U(1 \pm$ ``mass_spread``$)$, each coordinate of the centre of mass plus
    $U(\pm$ ``com_spread``$)$ and the rotational inertia times $U(1 \pm$
    ``inertia_spread``$)$. A Gaussian prior of $P$ independent scalars has the expected
    penalty $E[\sum \delta_i^2/(2 s_i^2)] = P/2$ at its own draws; the divergence prior
    is given the same expected penalty at the setup's draws,

    $$
    \frac{\gamma}{\sigma^2}\,E\Big[\sum_b D_b\Big] = \frac{LP}{2}, \qquad
    \gamma = \frac{LP\,\sigma^2}{2\,E[\sum_b D_b]}
    $$

    for $L$ links,

    $E$ by `PRIOR_DRAWS` draws of each link (seed 0). For a body only scaled by
    $1 + \delta$ (one scalar per link, $P = 1$), $D = 2\delta^2 + O(\delta^3)$ and this
    is the maximum-a-posteriori weight $\sigma^2/(4 s^2)$. The centre-of-mass spread is
    what makes the Panda's divergences large: a 1 cm shift of a light, compact link
    moves its pseudo-inertia far in its own metric ($E[D]$ = 25 for link 2 of 0.65 kg,
    0.055–1.8 for the others, against $2s^2$ = 0.015 for a scaled body), so $\gamma$ =
    6.25e-5 for the setup's 1 % noise and spreads (the scaled-body weight, 3.33e-3, holds
    the estimate 2.6 times the noise level off the data on the open-loop record).

    Parameters
    ----------
    panda : PandaSetup

    Returns
    -------
    float
        $\gamma$ in the units of the squared scaled torques.
    """
    spreads = (float(panda.mass_spread), float(panda.com_spread),
               float(panda.inertia_spread))
    if not all(math.isfinite(v) and v >= 0 for v in spreads) or not any(spreads):
        raise SettingError(f"the setup's mass_spread, com_spread and inertia_spread must be "
                           f"finite, >= 0 and not all 0 for the consistent estimator's prior "
                           f"weight, got {spreads!r}")
    mass_spread, com_spread, inertia_spread = spreads
    rng = np.random.default_rng(0)
    expected = 0.0
    links = np.asarray(panda.model().link_parameters_nominal, dtype=float)
    eye = np.eye(3)
    for row in links:
        m, h = row[0], row[1:4]
        xx, xy, yy, xz, yz, zz = row[4:10]
        origin = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        c = h / m
        about_com = origin - m * ((c @ c) * eye - np.outer(c, c))
        k = PRIOR_DRAWS
        m2 = m * rng.uniform(1 - mass_spread, 1 + mass_spread, k)
        c2 = c + rng.uniform(-com_spread, com_spread, (k, 3))
        inertia = about_com * rng.uniform(1 - inertia_spread, 1 + inertia_spread, k)[:, None,
                                                                                     None]
        cc = np.einsum("ki,ki->k", c2, c2)
        I2 = inertia + m2[:, None, None] * (cc[:, None, None] * eye
                                            - np.einsum("ki,kj->kij", c2, c2))
        pi = np.column_stack([m2, m2[:, None] * c2, I2[:, 0, 0], I2[:, 0, 1], I2[:, 1, 1],
                              I2[:, 0, 2], I2[:, 1, 2], I2[:, 2, 2]])
        M = np.linalg.inv(pseudo_inertia(row)) @ pseudo_inertia(pi)
        sign, logdet = np.linalg.slogdet(M)
        if np.any(sign <= 0):
            raise SettingError("the setup's spreads draw links that are not realisable "
                               "(a pseudo-inertia that is not positive definite): lower "
                               "mass_spread, com_spread or inertia_spread")
        expected += float(np.mean(-logdet + np.trace(M, axis1=1, axis2=2) - 4.0))
    P = 5 * links.shape[0]
    return P * float(panda.torque_noise) ** 2 / (2.0 * expected)

#: Default margin :math:`\mu` of the inertia guard (``CertaintyEquivalence``): an
#: estimate is used only if :math:`\hat M(q) \succeq \mu M_0(q)`, a tenth of the URDF's
#: inertia in every direction (docs/robots.md, "Closed loop", for the choice).
INERTIA_MARGIN: float = 0.1


@dataclass(frozen=True)
class PandaClosedLoop:
    """The closed-loop experiment: the Panda setup and the loop's own settings.

    Attributes
    ----------
    panda : PandaSetup
        Robot, truth, trajectory (the optimised exciting one), gains, sample period,
        horizon, payload and torque noise
        ([`PandaSetup`][hopfield_id.studies.robot_scenarios.PandaSetup]).
    substeps : int
        RK4 steps per sample period: the fewest with which every controller's run is
        simulated at 1 kHz when at most 16 friction mode changes were accepted per step
        (measured). With 1 the fixed true-parameter run stopped at 1 ms with stick-slip
        chatter (its Coulomb feed-forward cancels the friction of joints starting at rest
        exactly); with 2 the warm ``ce_recommended`` runs stopped the same way at 5.0004 s
        (the arm at rest, the estimate's Coulomb feed-forward near the truth's). The
        plant accepts a budget of 4 changes per Coulomb joint, shared (28 here), which the
        warm ``ce_recommended`` runs need in their first step at 1 kHz. The integration error
        is not the reason: 4 instead of 2 steps change the true-parameter run's tracking
        RMS by 1e-11 rad.
    error_bound : float
        A run is stopped as lost when $\\max_j |q_j - q_{d,j}|$ exceeds this (rad).
    noise_seed : int
        Seed of the estimator's torque noise (the same sequence for every estimator).
    inertia_margin : float
        $\\mu$ of the guarded controllers' inertia guard
        ([`CertaintyEquivalence`][hopfield_id.studies.robot_closed_loop.CertaintyEquivalence],
        default `INERTIA_MARGIN`); the ``_unguarded`` ones have none.
    announce_grasp : bool
        The physically consistent controllers are told of the grasp at $t_c$, as
        ``fixed_true`` is switched at it (a robot program knows when it closes its
        gripper): the estimator then forgets what the data said about the last link, which
        the payload joins
        ([`PhysicallyConsistentLS.release`][hopfield_id.estimators.consistent.PhysicallyConsistentLS.release]),
        and keeps everything else, with no forgetting. False: not told, they forget with
        the memory `CONSISTENT_MEMORY` to find the payload.
    """

    panda: PandaSetup = field(default_factory=PandaSetup)
    substeps: int = 4
    error_bound: float = 0.5
    noise_seed: int = 11
    inertia_margin: float = INERTIA_MARGIN
    announce_grasp: bool = True

    def quick(self) -> PandaClosedLoop:
        """The setup's quick version (12 s at 500 Hz, the grasp at 5 s)."""
        return replace(self, panda=self.panda.quick())

    def describe(self) -> dict[str, Any]:
        """Every setting, JSON-serialisable."""
        out = asdict(self)
        out["panda"] = self.panda.describe()
        return out


class _Lost(Exception):
    """Raised inside the simulation by a controller whose tracking error left the bound."""


class _LoggedLoop(AbstractController):
    """What both controllers share: the computed-torque law, the log and the abort. A
    controller of [`simulate_closed_loop`][hopfield_id.simulation.closed_loop.simulate_closed_loop]
    whose
    state is this object (its estimator stream and log) rather than the array the loop
    passes: one object per run."""

    def __init__(self, model: Any, trajectory: Any, *, kp: float, kd: float, samples: int,
                 error_bound: float, label: str = "") -> None:
        from ..control.computed_torque import ComputedTorque

        self.model = model
        # Certainty-equivalence mode: the parameters come with each call of torque().
        self.law = ComputedTorque(model, trajectory, kp=kp, kd=kd)
        self.trajectory = trajectory
        self.error_bound = float(error_bound)
        self.label = label or type(self).__name__
        N = model.n_joints
        self.k = 0
        self.log = {name: np.full((samples, N), np.nan)
                    for name in ("q", "qd", "q_ref", "qd_ref", "tau")}
        self.t = np.full(samples, np.nan)
        self.control_seconds = 0.0

    @property
    def state_names(self) -> tuple[str, ...]:
        """``q1..qN, qd1..qN``."""
        return self.law.state_names

    @property
    def input_names(self) -> tuple[str, ...]:
        """``tau1..tauN``."""
        return self.law.input_names

    @property
    def tracked(self) -> tuple[str, ...]:
        """The joint positions."""
        return self.law.tracked

    @property
    def needs_estimate(self) -> bool:
        """False: a certainty-equivalence controller here owns its estimator."""
        return False

    def reference(self, t: float | np.ndarray) -> np.ndarray:
        """Desired joint positions at ``t``."""
        return np.asarray(self.trajectory.evaluate(t)[0], dtype=float)

    def init(self) -> np.ndarray:
        """Empty: the controller's state is the object itself."""
        return np.empty(0)

    def command(self, state: np.ndarray, t: float, x: np.ndarray,
                theta_hat: np.ndarray | None, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The torque at ``t`` from the exact state ``x = (q, qd)`` (`__call__`)."""
        N = self.model.n_joints
        return self(t, x[:N].copy(), x[N:].copy()), state

    def _parameters(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Torque at sample ``t`` from the state ``(q, qd)``, logged."""
        k = self.k
        theta_full = self._parameters(t, q, qd)
        c0 = time.perf_counter()
        tau = self.law.torque(t, q, qd, theta_full)
        self.control_seconds += time.perf_counter() - c0
        q_d, qd_d, _ = self.trajectory.evaluate(t)
        self.t[k] = t
        for name, v in (("q", q), ("qd", qd), ("q_ref", q_d), ("qd_ref", qd_d), ("tau", tau)):
            self.log[name][k] = v
        self.k = k + 1
        err = float(np.max(np.abs(q - q_d)))
        if not (math.isfinite(err) and np.all(np.isfinite(tau))):
            raise _Lost(f"non-finite state or torque at t = {t:.6g} s")
        if err > self.error_bound:
            raise _Lost(f"tracking error {err:.3g} rad above the bound {self.error_bound:g} "
                        f"rad at t = {t:.6g} s")
        return tau


class FixedParameters(_LoggedLoop):
    """Computed torque with fixed parameters, optionally switched at one instant.

    Parameters
    ----------
    model : RobotModel
    trajectory : JointTrajectory
    kp, kd : float
        Gains (1/s², 1/s).
    theta_full : array_like (n_full,)
        Parameters until ``switch_time``.
    samples : int
        Samples of the run (the log's length).
    error_bound : float
        Abort bound on $\\max_j|e_j|$ (rad).
    theta_after : array_like (n_full,), optional
        Parameters from ``switch_time`` on (the truth with the payload, for the upper bar).
    switch_time : float
        When they take over (s).
    label : str, optional
        Name in the loop's results (default the class name).
    """

    def __init__(self, model: Any, trajectory: Any, *, kp: float, kd: float, theta_full: Any,
                 samples: int, error_bound: float, theta_after: Any = None,
                 switch_time: float = math.inf, label: str = "") -> None:
        super().__init__(model, trajectory, kp=kp, kd=kd, samples=samples,
                         error_bound=error_bound, label=label)
        self.before = np.asarray(theta_full, dtype=float)
        self.after = self.before if theta_after is None else np.asarray(theta_after, float)
        self.switch_time = float(switch_time)

    def _parameters(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        # A sample at the grasp instant already sees the payload (the plant attaches
        # it at the end of the step that reaches it), hence >=, with a rounding margin.
        return self.after if t >= self.switch_time - 1e-9 else self.before


class CertaintyEquivalence(_LoggedLoop):
    r"""Computed torque with the estimator's current estimate (module docs).

    At sample $k \ge 1$ the estimator stream is updated with the midpoint row of
    $[t_{k-1}, t_k]$, scaled per joint,
    $(Y_b(\bar q, \bar{\dot q}, \Delta\dot q/T_s)/s_j,\ \tilde\tau_{k-1,j}/s_j)$, then
    $\tau_k$ is computed with the parameters $\theta^u_k$ the *inertia guard*
    passes.

    **Inertia guard** (``inertia_margin`` $= \mu$). A rigid body's inertia matrix is
    positive definite at every $q$. With $\tau = \hat M\ddot q_r + \hat h$ and
    the robot's $M\ddot q + h = \tau$, the error $e = q - q_d$ obeys

    $$
    \ddot e = -M^{-1}\hat M\,(K_d\dot e + K_p e) + (M^{-1}\hat M - I)\,\ddot q_d
              + M^{-1}(\hat h - h),
    $$

    so the feedback acts through $M^{-1}(q)\hat M(q)$, and an estimate with an
    indefinite $\hat M(q)$ pushes some direction the wrong way. With $W(q)$ of
    [`inertia_regressor`][hopfield_id.studies.robot_closed_loop.inertia_regressor] ($\hat M(q) =
    W(q)\theta$) and $M_0(q) =
    W(q)\theta_0$ the URDF's (physically consistent, so positive definite), an estimate
    $\theta$ *passes at* $q$ iff

    $$
    \tfrac12\big(\hat M(q) + \hat M(q)^\top\big) - \mu M_0(q) \succ 0
    $$

    (a Cholesky factorisation of the 7×7 matrix succeeds), i.e. the smallest generalised
    eigenvalue of $(\hat M, M_0)$ exceeds $\mu$. At each sample the controller
    uses the first that passes at $q_k$ of: the newest estimate
    $\hat\theta_k$; the last estimate it accepted (``held``); the URDF parameters
    $\theta_0$ (``fallback``; they pass for any $\mu < 1$). The estimator
    itself is not touched: it keeps learning from every row. ``None`` switches the guard
    off (plain certainty equivalence: $\theta^u_k = \hat\theta_k$).

    Parameters
    ----------
    model : RobotModel
    trajectory : JointTrajectory
    kp, kd : float
        Gains (1/s², 1/s).
    estimator : AbstractEstimator
        A regression estimator of ``model`` (its ``stream()`` is used).
    sample_period : float
        $T_s$ (s).
    torque_scale : array_like (N,)
        $s_j$, the equations' scale.
    noise_std : array_like (N,)
        Standard deviation of the measured torque's noise (N m); zeros for none.
    seed : int
        Seed of that noise.
    samples : int
        Samples of the run (the log's length).
    error_bound : float
        Abort bound on $\max_j|e_j|$ (rad).
    state : array_like, optional
        The estimator's start state (default its ``init()``, i.e. its ``theta0``).
    inertia_margin : float or None
        $\mu \in [0, 1)$ of the guard (default `INERTIA_MARGIN`); None: no guard.
    label : str, optional
        Name in the loop's results (default the class name).

    Raises
    ------
    SettingError
        ``inertia_margin`` outside $[0, 1)$.
    """

    def __init__(self, model: Any, trajectory: Any, *, kp: float, kd: float, estimator: Any,
                 sample_period: float, torque_scale: Any, noise_std: Any, seed: int,
                 samples: int, error_bound: float, state: Any = None,
                 inertia_margin: float | None = INERTIA_MARGIN, label: str = "") -> None:
        super().__init__(model, trajectory, kp=kp, kd=kd, samples=samples,
                         error_bound=error_bound, label=label)
        if inertia_margin is not None and not 0.0 <= float(inertia_margin) < 1.0:
            raise SettingError(f"inertia_margin must be in [0, 1) or None, got "
                               f"{inertia_margin!r}")
        self.margin = None if inertia_margin is None else float(inertia_margin)
        self.stream = estimator.stream(state)
        self.ts = float(sample_period)
        self.inv_scale = 1.0 / np.asarray(torque_scale, dtype=float)
        self.noise_std = np.asarray(noise_std, dtype=float)
        joints = [str(j) for j in range(model.n_joints)]
        # The torque sensor's noise, one row per interval (row k - 1 at sample k), drawn as
        # every measurement is (draw_noise, sample by sample).
        self.noise = draw_noise(joints, samples, dict(zip(joints, self.noise_std, strict=True)),
                                seed, by="sample")
        self.check_sign = "coulomb" in model.friction
        self.theta = np.full((samples, model.n_parameters), np.nan)
        self.estimates = np.full((samples, model.n_parameters), np.nan)
        self.zero_rows = 0
        self.held = 0
        self.fallback = 0
        self.first_held: float | None = None
        self.estimator_seconds = 0.0
        self.guard_seconds = 0.0
        self._nominal = np.asarray(model.theta_nominal, dtype=float)
        self._accepted: np.ndarray | None = None
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def passes(self, W: np.ndarray, theta: np.ndarray) -> bool:
        """Whether ``theta`` passes the guard at the $q$ of ``W``
        ([`inertia_passes`][hopfield_id.studies.robot_closed_loop.inertia_passes] with the URDF
        parameters and this controller's margin)."""
        assert self.margin is not None
        return inertia_passes(W, theta, self._nominal, self.margin)

    def _guarded(self, t: float, q: np.ndarray, theta: np.ndarray) -> np.ndarray:
        g0 = time.perf_counter()
        W = inertia_regressor(self.model, q)
        if self.passes(W, theta):
            self._accepted = theta
            out = theta
        else:
            if self.first_held is None:
                self.first_held = t
            if self._accepted is not None and self.passes(W, self._accepted):
                self.held += 1
                out = self._accepted
            else:
                self.fallback += 1
                out = self._nominal
        self.guard_seconds += time.perf_counter() - g0
        return out

    def _row(self, regressor: Any, q: np.ndarray, qd: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """The scaled midpoint row of the last interval through ``regressor`` (base or full),
        zero for joints whose Coulomb term changed sign within it."""
        assert self._prev is not None
        q0, v0, tau0 = self._prev
        A = regressor(0.5 * (q0 + q), 0.5 * (v0 + qd), (qd - v0) / self.ts)
        y = tau0 + self.noise[self.k - 1]
        A *= self.inv_scale[:, None]
        y *= self.inv_scale
        if self.check_sign:
            # Coulomb friction is F_c sign(qd) over the interval only if the joint
            # slides the same way throughout it.
            bad = (v0 == 0.0) | (qd == 0.0) | (np.sign(v0) != np.sign(qd))
            if bad.any():
                A[bad] = 0.0
                y[bad] = 0.0
                self.zero_rows += int(bad.sum())
        return A, y

    def _parameters(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        e0 = time.perf_counter()
        if self._prev is not None:
            A, y = self._row(self.model.regressor, q, qd)
            try:
                self.stream.update(A, y, self.ts)
            except DataError as exc:
                raise _Lost(f"the estimator refused the sample at t = {t:.6g} s: {exc}") \
                    from None
        estimate = np.array(self.stream.theta, dtype=float)
        self.estimator_seconds += time.perf_counter() - e0
        theta = estimate if self.margin is None else self._guarded(t, q, estimate)
        self.estimates[self.k] = estimate
        self.theta[self.k] = theta
        theta_full: np.ndarray = self.model.full_from_base(theta)
        return theta_full

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Torque at sample ``t``; remembers the sample for the next row."""
        tau = super().__call__(t, q, qd)
        self._prev = (q, qd, tau)
        return tau


class ConsistentEquivalence(CertaintyEquivalence):
    r"""Computed torque with the physically consistent estimator's current estimate.

    As [`CertaintyEquivalence`][hopfield_id.studies.robot_closed_loop.CertaintyEquivalence] without
    a guard, but the estimator
    ([`PhysicallyConsistentLS`][hopfield_id.estimators.consistent.PhysicallyConsistentLS]) is fed
    the midpoint
    rows of the *full* regressor (its first ``estimator.n`` columns: the payload joins the
    last link) and the torque is computed with its full estimate, a realisable robot at
    every sample, so $\hat M(q) \succ 0$ at every $q$. With ``release_time`` (the grasp
    of an announced change, `PandaClosedLoop.announce_grasp`) the estimator releases its
    last body
    ([`PhysicallyConsistentLS.release`][hopfield_id.estimators.consistent.PhysicallyConsistentLS.release])
    at the first sample after that time, before that sample's row is added. An estimator
    with ``changeable`` (the ``ce_consistent_detect`` controllers) is never told; the
    samples at which it raised an alarm are ``alarm_times``."""

    def __init__(self, model: Any, trajectory: Any, *, estimator: Any, state: Any = None,
                 release_time: float | None = None, **rest: Any) -> None:
        super().__init__(model, trajectory, estimator=_NoStream(), inertia_margin=None,
                         **rest)
        self.consistent = estimator
        self.z = estimator.init() if state is None else np.array(state, dtype=float)
        self._pad = np.zeros(model.n_full - estimator.n)
        # An announced grasp: the last body's coordinates are released before the first
        # row of the robot with the payload (the interval that starts at the grasp). The
        # estimate at the grasp itself is then the one of the samples before it, as for
        # every estimator, and no sample after it is lost.
        self.release_time = release_time
        self.released_at: float | None = None
        self.detecting = getattr(estimator, "changeable", None) is not None
        self.alarm_times: list[float] = []
        self._alarms = self._alarm_count()

    def _alarm_count(self) -> float:
        return float(self.consistent.solver_report(self.z)["alarms"]) if self.detecting else 0.0

    def _parameters(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        e0 = time.perf_counter()
        n = self.consistent.n
        if (self.release_time is not None and self.released_at is None
                and t >= self.release_time + 0.5 * self.ts):
            self.consistent.release(self.z, np.asarray(self.consistent.bodies)[-1])
            self.released_at = t
        if self._prev is not None:
            A, y = self._row(self.model.full_regressor, q, qd)
            self.consistent.update(self.z, A[:, :n], y, self.ts)
            if self.detecting:
                count = self._alarm_count()
                if count > self._alarms:
                    # The alarm was raised by the row of the interval that ended now.
                    self.alarm_times.append(t)
                    self._alarms = count
        full = np.concatenate((self.z[:n], self._pad))
        self.estimator_seconds += time.perf_counter() - e0
        base = self.model.to_base(full)
        self.estimates[self.k] = base
        self.theta[self.k] = base
        return full


class _NoStream:
    """Stands in for a stream-making estimator: the consistent controller steps its own."""

    def stream(self, state: Any) -> None:
        return None


@dataclass(frozen=True)
class LoopRun:
    """One closed-loop run: what the controller saw and did at each sample.

    Attributes
    ----------
    name : str
        One of `CONTROLLERS`.
    t : ndarray (S,)
        Sample times (fewer than planned when the run was lost).
    q, qd, q_ref, qd_ref, tau : ndarray (S, N)
        Joint positions and velocities, their references, the applied (held) torques.
    estimator : str
        Registry name of the estimator in the loop, ``""`` for a fixed controller.
    theta : ndarray (S, n)
        The base parameters each torque was computed with (what the inertia guard passed,
        or the fixed controller's parameters through
        [`RobotModel.to_base`][hopfield_id.robots.RobotModel.to_base]).
    estimate : ndarray (S, n)
        The estimator's estimate at each sample (``theta`` for a fixed controller; equal to
        ``theta`` without a guard).
    payload_mass : ndarray (S,)
        $\\hat m_p$ from the estimate's change since the grasp; NaN before it and for
        fixed controllers.
    theta_true : ndarray (S, n)
        True base parameters.
    status, message : str
        ``"completed"``, ``"lost"`` (error bound, non-finite signals, a refused sample) or
        ``"diverged"`` (the simulator's error), and what happened.
    us_per_sample : dict
        Seconds per sample in microseconds: ``controller`` (the torque law),
        ``estimator`` (row, update and readout), ``guard`` (the inertia guard's
        [`inertia_regressor`][hopfield_id.studies.robot_closed_loop.inertia_regressor] and Cholesky
        factorisations) and ``loop`` (everything,
        the plant's integration included).
    zero_rows : int
        Joint rows zero-weighted (reversals, stiction).
    guard : dict
        The inertia guard's record (empty without one): ``margin`` $\\mu$,
        ``held`` (samples that used the last accepted estimate), ``fallback`` (samples that
        used the URDF parameters), ``first_rejected`` (time of the first rejected estimate,
        s, or None).
    joints : tuple of str
        Joint labels ``1..N``.
    alarm_times : tuple of float or None
        The samples (s) at which a change-detecting estimator raised an alarm and released
        its changeable coordinates; None for every other controller.
    """

    name: str
    estimator: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    tau: np.ndarray
    theta: np.ndarray
    estimate: np.ndarray
    payload_mass: np.ndarray
    theta_true: np.ndarray
    status: str
    message: str
    us_per_sample: dict[str, float]
    zero_rows: int
    guard: dict[str, Any]
    joints: tuple[str, ...]
    alarm_times: tuple[float, ...] | None = None

    @property
    def error(self) -> np.ndarray:
        """Position tracking error $q - q_d$, (S, N)."""
        return self.q - self.q_ref

    @property
    def velocity_error(self) -> np.ndarray:
        """Velocity tracking error $\\dot q - \\dot q_d$, (S, N)."""
        return self.qd - self.qd_ref

    def to_dataframe(self) -> pd.DataFrame:
        """One row per sample: ``t``, ``q_ref.j``, ``qd_ref.j``, ``error.q.j``,
        ``error.qd.j``, ``tau.j`` for every joint ``j`` and ``payload_mass_estimate``."""
        data: dict[str, np.ndarray] = {"t": self.t}
        for label, arr in (("q_ref", self.q_ref), ("qd_ref", self.qd_ref),
                           ("error.q", self.error), ("error.qd", self.velocity_error),
                           ("tau", self.tau)):
            for j, name in enumerate(self.joints):
                data[f"{label}.{name}"] = arr[:, j]
        data["payload_mass_estimate"] = self.payload_mass
        return pd.DataFrame(data)


def _rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(x**2))) if x.size else None


def _rms_joints(x: np.ndarray) -> list[float] | None:
    return np.sqrt(np.mean(x**2, axis=0)).tolist() if x.shape[0] else None


def inertia_regressor(model: Any, q: np.ndarray) -> np.ndarray:
    r"""The inertia matrix's regressor at ``q``: $W(q)$, shape (N, N, n), with
    $\hat M(q) = W(q)\,\theta$ for any base parameters $\theta$.

    Column $j$ of $M$ is what the base regressor gives for a unit acceleration
    of joint $j$ at rest, minus its value at rest,

    $$
    W_{:,j,:}(q) = Y_b(q, 0, e_j) - Y_b(q, 0, 0),
    $$

    since $Y_b(q, 0, \ddot q)\theta = M(q)\ddot q + g(q) + f_0$ (at rest the
    velocity terms and viscous and Coulomb friction vanish; gravity $g$ and the offset
    $f_0$ cancel). $N + 1$ calls of
    [`RobotModel.regressor`][hopfield_id.robots.RobotModel.regressor]; no regressor code is
    repeated.

    Parameters
    ----------
    model : RobotModel
    q : ndarray (N,)
        Joint positions.

    Returns
    -------
    ndarray (N, N, n)
        ``W[i, j, :] @ theta`` is $M_{ij}(q)$.
    """
    q = np.asarray(q, dtype=float)
    N = q.shape[0]
    z = np.zeros(N)
    g = model.regressor(q, z, z)
    return np.stack([model.regressor(q, z, e) - g for e in np.eye(N)], axis=1)


def inertia_passes(W: np.ndarray, theta: np.ndarray, reference: np.ndarray,
                   margin: float) -> bool:
    r"""The inertia guard's test
    ([`CertaintyEquivalence`][hopfield_id.studies.robot_closed_loop.CertaintyEquivalence]):
    $\tfrac12(\hat M + \hat M^\top) - \mu M_0 \succ 0$ at one $q$.

    Parameters
    ----------
    W : ndarray (N, N, n)
        [`inertia_regressor`][hopfield_id.studies.robot_closed_loop.inertia_regressor] at $q$.
    theta : ndarray (n,)
        The base parameters tested, $\hat M = W\theta$.
    reference : ndarray (n,)
        Base parameters of the reference $M_0 = W\theta_0$ (the URDF's).
    margin : float
        $\mu \ge 0$.

    Returns
    -------
    bool
        Whether the Cholesky factorisation of the N×N matrix succeeds (equivalently the
        smallest generalised eigenvalue of $(\mathrm{sym}\,\hat M, M_0)$ exceeds
        $\mu$, for $M_0 \succ 0$).
    """
    Mh = W @ theta
    A = 0.5 * (Mh + Mh.T) - margin * (W @ reference)
    try:
        np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        return False
    return True


def _mass_matrix(model: Any, q: np.ndarray, theta: np.ndarray) -> np.ndarray:
    r"""$M(q)$ of base parameters ``theta``
    ([`inertia_regressor`][hopfield_id.studies.robot_closed_loop.inertia_regressor])."""
    return inertia_regressor(model, q) @ np.asarray(theta, dtype=float)


def _inertia_minima(run: LoopRun, model: Any, points: int = 400,
                    theta: np.ndarray | None = None) -> tuple[float | None, float | None]:
    r"""Over the run (at most ``points`` samples, evenly spread, and the last): the
    smallest generalised eigenvalue of $(\hat M(q), M(q))$ and the smallest eigenvalue
    of $\mathrm{sym}\,\hat M(q) = \tfrac12(\hat M + \hat M^\top)$ (kg m²).

    The ratio is 1 when the controller's inertia is right; the closed-loop error obeys
    $\ddot e + K_d\dot e + K_p e = 0$ only through $M^{-1}\hat M$, and a value <= 0
    means $\hat M$ is not positive definite there, i.e. the computed-torque feedback
    pushes some direction the wrong way. The eigenvalue is the same test without the
    truth: it is > 0 exactly when $\mathrm{sym}\,\hat M(q) \succ 0$ (its sign is the
    ratio's), and its size is how far the estimate is from an indefinite inertia in
    absolute units. ``theta`` (default ``run.theta``, what the controller used) may be
    ``run.estimate``. ``(None, None)`` for an empty run."""
    import scipy.linalg

    if not run.t.size:
        return None, None
    idx = np.unique(np.r_[np.arange(0, run.t.size, max(1, run.t.size // points)),
                          run.t.size - 1])
    ratio = eig = math.inf
    for k in idx:
        Mh = _mass_matrix(model, run.q[k], (run.theta if theta is None else theta)[k])
        Mt = _mass_matrix(model, run.q[k], run.theta_true[k])
        Mh = 0.5 * (Mh + Mh.T)  # symmetric to rounding; eigh wants it exactly
        Mt = 0.5 * (Mt + Mt.T)
        ratio = min(ratio, float(scipy.linalg.eigh(Mh, Mt, eigvals_only=True)[0]))
        eig = min(eig, float(np.linalg.eigvalsh(Mh)[0]))
    return ratio, eig


def loop_metrics(run: LoopRun, model: Any, setup: PandaClosedLoop) -> dict[str, Any]:
    r"""The metrics of one run (module docs), JSON-serialisable.

    Parameters
    ----------
    run : LoopRun
    model : RobotModel
    setup : PandaClosedLoop

    Returns
    -------
    dict
        ``tracking_rms_before`` / ``_after`` / ``_last_window`` (rad, overall) and their
        ``_joints`` lists, ``peak_error_after`` (rad), ``control_rms`` (N m, overall) and
        ``control_rms_joints``, ``payload_mass_end`` (kg) and ``payload_mass_error_end``
        (relative), ``parameter_error_end_box_rms``, ``outside_box_fraction``,
        ``inertia_ratio_min`` (the smallest eigenvalue of $M^{-1}\hat M$ over the
        run, 1 for the truth, <= 0: $\hat M$ indefinite; of the parameters the
        controller used) and ``inertia_ratio_min_estimate`` (the same of the estimator's
        estimates), ``inertia_eigenvalue_min`` and ``inertia_eigenvalue_min_estimate``
        (the smallest eigenvalue of $\mathrm{sym}\,\hat M(q)$ over the run, kg m², of
        the same two), ``guard`` (`LoopRun.guard`, None without one), ``stable``,
        ``status``, ``message``, ``us_per_sample`` and ``zero_rows``; for a change-detecting
        controller also ``alarm_times`` (s), ``alarms``, ``alarms_before_grasp`` and
        ``detection_delay_samples`` (of the first alarm at or after the grasp, counted from
        it: 1 is the first row with the payload). Values that do not
        exist (after the grasp for a run lost before it, the payload of a fixed controller)
        are None.
    """
    cfg = setup.panda
    e = run.error
    t = run.t
    tc = cfg.payload_time
    before = t < tc - 1e-9
    after = ~before
    last = t >= cfg.t_end - cfg.tracking_window - 1e-9
    completed = run.status == "completed"
    finite = bool(np.all(np.isfinite(e)) and np.all(np.isfinite(run.tau)))
    peak = float(np.max(np.abs(e))) if e.size else math.inf
    out: dict[str, Any] = {
        "tracking_rms_before": _rms(e[before]),
        "tracking_rms_before_joints": _rms_joints(e[before]),
        "tracking_rms_after": _rms(e[after]) if completed else None,
        "tracking_rms_after_joints": _rms_joints(e[after]) if completed else None,
        "tracking_rms_last_window": _rms(e[last]) if completed else None,
        "tracking_rms_last_window_joints": _rms_joints(e[last]) if completed else None,
        "peak_error_after": float(np.max(np.abs(e[after]))) if completed else None,
        "peak_error": peak,
        "control_rms": _rms(run.tau),
        "control_rms_joints": _rms_joints(run.tau),
        "payload_mass_end": None, "payload_mass_error_end": None,
        "parameter_error_end_box_rms": None, "outside_box_fraction": None,
        "stable": bool(completed and finite and peak < setup.error_bound),
        "status": run.status, "message": run.message,
        "samples": int(t.size), "zero_rows": run.zero_rows,
        "us_per_sample": dict(run.us_per_sample),
        "guard": dict(run.guard) or None, "inertia_ratio_min_estimate": None,
        "inertia_eigenvalue_min_estimate": None,
    }
    if run.alarm_times is not None:
        out["alarm_times"] = list(run.alarm_times)
        out["alarms"] = len(run.alarm_times)
        out["alarms_before_grasp"] = int(sum(a < tc - 1e-9 for a in run.alarm_times))
        first = [a for a in run.alarm_times if a >= tc - 1e-9]
        # The first row with the payload is the one of the interval [tc, tc + Ts], seen at
        # tc + Ts: a delay of one sample is the earliest possible.
        out["detection_delay_samples"] = (
            round((first[0] - tc) / cfg.sample_period) if first else None)
    out["inertia_ratio_min"], out["inertia_eigenvalue_min"] = _inertia_minima(run, model)
    if run.estimator and t.size:
        box = model.box
        d = box.half_width
        if completed:
            out["payload_mass_end"] = float(run.payload_mass[-1])
            out["payload_mass_error_end"] = float(
                abs(run.payload_mass[-1] - cfg.payload_mass) / cfg.payload_mass)
        err = (run.estimate[-1] - run.theta_true[-1]) / d
        out["parameter_error_end_box_rms"] = float(np.sqrt(np.mean(err**2)))
        outside = np.any((run.estimate < box.lower) | (run.estimate > box.upper), axis=1)
        out["outside_box_fraction"] = float(outside.mean())
        (out["inertia_ratio_min_estimate"],
         out["inertia_eigenvalue_min_estimate"]) = _inertia_minima(run, model,
                                                                   theta=run.estimate)
    return out


def run_loop(setup: PandaClosedLoop, name: str, *, estimators: dict[str, Any] | None = None,
             torque_scale: Any = None, states: dict[str, Any] | None = None) -> LoopRun:
    """Simulate one controller of `CONTROLLERS` on the true robot.

    Parameters
    ----------
    setup : PandaClosedLoop
    name : str
        Which controller.
    estimators : dict of str to estimator, optional
        The designed estimators by registry name (``rls``, ``hopfield``); needed for the
        ``ce_*`` controllers
        ([`run_panda_closed_loop`][hopfield_id.studies.robot_closed_loop.run_panda_closed_loop]
        designs them).
    torque_scale : array_like (N,), optional
        $s_j$ of the equations (needed for the ``ce_*`` controllers); the torque noise
        is ``setup.panda.torque_noise`` times it.
    states : dict of str to ndarray, optional
        Start states by registry name for the warm ``ce_rls`` and ``ce_hopfield``
        (required for them); the ``_cold`` controllers start at the estimator's
        ``init()``.

    Returns
    -------
    LoopRun

    Raises
    ------
    SettingError
        An unknown controller, or a ``ce_*`` controller without its estimator and scale.
    """
    if name not in CONTROLLERS:
        raise SettingError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    cfg = setup.panda
    model = cfg.model()
    plant = cfg.plant()
    payload = cfg.payload()
    traj = cfg.excitation().trajectory
    S = math.floor(cfg.t_end / cfg.sample_period + 1e-9) + 1
    common = {"kp": cfg.kp, "kd": cfg.kd, "samples": S, "error_bound": setup.error_bound,
              "label": name}
    controller: _LoggedLoop
    if name == "fixed_nominal":
        controller = FixedParameters(model, traj, theta_full=model.theta_full_nominal,
                                     **common)
    elif name == "fixed_true":
        controller = FixedParameters(model, traj, theta_full=plant.theta_full(),
                                     theta_after=plant.theta_full(payload),
                                     switch_time=cfg.payload_time, **common)
    else:
        guarded = not name.endswith("_unguarded")
        cold = name.removesuffix("_unguarded").endswith("_cold")
        est_name = _estimator_of(name)
        if (estimators is None or est_name not in estimators or torque_scale is None
                or not (cold or (states is not None and est_name in states))):
            raise SettingError(f"controller {name!r} needs estimators[{est_name!r}], "
                               f"torque_scale{'' if cold else f' and states[{est_name!r}]'}")
        scale = np.asarray(torque_scale, dtype=float)
        kind = (ConsistentEquivalence if est_name in _CONSISTENT_ESTIMATORS
                else CertaintyEquivalence)
        controller = kind(
            model, traj, estimator=estimators[est_name], sample_period=cfg.sample_period,
            torque_scale=scale, noise_std=cfg.torque_noise * scale, seed=setup.noise_seed,
            state=None if cold or states is None else states[est_name],
            **({"release_time": cfg.payload_time if setup.announce_grasp
                and est_name == "consistent" else None}
               if est_name in _CONSISTENT_ESTIMATORS else
               {"inertia_margin": setup.inertia_margin if guarded else None}), **common)
    q0, qd0, _ = traj.evaluate(0.0)
    status, message = "completed", f"ran to t = {cfg.t_end:g} s"
    t0 = time.perf_counter()
    try:
        simulate_closed_loop(cfg.plant(substeps=setup.substeps, payload=payload), controller,
                             x0=np.concatenate((q0, qd0)), t_end=cfg.t_end,
                             sample_period=cfg.sample_period)
    except _Lost as exc:
        status, message = "lost", str(exc)
    except DataError as exc:
        status, message = "diverged", str(exc)
    wall = time.perf_counter() - t0
    k = controller.k
    log = {key: v[:k] for key, v in controller.log.items()}
    t = controller.t[:k]
    theta_before = model.to_base(plant.theta_full())
    theta_after = model.to_base(plant.theta_full(payload))
    theta_true = np.where((t >= cfg.payload_time - 1e-9)[:, None], theta_after[None, :],
                          theta_before[None, :])
    mass = np.full(k, np.nan)
    us = {"controller": 1e6 * controller.control_seconds / max(k, 1),
          "loop": 1e6 * wall / max(k, 1)}
    zero_rows = 0
    est_label = ""
    guard: dict[str, Any] = {}
    alarms: tuple[float, ...] | None = None
    if isinstance(controller, FixedParameters):
        after = t >= controller.switch_time - 1e-9
        theta = np.where(after[:, None], model.to_base(controller.after)[None, :],
                         model.to_base(controller.before)[None, :])
        estimate = theta
    else:
        assert isinstance(controller, CertaintyEquivalence)
        est_label = est_name
        theta = controller.theta[:k]
        estimate = controller.estimates[:k]
        us["estimator"] = 1e6 * controller.estimator_seconds / max(k, 1)
        zero_rows = controller.zero_rows
        if controller.margin is not None:
            us["guard"] = 1e6 * controller.guard_seconds / max(k, 1)
            guard = {"margin": controller.margin, "held": controller.held,
                     "fallback": controller.fallback, "first_rejected": controller.first_held}
        if isinstance(controller, ConsistentEquivalence) and controller.detecting:
            alarms = tuple(controller.alarm_times)
        if k and t[-1] >= cfg.payload_time - 1e-9:
            kc, m = payload_mass_track(model, estimate, t, cfg.payload_time)
            mass[kc:] = m
    return LoopRun(name=name, estimator=est_label, t=t, theta=theta, estimate=estimate,
                   payload_mass=mass, theta_true=theta_true, status=status, message=message,
                   us_per_sample=us, zero_rows=zero_rows, guard=guard,
                   joints=tuple(str(j) for j in range(1, model.n_joints + 1)),
                   alarm_times=alarms, **log)


@dataclass(frozen=True)
class PandaClosedLoopResult:
    """The closed-loop comparison.

    Attributes
    ----------
    setup : PandaClosedLoop
    model : RobotModel
    runs : dict of str to LoopRun
        By controller (`CONTROLLERS`).
    metrics : dict of str to dict
        [`loop_metrics`][hopfield_id.studies.robot_closed_loop.loop_metrics] by controller.
    summary : dict
        The JSON content: setup, design numbers, row residual, metrics, per-sample costs.
    """

    setup: PandaClosedLoop
    model: Any
    runs: dict[str, LoopRun]
    metrics: dict[str, dict[str, Any]]
    summary: dict[str, Any]

    def to_pandas(self) -> pd.DataFrame:
        """One row per controller: its scalar metrics (`loop_metrics`), indexed by
        controller name."""
        rows = [{"controller": name, **{k: v for k, v in m.items()
                                        if not isinstance(v, dict | list)}}
                for name, m in self.metrics.items()]
        return pd.DataFrame(rows).set_index("controller")

    to_dataframe = to_pandas


def _row_residual(run: Any, model: Any, scale: np.ndarray, ts: float) -> dict[str, Any]:
    """How well the midpoint rows hold on the open-loop run's exact signals: the RMS of
    $(A\\theta - y)$ per joint in units of $s_j$ (the torque noise is 0.01
    there), over intervals without a reversal or stiction."""
    q, qd, tau = run.q, run.qd, run.tau
    qm, vm, am = 0.5 * (q[1:] + q[:-1]), 0.5 * (qd[1:] + qd[:-1]), np.diff(qd, axis=0) / ts
    Y = model.regressors(qm, vm, am)
    theta = model.to_base(run.theta_full[:-1])
    res = (np.einsum("kjn,kn->kj", Y, theta) - tau[:-1]) / scale
    ok = (qd[1:] != 0) & (qd[:-1] != 0) & (np.sign(qd[1:]) == np.sign(qd[:-1]))
    per = [float(np.sqrt(np.mean(res[ok[:, j], j] ** 2))) for j in range(res.shape[1])]
    return {"midpoint_row_rms_per_joint": per, "midpoint_row_rms_max": max(per),
            "kept_fraction": float(ok.mean()),
            "meaning": "RMS of Y_b(midpoint) theta - tau over the exact open-loop run, in "
                       "units of each joint's RMS torque (the loop's torque noise is "
                       "PandaSetup.torque_noise in the same units)"}


def _grasp_rows(run: LoopRun, model: Any, scale: np.ndarray, ts: float, tc: float,
                noise: float, window: int = 10) -> dict[str, Any] | None:
    r"""Does a row mix the two plants? The loop's midpoint rows of one run, recomputed
    from its log without noise, against the true parameters of their interval
    ($\theta$ before the grasp for $[t_{k-1}, t_k]$ with $t_{k-1} < t_c$,
    after it otherwise): the largest scaled residual over the joints the loop keeps, per
    row. Returned: the largest before the grasp, the largest over the ``window`` rows on
    each side of it, and how many of those exceed the torque noise (``noise``, scaled
    units): a row spanning the grasp would fit neither parameter set and show as such a
    spike. None for a run lost before the grasp."""
    kc = int(np.searchsorted(run.t, tc - 1e-12))
    if run.t.size < kc + 2:
        return None
    q, qd, tau = run.q, run.qd, run.tau
    res = np.zeros(run.t.size - 1)
    for i in range(res.size):
        A = model.regressor(0.5 * (q[i] + q[i + 1]), 0.5 * (qd[i] + qd[i + 1]),
                            (qd[i + 1] - qd[i]) / ts)
        e = (A @ run.theta_true[i] - tau[i]) / scale
        ok = (qd[i] != 0) & (qd[i + 1] != 0) & (np.sign(qd[i]) == np.sign(qd[i + 1]))
        res[i] = float(np.max(np.abs(e[ok]), initial=0.0))
    near = res[max(0, kc - window):kc + window]
    return {"max_before": float(res[:kc].max(initial=0.0)), "max_near_grasp": float(
        near.max(initial=0.0)), "rows_near_grasp": int(near.size),
        "near_grasp_above_noise": int(np.sum(near > noise))}


def _full_rows(record: Any, model: Any, scale: np.ndarray) -> np.ndarray:
    """The record's rows in the full regressor (first ``n_full - 10`` columns when the
    model has a payload slot), scaled per joint, zero where the base rows are zero."""
    names = list(model.signals)
    N = model.n_joints
    Z = record.signals
    cols = [[names.index(f"{p}{j}") for j in range(1, N + 1)] for p in ("q", "qd", "qdd")]
    Y = np.asarray(model.regressors(Z[:, cols[0]], Z[:, cols[1]], Z[:, cols[2]], full=True))
    n = model.n_full - (10 if model.payload is not None else 0)
    A = Y[:, :, :n] / scale[None, :, None]
    zero = ~np.any(record.regression.A != 0, axis=2)
    A[zero] = 0.0
    return np.ascontiguousarray(A)


def run_panda_closed_loop(*, quick: bool = False, setup: PandaClosedLoop | None = None,
                          controllers: tuple[str, ...] = CONTROLLERS,
                          progress: Any = None) -> PandaClosedLoopResult:
    """Run the closed-loop comparison (module docs).

    Parameters
    ----------
    quick : bool
        The quick setup
        ([`PandaClosedLoop.quick`][hopfield_id.studies.robot_closed_loop.PandaClosedLoop.quick]).
    setup : PandaClosedLoop, optional
        Another setup (default
        [`PandaClosedLoop`][hopfield_id.studies.robot_closed_loop.PandaClosedLoop]).
    controllers : tuple of str
        Which of `CONTROLLERS`.
    progress : bool, text stream or Progress, optional
        Report progress ([`hopfield_id.progress.tracking`][]).

    Returns
    -------
    PandaClosedLoopResult
    """
    base = setup if setup is not None else PandaClosedLoop()
    cfg = base.quick() if quick else base
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise SettingError(f"unknown controller(s) {', '.join(unknown)}; known: "
                           f"{', '.join(CONTROLLERS)}")
    with tracking(progress, 3 + len(controllers), "example panda --closed-loop") as bar:
        bar.set_note("model, trajectory and the open-loop design run")
        p = cfg.panda
        model = p.model()
        p.excitation()
        bar.update(1, "designing the estimators")
        design_run = p.run()
        noisy = design_run.with_noise(p.noise(seed=1))
        scale = np.sqrt(np.mean(noisy.tau_measured**2, axis=0))
        names = tuple(dict.fromkeys(e for e in map(_estimator_of, controllers) if e))
        record = robot_record(noisy, model, torque_scale=scale)
        estimators, numbers = (design_estimators(
            record, p, names=tuple(n for n in names if n not in _CONSISTENT_ESTIMATORS))
            if names else ({}, {}))
        full_rows = None
        if any(n in names for n in _CONSISTENT_ESTIMATORS):
            full_rows = _full_rows(record, model, scale)
            weight = consistent_prior_weight(p)
        if "consistent" in names:
            memory = None if cfg.announce_grasp else CONSISTENT_MEMORY
            estimators["consistent"] = PhysicallyConsistentLS.for_robot(
                model, prior_weight=weight, memory=memory)
            numbers["consistent"] = {
                "prior_weight": weight,
                "prior_weight_rule": "5 L torque_noise^2 / (2 E[sum of the links' log-det "
                                     "divergences]) over the setup's own link draws (the "
                                     "expected penalty of a Gaussian prior of 5 scalars per "
                                     "link; consistent_prior_weight)",
                "memory_s": memory,
                "announce_grasp": cfg.announce_grasp,
                "solve_every": estimators["consistent"].solve_every}
        if "consistent_detect" in names:
            window = max(1, round(DETECTION_DELAY / p.sample_period))
            plain = PhysicallyConsistentLS.for_robot(model, prior_weight=weight)
            # The last body, which the payload joins: the coordinates a told loop releases.
            detecting = replace(plain, changeable=np.asarray(plain.bodies)[-1],
                                change_window=window, outputs=model.n_joints)
            estimators["consistent_detect"] = detecting
            numbers["consistent_detect"] = {
                "prior_weight": weight, "memory_s": None, "announce_grasp": False,
                "changeable": "the last link (which the payload joins)",
                "change_window": window,
                "change_window_rule": "DETECTION_DELAY / sample_period samples (the delay "
                                      "at which the exact payload tracks at 1.5x)",
                "change_false_alarm": detecting.change_false_alarm,
                "solve_every": detecting.solve_every}
        # Warm starts: each estimator run over the open-loop record up to the grasp, i.e.
        # the robot identified without the payload before the loop is closed.
        assert record.regression is not None
        kc = int(np.searchsorted(record.t, p.payload_time - 1e-12))
        states = {n: e.run(full_rows[:kc] if n in _CONSISTENT_ESTIMATORS
                           else record.regression.A[:kc],
                           record.regression.y[:kc], record.sample_period).final_state
                  for n, e in estimators.items()}
        if "consistent_detect" in names:
            # Alarms on the open-loop record before the grasp (the warm start's own run,
            # no change in it): false alarms.
            numbers["consistent_detect"]["alarms_open_loop_record_before_grasp"] = \
                estimators["consistent_detect"].solver_report(
                    states["consistent_detect"])["alarms"]
        d = model.box.half_width
        theta_pre = model.to_base(p.plant().theta_full())
        def base_of(n: str, e: Any) -> np.ndarray:
            th = e.theta(states[n])
            if n in _CONSISTENT_ESTIMATORS:
                th = model.to_base(np.concatenate((th, np.zeros(model.n_full - th.size))))
            return th

        warm = {n: float(np.sqrt(np.mean(((base_of(n, e) - theta_pre) / d) ** 2)))
                for n, e in estimators.items()}
        residual = _row_residual(design_run, model, scale, p.sample_period)
        bar.update(1)
        runs: dict[str, LoopRun] = {}
        for name in controllers:
            bar.set_note(name)
            runs[name] = run_loop(cfg, name, estimators=estimators, torque_scale=scale,
                                  states=states)
            bar.update(1)
        metrics = {name: loop_metrics(r, model, cfg) for name, r in runs.items()}
        grasp_rows = {name: _grasp_rows(r, model, scale, p.sample_period, p.payload_time,
                                        p.torque_noise)
                      for name, r in runs.items() if r.estimator}
        bar.update(1)
    true_mass = float(model.payload_from_base_change(
        model.to_base(p.plant().theta_full(p.payload())) - model.to_base(
            p.plant().theta_full()))[0])
    summary = {
        "robot": {"name": model.name, "joints": list(model.joint_names),
                  "base_parameters": model.n_parameters},
        "setup": cfg.describe(),
        "controllers": list(controllers),
        "torque_scale": scale.tolist(),
        "design": numbers,
        "row_residual": residual,
        "warm_start_parameter_error_box_rms": warm,
        "payload_mass_from_true_base_change": true_mass,
        "grasp_rows": grasp_rows,
        "metrics": metrics,
    }
    return PandaClosedLoopResult(setup=cfg, model=model, runs=runs, metrics=metrics,
                                 summary=summary)
