"""Benchmark suite of issue 13: ``python benchmarks/systems/run.py [--quick]``.

Every system of :mod:`systems` is run noise free and at 30 dB SNR (:func:`measure.measure`)
through every estimator of :mod:`estimators` at its one default setting, plus RLS and KF
tuned per system on a separate record (seed 1). Scores (:mod:`scores`, all errors in % of
the box width): late error per constant segment (RMS over its last 20 %; the largest error
there is in the JSON), re-convergence time after each change (until the error of every
parameter stays below 2 % noise free, 5 % at 30 dB, to the end of the segment), largest
excursion after the first change, largest distance outside the box, microseconds per
sample of the replay. Writes ``benchmarks/results/systems.{md,csv,json}``
(``systems_quick.*`` with ``--quick``, which shortens every record four times).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent.parent / "src"))

from estimators import (  # noqa: E402
    DEFAULTS,
    KF_GRID,
    RLS_GRID,
    build_kf,
    build_rls,
    defaults,
    tuning_objective,
)
from measure import measure  # noqa: E402
from scores import scores  # noqa: E402
from systems import SYSTEMS, System, condition_number  # noqa: E402

CONDITIONS: tuple[tuple[str, float | None], ...] = (("noise-free", None), ("30 dB", 30.0))
BANDS = {"noise-free": 2.0, "30 dB": 5.0}
EVAL_SEED, TUNE_SEED = 0, 1
ORDER = ("recommended", "projected_rls", "rls", "rls_tuned", "kf", "kf_tuned",
         "filtered_hopfield", "hopfield", "gradient")


def _records(system: System, horizon: float) -> dict[tuple[str, int], tuple[Any, ...]]:
    """Measured (t, A, y, truth) for every condition and seed."""
    out = {}
    for seed in (EVAL_SEED, TUNE_SEED):
        rec = system.build(seed, horizon)
        for cond, snr in CONDITIONS:
            A, y = measure(rec, snr, seed)
            out[cond, seed] = (rec.t, A, y, rec.theta)
    return out


def _warm_up() -> None:
    """Compile (or load from Numba's cache) every estimator's replay before any timing."""
    system = SYSTEMS[0]
    rec = system.build(0, 0.05)
    A, y = measure(rec, None, 0)
    for make in defaults(system).values():
        make().run(A, y, system.sample_period)


def _timed_run(est: Any, A: np.ndarray, y: np.ndarray, h: float) -> tuple[Any, float]:
    t0 = time.perf_counter()
    run = est.run(A, y, h)
    return run, 1e6 * (time.perf_counter() - t0) / A.shape[0]


def _score(system: System, t: np.ndarray, theta: np.ndarray, truth: np.ndarray,
           cond: str, horizon: float) -> dict[str, Any]:
    changes = tuple(c * horizon / system.t_end for c in system.changes)
    return scores(t, theta, truth, system.lower, system.upper, changes, BANDS[cond])


def _tune(system: System, build, grid, data, horizon: float) -> tuple[float, list[float]]:
    t, A, y, truth = data
    width = system.upper - system.lower
    first = system.changes[0] * horizon / system.t_end if system.changes else horizon
    start = int(np.searchsorted(t, 0.8 * first))
    objective = []
    for v in grid:
        run = build(system, v).run(A, y, system.sample_period)
        objective.append(tuning_objective(run.theta, truth, width, start))
    return grid[int(np.argmin(objective))], objective


def run_system(system: System, horizon: float) -> dict[str, Any]:
    records = _records(system, horizon)
    h = system.sample_period
    out: dict[str, Any] = {
        "name": system.name, "kind": system.kind, "description": system.description,
        "covers": list(system.covers), "n": system.n, "outputs": system.n_outputs,
        "sample_period": h, "horizon": horizon,
        "changes": [c * horizon / system.t_end for c in system.changes],
        "cond_DRD": condition_number(system, records["noise-free", EVAL_SEED][1]),
        "conditions": {},
    }
    for cond, _ in CONDITIONS:
        t, A, y, truth = records[cond, EVAL_SEED]
        res: dict[str, Any] = {}
        for name, make in defaults(system).items():
            est = make()
            run, us = _timed_run(est, A, y, h)
            res[name] = {**_score(system, t, run.theta, truth, cond, horizon),
                         "us_per_sample": us, "setting": DEFAULTS[name]}
            if name == "recommended":
                res[name]["restarts"] = est.restarts(run.final_state)
        for name, build, grid, unit in (("rls_tuned", build_rls, RLS_GRID, "forgetting"),
                                        ("kf_tuned", build_kf, KF_GRID, "process_noise")):
            best, objective = _tune(system, build, grid, records[cond, TUNE_SEED], horizon)
            run, us = _timed_run(build(system, best, name), A, y, h)
            res[name] = {**_score(system, t, run.theta, truth, cond, horizon),
                         "us_per_sample": us, "setting": f"{unit} = {best:g} (tuned)",
                         "tuned_value": best, "tuning_grid": list(grid),
                         "tuning_objective": objective}
        out["conditions"][cond] = res
        print(f"  {system.name:16s} {cond:10s} done", flush=True)
    out["targets"] = _targets(out)
    return out


def _ratio(a: float, b: float) -> float:
    """a/b for times or errors; NaN (never) counts as infinite, NaN/NaN is NaN (n/a)."""
    if math.isnan(a) and math.isnan(b):
        return math.nan
    if math.isnan(a):
        return math.inf
    if math.isnan(b):
        return 0.0
    return a / b if b > 0 else (0.0 if a == 0 else math.inf)


def _targets(result: dict[str, Any]) -> dict[str, Any]:
    """The issue's targets for the recommended estimator on one system."""
    free = result["conditions"]["noise-free"]["recommended"]
    noisy = result["conditions"]["30 dB"]
    rec, ref = noisy["recommended"], noisy["rls_tuned"]
    late_ratio = [_ratio(a, b) for a, b in zip(rec["late_rms"], ref["late_rms"], strict=True)]
    recon = {}
    for cond in ("noise-free", "30 dB"):
        r = result["conditions"][cond]
        recon[cond] = [_ratio(a, b) for a, b in zip(r["recommended"]["reconvergence"],
                                                     r["rls_tuned"]["reconvergence"],
                                                     strict=True)]
    return {
        "noise_free_late_max": max(free["late_max"]),
        "noise_free_within_2pct": max(free["late_max"]) <= 2.0,
        "late_30dB_ratio_to_tuned_rls": late_ratio,
        "late_30dB_within_2x": all(v <= 2.0 or math.isnan(v) for v in late_ratio),
        "reconvergence_ratio_to_tuned_rls": recon,
        "reconvergence_within_2x": all(v <= 2.0 or math.isnan(v)
                                       for vs in recon.values() for v in vs),
    }


def _fmt_list(values: list[float], digits: int = 2) -> str:
    return " / ".join("—" if math.isnan(v) else (f"{v:.{digits}f}" if abs(v) < 1e4
                                                   else f"{v:.1e}") for v in values)


def _fmt(v: float, digits: int = 1) -> str:
    if math.isinf(v) or math.isnan(v):
        return "∞" if math.isinf(v) else "—"
    return f"{v:.{digits}f}" if abs(v) < 1e4 else f"{v:.1e}"


def markdown(results: list[dict[str, Any]], meta: dict[str, Any]) -> str:
    lines = ["# Benchmark suite of systems (issue 13)", "",
             f"`{meta['command']}` on {meta['machine']}, {meta['date']}; "
             f"{meta['seconds']:.0f} s. Errors in % of the box width; late error = RMS over "
             "the last 20 % of each constant segment; re-convergence band 2 % noise free, "
             "5 % at 30 dB (— never); excursion = largest error after the first change; "
             "outside = largest distance outside the box.", "",
             "## Systems", "",
             "| system | kind | n | outputs | cond(DRD) | changes [s] | covers |",
             "|---|---|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r['name']} | {r['kind']} | {r['n']} | {r['outputs']} | "
                     f"{r['cond_DRD']:.3g} | {_fmt_list(r['changes'], 1)} | "
                     f"{', '.join(r['covers'])} |")
    lines += ["", "## Targets of the recommended estimator", "",
              "| system | noise-free late max [%] (≤ 2) | 30 dB late / tuned RLS (≤ 2) | "
              "re-convergence / tuned RLS, noise-free; 30 dB (≤ 2) |", "|---|---|---|---|"]
    lines.insert(lines.index("## Targets of the recommended estimator") + 1,
                 "\nRatios per segment (late error) and per change (re-convergence); "
                 "— where neither re-converges.")
    for r in results:
        tg = r["targets"]
        ok = lambda b: "✓" if b else "✗"  # noqa: E731
        rc = tg["reconvergence_ratio_to_tuned_rls"]
        lines.append(
            f"| {r['name']} | {tg['noise_free_late_max']:.3f} {ok(tg['noise_free_within_2pct'])}"
            f" | {_fmt_list(tg['late_30dB_ratio_to_tuned_rls'])} "
            f"{ok(tg['late_30dB_within_2x'])} | {_fmt_list(rc['noise-free'])}; "
            f"{_fmt_list(rc['30 dB'])} {ok(tg['reconvergence_within_2x'])} |")
    for cond, _ in CONDITIONS:
        lines += ["", f"## {cond}", "",
                  "| system | estimator | late error per segment [%] | re-convergence [s] | "
                  "excursion [%] | outside [%] | µs/sample |", "|---|---|---|---|---|---|---|"]
        for r in results:
            res = r["conditions"][cond]
            for name in ORDER:
                e = res[name]
                label = name + (f" ({e['setting'].split(' (')[0]})" if "tuned" in name else "")
                if name == "recommended":
                    label += f" [{e['restarts']} restarts]"
                lines.append(f"| {r['name']} | {label} | {_fmt_list(e['late_rms'])} | "
                             f"{_fmt_list(e['reconvergence'])} | {_fmt(e['excursion'])} | "
                             f"{_fmt(e['outside'])} | {_fmt(e['us_per_sample'], 2)} |")
    lines += ["", "## Default settings", ""]
    lines += [f"- `{k}`: {v}" for k, v in DEFAULTS.items()]
    lines += ["- `rls_tuned`, `kf_tuned`: forgetting factor in "
              f"{list(RLS_GRID)}, process noise in 1e-12 … 1 (×10), chosen on seed 1 by "
              "the mean RMS error from the last 20 % of the first segment on; other settings as "
              "`rls`, `kf`.", ""]
    return "\n".join(lines)


def write_csv(results: list[dict[str, Any]], path: Path) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["system", "condition", "estimator", "setting", "segment", "late_rms",
                    "late_max", "reconvergence_s", "excursion", "outside", "us_per_sample"])
        for r in results:
            for cond, res in r["conditions"].items():
                for name in ORDER:
                    e = res[name]
                    for k, (lr, lm) in enumerate(zip(e["late_rms"], e["late_max"],
                                                     strict=True)):
                        rc = e["reconvergence"][k - 1] if k > 0 else ""
                        w.writerow([r["name"], cond, name, e["setting"], k, lr, lm, rc,
                                    e["excursion"], e["outside"], e["us_per_sample"]])


def _json_safe(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return _json_safe(x.item())
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="records four times shorter")
    ap.add_argument("--systems", default="", help="comma-separated subset of system names")
    ap.add_argument("--out", default=str(HERE.parent / "results"), help="output directory")
    args = ap.parse_args(argv)
    chosen = [s for s in SYSTEMS if not args.systems or s.name in args.systems.split(",")]
    if not chosen:
        ap.error(f"no system named in {args.systems!r}; known: "
                 f"{', '.join(s.name for s in SYSTEMS)}")
    _warm_up()
    t0 = time.perf_counter()
    results = []
    for system in chosen:
        horizon = system.t_end / 4 if args.quick else system.t_end
        results.append(run_system(system, horizon))
    meta = {"command": "python benchmarks/systems/run.py" + (" --quick" if args.quick else "")
            + (f" --systems {args.systems}" if args.systems else ""),
            "machine": f"{platform.processor() or platform.machine()}, "
                       f"{os.cpu_count()} cores, Python {platform.python_version()}",
            "date": time.strftime("%Y-%m-%d"), "seconds": time.perf_counter() - t0}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = "systems_quick" if args.quick else "systems"
    if args.systems:
        stem += "_subset"
    (out / f"{stem}.md").write_text(markdown(results, meta))
    write_csv(results, out / f"{stem}.csv")
    (out / f"{stem}.json").write_text(json.dumps(_json_safe({"meta": meta,
                                                             "systems": results}), indent=1))
    print(f"wrote {out / stem}.{{md,csv,json}} in {meta['seconds']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
