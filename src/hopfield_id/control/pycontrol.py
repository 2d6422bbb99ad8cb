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
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import SettingError
from ..estimators.base import AbstractEstimator, AbstractSignalEstimator
from ..simulation.closed_loop import AbstractController

__all__ = ["controller_system", "estimator_system"]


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
        Its ``init()`` is the system's initial state (pass it in ``X0``).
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
    return ct.nlsys(update, output, inputs=signals, outputs=list(model.parameter_names),
                    states=[f"{label}.z[{i}]" for i in range(estimator.state_size)],
                    dt=Ts, name=label)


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
        return ct.nlsys(None, output, **io)
    return ct.nlsys(update, output, states=[f"{label}.c[{i}]" for i in range(nc)], **io)
