"""Run several estimators on one scenario with fairly chosen settings, and score them.

Estimators come from the one registry ([`hopfield_id.estimators.registry.ESTIMATORS`][]):
each entry has a *main hyperparameter* with a comparison default and a small tuning grid;
every other setting is fixed by the entry (or by the scenario's study settings, e.g. the
Taylor order of ``nonlip``) and reported in ``config.json``.

Which names apply depends on the scenario's model
([`estimators_for`][hopfield_id.studies.comparison.estimators_for]): every entry
on an affine model (the manipulator scenarios), only the signal family
(``highorder_hopfield``, ``highorder_hopfield_exact``, ``highorder_hopfield_moving``,
``nonlinear_gradient``, ``ekf``) on a model not linear in its parameters (``nonlip``),
where those networks take the reproduction's settings, so an untuned ``compare nonlip``
runs exactly the reproduction's estimators.

The prediction error of every estimator is a priori: $A_k\\hat\\theta_k - y_k$ for
regression estimators, $f(x_k, u_k, \\hat\\theta_k) - \\dot x_k$ (predicted minus
measured derivative) for signal estimators; on an affine model the two coincide.

Tuning (``tune=True``) evaluates each grid value on a separate record of the same
scenario (noise seed ``seed + 1``, input started a quarter period later, so the
evaluation record is never seen) and keeps the value minimising

$$
J = \\frac{1}{n}\\sum_j \\frac{\\mathrm{RMS}_t(\\hat\\theta_j - \\theta_j)}{d_j},
$$

the RMS parameter error over the whole record normalised by the box half width
$d_j$. Grids are small on purpose (values a factor ~3 apart): they choose the
order of magnitude, which is what decides a comparison, not the last digit. They are wide
enough that the chosen value is interior on every built-in scenario unless the objective
keeps improving towards a limit (documented in ``docs/baselines.md``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ..data.record import Record
from ..errors import DataError, SettingError
from ..estimators.base import EstimatorRun
from ..estimators.registry import ESTIMATORS, EstimatorEntry, entries_for
from ..model.graybox import GrayBoxModel
from ..progress import tracking
from ..signals import Gated, Multisine, Shifted
from ..simulation.estimation import replay
from ..simulation.results import EstimationResult, output_names, predicted_outputs
from . import metrics as mx
from .diagnostics import Diagnostics, diagnose
from .scenarios import Scenario

__all__ = ["DEFAULT_ESTIMATORS", "DEFAULT_SIGNAL_ESTIMATORS", "ComparisonResult",
           "EstimatorScore", "compare", "default_estimators", "estimators_for", "objective",
           "score"]

#: Estimators compared when none are named, on a model affine in its parameters: the
#: recommended estimator first, then the paper's network and the baselines
#: (``projected_rls`` is available by name).
DEFAULT_ESTIMATORS = ("recommended", "hopfield", "gradient", "rls", "kalman", "nlms",
                      "sliding_window", "continuous_ls", "bounded_gain_forgetting",
                      "filtered_hopfield")
#: The same on a model not linear in its parameters (``nonlip``): the signal family.
DEFAULT_SIGNAL_ESTIMATORS = ("highorder_hopfield", "highorder_hopfield_exact",
                             "highorder_hopfield_moving", "nonlinear_gradient", "ekf")


def estimators_for(scenario: Scenario) -> dict[str, EstimatorEntry]:
    """The estimator names available on ``scenario``: every registry entry for an affine
    gray-box model, the signal family for one not affine in its parameters, the regression
    family for a model with a numeric regression only (a robot: the signal family needs
    symbolic equations)."""
    if not isinstance(scenario.model, GrayBoxModel):
        return {k: e for k, e in entries_for(True).items() if e.family == "regression"}
    return entries_for(scenario.model.is_affine)


def default_estimators(scenario: Scenario) -> tuple[str, ...]:
    """Estimators compared when none are named."""
    return DEFAULT_ESTIMATORS if scenario.model.is_affine else DEFAULT_SIGNAL_ESTIMATORS


def _check_names(scenario: Scenario, names: Sequence[str]) -> dict[str, EstimatorEntry]:
    if not names:
        raise SettingError("give at least one estimator")
    available = estimators_for(scenario)
    missing = [n for n in names if n not in available]
    if not missing:
        return available
    if not scenario.model.is_affine:
        regression = [n for n in missing if n in ESTIMATORS]
        if regression:
            raise SettingError(
                f"scenario {scenario.name!r} is not linear in its parameters, so there is no "
                f"regression y = A theta for {', '.join(regression)}; estimators available "
                f"on {scenario.name!r}: {', '.join(available)}"
            )
    signal = [n for n in missing if n in ESTIMATORS]
    if signal and not isinstance(scenario.model, GrayBoxModel):
        raise SettingError(
            f"estimator(s) {', '.join(signal)} need a gray-box model's symbolic equations, "
            f"and scenario {scenario.name!r} has a numeric regression only (a robot); "
            f"choose from {', '.join(available)}"
        )
    raise SettingError(
        f"unknown estimator(s) {', '.join(missing)} for scenario {scenario.name!r}; "
        f"choose from {', '.join(available)}"
    )


def _run(est: Any, rec: Record) -> EstimatorRun:
    """One estimator through the pipeline's replay (the family decides what it sees)."""
    return replay({"run": est}, rec).estimates["run"]


def objective(run: EstimatorRun, rec: Record, scenario: Scenario) -> float:
    """Tuning objective J (module docs); inf when the run is not finite."""
    if not np.all(np.isfinite(run.theta)):
        return math.inf
    d = 0.5 * (scenario.upper - scenario.lower)
    rms = np.sqrt(np.mean((run.theta - rec.theta) ** 2, axis=0))
    return float(np.mean(rms / d))


@dataclass(frozen=True)
class EstimatorScore:
    """One estimator's metrics on a comparison's record (see
    [`score`][hopfield_id.studies.comparison.score]).

    Attributes
    ----------
    estimator : str
        The estimator's name.
    parameter_names : tuple of str
    rms : tuple of tuple of float
        ``rms[i][j]``: RMS error of parameter ``j`` over segment ``i`` (segment 0 starts
        at t = 0, segment i at event i).
    settling_s : tuple of float
        Per event (event 0 is the start): seconds until every estimate stays within
        ±5 % of its true value to the end of the segment (nan: not settled).
    overshoot_pct : tuple of float
        Per event: largest overshoot past the new value, in % of the distance to go.
    iae_prediction : float
        $\\int \\sum_i |e_i| \\, dt$ of the prediction error.
    saturation_fraction : float
        Share of samples with any estimate within 2 % (of the box width) of the box.
    final_abs_error_max : float
        Largest absolute error of the last estimate.
    us_per_update : float
        Microseconds per sample (best of the timing repeats).
    """

    estimator: str
    parameter_names: tuple[str, ...]
    rms: tuple[tuple[float, ...], ...]
    settling_s: tuple[float, ...]
    overshoot_pct: tuple[float, ...]
    iae_prediction: float
    saturation_fraction: float
    final_abs_error_max: float
    us_per_update: float

    def row(self) -> dict[str, Any]:
        """The flat row of ``metrics.csv``: ``estimator``, ``rms_seg{i}_{parameter}``,
        ``settling_s_ev{i}`` and ``overshoot_pct_ev{i}`` per event, then the scalars."""
        row: dict[str, Any] = {"estimator": self.estimator}
        for i, values in enumerate(self.rms):
            for p, v in zip(self.parameter_names, values, strict=True):
                row[f"rms_seg{i}_{p}"] = v
        for i, (settling, overshoot) in enumerate(zip(self.settling_s, self.overshoot_pct,
                                                      strict=True)):
            row[f"settling_s_ev{i}"] = settling
            row[f"overshoot_pct_ev{i}"] = overshoot
        row.update(iae_prediction=self.iae_prediction,
                   saturation_fraction=self.saturation_fraction,
                   final_abs_error_max=self.final_abs_error_max,
                   us_per_update=self.us_per_update)
        return row


@dataclass(frozen=True)
class ComparisonResult:
    """Outcome of [`compare`][hopfield_id.studies.comparison.compare].

    Attributes
    ----------
    scenario : Scenario
    record : Record
        The evaluation record.
    runs : dict of str to EstimatorRun
    estimators : dict of str to estimator
    specs : dict of str to EstimatorEntry
        The registry entry each estimator was built from (main setting, grid).
    chosen : dict of str to float
        Main hyperparameter of each estimator.
    tuning : dict of str to dict
        Grid and objective values when tuned.
    us_per_update : dict of str to float
    metrics : tuple of EstimatorScore
        One per estimator, in the order compared
        ([`to_pandas`][hopfield_id.studies.comparison.ComparisonResult.to_pandas] is their table).
    diagnostics : Diagnostics or None
        Identifiability of the evaluation record and each estimator's uncertainty and
        saturation ([`hopfield_id.studies.diagnostics.diagnose`][]).
    """

    @property
    def estimation(self) -> EstimationResult:
        """The runs as the pipeline's named result (``to_dataframe()`` with named
        columns, predicted outputs of the signal family)."""
        outputs = {name: predicted_outputs(self.scenario.model, self.record.signals, run.theta)
                   for name, run in self.runs.items()
                   if self.estimators[name].family == "signals"}
        return EstimationResult(record=self.record, estimates=self.runs, outputs=outputs)

    scenario: Scenario
    record: Record
    runs: dict[str, EstimatorRun]
    estimators: dict[str, Any]
    specs: dict[str, EstimatorEntry]
    chosen: dict[str, float]
    tuning: dict[str, dict[str, Any]]
    us_per_update: dict[str, float]
    metrics: tuple[EstimatorScore, ...]
    diagnostics: Diagnostics | None = None

    def score_of(self, name: str) -> EstimatorScore:
        """The metrics of estimator ``name``."""
        for m in self.metrics:
            if m.estimator == name:
                return m
        raise SettingError(f"no estimator {name!r} in this comparison; compared: "
                           f"{', '.join(m.estimator for m in self.metrics)}")

    def to_pandas(self) -> pd.DataFrame:
        """The metrics, one row per estimator: the columns of ``metrics.csv``
        ([`EstimatorScore.row`][hopfield_id.studies.comparison.EstimatorScore.row]). The runs over
        time are
        ``self.estimation.to_pandas()``."""
        return pd.DataFrame([m.row() for m in self.metrics])

    to_dataframe = to_pandas


def _time_run(est: Any, rec: Record, repeats: int, bar: Any) -> tuple[EstimatorRun, float]:
    run = _run(est, rec)  # also compiles / loads the cache
    bar.update(1, f"evaluating {est.label}")
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        _run(est, rec)
        best = min(best, time.perf_counter() - t0)
        bar.update(1, f"timing {est.label}")
    return run, 1e6 * best / rec.t.size


def check_seed(seed: Any) -> None:
    """Refuse a noise seed NumPy cannot take (``SettingError``): an integer >= 0."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise SettingError(f"seed must be an integer >= 0 (a NumPy random seed), got "
                           f"{seed!r}")


def compare(
    scenario: Scenario,
    names: Sequence[str],
    *,
    tune: bool = False,
    seed: int = 0,
    timing_repeats: int = 3,
    progress: Any = None,
) -> ComparisonResult:
    """Run the named estimators on one record of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
    names : sequence of str
        Keys of [`estimators_for`][hopfield_id.studies.comparison.estimators_for] ``(scenario)``, or
        their aliases
        ([`ALIASES`][hopfield_id.estimators.registry.ALIASES]; results use the keys).
    tune : bool
        Choose each main hyperparameter on a separate record first.
    seed : int
        Noise seed of the evaluation record (tuning uses ``seed + 1`` and a shifted input).
    timing_repeats : int
        Timed replays per estimator (the best is reported, in µs per update).
    progress : bool, text stream or Progress, optional
        Report progress, one unit per replay ([`hopfield_id.progress.tracking`][]):
        ``True`` for a bar with an ETA on a terminal and a line every 5 s in a log.
    """
    check_seed(seed)
    names = [ESTIMATORS.canonical(n) for n in names]
    registry = _check_names(scenario, names)
    # one unit per replay, and one for the diagnostics (about a replay's cost)
    replays = len(names) * (1 + timing_repeats) + 1 + (
        sum(len(registry[n].grid) for n in names) if tune else 0)
    with tracking(progress, replays, f"compare {scenario.name}", unit="replay") as bar:
        return _compare(scenario, names, registry, tune, seed, timing_repeats, bar)


def _compare(scenario: Scenario, names: Sequence[str], registry: dict[str, EstimatorEntry],
             tune: bool, seed: int, timing_repeats: int, bar: Any) -> ComparisonResult:
    problem = scenario.problem()
    chosen: dict[str, float] = {}
    tuning: dict[str, dict[str, Any]] = {}
    if tune:
        period = _input_period(scenario)
        bar.set_note("simulating the tuning record")
        trec = scenario.record(seed + 1, input_shift=0.25 * period)
        for name in names:
            spec = registry[name]
            scores = []
            for v in spec.grid:
                try:
                    run = _run(spec.build(problem, v), trec)
                    scores.append(objective(run, trec, scenario))
                except DataError:
                    scores.append(math.inf)
                bar.update(1, f"tuning {name}: {spec.main} = {v:g}")
            k = int(np.argmin(scores))
            chosen[name] = spec.grid[k]
            tuning[name] = {"parameter": spec.main, "grid": list(spec.grid),
                            "objective": [v if math.isfinite(v) else None for v in scores],
                            "chosen": spec.grid[k],
                            "tuning_seed": seed + 1, "input_shift_s": 0.25 * period}
    else:
        chosen = {name: registry[name].default for name in names}
    bar.set_note("simulating the evaluation record")
    rec = scenario.record(seed)
    runs: dict[str, EstimatorRun] = {}
    ests: dict[str, Any] = {}
    cost: dict[str, float] = {}
    pnames, onames = tuple(scenario.parameter_names), output_names(scenario.model)
    for name in names:
        spec = registry[name]
        est = spec.build(problem, chosen[name])
        ests[name] = est
        run, cost[name] = _time_run(est, rec, timing_repeats, bar)
        runs[name] = run.with_names(pnames, onames)
    rows = tuple(score(name, runs[name], rec, scenario, cost[name]) for name in names)
    specs = {name: registry[name] for name in names}
    bar.set_note("identifiability and uncertainty")
    diagnostics = diagnose(rec, runs, ests)
    bar.update(1)
    return ComparisonResult(scenario, rec, runs, ests, specs, chosen, tuning, cost, rows,
                            diagnostics)


def _input_period(scenario: Scenario) -> float:
    """Common period of the scenario's multisine (for a tuning shift); 10 s if unknown."""
    sig = next(iter(scenario.input_factory(0.0).values()))
    while isinstance(sig, Shifted | Gated):
        sig = sig.signal
    if isinstance(sig, Multisine):
        return 1.0 / min(sig.frequencies)
    return 10.0


def score(name: str, run: EstimatorRun, rec: Record, scenario: Scenario,
          us_per_update: float) -> EstimatorScore:
    """The metrics of ``run`` on ``rec`` (see
    [`EstimatorScore`][hopfield_id.studies.comparison.EstimatorScore])."""
    t = rec.t
    bounds = mx.segment_bounds(t, scenario.events)
    rms = mx.segment_rms(run.theta, rec.theta, t, scenario.events)
    floor = mx.band_scale(rec.theta)
    settling = tuple(float(mx.settling_time(run.theta, rec.theta, t, a, b, band=0.05,
                                            floor=floor)) for a, b in bounds)
    overshoot = tuple(float(100.0 * mx.overshoot(run.theta, rec.theta, a, b))
                      for a, b in bounds)
    return EstimatorScore(
        estimator=name,
        parameter_names=tuple(scenario.parameter_names),
        rms=tuple(tuple(float(v) for v in rms[i]) for i in range(len(bounds))),
        settling_s=settling,
        overshoot_pct=overshoot,
        iae_prediction=mx.integral_abs_error(run.prediction_error, scenario.sample_period),
        saturation_fraction=mx.saturation_fraction(run.theta, scenario.lower,
                                                   scenario.upper),
        final_abs_error_max=float(np.max(np.abs(run.theta[-1] - rec.theta[-1]))),
        us_per_update=us_per_update)
