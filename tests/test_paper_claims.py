"""The claim criteria of issue 12 on synthetic trajectories built to pass or fail each
part; the default configurations equal the paper's setting; bad settings are refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hopfield_id.cli import main
from hopfield_id.errors import SettingError
from hopfield_id.paper import claims as cl
from hopfield_id.paper import manipulator as mp
from hopfield_id.paper import nonlip as nl
from hopfield_id.studies.sweep.features import (
    compute_features,
    oscillation_amplitude,
    parse_features,
)

# ------------------------------------------------------------------ Section 5.1, synthetic

T1 = np.arange(0.0, 30.0, 0.01)
TRUTH1 = -8.92
START1 = -9.81  # nominal: the initial error is 0.89
CRIT1 = cl.ManipulatorCriteria(change_time=15.0, initial_error=0.89, mean_window=4.0)
LOWER1, UPPER1 = (-10.81, -2.0, 0.0), (-8.81, 0.0, 2.0)


def _approach(tau: float) -> np.ndarray:
    return TRUTH1 + (START1 - TRUTH1) * np.exp(-T1 / tau)


def _bump(size: float, width: float = 1.0) -> np.ndarray:
    """A transient error of peak ``size`` shortly after the change at 15 s."""
    s = np.clip(T1 - 15.0, 0.0, None)
    return size * (s / width) * np.exp(1.0 - s / width)


def _features(theta1: np.ndarray, e: np.ndarray) -> dict[str, float]:
    theta = np.column_stack([theta1, np.full_like(T1, -0.75), np.full_like(T1, 0.71)])
    truth = np.column_stack([np.full_like(T1, TRUTH1), theta[:, 1], theta[:, 2]])
    return compute_features(cl.manipulator_features(CRIT1), t=T1, theta=theta, truth=truth,
                            prediction_error=e[:, None], signals=np.zeros((T1.size, 1)),
                            signal_names=("x",), parameter_names=("theta1", "theta2",
                                                                  "theta3"),
                            sample_period=0.01, lower=LOWER1, upper=UPPER1)


def _paper_like() -> dict[str, dict[str, np.ndarray]]:
    """Trajectories that behave as the paper describes: every claim holds."""
    after = T1 >= 15.0
    # k = 100 swings by more than δ = 0.0445 (claim (b)); the change still raises its
    # error envelope by more than δ (claim (c)).
    wiggle = 0.06 * np.sin(2 * np.pi * 1.3 * T1)
    return {
        "hopfield": {"theta1": _approach(0.5) + _bump(0.01),
                     "e": 0.002 + 0.0 * T1},
        "k10": {"theta1": _approach(40.0) - _bump(0.3),  # away from the truth
                "e": np.where(after, 0.05, 0.02)},
        "k100": {"theta1": _approach(0.3) + wiggle + _bump(0.1),
                 "e": 0.003 + 0.0 * T1},
    }


def _claims(traj: dict[str, dict[str, np.ndarray]]) -> dict[str, cl.ClaimCheck]:
    return cl.manipulator_claims({k: _features(v["theta1"], v["e"]) for k, v in traj.items()},
                                 CRIT1)


def _labels(check: cl.ClaimCheck) -> set[str]:
    return {f[0] for f in check.failures}


def test_manipulator_claims_hold_on_paper_like_trajectories():
    checks = _claims(_paper_like())
    assert {k: c.holds for k, c in checks.items()} == dict.fromkeys("abcd", True)
    assert all(not c.failures for c in checks.values())
    assert checks["a"].metrics["band"] == pytest.approx(0.05 * 0.89)
    assert math.isnan(checks["a"].metrics["k10_theta1_settling"])
    assert 0.0 < checks["a"].metrics["hopfield_theta1_settling"] < 15.0


@pytest.mark.parametrize(("claim", "role", "change", "label"), [
    ("a", "k10", {"theta1": _approach(1.0)}, "k = 10 converges before the change"),
    ("a", "hopfield", {"theta1": _approach(40.0)}, "network too slow"),
    ("a", "hopfield", {"theta1": TRUTH1 + 0.06 * np.cos(2 * np.pi * T1)},
     "network oscillates"),
    ("a", "hopfield", {"theta1": np.where(T1 < 0.3, START1, -8.811)},
     "network wound up at the bound"),
    ("b", "hopfield", {"theta1": _approach(0.5) + 0.05 * np.sin(2 * np.pi * 2.0 * T1)},
     "network oscillates"),
    ("b", "k100", {"theta1": _approach(0.3)}, "k = 100 does not oscillate"),
    ("c", "hopfield", {"theta1": _approach(0.5) + _bump(0.2)},
     "network distorted by the change"),
    ("c", "k10", {"theta1": _approach(40.0)}, "k = 10 not settled before the change"),
    ("c", "k10", {"theta1": _approach(1.0)}, "k = 10 not distorted"),
    ("c", "k100", {"theta1": _approach(0.3)}, "k = 100 not distorted"),
    ("c", "k100", {"theta1": _approach(0.3) + 0.1 * np.sin(2 * np.pi * 1.3 * T1)},
     "k = 100 not settled before the change"),
    ("d", "hopfield", {"e": 0.05 + 0.0 * T1}, "network prediction not accurate"),
    ("d", "k100", {"e": 0.04 + 0.0 * T1}, "k = 100 prediction not accurate"),
    ("d", "k10", {"e": np.where(T1 >= 15.0, 0.02, 0.05)},
     "k = 10 error mostly before the change"),
])
def test_manipulator_claim_fails_by_its_mechanism(claim, role, change, label):
    traj = _paper_like()
    traj[role] = {**traj[role], **change}
    checks = _claims(traj)
    assert not checks[claim].holds
    assert label in _labels(checks[claim])
    # every failure names a number and says it in words
    for _, name, value, text in checks[claim].failures:
        assert name and np.isfinite(value) and text


# ------------------------------------------------------------------ Section 5.2, synthetic

T2 = np.arange(0.0, 60.0, 0.05)
CRIT2 = cl.NonlipCriteria(change_time=20.0, t_end=60.0, theta_before=(-0.5, -0.1),
                          theta_after=(-0.7, 0.4))


def _truth2() -> np.ndarray:
    before = T2 < 20.0
    return np.column_stack([np.where(before, -0.5, -0.7), np.where(before, -0.1, 0.4)])


def _track(jump_tau: float, bias2: float = 0.0, bias1: float = 0.0) -> np.ndarray:
    """θ̂ that reaches the truth fast at the start and with time constant ``jump_tau``
    after the change (θ2), plus constant biases after the change."""
    truth = _truth2()
    s = np.clip(T2 - 20.0, 0.0, None)
    after = T2 >= 20.0
    th = truth.copy()
    th[:, 0] += np.where(after, 0.2 * np.exp(-s / 0.5) + bias1, 0.5 * np.exp(-T2 / 0.5))
    th[:, 1] += np.where(after, -0.5 * np.exp(-s / jump_tau) + bias2,
                         0.1 * np.exp(-T2 / 0.5))
    return th


def _features2(theta: np.ndarray, e: float) -> dict[str, float]:
    xdot = np.sin(T2)
    return compute_features(cl.nonlip_features(CRIT2), t=T2, theta=theta, truth=_truth2(),
                            prediction_error=np.full((T2.size, 1), e),
                            signals=np.column_stack([0 * T2, 0 * T2, xdot]),
                            signal_names=("x", "u", "xdot"),
                            parameter_names=("theta1", "theta2"), sample_period=0.05)


def test_nonlip_claims_hold_on_paper_like_trajectories():
    checks = cl.nonlip_claims(_features2(_track(6.0), 0.001), CRIT2)
    assert {k: c.holds for k, c in checks.items()} == dict.fromkeys(
        ("theta1_accurate", "theta2_degrades", "theta2_converges",
         "output_indistinguishable"), True)
    assert checks["theta2_converges"].metrics["theta2_band"] == pytest.approx(0.05 * 0.5)


def test_nonlip_claims_fail_by_their_mechanisms():
    good = _features2(_track(6.0), 0.001)
    # θ1 off after the change, θ2 fine: slow convergence / oscillation, or truncation bias
    # when the exact network passes.
    biased1 = _features2(_track(6.0, bias1=0.1), 0.001)
    c = cl.nonlip_claims(biased1, CRIT2)["theta1_accurate"]
    assert not c.holds and _labels(c) <= {"slow convergence", "oscillation"}
    c = cl.nonlip_claims(biased1, CRIT2, exact=good)["theta1_accurate"]
    assert _labels(c) == {"truncation bias"}
    # θ1 off because θ2 is off too: compensation.
    both = _features2(_track(6.0, bias1=0.1, bias2=0.2), 0.001)
    c = cl.nonlip_claims(both, CRIT2)["theta1_accurate"]
    assert _labels(c) == {"θ1 compensates θ2's error"}
    # θ2 tracked as fast after the change as before: no degradation.
    fast = cl.nonlip_claims(_features2(_track(0.5), 0.001), CRIT2)
    assert not fast["theta2_degrades"].holds
    assert _labels(fast["theta2_degrades"]) == {"no degradation"}
    # The same recovery from a jump 5 times the initial error is 5 times the absolute
    # error, but the same relative error: no degradation.
    m = fast["theta2_degrades"].metrics
    assert m["measured_theta2_relative_rms_change"] == pytest.approx(
        m["measured_theta2_relative_rms_start"], rel=1e-3)
    assert m["measured_theta2_relative_rms_start"] == pytest.approx(
        np.sqrt(np.mean(np.exp(-2 * np.arange(0.0, 20.0, 0.05) / 0.5))), rel=1e-12)
    # θ̂2 stuck at its start before the change: relative error 1 after the start, so the
    # slow recovery after the change (0.39 of the jump) is no degradation either.
    stuck = _track(6.0)
    stuck[T2 < 20.0, 1] = 0.0
    c = cl.nonlip_claims(_features2(stuck, 0.001), CRIT2)["theta2_degrades"]
    assert _labels(c) == {"no degradation"}
    assert c.metrics["measured_theta2_relative_rms_start"] == pytest.approx(1.0)
    assert fast["theta2_converges"].holds
    # θ2 biased at the end: does not finally converge; truncation when exact converges.
    bias = _features2(_track(6.0, bias2=0.1), 0.001)
    c = cl.nonlip_claims(bias, CRIT2, exact=good)["theta2_converges"]
    assert not c.holds and _labels(c) == {"truncation bias"}
    assert cl.nonlip_claims(bias, CRIT2)["theta2_converges"].failures[0][0] in (
        "slow convergence", "oscillation")
    # a large prediction error: the output is distinguishable.
    loud = cl.nonlip_claims(_features2(_track(6.0), 0.1), CRIT2)["output_indistinguishable"]
    assert not loud.holds and loud.metrics["measured_prediction_ratio"] == pytest.approx(
        0.1 / np.sqrt(np.mean(np.sin(T2) ** 2)))


def test_nonlip_degradation_and_convergence_windows_are_disjoint():
    for crit in (CRIT2, nl.criteria(nl.NonlipConfig()), nl.criteria(nl.quick_config()),
                 nl.criteria(nl.make_config("wide-box"))):
        (s0, s1), (c0, c1) = crit.degradation_windows
        f0, _ = crit.final_window
        assert s0 == 0.0 and s1 <= crit.change_time == c0  # after the start, after the change
        assert c1 - c0 == pytest.approx(s1 - s0) == crit.recovery_span > 0.0
        assert c1 <= f0 == crit.t_end - cl.FINAL_WINDOW  # "degrades" ends before "finally"
        spec = cl.nonlip_features(crit)
        assert spec["theta2_rms_after_change"]["end"] <= spec["theta2_max_final"]["start"]
    # the paper's timeline: 20 s after the start, 20 s after the change, the last 5 s of 60 s
    assert CRIT2.degradation_windows == ((0.0, 20.0), (20.0, 40.0))
    assert CRIT2.final_window[0] == 55.0
    # the quick record (40 s) shortens the span so that it ends where the final window starts
    q = nl.criteria(nl.quick_config())
    assert q.degradation_windows[1][1] == q.final_window[0] == q.t_end - 5.0


def test_nonlip_record_too_short_for_both_windows_is_refused():
    crit = cl.NonlipCriteria(change_time=20.0, t_end=24.0, theta_before=(-0.5, -0.1),
                             theta_after=(-0.7, 0.4))
    with pytest.raises(SettingError, match="lengthen t_end"):
        cl.nonlip_features(crit)


def test_manipulator_oscillation_window_is_the_slowest_input_period():
    crit = mp.criteria(mp.ManipulatorConfig())
    assert crit.mean_window == pytest.approx(1.0 / 0.25)
    assert mp.criteria(mp.quick_config()).mean_window == crit.mean_window
    spec = cl.manipulator_features(crit)["theta1_oscillation"]
    assert (spec["start"], spec["end"]) == (cl.TRANSIENT, 15.0)  # before the change


# ------------------------------------------------------------------ features


def test_oscillation_of_a_sinusoid_about_a_ramp_is_its_amplitude():
    # 401 samples span one period exactly, and the 4010 evaluated samples ten periods.
    dt, period, amplitude = 0.01, 4.01, 0.07
    t = np.arange(4410) * dt
    x = -8.92 + 0.03 * t + amplitude * np.sin(2 * np.pi * t / period + 0.3)
    assert oscillation_amplitude(x, 200) == pytest.approx(amplitude, rel=1e-10)
    # through a feature, whose 4 s window rounds to the same 401 samples
    spec = parse_features({"o": {"type": "oscillation", "parameter": "a",
                                 "mean_window": 4.0}})
    f = compute_features(spec, t=t, theta=x[:, None], truth=0 * x[:, None],
                         prediction_error=0 * x[:, None], signals=0 * x[:, None],
                         signal_names=("y",), parameter_names=("a",), sample_period=dt)
    assert f["o"] == pytest.approx(amplitude, rel=1e-10)
    # a window that is not a whole number of periods leaves a known part of the swing in
    # the mean: the moving mean of sin over span W is sin · sinc, here W = 4.01 s, P = 2 s
    x2 = 0.03 * t + amplitude * np.sin(2 * np.pi * t / 2.0)
    sinc = np.sin(np.pi * 4.01 / 2.0) / (np.pi * 4.01 / 2.0)
    assert oscillation_amplitude(x2, 200) == pytest.approx(amplitude * (1 - sinc), rel=2e-3)


def test_oscillation_of_a_smooth_convergence_is_its_small_known_curvature_residue():
    dt, tau, h = 0.01, 10.0, 200
    t = np.arange(0.0, 10.0, dt)
    x = -8.92 + 0.89 * np.exp(-t / tau)
    # The moving mean of exp(-t/τ) is exp(-t/τ) times the mean of exp(-j·dt/τ), |j| ≤ h.
    factor = np.mean(np.exp(-dt * np.arange(-h, h + 1) / tau))
    dev = 0.89 * np.exp(-t[h:t.size - h] / tau) * (1.0 - factor)
    expected = np.sqrt(2.0 * np.mean(dev**2))
    assert oscillation_amplitude(x, h) == pytest.approx(expected, rel=1e-6)
    # ≈ √2 (W/2τ)²/6 of the RMS remaining error: 0.6 % of the initial error, an eighth
    # of the band δ = 0.0445 claim (b) compares with
    assert expected < 0.01 * 0.89 and expected < 0.0445 / 8
    # constant and linear signals do not oscillate at all
    assert oscillation_amplitude(3.0 + 0 * t, h) == pytest.approx(0.0, abs=1e-12)
    assert oscillation_amplitude(2.0 * t, h) == pytest.approx(0.0, abs=1e-10)
    # shorter than the moving window: nothing to measure
    assert math.isnan(oscillation_amplitude(x[:2 * h], h))




def test_features_on_a_known_trajectory():
    t = np.arange(0.0, 10.0, 1.0)
    theta = np.column_stack([np.exp(-t), 0.5 + 0 * t])
    truth = np.zeros_like(theta)
    e = np.column_stack([np.where(t < 5, 1.0, 2.0)])
    spec = parse_features({
        "s": {"type": "settling", "parameter": "a", "band": 0.05},
        "never": {"type": "settling", "parameter": "b", "band": 0.6},
        "late": {"type": "settling", "parameter": "b", "band": 0.1},
        "mx": {"type": "max_abs_error", "parameter": "a", "start": 2.0, "end": 4.0},
        "rms": {"type": "rms_error", "parameter": "b"},
        "tv": {"type": "total_variation", "parameter": "a", "start": 1.0},
        "iae": {"type": "iae", "start": 3.0, "end": 7.0},
        "mae": {"type": "mean_abs_prediction", "start": 5.0},
        "prms": {"type": "prediction_rms"},
        "srms": {"type": "signal_rms", "signal": "y"},
        "near": {"type": "near_bound", "parameter": "b", "margin": 0.1},
        "empty": {"type": "rms_error", "parameter": "a", "start": 20.0},
    })
    f = compute_features(spec, t=t, theta=theta, truth=truth, prediction_error=e,
                         signals=2 * np.ones((t.size, 1)), signal_names=("y",),
                         parameter_names=("a", "b"), sample_period=1.0, lower=(-1, -1),
                         upper=(1, 0.55))
    assert f["s"] == 3.0 and f["never"] == 0.0 and math.isnan(f["late"])
    assert f["mx"] == pytest.approx(np.exp(-2.0)) and f["rms"] == pytest.approx(0.5)
    assert f["tv"] == pytest.approx(np.exp(-1.0) - np.exp(-9.0))
    assert f["iae"] == pytest.approx(1 + 1 + 2 + 2) and f["mae"] == pytest.approx(2.0)
    assert f["prms"] == pytest.approx(np.sqrt(0.5 * 1 + 0.5 * 4))
    assert f["srms"] == pytest.approx(2.0) and f["near"] == 1.0 and math.isnan(f["empty"])


@pytest.mark.parametrize(("spec", "text"), [
    ({"x": {"type": "median"}}, "needs type"),
    ({"x": {"type": "settling", "parameter": "a"}}, "missing"),
    ({"x": {"type": "iae", "windows": 3}}, "unknown key"),
    ({"x": {"type": "iae", "start": 5.0, "end": 1.0}}, "before end"),
    ({"x": {"type": "settling", "parameter": "a", "band": -1.0}}, "band must be > 0"),
    ({"x": {"type": "oscillation", "parameter": "a", "mean_window": 0.0}},
     "mean_window must be > 0"),
    ({"x": {"type": "oscillation", "parameter": "a"}}, "missing"),
    ({"param_error": {"type": "iae"}}, "standard column"),
])
def test_bad_features_are_refused(spec, text):
    with pytest.raises(SettingError, match=text):
        parse_features(spec)


# ------------------------------------------------------------------ the paper's settings


def test_default_configs_are_the_papers_networks():
    cfg = mp.ManipulatorConfig()
    assert cfg == mp.make_config() and cfg.variant == "paper"
    thn = cfg.theta_nominal
    np.testing.assert_array_equal(np.asarray(cfg.lower), thn - 1.0)  # Eq. 8: s = θ − θn
    np.testing.assert_array_equal(np.asarray(cfg.upper), thn + 1.0)
    assert cfg.beta == pytest.approx(1.0 / (2.0 * math.sqrt(10.0 * 100.0)), rel=1e-15)
    ests = mp.default_estimators(cfg)
    for name in ("hopfield", "gradient_k10", "gradient_k100"):
        est = ests[name]
        np.testing.assert_array_equal(est.theta(est.init()), thn)  # θ̂(0) = θn
    net = ests["hopfield"]
    np.testing.assert_array_equal(net.box.center, thn)
    np.testing.assert_array_equal(net.box.half_width, np.ones(3))
    before, after, _ = cfg.true_parameters()
    for th in (before, after):
        assert np.all((np.asarray(cfg.lower) < th) & (th < np.asarray(cfg.upper)))

    n = nl.NonlipConfig()
    assert n == nl.make_config() and n.variant == "paper" and n.taylor_order == 2
    model = n.gray_box()
    np.testing.assert_array_equal(model.theta_nominal, [0.0, 0.0])
    np.testing.assert_array_equal(model.box.lower, [-1.0, -1.0])
    np.testing.assert_array_equal(model.box.upper, [1.0, 1.0])
    assert n.lyapunov_scale == 1.0  # V = ||e||^2 as printed in Eq. 12
    net2 = nl.default_estimators(n, model)["hopfield_order2"]
    np.testing.assert_array_equal(net2.expansion_point, [0.0, 0.0])  # "at θ = 0"
    np.testing.assert_array_equal(net2.theta(net2.init()), [0.0, 0.0])
    for th in (n.theta_before, n.theta_after):
        assert np.all(np.abs(np.asarray(th)) < 1.0)
    assert n.theta_after[1] == n.theta_before[1] + 0.5  # the default jump: half a half width


def test_wide_box_variants_are_the_settings_before_issue_12():
    cfg = mp.make_config("wide-box")
    assert (cfg.lower, cfg.upper, cfg.beta) == ((-14.0, -3.0, 0.0), (-5.0, 1.0, 2.0), 1.0)
    n = nl.make_config("wide-box")
    assert (n.theta_before, n.theta_after, n.beta, n.lyapunov_scale) == (
        (-1.5, 0.8), (-0.8, 1.3), 0.1, 0.5)
    model = n.gray_box()
    np.testing.assert_array_equal(model.theta_nominal, [-1.0, 0.5])
    np.testing.assert_array_equal(model.box.lower, [-3.0, -1.0])


def test_settings_on_the_command_line_reach_the_config():
    cfg = mp.make_config(beta=0.002, input_amplitude=1.5)
    assert (cfg.beta, cfg.input_amplitude) == (0.002, 1.5)
    n = nl.make_config(theta2_change=0.9, order="exact", beta=0.3)
    assert n.theta_after[1] == pytest.approx(0.8) and n.taylor_order == "exact"
    assert nl.paper_key(n) == "hopfield_exact"
    assert "hopfield_order3" not in nl.default_estimators(n, n.gray_box())
    assert nl.make_config(order="3").taylor_order == 3
    # wide box: the jump is in its half width (1.5), from theta2 = 0.8
    assert nl.make_config("wide-box", theta2_change=0.2).theta_after[1] == pytest.approx(1.1)


@pytest.mark.parametrize(("argv", "text"), [
    (["reproduce", "manipulator", "--beta", "-1"], "--beta must be a finite number > 0"),
    (["reproduce", "manipulator", "--input-amplitude", "0"], "--input-amplitude must be"),
    (["reproduce", "manipulator", "--variant", "narrow"], "unknown variant 'narrow'"),
    (["reproduce", "manipulator", "--order", "3"], "has no option --order"),
    (["reproduce", "nonlip", "--input-amplitude", "2"], "has no option --input-amplitude"),
    (["reproduce", "nonlip", "--order", "two"], "--order must be an integer >= 1 or 'exact'"),
    (["reproduce", "nonlip", "--order", "0"], "--order must be"),
    (["reproduce", "nonlip", "--theta2-change", "1.2"], "outside the box"),
    (["reproduce", "all", "--beta", "0.1"], "--beta applies to one experiment"),
])
def test_bad_reproduce_settings_are_clear_errors(tmp_path, capsys, argv, text):
    assert main([*argv, "--quick", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hopfield-id reproduce: error: ") and text in err
    assert not (tmp_path / "x" / "metrics.json").exists()
