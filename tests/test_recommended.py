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
from hopfield_id.estimators._kernels_recommended import box_qp_factored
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


@pytest.mark.parametrize("cond", [1.0, 1e2, 1e4])
def test_box_solver_matches_an_independent_qp_solver(cond):
    """The active-set solver on the stored factor, warm-started from arbitrary working
    sets, against SciPy's bounded-variable least squares, to 1e-9 of the box."""
    rng = np.random.default_rng(int(np.log10(cond)) + 3)
    for _ in range(40):
        n = int(rng.integers(1, 9))
        Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
        H = Q @ np.diag(np.logspace(0, -np.log10(cond), n)) @ Q.T
        g = rng.normal(size=n) * rng.uniform(0.1, 3.0)
        Lc = np.linalg.cholesky(H)
        dg = np.diag(Lc)
        U, d = np.ascontiguousarray((Lc / dg).T), dg**2
        su = np.linalg.solve(H, g)
        ws = rng.choice([-1.0, 0.0, 1.0], size=n)
        s = np.where(ws != 0.0, ws, rng.uniform(-1.0, 1.0, size=n))
        box_qp_factored(U, d, su, s, ws, 4 * n + 10)
        ref = _box_qp_exact(H, g)
        np.testing.assert_allclose(s, ref, rtol=0, atol=1e-9)
        assert np.all(np.abs(s) <= 1.0)
        # The working set holds exactly the coordinates at a bound with a multiplier
        # pushing outwards.
        grad = H @ s - g
        held = ws != 0.0
        assert np.all(np.abs(s[held]) == 1.0)
        assert np.all(grad[held] * ws[held] <= 1e-12 * np.abs(H).max())


def test_held_sample_error_never_increases():
    """Frozen data: the same sample held; its squared prediction error is non-increasing
    and goes to zero as the prior's share, rho/(rho + N h |a|^2) of the first error (the
    prior's weight after 2000 samples, at its floor of 1e-9 of a sample, against 2000)."""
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
    assert errs[-1] < 1e-20 * errs[0]


def test_exact_data_give_the_truth_through_bursts_and_dead_stretches():
    """Exact data, constant truth in the box, ill-conditioned and erratic regressors,
    finite memory: the estimate is the truth once the prior has faded (its weight falls
    as exp(-N/n) to 1e-9 of a sample; the second column's excitation over the 50-sample
    memory is 1e-6 of a sample)."""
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
    dist = np.abs((run.theta - truth) / est.box.half_width).max(axis=1)
    assert dist[0] > 0.5
    assert dist[-500:].max() < 1e-8
    assert np.all(run.theta >= lower) and np.all(run.theta <= upper)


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
    assert hp["derived"]["prior_floor_samples"] == 1e-9
    with pytest.raises(SettingError, match="memory must be a time"):
        est.replace(memory="10")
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


def _factor_matrix(z, n, m):
    """H = U' diag(d) U of a state (the stored factor)."""
    from hopfield_id.estimators import _kernels_recommended as K

    offs = K._offsets(n, m)
    U = z[offs[11]:offs[11] + n * n].reshape(n, n)
    d = z[offs[12]:offs[12] + n]
    return U.T @ np.diag(d) @ U


def _stored_matrix(z, n, m):
    """H = lazy sum_i w_i R_i + rho I from the stored per-output information."""
    from hopfield_id.estimators import _kernels_recommended as K

    offs = K._offsets(n, m)
    o_w, o_R = offs[3], offs[8]
    Ri = np.triu(z[o_R:o_R + m * n * n].reshape(m, n, n))
    Ri = Ri + np.transpose(np.triu(Ri, 1), (0, 2, 1))
    H = np.einsum("m,mij->ij", z[o_w:o_w + m], Ri) * z[n + K.Z_LAZY]
    return H + z[n + K.Z_RHO] * np.eye(n)


def ref_recommended(hp, z, A, y, h):
    """The step of the recommended estimator in matrix form (from the kernel's
    docstring): the factor is replaced by the matrix it factors."""
    from hopfield_id.estimators import _kernels_recommended as K

    m, n = A.shape
    z = z.copy()
    (o_anchor, o_su, o_ws, o_w, o_S, o_run, o_y2, o_r, o_R, o_prev, o_jump, o_U, o_d,
     o_win, _) = K._offsets(n, m)
    head = K.HP_HEAD
    c, dd = hp[head:head + n], hp[head + n:head + 2 * n]
    period = hp[K.HP_PERIOD]
    sc = n
    lam = np.exp(-h * hp[K.HP_INV_MEMORY])
    Hcur = lam * _factor_matrix(z, n, m)
    z[sc + K.Z_LAZY] *= lam
    z[sc + K.Z_RHO] *= lam
    W = lam * z[sc + K.Z_W] + h
    z[sc + K.Z_W] = W
    if z[sc + K.Z_LAZY] < 1e-150:
        z[o_y2:o_R + m * n * n] *= z[sc + K.Z_LAZY]
        z[sc + K.Z_LAZY] = 1.0
    lazy = z[sc + K.Z_LAZY]
    # scales
    z[sc + K.Z_TIME] += h
    tt = z[sc + K.Z_TIME]
    AD = A * dd
    power = y**2 + np.sum(AD**2, axis=1)
    own = y**2
    prev = z[o_run:o_run + m].copy()
    prev_own = z[o_run + m:o_run + 2 * m].copy()
    power = np.where(prev > 0, np.minimum(power, hp[K.HP_SCALE_CAP] * prev), power)
    own = np.where(prev_own > 0, np.minimum(own, hp[K.HP_SCALE_CAP] * prev_own), own)
    z[o_S:o_S + m] += h * power
    z[o_S + m:o_S + 2 * m] += h * own
    run = np.maximum(prev, z[o_S:o_S + m] / tt)
    run_own = np.maximum(prev_own, z[o_S + m:o_S + 2 * m] / tt)
    z[o_run:o_run + m] = run
    z[o_run + m:o_run + 2 * m] = run_own
    # targets: relative weights 1/P_y (floored at NOISE_FLOOR P), sum_i w_i P_i = m'
    has = run > 0
    Py = np.maximum(run_own, hp[K.HP_FLOOR] * run)
    target = np.zeros(m)
    if has.any():
        target[has] = has.sum() / (np.sum(run[has] / Py[has]) * Py[has])
    w = z[o_w:o_w + m]
    first = has & (w == 0)
    off = has & (w > 0) & ((w > hp[K.HP_RENEW] * target) | (target > hp[K.HP_RENEW] * w))
    renew = bool(off.any())
    w[first] = target[first]
    if renew:
        w[has] = target[has]
    ey = y - A @ c
    sigma2 = z[sc + K.Z_SIGMA2]
    clip = hp[K.HP_CLIP] * np.sqrt(sigma2) if sigma2 > 0 else np.inf
    detect = hp[K.HP_DETECT] != 0
    scored = (not renew) and z[sc + K.Z_GUARD] <= 0
    su_prev = z[o_su:o_su + n].copy()
    jump = False
    NWF = n + K.W_FIELDS
    for i in range(m):
        Ri = z[o_R + i * n * n:o_R + (i + 1) * n * n].reshape(n, n)
        Ri += np.triu(np.outer(AD[i], AD[i])) * (h / lazy)
        z[o_r + i * n:o_r + (i + 1) * n] += AD[i] * ey[i] * (h / lazy)
        z[o_y2 + i] += ey[i] ** 2 * (h / lazy)
        at = np.sqrt(w[i]) * AD[i]
        pa = z[o_prev + i * n:o_prev + (i + 1) * n]
        mean = z[o_jump + i * n:o_jump + (i + 1) * n]
        delta = np.abs(at - pa)
        hit = (mean > 0) & (delta > hp[K.HP_JUMP] * mean) & (
            delta > 1e-12 * (np.abs(at) + np.abs(pa)))
        jump = jump or bool(hit.any())
        delta = np.where(hit, hp[K.HP_JUMP] * mean, delta)
        mean[:] = np.where(mean > 0, mean + (delta - mean) / 256.0, delta)
        pa[:] = at
        if renew:
            continue
        e = np.sqrt(w[i]) * ey[i] - at @ su_prev
        xv = np.sqrt(h) * at
        lev = xv @ np.linalg.solve(Hcur, xv)
        Hcur = Hcur + np.outer(xv, xv)
        if detect and scored:
            bound = clip * np.sqrt(1 + lev)
            ec = min(max(e, -bound), bound)
            for k in range(K.N_WINDOWS):
                wb = o_win + k * NWF
                z[wb:wb + n] += h * at * ec
                z[wb + n + K.W_E] += h * lev
    def rebuild():
        z[sc + K.Z_REBUILDS] += 1
        return _stored_matrix(z, n, m)

    def reset_windows():
        for k in range(K.N_WINDOWS):
            wb = o_win + k * NWF
            z[wb:wb + n] = 0.0
            for f in (K.W_E, K.W_ABOVE, K.W_NEXT, K.W_AGE, K.W_YABOVE, K.W_SEGMENT, K.W_YS2):
                z[wb + n + f] = 0.0

    def on_schedule(s):
        """The prior back within a factor 2 of its schedule; True if it moved."""
        rho = z[sc + K.Z_RHO]
        target = max(hp[K.HP_PRIOR_FLOOR],
                     hp[K.HP_PRIOR] * np.exp(-z[sc + K.Z_SAMPLES] / hp[K.HP_PRIOR_SAMPLES]))
        if rho < 0.5 * target:
            z[o_anchor:o_anchor + n] = (rho * z[o_anchor:o_anchor + n]
                                        + (target - rho) * s) / target
        elif rho <= 2.0 * target:
            return False
        z[sc + K.Z_RHO] = target
        return True

    def rhs():
        a = z[o_anchor:o_anchor + n]
        lz, rho = z[sc + K.Z_LAZY], z[sc + K.Z_RHO]
        g = rho * a + lz * w @ z[o_r:o_R].reshape(m, n)
        Y = rho * a @ a + lz * w @ z[o_y2:o_y2 + m]
        return g, Y

    if renew:
        Hcur = rebuild()
        reset_windows()
    if jump:
        z[sc + K.Z_GUARD] = hp[K.HP_GUARD]
    elif z[sc + K.Z_GUARD] > 0:
        z[sc + K.Z_GUARD] -= 1
    z[sc + K.Z_SAMPLES] += 1
    s = np.clip(z[:n], -1, 1)
    if on_schedule(s):
        Hcur = rebuild()
    g, Y = rhs()
    su = np.linalg.solve(Hcur, g)
    dof = m * W - n * period
    sigma2 = max((Y - g @ su) / dof, hp[K.HP_FLOOR]) if dof > 0 else 0.0
    z[sc + K.Z_SIGMA2] = sigma2
    def threshold(mu, m2):
        var = m2 - mu**2
        mu_e = max(mu, 1.0)
        dof_k = min(max(2 * mu_e * mu_e / var, 1.0), n) if var > 0 else n
        cw = 2 / (9 * dof_k)
        return mu_e * (1 - cw + hp[K.HP_ZALARM] * np.sqrt(cw)) ** 3

    if detect:
        alarm = False
        halve = False
        shrink = 1.0
        tmax = 0.0
        for k in range(K.N_WINDOWS):
            wb = o_win + k * NWF
            f = wb + n
            L = hp[K.HP_WINDOW0] * 4.0**k
            lw = 1 - 1 / L
            z[wb:wb + n] *= lw
            z[f + K.W_E] *= lw * lw
            z[f + K.W_AGE] += 1
            z[f + K.W_NEXT] -= 1
            if z[f + K.W_NEXT] > 0:
                continue
            z[f + K.W_NEXT] = max(1.0, np.floor(L / 8))
            prior_now = max(hp[K.HP_PRIOR_FLOOR], hp[K.HP_PRIOR] * np.exp(
                -z[sc + K.Z_SAMPLES] / hp[K.HP_PRIOR_SAMPLES]))
            if not (W >= hp[K.HP_ARM] * L * period and z[f + K.W_AGE] >= 2 * L
                    and z[f + K.W_E] > 0 and sigma2 > 0) or prior_now > hp[K.HP_PRIOR_FLOOR]:
                continue
            zw = z[wb:wb + n]
            s2_ref = z[f + K.W_S2]
            s2_test = min(sigma2, s2_ref) if s2_ref > 0 else sigma2
            z[f + K.W_S2] = sigma2 if s2_ref <= 0 else s2_ref + (sigma2 - s2_ref) / 8
            T = zw @ np.linalg.solve(Hcur, zw) / (s2_test * z[f + K.W_E])
            thr = threshold(z[f + K.W_MU], z[f + K.W_M2])
            thr_young = K.YOUNG_MARGIN * threshold(z[f + K.W_YMU], z[f + K.W_YM2])
            z[f + K.W_ABOVE] = z[f + K.W_ABOVE] + 1 if T > thr else 0.0
            tmax = max(tmax, T / thr)
            if z[f + K.W_COUNT] == 0:
                z[f + K.W_BORN] = tt
            learnt = z[f + K.W_COUNT] >= K.MIN_LEARNED and tt - z[f + K.W_BORN] >= 0.5 * tt
            if learnt and z[f + K.W_ABOVE] >= K.PERSISTENCE:
                alarm = True
            a = max(1 / (z[f + K.W_COUNT] + K.PRIOR_EVALUATIONS), hp[K.HP_LEARN])
            Tc = min(T, thr)
            z[f + K.W_MU] += a * (Tc - z[f + K.W_MU])
            z[f + K.W_M2] += a * (Tc * Tc - z[f + K.W_M2])
            z[f + K.W_COUNT] += 1
            ys2 = z[f + K.W_YS2]
            Ty = T * s2_test / ys2 if ys2 > 0 else T
            z[f + K.W_YABOVE] = z[f + K.W_YABOVE] + 1 if Ty > thr_young else 0.0
            if z[f + K.W_YCOUNT] >= K.MIN_LEARNED and z[f + K.W_YABOVE] >= K.PERSISTENCE:
                halve = True
                shrink = min(shrink, max(0.25, thr_young / Ty))
                z[f + K.W_YABOVE] = 0.0
            if z[f + K.W_SEGMENT] < K.SEGMENT_LEARNING:
                Tc = min(Ty, thr_young)
                a = max(1 / (z[f + K.W_YCOUNT] + K.PRIOR_EVALUATIONS), hp[K.HP_LEARN])
                z[f + K.W_YMU] += a * (Tc - z[f + K.W_YMU])
                z[f + K.W_YM2] += a * (Tc * Tc - z[f + K.W_YM2])
                z[f + K.W_YS2] = (s2_test if ys2 <= 0
                                  else ys2 + (s2_test - ys2) / (z[f + K.W_SEGMENT] + 1))
                z[f + K.W_YCOUNT] += 1
            z[f + K.W_SEGMENT] += 1
        z[sc + K.Z_T_MAX] = tmax
        if halve and not alarm:
            for key in (K.Z_LAZY, K.Z_RHO, K.Z_W):
                z[sc + key] *= shrink
            Hcur = shrink * Hcur
            z[sc + K.Z_HALVINGS] += 1
        if alarm:
            Wn = z[sc + K.Z_W]
            gamma = min(1.0, hp[K.HP_KEEP] * period / Wn) if Wn > 0 else 1.0
            if Wn >= 16 * hp[K.HP_ARM] * hp[K.HP_WINDOW0] * period or z[sc + K.Z_RESTARTS] == 0:
                z[sc + K.Z_RESTARTS] += 1
            z[sc + K.Z_LAZY] *= gamma
            z[sc + K.Z_RHO] *= gamma
            z[sc + K.Z_W] = Wn * gamma
            Hcur = gamma * Hcur
            reset_windows()
        if (alarm or halve) and on_schedule(s):
            Hcur = rebuild()
            g, Y = rhs()
            su = np.linalg.solve(Hcur, g)
    z[o_su:o_su + n] = su
    sol = su if np.all(np.abs(su) <= 1) else _box_qp_exact(Hcur, g)
    z[:n] = sol
    grad = Hcur @ sol - g
    at_bound = np.abs(np.abs(sol) - 1) < 1e-12
    # A coordinate on its bound with a vanishing multiplier may be held or free for
    # either solver; the comparison then leaves out the working set.
    ref_recommended.ambiguous = bool(np.any(at_bound & (np.abs(grad) < 1e-9 * np.abs(
        Hcur).max())))
    z[o_ws:o_ws + n] = np.where(at_bound, np.sign(sol), 0.0)
    Lc = np.linalg.cholesky(Hcur)
    dg = np.diag(Lc)
    z[o_U:o_U + n * n] = (Lc / dg).T.ravel()
    z[o_d:o_d + n] = dg**2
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
        # Long enough for the change test's windows to arm, learn and alarm.
        for step in range(600 if name == "RECOMMENDED" else 120):
            A = rng.normal(size=(m, n)) * rng.uniform(0.2, 5.0)
            y = A @ rng.uniform(-1.0, 1.0, size=n) + 0.05 * rng.normal(size=m)
            if step % 37 == 36:
                y = y + 50.0  # a jump the change test must see
            h = float(10 ** rng.uniform(-4, -2))
            expected = ref(hp, z, A, y, h)
            got = z.copy()
            assert _engine.step(est.kind, hp, got, A, y, h) == 0
            if name == "RECOMMENDED":
                # The factor is compared as the matrix it factors, the working set only
                # where it is unambiguous; the active-set iteration count is the
                # kernel's own.
                offs = K._offsets(n, m)
                Hg, He = _factor_matrix(got, n, m), _factor_matrix(expected, n, m)
                np.testing.assert_allclose(Hg, He, rtol=1e-9, atol=1e-9 * np.abs(He).max())
                expected[offs[11]:offs[13]] = got[offs[11]:offs[13]]
                # The test's leverage sums are formed against H^-1 right after the first
                # samples (prior only: cond(H) ~ 1e12), where two solvers agree to 1e-7.
                np.testing.assert_allclose(got[offs[13]:], expected[offs[13]:], rtol=1e-6,
                                           atol=1e-9)
                expected[offs[13]:] = got[offs[13]:]
                expected[n + K.Z_QP_ITERATIONS] = got[n + K.Z_QP_ITERATIONS]
                if ref_recommended.ambiguous:
                    expected[offs[2]:offs[3]] = got[offs[2]:offs[3]]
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
    # Samples held for 5e-324 s carry ~0 information. They may still set the output
    # scales in force (the first sample sets them, and they are renewed only when the
    # power has grown 4-fold), which reweights the two outputs: the estimates then differ
    # by the change of weighting, 1e-5 of the box on this noisy record, not by information.
    lower, upper, A, y, _ = _two_output_record(N=3000, change=3000, noise=0.01)
    est = BoxLeastSquares(lower=lower, upper=upper, theta0=0.5 * (lower + upper),
                          sample_period=H, outputs=2)
    without = est.theta(est.run(A[3:], y[3:], H).final_state)
    dts = np.full(len(y), H)
    dts[:3] = 5e-324
    leading = est.theta(est.run(A, y, dts).final_state)
    np.testing.assert_allclose((leading - without) / (upper - lower), 0.0, atol=1e-4)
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



def _weights_in_force(est, state):
    from hopfield_id.estimators import _kernels_recommended as K

    o_w = K._offsets(est.n, est.outputs)[3]
    return state[o_w:o_w + est.outputs].copy()


def test_output_weights_come_from_the_outputs_not_from_the_box():
    """Two outputs of about equal power at 1 % noise; the third parameter, seen by output 2
    only, has a box 10 or 1000 times wider than the others. The outputs' relative weights
    are their own powers' within the renewal factor 4 (measured 0.53 and 1.33), whatever
    that box; weighting by the box's reach, ||A_i D||^2, gave 0.12 and 1.2e-5."""
    rng = np.random.default_rng(5)
    N = 20000
    t = np.arange(N) * H
    A = np.zeros((N, 2, 3))
    A[:, 0, 0] = np.sin(2 * np.pi * 0.9 * t)
    A[:, 0, 1] = np.cos(2 * np.pi * 2.1 * t)
    A[:, 1, 0] = np.cos(2 * np.pi * 0.5 * t + 1.0)
    A[:, 1, 2] = np.sin(2 * np.pi * 1.7 * t)
    y = np.einsum("kmn,n->km", A, np.array([0.3, -0.2, 0.5]))
    y = y + 0.01 * np.std(y, axis=0) * rng.normal(size=y.shape)
    power = np.mean(y**2, axis=0)
    for width in (10.0, 1000.0):
        est = BoxLeastSquares(lower=np.array([-1.0, -1.0, -width]),
                              upper=np.array([1.0, 1.0, width]), theta0=np.zeros(3),
                              sample_period=H, outputs=2, detect_changes=False)
        w = _weights_in_force(est, est.run(A, y, H).final_state)
        ratio = (w[1] / w[0]) / (power[0] / power[1])
        assert 0.25 <= ratio <= 4.0, (width, ratio)


def test_one_output_is_weighted_by_its_scale():
    """With one output the weight is 1/P, P the running power of y^2 + ||A D||^2 (the
    normalisation of the prior and the noise floor), within the renewal factor 4."""
    rng = np.random.default_rng(6)
    N = 5000
    t = np.arange(N) * H
    A = np.stack([np.sin(2 * np.pi * 1.3 * t), np.cos(2 * np.pi * 0.4 * t)], -1)[:, None, :]
    y = A[:, :, 0] * 0.7 - A[:, :, 1] * 0.1 + 0.01 * rng.normal(size=(N, 1))
    lower, upper = np.array([-1.0, -5.0]), np.array([1.0, 5.0])
    est = BoxLeastSquares(lower=lower, upper=upper, theta0=np.zeros(2), sample_period=H)
    w = _weights_in_force(est, est.run(A, y, H).final_state)[0]
    p = y[:, 0] ** 2 + np.sum((A[:, 0] * 0.5 * (upper - lower)) ** 2, axis=1)
    running = np.max(np.cumsum(p) / np.arange(1, N + 1))
    assert 1.0 <= running * w <= 4.0
