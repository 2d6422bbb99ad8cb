"""The measurements behind the design of the recommended estimator (issue 13).

``python benchmarks/systems/design.py`` prints three tables that
``docs/choosing-an-estimator.md`` quotes:

1. The network route: :class:`FilteredHopfield` on the same normalised, box-scaled data
   and the same memory as the recommended estimator's fixed-memory variant, for a sweep of
   beta, noise free, on the two ill-conditioned systems (late error, re-convergence, cost).
2. Fixed memory against the change test: the recommended estimator with
   ``detect_changes=False`` and memories of 1 s and 3 s against the default (no forgetting,
   change test) at 30 dB.
3. Units: RLS on ``ill1e4`` with its initial covariance in physical units and in box units.
4. EMPS residuals: lag-one autocorrelation of the a-priori residual and the largest ratio
   of its windowed energy to the record's mean for windows of 10 ... 1000 samples (what a
   change test on real data must not mistake for a change).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent.parent / "src"))

from measure import measure  # noqa: E402
from scores import scores  # noqa: E402
from systems import SYSTEMS  # noqa: E402

from hopfield_id.estimators import BoxLeastSquares, FilteredHopfield  # noqa: E402

BY = {s.name: s for s in SYSTEMS}


def _data(name: str, snr: float | None):
    s = BY[name]
    rec = s.build(0, s.t_end)
    A, y = measure(rec, snr, 0)
    return s, rec.t, A, y, rec.theta


def _fmt(d: dict) -> str:
    late = " / ".join(f"{v:.2f}" for v in d["late_rms"])
    rec = " / ".join("—" if np.isnan(v) else f"{v:.2f}" for v in d["reconvergence"])
    return f"{late} | {rec}"


def network_route() -> None:
    print("| system | estimator | late error [%] | re-convergence [s] | µs/sample |")
    print("|---|---|---|---|---|")
    for name in ("poly6", "ill1e4"):
        s, t, A, y, truth = _data(name, None)
        h = s.sample_period
        c, d = 0.5 * (s.lower + s.upper), 0.5 * (s.upper - s.lower)
        # The recommended estimator's coordinates: box units, outputs over their scale.
        scale = np.sqrt(np.maximum.accumulate(
            np.cumsum(y**2 + ((A * d) ** 2).sum(-1), axis=0)
            / np.arange(1, t.size + 1)[:, None], axis=0))
        An = A * d / scale[:, :, None]
        yn = (y - np.einsum("kmn,n->km", A, c)) / scale
        unit = (truth - c) / d
        ones = np.ones(s.n)
        for T in (1.0,):
            fixed = BoxLeastSquares(lower=s.lower, upper=s.upper, theta0=s.theta_nominal,
                                    sample_period=h, memory=T, detect_changes=False)
            t0 = time.perf_counter()
            run = fixed.run(A, y, h)
            us = 1e6 * (time.perf_counter() - t0) / t.size
            sc = scores(t, run.theta, truth, s.lower, s.upper, s.changes, 2.0)
            print(f"| {name} | box least squares, memory {T:g} s, no change test | "
                  f"{_fmt(sc)} | {us:.1f} |")
            for beta in (1e-2, 1e-3, 1e-4, 1e-5):
                fh = FilteredHopfield(beta=beta, forgetting_rate=1.0 / T, normalization_bias=1.0,
                                      lower=-ones, upper=ones, theta0=np.zeros(s.n),
                                      substeps=2)
                t0 = time.perf_counter()
                run = fh.run(An, yn, h)
                us = 1e6 * (time.perf_counter() - t0) / t.size
                sc = scores(t, run.theta, unit, -ones, ones, s.changes, 2.0)
                print(f"| {name} | FilteredHopfield beta {beta:g}, memory {T:g} s | "
                      f"{_fmt(sc)} | {us:.1f} |")
        rec = BoxLeastSquares(lower=s.lower, upper=s.upper, theta0=s.theta_nominal,
                              sample_period=h)
        run = rec.run(A, y, h)
        sc = scores(t, run.theta, truth, s.lower, s.upper, s.changes, 2.0)
        print(f"| {name} | recommended (no forgetting, change test) | {_fmt(sc)} | — |")


def fixed_memory() -> None:
    print("| system (30 dB) | estimator | late error [%] | re-convergence (5 %) [s] |")
    print("|---|---|---|---|")
    for name in ("msd", "coulomb_axis", "poly6", "near_bound"):
        s, t, A, y, truth = _data(name, 30.0)
        h = s.sample_period
        variants = [(f"memory {T:g} s, no change test",
                     {"memory": T, "detect_changes": False}) for T in (1.0, 3.0)]
        variants.append(("default: no forgetting, change test", {}))
        for label, kw in variants:
            est = BoxLeastSquares(lower=s.lower, upper=s.upper, theta0=s.theta_nominal,
                                  sample_period=h, **kw)
            run = est.run(A, y, h)
            sc = scores(t, run.theta, truth, s.lower, s.upper, s.changes, 5.0)
            print(f"| {name} | {label} | {_fmt(sc)} |")


def rls_units() -> None:
    """ill1e4 with RLS at P0 = 10 I (physical units) and at P0 = 10 D^2 (box units)."""
    from hopfield_id.estimators import RecursiveLeastSquares

    s, t, A, y, truth = _data("ill1e4", None)
    d2 = (0.5 * (s.upper - s.lower)) ** 2
    print("| ill1e4, noise free | late error [%] | re-convergence [s] |")
    print("|---|---|---|")
    for label, P0, bound in (("RLS 0.999, P0 = 10 I, trace <= 1e4", 10.0, 1e4),
                             ("RLS 0.999, P0 = 10 D^2, trace <= 1e3 tr D^2",
                              np.diag(10.0 * d2), 1e3 * d2.sum())):
        est = RecursiveLeastSquares(forgetting_factor=0.999, initial_covariance=P0,
                                    covariance_bound=bound, theta0=s.theta_nominal)
        sc = scores(t, est.run(A, y, s.sample_period).theta, truth, s.lower, s.upper,
                    s.changes, 2.0)
        print(f"| {label} | {_fmt(sc)} |")


def emps_residuals() -> None:
    from hopfield_id.data.emps import emps_regression, load_emps
    from hopfield_id.studies.emps import BOX_LOWER, BOX_UPPER, EDGES

    rec = load_emps("DATA_EMPS")
    A, y = emps_regression(rec, decimate=1, edges=EDGES)
    ts = rec.sample_period
    est = BoxLeastSquares(lower=BOX_LOWER, upper=BOX_UPPER,
                          theta0=(BOX_LOWER + BOX_UPPER) / 2, sample_period=ts,
                          detect_changes=False)
    e = y - np.einsum("kn,kn->k", A, est.run(A, y, ts).theta)
    e = e[5000:]  # after the start-up
    r1 = float(np.mean(e[1:] * e[:-1]) / np.mean(e * e))
    print(f"EMPS a-priori residual: lag-one autocorrelation {r1:.3f}, correlation time "
          f"(1 + r1)/(1 - r1) = {(1 + r1) / (1 - r1):.0f} samples")
    print("| window [samples] | largest windowed energy / mean |")
    print("|---|---|")
    p = e**2
    for L in (10, 30, 100, 300, 1000):
        a = 1.0 / L
        s_ = p[0]
        worst = 0.0
        for v in p:
            s_ = (1 - a) * s_ + a * v
            worst = max(worst, s_)
        print(f"| {L} | {worst / p.mean():.1f} |")


if __name__ == "__main__":
    network_route()
    print()
    fixed_memory()
    print()
    rls_units()
    print()
    emps_residuals()
