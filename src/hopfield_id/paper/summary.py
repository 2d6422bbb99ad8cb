"""``summary.md``: the one-page verdict of ``hopfield-id reproduce all``.

It opens with the plain verdict (how many claims hold at the paper's settings, which hold
nowhere in the map), then one sentence per claim with the numbers that decided it, in
words; then one table for both sections: each claim, the paper's words, whether it holds
at the run's settings (the paper's defaults unless options were given), where it holds on
the claims map, and why it fails elsewhere (the mechanisms with the range of their
measured numbers, named by what they measure). Everything comes from the
``claims_map_summary``, ``claim_metrics`` and ``claim_failures`` of each experiment's
metrics.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .._safe_write import write_text

__all__ = ["render_summary", "write_summary"]


def _cell(text: str) -> str:
    return str(text).replace("|", "/").replace("\n", " ")


def _g(x: Any) -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    return "never" if math.isnan(v) else f"{v:.3g}"


def _pct(x: Any) -> str:
    return f"{float(x):.2%}"


#: Per claim: the sentence that states, in words, the numbers its verdict compares.
_DECIDING: dict[str, Callable[[Mapping[str, Any]], str]] = {
    "5.1 (a)": lambda m: (
        f"the network's θ̂1 settles within δ = {_g(m['band'])} of θ1 at "
        f"t = {_g(m['hopfield_theta1_settling'])} s and k = 10's at "
        f"t = {_g(m['k10_theta1_settling'])} s (the claim needs the network before the "
        "change and k = 10 not)"),
    "5.1 (b)": lambda m: (
        "between the 5 s transient and the change, the network's θ̂1 oscillates about its "
        f"{_g(m['oscillation_mean_window'])} s moving mean with amplitude "
        f"{_g(m['hopfield_theta1_oscillation'])} and k = 100's with "
        f"{_g(m['k100_theta1_oscillation'])} (the claim needs at most δ = {_g(m['band'])} "
        "for the network and more for k = 100)"),
    "5.1 (c)": lambda m: (
        "the change raises the largest θ1 error (5 s after against 5 s before) by "
        f"{_g(m['hopfield_theta1_rise'])} for the network, {_g(m['k10_theta1_rise'])} for "
        f"k = 10 and {_g(m['k100_theta1_rise'])} for k = 100 (the claim needs at most "
        f"δ = {_g(m['band'])} for the network and more for both gradients)"),
    "5.1 (d)": lambda m: (
        "the integrated absolute prediction error ∫|e|dt is "
        f"{_g(m['hopfield_iae'])} for the network and {_g(m['k100_iae'])} for k = 100 "
        f"against k = 10's {_g(m['k10_iae'])} (the claim needs at most half of it), and "
        f"k = 10's mean |e| is {_g(m['k10_mean_abs_e_after'])} after the change against "
        f"{_g(m['k10_mean_abs_e_before'])} before (the claim needs more after)"),
    "5.2 theta1_accurate": lambda m: (
        "θ̂1's RMS error in the last third of each segment is "
        f"{_pct(m['measured_theta1_relative_rms'])} of θ1 (the claim needs at most "
        f"{_pct(m['theta1_tolerance'])})"),
    "5.2 theta2_degrades": lambda m: (
        f"over the {_g(m['recovery_span'])} s after the change θ̂2's RMS error is "
        f"{_pct(m['measured_theta2_relative_rms_change'])} of the θ2 jump, against "
        f"{_pct(m['measured_theta2_relative_rms_start'])} of its initial error over the "
        f"{_g(m['recovery_span'])} s after the start (the claim needs at least "
        f"{_g(m['degradation_factor'])} times more after the change)"),
    "5.2 theta2_converges": lambda m: (
        f"θ̂2's largest error in the last 5 s is {_g(m['measured_theta2_max_final'])} "
        f"(the claim needs at most {_g(m['theta2_band'])}, 5 % of the θ2 jump)"),
    "5.2 output_indistinguishable": lambda m: (
        f"the RMS prediction error is {_pct(m['measured_prediction_ratio'])} of the RMS of "
        f"ẋ (the claim needs at most {_pct(m['output_tolerance'])})"),
}


#: How a claim is named in the sentences (the table keeps the keys of ``metrics.json``).
_LABELS = {
    "5.2 theta1_accurate": "5.2 \"θ1 quite accurate\"",
    "5.2 theta2_degrades": "5.2 \"θ2 degrades\"",
    "5.2 theta2_converges": "5.2 \"θ2 finally converges\"",
    "5.2 output_indistinguishable": "5.2 \"output not distinguishable\"",
}


def _label(claim: str) -> str:
    return _LABELS.get(claim, claim)


def _claim_key(row_claim: str) -> str:
    """``"5.1 (a)"`` → ``"a"``, ``"5.2 theta1_accurate"`` → ``"theta1_accurate"``."""
    return row_claim.split(" ", 1)[1].strip("()")


def _nowhere(where: str) -> bool:
    # 5.2 rows give the run's Taylor order first, then the exact network's region
    return "nowhere" in where.split("; exact network:")[0]


def render_summary(results: Mapping[str, Mapping[str, Any]], *, quick: bool) -> str:
    """The markdown of ``summary.md`` from the metrics of each experiment."""
    rows = [(metrics, row) for metrics in results.values()
            for row in metrics.get("claims_map_summary", [])
            if not row["claim"].endswith(" all")]
    held = [_label(row["claim"]) for _, row in rows if row["holds_at_run"]]
    nowhere = [_label(row["claim"]) for _, row in rows if _nowhere(row["where"])]
    title = (f"# Verdict: at the paper's settings {len(held)} of {len(rows)} claims hold")
    lines = [title, ""]
    if quick:
        lines += ["*Quick run*: shorter horizons, coarse maps. Numbers differ from the full "
                  "run.", ""]
    verdict = (f"At the paper's settings {len(held)} of {len(rows)} of the paper's claims "
               "hold" + (f" ({', '.join(held)})" if held else "") + ". ")
    if nowhere:
        verdict += (", ".join(nowhere) + (" holds" if len(nowhere) == 1 else " hold")
                    + " nowhere in the map of the settings the paper does not give.")
    else:
        verdict += "Every claim holds somewhere in the map of the settings the paper does " \
                   "not give."
    lines += [verdict, ""]
    for name, metrics in results.items():
        lines.append(f"- `{name}`: variant `{metrics.get('variant', '?')}`; details in "
                     f"`{name}/report.md`, the maps in `{name}/claims_map.csv` and "
                     f"`{name}/claims_map.png`.")
    lines += ["", "## Each claim", ""]
    for metrics, row in rows:
        key = _claim_key(row["claim"])
        numbers = metrics.get("claim_metrics", {}).get(key)
        said = _DECIDING[row["claim"]](numbers) if (
            numbers is not None and row["claim"] in _DECIDING) else ""
        verdict = "holds" if row["holds_at_run"] else "does not hold"
        text = f"- **{_label(row['claim'])}** {verdict}: " + (said + "." if said else "")
        failures = metrics.get("claim_failures", {}).get(key, [])
        if failures and not row["holds_at_run"]:
            text += " Why: " + "; ".join(failures) + "."
        where = row["where"]
        text += (f" On the map: {where}." if _nowhere(where) or "nowhere" in where
                 else f" On the map it holds in {where}.")
        lines.append(text)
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
    """Write `render_summary` to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, render_summary(results, quick=quick))
    return path
