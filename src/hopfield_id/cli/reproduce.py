"""``hopfield-id reproduce``: the paper's experiments."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..paper import EXPERIMENTS, EXPLICIT_ONLY, OPTIONS, reproduce, reproduce_all
from ._out import add_output_arguments, output_dir

NAME = "reproduce"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the sub-command."""
    p = subparsers.add_parser(
        NAME,
        help="reproduce the paper's experiments (figures, metrics, claims maps, report)",
        description=(
            "Reproduce the simulations of Atencia, Joya & Sandoval, 'Gray box identification "
            "with Hopfield neural networks'. 'manipulator' is Section 5.1 (Figures 2-3), "
            "'nonlip' Section 5.2 (Figures 4-6); 'all' (the default) runs both and writes "
            "summary.md. Each writes figures, config.json, timeseries.csv, metrics.json "
            "(with the claims), claims_map.csv/.png (the claims over a grid of the settings "
            "the paper does not give) and report.md. The default is the paper's own network; "
            "see docs/manipulator.md and docs/high-order.md. 'adaptive' (the estimator "
            "inside an adaptive control loop, docs/adaptive.md) runs only when named."
        ),
    )
    p.add_argument("experiment", nargs="?", default="all", choices=[*EXPERIMENTS, "all"],
                   help="which experiment (default: all)")
    add_output_arguments(p, "./results/<experiment>; with 'all', ./results with one "
                            "sub-directory per experiment and summary.md")
    p.add_argument("--quick", action="store_true",
                   help="shorter horizon, coarser sampling and a coarse map")
    p.add_argument("--study", action="store_true",
                   help="also run the experiment's study of open questions (nonlip only)")
    p.add_argument("--variant", default=None,
                   help="starting settings: paper (default, the paper's network) or "
                        "wide-box (a wider box, not centred on the nominal values)")
    p.add_argument("--beta", type=float, default=None,
                   help="slope beta of the network (default: the variant's)")
    p.add_argument("--input-amplitude", type=float, default=None,
                   help="manipulator: torque amplitude per sine component [N m] (default 4)")
    p.add_argument("--theta2-change", type=float, default=None,
                   help="nonlip: the theta2 jump at 20 s in box half widths (paper "
                        "variant default 0.5)")
    p.add_argument("--order", default=None,
                   help="nonlip: Taylor order of the paper's network, an integer >= 1 or "
                        "'exact' (default 2)")
    p.add_argument("--scheduler", default="local",
                   help="where the claims maps run: local (default), dask (a local "
                        "dask.distributed cluster) or tcp://host:port")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress on standard error (default: the stages with an ETA on "
                        "a terminal, a line every 5 s in a log)")
    p.add_argument("--workers", type=int, default=None,
                   help="local: Numba threads; dask: worker processes")


def run(args: argparse.Namespace) -> int:
    """Run the chosen experiments; print where results went."""
    options = {k: getattr(args, k) for k in sorted({o for v in OPTIONS.values() for o in v})
               if getattr(args, k) is not None}
    common = {"quick": args.quick, "scheduler": args.scheduler, "workers": args.workers,
              "progress": not args.no_progress}
    if args.experiment == "all":
        out = output_dir(args, Path("results"),
                         owned=(*(n for n in EXPERIMENTS if n not in EXPLICIT_ONLY),
                                "summary.md"))
        results = reproduce_all(out, study=args.study, options=options, **common)
        for name in results:
            print(f"{name}: wrote {out / name}/ (report.md, metrics.json, config.json, "
                  "claims_map.csv, figures)")
        print(f"wrote {out / 'summary.md'}")
        for name, metrics in results.items():
            print(f"{name} claims: {json.dumps(metrics.get('claims', {}))}")
        return 0
    name = args.experiment
    out = output_dir(args, Path("results") / name)
    metrics = reproduce(name, out, study=args.study, **common, **options)
    if "claims" in metrics:
        print(f"{name}: wrote {out}/ (report.md, metrics.json, config.json, "
              "claims_map.csv, figures)")
        print(f"claims: {json.dumps(metrics['claims'])}")
    else:
        print(f"{name}: wrote {out}/ (report.md, metrics.json, config.json, figures)")
        summary = {k: {kk: vv for kk, vv in v.items() if not isinstance(vv, list)}
                   for k, v in metrics.get("estimators", metrics.get("cases", {})).items()
                   if isinstance(v, dict)}
        print(json.dumps(summary, indent=1)[:2000])
    return 0
