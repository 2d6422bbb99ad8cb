"""Sweeps and Monte Carlo studies, locally or on a Dask cluster.

A design (``SWEEP.toml``, see `design` and ``docs/sweeps.md``) expands into runs
with stable ids; [`run_sweep`][hopfield_id.studies.sweep.run_sweep] computes the missing ones in
batched chunks
(`compute`, the same code on every executor). ``summary.json``, the figures and
``report.md`` are written by `hopfield_id.report.sweep.write_outputs`.

>>> from hopfield_id.studies.sweep import design_from_dict, expand
>>> d = design_from_dict({"scenario": {"builtin": "manipulator", "quick": True},
...                       "estimators": {"gradient": {"grid": {"gain": [10.0, 100.0]}}},
...                       "design": {"seeds": 3}})
>>> len(expand(d))        # 2 gains x 3 seeds
6
"""

from __future__ import annotations

from importlib import resources

from ...errors import SettingError
from .compute import ChunkTask, compute_chunk, mean_square_half_width
from .design import Design, Run, design_from_dict, expand, load_design, run_id
from .execute import (
    WORKER_TIMEOUT,
    SweepResult,
    check_scheduler,
    consolidate,
    run_sweep,
    table_format,
)

__all__ = [
    "PRESETS",
    "WORKER_TIMEOUT",
    "ChunkTask",
    "Design",
    "Run",
    "SweepResult",
    "check_scheduler",
    "compute_chunk",
    "consolidate",
    "design_from_dict",
    "expand",
    "load_design",
    "load_preset",
    "mean_square_half_width",
    "run_id",
    "run_sweep",
    "table_format",
]

PRESETS = {"beta-study": "beta_study.toml"}


def load_preset(name: str, *, quick: bool = False) -> Design:
    """A packaged design by name (``hopfield-id sweep --preset NAME``)."""
    from ...model.tomlfile import parse_toml

    if name not in PRESETS:
        raise SettingError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    text = resources.files(__name__).joinpath("presets", PRESETS[name]).read_text()
    document = parse_toml(text, source=f"preset:{name}", what="sweep file")
    return design_from_dict(document.data, source=f"preset:{name}", quick=quick,
                            document=document)
