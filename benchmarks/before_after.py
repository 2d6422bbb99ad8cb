"""B1, B2 and the Panda per-sample cost of two commits, in one run: ``python before_after.py REV``.

Both commits are checked out into temporary git worktrees (``REV`` and ``HEAD`` by default,
or ``--after REV2``) and each runs its own benchmark scripts (``run.py --only B1 B2`` and
``robot_bench.py``) in its own interpreter, so each measures the code as it was. The runs
alternate in the order before, after, after, before (``--rounds 2``; ABBA for every further
pair), so that a slow change of the machine's load affects both sides alike; each figure
keeps its best run. Besides the absolute costs, every run reports its in-process ratios (B1
against the C loop, the Panda estimators against RLS), which another job's load disturbs
least. Prints a Markdown table and writes ``results/before_after.json`` (``--json PATH``).

Each worktree compiles its Numba kernels into its own cache folder on its first run, so the
first round of each side includes compilation outside the timed regions only.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: (label, section, path into the section's JSON, lower is better)
FIGURES: tuple[tuple[str, str, tuple[str, ...], bool], ...] = (
    ("B1 Hopfield run, steps/s", "B1", ("steps_per_s",), False),
    ("B1 ours / C time", "B1", ("ratio_vs_c",), True),
    ("B2 Hopfield update, us/sample", "B2", ("hopfield_us",), True),
    ("B2 RLS update, us/sample", "B2", ("rls_us",), True),
    ("B2 gradient update, us/sample", "B2", ("gradient_us",), True),
    ("B2 Hopfield Stream, us/sample", "B2", ("hopfield_stream_us",), True),
    ("B2 OnlineEstimator.update, us/sample", "B2", ("online_update_us",), True),
    ("Panda regressor, us/sample", "robot", ("regressor_us",), True),
    ("Panda recommended regressor+update, us", "robot",
     ("estimators", "recommended", "regressor_plus_update_us"), True),
    ("Panda recommended update / RLS", "robot",
     ("estimators", "recommended", "update_x_rls"), True),
    ("Panda Hopfield regressor+update, us", "robot",
     ("estimators", "hopfield", "regressor_plus_update_us"), True),
    ("Panda Hopfield update / RLS", "robot", ("estimators", "hopfield", "update_x_rls"), True),
    ("Panda RLS regressor+update, us", "robot",
     ("estimators", "rls", "regressor_plus_update_us"), True),
)


def _git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], check=True, capture_output=True,
                          text=True).stdout.strip()


def _one_side(tree: Path, out: Path) -> dict[str, Any]:
    """Run one tree's B1/B2 and Panda benchmarks; return their JSON sections."""
    env = {**os.environ, "PYTHONPATH": str(tree / "src")}
    bench = tree / "benchmarks"
    subprocess.run([sys.executable, str(bench / "run.py"), "--only", "B1", "B2"], cwd=bench,
                   env=env, check=True, stdout=subprocess.DEVNULL)
    runs = json.loads((bench / "results" / "latest_partial.json").read_text())
    subprocess.run([sys.executable, str(bench / "robot_bench.py"), "--json", str(out)],
                   cwd=bench, env=env, check=True, stdout=subprocess.DEVNULL)
    runs["robot"] = json.loads(out.read_text())
    return runs


def _pick(run: dict[str, Any], section: str, path: tuple[str, ...]) -> float | None:
    value: Any = run.get(section)
    for key in path:
        if not isinstance(value, dict) or key not in value:
            return None
        value = value[key]
    return None if value is None else float(value)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("before", help="the earlier commit (any git revision)")
    p.add_argument("--after", default="HEAD", help="the later commit (default HEAD)")
    p.add_argument("--rounds", type=int, default=2,
                   help="runs per side, in ABBA order (default 2)")
    p.add_argument("--json", type=Path, default=HERE / "results" / "before_after.json")
    args = p.parse_args(argv)
    if args.rounds < 1:
        p.error("--rounds must be at least 1")
    revs = {"before": _git("rev-parse", args.before), "after": _git("rev-parse", args.after)}
    order = [("before", "after"), ("after", "before")]
    sequence = [side for r in range(args.rounds) for side in order[r % 2]]
    runs: dict[str, list[dict[str, Any]]] = {"before": [], "after": []}
    with tempfile.TemporaryDirectory(prefix="hopfield_before_after_") as tmp:
        trees = {side: Path(tmp) / side for side in revs}
        for side, tree in trees.items():
            _git("worktree", "add", "--detach", str(tree), revs[side])
        try:
            for i, side in enumerate(sequence):
                t0 = time.perf_counter()
                runs[side].append(_one_side(trees[side], Path(tmp) / f"robot_{i}.json"))
                print(f"{side} ({revs[side][:7]}) run {len(runs[side])} in "
                      f"{time.perf_counter() - t0:.0f} s, load {os.getloadavg()[0]:.1f}",
                      flush=True)
        finally:
            for tree in trees.values():
                _git("worktree", "remove", "--force", str(tree))
    table: list[dict[str, Any]] = []
    for label, section, path, lower in FIGURES:
        best = {}
        for side in revs:
            vals = [v for v in (_pick(r, section, path) for r in runs[side]) if v is not None]
            best[side] = (min(vals) if lower else max(vals)) if vals else None
        b, a = best["before"], best["after"]
        table.append({"figure": label, "before": b, "after": a,
                      "after_over_before": a / b if a is not None and b else None})
    print(f"\n| figure | before ({revs['before'][:7]}) | after ({revs['after'][:7]}) "
          f"| after / before |\n|---|---|---|---|")

    def f(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.3g}"

    for row in table:
        print(f"| {row['figure']} | {f(row['before'])} | {f(row['after'])} "
              f"| {f(row['after_over_before'])} |")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"revisions": revs, "sequence": sequence, "table": table,
                                     "runs": runs}, indent=2, default=str) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
