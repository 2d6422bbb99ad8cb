"""Outputs of ``hopfield-id compare``: figures, ``metrics.md``/``metrics.csv``,
``timeseries.csv``, ``config.json`` and ``summary.json`` (identifiability and
uncertainty) of a [`ComparisonResult`][hopfield_id.studies.comparison.ComparisonResult].

``metrics.md`` stays readable in a 100-column editor: one table per kind of metric, each
split into several tables (repeating the estimator column) when wider than that.

Uses matplotlib's Agg backend through the object API (no pyplot state, never
``show()``), so figures can be written from threads, tests and headless machines.
Long records are thinned to at most ``max_points`` samples per curve for drawing only;
metrics always use every sample.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .._safe_write import open_output, save_figure, write_text
from ..studies.comparison import ComparisonResult
from .diagnostics import diagnostics_text
from .tables import json_default, strict_json, write_csv
from .text_tables import markdown_table

__all__ = ["MARKDOWN_WIDTH", "config_dict", "diagnostics_summary", "identifiability_text",
           "metrics_markdown", "parameter_overlay", "prediction_error_figure",
           "timeseries_frame", "write_outputs"]

#: Longest line of ``metrics.md``.
MARKDOWN_WIDTH = 100


def _thin(n: int, max_points: int) -> slice:
    return slice(None, None, max(1, n // max_points))


def _events(ax: Axes, events: Sequence[float]) -> None:
    for e in events:
        ax.axvline(e, color="0.6", lw=0.8, ls=":")


def parameter_overlay(
    path: Path,
    t: np.ndarray,
    truth: np.ndarray,
    estimates: Mapping[str, np.ndarray],
    *,
    name: str,
    lower: float | None = None,
    upper: float | None = None,
    events: Sequence[float] = (),
    title: str = "",
    max_points: int = 4000,
) -> Path:
    """Truth and every estimator's estimate of one parameter over time.

    Parameters
    ----------
    path : Path
        Output file (format from the suffix).
    t : ndarray (N,)
    truth : ndarray (N,)
    estimates : mapping of str to ndarray (N,)
    name : str
        Parameter name (axis label).
    lower, upper : float, optional
        Box bounds, drawn as dashed lines.
    events : sequence of float
        Times of changes, drawn as dotted verticals.
    """
    fig = Figure(figsize=(8.0, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    sl = _thin(t.size, max_points)
    for label, th in estimates.items():
        ax.plot(t[sl], th[sl], lw=1.0, label=label)
    ax.plot(t[sl], truth[sl], color="k", lw=1.6, ls="--", label="truth")
    lo_hi = [b for b in (lower, upper) if b is not None]
    for b in lo_hi:
        ax.axhline(b, color="0.3", lw=0.7, ls="-.")
    _events(ax, events)
    # Keep the view on the truth and the box: an estimator that wanders far off (windup,
    # noise) must not flatten everyone else into a line.
    span = np.concatenate([truth, np.asarray(lo_hi, dtype=float)])
    lo, hi = float(np.min(span)), float(np.max(span))
    pad = 0.15 * max(hi - lo, 1e-9)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(name)
    ax.set_title(title or f"estimates of {name}")
    ax.legend(fontsize=7, ncol=1, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(alpha=0.3)
    save_figure(fig, path, dpi=120)
    return path


def prediction_error_figure(
    path: Path,
    t: np.ndarray,
    errors: Mapping[str, np.ndarray],
    *,
    events: Sequence[float] = (),
    title: str = "a-priori prediction error",
    ylabel: str = "|e| = |A θ̂ − y|",
    max_points: int = 4000,
) -> Path:
    """Each estimator's prediction error $|e|$ (sum over outputs), log scale.

    ``ylabel`` names the error: $A\\hat\\theta - y$ for regression estimators,
    $f(x, u, \\hat\\theta) - \\dot x$ for signal estimators."""
    fig = Figure(figsize=(8.0, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    sl = _thin(t.size, max_points)
    for label, e in errors.items():
        mag = np.abs(e).reshape(e.shape[0], -1).sum(axis=1)
        ax.semilogy(t[sl], np.maximum(mag[sl], 1e-12), lw=0.9, label=label)
    _events(ax, events)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=1, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(alpha=0.3, which="both")
    save_figure(fig, path, dpi=120)
    return path


def _fmt(v: Any) -> str:
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def _metric_tables(result: ComparisonResult) -> list[tuple[str, list[str]]]:
    """The metrics by kind: (title, columns of ``result.to_pandas()``)."""
    cols = [c for c in result.metrics[0].row() if c != "estimator"] if result.metrics else []
    kinds = [("RMS parameter error per segment", [c for c in cols if c.startswith("rms_seg")]),
             ("Settling and overshoot after each event",
              [c for c in cols if c.startswith(("settling_s_ev", "overshoot_pct_ev"))])]
    taken = {c for _, group in kinds for c in group}
    kinds.append(("Prediction, saturation, final error and cost",
                  [c for c in cols if c not in taken]))
    return [(title, group) for title, group in kinds if group]


def metrics_markdown(result: ComparisonResult, *, width: int = MARKDOWN_WIDTH) -> str:
    """The metrics tables with their definitions, no line longer than ``width``."""
    s = result.scenario
    lines = [f"# Comparison on `{s.name}`", "", s.description, ""]
    starts = ["start (t = 0)", *[f"{lab} (t = {e:g} s)" for lab, e in
                                 zip(s.event_labels, s.events, strict=True)]]
    lines.append("Segments: " + "; ".join(f"{i}: {lab}" for i, lab in enumerate(starts)))
    lines += ["", "## Settings", ""]
    lines.append(markdown_table(
        ["estimator", "main setting", "unit"],
        [[name, f"{result.specs[name].main} = {result.chosen[name]:g}",
          result.specs[name].unit or "—"] for name in result.specs], width=width))
    for title, group in _metric_tables(result):
        rows = [[row["estimator"], *(_fmt(row[c]) for c in group)]
                for row in (m.row() for m in result.metrics)]
        lines += ["", f"## {title}", "", markdown_table(["estimator", *group], rows,
                                                          width=width)]
    lines += [
        "",
        "## Definitions",
        "",
        "- `rms_seg{i}_{p}`: RMS error of parameter p over segment i.",
        "- `settling_s_ev{i}`: seconds after the start of segment i until every estimate "
        "stays within ±5 % of its true value to the end of the segment (— = not settled).",
        "- `overshoot_pct_ev{i}`: largest excursion past the new true value in % of the "
        "distance still to go at the start of segment i (— = nothing had to move).",
        "- `iae_prediction`: ∫ Σ|e| dt of the a-priori prediction error "
        + ("e = A θ̂ − y." if s.model.is_affine else
           "e = f(x, u, θ̂) − ẋ (predicted minus measured derivative)."),
        "- `saturation_fraction`: share of samples with any estimate within 2 % (of the box "
        "width) of the scenario's box.",
        "- `final_abs_error_max`: largest |θ̂ − θ| at the last sample.",
        "- `us_per_update`: wall time per sample of a compiled replay (best of 3).",
        "",
        "Settings were " + ("tuned on a separate record (see config.json)." if result.tuning
                            else "the defaults (no --tune)."),
    ]
    if result.diagnostics is not None:
        lines += ["", "## Identifiability and uncertainty", "", "```text",
                  identifiability_text(result, width=width), "```"]
    return "\n".join(_wrap_prose(line, width) for line in lines) + "\n"


def _wrap_prose(line: str, width: int) -> str:
    """Wrap a long prose line of the Markdown (tables and code are already narrow)."""
    if len(line) <= width or line.startswith(("|", "```")) or "\n" in line:
        return line
    import textwrap

    indent = "  " if line.startswith("- ") else ""
    return textwrap.fill(line, width=width, subsequent_indent=indent,
                         break_on_hyphens=False, break_long_words=False)


def identifiability_text(result: ComparisonResult, *, width: int = 100) -> str:
    """The identifiability and uncertainty table of the comparison (the true values are
    those at the end of the record)."""
    if result.diagnostics is None:
        return ""
    truth = dict(zip(result.scenario.parameter_names, result.record.theta[-1].tolist(),
                     strict=True)) if result.record.theta is not None else None
    return diagnostics_text(result.diagnostics, truth=truth, width=width,
                            title=f"{result.scenario.name}: identifiability and uncertainty "
                                  "(true = at the end)")


def diagnostics_summary(result: ComparisonResult) -> dict[str, Any]:
    """The content of ``summary.json``: the scenario, each estimator's main setting and
    the diagnostics."""
    return {
        "scenario": result.scenario.name,
        "estimators": {n: {"main_hyperparameter": result.specs[n].main,
                           "main_value": result.chosen[n]} for n in result.specs},
        "identifiability": (result.diagnostics.to_dict()
                            if result.diagnostics is not None else None),
    }


def timeseries_frame(result: ComparisonResult) -> pd.DataFrame:
    """The named table of
    [`EstimationResult.to_dataframe`][hopfield_id.simulation.EstimationResult.to_dataframe]: ``t``,
    the measured
    signals, ``true.<parameter>``, ``<estimator>.<parameter>``,
    ``<estimator>.prediction_error.<output>`` and, for the signal family,
    ``<estimator>.predicted.<output>`` (the predicted derivative f(x, u, θ̂))."""
    return result.estimation.to_dataframe()


def config_dict(result: ComparisonResult, *, seed: int, quick: bool) -> dict[str, Any]:
    """Every setting of the scenario and of every estimator."""
    from ..studies.comparison import __doc__ as tuning_doc

    return {
        "scenario": result.scenario.describe(),
        "seed": seed,
        "quick": quick,
        "tuned": bool(result.tuning),
        "tuning_objective": "mean over parameters of RMS(theta_hat - theta) / box half width "
                            "on the tuning record",
        "tuning_notes": (tuning_doc or "").strip().splitlines()[0],
        "noise_std": result.record.noise_std,
        "estimators": {
            name: {
                "class": type(est).__name__,
                "main_hyperparameter": result.specs[name].main,
                "main_value": result.chosen[name],
                "main_unit": result.specs[name].unit,
                "grid": list(result.specs[name].grid),
                "family": est.family,
                "settings": est.hyperparameters(),
                **({"tuning": result.tuning[name]} if name in result.tuning else {}),
            }
            for name, est in result.estimators.items()
        },
    }


def write_outputs(result: ComparisonResult, out: Path, *, seed: int, quick: bool) -> list[Path]:
    """Write every output file of the command to ``out``; returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    s = result.scenario
    rec = result.record
    paths = []
    for j, p in enumerate(s.parameter_names):
        paths.append(parameter_overlay(
            out / f"theta_{p}.png", rec.t, rec.theta[:, j],
            {k: r.theta[:, j] for k, r in result.runs.items()}, name=p,
            lower=float(s.lower[j]), upper=float(s.upper[j]), events=s.events,
            title=f"{s.name}: {p}"))
    paths.append(prediction_error_figure(
        out / "prediction_error.png", rec.t,
        {k: r.prediction_error for k, r in result.runs.items()}, events=s.events,
        title=f"{s.name}: a-priori prediction error",
        ylabel="|e| = |A θ̂ − y|" if s.model.is_affine else "|e| = |f(x, u, θ̂) − ẋ|"))
    df = result.to_pandas()
    df.insert(1, "main_setting", [f"{result.specs[n].main}={result.chosen[n]:g}"
                                  for n in df["estimator"]])
    with open_output(out / "metrics.csv", "w", newline="", what="table") as f:
        df.to_csv(f, index=False, float_format="%.6g", lineterminator="\n")
    write_text(out / "metrics.md", metrics_markdown(result))
    write_csv(timeseries_frame(result), out / "timeseries.csv")
    cfg = config_dict(result, seed=seed, quick=quick)
    write_text(out / "config.json", json.dumps(strict_json(cfg), indent=2,
                                                default=json_default))
    write_text(out / "summary.json", json.dumps(strict_json(diagnostics_summary(result)),
                                                 indent=2, default=json_default))
    paths += [out / n for n in ("metrics.csv", "metrics.md", "timeseries.csv", "config.json",
                                "summary.json")]
    return paths
