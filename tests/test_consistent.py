"""The physically consistent estimator: its objective's minimiser against a reference
conic solver, feasibility at every sample, and one step shared by update and run."""

from __future__ import annotations

import numpy as np
import pytest

from hopfield_id.errors import SettingError
from hopfield_id.estimators import _kernels_consistent as kc
from hopfield_id.estimators.consistent import PhysicallyConsistentLS, pseudo_inertia

pin = pytest.importorskip("pinocchio")


def _body(rng: np.random.Generator) -> np.ndarray:
    """A realisable body: six point masses plus a small sphere-like inertia."""
    pts = rng.normal(size=(6, 3)) * rng.uniform(0.05, 0.3)
    ms = rng.uniform(0.1, 2.0, 6)
    inertia = sum(mi * ((p @ p) * np.eye(3) - np.outer(p, p)) for mi, p in zip(ms, pts,
                                                                               strict=True))
    com = (ms[:, None] * pts).sum(0) / ms.sum()
    about_com = inertia - ms.sum() * ((com @ com) * np.eye(3) - np.outer(com, com))
    return pin.Inertia(ms.sum(), com, about_com + 1e-3 * np.eye(3)).toDynamicParameters()


def _problem(seed: int, n_samples: int = 200, m: int = 1):
    """Two bodies and three bounded coordinates; the truth has a negative mass and a
    negative viscous friction, so the constraints decide the answer."""
    rng = np.random.default_rng(seed)
    prior = np.concatenate([_body(rng), _body(rng), [1.0, 1.0, 0.0]])
    n = prior.size
    lower = np.full(n, -np.inf)
    upper = np.full(n, np.inf)
    lower[20:], upper[20:] = [0.0, 0.0, -5.0], [10.0, 10.0, 5.0]
    truth = prior.copy()
    truth[0], truth[20] = -0.3, -0.5
    A = rng.normal(size=(n_samples, m, n))
    y = A @ truth + 0.01 * rng.normal(size=(n_samples, m))
    est = PhysicallyConsistentLS(bodies=np.arange(20).reshape(2, 10), prior=prior,
                                 prior_weight=0.5, lower=lower, upper=upper, solve_every=1)
    return est, A, y


def test_pseudo_inertia_basis_is_pinocchios() -> None:
    E = kc.pseudo_inertia_basis()
    rng = np.random.default_rng(0)
    for _ in range(5):
        pi = _body(rng)
        np.testing.assert_allclose(np.einsum("k,kij->ij", pi, E),
                                   pin.PseudoInertia.FromDynamicParameters(pi).toMatrix(),
                                   atol=1e-14)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_estimate_is_the_minimiser_of_its_objective(seed: int) -> None:
    cp = pytest.importorskip("cvxpy")
    est, A, y = _problem(seed)
    run = est.run(A, y, 0.01)
    theta = est.theta(run.final_state)
    H, g = est.information(run.final_state)
    x = cp.Variable(est.n)
    E = kc.pseudo_inertia_basis()
    prior = np.asarray(est.prior)
    objective = 0.5 * cp.quad_form(x, cp.psd_wrap(H)) - g @ x
    for idx in np.arange(20).reshape(2, 10):
        J = sum(x[idx[k]] * E[k] for k in range(10))
        J0inv = np.linalg.inv(np.einsum("k,kij->ij", prior[idx], E))
        objective += 0.5 * (-cp.log_det(J) + cp.trace(J0inv @ J))
    lo, hi = np.asarray(est.lower), np.asarray(est.upper)
    for j in range(20, 23):
        d0 = -1 / (prior[j] - lo[j]) + 1 / (hi[j] - prior[j])
        objective += 0.5 * (-cp.log(x[j] - lo[j]) - cp.log(hi[j] - x[j]) - d0 * x[j])
    cp.Problem(cp.Minimize(objective)).solve(solver="SCS", eps=1e-11, max_iters=200000)
    assert np.max(np.abs(theta - x.value)) <= 1e-6 * np.max(np.abs(theta))
    # the constraints were active: the unconstrained truth is not realisable
    assert est.pseudo_inertia_eigenvalues(theta).min() > 0
    assert 0 < theta[20] < 0.1


def test_every_estimate_along_a_run_is_feasible() -> None:
    est, A, y = _problem(4, n_samples=400, m=2)
    est = PhysicallyConsistentLS(bodies=est.bodies, prior=est.prior, prior_weight=1e-3,
                                 lower=est.lower, upper=est.upper, solve_every=3)
    run = est.run(A[:399], y[:399], 0.01)  # the last sample ends a solve
    eig = np.array([est.pseudo_inertia_eigenvalues(th).min() for th in run.theta])
    assert eig.min() > 0
    assert np.all((run.theta[:, 20:22] > 0) & (run.theta[:, 20:22] < 10))
    report = est.solver_report(run.final_state)
    assert report["solves"] == 399 // 3
    # A solve that runs out of iterations keeps a feasible iterate and goes on at the next
    # solve (warm start); at the end the estimate is converged.
    assert report["unconverged_solves"] <= 0.02 * report["solves"]
    converged = est.solve(run.final_state.copy())
    np.testing.assert_allclose(est.theta(converged), est.theta(run.final_state), rtol=1e-9,
                               atol=1e-12)


def test_update_and_run_share_one_step() -> None:
    est, A, y = _problem(5, n_samples=60)
    run = est.run(A, y, 0.01)
    z = est.init()
    for k in range(A.shape[0]):
        err = est.update(z, A[k], y[k], 0.01)
        np.testing.assert_array_equal(err, run.prediction_error[k])
    np.testing.assert_array_equal(z, run.final_state)


def test_forgetting_weights_the_information() -> None:
    est, A, y = _problem(6, n_samples=30)
    forgetting = PhysicallyConsistentLS(bodies=est.bodies, prior=est.prior, prior_weight=0.5,
                                        lower=est.lower, upper=est.upper, memory=0.1)
    H, _ = forgetting.information(forgetting.run(A, y, 0.01).final_state)
    q = np.exp(-0.01 / 0.1)
    expected = sum(q ** (29 - k) * A[k].T @ A[k] for k in range(30))
    np.testing.assert_allclose(H, expected, rtol=1e-12)


def test_bad_settings_are_refused_by_name() -> None:
    est, _, _ = _problem(7)
    bad = np.array(est.prior)
    bad[0] = -1.0
    with pytest.raises(SettingError, match="body 0's pseudo-inertia is not positive"):
        PhysicallyConsistentLS(bodies=est.bodies, prior=bad, prior_weight=1.0)
    with pytest.raises(SettingError, match="prior_weight"):
        PhysicallyConsistentLS(bodies=est.bodies, prior=est.prior, prior_weight=0.0)
    lower = np.array(est.lower)
    lower[0] = 0.0
    with pytest.raises(SettingError, match="±inf on body coordinates"):
        PhysicallyConsistentLS(bodies=est.bodies, prior=est.prior, prior_weight=1.0,
                               lower=lower)
    with pytest.raises(SettingError, match="solve_every"):
        PhysicallyConsistentLS(bodies=est.bodies, prior=est.prior, prior_weight=1.0,
                               solve_every=0)


def _two_phases(seed: int, weight: float, solve_every: int = 1):
    """Two bodies, friction-like bounded coordinates; the second body changes between
    the phases to another realisable body (a grasped payload)."""
    rng = np.random.default_rng(seed)
    est, _, _ = _problem(seed)
    est = PhysicallyConsistentLS(bodies=est.bodies, prior=est.prior, prior_weight=weight,
                                 lower=est.lower, upper=est.upper, solve_every=solve_every)
    before = np.asarray(est.prior) * np.r_[np.full(20, 1.1), 1.0, 1.0, 1.0]
    after = before.copy()
    after[10:20] += _body(rng)
    A1, A2 = rng.normal(size=(150, 2, est.n)), rng.normal(size=(60, 2, est.n))
    return est, (A1, A1 @ before), (A2, A2 @ after), after


def test_a_release_keeps_only_what_the_data_said_about_the_other_coordinates() -> None:
    est, (A1, y1), _, _ = _two_phases(8, 1e-3)
    z = est.run(A1, y1, 0.01).final_state
    est.release(z, np.arange(10, 20))
    H, g = est.information(z)
    # Independently: the old rows with the changed body's columns projected out.
    rows, ys = A1.reshape(-1, est.n), y1.reshape(-1)
    changed = np.zeros(est.n, dtype=bool)
    changed[10:20] = True
    Q, _ = np.linalg.qr(rows[:, changed])
    keep = rows[:, ~changed] - Q @ (Q.T @ rows[:, ~changed])
    expected_H = keep.T @ keep
    np.testing.assert_allclose(H[np.ix_(~changed, ~changed)], expected_H,
                               rtol=1e-9, atol=1e-9 * np.abs(expected_H).max())
    np.testing.assert_allclose(g[~changed], keep.T @ (ys - Q @ (Q.T @ ys)),
                               rtol=1e-9, atol=1e-9 * np.abs(g).max())
    assert not H[changed].any() and not H[:, changed].any() and not g[changed].any()


def test_after_a_release_the_changed_body_is_found_from_the_new_samples() -> None:
    est, (A1, y1), (A2, y2), after = _two_phases(9, 1e-6)
    told = est.run(A1, y1, 0.01).final_state
    untold = told.copy()
    est.release(told, np.arange(10, 20))
    told = est.run(A2, y2, 0.01, state=told).final_state
    untold = est.run(A2, y2, 0.01, state=untold).final_state
    scale = np.abs(after).max()
    assert np.max(np.abs(est.theta(told) - after)) <= 1e-6 * scale
    assert np.max(np.abs(est.theta(untold) - after)) >= 1e-2 * scale
    assert est.pseudo_inertia_eigenvalues(est.theta(told)).min() > 0


def test_a_release_solves_every_sample_for_solve_every_squared_samples() -> None:
    est, (A1, y1), (A2, y2), _ = _two_phases(10, 1e-3, solve_every=5)
    z = est.run(A1, y1, 0.01).final_state
    est.release(z, np.arange(10, 20))
    solves = [est.solver_report(z)["solves"]]
    for k in range(40):
        est.update(z, A2[k], y2[k], 0.01)
        solves.append(est.solver_report(z)["solves"])
    steps = np.diff(solves)
    assert np.all(steps[:25] == 1) and steps[25:].sum() == 3  # then every fifth sample


@pytest.mark.parametrize("coordinates", [[], [[10, 11]], [10, 10], [-1], [23], ["10"],
                                         [True, False], [1.0]])
def test_a_release_of_bad_coordinates_is_refused(coordinates: list) -> None:
    est, (A1, y1), _, _ = _two_phases(11, 1e-3)
    z = est.run(A1[:5], y1[:5], 0.01).final_state
    before = z.copy()
    with pytest.raises(SettingError, match="coordinates must be"):
        est.release(z, coordinates)
    np.testing.assert_array_equal(z, before)


@pytest.mark.parametrize("small", [1e-6, 1e-7, 1e-8])
def test_a_release_does_not_depend_on_the_units_of_a_coordinate(small: float) -> None:
    # Coordinate 11 (released) carries coordinate 3's column in units 1/small: all that
    # the old samples said about coordinate 3 is then also about 11, and goes with it.
    est, A, y = _problem(1)
    A = A.copy()
    A[:, 0, 11] = small * A[:, 0, 3]
    z = est.run(A, y, 0.01).final_state
    before = est.information(z)[0][3, 3]
    est.release(z, np.arange(10, 20))
    H, _ = est.information(z)
    assert abs(H[3, 3]) <= 1e-9 * before
    assert np.linalg.eigvalsh(H).min() >= -1e-12 * np.abs(H).max()


@pytest.mark.parametrize("bad", [[1.0, 2.0, 3.0], np.zeros((2, 9)), "abc", [1j] * 10])
def test_pseudo_inertia_of_no_body_is_a_setting_error(bad: object) -> None:
    with pytest.raises(SettingError, match="parameters must"):
        pseudo_inertia(bad)


# -- change detection (changeable) -----------------------------------------------------------

def _change_problem(seed: int, change: bool, N: int = 3000, kc: int = 1500, m: int = 3):
    """Two bodies seen through m random outputs with noise 0.01; the truth 10 % off the prior;
    with ``change`` the second body gains a realisable body of half a random one's size
    at sample ``kc``."""
    rng = np.random.default_rng(seed)
    prior = np.concatenate([_body(np.random.default_rng(100)), _body(np.random.default_rng(101))])
    truth = 1.1 * prior
    after = truth.copy()
    after[10:20] += 0.5 * _body(np.random.default_rng(102))
    A = rng.normal(size=(N, m, 20))
    theta = np.where(((np.arange(N) >= kc) & change)[:, None], after, truth)
    y = np.einsum("kmn,kn->km", A, theta) + 0.01 * rng.normal(size=(N, m))
    return prior, truth, after, A, y


def _detecting(prior: np.ndarray, **extra) -> PhysicallyConsistentLS:
    return PhysicallyConsistentLS(bodies=np.arange(20).reshape(2, 10), prior=prior,
                                  prior_weight=1e-3, **extra)


def test_detection_off_and_without_alarm_is_the_plain_estimator() -> None:
    prior, _, _, A, y = _change_problem(0, change=False)
    plain = _detecting(prior)
    assert plain.state_size == 2 * 20 + 20 * 20 + kc._TAIL
    ref = plain.run(A, y, 0.01)
    det = _detecting(prior, changeable=np.arange(10, 20), outputs=3)
    run = det.run(A, y, 0.01)
    assert det.solver_report(run.final_state)["alarms"] == 0
    # No alarm: the same estimates, errors and information, bit for bit.
    np.testing.assert_array_equal(run.theta, ref.theta)
    np.testing.assert_array_equal(run.prediction_error, ref.prediction_error)
    np.testing.assert_array_equal(run.final_state[:plain.state_size], ref.final_state)


def test_detected_change_releases_at_the_change_and_recovers_the_body() -> None:
    kc_ = 1500
    prior, truth, after, A, y = _change_problem(0, change=True, kc=kc_)
    est = _detecting(prior, changeable=np.arange(10, 20), outputs=3)
    run = est.run(A, y, 0.01)
    report = est.solver_report(run.final_state)
    assert report["alarms"] == 1
    assert kc_ <= report["first_alarm"] < kc_ + est.change_window
    theta = est.theta(run.final_state)
    # Measured: 2.5e-4 on the changed body, 2.3e-4 on the other (noise 0.01).
    assert np.max(np.abs(theta[10:20] - after[10:20])) < 2e-3
    assert np.max(np.abs(theta[:10] - truth[:10])) < 2e-3
    # update() is the same step as run().
    z = est.init()
    for k in range(A.shape[0]):
        est.update(z, A[k], y[k], 0.01)
    np.testing.assert_array_equal(z, run.final_state)
    # Not detecting: the old body's information holds the estimate off the new body.
    plain = _detecting(prior)
    stale = plain.theta(plain.run(A, y, 0.01).final_state)
    assert np.max(np.abs(stale[10:20] - after[10:20])) > 10 * np.max(
        np.abs(theta[10:20] - after[10:20]))


def test_no_false_alarm_without_a_change() -> None:
    # 50 seeds of 3000 samples: 1.5e5 tests at the default rate of 1.9e-8 each, so an
    # expected 0.003 false alarms; the 1500-sample level warm-up included.
    alarms = 0
    for seed in range(50):
        prior, _, _, A, y = _change_problem(seed, change=False)
        est = _detecting(prior, changeable=np.arange(10, 20), outputs=3)
        alarms += int(est.solver_report(est.run(A, y, 0.01).final_state)["alarms"])
    assert alarms == 0


@pytest.mark.parametrize(("extra", "named"), [
    (dict(changeable=[1.5, 2.0], outputs=3), "changeable"),
    (dict(changeable=[1, 1], outputs=3), "changeable"),
    (dict(changeable=[0, 20], outputs=3), "changeable"),
    (dict(changeable=[-1], outputs=3), "changeable"),
    (dict(changeable=[], outputs=3), "changeable"),
    (dict(changeable=[True, False], outputs=3), "changeable"),
    (dict(changeable=[10, 11]), "outputs"),
    (dict(changeable=[10, 11], outputs=1), "outputs"),
    (dict(changeable=[10, 11], outputs=3, change_window=0), "change_window"),
    (dict(changeable=[10, 11], outputs=3, change_window=2.5), "change_window"),
    (dict(changeable=[10, 11], outputs=3, change_false_alarm=1.0), "change_false_alarm"),
    (dict(changeable=[10, 11], outputs=3, change_false_alarm=True), "change_false_alarm"),
    (dict(changeable=[10, 11], outputs=3, change_window=33_334), "change_window \\* outputs"),
    (dict(changeable=[10, 11], outputs=10**6, change_window=1), "change_window \\* outputs"),
])
def test_bad_detection_settings_are_refused_by_name(extra: dict, named: str) -> None:
    prior, *_ = _change_problem(0, change=False, N=2)
    with pytest.raises(SettingError, match=named):
        _detecting(prior, **extra)


def test_detector_refuses_data_of_another_output_count() -> None:
    from hopfield_id.errors import DataError

    prior, _, _, A, y = _change_problem(0, change=False, N=5, m=2)
    est = _detecting(prior, changeable=np.arange(10, 20), outputs=3)
    with pytest.raises(DataError, match="outputs = 3"):
        est.run(A, y, 0.01)


def test_detector_thresholds_are_f_quantiles() -> None:
    stats = pytest.importorskip("scipy.stats")
    from hopfield_id.estimators.consistent import FALSE_ALARM

    for alpha in (FALSE_ALARM, 1e-4, 0.3):
        for d2 in (20.0, 1400.0, 1e5):
            for d1 in (1, 2, 7, 70, 140):
                x = kc.f_upper_quantile(alpha, float(d1), d2)
                assert x == pytest.approx(stats.f.isf(alpha, d1, d2), rel=1e-9)
    assert FALSE_ALARM == pytest.approx(stats.norm.sf(5.5), rel=1e-12)


def test_f_quantile_beyond_the_largest_float_is_infinite() -> None:
    # P(F_{1,1} > x) ~ (2/pi) x^-1/2: the 1e-300 quantile is ~1e600; the bracket's doubling
    # reached inf and the bisection never closed.
    assert kc.f_upper_quantile(1e-300, 1.0, 1.0) == np.inf
    assert kc.f_upper_quantile(1e-300, 1e6, 2.0) == np.inf
    # a finite quantile at the same rate (F_{1,1e6} ~ chi2_1: 37.3^2 ~ 1391)
    assert np.isfinite(kc.f_upper_quantile(1e-300, 1.0, 1e6))


def test_a_residual_whose_square_overflows_leaves_the_detector_working() -> None:
    # A finite sample on a row of tiny regressors: it fits the information (A y ~ 1e-145)
    # but its squared residual is inf; averaged into the level it made the level NaN and
    # the change at 1500 went unseen.
    prior, _, _, A, y = _change_problem(0, change=True)
    A, y = A.copy(), y.copy()
    A[50, 0], y[50, 0] = 1e-300, 1e155
    est = _detecting(prior, changeable=np.arange(10, 20), outputs=3)
    report = est.solver_report(est.run(A, y, 0.01).final_state)
    assert np.isfinite(report["noise_level"])
    assert report["alarms"] == 1
    assert 1500 <= report["first_alarm"] < 1500 + est.change_window


def test_detection_settings_take_numpy_scalars() -> None:
    # np.float32 is not a float subclass: a valid probability was refused as "not a
    # probability in (0, 1)".
    prior, *_ = _change_problem(0, change=False, N=2)
    est = _detecting(prior, changeable=np.arange(10, 20), outputs=np.int64(3),
                     change_window=np.int32(5), change_false_alarm=np.float32(1e-3))
    assert est.state_size == 2 * 20 + 20 * 20 + kc._TAIL + kc._DETECT + 2 * 5 * 3
    with pytest.raises(SettingError, match="change_false_alarm"):
        _detecting(prior, changeable=[10], outputs=3, change_false_alarm=np.bool_(True))


def test_an_announced_release_raises_no_alarm() -> None:
    # The caller releases the second body at sample 1000 of a record without a change:
    # the released estimate's first residuals are the release's, not a change (the test
    # alarmed on the next sample).
    prior, _, _, A, y = _change_problem(0, change=False)
    est = _detecting(prior, changeable=np.arange(10, 20), outputs=3)
    z = est.run(A[:1000], y[:1000], 0.01).final_state
    est.release(z, np.arange(10, 20))
    report = est.solver_report(est.run(A[1000:], y[1000:], 0.01, state=z).final_state)
    assert report["alarms"] == 0


def test_the_detector_window_at_its_bound_is_taken() -> None:
    prior, *_ = _change_problem(0, change=False, N=2)
    est = _detecting(prior, changeable=[10], outputs=4, change_window=25_000)
    assert est.change_window * est.outputs == 100_000


def test_prior_weight_and_memory_take_numpy_scalars() -> None:
    prior, *_ = _change_problem(0, change=False, N=2)

    def make(**settings: object) -> PhysicallyConsistentLS:
        return PhysicallyConsistentLS(bodies=np.arange(20).reshape(2, 10), prior=prior,
                                      **{"prior_weight": 0.5, **settings})

    assert make(prior_weight=np.float32(0.5), memory=np.int64(5)).memory == 5
    for bad in (dict(prior_weight=np.bool_(True)), dict(memory=np.bool_(True)),
                dict(prior_weight=np.float64("nan")), dict(memory=np.float32(-1.0))):
        with pytest.raises(SettingError, match=next(iter(bad))):
            make(**bad)
