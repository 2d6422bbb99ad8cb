"""Sweep designs: parsing ``SWEEP.toml`` and expanding it into runs with stable ids.

A design names a scenario, one or more estimators with a full grid and/or random samples
over their hyperparameters, and the common axes (measurement noise, seed, initial error).
[`expand`][hopfield_id.studies.sweep.expand] turns it into a list of
[`Run`][hopfield_id.studies.sweep.Run] in a fixed order; each run's id is a
hash of everything that decides its numbers, so a sweep can be resumed (completed ids are
skipped) and results from a killed worker can be deduplicated.

The file format is documented in ``docs/sweeps.md``; in short::

    name = "beta-vs-k"

    [scenario]
    builtin = "manipulator"          # or model = "model.toml" plus inputs/theta tables
    quick = true                     # the scenario's shortened version

    [estimators.hopfield]            # key: a name of hopfield_id.estimators.registry.ESTIMATORS
    substeps = 4                     # fixed constructor settings
    grid.beta = [0.01, 0.1, 1.0]     # full grid ...
    random.beta = { log_uniform = [1e-3, 1.0] }   # ... and/or random samples
    samples = 10                     # random points (crossed with the grid)

    [design]
    seeds = 20                       # 0..19, or a list
    snr_db = [inf, 30.0]             # inf: noise free
    initial_error = ["nominal", 0.37]

A scenario may instead be built from a setup class with scenario axes (each axis point
its own plant, `setups`), and ``[features]`` adds per-run window statistics
(`features`)::

    [scenario]
    setup = "manipulator"
    axes.input_amplitude = [1.0, 4.0]

    [features]
    theta1_tv = { type = "total_variation", parameter = "theta1", start = 5.0 }
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import ModelFileError, SettingError
from ...model.tomlfile import TomlDocument, load_toml, read_toml_text

__all__ = [
    "DISTRIBUTIONS",
    "Design",
    "EstimatorDesign",
    "Run",
    "design_from_dict",
    "design_hash",
    "expand",
    "load_design",
    "run_id",
]

#: Keys of ``design.json`` that decide no number (a renamed or moved file may resume).
NEUTRAL_KEYS = ("name", "description", "source")

# Bump when the numbers a run id stands for change meaning (metrics, noise convention).
FORMAT = 1

DISTRIBUTIONS = ("uniform", "log_uniform", "choice", "int_uniform")
_TOP_KEYS = {"name", "description", "scenario", "estimators", "design", "report", "features"}
_SCENARIO_KEYS = {"builtin", "model", "quick", "t_end", "sample_period", "x0", "events",
                  "event_labels", "noisy_signals", "inputs", "theta", "setup", "fields",
                  "axes"}
#: Signal-family estimators a sweep can run (one compiled replay per run); the EKF is
#: discrete and left to ``compare``.
SIGNAL_SWEEPABLE = ("highorder_hopfield", "highorder_hopfield_exact",
                    "highorder_hopfield_moving", "nonlinear_gradient")
_ESTIMATOR_KEYS = {"estimator", "grid", "random", "samples"}
_DESIGN_KEYS = {"seeds", "quick_seeds", "snr_db", "initial_error", "random_seed", "chunk_size"}
# Pseudo-hyperparameters that are translated into a constructor keyword.
DERIVED = {"centre_gain": ("hopfield", "filtered_hopfield")}
#: Most runs a design may expand to (about 600 bytes and 90 µs each to expand, before any
#: computation); larger studies are split into several designs.
MAX_RUNS = 500_000
# Settings a sweep sets itself (the start and the row label) or that are not settings.
_NOT_SWEEPABLE = {"theta0", "label", "lower", "upper", "model"}


def _canonical(obj: Any) -> str:
    """JSON with sorted keys; floats by repr (round-trips exactly), inf as Infinity."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)


def run_id(settings: Mapping[str, Any]) -> str:
    """16 hex digits of the SHA-256 of the canonical JSON of ``settings``."""
    return hashlib.sha256(_canonical(settings).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class EstimatorDesign:
    """One estimator entry: ``key`` labels its rows, ``method`` names the
    [`hopfield_id.estimators.registry.ESTIMATORS`][] entry it builds on."""

    key: str
    method: str
    fixed: dict[str, Any]
    grid: dict[str, list[Any]]
    random: dict[str, dict[str, Any]]
    samples: int

    def points(self, rng: np.random.Generator) -> list[dict[str, Any]]:
        """Grid product crossed with ``samples`` random draws (either may be empty)."""
        names = list(self.grid)
        grid_pts = [dict(zip(names, combo, strict=True))
                    for combo in itertools.product(*(self.grid[n] for n in names))]
        if not self.random:
            return grid_pts
        draws = []
        for _ in range(self.samples):
            draws.append({n: _draw(rng, spec) for n, spec in self.random.items()})
        return [{**g, **d} for g in grid_pts for d in draws]


def _draw(rng: np.random.Generator, spec: dict[str, Any]) -> Any:
    (kind, arg), = spec.items()
    if kind == "uniform":
        return float(rng.uniform(arg[0], arg[1]))
    if kind == "log_uniform":
        return float(np.exp(rng.uniform(np.log(arg[0]), np.log(arg[1]))))
    if kind == "int_uniform":
        return int(rng.integers(arg[0], arg[1], endpoint=True))
    return arg[int(rng.integers(len(arg)))]  # choice


@dataclass(frozen=True)
class Design:
    """A parsed sweep design (see the module docs).

    Attributes
    ----------
    scenario : dict
        Self-contained scenario specification (a model file is inlined as text), sent
        as-is to every worker; without its axes.
    estimators : tuple of EstimatorDesign
    seeds, snr_db, initial_error : tuple
        Common axes; ``snr_db = inf`` is noise free, ``initial_error`` is ``"nominal"``
        or the distance of the start from the truth in box half widths.
    scenario_axes : dict of str to list
        Axes over the settings of a setup scenario (`setups`); their product gives
        the scenario points, each with its own plant.
    features : dict of str to dict
        Per-run window statistics (`features`), one column each.
    """

    name: str
    description: str
    scenario: dict[str, Any]
    estimators: tuple[EstimatorDesign, ...]
    seeds: tuple[int, ...]
    snr_db: tuple[float, ...]
    initial_error: tuple[Any, ...]
    random_seed: int = 0
    chunk_size: int = 64
    report: str | None = None
    quick: bool = False
    source: str = "<dict>"
    raw: dict[str, Any] = field(default_factory=dict, repr=False)
    scenario_axes: dict[str, list[Any]] = field(default_factory=dict)
    features: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def axes(self) -> dict[str, list[str]]:
        """Varied hyperparameters of each estimator key (grid and random)."""
        return {e.key: [*e.grid, *e.random] for e in self.estimators}

    @property
    def scenario_key(self) -> str:
        """Hash of the scenario specification (part of every run id)."""
        return run_id(self.scenario)

    def describe(self) -> dict[str, Any]:
        """JSON-serialisable form (``design.json``)."""
        return {
            "name": self.name, "description": self.description, "source": self.source,
            "scenario": {k: v for k, v in self.scenario.items() if k != "model_text"},
            "estimators": [{"key": e.key, "method": e.method, "fixed": e.fixed,
                            "grid": e.grid, "random": e.random, "samples": e.samples}
                           for e in self.estimators],
            "seeds": list(self.seeds), "snr_db": [_json_float(v) for v in self.snr_db],
            "initial_error": list(self.initial_error), "random_seed": self.random_seed,
            "chunk_size": self.chunk_size, "report": self.report, "quick": self.quick,
            "format": FORMAT,
            **({"scenario_axes": self.scenario_axes} if self.scenario_axes else {}),
            **({"features": self.features} if self.features else {}),
        }


def design_hash(design: Design) -> str:
    """16 hex digits identifying everything of ``design`` that decides its runs (not its
    name, description, file or chunk size): recorded in every part file and table row, so a resumed
    sweep can tell its own results from anyone else's whatever the file names say."""
    described = json.loads(json.dumps(design.describe()))  # tuples and lists alike
    # The chunk size groups runs for computing, and decides none of their numbers.
    ignored = {*NEUTRAL_KEYS, "chunk_size"}
    return run_id({**{k: v for k, v in described.items() if k not in ignored},
                   "scenario_key": design.scenario_key})


def _json_float(v: float) -> float | str:
    return v if math.isfinite(v) else str(v)


@dataclass(frozen=True)
class Run:
    """One run: an estimator point on one record (scenario point, noise level, seed) from
    one start."""

    run_id: str
    index: int
    estimator: str
    method: str
    settings: dict[str, Any]
    varied: tuple[str, ...]
    snr_db: float
    seed: int
    initial_error: Any
    scenario_point: dict[str, float] = field(default_factory=dict)

    @property
    def record_key(self) -> tuple[float, int | None]:
        """Runs with equal keys (and scenario points) replay the same record (noise free:
        seed irrelevant)."""
        return (self.snr_db, self.seed if math.isfinite(self.snr_db) else None)

    @property
    def point_key(self) -> tuple[tuple[str, float], ...]:
        """The scenario point as a hashable key (empty without scenario axes)."""
        return tuple(self.scenario_point.items())


def expand(design: Design) -> list[Run]:
    """Every run of ``design``, in a fixed order (scenario point, noise, seed, start,
    estimator, point).

    Runs that share a record are adjacent, so consecutive chunks share records. The
    scenario point and the features enter a run's id only when the design has them, so
    the ids of designs without them are those of earlier versions.
    """
    from .setups import axis_points

    rng = np.random.default_rng(design.random_seed)
    points = {e.key: e.points(rng) for e in design.estimators}
    runs: list[Run] = []
    seen: set[str] = set()
    for where in axis_points(design.scenario_axes):
        for snr in design.snr_db:
            for seed in design.seeds:
                for ie in design.initial_error:
                    for e in design.estimators:
                        varied = tuple(sorted({*e.grid, *e.random}))
                        for p in points[e.key]:
                            settings = {**e.fixed, **p}
                            ident = {"format": FORMAT, "scenario": design.scenario_key,
                                     "method": e.method, "settings": settings,
                                     "snr_db": snr, "seed": seed, "initial_error": ie}
                            if where:
                                ident["scenario_point"] = where
                            if design.features:
                                ident["features"] = design.features
                            rid = run_id(ident)
                            if rid in seen:  # a grid listing a value twice
                                continue
                            seen.add(rid)
                            runs.append(Run(rid, len(runs), e.key, e.method, settings,
                                            varied, float(snr), int(seed), ie, dict(where)))
    return runs


# ---------------------------------------------------------------- parsing


def load_design(path: str | Path, *, quick: bool = False) -> Design:
    """Parse a ``SWEEP.toml`` file (a model file it names is read relative to it);
    ``quick`` as in [`design_from_dict`][hopfield_id.studies.sweep.design_from_dict].

    Raises
    ------
    SettingError
        The file cannot be read, is too large, nests too deep, is not valid TOML, holds
        an integer beyond 64 bits (the message names the file and line) or does not
        describe a valid design.
    """
    path = Path(path)
    try:
        document = load_toml(path, what="sweep file")
    except OSError as exc:
        raise SettingError(f"cannot read the sweep file {path}: {exc.strerror or exc}") from exc
    except ModelFileError as exc:
        # A sweep file's problems are SettingErrors; the located message is kept.
        raise SettingError(str(exc)) from None
    return design_from_dict(document.data, base_dir=path.parent, source=str(path),
                            quick=quick, document=document)


def _err(source: str, where: str, reason: str, line: int | None = None) -> SettingError:
    at = f"{source}:{line}" if line is not None else source
    return SettingError(f"{at}: {where}: {reason}")


def _check_keys(d: Mapping[str, Any], allowed: set[str], source: str, where: str,
                path: tuple[str, ...] = (), document: TomlDocument | None = None) -> None:
    """Refuse keys of ``d`` (the table at ``path``) not in ``allowed``, at the line of the
    first when ``document`` is given, with the nearest allowed key."""
    import difflib

    unknown = sorted(set(d) - allowed, key=list(d).index)
    if unknown:
        near = difflib.get_close_matches(unknown[0], sorted(allowed), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        line = document.line(*path, unknown[0]) if document is not None else None
        raise _err(source, where, f"unknown key(s) {unknown}{hint}; allowed: "
                                  f"{sorted(allowed)}", line)


def _number_list(value: Any, source: str, where: str) -> list[Any]:
    if not isinstance(value, list) or not value:
        raise _err(source, where, f"must be a non-empty array, got {value!r}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float | str | list):
            raise _err(source, where, f"values must be numbers (or strings), got {v!r}")
    return value


def design_from_dict(doc: Mapping[str, Any], *, base_dir: str | Path = ".",
                     source: str = "<dict>", quick: bool = False,
                     document: TomlDocument | None = None) -> Design:
    """Build a [`Design`][hopfield_id.studies.sweep.Design] from the parsed TOML document.

    ``quick=True`` forces the scenario's shortened version (``scenario.quick``) and
    uses ``design.quick_seeds`` instead of ``design.seeds`` when given. ``document``
    (from `load_toml`) locates unknown keys at their
    line.
    """
    _check_keys(doc, _TOP_KEYS, source, "top level", (), document)
    for key in ("scenario", "estimators"):
        if key not in doc:
            raise _err(source, "top level", f"missing [{key}]")
    scenario, axes = _scenario_spec(doc["scenario"], Path(base_dir), source, quick, document)
    from .features import parse_features

    features = parse_features(doc.get("features", {}), source)
    ests = doc["estimators"]
    if not isinstance(ests, dict) or not ests:
        raise _err(source, "[estimators]", "give at least one [estimators.NAME] table")
    estimators = tuple(_estimator(k, v, source, document) for k, v in ests.items())
    d = doc.get("design", {})
    _check_keys(d, _DESIGN_KEYS, source, "[design]", ("design",), document)
    seeds = d.get("quick_seeds", d.get("seeds", [0])) if quick else d.get("seeds", [0])
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if seeds < 1:
            raise _err(source, "design.seeds", f"must be >= 1 (a count) or a list; got {seeds}")
        if seeds > MAX_RUNS:  # before a list of that many seeds is made
            raise _err(source, "design.seeds", f"{seeds:,} seeds give more than the "
                                               f"{MAX_RUNS:,} runs one sweep holds; split it "
                                               "into several designs (e.g. by seed)")
        seeds = list(range(seeds))
    if not isinstance(seeds, list) or not seeds or not all(
            isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
        raise _err(source, "design.seeds", f"must be a count or a list of integers >= 0; "
                                           f"got {seeds!r}")
    snr = d.get("snr_db", [scenario.get("snr_db", math.inf)])
    snr = [float(v) for v in _number_list(snr, source, "design.snr_db")]
    if any(math.isnan(v) for v in snr):
        raise _err(source, "design.snr_db", "NaN is not a noise level (use inf for none)")
    ie = d.get("initial_error", ["nominal"])
    ie = _number_list(ie, source, "design.initial_error")
    for v in ie:
        if not (v == "nominal" or (isinstance(v, int | float) and math.isfinite(v) and v >= 0)):
            raise _err(source, "design.initial_error",
                       f"values must be \"nominal\" or a distance >= 0 in box half widths; "
                       f"got {v!r}")
    chunk = d.get("chunk_size", 64)
    if not isinstance(chunk, int) or chunk < 1:
        raise _err(source, "design.chunk_size", f"must be an integer >= 1; got {chunk!r}")
    rseed = d.get("random_seed", 0)
    if not isinstance(rseed, int) or rseed < 0:
        raise _err(source, "design.random_seed", f"must be an integer >= 0; got {rseed!r}")
    n_points = math.prod(len(v) for v in axes.values())
    n_estimator_points = sum(
        math.prod(len(v) for v in e.grid.values()) * (e.samples if e.random else 1)
        for e in estimators)
    total = n_points * len(snr) * len(seeds) * len(ie) * n_estimator_points
    if total > MAX_RUNS:
        raise _err(source, "[design]",
                   f"expands to {total:,} runs ({n_points} scenario points x {len(snr)} noise "
                   f"levels x {len(seeds)} seeds x {len(ie)} starts x {n_estimator_points} "
                   f"estimator points), more than the {MAX_RUNS:,} one sweep holds; split it "
                   "into several designs (e.g. by seed or estimator)")
    report = doc.get("report")
    if report is not None and report not in ("beta-study",):
        raise _err(source, "report", f"unknown report {report!r}; known: 'beta-study'")
    return Design(
        name=str(doc.get("name", Path(source).stem)),
        description=str(doc.get("description", "")),
        scenario=scenario, estimators=estimators, seeds=tuple(seeds), snr_db=tuple(snr),
        initial_error=tuple(float(v) if v != "nominal" else v for v in ie),
        random_seed=rseed, chunk_size=chunk, report=report, quick=quick, source=source,
        raw=dict(doc), scenario_axes=axes, features=features,
    )


def _estimator(key: str, table: Any, source: str,
               document: TomlDocument | None = None) -> EstimatorDesign:
    from ...estimators.registry import ESTIMATORS

    where = f"[estimators.{key}]"
    if not isinstance(table, dict):
        raise _err(source, where, "must be a table")
    method = table.get("estimator", key)
    if method not in ESTIMATORS:
        names = ", ".join(n for n, e in ESTIMATORS.items() if e.family == "regression")
        raise _err(source, where, f"unknown estimator {method!r}; choose from {names} "
                                  "(or set estimator = NAME)")
    if ESTIMATORS[method].family != "regression" and method not in SIGNAL_SWEEPABLE:
        raise _err(source, where, f"{method!r} is not a regression estimator; sweeps run "
                                  "the compiled regression estimators and "
                                  f"{', '.join(SIGNAL_SWEEPABLE)}")
    fixed = {k: v for k, v in table.items() if k not in _ESTIMATOR_KEYS}
    for bad in ("theta0", "label"):
        if bad in fixed:
            raise _err(source, where, f"{bad!r} is set by the sweep (initial_error, key)")
    grid = table.get("grid", {})
    random = table.get("random", {})
    if not isinstance(grid, dict) or not isinstance(random, dict):
        raise _err(source, where, "grid and random must be tables of hyperparameter = ...")
    grid = {k: _number_list(v, source, f"{where} grid.{k}") for k, v in grid.items()}
    for k, values in grid.items():
        # A varied setting is a numeric column of the table (and a plot axis).
        bad = [v for v in values
               if isinstance(v, bool) or not isinstance(v, int | float) or math.isnan(v)]
        if bad:
            raise _err(source, f"{where} grid.{k}", f"values must be numbers; got {bad[0]!r} "
                                                     "(set a text setting as a fixed key)")
    for k, spec in random.items():
        if not (isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in DISTRIBUTIONS):
            raise _err(source, f"{where} random.{k}",
                       f"must be one of {{{' | '.join(f'{d} = ...' for d in DISTRIBUTIONS)}}}; "
                       f"got {spec!r}")
        (kind, arg), = spec.items()
        if kind == "choice":
            _number_list(arg, source, f"{where} random.{k}.choice")
            if any(isinstance(v, bool) or not isinstance(v, int | float) for v in arg):
                raise _err(source, f"{where} random.{k}.choice",
                           f"values must be numbers; got {arg!r}")
        elif not (isinstance(arg, list) and len(arg) == 2
                  and all(isinstance(a, int | float) and not isinstance(a, bool)
                          and math.isfinite(a) for a in arg) and arg[0] < arg[1]):
            raise _err(source, f"{where} random.{k}.{kind}", f"must be [low, high] with "
                                                             f"low < high; got {arg!r}")
        elif kind == "log_uniform" and arg[0] <= 0:
            raise _err(source, f"{where} random.{k}.log_uniform", "bounds must be > 0")
    overlap = (set(grid) & set(random)) | (set(fixed) & (set(grid) | set(random)))
    if overlap:
        raise _err(source, where, f"{sorted(overlap)} appear in more than one of fixed, grid "
                                  "and random")
    samples = table.get("samples", 0)
    if random and (not isinstance(samples, int) or samples < 1):
        raise _err(source, where, "random needs samples = N (number of draws, >= 1)")
    known = {f.name for f in ESTIMATORS[method].cls.settings()} - _NOT_SWEEPABLE
    known |= {k for k, methods in DERIVED.items() if method in methods}
    unknown = sorted({*fixed, *grid, *random} - known - set(DERIVED))
    if unknown:
        first = unknown[0]
        sub = next((t for t, d in (("grid", grid), ("random", random)) if first in d), None)
        line = (document.line("estimators", key, *((sub,) if sub else ()), first)
                if document is not None else None)
        raise _err(source, where, f"{method} has no setting {unknown}; its settings are "
                                  f"{sorted(known)}", line)
    for k in {*fixed, *grid, *random} & set(DERIVED):
        if method not in DERIVED[k]:
            raise _err(source, where, f"{k!r} applies to {DERIVED[k]} only")
    if "centre_gain" in {*fixed, *grid, *random} and "beta" in {*fixed, *grid, *random}:
        raise _err(source, where, "give beta or centre_gain, not both")
    return EstimatorDesign(key, method, fixed, grid, random, int(samples) if random else 0)


def _scenario_spec(table: Any, base_dir: Path, source: str, quick: bool,
                   document: TomlDocument | None = None
                   ) -> tuple[dict[str, Any], dict[str, list[Any]]]:
    """The scenario specification (without axes) and the scenario axes."""
    from ..scenarios import SCENARIOS, scenario_from_spec
    from .setups import check_record_size

    if not isinstance(table, dict):
        raise _err(source, "[scenario]", "must be a table")
    _check_keys(table, _SCENARIO_KEYS, source, "[scenario]", ("scenario",), document)
    spec = dict(table)
    axes = spec.pop("axes", {})
    if quick:
        spec["quick"] = True
    if "setup" in spec:
        return _setup_spec(spec, axes, source), {k: list(v) for k, v in axes.items()}
    if axes or "fields" in spec:
        raise _err(source, "[scenario]", "axes and fields apply to setup scenarios "
                                         "(setup = NAME) only")
    if ("builtin" in spec) == ("model" in spec):
        raise _err(source, "[scenario]", "give exactly one of builtin = NAME or model = FILE, "
                                         "or setup = NAME")
    for key in ("t_end", "sample_period"):
        if key in spec and not (isinstance(spec[key], int | float) and spec[key] > 0):
            raise _err(source, f"scenario.{key}", f"must be a number > 0; got {spec[key]!r}")
    if "builtin" in spec:
        if spec["builtin"] not in SCENARIOS:
            raise _err(source, "scenario.builtin", f"unknown scenario {spec['builtin']!r}; "
                                                   f"choose one of {', '.join(SCENARIOS)}")
        extra = set(spec) - {"builtin", "quick", "t_end", "sample_period"}
        if extra:
            raise _err(source, "[scenario]", f"{sorted(extra)} apply to model-file scenarios "
                                             "only")
        check_record_size(scenario_from_spec(spec), source)
        return spec, {}
    if not isinstance(spec["model"], str):
        raise _err(source, "scenario.model", f"must be the path of a model file (a string); "
                                             f"got {spec['model']!r}")
    path = Path(spec["model"])
    if not path.is_absolute():
        path = base_dir / path
    try:
        spec["model_text"] = read_toml_text(path, what="model file")
    except OSError as exc:
        raise _err(source, "scenario.model", f"cannot read {path}: {exc}") from exc
    except ModelFileError as exc:
        raise _err(source, "scenario.model", str(exc)) from None
    spec["model"] = str(spec["model"])
    for key in ("inputs", "theta", "t_end", "sample_period", "x0"):
        if key not in spec:
            raise _err(source, "[scenario]", f"a model-file scenario needs {key}")
    if spec.get("quick"):
        raise _err(source, "scenario.quick", "model-file scenarios have no quick version; "
                                             "set t_end and sample_period")
    # Build once here so that mistakes are reported at parse time, not on a worker.
    check_record_size(scenario_from_spec(spec), source)
    return spec, {}



def _setup_spec(spec: dict[str, Any], axes: Any, source: str) -> dict[str, Any]:
    """Check a setup scenario (`setups`) and its axes."""
    from .setups import check_setup_spec

    extra = set(spec) - {"setup", "fields", "quick"}
    if extra:
        raise _err(source, "[scenario]", f"{sorted(extra)} do not apply to a setup scenario; "
                                         "set them in fields = {...}")
    if not isinstance(spec.get("fields", {}), dict):
        raise _err(source, "scenario.fields", "must be a table of field = value")
    if not isinstance(axes, dict):
        raise _err(source, "scenario.axes", "must be a table of field = [values]")
    for k, v in axes.items():
        _number_list(v, source, f"scenario.axes.{k}")
    try:
        check_setup_spec(spec, axes, source)
    except SettingError as exc:
        msg = str(exc)
        raise SettingError(msg if msg.startswith(source) else f"{source}: {msg}") from exc
    return spec


def chunks(runs: Sequence[Run], size: int) -> list[list[Run]]:
    """Consecutive slices of at most ``size`` runs (the expansion order keeps runs that
    share a record next to each other)."""
    out: list[list[Run]] = []
    cur: list[Run] = []
    for r in runs:
        if len(cur) >= size:
            out.append(cur)
            cur = []
        cur.append(r)
    if cur:
        out.append(cur)
    return out
