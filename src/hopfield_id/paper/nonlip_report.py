"""Figures, the claims map and the report of the Section 5.2 reproduction
(`reproduce`); the experiment itself is `hopfield_id.paper.nonlip`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .._safe_write import save_figure, write_text
from ..progress import advance, expect, note
from ..report.tables import json_default, write_csv
from ..simulation.results import EstimationResult
from . import nonlip_map as nm
from .claims import NONLIP_CRITERIA, NONLIP_WORDS, ClaimCheck
from .nonlip import (
    STUDY_BETAS,
    VARIANTS,
    NonlipConfig,
    claim_features,
    compute_metrics,
    config_dict,
    default_estimators,
    evaluate_claims,
    make_config,
    paper_key,
    run_experiment,
    run_study,
)

__all__ = ["reproduce", "study_conclusion"]


def _figures(result: EstimationResult, cfg: NonlipConfig, out_dir: Path) -> list[str]:
    # Figure objects, not pyplot: no global backend or figure registry is touched.
    from matplotlib.figure import Figure

    outside = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0)}
    t = result.t
    files = []
    for j, fig_no in ((0, 4), (1, 5)):
        fig = Figure(figsize=(8, 3.5), layout="constrained")
        ax = fig.add_subplot()
        ax.plot(t, result.theta_true[:, j], "k", lw=2, label="true")
        for name, run in result.estimates.items():
            ax.plot(t, run.theta[:, j], lw=1, label=name)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"theta{j + 1}")
        ax.set_title(f"Figure {fig_no}: estimation of theta{j + 1}")
        ax.legend(fontsize=8, **outside)
        name = f"figure{fig_no}_theta{j + 1}.png"
        save_figure(fig, out_dir / name, dpi=120)
        files.append(name)
    key = paper_key(cfg)
    fig = Figure(figsize=(8, 5), layout="constrained")
    a1, a2 = fig.subplots(2, 1, sharex=True)
    a1.plot(t, result.measured("xdot"), "k", lw=2, label="actual xdot")
    a1.plot(t, result.outputs[key][:, 0], "r--", lw=1, label=f"predicted ({key})")
    a1.legend(fontsize=8, **outside)
    a1.set_title("Figure 6: predicted and actual output")
    a2.plot(t, result.estimates[key].prediction_error[:, 0], "r", lw=1)
    a2.set_ylabel("prediction error")
    a2.set_xlabel("t [s]")
    save_figure(fig, out_dir / "figure6_output.png", dpi=120)
    files.append("figure6_output.png")
    return files


def _study_markdown(rows: list[dict]) -> str:
    lines = []
    for model in dict.fromkeys(r["model"] for r in rows):
        lines += [f"#### Model `{model}`", "",
                  "relative parameter error before / after the change, prediction error RMS", "",
                  "| variant | " + " | ".join(f"beta={b:g}" for b in STUDY_BETAS) + " |",
                  "|---|" + "---|" * len(STUDY_BETAS)]
        for variant in dict.fromkeys(r["variant"] for r in rows if r["model"] == model):
            cells = []
            for b in STUDY_BETAS:
                r = next(x for x in rows if x["model"] == model and x["variant"] == variant
                         and x["beta"] == b)
                cells.append(f"{r['param_error_before']:.3f} / {r['param_error_after']:.3f} / "
                             f"{r['prediction_error_rms']:.3g}")
            lines.append(f"| {variant} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def study_conclusion(rows: list[dict]) -> str:
    """Conclusions derived from the study numbers."""
    out = []
    for model in dict.fromkeys(r["model"] for r in rows):
        sub = [r for r in rows if r["model"] == model]
        best = min(sub, key=lambda r: r["param_error_after"])

        def mean(v: str, sub: list[dict] = sub) -> float:
            return float(np.mean([r["param_error_after"] for r in sub if r["variant"] == v]))

        by = {v: mean(v) for v in dict.fromkeys(r["variant"] for r in sub)}
        exact = {r["beta"]: r["param_error_after"] for r in sub if r["variant"] == "exact"}
        gap = max(abs(r["param_error_after"] - exact[r["beta"]]) for r in sub
                  if r["variant"] in ("r=2 moving", "r=3 moving"))
        per_beta = {b: float(np.mean([r["param_error_after"] for r in sub if r["beta"] == b]))
                    for b in STUDY_BETAS}
        out.append(
            f"- `{model}`: lowest after-change error {best['param_error_after']:.3f} "
            f"({best['variant']}, beta = {best['beta']:g}). Mean over beta of the after-change "
            "error: " + ", ".join(f"{k} {v:.3f}" for k, v in by.items()) + ". With a moving "
            f"expansion point, orders 2 and 3 match the exact variant within {gap:.1e} (the "
            "re-expanded polynomial has the exact gradient and Hessian at the current "
            "estimate). Mean after-change error per beta: "
            + ", ".join(f"{b:g}: {v:.3f}" for b, v in per_beta.items()) + "."
        )
    out.append(
        "- So the open question 'which Taylor order' has a simple answer in these runs: with a "
        "fixed expansion point the error after a large parameter change is set by truncation "
        "and is not monotone in the order, while re-expanding around the current estimate "
        "removes the truncation bias at every order >= 2 and makes the network equivalent to "
        "the exact one; the order then only matters for cost. Beta trades speed against "
        "the error that remains after the change, see the per-beta means; the best beta "
        "differs between the models, so no single value is recommended."
    )
    return "\n".join(out)


def _claim_lines(checks: dict[str, ClaimCheck], key: str) -> list[str]:
    lines = ["| claim | the paper's words | criterion | measured | holds |",
             "|---|---|---|---|---|"]
    for k, c in checks.items():
        nums = ", ".join(f"{n.removeprefix('measured_')} {v:.4g}" for n, v in c.metrics.items())
        lines.append(f"| `{k}` | {NONLIP_WORDS[k]} | {NONLIP_CRITERIA[k]} | {nums} | "
                     f"{'yes' if c.holds else 'no'} |")
    lines.append("")
    lines += [f"- `{k}` ({key}): {f[3]}." for k, c in checks.items() for f in c.failures]
    return lines


def _report(cfg: NonlipConfig, metrics: dict, checks: dict[str, ClaimCheck],
            map_lines: list[str], study_rows: list[dict] | None) -> str:
    key = paper_key(cfg)
    order = ("the exact squared error (no truncation)" if cfg.taylor_order == "exact"
             else f"the Taylor expansion of order {cfg.taylor_order} at the nominal point")
    lines = [
        "# Reproduction of Section 5.2: a non-linearly parameterised model", "",
        f"Variant `{cfg.variant}`: {VARIANTS[cfg.variant][0]}.", "",
        "Model (Eq. 11): x' = u + x theta1 exp(theta2 x); high-order Hopfield network on "
        f"{order}, beta = {cfg.beta:.4g}, V = {cfg.lyapunov_scale:g} ||e||^2, box "
        f"{cfg.gray_box().box.lower.tolist()} .. {cfg.gray_box().box.upper.tolist()}. True "
        f"parameters {list(cfg.theta_before)} until t = {cfg.change_time} s, then "
        f"{[float(f'{v:.6g}') for v in cfg.theta_after]}"
        + (f" (theta2 jump {cfg.theta2_change:g} half widths)" if cfg.theta2_change is not None
           else "")
        + f"; estimates start at nominal {cfg.gray_box().theta_nominal.tolist()}. Input "
        f"{cfg.input_offset:g} + Schroeder 3-sine of {cfg.input_amplitude:g} each. Horizon "
        f"{cfg.t_end} s, sample period {cfg.sample_period} s. Every constant is in "
        "config.json.", "",
        f"## Claims of the paper at this run's settings (`{key}`)", "",
        "Criteria fixed before any run (`docs/high-order.md`).", "",
        *_claim_lines(checks, key), "", *map_lines, "", "## Metrics", "",
        "| estimator | RMS error before (theta1, theta2) | after | prediction error RMS |",
        "|---|---|---|---|",
    ]
    for name, m in metrics["estimators"].items():
        b = ", ".join(f"{v:.3g}" for v in m["param_error_rms_before_change"])
        a = ", ".join(f"{v:.3g}" for v in m["param_error_rms_after_change"])
        lines.append(f"| {name} | {b} | {a} | {m['prediction_error_rms']:.3g} |")
    lines += ["", "Errors are RMS over the last third of each segment. The EKF carries a "
              "covariance (a second-order method) and is the baseline to beat."]
    if study_rows is not None:
        lines += ["", "## Study: Taylor order, moving expansion point and beta", "",
                  "Cells: relative parameter error in the last third before the change / after "
                  "the change / RMS prediction error (whole record).", "",
                  _study_markdown(study_rows), "### Conclusion", "", study_conclusion(study_rows)]
    return "\n".join(lines) + "\n"


def reproduce(out_dir: Path, *, quick: bool = False, study: bool = False,
              variant: str = "paper", beta: float | None = None,
              theta2_change: float | None = None, order: int | str | None = None,
              scheduler: Any = "local", workers: int | None = None) -> dict[str, Any]:
    """Run Section 5.2 and write figures, ``config.json``, ``timeseries.csv``,
    ``metrics.json``, the claims map (``claims_map.csv``, ``claims_map.png``) and
    ``report.md`` (with the study when ``study``) to ``out_dir``.

    Parameters
    ----------
    out_dir : path
    quick : bool
        Coarser sampling, 40 s horizon and a coarse map.
    study : bool
        Also run the study of the open questions (order, expansion point, β).
    variant : str
        A name of `VARIANTS`.
    beta, theta2_change, order
        Replace the variant's β, θ2 jump (half widths) and Taylor order of the direct run
        (the map's grid stays the variant's).
    scheduler, workers
        Where the map's sweep runs (see [`hopfield_id.studies.sweep.run_sweep`][]).

    Returns
    -------
    dict
        The metrics written to ``metrics.json`` (with ``claims``, and ``study`` rows).
    """
    cfg = make_config(variant, quick=quick, beta=beta, theta2_change=theta2_change,
                      order=order)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    model = cfg.gray_box()
    estimators = default_estimators(cfg, model)
    expect(4 if study else 3)
    note("the paper's run")
    result = run_experiment(cfg, estimators)
    metrics = compute_metrics(result, cfg)
    feats = claim_features(result, cfg)
    checks = evaluate_claims(feats, cfg)
    base = make_config(variant, quick=quick)
    advance(1, note="claims map")
    cells = nm.compute_map(base, out_dir, quick=quick, scheduler=scheduler, workers=workers)
    rows = None
    if study:
        advance(1, note="study of the open questions")
        rows = run_study(quick=quick, base=cfg)
    advance(1, note="figures and report")
    write_csv(result.to_dataframe(), out_dir / "timeseries.csv", significant=17)
    write_text(out_dir / "config.json", json.dumps(config_dict(cfg, estimators), indent=2,
                                                    default=json_default))
    full = {**metrics, "variant": cfg.variant, "paper_network": paper_key(cfg),
            "claims": {k: c.holds for k, c in checks.items()},
            "claim_metrics": {k: c.metrics for k, c in checks.items()},
            "claim_failures": {k: [f[3] for f in c.failures] for k, c in checks.items()},
            "claim_features": feats,
            "claims_map_summary": nm.map_summary(cells, checks, str(cfg.taylor_order))}
    if rows is not None:
        full["study"] = rows
        write_text(out_dir / "study.json", json.dumps(rows, indent=2))
    write_text(out_dir / "metrics.json", json.dumps(full, indent=2, default=json_default))
    _figures(result, cfg, out_dir)
    nm.write_map(cells, cfg, out_dir)
    write_text(out_dir / "report.md", _report(cfg, metrics, checks,
                                               nm.map_lines(cells, cfg, quick), rows))
    advance(1)
    return full
