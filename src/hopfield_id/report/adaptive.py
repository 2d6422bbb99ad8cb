"""Figures of closed-loop runs
([`ClosedLoopResult`][hopfield_id.simulation.closed_loop.ClosedLoopResult]):
tracking error, input, estimates. Computing never happens here.

Each figure takes a mapping label -> result (one closed loop per controller/estimator
pair, all on the same plant and reference) and is built on
`matplotlib.figure.Figure` directly (no pyplot state).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..simulation.closed_loop import ClosedLoopResult

__all__ = ["plot_estimates", "plot_inputs", "plot_tracking_errors"]


def _events(ax: Axes, change_times: Sequence[float]) -> None:
    for tc in change_times:
        ax.axvline(tc, color="k", ls=":", lw=0.8)


def _legend(ax: Axes) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.grid(alpha=0.3)


def plot_tracking_errors(results: Mapping[str, ClosedLoopResult], *,
                         change_times: Sequence[float] = (), title: str | None = None,
                         log: bool = True) -> Figure:
    """Absolute tracking error $|q - q_d|$ of each run (log scale by default, so
    errors of 1e-5 and 1e-1 rad are both visible); a lost run ends where it was lost."""
    fig = Figure(figsize=(9, 4.5), layout="constrained")
    ax = fig.add_subplot()
    for label, r in results.items():
        e = np.abs(r.tracking_error[:, 0])
        ax.plot(r.t, np.maximum(e, 1e-9) if log else r.tracking_error[:, 0], lw=0.8,
                label=label if r.success else f"{label} ({r.status})")
    if log:
        ax.set_yscale("log")
    _events(ax, change_times)
    name = next(iter(results.values())).tracked[0] if results else "q"
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"|tracking error of {name}| [rad]" if log else f"error of {name} [rad]")
    ax.set_title(title or "Tracking error")
    _legend(ax)
    return fig


def plot_inputs(results: Mapping[str, ClosedLoopResult], *,
                change_times: Sequence[float] = (), title: str | None = None) -> Figure:
    """The commanded input of each run."""
    fig = Figure(figsize=(9, 4.5), layout="constrained")
    ax = fig.add_subplot()
    for label, r in results.items():
        ax.plot(r.t, r.commands[:, 0], lw=0.8, label=label)
    _events(ax, change_times)
    name = next(iter(results.values())).model.inputs[0] if results else "u"
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"commanded {name}")
    ax.set_title(title or "Control input")
    _legend(ax)
    return fig


def plot_estimates(results: Mapping[str, ClosedLoopResult], *,
                   bounds: tuple[Sequence[float], Sequence[float]] | None = None,
                   change_times: Sequence[float] = (), title: str | None = None,
                   clip: float = 5.0) -> Figure:
    """The estimate each controller used, one panel per parameter, against the truth.

    Values beyond ``clip`` times the largest true magnitude (an inverse-inertia read-out
    passing through infinity) are not drawn, so the panels stay readable.
    """
    runs = {k: (r.t, r.estimates) for k, r in results.items() if r.estimates is not None}
    first = next(iter(results.values()))
    model = first.model
    n = model.n_parameters
    fig = Figure(figsize=(9, 2.6 * n), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    longest = max(results.values(), key=lambda r: r.t.size)
    for j, ax in enumerate(axes):
        ax.plot(longest.t, longest.theta_true[:, j], "k", lw=2, label="true")
        scale = clip * float(np.max(np.abs(longest.theta_true[:, j])))
        for label, (t, estimates) in runs.items():
            th = estimates.theta[:, j].copy()
            th[np.abs(th) > scale] = np.nan
            ax.plot(t, th, lw=0.8, label=label)
        if bounds is not None:
            for b in (bounds[0][j], bounds[1][j]):
                ax.axhline(b, color="gray", ls="--", lw=0.8)
        _events(ax, change_times)
        ax.set_ylabel(model.parameter_names[j])
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[0].set_title(title or "Estimates used by the controllers")
    axes[-1].set_xlabel("t [s]")
    return fig
