"""The recommended estimator (BoxLeastSquares) and its competitor ProjectedRLS (issue 13).

Invariants with stated tolerances: unit invariance, the energy and Lyapunov decrease, the
box, convergence on ill-conditioned problems to the 2 % target, the active-set solver
against SciPy, EMPS against the published values, and ProjectedRLS against plain RLS.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import lsq_linear

from hopfield_id.errors import DataError, SettingError
from hopfield_id.estimators import (
    BoxLeastSquares,
    ProjectedRLS,
    RecursiveLeastSquares,
    recommended_estimator,
)
from hopfield_id.estimators._kernels_recommended import box_qp_reference
from hopfield_id.model.graybox import GrayBoxModel
from hopfield_id.model.parameters import Parameter

H = 1e-3


def _two_output_record(seed: int = 0, N: int = 6000, change: int = 3000, noise: float = 0.0):
    """Two outputs, three parameters with very different units, one abrupt change."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) * H
    lower = np.array([-2.0, 100.0, -0.003])
    upper = np.array([2.0, 500.0, 0.001])
    th0 = np.array([0.5, 300.0, -0.002])
    th1 = np.array([-0.8, 300.0, 0.0005])
    A = np.empty((N, 2, 3))
    A[:, 0] = np.stack([np.sin(2 * np.pi * 1.1 * t), 0.01 * np.cos(2 * np.pi * 0.7 * t),
                        500.0 * np.sin(2 * np.pi * 2.3 * t + 1)], -1)
    A[:, 1] = np.stack([np.cos(2 * np.pi * 0.4 * t), 0.005 * np.sin(2 * np.pi * 1.9 * t),
                        300.0 * np.ones(N)], -1)
    truth = np.where((np.arange(N) < change)[:, None], th0, th1)
    y = np.einsum("kmn,kn->km", A, truth)
    if noise:
        y = y + noise * np.std(y, axis=0) * rng.normal(size=y.shape)
    return lower, upper, A, y, truth


def _unit_trajectory(lower, upper, A, y) -> tuple[np.ndarray, int]:
    est = BoxLeastSquares(lower=lower, upper=upper, theta0=0.5 * (lower + upper),
                          sample_period=H, outputs=A.shape[1])
    run = est.run(A, y, H)
    c, d = est.box.center, est.box.half_width
    return (run.theta - c) / d, est.restarts(run.final_state)


@pytest.mark.parametrize("noise", [0.0, 0.03])
def test_trajectory_in_box_coordinates_is_invariant_to_units(noise):
    lower, upper, A, y, _ = _two_output_record(noise=noise)
    ref, restarts = _unit_trajectory(lower, upper, A, y)
    assert restarts >= 1
    # A parameter in other units: theta_1 -> 1000 theta_1, its box too, its column / 1000.
    k = np.array([1.0, 1000.0, 1.0])
    s1, r1 = _unit_trajectory(lower * k, upper * k, A / k, y)
    # An output in other units: the second equation times 1000.
    ko = np.array([1.0, 1000.0])
    s2, r2 = _unit_trajectory(lower, upper, A * ko[None, :, None], y * ko)
    assert (r1, r2) == (restarts, restarts)
    # Only rounding differs (1000 is not a power of two), amplified by the condition
    # number of R + rho I: up to 1e9 right after the first sample (rank-deficient R, the
    # proximal floor decides), 3e-9 of the box there and 1e-11 from the fifth sample on.
    np.testing.assert_allclose(s1, ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(s2, ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(s1[5:], ref[5:], rtol=0, atol=1e-10)
    np.testing.assert_allclose(s2[5:], ref[5:], rtol=0, atol=1e-10)


def test_proximal_solver_matches_scipy_and_decreases_the_energy():
    rng = np.random.default_rng(3)
    n = 6
    for _ in range(20):
        M = rng.normal(size=(n, n)) @ np.diag(np.logspace(0, -2, n))
        R = M.T @ M
        r = rng.normal(size=n) * 2.0
        rho = 1e-3

        def J(s, R=R, r=r):
            return 0.5 * s @ R @ s - r @ s

        # Proximal iteration on frozen weights: J(s_k) + rho/2 |s_k - s_{k-1}|^2 <= J(s_{k-1}).
        s = np.zeros(n)
        for _ in range(200):
            s_new = box_qp_reference(R + rho * np.eye(n), r + rho * s, s)
            assert np.all(np.abs(s_new) <= 1.0)
            assert J(s_new) + 0.5 * rho * np.sum((s_new - s) ** 2) <= J(s) + 1e-12
            s = s_new
        # Its limit is the box-constrained minimiser of J (SciPy on the same problem).
        Lc = np.linalg.cholesky(R + 1e-14 * np.eye(n))
        ref = lsq_linear(Lc.T, np.linalg.solve(Lc, r), bounds=(-1.0, 1.0), tol=1e-14).x
        assert J(s) <= J(ref) + 1e-9
        # One exact step with rho -> 0 already lands there.
        s_one = box_qp_reference(R + 1e-12 * np.eye(n), r, np.zeros(n))
        assert J(s_one) <= J(ref) + 1e-9


def test_held_sample_error_never_increases():
    """Frozen data: the same sample held; its squared prediction error is non-increasing
    and goes to zero (the sample's hyperplane meets the box)."""
    est = BoxLeastSquares(lower=[-1.0, -1.0, 0.0], upper=[1.0, 3.0, 2.0],
                          theta0=[0.0, 1.0, 1.0], sample_period=H)
    a = np.array([0.7, -0.3, 1.1])
    y = 1.9
    state = est.init()
    errs = []
    for _ in range(2000):
        errs.append((a @ est.theta(state) - y) ** 2)
        state = est.update(state, a, y, H)
    errs = np.array(errs)
    assert np.all(np.diff(errs) <= 1e-15)
    assert errs[-1] < 1e-20


def test_distance_to_truth_never_increases_on_exact_data():
    """Exact data, constant truth in the box, ill-conditioned and erratic regressors:
    |s_k - s*| is non-increasing at every sample (non-expansive proximal map)."""
    rng = np.random.default_rng(5)
    lower, upper = np.array([-1.0, 0.0, -5.0, 10.0]), np.array([1.0, 1.0, 5.0, 20.0])
    truth = np.array([0.3, 0.9, -4.0, 11.0])
    est = BoxLeastSquares(lower=lower, upper=upper, theta0=[-1.0, 0.0, 5.0, 20.0],
                          sample_period=H, memory=0.05)
    N = 5000
    A = rng.normal(size=(N, 1, 4)) * np.array([1.0, 1e-3, 1.0, 0.1])
    A[1000:2000] *= 1e-6  # a stretch of almost no excitation
    A[3000:3100, :, 1] = 1e4  # bursts in one column
    y = A @ truth
    run = est.run(A, y, H)
    dist = np.linalg.norm((run.theta - truth) / est.box.half_width, axis=1)
    # Non-increasing up to rounding: once converged (dist ~ 1e-11) a solve with
    # cond(R + rho I) ~ 1e9 may move the estimate by a few 1e-10.
    assert np.all(np.diff(dist) <= 1e-12 * dist[:-1] + 1e-9)
    assert dist[0] > 1.0 and dist[-1] < 1e-8


@pytest.mark.parametrize("kind", ["recommended", "projected_rls"])
def test_box_is_never_left_on_hostile_data(kind):
    rng = np.random.default_rng(11)
    lower, upper = np.array([0.0, -1.0, 5.0]), np.array([1.0, 1.0, 6.0])
    N = 4000
    A = rng.normal(size=(N, 2, 3))
    A[::7] *= 1e80
    A[500:900] = 0.0
    A[1500:1510, :, 0] = 1e-300
    theta_far = np.array([1e6, -1e6, -1e6])  # outputs no parameter in the box explains
    y = np.einsum("kmn,n->km", A, theta_far) + rng.standard_cauchy(size=(N, 2))
    y[2000:2100] = 1e100
    if kind == "recommended":
        est = BoxLeastSquares(lower=lower, upper=upper, theta0=[0.5, 0.0, 5.5],
                              sample_period=H, memory=0.5, outputs=2)
    else:
        est = ProjectedRLS(forgetting_factor=0.99, initial_covariance=10.0,
                           covariance_bound=1e4, lower=lower, upper=upper,
                           theta0=[0.5, 0.0, 5.5])
    run = est.run(A, y, H)
    assert np.all(run.theta >= lower) and np.all(run.theta <= upper)
    assert np.all(np.isfinite(run.final_state))


def _converged(est, A, y, truth, bounds, width) -> list[float]:
    run = est.run(A, y, H)
    err = np.abs(run.theta - truth).max(axis=1)
    out = []
    for a, b in bounds:
        k0 = a + int(0.8 * (b - a))
        out.append(float(100 * (np.abs(run.theta[k0:b] - truth[k0:b]) / width).max()))
    assert np.all(np.isfinite(err))
    return out


def test_converges_on_an_ill_conditioned_polynomial():
    """y = sum_k theta_k x^k, k = 0..4, x a slow multisine: cond(DRD) ~ 1e2..1e3."""
    N, change = 16000, 8000
    t = np.arange(N) * H
    x = (np.cos(2 * np.pi * 0.21 * t) + np.cos(2 * np.pi * 0.53 * t + 1)) / 2
    A = np.stack([x**k for k in range(5)], -1)[:, None, :]
    lower, upper = -2.0 * np.ones(5), 2.0 * np.ones(5)
    D = np.diag((upper - lower) / 2)
    R = D @ np.einsum("kmi,kmj->ij", A, A) @ D / N
    assert np.linalg.cond(R) >= 100
    truth = np.where((np.arange(N) < change)[:, None], [0.5, -1.0, 0.8, 0.3, -0.6],
                     [0.5, -1.0, 0.8, -0.9, -0.6])
    y = np.einsum("kmn,kn->km", A, truth)
    est = BoxLeastSquares(lower=lower, upper=upper, theta0=np.zeros(5), sample_period=H)
    late = _converged(est, A, y, truth, [(0, change), (change, N)], upper - lower)
    assert max(late) < 2.0


def test_converges_on_an_ill_conditioned_two_output_system():
    """Mixed regressors with cond(DRD) ~ 1e3 and two outputs of different scales."""
    rng = np.random.default_rng(2)
    N, change = 12000, 6000
    t = np.arange(N) * H
    Q = np.linalg.qr(rng.normal(size=(4, 4)))[0]
    phi = np.stack([np.sin(2 * np.pi * f * t + p) for f, p in
                    ((0.3, 0), (0.7, 1), (1.3, 2), (2.9, 3))], -1)
    AD = phi @ (Q * np.array([1.0, 0.3, 0.1, 0.03])) @ Q.T
    A = np.stack([AD, 50.0 * AD[:, ::-1]], axis=1)
    lower, upper = -np.ones(4), np.ones(4)
    R = np.einsum("kmi,kmj->ij", A / np.array([1, 50])[None, :, None],
                  A / np.array([1, 50])[None, :, None]) / N
    assert np.linalg.cond(R) >= 100
    truth = np.where((np.arange(N) < change)[:, None], [0.4, -0.2, 0.7, -0.5],
                     [0.4, 0.6, 0.7, -0.5])
    y = np.einsum("kmn,kn->km", A, truth)
    est = BoxLeastSquares(lower=lower, upper=upper, theta0=np.zeros(4), sample_period=H,
                          outputs=2)
    late = _converged(est, A, y, truth, [(0, change), (change, N)], upper - lower)
    assert max(late) < 2.0


def test_a_noisy_change_restarts_once_and_streaming_equals_batch():
    lower, upper, A, y, truth = _two_output_record(noise=0.03)
    est = BoxLeastSquares(lower=lower, upper=upper, theta0=0.5 * (lower + upper),
                          sample_period=H, outputs=2)
    run = est.run(A, y, H)
    assert est.restarts(run.final_state) == 1
    late = np.abs(run.theta[-600:] - truth[-600:]) / (upper - lower)
    assert late.max() < 0.02
    state = est.init()
    for k in range(800):
        state = est.update(state, A[k], y[k], H)
    assert np.array_equal(state, est.run(A[:800], y[:800], H).final_state)


def test_factory_reads_the_model():
    q, qd, F, k, c = sp.symbols("q qdot F k c")
    model = GrayBoxModel(
        name="two", states=["q", "qdot"], inputs=["F"],
        parameters=[Parameter("k", nominal=2.0, lower=1.0, upper=4.0),
                    Parameter("c", nominal=0.5, lower=0.0, upper=1.0)],
        equations={"q": qd, "qdot": -k * q - c * qd + F})
    est = recommended_estimator(model, sample_period=0.01)
    assert est.outputs == 1 and math.isinf(est.memory)
    np.testing.assert_array_equal(est.theta(est.init()), [2.0, 0.5])
    assert recommended_estimator(model, sample_period=0.01, memory=3.0).memory == 3.0
    assert est.hyperparameters()["memory"] is None


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"memory": -1.0}, "memory must be > 0"),
        ({"memory": 0.0}, "memory must be > 0"),
        ({"memory": float("nan")}, "memory must be > 0"),
        ({"memory": 1e-4}, "shorter than the sample period"),
        ({"memory": True}, "memory must be a time"),
        ({"memory": "long"}, "memory must be a time"),
        ({"sample_period": 0.0}, "sample_period must be finite and > 0"),
        ({"sample_period": float("inf")}, "sample_period must be finite and > 0"),
        ({"outputs": 0}, "outputs must be an integer >= 1"),
        ({"outputs": 1.5}, "outputs must be an integer >= 1"),
        ({"theta0": [3.0, 0.0]}, r"theta0\[0\] = 3.0 is outside the box"),
        ({"detect_changes": 1}, "detect_changes must be True or False"),
    ],
)
def test_bad_settings_are_refused_clearly(kwargs, message):
    settings = {"lower": [0.0, -1.0], "upper": [2.0, 1.0], "theta0": [1.0, 0.0],
                "sample_period": 1e-3, **kwargs}
    with pytest.raises(SettingError, match=message):
        BoxLeastSquares(**settings)


def test_data_with_another_number_of_outputs_is_refused():
    """Its own message (not the non-finite one) from update, run and Stream, and the
    state is kept."""
    est = BoxLeastSquares(lower=[0.0], upper=[1.0], theta0=[0.5], sample_period=H)
    state = est.init()
    message = r"has 2 output\(s\).*built for outputs = 1"
    with pytest.raises(DataError, match=message + ".*state was left unchanged"):
        est.update(state, np.ones((2, 1)), np.ones(2), H)
    np.testing.assert_array_equal(state, est.init())
    with pytest.raises(DataError, match=message + ".*stopped at sample 0"):
        est.run(np.ones((5, 2, 1)), np.ones((5, 2)), H)
    stream = est.stream()
    with pytest.raises(DataError, match=message + ".*stream's state was left unchanged"):
        stream.update(np.ones((2, 1)), [1.0, 1.0], H)
    np.testing.assert_array_equal(stream.state, est.init())
    two = est.replace(outputs=2)
    with pytest.raises(DataError, match=r"has 1 output\(s\).*built for outputs = 2"):
        two.update(two.init(), np.ones(1), 1.0, H)
    with pytest.raises(DataError, match=r"has 1 output\(s\).*built for outputs = 2"):
        two.stream().update(np.ones(1), 1.0, H)
    # A non-finite sample keeps the non-finite message.
    with pytest.raises(DataError, match="not finite"):
        est.update(state, np.array([np.nan]), 1.0, H)


def test_settings_are_declared_once_and_round_trip():
    """Dataclass settings: hyperparameters() and repr derived from them, replace()
    validates again, memory None is stored as inf (what the kernel reads) and reported
    as None, and the estimator is frozen."""
    est = BoxLeastSquares(lower=[0.0, -1.0], upper=[2.0, 1.0], theta0=[1.0, 0.0],
                          sample_period=1e-3)
    hp = est.hyperparameters()
    assert hp["method"] == "recommended" and hp["memory"] is None and math.isinf(est.memory)
    assert hp["sample_period"] == 1e-3 and hp["outputs"] == 1 and hp["detect_changes"]
    assert hp["derived"]["proximal_eps"] == 1e-9
    assert est.label == "recommended" and "memory=None" in repr(est)
    again = est.replace(memory=2.0)
    assert again.hyperparameters()["memory"] == 2.0 and est.memory == math.inf
    assert np.array_equal(est.replace()._hp, est._hp)
    with pytest.raises(SettingError, match="shorter than the sample period"):
        est.replace(memory=1e-4)
    with pytest.raises(SettingError, match="has no setting"):
        est.replace(beta=1.0)
    with pytest.raises(AttributeError):
        est.memory = 3.0
    proj = ProjectedRLS(forgetting_factor=0.99, initial_covariance=10.0,
                        covariance_bound=None, lower=[0.0], upper=[1.0], theta0=[0.0])
    assert proj.hyperparameters()["covariance_bound"] is None
    assert proj.hyperparameters()["windup"].startswith("trace bound")
    np.testing.assert_array_equal(proj.covariance(proj.init()), [[10.0]])


def test_the_registry_builds_what_the_factory_builds():
    """``recommended`` in the registry (compare, sweeps, estimate) on a model's own box and
    nominal values is recommended_estimator(model, ...), sample period and outputs taken
    from the problem."""
    from hopfield_id.estimators.registry import ESTIMATORS, Problem
    from hopfield_id.model.builtin import get_model

    model = get_model("manipulator")
    problem = Problem(model=model, lower=model.box.lower, upper=model.box.upper,
                      theta0=model.theta_nominal, sample_period=2e-3)
    entry = ESTIMATORS["recommended"]
    assert entry.user_settings == ("memory", "detect_changes")
    for built, memory in ((entry.build(problem), None), (entry.build(problem, 3.0), 3.0),
                          (entry.build_from(problem, {}), None),
                          (entry.build_from(problem, {"memory": 3.0}), 3.0)):
        ref = recommended_estimator(model, sample_period=2e-3, memory=memory)
        assert built.hyperparameters() == ref.hyperparameters()
        assert np.array_equal(built._hp, ref._hp)
    assert entry.build(problem).outputs == len(model.regressed)
    assert ESTIMATORS["projected_rls"].bounded and entry.bounded


def test_projected_rls_equals_rls_while_the_box_is_inactive():
    rng = np.random.default_rng(4)
    N = 3000
    A = rng.normal(size=(N, 2, 3))
    y = A @ np.array([0.5, -1.0, 2.0]) + 0.1 * rng.normal(size=(N, 2))
    kw = {"forgetting_factor": 0.995, "initial_covariance": 10.0, "covariance_bound": 1e4,
          "theta0": np.zeros(3)}
    proj = ProjectedRLS(lower=-100.0 * np.ones(3), upper=100.0 * np.ones(3), **kw).run(A, y, H)
    plain = RecursiveLeastSquares(**kw).run(A, y, H)
    assert np.array_equal(proj.theta, plain.theta)
    assert np.array_equal(proj.final_state, plain.final_state)


def test_projected_rls_holds_a_pinned_parameter_and_leaves_the_bound_after_a_change():
    """Truth outside the box for a while: the estimate sits on the bound, and P keeps the
    gain in that direction, so after the truth returns inside it re-converges."""
    N, change = 6000, 3000
    t = np.arange(N) * H
    A = np.stack([np.sin(2 * np.pi * 0.9 * t), np.cos(2 * np.pi * 0.4 * t)], -1)
    truth = np.where((np.arange(N) < change)[:, None], [3.0, 0.5], [0.2, 0.5])
    y = (A * truth).sum(axis=1)
    est = ProjectedRLS(forgetting_factor=0.999, initial_covariance=10.0, covariance_bound=1e4,
                       lower=[-1.0, -1.0], upper=[1.0, 1.0], theta0=[0.0, 0.0])
    run = est.run(A, y, H)
    assert np.all(np.abs(run.theta) <= 1.0)
    assert np.allclose(run.theta[change - 1], [1.0, 0.5], atol=0.05)
    assert np.abs(run.theta[-1] - truth[-1]).max() < 0.02


def test_projected_rls_bad_settings():
    with pytest.raises(SettingError, match=r"forgetting_factor must be in \(0, 1\]"):
        ProjectedRLS(forgetting_factor=1.5, initial_covariance=1.0, covariance_bound=None,
                     lower=[0.0], upper=[1.0], theta0=[0.5])
    with pytest.raises(SettingError, match=r"theta0\[0\] = 2.0 is outside the box"):
        ProjectedRLS(forgetting_factor=0.99, initial_covariance=1.0, covariance_bound=None,
                     lower=[0.0], upper=[1.0], theta0=[2.0])


def test_emps_targets():
    """EMPS (real data): M and Fv within 2 %, Fc within 5 %, offset within 0.5 N of the
    published IDIM-LS values; validation error on DATA_EMPS_PULSES within 0.5 points."""
    from hopfield_id.data.emps import EMPS_PARAMETERS, EMPS_PUBLISHED, load_emps
    from hopfield_id.studies.emps import BOX_LOWER, BOX_UPPER, EDGES
    from hopfield_id.studies.emps_idim import emps_regression, emps_validation_error

    rec = load_emps("DATA_EMPS")
    A, y = emps_regression(rec, decimate=1, edges=EDGES)
    est = BoxLeastSquares(lower=BOX_LOWER, upper=BOX_UPPER, theta0=(BOX_LOWER + BOX_UPPER) / 2,
                          sample_period=rec.sample_period)
    run = est.run(A, y, rec.sample_period)
    final = est.theta(run.final_state)
    ref = np.array([EMPS_PUBLISHED[p] for p in EMPS_PARAMETERS])
    rel = np.abs(final - ref) / np.abs(ref)
    assert rel[0] < 0.02 and rel[1] < 0.02 and rel[2] < 0.05
    assert abs(final[3] - ref[3]) < 0.5
    pulses = load_emps("DATA_EMPS_PULSES")
    gap = emps_validation_error(pulses, final) - emps_validation_error(pulses, ref)
    assert gap < 0.005
    assert est.restarts(run.final_state) == 0


# -- NumPy references of the two compiled steps (matrix form, from the kernels' docstrings) --
# ``tests/test_engine_reference.py`` requires a reference for every engine kind; its
# harness builds states without knowing the number of outputs, which the recommended
# estimator's state depends on, so the references and their step-by-step comparison live
# here (ENGINE_REFERENCES, setups taking m).


def ref_projected_rls(hp, z, A, y, h):
    n = A.shape[1]
    lam, bound = hp[0], hp[1]
    lo, hi, P0 = hp[2:2 + n], hp[2 + n:2 + 2 * n], hp[2 + 2 * n:].reshape(n, n)
    theta, P = z[:n].copy(), z[n:].reshape(n, n) / lam
    for a, yi in zip(A, y, strict=True):
        e = yi - a @ theta
        push = (P @ a) * e
        pinned = ((theta >= hi) & (push > 0)) | ((theta <= lo) & (push < 0))
        af = np.where(pinned, 0.0, a)
        g = P @ af
        s = 1.0 + af @ g
        theta = np.clip(theta + g * e / s, lo, hi)
        P = P - np.outer(g, g) / s
    if np.any(~(np.diag(P) > 0)):
        P = P0.copy()
    elif np.trace(P) > bound:
        P = P * (bound / np.trace(P))
    return np.concatenate([theta, P.ravel()])


def _box_qp_exact(H, g):
    """The minimiser of 1/2 s'Hs - g's over [-1, 1]^n by SciPy's bounded-variable least
    squares (an exact active-set method) on the Cholesky form of the problem."""
    Lc = np.linalg.cholesky(H)
    return lsq_linear(Lc.T, np.linalg.solve(Lc, g), bounds=(-1.0, 1.0), method="bvls",
                      tol=1e-15).x


def ref_recommended(hp, z, A, y, h):
    from hopfield_id.estimators import _kernels_recommended as K

    m, n = A.shape
    head = K.HP_HEAD
    c, d = hp[head:head + n], hp[head + n:head + 2 * n]
    lam = np.exp(-h * hp[K.HP_INV_MEMORY])
    z = z.copy()
    s_prev = z[:n].copy()
    sc = {k: n + getattr(K, k) for k in ("Z_W", "Z_U", "Z_NW", "Z_E", "Z_TIME", "Z_RESTARTS",
                                         "Z_R1_NUM", "Z_R1_DEN", "Z_E2")}
    o_R, o_r, o_L, o_F, o_S, o_SIG, o_PREV = K._offsets(n, m)
    # scales
    z[sc["Z_TIME"]] += h
    power = y**2 + np.sum((A * d) ** 2, axis=1)
    prev = z[o_SIG:o_SIG + m].copy()
    power = np.where(prev > 0, np.minimum(power, hp[K.HP_SCALE_CAP] * prev), power)
    z[o_S:o_S + m] += h * power
    sig2 = np.maximum(prev, z[o_S:o_S + m] / z[sc["Z_TIME"]])
    z[o_SIG:o_SIG + m] = sig2
    inv = np.where(sig2 > 0, 1.0 / np.sqrt(np.where(sig2 > 0, sig2, 1.0)), 0.0)
    At = A * d * inv[:, None]
    yt = (y - A @ c) * inv
    # residual and its predicted covariance from the stored factor of H_FF
    nu = yt - At @ s_prev
    F = z[o_F:o_F + n] == 1.0
    k = int(F.sum())
    L = z[o_L:o_L + n * n].reshape(n, n)[:k, :k]
    X = np.linalg.solve(L, At[:, F].T).T if k else np.zeros((m, 0))
    with np.errstate(over="ignore", invalid="ignore"):
        lev = h * np.sum(X**2) / m
    informative = lev < 1e12  # beyond: no evidence on the noise (see the kernel)
    u = 0.0
    if informative:
        C = np.eye(m) + h * X @ X.T
        u = nu @ np.linalg.solve(C, nu) / m
    NW = z[sc["Z_NW"]]
    armed = m * NW >= hp[K.HP_ARM]
    sigma2 = max(z[sc["Z_U"]] / NW, hp[K.HP_FLOOR]) if armed else np.inf
    num = den = 0.0
    if informative and armed:
        clip = np.sqrt(hp[K.HP_CLIP_NOISE])
        e0 = np.clip(nu / np.sqrt(sigma2), -clip, clip)
        num, den = e0 @ z[o_PREV:o_PREV + m], e0 @ e0
        z[o_PREV:o_PREV + m] = e0
    z[sc["Z_R1_NUM"]] = lam * z[sc["Z_R1_NUM"]] + num
    z[sc["Z_R1_DEN"]] = lam * z[sc["Z_R1_DEN"]] + den
    r1 = z[sc["Z_R1_NUM"]] / (z[sc["Z_R1_DEN"]] + hp[K.HP_ARM])
    r1 = min(max(r1, 0.0), 1.0 - 1e-4)
    window = hp[K.HP_WINDOW] * (1 + r1) / (1 - r1)
    if informative and armed:
        uc = min(u, hp[K.HP_CLIP_DETECT] * sigma2)
        a1, a2 = 1 / window, 1 / (hp[K.HP_LONG] * window)
        z[sc["Z_E"]] = (1 - a1) * z[sc["Z_E"]] + a1 * uc
        z[sc["Z_E2"]] = (1 - a2) * z[sc["Z_E2"]] + a2 * uc
        filled = m * z[sc["Z_W"]] / h
        alarm = (filled >= window and z[sc["Z_E"]] > hp[K.HP_KAPPA] * sigma2) or (
            filled >= hp[K.HP_LONG] * window and z[sc["Z_E2"]] > hp[K.HP_KAPPA_LONG] * sigma2)
        if hp[K.HP_DETECT] and alarm:
            z[o_R:o_L] = 0.0
            z[sc["Z_W"]] = 0.0
            z[sc["Z_RESTARTS"]] += 1
            z[sc["Z_E"]] = z[sc["Z_E2"]] = sigma2
        u = min(u, hp[K.HP_CLIP_NOISE] * sigma2)
    elif informative:
        z[sc["Z_E"]] = z[sc["Z_E2"]] = u
    wt = 1.0 / (1.0 + lev) / (1.0 + lev) if informative else 0.0
    z[sc["Z_U"]] = lam * z[sc["Z_U"]] + wt * u
    z[sc["Z_NW"]] = lam * NW + wt
    # per-output information, then the combination with the current scales
    Ri = z[o_R:o_r].reshape(m, n, n) * lam
    ri = z[o_r:o_L].reshape(m, n) * lam
    AD = A * d
    Ri += h * np.einsum("mi,mj->mij", AD, AD)
    ri += h * AD * (y - A @ c)[:, None]
    z[o_R:o_r], z[o_r:o_L] = Ri.ravel(), ri.ravel()
    w = np.where(sig2 > 0, 1.0 / np.where(sig2 > 0, sig2, 1.0), 0.0)
    R, r = np.einsum("m,mij->ij", w, Ri), w @ ri
    z[sc["Z_W"]] = W = lam * z[sc["Z_W"]] + h
    rho = hp[K.HP_EPS] * m * W
    if armed:
        rho = max(rho, h * sigma2 / hp[K.HP_DELTA] ** 2)
    Hm = R + rho * np.eye(n)
    gv = r + rho * np.clip(s_prev, -1, 1)
    s = _box_qp_exact(Hm, gv)
    free = np.abs(s) < 1.0 - 1e-12  # BVLS may stop an ulp inside an active bound
    # A coordinate on its bound with a vanishing multiplier may be called free or bound
    # by either solver; the comparison then leaves out the free mask and the factor.
    grad = Hm @ s - gv
    ref_recommended.ambiguous = bool(np.any(
        (np.abs(np.abs(s) - 1.0) < 1e-9) & (np.abs(grad) < 1e-9 * np.abs(Hm).max())))
    z[:n] = s
    z[o_F:o_F + n] = free.astype(float)
    Lnew = np.zeros((n, n))
    kf = int(free.sum())
    if kf:
        Lnew[:kf, :kf] = np.linalg.cholesky(Hm[np.ix_(free, free)])
    z[o_L:o_L + n * n] = Lnew.ravel()
    return z


def setup_projected_rls(rng, n, m):
    lo = rng.uniform(-2.0, -0.5, size=n)
    hi = rng.uniform(0.5, 2.0, size=n)
    B = rng.normal(size=(n, n))
    P0 = 10.0 * (B @ B.T / n + np.eye(n))
    est = ProjectedRLS(forgetting_factor=0.98, initial_covariance=P0, covariance_bound=1e6,
                       lower=lo, upper=hi, theta0=rng.uniform(lo, hi))
    return est


def setup_recommended(rng, n, m):
    lo = rng.uniform(-3.0, 0.0, size=n)
    hi = lo + rng.uniform(0.5, 4.0, size=n)
    return BoxLeastSquares(lower=lo, upper=hi, theta0=rng.uniform(lo, hi), sample_period=1e-3,
                           memory=float(rng.choice([0.05, 1.0, np.inf])), outputs=m)


ENGINE_REFERENCES = {"RECOMMENDED": (ref_recommended, setup_recommended),
                     "PROJECTED_RLS": (ref_projected_rls, setup_projected_rls)}


@pytest.mark.parametrize("name", sorted(ENGINE_REFERENCES))
@pytest.mark.parametrize("m", [1, 2, 3])
def test_step_matches_numpy_reference(name, m):
    """Step after step on random samples (outliers included, so that the bounds, the
    clipping and the change test all act), against the matrix-form reference."""
    from hopfield_id.estimators import _engine
    from hopfield_id.estimators import _kernels_recommended as K

    ref, setup = ENGINE_REFERENCES[name]
    rng = np.random.default_rng(100 * m + len(name))
    for _trial in range(4):
        n = int(rng.integers(1, 6))
        est = setup(rng, n, m)
        z = est.init()
        hp = est._hp.copy()
        if name == "RECOMMENDED":
            # A proximal floor of 1e-3 instead of 1e-9 keeps cond(R + rho I) <= 1e3 after
            # the rank-deficient first samples and restarts, so that two exact solvers agree
            # to 1e-9 (with 1e-9 they differ by rounding times 1e9); the slot counting the
            # active-set iterations is the kernel's own and is not compared.
            hp[K.HP_EPS] = 1e-3
        for step in range(120):
            A = rng.normal(size=(m, n)) * rng.uniform(0.2, 5.0)
            y = A @ rng.uniform(-1.0, 1.0, size=n) + 0.05 * rng.normal(size=m)
            if step % 37 == 36:
                y = y + 50.0  # a jump the change test must see
            h = float(10 ** rng.uniform(-4, -2))
            expected = ref(hp, z, A, y, h)
            got = z.copy()
            assert _engine.step(est.kind, hp, got, A, y, h) == 0
            if name == "RECOMMENDED":
                expected[n + K.Z_QP_ITERATIONS] = got[n + K.Z_QP_ITERATIONS]
                if ref_recommended.ambiguous:
                    _, _, o_L, _o_F, o_S, _, _ = K._offsets(n, m)
                    expected[o_L:o_S] = got[o_L:o_S]
            scale = max(1.0, float(np.max(np.abs(expected))))
            np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * scale,
                                       err_msg=f"{name} m={m} n={n} step {step}")
            z = got


@pytest.mark.parametrize("name", sorted(ENGINE_REFERENCES))
def test_nonfinite_sample_is_refused_and_state_kept(name):
    from hopfield_id.estimators import _engine

    est = ENGINE_REFERENCES[name][1](np.random.default_rng(7), 3, 1)
    z = est.init()
    A = np.array([[1.0, np.nan, 2.0]])
    got = z.copy()
    assert _engine.step(est.kind, est._hp, got, A, np.array([1.0]), 1e-3) != 0
    np.testing.assert_array_equal(got, z)


@pytest.mark.parametrize("name", sorted(ENGINE_REFERENCES))
def test_run_batch_equals_run_bit_for_bit(name):
    from hopfield_id.estimators import _engine

    rng = np.random.default_rng(11)
    B, N, m, n = 4, 200, 2, 3
    ests = [ENGINE_REFERENCES[name][1](rng, n, m) for _ in range(B)]
    hp = np.stack([e._hp for e in ests])
    z = np.stack([e.init() for e in ests])
    As = rng.normal(size=(B, N, m, n))
    ys = rng.normal(size=(B, N, m))
    dts = np.full(N, 1e-3)
    thetas, errors, failed = np.empty((B, N, n)), np.empty((B, N, m)), np.empty(B, np.int64)
    zb = z.copy()
    _engine.run_batch(ests[0].kind, hp, zb, As, ys, dts, thetas, errors, failed)
    for b in range(B):
        zs, th, er = z[b].copy(), np.empty((N, n)), np.empty((N, m))
        assert _engine.run(ests[0].kind, hp[b], zs, As[b], ys[b], dts, th, er) == failed[b]
        np.testing.assert_array_equal(th, thetas[b])
        np.testing.assert_array_equal(zs, zb[b])


def test_a_sample_held_for_a_subnormal_time_adds_no_information_and_no_error():
    # A hold time of 5e-324 s left H and g subnormal, the Cholesky pivot floor underflowed
    # to 0 and the kernel raised ZeroDivisionError (0/0); now such samples count for ~0.
    lower, upper, A, y, _ = _two_output_record(N=3000, change=3000, noise=0.01)
    est = BoxLeastSquares(lower=lower, upper=upper, theta0=0.5 * (lower + upper),
                          sample_period=H, outputs=2)
    without = est.theta(est.run(A[3:], y[3:], H).final_state)
    dts = np.full(len(y), H)
    dts[:3] = 5e-324
    leading = est.theta(est.run(A, y, dts).final_state)
    np.testing.assert_allclose((leading - without) / (upper - lower), 0.0, atol=1e-10)
    # Every sample held for 5e-324 s: finite, in the box (the information is rounded to
    # the subnormal grid, so no accuracy is promised).
    tiny = est.theta(est.run(A, y, 5e-324).final_state)
    assert np.all(np.isfinite(tiny)) and np.all((lower <= tiny) & (tiny <= upper))
    # Streaming with time stamps 0, 5e-324, 1e-323.
    stream = est.stream()
    stamps = [0.0, 5e-324, 1e-323]
    for k in range(1, len(stamps)):
        stream.update(A[k], y[k], stamps[k] - stamps[k - 1])
    assert np.all(np.isfinite(stream.state))
