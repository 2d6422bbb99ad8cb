"""Outputs of ``hopfield-id example emps``: ``summary.json``, ``estimates.csv``,
``estimates.png`` and ``report.md`` (the computation is
[`hopfield_id.studies.emps.run_emps`][]).

``estimates.csv`` has the pipeline's dotted names: ``t``, ``<estimator>.<parameter>`` and
``<estimator>.prediction_error.force`` (predicted minus measured force, in N).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .._safe_write import save_figure, write_text
from ..data.emps import EMPS_PARAMETERS, EMPS_PUBLISHED
from ..studies.emps import BOX_LOWER, BOX_UPPER, TARGETS, run_emps
from .diagnostics import diagnostics_text
from .tables import json_default, write_csv

__all__ = ["estimates_frame", "identifiability_text", "markdown_table", "plot_estimates",
           "reproduce", "write_outputs"]


def plot_estimates(time: np.ndarray, runs: dict[str, Any]) -> Figure:
    """Estimates over time against the published IDIM-LS values, with the box."""
    fig = Figure(figsize=(10, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True).ravel()
    for j, (ax, p) in enumerate(zip(axes, EMPS_PARAMETERS, strict=True)):
        for name, run in runs.items():
            ax.plot(time, run.theta[:, j], lw=1, label=name)
        ax.axhline(EMPS_PUBLISHED[p], color="k", ls="--", lw=0.8, label="published IDIM-LS")
        ax.axhline(BOX_LOWER[j], color="gray", ls=":", lw=0.8)
        ax.axhline(BOX_UPPER[j], color="gray", ls=":", lw=0.8)
        ref = EMPS_PUBLISHED[p]
        span = max(abs(ref) * 0.3, 5.0)
        ax.set_ylim(ref - span, ref + span)
        ax.set_title(p)
        ax.set_xlabel("t [s]")
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle("EMPS: online estimates on DATA_EMPS (1 kHz)")
    return fig


def markdown_table(summary: dict[str, Any]) -> str:
    """Finals and relative differences from the published IDIM-LS values."""
    names = list(summary["estimators"])
    head = "| parameter | published IDIM-LS | " + " | ".join(
        f"{n} final | {n} rel. diff." for n in names) + " | target |"
    # the offset is compared in newtons (its target is absolute), the others relatively
    sep = "|" + "---|" * (2 + 2 * len(names) + 1)
    lines = [head, sep]
    for p in EMPS_PARAMETERS:
        kind, tol = TARGETS[p]
        cells = [p, f"{EMPS_PUBLISHED[p]:.4f}"]
        for n in names:
            e = summary["estimators"][n]
            mark = "" if e["meets_target"][p] else " ✗"
            diff = (f"{100 * e['relative_difference'][p]:+.2f} %" if kind == "relative"
                    else f"{e['final'][p] - EMPS_PUBLISHED[p]:+.3f} N")
            cells += [f"{e['final'][p]:.4f}", diff + mark]
        cells.append(f"{100 * tol:.0f} %" if kind == "relative" else f"{tol} N")
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("| validation on DATA_EMPS_PULSES | force relative error | fit (MATLAB compare) |")
    lines.append("|---|---|---|")
    for n, v in summary["validation"].items():
        fit = v.get("force_fit_percent")
        fit_text = "—" if fit is None else f"{fit:.2f} %"
        lines.append(f"| {n} | {100 * v['force_relative_error']:.3f} % | {fit_text} |")
    return "\n".join(lines) + "\n"


def identifiability_text(result: dict[str, Any]) -> str:
    """The identifiability and uncertainty table of the example (for stderr and
    ``report.md``), with the published IDIM-LS values as the reference column."""
    return diagnostics_text(result["identifiability"], truth=EMPS_PUBLISHED,
                            title="EMPS identifiability and uncertainty (true = published "
                                  "IDIM-LS)")


def estimates_frame(result: dict[str, Any]) -> pd.DataFrame:
    """``t``, ``<estimator>.<parameter>``, ``<estimator>.prediction_error.force``."""
    cols: dict[str, np.ndarray] = {"t": result["time"]}
    for name, run in result["runs"].items():
        for j, p in enumerate(EMPS_PARAMETERS):
            cols[f"{name}.{p}"] = run.theta[:, j]
        cols[f"{name}.prediction_error.force"] = run.prediction_error[:, 0]
    return pd.DataFrame(cols)


def reproduce(out_dir: Path | str, *, quick: bool = False,
              progress: Any = None) -> dict[str, Any]:
    """Run the example ([`run_emps`][hopfield_id.studies.emps.run_emps], without the
    diagnostics when ``quick``) and write its outputs; returns the summary."""
    return write_outputs(run_emps(diagnostics=not quick, progress=progress), out_dir)


def write_outputs(result: dict[str, Any], out_dir: Path | str) -> dict[str, Any]:
    """Write summary.json, estimates.csv, report.md and estimates.png to ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = result["summary"]
    write_text(out / "summary.json", json.dumps(summary, indent=2, default=json_default))
    write_csv(estimates_frame(result), out / "estimates.csv")
    save_figure(plot_estimates(result["time"], result["runs"]), out / "estimates.png", dpi=110)
    report = ["# EMPS: online estimates vs published IDIM-LS", "", markdown_table(summary),
              "## Identifiability and uncertainty", "", "```text",
              identifiability_text(result), "```", ""]
    write_text(out / "report.md", "\n".join(report))
    return summary
