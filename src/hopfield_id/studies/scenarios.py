"""Scenarios for studies: a plant, its true parameters over time, an input, measurement
noise and the events that split the record into segments.

Built-in scenarios (``get_scenario(name, quick=...)``); all but ``nonlip`` are built on
the single-link manipulator of the paper's Section 5.1
([`ManipulatorSetup`][hopfield_id.studies.scenarios.ManipulatorSetup] holds
its physical constants, the input and the box):

``manipulator``
    The paper's experiment: Schroeder 3-sine torque, the transported mass doubles at
    15 s (θ2 and θ3 halve), noise free.
``manipulator-noise`` / ``manipulator-noise10``
    The same with additive white Gaussian noise on every measured plant signal
    (x, ẋ, ẍ; the commanded torque u is known exactly) at 30 dB / 10 dB SNR against each
    signal's own power. Noise in the regressor (sin x, ẋ) makes least squares biased
    (errors in variables); this is intended, it is what measured data do.
``manipulator-drift``
    No abrupt change: the viscous friction grows linearly, θ2 ramps from its initial
    value to twice it between 10 s and 25 s (joint warming up), then stays.
``windup``
    Excitation stops: the torque is zero from 5 s to 45 s, the pendulum comes to rest so
    the whole regressor (sin x, ẋ, u) decays to zero; the mass doubles at 25 s while
    nothing is excited, and the torque returns at 45 s. Tests covariance windup and
    recovery.
``nonlip``
    The paper's Section 5.2: Eq. 11, $\\dot x = u + x\\theta_1 e^{\\theta_2 x}$, not
    linear in $\\theta_2$; both parameters change at 20 s
    ([`NonlipSetup`][hopfield_id.studies.scenarios.NonlipSetup]),
    noise free. The model has no linear regression: only signal-family estimators apply.

A record is produced by [`Scenario.record`][hopfield_id.studies.scenarios.Scenario.record] for a
seed through the one pipeline
([`simulate_plant`][hopfield_id.simulation.simulate_plant] then
`measure`). The seed draws the noise; ``input_shift``
starts the input at another point of its period so that tuning
([`hopfield_id.studies.comparison`][]) never sees the evaluation record even when there
is no noise. The paper's reproductions (`hopfield_id.paper`) build on the same
setups.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..data.record import Record
from ..errors import SettingError
from ..estimators.registry import Problem
from ..model.builtin import get_model
from ..model.graybox import GrayBoxModel
from ..model.tomlfile import TomlDocument
from ..signals import (
    PRBS,
    Chirp,
    Constant,
    Gated,
    Multisine,
    ParameterRamp,
    PiecewiseConstant,
    Ramp,
    Shifted,
    Signal,
    Sine,
    Step,
)
from ..simulation.measure import measure
from ..simulation.plant import PlantRecord, simulate_plant
from .robot_scenarios import ROBOT_SCENARIOS

__all__ = ["NONLIP_ESTIMATOR_SETTINGS", "SCENARIOS", "ManipulatorSetup", "NonlipSetup",
           "Scenario", "get_scenario", "load_scenario_file", "manipulator_scenario",
           "nonlip_scenario", "scenario_from_model_text", "scenario_from_spec",
           "schedule_from_spec", "signal_from_spec"]


@dataclass(frozen=True)
class ManipulatorSetup:
    """The single-link manipulator of the paper's Section 5.1: plant, input, box.

    Physical values are SI: g in m/s², l in m, v in N·m·s/rad, masses in kg, torque in
    N·m; ``*_nominal`` are the model's prior. The paper fixes only the initial deviation
    from nominal (0.89, 0.25, -0.29), the mass change at 15 s and the Schroeder 3-sine
    input; every other value is a choice explained in ``docs/manipulator.md``.
    """

    g: float = 9.81
    l_nominal: float = 1.0
    v_nominal: float = 1.0
    m_nominal: float = 1.0
    initial_deviation: tuple[float, float, float] = (0.89, 0.25, -0.29)
    mass_factor_after_change: float = 2.0
    change_time: float = 15.0
    input_frequencies_hz: tuple[float, float, float] = (0.25, 0.6, 1.3)
    input_amplitude: float = 4.0
    x0: tuple[float, float] = (0.0, 0.0)
    sample_period: float = 1e-3
    t_end: float = 30.0
    lower: tuple[float, float, float] = (-14.0, -3.0, 0.0)
    upper: tuple[float, float, float] = (-5.0, 1.0, 2.0)

    @property
    def theta_nominal(self) -> np.ndarray:
        """$\\theta_n$ from the nominal g, l, v, m."""
        ml2 = self.m_nominal * self.l_nominal**2
        return np.array([-self.g / self.l_nominal, -self.v_nominal / ml2, 1.0 / ml2])

    def true_parameters(self) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
        """True θ before and after the load change, and the physical values behind them.

        Before the change θ = θn + initial_deviation; this fixes the true l, m and v. At
        the change the transported mass is multiplied by ``mass_factor_after_change``;
        g, l, v stay, so θ1 = -g/l is unchanged and θ2, θ3 scale by 1/factor.
        """
        before = self.theta_nominal + np.asarray(self.initial_deviation)
        l_true = -self.g / before[0]
        m_true = 1.0 / (before[2] * l_true**2)
        v_true = -before[1] * m_true * l_true**2
        m_after = m_true * self.mass_factor_after_change
        after = np.array([before[0], -v_true / (m_after * l_true**2),
                          1.0 / (m_after * l_true**2)])
        physics = {"l_true": l_true, "m_true_before": m_true, "m_true_after": m_after,
                   "v_true": v_true}
        return before, after, physics

    def model(self) -> GrayBoxModel:
        """The built-in ``manipulator`` model with this setup's nominal values and box."""
        return get_model("manipulator").with_parameters(
            nominal=self.theta_nominal, lower=self.lower, upper=self.upper)

    def theta_schedule(self) -> PiecewiseConstant:
        """True parameters over time: one abrupt change at ``change_time``."""
        before, after, _ = self.true_parameters()
        return PiecewiseConstant(times=(self.change_time,),
                                 values=(tuple(before), tuple(after)))

    def input_signal(self) -> Multisine:
        """Schroeder-phased 3-sine torque."""
        return Multisine(frequencies=self.input_frequencies_hz,
                         amplitudes=self.input_amplitude)

    def quick(self) -> ManipulatorSetup:
        """The same experiment on a shorter horizon (still covering the change and 5 s
        after), sampled at 2 ms."""
        return replace(self, t_end=22.0, sample_period=2e-3)


_NETWORK = {"lyapunov_scale": 0.5, "substeps": 4}
#: Estimator settings of the Section 5.2 study fixed for every comparison on ``nonlip``,
#: by registry name (those of ``hopfield-id reproduce nonlip``): Taylor order 2 at the
#: nominal point (the paper), V = ||e||^2 / 2, 4 sub-steps, and the EKF's noise levels.
NONLIP_ESTIMATOR_SETTINGS: dict[str, dict[str, Any]] = {
    "highorder_hopfield": {"order": 2, **_NETWORK},
    "highorder_hopfield_exact": dict(_NETWORK),
    "highorder_hopfield_moving": {"order": 2, **_NETWORK},
    "nonlinear_gradient": {"substeps": 4},
    "ekf": {"measurement_noise": 1e-4, "initial_covariance": 1.0},
}


@dataclass(frozen=True)
class NonlipSetup:
    """The non-LIP system of the paper's Section 5.2 (Eq. 11), or the three-parameter
    kinetic model of the study: truth before and after a change, input, horizon."""

    theta_before: tuple[float, ...] = (-1.5, 0.8)
    theta_after: tuple[float, ...] = (-0.8, 1.3)
    change_time: float = 20.0
    t_end: float = 60.0
    sample_period: float = 5e-3
    input_frequencies_hz: tuple[float, ...] = (0.1, 0.25, 0.6)
    input_amplitude: float = 1.5
    input_offset: float = 0.5
    x0: tuple[float, ...] = (0.5,)
    model: str = "nonlip"
    nominal: tuple[float, ...] | None = None
    lower: tuple[float, ...] | None = None
    upper: tuple[float, ...] | None = None

    def gray_box(self) -> GrayBoxModel:
        """The built-in model named by `model`, with `nominal`,
        `lower` and `upper` replacing its own where given."""
        model = get_model(self.model)
        if self.nominal is None and self.lower is None and self.upper is None:
            return model
        return model.with_parameters(nominal=self.nominal, lower=self.lower,
                                     upper=self.upper)

    def theta_schedule(self) -> PiecewiseConstant:
        """True parameters: ``theta_before`` until ``change_time``, then ``theta_after``."""
        return PiecewiseConstant((self.change_time,), (self.theta_before, self.theta_after))

    def input_signal(self) -> Multisine:
        """Schroeder-phased three-sine input with an offset."""
        return Multisine(self.input_frequencies_hz, self.input_amplitude,
                         offset=self.input_offset)

    def quick(self) -> NonlipSetup:
        """Coarser sampling, 40 s horizon (the change stays at 20 s)."""
        return replace(self, t_end=40.0, sample_period=1e-2)


@dataclass(frozen=True)
class Scenario:
    """A named study scenario (see the module docs).

    Attributes
    ----------
    events : tuple of float
        Times that start a new segment for the metrics (changes, end of a ramp,
        excitation returning).
    event_labels : tuple of str
        One short label per event.
    snr_db : float or None
        SNR of the additive measurement noise; None for noise free.
    solver, rtol, max_step
        How the plant is integrated ([`simulate_plant`][hopfield_id.simulation.simulate_plant]).
    estimator_settings : dict of str to dict
        Study settings of the estimators built for this scenario, by registry name (see
        [`Problem`][hopfield_id.estimators.registry.Problem]).
    """

    name: str
    description: str
    model: GrayBoxModel
    theta: Callable[[Any], Any]
    input_factory: Callable[[float], Mapping[str, Any]]
    x0: tuple[float, ...]
    t_end: float
    sample_period: float
    events: tuple[float, ...]
    event_labels: tuple[str, ...]
    theta0: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    snr_db: float | None = None
    noisy_signals: tuple[str, ...] = ()
    estimator_settings: dict[str, dict[str, Any]] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    solver: str = "auto"
    rtol: float = 1e-10
    max_step: float = float("inf")

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the parameters."""
        return self.model.parameter_names

    def problem(self) -> Problem:
        """What an estimator is built for on this scenario (box, start, sample period)."""
        return Problem(model=self.model, lower=np.asarray(self.lower, float),
                       upper=np.asarray(self.upper, float),
                       theta0=np.asarray(self.theta0, float),
                       sample_period=self.sample_period, settings=self.estimator_settings)

    def plant(self, *, input_shift: float = 0.0) -> PlantRecord:
        """The noise-free plant trajectory (the input started ``input_shift`` later)."""
        return simulate_plant(self.model, theta=self.theta,
                              inputs=self.input_factory(input_shift), x0=self.x0,
                              t_end=self.t_end, sample_period=self.sample_period,
                              solver=self.solver, rtol=self.rtol, max_step=self.max_step)

    def measure(self, plant: PlantRecord, seed: int, snr_db: float | None = None) -> Record:
        """The measured record of ``plant`` at ``snr_db`` (default: the scenario's)."""
        snr = self.snr_db if snr_db is None else snr_db
        if snr is None or not np.isfinite(snr):
            return measure(plant)
        return measure(plant, snr_db=snr, noisy_signals=self.noisy_signals or None,
                       seed=seed)

    def record(self, seed: int, *, input_shift: float = 0.0) -> Record:
        """Simulate the plant and measure it (noise drawn from ``seed``)."""
        return self.measure(self.plant(input_shift=input_shift), seed)

    def describe(self) -> dict[str, Any]:
        """Every setting, JSON-serialisable."""
        inputs = self.input_factory(0.0)
        return {
            "name": self.name,
            "description": self.description,
            "model": self.model.name,
            "parameters": list(self.parameter_names),
            "theta": self.theta.describe() if isinstance(self.theta, Signal) else None,
            "inputs": {k: (v.describe() if isinstance(v, Signal) else repr(v))
                       for k, v in inputs.items()},
            "x0": list(self.x0),
            "t_end": self.t_end,
            "sample_period": self.sample_period,
            "events": list(self.events),
            "event_labels": list(self.event_labels),
            "theta0": self.theta0.tolist(),
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "snr_db": self.snr_db,
            "noisy_signals": list(self.noisy_signals),
            "estimator_settings": dict(self.estimator_settings),
            "solver": self.solver,
            "rtol": self.rtol,
            "max_step": self.max_step if np.isfinite(self.max_step) else None,
            **self.extra,
        }


def _shifted(base: Signal) -> Callable[[float], dict[str, Signal]]:
    return lambda shift: {"u": Shifted(base, shift) if shift else base}


def _manipulator_setup(quick: bool) -> ManipulatorSetup:
    return ManipulatorSetup().quick() if quick else ManipulatorSetup()


def _manipulator(name: str, quick: bool, snr_db: float | None = None) -> Scenario:
    return manipulator_scenario(_manipulator_setup(quick), name=name, snr_db=snr_db)


def manipulator_scenario(cfg: ManipulatorSetup, *, name: str = "manipulator",
                         snr_db: float | None = None) -> Scenario:
    """The Section 5.1 scenario of a manipulator setup (its box, input and load change);
    with ``snr_db``, white noise on x, xdot and xddot at that SNR."""
    noisy = ("x", "xdot", "xddot") if snr_db is not None else ()
    desc = "paper Section 5.1: mass doubles at 15 s"
    if snr_db is not None:
        desc += f"; white noise on x, xdot, xddot at {snr_db:g} dB SNR"
    return Scenario(
        name=name, description=desc, model=cfg.model(), theta=cfg.theta_schedule(),
        input_factory=_shifted(cfg.input_signal()),
        x0=tuple(cfg.x0), t_end=cfg.t_end, sample_period=cfg.sample_period,
        events=(cfg.change_time,), event_labels=("mass change",),
        theta0=cfg.theta_nominal, lower=np.asarray(cfg.lower, float),
        upper=np.asarray(cfg.upper, float), snr_db=snr_db, noisy_signals=noisy,
        extra={"manipulator_setup": _jsonable(asdict(cfg))},
    )


def _drift(quick: bool) -> Scenario:
    cfg = _manipulator_setup(quick)
    before, _, _ = cfg.true_parameters()
    after = before.copy()
    after[1] = 2.0 * before[1]
    start, end = (10.0, 25.0) if not quick else (6.0, 16.0)
    return Scenario(
        name="manipulator-drift",
        description=f"theta2 (viscous friction) ramps from {before[1]:.4g} to {after[1]:.4g} "
                    f"between {start:g} s and {end:g} s; no abrupt change",
        model=cfg.model(), theta=ParameterRamp(start, end, tuple(before), tuple(after)),
        input_factory=_shifted(cfg.input_signal()),
        x0=tuple(cfg.x0), t_end=cfg.t_end, sample_period=cfg.sample_period,
        events=(start, end), event_labels=("ramp start", "ramp end"),
        theta0=cfg.theta_nominal, lower=np.asarray(cfg.lower, float),
        upper=np.asarray(cfg.upper, float),
        extra={"manipulator_setup": _jsonable(asdict(cfg))},
    )


def _windup(quick: bool) -> Scenario:
    cfg = _manipulator_setup(quick)
    if quick:
        off, on, change, t_end = 5.0, 25.0, 15.0, 35.0
    else:
        off, on, change, t_end = 5.0, 45.0, 25.0, 60.0
    cfg = replace(cfg, t_end=t_end, change_time=change)
    before, after, _ = cfg.true_parameters()
    base = cfg.input_signal()
    return Scenario(
        name="windup",
        description=f"torque off from {off:g} s to {on:g} s (the regressor decays to zero), "
                    f"mass doubles at {change:g} s while unexcited, excitation returns at "
                    f"{on:g} s",
        model=cfg.model(),
        theta=PiecewiseConstant(times=(change,), values=(tuple(before), tuple(after))),
        input_factory=lambda shift: {"u": Gated(Shifted(base, shift) if shift else base,
                                                off, on)},
        x0=tuple(cfg.x0), t_end=t_end, sample_period=cfg.sample_period,
        events=(off, change, on),
        event_labels=("excitation stops", "mass change (unexcited)", "excitation returns"),
        theta0=cfg.theta_nominal, lower=np.asarray(cfg.lower, float),
        upper=np.asarray(cfg.upper, float),
        extra={"manipulator_setup": _jsonable(asdict(cfg))},
    )


def _nonlip(quick: bool) -> Scenario:
    return nonlip_scenario(NonlipSetup().quick() if quick else NonlipSetup())


def nonlip_scenario(cfg: NonlipSetup, *, name: str = "nonlip") -> Scenario:
    """The Section 5.2 scenario of a setup (its model and box, truth, input), noise free,
    with the study settings `NONLIP_ESTIMATOR_SETTINGS`."""
    model = cfg.gray_box()
    return Scenario(
        name=name,
        description=(f"paper Section 5.2, Eq. 11 x' = u + x theta1 exp(theta2 x) (not linear "
                     f"in theta2): theta {list(cfg.theta_before)} until {cfg.change_time:g} s, "
                     f"then {list(cfg.theta_after)}; noise free"),
        model=model, theta=cfg.theta_schedule(),
        input_factory=_shifted(cfg.input_signal()),
        x0=tuple(cfg.x0), t_end=cfg.t_end, sample_period=cfg.sample_period,
        events=(cfg.change_time,), event_labels=("both parameters change",),
        theta0=model.theta_nominal, lower=model.box.lower.copy(),
        upper=model.box.upper.copy(),
        estimator_settings={k: dict(v) for k, v in NONLIP_ESTIMATOR_SETTINGS.items()},
        extra={"nonlip_setup": _jsonable(asdict(cfg))},
    )


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


SCENARIOS: dict[str, Callable[[bool], Scenario]] = {
    "manipulator": lambda quick: _manipulator("manipulator", quick),
    "manipulator-noise": lambda quick: _manipulator("manipulator-noise", quick, 30.0),
    "manipulator-noise10": lambda quick: _manipulator("manipulator-noise10", quick, 10.0),
    "manipulator-drift": _drift,
    "windup": _windup,
    "nonlip": _nonlip,
    **ROBOT_SCENARIOS,
}


def get_scenario(name: str, *, quick: bool = False) -> Scenario:
    """Build a scenario by name; ``quick`` shortens it (coarser sampling, shorter
    horizon, same events in order)."""
    try:
        factory = SCENARIOS[name]
    except KeyError:
        raise SettingError(
            f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}"
        ) from None
    return factory(quick)


# -- scenarios from model files -----------------------------------------------------------


def signal_from_spec(spec: Any, where: str) -> Any:
    """An input signal from a table such as ``{type = "multisine", frequencies = [...]}``
    (types: multisine, sine, constant, step, ramp, prbs, chirp; keys are the classes'
    fields)."""
    types = {"multisine": Multisine, "sine": Sine, "constant": Constant,
             "step": Step, "ramp": Ramp, "prbs": PRBS, "chirp": Chirp}
    if not isinstance(spec, dict) or spec.get("type") not in types:
        raise SettingError(f"{where} needs type = one of {sorted(types)}; got {spec!r}")
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in spec.items() if k != "type"}
    try:
        return types[spec["type"]](**kwargs)
    except TypeError as exc:
        raise SettingError(f"{where}: {exc}") from exc


def schedule_from_spec(spec: Any) -> Any:
    """True parameters over time from a table: ``constant`` (value), ``piecewise_constant``
    (times, values) or ``ramp`` (start, end, before, after)."""
    kind = spec.get("type") if isinstance(spec, dict) else None
    try:
        if kind == "constant":
            return PiecewiseConstant(times=(), values=(tuple(spec["value"]),))
        if kind == "piecewise_constant":
            return PiecewiseConstant(times=tuple(spec["times"]),
                                     values=tuple(tuple(v) for v in spec["values"]))
        if kind == "ramp":
            return ParameterRamp(float(spec["start"]), float(spec["end"]),
                                 tuple(spec["before"]), tuple(spec["after"]))
    except (KeyError, TypeError) as exc:
        raise SettingError(f"scenario.theta ({kind}): missing or bad entry {exc}") from exc
    raise SettingError("scenario.theta needs type = constant (value = [...]), "
                       "piecewise_constant (times, values) or ramp (start, end, before, "
                       f"after); got {spec!r}")


def scenario_from_model_text(
    model_text: str,
    *,
    source: str,
    inputs: Mapping[str, Any],
    theta: Any,
    x0: Any,
    t_end: float,
    sample_period: float,
    events: Any = None,
    event_labels: Any = None,
    noisy_signals: Any = None,
    snr_db: float | None = None,
    solver: str = "auto",
    rtol: float = 1e-10,
    max_step: float | None = None,
) -> Scenario:
    """A [`Scenario`][hopfield_id.studies.scenarios.Scenario] for a model file: its text, one
    input-signal table per input,
    a parameter schedule table, the initial state, horizon and sample period. Events
    default to the schedule's change times; noisy signals to every non-input signal;
    ``snr_db`` adds measurement noise; ``solver``, ``rtol`` and ``max_step`` choose the
    plant integrator ([`simulate_plant`][hopfield_id.simulation.simulate_plant])."""
    from ..model.modelfile import model_from_toml_text
    from ..simulation.plant import SOLVERS

    model = model_from_toml_text(model_text, source=source)
    if solver not in SOLVERS:
        raise SettingError(f"scenario.solver must be one of {', '.join(SOLVERS)}; "
                           f"got {solver!r}")
    for key, value in (("rtol", rtol), ("max_step", max_step), ("snr_db", snr_db)):
        if (value is not None and not isinstance(value, int | float)) or isinstance(value, bool):
            raise SettingError(f"scenario.{key} must be a number; got {value!r}")
    signals_in = {}
    for name in model.inputs:
        if name not in inputs:
            raise SettingError(f"scenario.inputs has no signal for input {name!r}")
        signals_in[name] = signal_from_spec(inputs[name], f"scenario.inputs.{name}")
    schedule = schedule_from_spec(theta)
    lower = np.array([p.lower for p in model.parameters], float)
    upper = np.array([p.upper for p in model.parameters], float)
    ev = tuple(float(e) for e in (events if events is not None
                                  else getattr(schedule, "breakpoints", ())))
    labels = tuple(event_labels if event_labels is not None
                   else [f"event {i + 1}" for i in range(len(ev))])
    if len(labels) != len(ev):
        raise SettingError(f"scenario.event_labels needs {len(ev)} labels; got {labels}")
    noisy = tuple(noisy_signals if noisy_signals is not None
                  else [s for s in model.signals if s not in model.inputs])
    return Scenario(
        name=model.name, description=model.description or model.name, model=model,
        theta=schedule, input_factory=lambda shift: signals_in, x0=tuple(x0),
        t_end=float(t_end), sample_period=float(sample_period),
        events=ev, event_labels=labels,
        theta0=np.array([p.nominal for p in model.parameters], float),
        lower=lower, upper=upper, noisy_signals=noisy,
        snr_db=None if snr_db is None else float(snr_db), solver=solver, rtol=float(rtol),
        max_step=float("inf") if max_step is None else float(max_step),
    )


#: Keys of a scenario file's ``[scenario]`` table.
SCENARIO_FILE_KEYS = ("model", "inputs", "theta", "x0", "t_end", "sample_period", "events",
                      "event_labels", "noisy_signals", "snr_db", "solver", "rtol",
                      "max_step")


def _refuse_unknown(document: TomlDocument, table: Mapping[str, Any],
                    allowed: tuple[str, ...], path: tuple[str, ...], where: str) -> None:
    """Refuse a key of ``table`` (at ``path`` in ``document``) not in ``allowed``, at its
    line, with the nearest allowed key."""
    import difflib

    from ..errors import ModelFileError

    for key in table:
        if key not in allowed:
            near = difflib.get_close_matches(key, allowed, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else f"; known keys: {', '.join(allowed)}"
            raise ModelFileError(f"unknown key {key!r} in {where}{hint}",
                                 source=document.source, line=document.line(*path, key))


def load_scenario_file(path: str | Path) -> Scenario:
    """A scenario from a TOML file whose ``[scenario]`` table names a model file
    (``model = "model.toml"``, relative to this file) with ``inputs``, ``theta``, ``x0``,
    ``t_end`` and ``sample_period`` (the format of a sweep's model-file scenario,
    ``docs/sweeps.md``).

    Raises
    ------
    ModelFileError
        The file (or the model file it names) is too large, nests too deep, is not valid
        TOML, holds an integer beyond 64 bits or an unknown key; located.
    SettingError
        A file cannot be read, a key is missing or a value is wrong.
    """
    from ..model.tomlfile import load_toml, read_toml_text

    path = Path(path)
    try:
        document = load_toml(path, what="scenario file")
    except OSError as exc:
        raise SettingError(f"cannot read scenario file {path}: {exc.strerror or exc}") from exc
    doc = document.data
    _refuse_unknown(document, doc, ("scenario",), (), "the scenario file")
    spec = doc.get("scenario")
    if not isinstance(spec, dict) or "model" not in spec:
        raise SettingError(f"{path}: needs a [scenario] table with model = \"MODEL.toml\"")
    _refuse_unknown(document, spec, SCENARIO_FILE_KEYS, ("scenario",), "[scenario]")
    missing = [k for k in ("inputs", "theta", "x0", "t_end", "sample_period") if k not in spec]
    if missing:
        raise SettingError(f"{path}: [scenario] needs {', '.join(missing)}")
    if not isinstance(spec["model"], str):
        raise SettingError(f"{path}: scenario.model must be the path of a model file "
                           f"(a string); got {spec['model']!r}")
    model_path = Path(spec["model"])
    if not model_path.is_absolute():
        model_path = path.parent / model_path
    try:
        text = read_toml_text(model_path, what="model file")
    except OSError as exc:
        raise SettingError(f"{path}: cannot read scenario.model {model_path}: {exc}") from exc
    return scenario_from_model_text(
        text, source=str(model_path), inputs=spec["inputs"], theta=spec["theta"],
        x0=spec["x0"], t_end=spec["t_end"], sample_period=spec["sample_period"],
        events=spec.get("events"), event_labels=spec.get("event_labels"),
        noisy_signals=spec.get("noisy_signals"), snr_db=spec.get("snr_db"),
        solver=spec.get("solver", "auto"), rtol=spec.get("rtol", 1e-10),
        max_step=spec.get("max_step"),
    )


def scenario_from_spec(spec: Mapping[str, Any]) -> Scenario:
    """A [`Scenario`][hopfield_id.studies.scenarios.Scenario] from a sweep's scenario specification.

    Built-in scenarios come from [`get_scenario`][hopfield_id.studies.scenarios.get_scenario]
    (``t_end`` and ``sample_period``
    may override theirs); a model file (inlined as ``model_text``) needs ``inputs``,
    ``theta``, ``x0``, ``t_end`` and ``sample_period``.
    """
    if "builtin" in spec:
        s = get_scenario(spec["builtin"], quick=bool(spec.get("quick", False)))
        over = {k: float(spec[k]) for k in ("t_end", "sample_period") if k in spec}
        return replace(s, **over) if over else s
    return scenario_from_model_text(
        spec["model_text"], source=spec["model"], inputs=spec["inputs"], theta=spec["theta"],
        x0=spec["x0"], t_end=spec["t_end"], sample_period=spec["sample_period"],
        events=spec.get("events"), event_labels=spec.get("event_labels"),
        noisy_signals=spec.get("noisy_signals"), snr_db=spec.get("snr_db"),
        solver=spec.get("solver", "auto"), rtol=spec.get("rtol", 1e-10),
        max_step=spec.get("max_step"),
    )
