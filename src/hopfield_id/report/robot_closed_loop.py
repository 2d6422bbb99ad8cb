"""Outputs of ``hopfield-id example panda --closed-loop``: ``metrics.json``, ``report.md``,
``tracking_error.png`` and ``payload_mass.png`` (the computation is
[`hopfield_id.studies.robot_closed_loop.run_panda_closed_loop`][]). Every sentence of
the report is computed from the metrics of the run it describes."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .._safe_write import save_figure, write_text
from ..studies.robot_closed_loop import PandaClosedLoopResult
from .tables import finite_for_json, json_default
from .text_tables import markdown_table

__all__ = ["metrics_table", "plot_payload_estimate", "plot_tracking_error",
           "report_markdown", "write_outputs"]


def _figure(rows: int, size: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(rows, 1, sharex=True, squeeze=False)).reshape(-1)
    return fig, axes


def _thin(n: int, points: int = 4000) -> slice:
    return slice(None, None, max(1, n // points))


def plot_tracking_error(result: PandaClosedLoopResult) -> Figure:
    """Tracking error norm $\\|q - q_d\\|_2$ (log scale) per controller, and the
    worst joint's error, with the grasp marked."""
    fig, axes = _figure(2, (11, 6.5))
    tc = result.setup.panda.payload_time
    for name, run in result.runs.items():
        if not run.t.size:
            continue
        sl = _thin(run.t.size)
        e = run.error
        axes[0].semilogy(run.t[sl], np.maximum(np.linalg.norm(e[sl], axis=1), 1e-9), lw=1,
                         label=f"{name} ({run.status})")
        axes[1].plot(run.t[sl], np.max(np.abs(e[sl]), axis=1), lw=1, label=name)
    for ax in axes:
        ax.axvline(tc, color="0.5", ls=":", lw=0.9)
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("‖q − q_d‖ [rad]")
    axes[1].set_ylabel("max_j |q_j − q_d,j| [rad]")
    axes[1].axhline(result.setup.error_bound, color="k", ls="--", lw=0.8)
    axes[1].set_xlabel("t [s]")
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle("Panda closed loop: tracking error (dotted: payload grasped; dashed: the "
                 "bound at which a run is stopped)")
    return fig


def plot_payload_estimate(result: PandaClosedLoopResult) -> Figure:
    """$\\hat m_p(t)$ of every certainty-equivalence run with the true mass and a
    ±5 % band."""
    fig, axes = _figure(1, (11, 4))
    ax = axes[0]
    cfg = result.setup.panda
    m, tc = cfg.payload_mass, cfg.payload_time
    for name, run in result.runs.items():
        if run.estimator and np.any(np.isfinite(run.payload_mass)):
            sl = _thin(run.t.size)
            ax.plot(run.t[sl] - tc, run.payload_mass[sl], lw=1, label=f"{name} ({run.status})")
    ax.axhline(m, color="k", ls="--", lw=1, label="true mass")
    ax.axhspan(0.95 * m, 1.05 * m, color="0.85", zorder=0)
    ax.set_xlim(0.0, cfg.t_end - tc)
    ax.set_ylim(-0.5 * m, 1.5 * m)
    ax.set_xlabel("time after the grasp [s]")
    ax.set_ylabel("m̂_p [kg] (payload_from_base_change)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle("Panda closed loop: payload mass from the estimate in the loop")
    return fig


def _num(v: Any, fmt: str = ".3g") -> str:
    return "—" if v is None else format(v, fmt)


def metrics_table(summary: dict[str, Any], width: int = 100) -> str:
    """Markdown table: one row per controller, the headline metrics."""
    head = ["controller", "status", "RMS before [rad]", "RMS after [rad]",
            "RMS last window [rad]", "peak after [rad]", "effort RMS [N m]",
            "m̂_p end [kg]", "min eig M⁻¹M̂ used", "min eig M⁻¹M̂ estimate",
            "min eig sym M̂ used [kg m²]", "held / URDF samples", "µs/sample ctrl+est+guard"]
    rows = []
    for name, m in summary["metrics"].items():
        us = m["us_per_sample"]
        g = m.get("guard")
        status = m["status"] if m["status"] == "completed" else (
            f"{m['status']} at {_lost_at(summary, m):.3f} s")
        rows.append([name, status, _num(m["tracking_rms_before"]),
                     _num(m["tracking_rms_after"]), _num(m["tracking_rms_last_window"]),
                     _num(m["peak_error_after"]), _num(m["control_rms"], ".4g"),
                     _num(m["payload_mass_end"], ".3f"), _num(m["inertia_ratio_min"]),
                     _num(m.get("inertia_ratio_min_estimate")),
                     _num(m.get("inertia_eigenvalue_min")),
                     "—" if not g else f"{g['held']} / {g['fallback']}",
                     f"{us['controller'] + us.get('estimator', 0.0) + us.get('guard', 0.0):.0f}"])
    return markdown_table(head, rows, width=width)


def _lost_at(summary: dict[str, Any], m: dict[str, Any]) -> float:
    """Time of the last sample of a run (s)."""
    return float(summary["setup"]["panda"]["sample_period"] * (m["samples"] - 1))


def _guard_text(m: dict[str, Any]) -> str:
    g = m.get("guard")
    if not g:
        return ""
    if g["first_rejected"] is None:
        return "; the inertia guard never rejected an estimate"
    return (f"; the inertia guard (μ = {g['margin']:g}) first rejected an estimate at "
            f"{g['first_rejected']:.3f} s, held the last accepted one for {g['held']} and "
            f"used the URDF parameters for {g['fallback']} samples (smallest eigenvalue of "
            f"M⁻¹M̂ of the estimates {_num(m.get('inertia_ratio_min_estimate'))}, of what "
            f"the controller used {_num(m['inertia_ratio_min'])})")


def _claims(summary: dict[str, Any]) -> list[str]:
    """Sentences computed from the metrics."""
    out = []
    met = summary["metrics"]
    cfg = summary["setup"]["panda"]
    nominal = met.get("fixed_nominal")
    for name, m in met.items():
        if m["status"] != "completed":
            out.append(f"- **{name}**: {m['status']} — {m['message']}; the smallest "
                       f"eigenvalue of M⁻¹M̂ the controller used was "
                       f"{_num(m['inertia_ratio_min'])}"
                       f"{' (M̂ indefinite)' if (m['inertia_ratio_min'] or 1) <= 0 else ''}"
                       f"{_guard_text(m)}.")
            continue
        text = (f"- **{name}**: completed; tracking RMS {m['tracking_rms_before']:.3g} rad "
                f"before and {m['tracking_rms_after']:.3g} rad after the grasp, peak "
                f"{m['peak_error_after']:.3g} rad after it")
        if nominal is not None and name != "fixed_nominal" and nominal["tracking_rms_after"]:
            ratio = m["tracking_rms_after"] / nominal["tracking_rms_after"]
            text += (f"; {ratio:.3g} times the fixed nominal controller's after-grasp RMS "
                     f"({'lower' if ratio < 1 else 'not lower'})")
        if m["payload_mass_end"] is not None:
            text += (f"; payload mass at the end {m['payload_mass_end']:.3f} kg "
                     f"({100 * m['payload_mass_error_end']:.1f} % off the true "
                     f"{cfg['payload_mass']:g} kg)")
        out.append(text + _guard_text(m) + ".")
    return out


def _grasp_rows_text(summary: dict[str, Any]) -> list[str]:
    """The check for a row mixing the two plants (one line per estimator run)."""
    rows = summary.get("grasp_rows") or {}
    head = ["controller", "max before the grasp", "max near the grasp", "rows near",
            "above the noise"]
    body = [[name, f"{g['max_before']:.2g}", f"{g['max_near_grasp']:.2g}",
             str(g["rows_near_grasp"]), str(g["near_grasp_above_noise"])]
            for name, g in rows.items() if g is not None]
    return [markdown_table(head, body)] if body else ["(no run reached the grasp)"]


def _detection_text(s: dict[str, Any]) -> str:
    """The change-detecting controllers' alarms, as a sentence (empty without them)."""
    found = {n: m for n, m in s["metrics"].items() if m.get("alarm_times") is not None}
    if not found:
        return ""
    parts = [f"{n}: " + (", ".join(f"{a:.4g} s" for a in m["alarm_times"]) or "none")
             + (f" (the grasp found {m['detection_delay_samples']} samples after it)"
                if m.get("detection_delay_samples") is not None else "")
             for n, m in found.items()]
    return (" The `ce_consistent_detect` controllers are never told of the grasp: their "
            "estimator tests its residuals for a change of the last link and releases it at "
            "an alarm (PhysicallyConsistentLS.changeable). Alarms: " + "; ".join(parts) + ".")


def report_markdown(result: PandaClosedLoopResult, width: int = 100) -> str:
    """The report: setup, the metrics table, measured claims, per-joint tables."""
    s = result.summary
    cfg = result.setup.panda
    res = s["row_residual"]
    lines = [
        "# Panda closed loop: certainty-equivalence computed torque", "",
        f"{cfg.t_end:g} s at {1 / cfg.sample_period:g} Hz on the Franka Panda (7 joints, "
        f"{s['robot']['base_parameters']} base parameters), the optimised exciting "
        f"trajectory, K_p = {cfg.kp:g}, K_d = {cfg.kd:g}, a {cfg.payload_mass:g} kg payload "
        f"grasped at {cfg.payload_time:g} s, torque noise {100 * cfg.torque_noise:g} % of "
        "each joint's RMS torque on the estimator's rows. Each certainty-equivalence "
        "controller computes the torque with the current estimate; the estimator is "
        "updated with the midpoint row of the last sample interval (central difference "
        "of the measured velocities, one sample old). Warm runs start from the estimate "
        "of the open-loop identification run before the grasp "
        f"(box-RMS parameter error {', '.join(f'{k} {v:.3g}' for k, v in s['warm_start_parameter_error_box_rms'].items())}); "  # noqa: E501
        "cold runs from the box start of `example panda`. Runs are stopped when an error "
        f"exceeds {result.setup.error_bound:g} rad. The inertia guard (every `ce_*` "
        "controller but the `_unguarded` ones): the torque uses the newest estimate only if "
        f"sym(M̂(q)) − μ M₀(q) is positive definite at the current q (μ = "
        f"{result.setup.inertia_margin:g}, M₀ the URDF's), else the last accepted estimate "
        "if it passes there, else the URDF parameters; the estimator keeps learning from "
        f"every row.{_detection_text(s)}", "",
        f"Midpoint rows on the exact open-loop run: RMS residual at most "
        f"{res['midpoint_row_rms_max']:.2g} of a joint's RMS torque (the noise is "
        f"{cfg.torque_noise:g}); {100 * res['kept_fraction']:.1f} % of the joint rows kept.",
        "", "## Metrics", "", metrics_table(s, width), "",
        "## Measured claims", "", *_claims(s), "",
        "## Does a row mix the two plants?", "",
        "Each run's midpoint rows recomputed from its log without noise, against the true "
        "parameters of their interval; the largest scaled residual over the kept joints "
        f"(units of each joint's RMS torque; the noise is {cfg.torque_noise:g}). The grasp "
        "falls on a sample, so the interval before it is the old plant's and the one "
        "after it the new one's; a row spanning the grasp would fit neither.", "",
        *_grasp_rows_text(s), "",
        "min eig M⁻¹M̂: the smallest generalised eigenvalue of the controller's inertia "
        "matrix against the true one over the run; computed torque gives the designed "
        "error dynamics only when it is 1, and a value <= 0 means the controller's M̂ "
        "is not positive definite (the feedback pushes some direction the wrong way). "
        "'used': the parameters the controller computed the torque with (after the "
        "inertia guard); 'estimate': the estimator's. Held / URDF samples: how often the "
        "guard used the last accepted estimate / the URDF parameters instead of the "
        "newest estimate; `_unguarded` controllers have no guard.", "",
        "## Tracking RMS per joint after the grasp [rad]", "",
    ]
    joints = [str(j) for j in range(1, len(s["robot"]["joints"]) + 1)]
    rows = [[name, *(["—"] * len(joints) if m["tracking_rms_after_joints"] is None else
                     [f"{v:.3g}" for v in m["tracking_rms_after_joints"]])]
            for name, m in s["metrics"].items()]
    lines += [markdown_table(["controller", *joints], rows, width=width), ""]
    return "\n".join(lines)


def write_outputs(result: PandaClosedLoopResult, out_dir: Path | str) -> dict[str, Any]:
    """Write metrics.json, report.md, tracking_error.png and payload_mass.png to
    ``out_dir``; returns the summary."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = result.summary
    write_text(out / "metrics.json", json.dumps(finite_for_json(summary), indent=2,
                                                 default=json_default) + "\n")
    save_figure(plot_tracking_error(result), out / "tracking_error.png", dpi=110)
    save_figure(plot_payload_estimate(result), out / "payload_mass.png", dpi=110)
    write_text(out / "report.md", report_markdown(result))
    return summary
