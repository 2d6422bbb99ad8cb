r"""``hopfield-id example panda``: every base parameter and friction of a Franka Panda online,
with a payload grasped mid-run. The outputs are `hopfield_id.report.robots`.

The experiment is [`PandaSetup`][hopfield_id.studies.robot_scenarios.PandaSetup] (its docs list
every choice). One simulated run is measured twice, noise free and with 1 % torque noise,
and every estimator of `ESTIMATORS_COMPARED` is replayed over both records
([`replay`][hopfield_id.simulation.replay]); the final estimates predict the torques of a
separate validation run.

**Regression.** Joint $j$'s equation is divided by $s_j$, its RMS measured
torque over the record ([`robot_record`][hopfield_id.simulation.robot_record.robot_record],
``torque_scale``): with noise of 1 % of each joint's RMS torque this is the weighting of the
best linear unbiased estimate, and it puts the wrist's equations (RMS torque 2 N m) on the
scale of the shoulder's (27 N m). Rows of joints stuck by stiction are zero-weighted.

**Estimator settings** (by rules, stated here, none tuned to the targets; the estimators are
designed once for the 1 % case, from the regressors of its record, and run unchanged on
both records). $T_s$ is the sample period, $d$ the box half widths,
$\hat R = \tfrac1K\sum_k A_k^\top A_k$ (regressors only), $m = 7$,
$T_w = 5$ s the window in which the payload must be found.

* All start at the model's nominal values moved into the middle half of the box
  ([`start_inside`][hopfield_id.studies.robot_scenarios.start_inside]; the URDF's viscous friction
  sits
  at the edge of its box, where the network's gain has collapsed).
* **Hopfield network**, $\beta$ from the misadjustment (derivation): near the box
  centre the network is the gradient flow $\dot s = -\beta^{-1} D A^\top(ADs - y)$;
  under white output noise of variance $\sigma^2$ its stationary parameter error has
  covariance $\sigma^2 T_s/(2\beta)\,I$ in box coordinates, so the excess prediction
  error is $M = T_s\,\mathrm{tr}(D\hat RD)/(2\beta m)$ of the noise power. We take
  $M = 0.1$ (the customary 10 % of adaptive filtering, Widrow and Stearns):
  $\beta = T_s\,\mathrm{tr}(D\hat RD)/(2Mm)$. This uses the whole spectrum of
  $D\hat RD$, not its smallest eigenvalue: the box widths of the base parameters
  differ by a factor 400 and $D\hat RD$ has a condition number near $10^6$, so a
  $\beta$ that made the weakest direction settle in $T_w$ would run the strongest
  at $10^6/T_w$ per second and pass the noise through unfiltered. The price, measured
  and reported: weakly excited directions converge slowly.
* **Gradient law**, gain-matched to the network near the centre: $k_j = d_j^2/(2\beta)$.
* **RLS**, forgetting memory $T_w/5 = 1$ s ($\lambda = 1 - T_s/1\,\mathrm s$; the
  data before a change weigh $e^{-5}$ after $T_w$), $P_0 = \mathrm{diag}(d^2)
  /\sigma^2$ (prior standard deviation the box half width, $\sigma$ = 1 % in the scaled
  equations), trace bound $10\,\mathrm{tr}\,P_0$.
* **Kalman filter**, random-walk parameters: $R_2 = \sigma^2$,
  $P_0 = \mathrm{diag}(d^2)$, $R_1 = \mathrm{diag}((0.1\,d)^2)\,T_s/T_w$ (within
  $T_w$ each parameter may drift by a tenth of its box half width, one standard
  deviation).
* **recommended**: its comparison settings.

**Metrics.** Validation: the final estimate predicts the validation run's torques at the
samples where no joint is stuck (the model cannot predict a stiction torque); per joint,
the RMS error relative to the joint's RMS torque (target 2 %, noise free) and, at 1 % noise,
relative to the *noise floor*, the RMS error of the true parameters against the same noisy
torques (target 1.2). Payload: $\hat m_p(t)$ =
``payload_from_base_change`` $(\hat\theta(t) - \hat\theta(t_c))$ (mass component), the
estimate at $t_c$ being the last one made from data before the grasp; target: within 5 %
of the true mass from $t_c + 5$ s on. Per-sample cost: the compiled replay here;
regressor plus ``update()`` in ``benchmarks/robot_bench.py`` (target 50 µs).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..data.record import Record
from ..estimators import Gradient, Hopfield, KalmanFilter, RecursiveLeastSquares
from ..estimators.registry import ESTIMATORS, Problem
from ..progress import tracking
from ..simulation.estimation import replay
from ..simulation.robot_record import robot_record
from .diagnostics import Diagnostics, diagnose
from .robot_scenarios import PandaSetup, start_inside

__all__ = [
    "BETA_FACTORS",
    "ESTIMATORS_COMPARED",
    "TARGETS",
    "PandaDesign",
    "design_estimators",
    "estimator_names",
    "payload_mass_track",
    "run_panda",
]

#: The estimators of ``example panda``, in the order of the report: the recommended bounded
#: estimator, the paper's Hopfield network, RLS, the Kalman filter and the paper's gradient
#: law.
ESTIMATORS_COMPARED: tuple[str, ...] = ("recommended", "hopfield", "rls", "kf", "gradient")

#: The issue's targets: validation torque error per joint (relative, noise free), the same
#: against the noise floor at 1 % noise, payload mass error within a window after the grasp,
#: regressor plus update per sample.
TARGETS: dict[str, float] = {
    "validation_relative": 0.02,
    "validation_floor_ratio": 1.2,
    "payload_mass_relative": 0.05,
    "payload_seconds": 5.0,
    "us_per_sample": 50.0,
}

#: Noise levels of the two records: label -> relative torque noise (fraction of the setup's).
LEVELS = ("noise_free", "noise_1pct")


def estimator_names() -> tuple[str, ...]:
    """`ESTIMATORS_COMPARED` that the registry has (``recommended`` may be missing)."""
    return tuple(n for n in ESTIMATORS_COMPARED if n in ESTIMATORS)


@dataclass(frozen=True)
class PandaDesign:
    """The constants of the estimator rules (module docs).

    Attributes
    ----------
    misadjustment : float
        $M$ of the Hopfield network's $\\beta$ rule.
    memory_fraction : float
        RLS memory as a fraction of the tracking window.
    drift_fraction : float
        Kalman filter: random-walk standard deviation over the window, in box half widths.
    bound_factor : float
        RLS trace bound in multiples of $\\mathrm{tr}\\,P_0$.
    start_fraction : float
        Start within this middle fraction of every box.
    """

    misadjustment: float = 0.1
    memory_fraction: float = 0.2
    drift_fraction: float = 0.1
    bound_factor: float = 10.0
    start_fraction: float = 0.5


def design_estimators(record: Record, setup: PandaSetup, design: PandaDesign | None = None,
                      names: tuple[str, ...] | None = None) -> tuple[dict[str, Any],
                                                                    dict[str, Any]]:
    """The estimators of the example and the numbers behind their settings.

    Parameters
    ----------
    record : Record
        The record whose regressors set $\\hat R$ (the 1 % record).
    setup : PandaSetup
    design : PandaDesign, optional
    names : tuple of str, optional
        Which (default [`estimator_names`][hopfield_id.studies.robot_example.estimator_names]).

    Returns
    -------
    estimators : dict of str to estimator
    numbers : dict
        $\\mathrm{tr}(D\\hat RD)$, its extreme eigenvalues, $\\beta$ and the other
        settings, JSON-serialisable.
    """
    rule = design or PandaDesign()
    model = record.model
    assert record.regression is not None
    A = record.regression.A
    box = model.box
    d = box.half_width
    ts = record.sample_period
    m = A.shape[1]
    R = np.einsum("kmi,kmj->ij", A, A) / A.shape[0]
    DRD = d[:, None] * R * d[None, :]
    ev = np.linalg.eigvalsh(DRD)
    trace = float(np.trace(DRD))
    beta = ts * trace / (2 * rule.misadjustment * m)
    sigma = setup.torque_noise
    window = setup.tracking_window
    memory = rule.memory_fraction * window
    lam = 1.0 - ts / memory
    p0_rls = d**2 / sigma**2
    r1 = (rule.drift_fraction * d) ** 2 * ts / window
    theta0 = start_inside(model, rule.start_fraction)
    built: dict[str, Any] = {
        "hopfield": Hopfield(beta=beta, lower=box.lower, upper=box.upper, theta0=theta0,
                             label="hopfield"),
        "rls": RecursiveLeastSquares(forgetting_factor=lam, initial_covariance=p0_rls,
                                     covariance_bound=rule.bound_factor * float(p0_rls.sum()),
                                     theta0=theta0, label="rls"),
        "kf": KalmanFilter(process_noise=r1, measurement_noise=sigma**2, initial_covariance=d**2,
                           theta0=theta0, label="kf"),
        "gradient": Gradient(gain=d**2 / (2 * beta), theta0=theta0, label="gradient"),
    }
    chosen = names if names is not None else estimator_names()
    out = {}
    for name in chosen:
        if name in built:
            out[name] = built[name]
        else:  # e.g. "recommended": the registry's comparison settings
            problem = Problem(model=model, lower=box.lower, upper=box.upper, theta0=theta0,
                              sample_period=ts)
            out[name] = ESTIMATORS[name].build(problem)
    numbers = {
        "trace_DRD": trace, "eigenvalue_min_DRD": float(ev[0]),
        "eigenvalue_max_DRD": float(ev[-1]), "condition_number_DRD": float(ev[-1] / ev[0]),
        "condition_number_column_normalised": _column_normalised_cond(R),
        "beta": beta, "beta_rule": f"Ts tr(D R D) / (2 M m), M = {rule.misadjustment:g}",
        "fastest_mode_per_sample": float(ev[-1] * ts / beta),
        "slowest_mode_time_constant_s": float(beta / ev[0]),
        "gradient_gain_rule": "d^2 / (2 beta) (gain-matched at the box centre)",
        "rls_forgetting_factor": lam, "rls_memory_s": memory,
        "rls_initial_covariance_rule": "d^2 / sigma^2",
        "kf_measurement_noise": sigma**2,
        "kf_process_noise_rule": f"({rule.drift_fraction:g} d)^2 Ts / {window:g} s",
        "design_noise": sigma, "start_rule": f"nominal moved into the middle "
                                              f"{rule.start_fraction:g} of each box",
        "settings": {name: est.hyperparameters() for name, est in out.items()},
    }
    return out, numbers


def _column_normalised_cond(R: np.ndarray) -> float:
    c = np.sqrt(np.diag(R))
    c = np.where(c > 0, c, 1.0)
    return float(np.linalg.cond(R / np.outer(c, c)))


def payload_mass_track(model: Any, theta: np.ndarray, t: np.ndarray, change_time: float
                       ) -> tuple[int, np.ndarray]:
    """Payload mass recovered from the change of the estimates since the grasp.

    Returns the index $k_c$ of the first sample at or after ``change_time`` and
    $\\hat m_p(t_k)$ for $k \\ge k_c$: the mass component of
    ``model.payload_from_base_change(theta[k] - theta[k_c])``. Row $k_c$ of a run is
    the estimate made from the samples before the grasp only.
    """
    kc = int(np.searchsorted(t, change_time - 1e-12))
    mass = model.payload_from_base_change(theta[kc:] - theta[kc])[:, 0]
    return kc, mass


def _settling(t: np.ndarray, value: np.ndarray, target: float, tol: float) -> float | None:
    """Seconds from ``t[0]`` until ``value`` stays within ``tol`` (relative) of ``target``
    to the end; None if it is outside at the last sample (not settled)."""
    bad = np.flatnonzero(np.abs(value - target) > tol * abs(target))
    if bad.size == 0:
        return 0.0
    if bad[-1] == value.size - 1:
        return None
    return float(t[bad[-1] + 1] - t[0])


def _settled_within(settling: float | None, seconds: float) -> bool:
    return settling is not None and settling <= seconds


def _joint_rms(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return np.array([math.sqrt(float(np.mean(x[mask[:, j], j] ** 2)))
                     for j in range(x.shape[1])])


def run_panda(*, quick: bool = False, setup: PandaSetup | None = None,
              progress: Any = None, diagnostics: bool = True) -> dict[str, Any]:
    """Run the example (module docs).

    Parameters
    ----------
    quick : bool
        The setup's quick version (12 s at 500 Hz, for tests).
    setup : PandaSetup, optional
        Another setup (default [`PandaSetup`][hopfield_id.studies.robot_scenarios.PandaSetup]).
    progress : bool, text stream or Progress, optional
        Report progress ([`hopfield_id.progress.tracking`][]).
    diagnostics : bool
        Compute the identifiability and uncertainty diagnostics of the 1 % record.
        Without ``quick``, the summary also holds ``beta_sweep``: the Hopfield network at
        `BETA_FACTORS` times the rule's $\beta$, evidence that the rule is not
        what misses the targets.

    Returns
    -------
    dict
        ``summary`` (the JSON content), ``setup``, ``model``, ``records`` and ``results`` by
        noise level ([`EstimationResult`][hopfield_id.simulation.EstimationResult]), ``estimators``,
        ``validation`` (times, exact and measured torques, predictions by level and
        estimator, the consistent-sample mask), ``payload`` (mass tracks), ``errors``
        (box-normalised parameter error over time) and ``diagnostics``.
    """
    cfg = setup if setup is not None else PandaSetup()
    cfg = cfg.quick() if quick else cfg
    names = estimator_names()
    evidence = not quick and "hopfield" in names
    steps = 6 + 2 * len(names) + (1 if diagnostics else 0) + (1 if evidence else 0)
    with tracking(progress, steps, "example panda") as bar:
        return _run(cfg, names, diagnostics, evidence, bar)


def _run(cfg: PandaSetup, names: tuple[str, ...], diagnostics: bool, evidence: bool,
         bar: Any) -> dict[str, Any]:
    bar.set_note("building the Panda model (base parameters)")
    model = cfg.model()
    bar.update(1, "optimising the exciting trajectory")
    ex = cfg.excitation()
    vex = cfg.validation_excitation()
    bar.update(1, "simulating the estimation run")
    run = cfg.run()
    bar.update(1, "simulating the validation run")
    vrun = cfg.validation_run()
    bar.update(1, "regressors")
    noisy_run = run.with_noise(cfg.noise(seed=1))
    scale = np.sqrt(np.mean(noisy_run.tau_measured**2, axis=0))
    t0 = time.perf_counter()
    model.regressors(run.q, run.qd, run.qdd)
    regressor_us = 1e6 * (time.perf_counter() - t0) / len(run.t)
    records = {"noise_1pct": robot_record(noisy_run, model, torque_scale=scale),
               "noise_free": robot_record(run, model, torque_scale=scale)}
    estimators, numbers = design_estimators(records["noise_1pct"], cfg, names=names)
    results = {}
    run_us: dict[str, float] = {}
    for level in LEVELS:
        rec = records[level]
        assert rec.regression is not None
        out = {}
        for name, est in estimators.items():
            bar.set_note(f"{level}: {name}")
            t1 = time.perf_counter()
            out[name] = replay({name: est}, rec).estimates[name]
            if level == "noise_1pct":  # the second replay: compiled and cached by now
                run_us[name] = 1e6 * (time.perf_counter() - t1) / len(rec)
            bar.update(1)
        results[level] = out
    bar.update(1, "validation")
    summary, extras = _evaluate(cfg, model, ex, vex, run, vrun, records, results, estimators,
                                numbers, regressor_us, run_us)
    if evidence:
        bar.set_note("beta sweep (evidence)")
        summary["beta_sweep"] = _beta_sweep(cfg, model, vrun, records, estimators["hopfield"],
                                            numbers["beta"])
        bar.update(1)
    diag: Diagnostics | None = None
    if diagnostics:
        bar.set_note("identifiability and uncertainty")
        diag = diagnose(records["noise_1pct"], results["noise_1pct"], estimators, warn=False)
        bar.update(1)
    bar.update(1)
    return {"summary": summary, "setup": cfg, "model": model, "records": records,
            "results": results, "estimators": estimators, "diagnostics": diag, **extras}


#: Multiples of the rule's beta run as evidence (``summary["beta_sweep"]``, full run only).
BETA_FACTORS = (1e-2, 0.1, 1.0, 10.0, 100.0, 1000.0)


def _beta_sweep(cfg: PandaSetup, model: Any, vrun: Any, records: dict[str, Record],
                hopfield: Any, beta: float) -> list[dict[str, Any]]:
    """The Hopfield network at other betas: worst validation error (noise free), worst ratio
    to the noise floor (1 %) and the payload mass settling time, per beta."""
    Yv = model.regressors(vrun.q, vrun.qd, vrun.qdd)
    ok = ~vrun.stuck
    rms = _joint_rms(vrun.tau, ok)
    tau_noisy = vrun.with_noise(cfg.noise(seed=2)).tau_measured
    floor = _joint_rms(Yv @ model.to_base(vrun.theta_full[-1]) - tau_noisy, ok)
    out = []
    for factor in BETA_FACTORS:
        est = hopfield.replace(beta=beta * factor)
        row: dict[str, Any] = {"factor": factor, "beta": beta * factor}
        for level in LEVELS:
            rec = records[level]
            assert rec.regression is not None
            r = est.run(rec.regression.A, rec.regression.y, rec.sample_period)
            pred = Yv @ est.theta(r.final_state)
            kc, mass = payload_mass_track(model, r.theta, rec.t, cfg.payload_time)
            settle = _settling(rec.t[kc:], mass, cfg.payload_mass,
                               TARGETS["payload_mass_relative"])
            if level == "noise_free":
                row["validation_relative_error_max"] = float(
                    (_joint_rms(pred - vrun.tau, ok) / rms).max())
            else:
                row["validation_floor_ratio_max"] = float(
                    (_joint_rms(pred - tau_noisy, ok) / floor).max())
            row[f"payload_mass_settling_s_{level}"] = settle
        out.append(row)
    return out


def _evaluate(cfg: PandaSetup, model: Any, ex: Any, vex: Any, run: Any, vrun: Any,
              records: dict[str, Record], results: dict[str, dict[str, Any]],
              estimators: dict[str, Any], numbers: dict[str, Any], regressor_us: float,
              run_us: dict[str, float]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Validation, payload and parameter-error metrics, and the summary."""
    # Validation: torques of the exact run, and the same measured with 1 % noise (its own
    # seed); only samples where no joint is stuck (the model has no stiction torque).
    Yv = model.regressors(vrun.q, vrun.qd, vrun.qdd)
    ok = ~vrun.stuck
    tau = vrun.tau
    tau_noisy = vrun.with_noise(cfg.noise(seed=2)).tau_measured
    theta_v = model.to_base(vrun.theta_full[-1])
    rms = _joint_rms(tau, ok)
    floor = _joint_rms(Yv @ theta_v - tau_noisy, ok)
    exact_error = _joint_rms(Yv @ theta_v - tau, ok) / rms  # the model itself (should be ~0)
    preds: dict[str, dict[str, np.ndarray]] = {}
    per: dict[str, dict[str, Any]] = {}
    masses: dict[str, dict[str, np.ndarray]] = {}
    errors: dict[str, dict[str, np.ndarray]] = {}
    d = model.box.half_width
    window = cfg.tracking_window
    for level in LEVELS:
        rec = records[level]
        assert rec.theta is not None
        preds[level], masses[level], errors[level] = {}, {}, {}
        for name, r in results[level].items():
            final = estimators[name].theta(r.final_state)
            pred = Yv @ final
            preds[level][name] = pred
            rel = _joint_rms(pred - tau, ok) / rms
            ratio = _joint_rms(pred - tau_noisy, ok) / floor
            kc, mass = payload_mass_track(model, r.theta, rec.t, cfg.payload_time)
            tk = rec.t[kc:]
            at = int(np.searchsorted(tk, tk[0] + window - 1e-9))
            at = min(at, mass.size - 1)
            err_at = float(abs(mass[at] - cfg.payload_mass) / cfg.payload_mass)
            settle = _settling(tk, mass, cfg.payload_mass, TARGETS["payload_mass_relative"])
            masses[level][name] = mass
            e = (r.theta - rec.theta) / d
            errors[level][name] = np.sqrt(np.mean(e**2, axis=1))
            final_err = np.abs(final - rec.theta[-1]) / d
            entry = per.setdefault(name, {})
            entry[level] = {
                "validation_relative_error": rel.tolist(),
                "validation_relative_error_max": float(rel.max()),
                "validation_floor_ratio": ratio.tolist(),
                "validation_floor_ratio_max": float(ratio.max()),
                "payload_mass_at_window": float(mass[at]),
                "payload_mass_error_at_window": err_at,
                "payload_mass_settling_s": settle,
                "payload_mass_final": float(mass[-1]),
                "parameter_error_final_box_rms": float(np.sqrt(np.mean(final_err**2))),
                "parameter_error_final_box_max": float(final_err.max()),
                "parameter_error_final_box_max_name": model.parameter_names[
                    int(np.argmax(final_err))],
                "saturated_at_end": [model.parameter_names[j] for j in np.flatnonzero(
                    np.abs((final - model.box.center) / d) > 0.98)],
            }
    meets: dict[str, dict[str, bool]] = {}
    for name, entry in per.items():
        nf, ns = entry["noise_free"], entry["noise_1pct"]
        entry["us_per_sample_replay"] = run_us.get(name)
        entry["regressor_plus_replay_us"] = (None if name not in run_us
                                             else regressor_us + run_us[name])
        meets[name] = {
            "validation_noise_free": nf["validation_relative_error_max"]
            <= TARGETS["validation_relative"],
            "validation_noise_floor": ns["validation_floor_ratio_max"]
            <= TARGETS["validation_floor_ratio"],
            "payload_mass_noise_free": _settled_within(nf["payload_mass_settling_s"],
                                                       TARGETS["payload_seconds"]),
            "payload_mass_noise_1pct": _settled_within(ns["payload_mass_settling_s"],
                                                       TARGETS["payload_seconds"]),
        }
    rec = records["noise_1pct"]
    assert rec.regression is not None
    W = rec.regression.A.reshape(-1, model.n_parameters)
    W = W[np.any(W != 0, axis=1)]
    true_payload = model.payload_from_base_change(
        model.to_base(cfg.plant().theta_full(cfg.payload())) - model.to_base(
            cfg.plant().theta_full()))
    summary = {
        "robot": {
            "name": model.name, "joints": list(model.joint_names),
            "full_parameters": model.n_full, "base_parameters": model.rank,
            "rank_gap": model.rank_gap,
            "condition_number_random_states": model.condition_number,
            "condition_number_trajectory": ex.condition_number,
            "condition_number_trajectory_dense": ex.condition_number_dense,
            "condition_number_record": float(np.linalg.cond(W)),
            "condition_number_record_unscaled": float(np.linalg.cond(
                (rec.regression.A * np.asarray(rec.info["torque_scale"])[None, :, None]
                 ).reshape(-1, model.n_parameters)[np.any(
                     rec.regression.A.reshape(-1, model.n_parameters) != 0, axis=1)])),
            "condition_number_validation_trajectory": vex.condition_number,
            "trajectory_limit_use": ex.limit_use, "trajectory_stopped": ex.stopped,
            "payload_identifiable": list(model.payload_identifiable),
        },
        "setup": cfg.describe(),
        "records": {
            "samples": len(rec), "sample_period": rec.sample_period,
            "stuck_samples": rec.info["stuck_samples"],
            "zero_weighted_rows": rec.info["zero_weighted_rows"],
            "torque_scale": rec.info["torque_scale"],
            "validation_samples": int(vrun.t.size),
            "validation_consistent_fraction": float(ok.all(axis=1).mean()),
            "validation_torque_rms": rms.tolist(),
            "validation_noise_floor": floor.tolist(),
            "validation_error_of_the_truth": exact_error.tolist(),
            "payload_mass_from_true_base_change": float(true_payload[0]),
        },
        "design": numbers,
        "targets": TARGETS,
        "regressor_us_per_sample": regressor_us,
        "estimators": per,
        "meets": meets,
    }
    extras = {
        "validation": {"t": vrun.t, "tau": tau, "tau_noisy": tau_noisy, "consistent": ok,
                       "predictions": preds, "rms": rms, "floor": floor},
        "payload": masses,
        "errors": errors,
    }
    return summary, extras
