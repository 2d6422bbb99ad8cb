"""Outputs of ``hopfield-id example panda``: ``summary.json``, ``report.md`` and the figures
``parameter_errors.png``, ``payload_mass.png``, ``validation_torques.png`` and
``validation_torques_noise.png`` (the computation is
[`hopfield_id.studies.robot_example.run_panda`][])."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .._safe_write import save_figure, write_text
from ..studies.robot_example import LEVELS, TARGETS
from .diagnostics import diagnostics_text
from .tables import finite_for_json, json_default
from .text_tables import markdown_table

__all__ = ["identifiability_text", "plot_parameter_errors", "plot_payload_mass",
           "plot_validation_torques", "report_markdown", "targets_table", "write_outputs"]

_LEVEL_TITLES = {"noise_free": "noise free", "noise_1pct": "1 % torque noise"}


def _figure(rows: int, cols: int, size: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, squeeze=False)).reshape(-1)
    return fig, axes


def _thin(n: int, points: int = 4000) -> slice:
    return slice(None, None, max(1, n // points))


def plot_parameter_errors(result: Mapping[str, Any]) -> Figure:
    """Box-normalised RMS parameter error over time, $\\sqrt{\\mathrm{mean}_j
    ((\\hat\\theta_j - \\theta_j)/d_j)^2}$, per estimator and noise level (log scale)."""
    fig, axes = _figure(1, len(LEVELS), (11, 4))
    tc = result["setup"].payload_time
    for ax, level in zip(axes, LEVELS, strict=True):
        t = result["records"][level].t
        sl = _thin(t.size)
        for name, err in result["errors"][level].items():
            ax.semilogy(t[sl], np.maximum(err[sl], 1e-12), lw=1, label=name)
        ax.axvline(tc, color="0.5", ls=":", lw=0.9)
        ax.set_title(f"parameter error, {_LEVEL_TITLES[level]}")
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("RMS_j |θ̂_j − θ_j| / d_j (box half widths)")
    axes[-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle("Panda: base-parameter error over time (dotted: payload grasped)")
    return fig


def plot_payload_mass(result: Mapping[str, Any]) -> Figure:
    """The payload mass recovered from the base-parameter change since the grasp, with the
    true mass, the ±5 % band and the 5 s mark."""
    cfg = result["setup"]
    fig, axes = _figure(1, len(LEVELS), (11, 4))
    m, tc, window = cfg.payload_mass, cfg.payload_time, cfg.tracking_window
    tol = TARGETS["payload_mass_relative"]
    for ax, level in zip(axes, LEVELS, strict=True):
        t = result["records"][level].t
        for name, mass in result["payload"][level].items():
            tk = t[t.size - mass.size:]
            sl = _thin(tk.size)
            ax.plot(tk[sl] - tc, mass[sl], lw=1, label=name)
        ax.axhline(m, color="k", ls="--", lw=1, label="true mass")
        ax.axhspan(m * (1 - tol), m * (1 + tol), color="0.85", zorder=0)
        ax.axvline(window, color="0.5", ls=":", lw=0.9)
        ax.set_ylim(-0.25 * m, 1.5 * m)
        ax.set_title(f"payload mass, {_LEVEL_TITLES[level]}")
        ax.set_xlabel("time after the grasp [s]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("m̂_p [kg] from payload_from_base_change")
    axes[-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def plot_validation_torques(result: Mapping[str, Any], level: str) -> Figure:
    """Torque per joint on the validation run: the true torques (and, at 1 % noise, the
    measured ones) against each estimator's prediction with its final estimate."""
    v = result["validation"]
    t, tau = v["t"], v["tau"]
    m = tau.shape[1]
    fig, axes = _figure(m, 1, (10, 1.7 * m + 1))
    sl = _thin(t.size)
    names = result["model"].regression_outputs
    for j, ax in enumerate(axes):
        if level != "noise_free":
            ax.plot(t[sl], v["tau_noisy"][sl, j], color="0.75", lw=0.6, label="measured")
        ax.plot(t[sl], tau[sl, j], color="k", lw=1.4, label="true")
        for name, pred in v["predictions"][level].items():
            ax.plot(t[sl], pred[sl, j], lw=0.9, ls="--", label=name)
        ax.set_ylabel(f"{names[j]} [N m]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"Panda validation run ({_LEVEL_TITLES[level]} estimates): torque per joint")
    return fig


def _pct(v: float) -> str:
    return f"{100 * v:.2f} %"


def _seconds(v: float | None) -> str:
    return "not settled" if v is None else f"{v:.2f} s"


def targets_table(summary: Mapping[str, Any], width: int = 100) -> str:
    """Markdown table: each target, each estimator's worst value and whether it holds."""
    names = list(summary["estimators"])
    head = ["target", *names]
    rows = []
    tg = summary["targets"]
    mk = summary["meets"]

    def cell(ok: bool, text: str) -> str:
        return f"{text} {'✓' if ok else '✗'}"

    rows.append([f"validation error, noise free (≤ {100 * tg['validation_relative']:g} %)",
                 *(cell(mk[n]["validation_noise_free"], _pct(
                     summary["estimators"][n]["noise_free"]["validation_relative_error_max"]))
                   for n in names)])
    rows.append([f"validation error / noise floor, 1 % (≤ {tg['validation_floor_ratio']:g})",
                 *(cell(mk[n]["validation_noise_floor"],
                        f"{summary['estimators'][n]['noise_1pct']['validation_floor_ratio_max']:.3f}")
                   for n in names)])
    for level, key in (("noise_free", "payload_mass_noise_free"),
                       ("noise_1pct", "payload_mass_noise_1pct")):
        rows.append([f"payload mass within {100 * tg['payload_mass_relative']:g} % after "
                     f"{tg['payload_seconds']:g} s, {_LEVEL_TITLES[level]}",
                     *(cell(mk[n][key], _seconds(
                         summary["estimators"][n][level]["payload_mass_settling_s"]))
                       for n in names)])
    return markdown_table(head, rows, width=width)


def _joint_table(summary: Mapping[str, Any], level: str, key: str, fmt: Any,
                 width: int) -> str:
    names = list(summary["estimators"])
    joints = summary["robot"]["joints"]
    rows = [[j, *(fmt(summary["estimators"][n][level][key][i]) for n in names)]
            for i, j in enumerate(joints)]
    return markdown_table(["joint", *names], rows, width=width)


def identifiability_text(result: Mapping[str, Any], width: int = 100) -> str:
    """The identifiability and uncertainty table of the 1 % record (stderr and report)."""
    diag = result.get("diagnostics")
    if diag is None:
        return "identifiability and uncertainty: not computed"
    rec = result["records"]["noise_1pct"]
    truth = dict(zip(result["model"].parameter_names, rec.theta[-1].tolist(), strict=True))
    return diagnostics_text(diag, truth=truth, width=width,
                            title="Panda, 1 % torque noise: identifiability and uncertainty")


def report_markdown(result: Mapping[str, Any], width: int = 100) -> str:
    """``report.md``: the setup, the targets met or missed (by how much and why), the tables
    per joint, the payload, the costs and the identifiability table."""
    s = result["summary"]
    rb, dz, rc = s["robot"], s["design"], s["records"]
    cfg = result["setup"]
    names = list(s["estimators"])
    lines = [
        "# Panda: online estimation of every base parameter and friction",
        "",
        f"Franka Panda (example-robot-data), {len(rb['joints'])} arm joints, fingers locked: "
        f"{rb['full_parameters']} full parameters, **{rb['base_parameters']} base "
        f"parameters** (rank gap {rb['rank_gap']:.2g}); condition number of the base "
        f"regressor {rb['condition_number_random_states']:.1f} at random states, "
        f"{rb['condition_number_trajectory']:.1f} on the optimised trajectory "
        f"({rb['trajectory_stopped']}), {rb['condition_number_record_unscaled']:.1f} over the "
        f"estimation record ({rb['condition_number_record']:.1f} with the equations scaled by "
        "each joint's RMS torque; stuck rows left out).",
        "",
        f"{rc['samples']} samples at {1 / rc['sample_period']:g} Hz; {cfg.payload_mass:g} kg "
        f"grasped at {cfg.payload_time:g} s; {rc['stuck_samples']} samples had a joint stuck "
        f"by stiction ({rc['zero_weighted_rows']} equations zero-weighted). Validation: "
        f"{rc['validation_samples']} samples of another trajectory with the payload, "
        f"{100 * rc['validation_consistent_fraction']:.1f} % without a stuck joint. The true "
        "parameters predict the validation torques to "
        f"{max(rc['validation_error_of_the_truth']):.1e} (relative).",
        "",
        "## Targets",
        "",
        targets_table(s, width),
        "",
        "## Settings (rules, not tuned; see `hopfield_id.studies.robot_example`)",
        "",
        f"- Hopfield β = {dz['beta']:.4g} = {dz['beta_rule']} (tr(D R D) = "
        f"{dz['trace_DRD']:.4g}); the fastest mode moves {dz['fastest_mode_per_sample']:.2f} "
        f"per sample, the slowest has time constant {dz['slowest_mode_time_constant_s']:.3g} s"
        f": cond(D R D) = {dz['condition_number_DRD']:.3g}, against "
        f"{dz['condition_number_column_normalised']:.3g} for the column-normalised "
        "information. The box widths, not the data, make the network's problem this badly "
        "conditioned, and a single β cannot make every direction converge in time.",
        f"- gradient: {dz['gradient_gain_rule']}; RLS: λ = {dz['rls_forgetting_factor']:.6g} "
        f"(memory {dz['rls_memory_s']:g} s), P0 = {dz['rls_initial_covariance_rule']}; KF: "
        f"R2 = {dz['kf_measurement_noise']:g}, R1 = {dz['kf_process_noise_rule']}; start: "
        f"{dz['start_rule']}.",
        "",
        "## Validation torque error per joint, noise free (RMS error / RMS torque)",
        "",
        _joint_table(s, "noise_free", "validation_relative_error", _pct, width),
        "",
        "## Validation at 1 % torque noise: RMS error / noise floor (RMS error of the truth)",
        "",
        _joint_table(s, "noise_1pct", "validation_floor_ratio", lambda v: f"{v:.3f}", width),
        "",
        "## Payload mass and final parameter errors",
        "",
    ]
    rows = []
    for n in names:
        for level in LEVELS:
            e = s["estimators"][n][level]
            rows.append([n, "0" if level == "noise_free" else "1 %",
                         f"{e['payload_mass_at_window']:.3f} kg",
                         _pct(e["payload_mass_error_at_window"]),
                         _seconds(e["payload_mass_settling_s"]),
                         f"{e['parameter_error_final_box_rms']:.3g}",
                         f"{e['parameter_error_final_box_max']:.2g} "
                         f"{e['parameter_error_final_box_max_name']}"])
    lines.append(markdown_table(
        ["estimator", "noise", f"m̂(+{cfg.tracking_window:g} s)", "error", "±5 % after",
         "box RMS", "box max"], rows, width=width))
    lines += ["", f"m̂(+{cfg.tracking_window:g} s): the payload mass recovered from the "
              "base-parameter change, 5 s after the grasp; ±5 % after: time after the grasp "
              "from which it stays within 5 %; box RMS and box max: final parameter errors in "
              "box half widths."]
    if "beta_sweep" in s:
        lines += ["", "## Hopfield network at other β (evidence, not the setting)", ""]
        rows = [[f"{r['factor']:g} × rule = {r['beta']:.3g}",
                 _pct(r["validation_relative_error_max"]),
                 f"{r['validation_floor_ratio_max']:.3f}",
                 _seconds(r["payload_mass_settling_s_noise_free"]),
                 _seconds(r["payload_mass_settling_s_noise_1pct"])] for r in s["beta_sweep"]]
        lines.append(markdown_table(["β", "validation, noise free", "/ floor, 1 %",
                                     "mass ±5 % after (0)", "mass ±5 % after (1 %)"], rows,
                                    width=width))
    lines += ["", "## Cost per sample (compiled replay on this machine)", ""]
    rows = [[n, f"{s['estimators'][n]['us_per_sample_replay']:.1f}",
             f"{s['estimators'][n]['regressor_plus_replay_us']:.1f}"] for n in names]
    lines.append(markdown_table(["estimator", "replay µs", "regressor + replay µs"], rows,
                                width=width))
    lines += ["", f"Regressor: {s['regressor_us_per_sample']:.1f} µs per sample. The target "
              f"({TARGETS['us_per_sample']:g} µs, regressor + `update()` one sample at a time) "
              "is measured by `benchmarks/robot_bench.py`.", ""]
    misses = _misses(s)
    if misses:
        lines += ["## Targets missed", "", *misses, ""]
    lines += ["## Identifiability and uncertainty (1 % record)", "", "```text",
              identifiability_text(result, width), "```", ""]
    return "\n".join(lines)


def _misses(s: Mapping[str, Any]) -> list[str]:
    """One line per missed target, with the margin."""
    out = []
    tg = s["targets"]
    for n, m in s["meets"].items():
        e = s["estimators"][n]
        if not m["validation_noise_free"]:
            v = e["noise_free"]["validation_relative_error_max"]
            out.append(f"- {n}: validation error {_pct(v)} noise free, "
                       f"{v / tg['validation_relative']:.3g}× the {_pct(tg['validation_relative'])}"
                       " target.")
        if not m["validation_noise_floor"]:
            v = e["noise_1pct"]["validation_floor_ratio_max"]
            out.append(f"- {n}: {v:.3f}× the noise floor at 1 % noise (target "
                       f"{tg['validation_floor_ratio']:g}).")
        for level in LEVELS:
            if not m[f"payload_mass_{level}"]:
                x = e[level]
                out.append(f"- {n}: payload mass {x['payload_mass_at_window']:.3f} kg "
                           f"({_pct(x['payload_mass_error_at_window'])} off) "
                           f"{tg['payload_seconds']:g} s after the grasp, "
                           f"{_LEVEL_TITLES[level]}; within 5 % after "
                           f"{_seconds(x['payload_mass_settling_s'])}.")
    return out


def write_outputs(result: Mapping[str, Any], out_dir: Path | str) -> dict[str, Any]:
    """Write summary.json, report.md and the four figures to ``out_dir``; returns the
    summary."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = dict(result["summary"])
    write_text(out / "summary.json", json.dumps(finite_for_json(summary), indent=2,
                                                 default=json_default) + "\n")
    save_figure(plot_parameter_errors(result), out / "parameter_errors.png", dpi=110)
    save_figure(plot_payload_mass(result), out / "payload_mass.png", dpi=110)
    save_figure(plot_validation_torques(result, "noise_free"), out / "validation_torques.png",
                dpi=100)
    save_figure(plot_validation_torques(result, "noise_1pct"),
                out / "validation_torques_noise.png", dpi=100)
    write_text(out / "report.md", report_markdown(result))
    return summary


