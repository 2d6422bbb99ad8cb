"""Figures, metrics and the claims report of ``hopfield-id reproduce adaptive``.

Each claim is a criterion on ``metrics.json`` fixed in `evaluate_claims`; the report
says whether it holds, with the numbers, and explains what it can from the same runs.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._safe_write import save_figure, write_text
from ..errors import SettingError
from ..progress import advance, expect, note
from ..report.adaptive import plot_estimates, plot_inputs, plot_tracking_errors
from ..report.tables import json_default, write_csv
from ..simulation.closed_loop import ClosedLoopResult
from .adaptive import (
    AdaptiveCase,
    AdaptiveConfig,
    build_loops,
    case_metrics,
    cases,
    config_dict,
    run_case,
)

__all__ = ["evaluate_claims", "render", "reproduce"]

#: A loop whose final-window RMS error is within this factor of the oracle's has
#: "recovered the digital loop's limit".
ORACLE_FACTOR = 2.0
#: Rows written to ``timeseries_<case>.csv`` per second.
TIMESERIES_RATE_HZ = 100.0


def _ce_pairs(m: dict[str, Any]) -> list[str]:
    return [k for k in m if k.startswith("ce+")]


def evaluate_claims(metrics: dict[str, dict[str, Any]], cfg: AdaptiveConfig
                    ) -> dict[str, dict[str, Any]]:
    """Decide every claim of every case from the measured metrics.

    Criteria (per case):

    * ``loops_kept``: every loop ran to the end (never beyond ``abort_error``);
    * ``adaptation_pays``: every adaptive loop (``ce+*``, ``slotine_li``) has a lower RMS
      tracking error after the change than the fixed controller;
    * ``ce_reaches_oracle``: every ``ce+*`` loop's RMS error over the final window is at
      most `ORACLE_FACTOR` times that of computed torque on the true parameters;
    * ``network_beats_gradient``: the paper's claim carried into the loop: ``ce+hopfield``
      has a lower RMS error after the change than both gradient gains;
    * ``direct_worse_than_indirect``: Slotine-Li's peak error after the change exceeds
      every ``ce+*`` loop's;
    * ``bounded_stays_positive``: the network's estimate of $1/(ml^2)$ stays above
      the box's lower bound at every sample (and which unbounded estimates crossed zero).
    """
    out: dict[str, dict[str, Any]] = {}
    for case, m in metrics.items():
        ce = _ce_pairs(m)
        adaptive = [*ce, "slotine_li"]
        kept = {k: r["loop_kept"] for k, r in m.items()}
        fixed_after = m["fixed"]["tracking_rms_after"]

        def after(k: str, m: dict[str, Any] = m) -> float:
            v = m[k]["tracking_rms_after"]
            return float("inf") if v is None else float(v)

        oracle = m["ce_truth"]["tracking_rms_final"]
        finals = {k: m[k]["tracking_rms_final"] for k in ce}
        crossed = {k: m[k]["theta3_negative_samples"] for k in ce
                   if (m[k]["theta3_negative_samples"] or 0) > 0}
        hop = m.get("ce+hopfield", {})
        out[case] = {
            "loops_kept": {"holds": all(kept.values()),
                           "lost": [k for k, v in kept.items() if not v]},
            "adaptation_pays": {
                "holds": fixed_after is not None and all(after(k) < fixed_after
                                                         for k in adaptive),
                "fixed": fixed_after, "adaptive": {k: m[k]["tracking_rms_after"]
                                                   for k in adaptive}},
            "ce_reaches_oracle": {
                "holds": oracle is not None and all(
                    v is not None and v <= ORACLE_FACTOR * oracle for v in finals.values()),
                "oracle": oracle, "final": finals,
                "within": [k for k, v in finals.items()
                           if oracle is not None and v is not None
                           and v <= ORACLE_FACTOR * oracle]},
            "network_beats_gradient": {
                "holds": after("ce+hopfield") < min(after("ce+gradient_k10"),
                                                     after("ce+gradient_k100")),
                "after": {k: m[k]["tracking_rms_after"]
                          for k in ("ce+hopfield", "ce+gradient_k10", "ce+gradient_k100")}},
            "direct_worse_than_indirect": {
                "holds": all((m["slotine_li"]["peak_error_after"] or float("inf"))
                             > (m[k]["peak_error_after"] or float("inf")) for k in ce),
                "slotine_li": m["slotine_li"]["peak_error_after"],
                "ce_largest": max((m[k]["peak_error_after"] or 0.0) for k in ce)},
            "bounded_stays_positive": {
                "holds": hop.get("theta3_hat_min") is not None
                and hop["theta3_hat_min"] > cfg.lower[2],
                "hopfield_min": hop.get("theta3_hat_min"), "lower_bound": cfg.lower[2],
                "crossed_zero": crossed},
        }
    return out


def _f(x: Any, digits: int = 3) -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (list, tuple)):
        return ", ".join(_f(v, digits) for v in x)
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def _table(m: dict[str, Any]) -> list[str]:
    L = ["| loop | kept | RMS e before | RMS e after | peak e after | RMS e final | "
         "RMS u | peak u | min θ̂3 (samples < 0) | rel. θ error at end (θ1, θ2, θ3) |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for k, r in m.items():
        th3 = ("—" if r["theta3_hat_min"] is None
               else f"{r['theta3_hat_min']:.3g} ({r['theta3_negative_samples']})")
        kept = "yes" if r["loop_kept"] else f"**no** ({r['status']} at {r['t_lost']:.3g} s)"
        L.append(f"| {k} | {kept} | {_f(r['tracking_rms_before'])} | "
                 f"{_f(r['tracking_rms_after'])} | {_f(r['peak_error_after'])} | "
                 f"{_f(r['tracking_rms_final'])} | {_f(r['control_rms'])} | "
                 f"{_f(r['peak_command'])} | {th3} | {_f(r['parameter_error_end'], 2)} |")
    return L


def _network_gain(cfg: AdaptiveConfig, theta3: float) -> float:
    """The network's gain on θ3 at ``theta3``: d²(1 - s²)/β (a gradient law θ' = -g Aᵀe)."""
    c = 0.5 * (cfg.lower[2] + cfg.upper[2])
    d = 0.5 * (cfg.upper[2] - cfg.lower[2])
    s = (theta3 - c) / d
    return d * d * (1.0 - s * s) / cfg.beta


def _why_box(m: dict[str, Any], claims: dict[str, Any], truth_peak: float,
             sample_period: float) -> list[str]:
    crossed = claims["bounded_stays_positive"]["crossed_zero"]
    lost = claims["loops_kept"]["lost"]
    L = []
    if not crossed:
        L.append("- No unbounded estimate of θ3 crossed zero in this run.")
    for k in crossed:
        r = m[k]
        L.append(f"- `{k}`: θ̂3 was negative for {r['theta3_negative_samples']} samples (longest "
                 f"stretch {r['theta3_longest_negative']}), minimum {r['theta3_hat_min']:.3g}; the "
                 f"largest torque commanded meanwhile was {r['peak_command_theta3_negative']:.3g} "
                 f"N·m (computed torque on the true parameters peaks at {truth_peak:.3g} N·m); "
                 + ("the loop was kept." if r["loop_kept"] else
                    f"the loop was **lost** at {r['t_lost']:.3g} s."))
    if crossed and not lost:
        longest = max(m[k]["theta3_longest_negative"] for k in crossed)
        small = [k for k in crossed if m[k]["peak_command_theta3_negative"] <= truth_peak]
        big = [k for k in crossed if k not in small]
        L.append(
            "- None of them lost the loop. Under certainty equivalence the predicted "
            "acceleration Aθ̂ equals the desired one at every sample (the law inverts the "
            "estimated model), so the prediction error the estimator sees is q̈_des - q̈: a "
            "wrong input gain shows up at once as a large error, in the one regressor entry "
            "that carries θ3, the input u itself, and every one of these estimators corrects "
            f"θ̂3 fastest exactly then: the longest negative stretch lasted {longest} samples "
            f"({longest * sample_period * 1e3:.3g} ms).")
        if small:
            L.append(f"- For {', '.join(f'`{k}`' for k in small)} the torque stayed within what "
                     "the task needs while θ̂3 was negative: the rest of the estimate explained "
                     "the motion, so the acceleration asked of the input, q̈_des - φ̂, was "
                     "near zero too and the division by a small θ̂3 amplified nothing.")
        if big:
            L.append(f"- For {', '.join(f'`{k}`' for k in big)} the torque did spike while θ̂3 "
                     "was near zero: the division is real, and a physical actuator would "
                     "saturate there; the spike lasted too few samples to move the arm by more "
                     "than the peak errors in the table.")
    sl = m.get("slotine_li", {})
    if (sl.get("theta3_negative_samples") or 0) > 0:
        L.append(f"- Slotine-Li's own inertia estimate â3 = ml² went through zero too (its "
                 f"read-out 1/â3 reached {sl['theta3_hat_min']:.3g}, negative for "
                 f"{sl['theta3_negative_samples']} samples); its law multiplies by â and never "
                 "divides, so that alone cannot break it: "
                 + ("its loop was kept" if sl["loop_kept"] else "its loop was lost")
                 + f"; its peak error after the change was {_f(sl['peak_error_after'])} rad.")
    L.append("- The network's θ̂3 never left the box by construction; with the paper's box "
             "the lower bound is 0, so the box guarantees the sign of the input gain (no "
             "positive feedback) but not a bound on 1/θ̂3: for that the box needs a positive "
             "lower bound, 1/(m_max l²) from the heaviest payload.")
    return L


def render(metrics: dict[str, dict[str, Any]], cfg: AdaptiveConfig,
           case_list: dict[str, AdaptiveCase], *, quick: bool) -> str:
    """``report.md``: setup, the metrics of every loop in every case, the claims."""
    claims = evaluate_claims(metrics, cfg)
    yes = {True: "**holds**", False: "**does not hold**"}
    L = ["# Adaptive control of the Section 5.1 manipulator", ""]
    if quick:
        L += [f"*Quick run*: horizon {cfg.t_end} s, sample period {cfg.sample_period} s. "
              "Numbers differ from the full run.", ""]
    ref = cfg.reference()
    L += [f"The manipulator of Section 5.1 tracks q_d(t) = Σ a sin(2π f t + φ) with f = "
          f"{list(cfg.reference_frequencies_hz)} Hz, a = {list(cfg.reference_amplitudes)} rad "
          f"(peak {ref.peak()[0]:.3g} rad, {ref.peak()[2]:.3g} rad/s²), starting on it. "
          f"Sampled at {cfg.sample_period * 1e3:g} ms with a zero-order hold; plant integrated "
          f"by RK4 with {cfg.substeps} sub-steps per sample. Every controller has bandwidth "
          f"ω = {cfg.bandwidth:g} rad/s and damping ζ = {cfg.damping:g} (computed torque: "
          f"Kp = ω², Kd = 2ζω; Slotine-Li: Λ and K_D placing both poles at -ω), "
          f"Slotine-Li's Γ = diag{tuple(cfg.slotine_li_gain)} on (mgl, v, ml²). A loop is "
          f"*lost* when its tracking error exceeds {cfg.abort_error:g} rad. Estimators are "
          "built by the registry with their comparison defaults (network β = "
          f"{cfg.beta:g}; gradient k = {cfg.gradient_gains[0]:g} and "
          f"{cfg.gradient_gains[1]:g}; RLS λ = 0.999, P0 = 10 I, trace bound 1e4; KF "
          "R1 = 1e-6 I, R2 = 1, P0 = 10 I). `fixed` is computed torque on the start values, "
          "`ce_truth` on the true parameters (the digital loop's own limit).", ""]
    L += ["Columns: RMS tracking error e = q - q_d [rad] before and after the change at "
          f"{cfg.change_time:g} s, its peak after it, its RMS over the last "
          f"{cfg.recovery_window:g} s; RMS and peak |commanded torque| [N·m]; the lowest "
          "estimate of θ3 = 1/(ml²) the controller used; relative parameter errors at the "
          "end (Slotine-Li's read-out θ = (-â1/â3, -â2/â3, 1/â3) of its own estimate).", ""]
    for name, case in case_list.items():
        m = metrics[name]
        c = claims[name]
        L += [f"## Case `{name}`: {case.description}", ""]
        L += _table(m)
        L += [""]
        lost = c["loops_kept"]["lost"]
        L += [f"- Every loop kept: {yes[c['loops_kept']['holds']]}"
              + (f" (lost: {', '.join(lost)})." if lost else "."),
              f"- Adaptation pays after the change (every adaptive loop below `fixed`'s "
              f"{_f(c['adaptation_pays']['fixed'])} rad RMS): "
              f"{yes[c['adaptation_pays']['holds']]}.",
              f"- Certainty equivalence reaches the digital loop's limit (final RMS within "
              f"{ORACLE_FACTOR:g}x `ce_truth`'s {_f(c['ce_reaches_oracle']['oracle'])} rad): "
              f"{yes[c['ce_reaches_oracle']['holds']]}; within: "
              f"{', '.join(c['ce_reaches_oracle']['within']) or 'none'}.",
              "- The paper's ranking carries into the loop (the network tracks better after the "
              f"change than both gradient gains): {yes[c['network_beats_gradient']['holds']]}: "
              + ", ".join(f"{k} {_f(v)}" for k, v in
                          c["network_beats_gradient"]["after"].items()) + " rad.",
              "- Direct adaptive control (Slotine-Li) has a larger peak error after the change "
              f"than every certainty-equivalence loop: "
              f"{yes[c['direct_worse_than_indirect']['holds']]} "
              f"({_f(c['direct_worse_than_indirect']['slotine_li'])} against at most "
              f"{_f(c['direct_worse_than_indirect']['ce_largest'])} rad).",
              "- The network's estimate of 1/(ml²) stays in the box: "
              f"{yes[c['bounded_stays_positive']['holds']]} (minimum "
              f"{_f(c['bounded_stays_positive']['hopfield_min'])} > "
              f"{c['bounded_stays_positive']['lower_bound']:g}); unbounded estimates that "
              "crossed zero: " + (", ".join(f"{k} ({v} samples)" for k, v in
                                            c["bounded_stays_positive"]["crossed_zero"].items())
                                  or "none") + ".", ""]
    box = metrics["box"]
    L += ["## The box case: who lost the loop, and why", ""]
    L += _why_box(box, claims["box"], box["ce_truth"]["peak_command"] or 0.0,
                  cfg.sample_period)
    L += ["", "## What the numbers say", ""]
    before, after, _ = cfg.true_parameters()
    failed = [n for n, c in claims.items() if not c["network_beats_gradient"]["holds"]]
    L += [f"- The network is a gradient law with gain d²(1 - s²)/β per parameter; on θ3 that "
          f"is {_network_gain(cfg, before[2]):.2g} at θ3 = {before[2]:.3g} and "
          f"{_network_gain(cfg, after[2]):.2g} at {after[2]:.3g}, against 2k = "
          f"{2 * cfg.gradient_gains[0]:g} and {2 * cfg.gradient_gains[1]:g} for the gradient "
          "laws (same units). Inside the loop what counts is how fast θ̂3 follows the load; "
          + (f"the slower network tracks worse after the change than both gradient gains in "
             f"the case(s) {', '.join(failed)}: the paper's open-loop advantage (less "
             "oscillation of θ̂1) does not buy tracking here." if failed else
             "even so the network tracks better after the change than both gradient gains "
             "in every case.")]
    lam = 0.999
    memory = cfg.sample_period / (1.0 - lam)
    averaging = []
    for name, m in metrics.items():
        ce = _ce_pairs(m)
        best_before = sorted(ce, key=lambda k: m[k]["tracking_rms_before"])[:2]
        worst_after = sorted(ce, key=lambda k: -(m[k]["peak_error_after"] or 0.0))[:2]
        if set(best_before) == set(worst_after) == {"ce+rls", "ce+kf"}:
            averaging.append(name)
    if averaging:
        L.append(f"- In the case(s) {', '.join(averaging)}, RLS (memory 1/(1 - λ) samples = "
                 f"{memory:.3g} s) and the KF have the best tracking before the change and the "
                 "largest peaks after it among the estimators: they weigh the past, so an "
                 "abrupt change reaches their estimate more slowly than the gradient laws'.")
    L += ["- Slotine-Li never divides by an estimate and needs no persistent excitation for "
          "e → 0; its adaptation is driven by the tracking error s itself, whereas the "
          "estimators fed to certainty equivalence see the acceleration-level prediction "
          "error at once (the comparison of peak errors above measures the difference for "
          f"Γ = diag{tuple(cfg.slotine_li_gain)}).",
          "", "Every number above comes from `metrics.json` and the runs of this command; "
          "nothing was tuned to make a claim pass. See `docs/adaptive.md`."]
    return "\n".join(L) + "\n"


def _timeseries(results: dict[str, ClosedLoopResult], cfg: AdaptiveConfig) -> pd.DataFrame:
    every = max(1, round(1.0 / (TIMESERIES_RATE_HZ * cfg.sample_period)))
    ref = results["ce_truth"]
    sel = slice(None, None, every)
    data: dict[str, np.ndarray] = {"t": ref.t[sel], "reference.x": ref.reference[sel, 0]}
    for j, p in enumerate(ref.model.parameter_names):
        data[f"true.{p}"] = ref.theta_true[sel, j]
    n = ref.t[sel].size
    for label, r in results.items():
        def col(a: np.ndarray) -> np.ndarray:
            out = np.full(n, np.nan)
            v = a[sel]
            out[: v.size] = v
            return out
        data[f"{label}.tracking_error.x"] = col(r.tracking_error[:, 0])
        data[f"{label}.u"] = col(r.commands[:, 0])
        if r.estimates is not None:
            for j, p in enumerate(r.model.parameter_names):
                data[f"{label}.{p}"] = col(r.estimates.theta[:, j])
    return pd.DataFrame(data)


def _figures(results: dict[str, ClosedLoopResult], cfg: AdaptiveConfig, name: str,
             case: AdaptiveCase, out_dir: Path) -> None:
    tc = (cfg.change_time,)
    tracking = plot_tracking_errors(
        results, change_times=tc, title=f"Tracking error, case {name}: {case.description}")
    save_figure(tracking, out_dir / f"fig_{name}_tracking_error.png", dpi=110)
    inputs = plot_inputs(results, change_times=tc, title=f"Commanded torque, case {name}")
    save_figure(inputs, out_dir / f"fig_{name}_input.png", dpi=110)
    estimates = plot_estimates(results, bounds=(cfg.lower, cfg.upper), change_times=tc,
                               title=f"Estimates used by the controllers, case {name}")
    save_figure(estimates, out_dir / f"fig_{name}_estimates.png", dpi=110)


def reproduce(out_dir: Path, *, quick: bool = False, study: bool = False) -> dict[str, Any]:
    """Run the three cases and write figures, ``config.json``, ``timeseries_<case>.csv``
    (at 100 Hz), ``metrics.json`` and ``report.md`` to ``out_dir``.

    Returns
    -------
    dict
        The metrics written to ``metrics.json``.
    """
    if study:
        raise SettingError("the adaptive experiment has no --study")
    cfg = AdaptiveConfig().quick() if quick else AdaptiveConfig()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    case_list = cases(cfg)
    per_case: dict[str, dict[str, Any]] = {}
    loops: dict[str, dict[str, Any]] = {}
    expect(len(case_list))
    for name, case in case_list.items():
        note(f"case {name}")
        loops[name] = build_loops(cfg, case)
        results = run_case(cfg, case, loops[name])
        per_case[name] = case_metrics(results, cfg, case)
        write_csv(_timeseries(results, cfg), out_dir / f"timeseries_{name}.csv")
        _figures(results, cfg, name, case, out_dir)
        advance(1)
    claims = evaluate_claims(per_case, cfg)
    metrics = {
        "experiment": "adaptive", "quick": quick, "cases": per_case, "claims": claims,
        # The paper case's scalars, for the command's printed summary.
        "estimators": {k: {kk: vv for kk, vv in r.items()
                           if isinstance(vv, (int, float, bool, type(None)))}
                       for k, r in per_case["paper"].items()},
    }
    write_text(out_dir / "config.json", json.dumps(config_dict(cfg, loops), indent=2,
                                                    default=json_default))
    write_text(out_dir / "metrics.json", json.dumps(metrics, indent=2, default=json_default))
    write_text(out_dir / "report.md", render(per_case, cfg, case_list, quick=quick))
    return metrics
