"""Claims maps: the paper's claims decided at every point of a grid of settings the paper
does not state, and the words that describe where they hold and why they fail.

The grid runs through the sweep engine ([`hopfield_id.studies.sweep`][], so a Dask
scheduler works too): the caller builds a design whose scenario axes and estimator grids
span the map, `run_map_sweep` computes it, and the section's module turns the run
table into `MapCell` objects (settings plus one
`ClaimCheck` per claim). `map_table` gives the
rows of ``claims_map.csv``; `region_text` and `failure_text` the sentences of
``report.md`` and ``summary.md``.
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import OutputPathError, SettingError
from ..studies.sweep import design_from_dict, run_sweep
from .claims import METRIC_MEANINGS, ClaimCheck

__all__ = ["Axes", "MapCell", "MapSummary", "binding_text", "failed_check", "failure_text",
           "map_table", "nearest", "region_text", "run_map_sweep", "summarise_map"]


@dataclass(frozen=True)
class MapCell:
    """One grid point: its settings (axis name to value) and the verdict on each claim."""

    settings: dict[str, Any]
    checks: dict[str, ClaimCheck]

    @property
    def all_hold(self) -> bool:
        """Whether every claim holds here."""
        return all(c.holds for c in self.checks.values())


def failed_check(reason: str) -> ClaimCheck:
    """The verdict where a run of the cell did not complete (nothing can be claimed)."""
    return ClaimCheck(False, {}, (("run failed", "", math.nan, reason),))


def run_map_sweep(doc: dict[str, Any], out: Path, *, scheduler: Any = "local",
                  workers: int | None = None) -> pd.DataFrame:
    """Compute the sweep ``doc`` into ``out`` (replacing an earlier map there).

    Raises
    ------
    SettingError
        Runs are missing after the sweep (a lost Dask worker): the map would be partial.
    """
    design = design_from_dict(doc, source="claims map")
    if out.is_symlink():
        # Inside the experiment's folder: a link there was planted, not chosen.
        raise OutputPathError(f"{str(out)!r} is a symbolic link; refusing to replace the "
                              "claims map through it: remove it")
    if out.exists():
        shutil.rmtree(out)  # a map is recomputed whole: its runs are cheap and pure
    result = run_sweep(design, out, scheduler=scheduler, workers=workers, progress=False)
    if result.missing:
        raise SettingError(f"the claims map lost {len(result.missing)} runs (a worker died?); "
                           "run the reproduction again")
    return result.table


def map_table(cells: Sequence[MapCell], claims: Sequence[str]) -> pd.DataFrame:
    """The rows of ``claims_map.csv``: settings, ``claim_<key>`` per claim, ``all_hold``,
    the numbers behind every verdict, and ``why_<key>`` (the failure mechanisms)."""
    rows = []
    for cell in cells:
        row: dict[str, Any] = dict(cell.settings)
        for k in claims:
            row[f"claim_{k}"] = cell.checks[k].holds
        row["all_hold"] = cell.all_hold
        for k in claims:
            for name, value in cell.checks[k].metrics.items():
                # A number shared by two claims (the band of (a) and (c)) is one column.
                assert row.setdefault(name, value) == value or math.isnan(value), name
        for k in claims:
            row[f"why_{k}"] = "; ".join(dict.fromkeys(f[0] for f in cell.checks[k].failures))
        rows.append(row)
    return pd.DataFrame(rows)


def _intervals(values: Sequence[float], held: Sequence[bool]) -> list[tuple[float, float]]:
    """Runs of consecutive True in ``held`` as (first, last) values."""
    out: list[tuple[float, float]] = []
    start = None
    for i, ok in enumerate(held):
        if ok and start is None:
            start = i
        if (not ok or i == len(held) - 1) and start is not None:
            stop = i if ok else i - 1
            out.append((values[start], values[stop]))
            start = None
    return out


@dataclass(frozen=True)
class Axes:
    """How a map's two axes are named in words: ``outer`` values each get a list of
    ``inner`` intervals ("1 N·m: β 0.0005–0.0028")."""

    outer: str
    inner: str
    fmt_outer: Callable[[float], str]
    inner_label: str
    fmt_inner: Callable[[float], str] = field(default=lambda v: f"{v:.3g}")


def region_text(cells: Sequence[MapCell], holds: Callable[[MapCell], bool],
                axes: Axes) -> str:
    """Where ``holds`` is true, in words: "N of M cells — " then, for each value of the
    outer axis, the intervals of the inner one (grid values in increasing order); or
    "nowhere on the grid"."""
    outer, inner, fmt_inner = axes.outer, axes.inner, axes.fmt_inner
    n = sum(holds(c) for c in cells)
    if n == 0:
        return f"nowhere on the grid (0 of {len(cells)} cells)"
    parts = []
    for ov in sorted({c.settings[outer] for c in cells}):
        row = sorted((c for c in cells if c.settings[outer] == ov),
                     key=lambda c: c.settings[inner])
        iv = _intervals([c.settings[inner] for c in row], [holds(c) for c in row])
        if iv:
            spans = ", ".join(fmt_inner(a) if a == b else f"{fmt_inner(a)}–{fmt_inner(b)}"
                              for a, b in iv)
            parts.append(f"{axes.fmt_outer(ov)}: {axes.inner_label} {spans}")
    return f"{n} of {len(cells)} cells — " + "; ".join(parts)


def nearest(cells: Sequence[MapCell], point: dict[str, float],
            log_axes: Sequence[str] = ()) -> MapCell:
    """The cell closest to ``point`` (distance in grid units: log10 for ``log_axes``)."""
    def dist(c: MapCell) -> float:
        s = 0.0
        for k, v in point.items():
            a, b = float(c.settings[k]), float(v)
            if k in log_axes:
                a, b = math.log10(a), math.log10(b)
            s += (a - b) ** 2
        return s

    return min(cells, key=dist)


def failure_text(cells: Sequence[MapCell], claim: str, axes: Axes,
                 example_near: dict[str, float], log_axes: Sequence[str] = ()) -> list[str]:
    """One sentence per failure mechanism of ``claim``: how many cells, where, the range
    of the number that shows it, and the sentence of the cell nearest ``example_near``."""
    groups: dict[str, list[tuple[MapCell, tuple[str, str, float, str]]]] = {}
    for c in cells:
        for f in c.checks[claim].failures:
            groups.setdefault(f[0], []).append((c, f))
    out = []
    for label, items in sorted(groups.items(), key=lambda kv: -len(kv[1])):
        group_cells = [c for c, _ in items]
        members = {id(c) for c in group_cells}
        where = region_text(cells, lambda c, m=members: id(c) in m, axes)
        values = np.array([f[2] for _, f in items], dtype=float)
        name = items[0][1][1]
        finite = values[np.isfinite(values)]
        rng = (f"; {name} from {finite.min():.3g} to {finite.max():.3g}"
               if finite.size and name else "")
        ex_cell = nearest(group_cells, example_near, log_axes)
        ex = next(f for c, f in items if c is ex_cell)
        at = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                       for k, v in ex_cell.settings.items()
                       if k in (axes.outer, axes.inner) or k in example_near)
        out.append(f"**{label}** ({where}{rng}). Example ({at}): {ex[3]}.")
    return out


def binding_text(cells: Sequence[MapCell], claims: Sequence[str], axes: Axes,
                 name: Callable[[str], str] = lambda k: f"({k})") -> list[str]:
    """For each claim, where all the *other* claims hold together: which claim is the one
    that keeps the region where all hold small (or empty)."""
    out = []
    for k in claims:
        others = [o for o in claims if o != k]
        out.append(f"all but {name(k)}: "
                   + region_text(cells, lambda c, o=others: all(c.checks[x].holds for x in o),
                                 axes))
    return out


@dataclass(frozen=True)
class MapSummary:
    """The verdict on one claim over a map, for ``summary.md``."""

    claim: str
    holds_at_run: bool
    where: str
    why_not: str


def summarise_map(cells: Sequence[MapCell], claims: Sequence[str],
                  run_checks: dict[str, ClaimCheck], axes: Axes) -> list[MapSummary]:
    """Per claim: whether it holds at the run's settings, where it holds on the map, and
    the failure mechanisms elsewhere (label, number of cells, range of the number)."""
    out = []
    for k in claims:
        where = region_text(cells, lambda c, k=k: c.checks[k].holds, axes)
        counts: dict[str, list[float]] = {}
        names: dict[str, str] = {}
        for c in cells:
            for f in c.checks[k].failures:
                counts.setdefault(f[0], []).append(f[2])
                names[f[0]] = f[1]
        why = "; ".join(
            f"{label} ({len(v)} cells"
            + (f"; {METRIC_MEANINGS.get(names[label], names[label])}: "
               f"{np.nanmin(v):.3g}–{np.nanmax(v):.3g}"
               if names[label] and np.isfinite(v).any() else "") + ")"
            for label, v in sorted(counts.items(), key=lambda kv: -len(kv[1])))
        out.append(MapSummary(k, run_checks[k].holds, where, why or "—"))
    return out
