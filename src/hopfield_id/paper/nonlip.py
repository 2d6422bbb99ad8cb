r"""Section 5.2 of the paper: the non-LIP system of Eq. 11 and the open questions.

$$
\dot x = u + x\,\theta_1 e^{\theta_2 x}
$$

estimated by the high-order Hopfield network built from its Taylor expansion of order 2
at θ = 0 (the paper's choice: nominal 0, box (−1, 1)², Eq. 12-13), with an initial
parameter error and a sudden change of both parameters at t = 20 s. The paper gives no
values for the rest; `NonlipConfig` holds every choice, `VARIANTS` names the
starting settings (``paper``, the default, and ``wide-box``, the model file's own box)
and ``docs/high-order.md`` explains them. Compared estimators: ``hopfield_order2``
(paper), ``hopfield_exact`` (no truncation), ``gradient`` (the nonlinear gradient law with
the gain matched to the network at the centre of the box, $k_j = \kappa d_j^2/\beta$)
and ``ekf`` (extended Kalman filter on random-walk parameters).

`run_study` is the study of the paper's open questions (Taylor order, moving
expansion point, $\beta$) on Eq. 11 and on a three-parameter kinetic model (the
built-in model ``kinetic``). Figures, the claims map and the report are written by
`hopfield_id.paper.nonlip_report.reproduce`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from ..errors import SettingError
from ..estimators.base import AbstractSignalEstimator
from ..estimators.ekf import ExtendedKalmanFilter
from ..estimators.highorder import HighOrderHopfield, NonlinearGradient
from ..model.graybox import GrayBoxModel
from ..simulation.estimation import cosimulate, replay
from ..simulation.measure import measure
from ..simulation.plant import simulate_plant
from ..simulation.results import EstimationResult
from ..studies.scenarios import NONLIP_ESTIMATOR_SETTINGS, NonlipSetup
from ..studies.sweep.features import compute_features
from ..studies.sweep.setups import with_parameter_change
from .claims import (
    ClaimCheck,
    NonlipCriteria,
    nonlip_claims,
    nonlip_features,
)

__all__ = [
    "PAPER_BETA",
    "VARIANTS",
    "KineticConfig",
    "NonlipConfig",
    "claim_features",
    "compute_metrics",
    "criteria",
    "default_estimators",
    "evaluate_claims",
    "make_config",
    "paper_key",
    "run_experiment",
    "run_study",
    "setup_fields",
]

#: β of the paper's network: at the centre of the box (d = 1, κ = 1) its gain
#: k = κd²/β is √(10·100), the small-signal gain of the Section 5.1 network.
PAPER_BETA = 1.0 / math.sqrt(10.0 * 100.0)
_WIDE = NonlipSetup()


@dataclass(frozen=True)
class NonlipConfig(NonlipSetup):
    """Every constant of the Section 5.2 experiment: the plant of
    [`NonlipSetup`][hopfield_id.studies.scenarios.NonlipSetup] plus the estimators' settings.
    The defaults are the paper's network (variant ``paper``, ``docs/high-order.md``):
    nominal 0, box (−1, 1)², Taylor order 2 at 0 with V = ‖e‖² (Eq. 12-13).

    ``theta2_change`` records the θ2 jump in box half widths that set
    ``theta_after[1]`` (None: ``theta_after`` as given); ``taylor_order`` is an integer
    or ``"exact"`` (no truncation)."""

    theta_before: tuple[float, ...] = (-0.5, -0.1)
    theta_after: tuple[float, ...] = (-0.7, 0.4)
    input_amplitude: float = 0.5
    input_offset: float = 0.0
    x0: tuple[float, ...] = (0.0,)
    nominal: tuple[float, ...] | None = (0.0, 0.0)
    lower: tuple[float, ...] | None = (-1.0, -1.0)
    upper: tuple[float, ...] | None = (1.0, 1.0)
    variant: str = "paper"
    theta2_change: float | None = 0.5
    beta: float = PAPER_BETA
    taylor_order: int | str = 2
    lyapunov_scale: float = 1.0
    substeps: int = NONLIP_ESTIMATOR_SETTINGS["highorder_hopfield"]["substeps"]
    ekf_process_noise: float = 1e-6
    ekf_measurement_noise: float = NONLIP_ESTIMATOR_SETTINGS["ekf"]["measurement_noise"]
    ekf_initial_covariance: float = NONLIP_ESTIMATOR_SETTINGS["ekf"]["initial_covariance"]


#: Named starting settings: a description and the fields that differ from the paper's.
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "paper": ("the paper's network: nominal θ = 0, box (-1, 1)^2, Taylor order 2 at 0 "
              "(Eq. 12-13, V = |e|^2), β with centre gain √(10·100)", {}),
    "wide-box": ("the model file's nominal (-1, 0.5) and box "
                 "[-3, 0.5] x [-1, 2], expansion at that nominal, V = |e|^2/2, β = 0.1, "
                 "θ2 moving 0.8 from nominal (truncation error large by construction)",
                 {"theta_before": _WIDE.theta_before, "theta_after": _WIDE.theta_after,
                  "input_amplitude": _WIDE.input_amplitude,
                  "input_offset": _WIDE.input_offset, "x0": _WIDE.x0, "nominal": None,
                  "lower": None, "upper": None, "theta2_change": None, "beta": 0.1,
                  "lyapunov_scale": NONLIP_ESTIMATOR_SETTINGS["highorder_hopfield"][
                      "lyapunov_scale"]}),
}


@dataclass(frozen=True)
class KineticConfig(NonlipConfig):
    """The three-parameter kinetic model of the study (its own box and nominal, from the
    model file; V = ‖e‖²/2)."""

    theta_before: tuple[float, ...] = (2.0, 0.5, 0.5)
    theta_after: tuple[float, ...] = (2.8, 0.9, 0.3)
    input_frequencies_hz: tuple[float, ...] = (0.05, 0.13, 0.31)
    input_amplitude: float = 1.0
    input_offset: float = 2.0
    x0: tuple[float, ...] = (1.0,)
    model: str = "kinetic"
    nominal: tuple[float, ...] | None = None
    lower: tuple[float, ...] | None = None
    upper: tuple[float, ...] | None = None
    variant: str = "kinetic"
    theta2_change: float | None = None
    beta: float = 0.1
    lyapunov_scale: float = 0.5


def _order(value: Any) -> int | str:
    """A Taylor order from the command line: an integer >= 1 or ``"exact"``."""
    if isinstance(value, str) and value.strip().lower() == "exact":
        return "exact"
    try:
        order = int(str(value))
    except ValueError:
        order = 0
    if order < 1 or isinstance(value, bool) or (isinstance(value, float)
                                                and not value.is_integer()):
        raise SettingError(f"--order must be an integer >= 1 or 'exact'; got {value!r}")
    return order


def make_config(variant: str = "paper", *, quick: bool = False, beta: float | None = None,
                theta2_change: float | None = None,
                order: int | str | None = None) -> NonlipConfig:
    """The configuration of a run: a variant of `VARIANTS`, shortened with
    ``quick``, with β, the θ2 jump (in box half widths) and the Taylor order replaced
    where given.

    Raises
    ------
    SettingError
        An unknown variant, a β that is not a finite number > 0, a θ2 change that puts
        the true θ2 outside the box, or an order that is neither an integer >= 1 nor
        ``"exact"``.
    """
    if variant not in VARIANTS:
        raise SettingError(f"unknown variant {variant!r} for nonlip; choose one of "
                           f"{', '.join(VARIANTS)}")
    cfg = NonlipConfig(variant=variant, **VARIANTS[variant][1])
    if quick:
        cfg = cfg.quick()
    if beta is not None:
        if isinstance(beta, bool) or not (isinstance(beta, int | float)
                                          and math.isfinite(beta) and beta > 0):
            raise SettingError(f"--beta must be a finite number > 0; got {beta!r}")
        cfg = replace(cfg, beta=float(beta))
    change = cfg.theta2_change if theta2_change is None else theta2_change
    if change is not None:
        if isinstance(change, bool) or not (isinstance(change, int | float)
                                            and math.isfinite(change)):
            raise SettingError(f"--theta2-change must be a finite number; got {change!r}")
        cfg = replace(with_parameter_change(cfg, "theta2", float(change)),
                      theta2_change=float(change))
    if order is not None:
        cfg = replace(cfg, taylor_order=_order(order))
    return cfg


def paper_key(cfg: NonlipConfig) -> str:
    """The label of the paper's network in results: ``hopfield_order<r>`` or
    ``hopfield_exact``."""
    return "hopfield_exact" if cfg.taylor_order == "exact" else \
        f"hopfield_order{cfg.taylor_order}"


def setup_fields(cfg: NonlipSetup) -> dict[str, Any]:
    """The plant's part of ``cfg`` (the fields of
    [`NonlipSetup`][hopfield_id.studies.scenarios.NonlipSetup]), JSON-ready."""
    return {f.name: (list(v) if isinstance(v := getattr(cfg, f.name), tuple) else v)
            for f in fields(NonlipSetup)}


def criteria(cfg: NonlipConfig) -> NonlipCriteria:
    """The constants of the claim criteria for ``cfg``."""
    return NonlipCriteria(change_time=cfg.change_time, t_end=cfg.t_end,
                          theta_before=tuple(cfg.theta_before),
                          theta_after=tuple(cfg.theta_after),
                          theta_start=tuple(cfg.gray_box().theta_nominal.tolist()))


def claim_features(result: EstimationResult, cfg: NonlipConfig) -> dict[str, dict]:
    """The claim features of every estimator of a direct run."""
    spec = nonlip_features(criteria(cfg))
    rec = result.record
    box = result.model.box
    return {name: compute_features(spec, t=result.t, theta=run.theta,
                                   truth=result.theta_true,
                                   prediction_error=run.prediction_error,
                                   signals=rec.signals, signal_names=rec.signal_names,
                                   parameter_names=result.model.parameter_names,
                                   sample_period=cfg.sample_period, lower=box.lower,
                                   upper=box.upper)
            for name, run in result.estimates.items()}


def evaluate_claims(features: dict[str, dict], cfg: NonlipConfig) -> dict[str, ClaimCheck]:
    """The claims of the paper's network in a direct run (truncation is diagnosed
    against the exact network of the same run)."""
    key = paper_key(cfg)
    exact = None if key == "hopfield_exact" else features["hopfield_exact"]
    return nonlip_claims(features[key], criteria(cfg), exact=exact)


def default_estimators(
    cfg: NonlipConfig, model: GrayBoxModel
) -> dict[str, AbstractSignalEstimator]:
    """The paper's network (``hopfield_order<r>``, or ``hopfield_exact`` with order
    ``"exact"``), ``hopfield_exact``, gain-matched ``gradient``, ``ekf``."""
    common = dict(beta=cfg.beta, lyapunov_scale=cfg.lyapunov_scale, substeps=cfg.substeps)
    d = model.box.half_width
    paper = {} if cfg.taylor_order == "exact" else {
        paper_key(cfg): HighOrderHopfield(model, variant="taylor", order=cfg.taylor_order,
                                          **common)}
    return {
        **paper,
        "hopfield_exact": HighOrderHopfield(model, variant="exact", **common),
        "gradient": NonlinearGradient(model, gain=cfg.lyapunov_scale * d**2 / cfg.beta,
                                      substeps=cfg.substeps),
        "ekf": ExtendedKalmanFilter(
            model, process_noise=cfg.ekf_process_noise,
            measurement_noise=cfg.ekf_measurement_noise,
            initial_covariance=cfg.ekf_initial_covariance),
    }


def run_experiment(
    cfg: NonlipConfig, estimators: dict[str, AbstractSignalEstimator] | None = None
) -> EstimationResult:
    """Simulate the plant, measure it and replay the estimators (the pipeline)."""
    model = cfg.gray_box()
    ests = default_estimators(cfg, model) if estimators is None else estimators
    return cosimulate(model, ests, theta=cfg.theta_schedule(),
                      inputs={"u": cfg.input_signal()}, x0=cfg.x0, t_end=cfg.t_end,
                      sample_period=cfg.sample_period)


def _windows(t: np.ndarray, cfg: NonlipConfig) -> tuple[np.ndarray, np.ndarray]:
    """Last third of each segment (before and after the change)."""
    tc, te = cfg.change_time, t[-1]
    before = (t >= tc * 2 / 3) & (t < tc)
    after = t >= tc + (te - tc) * 2 / 3
    return before, after


def compute_metrics(result: EstimationResult, cfg: NonlipConfig) -> dict[str, Any]:
    """The ``metrics.json`` document."""
    t = result.t
    before, after = _windows(t, cfg)
    xdot = result.signals[:, -1]
    out: dict[str, Any] = {"experiment": cfg.model if cfg.model != "nonlip" else "nonlip",
                           "estimators": {}}
    for name, run in result.estimates.items():
        err = run.theta - result.theta_true
        out["estimators"][name] = {
            "param_error_rms_before_change": np.sqrt(np.mean(err[before] ** 2, axis=0)).tolist(),
            "param_error_rms_after_change": np.sqrt(np.mean(err[after] ** 2, axis=0)).tolist(),
            "param_error_final": err[-1].tolist(),
            "prediction_error_rms": float(np.sqrt(np.mean(run.prediction_error ** 2))),
            "output_rms": float(np.sqrt(np.mean(result.outputs[name] ** 2))),
        }
    out["measured_output_rms"] = float(np.sqrt(np.mean(xdot**2)))
    return out


def quick_config(variant: str = "paper") -> NonlipConfig:
    """Short settings for tests: coarser sampling, 40 s horizon (the change stays at 20 s)."""
    return make_config(variant, quick=True)


def _study_rows(cfg: NonlipConfig, betas: tuple[float, ...]) -> list[dict]:
    model = cfg.gray_box()
    plant = simulate_plant(model, theta=cfg.theta_schedule(), inputs={"u": cfg.input_signal()},
                           x0=cfg.x0, t_end=cfg.t_end, sample_period=cfg.sample_period)
    record = measure(plant)
    variants: list[tuple[str, dict]] = []
    for r in (1, 2, 3):
        for exp in ("fixed", "moving"):
            variants.append((f"r={r} {exp}", dict(variant="taylor", order=r, expansion=exp)))
    variants.append(("exact", dict(variant="exact")))
    rows = []
    for beta in betas:
        ests = {name: HighOrderHopfield(model, beta=beta, lyapunov_scale=cfg.lyapunov_scale,
                                        substeps=cfg.substeps, **kw)
                for name, kw in variants}
        res = replay(ests, record)
        met = compute_metrics(res, cfg)
        for name, _ in variants:
            mm = met["estimators"][name]
            rows.append({
                "model": cfg.model, "beta": beta, "variant": name,
                "param_error_before": float(np.sqrt(np.mean(np.square(
                    np.asarray(mm["param_error_rms_before_change"]) /
                    np.abs(cfg.theta_before))))),
                "param_error_after": float(np.sqrt(np.mean(np.square(
                    np.asarray(mm["param_error_rms_after_change"]) /
                    np.abs(cfg.theta_after))))),
                "prediction_error_rms": mm["prediction_error_rms"],
            })
    return rows


STUDY_BETAS = (0.03, 0.1, 0.3, 1.0)


def run_study(*, quick: bool = False, base: NonlipConfig | None = None) -> list[dict]:
    """The study table: order x expansion point x beta on Eq. 11 (the setting of ``base``,
    default the paper's) and the kinetic model.

    Parameter errors are relative RMS errors (RMS over parameters of the window RMS error
    divided by the true magnitude) in the last third of each segment. The study runs at a
    sample period of 10 ms (20 ms with ``quick``) to keep 56 runs short.
    """
    rows = []
    dt = 2e-2 if quick else 1e-2
    t_end = 40.0 if quick else 60.0
    for cfg in (NonlipConfig() if base is None else base, KineticConfig()):
        rows += _study_rows(replace(cfg, sample_period=dt, t_end=t_end), STUDY_BETAS)
    return rows


def config_dict(cfg: NonlipConfig, estimators: dict[str, AbstractSignalEstimator]) -> dict:
    """The ``config.json`` document."""
    model = cfg.gray_box()
    return {
        "experiment": "nonlip",
        **asdict(cfg),
        "variant_description": VARIANTS[cfg.variant][0],
        "theta_nominal": model.theta_nominal.tolist(),
        "input": cfg.input_signal().describe(),
        "hopfield": {"beta": cfg.beta, "lower": model.box.lower.tolist(),
                     "upper": model.box.upper.tolist(), "taylor_order": cfg.taylor_order,
                     "lyapunov_scale": cfg.lyapunov_scale,
                     "expansion": "fixed (nominal)", "expansion_point":
                         model.theta_nominal.tolist()},
        "estimators": {k: v.hyperparameters() for k, v in estimators.items()},
    }
