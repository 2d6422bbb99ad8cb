"""The claims map of Section 5.2: the claims over β, the θ2 change and the Taylor order.

Grid (``docs/high-order.md``): β = β₀·10^(j/2) around the variant's β₀ (j = −3 … 3,
quick: −2, 0, 2), θ2 jumps of 0.1 … 0.9 box half widths (quick: 0.1, 0.5, 0.9) and the
orders 2, 3 and exact. It runs as one sweep with the scenario axis ``theta2_change``:
each plant is simulated once and every order and β replayed on it. A Taylor network's
failure that the exact network at the same β and change does not share is attributed to
truncation bias.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd

from .._safe_write import save_figure, write_text
from ..errors import SettingError
from ..report.claims import claims_map_figure
from ..report.tables import write_csv
from ..studies.sweep.setups import with_parameter_change
from .claims import NONLIP_CRITERIA, NONLIP_WORDS, ClaimCheck, nonlip_claims, nonlip_features
from .claims_map import (
    Axes,
    MapCell,
    binding_text,
    failed_check,
    failure_text,
    map_table,
    nearest,
    region_text,
    run_map_sweep,
    summarise_map,
)
from .nonlip import NonlipConfig, criteria, setup_fields

__all__ = ["AXES", "BETA_STEPS", "CHANGES", "CLAIMS", "ORDERS", "QUICK_BETA_STEPS",
           "QUICK_CHANGES", "compute_map", "grid", "map_cells", "map_design", "map_lines",
           "map_summary", "write_map"]

#: β steps j in β₀·10^(j/2): 7 values over 3 decades.
BETA_STEPS = (-3, -2, -1, 0, 1, 2, 3)
QUICK_BETA_STEPS = (-2, 0, 2)
#: θ2 jumps in box half widths.
CHANGES = (0.1, 0.3, 0.5, 0.7, 0.9)
QUICK_CHANGES = (0.1, 0.5, 0.9)
#: Taylor orders of the map (``exact``: no truncation).
ORDERS = ("2", "3", "exact")
CLAIMS = ("theta1_accurate", "theta2_degrades", "theta2_converges",
          "output_indistinguishable")
#: The map's axes in words: per θ2 change, intervals of β.
AXES = Axes("theta2_change", "beta", lambda c: f"θ2 change {c:g}", "β")
_TITLES = {"theta1_accurate": "θ1 accurate", "theta2_degrades": "θ2 degrades",
           "theta2_converges": "θ2 finally converges",
           "output_indistinguishable": "output indistinguishable", "all_hold": "all hold"}


def _inside(base: NonlipConfig, change: float) -> bool:
    try:
        with_parameter_change(base, "theta2", change)
    except SettingError:
        return False
    return True


def grid(base: NonlipConfig, *, quick: bool) -> tuple[list[float], list[float]]:
    """(β values, θ2 changes) of the map around the variant's β₀ = ``base.beta``.

    Changes that would put the true θ2 outside the box are left out (none in the
    ``paper`` variant; 0.9 in ``wide-box``, whose θ2 starts at 0.8 in (−1, 2)).
    """
    steps = QUICK_BETA_STEPS if quick else BETA_STEPS
    return ([base.beta * 10.0 ** (j / 2.0) for j in steps],
            [c for c in (QUICK_CHANGES if quick else CHANGES) if _inside(base, c)])


def map_design(base: NonlipConfig, betas: list[float],
               changes: list[float]) -> dict[str, Any]:
    """The sweep design of the map (the same networks and plant as a direct run)."""
    common = {"lyapunov_scale": base.lyapunov_scale, "substeps": base.substeps}
    # The features read the record's windows, which do not depend on the change size.
    return {
        "name": f"claims-map-nonlip-{base.variant}",
        "description": "Section 5.2 claims map: beta x theta2 change x Taylor order",
        "scenario": {"setup": "nonlip", "fields": setup_fields(base),
                     "axes": {"theta2_change": changes}},
        "estimators": {
            "taylor": {"estimator": "highorder_hopfield", **common,
                       "grid": {"beta": betas, "order": [int(o) for o in ORDERS[:2]]}},
            "exact": {"estimator": "highorder_hopfield_exact", **common,
                      "grid": {"beta": betas}},
        },
        "features": nonlip_features(criteria(base)),
        "design": {"seeds": [0], "chunk_size": 3 * len(betas)},
    }


def _point(base: NonlipConfig, change: float) -> NonlipConfig:
    return with_parameter_change(base, "theta2", change)


def map_cells(table: pd.DataFrame, base: NonlipConfig) -> list[MapCell]:
    """The cells of the map (order × change × β) from the sweep's run table."""
    names = list(nonlip_features(criteria(base)))
    cells = []
    for change, sub in table.groupby("theta2_change", sort=True):
        crit = criteria(_point(base, float(change)))
        exact = {float(r["beta"]): r for _, r in sub[sub["estimator"] == "exact"].iterrows()}
        for order in ORDERS:
            rows = (sub[sub["estimator"] == "exact"] if order == "exact" else
                    sub[(sub["estimator"] == "taylor") & (sub["order"] == int(order))])
            for _, r in rows.sort_values("beta").iterrows():
                beta = float(r["beta"])
                settings = {"order": order, "theta2_change": float(change), "beta": beta}
                ref = exact.get(beta) if order != "exact" else None
                if r["status"] != "ok":
                    checks = {k: failed_check(f"{r['status']} {r['message']}")
                              for k in CLAIMS}
                else:
                    feats = {n: float(r[n]) for n in names}
                    ex = ({n: float(ref[n]) for n in names}
                          if ref is not None and ref["status"] == "ok" else None)
                    checks = nonlip_claims(feats, crit, exact=ex)
                cells.append(MapCell(settings, checks))
    return cells


def compute_map(base: NonlipConfig, out_dir: Path, *, quick: bool, scheduler: Any = "local",
                workers: int | None = None) -> list[MapCell]:
    """Run the map's sweep under ``out_dir/claims_map_sweep`` and return its cells."""
    betas, changes = grid(base, quick=quick)
    table = run_map_sweep(map_design(base, betas, changes),
                          Path(out_dir) / "claims_map_sweep", scheduler=scheduler,
                          workers=workers)
    write_text(Path(out_dir) / "claims_map_sweep" / "grid.json", root=out_dir, text=json.dumps(
        {"beta": betas, "theta2_change": changes, "order": list(ORDERS), "beta0": base.beta,
         "beta_steps_half_decades": list(QUICK_BETA_STEPS if quick else BETA_STEPS)},
        indent=2))
    return map_cells(table, base)


def _order_of(cfg: NonlipConfig) -> str:
    return str(cfg.taylor_order)


def _on_grid(value: float, values: list[float]) -> bool:
    return any(math.isclose(value, v, rel_tol=1e-9) for v in values)


def map_lines(cells: list[MapCell], cfg: NonlipConfig, quick: bool) -> list[str]:
    """The claims-map section of ``report.md``."""
    betas = sorted({c.settings["beta"] for c in cells})
    changes = sorted({c.settings["theta2_change"] for c in cells})
    here = {"beta": cfg.beta, "theta2_change": float(cfg.theta2_change or 0.0)}
    L = ["## Claims map", "",
         f"{len(betas)} values of β from {betas[0]:.3g} to {betas[-1]:.3g} (β₀·10^(j/2) "
         f"around the variant's β₀) × θ2 changes " + ", ".join(f"{c:g}" for c in changes)
         + " (box half widths) × Taylor orders " + ", ".join(ORDERS)
         + (" (quick grid)" if quick else "") + f", variant `{cfg.variant}`. Files: "
         "`claims_map.csv`, `claims_map.png`; the runs are in `claims_map_sweep/`.", ""]
    for order in ORDERS:
        sub = [c for c in cells if c.settings["order"] == order]
        L.append(f"**All four claims hold together, order {order}:** "
                 + region_text(sub, lambda c: c.all_hold, AXES) + ".")
        L += [f"- {s}." for s in binding_text(sub, CLAIMS, AXES, lambda k: f"`{k}`")]
    L.append("")
    mine = [c for c in cells if c.settings["order"] == _order_of(cfg)]
    if cfg.theta2_change is None or not mine:
        L.append("**This run** is not on the map's axes (its θ2 jump or order is not one "
                 "of the grid's).")
    else:
        near = nearest(mine, here, log_axes=("beta",))
        status = ", ".join(f"`{k}` {'holds' if near.checks[k].holds else 'fails'}"
                           for k in CLAIMS)
        exact = (_on_grid(cfg.beta, betas) and _on_grid(here["theta2_change"], changes))
        L.append(f"**This run** (order {cfg.taylor_order}, θ2 change {here['theta2_change']:g}, "
                 f"β = {cfg.beta:.4g}) " + ("is a grid cell" if exact else
                                            f"is off the grid; its nearest cell (β = "
                                            f"{near.settings['beta']:.4g}, change "
                                            f"{near.settings['theta2_change']:g})")
                 + f": {status}; {'inside' if near.all_hold else 'outside'} the region where "
                 "all claims hold.")
        held = [c for c in mine if c.all_hold]
        if held and not near.all_hold:
            best = nearest(held, here, log_axes=("beta",))
            L.append(f"The nearest cell of this order where all hold is β = "
                     f"{best.settings['beta']:.4g} at θ2 change "
                     f"{best.settings['theta2_change']:g}.")
    L += ["", "### Where each claim fails, and why", "",
          "Mechanisms are diagnosed from the measured numbers (`hopfield_id.paper.claims`): "
          "a Taylor network's failure that the exact network at the same β and change does "
          "not share is *truncation bias*; an inaccurate θ̂1 while θ̂2 is itself off is θ̂1 "
          "*compensating* θ̂2's error; other failures are *slow convergence* or "
          "*oscillation* (the estimate travelling more than twice the jump after the "
          "change).", ""]
    for k in CLAIMS:
        L.append(f"**`{k}`** — *\"{NONLIP_WORDS[k]}\"* ({NONLIP_CRITERIA[k]}):")
        for order in ORDERS:
            sub = [c for c in cells if c.settings["order"] == order]
            L.append(f"- order {order}: holds: "
                     + region_text(sub, lambda c, k=k: c.checks[k].holds, AXES) + ".")
            L += [f"  - {s}" for s in failure_text(sub, k, AXES, here, ("beta",))]
        L.append("")
    return L


def write_map(cells: list[MapCell], cfg: NonlipConfig, out_dir: Path) -> pd.DataFrame:
    """``claims_map.csv`` and ``claims_map.png``; returns the table."""
    table = map_table(cells, CLAIMS)
    write_csv(table, out_dir / "claims_map.csv")
    marker = None if cfg.theta2_change is None else {
        "beta": cfg.beta, "theta2_change": cfg.theta2_change, "order": _order_of(cfg)}
    fig = claims_map_figure(
        table, x="beta", y="theta2_change",
        claims=[(f"claim_{k}", _TITLES[k]) for k in CLAIMS] + [("all_hold", "all hold")],
        facet="order", marker=marker, log_x=True, log_y=False,
        title=f"Section 5.2 claims map, variant {cfg.variant}")
    save_figure(fig, out_dir / "claims_map.png", dpi=110)
    return table


def map_summary(cells: list[MapCell], checks: dict[str, ClaimCheck],
                order: str = "2") -> list[dict[str, Any]]:
    """The rows of ``summary.md`` for Section 5.2: the map of the run's order (the paper's
    2 when the run's is not on the map) and the exact network's region for comparison."""
    order = order if order in ORDERS else "2"
    sub = [c for c in cells if c.settings["order"] == order]
    exact = [c for c in cells if c.settings["order"] == "exact"]
    out = []
    for r in summarise_map(sub, CLAIMS, checks, AXES):
        out.append({"claim": f"5.2 {r.claim}", "words": NONLIP_WORDS[r.claim],
                    "criterion": NONLIP_CRITERIA[r.claim], "holds_at_run": r.holds_at_run,
                    "where": f"order {order}: {r.where}; exact network: "
                             + region_text(exact, lambda c, k=r.claim: c.checks[k].holds,
                                           AXES),
                    "why_not": r.why_not})
    out.append({"claim": "5.2 all", "words": "(all four together)", "criterion": "all four",
                "holds_at_run": all(c.holds for c in checks.values()),
                "where": f"order {order}: " + region_text(sub, lambda c: c.all_hold, AXES)
                         + "; exact network: " + region_text(exact, lambda c: c.all_hold,
                                                             AXES),
                "why_not": "see each claim"})
    return out
