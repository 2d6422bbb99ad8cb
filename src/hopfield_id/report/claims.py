"""The figure of a claims map: where each claim holds over a grid of settings.

Nothing is computed here: the table is a claims map (one row per grid point, boolean
columns per claim) as written to ``claims_map.csv`` by `hopfield_id.paper`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

__all__ = ["claims_map_figure"]

_COLOURS = ListedColormap(["#d9534f", "#5cb85c"])  # fails, holds


def _position(value: float, values: np.ndarray, log: bool) -> float:
    """Fractional index of ``value`` among the sorted grid ``values`` (for the marker)."""
    x = np.log10(values) if log else values
    v = np.log10(value) if log else value
    return float(np.interp(v, x, np.arange(values.size)))


def claims_map_figure(
    table: pd.DataFrame,
    *,
    x: str,
    y: str,
    claims: Sequence[tuple[str, str]],
    facet: str | None = None,
    marker: Mapping[str, float] | None = None,
    log_x: bool = True,
    log_y: bool = False,
    title: str = "",
) -> Figure:
    """One panel per claim (columns) and facet value (rows): green where the claim holds,
    red where it fails, over the grid ``x`` by ``y``.

    Parameters
    ----------
    table : DataFrame
        Columns ``x``, ``y``, the boolean claim columns and (optionally) ``facet``.
    claims : sequence of (column, title)
    facet : str, optional
        A column whose values get one row of panels each (e.g. the Taylor order).
    marker : mapping, optional
        The run's settings (``x``, ``y`` and, with a facet, the facet value): drawn as a
        star in its panels.
    log_x, log_y : bool
        Whether the grid values are spaced on a log scale (for the marker's position).
    """
    facets = list(dict.fromkeys(table[facet])) if facet else [None]
    xs = np.array(sorted(table[x].unique()), dtype=float)
    ys = np.array(sorted(table[y].unique()), dtype=float)
    nrow, ncol = len(facets), len(claims)
    fig = Figure(figsize=(2.9 * ncol + 0.6, 2.5 * nrow + 0.9), layout="constrained")
    axes = fig.subplots(nrow, ncol, squeeze=False)
    for i, fv in enumerate(facets):
        sub = table if facet is None else table[table[facet] == fv]
        for j, (col, head) in enumerate(claims):
            ax = axes[i, j]
            img = np.full((ys.size, xs.size), np.nan)
            for _, row in sub.iterrows():
                img[np.searchsorted(ys, row[y]), np.searchsorted(xs, row[x])] = float(
                    bool(row[col]))
            ax.imshow(np.ma.masked_invalid(img), origin="lower", aspect="auto",
                      cmap=_COLOURS, vmin=0.0, vmax=1.0)
            ax.set_xticks(range(xs.size), [f"{v:.2g}" for v in xs], rotation=90, fontsize=6)
            ax.set_yticks(range(ys.size), [f"{v:g}" for v in ys], fontsize=7)
            held = int(np.nansum(img))
            ax.set_title(f"{head}{'' if fv is None else f' — {facet} {fv}'}\n"
                         f"holds in {held}/{int(np.isfinite(img).sum())}", fontsize=8)
            if i == nrow - 1:
                ax.set_xlabel(x, fontsize=8)
            if j == 0:
                ax.set_ylabel(y, fontsize=8)
            if marker is not None and (facet is None or marker.get(facet) == fv):
                ax.plot(_position(marker[x], xs, log_x), _position(marker[y], ys, log_y),
                        marker="*", ms=12, mec="k", mfc="gold", ls="none")
    if title:
        fig.suptitle(title + " (green: holds, red: fails, star: this run)", fontsize=9)
    return fig
