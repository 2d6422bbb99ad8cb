"""Trust suite of the recommended estimator: ``python benchmarks/trust.py [--quick]``.

Runs every generated case of :mod:`trust_cases` through four estimators, all through the
public API:

* ``recommended``: ``BoxLeastSquares(lower, upper, theta0, sample_period=h, outputs=m)``
  (the default of :func:`hopfield_id.recommended_estimator`), replayed in chunks of
  :data:`CHUNK` samples carrying its state, so that each restart (a detected change,
  ``.restarts(state)``) is placed in time to within one chunk;
* ``rls``: :class:`~hopfield_id.RecursiveLeastSquares` with its forgetting factor tuned per
  case on the same record (an oracle tuning, the most favourable to RLS) from the memory
  grid :data:`MEMORY_GRID` (seconds, :math:`\\lambda = e^{-h/T}`), minimising the tracking
  error; :math:`\\lambda = 1` on constant cases;
* ``projected_rls``: :class:`~hopfield_id.ProjectedRLS` at the tuned RLS's forgetting factor;
* ``hopfield``: the paper's network :class:`~hopfield_id.Hopfield` (``beta=1``, the box,
  ``theta0``).

Metrics (errors as fractions of the box width, printed in %): late error (largest over
parameters of :math:`|\\hat\\theta - \\theta|`, averaged over the last 10 % of each constant
segment); restarts and their times; false alarms (restarts outside ``[t_c, t_c + 5 s]``
after a true change or a ramp, every restart of a constant case); missed changes (no
restart within 5 s and not within 2 % of the new value by the end of the segment);
detection delay (first restart after the change) and time to within 2 % (until the
estimate stays within 2 % of the box to the end of the segment), for every estimator;
distance to the box-LS optimum of the same samples (CVXPY + Clarabel, refined on its
active set) at three sample counts; 95 % interval coverage from
:func:`hopfield_id.studies.diagnostics.diagnose_regression` on the constant noisy cases
(Monte Carlo over :data:`MC_SEEDS` noise draws in the full mode).

Writes ``benchmarks/results/trust.json`` and ``trust.md`` (``--out`` moves the JSON, the
Markdown goes next to it). ``--quick`` leaves out the Monte-Carlo coverage and uses the
coarse memory grid; the cases are the same.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import platform
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "src"))

import cvxpy as cp  # noqa: E402
from trust_cases import Case, build, case_names  # noqa: E402

from hopfield_id import (  # noqa: E402
    BoxLeastSquares,
    Hopfield,
    ProjectedRLS,
    RecursiveLeastSquares,
)
from hopfield_id.studies.diagnostics import diagnose_regression  # noqa: E402

CHUNK = 50
"""Samples per replay call of the recommended estimator (restart-time resolution)."""
TOLERANCE = 5.0
"""Seconds after a true change (or a ramp's end) in which a restart is a detection."""
BAND = 0.02
"""Tracking band: 2 % of the box width."""
LATE_FRACTION = 0.10
"""Late error: the last 10 % of each constant segment."""
MEMORY_GRID = (0.3, 1.0, 3.0, 10.0, 30.0, math.inf)
"""RLS memories tried (seconds; inf is lambda = 1), quick mode."""
MEMORY_GRID_FULL = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, math.inf)
"""RLS memories tried in the full mode."""
PRIOR_SAMPLES = 1e-4
"""RLS prior: worth 1e-4 samples of box-scaled information (P0 = d^2 / (1e-4 a^2))."""
HOPFIELD_BETA = 1.0
MC_SEEDS = 20
"""Noise draws per constant white-noise case for the Monte-Carlo coverage (full mode)."""
DIST_TARGET = 1e-8
Z95 = 1.959963984540054

ESTIMATORS = ("recommended", "rls", "projected_rls", "hopfield")


# -- estimators ------------------------------------------------------------------------


def recommended(case: Case, detect: bool = True) -> BoxLeastSquares:
    """The recommended estimator of ``case`` (``detect=False``: change test off)."""
    return BoxLeastSquares(lower=case.lower, upper=case.upper, theta0=case.theta0,
                           sample_period=case.sample_period, outputs=case.m,
                           detect_changes=detect)


def _rls_prior(case: Case) -> tuple[np.ndarray, float]:
    """Initial covariance (diagonal) and trace bound of the RLS baselines."""
    d = 0.5 * case.width
    a2 = float(np.mean(np.sum((case.A * d) ** 2, axis=(1, 2)))) / case.n
    P0 = d**2 / (PRIOR_SAMPLES * a2)
    return P0, 1e3 * float(P0.sum())


def rls(case: Case, lam: float) -> RecursiveLeastSquares:
    """RLS at forgetting factor ``lam`` with the suite's prior."""
    P0, bound = _rls_prior(case)
    return RecursiveLeastSquares(forgetting_factor=lam, initial_covariance=P0,
                                 covariance_bound=bound, theta0=case.theta0)


def projected_rls(case: Case, lam: float) -> ProjectedRLS:
    """Projected RLS at forgetting factor ``lam`` with the suite's prior."""
    P0, bound = _rls_prior(case)
    return ProjectedRLS(forgetting_factor=lam, initial_covariance=P0,
                        covariance_bound=bound, lower=case.lower, upper=case.upper,
                        theta0=case.theta0)


def hopfield(case: Case) -> Hopfield:
    """The paper's network, beta = 1."""
    return Hopfield(beta=HOPFIELD_BETA, lower=case.lower, upper=case.upper,
                    theta0=case.theta0)


@dataclass
class ChunkedRun:
    """A replay in chunks: a-priori estimates, restart times, states at checkpoints."""

    theta: np.ndarray
    final_state: np.ndarray
    restart_times: list[float] = field(default_factory=list)
    restart_samples: list[int] = field(default_factory=list)
    states: dict[int, np.ndarray] = field(default_factory=dict)


def run_chunked(est: BoxLeastSquares, case: Case, checkpoints: tuple[int, ...] = ()
                ) -> ChunkedRun:
    """Replay ``est`` over ``case`` in chunks of :data:`CHUNK` samples (and at every
    checkpoint), recording when the restart count rises and the state at each
    checkpoint (after that many samples)."""
    N, h = case.t.size, case.sample_period
    edges = sorted({*range(0, N, CHUNK), *checkpoints, N})
    state = est.init()
    count = 0
    thetas = []
    out = ChunkedRun(theta=np.empty(0), final_state=state)
    for a, b in itertools.pairwise(edges):
        r = est.run(case.A[a:b], case.y[a:b], h, state=state)
        thetas.append(r.theta)
        state = r.final_state
        now = est.restarts(state)
        for _ in range(now - count):
            out.restart_times.append(float(case.t[b - 1]))
            out.restart_samples.append(b)
        count = now
        if b in checkpoints:
            out.states[b] = state.copy()
    out.theta = np.concatenate(thetas)
    out.final_state = state
    return out


# -- metrics ---------------------------------------------------------------------------


def events(case: Case) -> list[float]:
    """Times at which the truth starts to move: abrupt changes and a ramp's start."""
    ev = list(case.changes)
    if case.ramp is not None:
        ev.append(case.ramp[0])
    return sorted(ev)


def constant_segments(case: Case) -> list[tuple[int, int]]:
    """Sample ranges [a, b) over which the truth is constant."""
    t = case.t
    bounds = [0.0, *case.changes, t[-1] + case.sample_period]
    if case.ramp is not None:
        bounds = [0.0, case.ramp[0], case.ramp[1], t[-1] + case.sample_period]
    segs = []
    for i in range(len(bounds) - 1):
        if case.ramp is not None and i == 1:
            continue
        a, b = np.searchsorted(t, bounds[i]), np.searchsorted(t, bounds[i + 1])
        if b > a:
            segs.append((int(a), int(b)))
    return segs


def error(case: Case, theta: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """Largest error over parameters per sample, in fractions of the box width."""
    ref = case.theta if reference is None else reference
    return np.max(np.abs(theta - ref) / case.width, axis=1)


def settle_time(err: np.ndarray, t: np.ndarray, a: int, b: int, start: float) -> float:
    """Seconds after ``start`` until ``err`` stays within :data:`BAND` up to sample
    ``b``; NaN when it is outside at the end."""
    seg = err[a:b]
    if seg.size == 0 or seg[-1] > BAND:
        return math.nan
    outside = np.flatnonzero(seg > BAND)
    k = a if outside.size == 0 else a + int(outside[-1]) + 1
    return max(0.0, float(t[k] - start))


def score(case: Case, theta: np.ndarray, restarts: list[float] | None,
          reference: np.ndarray | None = None) -> dict[str, Any]:
    """Every per-run metric of one estimator on ``case``."""
    t = case.t
    err = error(case, theta, reference)
    segs = constant_segments(case)
    late = []
    for a, b in segs:
        k = max(1, round(LATE_FRACTION * (b - a)))
        late.append(float(np.mean(err[b - k:b])))
    out: dict[str, Any] = {"late_error": late, "late_error_max": max(late)}
    changes = []
    for c in case.changes:
        a = int(np.searchsorted(t, c))
        later = [x for x in case.changes if x > c]
        b = int(np.searchsorted(t, later[0])) if later else t.size
        st = settle_time(err, t, a, b, c)
        detect = math.nan
        if restarts is not None:
            hits = [r - c for r in restarts if c <= r <= c + TOLERANCE]
            detect = min(hits) if hits else math.nan
        converged = bool(err[b - 1] <= BAND)
        found = (not math.isnan(detect)) if restarts is not None else converged
        changes.append({"time": c, "detection_delay": detect, "time_to_band": st,
                        "converged": converged, "missed": not (found or converged)})
    out["changes"] = changes
    out["missed"] = sum(ch["missed"] for ch in changes)
    if case.ramp is not None:
        end = case.ramp[1]
        a = int(np.searchsorted(t, end))
        out["ramp_time_to_band"] = settle_time(err, t, a, t.size, end)
        out["ramp_error_5s_after"] = float(np.max(err[int(np.searchsorted(t, end + 5.0)):]))
    if restarts is not None:
        windows = [(c, c + TOLERANCE) for c in case.changes]
        if case.ramp is not None:
            windows.append((case.ramp[0], case.ramp[1] + TOLERANCE))
        out["restarts"] = len(restarts)
        out["restart_times"] = restarts
        out["false_alarms"] = sum(not any(lo <= r <= hi for lo, hi in windows)
                                  for r in restarts)
    return out


def tracking_objective(case: Case, theta: np.ndarray) -> float:
    """What the RLS memory is tuned on: the mean over samples of the largest error in
    box widths, from 25 % of the first segment on (the start-up left out)."""
    first = events(case)[0] if events(case) else case.t[-1]
    start = int(np.searchsorted(case.t, 0.25 * first))
    e = error(case, theta)[start:]
    return float(np.mean(e)) if np.all(np.isfinite(e)) else math.inf


# -- box least squares optimum -----------------------------------------------------------


def output_scales(case: Case, K: int) -> np.ndarray:
    """The recommended estimator's output scales :math:`1/\\sqrt{w_i}` after ``K``
    samples, as documented in its kernel: :math:`w_i = m/(P_{y,i}\\sum_j P_j/P_{y,j})`,
    :math:`P_i` and :math:`P_{y,i}` the running maxima of the time averages of
    :math:`y_i^2 + \\|A_i D\\|^2` and of :math:`y_i^2` (the latter at least 1e-8
    :math:`P_i`; per-sample cap and renewal steps left out)."""
    d = 0.5 * case.width
    own = case.y[:K] ** 2
    count = np.arange(1, K + 1)[:, None]
    P = np.max(np.cumsum(own + np.sum((case.A[:K] * d) ** 2, axis=2), axis=0) / count,
               axis=0)
    Py = np.maximum(np.max(np.cumsum(own, axis=0) / count, axis=0), 1e-8 * P)
    return np.sqrt(np.sum(P / Py) * Py / P.size)


def box_ls_optimum(case: Case, K: int) -> tuple[np.ndarray, str]:
    """Box coordinates of :math:`\\arg\\min \\tfrac12\\|W^{1/2}(y - A\\theta)\\|^2` over the
    box for the first ``K`` samples (weights ``1/sigma_i^2``, :func:`output_scales`):
    Clarabel through CVXPY on the QR-reduced problem, then refined by an exact solve on
    Clarabel's active set when that satisfies the optimality conditions."""
    d, c = 0.5 * case.width, 0.5 * (case.upper + case.lower)
    sig = output_scales(case, K)
    M = (case.A[:K] * d / sig[None, :, None]).reshape(-1, case.n)
    b = ((case.y[:K] - case.A[:K] @ c) / sig[None, :]).reshape(-1)
    Q, Rf = np.linalg.qr(M)
    return solve_box_ls(Rf, Q.T @ b)


def own_objective_optimum(est: BoxLeastSquares, state: np.ndarray) -> tuple[np.ndarray, str]:
    """Box coordinates of the minimiser of the estimator's own stated objective
    :math:`\tfrac12 s^\top H s - g^\top s` (``information(state)``: its weights, forgetting,
    restarts and prior), by the same solver as :func:`box_ls_optimum`."""
    H, g, _ = est.information(state)
    L = np.linalg.cholesky(H)
    return solve_box_ls(L.T, np.linalg.solve(L, g))


def solve_box_ls(Rf: np.ndarray, qb: np.ndarray) -> tuple[np.ndarray, str]:
    """:math:`\arg\\min_{[-1,1]^n} \tfrac12\\|R s - q\\|^2`: Clarabel, refined on its active
    set."""
    n = Rf.shape[1]
    s = cp.Variable(n)
    prob = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(Rf @ s - qb)), [s >= -1, s <= 1])
    try:
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12,
                   tol_feas=1e-12, max_iter=500)
    except cp.error.SolverError:
        prob.solve(solver=cp.CLARABEL)
    s0 = np.clip(np.asarray(s.value, float), -1.0, 1.0)
    status = f"clarabel {prob.status}"
    H, g = Rf.T @ Rf, Rf.T @ qb
    act = np.abs(s0) > 1.0 - 1e-7
    s1 = np.where(act, np.sign(s0), 0.0)
    free = ~act
    if free.any():
        rhs = g[free] - H[np.ix_(free, act)] @ s1[act]
        s1[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
    grad = H @ s1 - g
    ok = (np.all(np.abs(s1) <= 1.0 + 1e-12)
          and np.all(grad[act] * np.sign(s1[act]) <= 1e-9 * (1 + np.abs(g).max())))
    if ok:
        return np.clip(s1, -1.0, 1.0), status + ", refined on its active set"
    return s0, status


def distance(case: Case, theta: np.ndarray, s_opt: np.ndarray) -> float:
    """Largest distance to the optimum over parameters, in box widths."""
    s = (theta - 0.5 * (case.upper + case.lower)) / (0.5 * case.width)
    return float(np.max(np.abs(s - s_opt)) / 2.0)


def checkpoints(case: Case) -> tuple[int, ...]:
    """Sample counts of the optimum comparison: 10 %, 50 % and all of the record."""
    N = case.t.size
    return tuple(sorted({max(2 * case.n, N // 10), N // 2, N}))


# -- coverage --------------------------------------------------------------------------


def coverage(case: Case, est: BoxLeastSquares, y: np.ndarray) -> tuple[list[bool], int]:
    """Per parameter: does the 95 % interval of the diagnostics cover the truth? And the
    number of restarts of the run."""
    run = est.run(case.A, y, case.sample_period)
    names = [f"p{j}" for j in range(case.n)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        diag = diagnose_regression(
            case.A, y, {"recommended": run}, {"recommended": est}, parameter_names=names,
            lower=case.lower, upper=case.upper, sample_period=case.sample_period,
            output_names=[f"y{i}" for i in range(case.m)], warn=False)
    d = diag.estimators["recommended"]
    final = est.theta(run.final_state)
    out = []
    for j, p in enumerate(names):
        std = d.std[p]
        out.append(bool(std is not None and abs(final[j] - case.theta[-1, j]) <= Z95 * std))
    return out, est.restarts(run.final_state)


# -- one case --------------------------------------------------------------------------


def run_case(case: Case, full: bool) -> dict[str, Any]:
    """Every estimator and metric on ``case``."""
    h = case.sample_period
    t0 = time.perf_counter()
    res: dict[str, Any] = {
        "name": case.name, "family": case.family, "description": case.description,
        "tags": list(case.tags), "n": case.n, "m": case.m, "sample_period": h,
        "duration": float(case.t[-1]), "samples": int(case.t.size),
        "box_condition": case.box_condition(), "noise": case.noise,
        "model_error": case.model_error, "changes": list(case.changes),
        "ramp": None if case.ramp is None else list(case.ramp),
        "constant": case.constant, "truth_in_box": case.truth_in_box,
        "estimators": {},
    }
    cps = checkpoints(case) if case.constant else ()
    opt = {K: box_ls_optimum(case, K) for K in cps}
    reference = None
    if not case.truth_in_box:
        s_end = opt[case.t.size][0]
        reference = np.broadcast_to(0.5 * (case.upper + case.lower)
                                    + 0.5 * case.width * s_end, case.theta.shape)
        res["late_error_reference"] = "box-LS optimum of the whole record"

    est = recommended(case)
    rr = run_chunked(est, case, checkpoints(case))
    rec = score(case, rr.theta, rr.restart_times, reference)
    rec["setting"] = "BoxLeastSquares(lower, upper, theta0, sample_period=h, outputs=m)"
    rec["memory_shrinks"] = est.memory_shrinks(rr.final_state)
    if cps:
        off = recommended(case, detect=False)
        ro = run_chunked(off, case, cps)
        dist = {}
        for K in cps:
            restarted = any(s <= K for s in rr.restart_samples)
            dist[str(K)] = {
                "samples": K, "solver": opt[K][1],
                "default": math.nan if restarted else distance(
                    case, est.theta(rr.states[K]), opt[K][0]),
                "detection_off": distance(case, off.theta(ro.states[K]), opt[K][0])}
        rec["distance_to_optimum"] = dist
        vals = [v["default"] if not math.isnan(v["default"]) else v["detection_off"]
                for v in dist.values()]
        rec["distance_to_optimum_max"] = max(vals)
    # Exactness on its own terms: the estimate against the minimiser of the objective the
    # estimator states (its output weights, forgetting, restarts, shrinking and prior), at
    # the same checkpoints of every case.
    own = {}
    for K in checkpoints(case):
        state = rr.states.get(K)
        if state is None:
            continue
        s_opt, how = own_objective_optimum(est, state)
        own[str(K)] = {"samples": K, "solver": how,
                       "distance": float(np.max(np.abs(state[:case.n] - s_opt)) / 2.0)}
    if own:
        rec["distance_to_own_objective"] = own
        rec["distance_to_own_objective_max"] = max(v["distance"] for v in own.values())
    res["estimators"]["recommended"] = rec

    grid = MEMORY_GRID_FULL if full else MEMORY_GRID
    if case.constant:
        memories, objective, best = (math.inf,), [math.nan], math.inf
    else:
        memories = grid
        objective = [tracking_objective(case, rls(case, _lam(T, h)).run(
            case.A, case.y, h).theta) for T in memories]
        best = memories[int(np.argmin(objective))]
    lam = _lam(best, h)
    e_rls = rls(case, lam)
    r_rls = e_rls.run(case.A, case.y, h)
    res["estimators"]["rls"] = {
        **score(case, r_rls.theta, None, reference),
        "setting": f"RecursiveLeastSquares(forgetting_factor={lam:.6g}), memory "
                   f"{best:g} s" + (" (tuned)" if not case.constant else ""),
        "memory": best, "forgetting_factor": lam, "memory_grid": list(memories),
        "tuning_objective": objective}
    e_p = projected_rls(case, lam)
    r_p = e_p.run(case.A, case.y, h)
    res["estimators"]["projected_rls"] = {
        **score(case, r_p.theta, None, reference),
        "setting": f"ProjectedRLS(forgetting_factor={lam:.6g})", "forgetting_factor": lam}
    hop = hopfield(case)
    r_h = hop.run(case.A, case.y, h)
    res["estimators"]["hopfield"] = {**score(case, r_h.theta, None, reference),
                                     "setting": f"Hopfield(beta={HOPFIELD_BETA:g})"}
    for name, run, model in (("rls", r_rls, e_rls), ("projected_rls", r_p, e_p),
                             ("hopfield", r_h, hop)):
        if not cps:
            continue
        final = model.theta(run.final_state)
        dist = {str(K): distance(case, run.theta[K] if K < case.t.size else final,
                                 opt[K][0]) for K in cps}
        res["estimators"][name]["distance_to_optimum"] = dist
        res["estimators"][name]["distance_to_optimum_max"] = max(dist.values())

    if case.constant and case.truth_in_box and case.noise != "none":
        cov: dict[str, Any] = {"single": coverage(case, est, case.y)[0]}
        if full:
            draws = [coverage(case, est, case.redraw(s)) for s in range(1, MC_SEEDS + 1)]
            cov["monte_carlo"] = float(np.mean([c for c, _ in draws]))
            cov["monte_carlo_seeds"] = MC_SEEDS
            rec["monte_carlo_restarts"] = {
                "seeds": MC_SEEDS, "total": int(sum(k for _, k in draws)),
                "draws_with_restart": int(sum(k > 0 for _, k in draws))}
        rec["coverage"] = cov
    res["targets"] = targets(res)
    res["targets_by_estimator"] = {name: targets(res, name) for name in ESTIMATORS}
    res["seconds"] = time.perf_counter() - t0
    return res


def _nan(v: Any) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def _lam(memory: float, h: float) -> float:
    return 1.0 if math.isinf(memory) else math.exp(-h / memory)


def _ratio(a: float, b: float) -> float:
    """a/b of two times; NaN (never) counts as infinite."""
    if math.isnan(a):
        return math.inf
    if math.isnan(b):
        return 0.0
    return a / b if b > 0 else (0.0 if a == 0 else math.inf)


def targets(res: dict[str, Any], name: str = "recommended") -> dict[str, Any]:
    """Pass/fail of estimator ``name`` on one case against the suite's targets (a key is
    missing where a target does not apply; restart targets only for the recommended)."""
    est, ref = res["estimators"][name], res["estimators"]["rls"]
    out: dict[str, Any] = {}
    if res["constant"] and res["truth_in_box"]:
        if "false_alarms" in est:
            out["no_false_alarm"] = est["false_alarms"] == 0
        floor = 1e-9
        out["late_ratio_to_infinite_memory"] = (est["late_error_max"] + floor) / (
            ref["late_error_max"] + floor)
        out["late_within_2x_infinite_memory"] = out["late_ratio_to_infinite_memory"] <= 2.0
    if not res["truth_in_box"] and "restarts" in est:
        out["at_most_one_restart"] = est["restarts"] <= 1
    if res["changes"]:
        ratios = [_ratio(a["time_to_band"], b["time_to_band"])
                  for a, b in zip(est["changes"], ref["changes"], strict=True)]
        out["time_to_band_ratio_to_tuned_rls"] = ratios
        out["changes_found_within_2x_rls"] = all(
            not ch["missed"] and r <= 2.0 for ch, r in zip(est["changes"], ratios,
                                                          strict=True))
    if res["ramp"] is not None:
        v = est["ramp_time_to_band"]
        out["ramp_tracked_within_5s"] = (not math.isnan(v)) and v <= 5.0
    if "distance_to_optimum_max" in est:
        out["distance_within_1e-8"] = est["distance_to_optimum_max"] <= DIST_TARGET
        last = list(est["distance_to_optimum"].values())[-1]
        if isinstance(last, dict):
            last = last["default"] if not _nan(last["default"]) else last["detection_off"]
        out["distance_at_end"] = last
        out["distance_at_end_within_1e-8"] = last <= DIST_TARGET
    if "distance_to_own_objective_max" in est:
        out["own_objective_within_1e-8"] = est["distance_to_own_objective_max"] <= DIST_TARGET
    out["all"] = all(v for k, v in out.items() if isinstance(v, bool))
    return out


# -- summary ---------------------------------------------------------------------------


def _worst(results: list[dict[str, Any]], name: str, key: Any) -> tuple[float, str]:
    best, where = -math.inf, "—"
    for r in results:
        e = r["estimators"].get(name)
        if e is None:
            continue
        v = key(r, e)
        if v is None:
            continue
        v = math.inf if math.isnan(v) else v
        if v > best:
            best, where = v, r["name"]
    return best, where


def summary(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Per estimator: worst case per metric and counts; the recommended's targets."""
    out: dict[str, Any] = {"estimators": {}}
    for name in ESTIMATORS:
        def late(r: dict, e: dict) -> float | None:
            return e["late_error_max"] if r["constant"] and r["truth_in_box"] else None

        def ttb(r: dict, e: dict) -> float | None:
            v = [c["time_to_band"] for c in e["changes"]]
            return max((math.inf if math.isnan(x) else x) for x in v) if v else None

        def ramp(r: dict, e: dict) -> float | None:
            return e.get("ramp_time_to_band")

        def missed(r: dict, e: dict) -> float | None:
            return e["missed"] if r["changes"] else None

        s: dict[str, Any] = {}
        for metric, fn in (("late_error_constant", late), ("time_to_band_after_change", ttb),
                           ("ramp_time_to_band", ramp), ("missed_changes", missed)):
            v, where = _worst(results, name, fn)
            s[metric] = {"worst": v, "case": where}
        s["missed_changes_total"] = sum(r["estimators"][name]["missed"] for r in results)
        s["cases_within_targets"] = sum(r["targets_by_estimator"][name]["all"]
                                        for r in results)
        def dist(r: dict, e: dict) -> float | None:
            return e.get("distance_to_optimum_max") if r["truth_in_box"] else None

        v, where = _worst(results, name, dist)
        s["distance_to_optimum"] = {"worst": v, "case": where}
        if name == "recommended":
            def delay(r: dict, e: dict) -> float | None:
                v = [c["detection_delay"] for c in e["changes"]]
                return max((math.inf if math.isnan(x) else x) for x in v) if v else None

            v, where = _worst(results, name, delay)
            s["detection_delay"] = {"worst": v, "case": where}
            v, where = _worst(results, name, lambda r, e: e.get("distance_to_optimum_max"))
            s["distance_to_optimum_incl_outside"] = {"worst": v, "case": where}
            fa = [(r["name"], r["estimators"][name]["false_alarms"]) for r in results]
            s["false_alarms_total"] = sum(v for _, v in fa)
            s["false_alarms_constant_in_box"] = sum(
                r["estimators"][name]["false_alarms"] for r in results
                if r["constant"] and r["truth_in_box"])
            s["false_alarm_cases"] = [n for n, v in fa if v > 0]
            s["false_alarms_first_second"] = sum(
                sum(t < 1.0 for t in _false_alarm_times(r)) for r in results)
            s["restarts_total"] = sum(r["estimators"][name]["restarts"] for r in results)
            # The drift rule's shortenings of the memory on parameters that do not move:
            # not restarts, but the cost side of following drift.
            sh = [(r["name"], r["estimators"][name]["memory_shrinks"]) for r in results
                  if r["constant"] and r["truth_in_box"]]
            s["memory_shrinks_constant_in_box"] = sum(v for _, v in sh)
            s["memory_shrink_constant_cases"] = [f"{n} ({v})" for n, v in sh if v > 0]
            mc = [r["estimators"][name]["monte_carlo_restarts"] for r in results
                  if "monte_carlo_restarts" in r["estimators"][name]]
            if mc:
                s["monte_carlo_false_alarms"] = {
                    "cases": len(mc), "seeds": MC_SEEDS,
                    "total": sum(v["total"] for v in mc),
                    "draws_with_restart": sum(v["draws_with_restart"] for v in mc)}
        out["estimators"][name] = s
    out["coverage"] = _coverage_summary(results)
    tg: dict[str, Any] = {}
    for key in ("no_false_alarm", "late_within_2x_infinite_memory", "at_most_one_restart",
                "changes_found_within_2x_rls", "ramp_tracked_within_5s",
                "distance_within_1e-8", "distance_at_end_within_1e-8",
                "own_objective_within_1e-8"):
        applicable = [r for r in results if key in r["targets"]]
        failed = [r["name"] for r in applicable if not r["targets"][key]]
        tg[key] = {"cases": len(applicable), "passed": len(applicable) - len(failed),
                   "failed": failed}
    cov = out["coverage"]["white_noise"]["fraction"]
    tg["coverage_90_98"] = {"value": cov, "passed": bool(0.90 <= cov <= 0.98)}
    out["targets"] = tg
    out["cases_within_targets"] = sum(r["targets"]["all"] for r in results)
    out["cases"] = len(results)
    return out


def _false_alarm_times(r: dict[str, Any]) -> list[float]:
    """Times of the recommended's restarts on ``r`` that are false alarms."""
    windows = [(c, c + TOLERANCE) for c in r["changes"]]
    if r["ramp"] is not None:
        windows.append((r["ramp"][0], r["ramp"][1] + TOLERANCE))
    return [t for t in r["estimators"]["recommended"]["restart_times"]
            if not any(lo <= t <= hi for lo, hi in windows)]


def _coverage_summary(results: list[dict[str, Any]]) -> dict[str, Any]:
    groups: dict[str, list[bool]] = {"white_noise": [], "all_noisy": []}
    mc: list[float] = []
    for r in results:
        cov = r["estimators"]["recommended"].get("coverage")
        if cov is None:
            continue
        groups["all_noisy"] += cov["single"]
        if r["noise"].endswith("dB") and not r["noise"].startswith("AR") \
                and r["model_error"] == 0.0:
            groups["white_noise"] += cov["single"]
            if "monte_carlo" in cov:
                mc.append(cov["monte_carlo"])
    out = {k: {"parameters": len(v), "fraction": float(np.mean(v)) if v else math.nan}
           for k, v in groups.items()}
    if mc:
        out["monte_carlo_white_noise"] = {"cases": len(mc), "fraction": float(np.mean(mc)),
                                          "seeds": MC_SEEDS}
    return out


# -- output ----------------------------------------------------------------------------


def _pct(v: Any, digits: int = 2) -> str:
    if v is None:
        return "—"
    v = float(v)
    if math.isnan(v):
        return "—"
    if math.isinf(v):
        return "∞"
    x = 100.0 * v
    return f"{x:.{digits}f}" if 10**-digits <= abs(x) < 1e4 or x == 0 else f"{x:.1e}"


def _s(v: Any, digits: int = 2) -> str:
    if v is None:
        return "—"
    v = float(v)
    if math.isnan(v):
        return "never"
    if math.isinf(v):
        return "∞"
    return f"{v:.{digits}f}"


def _dist(x: Any) -> str:
    """One distance to the optimum: a float, or the recommended's record (its default
    run; the run with the change test off, marked "off", where it had restarted)."""
    if not isinstance(x, dict):
        return f"{x:.1e}"
    if not _nan(x["default"]):
        return f"{x['default']:.1e}"
    return f"off {x['detection_off']:.1e}"


def _ok(b: bool | None) -> str:
    return "—" if b is None else ("✓" if b else "✗")


def markdown(results: list[dict[str, Any]], summ: dict[str, Any], meta: dict[str, Any]
             ) -> str:
    """The report: summary, targets, one table row per case and estimator."""
    L = ["# Trust suite of the recommended estimator", "",
         f"`{meta['command']}` on {meta['machine']}, {meta['date']}; {meta['seconds']:.0f} s, "
         f"{summ['cases']} cases. Errors in % of the box width. Late error: largest over "
         "parameters, averaged over the last 10 % of each constant segment. Time to 2 %: "
         "after a change until the estimate stays within 2 % of the box to the end of the "
         f"segment (never: outside at the end). Restart times to within {CHUNK} samples. "
         "RLS: forgetting tuned per case on the same record over memories "
         f"{', '.join(f'{m:g}' for m in meta['memory_grid'])} s (λ = exp(−h/T)), λ = 1 on "
         "constant cases; projected RLS at the same λ; Hopfield β = 1. See "
         "`benchmarks/README.md`.", "",
         "## Targets of the recommended estimator", "",
         "| target | cases | passed | failed |", "|---|---|---|---|"]
    labels = {
        "no_false_alarm": "0 false alarms on constant parameters",
        "late_within_2x_infinite_memory": "late error ≤ 2× infinite memory (RLS λ = 1)",
        "at_most_one_restart": "box excluding the truth: ≤ 1 restart",
        "changes_found_within_2x_rls": "abrupt change found, time to 2 % ≤ 2× tuned RLS",
        "ramp_tracked_within_5s": "40 s ramp tracked to 2 % within 5 s of its end",
        "distance_within_1e-8": "distance to the box-LS optimum ≤ 1e-8 box width",
        "distance_at_end_within_1e-8": "(the same, at the end of the record only)",
        "own_objective_within_1e-8": "distance to the minimiser of the estimator's own "
                                     "stated objective ≤ 1e-8 box width",
    }
    for key, label in labels.items():
        t = summ["targets"][key]
        L.append(f"| {label} | {t['cases']} | {t['passed']} | "
                 f"{', '.join(t['failed']) or '—'} |")
    cov = summ["coverage"]
    c = summ["targets"]["coverage_90_98"]
    mc = cov.get("monte_carlo_white_noise")
    L.append(f"| 95 % interval coverage in 90–98 % (white noise, no model error) | "
             f"{cov['white_noise']['parameters']} parameters | "
             f"{_pct(c['value'], 1)} % {_ok(c['passed'])} | all noisy constant cases: "
             f"{_pct(cov['all_noisy']['fraction'], 1)} % of {cov['all_noisy']['parameters']}"
             + (f"; Monte Carlo ({mc['seeds']} seeds, {mc['cases']} cases): "
                f"{_pct(mc['fraction'], 1)} %" if mc else "") + " |")
    fa = summ["estimators"]["recommended"]["false_alarm_cases"]
    L += ["", f"Cases within every target: {summ['cases_within_targets']} of "
          f"{summ['cases']}. Cases with false alarms: {', '.join(fa) or 'none'} "
          f"({summ['estimators']['recommended']['false_alarms_first_second']} of the false "
          "alarms in the first second)."]
    rs = summ["estimators"]["recommended"]
    L += ["", "Memory shortened by the drift rule on constant parameters (truth in the box): "
          f"{rs['memory_shrinks_constant_in_box']} times, in "
          f"{', '.join(rs['memory_shrink_constant_cases']) or 'no case'}."]
    mcfa = summ["estimators"]["recommended"].get("monte_carlo_false_alarms")
    if mcfa:
        L += ["", f"Monte Carlo over {mcfa['seeds']} noise draws of the {mcfa['cases']} "
              f"constant noisy cases: {mcfa['total']} restarts, in {mcfa['draws_with_restart']}"
              f" of {mcfa['cases'] * mcfa['seeds']} runs."]
    L += ["",
          "## Worst case per estimator", "",
          "| estimator | late error, constant [%] | time to 2 % after a change [s] | "
          "ramp: time to 2 % after its end [s] | missed changes | false alarms | "
          "detection delay [s] | distance to optimum [box widths] | cases within targets |",
          "|---|---|---|---|---|---|---|---|---|"]
    for name in ESTIMATORS:
        s = summ["estimators"][name]

        def w(metric: str, fmt: Any, s: dict = s) -> str:
            if metric not in s:
                return "—"
            return f"{fmt(s[metric]['worst'])} ({s[metric]['case']})"

        fa = (f"{s['false_alarms_total']} (constant, in box: "
              f"{s['false_alarms_constant_in_box']})" if "false_alarms_total" in s else "—")
        d = s["distance_to_optimum"]
        dist = f"{d['worst']:.1e} ({d['case']})"
        if "distance_to_optimum_incl_outside" in s:
            d = s["distance_to_optimum_incl_outside"]
            dist += f"; truth outside the box too: {d['worst']:.1e} ({d['case']})"
        L.append(f"| {name} | {w('late_error_constant', _pct)} | "
                 f"{w('time_to_band_after_change', _s)} | {w('ramp_time_to_band', _s)} | "
                 f"{s['missed_changes_total']} | {fa} | {w('detection_delay', _s)} | "
                 f"{dist} | {s['cases_within_targets']} of {summ['cases']} |")
    L += ["", "## Cases", "",
          "| case | n | m | h [s] | T [s] | cond | noise | model error | truth moves |",
          "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        moves = []
        if r["changes"]:
            moves.append("changes at " + ", ".join(f"{c:g}" for c in r["changes"]) + " s")
        if r["ramp"]:
            moves.append(f"ramp {r['ramp'][0]:g}–{r['ramp'][1]:g} s")
        if not r["truth_in_box"]:
            moves.append("truth outside the box")
        L.append(f"| {r['name']} | {r['n']} | {r['m']} | {r['sample_period']:g} | "
                 f"{r['duration']:g} | {r['box_condition']:.3g} | {r['noise']} | "
                 f"{_pct(r['model_error'], 0)} % | {'; '.join(moves) or 'constant'} |")
    L += ["", "## Results per case", "",
          "| case | estimator | late error [%] | restarts (times [s]) | false alarms | "
          "missed | detection delay [s] | time to 2 % [s] | ratio to tuned RLS | "
          "ramp: time to 2 % [s] | distance to optimum at 10 / 50 / 100 % [box widths] | "
          "covered | targets |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        tg = r["targets"]
        for name in ESTIMATORS:
            e = r["estimators"][name]
            restarts = "—"
            if "restarts" in e:
                times = ", ".join(f"{x:.2f}" for x in e["restart_times"][:4])
                more = ", …" if len(e["restart_times"]) > 4 else ""
                restarts = f"{e['restarts']}" + (f" ({times}{more})" if times else "")
                if "monte_carlo_restarts" in e:
                    mc = e["monte_carlo_restarts"]
                    restarts += f"; MC: in {mc['draws_with_restart']}/{mc['seeds']} draws"
            delay = " / ".join(_s(c["detection_delay"]) for c in e["changes"]) \
                if name == "recommended" and e["changes"] else "—"
            ttb = " / ".join(_s(c["time_to_band"]) for c in e["changes"]) or "—"
            ratio = "—"
            if name == "recommended" and "time_to_band_ratio_to_tuned_rls" in tg:
                ratio = " / ".join(
                    "RLS never" if math.isnan(c["time_to_band"]) else _s(x) for x, c in zip(
                        tg["time_to_band_ratio_to_tuned_rls"],
                        r["estimators"]["rls"]["changes"], strict=True))
            dist = "—"
            if "distance_to_optimum" in e:
                dist = " / ".join(_dist(x) for x in e["distance_to_optimum"].values())
            covered = "—"
            if "coverage" in e:
                cv = e["coverage"]
                covered = f"{sum(cv['single'])}/{len(cv['single'])}"
                if "monte_carlo" in cv:
                    covered += f" (MC {_pct(cv['monte_carlo'], 0)} %)"
            label = name if name != "rls" else f"rls (λ = {e['forgetting_factor']:.6g})"
            ramp = _s(e.get("ramp_time_to_band")) if r["ramp"] else "—"
            missed = e["missed"] if r["changes"] else "—"
            case = r["name"] if name == "recommended" else ""
            verdict = _ok(tg["all"]) if name == "recommended" else ""
            late = " / ".join(_pct(v) for v in e["late_error"])
            L.append(f"| {case} | {label} | {late} | {restarts} | "
                     f"{e.get('false_alarms', '—')} | {missed} | {delay} | {ttb} | {ratio} | "
                     f"{ramp} | {dist} | {covered} | {verdict} |")
    return "\n".join(L) + "\n"


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if isinstance(x, float | np.floating):
        v = float(x)
        return None if math.isnan(v) else ("inf" if math.isinf(v) else v)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def main(argv: list[str] | None = None) -> int:
    """Command line: run the suite, write JSON and Markdown, print the summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="no Monte-Carlo coverage, coarse RLS memory grid")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "trust.json",
                    help="JSON output (the Markdown report goes next to it, .md)")
    ap.add_argument("--cases", default=None,
                    help="comma-separated case names (default: all)")
    args = ap.parse_args(argv)
    names = case_names() if args.cases is None else tuple(args.cases.split(","))
    t0 = time.perf_counter()
    warm = build(names[0])
    for make in (lambda: recommended(warm), lambda: rls(warm, 1.0),
                 lambda: projected_rls(warm, 1.0), lambda: hopfield(warm)):
        make().run(warm.A[:10], warm.y[:10], warm.sample_period)
    results = []
    for name in names:
        r = run_case(build(name), full=not args.quick)
        results.append(r)
        rec = r["estimators"]["recommended"]
        print(f"{name:28s} {r['seconds']:6.1f} s  late {_pct(rec['late_error_max'])} %  "
              f"restarts {rec['restarts']}  targets {_ok(r['targets']['all'])}", flush=True)
    summ = summary(results)
    seconds = time.perf_counter() - t0
    meta = {
        "command": "python benchmarks/trust.py" + (" --quick" if args.quick else ""),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python "
                   f"{platform.python_version()}",
        "date": time.strftime("%Y-%m-%d", time.gmtime()), "seconds": seconds,
        "quick": args.quick, "chunk": CHUNK, "tolerance_s": TOLERANCE, "band": BAND,
        "memory_grid": list(MEMORY_GRID if args.quick else MEMORY_GRID_FULL),
        "prior_samples": PRIOR_SAMPLES, "hopfield_beta": HOPFIELD_BETA,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(_json_safe({"meta": meta, "summary": summ,
                                               "cases": results}), indent=1))
    args.out.with_suffix(".md").write_text(markdown(results, summ, meta))
    print(f"{seconds:.0f} s; wrote {args.out} and {args.out.with_suffix('.md')}")
    for key, t in summ["targets"].items():
        print(f"  {key}: {t}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
