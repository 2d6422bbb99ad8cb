"""Batches of first-order estimators with one output, the trajectory index innermost.

`hopfield_id.estimators._engine.run_batch` replays ``B`` trajectories. For the
Hopfield network and the gradient law with one output (``m = 1``, the common study case)
the loops below hold a block of `LANES` trajectories as a structure of arrays
(``Z[j, lane]``) and walk the parameters ``j`` outside and the lanes inside, so LLVM
turns every lane loop into vector instructions: the three ``tanh`` and the ``expm1`` of
a Hopfield step, the divisions and the multiply-adds of several trajectories run in one
instruction each.

The per-sample arithmetic is the one of ``_kernels.hopfield_m1_step_at`` and
``_kernels.gradient_m1_step_at``, operation for operation and in the same order (no
``fastmath``, no contraction of ``a*b + c``), so every trajectory is bit for bit what the
scalar replay gives. The one function that cannot be vectorised as a library call,
``math.expm1``, is replaced by `expm1_fdlibm`: the fdlibm algorithm that glibc
uses, written with the same fused multiply-adds as glibc's FMA build and with selects
instead of branches. `lanes_match_libm` checks on every run that it reproduces the
``expm1`` of the C library the scalar kernels call, bit for bit on a probe of every
branch; where it does not (another C library, a CPU without FMA), the engine keeps the
per-trajectory kernels.

A lane whose sample needs more than one sub-step (the adaptive rule refines it, or
``substeps > 1``) or whose sample or state is not finite leaves the vector path for that
one sample: the scalar kernel itself advances it (on a copy of the lane's state), so the
rare cases are the scalar code by construction.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numba
import numpy as np
from llvmlite import ir as llvm_ir
from numba import types
from numba.extending import intrinsic

from .._numba_cache import invalidate_with_siblings
from . import _kernels as K

__all__ = [
    "LANES",
    "expm1_fdlibm",
    "gradient_lanes",
    "hopfield_lanes",
    "lanes_match_libm",
]

# Trajectories per block. 16 lanes are four AVX2 vectors (two AVX-512 ones); a block's
# working set (state, settings, a chunk of samples) stays in L1 for n up to about 10.
LANES = 16
# Samples copied into the block's structure-of-arrays buffer at a time.
CHUNK = 64


# Cached functions here may inline code of any estimators/_*.py (see _numba_cache).
invalidate_with_siblings(__file__)

_jit = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
# error_model="numpy": a float division is the bare IEEE instruction. Numba's default
# adds a zero-divisor test that raises, a branch that keeps LLVM from vectorising the
# lane loops. No divisor below can be zero where its quotient is used (the scalar
# kernels, with the default model, divide by the same nonzero values), but the discarded
# side of a select can be 0/0: the inlined lane functions need callers compiled with
# error_model="numpy" too.
_lane = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy",
                   inline="always")
_pjit = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy",
                   parallel=True)


# -- LLVM primitives that Numba does not expose ----------------------------------------


@intrinsic
def _fma(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
    """``a*b + c`` rounded once (``llvm.fma``; a vector FMA inside vectorised loops)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        d = llvm_ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], llvm_ir.FunctionType(d, [d] * 3))
        return builder.call(fn, args)

    return sig, codegen


@intrinsic
def _bits(typingctx: Any, x: Any) -> Any:
    """The IEEE-754 bit pattern of a float64 as an int64."""
    sig = types.int64(types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], llvm_ir.IntType(64))

    return sig, codegen


@intrinsic
def _from_bits(typingctx: Any, i: Any) -> Any:
    """The float64 whose bit pattern is the int64 ``i``."""
    sig = types.float64(types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], llvm_ir.DoubleType())

    return sig, codegen


@intrinsic
def _select(typingctx: Any, cond: Any, a: Any, b: Any) -> Any:
    """``a if cond else b`` as one ``select`` (no branch, both sides evaluated)."""
    sig = types.float64(types.boolean, types.float64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.select(*args)

    return sig, codegen


@intrinsic
def _iselect(typingctx: Any, cond: Any, a: Any, b: Any) -> Any:
    """Integer `_select`."""
    sig = types.int64(types.boolean, types.int64, types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.select(*args)

    return sig, codegen


# -- expm1 as glibc computes it, without branches ---------------------------------------
# fdlibm's s_expm1.c (Sun Microsystems, 1993), as shipped by glibc; the constants are its
# own. glibc's x86-64 build for CPUs with FMA (the variant its ifunc picks on this class
# of machine) fuses exactly the multiply-adds written with _fma below; everything else
# is plain IEEE arithmetic, so the result is the same bits. Branches on the high word of
# |x| become comparisons with the doubles those high words start.


def _high_word(hw: int) -> float:
    return float(struct.unpack(">d", struct.pack(">Q", hw << 32))[0])


_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
_Q1 = -3.33333333333331316428e-02
_Q2 = 1.58730158725481460165e-03
_Q3 = -7.93650757867487942473e-05
_Q4 = 4.00821782732936239552e-06
_Q5 = -2.01099218183624371326e-07
_AT_56_LN2 = _high_word(0x4043687A)  # |x| >= 56 ln2: expm1 is -1 for negative x
_ABOVE_HALF_LN2 = _high_word(0x3FD62E43)  # |x| > ln2 / 2: argument reduction
_BELOW_1P5_LN2 = _high_word(0x3FF0A2B2)  # |x| < 1.5 ln2: k = +-1
_TINY = _high_word(0x3C900000)  # |x| < 2**-54: expm1(x) = x
# The reduction's k is only formed from arguments clamped here, so the float-to-integer
# conversion never overflows; any x this affects has its result chosen elsewhere.
_K_CLAMP = 800.0


@_lane
def expm1_fdlibm(x: float) -> float:
    """$e^x - 1$, bit for bit glibc's (FMA build) for every ``x <= 709``.

    Every branch of fdlibm is computed and the result picked by selects, so a loop of
    these vectorises. ``-inf`` gives -1 and NaN gives NaN, as in glibc; ``x > 709`` is
    outside the contract (glibc overflows, this does not).
    """
    ax = abs(x)
    neg = x < 0.0
    reduce = ax >= _ABOVE_HALF_LN2
    band1 = reduce and ax < _BELOW_1P5_LN2
    general = reduce and not band1
    xg = _select(general, min(max(x, -_K_CLAMP), _K_CLAMP), 0.0)
    kg = int(_INV_LN2 * xg + _select(neg, -0.5, 0.5))
    k = _iselect(band1, _iselect(neg, -1, 1), kg)
    # k = 0 and k = +-1 reduce through the same formula: t * ln2_hi is exact, so
    # fma(-t, ln2_hi, x) is x - t*ln2_hi, and 0 * ln2_lo = 0 leaves x and c = 0.
    t = float(k)
    hi = _fma(-t, _LN2_HI, x)
    lo = t * _LN2_LO
    xr = hi - lo
    c = (hi - xr) - lo
    hfx = 0.5 * xr
    hxs = xr * hfx
    r1 = _fma(hxs, _Q1, 1.0)
    r2 = _fma(hxs, _Q3, _Q2)
    r3 = _fma(hxs, _Q5, _Q4)
    h2 = hxs * hxs
    h4 = h2 * h2
    r = _fma(h4, r3, _fma(h2, r2, r1))
    tt = _fma(-r, hfx, 3.0)
    e = hxs * ((r - tt) / _fma(-xr, tt, 6.0))
    out_k0 = xr - _fma(e, xr, -hxs)
    ek = _fma(e - c, xr, -c) - hxs
    out_km1 = _fma(0.5, xr - ek, -0.5)
    out_k1 = _select(xr < -0.25, (ek - (xr + 0.5)) * -2.0, _fma(xr - ek, 2.0, 1.0))
    # 2**k scaling by adding k to the exponent field, as glibc's SET_HIGH_WORD does.
    scale = k << 52
    out_far = _from_bits(_bits(1.0 - (ek - xr)) + scale) - 1.0
    t_small = _from_bits((0x3FF00000 - (0x200000 >> min(max(k, 0), 21))) << 32)
    out_small = _from_bits(_bits(t_small - (ek - xr)) + scale)
    t_large = _from_bits((0x3FF - min(max(k, 20), 1023)) << 52)
    out_large = _from_bits(_bits((xr - (ek + t_large)) + 1.0) + scale)
    out = _select(k < 20, out_small, out_large)
    out = _select(k <= -2 or k > 56, out_far, out)
    out = _select(k == 1, out_k1, out)
    out = _select(k == -1, out_km1, out)
    out = _select(k == 0, out_k0, out)
    out = _select(ax < _TINY, x, out)
    return _select(neg and ax >= _AT_56_LN2, -1.0, out)


@_lane
def tanh_lane(u: float) -> float:
    """``_kernels.fast_tanh`` with selects: the same bits, vectorisable."""
    # Past |u| = 20 the result is +-1 whatever expm1 gave (beyond its contract for
    # |u| > 354: the selects discard it). A NaN passes through (both comparisons are
    # false), as in fast_tanh.
    e = expm1_fdlibm(2.0 * u)
    out = e / (e + 2.0)
    out = _select(u > 20.0, 1.0, out)
    return _select(u < -20.0, -1.0, out)


@_lane
def phi_gain_lane(lam: float, h: float) -> float:
    """``_kernels.phi_gain`` with selects: the same bits, vectorisable."""
    x = h * lam
    # The unused side may divide 0 by 0 (lam = 0); the select discards it.
    return _select(x < 1e-8, h * (1.0 - 0.5 * x), -expm1_fdlibm(-x) / lam)


# -- the check that the lanes reproduce the scalar kernels -----------------------------


@_jit
def _expm1_mismatches(xs: np.ndarray) -> int:
    bad = 0
    for i in range(xs.shape[0]):
        ours = expm1_fdlibm(xs[i])
        ref = math.expm1(xs[i])
        if ours != ref and not (math.isnan(ours) and math.isnan(ref)):
            bad += 1
        elif ours == 0.0 and math.copysign(1.0, ours) != math.copysign(1.0, ref):
            bad += 1
    return bad


def _probe_points() -> np.ndarray:
    """Arguments that visit every branch of fdlibm's expm1 and its edges."""
    rng = np.random.default_rng(20240517)
    parts = [
        rng.uniform(-45.0, 41.0, 20_000),
        rng.normal(size=5_000),
        rng.uniform(-1.0, 1.0, 5_000) * 10.0 ** rng.uniform(-20, 0, 5_000),
        -np.exp(rng.uniform(np.log(1e-8), np.log(800.0), 5_000)),
        np.array([0.0, -0.0, 5e-324, -5e-324, 2.0**-54, -(2.0**-54), 40.0, -40.0,
                  -np.inf, np.nan, 709.0, -709.0, -800.0, -1e300]),
    ]
    for edge in (_AT_56_LN2, _ABOVE_HALF_LN2, _BELOW_1P5_LN2, _TINY, 0.25):
        for sign in (1.0, -1.0):
            parts.append(sign * edge + np.arange(-64, 65) * np.spacing(edge))
    for k in range(-60, 61):  # where the reduction's k changes
        mid = (k + 0.5) * math.log(2.0)
        parts.append(mid + np.arange(-16, 17) * np.spacing(max(abs(mid), 1.0)))
    return np.concatenate(parts)


_LANES_EXACT: bool | None = None


def lanes_match_libm() -> bool:
    """Whether `expm1_fdlibm` equals this process's ``math.expm1`` bit for bit
    on every probe point (checked once per process; a C library update or another
    machine with the same cache can change the answer)."""
    global _LANES_EXACT
    if _LANES_EXACT is None:
        _LANES_EXACT = _expm1_mismatches(_probe_points()) == 0
    return _LANES_EXACT


# -- Hopfield network, m = 1 -------------------------------------------------------------


@_jit
def _hopfield_block(
    hp: np.ndarray,
    z: np.ndarray,
    As: np.ndarray,
    ys: np.ndarray,
    dts: np.ndarray,
    b0: int,
    nb: int,
    every: int,
    thetas: np.ndarray,
    errors: np.ndarray,
    sq_errors: np.ndarray,
    failed_at: np.ndarray,
) -> None:
    """Trajectories ``b0 .. b0 + nb - 1`` (``nb <= LANES``) of a Hopfield batch.

    Arrays as in ``_engine.run_batch_every``; row ``k // every`` of ``thetas`` and
    ``errors`` holds sample ``k`` (``every = 1``: every sample), ``sq_errors[b, 0]`` the
    sum of squared prediction errors. Padding lanes repeat the last trajectory and are
    never written back.
    """
    L = LANES
    N = As.shape[1]
    n = As.shape[3]
    inv_beta = np.empty(L)
    nmin = np.empty(L)
    tol = np.empty(L)
    c = np.empty((n, L))
    d = np.empty((n, L))
    lo = np.empty((n, L))
    up = np.empty((n, L))
    Z = np.empty((n, L))
    active = np.zeros(L, dtype=np.bool_)
    for lane in range(L):
        b = b0 + min(lane, nb - 1)
        # As in the scalar kernel: one division per trajectory, then multiplications.
        inv_beta[lane] = 1.0 / hp[b, 0]
        nmin[lane] = float(int(hp[b, 1]))
        tol[lane] = hp[b, 2 + 4 * n]
        for j in range(n):
            c[j, lane] = hp[b, 2 + j]
            d[j, lane] = hp[b, 2 + n + j]
            lo[j, lane] = hp[b, 2 + 2 * n + j]
            up[j, lane] = hp[b, 2 + 3 * n + j]
            Z[j, lane] = z[b, j]
        active[lane] = lane < nb
    sq = np.zeros(L)
    Ab = np.empty((CHUNK, n, L))
    yb = np.empty((CHUNK, L))
    TH = np.empty((n, L))
    e0 = np.empty(L)
    ec = np.empty(L)
    lam = np.empty(L)
    amax = np.empty(L)
    xi = np.empty(L)
    finite = np.empty(L, dtype=np.bool_)
    simple = np.empty(L, dtype=np.bool_)
    odd = np.empty(L, dtype=np.bool_)
    okz = np.empty(L, dtype=np.bool_)
    zl = np.empty(n)
    unused = np.empty((1, 1))
    for k0 in range(0, N, CHUNK):
        kn = min(CHUNK, N - k0)
        # Transpose the next samples to [sample, parameter, lane]: each lane's record is
        # read sequentially, and the lane loops below read unit-stride vectors.
        for lane in range(L):
            b = b0 + min(lane, nb - 1)
            for kc in range(kn):
                yb[kc, lane] = ys[b, k0 + kc, 0]
                for j in range(n):
                    Ab[kc, j, lane] = As[b, k0 + kc, 0, j]
        for kc in range(kn):
            k = k0 + kc
            h = dts[k]
            for lane in range(L):
                y0 = yb[kc, lane]
                e0[lane] = -y0
                ec[lane] = -y0
                lam[lane] = 0.0
                amax[lane] = 0.0
                finite[lane] = math.isfinite(y0)
            for j in range(n):
                for lane in range(L):
                    s = tanh_lane(Z[j, lane] * inv_beta[lane])
                    dj = d[j, lane]
                    aj = Ab[kc, j, lane]
                    finite[lane] = finite[lane] & math.isfinite(aj)
                    th = c[j, lane] + dj * s
                    tc = min(max(th, lo[j, lane]), up[j, lane])
                    TH[j, lane] = tc
                    ec[lane] += aj * tc
                    a = aj * dj
                    lam[lane] += a * a * (1.0 - s * s)
                    e0[lane] += aj * th
                    amax[lane] = max(amax[lane], abs(a))
            for lane in range(L):
                hs = h / nmin[lane]
                phi = phi_gain_lane(lam[lane] * inv_beta[lane], hs)
                r = amax[lane] * phi * abs(e0[lane]) * inv_beta[lane]
                simple[lane] = active[lane] & finite[lane] & (nmin[lane] == 1.0) & (
                    r <= tol[lane])
                xi[lane] = phi * e0[lane]
            for j in range(n):
                for lane in range(L):
                    Z[j, lane] = _select(simple[lane],
                                         Z[j, lane] - d[j, lane] * Ab[kc, j, lane] * xi[lane],
                                         Z[j, lane])
            # Vector bookkeeping: a failed lane adds exact zeros (its ec may be NaN), and
            # a lane needs the scalar code below only when it left the vector path or
            # its new state is not finite.
            for lane in range(L):
                okz[lane] = simple[lane]
            for j in range(n):
                for lane in range(L):
                    okz[lane] = okz[lane] & math.isfinite(Z[j, lane])
            attention = False
            for lane in range(L):
                sq[lane] += _select(active[lane], ec[lane] * ec[lane], 0.0)
                odd[lane] = active[lane] & (okz[lane] ^ True)
                attention = attention | odd[lane]
            if k % every == 0:
                row = k // every
                for lane in range(nb):
                    if active[lane]:
                        b = b0 + lane
                        for j in range(n):
                            thetas[b, row, j] = TH[j, lane]
                        errors[b, row, 0] = ec[lane]
            if not attention:
                continue
            for lane in range(nb):
                if not odd[lane]:
                    continue
                b = b0 + lane
                ok = False
                if finite[lane] and not simple[lane]:
                    # Refined or several sub-steps: the scalar kernel on this lane.
                    for j in range(n):
                        zl[j] = Z[j, lane]
                    ok = K.hopfield_m1_step_at(hp[b], zl, As[b], ys[b], k, h, unused,
                                               unused, 0, False) == K.OK
                    for j in range(n):
                        Z[j, lane] = zl[j]
                if not ok:
                    failed_at[b] = k
                    active[lane] = False
    for lane in range(nb):
        b = b0 + lane
        for j in range(n):
            z[b, j] = Z[j, lane]
        sq_errors[b, 0] = sq[lane]


@_pjit
def hopfield_lanes(
    hp: np.ndarray,
    z: np.ndarray,
    As: np.ndarray,
    ys: np.ndarray,
    dts: np.ndarray,
    every: int,
    thetas: np.ndarray,
    errors: np.ndarray,
    sq_errors: np.ndarray,
    failed_at: np.ndarray,
) -> None:
    """A Hopfield batch with one output, `LANES` trajectories per block in
    parallel threads. Same arrays and results as ``_engine.run_batch_every``."""
    B = z.shape[0]
    for b in range(B):
        failed_at[b] = -1
    blocks = (B + LANES - 1) // LANES
    for blk in numba.prange(blocks):
        b0 = blk * LANES
        _hopfield_block(hp, z, As, ys, dts, b0, min(LANES, B - b0), every, thetas, errors,
                        sq_errors, failed_at)


# -- gradient law, m = 1 -----------------------------------------------------------------


@_jit
def _gradient_block(
    hp: np.ndarray,
    z: np.ndarray,
    As: np.ndarray,
    ys: np.ndarray,
    dts: np.ndarray,
    b0: int,
    nb: int,
    every: int,
    thetas: np.ndarray,
    errors: np.ndarray,
    sq_errors: np.ndarray,
    failed_at: np.ndarray,
) -> None:
    """`_hopfield_block` for ``_kernels.gradient_m1_step_at`` (exact step: no
    sub-steps, so no lane ever leaves the vector path except to fail)."""
    L = LANES
    N = As.shape[1]
    n = As.shape[3]
    gain = np.empty((n, L))
    Z = np.empty((n, L))
    active = np.zeros(L, dtype=np.bool_)
    for lane in range(L):
        b = b0 + min(lane, nb - 1)
        for j in range(n):
            gain[j, lane] = hp[b, j]
            Z[j, lane] = z[b, j]
        active[lane] = lane < nb
    sq = np.zeros(L)
    Ab = np.empty((CHUNK, n, L))
    yb = np.empty((CHUNK, L))
    TH = np.empty((n, L))
    e0 = np.empty(L)
    g = np.empty(L)
    xi = np.empty(L)
    finite = np.empty(L, dtype=np.bool_)
    go = np.empty(L, dtype=np.bool_)
    odd = np.empty(L, dtype=np.bool_)
    for k0 in range(0, N, CHUNK):
        kn = min(CHUNK, N - k0)
        for lane in range(L):
            b = b0 + min(lane, nb - 1)
            for kc in range(kn):
                yb[kc, lane] = ys[b, k0 + kc, 0]
                for j in range(n):
                    Ab[kc, j, lane] = As[b, k0 + kc, 0, j]
        for kc in range(kn):
            k = k0 + kc
            h = dts[k]
            for lane in range(L):
                y0 = yb[kc, lane]
                e0[lane] = -y0
                g[lane] = 0.0
                finite[lane] = math.isfinite(y0)
            for j in range(n):
                for lane in range(L):
                    a = Ab[kc, j, lane]
                    finite[lane] = finite[lane] & math.isfinite(a)
                    TH[j, lane] = Z[j, lane]
                    e0[lane] += a * Z[j, lane]
                    g[lane] += a * gain[j, lane] * a
            for lane in range(L):
                go[lane] = finite[lane] & active[lane]
                xi[lane] = phi_gain_lane(2.0 * g[lane], h) * e0[lane]
            for j in range(n):
                for lane in range(L):
                    Z[j, lane] = _select(
                        go[lane],
                        Z[j, lane] - 2.0 * gain[j, lane] * Ab[kc, j, lane] * xi[lane],
                        Z[j, lane])
            attention = False
            for lane in range(L):
                sq[lane] += _select(active[lane], e0[lane] * e0[lane], 0.0)
                # The scalar step checks the sample only (before touching the state),
                # so a refused sample is its only failure.
                odd[lane] = active[lane] & (finite[lane] ^ True)
                attention = attention | odd[lane]
            if k % every == 0:
                row = k // every
                for lane in range(nb):
                    if active[lane]:
                        b = b0 + lane
                        for j in range(n):
                            thetas[b, row, j] = TH[j, lane]
                        errors[b, row, 0] = e0[lane]
            if attention:
                for lane in range(nb):
                    if odd[lane]:
                        failed_at[b0 + lane] = k
                        active[lane] = False
    for lane in range(nb):
        b = b0 + lane
        for j in range(n):
            z[b, j] = Z[j, lane]
        sq_errors[b, 0] = sq[lane]


@_pjit
def gradient_lanes(
    hp: np.ndarray,
    z: np.ndarray,
    As: np.ndarray,
    ys: np.ndarray,
    dts: np.ndarray,
    every: int,
    thetas: np.ndarray,
    errors: np.ndarray,
    sq_errors: np.ndarray,
    failed_at: np.ndarray,
) -> None:
    """`hopfield_lanes` for the gradient law."""
    B = z.shape[0]
    for b in range(B):
        failed_at[b] = -1
    blocks = (B + LANES - 1) // LANES
    for blk in numba.prange(blocks):
        b0 = blk * LANES
        _gradient_block(hp, z, As, ys, dts, b0, min(LANES, B - b0), every, thetas, errors,
                        sq_errors, failed_at)
