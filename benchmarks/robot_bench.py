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
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE))
from _timing import best_of, machine  # noqa: E402

from hopfield_id.estimators.registry import ESTIMATORS  # noqa: E402
from hopfield_id.report.tables import json_default  # noqa: E402
from hopfield_id.simulation.robot_record import robot_record  # noqa: E402
from hopfield_id.studies.robot_example import (  # noqa: E402
    TARGETS,
    design_estimators,
    estimator_names,
)
from hopfield_id.studies.robot_scenarios import PandaSetup  # noqa: E402

SAMPLE_PERIOD = 1e-3
#: Per-sample cost of ``run`` (a 5-sample probe) above which an estimator is slow.
SLOW_S = 1e-3
SLOW_SAMPLES, SLOW_ROUNDS = 20, 3


def regression_estimators() -> tuple[str, ...]:
    """The example's estimators first (its design rules), then every other
    regression-family entry of the registry (its comparison settings)."""
    first = estimator_names()
    return first + tuple(name for name, entry in ESTIMATORS.items()
                         if entry.family == "regression" and name not in first)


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
    # The example's own record and design (hopfield_id.studies.robot_example._run): the
    # estimation run with 1 % torque noise, each joint scaled by its RMS measured torque,
    # and the settings designed from that whole record, so every setting here (the
    # Hopfield network's beta first: its sub-step count follows beta) is the example's.
    t0 = time.perf_counter()
    run = setup.run()
    noisy = run.with_noise(setup.noise(seed=1))
    scale = np.sqrt(np.mean(noisy.tau_measured**2, axis=0))
    record = robot_record(noisy, model, torque_scale=scale)
    t_record = time.perf_counter() - t0
    names = regression_estimators()
    estimators, design = design_estimators(record, setup, names=names)
    # The timed samples: the first n_samples of that record, and the states they came from.
    assert record.regression is not None
    n_samples = min(n_samples, len(record))
    A_all = np.ascontiguousarray(record.regression.A[:n_samples])
    y_all = np.ascontiguousarray(record.regression.y[:n_samples])
    rows = [(run.q[k].copy(), run.qd[k].copy(), run.qdd[k].copy()) for k in range(n_samples)]
    A_list, y_list = list(A_all), list(y_all)
    # The record leaves some rows out (weight 0: the example's stick phases); the timed
    # regressor loop applies the same row weights, so that every estimator sees the
    # samples of the record (the recommended estimator's cost depends on its active set,
    # which rows inconsistent with y would change).
    row_weight = [np.where(np.all(A == 0.0, axis=1), 0.0, 1.0)[:, None] for A in A_list]

    def regress() -> list[np.ndarray]:
        return [model.regressor(a, b, c) for a, b, c in rows]

    # Estimators slower than SLOW_S per sample (the sliding window and the filtered
    # network re-solve n-dimensional problems per sample) are timed on their first
    # SLOW_SAMPLES samples in the first SLOW_ROUNDS rounds only: at full size they alone
    # would take minutes.
    jobs: dict[tuple[str, str], tuple[Callable[[], Any], int, int]] = {
        ("regressor", ""): (regress, n_samples, repeats)}
    for name, est in estimators.items():
        est.run(A_all[:5], y_all[:5], SAMPLE_PERIOD)  # compile outside the timings
        probe = best_of(lambda est=est: est.run(A_all[:5], y_all[:5], SAMPLE_PERIOD), 1) / 5
        k, rounds = ((SLOW_SAMPLES, SLOW_ROUNDS) if probe > SLOW_S else (n_samples, repeats))
        A_k_list, y_k_list, rows_k = A_list[:k], y_list[:k], rows[:k]

        def updates(est: Any = est, A_k_list: list = A_k_list, y_k_list: list = y_k_list
                    ) -> None:
            state = est.init()
            for A_k, y_k in zip(A_k_list, y_k_list, strict=True):
                state = est.update(state, A_k, y_k, SAMPLE_PERIOD)

        def loop(est: Any = est, rows_k: list = rows_k, y_k_list: list = y_k_list,
                 w_k: list = row_weight[:k]) -> None:
            state = est.init()
            for (a, b, c), y_k, w in zip(rows_k, y_k_list, w_k, strict=True):
                A_k = model.regressor(a, b, c) * (w / scale[:, None])
                state = est.update(state, A_k, y_k, SAMPLE_PERIOD)

        jobs[(name, "update_us")] = (updates, k, rounds)
        jobs[(name, "regressor_plus_update_us")] = (loop, k, rounds)
        jobs[(name, "run_us")] = (lambda est=est, k=k: est.run(A_all[:k], y_all[:k],
                                                               SAMPLE_PERIOD), k, rounds)
    # Rounds interleave every measurement, so a burst of load from other jobs on the machine
    # hits all of them alike; each keeps its best round.
    best = {key: float("inf") for key in jobs}
    for r in range(repeats):
        for key, (fn, _, rounds) in jobs.items():
            if r < rounds:
                best[key] = min(best[key], best_of(fn, 1))
    us = {key: best[key] * 1e6 / jobs[key][1] for key in jobs}
    t_reg = us[("regressor", "")]
    kinds = ("update_us", "regressor_plus_update_us", "run_us")
    results: dict[str, dict[str, Any]] = {
        name: {kind: us[(name, kind)] for kind in kinds} for name in estimators}
    for name, r in results.items():
        for kind in kinds:
            r[kind.replace("_us", "_x_rls")] = r[kind] / results["rls"][kind]
        r["samples_timed"], r["rounds"] = jobs[(name, "run_us")][1:]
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
        "model_build_s": t_model, "record_s": t_record,
        "record": "the example's estimation run (PandaSetup().run(), 1 % torque noise, "
                  "torques scaled by their RMS), its first samples timed",
        "samples": n_samples, "rounds": repeats, "regressor_us": t_reg,
        "estimators": results,
        "beta": design["beta"], "beta_rule": design["beta_rule"],
        "settings": design["settings"],
        "target": {"estimator": bounded, "regressor_plus_update_us": got,
                   "regressor_plus_update_x_rls": results[bounded]["regressor_plus_update_x_rls"],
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
