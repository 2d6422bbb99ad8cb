"""Benchmark suite of issues 5 and 17 (B1-B6, cold starts): ``python benchmarks/run.py``.

Everything is measured in this one process on the same data, each timing is the best of
several repeats (the machine may be shared), and every comparison is a ratio of two
timings taken here. The full run writes ``benchmarks/results/latest.json``; ``--quick``
shrinks every size for a smoke run and writes ``benchmarks/results/quick.json`` instead.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import platform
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

from hopfield_id.estimators import Gradient, Hopfield, _engine  # noqa: E402
from hopfield_id.estimators import _kernels_batch as KB  # noqa: E402
from hopfield_id.estimators._stream import Stream  # noqa: E402
from hopfield_id.estimators.batch import run_batch  # noqa: E402
from hopfield_id.paper import manipulator as M  # noqa: E402
from hopfield_id.simulation import cosimulate  # noqa: E402


def best_of(fn: Callable[[], Any], repeats: int) -> float:
    """Smallest wall time of ``repeats`` calls (the least disturbed by other load)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def best_interleaved(fns: dict[Any, Callable[[], Any]], repeats: int) -> dict[Any, float]:
    """:func:`best_of` for several functions called in turn (A B C A B C ...), so that a
    change of the machine's load affects each about equally; the ratios of the returned
    minima are the figures to quote."""
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba

    return (f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, NumPy {np.__version__}, "
            f"Numba {numba.__version__}")


def manipulator_record(n_samples: int) -> tuple[np.ndarray, np.ndarray, M.ManipulatorConfig]:
    """Regression samples of the Section 5.1 plant (compiled co-simulation, 1 ms)."""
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
    return s.A[:n_samples], s.y[:n_samples], cfg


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
    A, y, cfg = manipulator_record(K)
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
    return out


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
              "hopfield_stream_us", "padasip_rls_over_hopfield_stream"):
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
    for name, row in res["cold_start"]["entry_points"].items():
        print(f"| cold start | {name}: cold / warm (s) | {f(row['cold_s'])} / "
              f"{f(row['warm_s'])} |")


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
    wanted = set(args.only or ["B1", "B2", "B3", "B4", "B5", "B6", "cold_start"])
    res: dict[str, Any] = {"machine": machine()}
    with tempfile.TemporaryDirectory(prefix="hopfield_bench_") as tmp:
        work = Path(tmp)
        steps = {"B1": lambda: b1(args.quick, repeats, work),
                 "B2": lambda: b2(args.quick, repeats),
                 "B3": lambda: b3(args.quick, max(2, repeats - 1), work),
                 "B4": lambda: b4(args.quick), "B5": lambda: b5(args.quick),
                 "B6": lambda: b6(args.quick, work), "cold_start": lambda: cold(args.quick)}
        for name, fn in steps.items():
            if name in wanted:
                t0 = time.perf_counter()
                res[name] = fn()
                print(f"{name} done in {time.perf_counter() - t0:.1f} s", flush=True)
    if wanted == set(steps):
        print_table(res)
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
