"""The recommended estimator on EMPS (real data): ``python benchmarks/systems/emps.py``.

Same record, box and start as ``hopfield-id example emps`` (:func:`hopfield_id.studies.emps
.run_emps`): DATA_EMPS at 1 kHz through the published derivative recipe, the box of
``examples/emps.toml``, the estimate starting at the box centre; the estimator at its
default settings (``memory=None``). Prints the final estimate against the published IDIM-LS
values and the validation error on DATA_EMPS_PULSES, and writes
``benchmarks/results/emps_recommended.json``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent / "src"))

from hopfield_id.data.emps import (  # noqa: E402
    EMPS_PARAMETERS,
    EMPS_PUBLISHED,
    emps_regression,
    emps_validation_error,
    load_emps,
)
from hopfield_id.estimators import RecursiveLeastSquares, recommended_estimator  # noqa: E402
from hopfield_id.model.parameters import ParameterBox  # noqa: E402
from hopfield_id.studies.emps import BOX_LOWER, BOX_UPPER, EDGES, TARGETS  # noqa: E402


def main() -> int:
    rec = load_emps("DATA_EMPS")
    pulses = load_emps("DATA_EMPS_PULSES")
    A, y = emps_regression(rec, decimate=1, edges=EDGES)
    ts = rec.sample_period
    model = SimpleNamespace(box=ParameterBox(lower=BOX_LOWER, upper=BOX_UPPER),
                            theta_nominal=(BOX_LOWER + BOX_UPPER) / 2, n_parameters=4)
    est = recommended_estimator(model, sample_period=ts)
    est.run(A[:10], y[:10], ts)  # compile (or load the cache) outside the timing
    t0 = time.perf_counter()
    run = est.run(A, y, ts)
    seconds = time.perf_counter() - t0
    final = est.theta(run.final_state)
    rls = RecursiveLeastSquares(forgetting_factor=1.0, initial_covariance=1e4,
                                covariance_bound=None, theta0=model.theta_nominal)
    rls_final = rls.theta(rls.run(A, y, ts).final_state)
    ref = np.array([EMPS_PUBLISHED[p] for p in EMPS_PARAMETERS])
    out = {"samples": int(A.shape[0]), "sample_period": ts,
           "us_per_sample": 1e6 * seconds / A.shape[0],
           "restarts": est.restarts(run.final_state),
           "hyperparameters": est.hyperparameters(), "parameters": {},
           "validation_force_relative_error": {
               "recommended": emps_validation_error(pulses, final),
               "rls_no_forgetting": emps_validation_error(pulses, rls_final),
               "published_idim_ls": emps_validation_error(pulses, ref)}}
    print("| parameter | published IDIM-LS | recommended | difference | target | met |")
    print("|---|---|---|---|---|---|")
    for j, p in enumerate(EMPS_PARAMETERS):
        kind, tol = TARGETS[p]
        diff = final[j] - ref[j]
        rel = diff / ref[j]
        met = abs(rel) <= tol if kind == "relative" else abs(diff) <= tol
        shown = f"{100 * rel:+.2f} %" if kind == "relative" else f"{diff:+.3f} N"
        target = f"{100 * tol:.0f} %" if kind == "relative" else f"{tol} N"
        print(f"| {p} | {ref[j]:.4f} | {final[j]:.4f} | {shown} | {target} | "
              f"{'✓' if met else '✗'} |")
        out["parameters"][p] = {"final": float(final[j]), "published": float(ref[j]),
                                "difference": float(diff), "relative": float(rel),
                                "met": bool(met)}
    v = out["validation_force_relative_error"]
    gap = v["recommended"] - v["published_idim_ls"]
    out["validation_gap_points"] = 100 * gap
    out["validation_met"] = bool(gap <= 0.005)
    print(f"\nvalidation on DATA_EMPS_PULSES: recommended {100 * v['recommended']:.3f} %, "
          f"IDIM-LS {100 * v['published_idim_ls']:.3f} % ({100 * gap:+.3f} points; target "
          f"<= +0.5), RLS without forgetting {100 * v['rls_no_forgetting']:.3f} %; "
          f"{out['restarts']} detected changes; {out['us_per_sample']:.2f} us/sample")
    dest = HERE.parent / "results" / "emps_recommended.json"
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
