"""A streaming estimator that owns its state: the per-sample path of control loops.

[`AbstractEstimator.update`][hopfield_id.estimators.AbstractEstimator.update] is pure: it checks its
arguments, copies the state and
returns a new one, so every call converts and validates the state and passes three
arrays through Numba's dispatcher. [`Stream`][hopfield_id.estimators._stream.Stream] does those
things once. It holds the
packed settings, the state and every scratch array in one preallocated buffer, and
[`Stream.update`][hopfield_id.estimators._stream.Stream.update] mutates it: per call, the checks on
the sample (the same as
``update``'s) and one compiled call with two arrays. The compiled step is the one
[`AbstractEstimator.run`][hopfield_id.estimators.AbstractEstimator.run] replays, so a stream fed a
record ends in the state
``run`` ends in, bit for bit.

Layout of the buffer (float64):
``[hp | state | work | sample row | y | theta row | estimate]``.
The step runs on ``work`` and is committed to ``state`` only when the kernel accepts it,
so a refused sample leaves the stream as it was (as ``update`` leaves its argument).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any, NamedTuple

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

from .._numba_cache import invalidate_with_siblings
from ..errors import DataError, SettingError
from . import _engine
from . import _kernels as K

__all__ = ["Stream"]

_F64 = np.dtype(np.float64)
_INF = math.inf

# Cached functions here may inline code of any estimators/_*.py (see _numba_cache).
invalidate_with_siblings(__file__)

_jit = numba.njit(cache=True, fastmath=False, nogil=True)
_inline = numba.njit(cache=True, fastmath=False, nogil=True, inline="always")


@_inline
def _commit(status: int, z: np.ndarray, work: np.ndarray) -> int:
    """Keep the step's result only when the kernel accepted it (the kernels refuse a
    non-finite sample before touching the state, and some check the new state)."""
    if status == K.OK:
        for j in range(work.shape[0]):
            z[j] = work[j]
    return status


@intrinsic
def _address(typingctx: Any, arr: Any, offset: Any) -> Any:
    """Pointer to ``arr[offset]`` (a 1-D C-contiguous float64 array)."""
    sig = types.CPointer(types.float64)(arr, offset)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        return builder.gep(ary.data, [args[1]])

    return sig, codegen


@_inline
def _borrow(mem: Any, offset: Any, shape: Any) -> Any:
    """``mem[offset:]`` as an array of ``shape`` that holds no reference to ``mem``.

    A slice or reshape of ``mem`` would count a reference (an atomic increment and
    decrement of ``mem``'s reference count per view, per call): with the seven views a
    step needs, that took more time than the step itself. These views are used only
    while the caller holds ``mem``.
    """
    return numba.carray(_address(mem, offset), shape)


@_inline
def _views(mem: Any, n: Any) -> Any:
    H = int(mem[0])
    S = int(mem[1])
    o = 2 + H + 2 * S
    return (_borrow(mem, 2, H), _borrow(mem, 2 + H, S), _borrow(mem, 2 + H + S, S),
            _borrow(mem, o, (1, 1, n)), _borrow(mem, o + n, (1, 1)),
            _borrow(mem, o + n + 1, (1, n)))


class _Steps(NamedTuple):
    """The compiled calls of a stream of one kind (arguments: the buffer first)."""

    one_output: Callable[..., int]
    general: Callable[..., int]
    theta_of: Callable[..., np.ndarray]
    one_output_theta: Callable[..., int]


def _compile(kind: int) -> _Steps:
    """The one-output step, the general step, the readout and the one-output step with
    the readout into the buffer of ``kind``, ``kind`` a closure constant
    (as in `hopfield_id.estimators._engine._compile`)."""
    jit, _ = _engine.jit_options(kind)

    @jit
    def one_output(mem: Any, a: Any, y0: Any, h: Any) -> Any:
        n = a.shape[0]
        hp, z, work, As, ys, row = _views(mem, n)
        for j in range(z.shape[0]):
            work[j] = z[j]
        for j in range(n):
            As[0, 0, j] = a[j]
        ys[0, 0] = y0
        # What _engine.run replays for one output (the kernel's fused step if it has one).
        status = _engine.kernel_one_output_step(kind, hp, work, As, ys, h, row)
        return _commit(status, z, work)

    @jit
    def general(mem: Any, A: Any, y: Any, h: Any) -> Any:
        hp, z, work, _, _, _ = _views(mem, A.shape[1])
        for j in range(z.shape[0]):
            work[j] = z[j]
        return _commit(_engine.kernel_step(kind, hp, work, A, y, h), z, work)

    @jit
    def theta_of(mem: Any, n: Any) -> Any:
        # The readout of _engine.readout, on the buffer: one array through the
        # dispatcher instead of three, and no Python-level wrapper (0.95 -> 0.4 us).
        hp, z, _, _, _, _ = _views(mem, n)
        out = np.empty(n)
        _engine.kernel_readout(kind, hp, z, out)
        return out

    @jit
    def one_output_theta(mem: Any, a: Any, y0: Any, h: Any) -> Any:
        # The step and the readout of the new estimate into the buffer's last n floats,
        # in one dispatch: a second call (theta_of) and the array it boxes cost more than
        # the step itself (OnlineEstimator.update returns the estimate every sample).
        status = one_output(mem, a, y0, h)
        n = a.shape[0]
        hp, z, _, _, _, _ = _views(mem, n)
        _engine.kernel_readout(kind, hp, z, _borrow(mem, mem.shape[0] - n, n))
        return status

    return _Steps(one_output, general, theta_of, one_output_theta)


_COMPILED: dict[int, _Steps] = {}
_LOCK = threading.Lock()


def _steps(kind: int) -> _Steps:
    steps = _COMPILED.get(kind)
    if steps is None:
        _engine.kernel_of(kind)  # refuses an unknown code
        with _LOCK:
            steps = _COMPILED.setdefault(int(kind), _compile(int(kind)))
    return steps


class Stream:
    """An estimator and its state, advanced in place one sample at a time.

    Build it with ``Stream(estimator)`` (or the estimator's ``stream()``); the settings
    are the estimator's, frozen. Inputs are checked as by
    [`AbstractEstimator.update`][hopfield_id.estimators.AbstractEstimator.update]; the fast path is
    a float64 row of length ``n``
    with a float output, anything else is converted and checked as ``update`` does.

    Parameters
    ----------
    estimator : AbstractEstimator
    state : array_like, optional
        Start state (default ``estimator.init()``), copied.

    Examples
    --------
    >>> import numpy as np
    >>> from hopfield_id.estimators import Hopfield
    >>> est = Hopfield(beta=1.0, lower=[-2.0, -2.0], upper=[2.0, 2.0], theta0=[0.0, 0.0])
    >>> s = Stream(est)
    >>> for k in range(1000):
    ...     a = np.array([np.sin(0.01 * k), 1.0])
    ...     s.update(a, float(a @ [1.0, -0.5]), 1e-2)
    >>> bool(np.all(np.abs(s.theta - [1.0, -0.5]) < 0.05))
    True
    """

    __slots__ = ("_estimate", "_estimator", "_general", "_mem", "_n", "_one",
                 "_one_theta", "_state", "_theta")

    # The estimator is typed Any: base imports this module (its ``stream()``), so naming
    # AbstractEstimator here would make an import cycle.
    def __init__(self, estimator: Any, state: Any = None) -> None:
        z = estimator.init() if state is None else estimator._checked_state(state)
        hp = estimator._hp
        n = estimator.n
        H, S = hp.shape[0], z.shape[0]
        mem = np.zeros(2 + H + 2 * S + 3 * n + 1)
        mem[0], mem[1] = H, S
        mem[2:2 + H] = hp
        mem[2 + H:2 + H + S] = z
        self._estimator = estimator
        self._n = n
        self._mem = mem
        self._state = mem[2 + H:2 + H + S]  # a view: update() moves it in place
        self._estimate = mem[mem.shape[0] - n:]  # written by update_theta's step
        self._one, self._general, self._theta, self._one_theta = _steps(estimator.kind)

    def update(self, A: Any, y: Any, dt: float) -> None:
        """Advance the state in place by one sample held for ``dt``.

        Parameters
        ----------
        A : array_like, shape (n,) or (m, n)
        y : float or array_like of shape (m,)
        dt : float
            Time the sample is held (the sample period), > 0.

        Raises
        ------
        DataError
            The sample or the new state is not finite (the state is left unchanged), or
            the shapes do not fit.
        SettingError
            ``dt`` is not finite and > 0.
        """
        # The fast path: a float64 row of length n, a float output and hold time. Each
        # test is the cheapest Python has for it (``dtype is`` holds for every array
        # NumPy makes as float64; an equal dtype that is another object takes the
        # converting path, which gives the same result).
        if (type(A) is np.ndarray and A.dtype is _F64 and A.ndim == 1 and len(A) == self._n
                and isinstance(y, float) and type(dt) is float and 0.0 < dt < _INF):
            status = self._one(self._mem, A, y, dt)
            if status != 0:
                raise self._refused(status, 1)
            return
        self._update_any(A, y, dt)

    def update_theta(self, A: Any, y: Any, dt: float) -> np.ndarray:
        """[`update`][hopfield_id.estimators._stream.Stream.update], then return
        [`theta`][hopfield_id.estimators._stream.Stream.theta] (the new estimate, a new array).

        The same step and the same readout as ``update`` followed by ``theta``, bit for
        bit, in one compiled call on the fast path (a float64 row and a float output).
        """
        if (type(A) is np.ndarray and A.dtype is _F64 and A.ndim == 1 and len(A) == self._n
                and isinstance(y, float) and type(dt) is float and 0.0 < dt < _INF):
            status = self._one_theta(self._mem, A, y, dt)
            if status != 0:
                raise self._refused(status, 1)
            return self._estimate.copy()
        self._update_any(A, y, dt)
        return self.theta

    def update_row(self, a: np.ndarray, y: float, dt: float) -> np.ndarray:
        """[`update_theta`][hopfield_id.estimators._stream.Stream.update_theta] for one output, a
        row ``a`` (float64, shape ``(n,)``) and a
        float ``y``: the samples a caller that builds them itself knows to be such (an
        [`OnlineEstimator`][hopfield_id.simulation.OnlineEstimator]), so only the row's length (the
        compiled step trusts it) and the hold time are tested.

        Returns
        -------
        ndarray, shape (n,)
            The new estimate (a new array).

        Raises
        ------
        DataError
            The estimator refused the sample (the state is left unchanged), or the shapes
            do not fit.
        SettingError
            ``dt`` is not finite and > 0.
        """
        if len(a) == self._n and 0.0 < dt < _INF:
            if self._one_theta(self._mem, a, y, dt) == 0:
                return self._estimate.copy()
        # Refused (the state unchanged) or off the tested path: the checked call gives
        # the estimator's reason.
        return self.update_theta(a, y, dt)

    def _update_any(self, A: Any, y: Any, dt: Any) -> None:
        """[`update`][hopfield_id.estimators._stream.Stream.update] for inputs off the fast path:
        converted and checked as by
        [`AbstractEstimator.update`][hopfield_id.estimators.AbstractEstimator.update]."""
        if not 0.0 < dt < _INF:
            raise SettingError(f"dt must be finite and > 0, got {dt!r}")
        dt = float(dt)
        try:
            A = np.asarray(A, dtype=_F64)
            y = np.asarray(y, dtype=_F64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise DataError(f"A and y must be numeric; {exc}") from exc
        if A.ndim == 1:
            A = A.reshape(1, A.shape[0])
        if A.ndim != 2 or A.shape[1] != self._n or y.shape[0] != A.shape[0]:
            raise DataError(
                f"update expects A of shape (m, {self._n}) and y of shape (m,); "
                f"got A {A.shape} and y {y.shape}"
            )
        A = np.ascontiguousarray(A)
        if A.shape[0] == 1:
            status = self._one(self._mem, A[0], float(y[0]), dt)
        else:
            status = self._general(self._mem, A, np.ascontiguousarray(y), dt)
        if status != 0:
            raise self._refused(status, A.shape[0])

    def _refused(self, status: int, outputs: int) -> DataError:
        """The error of a refused sample (the estimator's own message, see ``update``)."""
        return self._estimator._refused(status, outputs, "the stream's state")

    @property
    def estimator(self) -> Any:
        """The estimator whose settings this stream runs."""
        return self._estimator

    @property
    def state(self) -> np.ndarray:
        """A copy of the current state (pass it to ``run`` or ``update`` to continue)."""
        return self._state.copy()

    @property
    def theta(self) -> np.ndarray:
        """The current parameter estimate."""
        return self._theta(self._mem, self._n)

    def __repr__(self) -> str:
        return f"Stream({self._estimator!r})"
