"""Cold start of each command-line entry point: ``python benchmarks/cold_start.py``.

Every run starts a new process with empty caches: ``NUMBA_CACHE_DIR``,
``HOPFIELD_ID_CACHE_DIR`` and ``XDG_CACHE_HOME`` point into a fresh temporary directory,
so Numba compiles everything the command needs and the generated model modules are
written again (the in-tree ``__pycache__`` of the package is not used). A second run on
the same caches gives the warm time. Wall times of whole processes, as a user sees them.

``--src DIR`` times another checkout's ``src`` (e.g. an export of the previous commit) on
the same machine, for before/after figures.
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

# name -> arguments of `hopfield-id` (an --out directory is appended).
COMMANDS: dict[str, list[str]] = {
    "reproduce_manipulator_quick": ["reproduce", "manipulator", "--quick"],
    "estimate_emps_hopfield": [
        "estimate", str(ROOT / "examples" / "emps_ddm.toml"),
        str(ROOT / "src" / "hopfield_id" / "data" / "DATA_EMPS.mat"), "--method", "hopfield",
        "--beta", "1", "--derivatives", "butterworth", "--cutoff", "100", "--no-progress"],
    "compare_manipulator_quick": ["compare", "manipulator", "--quick"],
    "example_emps": ["example", "emps"],
}


def _time_command(argv: list[str], src: Path, cache: Path, out: Path) -> float:
    env = dict(os.environ)
    env.update({
        "PYTHONPATH": str(src) + os.pathsep + env.get("PYTHONPATH", ""),
        "NUMBA_CACHE_DIR": str(cache / "numba"),
        "HOPFIELD_ID_CACHE_DIR": str(cache / "hopfield_id"),
        "XDG_CACHE_HOME": str(cache / "xdg"),
        "MPLBACKEND": "Agg",
    })
    cmd = [sys.executable, "-c",
           "import sys; from hopfield_id.cli import main; sys.exit(main(sys.argv[1:]))",
           *argv, "--out", str(out), "--overwrite"]
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
    return time.perf_counter() - t0


def cold_starts(names: list[str] | None = None, src: Path = ROOT / "src",
                repeats: int = 1) -> dict[str, Any]:
    """``{name: {"cold_s": best cold wall time, "warm_s": warm wall time}}``.

    Each cold repeat uses new empty caches; the best of ``repeats`` is reported (the
    least disturbed by other load on a shared machine).
    """
    out: dict[str, Any] = {}
    for name in names or list(COMMANDS):
        cold, warm = [], []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory(prefix="hopfield_cold_") as tmp:
                work = Path(tmp)
                cold.append(_time_command(COMMANDS[name], src, work / "cache", work / "out"))
                warm.append(_time_command(COMMANDS[name], src, work / "cache", work / "out"))
        out[name] = {"cold_s": min(cold), "warm_s": min(warm), "cold_runs_s": cold}
        print(f"{name}: cold {min(cold):.1f} s, warm {min(warm):.1f} s", flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--src", type=Path, default=ROOT / "src", help="package source to time")
    p.add_argument("--repeat", type=int, default=1, help="cold runs per command (best kept)")
    p.add_argument("--only", nargs="*", choices=list(COMMANDS), default=None)
    p.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = p.parse_args(argv)
    res = cold_starts(args.only, args.src.resolve(), args.repeat)
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
