"""Figures of estimation results ([`EstimationResult`][hopfield_id.simulation.EstimationResult]).
Computing never happens here.

Figures are built with `matplotlib.figure.Figure` directly, so no global pyplot
state or interactive backend is touched; callers save or show them as they like.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from ..simulation.results import EstimationResult

__all__ = ["parameter_axis_label", "plot_parameter_error", "plot_parameters",
           "plot_prediction_error_integral"]


def parameter_axis_label(model: object, j: int) -> str:
    """``name [unit]`` of parameter ``j`` of ``model`` (the name alone when the model gives
    no unit)."""
    name = model.parameter_names[j]
    parameters = getattr(model, "parameters", None)
    unit = getattr(parameters[j], "unit", "") if parameters is not None else ""
    return f"{name} [{unit}]" if unit else name


def _names(result: EstimationResult, names: Sequence[str] | None) -> list[str]:
    return list(result.estimates) if names is None else list(names)


def plot_parameter_error(
    result: EstimationResult,
    index: int,
    names: Sequence[str] | None = None,
    *,
    change_times: Sequence[float] = (),
    title: str | None = None,
) -> Figure:
    """Estimation error $\\hat\\theta_j - \\theta_j$ of parameter ``index`` over time."""
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.add_subplot()
    for name in _names(result, names):
        run = result.estimates[name]
        ax.plot(result.t, run.theta[:, index] - result.theta_true[:, index], label=name, lw=1)
    for tc in change_times:
        ax.axvline(tc, color="k", ls=":", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.5)
    pname = result.model.parameter_names[index]
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"estimation error of {pname}")
    ax.set_title(title or f"Estimation error of {pname}")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(alpha=0.3)
    return fig


def plot_prediction_error_integral(
    result: EstimationResult,
    names: Sequence[str] | None = None,
    *,
    change_times: Sequence[float] = (),
    title: str | None = None,
) -> Figure:
    """Running integral $\\int_0^t \\|e\\|_1\\,d\\tau$ of each prediction error."""
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.add_subplot()
    dt = np.diff(result.t, prepend=result.t[0])
    for name in _names(result, names):
        e = np.abs(result.estimates[name].prediction_error).sum(axis=1)
        ax.plot(result.t, np.cumsum(e * dt), label=name)
    for tc in change_times:
        ax.axvline(tc, color="k", ls=":", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("integral of |prediction error|")
    ax.set_title(title or "Integral of prediction error")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(alpha=0.3)
    return fig


def plot_parameters(
    result: EstimationResult,
    names: Sequence[str] | None = None,
    *,
    bounds: tuple[Sequence[float], Sequence[float]] | None = None,
    change_times: Sequence[float] = (),
) -> Figure:
    """Every parameter estimate against the truth, one panel per parameter."""
    model = result.model
    n = model.n_parameters
    fig = Figure(figsize=(8, 2.6 * n), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for j, ax in enumerate(axes):
        ax.plot(result.t, result.theta_true[:, j], "k", lw=2, label="true")
        for name in _names(result, names):
            ax.plot(result.t, result.estimates[name].theta[:, j], lw=1, label=name)
        if bounds is not None:
            for i, b in enumerate((bounds[0][j], bounds[1][j])):
                ax.axhline(b, color="gray", ls="--", lw=0.8,
                           label="box bound" if i == 0 else None)
        for i, tc in enumerate(change_times):
            ax.axvline(tc, color="k", ls=":", lw=0.8,
                       label="parameter change" if i == 0 else None)
        ax.set_ylabel(parameter_axis_label(model, j))
        ax.grid(alpha=0.3)
    axes[0].legend(ncol=1, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel("t [s]")
    return fig
