"""Benchmark suite of issues 5 and 17 (B1-B7, cold starts): ``python benchmarks/run.py``.

Everything is measured in this one process on the same data, each timing is the best of
several repeats (the machine may be shared), and every comparison is a ratio of two
timings taken here. The full run writes ``benchmarks/results/latest.json``; ``--quick``
shrinks every size for a smoke run and writes ``benchmarks/results/quick.json`` instead.
"""

from __future__ import annotations

import argparse
import ctypes
import itertools
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "src"))
import cold_start  # noqa: E402
import numpy_reference  # noqa: E402
from _timing import best_interleaved, best_of, machine  # noqa: E402

from hopfield_id.estimators import Gradient, Hopfield, _engine  # noqa: E402
from hopfield_id.estimators import _kernels_batch as KB  # noqa: E402
from hopfield_id.estimators._stream import Stream  # noqa: E402
from hopfield_id.estimators.batch import run_batch  # noqa: E402
from hopfield_id.paper import manipulator as M  # noqa: E402
from hopfield_id.simulation import cosimulate  # noqa: E402


def manipulator_record(n_samples: int) -> tuple[np.ndarray, np.ndarray, M.ManipulatorConfig]:
    """Regression samples of the Section 5.1 plant (compiled co-simulation, 1 ms)."""
    A, y, cfg, _ = manipulator_signals(n_samples)
    return A, y, cfg


def manipulator_signals(n_samples: int
                        ) -> tuple[np.ndarray, np.ndarray, M.ManipulatorConfig, np.ndarray]:
    """:func:`manipulator_record` and the measured signals it was made from (columns in
    the order of ``model.signals``), for the streaming interfaces that take signals."""
    # The settings the quoted B1-B3 numbers were measured with (before issue 12 made the
    # paper's box the reproduction's default).
    cfg = M.make_config("wide-box")
    model = cfg.model()
    t_end = (n_samples - 1) * cfg.sample_period
    sim = cosimulate(
        model, {"g": Gradient(gain=10.0, theta0=cfg.theta_nominal)},
        theta=cfg.theta_schedule(), inputs={"u": cfg.input_signal()}, x0=cfg.x0,
        t_end=t_end, sample_period=cfg.sample_period, fused_substeps=1)
    s = model.linear_regression().samples(sim.signals)
    return s.A[:n_samples], s.y[:n_samples], cfg, np.asarray(sim.signals)[:n_samples]


# The two integrator settings measured: the estimator's default (one sub-step, refined
# where a tanh argument would move by more than the step tolerance) and four fixed
# sub-steps (the previous default).
VARIANTS = {"default": {}, "fixed_4": {"substeps": 4, "step_tolerance": float("inf")}}


def hopfield_for(cfg: M.ManipulatorConfig, variant: str = "default") -> Hopfield:
    return Hopfield(beta=cfg.beta, lower=cfg.lower, upper=cfg.upper, theta0=cfg.theta_nominal,
                    **VARIANTS[variant])


# -- B1 ---------------------------------------------------------------------------------


def compile_c(workdir: Path) -> ctypes.CDLL | None:
    cc = shutil.which("cc")
    if cc is None:
        print("B1: no C compiler (cc) found; the C comparison is skipped")
        return None
    lib = workdir / "hopfield_loop.so"
    src = HERE / "c" / "hopfield_loop.c"
    subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(lib), str(src), "-lm"], check=True)
    dll = ctypes.CDLL(str(lib))
    dll.hopfield_run.restype = ctypes.c_long
    P = ctypes.POINTER(ctypes.c_double)
    dll.hopfield_run.argtypes = [ctypes.c_long, ctypes.c_long] + [P] * 7
    return dll


def b1(quick: bool, repeats: int, workdir: Path) -> dict[str, Any]:
    N = 50_000 if quick else 1_000_000
    A, y, cfg = manipulator_record(N)
    n_np = 2_000 if quick else 20_000
    dll = compile_c(workdir)
    out: dict[str, Any] = {"samples": N}
    for variant in VARIANTS:
        est = hopfield_for(cfg, variant)
        ref = est.run(A, y, cfg.sample_period)  # also compiles
        t_np = best_of(lambda est=est: numpy_reference.hopfield_run(
            est._hp, est.init(), A[:n_np], y[:n_np], cfg.sample_period), 2) / n_np
        th_np, _ = numpy_reference.hopfield_run(est._hp, est.init(), A[:n_np], y[:n_np],
                                                cfg.sample_period)
        fns: dict[str, Callable[[], Any]] = {
            "ours": lambda est=est: est.run(A, y, cfg.sample_period)}
        if dll is not None:
            dts = np.full(N, cfg.sample_period)
            th, er = np.empty((N, 3)), np.empty(N)

            def c_run(est: Hopfield = est, bufs: tuple = (dts, th, er)) -> None:
                args = (est._hp, est.init(), A, y, *bufs)
                ptr = ctypes.POINTER(ctypes.c_double)
                dll.hopfield_run(N, 3, *(v.ctypes.data_as(ptr) for v in args))

            fns["c"] = c_run
        # Ours and C in turn, so that the ratio is not a change of the machine's load.
        t = best_interleaved(fns, repeats)
        ours = t["ours"] / N
        row: dict[str, Any] = {
            "steps_per_s": 1.0 / ours,
            "ratio_vs_numpy": t_np / ours,
            "numpy_max_abs_diff": float(np.max(np.abs(th_np - ref.theta[:n_np]))),
        }
        if dll is not None:
            t_c = t["c"] / N
            row["ratio_vs_c"] = ours / t_c
            row["c_steps_per_s"] = 1.0 / t_c
            row["c_max_abs_diff"] = float(np.max(np.abs(th - ref.theta)))
        else:
            row["ratio_vs_c"] = None
        out[variant] = row
    default = out["default"]
    out.update({k: default[k] for k in ("steps_per_s", "ratio_vs_numpy", "ratio_vs_c")})
    return out


# -- B2 ---------------------------------------------------------------------------------


def _rls(n: int, theta0: np.ndarray):
    from hopfield_id.estimators.rls import RecursiveLeastSquares as RLS

    return RLS(forgetting_factor=0.999, initial_covariance=100.0, covariance_bound=None,
               theta0=theta0)


def _kalman(n: int, theta0: np.ndarray):
    from hopfield_id.estimators.kalman import KalmanFilter

    return KalmanFilter(process_noise=1e-6, measurement_noise=0.1, initial_covariance=100.0,
                        theta0=theta0)


def b2(quick: bool, repeats: int) -> dict[str, Any]:
    K = 2_000 if quick else 20_000
    A, y, cfg, Z = manipulator_signals(K)
    a, yy = A[:, 0, :], y[:, 0]
    dt = cfg.sample_period
    out: dict[str, Any] = {"samples": K}

    def per_sample(est: Any) -> float:
        def go() -> None:
            s = est.init()
            for k in range(K):
                s = est.update(s, a[k], yy[k], dt)
        go()
        return best_of(go, repeats) / K * 1e6

    out["hopfield_us"] = per_sample(hopfield_for(cfg))
    out["hopfield_fixed_4_us"] = per_sample(hopfield_for(cfg, "fixed_4"))
    out["gradient_us"] = per_sample(Gradient(gain=10.0, theta0=cfg.theta_nominal))
    out["rls_us"] = per_sample(_rls(3, cfg.theta_nominal))
    try:
        import padasip

        def pada() -> None:
            f = padasip.filters.FilterRLS(3, mu=0.999, w=cfg.theta_nominal.copy())
            for k in range(K):
                f.adapt(yy[k], a[k])
        pada()
        out["padasip_rls_us"] = best_of(pada, repeats) / K * 1e6
    except ImportError:
        out["padasip_rls_us"] = None
        print("B2: padasip not installed; skipped")
    try:
        from filterpy.kalman import KalmanFilter as FKF

        def fkf() -> None:
            f = FKF(dim_x=3, dim_z=1)
            f.x = cfg.theta_nominal.reshape(3, 1).copy()
            f.F = np.eye(3)
            f.P *= 100.0
            f.Q = 1e-6 * np.eye(3)
            f.R = np.array([[0.1]])
            for k in range(K):
                f.predict()
                f.update(yy[k], H=a[k].reshape(1, 3))
        fkf()
        out["filterpy_kf_us"] = best_of(fkf, repeats) / K * 1e6
    except ImportError:
        out["filterpy_kf_us"] = None
        print("B2: filterpy not installed; skipped")
    if out["padasip_rls_us"]:
        out["padasip_rls_over_hopfield"] = out["padasip_rls_us"] / out["hopfield_us"]
    out.update(_stream_and_breakdown(hopfield_for(cfg), a, yy, dt, repeats))
    if out["padasip_rls_us"]:
        out["padasip_rls_over_hopfield_stream"] = (out["padasip_rls_us"]
                                                   / out["hopfield_stream_us"])
    out.update(_online(cfg, Z, repeats))
    return out


def _online(cfg: M.ManipulatorConfig, Z: np.ndarray, repeats: int) -> dict[str, Any]:
    """:class:`~hopfield_id.simulation.OnlineEstimator` per sample (issue 17 item 2).

    One measurement as a user gives it (a dict signal -> float, a float time stamp), the
    model's regression evaluated, the Hopfield step and the estimate returned, against
    the bare ``update(state, a, y, dt)`` on the same samples (the regression rows made
    beforehand) and the regression evaluation of one row alone (``compiled.row``, the
    function ``update`` and ``samples`` evaluate rows with), timed in turn.
    """
    from hopfield_id.simulation.online import OnlineEstimator

    model = cfg.model()
    reg = model.linear_regression()
    est = hopfield_for(cfg)
    K = Z.shape[0]
    dt = cfg.sample_period
    rows = [dict(zip(reg.signals, map(float, z), strict=True)) for z in Z]
    times = [k * dt for k in range(K)]
    s = reg.samples(Z)
    a_rows = [s.A[k, 0].copy() for k in range(K)]
    y_rows = [float(v) for v in s.y[:, 0]]
    z_rows = [z.copy() for z in Z]
    row_fn = reg.compiled.row
    out_row = np.empty(len(reg.compiled.expressions))

    def online() -> None:
        o = OnlineEstimator(model, est)
        for k in range(K):
            o.update(times[k], rows[k])

    # The derivative-free path: the measured acceleration is not given, and the regression
    # entries are passed through a state-variable filter per sample.
    from hopfield_id.data.derivatives import StateVariableFilter

    svf = StateVariableFilter(order=2, cutoff=50.0, sample_period=dt)
    measured = [s for s in reg.signals if s in model.states or s in model.inputs]
    rows_no_derivative = [{k: r[k] for k in measured} for r in rows]

    def online_filtered() -> None:
        o = OnlineEstimator(model, est, signal_filter=svf)
        for k in range(K):
            o.update(times[k], rows_no_derivative[k])

    def update() -> None:
        state = est.init()
        for k in range(K):
            state = est.update(state, a_rows[k], y_rows[k], dt)

    def regressor() -> None:
        for k in range(K):
            row_fn(z_rows[k], out_row)

    fns = {"online": online, "online_filtered": online_filtered, "update": update,
           "regressor": regressor}
    for fn in fns.values():
        fn()
    t = best_interleaved(fns, max(3, repeats))
    us = {k: v / K * 1e6 for k, v in t.items()}
    return {"online_update_us": us["online"], "online_filtered_update_us": us["online_filtered"],
            "online_filtered_over_online": us["online_filtered"] / us["online"],
            "online_bare_update_us": us["update"],
            "online_regressor_us": us["regressor"],
            "online_over_update": us["online"] / us["update"],
            "online_over_regressor_plus_update": us["online"] / (us["update"]
                                                                 + us["regressor"])}


def _stream_and_breakdown(est: Hopfield, a: np.ndarray, yy: np.ndarray, dt: float,
                          repeats: int) -> dict[str, Any]:
    """Where the time of one ``update`` call goes, and the in-place stream.

    Each part is a loop over the same samples timed in turn with the others (best of
    ``repeats``); the loop that only fetches the samples (``caller``) is subtracted:
    ``update`` = Python side (checks, state copy, method call) + ``_engine`` wrapper +
    Numba dispatcher (argument unboxing and type dispatch, timed on a jitted no-op with
    the same argument types) + the compiled call (the step and its small allocations).
    """
    import numba

    K = a.shape[0]
    rows = [a[k] for k in range(K)]  # views made once: the caller's cost is not ours
    outs = [float(v) for v in yy]
    kind, hp = est.kind, est._hp
    entry = _engine._ENTRIES[kind].step_one_output
    z0 = est.init()

    @numba.njit(nogil=True)
    def noop3(hp, z, a, y0, h):  # type: ignore[no-untyped-def]
        return 0

    @numba.njit(nogil=True)
    def noop2(mem, a, y0, h):  # type: ignore[no-untyped-def]
        return 0

    stream = Stream(est)
    one, mem = stream._one, stream._mem
    noop3(hp, z0, rows[0], 0.5, dt)
    noop2(mem, rows[0], 0.5, dt)

    def caller() -> None:
        for k in range(K):
            rows[k], outs[k]

    def update() -> None:
        s = z0
        for k in range(K):
            s = est.update(s, rows[k], outs[k], dt)

    def copy() -> None:
        for k in range(K):
            rows[k], outs[k]
            z0.copy()

    def engine_call() -> None:
        z = z0.copy()
        for k in range(K):
            _engine.step_one_output(kind, hp, z, rows[k], outs[k], dt)

    def compiled_call() -> None:
        z = z0.copy()
        for k in range(K):
            entry(hp, z, rows[k], outs[k], dt)

    def dispatch() -> None:
        z = z0.copy()
        for k in range(K):
            noop3(hp, z, rows[k], outs[k], dt)

    def stream_update() -> None:
        s = Stream(est)
        for k in range(K):
            s.update(rows[k], outs[k], dt)

    def stream_call() -> None:
        for k in range(K):
            one(mem, rows[k], outs[k], dt)

    def stream_dispatch() -> None:
        for k in range(K):
            noop2(mem, rows[k], outs[k], dt)

    fns = {"caller": caller, "update": update, "copy": copy, "engine_call": engine_call,
           "compiled_call": compiled_call, "dispatch": dispatch,
           "stream_update": stream_update, "stream_call": stream_call,
           "stream_dispatch": stream_dispatch}
    for fn in fns.values():
        fn()
    t = best_interleaved(fns, max(3, repeats))
    us = {k: (v - t["caller"]) / K * 1e6 for k, v in t.items() if k != "caller"}
    breakdown = {
        "total": us["update"],
        "python_checks_and_call": us["update"] - us["engine_call"] - us["copy"],
        "state_copy": us["copy"],
        "engine_wrapper": us["engine_call"] - us["compiled_call"],
        "numba_dispatch": us["dispatch"],
        "compiled_step": us["compiled_call"] - us["dispatch"],
    }
    stream_parts = {
        "total": us["stream_update"],
        "python_checks_and_call": us["stream_update"] - us["stream_call"],
        "numba_dispatch": us["stream_dispatch"],
        "compiled_step": us["stream_call"] - us["stream_dispatch"],
    }
    return {"hopfield_update_breakdown_us": breakdown,
            "hopfield_stream_us": us["stream_update"],
            "hopfield_stream_breakdown_us": stream_parts,
            "hopfield_update_same_loop_us": us["update"],
            "update_over_stream": us["update"] / us["stream_update"]}


# -- B3 ---------------------------------------------------------------------------------


def compile_c_batch(workdir: Path) -> ctypes.CDLL | None:
    """``c/hopfield_batch.c`` at ``-O3 -march=native`` with OpenMP.

    ``-ffp-contract=off`` keeps a*b + c unfused, as Numba does without fastmath (the
    arithmetic, and so the results, are the kernel's); ``-fno-trapping-math`` and
    ``-fno-math-errno`` change no value, they let GCC if-convert and vectorise the
    branch-free lane code (LLVM does that by default).
    """
    cc = shutil.which("cc")
    if cc is None:
        print("B3: no C compiler (cc) found; the C batch is skipped")
        return None
    lib = workdir / "hopfield_batch.so"
    flags = ["-O3", "-march=native", "-ffp-contract=off", "-fno-trapping-math",
             "-fno-math-errno", "-fopenmp"]
    subprocess.run([cc, *flags, "-shared", "-fPIC", "-o", str(lib),
                    str(HERE / "c" / "hopfield_batch.c"), "-lm"], check=True)
    dll = ctypes.CDLL(str(lib))
    dll.hopfield_batch.restype = ctypes.c_long
    P = ctypes.POINTER(ctypes.c_double)
    dll.hopfield_batch.argtypes = ([ctypes.c_long] * 3 + [P] * 5 + [ctypes.c_long] + [P] * 3
                                   + [ctypes.POINTER(ctypes.c_long), ctypes.c_int])
    return dll


def b3(quick: bool, repeats: int, workdir: Path) -> dict[str, Any]:
    B, N = (100, 3_000) if quick else (1_000, 30_000)
    A1, y1, cfg = manipulator_record(N)
    rng = np.random.default_rng(0)
    # B noise realisations of the measured acceleration (y), one regressor record.
    ys = y1[None] + 0.05 * rng.normal(size=(B, N, 1))
    As = np.broadcast_to(A1, (B, N, 1, 3))
    As = np.ascontiguousarray(As)
    est = hopfield_for(cfg)
    run_batch(est, As[:16, :10], ys[:16, :10], cfg.sample_period, threads=1)
    out: dict[str, Any] = {"trajectories": B, "samples": N, "substeps": est.substeps,
                           "lanes": KB.LANES, "lanes_match_libm": KB.lanes_match_libm()}
    # Two ways to keep the results: every estimate (B x N x n floats, 720 MB here, whose
    # first-touch page faults serialise the threads) and only the final state with the
    # RMS prediction error (record_every=N), which is what a sweep needs.
    for mode, every in (("", 1), ("summary_", N)):
        t = best_interleaved({threads: lambda th=threads, ev=every: run_batch(
            est, As, ys, cfg.sample_period, threads=th, record_every=ev)
            for threads in (1, 2)}, repeats)
        out[f"{mode}traj_steps_per_s_1_thread"] = B * N / t[1]
        out[f"{mode}traj_steps_per_s_2_threads"] = B * N / t[2]
        out[f"{mode}speedup_2_threads"] = (out[f"{mode}traj_steps_per_s_2_threads"]
                                           / out[f"{mode}traj_steps_per_s_1_thread"])
    out.update(_b3_limits(est, As, ys, cfg.sample_period, repeats, workdir))
    return out


def _b3_limits(est: Hopfield, As: np.ndarray, ys: np.ndarray, dt: float, repeats: int,
               workdir: Path) -> dict[str, Any]:
    """Summary mode (final state and squared errors only) of the vectorised batch, of the
    per-trajectory kernels and of the C batch, timed in turn on the same arrays."""
    import numba

    B, N = As.shape[:2]
    hp = np.ascontiguousarray(np.stack([est._hp] * B))
    z0 = np.stack([est.init()] * B)
    dts = np.full(N, dt)
    scalar = _engine._ENTRIES[est.kind].run_batch_every
    res: dict[str, dict[str, np.ndarray]] = {}

    def buffers() -> tuple[np.ndarray, ...]:
        return (z0.copy(), np.empty((B, 1, 3)), np.empty((B, 1, 1)), np.empty((B, 1)),
                np.empty(B, dtype=np.int64))

    def ours() -> None:
        z, th, er, sq, failed = buffers()
        KB.hopfield_lanes(hp, z, As, ys, dts, N, th, er, sq, failed)
        res["ours"] = {"z": z, "sq": sq[:, 0]}

    def per_trajectory() -> None:
        z, th, er, sq, failed = buffers()
        scalar(hp, z, As, ys, dts, N, th, er, sq, failed)
        res["scalar"] = {"z": z, "sq": sq[:, 0]}

    dll = compile_c_batch(workdir)

    def c_batch(threads: int) -> None:
        z, th, er, sq, failed = buffers()
        ptr = ctypes.POINTER(ctypes.c_double)
        dll.hopfield_batch(B, N, 3, *(v.ctypes.data_as(ptr) for v in (hp, z, As, ys, dts)),
                           N, th.ctypes.data_as(ptr), er.ctypes.data_as(ptr),
                           sq.ctypes.data_as(ptr),
                           failed.ctypes.data_as(ctypes.POINTER(ctypes.c_long)), threads)
        res["c"] = {"z": z, "sq": sq[:, 0]}

    out: dict[str, Any] = {}
    previous = numba.get_num_threads()
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            fns: dict[str, Callable[[], Any]] = {"ours": ours, "scalar": per_trajectory}
            if dll is not None:
                fns["c"] = lambda th=threads: c_batch(th)
            for fn in fns.values():
                fn()
            t = best_interleaved(fns, repeats)
            suffix = "1_thread" if threads == 1 else "2_threads"
            out[f"lanes_traj_steps_per_s_{suffix}"] = B * N / t["ours"]
            out[f"scalar_traj_steps_per_s_{suffix}"] = B * N / t["scalar"]
            out[f"lanes_over_scalar_{suffix}"] = t["scalar"] / t["ours"]
            if dll is not None:
                out[f"c_batch_traj_steps_per_s_{suffix}"] = B * N / t["c"]
                out[f"ratio_vs_c_batch_{suffix}"] = t["c"] / t["ours"]
    finally:
        numba.set_num_threads(previous)
    for other in ("scalar", "c"):
        if other in res:
            out[f"{other}_max_abs_diff"] = max(
                float(np.max(np.abs(res[other][k] - res["ours"][k]))) for k in ("z", "sq"))
    # The headline: C batch time / ours on both cores.
    out["ratio_vs_c_batch"] = out.get("ratio_vs_c_batch_2_threads")
    return out


# -- B4 ---------------------------------------------------------------------------------


def _cost_per_step(est: Any, A: np.ndarray, y: np.ndarray, budget: float) -> float:
    """Seconds per replayed sample, with as many samples as fit in ``budget`` seconds."""
    est.run(A[:2], y[:2], 1e-3)
    t = best_of(lambda: est.run(A[:2], y[:2], 1e-3), 1) / 2
    k = int(min(A.shape[0], max(2, budget / max(t, 1e-9))))
    return best_of(lambda: est.run(A[:k], y[:k], 1e-3), 2) / k


def b4(quick: bool) -> dict[str, Any]:
    ns = [3, 30, 300] if quick else [3, 30, 300, 1000]
    budget = 0.05 if quick else 0.4
    rng = np.random.default_rng(1)
    out: dict[str, Any] = {"n": ns, "m1": {}, "m_n_over_3": {}}
    for key, m_of in (("m1", lambda n: 1), ("m_n_over_3", lambda n: max(1, n // 3))):
        table: dict[str, list[float]] = {"hopfield": [], "gradient": [], "rls": [], "kalman": []}
        for n in ns:
            m = m_of(n)
            N = 2_000 if n <= 30 else 60
            A = rng.normal(size=(N, m, n)) / np.sqrt(n)  # persistently exciting
            y = A @ rng.uniform(-1, 1, size=n) + 0.01 * rng.normal(size=(N, m))
            th0 = np.zeros(n)
            ests = {
                "hopfield": Hopfield(beta=1.0, lower=-2 * np.ones(n), upper=2 * np.ones(n),
                                     theta0=th0),
                "gradient": Gradient(gain=10.0, theta0=th0),
                "rls": _rls(n, th0),
                "kalman": _kalman(n, th0),
            }
            for name, est in ests.items():
                table[name].append(_cost_per_step(est, A, y, budget))
        out[key] = table
        logn = np.log(ns)
        out[f"{key}_loglog_slope"] = {
            name: float(np.polyfit(logn, np.log(v), 1)[0]) for name, v in table.items()}
    return out


# -- B5 ---------------------------------------------------------------------------------


def six_parameter_model():
    import sympy

    from hopfield_id.model.graybox import GrayBoxModel
    from hopfield_id.model.parameters import Parameter

    x, v, u = sympy.symbols("x v u", real=True)
    th = sympy.symbols("a1:7", real=True)
    params = [Parameter(f"a{i + 1}", nom, lo, up) for i, (nom, lo, up) in enumerate(
        [(-1.0, -3.0, 0.5), (0.5, -1.0, 2.0), (-0.5, -2.0, 0.0), (0.3, -1.0, 1.0),
         (1.0, 0.5, 2.0), (1.0, 0.2, 2.0)])]
    return GrayBoxModel(
        name="six", states=("x", "v"), inputs=("u",), parameters=params,
        equations={"x": v, "v": th[0] * x * sympy.exp(th[1] * x) + th[2] * v
                   + th[3] * sympy.sin(th[4] * x) + th[5] * u})


def b5(quick: bool) -> dict[str, Any]:
    from hopfield_id.estimators import HighOrderHopfield
    from hopfield_id.model import get_model
    from hopfield_id.signals import Multisine
    from hopfield_id.simulation.plant import simulate_plant

    N = 500 if quick else 5_000
    out: dict[str, Any] = {}
    for model in (get_model("nonlip"), six_parameter_model()):
        ns = len(model.states)
        rec = simulate_plant(model, theta=lambda t, mm=model: np.broadcast_to(
            mm.theta_nominal, (np.size(t), mm.n_parameters)) if np.ndim(t) else mm.theta_nominal,
            inputs={"u": Multisine(frequencies=(0.3, 0.7, 1.1), amplitudes=0.5)},
            x0=[0.1] * ns, t_end=(N - 1) * 1e-3, sample_period=1e-3)
        Z = rec.signals()
        row: dict[str, Any] = {}
        for order in (1, 2, 3, "exact"):
            key = str(order)
            try:
                if order == "exact":
                    est = HighOrderHopfield(model, beta=1.0, variant="exact")
                else:
                    est = HighOrderHopfield(model, beta=1.0, variant="taylor", order=order)
                est.run(Z[:5], 1e-3)
                row[key] = best_of(lambda est=est, Z=Z: est.run(Z, 1e-3), 3) / N
            except Exception as exc:
                row[key] = None
                row[f"{key}_error"] = f"{type(exc).__name__}: {exc}"[:200]
        out[model.name] = row
    return out


# -- B7 ---------------------------------------------------------------------------------

#: The regression-family entries of the registry that B7 times (every one of them).
B7_ESTIMATORS = ("recommended", "hopfield", "gradient", "rls", "projected_rls", "kf", "nlms",
                 "sliding_window", "cls", "bgf", "filtered_hopfield")
#: Per-sample cost above which a larger n is not timed (predicted from the last measured
#: n with the estimator's fitted growth, at least cubic): it would take minutes for a
#: figure the fit already gives.
B7_SKIP_ABOVE_S = 2.0
REALTIME_S = 1e-3  # the budget of one sample in a 1 kHz loop


def _b7_problem(n: int, m: int) -> Any:
    """The registry's :class:`Problem` for n parameters in the box [-2, 2]^n, m outputs
    per sample, 1 ms sampling (a plain namespace stands for the model: the entries read
    only its parameter and output counts)."""
    from types import SimpleNamespace

    from hopfield_id.estimators.registry import Problem

    return Problem(model=SimpleNamespace(n_parameters=n, n_outputs=m),
                   lower=-2.0 * np.ones(n), upper=2.0 * np.ones(n), theta0=np.zeros(n),
                   sample_period=1e-3)


def _b7_settings(name: str, n: int) -> dict[str, Any]:
    """Study settings that scale with n: the registry's trace and gain bounds are set for
    a few parameters (1e4 and 100 P0 against trace(P0 I) = 10 n); B7 keeps them the same
    multiple of trace(P0 I) as at n = 3, so they neither refuse the settings nor cap the
    covariance from the first sample at large n (costs do not depend on the values)."""
    from hopfield_id.estimators.registry import P0, TRACE_BOUND

    if name in ("rls", "projected_rls", "cls"):
        return {"covariance_bound": TRACE_BOUND * max(1.0, n / 3)}
    if name == "bgf":
        return {"gain_bound": 100.0 * P0 * max(1.0, n / 3)}
    return {}


def _b7_record(rng: np.random.Generator, N: int, m: int, n: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """N persistently exciting samples of m outputs (rows of norm about 1), y = A theta
    + 1 % noise with theta in the box."""
    A = rng.normal(size=(N, m, n)) / np.sqrt(n)
    y = A @ rng.uniform(-1.0, 1.0, size=n) + 0.01 * rng.normal(size=(N, m))
    return A, y


def _b7_cost(est: Any, A: np.ndarray, y: np.ndarray, budget: float) -> tuple[float, int, int]:
    """Seconds per sample of ``est.run`` over the first k samples of the record, k chosen
    so that the repeats fit in ``budget`` (at least 2 samples), best of the repeats
    (3 for cheap steps, 1 when one sample takes over 10 ms). Returns (cost, k, repeats)."""
    est.run(A[:2], y[:2], 1e-3)  # compiles this kind's entry point (once per process)
    probe = best_of(lambda: est.run(A[:2], y[:2], 1e-3), 1) / 2
    repeats = 3 if probe < 1e-4 else 2 if probe < 1e-2 else 1
    k = int(min(A.shape[0], max(2, budget / (repeats * max(probe, 1e-9)))))
    if k <= 2 and repeats == 1:
        return probe, 2, 1
    return best_of(lambda: est.run(A[:k], y[:k], 1e-3), repeats) / k, k, repeats


def _fit_exponent(ns: list[int], costs: list[float | None], n_min: int,
                  last: int | None = None) -> float | None:
    """Least-squares slope of log cost against log n over the measured n >= n_min (only
    the ``last`` largest measured ones when given)."""
    pts = [(math.log(n), math.log(c)) for n, c in zip(ns, costs, strict=True)
           if c is not None and n >= n_min]
    if last is not None:
        pts = pts[-last:]
    if len(pts) < 2:
        return None
    x, yv = np.array(pts).T
    return float(np.polyfit(x, yv, 1)[0])


def _realtime_crossing(ns: list[int], costs: list[float | None], slope: float | None
                       ) -> dict[str, Any]:
    """The n at which the per-sample cost reaches :data:`REALTIME_S`: interpolated in
    log-log between the two measured sizes around it, or extrapolated past the last
    measured size with the large-n exponent (``how`` says which)."""
    pts = [(n, c) for n, c in zip(ns, costs, strict=True) if c is not None]
    if pts[0][1] >= REALTIME_S:
        return {"n": float(pts[0][0]), "how": "at or below the smallest n"}
    for (n0, c0), (n1, c1) in itertools.pairwise(pts):
        if c0 < REALTIME_S <= c1:
            f = math.log(REALTIME_S / c0) / math.log(c1 / c0)
            return {"n": float(math.exp(math.log(n0) + f * math.log(n1 / n0))),
                    "how": "interpolated"}
    if slope is None or slope <= 0.05:
        return {"n": None, "how": "cost does not grow measurably"}
    n_last, c_last = pts[-1]
    n_cross = n_last * (REALTIME_S / c_last) ** (1.0 / slope)
    if n_cross > 10 * n_last:
        # Further out the fit says nothing (memory, cache sizes change the exponent).
        return {"n": None, "above": 10 * n_last,
                "how": f"above {10 * n_last} (not extrapolated past 10x the largest n)"}
    return {"n": float(n_cross), "how": "extrapolated with the large-n exponent"}


def b7(quick: bool) -> dict[str, Any]:
    """How the per-sample cost grows with n (issue 17 item 3).

    Every regression estimator of the registry, built by ``ESTIMATORS[name].build`` as
    ``compare`` builds it, replayed by ``est.run`` (the compiled loop of ``estimate``,
    ``compare`` and sweeps) on generated records, n = 3 ... 1000, m = 1 and 7. Each cost
    is also a ratio to the baseline, gradient at n = 3, m = 1, timed in this process
    before and after the sweep (the smaller kept: the two show the machine's drift).
    """
    from hopfield_id.estimators.registry import ESTIMATORS

    ns = [3, 10, 30, 100] if quick else [3, 10, 30, 100, 300, 1000]
    ms = [1, 7]
    budget = 0.02 if quick else 0.25
    rng = np.random.default_rng(7)

    def baseline() -> float:
        est = ESTIMATORS["gradient"].build(_b7_problem(3, 1))
        A, y = _b7_record(np.random.default_rng(0), 5_000, 1, 3)
        est.run(A, y, 1e-3)
        return best_of(lambda: est.run(A, y, 1e-3), 5) / A.shape[0]

    base_before = baseline()
    table: dict[str, dict[str, Any]] = {}
    for m in ms:
        for n in ns:
            # One record per size, long enough for the cheapest estimator's budget (and
            # at most 16 MB); each estimator replays a prefix of it.
            N = int(max(4, min(3_000, 2e6 / (m * n))))
            A, y = _b7_record(rng, N, m, n)
            problem = _b7_problem(n, m)
            for name in B7_ESTIMATORS:
                row = table.setdefault(f"{name}/m{m}", {
                    "estimator": name, "m": m, "n": [], "s_per_sample": [],
                    "samples_timed": [], "repeats": [], "skipped": {}})
                done = [(nn, c) for nn, c in zip(row["n"], row["s_per_sample"], strict=True)
                        if c is not None]
                if done:
                    n0, c0 = done[-1]
                    grow = max(3.0, _fit_exponent(*zip(*done, strict=True), 0) or 0.0)
                    predicted = c0 * (n / n0) ** grow
                    if predicted > B7_SKIP_ABOVE_S:
                        row["n"].append(n)
                        row["s_per_sample"].append(None)
                        row["samples_timed"].append(0)
                        row["repeats"].append(0)
                        row["skipped"][str(n)] = (
                            f"predicted {predicted:.3g} s per sample (n^{grow:.1f} from "
                            f"n = {n0}): not timed, the fit gives it")
                        continue
                est = ESTIMATORS[name].build(problem, **_b7_settings(name, n))
                cost, k, rep = _b7_cost(est, A, y, budget)
                row["n"].append(n)
                row["s_per_sample"].append(cost)
                row["samples_timed"].append(k)
                row["repeats"].append(rep)
            print(f"B7: m = {m}, n = {n} done", flush=True)
    base_after = baseline()
    base = min(base_before, base_after)
    # The exponent of the three largest measured sizes: at small n the fixed cost of a
    # call (dispatch, record checks, allocation) hides the growth.
    for row in table.values():
        c = row["s_per_sample"]
        row["x_baseline"] = [None if v is None else v / base for v in c]
        row["exponent_all_n"] = _fit_exponent(ns, c, 0)
        row["exponent_large_n"] = _fit_exponent(ns, c, 0, last=3)
        row["exponent_large_n_sizes"] = [n for n, v in zip(ns, c, strict=True)
                                         if v is not None][-3:]
        row["realtime_1khz"] = _realtime_crossing(ns, c, row["exponent_large_n"])
        if not row["skipped"]:
            del row["skipped"]
    out: dict[str, Any] = {
        "path": "est.run(A, y, 1e-3) over a generated record (the compiled replay of "
                "estimate, compare and sweeps), estimators built by "
                "ESTIMATORS[name].build as compare builds them",
        "n": ns, "m": ms,
        "baseline": "gradient, n = 3, m = 1, est.run per sample",
        "baseline_s_per_sample": base,
        "baseline_before_after_s": [base_before, base_after],
        "exponent_fit": "log-log least squares over the three largest measured n "
                        "(exponent_large_n, sizes in exponent_large_n_sizes) and over every "
                        "measured n (exponent_all_n)",
        "realtime_budget_s": REALTIME_S,
        "estimators": table,
    }
    out["plot"] = _b7_plot(out, quick)
    return out


def _b7_plot(res: dict[str, Any], quick: bool) -> str | None:
    """``results/scaling.png`` (``scaling_quick.png`` with --quick): cost per sample
    against n, log-log, one panel per m, the 1 kHz budget as a line."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("B7: matplotlib not installed; no plot")
        return None
    fig, axes = plt.subplots(1, len(res["m"]), figsize=(11, 4.5), sharey=True)
    names = list(dict.fromkeys(row["estimator"] for row in res["estimators"].values()))
    # One colour and marker per estimator, the same in both panels (eleven lines: the
    # default cycle of ten colours would repeat one).
    colours = [*plt.cm.tab20(np.linspace(0, 1, 20))[::2].tolist(), [0.0, 0.0, 0.0, 1.0]]
    markers = "osD^v<>ph*X"
    for ax, m in zip(np.atleast_1d(axes), res["m"], strict=True):
        for row in res["estimators"].values():
            if row["m"] != m:
                continue
            pts = [(n, c) for n, c in zip(row["n"], row["s_per_sample"], strict=True)
                   if c is not None]
            p = row["exponent_large_n"]
            i = names.index(row["estimator"]) % len(markers)
            label = row["estimator"] + ("" if p is None else f" (n^{p:.2f})")
            ax.loglog(*zip(*pts, strict=True), "-", marker=markers[i], ms=4,
                      color=colours[i % len(colours)], label=label)
        ax.axhline(REALTIME_S, color="k", ls="--", lw=0.8)
        ax.text(res["n"][-1], REALTIME_S * 1.3, "1 ms: 1 kHz budget", fontsize=8,
                ha="right")
        ax.set_xlabel("parameters n")
        ax.set_title(f"m = {m} output{'s' if m > 1 else ''} per sample")
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=7, loc="upper left", ncol=2)
    np.atleast_1d(axes)[0].set_ylabel("seconds per sample (est.run)")
    fig.suptitle("B7: per-sample cost against n (exponent: the three largest measured n)")
    fig.tight_layout()
    path = HERE / "results" / ("scaling_quick.png" if quick else "scaling.png")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return str(path.relative_to(HERE.parent))


# -- B6 ---------------------------------------------------------------------------------


def b6(quick: bool, workdir: Path) -> dict[str, Any]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(HERE.parent / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env["NUMBA_CACHE_DIR"] = str(workdir / "numba_cache")
    env["HOPFIELD_ID_CACHE_DIR"] = str(workdir / "hopfield_cache")
    env["MPLBACKEND"] = "Agg"
    def command(*names: str) -> list[str]:
        cmd = [sys.executable, "-c", "import sys; from hopfield_id.cli import main; "
               "sys.exit(main(sys.argv[1:]))", "reproduce", *names,
               "--out", str(workdir / "reproduce"), "--overwrite"]
        return [*cmd, "--quick"] if quick else cmd

    def timed(argv: list[str]) -> float:
        t0 = time.perf_counter()
        subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL)
        return time.perf_counter() - t0

    imports = "import numpy, scipy, scipy.integrate, sympy, numba, matplotlib.pyplot, pandas"
    import_s = min(timed([sys.executable, "-c", imports]) for _ in range(3))
    # The main job: every paper experiment (`hopfield-id reproduce`), cold then warm.
    cold = timed(command())
    warm = min(timed(command()) for _ in range(2))
    warm_manipulator = min(timed(command("manipulator")) for _ in range(2))
    return {"import_s": import_s, "cold_s": cold, "warm_s": warm,
            "warm_over_import": warm / import_s, "warm_manipulator_s": warm_manipulator,
            "experiments": "all", "quick_reproduce": quick}


def cold(quick: bool) -> dict[str, Any]:
    """Cold start (empty caches) of each entry point; see ``cold_start.py``."""
    names = ["reproduce_manipulator_quick"] if quick else None
    per = cold_start.cold_starts(names, repeats=1 if quick else 2)
    return {"reproduce_manipulator_quick_s": per["reproduce_manipulator_quick"]["cold_s"],
            "entry_points": per}


def print_table(res: dict[str, Any]) -> None:
    def f(v: Any, spec: str = ".3g") -> str:
        return "n/a" if v is None else format(v, spec)

    r1 = res["B1"]
    print("\n| bench | metric | value |\n|---|---|---|")
    for variant in VARIANTS:
        row = r1[variant]
        print(f"| B1 | Hopfield run, {variant}: steps/s | {f(row['steps_per_s'])} |")
        print(f"| B1 | ... NumPy-loop time / ours | {f(row['ratio_vs_numpy'])} |")
        print(f"| B1 | ... ours / C time | {f(row.get('ratio_vs_c'))} |")
    r2 = res["B2"]
    for k in ("hopfield_us", "hopfield_fixed_4_us", "gradient_us", "rls_us",
              "padasip_rls_us", "filterpy_kf_us", "padasip_rls_over_hopfield",
              "hopfield_stream_us", "padasip_rls_over_hopfield_stream",
              "online_update_us", "online_filtered_update_us",
              "online_filtered_over_online", "online_bare_update_us", "online_regressor_us",
              "online_over_update", "online_over_regressor_plus_update"):
        print(f"| B2 | {k} | {f(r2.get(k))} |")
    for part, v in r2["hopfield_update_breakdown_us"].items():
        print(f"| B2 | update breakdown: {part} (us) | {f(v)} |")
    for part, v in r2["hopfield_stream_breakdown_us"].items():
        print(f"| B2 | stream breakdown: {part} (us) | {f(v)} |")
    r3 = res["B3"]
    for k in ("traj_steps_per_s_1_thread", "traj_steps_per_s_2_threads", "speedup_2_threads",
              "summary_traj_steps_per_s_1_thread", "summary_traj_steps_per_s_2_threads",
              "summary_speedup_2_threads", "lanes_traj_steps_per_s_1_thread",
              "lanes_traj_steps_per_s_2_threads", "scalar_traj_steps_per_s_1_thread",
              "scalar_traj_steps_per_s_2_threads", "c_batch_traj_steps_per_s_1_thread",
              "c_batch_traj_steps_per_s_2_threads", "ratio_vs_c_batch_1_thread",
              "ratio_vs_c_batch", "c_max_abs_diff", "scalar_max_abs_diff"):
        print(f"| B3 | {k} ({r3['trajectories']}x{r3['samples']}) | {f(r3.get(k))} |")
    r4 = res["B4"]
    for key in ("m1", "m_n_over_3"):
        for name, v in r4[key].items():
            vals = ", ".join(f(x) for x in v)
            print(f"| B4 | {key} {name} s/step at n={r4['n']} | {vals} "
                  f"(slope {r4[key + '_loglog_slope'][name]:.2f}) |")
        i = len(r4["n"]) - 1
        print(f"| B4 | {key} RLS/Hopfield, RLS/gradient at n={r4['n'][i]} | "
              f"{f(r4[key]['rls'][i] / r4[key]['hopfield'][i])}, "
              f"{f(r4[key]['rls'][i] / r4[key]['gradient'][i])} |")
    for model, row in res["B5"].items():
        vals = ", ".join(f"{k}: {f(v)}" for k, v in row.items() if not k.endswith("_error"))
        print(f"| B5 | {model} s/step (order: ...) | {vals} |")
    r6 = res["B6"]
    for k in ("import_s", "cold_s", "warm_s", "warm_over_import"):
        print(f"| B6 | {k} | {f(r6[k])} |")
    print_b7(res["B7"])
    for name, row in res["cold_start"]["entry_points"].items():
        print(f"| cold start | {name}: cold / warm (s) | {f(row['cold_s'])} / "
              f"{f(row['warm_s'])} |")


def print_b7(r7: dict[str, Any]) -> None:
    """B7 rows: cost per sample at the largest timed n, exponent, 1 kHz crossing."""
    def f(v: Any, spec: str = ".3g") -> str:
        return "n/a" if v is None else format(v, spec)

    for row in r7["estimators"].values():
        timed = [(n, c) for n, c in zip(row["n"], row["s_per_sample"], strict=True)
                 if c is not None]
        n, c = timed[-1]
        cross = row["realtime_1khz"]
        print(f"| B7 | {row['estimator']} m={row['m']}: s/sample at n={n}, x baseline, "
              f"exponent (3 largest n), n at 1 ms | {f(c)}, {f(c / r7['baseline_s_per_sample'])}, "
              f"{f(row['exponent_large_n'], '.2f')}, {f(cross['n'], '.0f')} "
              f"({cross['how']}) |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true",
                   help="small sizes; writes results/quick.json, not latest.json")
    p.add_argument("--only", nargs="*", default=None, help="subset, e.g. --only B1 B2")
    p.add_argument("--merge", action="store_true",
                   help="with --only: replace those sections of latest.json (or quick.json) "
                   "and keep the others, instead of writing *_partial.json")
    args = p.parse_args(argv)
    repeats = 2 if args.quick else 5
    wanted = set(args.only or ["B1", "B2", "B3", "B4", "B5", "B6", "B7", "cold_start"])
    res: dict[str, Any] = {"machine": machine()}
    with tempfile.TemporaryDirectory(prefix="hopfield_bench_") as tmp:
        work = Path(tmp)
        steps = {"B1": lambda: b1(args.quick, repeats, work),
                 "B2": lambda: b2(args.quick, repeats),
                 "B3": lambda: b3(args.quick, max(2, repeats - 1), work),
                 "B4": lambda: b4(args.quick), "B5": lambda: b5(args.quick),
                 "B6": lambda: b6(args.quick, work), "B7": lambda: b7(args.quick),
                 "cold_start": lambda: cold(args.quick)}
        for name, fn in steps.items():
            if name in wanted:
                t0 = time.perf_counter()
                res[name] = fn()
                print(f"{name} done in {time.perf_counter() - t0:.1f} s", flush=True)
    if wanted == set(steps):
        print_table(res)
    elif "B7" in res:
        print_b7(res["B7"])
    out = HERE / "results" / ("quick.json" if args.quick else "latest.json")
    if args.only and args.merge and out.exists():
        merged = json.loads(out.read_text())
        merged.update(res)
        merged.setdefault("merged_sections", {}).update(
            {name: time.strftime("%Y-%m-%d %H:%M") for name in wanted})
        res = merged
    elif args.only:
        out = out.with_name(out.stem + "_partial.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
