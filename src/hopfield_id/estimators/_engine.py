"""The compiled loops of every regression estimator, compiled one kernel at a time.

An estimator's compiled functions are one `Kernel`: its step, its read-out and,
for first-order laws, a fused step for one output and a vectorised batch. The kernels of
this package are the rows of `KERNELS`; an estimator's integer ``kind`` is its
kernel's row there (`code_of`, set on the class from its ``kernel``), the one
switch the compiled code needs. The functions of this module (`step`,
`readout`, `step_one_output`, `run`, `run_every`,
[`run_batch`][hopfield_id.estimators.run_batch], `run_batch_every`) take that ``kind`` first and
call the entry
points compiled for it.

The entry points are built on first use by `_compile`: closures in which ``kind``
is a constant. Numba types a constant integer as a literal, so the dispatch functions
(`kernel_step`, `kernel_readout`, `kernel_one_output_step`,
`kernel_one_output_at`, resolved through ``numba.extending.overload``) pick the
kernel's functions while typing: only the kernel in use is compiled, and cached on disk
under a key that includes ``kind``. (Numba's cache cannot store functions that close over
other jitted functions, whose pickled identity changes from run to run; an integer is
fine.)

A `Kernel` that is not a row of `KERNELS` (an estimator defined outside
this package) gets a code of its own in this process and entry points that are compiled
without the disk cache, whose keys would not tell two such kernels apart across runs.

Compiled code with a run-time ``kind`` (the compiled co-simulation of
`hopfield_id.simulation._fused` steps several estimators in one loop) calls
`step` and `readout` as well: inside a jitted function they dispatch over
every row of `KERNELS`.

[`run_batch`][hopfield_id.estimators.run_batch] and `run_batch_every` send a kernel with a
vectorised batch
(``Kernel.lanes``, several trajectories per instruction, the same results bit for bit)
one-output records where `hopfield_id.estimators._kernels_batch` reproduces the C
library's ``expm1``; every other case replays trajectory by trajectory in parallel
threads.

Adding an estimator is described once, in [`hopfield_id.estimators.registry`][].
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numba
import numpy as np
from numba import types
from numba.core.errors import TypingError
from numba.extending import overload

from .._numba_cache import invalidate_with_siblings
from . import _kernels as K
from . import _kernels_batch as KB
from . import _kernels_filtered as KF
from . import _kernels_ls as LS
from . import _kernels_projected_rls as KP
from . import _kernels_recommended as KR

# Cached functions here may inline code of any estimators/_*.py (see _numba_cache).
invalidate_with_siblings(__file__)

UNKNOWN_KIND = -1
#: First code given to a kernel outside ``KERNELS``.
EXTENSION_CODES = 1000

_OPTIONS: dict[str, Any] = {"fastmath": False, "nogil": True}
_jit = numba.njit(cache=True, **_OPTIONS)
_inline = numba.njit(cache=True, inline="always", **_OPTIONS)
_pjit = numba.njit(cache=True, parallel=True, **_OPTIONS)
_jit_uncached = numba.njit(**_OPTIONS)
_pjit_uncached = numba.njit(parallel=True, **_OPTIONS)


@dataclass(frozen=True, eq=False)
class Kernel:
    """The compiled functions of one regression estimator.

    Attributes
    ----------
    name : str
        Name of the kernel (unique among `KERNELS`).
    step : callable
        ``step(hp, z, A, y, h) -> status``: advance state ``z`` in place by one sample
        ``(A, y)`` of shapes ``(m, n)``, ``(m,)`` held for ``h``; return ``_kernels.OK``,
        ``_kernels.NONFINITE`` (``z`` unchanged when the sample is not finite) or another
        status of ``_kernels`` with its message in ``_refusals.py``.
    readout : callable
        ``readout(hp, z, theta)``: write the estimate held in ``z`` to ``theta``.
    one_output_step : callable, optional
        ``(hp, z, As, ys, h, scratch) -> status``: `step` for one output
        (``As`` (1, 1, n), ``ys`` (1, 1), ``scratch`` (1, n) free to overwrite), the same
        operations without the general case; with `one_output_at`.
    one_output_at : callable, optional
        ``(hp, z, As, ys, k, h, thetas, errors, row) -> status``: record the estimate
        before sample ``k`` at ``thetas[row]`` and its prediction error at
        ``errors[row]``, then step, for records with one output (see `run`).
    lanes : callable, optional
        A vectorised `run_batch_every` for one output (``_kernels_batch``).
    """

    name: str
    step: Callable[..., int]
    readout: Callable[..., None]
    one_output_step: Callable[..., int] | None = None
    one_output_at: Callable[..., int] | None = None
    lanes: Callable[..., None] | None = None

    def __post_init__(self) -> None:
        if (self.one_output_step is None) != (self.one_output_at is None):
            raise ValueError(f"kernel {self.name!r}: give one_output_step and "
                             "one_output_at together, or neither")

    @property
    def fused(self) -> bool:
        """Whether the kernel has its own one-output step."""
        return self.one_output_at is not None


# -- the fused one-output steps of the first-order laws ------------------------------------
# They read the sample by index and record while stepping (no per-sample views or array
# calls), with the results of the general step and record.


@_inline
def _hopfield_one_step(hp: np.ndarray, z: np.ndarray, As: np.ndarray, ys: np.ndarray,
                       h: float, scratch: np.ndarray) -> int:
    return K.hopfield_m1_step_at(hp, z, As, ys, 0, h, scratch, ys, 0, False)


@_inline
def _hopfield_one_at(hp: np.ndarray, z: np.ndarray, As: np.ndarray, ys: np.ndarray,
                     k: int, h: float, thetas: np.ndarray, errors: np.ndarray,
                     row: int) -> int:
    return K.hopfield_m1_step_at(hp, z, As, ys, k, h, thetas, errors, row, True)


@_inline
def _gradient_one_step(hp: np.ndarray, z: np.ndarray, As: np.ndarray, ys: np.ndarray,
                       h: float, scratch: np.ndarray) -> int:
    return K.gradient_m1_step_at(hp, z, As, ys, 0, h, scratch, ys, 0)


#: The kernels of this package; a kernel's row is its ``kind``.
KERNELS: tuple[Kernel, ...] = (
    Kernel("gradient", K.gradient_step, K.gradient_readout, _gradient_one_step,
           K.gradient_m1_step_at, KB.gradient_lanes),
    Kernel("hopfield", K.hopfield_step, K.hopfield_readout, _hopfield_one_step,
           _hopfield_one_at, KB.hopfield_lanes),
    Kernel("rls", LS.rls_step, LS.theta_readout),
    Kernel("kalman", LS.kalman_step, LS.theta_readout),
    Kernel("nlms", LS.nlms_step, LS.theta_readout),
    Kernel("sliding_window", LS.window_step, LS.theta_readout),
    Kernel("continuous_ls", LS.continuous_ls_step, LS.theta_readout),
    Kernel("filtered_hopfield", KF.filtered_hopfield_step, KF.filtered_hopfield_readout),
    Kernel("recommended", KR.recommended_step, KR.recommended_readout),
    Kernel("projected_rls", KP.projected_rls_step, KP.projected_rls_readout),
)

_BY_NAME = {k.name: k for k in KERNELS}
_CODES = {id(k): i for i, k in enumerate(KERNELS)}
_EXTENSIONS: list[Kernel] = []
_EXTENSIONS_LOCK = threading.Lock()


def kernel(name: str) -> Kernel:
    """The row of `KERNELS` called ``name``."""
    return _BY_NAME[name]


def code_of(kern: Kernel) -> int:
    """The ``kind`` of ``kern``: its row in `KERNELS`, else a code of its own in
    this process (from `EXTENSION_CODES` on)."""
    code = _CODES.get(id(kern))
    if code is None:
        with _EXTENSIONS_LOCK:
            code = _CODES.get(id(kern))
            if code is None:
                _EXTENSIONS.append(kern)
                code = EXTENSION_CODES + len(_EXTENSIONS) - 1
                _CODES[id(kern)] = code
    return code


def kernel_of(kind: int) -> Kernel:
    """The kernel whose code is ``kind`` (see `code_of`)."""
    kind = int(kind)
    if 0 <= kind < len(KERNELS):
        return KERNELS[kind]
    if 0 <= kind - EXTENSION_CODES < len(_EXTENSIONS):
        return _EXTENSIONS[kind - EXTENSION_CODES]
    raise ValueError(f"unknown estimator kind {kind!r}; the engine has the codes "
                     f"0-{len(KERNELS) - 1} of KERNELS and those code_of gave")


def is_cached(kind: int) -> bool:
    """Whether the entry points of ``kind`` are cached on disk (rows of `KERNELS`)."""
    return 0 <= int(kind) < len(KERNELS)


def jit_options(kind: int) -> tuple[Callable[..., Any], Callable[..., Any]]:
    """The decorators (serial, parallel) that compile entry points of ``kind``."""
    return (_jit, _pjit) if is_cached(kind) else (_jit_uncached, _pjit_uncached)


# -- the dispatch: a kernel's functions chosen while typing ---------------------------------


def kernel_step(kind: int, hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray,
                h: float) -> int:
    """The step of kernel ``kind`` (compiled code only)."""
    raise NotImplementedError("kernel_step is called from compiled code only")


def kernel_readout(kind: int, hp: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
    """The read-out of kernel ``kind`` (compiled code only)."""
    raise NotImplementedError("kernel_readout is called from compiled code only")


def kernel_one_output_step(kind: int, hp: np.ndarray, z: np.ndarray, As: np.ndarray,
                           ys: np.ndarray, h: float, scratch: np.ndarray) -> int:
    """The one-output step of kernel ``kind`` (its fused one, else its step; compiled
    code only, ``kind`` a constant)."""
    raise NotImplementedError("kernel_one_output_step is called from compiled code only")


def kernel_one_output_at(kind: int, hp: np.ndarray, z: np.ndarray, As: np.ndarray,
                         ys: np.ndarray, k: int, h: float, thetas: np.ndarray,
                         errors: np.ndarray, row: int) -> int:
    """Record and step for one output (the fused form of kernel ``kind``, else its
    read-out and step; compiled code only, ``kind`` a constant)."""
    raise NotImplementedError("kernel_one_output_at is called from compiled code only")


def _step_from(kind: int, first: int, hp: np.ndarray, z: np.ndarray, A: np.ndarray,
               y: np.ndarray, h: float) -> int:
    raise NotImplementedError


def _readout_from(kind: int, first: int, hp: np.ndarray, z: np.ndarray,
                  theta: np.ndarray) -> None:
    raise NotImplementedError


def _literal_kernel(kind: Any, what: str) -> Kernel:
    if not isinstance(kind, types.IntegerLiteral):
        raise TypingError(f"{what} needs a constant kind, got {kind}")
    return kernel_of(kind.literal_value)


# Numba demands the typing functions' signatures equal the implementations' (annotations
# included): both are annotated Any.


@overload(kernel_step, prefer_literal=True, inline="always", jit_options=_OPTIONS)
def _kernel_step(kind: Any, hp: Any, z: Any, A: Any, y: Any, h: Any) -> Any:
    if isinstance(kind, types.IntegerLiteral):
        f = kernel_of(kind.literal_value).step

        def impl(kind: Any, hp: Any, z: Any, A: Any, y: Any, h: Any) -> Any:
            return f(hp, z, A, y, h)

        return impl

    def run_time(kind: Any, hp: Any, z: Any, A: Any, y: Any, h: Any) -> Any:
        return _step_from(kind, 0, hp, z, A, y, h)

    return run_time


@overload(kernel_readout, prefer_literal=True, inline="always", jit_options=_OPTIONS)
def _kernel_readout(kind: Any, hp: Any, z: Any, theta: Any) -> Any:
    if isinstance(kind, types.IntegerLiteral):
        f = kernel_of(kind.literal_value).readout

        def impl(kind: Any, hp: Any, z: Any, theta: Any) -> Any:
            f(hp, z, theta)

        return impl

    def run_time(kind: Any, hp: Any, z: Any, theta: Any) -> Any:
        _readout_from(kind, 0, hp, z, theta)

    return run_time


# The run-time dispatch: one comparison per row of KERNELS, unrolled while typing (each
# overload handles row ``first`` and passes the rest on with the next literal). The rows
# are calls, not inlined: inlining the chain retypes every deeper level at each level,
# which made one compiled co-simulation loop take more than ten minutes to compile.


@overload(_step_from, prefer_literal=True, jit_options=_OPTIONS)
def _step_from_row(kind: Any, first: Any, hp: Any, z: Any, A: Any, y: Any, h: Any) -> Any:
    row = first.literal_value
    if row >= len(KERNELS):
        def none(kind: Any, first: Any, hp: Any, z: Any, A: Any, y: Any, h: Any) -> Any:
            return UNKNOWN_KIND

        return none
    f = KERNELS[row].step
    after = row + 1

    def impl(kind: Any, first: Any, hp: Any, z: Any, A: Any, y: Any, h: Any) -> Any:
        if kind == row:
            return f(hp, z, A, y, h)
        return _step_from(kind, after, hp, z, A, y, h)

    return impl


@overload(_readout_from, prefer_literal=True, jit_options=_OPTIONS)
def _readout_from_row(kind: Any, first: Any, hp: Any, z: Any, theta: Any) -> Any:
    row = first.literal_value
    if row >= len(KERNELS):
        def none(kind: Any, first: Any, hp: Any, z: Any, theta: Any) -> Any:
            pass

        return none
    f = KERNELS[row].readout
    after = row + 1

    def impl(kind: Any, first: Any, hp: Any, z: Any, theta: Any) -> Any:
        if kind == row:
            f(hp, z, theta)
        else:
            _readout_from(kind, after, hp, z, theta)

    return impl


@overload(kernel_one_output_step, prefer_literal=True, inline="always",
          jit_options=_OPTIONS)
def _kernel_one_output_step(kind: Any, hp: Any, z: Any, As: Any, ys: Any, h: Any,
                            scratch: Any) -> Any:
    kern = _literal_kernel(kind, "kernel_one_output_step")
    one = kern.one_output_step
    if one is not None:
        def fused(kind: Any, hp: Any, z: Any, As: Any, ys: Any, h: Any,
                  scratch: Any) -> Any:
            return one(hp, z, As, ys, h, scratch)

        return fused
    f = kern.step

    def general(kind: Any, hp: Any, z: Any, As: Any, ys: Any, h: Any, scratch: Any) -> Any:
        return f(hp, z, As[0], ys[0], h)

    return general


@overload(kernel_one_output_at, prefer_literal=True, inline="always", jit_options=_OPTIONS)
def _kernel_one_output_at(kind: Any, hp: Any, z: Any, As: Any, ys: Any, k: Any, h: Any,
                          thetas: Any, errors: Any, row: Any) -> Any:
    kern = _literal_kernel(kind, "kernel_one_output_at")
    at = kern.one_output_at
    if at is not None:
        def fused(kind: Any, hp: Any, z: Any, As: Any, ys: Any, k: Any, h: Any,
                  thetas: Any, errors: Any, row: Any) -> Any:
            return at(hp, z, As, ys, k, h, thetas, errors, row)

        return fused

    def general(kind: Any, hp: Any, z: Any, As: Any, ys: Any, k: Any, h: Any,
                thetas: Any, errors: Any, row: Any) -> Any:
        return _any_at(kind, hp, z, As, ys, k, h, thetas, errors, row)

    return general


# -- the generic loops, inlined into every kind's entry points ----------------------------


@_inline
def _step_one_output(kind: int, hp: np.ndarray, z: np.ndarray, a: np.ndarray, y0: float,
                     h: float) -> int:
    n = a.shape[0]
    As = np.empty((1, 1, n))
    ys = np.empty((1, 1))
    scratch = np.empty((1, n))
    for j in range(n):
        As[0, 0, j] = a[j]
    ys[0, 0] = y0
    return kernel_one_output_step(kind, hp, z, As, ys, h, scratch)


@_inline
def _any_at(
    kind: int,
    hp: np.ndarray,
    z: np.ndarray,
    As: np.ndarray,
    ys: np.ndarray,
    k: int,
    h: float,
    thetas: np.ndarray,
    errors: np.ndarray,
    row: int,
) -> int:
    """Record the estimate before sample ``k`` and its prediction error at ``row``, then
    step."""
    m = As.shape[1]
    n = As.shape[2]
    kernel_readout(kind, hp, z, thetas[row])
    for i in range(m):
        acc = -ys[k, i]
        for j in range(n):
            acc += As[k, i, j] * thetas[row, j]
        errors[row, i] = acc
    return kernel_step(kind, hp, z, As[k], ys[k], h)


@_inline
def _one_output_at(kind: int, hp: np.ndarray, z: np.ndarray, As: np.ndarray,
                   ys: np.ndarray, k: int, h: float, thetas: np.ndarray,
                   errors: np.ndarray, row: int) -> int:
    """`_any_at` for one output, by the kernel's fused step when it has one."""
    return kernel_one_output_at(kind, hp, z, As, ys, k, h, thetas, errors, row)


@_inline
def _run(kind: int, step_at: Callable[..., int], hp: np.ndarray, z: np.ndarray,
         As: np.ndarray, ys: np.ndarray, dts: np.ndarray, thetas: np.ndarray,
         errors: np.ndarray) -> int:
    for k in range(As.shape[0]):
        if step_at(kind, hp, z, As, ys, k, dts[k], thetas, errors, k) != 0:
            return k
    return -1


@_inline
def _run_every(kind: int, step_at: Callable[..., int], hp: np.ndarray, z: np.ndarray,
               As: np.ndarray, ys: np.ndarray, dts: np.ndarray, every: int,
               thetas: np.ndarray, errors: np.ndarray, sq_errors: np.ndarray) -> int:
    N = As.shape[0]
    m = As.shape[1]
    n = As.shape[2]
    theta = np.empty((1, n))
    err = np.empty((1, m))
    for i in range(m):
        sq_errors[i] = 0.0
    for k in range(N):
        status = step_at(kind, hp, z, As, ys, k, dts[k], theta, err, 0)
        for i in range(m):
            sq_errors[i] += err[0, i] * err[0, i]
        if k % every == 0:
            r = k // every
            for j in range(n):
                thetas[r, j] = theta[0, j]
            for i in range(m):
                errors[r, i] = err[0, i]
        if status != 0:
            return k
    return -1


# -- one kind's entry points --------------------------------------------------------------


class _Entries(NamedTuple):
    """The jitted entry points of one estimator kind (arguments as the module-level
    functions of the same name, without ``kind``). ``run_m1`` and ``run_every_m1`` take
    records with one output only; for kernels without a fused one-output step they are
    ``run`` and ``run_every``."""

    step: Callable[..., int]
    readout: Callable[..., None]
    step_one_output: Callable[..., int]
    run: Callable[..., int]
    run_m1: Callable[..., int]
    run_every: Callable[..., int]
    run_every_m1: Callable[..., int]
    run_batch: Callable[..., None]
    run_batch_every: Callable[..., None]


def _compile(kind: int) -> _Entries:
    """Entry points in which ``kind`` is a closure constant (see the module docstring).

    Numba compiles each on its first call and, for the rows of `KERNELS`, caches it
    on disk under a key that includes ``kind``.
    """
    jit, pjit = jit_options(kind)
    fused = kernel_of(kind).fused

    @jit
    def step(hp: Any, z: Any, A: Any, y: Any, h: Any) -> Any:
        return kernel_step(kind, hp, z, A, y, h)

    @jit
    def readout(hp: Any, z: Any, theta: Any) -> Any:
        kernel_readout(kind, hp, z, theta)

    @jit
    def step_one_output(hp: Any, z: Any, a: Any, y0: Any, h: Any) -> Any:
        return _step_one_output(kind, hp, z, a, y0, h)

    @jit
    def run(hp: Any, z: Any, As: Any, ys: Any, dts: Any, thetas: Any, errors: Any) -> Any:
        return _run(kind, _any_at, hp, z, As, ys, dts, thetas, errors)

    @jit
    def run_m1(hp: Any, z: Any, As: Any, ys: Any, dts: Any, thetas: Any,
               errors: Any) -> Any:
        return _run(kind, _one_output_at, hp, z, As, ys, dts, thetas, errors)

    @jit
    def run_every(hp: Any, z: Any, As: Any, ys: Any, dts: Any, every: Any, thetas: Any,
                  errors: Any, sq_errors: Any) -> Any:
        return _run_every(kind, _any_at, hp, z, As, ys, dts, every, thetas, errors,
                          sq_errors)

    @jit
    def run_every_m1(hp: Any, z: Any, As: Any, ys: Any, dts: Any, every: Any,
                     thetas: Any, errors: Any, sq_errors: Any) -> Any:
        return _run_every(kind, _one_output_at, hp, z, As, ys, dts, every, thetas, errors,
                          sq_errors)

    # The batches compile both paths (they are for sweeps, where the compile time is
    # spread over many runs).
    @pjit
    def run_batch(hp: Any, z: Any, As: Any, ys: Any, dts: Any, thetas: Any, errors: Any,
                  failed_at: Any) -> Any:
        one = As.shape[2] == 1
        for b in numba.prange(z.shape[0]):
            if fused and one:
                f = _run(kind, _one_output_at, hp[b], z[b], As[b], ys[b], dts, thetas[b],
                         errors[b])
            else:
                f = _run(kind, _any_at, hp[b], z[b], As[b], ys[b], dts, thetas[b],
                         errors[b])
            failed_at[b] = f

    @pjit
    def run_batch_every(hp: Any, z: Any, As: Any, ys: Any, dts: Any, every: Any,
                        thetas: Any, errors: Any, sq_errors: Any, failed_at: Any) -> Any:
        one = As.shape[2] == 1
        for b in numba.prange(z.shape[0]):
            if fused and one:
                f = _run_every(kind, _one_output_at, hp[b], z[b], As[b], ys[b], dts,
                               every, thetas[b], errors[b], sq_errors[b])
            else:
                f = _run_every(kind, _any_at, hp[b], z[b], As[b], ys[b], dts, every,
                               thetas[b], errors[b], sq_errors[b])
            failed_at[b] = f

    return _Entries(step, readout, step_one_output, run, run_m1 if fused else run,
                    run_every, run_every_m1 if fused else run_every, run_batch,
                    run_batch_every)


class _PerKind(dict[int, _Entries]):
    """``kind -> entry points``, built on first lookup (a plain dict lookup after)."""

    _lock = threading.Lock()

    def __missing__(self, kind: int) -> _Entries:
        kernel_of(kind)  # refuses an unknown code
        with self._lock:
            entries = self.get(kind)
            if entries is None:
                entries = _compile(int(kind))
                self[int(kind)] = entries
        return entries


_ENTRIES = _PerKind()


# -- the interface --------------------------------------------------------------------


def step(kind: int, hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray,
         h: float) -> int:
    """Advance state ``z`` of estimator ``kind`` in place by one sample ``(A, y)`` of
    shapes ``(m, n)``, ``(m,)`` held for ``h``; returns the kernel's status."""
    return _ENTRIES[kind].step(hp, z, A, y, h)


def readout(kind: int, hp: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
    """Write the parameter estimate held in state ``z`` to ``theta``."""
    _ENTRIES[kind].readout(hp, z, theta)


def step_one_output(kind: int, hp: np.ndarray, z: np.ndarray, a: np.ndarray, y0: float,
                    h: float) -> int:
    """`step` for one output given as a regressor row ``a`` and a scalar ``y0``:
    the per-sample API's common case, without building 2-D arrays in Python."""
    return _ENTRIES[kind].step_one_output(hp, z, a, y0, h)


def run(kind: int, hp: np.ndarray, z: np.ndarray, As: np.ndarray, ys: np.ndarray,
        dts: np.ndarray, thetas: np.ndarray, errors: np.ndarray) -> int:
    """Replay a record; ``thetas[k]`` is the estimate available at sample ``k`` (before it
    is used) and ``errors[k] = A_k thetas[k] - y_k`` its prediction error.

    Returns -1 on success, else the index of the sample whose step failed.
    """
    entries = _ENTRIES[kind]
    if As.shape[1] == 1:
        return entries.run_m1(hp, z, As, ys, dts, thetas, errors)
    return entries.run(hp, z, As, ys, dts, thetas, errors)


def run_every(kind: int, hp: np.ndarray, z: np.ndarray, As: np.ndarray, ys: np.ndarray,
              dts: np.ndarray, every: int, thetas: np.ndarray, errors: np.ndarray,
              sq_errors: np.ndarray) -> int:
    """`run` recording only every ``every``-th sample (row ``k // every`` holds
    sample ``k``), plus the sum over *all* samples of the squared prediction error of
    each output in ``sq_errors``. Long batches then need not hold their trajectories.

    Returns -1 on success, else the index of the sample whose step failed.
    """
    entries = _ENTRIES[kind]
    if As.shape[1] == 1:
        return entries.run_every_m1(hp, z, As, ys, dts, every, thetas, errors, sq_errors)
    return entries.run_every(hp, z, As, ys, dts, every, thetas, errors, sq_errors)


def _lanes_for(kind: int, As: np.ndarray) -> Callable[..., None] | None:
    """The vectorised batch of kernel ``kind`` when it applies to ``As`` (else None).

    A block costs about as much as eight scalar trajectories whatever its occupancy, so
    batches of fewer than ``LANES / 2`` trajectories stay scalar.
    """
    lanes = kernel_of(kind).lanes
    if (lanes is None or As.ndim != 4 or As.shape[2] != 1 or As.shape[0] < KB.LANES // 2
            or not KB.lanes_match_libm()):
        return None
    return lanes


def run_batch(kind: int, hp: np.ndarray, z: np.ndarray, As: np.ndarray, ys: np.ndarray,
              dts: np.ndarray, thetas: np.ndarray, errors: np.ndarray,
              failed_at: np.ndarray) -> None:
    """`run` over a leading batch axis of every array (``hp`` (B, H), ``z``
    (B, S), ``As`` (B, N, m, n), ...), in parallel threads; ``failed_at[b]`` is what
    `run` returns for trajectory ``b``."""
    lanes = _lanes_for(kind, As)
    if lanes is not None:
        sq = np.empty((z.shape[0], 1))
        lanes(hp, z, As, ys, dts, 1, thetas, errors, sq, failed_at)
        return
    _ENTRIES[kind].run_batch(hp, z, As, ys, dts, thetas, errors, failed_at)


def run_batch_every(kind: int, hp: np.ndarray, z: np.ndarray, As: np.ndarray,
                    ys: np.ndarray, dts: np.ndarray, every: int, thetas: np.ndarray,
                    errors: np.ndarray, sq_errors: np.ndarray,
                    failed_at: np.ndarray) -> None:
    """`run_every` over a leading batch axis, in parallel threads."""
    lanes = _lanes_for(kind, As)
    if lanes is not None:
        lanes(hp, z, As, ys, dts, every, thetas, errors, sq_errors, failed_at)
        return
    _ENTRIES[kind].run_batch_every(hp, z, As, ys, dts, every, thetas, errors, sq_errors,
                                   failed_at)


# -- inside compiled code: a dispatch over every kind -------------------------------------


@overload(step, jit_options=_OPTIONS)
def _step_in_jit(kind: Any, hp: Any, z: Any, A: Any, y: Any, h: Any) -> Any:
    def impl(kind: Any, hp: Any, z: Any, A: Any, y: Any, h: Any) -> Any:
        return kernel_step(kind, hp, z, A, y, h)

    return impl


@overload(readout, jit_options=_OPTIONS)
def _readout_in_jit(kind: Any, hp: Any, z: Any, theta: Any) -> Any:
    def impl(kind: Any, hp: Any, z: Any, theta: Any) -> Any:
        kernel_readout(kind, hp, z, theta)

    return impl
