"""``summary.md``: the one-page verdict of ``hopfield-id reproduce all``.

One table for both sections: each claim, the paper's words, whether it holds at the run's
settings (the paper's defaults unless options were given), where it holds on the claims
map, and why it fails elsewhere (the mechanisms with the range of their measured
numbers). Everything comes from the ``claims_map_summary`` of each experiment's metrics.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .._safe_write import write_text

__all__ = ["render_summary", "write_summary"]


def _cell(text: str) -> str:
    return str(text).replace("|", "/").replace("\n", " ")


def render_summary(results: Mapping[str, Mapping[str, Any]], *, quick: bool) -> str:
    """The markdown of ``summary.md`` from the metrics of each experiment."""
    lines = ["# Verdict: the paper's claims, reproduced", ""]
    if quick:
        lines += ["*Quick run*: shorter horizons, coarse maps. Numbers differ from the full "
                  "run.", ""]
    for name, metrics in results.items():
        lines.append(f"- `{name}`: variant `{metrics.get('variant', '?')}`; details in "
                     f"`{name}/report.md`, the maps in `{name}/claims_map.csv` and "
                     f"`{name}/claims_map.png`.")
    lines += ["", "Criteria: `docs/manipulator.md` (5.1) and `docs/high-order.md` (5.2), "
              "fixed before any run. \"Where it holds\" lists the grid cells of the claims "
              "map (5.1: per input amplitude, the β intervals; 5.2: per θ2 change, the β "
              "intervals, for the run's Taylor order and for the exact network).", "",
              "| claim | the paper's words | holds at this run's settings? | where it holds "
              "| why not elsewhere |", "|---|---|---|---|---|"]
    for metrics in results.values():
        for row in metrics.get("claims_map_summary", []):
            lines.append(f"| {_cell(row['claim'])} | {_cell(row['words'])} "
                         f"({_cell(row['criterion'])}) | "
                         f"{'yes' if row['holds_at_run'] else 'no'} | {_cell(row['where'])} | "
                         f"{_cell(row['why_not'])} |")
    return "\n".join(lines) + "\n"


def write_summary(results: Mapping[str, Mapping[str, Any]], path: str | Path, *,
                  quick: bool) -> Path:
    """Write :func:`render_summary` to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, render_summary(results, quick=quick))
    return path
