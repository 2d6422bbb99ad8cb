"""The claims map of Section 5.1: claims (a)-(d) over β and the input amplitude.

Grid (``docs/manipulator.md``): β = β₀·10^(j/4) around the variant's β₀ (j = −14 … 6,
5 decades; quick: −14, −10, −6, −2, 0, 2, 6) and input amplitudes 1/16 … 8 N·m in factors of
2 (quick: 1/16, 1/4, 1, 4). The gradient gains stay at the paper's 10 and 100. The first
grid (j = −6 … 6, 0.5 … 8 N·m) had no cell where claim (d) holds and claim (a) only at its
low-amplitude, small-β corner, so it was widened downward in both (criteria unchanged).

The map runs as one sweep with the scenario axis ``input_amplitude``: one chunk per
amplitude holds every β and both gains, so each plant is simulated once and all of its
runs go to two batched engine calls.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._safe_write import write_text
from ..studies.sweep import mean_square_half_width
from .claims import manipulator_claims, manipulator_features
from .claims_map import Axes, MapCell, failed_check, run_map_sweep
from .manipulator import ManipulatorConfig, criteria, setup_fields

__all__ = ["AMPLITUDES", "AXES", "BETA_STEPS", "CLAIMS", "QUICK_AMPLITUDES",
           "QUICK_BETA_STEPS", "compute_map", "fmt_amp", "grid", "is_on_grid", "map_cells",
           "map_design"]

#: β steps j in β₀·10^(j/4): 21 values over 5 decades.
BETA_STEPS = tuple(range(-14, 7))
QUICK_BETA_STEPS = (-14, -10, -6, -2, 0, 2, 6)  # j = 0: the variant's own β is a cell
#: Input amplitudes [N·m per component], 1/16 to 8 (a factor 128).
AMPLITUDES = (0.0625, 0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
QUICK_AMPLITUDES = (0.0625, 0.25, 1.0, 4.0)
CLAIMS = ("a", "b", "c", "d")


def grid(base: ManipulatorConfig, *, quick: bool) -> tuple[list[float], list[float]]:
    """(β values, amplitudes) of the map around the variant's β₀ = ``base.beta``."""
    steps = QUICK_BETA_STEPS if quick else BETA_STEPS
    return ([base.beta * 10.0 ** (j / 4.0) for j in steps],
            list(QUICK_AMPLITUDES if quick else AMPLITUDES))


def map_design(base: ManipulatorConfig, betas: list[float],
               amplitudes: list[float]) -> dict[str, Any]:
    """The sweep design of the map (the same estimators and plant as a direct run)."""
    return {
        "name": f"claims-map-manipulator-{base.variant}",
        "description": "Section 5.1 claims map: beta x input amplitude",
        "scenario": {"setup": "manipulator", "fields": setup_fields(base),
                     "axes": {"input_amplitude": amplitudes}},
        "estimators": {
            "hopfield": {"substeps": base.hopfield_substeps,
                         "step_tolerance": base.hopfield_step_tolerance,
                         "grid": {"beta": betas}},
            "gradient": {"grid": {"gain": list(base.gradient_gains)}},
        },
        "features": manipulator_features(criteria(base)),
        # One chunk per amplitude: its plant once, its runs in two batched calls.
        "design": {"seeds": [0], "chunk_size": len(betas) + len(base.gradient_gains)},
    }


def map_cells(table: pd.DataFrame, base: ManipulatorConfig) -> list[MapCell]:
    """The cells of the map from the sweep's run table."""
    crit = criteria(base)
    names = list(manipulator_features(crit))
    dbar2 = mean_square_half_width(np.asarray(base.lower), np.asarray(base.upper))
    k10, k100 = base.gradient_gains
    cells = []
    for amp, sub in table.groupby("input_amplitude", sort=True):
        grad = sub[sub["estimator"] == "gradient"]
        roles = {}
        for role, k in (("k10", k10), ("k100", k100)):
            row = grad[grad["gain"] == k]
            roles[role] = row.iloc[0] if len(row) else None
        for _, h in sub[sub["estimator"] == "hopfield"].sort_values("beta").iterrows():
            settings = {"beta": float(h["beta"]), "centre_gain": dbar2 / (2 * h["beta"]),
                        "input_amplitude": float(amp)}
            runs = {"hopfield": h, **roles}
            bad = [f"{r}: {row['status']} {row['message']}" if row is not None
                   else f"{r}: missing" for r, row in runs.items()
                   if row is None or row["status"] != "ok"]
            if bad:
                checks = {k: failed_check("; ".join(bad)) for k in CLAIMS}
            else:
                feats = {r: {n: float(row[n]) for n in names} for r, row in runs.items()}
                checks = manipulator_claims(feats, crit)
            cells.append(MapCell(settings, checks))
    return cells


def compute_map(base: ManipulatorConfig, out_dir: Path, *, quick: bool,
                scheduler: Any = "local", workers: int | None = None) -> list[MapCell]:
    """Run the map's sweep under ``out_dir/claims_map_sweep`` and return its cells."""
    betas, amps = grid(base, quick=quick)
    doc = map_design(base, betas, amps)
    table = run_map_sweep(doc, Path(out_dir) / "claims_map_sweep", scheduler=scheduler,
                          workers=workers)
    write_text(Path(out_dir) / "claims_map_sweep" / "grid.json", root=out_dir, text=json.dumps(
        {"beta": betas, "input_amplitude": amps, "beta0": base.beta,
         "beta_steps_quarter_decades": list(QUICK_BETA_STEPS if quick else BETA_STEPS)},
        indent=2))
    return map_cells(table, base)


def fmt_amp(a: float) -> str:
    """An amplitude with its unit."""
    return f"{a:g} N·m"


#: The map's axes in words: per amplitude, intervals of β.
AXES = Axes("input_amplitude", "beta", fmt_amp, "β")


def is_on_grid(value: float, values: list[float]) -> bool:
    """Whether ``value`` is one of the grid's ``values`` (to 1e-9 relative)."""
    return any(math.isclose(value, v, rel_tol=1e-9) for v in values)
