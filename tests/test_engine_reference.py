"""Every compiled estimator step against a plain NumPy implementation of the same maths.

The references below are written in matrix form (``eigh``, ``@``, ``outer``) straight from
the formulas in the kernels' docstrings, not by transcribing the loops, so a mistake in an
index or in the order of a compiled loop shows up as a mismatch. Agreement is required to
1e-12 relative to the size of the state on random data, step after step, for every kind
that :mod:`hopfield_id.estimators._engine` dispatches; :func:`_engine.run_batch` must give
exactly (bit for bit) what :func:`_engine.run` gives trajectory by trajectory. The two
kinds of the recommended estimator (state sized by the number of outputs, and a box QP
whose exact solutions agree to 1e-9, not 1e-12) have the same checks in
``tests/test_recommended.py`` (its ``ENGINE_REFERENCES``), which the coverage test counts.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from hopfield_id.estimators import _engine
from test_recommended import ENGINE_REFERENCES

RTOL = 1e-12


def _phi(lam: np.ndarray | float, h: float) -> np.ndarray:
    """(1 - exp(-h lam)) / lam, with the lam -> 0 limit."""
    lam = np.maximum(np.asarray(lam, dtype=float), 0.0)
    x = h * lam
    small = x < 1e-8
    safe = np.where(small, 1.0, lam)
    return np.where(small, h * (1.0 - 0.5 * x), -np.expm1(-x) / safe)


def _exp_solve(G: np.ndarray, e: np.ndarray, h: float) -> np.ndarray:
    """Q diag(phi(lambda, h)) Q^T e for symmetric G."""
    lam, Q = np.linalg.eigh(G)
    return Q @ (_phi(lam, h) * (Q.T @ e))


# -- references: (hp, z, A, y, h) -> new z (None when the kernel must refuse the sample) --


def ref_gradient(hp, z, A, y, h):
    K = hp
    e0 = A @ z - y
    G = 2.0 * (A * K) @ A.T
    return z - 2.0 * K * (A.T @ _exp_solve(G, e0, h))


def _hop_split(hp, n):
    return hp[0], int(hp[1]), hp[2 : 2 + n], hp[2 + n : 2 + 2 * n]


def ref_hopfield(hp, z, A, y, h):
    n = z.size
    beta, nmin, c, d = _hop_split(hp, n)
    tol, nmax = hp[2 + 4 * n], int(hp[3 + 4 * n])

    def increment(z, hs):
        s = np.tanh(z / beta)
        e = A @ (c + d * s) - y
        AD = A * d
        G = (AD * ((1.0 - s**2) / beta)) @ AD.T
        return d * (A.T @ _exp_solve(G, e, hs))

    # The sub-step count: the minimum, refined so that the first sub-step moves no tanh
    # argument z_j / beta by more than tol (capped at nmax).
    r = np.max(np.abs(increment(z, h / nmin))) / beta
    nsub = nmin if r <= tol else int(min(np.ceil(nmin * r / tol), nmax))
    z = z.copy()
    for _ in range(nsub):
        z = z - increment(z, h / nsub)
    return z


def _rows(theta, P, A, y, rho):
    """Sequential weighted least-squares row updates (information form, Sherman-Morrison)."""
    for a, yi in zip(A, y, strict=True):
        g = P @ a
        s = rho + a @ g
        theta = theta + g * (yi - a @ theta) / s
        P = P - np.outer(g, g) / s
    return theta, P


def _guard(P, P0, bound):
    if np.any(~(np.diag(P) > 0)) or not np.all(np.isfinite(np.diag(P))):
        return P0.copy()
    tr = np.trace(P)
    return P * (bound / tr) if tr > bound else P


def ref_rls(hp, z, A, y, h):
    n = A.shape[1]
    lam, bound, P0 = hp[0], hp[1], hp[2:].reshape(n, n)
    theta, P = _rows(z[:n], z[n:].reshape(n, n) / lam, A, y, 1.0)
    return np.concatenate([theta, _guard(P, P0, bound).ravel()])


def ref_kalman(hp, z, A, y, h):
    n = A.shape[1]
    theta, P = _rows(z[:n], z[n:].reshape(n, n), A, y, hp[0])
    return np.concatenate([theta, (P + hp[1:].reshape(n, n)).ravel()])


def ref_nlms(hp, z, A, y, h):
    gamma, bias = hp
    c = gamma / (bias + np.sum(A**2))
    theta = z.copy()
    for a, yi in zip(A, y, strict=True):
        theta = theta + c * a * (yi - a @ theta)
    return theta


def ref_continuous_ls(hp, z, A, y, h):
    n = A.shape[1]
    mode, lam, bound, P0 = hp[0], hp[1], hp[2], hp[3:].reshape(n, n)
    P = z[n:].reshape(n, n)
    if mode == 1.0:
        tr = np.trace(P)
        lam = max(hp[1] * (1.0 - tr / bound), 0.0)
        if lam > 0 and tr > 0:
            lam = min(lam, max(np.log(bound / tr) / h, 0.0))
    theta, P = _rows(z[:n], P * np.exp(lam * h), A, y, 1.0 / float(_phi(lam, h)))
    return np.concatenate([theta, _guard(P, P0, bound).ravel()])


def ref_filtered_hopfield(hp, z, A, y, h):
    n = A.shape[1]
    beta, nsub, lam, bias = hp[0], int(hp[1]), hp[2], hp[3]
    c, d = hp[4 : 4 + n], hp[4 + n : 4 + 2 * n]
    mu, R0, r0 = z[:n].copy(), z[n : n + n * n].reshape(n, n), z[n + n * n :]
    m2 = bias + np.sum(A**2)
    M, v = A.T @ A / m2, A.T @ y / m2
    hs = h / nsub

    def advance(t):
        return np.exp(-lam * t) * R0 + _phi(lam, t) * M, np.exp(-lam * t) * r0 + _phi(lam, t) * v

    for _ in range(nsub):
        R, r = advance(0.5 * hs)
        lr, Q = np.linalg.eigh(R)
        if lr[-1] > 0:
            s = np.tanh(mu / beta)
            w = d**2 * (1.0 - s**2) / beta
            keep = lr > 1e-12 * lr[-1]
            At = np.sqrt(lr[keep])[:, None] * Q[:, keep].T
            e = (Q[:, keep].T @ (R @ (c + d * s) - r)) / np.sqrt(lr[keep])
            mu = mu - d * (At.T @ _exp_solve((At * w) @ At.T, e, hs))
        R0, r0 = advance(hs)
    return np.concatenate([mu, R0.ravel(), r0])


# -- random hyperparameters and states per kind ---------------------------------------------


def _spd(rng, n, scale=1.0):
    B = rng.normal(size=(n, n))
    return scale * (B @ B.T / n + np.eye(n))


def setup_gradient(rng, n):
    return rng.uniform(0.5, 50.0, size=n), rng.normal(size=n)


def setup_hopfield(rng, n):
    c, d = rng.normal(size=n), rng.uniform(0.5, 3.0, size=n)
    tol = rng.choice([0.02, 0.3, np.inf])
    hp = np.concatenate([[rng.uniform(0.2, 2.0), rng.integers(1, 5)], c, d, c - d, c + d,
                         [tol, 64.0]])
    return hp, rng.normal(size=n)


def setup_rls(rng, n):
    P0 = _spd(rng, n, 10.0)
    return np.concatenate([[0.98, 1e6], P0.ravel()]), np.concatenate(
        [rng.normal(size=n), P0.ravel()])


def setup_kalman(rng, n):
    P0 = _spd(rng, n)
    return np.concatenate([[0.3], (1e-3 * _spd(rng, n)).ravel()]), np.concatenate(
        [rng.normal(size=n), P0.ravel()])


def setup_nlms(rng, n):
    return np.array([0.5, 1e-3]), rng.normal(size=n)


def setup_continuous_ls(rng, n):
    P0 = _spd(rng, n)
    mode = float(rng.integers(0, 2))
    bound = 1e6 if mode == 0 else 4.0 * np.trace(P0)
    return np.concatenate([[mode, 0.5, bound], P0.ravel()]), np.concatenate(
        [rng.normal(size=n), P0.ravel()])


def setup_filtered_hopfield(rng, n):
    c, d = rng.normal(size=n), rng.uniform(0.5, 3.0, size=n)
    hp = np.concatenate([[rng.uniform(0.2, 2.0), rng.integers(1, 4), 2.0, 1e-2], c, d])
    return hp, np.concatenate([rng.normal(size=n), 0.1 * _spd(rng, n).ravel(),
                               0.1 * rng.normal(size=n)])


Reference = Callable[..., np.ndarray]
TABLE: dict[str, tuple[Reference, Callable]] = {
    "GRADIENT": (ref_gradient, setup_gradient),
    "HOPFIELD": (ref_hopfield, setup_hopfield),
    "RLS": (ref_rls, setup_rls),
    "KALMAN": (ref_kalman, setup_kalman),
    "NLMS": (ref_nlms, setup_nlms),
    "CONTINUOUS_LS": (ref_continuous_ls, setup_continuous_ls),
    "FILTERED_HOPFIELD": (ref_filtered_hopfield, setup_filtered_hopfield),
}
# Kinds whose state is not a function of the last sample alone get their own test below.
SEQUENCE_KINDS = {"SLIDING_WINDOW"}
# Kinds whose state layout depends on the number of outputs (the recommended estimator,
# and its competitor ProjectedRLS, written with it): their references and setups take
# (rng, n, m) and are compared step by step, refused on a non-finite sample and batched
# in tests/test_recommended.py (ENGINE_REFERENCES), with the same checks as here.
ELSEWHERE = set(ENGINE_REFERENCES)


def engine_kinds() -> dict[str, int]:
    """Every kernel of the engine by upper-case name, with its code (its row)."""
    return {k.name.upper(): _engine.code_of(k) for k in _engine.KERNELS}


def test_every_engine_kind_has_a_reference():
    missing = set(engine_kinds()) - set(TABLE) - SEQUENCE_KINDS - ELSEWHERE
    assert not missing, f"kinds without a NumPy reference in this test: {sorted(missing)}"


def _sample(rng, m, n):
    return rng.normal(size=(m, n)) * rng.uniform(0.2, 5.0), 3.0 * rng.normal(size=m)


@pytest.mark.parametrize("name", sorted(TABLE))
@pytest.mark.parametrize("m", [1, 2, 3])
def test_step_matches_numpy_reference(name: str, m: int):
    kinds = engine_kinds()
    if name not in kinds:
        pytest.skip(f"{name} is not in this engine")
    ref, setup = TABLE[name]
    rng = np.random.default_rng(1000 * kinds[name] + m)
    for trial in range(6):
        n = int(rng.integers(max(1, m), 7))
        hp, z = setup(rng, n)
        for _ in range(25):
            A, y = _sample(rng, m, n)
            h = float(10 ** rng.uniform(-4, -1))
            expected = ref(hp, z, A, y, h)
            got = z.copy()
            assert _engine.step(kinds[name], hp, got, A, y, h) == 0
            scale = max(1.0, float(np.max(np.abs(expected))))
            np.testing.assert_allclose(got, expected, rtol=RTOL, atol=RTOL * scale,
                                       err_msg=f"{name} m={m} trial {trial}")
            z = got  # continue from the compiled state so errors cannot compound


@pytest.mark.parametrize("name", sorted(TABLE))
def test_nonfinite_sample_is_refused_and_state_kept(name: str):
    kinds = engine_kinds()
    if name not in kinds:
        pytest.skip(f"{name} is not in this engine")
    rng = np.random.default_rng(7)
    hp, z = TABLE[name][1](rng, 3)
    A, y = _sample(rng, 1, 3)
    A[0, 1] = np.nan
    got = z.copy()
    assert _engine.step(kinds[name], hp, got, A, y, 1e-3) != 0
    np.testing.assert_array_equal(got, z)


def test_sliding_window_matches_windowed_least_squares():
    kinds = engine_kinds()
    if "SLIDING_WINDOW" not in kinds:
        pytest.skip("SLIDING_WINDOW is not in this engine")
    rng = np.random.default_rng(3)
    n, m, L = 4, 1, 9
    w = n * (n + 1) // 2 + n
    z = np.concatenate([rng.normal(size=n), np.zeros(3 + w + L * w)])
    hp = np.array([float(L)])
    As, ys = [], []
    for k in range(40):
        A, y = _sample(rng, m, n)
        As.append(A)
        ys.append(y)
        assert _engine.step(kinds["SLIDING_WINDOW"], hp, z, A, y, 1e-3) == 0
        if k + 1 >= n + 1:
            Aw = np.concatenate(As[-L:])
            yw = np.concatenate(ys[-L:])
            expected = np.linalg.solve(Aw.T @ Aw, Aw.T @ yw)
            np.testing.assert_allclose(z[:n], expected, rtol=1e-9, atol=1e-9)


# -- batch == per trajectory -------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(TABLE))
def test_run_batch_equals_run_bit_for_bit(name: str):
    kinds = engine_kinds()
    if name not in kinds:
        pytest.skip(f"{name} is not in this engine")
    rng = np.random.default_rng(11)
    B, N, m, n = 5, 60, 1, 3
    setups = [TABLE[name][1](rng, n) for _ in range(B)]
    hp = np.stack([s[0] for s in setups])
    if name == "HOPFIELD":
        hp[:, 1] = 2.0  # one substep count per batch keeps the shapes equal
    z = np.stack([s[1] for s in setups])
    As = rng.normal(size=(B, N, m, n))
    ys = rng.normal(size=(B, N, m))
    dts = np.full(N, 1e-2)
    thetas, errors, failed = np.empty((B, N, n)), np.empty((B, N, m)), np.empty(B, np.int64)
    zb = z.copy()
    _engine.run_batch(kinds[name], hp, zb, As, ys, dts, thetas, errors, failed)
    for b in range(B):
        zs, th, er = z[b].copy(), np.empty((N, n)), np.empty((N, m))
        assert _engine.run(kinds[name], hp[b], zs, As[b], ys[b], dts, th, er) == failed[b]
        np.testing.assert_array_equal(th, thetas[b])
        np.testing.assert_array_equal(er, errors[b])
        np.testing.assert_array_equal(zs, zb[b])


def test_fast_tanh_matches_libm_to_an_ulp():
    import math

    from hopfield_id.estimators._kernels import fast_tanh

    rng = np.random.default_rng(3)
    u = np.concatenate([rng.normal(scale=3.0, size=200_000), rng.uniform(-25, 25, 50_000),
                        [0.0, -0.0, 1e-300, -1e-300, 19.999, 20.0, 20.001, -20.0, 354.0,
                         710.0, -710.0, 1e308, -1e308]])
    got = np.array([fast_tanh(x) for x in u])
    ref = np.array([math.tanh(x) for x in u])
    assert np.max(np.abs(got - ref)) <= 2.5e-16
    assert np.all(np.abs(got) <= 1.0)
