"""The identifiability and uncertainty table of a run (printed on stderr by ``estimate``,
``compare`` and ``example``; the numbers are [`hopfield_id.studies.diagnostics`][])."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping

from ..studies.diagnostics import Diagnostics
from .text_tables import text_table

__all__ = ["STD_LABELS", "diagnostics_text", "parameter_rows"]

#: Short labels of the sources of a standard deviation (the table's footnotes).
STD_LABELS = {
    "hac_newey_west": "the HAC sandwich of its least-squares problem (Newey-West, "
                      "robust to coloured residuals)",
    "filter_covariance": "P (the filter's covariance)",
    "not_available": "not a least-squares estimate before it converges (n/a)",
}


def _num(v: float | None, digits: int = 4) -> str:
    if v is None or not math.isfinite(v):
        return "n.i."
    return f"{v:.{digits}g}"


def _std(v: float | None, source: str) -> str:
    """A standard deviation: "n/a" when the estimator has none, "n.i." when the record
    does not determine the parameter."""
    return "n/a" if source == "not_available" else _num(v, 2)


def _direction(components: list[tuple[str, float]]) -> str:
    return ", ".join(f"{p} {v:+.2f}" for p, v in components)


def parameter_rows(diag: Diagnostics, truth: Mapping[str, float] | None = None
                   ) -> tuple[list[str], list[list[str]], list[list[int]]]:
    """Header, rows (one per parameter) and column groups (one per estimator) of the
    table: relative excitation, the true value if known, then per estimator the final
    estimate, its standard deviation and the share of samples at a bound (``*``: held at
    a bound, see [`BoxBoundWarning`][hopfield_id.studies.diagnostics.BoxBoundWarning])."""
    ident = diag.identifiability
    header = ["parameter", "excitation"]
    if truth is not None:
        header.append("true")
    groups = []
    for name in diag.estimators:
        start = len(header)
        header += [name, "± std", "at bound"]
        groups.append([start, start + 1, start + 2])
    rows = []
    for p in ident.parameter_names:
        row = [p, f"{ident.excitation[p]:.2g}" + (" !" if p in ident.not_excited else "")]
        if truth is not None:
            row.append(_num(truth[p]))
        for e in diag.estimators.values():
            sat = f"{100 * e.saturation_fraction[p]:.0f} %" + ("*" if p in e.box_warned
                                                                  else "")
            row += [_num(e.final[p]), _std(e.std[p], e.std_source), sat]
        rows.append(row)
    return header, rows, groups


def diagnostics_text(diag: Diagnostics, *, truth: Mapping[str, float] | None = None,
                     title: str = "identifiability and uncertainty", width: int = 100) -> str:
    """One readable block: the record's rank, conditioning and weakest directions, the
    problems found, and the parameter table (split to ``width`` columns)."""
    ident = diag.identifiability
    th = ident.thresholds
    n = len(ident.parameter_names)
    cond = ("inf" if not math.isfinite(ident.condition_number)
            else f"{ident.condition_number:.4g}")
    lines = [f"{title}: {ident.samples} samples, sensitivities = {ident.evaluated_at}",
             f"  box-scaled information D R D: rank {ident.rank} of {n}, condition number "
             f"{cond} (eigenvalues {ident.eigenvalues[0]:.3g} ... {ident.eigenvalues[-1]:.3g})"]
    for d in ident.weakest:
        lines.append(f"  weakest direction (eigenvalue {d.eigenvalue:.3g}): "
                     + _direction(d.dominant(th.weak_component)))
    if ident.windows:
        worst = max(ident.windows, key=lambda w: w.condition_number)
        ranks = sorted({w.rank for w in ident.windows})
        rank_text = (f"rank {ranks[0]}" if len(ranks) == 1 else
                     f"rank {ranks[0]}-{ranks[-1]}")
        wc = ("inf" if not math.isfinite(worst.condition_number)
              else f"{worst.condition_number:.4g}")
        lines.append(
            f"  {len(ident.windows)} sliding windows of {ident.window_seconds:.4g} s: "
            f"{rank_text}, worst condition number {wc} at {worst.t_start:.4g}-"
            f"{worst.t_end:.4g} s ({_direction(worst.weakest.dominant(th.weak_component))})")
    problems = ident.problems()
    if problems:
        lines += [f"  warning: {p}" for p in problems]
    else:
        lines.append(f"  every parameter excited (relative excitation >= "
                     f"{th.excitation_rtol:g}), no collinear columns (|cos| > "
                     f"{th.collinearity:g})")
    header, rows, groups = parameter_rows(diag, truth)
    table = text_table(header, rows, width=width, keep=2 + (truth is not None), groups=groups)
    notes = []
    for name, e in diag.estimators.items():
        note = (f"  {name}: no std, {STD_LABELS[e.std_source]}" if e.std_source ==
                "not_available" else f"  {name}: std from {STD_LABELS[e.std_source]}")
        if e.hac_bandwidth is not None:
            note += f" (bandwidth {e.hac_bandwidth:.3g} samples)"
        rms = ", ".join(f"{o} {v:.3g}" for o, v in e.residual_rms.items())
        note += f"; residual RMS {rms}"
        if e.noise_ratio:
            note += "; residual variance / measurement_noise " + ", ".join(
                f"{o} {v:.3g}" for o, v in e.noise_ratio.items())
        notes.append(note)
    notes.append(f"  excitation: sqrt(R_jj / max R_ii) of D R D ('!' below "
                 f"{th.excitation_rtol:g}); n.i.: not identified (zero information); at "
                 f"bound: share of samples within {100 * th.saturation_margin:g} % of the box "
                 "width of a bound (* held there at the end with the unconstrained "
                 "least-squares optimum beyond it)")
    return "\n".join([*(_wrap(x, width) for x in lines), "", table, "",
                      *(_wrap(x, width) for x in notes)])


def _wrap(line: str, width: int) -> str:
    """Wrap a prose line at ``width``, continuation lines indented."""
    if len(line) <= width:
        return line
    indent = line[: len(line) - len(line.lstrip())]
    return textwrap.fill(line.strip(), width=width, initial_indent=indent,
                         subsequent_indent=indent + "  ", break_on_hyphens=False)

