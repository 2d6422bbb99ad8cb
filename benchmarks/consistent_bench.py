"""Per-sample cost of the physically consistent estimator on the measured Panda:
``python consistent_bench.py [--quick] [--data FOLDER]``.

On the identification rows (the first 70 %; ``--quick``: the first 600) of the real record
of ``hopfield-id example panda-real`` (the repository's ``data/panda_gaz2019`` by default;
the files are GPL-3.0 and are read, not shipped), with the example's equations (each joint
divided by its RMS torque, the record's own time steps) and settings, this times in one
process, in interleaved rounds (each keeping its best; the ratios are the figures to
quote):

* the recommended estimator and RLS on the base regressor (n = 64: 43 inertial base
  parameters and 21 friction terms, m = 7);
* ``PhysicallyConsistentLS`` on the full regressor (n = 91: 70 link parameters and 21
  friction terms), solved every 10 samples (the example's rate) and at every sample;
* a B7-style row: the consistent estimator on the first L links' 10 L parameters of the
  full regressor (friction left out) with the torques of feasible links plus 1 % noise,
  L = 1 ... 7, so n = 10 ... 70 at m = 7, solved every 10 samples, and the exponent of its
  cost in n (a least-squares slope of log cost on log n over n >= 30).

Writes ``benchmarks/results/consistent.json`` (``--quick``: fewer samples and rounds,
``consistent_quick.json``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE))
from _timing import best_interleaved, machine  # noqa: E402

from hopfield_id.data.joint_logs import JointLog, read_joint_text_log  # noqa: E402
from hopfield_id.estimators import RecursiveLeastSquares, recommended_estimator  # noqa: E402
from hopfield_id.estimators.consistent import PhysicallyConsistentLS  # noqa: E402
from hopfield_id.studies.real_robot import (  # noqa: E402
    CUTOFF_HZ,
    JOINTS,
    PRIOR_FRACTION,
    RLS_SIGMA,
    SOLVE_EVERY,
    _identification_split,
    panda_arm_model,
    read_author_bounds,
)

DATA = HERE.parent / "data" / "panda_gaz2019"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer samples and rounds")
    parser.add_argument("--data", type=Path, default=DATA, help="the record's folder")
    args = parser.parse_args(argv)
    n_samples, rounds = (600, 2) if args.quick else (10**9, 3)  # full: every identification row

    raw = read_joint_text_log(args.data)
    log = JointLog(raw.time, raw.q, raw.dq, raw.tau, JOINTS, raw.source)
    model = panda_arm_model(read_author_bounds(args.data))
    ddq = log.accelerations(cutoff=CUTOFF_HZ)
    n_id, scale, dt_all = _identification_split(log)
    k = min(n_samples, n_id)
    Yf = model.regressors(log.q[:k], log.dq[:k], ddq[:k], full=True)
    Yb = model.regressors(log.q[:k], log.dq[:k], ddq[:k])
    Ab = np.ascontiguousarray(Yb / scale[None, :, None])
    y = np.ascontiguousarray(log.tau[:k] / scale[None, :])
    dt = np.ascontiguousarray(dt_all[:k])
    ts = float(np.median(dt))
    box = model.box
    d = np.asarray(box.half_width)
    lo, hi = np.asarray(box.lower), np.asarray(box.upper)
    theta_start = np.clip(np.asarray(model.theta_nominal, dtype=float),
                          lo + 0.01 * (hi - lo), hi - 0.01 * (hi - lo))
    weight = PRIOR_FRACTION * float(np.mean(np.sum(y**2, axis=1)))

    recommended = recommended_estimator(model, sample_period=ts)
    rls = RecursiveLeastSquares(forgetting_factor=1.0, initial_covariance=d**2 / RLS_SIGMA**2,
                                covariance_bound=None, theta0=theta_start, label="rls")
    consistent = PhysicallyConsistentLS.for_robot(model, prior_weight=weight,
                                                  solve_every=SOLVE_EVERY)
    every = PhysicallyConsistentLS.for_robot(model, prior_weight=weight, solve_every=1)
    n_full = consistent.n
    Af = np.ascontiguousarray(Yf[:, :, :n_full] / scale[None, :, None])

    # The B7-style row: the first L links alone, their prior and bodies as for_robot sets
    # them (link parameters unbounded: their feasible set is the pseudo-inertia cone). The
    # measured torques are not those of L links without friction, and a Newton solve's
    # iterations grow with the misfit, so each size gets the torques of feasible links
    # (the prior's links scaled by 0.8-1.2 each, hence realisable) with 1 % noise: the cost
    # of a right model, the same at every size.
    rng = np.random.default_rng(0)
    links = {}
    for L in range(1, len(JOINTS) + 1):
        cols = slice(0, 10 * L)
        A_L = np.ascontiguousarray(Af[:, :, cols])
        truth = np.asarray(consistent.prior)[cols] * np.repeat(rng.uniform(0.8, 1.2, L), 10)
        clean = A_L @ truth
        y_L = np.ascontiguousarray(
            clean + 0.01 * np.sqrt(np.mean(clean**2)) * rng.standard_normal(clean.shape))
        links[10 * L] = (
            PhysicallyConsistentLS(bodies=np.arange(10 * L).reshape(L, 10),
                                   prior=np.asarray(consistent.prior)[cols],
                                   prior_weight=weight, solve_every=SOLVE_EVERY),
            A_L, y_L)

    jobs: dict[str, Any] = {
        "recommended_base_n64": lambda: recommended.run(Ab, y, dt),
        "rls_base_n64": lambda: rls.run(Ab, y, dt),
        f"consistent_full_n{n_full}_solve_every_{SOLVE_EVERY}":
            lambda: consistent.run(Af, y, dt),
        f"consistent_full_n{n_full}_solve_every_1": lambda: every.run(Af, y, dt),
    }
    for n, (est, A, y_n) in links.items():
        jobs[f"consistent_links_n{n}"] = lambda est=est, A=A, y_n=y_n: est.run(A, y_n, dt)
    for fn in jobs.values():
        fn()  # compile and warm outside the timings
    best = best_interleaved(jobs, rounds)
    us = {name: 1e6 * t / k for name, t in best.items()}
    ns = np.array(sorted(links))
    costs = np.array([us[f"consistent_links_n{n}"] for n in ns])
    big = ns >= 30
    exponent = float(np.polyfit(np.log(ns[big]), np.log(costs[big]), 1)[0])
    res: dict[str, Any] = {
        "machine": machine(), "samples": k, "rounds": rounds,
        "us_per_sample": us,
        "over_recommended": {name: v / us["recommended_base_n64"] for name, v in us.items()},
        "over_rls": {name: v / us["rls_base_n64"] for name, v in us.items()},
        "links_sweep": {"n": ns.tolist(), "us_per_sample": costs.tolist(),
                        "exponent_n_ge_30": exponent},
    }
    for name in jobs:
        print(f"{name:42s} {us[name]:9.1f} µs   {res['over_recommended'][name]:6.2f}× "
              f"recommended   {res['over_rls'][name]:6.2f}× RLS")
    print(f"consistent, first L links (n = 10 L, m = 7): exponent {exponent:.2f} over n >= 30")
    out = HERE / "results" / ("consistent_quick.json" if args.quick else "consistent.json")
    out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {out}")
    return res


if __name__ == "__main__":
    main()
