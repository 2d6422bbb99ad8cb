"""The analysis of the β study (its report is rendered by `hopfield_id.report.sweep`).

The β study compares the sensitivity of the Hopfield network to β with that of the
gradient law to k. The measure is fixed before looking at any number:

* Put both on one axis, the *centre gain*: k for the gradient law, $\\bar d^2/(2\\beta)$
  for the network (its gain at the centre of the box, $\\bar d^2$ the geometric mean of
  the squared half widths). The preset's grids are the same centre gains for both.
* For each method, noise level and grid point take the median over seeds of
  $\\log_{10}$ ``param_error``.
* **Sensitivity** S = max − min of that curve over the common grid, in decades of error.
  Lower is less sensitive. **Near-optimal width** W = share of the grid within a factor
  2 of the method's best median.
* Secondary, less dependent on where the grid sits: **S₁₀** = the largest rise of the
  median log error above the method's own best within a factor 10 either side of its
  best centre gain (the cost of missing the optimum by a decade).
* The claim "the network is less sensitive to its gain than the gradient method to k"
  holds in a noise condition when S_hopfield < S_gradient; it is called *firm* when a
  paired bootstrap over seeds (2000 resamples of the seed set, the same seeds for both
  methods) gives S_hopfield < S_gradient in at least 95 % of resamples, *not supported*
  when that share is at most 5 %, and *undecided* otherwise.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from .summary import METRIC

__all__ = ["BOOTSTRAP", "FACTOR", "beta_study"]

BOOTSTRAP = 2000
FACTOR = 2.0


def _curves(ok: pd.DataFrame, est: str, x: str) -> pd.DataFrame:
    """Seeds × grid matrix of log10 param_error for one estimator and noise level."""
    sub = ok[ok["estimator"] == est]
    return np.log10(sub.pivot_table(index="seed", columns=x, values=METRIC, aggfunc="first"))


def beta_study(table: pd.DataFrame, dbar2: float) -> dict[str, Any]:
    """Numbers behind the β-study report, per noise level (see the module docs)."""
    ok = table[table["status"] == "ok"]
    rng = np.random.default_rng(0)
    out: dict[str, Any] = {"dbar2": dbar2, "conditions": []}
    for snr in sorted(ok["snr_db"].unique(), key=lambda v: (math.isfinite(v), v)):
        cond = ok[ok["snr_db"] == snr]
        h = _curves(cond, "hopfield", "centre_gain")
        g = _curves(cond, "gradient", "gain")
        common = sorted(set(h.columns) & set(g.columns))
        seeds = sorted(set(h.index) & set(g.index))
        if len(common) < 2 or not seeds:
            continue
        h = h.loc[seeds, common]
        g = g.loc[seeds, common]
        mh, mg = h.median(axis=0), g.median(axis=0)

        def spread(m: pd.Series) -> float:
            return float(m.max() - m.min())

        def local(m: pd.Series) -> float:
            best = float(m.idxmin())
            near = [k for k in m.index if best / 10.0 <= k <= best * 10.0]
            return float(m[near].max() - m.min())

        def width(m: pd.Series) -> float:
            return float(np.mean(m <= m.min() + math.log10(FACTOR)))

        hv, gv = h.to_numpy(), g.to_numpy()
        wins = 0
        for _ in range(BOOTSTRAP):
            idx = rng.integers(len(seeds), size=len(seeds))
            sh = np.ptp(np.median(hv[idx], axis=0))
            sg = np.ptp(np.median(gv[idx], axis=0))
            wins += bool(sh < sg)
        kh = float(mh.idxmin())
        kg = float(mg.idxmin())
        near_h = [float(k) for k in mh.index if mh[k] <= mh.min() + math.log10(FACTOR)]
        sat = cond[cond["estimator"] == "hopfield"].groupby("centre_gain")[
            "saturation_fraction"].median()
        out["conditions"].append({
            "snr_db": float(snr), "seeds": len(seeds), "grid": [float(k) for k in common],
            "median_log10_error": {"hopfield": mh.tolist(), "gradient": mg.tolist()},
            "S_hopfield": spread(mh), "S_gradient": spread(mg),
            "W_hopfield": width(mh), "W_gradient": width(mg),
            "S10_hopfield": local(mh), "S10_gradient": local(mg),
            "optimum_on_grid_edge": {"hopfield": kh in (common[0], common[-1]),
                                     "gradient": kg in (common[0], common[-1])},
            "bootstrap_share_hopfield_less_sensitive": wins / BOOTSTRAP,
            "best_centre_gain_hopfield": kh, "best_beta": dbar2 / (2.0 * kh),
            "best_error_hopfield": float(10 ** mh.min()),
            "best_gain_gradient": kg, "best_error_gradient": float(10 ** mg.min()),
            "near_optimal_beta": [dbar2 / (2.0 * k) for k in near_h],
            "hopfield_saturation_median": {float(k): float(v) for k, v in sat.items()},
        })
    return out
