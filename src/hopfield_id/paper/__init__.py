"""Reproductions of the paper's experiments, built on the library (nothing below imports
this package: it could be deleted without breaking the library).

* ``manipulator`` — Section 5.1 (`manipulator`, outputs in `manipulator_report`,
  claims map in `manipulator_map`);
* ``nonlip`` — Section 5.2 and the study of its open questions (`nonlip`, outputs in
  `nonlip_report`, claims map in `nonlip_map`);
* ``adaptive`` — the paper's future work: the estimator inside an adaptive control loop
  (`adaptive`, outputs in `adaptive_report`).

Each writes its figures, ``config.json``, ``timeseries.csv``, ``metrics.json`` and
``report.md`` with `reproduce`; the two paper sections also write a claims map.
`reproduce_all` runs the paper sections (not ``adaptive``, see
`EXPLICIT_ONLY`) and writes the one-page verdict ``summary.md`` (`summary`).
The claims are decided in `claims`.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TextIO

from ..errors import SettingError
from ..progress import Progress, tracking

__all__ = ["EXPERIMENTS", "EXPLICIT_ONLY", "OPTIONS", "SHARED_OPTIONS", "reproduce",
           "reproduce_all"]

#: Experiment name -> the module whose ``reproduce(out_dir, *, quick, study, ...)`` runs it.
EXPERIMENTS: dict[str, str] = {
    "manipulator": "hopfield_id.paper.manipulator_report",
    "nonlip": "hopfield_id.paper.nonlip_report",
    "adaptive": "hopfield_id.paper.adaptive_report",
}
#: Experiments ``reproduce all`` skips: they run only when named (``adaptive``, the
#: estimator in a closed loop, is not a section of the paper).
EXPLICIT_ONLY: frozenset[str] = frozenset({"adaptive"})
#: Experiments with a claims map, the only ones a ``scheduler`` or ``workers`` applies to.
MAPPED: frozenset[str] = frozenset({"manipulator", "nonlip"})
#: The settings each experiment accepts besides quick, study, scheduler and workers.
OPTIONS: dict[str, tuple[str, ...]] = {
    "manipulator": ("variant", "beta", "input_amplitude"),
    "nonlip": ("variant", "beta", "theta2_change", "order"),
    "adaptive": (),
}
#: The options that mean the same in every experiment of ``reproduce all`` (a β means a
#: different network in each section).
SHARED_OPTIONS = ("variant",)


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def reproduce(name: str, out_dir: str | Path, *, quick: bool = False, study: bool = False,
              scheduler: Any = "local", workers: int | None = None,
              progress: bool | TextIO | Progress | None = None,
              **options: Any) -> dict[str, Any]:
    """Run experiment ``name`` and write its outputs to ``out_dir``; returns its metrics.

    ``progress`` as in [`hopfield_id.progress.tracking`][]: ``True`` shows the stages
    (the paper's run, the claims map, the outputs) with an ETA on stderr, and a heartbeat
    line every 5 s in a log.

    Raises
    ------
    SettingError
        An unknown experiment, or an option the experiment does not take.
    """
    if name not in EXPERIMENTS:
        raise SettingError(f"unknown experiment {name!r}; choose one of {', '.join(EXPERIMENTS)}")
    unknown = sorted(set(options) - set(OPTIONS[name]))
    if unknown:
        takes = (f"its options are {', '.join(_flag(k) for k in OPTIONS[name])}"
                 if OPTIONS[name] else "it takes only --quick")
        raise SettingError(f"reproduce {name} has no option "
                           f"{', '.join(_flag(k) for k in unknown)}; {takes}")
    module = importlib.import_module(EXPERIMENTS[name])
    if name not in MAPPED and (scheduler != "local" or workers is not None):
        raise SettingError(f"reproduce {name} has no claims map, so --scheduler and "
                           "--workers do not apply; leave them out")
    extra = {"scheduler": scheduler, "workers": workers, **options} if name in MAPPED else {}
    with tracking(progress, 0, f"reproduce {name}", unit="step"):
        summary: dict[str, Any] = module.reproduce(Path(out_dir), quick=quick, study=study,
                                                   **extra)
    return summary


def reproduce_all(out_dir: str | Path, *, quick: bool = False, study: bool = False,
                  scheduler: Any = "local", workers: int | None = None,
                  options: Mapping[str, Any] | None = None,
                  progress: bool | TextIO | Progress | None = None
                  ) -> dict[str, dict[str, Any]]:
    """Run every paper experiment (all but `EXPLICIT_ONLY`) into ``out_dir/<name>``
    and write ``out_dir/summary.md``.

    Only options every experiment takes (``variant``) may be given: a β or an amplitude
    means something different in each section.
    """
    options = dict(options or {})
    own = sorted(set(options) - set(SHARED_OPTIONS))
    if own:
        raise SettingError(f"{', '.join(_flag(k) for k in own)} applies to one experiment; "
                           "run `reproduce manipulator` or `reproduce nonlip` with it")
    from .._safe_write import make_output_dirs
    from .summary import write_summary

    out = Path(out_dir)
    # Each experiment's folder is created (or checked) without following a link planted
    # inside out_dir: the results must land in out_dir.
    results = {name: reproduce(name, make_output_dirs(out / name, root=out), quick=quick,
                               study=study and name == "nonlip", scheduler=scheduler,
                               workers=workers, progress=progress, **options)
               for name in EXPERIMENTS if name not in EXPLICIT_ONLY}
    write_summary(results, out / "summary.md", quick=quick)
    return results
