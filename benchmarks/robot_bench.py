"""Per-sample cost of robot estimation on the Panda (issue 14): ``python robot_bench.py``.

The Franka Panda of ``hopfield-id example panda`` (7 arm joints, fingers locked, payload
slot, three friction terms per joint) gives n = 64 base parameters and m = 7 torques per
sample. On the states of the example's optimised exciting trajectory sampled at 1 kHz, with
the example's estimators and settings (``hopfield_id.studies.robot_example``: the
``recommended`` bounded estimator of issue 13 when the registry has it, the Hopfield network,
RLS, the Kalman filter, the gradient law), this measures in one process:

* the base regressor ``model.regressor(q, qd, qdd)``;
* one ``update()`` of each estimator on the same samples;
* regressor plus update, the per-sample cost inside a control loop (the issue's target:
  at most 50 µs for the bounded estimator);
* the compiled ``run()`` replay per sample, for comparison.

Every estimator cost is also given as a ratio to RLS's, measured on the same samples in the
same process: the measurements are interleaved in rounds and each keeps its best round, so
load from other jobs on a shared machine disturbs them alike and the ratios are the stable
part. Writes ``benchmarks/results/robot.json`` (``--quick``: a smoke run with fewer samples
and the quick trajectory, ``robot_quick.json``); ``--json PATH`` writes elsewhere.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

from hopfield_id.data.record import Record  # noqa: E402
from hopfield_id.model import RegressionSamples  # noqa: E402
from hopfield_id.report.tables import json_default  # noqa: E402
from hopfield_id.studies.robot_example import (  # noqa: E402
    TARGETS,
    design_estimators,
    estimator_names,
)
from hopfield_id.studies.robot_scenarios import PandaSetup  # noqa: E402

SAMPLE_PERIOD = 1e-3


def best_of(fn: Callable[[], Any], repeats: int) -> float:
    """Smallest wall time of ``repeats`` calls (the least disturbed by other load)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def machine() -> str:
    """CPU, cores, OS and Python, for the JSON."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, NumPy {np.__version__}")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, a smoke run")
    parser.add_argument("--json", type=Path,
                        help="write the results here (default benchmarks/results/robot.json, "
                             "robot_quick.json with --quick)")
    args = parser.parse_args(argv)
    n_samples, repeats = (300, 2) if args.quick else (1000, 25)
    setup = PandaSetup().quick() if args.quick else PandaSetup()
    setup = dataclasses.replace(setup, sample_period=SAMPLE_PERIOD)

    t0 = time.perf_counter()
    model = setup.model()  # the first build also pays for first-use imports
    t_model = time.perf_counter() - t0
    ex = setup.excitation()
    t = np.arange(n_samples) * SAMPLE_PERIOD
    q, qd, qdd = ex.trajectory.evaluate(t)
    rows = [(q[k].copy(), qd[k].copy(), qdd[k].copy()) for k in range(n_samples)]
    theta_b = model.theta_nominal

    def regress() -> list[np.ndarray]:
        return [model.regressor(a, b, c) for a, b, c in rows]

    A_all = np.array(regress())
    y_all = A_all @ theta_b
    # The example's scaled equations (each joint divided by its RMS torque) and settings.
    scale = np.sqrt(np.mean(y_all**2, axis=0))
    A_all, y_all = A_all / scale[None, :, None], y_all / scale
    A_list, y_list = list(A_all), list(y_all)
    record = Record(model=model, t=t, signals=np.zeros((n_samples, len(model.signals))),
                    sample_period=SAMPLE_PERIOD,
                    regression=RegressionSamples(A=A_all, y=y_all))
    names = estimator_names()
    estimators, design = design_estimators(record, setup, names=names)
    per = 1e6 / n_samples

    jobs: dict[tuple[str, str], Callable[[], Any]] = {("regressor", ""): regress}
    for name, est in estimators.items():
        def updates(est: Any = est) -> None:
            state = est.init()
            for A_k, y_k in zip(A_list, y_list, strict=True):
                state = est.update(state, A_k, y_k, SAMPLE_PERIOD)

        def loop(est: Any = est) -> None:
            state = est.init()
            for (a, b, c), y_k in zip(rows, y_list, strict=True):
                A_k = model.regressor(a, b, c) / scale[:, None]
                state = est.update(state, A_k, y_k, SAMPLE_PERIOD)

        est.run(A_all[:5], y_all[:5], SAMPLE_PERIOD)  # compile outside the timings
        jobs[(name, "update_us")] = updates
        jobs[(name, "regressor_plus_update_us")] = loop
        jobs[(name, "run_us")] = lambda est=est: est.run(A_all, y_all, SAMPLE_PERIOD)
    # Rounds interleave every measurement, so a burst of load from other jobs on the machine
    # hits all of them alike; each keeps its best round.
    best = {key: float("inf") for key in jobs}
    for _ in range(repeats):
        for key, fn in jobs.items():
            best[key] = min(best[key], best_of(fn, 1))
    t_reg = best[("regressor", "")] * per
    kinds = ("update_us", "regressor_plus_update_us", "run_us")
    results: dict[str, dict[str, float]] = {
        name: {kind: best[(name, kind)] * per for kind in kinds} for name in estimators}
    for r in results.values():
        for kind in kinds:
            r[kind.replace("_us", "_x_rls")] = r[kind] / results["rls"][kind]
    bounded = "recommended" if "recommended" in results else "hopfield"
    target = TARGETS["us_per_sample"]
    got = results[bounded]["regressor_plus_update_us"]
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    out = {
        "machine": machine(),
        "load_average_1min": load,
        "robot": "panda (7 arm joints, fingers locked, payload slot, viscous+Coulomb+offset)",
        "n_full": model.n_full, "n_base": model.n_parameters, "m": model.n_joints,
        "rank_gap": model.rank_gap,
        "condition_number_random_states": model.condition_number,
        "trajectory": {"harmonics": setup.harmonics, "period_s": setup.period,
                       "iterations": setup.excitation_iterations,
                       "condition_number": ex.condition_number,
                       "condition_number_dense": ex.condition_number_dense,
                       "condition_number_initial": ex.condition_number_initial,
                       "limit_use": ex.limit_use, "seconds": ex.seconds, "stopped": ex.stopped},
        "model_build_s": t_model,
        "samples": n_samples, "rounds": repeats, "regressor_us": t_reg,
        "estimators": results,
        "settings": design["settings"],
        "target": {"estimator": bounded, "regressor_plus_update_us": got,
                   "limit_us": target, "met": bool(got <= target)},
    }
    print(f"Panda: {model.n_full} full parameters -> {model.n_parameters} base "
          f"(m = {model.n_joints}), rank gap {model.rank_gap:.1e}, model built in "
          f"{t_model:.2f} s; load average {load:.2f}")
    print(f"cond(W_b): {model.condition_number:.1f} at random states; optimised trajectory "
          f"{ex.condition_number:.1f} (dense grid {ex.condition_number_dense:.1f}, start "
          f"{ex.condition_number_initial:.0f}) in {ex.seconds:.1f} s ({ex.stopped})")
    print(f"regressor(q, qd, qdd): {t_reg:.1f} us per sample ({n_samples} samples, best of "
          f"{repeats} interleaved rounds)\n")
    head = (f"{'estimator':<12} {'update us':>10} {'x RLS':>7} {'regr+upd us':>12} "
            f"{'x RLS':>7} {'run() us':>9} {'x RLS':>7}")
    print(head)
    print("-" * len(head))
    for name, r in results.items():
        print(f"{name:<12} {r['update_us']:>10.2f} {r['update_x_rls']:>7.2f} "
              f"{r['regressor_plus_update_us']:>12.2f} {r['regressor_plus_update_x_rls']:>7.2f} "
              f"{r['run_us']:>9.2f} {r['run_x_rls']:>7.2f}")
    print(f"\ntarget: regressor + update of {bounded} {got:.1f} us <= {target:g} us: "
          f"{'met' if got <= target else 'missed'}")
    path = args.json if args.json is not None else (
        HERE / "results" / ("robot_quick.json" if args.quick else "robot.json"))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2, default=json_default) + "\n")
    print(f"wrote {path}")
    return out


if __name__ == "__main__":
    main()
