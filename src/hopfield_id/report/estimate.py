"""Outputs of ``hopfield-id estimate``: ``estimates.csv``, three figures, ``summary.json``,
and the text printed on standard error at the end (identifiability, uncertainty, fit).

Figures are `matplotlib.figure.Figure` objects (no pyplot state, never ``show()``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .._safe_write import save_figure, write_text
from ..simulation.results import EstimationResult, output_names
from ..studies.diagnostics import BoxBoundWarning, Diagnostics
from .diagnostics import diagnostics_text
from .figures import parameter_axis_label
from .tables import json_default, write_csv
from .text_tables import text_table

__all__ = ["SUMMARY_SCHEMA", "estimates_frame", "fit_text", "plot_estimates",
           "plot_prediction", "plot_residuals", "saturation_warning", "summary_schema",
           "summary_text", "write_outputs"]

#: The JSON Schema (draft 2020-12) of ``summary.json``, shipped in the package.
SUMMARY_SCHEMA = "schemas/estimate_summary.schema.json"


def summary_schema() -> dict[str, Any]:
    """The JSON Schema of the ``summary.json`` that `write_outputs` writes: the
    keys, their types and meanings (see ``docs/getting-started.md``)."""
    from importlib.resources import files

    return dict(json.loads(files("hopfield_id.report").joinpath(SUMMARY_SCHEMA).read_text()))


def _predicted(result: EstimationResult, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Measured and predicted outputs of estimator ``label``."""
    run = result.estimates[label]
    if label in result.outputs:
        predicted = result.outputs[label]
        return predicted - run.prediction_error, predicted
    y = result.record.y
    assert y is not None
    return y, y + run.prediction_error


def estimates_frame(result: EstimationResult, label: str) -> pd.DataFrame:
    """The table of ``estimates.csv``: the run's
    [`to_pandas`][hopfield_id.estimators.EstimatorRun.to_dataframe] (``t``, one column per
    parameter, ``prediction_error.<output>``) with ``measured.<output>`` (or
    ``filtered.<output>`` on the state-variable-filter path) and ``predicted.<output>``,
    in the names of
    [`EstimationResult.to_pandas`][hopfield_id.simulation.EstimationResult.to_dataframe] without the
    estimator's prefix."""
    model = result.model
    run = result.estimates[label]
    measured, predicted = _predicted(result, label)
    kind = "filtered" if result.record.info.get("derivatives") == "svf" else "measured"
    names = output_names(model)
    frame = run.to_pandas(result.t, parameter_names=model.parameter_names,
                          output_names=names)
    for i, o in enumerate(names):
        frame[f"{kind}.{o}"] = measured[:, i]
        frame[f"predicted.{o}"] = predicted[:, i]
    return frame


#: Above this many parameters the estimates are summarised in one figure, not a panel each.
MAX_PANELS = 12


def parameter_group(name: str) -> str:
    """The link or joint a parameter belongs to, from its name: the number it ends with
    (after an optional ``R`` for a regrouped base parameter), ``payload`` for a ``_p``
    parameter, else ``other``."""
    if name.endswith("_p"):
        return "payload"
    m = re.search(r"(\d+)R?$", name)
    return m.group(1) if m else "other"


def _plot_estimate_summary(result: EstimationResult, label: str) -> Figure:
    """Every estimate in box coordinates over time, and the final one per parameter grouped
    by link or joint: readable whatever the number of parameters."""
    model = result.model
    theta = result.estimates[label].theta
    lower, upper = np.asarray(model.box.lower), np.asarray(model.box.upper)
    scaled = 2.0 * (theta - lower) / (upper - lower) - 1.0
    names = list(model.parameter_names)
    groups = [parameter_group(p) for p in names]
    fig = Figure(figsize=(12, 8), layout="constrained")
    top, bottom = fig.subplots(2, 1, height_ratios=(1, 1.3))
    top.plot(result.t, scaled, lw=0.6, alpha=0.7)
    for b in (-1.0, 1.0):
        top.axhline(b, color="gray", ls=":", lw=0.8, label="box bounds" if b < 0 else None)
    top.set_ylim(-1.1, 1.1)
    top.set_ylabel("estimate in box coordinates\n(-1 lower bound, +1 upper)")
    top.set_xlabel("t [s]")
    top.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    order = sorted(range(len(names)), key=lambda j: (groups[j] == "payload",
                                                     groups[j] == "other",
                                                     int(groups[j]) if groups[j].isdigit()
                                                     else 0, j))
    palette = [f"C{i % 10}" for i in range(10)]
    kinds = sorted(set(groups), key=lambda g: (not g.isdigit(), int(g) if g.isdigit() else 0))
    colour = {g: palette[i % 10] for i, g in enumerate(kinds)}
    x = np.arange(len(order))
    bottom.bar(x, scaled[-1, order], color=[colour[groups[j]] for j in order])
    for g in kinds:
        bottom.bar([], [], color=colour[g], label=f"link/joint {g}" if g.isdigit() else g)
    bottom.set_xticks(x, [names[j] for j in order], rotation=90, fontsize=7)
    bottom.set_ylim(-1.1, 1.1)
    bottom.axhline(0.0, color="k", lw=0.5)
    bottom.set_ylabel("final estimate in box coordinates")
    bottom.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(f"{model.name}: {label} estimates of {len(names)} parameters")
    return fig


def plot_estimates(result: EstimationResult, label: str) -> Figure:
    """Estimates over time with the model's bounds: one panel per parameter, or above
    `MAX_PANELS` parameters one summary figure (every estimate in box coordinates,
    and the final ones grouped by link or joint)."""
    model = result.model
    theta = result.estimates[label].theta
    n = theta.shape[1]
    if n > MAX_PANELS:
        return _plot_estimate_summary(result, label)
    fig = Figure(figsize=(9, 2.2 * n + 0.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True))
    box = model.box
    for j, ax in enumerate(axes):
        ax.plot(result.t, theta[:, j], lw=1, label=label)
        ax.axhline(box.lower[j], color="gray", ls=":", lw=0.8, label="box bounds")
        ax.axhline(box.upper[j], color="gray", ls=":", lw=0.8)
        ax.set_ylabel(parameter_axis_label(model, j))
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{model.name}: {label} estimates")
    return fig


def plot_prediction(result: EstimationResult, label: str) -> Figure:
    """Measured output against the prediction of the current estimate."""
    measured, predicted = _predicted(result, label)
    names = output_names(result.model)
    m = measured.shape[1]
    fig = Figure(figsize=(9, 2.5 * m + 0.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(m, 1, sharex=True))
    for i, ax in enumerate(axes):
        ax.plot(result.t, measured[:, i], lw=1, label="measured")
        ax.plot(result.t, predicted[:, i], lw=1, ls="--", label="predicted")
        ax.set_ylabel(names[i])
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel("t [s]")
    return fig


def plot_residuals(result: EstimationResult, label: str) -> Figure:
    """Prediction errors (a priori residuals), predicted minus measured."""
    e = result.estimates[label].prediction_error
    fig = Figure(figsize=(9, 3.5), layout="constrained")
    ax = fig.add_subplot()
    for i, o in enumerate(output_names(result.model)):
        ax.plot(result.t, e[:, i], lw=0.8, label=o)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("prediction error (predicted - measured)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def write_outputs(result: EstimationResult, label: str, estimator: Any, out: Path, *,
                  diagnostics: Diagnostics | None = None, fit: dict[str, Any] | None = None,
                  validation: list[dict[str, Any]] | None = None,
                  extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``estimates.csv``, ``estimates.png``, ``prediction.png``, ``residuals.png``
    and ``summary.json`` for estimator ``label``; returns the summary.

    Parameters
    ----------
    diagnostics : Diagnostics, optional
        Written as ``summary["identifiability"]`` (record and estimator).
    fit : dict, optional
        The final estimate's fit on the estimation record
        ([`validate`][hopfield_id.studies.validation.validate]), ``summary["fit"]``.
    validation : list of dict, optional
        Its fit on each held-out record, ``summary["validation"]``.
    extra : dict, optional
        More entries.
    """
    out.mkdir(parents=True, exist_ok=True)
    run = result.estimates[label]
    write_csv(estimates_frame(result, label), out / "estimates.csv")
    save_figure(plot_estimates(result, label), out / "estimates.png", dpi=100)
    save_figure(plot_prediction(result, label), out / "prediction.png", dpi=100)
    save_figure(plot_residuals(result, label), out / "residuals.png", dpi=100)
    final = estimator.theta(run.final_state)
    warmup = result.record.warmup
    own = diagnostics.estimators.get(label) if diagnostics is not None else None
    summary = {
        "final": {p: float(v) for p, v in zip(result.model.parameter_names, final,
                                              strict=True)},
        "method": label,
        "samples": len(result.record),
        # The filter's start-up rows carry no information (zeroed): not in the RMS.
        "prediction_error_rms": float(np.sqrt(np.mean(run.prediction_error[warmup:] ** 2))),
        "model": result.model.name,
        "data": result.record.info.get("source"),
        "hyperparameters": estimator.hyperparameters(),
        "signals": {k: v for k, v in result.record.info.items() if k != "source"},
        # Parameters held at a bound of the estimator's box with the record's unconstrained
        # optimum beyond it (see saturation_warning): their estimate is the bound, not a
        # value the data determined.
        **({"box_warnings": [w.to_dict() for w in own.box_warnings]} if own is not None
           else {}),
        **({"identifiability": diagnostics.to_dict()} if diagnostics is not None else {}),
        **({"fit": fit} if fit is not None else {}),
        **({"validation": validation} if validation else {}),
        **(extra or {}),
    }
    write_text(out / "summary.json", json.dumps(summary, indent=2, default=json_default))
    return summary


def fit_text(summary: dict[str, Any], *, width: int = 100) -> str:
    """The fit of the final estimate on the estimation record and on each ``--validate``
    record: RMS error, NRMSE and fit % (MATLAB's ``compare``) per output."""
    rows = []
    for what, entry in [("estimation record", summary.get("fit")),
                        *[(f"validation: {v.get('source')}", v)
                          for v in summary.get("validation", [])]]:
        if entry is None:
            continue
        for o, m in entry["outputs"].items():
            fit = m["fit_percent"]
            rows.append([what, o, str(entry["samples"]), f"{m['rms_error']:.4g}",
                         "—" if m["nrmse"] is None else f"{m['nrmse']:.4g}",
                         "—" if fit is None else f"{fit:.2f} %"])
    if not rows:
        return ""
    header = ["record", "output", "samples", "RMS error", "NRMSE", "fit"]
    return ("fit of the final estimate (fit = 100 (1 - |y - yhat| / |y - mean y|), as "
            "MATLAB's compare):\n" + text_table(header, rows, width=width, keep=2))


def saturation_warning(summary: dict[str, Any]) -> str:
    """One ``warning:`` line per entry of ``summary["box_warnings"]`` ("" if none): a
    parameter whose final estimate is at a bound of the estimator's own box while the
    record's unconstrained least-squares optimum lies beyond it (see
    [`BoxBoundWarning`][hopfield_id.studies.diagnostics.BoxBoundWarning])."""
    entries = summary.get("box_warnings") or []
    return "\n".join(f"warning: {BoxBoundWarning(**entry).message()}" for entry in entries)


def summary_text(summary: dict[str, Any], diagnostics: Diagnostics | None, *,
                 width: int = 100) -> str:
    """What ``estimate`` prints on standard error at the end: the identifiability and
    uncertainty table, then the fit table."""
    parts = []
    if diagnostics is not None:
        parts.append(diagnostics_text(diagnostics, width=width))
    fit = fit_text(summary, width=width)
    if fit:
        parts.append(fit)
    return "\n\n".join(parts)
