"""The vectorised batches (trajectory index innermost) against the scalar kernels, bit for bit.

:mod:`hopfield_id.estimators._kernels_batch` replaces ``math.expm1`` by a branch-free
port of glibc's algorithm so that many trajectories share vector instructions. The engine
uses it only where the port reproduces this process's ``expm1`` exactly; these tests
check that claim on many more points than the run-time probe, then check that whole
batches equal the per-trajectory replay, including the samples that leave the vector
path (refined sub-steps, several sub-steps, non-finite samples and states).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from hopfield_id.estimators import Gradient, Hopfield, RecursiveLeastSquares, _engine
from hopfield_id.estimators import _kernels as K
from hopfield_id.estimators import _kernels_batch as KB
from hopfield_id.estimators.batch import run_batch

needs_exact_lanes = pytest.mark.skipif(
    not KB.lanes_match_libm(),
    reason="this C library's expm1 is not glibc's FMA build: the engine keeps the "
    "per-trajectory kernels")

LOWER, UPPER, THETA0 = [-14.0, -3.0, 0.0], [-5.0, 1.0, 2.0], [-9.81, -1.0, 1.0]


# error_model="numpy" as in _kernels_batch: the lane functions compute both sides of a
# select, one of which may divide by zero (and is discarded).
@numba.njit(cache=True, error_model="numpy")
def _lane_functions(x: np.ndarray, out: np.ndarray) -> None:
    for i in range(x.shape[0]):
        out[0, i] = KB.expm1_fdlibm(x[i])
        out[1, i] = math.expm1(x[i])
        out[2, i] = KB.tanh_lane(x[i])
        out[3, i] = K.fast_tanh(x[i])
        lam = abs(x[i])
        out[4, i] = KB.phi_gain_lane(lam, 1e-3)
        out[5, i] = K.phi_gain(lam, 1e-3)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.all((a.view(np.int64) == b.view(np.int64)) | (np.isnan(a) & np.isnan(b))))


@needs_exact_lanes
def test_expm1_tanh_and_phi_equal_the_scalar_kernels_bit_for_bit():
    rng = np.random.default_rng(5)
    x = np.concatenate([
        rng.uniform(-45.0, 41.0, 1_000_000),  # tanh arguments (2u with |u| <= 20 and past)
        -np.exp(rng.uniform(np.log(1e-9), np.log(700.0), 500_000)),  # phi_gain: -h*lam
        rng.normal(scale=1e-3, size=200_000),
        rng.uniform(-709.0, 709.0, 100_000),
        [0.0, -0.0, 5e-324, -5e-324, 1e-300, -np.inf, np.nan, 20.0, -20.0, 20.000001,
         -20.000001, 354.0, 709.0, -709.0, 1e-8, -1e-8],
    ])
    out = np.empty((6, x.size))
    _lane_functions(x, out)
    assert _same_bits(out[0], out[1]), "expm1_fdlibm differs from math.expm1"
    assert _same_bits(out[2], out[3]), "tanh_lane differs from fast_tanh"
    assert _same_bits(out[4], out[5]), "phi_gain_lane differs from phi_gain"


def _record(rng: np.random.Generator, B: int, N: int, scale: float = 1.0):
    A = scale * rng.normal(size=(B, N, 1, 3))
    y = A[..., 0, :] @ np.array([-8.0, -0.5, 1.2]) + 0.05 * rng.normal(size=(B, N))
    return A, y[..., None]


def _hopfield_batch(B: int) -> list[Hopfield]:
    """Different beta (some small enough to refine samples) and sub-step counts per
    trajectory; the packed settings keep one shape."""
    rng = np.random.default_rng(1)
    return [Hopfield(beta=float(10 ** rng.uniform(-2.5, 0.5)), lower=LOWER, upper=UPPER,
                     theta0=THETA0, substeps=int(rng.choice([1, 1, 1, 2])),
                     step_tolerance=float(rng.choice([0.02, 0.2, np.inf])))
            for _ in range(B)]


def _refined_samples(est: Hopfield, A: np.ndarray, y: np.ndarray, dt: float) -> int:
    """How many samples of a run leave the vector path (more than one sub-step)."""
    z = est.init()
    count = 0
    n = est.n
    for k in range(A.shape[0]):
        s = np.tanh(z / est.beta)
        a = A[k, 0] * est.box.half_width
        lam = np.sum(a * a * (1 - s * s)) / est.beta
        e0 = A[k, 0] @ (est.box.center + est.box.half_width * s) - y[k, 0]
        phi = K.phi_gain(lam, dt / est.substeps)
        r = np.max(np.abs(a)) * phi * abs(e0) / est.beta
        count += est.substeps > 1 or r > est.step_tolerance
        assert _engine.step(Hopfield.kind, est._hp, z, A[k], y[k], dt) == 0
        assert z.shape == (n,)
    return count


def _engine_batch(ests, states, A, y, dt, every):
    """``_engine.run_batch`` (every = 1) or ``run_batch_every``: the entry points the
    public batch and the sweep call, here also on non-finite data they refuse."""
    B, N = A.shape[:2]
    R = -(-N // every)
    hp = np.stack([e._hp for e in ests])
    z = states.copy()
    thetas, errors = np.full((B, R, 3), 7.0), np.full((B, R, 1), 7.0)
    sq, failed = np.full((B, 1), 7.0), np.full(B, 7, dtype=np.int64)
    dts = np.full(N, dt)
    if every == 1:
        _engine.run_batch(ests[0].kind, hp, z, A, y, dts, thetas, errors, failed)
        sq = np.sum(errors**2, axis=1)
    else:
        _engine.run_batch_every(ests[0].kind, hp, z, A, y, dts, every, thetas, errors, sq,
                                failed)
    return z, thetas, errors, sq, failed


def _check_against_single_runs(ests, states, A, y, dt, every, out):
    z_b, thetas, errors, sq, failed_b = out
    N = A.shape[1]
    for b, est in enumerate(ests):
        z = states[b].copy()
        th, er = np.empty((N, 3)), np.empty((N, 1))
        failed = _engine.run(est.kind, est._hp, z, A[b], y[b], np.full(N, dt), th, er)
        assert failed == failed_b[b], b
        rows = slice(None) if failed < 0 else slice(0, failed // every + 1)
        np.testing.assert_array_equal(thetas[b, rows], th[::every][rows])
        np.testing.assert_array_equal(errors[b, rows], er[::every][rows])
        np.testing.assert_array_equal(z_b[b], z)
        if failed < 0 and every > 1:
            # The kernels sum the squares in sample order (np.cumsum does too; np.sum
            # sums pairwise).
            np.testing.assert_array_equal(sq[b], np.cumsum(er**2, axis=0)[-1])


@needs_exact_lanes
@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("every", [1, 7])
def test_hopfield_lanes_equal_single_runs(threads: int, every: int):
    rng = np.random.default_rng(2)
    B, N, dt = 2 * KB.LANES + 5, 300, 1e-2  # two full blocks and a partial one
    A, y = _record(rng, B, N, scale=3.0)
    ests = _hopfield_batch(B)
    assert sum(_refined_samples(e, A[b], y[b], dt) for b, e in enumerate(ests)) > 50
    states = np.stack([e.init() for e in ests])
    states[4, 1] = np.inf  # the state fails at sample 0
    A[9, 123, 0, 2] = np.nan  # the sample is refused at 123
    y[11, 200, 0] = -np.inf
    assert _engine._lanes_for(Hopfield.kind, A) is not None
    previous = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        out = _engine_batch(ests, states, A, y, dt, every)
    finally:
        numba.set_num_threads(previous)
    assert out[-1][4] == 0 and out[-1][9] == 123 and out[-1][11] == 200
    _check_against_single_runs(ests, states, A, y, dt, every, out)


@needs_exact_lanes
@pytest.mark.parametrize("every", [1, 50])
def test_gradient_lanes_equal_single_runs(every: int):
    rng = np.random.default_rng(3)
    B, N, dt = KB.LANES + 3, 400, 1e-3
    A, y = _record(rng, B, N)
    ests = [Gradient(gain=float(g), theta0=THETA0) for g in np.geomspace(0.1, 300.0, B)]
    A[2, 17, 0, 0] = np.inf
    states = np.stack([e.init() for e in ests])
    out = _engine_batch(ests, states, A, y, dt, every)
    assert out[-1].tolist() == [-1, -1, 17] + [-1] * (B - 3)
    _check_against_single_runs(ests, states, A, y, dt, every, out)


@needs_exact_lanes
def test_public_batch_with_thinned_records_equals_single_runs():
    rng = np.random.default_rng(6)
    B, N = KB.LANES, 250
    A, y = _record(rng, B, N, scale=2.0)
    ests = _hopfield_batch(B)
    batch = run_batch(ests, A, y, 1e-2, threads=2, record_every=10)
    assert batch.success
    for b, est in enumerate(ests):
        single = est.run(A[b], y[b], 1e-2)
        np.testing.assert_array_equal(batch.theta[b], single.theta[::10])
        np.testing.assert_array_equal(batch.final_state[b], single.final_state)
        np.testing.assert_array_equal(
            batch.prediction_error_rms[b],
            np.sqrt(np.cumsum(single.prediction_error**2, axis=0)[-1] / N))


@needs_exact_lanes
def test_shared_record_uses_the_lanes_without_copies():
    rng = np.random.default_rng(4)
    A, y = _record(rng, 1, 500)
    est = Hopfield(beta=0.5, lower=LOWER, upper=UPPER, theta0=THETA0)
    starts = np.stack([est.init(th) for th in rng.uniform(LOWER, UPPER, size=(20, 3)) * 0.9
                       + 0.1 * np.array(THETA0)])
    batch = run_batch(est, A[0], y[0], 1e-3, states=starts)
    for b in range(20):
        single = est.run(A[0], y[0], 1e-3, state=starts[b])
        np.testing.assert_array_equal(batch[b].theta, single.theta)
        np.testing.assert_array_equal(batch[b].final_state, single.final_state)


def test_other_kinds_outputs_and_small_batches_keep_the_per_trajectory_kernels():
    B = KB.LANES
    assert _engine._lanes_for(Hopfield.kind, np.zeros((B, 5, 2, 3))) is None  # m = 2
    assert _engine._lanes_for(RecursiveLeastSquares.kind, np.zeros((B, 5, 1, 3))) is None
    assert _engine._lanes_for(Gradient.kind, np.zeros((2, 5, 1, 3))) is None
