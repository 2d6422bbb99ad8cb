"""The estimator interface: declared settings, an explicit state, one compiled step.

An estimator is a frozen dataclass of *settings* (its hyperparameters, each declared
once with `setting`) plus an explicit 1-D float *state* created by ``init`` and
advanced by ``update`` (one sample) or ``run`` (a whole record). Both call the same
compiled step, so streaming, replay and batches cannot drift apart.

Two families, told apart by the class attribute `AbstractEstimator.family`:

* ``"regression"`` ([`AbstractEstimator`][hopfield_id.estimators.AbstractEstimator]) — fed
  regression samples
  $(A_k, y_k)$ of a model affine in its parameters;
* ``"signals"`` ([`AbstractSignalEstimator`][hopfield_id.estimators.AbstractSignalEstimator]) — fed
  one sample of the model's
  measured signals (states, inputs, measured derivatives) per step, for models whose
  parameters enter nonlinearly.

Adding an estimator: see the checklist in [`hopfield_id.estimators.registry`][].

``hyperparameters()``, ``label`` and ``repr`` are derived from the declared settings;
nothing is repeated by hand.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, ClassVar, Literal, NamedTuple

import numpy as np
import pandas as pd

from ..errors import Arg, DataError, SettingError
from . import _engine
from ._refusals import (
    OK,
    UNDERFLOW,
    WRONG_OUTPUTS,
    diverged_run_error,
    nonfinite_update_error,
    overflow_run_error,
    refusal_error,
    underflow_run_error,
    wrong_outputs_error,
)
from ._stream import Stream

if TYPE_CHECKING:
    from ..model.graybox import GrayBoxModel
    from ..model.parameters import ParameterBox

__all__ = [
    "AbstractEstimator",
    "AbstractSignalEstimator",
    "EstimatorRun",
    "Family",
    "StateView",
    "check_samples",
    "check_signals",
    "engine_source_files",
    "sample_periods",
    "setting",
]

Family = Literal["regression", "signals"]
_F64 = np.dtype(np.float64)


def setting(
    *,
    default: Any = dataclasses.MISSING,
    doc: str = "",
    unit: str = "",
    to_json: Callable[[Any], Any] | None = None,
    hyperparameter: bool = True,
    positional: bool = False,
) -> Any:
    """Declare one setting of an estimator (a dataclass field with metadata).

    Parameters
    ----------
    default : optional
        Default value; omitted for settings that decide the result and must be chosen.
    doc, unit : str
        One line for help texts and its physical unit.
    to_json : callable, optional
        How the normalised value is written by ``hyperparameters()`` (default: arrays as
        lists, NumPy scalars as Python numbers).
    hyperparameter : bool
        False for inputs that are not settings (the model of a signal estimator).
    positional : bool
        Accept the argument by position (only the model of a signal estimator).
    """
    meta = {"doc": doc, "unit": unit, "to_json": to_json, "hyperparameter": hyperparameter}
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta, kw_only=not positional)
    return dataclasses.field(default=default, metadata=meta, kw_only=not positional)


def internal_field(default: Any = dataclasses.MISSING, *, init: Literal[False] = False) -> Any:
    """Declare a field a frozen dataclass (an estimator, a controller, a reference)
    derives from its arguments while it is built (not an argument, not a setting): the
    box, the packed settings, sizes, bound compiled functions. ``default`` is the value
    before ``__post_init__`` sets it (an array default is shared, read-only); without
    one, the field exists once ``__post_init__`` has set it with `set_field`. Internal
    fields are left out of ``__init__``, ``repr``, equality and hashing.

    ``init`` is always False: type checkers read the literal type of a field
    specifier's ``init`` parameter (PEP 681) to leave the field out of the ``__init__``
    they check calls against, as ``dataclasses.field(init=False)`` would."""
    if init is not False:
        raise TypeError("an internal field is never an argument of __init__ (init=False)")
    meta = {"hyperparameter": False, "internal": True}
    if default is dataclasses.MISSING:
        return dataclasses.field(init=False, repr=False, compare=False, metadata=meta)
    if isinstance(default, np.ndarray):
        return dataclasses.field(default_factory=lambda: default, init=False, repr=False,
                                 compare=False, metadata=meta)
    return dataclasses.field(default=default, init=False, repr=False, compare=False,
                             metadata=meta)


def set_field(obj: Any, name: str, value: Any) -> None:
    """Store a declared field of the frozen dataclass ``obj`` while it is built
    (``__post_init__`` only: the instance is frozen after): a normalised argument or an
    `internal_field`. A name the class does not declare is refused, so every attribute
    an instance holds is in its class body."""
    if name not in type(obj).__dataclass_fields__:
        raise AttributeError(f"{type(obj).__name__} declares no field {name!r}")
    object.__setattr__(obj, name, value)


_NO_FLOATS = np.zeros(0)
_NO_FLOATS.flags.writeable = False
_NO_INTS = np.zeros((0, 0), dtype=np.int64)
_NO_INTS.flags.writeable = False


def engine_source_files() -> list[Path]:
    """The files of the compiled engine: generated code that calls it depends on them."""
    return sorted(Path(_engine.__file__).parent.glob("_*.py"))


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


class StateView(NamedTuple):
    """The parts of an estimator's flat state a user reads, by name
    (`AbstractEstimator.state_view`).

    Attributes
    ----------
    theta : ndarray, shape (n,)
        The parameter estimate the state holds.
    covariance : ndarray, shape (n, n), or None
        The covariance the state holds (the least-squares family, the Kalman filters),
        else None.
    """

    theta: np.ndarray
    covariance: np.ndarray | None


@dataclass(frozen=True)
class EstimatorRun:
    """An estimator replayed over a record.

    Attributes
    ----------
    name : str
        Label of the estimator.
    theta : ndarray, shape (N, n)
        Estimate available at each sample, before the sample is used.
    prediction_error : ndarray, shape (N, m)
        A-priori prediction error, predicted minus measured:
        $e_k = A_k\\hat\\theta_k - y_k$ (regression family) or
        $f(x_k, u_k, \\hat\\theta_k) - \\dot x_k$ (signal family). MATLAB's
        ``EstimationError`` and padasip's ``e`` have the other sign: see
        [`estimation_error`][hopfield_id.estimators.EstimatorRun.estimation_error].
    final_state : ndarray
        State after the last sample; pass it to ``run`` to continue.
    parameter_names : tuple of str or None
        Names of the columns of ``theta``, when the run knows them (see
        [`with_names`][hopfield_id.estimators.EstimatorRun.with_names]); the tables use them.
    output_names : tuple of str or None
        Names of the columns of ``prediction_error``.
    """

    name: str
    theta: np.ndarray
    prediction_error: np.ndarray
    final_state: np.ndarray
    parameter_names: tuple[str, ...] | None = None
    output_names: tuple[str, ...] | None = None

    @property
    def estimation_error(self) -> np.ndarray:
        """Measured minus predicted, $y_k - A_k\\hat\\theta_k$: the sign of MATLAB's
        ``EstimationError`` and of padasip's ``e`` (``-prediction_error``)."""
        return -self.prediction_error

    def with_names(self, parameter_names: Sequence[str],
                   output_names: Sequence[str]) -> EstimatorRun:
        """The same run with named parameters and outputs (checked against the shapes)."""
        p, o = tuple(parameter_names), tuple(output_names)
        n, m = self.theta.shape[1], self.prediction_error.shape[1]
        if len(p) != n or len(o) != m:
            raise SettingError(f"need {n} parameter names and {m} output names; got "
                               f"{len(p)} and {len(o)}")
        return dataclasses.replace(self, parameter_names=p, output_names=o)

    def to_dataframe(
        self,
        time: np.ndarray | None = None,
        *,
        parameter_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
    ) -> pd.DataFrame:
        """Estimates and prediction errors, one row per sample (also ``to_pandas()``).

        Columns are ``t`` (when ``time`` is given), one per parameter (its name) and
        ``prediction_error.<output>`` (predicted minus measured). Names are the arguments,
        else the run's own ([`with_names`][hopfield_id.estimators.EstimatorRun.with_names]; runs of
        the pipeline's drivers carry
        them), else positional: ``theta[<j>]`` and the 0-based output index, which a run
        of bare arrays cannot avoid.
        """
        n, m = self.theta.shape[1], self.prediction_error.shape[1]
        pnames = list(parameter_names if parameter_names is not None
                      else self.parameter_names if self.parameter_names is not None
                      else [f"theta[{j}]" for j in range(n)])
        onames = list(output_names if output_names is not None
                      else self.output_names if self.output_names is not None
                      else [str(i) for i in range(m)])
        if len(pnames) != n or len(onames) != m:
            raise SettingError(f"need {n} parameter names and {m} output names; got "
                               f"{len(pnames)} and {len(onames)}")
        data: dict[str, np.ndarray] = {}
        if time is not None:
            data["t"] = np.asarray(time)
        for j, p in enumerate(pnames):
            data[p] = self.theta[:, j]
        for i, o in enumerate(onames):
            data[f"prediction_error.{o}"] = self.prediction_error[:, i]
        return pd.DataFrame(data)

    to_pandas = to_dataframe


#: Declared types of the settings that must be real numbers (see _check_number_settings).
_NUMBER_TYPES = frozenset({"float", "int", "float|None", "int|None", "None|float"})


def _as_float_array(value: Any, name: str) -> np.ndarray:
    if type(value) is np.ndarray and value.dtype == _F64:
        return value
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{name} must be numeric, got {type(value).__name__}") from exc
    # NumPy would read True as 1.0 and the text "1.5" as 1.5: neither is a measurement.
    if raw.dtype.kind in "bUSczmMV":
        raise DataError(f"{name} must hold real numbers, got an array of dtype {raw.dtype} "
                        "(booleans, text, complex numbers and dates are not measurements); "
                        "convert the data to floats first")
    try:
        return np.asarray(raw, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{name} must be numeric, got {type(value).__name__}") from exc


def _nonfinite_sample_error(label: str, k: int) -> DataError:
    return DataError(
        f"{label} holds a non-finite value (NaN or inf) at sample {k}; "
        "drop or repair such samples before estimating"
    )


def check_samples(A: Any, y: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate the shapes of a record of regression samples.

    Values are not scanned here: every compiled step refuses a non-finite sample and
    reports its index (see [`AbstractEstimator.run`][hopfield_id.estimators.AbstractEstimator.run]).

    Parameters
    ----------
    A : array_like, shape (N, m, n) or (N, n) for one output
    y : array_like, shape (N, m) or (N,)
    n : int
        Number of parameters expected.

    Returns
    -------
    A, y : C-contiguous float arrays of shapes (N, m, n) and (N, m).
    """
    A = _as_float_array(A, "A")
    y = _as_float_array(y, "y")
    if A.ndim == 2:
        A = A[:, None, :]
    if y.ndim == 1:
        y = y[:, None]
    if A.ndim != 3 or A.shape[2] != n:
        raise DataError(f"A must have shape (N, m, {n}) or (N, {n}); got {A.shape}")
    if y.shape != A.shape[:2]:
        raise DataError(f"y must have shape {A.shape[:2]} to match A {A.shape}; got {y.shape}")
    if A.shape[0] == 0:
        raise DataError("the record is empty: A and y need at least one sample")
    return np.ascontiguousarray(A), np.ascontiguousarray(y)


def check_signals(signal_names: Sequence[str], signals: Any) -> np.ndarray:
    """Validate a record of signals: shape ``(N, p)`` with columns ``signal_names``, finite."""
    Z = _as_float_array(signals, "signals")
    p = len(signal_names)
    if Z.ndim != 2 or Z.shape[1] != p:
        raise DataError(
            f"signals must have shape (N, {p}) with columns {', '.join(signal_names)}; "
            f"got shape {Z.shape}"
        )
    if Z.shape[0] == 0:
        raise DataError("signals is empty: need at least one sample")
    bad = ~np.isfinite(Z)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise DataError(
            f"signals contain a non-finite value at sample {row}, signal "
            f"{signal_names[col]!r}; clean or drop such samples first"
        )
    return np.ascontiguousarray(Z)


def sample_periods(dt: float | Sequence[float] | np.ndarray, N: int) -> np.ndarray:
    """Per-sample hold times from a scalar period or an array of periods."""
    arr = _as_float_array(dt, "dt")
    if arr.ndim == 0:
        arr = np.full(N, float(arr))
    if arr.shape != (N,):
        raise DataError(f"dt must be a scalar or have shape ({N},); got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise SettingError(
            "dt (the sample period) must be finite and > 0; "
            f"got min {np.nanmin(arr) if arr.size else 'n/a'}"
        )
    return np.ascontiguousarray(arr)


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class _EstimatorCore(abc.ABC):
    """What both families share: declared settings, derived read-outs, state checks."""

    #: Registry name, also the default label.
    name: ClassVar[str]
    family: ClassVar[Family]
    #: Descriptive entries appended to ``hyperparameters()`` (e.g. the integrator).
    notes: ClassVar[dict[str, Any]] = {}
    #: How the uncertainty diagnostics obtain the standard deviation of the final
    #: estimate: ``"least_squares"`` (the final estimate is, at least approximately, the
    #: least-squares solution over the samples weighted by ``least_squares_weights``:
    #: a heteroskedasticity-and-autocorrelation-consistent sandwich covariance from the
    #: record, ``hopfield_id.studies.diagnostics.hac_covariance``),
    #: ``"filter_covariance"`` (``covariance(state)`` is the covariance under the
    #: filter's noise model), or None (the estimate is no least-squares solution before
    #: convergence, so no standard deviation describes it).
    covariance_meaning: ClassVar[Literal["least_squares", "filter_covariance"] | None] = None

    label: str | None = setting(default=None, doc="name used in results",
                                hyperparameter=False)

    #: Number of parameters (from ``_validate``).
    n: int = internal_field(0)
    #: The box the estimates never leave (bounded estimators), else None.
    _box: ParameterBox | None = internal_field(None)
    #: The packed settings the compiled step reads (read-only).
    _hp: np.ndarray = internal_field(_NO_FLOATS)
    #: Length of the state made by ``init``: the compiled steps trust it (no bounds
    #: checks), so every state handed to them is checked against it.
    _state_size: int = internal_field(0)

    # -- construction -------------------------------------------------------------------
    def __post_init__(self) -> None:
        self._check_number_settings()
        self._set("n", int(self._validate()))
        if self.label is None:
            self._set("label", type(self).name)
        elif not isinstance(self.label, str) or not self.label:
            raise SettingError(f"label must be a non-empty string, got {self.label!r}")
        hp = np.ascontiguousarray(self._pack(), dtype=float)
        hp.flags.writeable = False
        self._set("_hp", hp)
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
        self._set("_state_size", int(np.asarray(self.init()).size))

    def _check_number_settings(self) -> None:
        """Refuse text and booleans for every setting declared as a number (``float``,
        ``int``, optionally ``None``): ``float("10")`` and ``float(True)`` would accept
        them, and a setting read from a file as text is a mistake to report, not to
        guess."""
        for f in _fields(self):
            if f.metadata.get("internal"):
                continue
            kind = str(f.type).replace(" ", "")
            if kind not in _NUMBER_TYPES:
                continue
            value = getattr(self, f.name)
            if value is None and kind.endswith("|None"):
                continue
            if isinstance(value, str | bytes | bytearray | bool | np.bool_ | np.str_
                          | np.bytes_ | complex | np.complexfloating):
                none = " or None" if kind.endswith("|None") else ""
                what = ("a time in seconds" if f.metadata.get("unit") == "s"
                        else "a real number")
                raise SettingError(Arg(f.name), f" must be {what}{none}, got {value!r} "
                                   f"(a {type(value).__name__}); pass it as a number, not "
                                   "as text or a boolean")

    def _set(self, name: str, value: Any) -> None:
        """Store a normalised setting or a declared internal field while the estimator is
        built (``__post_init__`` and ``_validate`` only: the instance is frozen after)."""
        set_field(self, name, value)

    def _set_box(self, box: ParameterBox) -> None:
        """Declare the box the estimates never leave (used by ``_validate`` only)."""
        self._set("_box", box)

    def least_squares_weights(self, state: np.ndarray, samples: int, sample_period: float
                              ) -> np.ndarray:
        """Weights $w_k \\ge 0$ of the last ``samples`` samples in the least-squares
        problem the final estimate solves, $\\min_\\theta \\sum_k w_k
        \\|y_k - A_k\\theta\\|^2$ (the last sample last).

        Only meaningful when ``covariance_meaning == "least_squares"``. The default is
        infinite memory, every sample weighted 1; estimators that forget override it.

        Parameters
        ----------
        state : ndarray
            The final state.
        samples : int
            How many of the latest samples to weight.
        sample_period : float
            Seconds between samples (for forgetting rates in 1/s).
        """
        del state, sample_period
        return np.ones(int(samples))

    def _set_bounded_start(self, lower: Any, upper: Any, theta0: Any) -> int:
        """Validate and store ``lower``, ``upper`` and ``theta0`` (strictly inside), declare
        the box, and return the number of parameters (bounded estimators' ``_validate``)."""
        from ..model.parameters import ParameterBox

        box = ParameterBox(lower=lower, upper=upper)
        self._set_box(box)
        self._set("lower", box.lower)
        self._set("upper", box.upper)
        start = parameter_vector(theta0, box.size, "theta0")
        box.require_inside(start, "theta0")
        self._set("theta0", start)
        return box.size

    @abc.abstractmethod
    def _validate(self) -> int:
        """Check and normalise the settings (with `_set`); return ``n``."""

    @abc.abstractmethod
    def _pack(self) -> np.ndarray:
        """The packed hyperparameters the compiled step reads."""

    @abc.abstractmethod
    def init(self, theta0: Any = None) -> np.ndarray:
        """Initial state whose estimate is ``theta0`` (full parameter values)."""

    # -- derived ------------------------------------------------------------------------
    @property
    def box(self) -> ParameterBox | None:
        """The box the estimates never leave, or None for an unbounded estimator."""
        return self._box

    @property
    def state_size(self) -> int:
        """Length of this estimator's state vector (as made by ``init``)."""
        return self._state_size

    @property
    def batch_key(self) -> tuple[Any, ...]:
        """Estimators with equal keys can share one compiled batch call."""
        return (type(self), self.n, self.state_size, self._hp.shape)

    @classmethod
    def settings(cls) -> tuple[dataclasses.Field[Any], ...]:
        """The declared settings (dataclass fields), in declaration order."""
        return tuple(f for f in _fields(cls) if f.metadata.get("hyperparameter", True))

    def hyperparameters(self) -> dict[str, Any]:
        """Every setting, JSON-serialisable, derived from the declared fields."""
        out: dict[str, Any] = {"method": type(self).name}
        for f in self.settings():
            value = getattr(self, f.name)
            convert = f.metadata.get("to_json")
            out[f.name] = convert(value) if convert is not None and value is not None \
                else _jsonable(value)
        out.update(self.notes)
        return out

    def replace(self, **changes: Any) -> Any:
        """A new estimator with some settings changed (validated again)."""
        names = {f.name for f in _fields(self) if f.init}
        unknown = sorted(set(changes) - names)
        if unknown:
            known = ", ".join(f.name for f in self.settings())
            raise SettingError(f"{type(self).__name__} has no setting "
                               f"{', '.join(unknown)}; its settings are {known}")
        return dataclasses.replace(self, **changes)

    def _checked_state(self, state: Any) -> np.ndarray:
        if type(state) is not np.ndarray or state.dtype != _F64:
            state = np.asarray(state, dtype=_F64)
        if state.shape != (self.state_size,):
            raise DataError(
                f"state must be a 1-D array of {self.state_size} floats, as made by "
                f"init(); got shape {state.shape}"
            )
        return state

    def state_view(self, state: np.ndarray) -> StateView:
        """The estimate and, when the state holds one, the covariance, of ``state`` (a
        state of `init`, ``update``, ``run``'s ``final_state`` or a stream's)."""
        state = self._checked_state(state)
        covariance = getattr(self, "covariance", None)
        return StateView(self.theta(state),
                         None if covariance is None else np.asarray(covariance(state)))

    @abc.abstractmethod
    def theta(self, state: np.ndarray) -> np.ndarray:
        """Parameter estimate held in ``state``."""

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.hyperparameters().items()
                         if k != "method")
        return f"{type(self).__name__}({args})"


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class AbstractEstimator(_EstimatorCore):
    """Regression family: frozen settings plus an explicit state, stepped by
    $(A_k, y_k)$ (see the module docs)."""

    family: ClassVar[Family] = "regression"
    #: The compiled functions (a row of ``_engine.KERNELS``, or a
    #: ``_engine.Kernel`` of an estimator defined elsewhere).
    kernel: ClassVar[_engine.Kernel]
    #: The kernel's code in the engine, derived from ``kernel`` (the switch of the
    #: compiled code).
    kind: ClassVar[int]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "kernel" in cls.__dict__:
            cls.kind = _engine.code_of(cls.kernel)

    @property
    def engine_arguments(self) -> tuple[int, np.ndarray]:
        """``(kind, packed settings)``: what the compiled engine reads, for compiled
        drivers that call it inside their own loop (read-only array).

        Raises
        ------
        SettingError
            The estimator's kernel is not a row of the engine's table: a compiled loop
            with a run-time ``kind`` dispatches over those rows only.
        """
        if not _engine.is_cached(self.kind):
            raise SettingError(f"{type(self).__name__} {self.label!r} has a kernel of its "
                               "own; compiled loops that step several estimators dispatch "
                               "over the package's kernels only (run it with run, update "
                               "or a stream)")
        return self.kind, self._hp

    def stream(self, state: np.ndarray | None = None) -> Stream:
        """This estimator with its state (``init()`` when None) in one preallocated
        buffer, updated in place by ``Stream.update(a, y, dt)``: the cheapest per-sample
        path for control loops (bit-identical to
        [`run`][hopfield_id.estimators.AbstractEstimator.run], see
        [`Stream`][hopfield_id.estimators._stream.Stream])."""
        return Stream(self, state)

    def theta(self, state: np.ndarray) -> np.ndarray:
        """Parameter estimate held in ``state``."""
        out = np.empty(self.n)
        _engine.readout(self.kind, self._hp, self._checked_state(state), out)
        return out

    def update(self, state: np.ndarray, A: Any, y: Any, dt: float) -> np.ndarray:
        """Advance ``state`` by one sample held for ``dt``; returns the new state.

        Parameters
        ----------
        state : ndarray
            Current state (not modified).
        A : array_like, shape (m, n) or (n,)
        y : array_like, shape (m,) or scalar
        dt : float
            Time the sample is held (the sample period), > 0.
        """
        if not 0.0 < dt < math.inf:
            raise SettingError(f"dt must be finite and > 0, got {dt!r}")
        hp = self._hp
        # The per-sample path is called in control loops: conversions are skipped when
        # the inputs already are float64 arrays (each costs about 0.1-0.3 us), and one
        # output given as a row and a scalar goes to a compiled entry that needs no 2-D
        # arrays built in Python.
        if (
            type(A) is np.ndarray
            and A.dtype == _F64
            and A.ndim == 1
            and A.shape[0] == self.n
            and isinstance(y, float)
            and type(state) is np.ndarray
            and state.dtype == _F64
            and state.shape == (self._state_size,)
        ):
            new = state.copy()
            status = _engine.step_one_output(self.kind, hp, new, A, y, float(dt))
            if status != 0:
                raise self._refused(status, 1)
            return new
        if type(A) is not np.ndarray or A.dtype != _F64:
            A = np.asarray(A, dtype=_F64)
        if A.ndim == 1:
            A = A.reshape(1, A.shape[0])
        if type(y) is not np.ndarray or y.dtype != _F64 or y.ndim != 1:
            # np.float64 is a float subclass: the common scalar case takes the short path.
            y = np.array((y,), dtype=_F64) if isinstance(y, float) else np.asarray(
                y, dtype=_F64).reshape(-1)
        if A.ndim != 2 or A.shape[1] != self.n or y.shape[0] != A.shape[0]:
            raise DataError(
                f"update expects A of shape (m, {self.n}) and y of shape (m,); "
                f"got A {A.shape} and y {y.shape}"
            )
        new = self._checked_state(state).copy()
        status = _engine.step(self.kind, hp, new, A, y, float(dt))
        if status != 0:
            raise self._refused(status, A.shape[0])
        return new

    def _refused(self, status: int, outputs: int, whose: str = "the state") -> DataError:
        """The error of a refused sample with ``outputs`` rows (kernel ``status`` != 0)."""
        expected = (self.hyperparameters().get("outputs") if status == WRONG_OUTPUTS
                    else None)
        return refusal_error(status, label=f"{type(self).__name__} {self.label!r}",
                             given_outputs=outputs, expected_outputs=expected, whose=whose)

    def run(
        self,
        A: Any,
        y: Any,
        dt: float | Sequence[float] | np.ndarray,
        *,
        state: np.ndarray | None = None,
    ) -> EstimatorRun:
        """Replay a record of samples.

        Parameters
        ----------
        A : array_like, shape (N, m, n)
        y : array_like, shape (N, m)
        dt : float or array of shape (N,)
            Hold time of each sample.
        state : ndarray, optional
            Start state; default `init` at its default estimate.

        Returns
        -------
        EstimatorRun
        """
        # The compiled steps refuse a non-finite sample and report where; the message is
        # made precise afterwards, so the record is not scanned twice.
        A, y = check_samples(A, y, self.n)
        dts = sample_periods(dt, A.shape[0])
        # Overflow is caught by the steps; a record too small to square is not (its
        # squares are zero: the estimate silently stays at its start), so it is refused
        # here. NaN fails the comparison below and is left to the steps, which refuse it.
        if A.size:
            largest = max(float(A.max()), -float(A.min()))
            if 0.0 < largest < UNDERFLOW:
                raise underflow_run_error(str(self.label), None, largest)
        z = (self.init() if state is None else self._checked_state(state)).copy()
        start = z.copy()  # to tell an overflowing sample from a diverging state
        N, m, n = A.shape
        thetas = np.empty((N, n))
        errors = np.empty((N, m))
        failed = _engine.run(self.kind, self._hp, z, A, y, dts, thetas, errors)
        if failed >= 0:
            for arr, what in ((A, "A"), (y, "y")):
                if not np.all(np.isfinite(arr[failed])):
                    raise _nonfinite_sample_error(what, failed)
            # A finite sample was refused: ask the step once more (on a copy) why.
            probe = z.copy()
            status = _engine.step(self.kind, self._hp, probe, A[failed], y[failed],
                                  float(dts[failed]))
            if status == WRONG_OUTPUTS:
                raise wrong_outputs_error(
                    f"{type(self).__name__} {self.label!r}", m,
                    self.hyperparameters().get("outputs"), f"the run stopped at sample {failed}")
            raise self._overflow_or_divergence(start, A[failed], y[failed],
                                               float(dts[failed]), failed)
        return EstimatorRun(str(self.label), thetas, errors, z)

    def _overflow_or_divergence(self, start: np.ndarray, a: np.ndarray, y: np.ndarray,
                                dt: float, failed: int) -> DataError:
        """Why the step refused the finite sample ``(a, y)``, judged from the run's start
        state ``start`` (the state at the failure may already hold part of the sample, as
        a sliding window's buffer does): if the step refuses the sample there too but
        takes it divided by its largest entry (the same regression y = A theta at a
        moderate scale), the sample's magnitude overflows the arithmetic and the fix is to
        rescale the signals; else the estimator's own state diverged."""
        largest = float(max(np.max(np.abs(a)), np.max(np.abs(y))))
        if 0.0 < float(np.max(np.abs(a))) < UNDERFLOW:
            return underflow_run_error(str(self.label), failed, float(np.max(np.abs(a))))
        if largest > 1.0:
            kind, hp = self.kind, self._hp
            as_given = _engine.step(kind, hp, start.copy(), a, y, dt)
            scaled = _engine.step(kind, hp, start.copy(), a / largest, y / largest, dt)
            if as_given != OK and scaled == OK:
                return overflow_run_error(str(self.label), failed, largest)
        return diverged_run_error(str(self.label), failed)


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class AbstractSignalEstimator(_EstimatorCore):
    """Signal family: stepped by one sample of the model's signals.

    Models that are not affine in their parameters have no regression
    $y = A\\theta$; these estimators see one sample $z$ of the model's signals
    (columns ``model.signals``: states, inputs, measured derivatives) per step. Their
    compiled loops are generated per model (`_signal_kernels`): subclasses set
    ``_module`` (the generated module) and ``_expo`` (an integer table, empty when unused)
    in ``_validate``.

    Attributes
    ----------
    model : GrayBoxModel
        The model the loops were generated from (read only for its compiled functions).
    n : int
        Number of parameters.
    m : int
        Number of regressed equations (prediction errors per sample).
    """

    family: ClassVar[Family] = "signals"

    model: GrayBoxModel = setting(positional=True, hyperparameter=False,
                                  doc="the model the estimator is generated for")
    #: The loops generated for the model (``_signal_kernels.loop_module``).
    _module: ModuleType | None = internal_field(None)
    #: The integer table the loops read (the Taylor energy's exponents; empty when
    #: unused).
    _expo: np.ndarray = internal_field(_NO_INTS)

    @property
    def _loops(self) -> ModuleType:
        module = self._module
        if module is None:
            raise RuntimeError(f"{type(self).__name__}._validate generated no loops")
        return module

    @property
    def signals(self) -> tuple[str, ...]:
        """Column order of a sample."""
        return self.model.signals

    @property
    def m(self) -> int:
        """Number of regressed equations."""
        return len(self.model.regressed)

    @property
    def batch_key(self) -> tuple[Any, ...]:
        """Signal estimators run one at a time (their loops are generated per model)."""
        return (id(self),)

    def theta(self, state: np.ndarray) -> np.ndarray:
        """Parameter estimate held in ``state``."""
        out = np.empty(self.n)
        self._loops.readout(self._hp, self._checked_state(state), out)
        return out

    def update(self, state: np.ndarray, z: Any, dt: float) -> np.ndarray:
        """Advance ``state`` by one signal sample ``z`` held for ``dt``; returns a new state.

        Parameters
        ----------
        state : ndarray
            Current state (not modified).
        z : array_like, shape (p,)
            One sample, columns [`signals`][hopfield_id.estimators.AbstractSignalEstimator.signals].
        dt : float
            Hold time (sample period), > 0.
        """
        z = np.asarray(z, dtype=np.float64)
        if z.shape != (len(self.signals),):
            raise DataError(
                f"update expects one sample of shape ({len(self.signals)},) with columns "
                f"{', '.join(self.signals)}; got shape {z.shape}"
            )
        if not (np.isfinite(dt) and dt > 0):
            raise SettingError(f"dt must be finite and > 0, got {dt!r}")
        new, status = self._loops.update_copy(
            self._hp, self._expo, self._checked_state(state), z, float(dt))
        if status != 0:
            raise nonfinite_update_error()
        return new

    def run(
        self,
        signals: Any,
        dt: float | Sequence[float] | np.ndarray,
        *,
        state: np.ndarray | None = None,
    ) -> EstimatorRun:
        """Replay a record of signal samples.

        Row ``k`` of the result holds the estimate available before sample ``k`` is used
        and its a-priori prediction error $e_k = f(x_k, u_k, \\hat\\theta_k) - \\dot x_k$
        (the exact model, whatever approximation the estimator uses internally).

        Parameters
        ----------
        signals : array_like, shape (N, p)
            Columns [`signals`][hopfield_id.estimators.AbstractSignalEstimator.signals].
        dt : float or array of shape (N,)
            Hold time of each sample.
        state : ndarray, optional
            Start state; default `init` at the default estimate.
        """
        Z = check_signals(self.signals, signals)
        dts = sample_periods(dt, Z.shape[0])
        z = (self.init() if state is None else self._checked_state(state)).copy()
        N = Z.shape[0]
        thetas = np.empty((N, self.n))
        errors = np.empty((N, self.m))
        failed = self._loops.run(self._hp, self._expo, z, Z, dts, thetas, errors)
        if failed >= 0:
            raise DataError(f"{self.label}: the state became non-finite at sample {failed}")
        return EstimatorRun(str(self.label), thetas, errors, z)


def _fields(obj: Any) -> tuple[dataclasses.Field[Any], ...]:
    """The dataclass fields of an estimator or estimator class."""
    return dataclasses.fields(obj)


def positive_float(value: Any, name: str, *, allow_zero: bool = False) -> float:
    """Validate a scalar setting."""
    if isinstance(value, bool):
        raise SettingError(Arg(name), f" must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise SettingError(Arg(name), f" must be a number, got {value!r}") from exc
    ok = v >= 0 if allow_zero else v > 0
    if not (np.isfinite(v) and ok):
        bound = ">= 0" if allow_zero else "> 0"
        raise SettingError(Arg(name), f" must be finite and {bound}, got {value!r}")
    return v


def integer_setting(value: Any, name: str, minimum: int) -> int:
    """Validate an integer setting ``>= minimum`` (bools refused)."""
    if isinstance(value, bool):
        raise SettingError(Arg(name), f" must be an integer >= {minimum}, got {value!r}")
    try:
        ok = int(value) == value
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok or int(value) < minimum:
        raise SettingError(Arg(name), f" must be an integer >= {minimum}, got {value!r}")
    return int(value)


def parameter_vector(value: Any, n: int, name: str) -> np.ndarray:
    """A length-``n`` vector from a scalar or a sequence, validated finite."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise SettingError(Arg(name), f" must be numeric, got {value!r}") from exc
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise SettingError(Arg(name), f" must be a scalar or have length {n}; got shape "
                           f"{arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SettingError(Arg(name), f" must be finite, got {arr}")
    return arr.copy()


def require_in_closed_box(box: ParameterBox, theta: np.ndarray, name: str) -> None:
    """Refuse an estimate outside the closed box $[\\ell, u]$, naming the first
    offending entry (estimators that clip may start on a bound; the networks need
    [`require_inside`][hopfield_id.model.ParameterBox.require_inside])."""
    bad = np.flatnonzero((theta < box.lower) | (theta > box.upper))
    if bad.size:
        j = int(bad[0])
        raise SettingError(Arg(name), f"[{j}] = {theta[j]} is outside the box "
                           f"[{box.lower[j]}, {box.upper[j]}]")


def vector_setting(value: np.ndarray) -> float | list[float]:
    """Compact JSON form of a per-parameter setting: a scalar when all entries agree."""
    return float(value[0]) if np.all(value == value[0]) else value.tolist()
