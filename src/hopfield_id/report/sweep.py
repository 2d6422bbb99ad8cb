"""Sweep outputs: ``summary.json``, the summary figures and ``report.md``.

Nothing is computed here: the runs come from [`hopfield_id.studies.sweep.run_sweep`][],
the statistics from `hopfield_id.studies.sweep.summary` and the β-study analysis
from `hopfield_id.studies.sweep.beta_study`. Figures are
`matplotlib.figure.Figure` objects (no pyplot state).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .._safe_write import save_figure, write_text
from ..studies.scenarios import scenario_from_spec
from ..studies.sweep import (
    WORKER_TIMEOUT,
    Design,
    SweepResult,
    mean_square_half_width,
    run_sweep,
    table_format,
)
from ..studies.sweep import beta_study as bs
from ..studies.sweep import summary as sm
from ..studies.sweep.beta_study import FACTOR
from ..studies.sweep.summary import METRIC


def _varied(df: pd.DataFrame, est: str, design_axes: dict[str, list[str]]) -> list[str]:
    """The varied settings of ``est`` to plot: none when no run of it completed (a design
    whose runs all failed has no metric to draw)."""
    if METRIC not in df.columns or not (
            (df["status"] == "ok") & (df["estimator"] == est)).any():
        return []
    return [c for c in design_axes.get(est, []) if c in df.columns]


__all__ = ["beta_vs_k_figure", "error_lines", "heatmaps", "render_beta_study",
           "render_generic", "seed_distributions", "sweep", "write_figures", "write_outputs"]


def _snr_label(v: float) -> str:
    return "noise free" if not math.isfinite(v) else f"{v:g} dB SNR"


def _log_axis(values: np.ndarray) -> bool:
    v = values[np.isfinite(values)]
    return bool(v.size and np.all(v > 0) and v.max() / v.min() > 20)


def error_lines(table: pd.DataFrame, design_axes: dict[str, list[str]]) -> Figure | None:
    """Median ``param_error`` (IQR band) against each estimator's first varied
    hyperparameter, one line per noise level and start."""
    ests = [e for e in design_axes if _varied(table, e, design_axes)]
    if not ests:
        return None
    fig = Figure(figsize=(5.0 * len(ests), 4.0), layout="constrained")
    axes = fig.subplots(1, len(ests), squeeze=False)[0]
    ok = table[table["status"] == "ok"]
    for ax, est in zip(axes, ests, strict=True):
        x = _varied(table, est, design_axes)[0]
        sub = ok[ok["estimator"] == est]
        for (snr, start), grp in sub.groupby(["snr_db", "start"], sort=False):
            st = grp.groupby(x)[METRIC].quantile([0.25, 0.5, 0.75]).unstack()
            line, = ax.plot(st.index, st[0.5], marker="o", ms=3,
                            label=f"{_snr_label(snr)}, {start} start")
            ax.fill_between(st.index, st[0.25], st[0.75], color=line.get_color(), alpha=0.2)
        if _log_axis(sub[x].to_numpy(float)):
            ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(x)
        ax.set_ylabel("param_error (median, IQR over seeds)")
        ax.set_title(est)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def heatmaps(table: pd.DataFrame, design_axes: dict[str, list[str]]) -> Figure | None:
    """log10 median ``param_error`` over two axes per estimator: its first two varied
    hyperparameters, or its first one against the noise level."""
    ests = [e for e in design_axes if _varied(table, e, design_axes)]
    if not ests:
        return None
    fig = Figure(figsize=(5.0 * len(ests), 4.0), layout="constrained")
    axes = fig.subplots(1, len(ests), squeeze=False)[0]
    ok = table[table["status"] == "ok"]
    for ax, est in zip(axes, ests, strict=True):
        v = _varied(table, est, design_axes)
        x, y = (v[0], v[1]) if len(v) > 1 else (v[0], "snr_db")
        sub = ok[ok["estimator"] == est]
        grid = sub.groupby([y, x])[METRIC].median().unstack()
        im = ax.imshow(np.log10(grid.to_numpy(float)), aspect="auto", origin="lower",
                       cmap="viridis")
        ax.set_xticks(range(grid.shape[1]), tick_labels(grid.columns),
                      rotation=60, fontsize=7)
        ax.set_yticks(range(grid.shape[0]),
                      [_snr_label(r) for r in grid.index] if y == "snr_db"
                      else tick_labels(grid.index),
                      fontsize=7)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(f"{est}: log10 median param_error")
        fig.colorbar(im, ax=ax)
    return fig


def tick_labels(values: Any) -> list[str]:
    """Labels for the tick values: three significant digits, more where fewer would show a
    value that is not on the grid (0.9999 is "0.9999", never "1") or merge two values."""
    vals = [float(v) for v in values]
    for digits in range(3, 17):
        labels = [f"{v:.{digits}g}" for v in vals]
        exact = all(float(t) == v or math.isclose(float(t), v, rel_tol=1e-12, abs_tol=0.0)
                    for t, v in zip(labels, vals, strict=True))
        if exact and len(set(labels)) == len(set(vals)):
            return labels
    return [repr(v) for v in vals]


def seed_distributions(table: pd.DataFrame,
                       design_axes: dict[str, list[str]]) -> Figure | None:
    """Box plots of ``param_error`` over seeds at each value of the first varied
    hyperparameter, one panel per estimator and noise level."""
    ok = table[table["status"] == "ok"]
    panels = [(e, snr) for e in design_axes if _varied(table, e, design_axes)
              for snr in sorted(ok.loc[ok["estimator"] == e, "snr_db"].unique())]
    if not panels:
        return None
    fig = Figure(figsize=(5.0 * len(panels), 4.0), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (est, snr) in zip(axes, panels, strict=True):
        x = _varied(table, est, design_axes)[0]
        sub = ok[(ok["estimator"] == est) & (ok["snr_db"] == snr)]
        vals = sorted(sub[x].unique())
        ax.boxplot([sub.loc[sub[x] == v, METRIC].to_numpy() for v in vals],
                   tick_labels=tick_labels(vals))
        ax.set_yscale("log")
        ax.tick_params(axis="x", rotation=60, labelsize=7)
        ax.set_xlabel(x)
        ax.set_ylabel("param_error over seeds")
        ax.set_title(f"{est}, {_snr_label(snr)}")
    return fig


def write_figures(table: pd.DataFrame, design_axes: dict[str, list[str]],
                  out: Path) -> list[Path]:
    """Save the three summary figures that apply; returns their paths."""
    out = Path(out)
    paths = []
    for name, make in (("error_lines", error_lines), ("heatmaps", heatmaps),
                       ("seed_distributions", seed_distributions)):
        fig = make(table, design_axes)
        if fig is not None:
            p = out / f"{name}.png"
            save_figure(fig, p, dpi=110)
            paths.append(p)
    return paths


def _verdict(share: float, sh: float, sg: float) -> str:
    if share >= 0.95:
        return "holds (firm)"
    if share <= 0.05:
        return "not supported (firm)"
    return ("holds on the medians but undecided" if sh < sg
            else "not supported on the medians, undecided")


def render_beta_study(table: pd.DataFrame, study: dict[str, Any], summary: dict[str, Any],
                      *, quick: bool, scenario: dict[str, Any]) -> str:
    """Markdown of the β-study report, every statement computed from ``study``."""
    d2 = study["dbar2"]
    lines = [
        "# β study: Hopfield β against gradient gain k",
        "",
        f"Scenario: `{scenario.get('builtin', scenario.get('model'))}`"
        + (" (quick: shortened horizon and fewer seeds)" if quick else "")
        + f". Runs: {summary['runs']}, completed {summary['completed']}, failed "
        f"{summary['failed']}.",
        "",
        "## Measure (fixed before the runs)",
        "",
        (bs.__doc__ or "").split("The measure is fixed before looking at any number:")[1]
        .strip(),
        "",
        f"Here d̄² = {d2:.4g}, so β = {d2:.4g}/(2·centre gain); the paper's β = 1 has "
        f"centre gain {d2 / 2:.3g}. `param_error` is the mean over parameters of "
        "RMS(θ̂ − θ)/d over the whole record (initial transient, the change and the "
        "tracking after it).",
        "",
        "## Results",
        "",
        "| condition | seeds | S hopfield (decades) | S gradient | S₁₀ hopfield | "
        "S₁₀ gradient | W hopfield | W gradient | bootstrap P(S_h < S_g) | claim (on S) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in study["conditions"]:
        share = c["bootstrap_share_hopfield_less_sensitive"]
        lines.append(
            f"| {_snr_label(c['snr_db'])} | {c['seeds']} | {c['S_hopfield']:.3f} | "
            f"{c['S_gradient']:.3f} | {c['S10_hopfield']:.3f} | {c['S10_gradient']:.3f} | "
            f"{c['W_hopfield']:.2f} | {c['W_gradient']:.2f} | "
            f"{share:.3f} | {_verdict(share, c['S_hopfield'], c['S_gradient'])} |")
    lines += ["", "Median param_error over seeds at each centre gain:", "",
              "| centre gain | β | " + " | ".join(
                  f"hopfield {_snr_label(c['snr_db'])} | gradient {_snr_label(c['snr_db'])}"
                  for c in study["conditions"]) + " |",
              "|---|---|" + "---|---|" * len(study["conditions"])]
    if study["conditions"]:
        for i, k in enumerate(study["conditions"][0]["grid"]):
            cells = []
            for c in study["conditions"]:
                mh = c["median_log10_error"]["hopfield"]
                mg = c["median_log10_error"]["gradient"]
                cells += [f"{10 ** mh[i]:.3g}" if i < len(mh) else "—",
                          f"{10 ** mg[i]:.3g}" if i < len(mg) else "—"]
            lines.append(f"| {k:.3g} | {d2 / (2 * k):.3g} | " + " | ".join(cells) + " |")
    lines += ["", "## What the numbers say", ""]
    for c in study["conditions"]:
        near = c["near_optimal_beta"]
        sat = c["hopfield_saturation_median"]
        worst_sat = max(sat.items(), key=lambda kv: kv[1]) if sat else (math.nan, math.nan)
        share = c["bootstrap_share_hopfield_less_sensitive"]
        lines += [
            f"**{_snr_label(c['snr_db'])}.** Best β = {c['best_beta']:.3g} (centre gain "
            f"{c['best_centre_gain_hopfield']:.3g}, median error "
            f"{c['best_error_hopfield']:.3g}); best gradient k = {c['best_gain_gradient']:.3g} "
            f"(median error {c['best_error_gradient']:.3g}). β within a factor {FACTOR:g} of "
            f"the best error: {min(near):.3g} to {max(near):.3g} "
            f"({len(near)} of {len(c['grid'])} grid points). "
            + ("The optimum sits at the same centre gain for both methods, so β ≈ d̄²/(2k) "
               "transfers a good k to β. "
               if math.isclose(c["best_centre_gain_hopfield"], c["best_gain_gradient"])
               else f"The optima are at different centre gains (ratio "
                    f"{c['best_centre_gain_hopfield'] / c['best_gain_gradient']:.3g}), so "
                    "β ≈ d̄²/(2k) transfers a good k to β only approximately. ")
            + f"Spread of the median log error over the grid: {c['S_hopfield']:.2f} decades "
            f"for the network against {c['S_gradient']:.2f} for the gradient law; the "
            f"paper's claim {_verdict(share, c['S_hopfield'], c['S_gradient'])} here "
            f"(bootstrap share {share:.3f}). Missing the optimum by a decade costs "
            f"{c['S10_hopfield']:.2f} decades of error for the network and "
            f"{c['S10_gradient']:.2f} for the gradient law"
            + ("" if not any(c["optimum_on_grid_edge"].values()) else
               " (an optimum lies on the grid's edge: "
               + ", ".join(k for k, v in c["optimum_on_grid_edge"].items() if v)
               + "; S depends on the range)")
            + f". Largest median saturation of the network "
            f"({worst_sat[1]:.2f} of samples near the box) at centre gain "
            f"{worst_sat[0]:.3g}.",
            "",
        ]
    lines += [
        "Grid history: the preset's first grid ran from centre gain 1 to 1000; a quick run "
        "put the network's optimum on its lower edge, so the grid was widened to 0.1-1000 "
        "to bracket both optima. The measure and the verdict rule were not changed.",
        "",
        "Caveats: one scenario (the manipulator of Section 5.1 with random initial errors "
        "of the paper's size), one noise level, a grid of four decades of centre gain. "
        "The measure rewards flat curves; a method that is flat because it is uniformly "
        "poor would also score low S, so read S together with the best errors above.",
        "",
        "Figures: `error_lines.png`, `heatmaps.png`, `seed_distributions.png`, "
        "`beta_vs_k.png`. Data: `runs.parquet`/`runs.csv`, `summary.json`, "
        "`beta_study.json`.",
    ]
    return "\n".join(lines) + "\n"


def beta_vs_k_figure(study: dict[str, Any]) -> Any:
    """Median error against centre gain for both methods, one panel per noise level."""
    from matplotlib.figure import Figure

    conds = study["conditions"]
    fig = Figure(figsize=(5.0 * max(1, len(conds)), 4.0), layout="constrained")
    axes = fig.subplots(1, max(1, len(conds)), squeeze=False)[0]
    for ax, c in zip(axes, conds, strict=False):
        for name, label in (("hopfield", "Hopfield, centre gain d̄²/(2β)"),
                            ("gradient", "gradient, k")):
            ax.plot(c["grid"], 10 ** np.asarray(c["median_log10_error"][name]), marker="o",
                    ms=3, label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("centre gain (1/s)")
        ax.set_ylabel("median param_error over seeds")
        ax.set_title(_snr_label(c["snr_db"]))
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    return fig


def render_generic(summary: dict[str, Any], design_describe: dict[str, Any]) -> str:
    """A short report for any sweep: counts and the best point per estimator."""
    lines = [f"# Sweep `{design_describe['name']}`", "", design_describe.get("description", ""),
             "", f"Runs {summary['runs']}, completed {summary['completed']}, failed "
             f"{summary['failed']} (diverged {summary['diverged']}), missing "
             f"{summary['missing']}.", "", summary["metric"], "",
             "| estimator | noise (dB SNR) | start | best settings | median param_error | "
             "seeds |", "|---|---|---|---|---|---|"]
    for b in summary["best_per_estimator"]:
        lines.append(f"| {b['estimator']} | {b['snr_db']} | {b['start']} | "
                     f"`{json.dumps(b['settings'])}` | {b['median_param_error']:.4g} | "
                     f"{b['seeds']} |")
    return "\n".join(lines) + "\n"



def _json(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if isinstance(obj, np.generic):
        return _json(obj.item())
    return obj


def write_outputs(design: Design, result: SweepResult) -> list[Path]:
    """``summary.json``, the summary figures and ``report.md`` for a finished sweep."""

    out = result.out
    extra = {"computed_now": result.computed, "seconds_now": round(result.seconds, 3),
             "runs_per_second_now": (round(result.runs_per_second, 2)
                                     if math.isfinite(result.runs_per_second) else None),
             "table": f"runs.{table_format()}", "lost_run_ids": list(result.missing[:50])}
    summary = sm.summarise(result.table, result.runs, extra=extra)
    # No run completed (no worker, a lost scheduler): the summary still says so, and
    # there is nothing to draw.
    empty = len(result.table) == 0 or "status" not in result.table
    paths = [] if empty else write_figures(result.table, design.axes, out)
    if design.report == "beta-study" and not empty:
        s = scenario_from_spec(design.scenario)
        study = bs.beta_study(result.table, mean_square_half_width(s.lower, s.upper))
        write_text(out / "beta_study.json", json.dumps(_json(study), indent=2))
        fig = beta_vs_k_figure(study)
        save_figure(fig, out / "beta_vs_k.png", dpi=110)
        paths.append(out / "beta_vs_k.png")
        summary["beta_study"] = {
            _snr: {k: c[k] for k in ("S_hopfield", "S_gradient", "best_beta",
                                     "best_gain_gradient",
                                     "bootstrap_share_hopfield_less_sensitive")}
            for c in study["conditions"]
            for _snr in [("noise free" if not math.isfinite(c["snr_db"])
                          else f"{c['snr_db']:g} dB")]}
        text = render_beta_study(result.table, study, summary, quick=design.quick,
                                    scenario=design.scenario)
    else:
        text = render_generic(summary, design.describe())
    write_text(out / "summary.json", json.dumps(_json(summary), indent=2))
    write_text(out / "report.md", text)
    return [*paths, out / "summary.json", out / "report.md"]


def sweep(design: Design, out: str | Path, *, scheduler: Any = "local", resume: bool = False,
          workers: int | None = None,
          worker_timeout: float = WORKER_TIMEOUT) -> tuple[SweepResult, list[Path]]:
    """[`run_sweep`][hopfield_id.studies.sweep.run_sweep] (same arguments) then
    `write_outputs`."""
    result = run_sweep(design, out, scheduler=scheduler, resume=resume, workers=workers,
                       worker_timeout=worker_timeout)
    return result, write_outputs(design, result)
