"""``summary.json`` of a sweep table: statistics over seeds per design point. The
figures are drawn by `hopfield_id.report.sweep`."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["METRIC", "POINT", "design_points", "summarise"]

METRIC = "param_error"
POINT = ["estimator", "settings", "snr_db", "start"]


def design_points(table: pd.DataFrame) -> pd.DataFrame:
    """One row per design point (estimator, settings, noise, start): statistics of
    ``param_error`` over the seeds of the completed runs."""
    # A sweep that completed nothing has a table without columns.
    ok = table[table["status"] == "ok"] if "status" in table else table.iloc[:0]
    if ok.empty:
        return pd.DataFrame(columns=[*POINT, "seeds", "median", "q25", "q75", "mean"])
    g = ok.groupby(POINT, sort=False, dropna=False)[METRIC]
    return pd.DataFrame({
        "seeds": g.size(), "median": g.median(), "q25": g.quantile(0.25),
        "q75": g.quantile(0.75), "mean": g.mean(),
    }).reset_index()


def _clean(v: Any) -> Any:
    if isinstance(v, float | np.floating):
        return float(v) if math.isfinite(v) else str(float(v))
    if isinstance(v, np.integer):
        return int(v)
    return v


def _best(row: pd.Series) -> dict[str, Any]:
    return {"estimator": row["estimator"], "settings": json.loads(row["settings"]),
            "snr_db": _clean(row["snr_db"]), "start": row["start"],
            "median_param_error": _clean(row["median"]), "seeds": int(row["seeds"])}


def summarise(table: pd.DataFrame, runs: int, *, extra: dict[str, Any] | None = None
              ) -> dict[str, Any]:
    """The content of ``summary.json``.

    ``best`` is the design point with the lowest median ``param_error`` over its seeds;
    ``best_per_estimator`` the same per estimator and noise level.
    """
    status = table["status"].value_counts() if len(table) else pd.Series(dtype=int)
    pts = design_points(table)
    out: dict[str, Any] = {
        "runs": int(runs),
        "completed": int(status.get("ok", 0)),
        "failed": int(status.get("error", 0) + status.get("diverged", 0)),
        "diverged": int(status.get("diverged", 0)),
        "missing": int(runs - len(table)) if runs >= len(table) else 0,
        "metric": f"{METRIC}: mean over parameters of RMS(theta_hat - theta) / box half "
                  "width over the record; best = lowest median over seeds",
        "best": _best(pts.loc[pts["median"].idxmin()]) if len(pts) else None,
        "best_per_estimator": [
            _best(grp.loc[grp["median"].idxmin()])
            for _, grp in pts.groupby(["estimator", "snr_db"], sort=False)
        ],
    }
    if extra:
        out.update(extra)
    return out
