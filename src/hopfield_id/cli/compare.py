"""``hopfield-id compare``: several estimators on one scenario, same data, fair settings."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import SettingError
from ..estimators.registry import ESTIMATORS
from ..report.compare import identifiability_text, write_outputs
from ..studies.comparison import (
    DEFAULT_ESTIMATORS,
    DEFAULT_SIGNAL_ESTIMATORS,
    compare,
    default_estimators,
)
from ..studies.scenarios import SCENARIOS, get_scenario, load_scenario_file
from ._out import add_output_arguments, output_dir

NAME = "compare"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the sub-command."""
    regression = [n for n, e in ESTIMATORS.items() if e.family == "regression"]
    signals = [n for n, e in ESTIMATORS.items() if e.family == "signals"]
    p = subparsers.add_parser(
        NAME,
        help="compare estimators on one scenario (figures, metrics, config)",
        description=(
            "Run several estimators on the same record of a scenario and write an overlay "
            "figure per parameter, a prediction-error figure, metrics.csv and metrics.md "
            "(RMS error per segment, settling time into a ±5 % band, overshoot, "
            "prediction-error integral, saturation fraction, µs per update), "
            "timeseries.csv and config.json (every setting). Scenarios: "
            + ", ".join(SCENARIOS) + ". Estimators fed regression samples (models affine "
            "in their parameters): " + ", ".join(regression) + "; fed the measured signals "
            "(any model, e.g. nonlip): " + ", ".join(signals) + "."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO",
                   help=f"a built-in scenario ({', '.join(SCENARIOS)}) or a scenario file "
                        "(.toml with a [scenario] table naming a model file, its inputs and "
                        "parameter schedule; see docs/sweeps.md)")
    p.add_argument("--estimators", default=None,
                   help="comma-separated estimator names (default: "
                        + ",".join(DEFAULT_ESTIMATORS) + "; on nonlip: "
                        + ",".join(DEFAULT_SIGNAL_ESTIMATORS) + ")")
    p.add_argument("--tune", action="store_true",
                   help="choose each estimator's main hyperparameter from its grid on a "
                        "separate record (seed + 1, shifted input) before evaluating")
    add_output_arguments(p, "./results/compare/<scenario>")
    p.add_argument("--quick", action="store_true",
                   help="shorter horizon and coarser sampling for a fast check")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the evaluation record")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress on standard error (default: a bar with an ETA on a "
                        "terminal, a line every 5 s otherwise)")


def _names(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if len(set(names)) != len(names):
        raise SettingError(f"--estimators lists a name twice: {text!r}")
    return names


def run(args: argparse.Namespace) -> int:
    """Run the comparison and write its outputs."""
    if args.seed < 0:  # before any work (argparse took it as an integer)
        raise SettingError(f"--seed must be an integer >= 0 (a NumPy random seed), got "
                           f"{args.seed}")
    if str(args.scenario).endswith(".toml"):
        if args.quick:
            raise SettingError("--quick applies to built-in scenarios; a scenario file sets "
                               "its own t_end and sample_period")
        scenario = load_scenario_file(args.scenario)
    else:
        scenario = get_scenario(args.scenario, quick=args.quick)
    names = (list(default_estimators(scenario)) if args.estimators is None
             else _names(args.estimators))
    out = output_dir(args, Path("results") / "compare" / scenario.name)
    result = compare(scenario, names, tune=args.tune, seed=args.seed,
                     progress=not args.no_progress)
    write_outputs(result, out, seed=args.seed, quick=args.quick)
    print(f"compare {args.scenario}: wrote {out}/ (metrics.md, metrics.csv, timeseries.csv, "
          "config.json, summary.json, figures)")
    cols = ["estimator", "final_abs_error_max", "iae_prediction", "us_per_update"]
    print(result.to_pandas()[cols].to_string(index=False, float_format="%.4g"))
    sys.stdout.flush()  # the table on stderr follows the summary, also in one pipe
    print(identifiability_text(result), file=sys.stderr)
    return 0
