"""``hopfield-id sweep``: grids and Monte Carlo studies, locally or on a Dask cluster."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import SettingError
from ..report.outputs import refuse_linked_default

NAME = "sweep"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the sub-command."""
    from ..studies.sweep import PRESETS

    p = subparsers.add_parser(
        NAME,
        help="run a sweep / Monte Carlo study (locally or on Dask)",
        description=(
            "Expand a SWEEP.toml design (scenario, estimators, grid and/or random design "
            "over their hyperparameters, noise level, seed, initial error) into runs and "
            "compute them in batched chunks. Writes runs.parquet (runs.csv without "
            "pyarrow), summary.json, figures and report.md to --out. Presets: "
            + ", ".join(PRESETS) + ". See docs/sweeps.md."
        ),
    )
    p.add_argument("design", nargs="?", type=Path, default=None,
                   help="the SWEEP.toml file (or use --preset)")
    p.add_argument("--preset", choices=list(PRESETS), default=None,
                   help="a packaged design instead of a file")
    p.add_argument("--scheduler", default="local",
                   help="local (default: batched compiled kernels on threads), dask (a new "
                        "local dask.distributed cluster) or tcp://host:port (an existing "
                        "scheduler)")
    p.add_argument("--resume", action="store_true",
                   help="skip runs already recorded in --out")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default ./results/sweep/<name>)")
    p.add_argument("--quick", action="store_true",
                   help="the scenario's shortened version and the design's quick_seeds")
    p.add_argument("--workers", type=int, default=None,
                   help="local: Numba threads; dask: worker processes (default 2)")
    p.add_argument("--worker-timeout", type=float, default=None,
                   help="dask: stop after this many seconds with no worker and report the "
                        "runs not computed (default 60)")


def run(args: argparse.Namespace) -> int:
    """Run the sweep and write its outputs."""
    from ..report.sweep import sweep
    from ..studies.sweep import WORKER_TIMEOUT, check_scheduler, load_design, load_preset

    if (args.design is None) == (args.preset is None):
        raise SettingError("give a SWEEP.toml file or --preset NAME (exactly one)")
    sched = args.scheduler
    check_scheduler(sched)
    if args.worker_timeout is not None and sched == "local":
        raise SettingError("--worker-timeout applies to --scheduler dask or tcp://...; "
                           "leave it out for a local sweep")
    design = (load_preset(args.preset, quick=args.quick) if args.preset is not None
              else load_design(args.design, quick=args.quick))
    out = args.out if args.out is not None else (
        Path("results") / "sweep" / (design.name + ("-quick" if args.quick else "")))
    if args.out is None:
        refuse_linked_default(out)
    result, _ = sweep(design, out, scheduler=sched, resume=args.resume,
                      workers=args.workers,
                      worker_timeout=(WORKER_TIMEOUT if args.worker_timeout is None
                                      else args.worker_timeout))
    t = result.table
    failed = int((t["status"] != "ok").sum()) if len(t) else 0
    rate = f" ({result.runs_per_second:.1f} runs/s)" if result.computed else ""
    print(f"sweep {design.name}: {result.runs} runs, {result.computed} computed now"
          f"{rate}, {failed} failed, "
          f"{len(result.missing)} missing; wrote {out}/ (runs table, summary.json, "
          "report.md, figures)")
    if failed:
        first = t.loc[t["status"] != "ok", "message"].iloc[0]
        print(f"sweep: {failed} runs failed (status and message columns of the table); the "
              f"first: {str(first).split(' | ')[0][:300]}", file=sys.stderr)
    if result.missing:
        print(f"sweep: {len(result.missing)} runs were lost; run again with --resume")
        return 1
    if len(t) and failed == len(t):
        print("sweep: no run completed", file=sys.stderr)
        return 1
    return 0
