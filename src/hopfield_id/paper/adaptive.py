r"""Adaptive control of the Section 5.1 manipulator: the estimator inside the loop.

The paper ends with "the inclusion of the estimator into an adaptive control system".
Here the single-link manipulator of Section 5.1,

$$
\ddot q = \theta_1\sin q + \theta_2\dot q + \theta_3 u, \qquad
\theta = (-g/l,\ -v/(ml^2),\ 1/(ml^2)),
$$

tracks a smooth reference while its transported mass changes at $t_c = 15$ s, under
three kinds of controller, all at the same bandwidth $\omega$ and damping
$\zeta$:

* **certainty equivalence** (``ce+<estimator>``): computed torque
  $u = \hat M(\ddot q_d - K_d\dot e - K_p e) + \hat h$ with
  $\hat M = 1/\hat\theta_3$, fed by an estimator on the standard interface (the
  paper's network, gradient k = 10 and k = 100, RLS, KF);
* **Slotine-Li** (``slotine_li``): the direct adaptive controller with its own law;
* **bars**: computed torque on the start values (``fixed``, the lower bar) and on the true
  schedule (``ce_truth``: what the digital loop achieves with perfect knowledge).

Three cases (`cases`): ``paper`` (mass doubles, noise free, estimates start at
nominal), ``noise`` (the same with sensor noise) and ``box`` (built to show the value of
a bounded estimate: the mass grows tenfold, so $\theta_3$ drops to 0.071, close to
zero, and the estimates start at a poor corner of the box; noise free, so what happens is
the estimators' doing).

Every constant is in `AdaptiveConfig`; ``docs/adaptive.md`` explains the choices.
The figures and ``report.md`` are written by `adaptive_report`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from ..control import ComputedTorque, MultisineReference, SlotineLi
from ..estimators.base import AbstractEstimator, AbstractSignalEstimator
from ..estimators.registry import ESTIMATORS, Problem
from ..simulation.closed_loop import (
    AbstractController,
    ClosedLoopResult,
    GrayBoxPlant,
    simulate_closed_loop,
)
from ..studies.scenarios import ManipulatorSetup

__all__ = [
    "RECOMMENDED_ESTIMATOR",
    "AdaptiveCase",
    "AdaptiveConfig",
    "build_loops",
    "case_metrics",
    "cases",
    "config_dict",
    "run_case",
]

#: Registry name of the recommended bounded estimator: the pair ``ce+<name>`` of every
#: case, built by its registry entry with the comparison default, like the others.
RECOMMENDED_ESTIMATOR: str = "recommended"

Estimator = AbstractEstimator | AbstractSignalEstimator


@dataclass(frozen=True)
class AdaptiveConfig(ManipulatorSetup):
    """Every constant of the adaptive-control study (the plant, box, horizon, sample
    period and load change are those of
    [`ManipulatorSetup`][hopfield_id.studies.scenarios.ManipulatorSetup]).

    Attributes
    ----------
    reference_frequencies_hz, reference_amplitudes, reference_phases : tuple of float
        $q_d(t) = \\sum_l a_l\\sin(2\\pi f_l t + \\varphi_l)$ (rad): three
        frequencies in the band of the paper's input, persistently exciting of order 6.
    bandwidth, damping : float
        $\\omega$ (rad/s) and $\\zeta$ of every controller's nominal error
        dynamics: $\\omega T_s = 0.01$ keeps the sampling delay small.
    substeps : int
        RK4 steps of the plant per sample.
    beta : float
        The network's slope (the paper's reproduction: 1, untuned).
    gradient_gains : tuple of float
        The paper's gradient gains.
    slotine_li_gain : tuple of float
        Diagonal of Slotine-Li's $\\Gamma$ for $(mgl, v, ml^2)$.
    noise_std : dict
        Sensor noise of the noisy cases: encoder 1e-3 rad, velocity 1e-2 rad/s,
        accelerometer 0.1 rad/s² (standard deviations); the torque is known.
    noise_seed : int
    abort_error : float
        A loop whose tracking error exceeds this (rad) is declared lost and stopped.
    box_mass_factor : float
        Mass change of the ``box`` case.
    box_theta0 : tuple of float
        Start of the ``box`` case: a corner of the box (weak gravity, negative friction,
        a light arm).
    recovery_window : float
        Length (s) of the final window whose RMS tracking error says whether tracking
        recovered after the change.
    """

    reference_frequencies_hz: tuple[float, ...] = (0.15, 0.4, 0.9)
    reference_amplitudes: tuple[float, ...] = (0.6, 0.3, 0.15)
    reference_phases: tuple[float, ...] = (0.0, 1.0, 2.0)
    bandwidth: float = 10.0
    damping: float = 1.0
    substeps: int = 4
    beta: float = 1.0
    gradient_gains: tuple[float, float] = (10.0, 100.0)
    slotine_li_gain: tuple[float, float, float] = (100.0, 10.0, 10.0)
    noise_std: dict[str, float] = field(
        default_factory=lambda: {"x": 1e-3, "xdot": 1e-2, "xddot": 0.1})
    noise_seed: int = 1
    abort_error: float = 1.0
    box_mass_factor: float = 10.0
    box_theta0: tuple[float, float, float] = (-5.5, 0.5, 1.9)
    recovery_window: float = 5.0

    def reference(self) -> MultisineReference:
        """The smooth reference $q_d(t)$."""
        return MultisineReference(frequencies_hz=self.reference_frequencies_hz,
                                  amplitudes=self.reference_amplitudes,
                                  phases=self.reference_phases)

    def start_state(self) -> list[float]:
        """The plant starts on the reference (so transients come from the estimates; the
        setup's ``x0`` is not used)."""
        q, qd, _ = self.reference().evaluate(0.0)
        return [float(q[0]), float(qd[0])]


@dataclass(frozen=True)
class AdaptiveCase:
    """One case of the study: the load change, the start of every estimate, the noise."""

    name: str
    description: str
    mass_factor: float
    theta0: tuple[float, float, float]
    noisy: bool


def cases(cfg: AdaptiveConfig) -> dict[str, AdaptiveCase]:
    """The three cases of the module docs."""
    th1, th2, th3 = (float(v) for v in cfg.theta_nominal)
    nominal = (th1, th2, th3)
    b1, b2, b3 = cfg.box_theta0
    factor = cfg.mass_factor_after_change
    return {
        "paper": AdaptiveCase(
            "paper", f"mass x{factor:g} at {cfg.change_time:g} s, noise free, estimates "
            "start at nominal", factor, nominal, False),
        "noise": AdaptiveCase(
            "noise", f"mass x{factor:g} at {cfg.change_time:g} s, sensor noise, estimates "
            "start at nominal", factor, nominal, True),
        "box": AdaptiveCase(
            "box", f"mass x{cfg.box_mass_factor:g} at {cfg.change_time:g} s (theta3 close to "
            f"0), noise free, estimates start at {list(cfg.box_theta0)}",
            cfg.box_mass_factor, (b1, b2, b3), False),
    }


def _setup(cfg: AdaptiveConfig, case: AdaptiveCase) -> ManipulatorSetup:
    return replace(cfg, mass_factor_after_change=case.mass_factor)


def build_loops(cfg: AdaptiveConfig, case: AdaptiveCase
                ) -> dict[str, tuple[AbstractController, Estimator | None]]:
    """Every controller/estimator pair of a case, by label."""
    setup = _setup(cfg, case)
    model = setup.model()
    theta0 = np.asarray(case.theta0, dtype=float)
    problem = Problem(model=model, lower=np.asarray(cfg.lower, float),
                      upper=np.asarray(cfg.upper, float), theta0=theta0,
                      sample_period=cfg.sample_period)
    k10, k100 = cfg.gradient_gains
    estimators: dict[str, Estimator] = {
        "hopfield": ESTIMATORS["hopfield"].build(problem, cfg.beta),
        "gradient_k10": ESTIMATORS["gradient"].build(problem, k10, label="gradient_k10"),
        "gradient_k100": ESTIMATORS["gradient"].build(problem, k100, label="gradient_k100"),
        "rls": ESTIMATORS["rls"].build(problem),
        "kf": ESTIMATORS["kalman"].build(problem, label="kf"),
        RECOMMENDED_ESTIMATOR: ESTIMATORS[RECOMMENDED_ESTIMATOR].build(problem),
    }
    ref = cfg.reference()
    bw, zeta = cfg.bandwidth, cfg.damping
    ce = ComputedTorque(model=model, trajectory=ref, bandwidth=bw, damping=zeta)
    loops: dict[str, tuple[AbstractController, Estimator | None]] = {
        f"ce+{name}": (ce, est) for name, est in estimators.items()}
    loops["slotine_li"] = (SlotineLi(model=model, trajectory=ref, bandwidth=bw, damping=zeta,
                                     adaptation_gain=cfg.slotine_li_gain, theta0=theta0), None)
    loops["fixed"] = (ComputedTorque(model=model, trajectory=ref, bandwidth=bw, damping=zeta,
                                     theta=theta0), None)
    loops["ce_truth"] = (ComputedTorque(model=model, trajectory=ref, bandwidth=bw,
                                        damping=zeta, theta=setup.theta_schedule(),
                                        label="ce_truth"), None)
    return loops


def run_case(cfg: AdaptiveConfig, case: AdaptiveCase,
             loops: dict[str, tuple[AbstractController, Estimator | None]] | None = None
             ) -> dict[str, ClosedLoopResult]:
    """Run every loop of ``case`` (default `build_loops`) on the same plant,
    reference and noise."""
    setup = _setup(cfg, case)
    plant = GrayBoxPlant(setup.model(), theta=setup.theta_schedule(), substeps=cfg.substeps)
    noise = dict(cfg.noise_std) if case.noisy else None
    return {
        label: simulate_closed_loop(
            plant, controller, estimator, x0=cfg.start_state(), t_end=cfg.t_end,
            sample_period=cfg.sample_period, noise_std=noise,
            seed=cfg.noise_seed if noise else None, abort_error=cfg.abort_error)
        for label, (controller, estimator) in (
            build_loops(cfg, case) if loops is None else loops).items()}


def _longest_run(mask: np.ndarray) -> int:
    """Length of the longest stretch of True in ``mask``."""
    best = run = 0
    for v in mask.tolist():
        run = run + 1 if v else 0
        best = max(best, run)
    return best


def _rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(x**2))) if x.size else None


def case_metrics(results: dict[str, ClosedLoopResult], cfg: AdaptiveConfig,
                 case: AdaptiveCase) -> dict[str, Any]:
    """The metrics of one case, by pair.

    * ``status``, ``loop_kept`` (the run completed: the error never exceeded
      ``abort_error`` and nothing became non-finite), ``t_lost``;
    * ``tracking_rms_before`` / ``tracking_rms_after`` (rad): RMS tracking error over
      $[0, t_c)$ and $[t_c, t_{end}]$; ``peak_error_after`` (rad);
      ``tracking_rms_final`` over the last ``recovery_window`` seconds;
    * ``control_rms`` and ``peak_command`` (N·m): RMS of the applied torque and the
      largest commanded one;
    * ``parameter_error_before`` / ``parameter_error_end``: relative error
      $|\\hat\\theta_j - \\theta_j|/|\\theta_j|$ per parameter at the last sample
      before the change and at the end (None without an estimate);
    * ``theta3_hat_min`` and ``theta3_negative_samples``: the lowest estimate of
      $1/(ml^2)$ the controller used and how many samples it was negative;
      ``theta3_longest_negative`` (samples in the longest negative stretch) and
      ``peak_command_theta3_negative`` (N·m, the largest command while it was negative).
    """
    tc = cfg.change_time
    out: dict[str, Any] = {}
    for label, r in results.items():
        t, e = r.t, r.tracking_error[:, 0]
        before, after = t < tc, t >= tc
        final = t >= cfg.t_end - cfg.recovery_window
        row: dict[str, Any] = {
            "status": r.status, "loop_kept": r.success,
            "t_lost": None if r.success else float(t[-1]) if t.size else 0.0,
            "message": r.message,
            "tracking_rms_before": _rms(e[before]),
            "tracking_rms_after": _rms(e[after]) if r.success else None,
            "peak_error_after": float(np.max(np.abs(e[after]))) if after.any() else None,
            "tracking_rms_final": _rms(e[final]) if r.success else None,
            "control_rms": _rms(r.inputs[:, 0]),
            "peak_command": float(np.max(np.abs(r.commands[:, 0]))) if t.size else None,
            "parameter_error_before": None, "parameter_error_end": None,
            "theta3_hat_min": None, "theta3_negative_samples": None,
            "theta3_longest_negative": None, "peak_command_theta3_negative": None,
        }
        if r.estimates is not None and t.size:
            th, truth = r.estimates.theta, r.theta_true
            kb = int(np.flatnonzero(before)[-1]) if before.any() else 0
            with np.errstate(divide="ignore", invalid="ignore"):
                rel = np.abs(th - truth) / np.abs(truth)
            row["parameter_error_before"] = rel[kb].tolist()
            row["parameter_error_end"] = rel[-1].tolist() if r.success else None
            neg = th[:, 2] < 0
            row["theta3_hat_min"] = float(np.min(th[:, 2]))
            row["theta3_negative_samples"] = int(np.sum(neg))
            row["theta3_longest_negative"] = _longest_run(neg)
            if neg.any():
                row["peak_command_theta3_negative"] = float(np.max(np.abs(r.commands[neg, 0])))
        out[label] = row
    return out


def config_dict(cfg: AdaptiveConfig, loops_by_case: dict[str, dict[str, Any]]) -> dict:
    """Every constant of the study and every controller's and estimator's settings."""
    d = asdict(cfg)
    d["experiment"] = "adaptive"
    d["theta_nominal"] = cfg.theta_nominal.tolist()
    d["x0"] = cfg.start_state()
    d["reference"] = cfg.reference().describe()
    d["recommended_estimator"] = RECOMMENDED_ESTIMATOR
    d["cases"] = {}
    for name, case in cases(cfg).items():
        before, after, physics = _setup(cfg, case).true_parameters()
        d["cases"][name] = {
            **asdict(case), "theta_true_before_change": before.tolist(),
            "theta_true_after_change": after.tolist(), "physical_truth": physics,
            "loops": {label: {"controller": c.describe(),
                              "estimator": None if e is None else e.hyperparameters()}
                      for label, (c, e) in loops_by_case[name].items()}}
    return d
