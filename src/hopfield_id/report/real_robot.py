"""Outputs of ``hopfield-id example panda-real``: ``summary.json``, ``report.md``,
``validation_errors.csv`` and ``validation_torques.png`` (the computation is
[`hopfield_id.studies.real_robot.run_panda_real`][]); with ``--sigmoid-friction`` also
``sigmoid_friction.csv``, ``sigmoid_friction_phi.csv`` and a section of ``report.md``
([`hopfield_id.studies.real_robot_friction.run_panda_sigmoid_friction`][])."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .._safe_write import save_figure, write_text
from ..studies.real_robot import RealRobotResult
from ..studies.real_robot_friction import ROW_MEANING as FRICTION_ROW_MEANING
from ..studies.real_robot_friction import SigmoidFrictionResult
from .tables import finite_for_json, json_default
from .text_tables import markdown_table

__all__ = ["friction_markdown", "friction_table", "plot_validation_torques", "report_markdown",
           "results_table", "summary_of", "write_outputs"]

#: What each row of the table is, in words.
ROW_MEANING = {
    "recommended": "recommended estimator (box least squares, base parameters), online",
    "consistent": "physically consistent estimator (full links, J ⪰ 0), online",
    "rls": "recursive least squares, online",
    "hopfield": "the paper's Hopfield network, online",
    "batch_ls": "batch least squares, unconstrained (the floor)",
    "batch_box_ls": "batch least squares in the box",
    "urdf_nominal": "URDF link parameters, no friction",
    "published": "the authors' published model (Gaz et al. 2019), quoted",
}


def summary_of(result: RealRobotResult) -> dict[str, Any]:
    """The JSON summary: errors per joint, costs, feasibility and record facts."""
    return {
        "validation_error_percent": {k: [float(x) for x in v]
                                     for k, v in result.validation_error.items()},
        "cost_us_per_sample": dict(result.cost_us),
        "feasibility": dict(result.feasibility),
        "info": result.info,
    }


def results_table(result: RealRobotResult) -> str:
    """The validation table in Markdown: one row per estimate or reference."""
    frame = result.to_pandas()
    header = ["row", *[f"j{j}" for j in range(1, 8)], "worst / batch LS", "µs / sample"]
    rows = []
    for name, r in frame.iterrows():
        cost = r["cost_us_per_sample"]
        rows.append([str(name), *[f"{r[f'j{j}']:.2f}" for j in range(1, 8)],
                     f"{r['worst_ratio_to_batch_ls']:.2f}",
                     "" if not math.isfinite(cost) else f"{cost:.1f}"])
    return markdown_table(header, rows, width=140)


def plot_validation_torques(result: RealRobotResult,
                            rows: tuple[str, ...] = ("consistent", "batch_ls", "published")
                            ) -> Figure:
    """Measured against predicted validation torque, one panel per joint."""
    fig = Figure(figsize=(10, 14))
    FigureCanvasAgg(fig)
    axes = fig.subplots(7, 1, sharex=True)
    t = result.t_validation
    for j, ax in enumerate(axes):
        ax.plot(t, result.tau_validation[:, j], color="k", lw=0.8, label="measured")
        for name in rows:
            if name in result.predictions:
                ax.plot(t, result.predictions[name][:, j], lw=0.8, label=name)
        ax.set_ylabel(f"τ{j + 1} [N m]")
    axes[0].legend(loc="upper right", fontsize=8, ncol=4)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Measured Franka Panda, validation rows (last 30 %)")
    fig.tight_layout()
    return fig


def report_markdown(result: RealRobotResult) -> str:
    """``report.md``: the table, what each row is, and the facts behind it."""
    info, feas = result.info, result.feasibility
    lines = ["# The measured Franka Panda (Gaz et al. 2019), identified online", "",
             "Relative RMS torque error [%] per joint on the last 30 % of the rows "
             "(validation); the online estimators saw the first 70 % once, in time order.",
             "", results_table(result), "", "Rows:", ""]
    lines += [f"* `{k}`: {v}" for k, v in ROW_MEANING.items()
              if k in result.validation_error]
    lines += ["", "Facts:", "",
              f"* {info['rows']} rows ({info['identification_rows']} identify), "
              f"{info['stale_rows']} stale repeats; time steps "
              f"{1e3 * info['time_steps_s']['min']:.2f}–{1e3 * info['time_steps_s']['max']:.2f}"
              f" ms (median {1e3 * info['time_steps_s']['median']:.2f} ms)",
              f"* {info['base_parameters']} base parameters ({info['full_parameters']} full); "
              f"condition number of the scaled base regressor {info['condition_number']:.0f} "
              f"({info['condition_number_unit_columns']:.0f} with unit-norm columns)",
              f"* URDF link frames against the authors' modified-DH frames: largest "
              f"deviation {info['dh_frame_deviation']:.1e}",
              f"* batch LS's mass matrix: smallest eigenvalue "
              f"{info['batch_ls_mass_matrix_min_eigenvalue']:.4f} over the logged states "
              "(negative: not a physical robot)"]
    if feas:
        lines += [
            f"* consistent estimator: smallest pseudo-inertia eigenvalue along the whole run "
            f"{feas['pseudo_inertia_min_eigenvalue_along_run']:.2e}; smallest eigenvalue of "
            "its M(q) over every logged state "
            f"{feas['mass_matrix_min_eigenvalue_logged_states']:.4f}",
            f"* consistent estimator: {info['consistent']['solves']:.0f} solves, "
            f"{info['consistent']['iterations_per_solve']:.2f} Newton iterations per solve, "
            f"{info['consistent']['unconverged_solves']:.0f} unconverged; prior weight "
            f"{info['consistent']['prior_weight']:.3g}"]
    if info.get("batch_ls_outside_box"):
        lines.append("* batch LS outside the box in: "
                     + ", ".join(info["batch_ls_outside_box"]))
    return "\n".join(lines) + "\n"


def friction_table(friction: SigmoidFrictionResult) -> str:
    """The sigmoid-friction validation table in Markdown: one row per friction law and
    estimator."""
    frame = friction.to_pandas()
    cols = [f"j{j}" for j in friction.joints]
    header = ["row", *cols, "worst / stage 1", "µs / sample"]
    rows = []
    for name, r in frame.iterrows():
        cost = r["us_per_sample"]
        rows.append([str(name), *[f"{r[c]:.2f}" for c in cols],
                     f"{r['worst_ratio_to_stage1']:.2f}",
                     "" if not math.isfinite(cost) else f"{cost:.1f}"])
    return markdown_table(header, rows, width=140)


def friction_markdown(friction: SigmoidFrictionResult) -> str:
    """The section of ``report.md`` on the sigmoid friction (second stage)."""
    per = friction.info["per_joint"]
    memory = [v["memory_samples"] for v in per.values()]
    lines = ["## The authors' sigmoid friction (second stage)", "",
             "Stage 1 is batch LS with viscous + Coulomb + offset friction; its rigid-body "
             "part and offsets are kept and the sigmoid "
             "φ1/(1+exp(−φ2(q̇+φ3))) − φ1/(1+exp(−φ2φ3)) is fitted per joint to the "
             "residual. Relative RMS validation torque error [%]:", "",
             friction_table(friction), "", "Rows:", ""]
    lines += [f"* `{k}`: {v}" for k, v in FRICTION_ROW_MEANING.items()
              if k in friction.validation_error]
    lines += ["", f"The networks' β (misadjustment rule, × {friction.info['beta_scale']:g}) "
              f"gives a memory of {min(memory):.1f}–{max(memory):.1f} samples along the "
              "dominant direction at the nominal. Final φ are in sigmoid_friction_phi.csv."]
    return "\n".join(lines) + "\n"


def write_outputs(result: RealRobotResult, out_dir: Path | str,
                  friction: SigmoidFrictionResult | None = None) -> dict[str, Any]:
    """Write summary.json, report.md, validation_errors.csv and validation_torques.png;
    with ``friction`` also sigmoid_friction.csv, sigmoid_friction_phi.csv, its section of
    report.md and ``summary["sigmoid_friction"]``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summary_of(result)
    report = report_markdown(result)
    if friction is not None:
        summary["sigmoid_friction"] = {
            "validation_error_percent": {k: [float(x) for x in v]
                                         for k, v in friction.validation_error.items()},
            "joints": list(friction.joints),
            "phi": {k: v.tolist() for k, v in friction.phi.items()},
            "seconds": dict(friction.seconds), "info": friction.info}
        write_text(out / "sigmoid_friction.csv", friction.to_pandas().to_csv())
        write_text(out / "sigmoid_friction_phi.csv", friction.phi_frame().to_csv())
        report += "\n" + friction_markdown(friction)
    write_text(out / "summary.json", json.dumps(finite_for_json(summary), indent=2,
                                                 default=json_default) + "\n")
    write_text(out / "validation_errors.csv", result.to_pandas().to_csv())
    save_figure(plot_validation_torques(result), out / "validation_torques.png", dpi=90)
    write_text(out / "report.md", report)
    return summary
