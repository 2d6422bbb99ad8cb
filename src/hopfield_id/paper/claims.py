"""The paper's claims as criteria on measured features, for a direct run or a map cell.

Each section's criteria are written in ``docs/manipulator.md`` (Section 5.1, claims
(a)-(d)) and ``docs/high-order.md`` (Section 5.2) and were fixed before any run of the
paper's default. They read per-run *features* (window statistics of one estimator's
run, `hopfield_id.studies.sweep.features`): the same numbers come from a direct
replay and from a row of the sweep that builds the claims map, so a map cell and a direct
run at its settings are decided identically.

Every check returns a `ClaimCheck`: the verdict, the numbers behind it, and for a
claim that fails, which part failed and by what mechanism (with the measured number).
The mechanism labels are diagnostics, not part of the criteria:

* Section 5.1 — an estimate near a bound of the box for more than
  `WINDUP_FRACTION` of the samples is *wound up at the bound* (tanh saturated, its
  gain collapsed); otherwise one whose θ̂1 travelled more than `OSCILLATION_PATH`
  times the distance it had to go is *oscillating*, and one that did not reach the band
  while travelling less is *too slow* (gain too low for the excitation). Claim (b)
  itself measures oscillation directly: the amplitude of θ̂1's swing about its moving
  mean (`hopfield_id.studies.sweep.features.oscillation_amplitude`).
* Section 5.2 — a Taylor network that fails where the exact network at the same β and
  change passes fails by *truncation bias*; otherwise by slow convergence or oscillation,
  told apart in the same way by the total variation after the change. An inaccurate θ̂1
  while θ̂2 is itself off by more than 5 % of its jump is θ̂1 *compensating* θ̂2's error
  (θ1·x·exp(θ2·x) can be matched along a valley of (θ1, θ2)).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..errors import SettingError

__all__ = [
    "CONVERGENCE_FRACTION",
    "DEGRADATION_FACTOR",
    "FINAL_WINDOW",
    "MANIPULATOR_CRITERIA",
    "MANIPULATOR_WORDS",
    "METRIC_MEANINGS",
    "NONLIP_CRITERIA",
    "NONLIP_WORDS",
    "OSCILLATION_MEAN_PERIODS",
    "OSCILLATION_PATH",
    "OUTPUT_TOLERANCE",
    "PREDICTION_FACTOR",
    "SETTLING_FRACTION",
    "THETA1_TOLERANCE",
    "TRANSIENT",
    "WINDOW",
    "WINDUP_FRACTION",
    "ClaimCheck",
    "ManipulatorCriteria",
    "NonlipCriteria",
    "manipulator_claims",
    "manipulator_features",
    "nonlip_claims",
    "nonlip_features",
]

# -- Section 5.1 ---------------------------------------------------------------------------
#: The settling band of claim (a) as a fraction of the initial θ1 error.
SETTLING_FRACTION = 0.05
#: The "short transient during which all three estimators oscillate" [s] (claim (b)).
TRANSIENT = 5.0
#: Claim (b)'s moving mean spans this many periods of the input's slowest component.
OSCILLATION_MEAN_PERIODS = 1.0
#: The windows before and after the change that claim (c) compares [s].
WINDOW = 5.0
#: "Accurate" against "significant" prediction error (claim (d)): at least this factor.
PREDICTION_FACTOR = 2.0
#: Diagnostic only: travelling more than this many times the needed path is oscillating.
OSCILLATION_PATH = 2.0
#: Diagnostic only: an estimate near a bound of the box (within 2 % of its width) for
#: more than this fraction of the samples is wound up at the bound.
WINDUP_FRACTION = 0.1

# -- Section 5.2 ---------------------------------------------------------------------------
#: θ1 "quite accurate": RMS error over the last third of each segment within this
#: fraction of abs θ1.
THETA1_TOLERANCE = 0.05
#: θ2 "suffers from a degradation": θ̂2's RMS error relative to the step it recovers
#: from, in the span after the change, at least this factor above the same after the start.
DEGRADATION_FACTOR = 2.0
#: θ2 "finally converges": within this fraction of the θ2 jump over the last window.
CONVERGENCE_FRACTION = 0.05
#: The last window of the record for "finally" [s].
FINAL_WINDOW = 5.0
#: Output "not distinguishable": RMS prediction error within this fraction of RMS ẋ.
OUTPUT_TOLERANCE = 0.02


#: The paper's words for each claim of Section 5.1.
MANIPULATOR_WORDS = {
    "a": "the Hopfield network suddenly converges to the actual value … the gradient with "
         "k = 10 also converges, but … it has not reached the actual value when the "
         "parameter change at t = 15 sec occurs",
    "b": "the gradient estimator with k = 100 oscillates wildly … [the network's] "
         "oscillations are appropriately damped",
    "c": "After the load change, both gradient estimations are distorted, while the "
         "network is practically unaffected",
    "d": "The Hopfield network and the gradient with k = 100 both produce an accurate "
         "prediction, but the gradient with k = 10 accumulates significant error, mainly "
         "after the load change",
}
#: The paper's words for each claim of Section 5.2.
NONLIP_WORDS = {
    "theta1_accurate": "The estimation of θ1, which appears linearly in the model, is quite "
                       "accurate",
    "theta2_degrades": "the estimation of θ2 suffers from a degradation when this parameter "
                       "moves far from the nominal value",
    "theta2_converges": "although finally the estimation converges to the actual value",
    "output_indistinguishable": "predicted and actual output are not distinguishable, as "
                                "can be realized by the almost constantly null prediction "
                                "error",
}
#: The criteria in one line each (as in the docs), for reports.
MANIPULATOR_CRITERIA = {
    "a": "the network's θ̂1 settles into δ = 5 % of the initial θ1 error before 15 s; "
         "k = 10's does not",
    "b": "amplitude of θ̂1's oscillation about its moving mean (one period of the "
         "slowest input component) over [5, 15) s: network ≤ δ < k = 100",
    "c": "rise of the max θ1 error from [10, 15) to [15, 20) s: network ≤ δ, k = 10 and "
         "k = 100 > δ",
    "d": "∫abs(e)dt of network and k = 100 ≤ half of k = 10's; k = 10's mean abs e higher "
         "after 15 s than before",
}
NONLIP_CRITERIA = {
    "theta1_accurate": "RMS θ1 error over the last third of each segment ≤ 5 % of abs θ1",
    "theta2_degrades": "RMS θ2 error over the span L after the change, relative to the "
                       "jump, ≥ 2 × the same over the span L after the start, relative to "
                       "the initial error (L = min(tc, te − tc − 5 s))",
    "theta2_converges": "max abs θ2 error over the last 5 s ≤ 5 % of the θ2 jump",
    "output_indistinguishable": "RMS prediction error ≤ 2 % of the RMS of ẋ",
}


#: What each number a claim reports measures, in words, for reports that quote it.
METRIC_MEANINGS = {
    "band": "the settling band δ (5 % of θ1's initial error)",
    "hopfield_theta1_settling": "the time the network's θ̂1 settles within δ [s]",
    "k10_theta1_settling": "the time k = 10's θ̂1 settles within δ [s]",
    "hopfield_theta1_max_before": "the network's largest θ1 error in the 5 s before the "
                                  "change",
    "k10_theta1_max_before": "k = 10's largest θ1 error in the 5 s before the change",
    "k100_theta1_max_before": "k = 100's largest θ1 error in the 5 s before the change",
    "hopfield_theta1_tv_before": "the distance the network's θ̂1 travelled before the change",
    "hopfield_theta1_near_bound": "the share of samples the network's θ̂1 spent at a bound",
    "hopfield_theta1_oscillation": "the amplitude of the network's θ̂1 oscillation about "
                                   "its moving mean between the transient and the change",
    "k100_theta1_oscillation": "the amplitude of k = 100's θ̂1 oscillation about its moving "
                               "mean between the transient and the change",
    "oscillation_mean_window": "the span of the moving mean θ̂1 oscillates about [s]",
    "hopfield_theta1_rise": "how much the change raised the network's largest θ1 error",
    "k10_theta1_rise": "how much the change raised k = 10's largest θ1 error",
    "k100_theta1_rise": "how much the change raised k = 100's largest θ1 error",
    "hopfield_iae": "the network's integrated absolute prediction error ∫|e|dt",
    "k10_iae": "k = 10's integrated absolute prediction error ∫|e|dt",
    "k100_iae": "k = 100's integrated absolute prediction error ∫|e|dt",
    "k10_mean_abs_e_before": "k = 10's mean absolute prediction error before the change",
    "k10_mean_abs_e_after": "k = 10's mean absolute prediction error after the change",
    "theta1_relative_rms": "θ̂1's RMS error relative to θ1 in the last third of a segment",
    "measured_theta1_relative_rms": "θ̂1's RMS error relative to θ1 in the last third of a "
                                    "segment",
    "theta1_tolerance": "the tolerance on θ̂1's relative RMS error",
    "theta2_rms_before": "θ̂2's RMS error in the last third before the change",
    "theta2_rms_after": "θ̂2's RMS error in the last third after the change",
    "measured_theta2_rms_before": "θ̂2's RMS error in the last third before the change",
    "measured_theta2_rms_after": "θ̂2's RMS error in the last third after the change",
    "theta2_relative_rms_change": "θ̂2's RMS error over the span after the change, as a "
                                  "fraction of the θ2 jump",
    "measured_theta2_relative_rms_start": "θ̂2's RMS error over the span after the start, "
                                          "as a fraction of its initial error",
    "measured_theta2_relative_rms_change": "θ̂2's RMS error over the span after the "
                                           "change, as a fraction of the θ2 jump",
    "recovery_span": "the span after the start and after the change whose θ̂2 errors "
                     "are compared [s]",
    "degradation_factor": "the factor by which θ̂2's relative error must grow",
    "theta2_max_final": "θ̂2's largest error in the last 5 s",
    "measured_theta2_max_final": "θ̂2's largest error in the last 5 s",
    "theta2_band": "the convergence band (5 % of the θ2 jump)",
    "prediction_ratio": "the RMS prediction error as a fraction of the RMS of ẋ",
    "measured_prediction_ratio": "the RMS prediction error as a fraction of the RMS of ẋ",
    "output_tolerance": "the tolerance on the relative prediction error",
}


@dataclass(frozen=True)
class ClaimCheck:
    """The verdict on one claim.

    Attributes
    ----------
    holds : bool
    metrics : dict of str to float
        The measured numbers and thresholds the verdict compares.
    failures : tuple of (str, str, float, str)
        For each part of the claim that fails: a mechanism label, the name and value of
        the number that shows it, and a sentence with the numbers.
    """

    holds: bool
    metrics: dict[str, float]
    failures: tuple[tuple[str, str, float, str], ...] = field(default=())


def _f(x: float) -> str:
    return "never" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3g}"


# ------------------------------------------------------------------------------ Section 5.1
@dataclass(frozen=True)
class ManipulatorCriteria:
    """The constants of the Section 5.1 criteria for one experiment setting.

    Attributes
    ----------
    change_time : float
        t_c, the load change [s].
    initial_error : float
        abs θ̃1(0), the distance θ̂1 has to travel at the start.
    mean_window : float
        W, the span [s] of the moving mean claim (b) measures θ̂1's oscillation about:
        `OSCILLATION_MEAN_PERIODS` periods of the input's slowest component, so every
        input component completes a cycle inside it (`hopfield_id.paper.manipulator.criteria`).
    """

    change_time: float
    initial_error: float
    mean_window: float

    @property
    def band(self) -> float:
        """δ, the settling band of claims (a) and (c)."""
        return SETTLING_FRACTION * self.initial_error


def manipulator_features(crit: ManipulatorCriteria) -> dict[str, dict[str, Any]]:
    """The per-run features every Section 5.1 claim reads (same for every estimator)."""
    tc = crit.change_time
    p = "theta1"
    return {
        "theta1_settling": {"type": "settling", "parameter": p, "band": crit.band,
                            "end": tc},
        "theta1_tv_before": {"type": "total_variation", "parameter": p, "end": tc},
        "theta1_near_bound_before": {"type": "near_bound", "parameter": p, "end": tc},
        "theta1_oscillation": {"type": "oscillation", "parameter": p,
                               "mean_window": crit.mean_window, "start": TRANSIENT,
                               "end": tc},
        "theta1_max_before": {"type": "max_abs_error", "parameter": p,
                              "start": tc - WINDOW, "end": tc},
        "theta1_max_after": {"type": "max_abs_error", "parameter": p, "start": tc,
                             "end": tc + WINDOW},
        "iae": {"type": "iae"},
        "mean_abs_e_before": {"type": "mean_abs_prediction", "end": tc},
        "mean_abs_e_after": {"type": "mean_abs_prediction", "start": tc},
    }


def _settled(x: float) -> bool:
    return not math.isnan(x)


def manipulator_claims(features: Mapping[str, Mapping[str, float]],
                       crit: ManipulatorCriteria) -> dict[str, ClaimCheck]:
    """Claims (a)-(d) of Section 5.1 from the features of the three estimators.

    Parameters
    ----------
    features : mapping
        ``features["hopfield"]``, ``["k10"]`` and ``["k100"]``: each run's
        `manipulator_features` (``theta1_near_bound_before`` is read for the
        network only).
    crit : ManipulatorCriteria
    """
    h, g10, g100 = features["hopfield"], features["k10"], features["k100"]
    band, path = crit.band, crit.initial_error

    # (a) the network settles into the band before the change; k = 10 does not.
    fails: list[tuple[str, str, float, str]] = []
    if not _settled(h["theta1_settling"]):
        err = h["theta1_max_before"]
        tv = h["theta1_tv_before"]
        near = h["theta1_near_bound_before"]
        if near > WINDUP_FRACTION:
            fails.append(("network wound up at the bound", "hopfield_theta1_near_bound",
                          near,
                          f"the network's θ̂1 spends {near:.0%} of the time before the change "
                          f"at a bound of the box (tanh saturated, gain collapsed) and is "
                          f"still {_f(err)} from θ1 (> δ = {_f(band)})"))
        elif tv > OSCILLATION_PATH * path:
            fails.append(("network oscillates", "hopfield_theta1_tv_before", tv,
                          f"the network's θ̂1 has not settled by {crit.change_time:g} s: it "
                          f"travelled {_f(tv)} against the {_f(path)} it had to go, error up "
                          f"to {_f(err)} > δ = {_f(band)} in the last {WINDOW:g} s"))
        else:
            fails.append(("network too slow", "hopfield_theta1_max_before", err,
                          f"the network's θ̂1 is still {_f(err)} from θ1 (> δ = {_f(band)}) "
                          f"in the last {WINDOW:g} s before the change, having travelled "
                          f"{_f(tv)} of {_f(path)}: gain too low"))
    if _settled(g10["theta1_settling"]):
        fails.append(("k = 10 converges before the change", "k10_theta1_settling",
                      g10["theta1_settling"],
                      f"k = 10 itself settles into δ at t = {_f(g10['theta1_settling'])} s"))
    a = ClaimCheck(not fails, {"band": band,
                               "hopfield_theta1_settling": h["theta1_settling"],
                               "k10_theta1_settling": g10["theta1_settling"],
                               "hopfield_theta1_max_before": h["theta1_max_before"],
                               "hopfield_theta1_tv_before": h["theta1_tv_before"],
                               "hopfield_theta1_near_bound": h["theta1_near_bound_before"]},
                   tuple(fails))

    # (b) between the transient and the change, k = 100's θ̂1 swings about its moving
    # mean by more than the settling band δ ("oscillates wildly": an estimate swinging by
    # more than δ cannot settle in the sense of claim (a)), the network's by at most δ
    # ("appropriately damped": its swing keeps it inside the band).
    osc_h, osc100 = h["theta1_oscillation"], g100["theta1_oscillation"]
    span = (f"about its {crit.mean_window:g} s moving mean over [{TRANSIENT:g}, "
            f"{crit.change_time:g}) s")
    fails = []
    if math.isnan(osc_h) or math.isnan(osc100):
        fails.append(("record too short", "hopfield_theta1_oscillation", math.nan,
                      f"[{TRANSIENT:g}, {crit.change_time:g}) s is shorter than the "
                      f"{crit.mean_window:g} s moving mean: no oscillation can be measured"))
    else:
        if not osc_h <= band:
            fails.append(("network oscillates", "hopfield_theta1_oscillation", osc_h,
                          f"the network's θ̂1 oscillates with amplitude {_f(osc_h)} {span}, "
                          f"more than δ = {_f(band)} (k = 100's {_f(osc100)})"))
        if not osc100 > band:
            fails.append(("k = 100 does not oscillate", "k100_theta1_oscillation", osc100,
                          f"k = 100's θ̂1 oscillates with amplitude only {_f(osc100)} {span}, "
                          f"not more than δ = {_f(band)} (the network's {_f(osc_h)})"))
    b = ClaimCheck(not fails, {"band": band, "hopfield_theta1_oscillation": osc_h,
                               "k100_theta1_oscillation": osc100,
                               "oscillation_mean_window": crit.mean_window}, tuple(fails))

    # (c) the change raises the network's θ1 error envelope by at most δ, both gradient
    # estimators' by more.
    rise = {k: f["theta1_max_after"] - f["theta1_max_before"]
            for k, f in (("hopfield", h), ("k10", g10), ("k100", g100))}
    fails = []
    if not rise["hopfield"] <= band:
        fails.append(("network distorted by the change", "hopfield_theta1_rise",
                      rise["hopfield"],
                      f"the change raises the network's θ1 error by {_f(rise['hopfield'])} "
                      f"> δ = {_f(band)} (the shared prediction error drags θ̂1 while θ̂2, "
                      "θ̂3 re-converge)"))
    for k, label, f in (("k10", "k = 10", g10), ("k100", "k = 100", g100)):
        if not rise[k] > band:
            text = (f"{label}'s largest θ1 error is {_f(f['theta1_max_before'])} in the "
                    f"{WINDOW:g} s before the change and {_f(f['theta1_max_after'])} in the "
                    f"{WINDOW:g} s after: a rise of {_f(rise[k])}, not more than "
                    f"δ = {_f(band)}")
            if f["theta1_max_before"] > band:
                # Its error had not settled: there is no level for the change to distort.
                fails.append((f"{label} not settled before the change",
                              f"{k}_theta1_max_before", f["theta1_max_before"], text))
            else:
                fails.append((f"{label} not distorted", f"{k}_theta1_rise", rise[k], text))
    c = ClaimCheck(not fails, {"band": band, **{f"{k}_theta1_rise": v
                                                for k, v in rise.items()}}, tuple(fails))

    # (d) network and k = 100 within half of k = 10's integral; k = 10 accumulates faster
    # after the change.
    iae = {k: f["iae"] for k, f in (("hopfield", h), ("k10", g10), ("k100", g100))}
    limit = iae["k10"] / PREDICTION_FACTOR
    before, after = g10["mean_abs_e_before"], g10["mean_abs_e_after"]
    fails = []
    for k, label in (("hopfield", "network"), ("k100", "k = 100")):
        if not iae[k] <= limit:
            fails.append((f"{label} prediction not accurate", f"{k}_iae", iae[k],
                          f"∫abs(e)dt of the {label} is {_f(iae[k])}, more than half of "
                          f"k = 10's {_f(iae['k10'])}"))
    if not after > before:
        fails.append(("k = 10 error mostly before the change", "k10_mean_abs_e_after", after,
                      f"k = 10's mean abs e is {_f(after)} after the change against "
                      f"{_f(before)} before"))
    d = ClaimCheck(not fails, {**{f"{k}_iae": v for k, v in iae.items()},
                               "k10_mean_abs_e_before": before,
                               "k10_mean_abs_e_after": after}, tuple(fails))
    return {"a": a, "b": b, "c": c, "d": d}


# ------------------------------------------------------------------------------ Section 5.2
@dataclass(frozen=True)
class NonlipCriteria:
    """The constants of the Section 5.2 criteria for one experiment setting.

    Attributes
    ----------
    change_time, t_end : float
        The change and the end of the record [s].
    theta_before, theta_after : tuple of float
        The true parameters of the two segments.
    theta_start : tuple of float
        Where the estimates start (the nominal values; diagnostics only).
    """

    change_time: float
    t_end: float
    theta_before: tuple[float, ...]
    theta_after: tuple[float, ...]
    theta_start: tuple[float, ...] = (0.0, 0.0)

    @property
    def theta2_jump(self) -> float:
        """abs(θ2 after − θ2 before)."""
        return abs(self.theta_after[1] - self.theta_before[1])

    @property
    def theta2_start_error(self) -> float:
        """abs(θ2 before − where θ̂2 starts): the step θ̂2 recovers from at t = 0."""
        return abs(self.theta_before[1] - self.theta_start[1])

    @property
    def windows(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The last third of the segment before and after the change."""
        tc, te = self.change_time, self.t_end
        return (tc * 2.0 / 3.0, tc), (tc + (te - tc) * 2.0 / 3.0, math.inf)

    @property
    def recovery_span(self) -> float:
        """L = min(tc, te − tc − `FINAL_WINDOW`): the span after each step (the start,
        the change) over which "θ2 degrades" compares θ̂2's errors. As long as the first
        segment, and ending before the final window of "finally converges"."""
        return min(self.change_time, self.t_end - self.change_time - FINAL_WINDOW)

    @property
    def degradation_windows(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """[0, L) after the start and [tc, tc + L) after the change (`recovery_span`)."""
        tc, span = self.change_time, self.recovery_span
        return (0.0, span), (tc, tc + span)

    @property
    def final_window(self) -> tuple[float, float]:
        """[te − `FINAL_WINDOW`, end of the record): where θ̂2 must have converged. It
        starts at or after the end of the second degradation window."""
        return self.t_end - FINAL_WINDOW, math.inf


def nonlip_features(crit: NonlipCriteria) -> dict[str, dict[str, Any]]:
    """The per-run features every Section 5.2 claim reads.

    Raises
    ------
    SettingError
        The record leaves no span for "degrades" before the final window
        (``t_end − change_time <= FINAL_WINDOW``).
    """
    if not crit.recovery_span > 0.0:
        raise SettingError(f"Section 5.2's record ends {crit.t_end - crit.change_time:g} s "
                           f"after the change: it needs more than the final {FINAL_WINDOW:g} s "
                           "window; lengthen t_end")
    (b0, b1), (a0, _) = crit.windows
    (s0, s1), (c0, c1) = crit.degradation_windows
    out: dict[str, dict[str, Any]] = {}
    for p in ("theta1", "theta2"):
        out[f"{p}_rms_before"] = {"type": "rms_error", "parameter": p, "start": b0, "end": b1}
        out[f"{p}_rms_after"] = {"type": "rms_error", "parameter": p, "start": a0}
        out[f"{p}_tv_after"] = {"type": "total_variation", "parameter": p,
                                "start": crit.change_time}
    out["theta2_rms_after_start"] = {"type": "rms_error", "parameter": "theta2",
                                     "start": s0, "end": s1}
    out["theta2_rms_after_change"] = {"type": "rms_error", "parameter": "theta2",
                                      "start": c0, "end": c1}
    out["theta2_max_final"] = {"type": "max_abs_error", "parameter": "theta2",
                               "start": crit.final_window[0]}
    out["prediction_rms"] = {"type": "prediction_rms"}
    out["xdot_rms"] = {"type": "signal_rms", "signal": "xdot"}
    return out


def _slow_or_oscillating(f: Mapping[str, float], p: str, path: float) -> str:
    return ("oscillation" if f[f"{p}_tv_after"] > OSCILLATION_PATH * max(path, 1e-12)
            else "slow convergence")


def nonlip_claims(features: Mapping[str, float], crit: NonlipCriteria, *,
                  exact: Mapping[str, float] | None = None) -> dict[str, ClaimCheck]:
    """The claims of Section 5.2 for one network run.

    Parameters
    ----------
    features : mapping
        The run's `nonlip_features`.
    crit : NonlipCriteria
    exact : mapping, optional
        The exact network's features at the same β and change: a failure the exact
        network does not share is attributed to truncation bias. None for the exact
        network itself (or when not available).
    """
    f = features
    th_b, th_a = crit.theta_before, crit.theta_after
    exact_checks = nonlip_claims(exact, crit) if exact is not None else None

    def cause(key: str, p: str, path: float, number: str, value: float,
              text: str) -> tuple[str, str, float, str]:
        if exact_checks is not None and exact_checks[key].holds:
            return ("truncation bias", number, value,
                    text + " while the exact network at the same β passes ("
                    + ", ".join(f"{METRIC_MEANINGS.get(k, k)} {_f(v)}"
                                for k, v in exact_checks[key].metrics.items()
                                if k.startswith("measured")) + ")")
        return (_slow_or_oscillating(f, p, path), number, value,
                text + f" (θ̂{p[-1]} varies by {_f(f[f'{p}_tv_after'])} after the change "
                f"against a jump of {_f(path)})")

    # theta1 quite accurate
    rel = max(f["theta1_rms_before"] / abs(th_b[0]), f["theta1_rms_after"] / abs(th_a[0]))
    ok = rel <= THETA1_TOLERANCE
    text = f"θ̂1's relative RMS error in the last thirds is {rel:.2%} > {THETA1_TOLERANCE:.0%}"
    why = cause("theta1_accurate", "theta1", abs(th_a[0] - th_b[0]), "theta1_relative_rms",
                rel, text)
    e2 = max(f["theta2_rms_before"], f["theta2_rms_after"])
    if why[0] != "truncation bias" and e2 > CONVERGENCE_FRACTION * crit.theta2_jump:
        # θ1 and θ2 enter as θ1·x·exp(θ2·x): a wrong θ̂2 is partly absorbed by θ̂1.
        why = ("θ1 compensates θ2's error", "theta1_relative_rms", rel,
               text + f", while θ̂2 is off by up to {_f(e2)} RMS in the same windows (θ1 and "
               "θ2 enter as θ1·x·exp(θ2·x), so θ̂1 absorbs part of θ̂2's error)")
    t1 = ClaimCheck(ok, {"measured_theta1_relative_rms": rel,
                         "theta1_tolerance": THETA1_TOLERANCE}, () if ok else (why,))

    # theta2 degrades after the change: over the same span L after each step, θ̂2's RMS
    # error as a fraction of the step it recovers from. Relative, because a linear
    # estimator's error scales with its step: an absolute comparison would call any jump
    # larger than twice the initial error a degradation.
    span = crit.recovery_span
    start2, jump = crit.theta2_start_error, crit.theta2_jump
    r_start = f["theta2_rms_after_start"] / start2 if start2 > 0 else math.nan
    r_change = f["theta2_rms_after_change"] / jump if jump > 0 else math.nan
    ok = r_change >= DEGRADATION_FACTOR * r_start
    if math.isnan(r_start) or math.isnan(r_change):
        why2 = ("no step to recover from", "theta2_relative_rms_change", r_change,
                f"θ̂2 starts at θ2 or θ2 does not change (initial error {_f(start2)}, jump "
                f"{_f(jump)}): there is no recovery to compare")
    else:
        why2 = ("no degradation", "theta2_relative_rms_change", r_change,
                f"over the {span:g} s after the change θ̂2's RMS error is {r_change:.3g} of "
                f"the jump {_f(jump)}, against {r_start:.3g} of the initial error "
                f"{_f(start2)} over the {span:g} s after the start (less than "
                f"{DEGRADATION_FACTOR:g}×)")
    t2 = ClaimCheck(ok, {"measured_theta2_relative_rms_start": r_start,
                         "measured_theta2_relative_rms_change": r_change,
                         "recovery_span": span,
                         "degradation_factor": DEGRADATION_FACTOR}, () if ok else (why2,))

    # theta2 finally converges
    limit = CONVERGENCE_FRACTION * jump
    fin = f["theta2_max_final"]
    ok = fin <= limit
    t3 = ClaimCheck(ok, {"measured_theta2_max_final": fin, "theta2_band": limit},
                    () if ok else (cause("theta2_converges", "theta2", jump,
                                         "theta2_max_final", fin,
                                         f"θ̂2 is up to {_f(fin)} from θ2 in the last "
                                         f"{FINAL_WINDOW:g} s (> {_f(limit)}, 5 % of the "
                                         f"jump {_f(jump)})"),))

    # predicted output indistinguishable
    ratio = f["prediction_rms"] / f["xdot_rms"]
    ok = ratio <= OUTPUT_TOLERANCE
    t4 = ClaimCheck(ok, {"measured_prediction_ratio": ratio,
                         "output_tolerance": OUTPUT_TOLERANCE},
                    () if ok else (cause("output_indistinguishable", "theta2", jump,
                                         "prediction_ratio", ratio,
                                         f"the RMS prediction error is {ratio:.2%} of the "
                                         f"RMS of ẋ (> {OUTPUT_TOLERANCE:.0%})"),))
    return {"theta1_accurate": t1, "theta2_degrades": t2, "theta2_converges": t3,
            "output_indistinguishable": t4}
