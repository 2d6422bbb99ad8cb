"""``hopfield-id example``: worked examples: the EMPS benchmark (real data), the Franka
Panda (a simulated 7-joint robot with a payload) and the measured Franka Panda."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import SettingError
from ._out import add_output_arguments, output_dir

NAME = "example"
EXAMPLES = ("emps", "panda", "panda-real")
#: Where ``panda-real`` looks for the record without --data: the repository's copy.
DEFAULT_PANDA_DATA = Path("data") / "panda_gaz2019"


_EMPS = (
    "Online estimates (the recommended estimator, the Hopfield network, RLS) of M, Fv, Fc "
    "and offset of the EMPS benchmark (Janot, Gautier and Brunot, 2019) from DATA_EMPS.mat, "
    "validated on DATA_EMPS_PULSES.mat and compared with the published IDIM-LS values. "
    "Writes summary.json, report.md, estimates.csv and estimates.png, and prints the "
    "identifiability and uncertainty table (rank and conditioning of the box-scaled "
    "information, standard deviations, saturation) on standard error.")
_PANDA = (
    "The Franka Panda of example-robot-data (7 arm joints, fingers locked; needs the robots "
    "extra): every base parameter and friction online with the recommended estimator, the "
    "Hopfield network, RLS, the Kalman filter and the gradient law on an optimised exciting "
    "trajectory, a 2 kg payload grasped mid-run, noise free and at 1 % torque noise. Checks "
    "the validation torque error per joint and the payload mass recovered from the base "
    "parameters against their targets. Writes summary.json, report.md, parameter_errors.png, "
    "payload_mass.png, validation_torques.png and validation_torques_noise.png, and prints "
    "the identifiability and uncertainty table on standard error. With --closed-loop the "
    "controller uses the current online estimate instead (default output "
    "./results/panda_closed_loop).")


_PANDA_REAL = (
    "The measured Franka Panda of Gaz et al. (2019): 7 joints, 20 544 rows at about 1 kHz "
    "(the files are GPL-3.0 and not installed with the package: give their folder with "
    "--data; default ./data/panda_gaz2019 of a repository checkout; needs the robots "
    "extra). The recommended estimator, the physically consistent estimator, RLS and the "
    "Hopfield network identify online on the first 70 % of the rows; the last 30 % "
    "validate, against batch least squares, the URDF and the authors' published model. "
    "Writes summary.json, report.md, validation_errors.csv and validation_torques.png "
    "(default output ./results/panda_real). With --sigmoid-friction also the authors' "
    "sigmoid friction law, fitted per joint after the batch fit by the paper's high-order "
    "network, the EKF and batch nonlinear least squares: sigmoid_friction.csv, "
    "sigmoid_friction_phi.csv and a section of report.md.")


def _common(p: argparse.ArgumentParser, quick: str) -> None:
    add_output_arguments(p, "./results/<example>")
    p.add_argument("--quick", action="store_true", help=quick)
    p.add_argument("--no-progress", action="store_true",
                   help="no progress on standard error (default: a bar with an ETA on a "
                        "terminal, a line every 5 s otherwise)")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the sub-command, with one sub-command (and its own help) per example."""
    p = subparsers.add_parser(
        NAME,
        help="worked examples (emps: real measurements; panda: a 7-joint robot)",
        description="Worked examples. Run 'hopfield-id example EXAMPLE --help' for the "
                    "options and outputs of one.",
    )
    examples = p.add_subparsers(dest="example", metavar="EXAMPLE", required=True)
    emps = examples.add_parser("emps", help="real measurements: the EMPS benchmark",
                               description=_EMPS)
    _common(emps, "skip the evidence of summary['diagnostics'] (windowed LS, beta sweep); "
                  "the identifiability and uncertainty table is always made")
    # accepted so that the mistake gets a sentence naming the right example
    emps.add_argument("--closed-loop", action="store_true", help=argparse.SUPPRESS)
    panda = examples.add_parser("panda", help="a simulated 7-joint robot with a payload",
                                description=_PANDA)
    _common(panda, "12 s at 500 Hz with the payload at 5 s (a check, not the result), "
                   "also with --closed-loop")
    panda.add_argument("--closed-loop", action="store_true",
                       help="certainty-equivalence computed torque with the current online "
                            "estimate (the recommended estimator, RLS, the Hopfield network; "
                            "warm and cold starts; with and without the inertia guard) "
                            "against fixed nominal and fixed true parameters, the payload "
                            "grasped mid-run. Writes metrics.json, report.md, "
                            "tracking_error.png and payload_mass.png")
    real = examples.add_parser("panda-real", help="the measured Franka Panda (real data)",
                               description=_PANDA_REAL)
    add_output_arguments(real, "./results/panda_real")
    real.add_argument("--data", type=Path, default=DEFAULT_PANDA_DATA,
                      help="the folder of the record (exciting_traj_*.txt, "
                           "bounds_gM_friction.csv); default ./data/panda_gaz2019")
    real.add_argument("--sigmoid-friction", action="store_true",
                      help="also fit the authors' sigmoid friction per joint in a second "
                           "stage (the high-order Hopfield network of order 1 at the nominal "
                           "and re-expanded, on the exact error, the EKF, batch NLS) and "
                           "compare it with viscous + Coulomb + offset; about 40 s more")


def run(args: argparse.Namespace) -> int:
    """Run the example, print the comparison table, and the identifiability and
    uncertainty table on standard error."""
    if args.example == "panda-real":
        return _panda_real(args)
    if args.closed_loop and args.example != "panda":
        raise SettingError(f"--closed-loop is an option of 'example panda', not of "
                           f"'example {args.example}'")
    if args.example == "panda":
        return _panda_closed_loop(args) if args.closed_loop else _panda(args)
    from ..report import emps as emps_report
    from ..studies.emps import run_emps

    out = output_dir(args, Path("results") / args.example)
    result = run_emps(diagnostics=not args.quick, progress=not args.no_progress)
    summary = emps_report.write_outputs(result, out)
    print(emps_report.markdown_table(summary))
    print(f"{args.example}: wrote {out}/ (summary.json, report.md, estimates.csv, estimates.png)")
    finals = {k: v["final"] for k, v in summary["estimators"].items()}
    print(json.dumps(finals, indent=1))
    print(emps_report.identifiability_text(result), file=sys.stderr)
    return 0


def _panda(args: argparse.Namespace) -> int:
    from ..report import robots as robots_report
    from ..studies.robot_example import run_panda

    out = output_dir(args, Path("results") / args.example)  # checked before any work
    result = run_panda(quick=args.quick, progress=not args.no_progress)
    summary = robots_report.write_outputs(result, out)
    print(robots_report.targets_table(summary))
    print(f"{args.example}: wrote {out}/ (summary.json, report.md, parameter_errors.png, "
          "payload_mass.png, validation_torques.png, validation_torques_noise.png)")
    sys.stdout.flush()  # the table on stderr follows, also when both go to one pipe
    print(robots_report.identifiability_text(result), file=sys.stderr)
    return 0


def _panda_closed_loop(args: argparse.Namespace) -> int:
    from ..report import robot_closed_loop as loop_report
    from ..studies.robot_closed_loop import run_panda_closed_loop

    out = output_dir(args, Path("results") / "panda_closed_loop")  # checked before any work
    result = run_panda_closed_loop(quick=args.quick, progress=not args.no_progress)
    summary = loop_report.write_outputs(result, out)
    print(loop_report.metrics_table(summary))
    print(f"{args.example} --closed-loop: wrote {out}/ (metrics.json, report.md, "
          "tracking_error.png, payload_mass.png)")
    return 0


def _panda_real(args: argparse.Namespace) -> int:
    from ..report import real_robot as real_report
    from ..studies.real_robot import run_panda_real

    folder = Path(args.data)
    if not (folder / "exciting_traj_time.txt").is_file():
        raise SettingError(
            f"--data: {str(folder)!r} does not hold the Panda record (exciting_traj_time.txt "
            "and the other files of Gaz et al. 2019); give --data FOLDER, e.g. the "
            "data/panda_gaz2019 folder of a repository checkout")
    out = output_dir(args, Path("results") / "panda_real")  # checked before any work
    result = run_panda_real(folder)
    friction = None
    if args.sigmoid_friction:
        from ..studies.real_robot_friction import run_panda_sigmoid_friction

        friction = run_panda_sigmoid_friction(folder)
    real_report.write_outputs(result, out, friction)
    print(real_report.results_table(result))
    extra = ""
    if friction is not None:
        print(real_report.friction_table(friction))
        extra = ", sigmoid_friction.csv, sigmoid_friction_phi.csv"
    print(f"{args.example}: wrote {out}/ (summary.json, report.md, validation_errors.csv, "
          f"validation_torques.png{extra})")
    return 0
