"""The compiled loops of every regression estimator, compiled one estimator kind at a time.

Each estimator class names its compiled step by an integer ``kind``. The functions of
this module (:func:`step`, :func:`readout`, :func:`step_one_output`, :func:`run`,
:func:`run_every`, :func:`run_batch`, :func:`run_batch_every`) take that ``kind`` first
and call the entry points compiled for it. Those are built on first use by
:func:`_compile`, closures in which ``kind`` is a constant, so Numba prunes the other
kinds' branches before typing and compiles (and caches on disk, one entry per kind) only
the kernels of the estimator in use: the first Hopfield run compiles the Hopfield
kernels, not the least-squares family. Numba's cache cannot store functions that close
over other jitted functions (their pickled identity changes from run to run), but an
integer constant is fine, so the chain below is written as ``inline="always"`` helpers
that take ``kind`` and are inlined into each closure.

Compiled code that has a run-time ``kind`` (the compiled co-simulation of
:mod:`hopfield_id.simulation.compiled` steps several estimators in one loop) calls
:func:`step` and :func:`readout` as well: inside a jitted function they resolve, through
``numba.extending.overload``, to a dispatch over every kind.

:func:`run_batch` and :func:`run_batch_every` send the Hopfield network and the gradient
law with one output to the vectorised batches of
:mod:`hopfield_id.estimators._kernels_batch` (several trajectories per instruction, the
same results bit for bit) where that module reproduces the C library's ``expm1``; every
other case replays trajectory by trajectory in parallel threads.

How to add a kernel
-------------------
1. Write ``<name>_step(hp, z, A, y, h) -> status`` (update ``z`` in place from one held
   sample; return ``_kernels.OK`` or ``_kernels.NONFINITE``, leaving ``z`` unchanged when
   the sample is not finite, or another status of ``_kernels`` with its own message in
   ``_refusals.py``, e.g. ``WRONG_OUTPUTS``) and, unless the estimate is ``z[:n]``, a
   ``<name>_readout(hp, z, theta)``, in a ``_kernels*.py`` file (a new file matching that
   pattern is covered by the cache invalidation below).
2. Give the estimator a new upper-case integer code below and add it to ``KINDS``
   (``tests/test_engine_reference.py`` finds the codes and demands a NumPy reference
   for each).
3. Add one ``if kind == <CODE>:`` branch to :func:`_step` and one to :func:`_readout`.
4. Set ``kind: ClassVar[int] = _engine.<CODE>`` on the estimator class, add a reference
   implementation to the table of ``tests/test_engine_reference.py`` and run it.
5. Only for a kernel with a vectorised batch: add the block loop to
   ``_kernels_batch.py`` and the kind to ``_LANES`` below, with a test that the batch
   equals :func:`run` bit for bit.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import NamedTuple

import numba
import numpy as np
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

GRADIENT = 0
HOPFIELD = 1
RLS = 2
KALMAN = 3
NLMS = 4
SLIDING_WINDOW = 5
CONTINUOUS_LS = 6
FILTERED_HOPFIELD = 7
RECOMMENDED = 8
PROJECTED_RLS = 9

UNKNOWN_KIND = -1

KINDS = (GRADIENT, HOPFIELD, RLS, KALMAN, NLMS, SLIDING_WINDOW, CONTINUOUS_LS,
         FILTERED_HOPFIELD, RECOMMENDED, PROJECTED_RLS)

_jit = numba.njit(cache=True, fastmath=False, nogil=True)
_inline = numba.njit(cache=True, fastmath=False, nogil=True, inline="always")
_pjit = numba.njit(cache=True, fastmath=False, parallel=True, nogil=True)


# -- the generic chain, inlined into every kind's entry points --------------------------


@_inline
def _step(kind: int, hp: np.ndarray, z: np.ndarray, A: np.ndarray, y: np.ndarray,
          h: float) -> int:
    """Advance state ``z`` of estimator ``kind`` by one sample held for ``h``."""
    if kind == GRADIENT:
        return K.gradient_step(hp, z, A, y, h)
    if kind == HOPFIELD:
        return K.hopfield_step(hp, z, A, y, h)
    if kind == RLS:
        return LS.rls_step(hp, z, A, y, h)
    if kind == KALMAN:
        return LS.kalman_step(hp, z, A, y, h)
    if kind == NLMS:
        return LS.nlms_step(hp, z, A, y, h)
    if kind == SLIDING_WINDOW:
        return LS.window_step(hp, z, A, y, h)
    if kind == CONTINUOUS_LS:
        return LS.continuous_ls_step(hp, z, A, y, h)
    if kind == FILTERED_HOPFIELD:
        return KF.filtered_hopfield_step(hp, z, A, y, h)
    if kind == RECOMMENDED:
        return KR.recommended_step(hp, z, A, y, h)
    if kind == PROJECTED_RLS:
        return KP.projected_rls_step(hp, z, A, y, h)
    return UNKNOWN_KIND


@_inline
def _readout(kind: int, hp: np.ndarray, z: np.ndarray, theta: np.ndarray) -> None:
    """Write the parameter estimate held in state ``z`` to ``theta``."""
    if kind == GRADIENT:
        K.gradient_readout(hp, z, theta)
    elif kind == HOPFIELD:
        K.hopfield_readout(hp, z, theta)
    elif kind == RLS:
        LS.theta_readout(hp, z, theta)
    elif kind == KALMAN:
        LS.theta_readout(hp, z, theta)
    elif kind == NLMS:
        LS.theta_readout(hp, z, theta)
    elif kind == SLIDING_WINDOW:
        LS.theta_readout(hp, z, theta)
    elif kind == CONTINUOUS_LS:
        LS.theta_readout(hp, z, theta)
    elif kind == FILTERED_HOPFIELD:
        KF.filtered_hopfield_readout(hp, z, theta)
    elif kind == RECOMMENDED:
        KR.recommended_readout(hp, z, theta)
    elif kind == PROJECTED_RLS:
        KP.projected_rls_readout(hp, z, theta)


@_inline
def _step_one_output(kind: int, hp: np.ndarray, z: np.ndarray, a: np.ndarray, y0: float,
                     h: float) -> int:
    n = a.shape[0]
    As = np.empty((1, 1, n))
    ys = np.empty((1, 1))
    for j in range(n):
        As[0, 0, j] = a[j]
    ys[0, 0] = y0
    # One output of a first-order law: its fused kernel, which is what K.hopfield_step
    # and K.gradient_step run for m = 1 (the same operations), without compiling their
    # m > 1 branches. thetas/errors take scratch rows.
    if kind == HOPFIELD:
        return K.hopfield_m1_step_at(hp, z, As, ys, 0, h, ys, ys, 0, False)
    if kind == GRADIENT:
        row = np.empty((1, n))
        return K.gradient_m1_step_at(hp, z, As, ys, 0, h, row, ys, 0)
    return _step(kind, hp, z, As[0], ys[0], h)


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
    _readout(kind, hp, z, thetas[row])
    for i in range(m):
        acc = -ys[k, i]
        for j in range(n):
            acc += As[k, i, j] * thetas[row, j]
        errors[row, i] = acc
    return _step(kind, hp, z, As[k], ys[k], h)


# The first-order laws with one output use their fused kernels, which read the sample by
# index and record while stepping (no per-sample views or array calls), with the same
# results as _any_at. The entry points choose the sample step in their own body, where
# Numba prunes the other choices before it inlines anything: a choice made inside the
# shared loops would first inline every candidate (seconds of compile time each) and
# prune only afterwards.


@_inline
def _hopfield_m1_at(kind: int, hp: np.ndarray, z: np.ndarray, As: np.ndarray,
                    ys: np.ndarray, k: int, h: float, thetas: np.ndarray,
                    errors: np.ndarray, row: int) -> int:
    """:func:`_any_at` for the Hopfield network with one output."""
    return K.hopfield_m1_step_at(hp, z, As, ys, k, h, thetas, errors, row, True)


@_inline
def _gradient_m1_at(kind: int, hp: np.ndarray, z: np.ndarray, As: np.ndarray,
                    ys: np.ndarray, k: int, h: float, thetas: np.ndarray,
                    errors: np.ndarray, row: int) -> int:
    """:func:`_any_at` for the gradient law with one output."""
    return K.gradient_m1_step_at(hp, z, As, ys, k, h, thetas, errors, row)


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
    records with one output only; for kinds without a fused one-output kernel they are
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

    Numba compiles each on its first call and caches it on disk under a key that
    includes ``kind``.
    """

    @_jit
    def step(hp, z, A, y, h):  # type: ignore[no-untyped-def]
        return _step(kind, hp, z, A, y, h)

    @_jit
    def readout(hp, z, theta):  # type: ignore[no-untyped-def]
        _readout(kind, hp, z, theta)

    @_jit
    def step_one_output(hp, z, a, y0, h):  # type: ignore[no-untyped-def]
        return _step_one_output(kind, hp, z, a, y0, h)

    @_jit
    def run(hp, z, As, ys, dts, thetas, errors):  # type: ignore[no-untyped-def]
        return _run(kind, _any_at, hp, z, As, ys, dts, thetas, errors)

    @_jit
    def run_m1(hp, z, As, ys, dts, thetas, errors):  # type: ignore[no-untyped-def]
        if kind == HOPFIELD:
            return _run(kind, _hopfield_m1_at, hp, z, As, ys, dts, thetas, errors)
        return _run(kind, _gradient_m1_at, hp, z, As, ys, dts, thetas, errors)

    @_jit
    def run_every(hp, z, As, ys, dts, every, thetas, errors,  # type: ignore[no-untyped-def]
                  sq_errors):
        return _run_every(kind, _any_at, hp, z, As, ys, dts, every, thetas, errors,
                          sq_errors)

    @_jit
    def run_every_m1(hp, z, As, ys, dts, every, thetas,  # type: ignore[no-untyped-def]
                     errors, sq_errors):
        if kind == HOPFIELD:
            return _run_every(kind, _hopfield_m1_at, hp, z, As, ys, dts, every, thetas,
                              errors, sq_errors)
        return _run_every(kind, _gradient_m1_at, hp, z, As, ys, dts, every, thetas,
                          errors, sq_errors)

    # The batches compile both paths (they are for sweeps, where the compile time is
    # spread over many runs).
    @_pjit
    def run_batch(hp, z, As, ys, dts, thetas, errors,  # type: ignore[no-untyped-def]
                  failed_at):
        one = As.shape[2] == 1
        for b in numba.prange(z.shape[0]):
            if kind == HOPFIELD and one:
                f = _run(kind, _hopfield_m1_at, hp[b], z[b], As[b], ys[b], dts, thetas[b],
                         errors[b])
            elif kind == GRADIENT and one:
                f = _run(kind, _gradient_m1_at, hp[b], z[b], As[b], ys[b], dts, thetas[b],
                         errors[b])
            else:
                f = _run(kind, _any_at, hp[b], z[b], As[b], ys[b], dts, thetas[b],
                         errors[b])
            failed_at[b] = f

    @_pjit
    def run_batch_every(hp, z, As, ys, dts, every,  # type: ignore[no-untyped-def]
                        thetas, errors, sq_errors, failed_at):
        one = As.shape[2] == 1
        for b in numba.prange(z.shape[0]):
            if kind == HOPFIELD and one:
                f = _run_every(kind, _hopfield_m1_at, hp[b], z[b], As[b], ys[b], dts,
                               every, thetas[b], errors[b], sq_errors[b])
            elif kind == GRADIENT and one:
                f = _run_every(kind, _gradient_m1_at, hp[b], z[b], As[b], ys[b], dts,
                               every, thetas[b], errors[b], sq_errors[b])
            else:
                f = _run_every(kind, _any_at, hp[b], z[b], As[b], ys[b], dts, every,
                               thetas[b], errors[b], sq_errors[b])
            failed_at[b] = f

    fused = kind in (HOPFIELD, GRADIENT)
    return _Entries(step, readout, step_one_output, run, run_m1 if fused else run,
                    run_every, run_every_m1 if fused else run_every, run_batch,
                    run_batch_every)


class _PerKind(dict[int, _Entries]):
    """``kind -> entry points``, built on first lookup (a plain dict lookup after)."""

    _lock = threading.Lock()

    def __missing__(self, kind: int) -> _Entries:
        if kind not in KINDS:
            raise ValueError(f"unknown estimator kind {kind!r}; the engine has {KINDS}")
        with self._lock:
            entries = self.get(kind)
            if entries is None:
                entries = _compile(int(kind))
                self[int(kind)] = entries
        return entries


_ENTRIES = _PerKind()

# The kinds with a vectorised batch for one output (see _kernels_batch).
_LANES: dict[int, Callable[..., None]] = {HOPFIELD: KB.hopfield_lanes,
                                          GRADIENT: KB.gradient_lanes}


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
    """:func:`step` for one output given as a regressor row ``a`` and a scalar ``y0``:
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
    """:func:`run` recording only every ``every``-th sample (row ``k // every`` holds
    sample ``k``), plus the sum over *all* samples of the squared prediction error of
    each output in ``sq_errors``. Long batches then need not hold their trajectories.

    Returns -1 on success, else the index of the sample whose step failed.
    """
    entries = _ENTRIES[kind]
    if As.shape[1] == 1:
        return entries.run_every_m1(hp, z, As, ys, dts, every, thetas, errors, sq_errors)
    return entries.run_every(hp, z, As, ys, dts, every, thetas, errors, sq_errors)


def _lanes_for(kind: int, As: np.ndarray) -> Callable[..., None] | None:
    """The vectorised batch of ``kind`` when it applies to ``As`` (else None).

    A block costs about as much as eight scalar trajectories whatever its occupancy, so
    batches of fewer than ``LANES / 2`` trajectories stay scalar.
    """
    lanes = _LANES.get(kind)
    if (lanes is None or As.ndim != 4 or As.shape[2] != 1 or As.shape[0] < KB.LANES // 2
            or not KB.lanes_match_libm()):
        return None
    return lanes


def run_batch(kind: int, hp: np.ndarray, z: np.ndarray, As: np.ndarray, ys: np.ndarray,
              dts: np.ndarray, thetas: np.ndarray, errors: np.ndarray,
              failed_at: np.ndarray) -> None:
    """:func:`run` over a leading batch axis of every array (``hp`` (B, H), ``z``
    (B, S), ``As`` (B, N, m, n), ...), in parallel threads; ``failed_at[b]`` is what
    :func:`run` returns for trajectory ``b``."""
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
    """:func:`run_every` over a leading batch axis, in parallel threads."""
    lanes = _lanes_for(kind, As)
    if lanes is not None:
        lanes(hp, z, As, ys, dts, every, thetas, errors, sq_errors, failed_at)
        return
    _ENTRIES[kind].run_batch_every(hp, z, As, ys, dts, every, thetas, errors, sq_errors,
                                   failed_at)


# -- inside compiled code: a dispatch over every kind -------------------------------------


# Numba demands the typing function's signature equal the implementation's, annotations
# included: neither is annotated.
@overload(step, jit_options={"fastmath": False, "nogil": True})
def _step_in_jit(kind, hp, z, A, y, h):  # type: ignore[no-untyped-def]
    def impl(kind, hp, z, A, y, h):  # type: ignore[no-untyped-def]
        return _step(kind, hp, z, A, y, h)

    return impl


@overload(readout, jit_options={"fastmath": False, "nogil": True})
def _readout_in_jit(kind, hp, z, theta):  # type: ignore[no-untyped-def]
    def impl(kind, hp, z, theta):  # type: ignore[no-untyped-def]
        _readout(kind, hp, z, theta)

    return impl
