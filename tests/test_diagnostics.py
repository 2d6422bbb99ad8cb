"""Identifiability and uncertainty diagnostics: rank, excitation, collinearity, the
standard deviations of each estimator and the box warnings."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import sympy as sp

from hopfield_id import (
    BoxLeastSquares,
    ContinuousLS,
    GrayBoxModel,
    Hopfield,
    KalmanFilter,
    Parameter,
    ProjectedRLS,
    RecursiveLeastSquares,
    recommended_estimator,
    replay,
)
from hopfield_id.data.record import Record
from hopfield_id.errors import BoxWarning, IdentifiabilityWarning
from hopfield_id.report.diagnostics import diagnostics_text
from hopfield_id.studies.diagnostics import (
    THRESHOLDS,
    diagnose,
    diagnose_regression,
    identifiability,
    sensitivities,
)

TS = 1e-3


def _model() -> GrayBoxModel:
    """x' = a x + b u + c u + d w: b and c multiply the same signal (only b + c is
    identifiable), and the records below never excite w (d is not identified)."""
    a, b, c, d, x, u, w = sp.symbols("a b c d x u w")
    with warnings.catch_warnings():
        # a model checker may warn about the duplicated column already; the diagnostics
        # under test must find it from the data
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        return GrayBoxModel(
            name="ill_posed", states=["x"], inputs=["u", "w"],
            parameters=[Parameter("a", -1.0, -3.0, 0.0), Parameter("b", 1.0, 0.0, 2.0),
                        Parameter("c", 0.5, -1.0, 2.0), Parameter("d", 0.0, -1.0, 1.0)],
            equations={"x": a * x + b * u + c * u + d * w})


def _record(model: GrayBoxModel, N: int = 6000, *, w_on: bool = False, seed: int = 0) -> Record:
    t = np.arange(N) * TS
    rng = np.random.default_rng(seed)
    x = np.sin(3 * t) + 0.2 * np.sin(17 * t)
    u = np.cos(5 * t) + 0.3 * np.sin(11 * t)
    w = np.sin(23 * t) if w_on else np.zeros(N)
    theta = np.array([-1.2, 0.7, 0.4, 0.3])
    xd = theta[0] * x + (theta[1] + theta[2]) * u + theta[3] * w + 0.01 * rng.normal(size=N)
    Z = np.column_stack([x, u, w, xd])
    return Record(model=model, t=t, signals=Z, sample_period=TS,
                  regression=model.linear_regression().samples(Z))


def _estimators(model: GrayBoxModel) -> dict:
    box = {"lower": model.box.lower, "upper": model.box.upper}
    return {"hopfield": Hopfield(beta=0.5, theta0=model.theta_nominal, **box),
            "rls": RecursiveLeastSquares(forgetting_factor=1.0, initial_covariance=1e4,
                                         covariance_bound=None, theta0=model.theta_nominal)}


def test_flags_a_parameter_not_excited_and_a_duplicated_one() -> None:
    model = _model()
    rec = _record(model)
    ests = _estimators(model)
    res = replay(ests, rec)
    with pytest.warns(IdentifiabilityWarning) as caught:
        diag = diagnose(rec, res.estimates, ests)
    messages = [str(w.message) for w in caught]
    assert any("parameter d is not excited" in m for m in messages), messages
    assert any("b and c are collinear" in m for m in messages), messages
    ident = diag.identifiability
    assert ident.rank == 2 and not ident.identified
    assert ident.not_excited == ("d",)
    assert [(a, b) for a, b, _ in ident.collinear] == [("b", "c")]
    assert ident.collinear[0][2] == pytest.approx(1.0, abs=1e-12)
    assert ident.excitation["d"] == 0.0 and min(ident.excitation["a"],
                                                ident.excitation["b"]) > 0.1
    # The null directions, in unit-box coordinates s (theta = c + D s): d alone, and
    # d_b s_b + d_c s_c = 0 (a change of b compensated by c), i.e. (d_c, -d_b) normalised.
    dirs = {tuple(sorted(k for k, _ in d.dominant(THRESHOLDS.weak_component)))
            for d in ident.weakest}
    assert dirs == {("d",), ("b", "c")}
    null_bc = next(d for d in ident.weakest if "b" in dict(d.dominant(0.2)))
    d_b, d_c = 1.0, 1.5
    expected = np.array([d_c, -d_b]) / np.hypot(d_b, d_c)
    got = np.array([null_bc.components["b"], null_bc.components["c"]])
    np.testing.assert_allclose(np.abs(got), np.abs(expected), atol=1e-9)
    assert got[0] * got[1] < 0
    assert ident.condition_number == np.inf
    # What the record determines has a finite deviation; what it does not, none (the
    # information is singular there), in the record's Fisher deviations and in RLS's
    # sandwich covariance alike. The network has no deviation of its own.
    h = diag.estimators["hopfield"]
    assert h.std_source == "not_available" and set(h.std.values()) == {None}
    assert h.fisher_std["a"] is not None and h.fisher_std["a"] > 0
    assert h.fisher_std["b"] is None and h.fisher_std["c"] is None
    assert h.fisher_std["d"] is None
    r = diag.estimators["rls"]
    assert r.std_source == "hac_newey_west"
    assert r.std["a"] is not None and r.std["a"] > 0
    assert r.std["b"] is None and r.std["c"] is None and r.std["d"] is None
    # JSON without NaN or infinity; the table names the problems
    json.dumps(diag.to_dict(), allow_nan=False)
    text = diagnostics_text(diag)
    assert "rank 2 of 4" in text and "warning: parameter d is not excited" in text
    assert "n.i." in text and "n/a" in text
    assert all(len(line) <= 100 for line in text.splitlines())


def test_a_well_posed_record_raises_no_warning() -> None:
    a, b, d, x, u, w = sp.symbols("a b d x u w")
    model = GrayBoxModel(
        name="well_posed", states=["x"], inputs=["u", "w"],
        parameters=[Parameter("a", -1.0, -3.0, 0.0), Parameter("b", 1.0, 0.0, 2.0),
                    Parameter("d", 0.0, -1.0, 1.0)],
        equations={"x": a * x + b * u + d * w})
    rec = _record(_model(), w_on=True)
    Z = rec.signals
    rec = Record(model=model, t=rec.t, signals=Z, sample_period=TS,
                 regression=model.linear_regression().samples(Z))
    ests = _estimators(model)
    res = replay(ests, rec)
    with warnings.catch_warnings():
        warnings.simplefilter("error", IdentifiabilityWarning)
        diag = diagnose(rec, res.estimates, ests)
    assert diag.identifiability.identified and diag.identifiability.rank == 3
    assert np.isfinite(diag.identifiability.condition_number)
    assert all(v is not None for e in diag.estimators.values() for v in e.fisher_std.values())
    assert all(v is not None for v in diag.estimators["rls"].std.values())


def test_collinearity_threshold_is_the_stated_one() -> None:
    # Two columns at a known angle: cos = 0.99 passes, cos = 0.9995 is flagged (> 0.999).
    rng = np.random.default_rng(4)
    e1, e2 = rng.normal(size=(2, 5000))
    e2 -= e1 * (e1 @ e2) / (e1 @ e1)
    e2 *= np.linalg.norm(e1) / np.linalg.norm(e2)
    for cos, flagged in ((0.99, False), (0.9995, True)):
        col2 = cos * e1 + np.sqrt(1 - cos**2) * e2
        S = np.column_stack([e1, col2])[:, None, :]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ident = identifiability(S, ["p", "q"], [-1, -1], [1, 1], sample_period=TS)
        assert bool(ident.collinear) is flagged
        assert bool(caught) is flagged
        if flagged:
            assert ident.collinear[0][2] == pytest.approx(cos, abs=1e-9)


def test_sliding_windows_see_excitation_that_stops() -> None:
    # u is switched off in the second half: the record as a whole determines every
    # parameter, the late windows do not (b + c aside, use a well-posed model).
    a, b, x, u = sp.symbols("a b x u")
    model = GrayBoxModel(name="late", states=["x"], inputs=["u"],
                         parameters=[Parameter("a", -1.0, -3.0, 0.0),
                                     Parameter("b", 1.0, 0.0, 2.0)],
                         equations={"x": a * x + b * u})
    N = 8000
    t = np.arange(N) * TS
    x = np.sin(3 * t)
    u = np.where(t < 4.0, np.cos(5 * t), 0.0)
    Z = np.column_stack([x, u, -1.2 * x + 0.7 * u])
    rec = Record(model=model, t=t, signals=Z, sample_period=TS,
                 regression=model.linear_regression().samples(Z))
    ident = identifiability(rec.A, model.parameter_names, model.box.lower, model.box.upper,
                            sample_period=TS, window=1.0, warn=False)
    assert ident.rank == 2 and ident.window_seconds == pytest.approx(1.0)
    assert len(ident.windows) == 15  # 1 s windows every 0.5 s over 8 s
    late = [w for w in ident.windows if w.t_start >= 4.0]
    early = [w for w in ident.windows if w.t_end <= 4.0]
    assert late and all(w.rank == 1 for w in late)
    assert all(w.rank == 2 for w in early)
    assert all(dict(w.weakest.dominant(0.2)).keys() == {"b"} for w in late)


def test_rls_standard_deviations_match_the_least_squares_covariance() -> None:
    # A noisy linear model y = A theta + v, v ~ N(0, sigma^2): ordinary least squares has
    # covariance sigma^2 (A^T A)^-1. With white noise the sandwich covariance of RLS
    # without forgetting (P0 = 1e6 I, a negligible prior) and of continuous LS is that
    # formula, and the Kalman filter's P is too: checked against the formula and against
    # the scatter of least squares over 4000 noise draws, within 5 %.
    rng = np.random.default_rng(7)
    N, sigma = 10_000, 0.1
    A = np.column_stack([np.sin(np.arange(N) * 0.01), rng.normal(size=N), np.ones(N)])
    theta = np.array([1.5, -0.7, 0.3])
    y = A @ theta + sigma * rng.normal(size=N)
    lower, upper = np.full(3, -5.0), np.full(3, 5.0)
    ests = {
        "rls": RecursiveLeastSquares(forgetting_factor=1.0, initial_covariance=1e6,
                                     covariance_bound=None, theta0=np.zeros(3)),
        "kf": KalmanFilter(process_noise=0.0, measurement_noise=sigma**2,
                           initial_covariance=1e6, theta0=np.zeros(3)),
        "cls": ContinuousLS(forgetting_rate=0.0, initial_covariance=1e6,
                            covariance_bound=None, theta0=np.zeros(3)),
        "hopfield": Hopfield(beta=0.05, lower=lower, upper=upper, theta0=np.zeros(3)),
        # The box never active: RLS's recursion, so RLS's covariance (declared by the class).
        "projected_rls": ProjectedRLS(forgetting_factor=1.0, initial_covariance=1e6,
                                      covariance_bound=None, lower=lower, upper=upper,
                                      theta0=np.zeros(3)),
    }
    runs = {k: e.run(A, y, TS) for k, e in ests.items()}
    diag = diagnose_regression(A, y, runs, ests, parameter_names=["p", "q", "r"],
                               lower=lower, upper=upper, sample_period=TS,
                               output_names=["y"], warn=False)
    G = np.linalg.inv(A.T @ A)
    ols = G @ A.T @ y
    s2 = np.sum((y - A @ ols) ** 2) / (N - 3)
    formula = np.sqrt(s2 * np.diag(G))
    noise = sigma * rng.normal(size=(4000, N))
    scatter = (noise @ A @ G).std(axis=0)  # OLS estimates minus the truth, per draw
    for name in ("rls", "kf", "cls", "projected_rls"):
        e = diag.estimators[name]
        std = np.array([e.std[p] for p in ("p", "q", "r")])
        np.testing.assert_allclose(std, scatter, rtol=0.05, err_msg=name)
        np.testing.assert_allclose(std, formula, rtol=0.05, err_msg=name)
    for name in ("rls", "projected_rls", "cls"):
        e = diag.estimators[name]
        assert e.std_source == "hac_newey_west", name
        # white scores: a bandwidth of a few samples, all 10 000 samples weighted 1
        assert 1.0 <= e.hac_bandwidth < 5.0, name
        assert e.effective_samples == pytest.approx(N), name
    assert diag.estimators["hopfield"].std_source == "not_available"
    kf = diag.estimators["kf"]
    assert kf.std_source == "filter_covariance"
    assert kf.noise_ratio["y"] == pytest.approx(1.0, rel=0.05)
    # The record's Fisher deviations, reported for the network too, are the same formula
    # (the record's noise level from its least-squares fit, whatever the network reached
    # in 10 s).
    h = diag.estimators["hopfield"]
    std_h = np.array([h.fisher_std[p] for p in ("p", "q", "r")])
    np.testing.assert_allclose(std_h, scatter, rtol=0.05)
    np.testing.assert_allclose(std_h, formula, rtol=1e-3)


def _two_parameter_record(b: np.ndarray, N: int = 20_000) -> tuple[GrayBoxModel, Record]:
    """x' = a x + b u with a = -1.2 and b given per sample; x and u are orthogonal over
    the record, so an estimate of b held at a bound does not drag a along."""
    a_, b_, x_, u_ = sp.symbols("a b x u")
    model = GrayBoxModel(name="sat", states=["x"], inputs=["u"],
                         parameters=[Parameter("a", -1.0, -3.0, 0.0),
                                     Parameter("b", 1.0, 0.0, 2.0)],
                         equations={"x": a_ * x_ + b_ * u_})
    t = np.arange(N) * TS
    x = np.sin(2 * np.pi * t)
    u = np.cos(4 * np.pi * t)
    Z = np.column_stack([x, u, -1.2 * x + b * u])
    return model, Record(model=model, t=t, signals=Z, sample_period=TS,
                         regression=model.linear_regression().samples(Z))


def _box_warnings(model: GrayBoxModel, rec: Record, ests: dict) -> tuple[dict, list[str]]:
    res = replay(ests, rec)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        diag = diagnose(rec, res.estimates, ests)
    return diag.estimators, [str(w.message) for w in caught if w.category is BoxWarning]


def test_a_box_that_excludes_the_truth_warns_once_naming_parameter_and_bound() -> None:
    # b = 3.5 lies outside the network's box (0, 2): the estimate ends on the upper bound
    # and the record's unconstrained optimum is 3.5, 1.5 (75 % of the width) beyond it.
    model, rec = _two_parameter_record(np.full(20_000, 3.5))
    h = Hopfield(beta=1.0, lower=model.box.lower, upper=model.box.upper,
                 theta0=model.theta_nominal)
    diags, messages = _box_warnings(model, rec, {"h": h, "recommended": recommended_estimator(
        model, sample_period=TS)})
    assert len(messages) == 2
    assert sum("'recommended'" in m for m in messages) == 1
    r = diags["recommended"]
    assert r.box_warned == ("b",) and r.final["b"] == pytest.approx(2.0)
    assert r.box_warnings[0].unconstrained_optimum == pytest.approx(3.5, abs=1e-6)
    messages = [m for m in messages if "'h'" in m]
    e = diags["h"]
    assert e.box == "estimator"
    assert e.at_bound_final["b"] and e.saturation_fraction["b"] > 0.5
    assert e.box_warned == ("b",)
    w = e.box_warnings[0]
    assert (w.parameter, w.bound, w.value) == ("b", "upper", 2.0)
    assert w.unconstrained_optimum == pytest.approx(3.5, abs=1e-6)
    assert w.outside_by == pytest.approx(1.5, abs=1e-6)
    assert w.outside_percent == pytest.approx(75.0, abs=1e-4)
    assert len(messages) == 1
    assert "b ends at its upper bound 2" in messages[0] and "3.5" in messages[0]
    # the definition of the share: samples within 1 % of the box width of a bound
    res = replay({"h": h}, rec)
    th = res.estimates["h"].theta[:, 1]
    assert e.saturation_fraction["b"] == pytest.approx(np.mean(th >= 2.0 - 0.02))
    assert e.to_dict()["box_warnings"] == [w.to_dict()]
    diag = diagnose(rec, res.estimates, {"h": h}, warn=False)
    assert "*" in diagnostics_text(diag)


def test_rls_and_estimates_that_end_inside_the_box_never_warn() -> None:
    # b = 3.5 for the first half (every bounded estimate goes to its bound), then 1.0
    # (inside): projected RLS with a memory of 1 s follows the change back inside and must
    # not warn, although half of its samples sat on the bound. RLS has no box and never
    # warns, whatever its estimate.
    b = np.where(np.arange(20_000) < 10_000, 3.5, 1.0)
    model, rec = _two_parameter_record(b)
    box = {"lower": model.box.lower, "upper": model.box.upper}
    rls = {"initial_covariance": 1e4, "covariance_bound": None, "theta0": model.theta_nominal}
    ests = {"forgetting": ProjectedRLS(forgetting_factor=0.999, **rls, **box),
            "rls": RecursiveLeastSquares(forgetting_factor=1.0, **rls)}
    diags, messages = _box_warnings(model, rec, ests)
    f = diags["forgetting"]
    assert f.saturation_fraction["b"] > 0.4 and not f.at_bound_final["b"]
    assert f.final["b"] == pytest.approx(1.0, abs=1e-3)
    assert f.box_warnings == ()
    assert diags["rls"].box == "model" and diags["rls"].box_warnings == ()
    assert messages == []


def test_a_final_estimate_at_a_bound_with_the_optimum_inside_does_not_warn() -> None:
    # b = 1.99 is inside the box but within its 1 % margin of the upper bound 2: the
    # estimate is there because the data say so.
    model, rec = _two_parameter_record(np.full(20_000, 1.99))
    p = ProjectedRLS(forgetting_factor=1.0, initial_covariance=1e4, covariance_bound=None,
                     lower=model.box.lower, upper=model.box.upper, theta0=model.theta_nominal)
    diags, messages = _box_warnings(model, rec, {"p": p})
    assert diags["p"].final["b"] == pytest.approx(1.99, abs=1e-6)
    assert diags["p"].at_bound_final["b"]
    assert diags["p"].box_warnings == () and messages == []


def test_signal_family_uses_the_jacobian() -> None:
    from hopfield_id import ExtendedKalmanFilter, HighOrderHopfield, get_model

    model = get_model("nonlip")
    N = 6000
    t = np.arange(N) * TS
    x = 0.8 * np.sin(2 * t) + 0.3 * np.sin(5 * t)
    xd = 1.6 * np.cos(2 * t) + 1.5 * np.cos(5 * t)
    theta = np.array([-1.5, 0.8])
    u = xd - theta[0] * x * np.exp(theta[1] * x)
    Z = np.column_stack([x, u, xd])
    assert model.signals == ("x", "u", "xdot")
    # the Jacobian against its closed form: d f / d theta1 = x e^{theta2 x},
    # d f / d theta2 = theta1 x^2 e^{theta2 x}
    S, e = sensitivities(model, Z, theta)
    np.testing.assert_allclose(S[:, 0, 0], x * np.exp(theta[1] * x), rtol=1e-12)
    np.testing.assert_allclose(S[:, 0, 1], theta[0] * x**2 * np.exp(theta[1] * x),
                               rtol=1e-12)
    np.testing.assert_allclose(e[:, 0], 0.0, atol=1e-12)
    rec = Record(model=model, t=t, signals=Z, sample_period=TS)
    ests = {"ekf": ExtendedKalmanFilter(model, process_noise=0.0, measurement_noise=1e-4,
                                        initial_covariance=1.0),
            "hoh": HighOrderHopfield(model, beta=0.1, lower=model.box.lower,
                                     upper=model.box.upper, theta0=model.theta_nominal,
                                     variant="exact")}
    res = replay(ests, rec)
    diag = diagnose(rec, res.estimates, ests, warn=False)
    assert diag.identifiability.rank == 2
    assert "Jacobian" in diag.identifiability.evaluated_at
    assert diag.estimators["ekf"].std_source == "filter_covariance"
    assert diag.estimators["hoh"].std_source == "not_available"
    assert all(v is not None and v > 0 for v in diag.estimators["hoh"].fisher_std.values())


@pytest.mark.parametrize("window", [float("nan"), float("inf"), -1.0, 0.0])
def test_identifiability_refuses_a_window_that_is_not_a_positive_length(window: float) -> None:
    # nan used to fail inside round() with a bare ValueError; -1 and 0 dropped the windows.
    from hopfield_id.errors import SettingError

    S = np.random.default_rng(0).normal(size=(200, 1, 2))
    with pytest.raises(SettingError, match="finite positive number of seconds"):
        identifiability(S, ("a", "b"), [0, 0], [1, 1], sample_period=1e-3, window=window,
                        warn=False)
    # Longer than the record: no windows, as documented (the CLI refuses it instead).
    ident = identifiability(S, ("a", "b"), [0, 0], [1, 1], sample_period=1e-3, window=1e9,
                            warn=False)
    assert ident.windows == () and ident.window_seconds is None


def test_least_squares_weights_are_the_problem_each_estimator_solves() -> None:
    # The final estimate of each least-squares estimator must be the minimiser of
    # sum_k w_k |y_k - A_k theta|^2 with the weights it states (the samples its memory
    # holds): checked against the weighted least-squares solution, to a small fraction of
    # its own standard deviation. The parameters change at the middle of the record, so
    # a wrong memory would show.
    from hopfield_id import SlidingWindowLS

    rng = np.random.default_rng(3)
    N, h = 8000, 1e-3
    t = np.arange(N) * h
    A = np.column_stack([np.sin(2 * np.pi * 3 * t), np.cos(2 * np.pi * 7 * t), np.ones(N)])
    theta = np.where((t < 4.0)[:, None], [1.0, -0.5, 0.2], [1.3, -0.4, 0.1])
    y = np.einsum("ki,ki->k", A, theta) + 0.05 * rng.normal(size=N)
    lower, upper = np.full(3, -2.0), np.full(3, 2.0)
    prior = {"initial_covariance": 1e6, "theta0": np.zeros(3)}
    ests = {
        "rls": RecursiveLeastSquares(forgetting_factor=0.999, covariance_bound=None, **prior),
        "cls": ContinuousLS(forgetting_rate=2.0, covariance_bound=None, **prior),
        "window": SlidingWindowLS(window_length=1500, theta0=np.zeros(3)),
        "recommended": BoxLeastSquares(lower=lower, upper=upper, theta0=np.zeros(3),
                                       sample_period=h, memory=0.5),
        # no forgetting: the samples since the change it detects
        "recommended_none": BoxLeastSquares(lower=lower, upper=upper, theta0=np.zeros(3),
                                            sample_period=h, memory=None),
    }
    for name, est in ests.items():
        run = est.run(A, y, h)
        w = est.least_squares_weights(run.final_state, N, h)
        assert w.shape == (N,) and w[-1] == pytest.approx(1.0), name
        root = np.sqrt(w)[:, None]
        wls, *_ = np.linalg.lstsq(root * A, np.sqrt(w) * y, rcond=None)
        diag = diagnose_regression(A, y, {name: run}, {name: est},
                                   parameter_names=["p", "q", "r"], lower=lower,
                                   upper=upper, sample_period=h, output_names=["y"],
                                   warn=False).estimators[name]
        std = np.array([diag.std[p] for p in ("p", "q", "r")])
        final = est.theta(run.final_state)
        # Across a detected change the recommended estimator keeps the old information with
        # the weight of 1 sample (its stated prior after a restart, not in the weights):
        # a pull of 1/N of the jump.
        tol = 0.5 if name == "recommended_none" else 0.1
        assert np.all(np.abs(final - wls) < tol * std), (name, final, wls, std)
        assert diag.effective_samples < 0.5 * N, name  # the memory, not the record
    assert ests["recommended_none"].restarts(run.final_state) >= 1
