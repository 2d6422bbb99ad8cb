"""Section 5.1 of the paper: a single-link manipulator with a load change at t = 15 s.

Model (linear in the parameters):

$$
\\ddot x = -\\frac{g}{l}\\sin x - \\frac{v}{m l^2}\\dot x + \\frac{1}{m l^2} u,
\\qquad \\theta = \\Big(-\\frac{g}{l}, -\\frac{v}{m l^2}, \\frac{1}{m l^2}\\Big),
\\quad A = (\\sin x, \\dot x, u),\\quad y = \\ddot x .
$$

The paper fixes the initial deviation from nominal (0.89, 0.25, -0.29), the network of
Eq. 8 (whose state is the deviation from nominal, so the box is θn ± 1 and the start
θ̂(0) = θn), the mass change at 15 s, the Schroeder 3-sine input and the gradient gains
10 and 100. Every other value is chosen in `ManipulatorConfig` (the plant's part in
[`ManipulatorSetup`][hopfield_id.studies.scenarios.ManipulatorSetup]); ``docs/manipulator.md``
explains
why. `VARIANTS` names the settings a run can start from: ``paper`` (the default)
and ``wide-box`` (a physically signed box not centred on the nominal values).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np

from ..errors import SettingError
from ..estimators import Gradient, Hopfield
from ..estimators.base import AbstractEstimator
from ..simulation.estimation import cosimulate
from ..simulation.results import EstimationResult
from ..studies.scenarios import ManipulatorSetup
from ..studies.sweep.features import compute_features
from .claims import (
    OSCILLATION_MEAN_PERIODS,
    ClaimCheck,
    ManipulatorCriteria,
    manipulator_claims,
    manipulator_features,
)

__all__ = [
    "PAPER_BETA",
    "PAPER_ESTIMATORS",
    "PAPER_GAINS",
    "VARIANTS",
    "ManipulatorConfig",
    "claim_features",
    "compute_metrics",
    "config_dict",
    "criteria",
    "default_estimators",
    "evaluate_claims",
    "make_config",
    "quick_config",
    "run_experiment",
    "setup_fields",
]

#: The paper's gradient gains k = 10 and k = 100.
PAPER_GAINS = (10.0, 100.0)
#: β of the paper's network: its small-signal gain at s = 0 (k = d²/(2β), d = 1) is the
#: geometric mean of the paper's two gradient gains (docs/manipulator.md).
PAPER_BETA = 1.0 / (2.0 * math.sqrt(PAPER_GAINS[0] * PAPER_GAINS[1]))
_NOMINAL = ManipulatorSetup().theta_nominal
#: The paper's box θn ± 1: the network state s of Eq. 8 is θ − θn, bounded by tanh.
PAPER_LOWER = tuple(float(v) for v in _NOMINAL - 1.0)
PAPER_UPPER = tuple(float(v) for v in _NOMINAL + 1.0)

#: Named starting settings: a description and the fields that differ from the paper's.
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "paper": ("the paper's network: box θn ± 1 (Eq. 8, s = θ − θn), θ̂(0) = θn, β with "
              "small-signal gain √(10·100)", {}),
    "wide-box": ("a physically signed box [-14, -5] x [-3, 1] "
                 "x [0, 2] not centred on θn (centre gains differ by 20x), β = 1",
                 {"lower": ManipulatorSetup.lower, "upper": ManipulatorSetup.upper,
                  "beta": 1.0}),
}


@dataclass(frozen=True)
class ManipulatorConfig(ManipulatorSetup):
    """Every constant of the Section 5.1 experiment: the plant and input of
    [`ManipulatorSetup`][hopfield_id.studies.scenarios.ManipulatorSetup] plus the estimators'
    settings. The defaults are the paper's network (variant ``paper``)."""

    lower: tuple[float, float, float] = PAPER_LOWER
    upper: tuple[float, float, float] = PAPER_UPPER
    variant: str = "paper"
    beta: float = PAPER_BETA
    hopfield_substeps: int = 1
    hopfield_step_tolerance: float = 0.02
    gradient_gains: tuple[float, float] = PAPER_GAINS
    noise_std: dict[str, float] = field(default_factory=dict)
    seed: int = 0

    def matched_beta(self, gain: float) -> float:
        """β whose centre-of-box gain $\\bar d^2/(2\\beta)$ equals ``gain``.

        $\\bar d^2$ is the geometric mean of the squared half widths, so no single
        parameter's scale decides the match.
        """
        d = 0.5 * (np.asarray(self.upper) - np.asarray(self.lower))
        return float(np.exp(np.mean(np.log(d**2))) / (2.0 * gain))

    def matched_gain(self) -> float:
        """Gradient gain matching the network's β at the centre of the box."""
        d = 0.5 * (np.asarray(self.upper) - np.asarray(self.lower))
        return float(np.exp(np.mean(np.log(d**2))) / (2.0 * self.beta))


def default_estimators(cfg: ManipulatorConfig) -> dict[str, AbstractEstimator]:
    """The paper's three estimators plus two gain-matched rows, all starting at nominal."""
    thn = cfg.theta_nominal
    k10, k100 = cfg.gradient_gains
    return {
        "hopfield": Hopfield(beta=cfg.beta, lower=cfg.lower, upper=cfg.upper, theta0=thn,
                             substeps=cfg.hopfield_substeps,
                             step_tolerance=cfg.hopfield_step_tolerance, label="hopfield"),
        "gradient_k10": Gradient(gain=k10, theta0=thn, label="gradient_k10"),
        "gradient_k100": Gradient(gain=k100, theta0=thn, label="gradient_k100"),
        "hopfield_matched_k100": Hopfield(
            beta=cfg.matched_beta(k100), lower=cfg.lower, upper=cfg.upper, theta0=thn,
            substeps=cfg.hopfield_substeps, step_tolerance=cfg.hopfield_step_tolerance,
            label="hopfield_matched_k100"),
        "gradient_matched_beta": Gradient(gain=cfg.matched_gain(), theta0=thn,
                                          label="gradient_matched_beta"),
    }


PAPER_ESTIMATORS = ("hopfield", "gradient_k10", "gradient_k100")


def make_config(variant: str = "paper", *, quick: bool = False, beta: float | None = None,
                input_amplitude: float | None = None) -> ManipulatorConfig:
    """The configuration of a run: a variant of `VARIANTS`, shortened with
    ``quick``, with β and the input amplitude replaced where given.

    Raises
    ------
    SettingError
        An unknown variant, or a β or amplitude that is not a finite number > 0.
    """
    if variant not in VARIANTS:
        raise SettingError(f"unknown variant {variant!r} for the manipulator; choose one of "
                           f"{', '.join(VARIANTS)}")
    cfg = ManipulatorConfig(variant=variant, **VARIANTS[variant][1])
    if quick:
        cfg = cfg.quick()
    for name, value in (("beta", beta), ("input_amplitude", input_amplitude)):
        if value is None:
            continue
        if isinstance(value, bool) or not (isinstance(value, int | float)
                                           and math.isfinite(value) and value > 0):
            raise SettingError(f"--{name.replace('_', '-')} must be a finite number > 0; "
                               f"got {value!r}")
        cfg = replace(cfg, **{name: float(value)})
    return cfg


def setup_fields(cfg: ManipulatorSetup) -> dict[str, Any]:
    """The plant's part of ``cfg`` (the fields of
    [`ManipulatorSetup`][hopfield_id.studies.scenarios.ManipulatorSetup]), JSON-ready: the scenario
    of
    the claims map."""
    return {f.name: (list(v) if isinstance(v := getattr(cfg, f.name), tuple) else v)
            for f in fields(ManipulatorSetup)}


def criteria(cfg: ManipulatorConfig) -> ManipulatorCriteria:
    """The constants of the claim criteria for ``cfg``.

    The band δ follows from the initial θ1 error of the estimators, which start at θn.
    Claim (b)'s moving mean spans `OSCILLATION_MEAN_PERIODS` periods of the input's
    slowest component, $W = 1/f_{min}$ (4 s at 0.25 Hz): the input drives the regressor
    A = (sin x, ẋ, u), so θ̂'s excitation-driven swings repeat at the input's frequencies
    and each completes a cycle inside W, while a convergence slower than W stays in the
    mean. It depends on the plant's input only, not on any estimator.
    """
    return ManipulatorCriteria(
        change_time=cfg.change_time, initial_error=abs(float(cfg.initial_deviation[0])),
        mean_window=OSCILLATION_MEAN_PERIODS / min(cfg.input_frequencies_hz))


def claim_features(result: EstimationResult, cfg: ManipulatorConfig) -> dict[str, dict]:
    """The claim features of every estimator of a direct run (the map's columns)."""
    spec = manipulator_features(criteria(cfg))
    rec = result.record
    return {name: compute_features(spec, t=result.t, theta=run.theta,
                                   truth=result.theta_true,
                                   prediction_error=run.prediction_error,
                                   signals=rec.signals, signal_names=rec.signal_names,
                                   parameter_names=result.model.parameter_names,
                                   sample_period=cfg.sample_period, lower=cfg.lower,
                                   upper=cfg.upper)
            for name, run in result.estimates.items()}


def evaluate_claims(features: dict[str, dict], cfg: ManipulatorConfig) -> dict[str, ClaimCheck]:
    """Claims (a)-(d) of a direct run from `claim_features`."""
    return manipulator_claims({"hopfield": features["hopfield"],
                               "k10": features["gradient_k10"],
                               "k100": features["gradient_k100"]}, criteria(cfg))


def run_experiment(
    cfg: ManipulatorConfig, estimators: dict[str, AbstractEstimator] | None = None
) -> EstimationResult:
    """Simulate the plant, measure it and replay the estimators (the pipeline)."""
    return cosimulate(
        cfg.model(),
        estimators if estimators is not None else default_estimators(cfg),
        theta=cfg.theta_schedule(),
        inputs={"u": cfg.input_signal()},
        x0=cfg.x0,
        t_end=cfg.t_end,
        sample_period=cfg.sample_period,
        noise_std=cfg.noise_std or None,
        seed=cfg.seed if cfg.noise_std else None,
    )


def _rms(x: np.ndarray) -> list[float]:
    return np.sqrt(np.mean(x**2, axis=0)).tolist()


def compute_metrics(result: EstimationResult, cfg: ManipulatorConfig) -> dict[str, Any]:
    """The metrics of ``metrics.json`` (see the module docs of the experiment)."""
    t = result.t
    h = cfg.sample_period
    tc = cfg.change_time
    w1 = (t >= 5.0) & (t < tc)
    w2 = t >= tc + 5.0
    after = t >= tc
    out: dict[str, Any] = {}
    for name, run in result.estimates.items():
        err = run.theta - result.theta_true
        e = np.abs(run.prediction_error).sum(axis=1)
        th1 = run.theta[t >= 5.0, 0]
        out[name] = {
            "param_error_rms_5_15": _rms(err[w1]),
            "param_error_rms_20_end": _rms(err[w2]) if w2.any() else None,
            "theta1_error_max_after_change": float(np.max(np.abs(err[after, 0]))),
            "theta1_total_variation": float(np.sum(np.abs(np.diff(th1)))),
            "prediction_error_integral": float(np.sum(e) * h),
            "prediction_error_integral_after_change": float(np.sum(e[after]) * h),
        }
    return {"experiment": "manipulator", "estimators": out}


def config_dict(cfg: ManipulatorConfig, estimators: dict[str, AbstractEstimator]) -> dict:
    """Everything needed to re-run the experiment elsewhere."""
    before, after, physics = cfg.true_parameters()
    d = asdict(cfg)
    d.update(
        {
            "experiment": "manipulator",
            "variant": cfg.variant,
            "variant_description": VARIANTS[cfg.variant][0],
            "theta_nominal": cfg.theta_nominal.tolist(),
            "theta_true_before_change": before.tolist(),
            "theta_true_after_change": after.tolist(),
            "physical_truth": physics,
            "input": cfg.input_signal().describe(),
            "hopfield": {"beta": cfg.beta, "lower": list(cfg.lower), "upper": list(cfg.upper),
                         "substeps": cfg.hopfield_substeps,
                         "step_tolerance": cfg.hopfield_step_tolerance},
            "estimators": {k: v.hyperparameters() for k, v in estimators.items()},
        }
    )
    return d


def quick_config(variant: str = "paper") -> ManipulatorConfig:
    """The same experiment on a shorter horizon (still covering the change and 5 s after)."""
    return make_config(variant, quick=True)
