"""Streaming estimation with checkpoints (issue 6 §5)."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from hopfield_id.data.derivatives import StateVariableFilter
from hopfield_id.errors import DataError
from hopfield_id.estimators import Hopfield, RecursiveLeastSquares
from hopfield_id.model.builtin import get_model
from hopfield_id.simulation.online import OnlineEstimator

TRUE = np.array([-9.0, -0.5, 1.3])
TS = 1e-3


def stream(N: int = 1500) -> tuple[np.ndarray, list[dict[str, float]]]:
    """Consistent manipulator signals: x analytic, u chosen so xddot = A(x, xdot, u) theta."""
    t = np.arange(N) * TS
    x = np.sin(3 * t) + 0.5 * np.sin(7.3 * t + 1)
    xd = 3 * np.cos(3 * t) + 3.65 * np.cos(7.3 * t + 1)
    xdd = -9 * np.sin(3 * t) - 26.645 * np.sin(7.3 * t + 1)
    u = (xdd - TRUE[0] * np.sin(x) - TRUE[1] * xd) / TRUE[2]
    rows = [{"x": a, "xdot": b, "u": c, "xddot": d}
            for a, b, c, d in zip(x, xd, u, xdd, strict=True)]
    return t, rows


def hopfield() -> Hopfield:
    model = get_model("manipulator")
    return Hopfield(beta=2.0, lower=model.box.lower, upper=model.box.upper,
                    theta0=model.theta_nominal)


SETUPS = {
    "hopfield": lambda: (hopfield(), None),
    "hopfield-svf": lambda: (hopfield(), StateVariableFilter(order=2, cutoff=50.0,
                                                             sample_period=TS)),
    "rls": lambda: (RecursiveLeastSquares(forgetting_factor=0.999, initial_covariance=100.0,
                                          covariance_bound=None, theta0=[-9.81, -1.0, 1.0]),
                    None),
}


def uninterrupted(est, svf) -> np.ndarray:
    online = OnlineEstimator(get_model("manipulator"), est, signal_filter=svf)
    t, rows = stream()
    return np.array([online.update(tk, r) for tk, r in zip(t, rows, strict=False)])


@pytest.mark.parametrize("setup", sorted(SETUPS))
def test_resume_at_random_cuts_is_bit_identical(setup: str, tmp_path: Path) -> None:
    est, svf = SETUPS[setup]()
    model = get_model("manipulator")
    reference = uninterrupted(est, svf)
    t, rows = stream()
    rng = np.random.default_rng(7)
    cuts = sorted(set(rng.integers(0, len(t), 6).tolist()) | {0, 1})
    online = OnlineEstimator(model, est, signal_filter=svf)
    got = []
    for k, (tk, r) in enumerate(zip(t, rows, strict=False)):
        if k in cuts:
            online.save(tmp_path / "ck.npz")
            online = OnlineEstimator.load(tmp_path / "ck.npz", model, est, signal_filter=svf)
        got.append(online.update(tk, r))
    got = np.array(got)
    assert np.array_equal(got, reference)  # bit-identical, not approximately equal
    assert online.samples == len(t)


def test_estimates_converge_with_and_without_filter() -> None:
    for setup in ("hopfield", "hopfield-svf", "rls"):
        est, svf = SETUPS[setup]()
        t, rows = stream(6000)
        online = OnlineEstimator(get_model("manipulator"), est, signal_filter=svf)
        for tk, r in zip(t, rows, strict=False):
            theta = online.update(tk, r)
        assert np.allclose(theta, TRUE, rtol=0.03, atol=0.03), (setup, theta)


def test_first_sample_returns_initial_estimate() -> None:
    est, _ = SETUPS["hopfield"]()
    online = OnlineEstimator(get_model("manipulator"), est)
    t, rows = stream(3)
    assert np.array_equal(online.update(t[0], rows[0]), est.theta(est.init()))


def test_resume_across_process_restart(tmp_path: Path) -> None:
    est, svf = SETUPS["hopfield-svf"]()
    reference = uninterrupted(est, svf)
    script = textwrap.dedent(
        """
        import sys, numpy as np
        sys.path.insert(0, {tests!r})
        from test_online import SETUPS, stream
        from hopfield_id.model.builtin import get_model
        from hopfield_id.simulation.online import OnlineEstimator
        est, svf = SETUPS["hopfield-svf"]()
        model = get_model("manipulator")
        t, rows = stream()
        start, stop, ck, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4]
        if start == 0:
            online = OnlineEstimator(model, est, signal_filter=svf)
        else:
            online = OnlineEstimator.load(ck, model, est, signal_filter=svf)
        thetas = [online.update(t[k], rows[k]) for k in range(start, stop)]
        online.save(ck)
        np.save(out, np.array(thetas))
        """
    ).format(tests=str(Path(__file__).parent))
    (tmp_path / "run.py").write_text(script)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(Path(__file__).parents[1] / "src"), os.environ.get("PYTHONPATH", "")])}
    pieces = []
    bounds = [0, 417, 1500]
    for i, (a, b) in enumerate(itertools.pairwise(bounds)):
        out = tmp_path / f"part{i}.npy"
        subprocess.run([sys.executable, str(tmp_path / "run.py"), str(a), str(b),
                        str(tmp_path / "ck.npz"), str(out)], check=True, env=env)
        pieces.append(np.load(out))
    assert np.array_equal(np.concatenate(pieces), reference)


def test_checkpoint_refuses_a_different_setup(tmp_path: Path) -> None:
    model = get_model("manipulator")
    est, _ = SETUPS["hopfield"]()
    online = OnlineEstimator(model, est)
    online.save(tmp_path / "ck.npz")
    other = Hopfield(beta=0.06, lower=model.box.lower, upper=model.box.upper,
                     theta0=model.theta_nominal)
    with pytest.raises(DataError, match="different"):
        OnlineEstimator.load(tmp_path / "ck.npz", model, other)
    with pytest.raises(DataError, match="different"):
        OnlineEstimator.load(tmp_path / "ck.npz", model, est,
                             signal_filter=StateVariableFilter(order=2, cutoff=50.0,
                                                               sample_period=TS))
    (tmp_path / "junk.npz").write_bytes(b"not a checkpoint")
    with pytest.raises(DataError, match="checkpoint"):
        OnlineEstimator.load(tmp_path / "junk.npz", model, est)


def test_bad_input_names_the_problem() -> None:
    est, svf = SETUPS["hopfield"]()
    online = OnlineEstimator(get_model("manipulator"), est)
    t, rows = stream(3)
    online.update(t[0], rows[0])
    before = online.theta
    with pytest.raises(DataError, match=r"missing channel.*'xddot'"):
        online.update(t[1], {"x": 0.0, "xdot": 0.0, "u": 0.0})
    with pytest.raises(DataError, match=r"'u'.*not finite"):
        online.update(t[1], {**rows[1], "u": float("nan")})
    with pytest.raises(DataError, match="strictly increasing"):
        online.update(t[0], rows[1])
    with pytest.raises(DataError, match="not finite"):
        online.update(float("nan"), rows[1])
    assert np.array_equal(online.theta, before) and online.samples == 1
    # the derivative-free path does not need xddot
    est, svf = SETUPS["hopfield-svf"]()
    filtered = OnlineEstimator(get_model("manipulator"), est, signal_filter=svf)
    assert "xddot" not in filtered.required
    with pytest.raises(DataError, match=r"shape \(3,\)"):
        filtered.update(0.0, [0.0, 0.0])


def test_filter_warmup_holds_the_initial_estimate() -> None:
    est, svf = SETUPS["hopfield-svf"]()
    online = OnlineEstimator(get_model("manipulator"), est, signal_filter=svf)
    assert online.warmup == 200  # ceil(5 * 2 / (50 rad/s * 1 ms))
    t, rows = stream(205)
    theta0 = est.theta(est.init())
    thetas = [online.update(tk, r) for tk, r in zip(t, rows, strict=True)]
    assert all(np.array_equal(th, theta0) for th in thetas[:201])
    assert not np.array_equal(thetas[-1], theta0)


def test_control_loop_example_in_the_docstring() -> None:
    import doctest

    import hopfield_id.simulation.online

    result = doctest.testmod(hopfield_id.simulation.online, verbose=False)
    assert result.attempted > 0 and result.failed == 0


def test_streaming_equals_batch_run_row_by_row():
    # The online estimator holds sample k over [t_k, t_{k+1}] like run(): the estimate it
    # returns at t_k is row k of the batch run, bit for bit, for any estimator.
    from hopfield_id.estimators import RecursiveLeastSquares
    from hopfield_id.paper.manipulator import ManipulatorConfig
    from hopfield_id.paper.manipulator import run_experiment as run_manip
    from hopfield_id.simulation.online import OnlineEstimator

    cfg = ManipulatorConfig(t_end=3.0)
    model = cfg.model()
    res = run_manip(cfg, {})
    Z = res.signals
    samples = model.linear_regression().samples(Z)
    rls = RecursiveLeastSquares(forgetting_factor=0.99, initial_covariance=100.0,
                                covariance_bound=1e6, theta0=cfg.theta_nominal)
    batch = rls.run(samples.A, samples.y, cfg.sample_period)
    online = OnlineEstimator(model, rls)
    for k in range(Z.shape[0]):
        got = online.update(res.t[k], dict(zip(model.signals, Z[k], strict=True)))
        np.testing.assert_array_equal(got, batch.theta[k])


# -- irregular streams, bad samples, array input, outputs, checkpoints (issue 11) ----------


def _filtered_online(**kw) -> OnlineEstimator:
    est, svf = SETUPS["hopfield-svf"]()
    return OnlineEstimator(get_model("manipulator"), est, signal_filter=svf, **kw)


def test_filter_step_of_two_periods_equals_two_steps() -> None:
    # Exact zero-order hold: one step of 2 Ts with the input held equals two steps of Ts.
    svf = StateVariableFilter(order=3, cutoff=40.0, sample_period=TS)
    state = np.array([[0.3, -1.2, 4.0], [1.0, 0.5, -2.0]])
    u = np.array([0.7, -1.1])
    two = svf.advance(svf.advance(state, u, TS), u, TS)
    np.testing.assert_allclose(svf.advance(state, u, 2 * TS), two, rtol=1e-12, atol=1e-12)
    assert np.array_equal(svf.advance(state, u, TS), svf.update(state, u)[0])


@pytest.mark.parametrize("setup", ["hopfield", "hopfield-svf"])
def test_jitter_and_a_dropped_tick_are_accepted(setup: str) -> None:
    # 2 us of timestamp jitter and one missing sample: every update goes through, and the
    # estimate ends where the regular stream's does (the data are the same signals).
    t, rows = stream(6000)
    rng = np.random.default_rng(0)
    jittered = t + rng.uniform(-2e-6, 2e-6, size=t.size)
    jittered[0] = 0.0
    keep = np.ones(t.size, bool)
    keep[2500] = False
    est, svf = SETUPS[setup]()
    online = OnlineEstimator(get_model("manipulator"), est, signal_filter=svf)
    final = [online.update(tk, r) for tk, r, k in zip(jittered, rows, keep, strict=True) if k][-1]
    regular = uninterrupted_long(setup, 6000)
    np.testing.assert_allclose(final, regular, rtol=0, atol=2e-3)
    assert online.samples == t.size - 1


def uninterrupted_long(setup: str, N: int) -> np.ndarray:
    est, svf = SETUPS[setup]()
    online = OnlineEstimator(get_model("manipulator"), est, signal_filter=svf)
    t, rows = stream(N)
    for tk, r in zip(t, rows, strict=True):
        theta = online.update(tk, r)
    return theta


@pytest.mark.parametrize("policy", ["raise", "skip", "hold"])
def test_a_bad_sample_never_blocks_the_stream(policy: str) -> None:
    t, rows = stream(3000)
    online = _filtered_online(bad_samples=policy)
    for k, (tk, r) in enumerate(zip(t, rows, strict=True)):
        if k == 1500:
            bad = {**r, "u": float("nan")}
            if policy == "raise":
                with pytest.raises(DataError, match="not finite or not a number"):
                    online.update(tk, bad)
            else:
                online.update(tk, bad)
            continue
        theta = online.update(tk, r)
    assert online.samples == (3000 if policy == "hold" else 2999)
    np.testing.assert_allclose(theta, uninterrupted_long("hopfield-svf", 3000), atol=5e-3)


def test_array_input_equals_mapping_input_and_outputs_are_exposed() -> None:
    t, rows = stream(400)
    by_name = OnlineEstimator(get_model("manipulator"), SETUPS["rls"]()[0])
    by_array = OnlineEstimator(get_model("manipulator"), SETUPS["rls"]()[0])
    est = SETUPS["rls"]()[0]
    model = get_model("manipulator")
    Z = np.array([[r[s] for s in model.signals] for r in rows])
    samples = model.linear_regression().samples(Z)
    batch = est.run(samples.A, samples.y, TS)
    for k, (tk, r) in enumerate(zip(t, rows, strict=True)):
        a = by_name.update(tk, r)
        b = by_array.update(tk, [r[s] for s in by_array.required])
        assert np.array_equal(a, b)
        # The a-priori error of this sample is row k of the batch run's.
        np.testing.assert_allclose(by_array.residual, batch.prediction_error[k], rtol=1e-12,
                                   atol=1e-12)
        np.testing.assert_allclose(by_array.prediction - by_array.residual, samples.y[k],
                                   rtol=1e-12, atol=1e-12)
    P = by_array.covariance
    assert P is not None and P.shape == (3, 3) and np.allclose(P, P.T)
    assert OnlineEstimator(model, hopfield()).covariance is None


def test_corrupt_or_edited_checkpoints_are_refused(tmp_path: Path) -> None:
    t, rows = stream(50)
    online = _filtered_online()
    for tk, r in zip(t, rows, strict=True):
        online.update(tk, r)
    path = tmp_path / "c.npz"
    online.save(path)
    est, svf = SETUPS["hopfield-svf"]()
    model = get_model("manipulator")
    OnlineEstimator.load(path, model, est, signal_filter=svf)  # the good one loads
    raw = path.read_bytes()
    cases = {
        "truncated": raw[: len(raw) // 2],
        "garbage": b"not a zip file at all",
        "empty": b"",
    }
    for name, content in cases.items():
        bad = tmp_path / f"{name}.npz"
        bad.write_bytes(content)
        with pytest.raises(DataError, match="not a readable online-estimator checkpoint"):
            OnlineEstimator.load(bad, model, est, signal_filter=svf)
    with np.load(path) as data:
        fields = {k: np.array(data[k]) for k in data.files}
    for field, value in (("count", np.array(-5)), ("t_last", np.array(1e9)),
                         ("has_pending", ~fields["has_pending"])):
        edited = tmp_path / f"edited-{field}.npz"
        np.savez(edited, **{**fields, field: value})
        with pytest.raises(DataError, match="checksum mismatch"):
            OnlineEstimator.load(edited, model, est, signal_filter=svf)
    with pytest.raises(DataError, match="not a readable"):
        OnlineEstimator.load(tmp_path / "missing.npz", model, est, signal_filter=svf)


def test_stale_temporary_files_are_removed(tmp_path: Path) -> None:
    path = tmp_path / "c.npz"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    stale = tmp_path / f".c.npz.{dead}-{'0' * 16}.tmp"
    stale.write_bytes(b"half written")
    live = tmp_path / f".c.npz.{os.getppid()}-{'1' * 16}.tmp"
    live.write_bytes(b"another process writing")
    online = OnlineEstimator(get_model("manipulator"), hopfield())
    online.save(path)
    assert path.exists() and not stale.exists() and live.exists()


def test_value_types_and_a_warmup_without_filter_keep_the_batch_rows() -> None:
    # NumPy scalars, ints and 0-d arrays as values give what floats give; a warm-up
    # without a filter skips the first samples exactly (row k of run on the rest).
    model = get_model("manipulator")
    _, rows = stream(300)
    reg = model.linear_regression()
    Z = np.array([[r[s] for s in reg.signals] for r in rows])
    samples = reg.samples(Z)
    est = hopfield()
    h = 2.0**-10  # time stamps k * h whose differences are h exactly, as run's steps
    batch = est.run(samples.A[5:], samples.y[5:], h)
    online = OnlineEstimator(model, est, warmup=5)
    kinds = [float, np.float64, np.array, lambda v: v]
    for k, r in enumerate(rows):
        cast = kinds[k % len(kinds)]
        got = online.update(k * h, {name: cast(v) for name, v in r.items()})
        np.testing.assert_array_equal(got, batch.theta[max(k - 5, 0)])
    ints = OnlineEstimator(model, est)
    first = ints.update(0.0, {"x": 1, "xdot": 0, "u": 2, "xddot": -3})
    np.testing.assert_array_equal(first, est.run(samples.A[:1], samples.y[:1], TS).theta[0])
    np.testing.assert_array_equal(ints._now.last_row, [1.0, 0.0, 2.0, -3.0])


# -- adversarial findings: hold time, refused samples, non-real values, overflowing steps ----


def _msd_record(ts: float = 1e-3, N: int = 600):
    from hopfield_id import PiecewiseConstant, load_model, measure, simulate_plant
    from hopfield_id.signals import Multisine

    model = load_model(Path(__file__).resolve().parents[1] / "examples" / "msd.toml")
    plant = simulate_plant(model, theta=PiecewiseConstant(times=(0.3,), values=(
        (5.0, 0.8, 1.5), (5.0, 0.8, 0.9))),
        inputs={"F": Multisine(frequencies=(0.2, 0.5, 1.1, 3.0), amplitudes=2.0)},
        x0=[0.0, 0.0], t_end=N * ts, sample_period=ts)
    return model, measure(plant, snr_db=30.0, seed=1)


def _msd_estimators(model, ts: float) -> dict:
    from hopfield_id import recommended_estimator
    from hopfield_id.estimators import Gradient

    lo, up = model.box.lower, model.box.upper
    return {"hopfield": Hopfield(beta=1.0, lower=lo, upper=up, theta0=model.theta_nominal),
            "gradient": Gradient(gain=10.0, theta0=model.theta_nominal),
            "recommended": recommended_estimator(model, sample_period=ts)}


def test_streaming_the_record_time_stamps_equals_replay_bit_for_bit() -> None:
    # Stamps k * 1e-3 differ from 1e-3 by a few ulp: with the nominal period they are
    # held for 1e-3 exactly, as replay does, for the dt-dependent estimators too.
    from hopfield_id import replay

    model, record = _msd_record()
    names = record.signal_names
    for label, est in _msd_estimators(model, record.sample_period).items():
        batch = replay({label: est}, record).estimates[label].theta
        online = OnlineEstimator(model, est, sample_period=record.sample_period)
        got = np.array([online.update(float(tk), dict(zip(names, z, strict=True)))
                        for tk, z in zip(record.t, record.signals, strict=True)])
        assert np.array_equal(got, batch), label
        # Without a nominal period, the measured steps are used as before; an estimator
        # built for a period (the recommended one) supplies it, so it is exact anyway.
        free = OnlineEstimator(model, est)
        raw = np.array([free.update(float(tk), dict(zip(names, z, strict=True)))
                        for tk, z in zip(record.t, record.signals, strict=True)])
        if getattr(est, "sample_period", None) is not None:
            assert free.sample_period == record.sample_period
            assert np.array_equal(raw, batch), label
        np.testing.assert_allclose(raw, batch, rtol=0, atol=1e-12)


def _huge_value_stream(policy: str):
    model, record = _msd_record(ts=2.0**-10, N=400)
    names, Z, t = record.signal_names, record.signals, record.t
    est = _msd_estimators(model, record.sample_period)["hopfield"]
    online = OnlineEstimator(model, est, bad_samples=policy)
    errors = []
    out = []
    for k in range(Z.shape[0]):
        row = dict(zip(names, map(float, Z[k]), strict=True))
        if k == 200:
            row["qdot"] = 1e200  # finite, accepted, refused by the estimator at k = 201
        try:
            out.append(online.update(float(t[k]), row))
        except DataError as exc:
            errors.append((k, str(exc)))
            out.append(online.theta)
    return model, record, est, online, errors, np.array(out)


@pytest.mark.parametrize("policy", ["raise", "skip", "hold"])
def test_a_huge_finite_value_is_dropped_by_the_policy_not_blocking_later_samples(
        policy: str) -> None:
    model, record, est, online, errors, out = _huge_value_stream(policy)
    reg = model.linear_regression()
    A, y = reg.samples(record.signals).A, reg.samples(record.signals).y
    ts = record.sample_period
    if policy == "raise":
        assert [k for k, _ in errors] == [201]
        assert "t = 0.1953125" in errors[0][1] and "refused" in errors[0][1]
    else:
        assert errors == []
    n = record.signals.shape[0]
    assert online.samples == n and np.all(np.isfinite(out))
    # Reference: the state after sample 199 held over [t_199, t_200]; then the policy
    # over [t_200, t_201]: nothing (raise, skip) or sample 199 again (hold); then 201...
    state = est.init()
    for k in range(200):
        state = est.update(state, A[k], y[k], ts)
    if policy == "hold":
        state = est.update(state, A[199], y[199], ts)
    for k in range(201, n):
        np.testing.assert_array_equal(out[k], est.theta(state))
        state = est.update(state, A[k], y[k], ts)


def test_overflowing_values_complex_strings_and_arrays_are_bad_values() -> None:
    model = get_model("manipulator")
    good = {"x": 0.1, "xdot": 0.2, "u": 0.3, "xddot": 0.4}
    cases = {"x": 10**400, "xdot": np.complex128(1 + 2j), "u": b"1", "xddot": "1.5"}
    for name, value in [*cases.items(), ("x", 1 + 0j), ("x", np.array([1.0]))]:
        online = OnlineEstimator(model, hopfield())
        online.update(0.0, good)
        with pytest.raises(DataError, match=f"'{name}'") as info:
            online.update(1e-3, {**good, name: value})
        assert online.samples == 1
        if isinstance(value, np.ndarray):
            assert "must be a scalar" in str(info.value) and "(1,)" in str(info.value)
        skip = OnlineEstimator(model, hopfield(), bad_samples="skip")
        skip.update(0.0, good)
        skip.update(1e-3, {**good, name: value})
        assert skip.samples == 1
        hold = OnlineEstimator(model, hopfield(), bad_samples="hold")
        hold.update(0.0, good)
        hold.update(1e-3, {**good, name: value})
        assert hold.samples == 2 and hold._now.last_row[hold._index[name]] == good[name]
    # Arrays and sequences: the same rules per value.
    online = OnlineEstimator(model, hopfield())
    with pytest.raises(DataError, match="'x': a complex"):
        online.update(0.0, np.array([1 + 2j, 0, 0, 0]))
    with pytest.raises(DataError, match="'xdot': a str"):
        online.update(0.0, [1.0, "2", 0.0, 0.0])
    with pytest.raises(DataError, match="'x': a str"):
        online.update(0.0, np.array(["1", "2", "3", "4"]))
    # Real values of other types are still accepted.
    from decimal import Decimal
    from fractions import Fraction

    online.update(0.0, {"x": Fraction(1, 2), "xdot": Decimal("0.25"), "u": np.float32(1.5),
                        "xddot": np.array(2)})
    np.testing.assert_array_equal(online._now.last_row, [0.5, 0.25, 1.5, 2.0])


def test_time_stamps_must_be_real_and_an_overflowing_step_is_a_data_error() -> None:
    from decimal import Decimal
    from fractions import Fraction

    model = get_model("manipulator")
    good = {"x": 0.1, "xdot": 0.2, "u": 0.3, "xddot": 0.4}
    for t in ("0.001", b"1", True, np.bool_(True), 1j, Decimal("0.001"), np.array([0.0])):
        online = OnlineEstimator(model, hopfield())
        with pytest.raises(DataError, match="time stamp t must be a real number"):
            online.update(t, good)
        assert online.samples == 0
    online = OnlineEstimator(model, hopfield())
    for t in (0, Fraction(1, 1000), np.float32(0.002), np.int64(1), np.array(2.0)):
        online.update(t, good)
    assert online.samples == 5 and online.time == 2.0
    online = OnlineEstimator(model, hopfield())
    online.update(-1e308, good)
    with pytest.raises(DataError, match=r"t = -1e\+308 then t = 1e\+308.*overflows"):
        online.update(1e308, good)
    assert online.samples == 1


# -- the compiled filtered step against the NumPy assembly it replaces ----------------------


def _numpy_filtered_sample(filtered, row, dt, state, held):
    """One filtered sample from small NumPy arrays: the filter inputs, the advance over the
    step with the previous input held, the look-ahead of one nominal period with this
    input, then ``from_outputs`` (the batch form's own functions)."""
    svf = filtered.svf
    values = filtered.filter_inputs(row[None, :])[0]
    if state is None:
        state = svf.init(values.size, values)
    else:
        state = svf.advance(state, held, dt)
    ahead = svf.advance(state, values, svf.sample_period)
    samples = filtered.from_outputs(svf.outputs(ahead)[None])
    return samples.A[0], samples.y[0], state, values


def _numpy_filtered_stream(model, est, svf, times, rows):
    """Estimates and a-priori residuals of the derivative-free stream, built with NumPy
    and integrated by the pure ``est.update`` (sample k held over [t_k, t_{k+1}])."""
    from hopfield_id.data.assemble import FilteredRegression

    filtered = FilteredRegression(model, svf)
    signals = model.linear_regression().signals
    warmup = filtered.warmup
    z = est.init()
    state = held = pending = None
    thetas, residuals = [], []
    for k, (tk, r) in enumerate(zip(times, rows, strict=True)):
        row = np.zeros(len(signals))
        for name in filtered.required:
            row[signals.index(name)] = r[name]
        dt = np.nan
        if k:
            dt = tk - times[k - 1]
            if abs(dt - TS) <= 2.0**-50 * max(abs(tk), abs(times[k - 1])):
                dt = TS
        A, y, state, held = _numpy_filtered_sample(filtered, row, dt, state, held)
        if pending is not None:
            z = est.update(z, pending[0], pending[1], dt)
        theta = est.theta(z)
        thetas.append(theta)
        if k >= warmup:
            pending = (A, y)
            residuals.append(A @ theta - y)
    return np.array(thetas), np.array(residuals)


@pytest.mark.parametrize("order", [2, 3])
def test_compiled_filtered_path_equals_the_numpy_assembly_across_checkpoints(
        order: int, tmp_path: Path) -> None:
    # The compiled filter step sums z @ Phi^T in a fixed order where NumPy's BLAS may fuse
    # or reorder: the two agree to rounding, far inside 1e-12 of the estimates' size
    # (2.4e-15 measured), through jitter, a dropped sample and save/load at any point.
    model = get_model("manipulator")
    svf = StateVariableFilter(order=order, cutoff=50.0, sample_period=TS)
    t, rows = stream(1200)
    rng = np.random.default_rng(3)
    t = t + np.where(np.arange(t.size) % 7 == 3, rng.uniform(-2e-6, 2e-6, t.size), 0.0)
    keep = np.arange(t.size) != 400
    t, rows = t[keep], [r for r, k in zip(rows, keep, strict=True) if k]
    ref_theta, ref_residual = _numpy_filtered_stream(model, hopfield(), svf, t, rows)
    cuts = {0, 1, 57, 150, 151, 700}  # the warm-up is 200 samples at order 2, 300 at 3
    online = OnlineEstimator(model, hopfield(), signal_filter=svf)
    got_theta, got_residual = [], []
    for k, (tk, r) in enumerate(zip(t, rows, strict=True)):
        if k in cuts:
            online.save(tmp_path / "ck.npz")
            online = OnlineEstimator.load(tmp_path / "ck.npz", model, hopfield(),
                                          signal_filter=svf)
        got_theta.append(online.update(tk, r))
        residual = online.residual
        if residual is not None:
            got_residual.append(residual)
    got_theta, got_residual = np.array(got_theta), np.array(got_residual)
    assert got_residual.shape == ref_residual.shape == (t.size - online.warmup, 1)
    scale = np.max(np.abs(ref_theta))
    np.testing.assert_allclose(got_theta, ref_theta, rtol=0, atol=1e-12 * scale)
    assert not np.array_equal(ref_theta[-1], ref_theta[online.warmup + 1])  # it learnt
    np.testing.assert_allclose(got_residual, ref_residual, rtol=0,
                               atol=1e-12 * np.max(np.abs(ref_residual)))
    # The uninterrupted stream is the resumed one bit for bit.
    again = OnlineEstimator(model, hopfield(), signal_filter=svf)
    assert np.array_equal([again.update(tk, r) for tk, r in zip(t, rows, strict=True)],
                          got_theta)


def test_filtered_step_refuses_a_non_finite_start_and_a_misshapen_checkpoint(
        tmp_path: Path) -> None:
    from hopfield_id.data._filtered_step import FilteredStep
    from hopfield_id.data.assemble import FilteredRegression
    from hopfield_id.simulation.online import _checksum

    model = get_model("manipulator")
    svf = StateVariableFilter(order=2, cutoff=50.0, sample_period=TS)
    step = FilteredStep(FilteredRegression(model, svf))
    assert step.channels == 5 and step.width == 4  # x, A (3 entries), -b; A then y
    state, held = step.init()
    state[:], held[:] = 7.0, 8.0
    out = np.zeros(step.width)
    with pytest.raises(DataError, match="the filter input 'xdot' \\(a regressed state\\) "
                                        "is inf, which is not finite"):
        step(np.array([0.0, np.inf, 1.0, 0.0]), state, held, out, np.nan, True)
    with pytest.raises(DataError, match=r"A\[0, 0\] \(an entry of the regressor\) is nan"):
        step(np.array([np.inf, 0.0, 1.0, 0.0]), state, held, out, np.nan, True)
    assert np.all(state == 7.0) and np.all(held == 8.0) and np.all(out == 0.0)
    # After the first sample too, and for a finite input beyond sqrt(float max).
    for first, dt in ((False, TS), (False, 2 * TS), (True, np.nan)):
        with pytest.raises(DataError, match=r"A\[0, 2\] \(an entry of the regressor\) is "
                                            r"1e\+200, which exceeds 1.34e\+154"):
            step(np.array([0.1, 0.0, 1e200, 0.0]), state, held, out, dt, first)
        assert np.all(state == 7.0) and np.all(held == 8.0) and np.all(out == 0.0)
    # A checkpoint whose filter state has another shape (checksum recomputed) is refused
    # before the compiled step could index it.
    online = _filtered_online()
    t, rows = stream(5)
    for tk, r in zip(t, rows, strict=True):
        online.update(tk, r)
    path = tmp_path / "c.npz"
    online.save(path)
    with np.load(path) as data:
        fields = {k: np.array(data[k]) for k in data.files if k != "checksum"}
    for key, value in (("filter_state", np.zeros((4, 2))), ("filter_input", np.zeros(3))):
        edited = {**fields, key: value}
        edited["checksum"] = np.array(_checksum(edited))
        np.savez(tmp_path / "edited.npz", **edited)
        with pytest.raises(DataError, match="field 'filter_state' has shape"):
            OnlineEstimator.load(tmp_path / "edited.npz", model, hopfield(), signal_filter=svf)


def test_filtered_step_of_a_two_state_model_equals_the_numpy_assembly() -> None:
    # Two regressed states (m = 2, n = 4), a known part in each equation, a filter of
    # order 3 and steps of the nominal period and of other lengths: the layout of the
    # sample (A row-major, then y) and the filter state follow the NumPy form to rounding.
    import sympy

    from hopfield_id.data._filtered_step import FilteredStep
    from hopfield_id.data.assemble import FilteredRegression
    from hopfield_id.model.graybox import GrayBoxModel
    from hopfield_id.model.parameters import Parameter

    x1, x2, u, a, b, c, d = sympy.symbols("x1 x2 u a b c d", real=True)
    model = GrayBoxModel(
        name="two_states", states=["x1", "x2"], inputs=["u"],
        parameters=[Parameter(p, 0.0, -5.0, 5.0) for p in ("a", "b", "c", "d")],
        equations={"x1": a * x1 + b * u + 0.3 * x2, "x2": c * x1 * x2 - 2 * u + d})
    svf = StateVariableFilter(order=3, cutoff=30.0, sample_period=TS)
    filtered = FilteredRegression(model, svf)
    step = FilteredStep(filtered)
    assert (step.channels, step.width) == (2 + 8 + 2, 8 + 2)
    signals = model.linear_regression().signals
    rng = np.random.default_rng(11)
    state, held = step.init()
    out = np.empty(step.width)
    ref_state = ref_held = None
    for k in range(300):
        row = np.zeros(len(signals))
        for name in filtered.required:
            row[signals.index(name)] = rng.standard_normal()
        dt = TS if k % 5 else TS * rng.uniform(0.5, 3.0)
        A, y, ref_state, ref_held = _numpy_filtered_sample(filtered, row, dt, ref_state,
                                                           ref_held)
        step(row, state, held, out, dt, k == 0)
        np.testing.assert_allclose(out, np.concatenate([A.ravel(), y]), rtol=0,
                                   atol=1e-12 * max(1.0, np.max(np.abs(A)), np.max(np.abs(y))))
        np.testing.assert_allclose(state, ref_state, rtol=0,
                                   atol=1e-12 * max(1.0, np.max(np.abs(ref_state))))
        assert np.array_equal(held, ref_held)
