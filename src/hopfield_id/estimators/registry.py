"""One registry of estimators, by name: what ``estimate``, ``compare`` and ``sweep`` build.

Each [`EstimatorEntry`][hopfield_id.estimators.registry.EstimatorEntry] names an estimator class and
the one *main* setting a study
varies or tunes, with the comparison default and the tuning grid; every other setting is
either the class's own default or a study setting fixed here and reported in configs.
``entry.build(problem, value, **settings)`` builds the estimator for a
[`Problem`][hopfield_id.estimators.registry.Problem]
(the parameters' box, the start, the sample period and, for the signal family, the
model).

Settings that describe the data rather than choose the method (the sample period and
the number of outputs of [`BoxLeastSquares`][hopfield_id.estimators.BoxLeastSquares]) come from the
problem, like the box and the start, and are never user settings.

``recommended`` needs no tuning: its main setting is the memory in seconds, default
``inf`` (no forgetting, the value
[`recommended_estimator`][hopfield_id.estimators.recommended_estimator]
uses for ``memory=None``: all data since the last detected change), and ``compare --tune``
and sweeps vary it over [`MEMORY_GRID`][hopfield_id.estimators.registry.MEMORY_GRID], memories of
0.3 s to 30 s plus no forgetting
(for parameters that drift rather than jump).

The comparison defaults are deliberately plain: ``P0 = 10 I`` says "a few units of
uncertainty" for parameters of order 1-10, and a trace bound of ``1e4`` caps windup three
orders of magnitude above it. Grids hold values about a factor 3 apart: they choose the
order of magnitude, which is what decides a comparison, not the last digit.

Short aliases ([`ALIASES`][hopfield_id.estimators.registry.ALIASES]: ``kf`` for ``kalman``, ``cls``
for ``continuous_ls``,
``bgf`` for ``bounded_gain_forgetting``) are accepted wherever an estimator is named;
results use the entry's name.

Adding an estimator
-------------------
This is the one checklist; every other piece is derived from what it lists.

1. **The kernel** (regression family): ``step(hp, z, A, y, h) -> status`` (advance the
   state ``z`` in place by one sample held for ``h``; return ``_kernels.OK``, or
   ``_kernels.NONFINITE`` with ``z`` unchanged when the sample is not finite, or another
   status of ``_kernels`` with its message in ``_refusals.py``) and
   ``readout(hp, z, theta)``, jitted, in an ``estimators/_kernels*.py`` file (covered by
   the cache invalidation), plus one row ``Kernel(name, step, readout)`` in
   `hopfield_id.estimators._engine.KERNELS`: the row's index is the compiled
   switch's code (``kind``), and a fused one-output step and a vectorised batch are
   optional fields of the row. The signal family generates its loops per model
   (`_signal_kernels`) instead: its class sets ``_module`` and ``_expo``.
2. **The class**: a final ``@dataclass(frozen=True, kw_only=True, eq=False, repr=False)``
   subclass of [`AbstractEstimator`][hopfield_id.estimators.AbstractEstimator] with ``name``,
   ``kernel = _engine.kernel("<name>")`` (``kind`` is derived from it), every setting
   declared once with `setting`, every value it derives
   while it is built declared with `internal_field`,
   and the hooks ``_validate`` (check and normalise the settings with ``_set``, return the
   number of parameters), ``_pack`` (the float vector the step reads) and ``init``.
3. **The entry**: one [`EstimatorEntry`][hopfield_id.estimators.registry.EstimatorEntry] in
   [`ESTIMATORS`][hopfield_id.estimators.registry.ESTIMATORS] (main setting,
   comparison default, tuning grid). ``estimate``, ``compare``, sweeps,
   [`Stream`][hopfield_id.estimators.Stream] and
   [`OnlineEstimator`][hopfield_id.simulation.OnlineEstimator] then run it.
4. **What the tests and docs demand of a package estimator**: the class exported from
   [`hopfield_id.estimators`][] and `hopfield_id`; a page
   ``docs/estimators/<name>.md``; a NumPy reference of the kernel in
   ``tests/test_engine_reference.py``; a row in ``tests/test_estimator_table.py`` and in
   ``EVERY_METHOD`` of ``tests/test_estimate_cli.py``.

An estimator defined outside the package needs steps 1-3 only, in one place: a
`Kernel` of its own jitted functions (not a row of
``KERNELS``: it is compiled without the disk cache), its class and its entry
(``tests/test_toy_estimator.py`` is an example).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from ..errors import Arg, SettingError
from .base import AbstractEstimator, AbstractSignalEstimator, Family
from .continuous_ls import BoundedGainLS, ContinuousLS
from .ekf import ExtendedKalmanFilter
from .filtered_hopfield import FilteredHopfield
from .gradient import Gradient
from .highorder import HighOrderHopfield, NonlinearGradient
from .hopfield import Hopfield
from .kalman import KalmanFilter
from .nlms import NormalizedGradient
from .projected_rls import ProjectedRLS
from .recommended import BoxLeastSquares, outputs_of
from .rls import RecursiveLeastSquares
from .sliding_window import SlidingWindowLS

__all__ = ["ALIASES", "ESTIMATORS", "MEMORY_GRID", "P0", "PROBLEM_SETTINGS", "RATE_GRID",
           "TRACE_BOUND", "EstimatorEntry", "EstimatorRegistry", "Problem", "entries_for",
           "get_entry"]

#: Initial covariance of the least-squares family in comparisons.
P0 = 10.0
#: Trace bound of RLS and continuous LS in comparisons.
TRACE_BOUND = 1e4
#: Grid of the forgetting rates of ``continuous_ls`` and ``bounded_gain_forgetting`` [1/s]
#: (memories of 3 ms to 30 s).
RATE_GRID = (0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0)
#: Grid of the memory of ``recommended`` [s]; inf is no forgetting (its default).
MEMORY_GRID = (0.3, 1.0, 3.0, 10.0, 30.0, math.inf)
_RLS_GRID = (0.98, 0.99, 0.995, 0.999, 0.9995, 0.9999, 0.99999)
#: Settings an entry takes from the ``Problem``, never from the user.
PROBLEM_SETTINGS = ("lower", "upper", "theta0", "model", "sample_period", "outputs")
_BETA_GRID_SIGNALS = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0)
_EKF_GRID = (1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3)
_EKF_GRID_SIGNALS = (1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)


@dataclass(frozen=True)
class Problem:
    """What an estimator is built for.

    Attributes
    ----------
    model : object
        The model (a [`GrayBoxModel`][hopfield_id.model.GrayBoxModel] or any model with the same
        regression interface); the signal family is generated from it.
    lower, upper : ndarray (n,)
        The box the true parameters stay in.
    theta0 : ndarray (n,)
        The start (nominal values unless a study says otherwise).
    sample_period : float
        Seconds between samples (converts settings given in seconds).
    settings : mapping of str to mapping
        Fixed study settings by entry name, overriding the entry's own (e.g. the Taylor
        order of a reproduction).
    """

    model: Any
    lower: np.ndarray
    upper: np.ndarray
    theta0: np.ndarray
    sample_period: float
    settings: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    @property
    def half_width(self) -> np.ndarray:
        """Box half widths $d$."""
        return 0.5 * (np.asarray(self.upper, float) - np.asarray(self.lower, float))

    @property
    def outputs(self) -> int:
        """Outputs per regression sample of the model (its regressed equations)."""
        return outputs_of(self.model)


@dataclass(frozen=True)
class EstimatorEntry:
    """One estimator by name.

    Attributes
    ----------
    name : str
        Name on the command line and in results.
    cls : type
        The estimator class.
    main : str
        The main setting (the one ``compare --tune`` and sweeps vary; required by
        ``estimate``).
    default : float
        Its value in a comparison without tuning (``inf`` for no forgetting).
    grid : tuple of float
        Values ``compare --tune`` tries.
    unit : str
        Unit of the main setting.
    summary : str
        One line for help texts.
    identity : dict
        Settings that make this entry what it is (e.g. ``variant="exact"``), applied
        wherever it is built.
    study : dict
        Settings fixed for comparisons and sweeps (reported in their configs).
    cli_defaults : dict
        Safe defaults ``estimate`` uses for settings the class leaves to the caller
        (e.g. a large initial covariance, "little trust in the start").
    """

    name: str
    cls: type[AbstractEstimator] | type[AbstractSignalEstimator]
    main: str
    default: float
    grid: tuple[float, ...]
    unit: str
    summary: str
    identity: Mapping[str, Any] = field(default_factory=dict)
    study: Mapping[str, Any] = field(default_factory=dict)
    cli_defaults: Mapping[str, Any] = field(default_factory=dict)

    @property
    def family(self) -> Family:
        """``"regression"`` or ``"signals"`` (the class's family)."""
        return self.cls.family

    @property
    def bounded(self) -> bool:
        """Whether the estimates stay in the box (a class-level fact of the estimator)."""
        return "lower" in self.setting_names

    @property
    def setting_names(self) -> tuple[str, ...]:
        """The class's declared settings."""
        return tuple(f.name for f in self.cls.settings())

    @property
    def user_settings(self) -> tuple[str, ...]:
        """The settings a user may give (not those of
        [`PROBLEM_SETTINGS`][hopfield_id.estimators.registry.PROBLEM_SETTINGS]: the
        problem's box, start, model, sample period and outputs; not the entry's
        identity)."""
        return tuple(n for n in self.setting_names
                     if n not in PROBLEM_SETTINGS and n not in self.identity)

    def problem_arguments(self, problem: Problem) -> dict[str, Any]:
        """The arguments that come from the problem: the model (signal family), the box
        (bounded estimators), the start, and the sample period and number of outputs
        for estimators that declare them."""
        out: dict[str, Any] = {"theta0": problem.theta0}
        if self.family == "signals":
            out["model"] = problem.model
        if self.bounded:
            out.update(lower=problem.lower, upper=problem.upper)
        names = self.setting_names
        if "sample_period" in names:
            out["sample_period"] = problem.sample_period
        if "outputs" in names:
            out["outputs"] = problem.outputs
        return out

    def build(self, problem: Problem, value: float | None = None,
              **settings: Any) -> AbstractEstimator | AbstractSignalEstimator:
        """The estimator for ``problem`` as compared and swept: main setting ``value``
        (default [`default`][hopfield_id.estimators.registry.EstimatorEntry.default]), the entry's
        study settings, the problem's settings,
        then ``settings``, in increasing precedence."""
        main = self.default if value is None else float(value)
        kwargs = {**self.study, **self._from_problem(problem), **settings}
        kwargs.update(self._main(problem, main))
        return self._make(problem, kwargs)

    def build_from(self, problem: Problem, settings: Mapping[str, Any]
                   ) -> AbstractEstimator | AbstractSignalEstimator:
        """The estimator for ``problem`` from user settings (``estimate``): the class's own
        defaults and [`cli_defaults`][hopfield_id.estimators.registry.EstimatorEntry.cli_defaults]
        fill what is not given; settings that decide the
        result and have neither must be given.

        Raises
        ------
        SettingError
            A required setting is missing (the message names it), or a setting is not
            one of this estimator's.
        """
        allowed = set(self.user_settings)
        unknown = sorted(set(settings) - allowed)
        if unknown:
            raise SettingError(f"estimator {self.name!r} has no setting "
                               f"{', '.join(unknown)}; its settings are "
                               f"{', '.join(sorted(allowed))}")
        kwargs = {**self.cli_defaults, **settings}
        required = [f.name for f in self.cls.settings()
                    if f.default is dataclasses.MISSING and f.name in allowed
                    and f.name not in kwargs]
        if required:
            names: list[str | Arg] = [Arg(required[0])]
            for name in required[1:]:
                names += [", ", Arg(name)]
            raise SettingError(f"estimator {self.name!r} needs ", *names, " (no default: "
                               "these settings decide the result)")
        return self._make(problem, kwargs)

    def _from_problem(self, problem: Problem) -> dict[str, Any]:
        return dict(problem.settings.get(self.name, {}))

    def _main(self, problem: Problem, value: float) -> dict[str, Any]:
        if self.main == "window_seconds":
            return {"window_length": max(problem.model.n_parameters,
                                         round(value / problem.sample_period))}
        if self.main == "gain_scale":
            return {"gain": value * problem.half_width**2}
        return {self.main: value}

    def _make(self, problem: Problem, kwargs: dict[str, Any]) -> Any:
        args = {**self.problem_arguments(problem), **kwargs, **self.identity}
        args.setdefault("label", self.name)
        model = args.pop("model", None)
        return self.cls(model, **args) if model is not None else self.cls(**args)


_RLS_CLI = {"initial_covariance": 1e4, "covariance_bound": None}

class EstimatorRegistry(Mapping[str, EstimatorEntry]):
    """The entries by name; an alias ([`ALIASES`][hopfield_id.estimators.registry.ALIASES]) finds
    its entry too.

    Iteration, ``len``, ``keys()`` and ``items()`` give every entry once, under its name;
    lookups and ``in`` accept the aliases as well.
    """

    def __init__(self, entries: Sequence[EstimatorEntry], aliases: Mapping[str, str]
                 ) -> None:
        self._entries = {e.name: e for e in entries}
        if len(self._entries) != len(entries):
            raise ValueError("two registry entries share a name")
        clash = sorted(set(aliases) & set(self._entries))
        unknown = sorted(set(aliases.values()) - set(self._entries))
        if clash or unknown:
            raise ValueError(f"aliases {clash} name entries, or alias targets {unknown} "
                             "are no entries")
        self._aliases = dict(aliases)

    def canonical(self, name: str) -> str:
        """The entry name ``name`` stands for (itself unless it is an alias)."""
        return self._aliases.get(name, name)

    def __getitem__(self, name: str) -> EstimatorEntry:
        return self._entries[self._aliases.get(name, name)]

    def __contains__(self, name: object) -> bool:
        return name in self._entries or name in self._aliases

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)


#: Short aliases of entries, accepted wherever an estimator is named (the library, the
#: CLI, ``compare``, sweeps); results use the entry's own name.
ALIASES: Mapping[str, str] = MappingProxyType({
    "cls": "continuous_ls",
    "bgf": "bounded_gain_forgetting",
    "kf": "kalman",
})

ESTIMATORS: EstimatorRegistry = EstimatorRegistry(
    [
        EstimatorEntry(
            "recommended", BoxLeastSquares, "memory", math.inf, MEMORY_GRID,
            "s (inf: no forgetting)",
            "the recommended bounded estimator: box-constrained least squares with a "
            "change test, no tuning"),
        EstimatorEntry(
            "hopfield", Hopfield, "beta", 1.0, (0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0), "",
            "the paper's Hopfield network (Eq. 4-8), bounded", study={"substeps": 4}),
        EstimatorEntry(
            "gradient", Gradient, "gain", 10.0,
            (0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0), "1/s",
            "the paper's gradient law (Eq. 3)"),
        EstimatorEntry(
            "rls", RecursiveLeastSquares, "forgetting_factor", 0.999, _RLS_GRID, "",
            "recursive least squares with forgetting",
            study={"initial_covariance": P0, "covariance_bound": TRACE_BOUND},
            cli_defaults=_RLS_CLI),
        EstimatorEntry(
            "projected_rls", ProjectedRLS, "forgetting_factor", 0.999, _RLS_GRID, "",
            "recursive least squares clipped onto the box, windup-protected, bounded",
            study={"initial_covariance": P0, "covariance_bound": TRACE_BOUND},
            cli_defaults=_RLS_CLI),
        EstimatorEntry(
            "kalman", KalmanFilter, "process_noise", 1e-6, _EKF_GRID,
            "per sample, x measurement_noise = 1", "Kalman filter, random-walk parameters",
            study={"measurement_noise": 1.0, "initial_covariance": P0},
            cli_defaults={"initial_covariance": 1e4}),
        EstimatorEntry(
            "nlms", NormalizedGradient, "adaptation_gain", 0.02,
            (0.0005, 0.002, 0.005, 0.02, 0.05, 0.2, 0.5), "", "normalised gradient (NLMS)",
            study={"normalization_bias": 1e-3}),
        EstimatorEntry(
            "sliding_window", SlidingWindowLS, "window_seconds", 1.0,
            (0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0), "s (converted to samples)",
            "least squares over a sliding window"),
        EstimatorEntry(
            "continuous_ls", ContinuousLS, "forgetting_rate", 1.0, RATE_GRID, "1/s",
            "continuous-time least squares, exponential forgetting",
            study={"initial_covariance": P0, "covariance_bound": TRACE_BOUND},
            cli_defaults=_RLS_CLI),
        EstimatorEntry(
            "bounded_gain_forgetting", BoundedGainLS, "max_forgetting_rate", 1.0, RATE_GRID, "1/s",
            "continuous-time least squares, bounded-gain forgetting",
            study={"gain_bound": 100.0 * P0, "initial_covariance": P0},
            cli_defaults={"initial_covariance": 1e4}),
        EstimatorEntry(
            "filtered_hopfield", FilteredHopfield, "beta", 0.03,
            (1e-6, 1e-5, 1e-4, 1e-3, 0.01, 0.1, 1.0, 10.0), "",
            "Hopfield network on filtered weights, bounded",
            study={"forgetting_rate": 1.0, "normalization_bias": 1.0, "substeps": 2}),
        EstimatorEntry(
            "ekf", ExtendedKalmanFilter, "process_noise", 1e-6, _EKF_GRID_SIGNALS,
            "per sample, x measurement_noise", "extended Kalman filter (any model)",
            study={"measurement_noise": 1.0, "initial_covariance": P0},
            cli_defaults={"initial_covariance": 1e4}),
        EstimatorEntry(
            "highorder_hopfield", HighOrderHopfield, "beta", 0.1, _BETA_GRID_SIGNALS, "",
            "high-order network on the Taylor energy at the nominal point, bounded",
            identity={"variant": "taylor"}, study={"order": 2}, cli_defaults={"order": 2}),
        EstimatorEntry(
            "highorder_hopfield_exact", HighOrderHopfield, "beta", 0.1, _BETA_GRID_SIGNALS,
            "", "high-order network on the exact squared error, bounded",
            identity={"variant": "exact"}),
        EstimatorEntry(
            "highorder_hopfield_moving", HighOrderHopfield, "beta", 0.1, _BETA_GRID_SIGNALS,
            "", "high-order network, Taylor energy re-expanded at the estimate, bounded",
            identity={"variant": "taylor", "expansion": "moving"}, study={"order": 2},
            cli_defaults={"order": 2}),
        EstimatorEntry(
            "nonlinear_gradient", NonlinearGradient, "gain_scale", 5.0,
            (0.3, 1.0, 3.0, 10.0, 30.0, 100.0),
            "1/s per squared box half width (gain_j = g d_j^2)",
            "gradient law on the exact error of a nonlinear model"),
    ],
    ALIASES,
)


def get_entry(name: str) -> EstimatorEntry:
    """The entry called ``name``; the error lists the known names."""
    try:
        return ESTIMATORS[name]
    except KeyError:
        raise SettingError(f"unknown estimator {name!r}; choose one of "
                           f"{', '.join(ESTIMATORS)} (or an alias: "
                           f"{', '.join(f'{a} for {e}' for a, e in ALIASES.items())})"
                           ) from None


def entries_for(affine: bool) -> dict[str, EstimatorEntry]:
    """The estimators that apply to a model: every entry for an affine model (the signal
    family handles affine models too), only the signal family otherwise."""
    return {k: e for k, e in ESTIMATORS.items() if affine or e.family == "signals"}
