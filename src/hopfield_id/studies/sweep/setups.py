"""Scenarios built from a setup dataclass, and scenario axes over its settings.

A built-in scenario (``builtin = "manipulator"``) is fixed. A *setup* scenario names one
of the setup classes of [`hopfield_id.studies.scenarios`][] and overrides any of its
fields::

    [scenario]
    setup = "manipulator"                       # ManipulatorSetup; or "nonlip" (NonlipSetup)
    fields = { lower = [-10.81, -2.0, 0.0], upper = [-8.81, 0.0, 2.0] }
    axes.input_amplitude = [0.5, 1.0, 2.0, 4.0, 8.0]

Each point of ``axes`` (their full product) is its own scenario, with its own plant: a
sweep simulates each plant once and replays every estimator point on it. An axis is
either a numeric field of the setup (``input_amplitude``, ``mass_factor_after_change``,
``change_time``, ...) or ``<parameter>_change`` for a setup with ``theta_before`` and
``theta_after`` ([`NonlipSetup`][hopfield_id.studies.scenarios.NonlipSetup]): the jump of that
parameter at the change in half widths of the box,
``theta_after[p] = theta_before[p] + value * d[p]`` (`with_parameter_change`).

The order of application is: the class defaults, ``fields``, ``quick`` (the setup's
shortened version), then the axis point.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Mapping
from typing import Any

from ...errors import SettingError
from ..scenarios import (
    ManipulatorSetup,
    NonlipSetup,
    Scenario,
    manipulator_scenario,
    nonlip_scenario,
    scenario_from_spec,
)

__all__ = ["MAX_RECORD_SAMPLES", "SETUPS", "axis_points", "build_scenario", "check_record_size",
           "check_setup_spec", "setup_from_spec", "setup_point", "with_parameter_change"]

#: Most samples a sweep's record may hold (each worker keeps a few records in memory).
MAX_RECORD_SAMPLES = 10_000_000

#: Setup name -> (setup class, scenario builder).
SETUPS: dict[str, tuple[type, Callable[[Any], Scenario]]] = {
    "manipulator": (ManipulatorSetup, manipulator_scenario),
    "nonlip": (NonlipSetup, nonlip_scenario),
}
_CHANGE = "_change"


def _field_value(value: Any) -> Any:
    """TOML/JSON arrays back to the tuples the setup classes hold."""
    if isinstance(value, list):
        return tuple(_field_value(v) for v in value)
    return value


def with_parameter_change(setup: Any, parameter: str, fraction: float) -> Any:
    """``setup`` with ``theta_after[p] = theta_before[p] + fraction * d[p]`` for the
    parameter named ``parameter`` (``d`` the half widths of the setup's box).

    Raises
    ------
    SettingError
        The setup has no ``theta_before``/``theta_after`` or no such parameter, or the
        new true value leaves the box.
    """
    if not (hasattr(setup, "theta_before") and hasattr(setup, "theta_after")):
        raise SettingError(f"{type(setup).__name__} has no theta_before/theta_after; "
                           f"'{parameter}{_CHANGE}' applies to setups that do")
    model = setup.gray_box()
    names = list(model.parameter_names)
    if parameter not in names:
        raise SettingError(f"'{parameter}{_CHANGE}': no parameter {parameter!r}; the "
                           f"parameters are {', '.join(names)}")
    j = names.index(parameter)
    d = model.box.half_width
    after = list(setup.theta_after)
    after[j] = float(setup.theta_before[j]) + float(fraction) * float(d[j])
    lo, hi = float(model.box.lower[j]), float(model.box.upper[j])
    if not lo < after[j] < hi:
        raise SettingError(f"a {parameter} change of {fraction:g} half widths puts the true "
                           f"{parameter} at {after[j]:.6g}, outside the box ({lo:g}, {hi:g})")
    return dataclasses.replace(setup, theta_after=tuple(after))


def _setup_class(spec: Mapping[str, Any]) -> tuple[type, Callable[[Any], Scenario]]:
    name = spec.get("setup")
    if name not in SETUPS:
        raise SettingError(f"scenario.setup must be one of {', '.join(SETUPS)}; got {name!r}")
    return SETUPS[name]


def setup_point(setup: Any, point: Mapping[str, Any]) -> Any:
    """``setup`` at one point of the scenario axes (see the module docs)."""
    plain = {f.name for f in dataclasses.fields(setup)}
    for axis, value in point.items():
        if axis in plain:
            setup = dataclasses.replace(setup, **{axis: float(value)})
        elif axis.endswith(_CHANGE):
            setup = with_parameter_change(setup, axis[: -len(_CHANGE)], float(value))
        else:
            raise SettingError(f"unknown scenario axis {axis!r}")
    return setup


def setup_from_spec(spec: Mapping[str, Any], point: Mapping[str, Any] | None = None) -> Any:
    """The setup object of a setup scenario specification at ``point``."""
    cls, _ = _setup_class(spec)
    fields = {k: _field_value(v) for k, v in dict(spec.get("fields", {})).items()}
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(fields) - names)
    if unknown:
        raise SettingError(f"scenario.fields: {cls.__name__} has no field(s) {unknown}; its "
                           f"fields are {sorted(names)}")
    try:
        setup = cls(**fields)
    except (TypeError, ValueError) as exc:
        raise SettingError(f"scenario.fields: {exc}") from exc
    if spec.get("quick"):
        setup = setup.quick()
    return setup_point(setup, point or {})


def build_scenario(spec: Mapping[str, Any]) -> Scenario:
    """The scenario of any sweep specification: a setup scenario (its ``point`` applied),
    or a built-in or model-file one
    ([`scenario_from_spec`][hopfield_id.studies.scenarios.scenario_from_spec])."""
    if "setup" not in spec:
        return scenario_from_spec(spec)
    _, make = _setup_class(spec)
    return make(setup_from_spec(spec, spec.get("point")))


def check_setup_spec(spec: Mapping[str, Any], axes: Mapping[str, list[Any]],
                     source: str) -> None:
    """Build the setup at every axis point once, so that a bad field, axis or value is
    reported when the design is parsed, not on a worker."""
    cls, _ = _setup_class(spec)
    plain = {f.name: f for f in dataclasses.fields(cls)}
    base = setup_from_spec(spec)
    for axis, values in axes.items():
        if axis in plain:
            current = getattr(base, axis)
            if isinstance(current, bool) or not isinstance(current, int | float):
                raise SettingError(f"{source}: scenario.axes.{axis}: only numeric fields "
                                   f"can be axes; {axis} is {current!r}")
        elif not axis.endswith(_CHANGE):
            raise SettingError(
                f"{source}: scenario.axes.{axis}: not a field of {cls.__name__} nor "
                f"'<parameter>{_CHANGE}'; numeric fields: "
                f"{sorted(k for k, f in plain.items() if isinstance(getattr(base, k), float))}")
        for v in values:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise SettingError(f"{source}: scenario.axes.{axis}: values must be finite "
                                   f"numbers; got {v!r}")
    for point in axis_points(axes):
        check_record_size(build_scenario({**spec, "point": point}), source)


def axis_points(axes: Mapping[str, list[Any]]) -> list[dict[str, float]]:
    """Every point of the product of ``axes``, in order (one empty point without axes)."""
    names = list(axes)
    return [dict(zip(names, (float(v) for v in combo), strict=True))
            for combo in itertools.product(*(axes[n] for n in names))]


def check_record_size(scenario: Any, source: str) -> None:
    """Refuse a scenario whose record would exceed `MAX_RECORD_SAMPLES` samples."""
    n = math.floor(scenario.t_end / scenario.sample_period + 1e-9) + 1
    if n > MAX_RECORD_SAMPLES:
        raise SettingError(
            f"{source}: [scenario]: t_end / sample_period = {scenario.t_end:g} / "
            f"{scenario.sample_period:g} gives {n:,} samples per record, more than the "
            f"{MAX_RECORD_SAMPLES:,} a sweep holds; shorten t_end or lengthen sample_period")
