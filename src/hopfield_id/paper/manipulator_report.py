"""Figures, the claims map and the report of the Section 5.1 reproduction."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .._safe_write import save_figure, write_text
from ..errors import SettingError
from ..estimators import Gradient, Hopfield
from ..progress import advance, expect, note
from ..report.claims import claims_map_figure
from ..report.figures import plot_parameter_error, plot_parameters, plot_prediction_error_integral
from ..report.tables import json_default, write_csv
from ..simulation.results import EstimationResult
from . import manipulator_map as mm
from .claims import (
    MANIPULATOR_CRITERIA,
    MANIPULATOR_WORDS,
    OSCILLATION_PATH,
    WINDUP_FRACTION,
    ClaimCheck,
)
from .claims_map import (
    MapCell,
    binding_text,
    failure_text,
    map_table,
    nearest,
    region_text,
    summarise_map,
)
from .manipulator import (
    PAPER_ESTIMATORS,
    VARIANTS,
    ManipulatorConfig,
    claim_features,
    compute_metrics,
    config_dict,
    criteria,
    default_estimators,
    evaluate_claims,
    make_config,
    run_experiment,
)

SENSITIVITY_BETAS = (0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)
SENSITIVITY_GAINS = (1.0, 3.0, 10.0, 30.0, 100.0)


def write_figures(result: EstimationResult, cfg: ManipulatorConfig, out_dir: Path) -> None:
    """``fig2_theta1_error.png``, ``fig3_prediction_error_integral.png``, ``fig_parameters.png``."""
    tc = (cfg.change_time,)
    error = plot_parameter_error(result, 0, PAPER_ESTIMATORS, change_times=tc,
                                 title="Estimation error for θ1 (cf. paper Figure 2)")
    save_figure(error, out_dir / "fig2_theta1_error.png", dpi=120)
    integral = plot_prediction_error_integral(
        result, PAPER_ESTIMATORS, change_times=tc,
        title="Integral of prediction error (cf. paper Figure 3)")
    save_figure(integral, out_dir / "fig3_prediction_error_integral.png", dpi=120)
    save_figure(plot_parameters(result, None, bounds=(cfg.lower, cfg.upper), change_times=tc),
                out_dir / "fig_parameters.png", dpi=120)


def convergence_time(t: np.ndarray, theta: np.ndarray, truth: np.ndarray, end: float,
                     tol: float = 0.05) -> float | None:
    """First time after which every parameter stays within ``tol`` relative error until
    ``end`` (None when that never happens)."""
    sel = t < end
    rel = np.abs(theta[sel] - truth[sel]) / np.abs(truth[sel])
    bad = np.flatnonzero(np.any(rel > tol, axis=1))
    if bad.size == 0:
        return float(t[0])
    if bad[-1] + 1 >= sel.sum():
        return None
    return float(t[bad[-1] + 1])


def beta_sensitivity(cfg: ManipulatorConfig, result: EstimationResult) -> dict[str, Any]:
    """Re-run the network for several β and the gradient law for several k on the same
    measurements: how much the conclusions depend on the one untuned setting."""
    model = cfg.model()
    samples = model.linear_regression().samples(result.signals)
    t = result.t
    w = (t >= 5.0) & (t < cfg.change_time)
    rows: dict[str, Any] = {"hopfield": {}, "gradient": {}}
    thn = cfg.theta_nominal
    for beta in SENSITIVITY_BETAS:
        est = Hopfield(beta=beta, lower=cfg.lower, upper=cfg.upper, theta0=thn,
                       substeps=cfg.hopfield_substeps,
                       step_tolerance=cfg.hopfield_step_tolerance)
        run = est.run(samples.A, samples.y, cfg.sample_period)
        err = run.theta - result.theta_true
        rows["hopfield"][beta] = {
            "rms_5_15": float(np.sqrt(np.mean(err[w] ** 2))),
            "tv_theta1": float(np.sum(np.abs(np.diff(run.theta[t >= 5.0, 0])))),
            "theta1_max_after": float(np.max(np.abs(err[t >= cfg.change_time, 0]))),
        }
    for k in SENSITIVITY_GAINS:
        run = Gradient(gain=k, theta0=thn).run(samples.A, samples.y, cfg.sample_period)
        err = run.theta - result.theta_true
        rows["gradient"][k] = {
            "rms_5_15": float(np.sqrt(np.mean(err[w] ** 2))),
            "tv_theta1": float(np.sum(np.abs(np.diff(run.theta[t >= 5.0, 0])))),
            "theta1_max_after": float(np.max(np.abs(err[t >= cfg.change_time, 0]))),
        }
    rows["convergence_time"] = {
        name: convergence_time(t, r.theta, result.theta_true, cfg.change_time)
        for name, r in result.estimates.items()
    }
    return rows


def _fmt(x: Any) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "never"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


_TITLES = {"a": "(a) converges; k = 10 not yet at 15 s", "b": "(b) less oscillation than k = 100",
           "c": "(c) θ1 unaffected by the change", "d": "(d) accurate prediction"}


def _claim_lines(checks: dict[str, ClaimCheck]) -> list[str]:
    yes = {True: "**holds**", False: "**does not hold**"}
    lines = []
    for k in mm.CLAIMS:
        c = checks[k]
        nums = ", ".join(f"{n} {_fmt(v)}" for n, v in c.metrics.items())
        lines += [f"**({k})** *\"{MANIPULATOR_WORDS[k]}\"* — criterion: "
                  f"{MANIPULATOR_CRITERIA[k]}: {yes[c.holds]}. Measured: {nums}."]
        lines += [f"- {f[3]}." for f in c.failures]
        lines.append("")
    return lines


def _map_lines(cells: list[MapCell], cfg: ManipulatorConfig, quick: bool) -> list[str]:
    """The claims-map section of ``report.md``."""
    betas = sorted({c.settings["beta"] for c in cells})
    amps = sorted({c.settings["input_amplitude"] for c in cells})
    here = {"beta": cfg.beta, "input_amplitude": cfg.input_amplitude}
    near = nearest(cells, here, log_axes=("beta", "input_amplitude"))
    on_grid = mm.is_on_grid(cfg.beta, betas) and mm.is_on_grid(cfg.input_amplitude, amps)
    region = region_text(cells, lambda c: c.all_hold, mm.AXES)
    L = ["## Claims map", "",
         f"{len(betas)} values of β from {betas[0]:.3g} to {betas[-1]:.3g} (β₀·10^(j/4) "
         f"around β₀ = {make_config(cfg.variant).beta:.4g}; centre gains d̄²/(2β) from "
         f"{max(c.settings['centre_gain'] for c in cells):,.0f} down to "
         f"{min(c.settings['centre_gain'] for c in cells):.3g}) × input amplitudes "
         + ", ".join(f"{a:g}" for a in amps) + " N·m"
         + (" (quick grid)" if quick else "") + ", gradient gains 10 and 100, variant "
         f"`{cfg.variant}`. Files: `claims_map.csv`, `claims_map.png`; the runs are in "
         "`claims_map_sweep/`.", "",
         f"**All four claims hold together:** {region}.", "",
         "Where the other three hold together (the claim that is left out is the one that "
         "closes the region):", ""]
    L += [f"- {s}." for s in binding_text(cells, mm.CLAIMS, mm.AXES)]
    L += [""]
    inside = near.all_hold
    status = ", ".join(f"({k}) {'holds' if near.checks[k].holds else 'fails'}"
                       for k in mm.CLAIMS)
    if on_grid:
        L.append(f"**This run** (β = {cfg.beta:.4g}, {cfg.input_amplitude:g} N·m) is a grid "
                 f"cell: {status}; it lies {'inside' if inside else 'outside'} the region "
                 "where all claims hold.")
    else:
        L.append(f"**This run** (β = {cfg.beta:.4g}, {cfg.input_amplitude:g} N·m) is off the "
                 f"grid; its nearest cell (β = {near.settings['beta']:.4g}, "
                 f"{near.settings['input_amplitude']:g} N·m) has {status}.")
    held = [c for c in cells if c.all_hold]
    if held and not inside:
        best = nearest(held, here, log_axes=("beta", "input_amplitude"))
        L.append(f"The nearest cell where all hold is β = {best.settings['beta']:.4g} "
                 f"(centre gain {best.settings['centre_gain']:.3g}) at "
                 f"{best.settings['input_amplitude']:g} N·m.")
    L += ["", "### Where each claim fails, and why", "",
          "Mechanisms are diagnosed from the measured numbers (`hopfield_id.paper.claims`): "
          f"a network estimate near a bound of the box for more than {WINDUP_FRACTION:.0%} "
          "of the samples is wound up at the bound (tanh saturated, gain collapsed); "
          f"otherwise an estimate that travelled more than {OSCILLATION_PATH:g}× the "
          "distance it had to go oscillates, and one that did not reach the band travelling "
          "less is too slow (gain too low for the excitation). Claim (b) measures the "
          "oscillation itself: the amplitude of θ̂1's swing about its moving mean over one "
          "period of the input's slowest component.", ""]
    for k in mm.CLAIMS:
        L.append(f"**({k})** holds: "
                 + region_text(cells, lambda c, k=k: c.checks[k].holds, mm.AXES) + ".")
        L += [f"- {s}" for s in failure_text(cells, k, mm.AXES, here,
                                             ("beta", "input_amplitude"))]
        L.append("")
    return L


def render(metrics: dict[str, Any], cfg: ManipulatorConfig, sensitivity: dict[str, Any],
           checks: dict[str, ClaimCheck], cells: list[MapCell], *, quick: bool) -> str:
    """``report.md``: the claims of Section 5.1 at the run's settings, the claims map and
    the sensitivity table, with the measured numbers."""
    m = metrics["estimators"]
    L = ["# Section 5.1 reproduction: single-link manipulator", ""]
    if quick:
        L += [f"*Quick run*: horizon {cfg.t_end} s, sample period {cfg.sample_period} s, "
              "coarse map. Numbers differ from the full run.", ""]
    L += [f"Variant `{cfg.variant}`: {VARIANTS[cfg.variant][0]}. Horizon {cfg.t_end} s, "
          f"sample period {cfg.sample_period} s, load change at {cfg.change_time} s (mass "
          f"x{cfg.mass_factor_after_change}), input {cfg.input_amplitude:g} N·m per "
          f"component. Hopfield β = {cfg.beta:.4g}, box {list(cfg.lower)} .. "
          f"{list(cfg.upper)}. All estimators start at nominal θn = "
          f"{cfg.theta_nominal.tolist()}.", ""]
    L += ["## Measured metrics", "",
          "| estimator | RMS error 5-15 s (θ1, θ2, θ3) | RMS error 20 s-end | max abs θ1 error "
          "after 15 s | TV of θ1 from 5 s | ∫abs(e) dt | ∫abs(e) dt after 15 s |",
          "|---|---|---|---|---|---|---|"]
    for name, r in m.items():
        late = r["param_error_rms_20_end"]
        L.append(
            f"| {name} | {', '.join(_fmt(v) for v in r['param_error_rms_5_15'])} | "
            f"{', '.join(_fmt(v) for v in late) if late else 'n/a'} | "
            f"{_fmt(r['theta1_error_max_after_change'])} | {_fmt(r['theta1_total_variation'])} | "
            f"{_fmt(r['prediction_error_integral'])} | "
            f"{_fmt(r['prediction_error_integral_after_change'])} |")
    L += ["", f"Gain-matched rows: `hopfield_matched_k100` uses β = {cfg.matched_beta(100):.4g} "
          "(centre-of-box gain d̄²/(2β) = 100, d̄² the geometric mean of the squared half "
          f"widths); `gradient_matched_beta` uses k = {cfg.matched_gain():.4g}, the gain of "
          f"the network with β = {cfg.beta:.4g} at the centre of the box.", ""]
    band = criteria(cfg).band
    L += ["## The paper's claims at this run's settings", "",
          f"Criteria fixed before any run (`docs/manipulator.md`); δ = {band:.4g} (5 % of "
          "the initial θ1 error).", ""]
    L += _claim_lines(checks)
    L += _map_lines(cells, cfg, quick)
    L += ["## Sensitivity to β and k on this run's measurements", "",
          "| Hopfield β | RMS error 5-15 s | TV θ1 | max abs θ1 error after change |",
          "|---|---|---|---|"]
    for beta, r in sensitivity["hopfield"].items():
        L.append(f"| {beta:.4g} | {_fmt(r['rms_5_15'])} | {_fmt(r['tv_theta1'])} | "
                 f"{_fmt(r['theta1_max_after'])} |")
    L += ["", "| gradient k | RMS error 5-15 s | TV θ1 | max abs θ1 error after change |",
          "|---|---|---|---|"]
    for k, r in sensitivity["gradient"].items():
        L.append(f"| {k:g} | {_fmt(r['rms_5_15'])} | {_fmt(r['tv_theta1'])} | "
                 f"{_fmt(r['theta1_max_after'])} |")
    L += ["", "Both laws are integrated without numerical error that matters (the gradient "
          "law exactly, the network with exponential Rosenbrock-Euler sub-steps verified by "
          "step halving), so the oscillations seen are the estimators' own. Every number "
          "above comes from `metrics.json`, `claims_map.csv` and the runs of this command; "
          "nothing was tuned to make a claim pass. See `docs/manipulator.md` for the "
          "choices."]
    return "\n".join(L) + "\n"


def write_map(cells: list[MapCell], cfg: ManipulatorConfig, out_dir: Path) -> None:
    """``claims_map.csv`` and ``claims_map.png``."""
    table = map_table(cells, mm.CLAIMS)
    write_csv(table, out_dir / "claims_map.csv")
    fig = claims_map_figure(
        table, x="beta", y="input_amplitude",
        claims=[(f"claim_{k}", _TITLES[k]) for k in mm.CLAIMS] + [("all_hold", "all hold")],
        marker={"beta": cfg.beta, "input_amplitude": cfg.input_amplitude}, log_x=True,
        log_y=True, title=f"Section 5.1 claims map, variant {cfg.variant}")
    save_figure(fig, out_dir / "claims_map.png", dpi=120)


def map_summary(cells: list[MapCell], checks: dict[str, ClaimCheck]) -> list[dict[str, Any]]:
    """The rows of ``summary.md`` for Section 5.1."""
    rows = summarise_map(cells, mm.CLAIMS, checks, mm.AXES)
    return [{"claim": f"5.1 ({r.claim})", "words": MANIPULATOR_WORDS[r.claim],
             "criterion": MANIPULATOR_CRITERIA[r.claim], "holds_at_run": r.holds_at_run,
             "where": r.where, "why_not": r.why_not} for r in rows] + [
        {"claim": "5.1 all", "words": "(all four together)",
         "criterion": "(a)-(d)", "holds_at_run": all(c.holds for c in checks.values()),
         "where": region_text(cells, lambda c: c.all_hold, mm.AXES),
         "why_not": "see each claim"}]


def reproduce(out_dir: Path, *, quick: bool = False, study: bool = False,
              variant: str = "paper", beta: float | None = None,
              input_amplitude: float | None = None, scheduler: Any = "local",
              workers: int | None = None) -> dict[str, Any]:
    """Run Section 5.1 and write figures, ``config.json``, ``timeseries.csv``,
    ``metrics.json``, the claims map (``claims_map.csv``, ``claims_map.png``) and
    ``report.md`` to ``out_dir``.

    Parameters
    ----------
    out_dir : path
    quick : bool
        Shorter horizon, coarser sampling and a coarse map.
    study : bool
        Not available for this experiment (use ``hopfield-id sweep``).
    variant : str
        A name of `VARIANTS`.
    beta, input_amplitude : float, optional
        Replace the variant's β and input amplitude of the direct run (the map's grid
        stays the variant's).
    scheduler, workers
        Where the map's sweep runs (see [`hopfield_id.studies.sweep.run_sweep`][]).

    Returns
    -------
    dict
        The metrics written to ``metrics.json``.
    """
    if study:
        raise SettingError("the manipulator experiment has no --study; its study of beta "
                           "against the gradient gain is a sweep: run `hopfield-id sweep "
                           "--preset beta-study` (with --quick for the short version)")
    cfg = make_config(variant, quick=quick, beta=beta, input_amplitude=input_amplitude)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    estimators = default_estimators(cfg)
    expect(4)
    note("the paper's run")
    result = run_experiment(cfg, estimators)
    metrics = compute_metrics(result, cfg)
    feats = claim_features(result, cfg)
    checks = evaluate_claims(feats, cfg)
    advance(1, note="claims map")
    cells = mm.compute_map(make_config(variant, quick=quick), out_dir, quick=quick,
                           scheduler=scheduler, workers=workers)
    advance(1, note="figures and tables")
    metrics["variant"] = cfg.variant
    metrics["claims"] = {k: c.holds for k, c in checks.items()}
    metrics["claim_metrics"] = {k: c.metrics for k, c in checks.items()}
    metrics["claim_failures"] = {k: [f[3] for f in c.failures] for k, c in checks.items()}
    metrics["claim_features"] = {k: feats[k] for k in PAPER_ESTIMATORS}
    metrics["claims_map_summary"] = map_summary(cells, checks)
    write_text(out_dir / "config.json", json.dumps(config_dict(cfg, estimators), indent=2))
    write_text(out_dir / "metrics.json", json.dumps(metrics, indent=2, default=json_default))
    write_csv(result.to_dataframe(), out_dir / "timeseries.csv")
    write_figures(result, cfg, out_dir)
    write_map(cells, cfg, out_dir)
    advance(1, note="beta sensitivity and report")
    sensitivity = beta_sensitivity(cfg, result)
    write_text(out_dir / "report.md", render(metrics, cfg, sensitivity, checks, cells,
                                              quick=quick))
    advance(1)
    return metrics
