r"""python-control interoperability: estimators and controllers as discrete-time systems.

`python-control <https://python-control.readthedocs.io>`_ (PyPI ``control``, optional
extra ``control``) builds block diagrams of input/output systems. Here an estimator of
this package becomes a discrete-time `control.NonlinearIOSystem` with sample
period $T_s$:

* inputs: the model's measured signals (``model.signals``, e.g. ``x, xdot, u, xddot``);
* state: the estimator's state vector (as made by ``init()``);
* outputs: the estimate, named after the model's parameters;
* update $z_{k+1} = \text{update}(z_k, A(s_k), y(s_k), T_s)$ and output
  $\hat\theta_k = \text{theta}(z_k)$, with $(A, y)$ from the model's compiled
  regression (signal-family estimators get the signals themselves).

That is exactly the step `simulate_closed_loop` takes, so a
diagram simulated by `control.input_output_response` gives the same estimates
(``tests/test_control_pycontrol.py`` checks it to 1e-9).
[`controller_system`][hopfield_id.control.controller_system] wraps a
controller of this package the same way. See ``docs/adaptive.md`` for the diagram.

**The initial state.** ``control.input_output_response(sys, T, U, X0)`` pads an ``X0``
that is too short with zeros, silently when its last value is 0 (with a ``UserWarning``
otherwise), and nothing of the system sees ``X0`` before it is padded: an estimator
then starts from a zero state (a least-squares covariance of 0 never adapts), with no
error. [`system_response`][hopfield_id.control.system_response] is the checked call: it
builds ``X0`` block by block with
[`system_initial_state`][hopfield_id.control.system_initial_state] (each block of this package's
systems defaults to its ``init()``) and refuses one of the wrong length, naming it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import SettingError
from ..estimators.base import AbstractEstimator, AbstractSignalEstimator
from ..simulation.closed_loop import AbstractController

__all__ = ["controller_system", "estimator_system", "system_initial_state", "system_response"]

# The attribute of a system made here that holds its start, ``init()`` of the estimator
# or controller it wraps (python-control keeps subsystems as the objects given, so a
# diagram's blocks still carry it).
_START = "_hopfield_id_start"


def _control() -> Any:
    try:
        import control
    except ImportError as exc:  # pragma: no cover - the extra is part of the test setup
        raise ImportError("python-control is needed here: pip install 'hopfield-id[control]' "
                          "(PyPI package 'control' >= 0.10)") from exc
    return control


def _period(sample_period: float) -> float:
    Ts = float(sample_period)
    if not (np.isfinite(Ts) and Ts > 0):
        raise SettingError(f"sample_period must be finite and > 0, got {sample_period!r}")
    return Ts


def estimator_system(estimator: AbstractEstimator | AbstractSignalEstimator, model: Any,
                     sample_period: float, *, name: str | None = None) -> Any:
    """The estimator as a discrete-time `control.NonlinearIOSystem` (module docs).

    Parameters
    ----------
    estimator : estimator of this package
        Its ``init()`` is the system's initial state: pass it in ``X0``, or simulate with
        [`system_response`][hopfield_id.control.system_response], which checks ``X0``
        (a raw ``control.input_output_response`` pads a short one with zeros).
    model : GrayBoxModel or a model with the same regression interface
        Whose measured signals are the inputs and whose parameters name the outputs.
    sample_period : float
        $T_s$ (s): the system's ``dt`` and the hold time of every sample.
    name : str, optional
        System name (default the estimator's label).

    Returns
    -------
    control.NonlinearIOSystem
    """
    ct = _control()
    if not isinstance(estimator, (AbstractEstimator, AbstractSignalEstimator)):
        raise SettingError(f"estimator must be an estimator of this package, got "
                           f"{type(estimator).__name__}")
    if estimator.n != model.n_parameters:
        raise SettingError(f"estimator {estimator.label!r} has {estimator.n} parameters; the "
                           f"model {model.name!r} has {model.n_parameters}")
    Ts = _period(sample_period)
    signals = list(model.signals)
    if isinstance(estimator, AbstractEstimator):  # the regression family: samples (A, y)
        compiled = model.linear_regression().compiled
        m, n = len(model.regressed), model.n_parameters

        def update(t: float, z: np.ndarray, s: np.ndarray, params: Any) -> np.ndarray:
            out = np.empty(m * n + m)
            compiled.scalar(np.ascontiguousarray(s, dtype=float), out)
            return estimator.update(np.asarray(z, dtype=float), out[:m * n].reshape(m, n),
                                    out[m * n:], Ts)
    else:
        def update(t: float, z: np.ndarray, s: np.ndarray, params: Any) -> np.ndarray:
            return estimator.update(np.asarray(z, dtype=float), np.asarray(s, dtype=float),
                                    Ts)

    def output(t: float, z: np.ndarray, s: np.ndarray, params: Any) -> np.ndarray:
        return estimator.theta(np.asarray(z, dtype=float))

    label = str(estimator.label) if name is None else name
    system = ct.nlsys(update, output, inputs=signals, outputs=list(model.parameter_names),
                      states=[f"{label}.z[{i}]" for i in range(estimator.state_size)],
                      dt=Ts, name=label)
    setattr(system, _START, estimator.init)
    return system


def controller_system(controller: AbstractController, sample_period: float, *,
                      parameter_names: Sequence[str] | None = None,
                      name: str | None = None) -> Any:
    r"""A controller of this package as a discrete-time `control.NonlinearIOSystem`.

    Inputs: the measured states (``controller.state_names``), then, for a
    certainty-equivalence law, the estimate (``parameter_names``, to be connected to an
    [`estimator_system`][hopfield_id.control.estimator_system]'s outputs); outputs: the plant inputs
    (``controller.input_names``); state: the controller's state (empty for a static law).
    The output at sample $k$ is ``command(state_k, t_k, x_k, theta_k, T_s)[0]`` and
    the update its second value. A non-finite command (an undefined law, e.g.
    $\hat\theta_3 = 0$ in computed torque) is output as 0: python-control's
    fixed-point solution of the diagram starts from zero inputs and cannot carry a NaN;
    `simulate_closed_loop` stops and reports it instead.

    Parameters
    ----------
    controller : AbstractController
    sample_period : float
        $T_s$ (s).
    parameter_names : sequence of str, optional
        Names of the estimate inputs; required when ``controller.needs_estimate``.
    name : str, optional
        System name (default the controller's label).
    """
    ct = _control()
    if not isinstance(controller, AbstractController):
        raise SettingError(f"controller must be an AbstractController, got "
                           f"{type(controller).__name__}")
    Ts = _period(sample_period)
    ns = len(controller.state_names)
    if controller.needs_estimate and not parameter_names:
        raise SettingError(f"controller {controller.label!r} needs the estimate: give "
                           "parameter_names (the estimator system's outputs)")
    pnames = list(parameter_names or []) if controller.needs_estimate else []
    nc = int(np.asarray(controller.init()).size)

    def split(v: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        v = np.asarray(v, dtype=float)
        return v[:ns], (v[ns:] if pnames else None)

    def output(t: float, c: np.ndarray, v: np.ndarray, params: Any) -> np.ndarray:
        x, th = split(v)
        u = np.asarray(controller.command(np.asarray(c, dtype=float), float(t), x, th, Ts)[0],
                       dtype=float)
        # python-control solves the diagram's outputs by fixed-point passes that start from
        # zero inputs (theta_hat = 0: an undefined computed torque); one NaN would poison
        # every signal through its connection matrix (0 * NaN = NaN), so a non-finite
        # command is passed on as 0. simulate_closed_loop reports such a sample instead.
        return np.where(np.isfinite(u), u, 0.0)

    def update(t: float, c: np.ndarray, v: np.ndarray, params: Any) -> np.ndarray:
        x, th = split(v)
        return controller.command(np.asarray(c, dtype=float), float(t), x, th, Ts)[1]

    label = str(controller.label) if name is None else name
    io = {"inputs": [*controller.state_names, *pnames],
          "outputs": list(controller.input_names), "dt": Ts, "name": label}
    if nc == 0:
        # A static law: python-control refuses a state count without an update function.
        system = ct.nlsys(None, output, **io)
    else:
        system = ct.nlsys(update, output, states=[f"{label}.c[{i}]" for i in range(nc)],
                          **io)
    setattr(system, _START, controller.init)
    return system


def _flat(value: Any, what: str) -> np.ndarray:
    """A state given as an array or a list of numbers and arrays (python-control's
    spelling), as one float vector."""
    if isinstance(value, (list, tuple)):
        parts = [np.asarray(v, dtype=float).reshape(-1) for v in value]
        out = np.concatenate(parts) if parts else np.zeros(0)
    else:
        out = np.asarray(value, dtype=float)
        if out.ndim == 0:
            raise SettingError(f"{what} must give one value per state, got the scalar "
                               f"{value!r} (python-control would copy it into every state)")
        out = out.reshape(-1)
    if not np.all(np.isfinite(out)):
        raise SettingError(f"{what} must be finite, got {out.tolist()}")
    return out


def _blocks(system: Any) -> list[Any]:
    """The subsystems whose states make up ``system``'s, in order (itself if it is not a
    diagram)."""
    return list(getattr(system, "syslist", None) or [system])


def _layout(system: Any) -> str:
    return ", ".join(f"{b.name} {b.nstates}" for b in _blocks(system))


def system_initial_state(system: Any, blocks: Mapping[str, Any] | None = None) -> np.ndarray:
    """The initial state of a python-control system, block by block, each of its length.

    Parameters
    ----------
    system : control.NonlinearIOSystem or control.InterconnectedSystem
        A system of [`estimator_system`][hopfield_id.control.estimator_system] or
        [`controller_system`][hopfield_id.control.controller_system], or a diagram
        (``control.interconnect``) of such systems and others.
    blocks : mapping of str to array_like, optional
        Subsystem name -> its initial state. A subsystem made by this module and not
        named starts at its estimator's or controller's ``init()``; every other subsystem
        with states must be named.

    Returns
    -------
    numpy.ndarray, shape (system.nstates,)
        The state to pass as ``X0`` (or use
        [`system_response`][hopfield_id.control.system_response]).

    Raises
    ------
    SettingError
        A name that is no subsystem, a block of the wrong length (python-control would
        pad or refuse it), or a subsystem with states that has no default.
    """
    given = dict(blocks or {})
    parts = _blocks(system)
    unknown = sorted(set(given) - {b.name for b in parts})
    if unknown:
        raise SettingError(f"initial state: no subsystem {', '.join(map(repr, unknown))}; the "
                           f"system's blocks (name and state count) are {_layout(system)}")
    out = []
    for block in parts:
        if block.name in given:
            value = _flat(given[block.name], f"the initial state of {block.name!r}")
        elif hasattr(block, _START):
            value = np.asarray(getattr(block, _START)(), dtype=float).reshape(-1)
        elif block.nstates == 0:
            value = np.zeros(0)
        else:
            raise SettingError(f"initial state: give the {block.nstates} initial value(s) of "
                               f"subsystem {block.name!r} ({{{block.name!r}: [...]}}); only "
                               "this package's systems have a default")
        if value.size != block.nstates:
            raise SettingError(f"the initial state of {block.name!r} has {value.size} values; "
                               f"subsystem {block.name!r} has {block.nstates} states")
        out.append(value)
    return np.concatenate(out) if out else np.zeros(0)


def system_response(system: Any, timepts: Any, inputs: Any = 0.0,
                    initial_state: Any = None) -> Any:
    """``control.input_output_response`` with its ``X0`` checked (module docs).

    A raw ``control.input_output_response(system, T, U, X0)`` pads a short ``X0`` with
    zeros; this call refuses it.

    Parameters
    ----------
    system : python-control system
        As for [`system_initial_state`][hopfield_id.control.system_initial_state].
    timepts : array_like
        Sample times (multiples of the systems' ``dt``).
    inputs : array_like or float
        The external inputs, as python-control takes them.
    initial_state : None, mapping or array_like
        None: every subsystem of this package at its ``init()`` (the others must have no
        states); a mapping: subsystem name -> its initial state, the rest as for None;
        an array (or a list of numbers and arrays): the whole state, exactly
        ``system.nstates`` values.

    Returns
    -------
    control.TimeResponseData

    Raises
    ------
    SettingError
        ``initial_state`` has another length than ``system.nstates`` (naming the blocks
        and their lengths), or a block is wrong (see
        [`system_initial_state`][hopfield_id.control.system_initial_state]).
    """
    ct = _control()
    if initial_state is None or isinstance(initial_state, Mapping):
        X0 = system_initial_state(system, initial_state)
    else:
        X0 = _flat(initial_state, "initial_state (python-control's X0)")
        if X0.size != system.nstates:
            raise SettingError(
                f"initial_state (python-control's X0) has {X0.size} values; the system has "
                f"{system.nstates} states (by block: {_layout(system)}), and python-control "
                "would pad the missing ones with zeros or refuse extra ones; give all of "
                "them, or a mapping of the blocks to set (the others of this package start "
                "at init())")
    return ct.input_output_response(system, timepts, inputs, X0)

