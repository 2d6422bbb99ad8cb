"""``hopfield-id estimate`` (issue 6 §3)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hopfield_id.cli import estimate
from hopfield_id.errors import DataError, SettingError
from hopfield_id.estimators.registry import ALIASES, ESTIMATORS

# RLS without forgetting: the estimator these checks use unless they test another.
RLS = ["--method", "rls", "--forgetting-factor", "1.0"]

ROOT = Path(__file__).resolve().parents[1]
TRUE = {"theta1": -9.0, "theta2": -0.5, "theta3": 1.3}
TS = 1e-3


def write_csv(
    path: Path,
    N: int = 8000,
    *,
    drop: tuple[str, ...] = (),
    rename: dict | None = None,
    nan_at: int | None = None,
) -> Path:
    t = np.arange(N) * TS
    x = np.sin(3 * t) + 0.5 * np.sin(7.3 * t + 1)
    xd = 3 * np.cos(3 * t) + 3.65 * np.cos(7.3 * t + 1)
    xdd = -9 * np.sin(3 * t) - 26.645 * np.sin(7.3 * t + 1)
    u = (xdd - TRUE["theta1"] * np.sin(x) - TRUE["theta2"] * xd) / TRUE["theta3"]
    frame = pd.DataFrame({"t": t, "x": x, "xdot": xd, "u": u, "xddot": xdd})
    if nan_at is not None:
        frame.loc[nan_at, "u"] = np.nan
    frame = frame.drop(columns=list(drop)).rename(columns=rename or {})
    frame.to_csv(path, index=False)
    return path


def call(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    estimate.add_parser(sub)
    return estimate.run(parser.parse_args(["estimate", *argv]))


@pytest.mark.parametrize(
    "method,opts,tol",
    [
        ("hopfield", ["--beta", "2"], 0.05),
        ("rls", ["--forgetting-factor", "1.0"], 0.05),
        # a plain gradient law converges slowly on this 8 s record (the regressor rotates slowly)
        ("gradient", ["--gain", "1"], 0.15),
        ("kalman", ["--process-noise", "1e-6", "--measurement-noise", "1.0"], 0.05),
    ],
)
def test_methods_write_outputs_and_converge(
    method: str, opts: list[str], tol: float, tmp_path: Path
) -> None:
    data = write_csv(tmp_path / "rec.csv")
    out = tmp_path / "out"
    assert call(["manipulator", str(data), "--method", method, *opts, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == method and summary["samples"] == 8000
    assert summary["prediction_error_rms"] >= 0
    for name in ("estimates.png", "prediction.png", "residuals.png"):
        assert (out / name).stat().st_size > 0
    table = pd.read_csv(out / "estimates.csv")
    assert list(table.columns[:4]) == ["t", "theta1", "theta2", "theta3"]
    assert len(table) == 8000
    final = summary["final"]
    for p, v in TRUE.items():
        assert final[p] == pytest.approx(v, rel=tol, abs=tol), (method, final)


def test_model_file_map_and_derivative_free(tmp_path: Path) -> None:
    data = write_csv(tmp_path / "rec.csv", drop=("xddot",), rename={"u": "torque"})
    out = tmp_path / "out"
    assert (
        call(
            [
                str(ROOT / "src" / "hopfield_id" / "model" / "models" / "manipulator.toml"),
                str(data),
                *RLS,
                "--map",
                "u=torque",
                "--derivatives",
                "svf",
                "--svf-cutoff",
                "60",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["signals"]["derivatives"] == "svf"
    for p, v in TRUE.items():
        assert summary["final"][p] == pytest.approx(v, rel=0.02, abs=0.02)
    # Butterworth and Savitzky-Golay derivatives on the same file
    for how in ("butterworth", "savgol"):
        assert (
            call(
                [
                    "manipulator",
                    str(data),
                    *RLS,
                    "--map",
                    "u=torque",
                    "--derivatives",
                    how,
                    "--out",
                    str(tmp_path / how),
                ]
            )
            == 0
        )
        s = json.loads((tmp_path / how / "summary.json").read_text())
        for p, v in TRUE.items():
            assert s["final"][p] == pytest.approx(v, rel=0.02, abs=0.02), (how, s["final"])


def test_bad_input(tmp_path: Path) -> None:
    data = write_csv(tmp_path / "rec.csv", rename={"u": "torque"})
    with pytest.raises(DataError, match=r"'u'.*torque|torque.*'u'"):
        call(["manipulator", str(data), *RLS, "--out", str(tmp_path / "o")])
    with pytest.raises(SettingError, match="SIGNAL=COLUMN"):
        call(["manipulator", str(data), "--map", "u", "--out", str(tmp_path / "o")])
    nan = write_csv(tmp_path / "nan.csv", N=3000, nan_at=1500)
    with pytest.raises(DataError, match="'u'"):
        call(["manipulator", str(nan), *RLS, "--out", str(tmp_path / "o")])
    assert (
        call(
            ["manipulator", str(nan), "--nan-policy", "hold", *RLS, "--out", str(tmp_path / "held")]
        )
        == 0
    )
    assert json.loads((tmp_path / "held" / "summary.json").read_text())["samples"] == 3000


def test_cli_exit_code_and_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Through the real entry point (registered here if cli.COMMANDS does not list it yet)."""
    from hopfield_id import cli

    for name in ("hopfield_id.cli.estimate", "hopfield_id.cli.example"):
        if name not in cli.COMMANDS:
            monkeypatch.setattr(cli, "COMMANDS", (*cli.COMMANDS, name))
    data = write_csv(tmp_path / "rec.csv", N=500, drop=("u",))
    assert cli.main(["estimate", "manipulator", str(data), *RLS, "--out", str(tmp_path / "o")]) == 2
    assert "'u'" in capsys.readouterr().err
    good = write_csv(tmp_path / "good.csv", N=500)
    assert (
        cli.main(["estimate", "manipulator", str(good), *RLS, "--out", str(tmp_path / "ok")]) == 0
    )
    with pytest.raises(SystemExit):
        cli.main(["example", "--help"])


def test_mat_and_parquet_files(tmp_path: Path) -> None:
    import scipy.io

    csv = write_csv(tmp_path / "rec.csv", N=4000)
    frame = pd.read_csv(csv)
    scipy.io.savemat(tmp_path / "rec.mat", {c: frame[c].to_numpy()[:, None] for c in frame})
    paths = [tmp_path / "rec.mat"]
    try:
        import pyarrow  # noqa: F401

        frame.to_parquet(tmp_path / "rec.parquet")
        paths.append(tmp_path / "rec.parquet")
    except ImportError:
        pass
    for path in paths:
        out = tmp_path / path.suffix[1:]
        assert call(["manipulator", str(path), *RLS, "--out", str(out)]) == 0
        final = json.loads((out / "summary.json").read_text())["final"]
        for p, v in TRUE.items():
            assert final[p] == pytest.approx(v, rel=0.02, abs=0.02)


def test_progress_bar_only_on_a_terminal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys

    data = write_csv(tmp_path / "rec.csv", N=5000)
    argv = ["manipulator", str(data), *RLS, "--out", str(tmp_path / "o"), "--overwrite"]
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert call(argv) == 0
    assert "estimating" not in capsys.readouterr().err
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    assert call(argv) == 0
    assert "estimating" in capsys.readouterr().err
    assert call([*argv, "--no-progress"]) == 0
    assert "estimating" not in capsys.readouterr().err


def test_chunked_replay_equals_one_run(monkeypatch: pytest.MonkeyPatch) -> None:
    # A replay with a progress bar runs in chunks that continue from each other's final
    # state: bit for bit the same as one run.
    from hopfield_id.data.record import Record
    from hopfield_id.estimators import Hopfield
    from hopfield_id.model.builtin import get_model
    from hopfield_id.model.graybox import RegressionSamples
    from hopfield_id.simulation import estimation as replay_module

    model = get_model("manipulator")
    est = Hopfield(
        beta=2.0, lower=model.box.lower, upper=model.box.upper, theta0=model.theta_nominal
    )
    rng = np.random.default_rng(3)
    A = rng.normal(size=(4500, 1, 3))
    y = A @ np.array([-9.0, -0.5, 1.3])
    record = Record(model=model, t=np.arange(4500) * TS, signals=np.zeros((4500, 4)),
                    sample_period=TS, regression=RegressionSamples(A=A, y=y))
    monkeypatch.setattr(replay_module, "PROGRESS_CHUNK", 1000)
    chunked = replay_module.replay({"h": est}, record, progress=True).estimates["h"]
    whole = est.run(A, y, TS)
    assert np.array_equal(chunked.theta, whole.theta)
    assert np.array_equal(chunked.final_state, whole.final_state)


def test_derivative_option_differentiates_even_when_the_column_exists(tmp_path: Path) -> None:
    # With --derivatives the regressed derivative is computed from its state, never left
    # at zero because a raw column of the same name exists (a review finding).
    data = write_csv(tmp_path / "rec.csv")
    for how in ("butterworth", "savgol"):
        out = tmp_path / how
        assert call(["manipulator", str(data), *RLS, "--derivatives", how, "--out", str(out)]) == 0
        s = json.loads((out / "summary.json").read_text())
        assert s["signals"]["differentiated"] == {"xddot": {"of": "xdot", "order": 1}}
        for p, v in TRUE.items():
            assert s["final"][p] == pytest.approx(v, rel=0.02, abs=0.02), (how, s["final"])


def test_default_svf_cutoff_keeps_the_filtered_regression_unbiased(tmp_path: Path) -> None:
    # Noise-free data, no forgetting: the estimate is the least-squares solution of the
    # filtered regression, whose bias is O((cutoff*Ts)^2); at the default 0.05 it stays
    # below 0.1 % (at the former default, cutoff*Ts = 0.63, it was 3 %).
    data = write_csv(tmp_path / "rec.csv", drop=("xddot",))
    out = tmp_path / "svf"
    assert call(["manipulator", str(data), *RLS, "--derivatives", "svf", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    for p, v in TRUE.items():
        assert s["final"][p] == pytest.approx(v, rel=1e-3), s["final"]


def test_nan_policy_drop_with_resampling(tmp_path: Path) -> None:
    nan = write_csv(tmp_path / "nan.csv", N=3000, nan_at=1500)
    with pytest.raises(DataError, match="irregular sampling"):
        call(["manipulator", str(nan), "--nan-policy", "drop", *RLS, "--out", str(tmp_path / "o")])
    out = tmp_path / "dropped"
    assert (
        call(
            [
                "manipulator",
                str(nan),
                "--nan-policy",
                "drop",
                "--resample",
                "linear",
                *RLS,
                "--out",
                str(out),
            ]
        )
        == 0
    )
    s = json.loads((out / "summary.json").read_text())
    assert s["samples"] == 3000  # the regular grid spans the whole record again
    for p, v in TRUE.items():
        assert s["final"][p] == pytest.approx(v, rel=0.02, abs=0.02)


def test_the_default_method_is_the_recommended_estimator(tmp_path: Path) -> None:
    """No --method: the recommended estimator, as recommended_estimator(model,
    sample_period=<the record's>, memory=--memory) builds it (issue 13)."""
    from hopfield_id.estimators import recommended_estimator
    from hopfield_id.model.builtin import get_model

    # A record sampled at 2 ms, so the sample period is the record's, not a placeholder.
    data = tmp_path / "rec.csv"
    frame = pd.read_csv(write_csv(tmp_path / "fine.csv", N=8000)).iloc[::2]
    frame.to_csv(data, index=False)
    model = get_model("manipulator")
    for extra, memory, detect in (([], None, True), (["--memory", "2.5"], 2.5, True),
                                  (["--no-detect-changes"], None, False)):
        out = tmp_path / f"out{memory}{detect}"
        assert call(["manipulator", str(data), *extra, "--out", str(out)]) == 0
        s = json.loads((out / "summary.json").read_text())
        assert s["method"] == "recommended" and s["samples"] == 4000
        assert s["hyperparameters"]["detect_changes"] is detect
        ref = recommended_estimator(model, sample_period=2e-3, memory=memory,
                                    detect_changes=detect)
        assert s["hyperparameters"] == json.loads(json.dumps(ref.hyperparameters()))
        for p, v in TRUE.items():
            assert s["final"][p] == pytest.approx(v, rel=1e-6, abs=1e-6)


def test_memory_flag_is_checked_and_belongs_to_the_recommended_estimator(
        tmp_path: Path) -> None:
    data = write_csv(tmp_path / "rec.csv", N=500)
    out = ["--out", str(tmp_path / "o")]
    with pytest.raises(SettingError, match=r"--memory must be > 0 seconds"):
        call(["manipulator", str(data), "--memory", "-1", *out])
    with pytest.raises(SettingError, match=r"shorter than the sample period 0\.001 s"):
        call(["manipulator", str(data), "--memory", "1e-4", *out])
    with pytest.raises(SettingError, match=r"--memory do.*not apply to --method hopfield"):
        call(["manipulator", str(data), "--method", "hopfield", "--beta", "1",
              "--memory", "1", *out])
    with pytest.raises(SettingError, match=r"--beta do.*not apply to --method recommended; "
                                           r"its settings are --memory, --no-detect-changes$"):
        call(["manipulator", str(data), "--beta", "1", *out])
    with pytest.raises(SettingError, match=r"--no-detect-changes do.*not apply to --method "
                                           r"hopfield"):
        call(["manipulator", str(data), "--method", "hopfield", "--beta", "1",
              "--no-detect-changes", *out])


def test_a_non_number_for_an_optional_setting_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # argparse names the type function unless it raises its own message.
    from hopfield_id import cli

    data = write_csv(tmp_path / "rec.csv", N=50)
    with pytest.raises(SystemExit) as exit_:
        cli.main(["estimate", "manipulator", str(data), "--memory", "abc",
                  "--out", str(tmp_path / "o")])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.endswith("argument --memory: expected a number or None, got 'abc'")


def test_main_setting_of_the_method_is_required(tmp_path: Path) -> None:
    data = write_csv(tmp_path / "rec.csv", N=500)
    for argv, flag in (
        (["--method", "hopfield"], "--beta"),
        (["--method", "gradient"], "--gain"),
        (["--method", "rls"], "--forgetting-factor"),
        (["--method", "kf", "--process-noise", "1e-6"], "--measurement-noise"),
    ):
        with pytest.raises(SettingError, match=flag):
            call(["manipulator", str(data), *argv, "--out", str(tmp_path / "o")])


# -- every estimator, diagnostics and validation (issue 16, parts 2, 3 and 5) ---------------

#: Flags of every registry entry for the manipulator recording, and the tolerance its final
#: estimate meets on the 8 s noise-free record (looser for the slow gradient laws, and for
#: the fixed Taylor expansion of order 2, which is exact only at the nominal point).
EVERY_METHOD = {
    "recommended": ([], 1e-6),
    "projected_rls": (["--forgetting-factor", "1.0"], 1e-4),
    "hopfield": (["--beta", "2"], 0.05),
    "gradient": (["--gain", "1"], 0.15),
    "rls": (["--forgetting-factor", "1.0"], 1e-4),
    "kalman": (["--process-noise", "1e-8", "--measurement-noise", "1"], 1e-3),
    "nlms": (["--adaptation-gain", "0.5", "--normalization-bias", "1e-3"], 0.15),
    "sliding_window": (["--window-length", "2000"], 1e-6),
    "continuous_ls": (["--forgetting-rate", "0.1"], 1e-4),
    "bounded_gain_forgetting": (["--max-forgetting-rate", "0.1", "--gain-bound", "1e5"],
                                1e-4),
    "filtered_hopfield": (["--beta", "0.01", "--forgetting-rate", "1",
                           "--normalization-bias", "1"], 1e-3),
    "ekf": (["--process-noise", "1e-8", "--measurement-noise", "1"], 1e-3),
    "highorder_hopfield": (["--beta", "0.1"], 0.15),
    "highorder_hopfield_exact": (["--beta", "0.1"], 0.15),
    "highorder_hopfield_moving": (["--beta", "0.1"], 0.15),
    "nonlinear_gradient": (["--gain", "10"], 0.3),
}


@pytest.mark.parametrize("alias", sorted(ALIASES))
def test_aliases_are_accepted_and_results_use_the_entry_name(alias: str,
                                                              tmp_path: Path) -> None:
    name = ALIASES[alias]
    data = write_csv(tmp_path / "rec.csv", N=500)
    out = tmp_path / "out"
    opts, _ = EVERY_METHOD[name]
    assert call(["manipulator", str(data), "--method", alias, *opts, "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["method"] == name


def test_the_table_covers_the_registry() -> None:
    missing = sorted(set(ESTIMATORS) - set(EVERY_METHOD))
    assert not missing, f"add a row to EVERY_METHOD for {missing}: estimate must run them"


@pytest.mark.parametrize("method", list(EVERY_METHOD))
def test_every_estimator_runs_end_to_end_from_a_csv(method: str, tmp_path: Path) -> None:
    opts, tol = EVERY_METHOD[method]
    data = write_csv(tmp_path / "rec.csv")
    out = tmp_path / "out"
    assert call(["manipulator", str(data), "--method", method, *opts, "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["method"] == method
    assert s["hyperparameters"]["method"] == ESTIMATORS[method].cls.name
    for p, v in TRUE.items():
        assert s["final"][p] == pytest.approx(v, rel=tol, abs=tol), (method, s["final"])
    ident = s["identifiability"]
    assert ident["record"]["rank"] == 3 and ident["record"]["identified"]
    assert set(ident["estimators"][method]["std"]) == set(TRUE)
    table = pd.read_csv(out / "estimates.csv")
    assert {"t", "theta1", "predicted.xddot", "prediction_error.xddot"} <= set(table.columns)


def write_nonlip_csv(path: Path, N: int = 8000, *, theta: tuple[float, float] = (-1.5, 0.8),
                     freq: tuple[float, float] = (2.0, 5.0)) -> Path:
    """x' = u + theta1 x exp(theta2 x) along a chosen x(t): u follows exactly."""
    t = np.arange(N) * TS
    x = 0.8 * np.sin(freq[0] * t) + 0.3 * np.sin(freq[1] * t)
    xd = 0.8 * freq[0] * np.cos(freq[0] * t) + 0.3 * freq[1] * np.cos(freq[1] * t)
    u = xd - theta[0] * x * np.exp(theta[1] * x)
    pd.DataFrame({"t": t, "x": x, "u": u, "xdot": xd}).to_csv(path, index=False)
    return path


@pytest.mark.parametrize("method", ["ekf", "highorder_hopfield", "highorder_hopfield_exact",
                                    "highorder_hopfield_moving", "nonlinear_gradient"])
def test_signal_family_on_a_model_not_affine(method: str, tmp_path: Path) -> None:
    data = write_nonlip_csv(tmp_path / "nonlip.csv")
    out = tmp_path / "out"
    opts, _ = EVERY_METHOD[method]
    assert call(["nonlip", str(data), "--method", method, *opts, "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    # the fixed expansion of order 2 is biased away from the nominal point; the others
    # use the exact error
    tol = 0.02 if method == "highorder_hopfield" else 5e-3
    assert s["final"]["theta1"] == pytest.approx(-1.5, rel=tol)
    assert s["final"]["theta2"] == pytest.approx(0.8, rel=tol)
    assert "Jacobian" in s["identifiability"]["record"]["evaluated_at"]


def test_the_not_affine_advice_is_something_estimate_can_do(tmp_path: Path) -> None:
    import re

    from hopfield_id.errors import NonlinearParameterError

    data = write_nonlip_csv(tmp_path / "nonlip.csv", N=3000)
    with pytest.raises(NonlinearParameterError) as info:
        call(["nonlip", str(data), *RLS, "--out", str(tmp_path / "o")])
    assert "run the same command with" in str(info.value)
    advice = str(info.value).rsplit(": ", 1)[1].split("; ")
    values = {"BETA": "0.1", "GAIN": "10", "PROCESS_NOISE": "1e-8", "MEASUREMENT_NOISE": "1"}
    assert {a.split()[1] for a in advice} == {
        "ekf", "highorder_hopfield", "highorder_hopfield_exact", "highorder_hopfield_moving",
        "nonlinear_gradient"}
    for k, command in enumerate(advice):
        argv = re.sub(r"\b[A-Z_]{3,}\b", lambda m: values[m.group(0)], command).split()
        assert call(["nonlip", str(data), *argv, "--out", str(tmp_path / f"o{k}")]) == 0


def test_validate_matches_a_hand_computation(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    # Estimate on one recording, validate on another with other excitation and noise on
    # the measured derivative; the fit is recomputed here from the CSV by hand.
    data = write_csv(tmp_path / "rec.csv")
    other = tmp_path / "other.csv"
    rng = np.random.default_rng(5)
    t = np.arange(5000) * TS
    x = 0.7 * np.sin(2 * t + 0.3)
    xd = 1.4 * np.cos(2 * t + 0.3)
    xdd = -2.8 * np.sin(2 * t + 0.3)
    u = (xdd - TRUE["theta1"] * np.sin(x) - TRUE["theta2"] * xd) / TRUE["theta3"]
    xdd_measured = xdd + 0.05 * rng.normal(size=t.size)
    pd.DataFrame({"t": t, "x": x, "xdot": xd, "u": u, "xddot": xdd_measured}).to_csv(
        other, index=False)
    out = tmp_path / "out"
    assert call(["manipulator", str(data), "--method", "hopfield", "--beta", "2",
                 "--validate", str(other), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    th = s["final"]
    frame = pd.read_csv(other)
    yhat = (th["theta1"] * np.sin(frame["x"]) + th["theta2"] * frame["xdot"]
            + th["theta3"] * frame["u"]).to_numpy()
    y = frame["xddot"].to_numpy()
    err, spread = np.sqrt(np.sum((y - yhat) ** 2)), np.sqrt(np.sum((y - y.mean()) ** 2))
    got = s["validation"][0]["outputs"]["xddot"]
    assert s["validation"][0]["samples"] == 5000
    assert got["rms_error"] == pytest.approx(err / np.sqrt(y.size), rel=1e-9)
    assert got["nrmse"] == pytest.approx(err / spread, rel=1e-9)
    assert got["fit_percent"] == pytest.approx(100 * (1 - err / spread), rel=1e-9)
    assert got["relative_error"] == pytest.approx(err / np.sqrt(np.sum(y**2)), rel=1e-9)
    assert 80.0 < got["fit_percent"] < 100.0
    err_text = capsys.readouterr().err
    assert "fit of the final estimate" in err_text and f"{got['fit_percent']:.2f} %" in err_text
    assert "identifiability and uncertainty" in err_text and "± std" in err_text


def test_fit_metrics_by_hand() -> None:
    from hopfield_id.studies.validation import fit_metrics

    # |y - yhat|^2 = 0.01 + 0.01 + 0.04 + 0.04 = 0.1, |y - mean y|^2 = 5, |y|^2 = 30
    m = fit_metrics([1.0, 2.0, 3.0, 4.0], [1.1, 1.9, 3.2, 3.8], ["y"])["y"]
    assert m["rms_error"] == pytest.approx(np.sqrt(0.1 / 4))
    assert m["nrmse"] == pytest.approx(np.sqrt(0.1 / 5))
    assert m["fit_percent"] == pytest.approx(100 * (1 - np.sqrt(0.02)))  # 85.858 %
    assert m["relative_error"] == pytest.approx(np.sqrt(0.1 / 30))
    assert fit_metrics([2.0, 2.0], [2.0, 2.1], ["y"])["y"]["fit_percent"] is None


def test_validate_a_model_not_affine_by_hand(tmp_path: Path) -> None:
    data = write_nonlip_csv(tmp_path / "est.csv")
    other = write_nonlip_csv(tmp_path / "val.csv", N=4000, freq=(1.3, 3.1))
    out = tmp_path / "out"
    assert call(["nonlip", str(data), "--method", "nonlinear_gradient", "--gain", "10",
                 "--validate", str(other), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    th = s["final"]
    f = pd.read_csv(other)
    yhat = f["u"] + th["theta1"] * f["x"] * np.exp(th["theta2"] * f["x"])
    y = f["xdot"]
    nrmse = np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean())
    got = s["validation"][0]["outputs"]["xdot"]
    assert got["fit_percent"] == pytest.approx(100 * (1 - nrmse), rel=1e-9)
    assert "f(x, u, theta_hat)" in s["validation"][0]["output"]


def test_logger_jitter_within_the_default_tolerance_moves_no_estimate(tmp_path: Path) -> None:
    # Samples taken at jittered instants (uniform, +-2.4 % of the step) and replayed on the
    # median grid: the default --sampling-rtol accepts them and the estimates move by
    # about 2e-5 relative (measured), far below what the data can determine.
    regular = write_csv(tmp_path / "regular.csv")
    frame = pd.read_csv(regular)
    t = frame["t"].to_numpy() + np.random.default_rng(5).uniform(-0.024, 0.024, len(frame)) * TS
    x = np.sin(3 * t) + 0.5 * np.sin(7.3 * t + 1)
    xd = 3 * np.cos(3 * t) + 3.65 * np.cos(7.3 * t + 1)
    xdd = -9 * np.sin(3 * t) - 26.645 * np.sin(7.3 * t + 1)
    u = (xdd - TRUE["theta1"] * np.sin(x) - TRUE["theta2"] * xd) / TRUE["theta3"]
    jittered = tmp_path / "jittered.csv"
    pd.DataFrame({"t": t, "x": x, "xdot": xd, "u": u}).to_csv(jittered, index=False)
    finals = {}
    for name, path in (("regular", regular), ("jittered", jittered)):
        out = tmp_path / name
        assert call(["manipulator", str(path), *RLS, "--derivatives", "svf",
                     "--out", str(out)]) == 0
        finals[name] = json.loads((out / "summary.json").read_text())["final"]
    for p in TRUE:
        assert finals["jittered"][p] == pytest.approx(finals["regular"][p], rel=1e-4), p


def test_time_in_milliseconds_is_caught_and_the_flag_fixes_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Issue 11 item 2: a time column in ms gave estimates pinned to the box, silently.
    from hopfield_id.cli import main

    frame = pd.read_csv(write_csv(tmp_path / "s.csv"))
    frame["t"] *= 1000.0
    ms = tmp_path / "ms.csv"
    frame.drop(columns="xddot").to_csv(ms, index=False)
    rc = main(["estimate", "manipulator", str(ms), *RLS, "--out", str(tmp_path / "bad")])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert "the time looks like it is in 'ms', not 's'; give --time-unit ms" in err
    rc = main(["estimate", "manipulator", str(ms), *RLS, "--time-unit", "ms",
               "--out", str(tmp_path / "good")])
    assert rc == 0
    final = json.loads((tmp_path / "good" / "summary.json").read_text())["final"]
    for p, v in TRUE.items():
        assert final[p] == pytest.approx(v, rel=1e-2), final


@pytest.mark.parametrize("mutate,expected", [
    (lambda f: f.assign(t=f["t"].where(f.index != 40, f["t"][41])).drop(index=41),
     "give --resample linear to interpolate"),
    (lambda f: f.assign(u=f["u"].where(f.index != 30)),
     "use --nan-policy hold, or --nan-policy drop with --resample linear, to accept it"),
    (lambda f: f.rename(columns={"t": "time"}),
     "give --time COLUMN, or --sample-period TS for a file without a time column"),
])
def test_data_hints_name_the_flags(mutate, expected, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    # Issue 11 item 18: the library's hints are Python arguments; the CLI says flags.
    from hopfield_id.cli import main

    path = tmp_path / "d.csv"
    mutate(pd.read_csv(write_csv(tmp_path / "s.csv", N=200))).to_csv(path, index=False)
    rc = main(["estimate", "manipulator", str(path), *RLS, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert expected in err, err
    assert "nan_policy=" not in err and "resample=" not in err and "time=" not in err


def _narrow_model(tmp_path: Path) -> Path:
    """The manipulator with theta1 in [-5, -1]: the data's theta1 = -9 lies outside."""
    lines = ['name = "narrow"', 'states = ["x", "xdot"]', 'inputs = ["u"]']
    for p, lo, hi in (("theta1", -5.0, -1.0), ("theta2", -2.0, 0.0), ("theta3", 0.5, 3.0)):
        lines += [f"[parameters.{p}]", f"nominal = {0.5 * (lo + hi)}", f"lower = {lo}",
                  f"upper = {hi}"]
    lines += ["[equations]", 'x = "xdot"', 'xdot = "theta1*sin(x) + theta2*xdot + theta3*u"']
    path = tmp_path / "narrow.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("method", [["--method", "hopfield", "--beta", "0.1"], []])
def test_an_estimate_held_at_the_box_is_flagged_in_the_summary_and_on_stderr(
        method: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # theta1 = -9 lies outside this box [-5, -1]: the bounded estimate (the network's, the
    # default recommended one's) can only sit on the lower bound, with the record's
    # unconstrained optimum -9 beyond it, and the command must say so once per parameter,
    # on one line, without a Python warning or traceback.
    from hopfield_id.cli import main

    rc = main(["estimate", str(_narrow_model(tmp_path)), str(write_csv(tmp_path / "d.csv")),
               *method, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    entries = {w["parameter"]: w for w in summary["box_warnings"]}
    assert "theta1" in entries
    w = entries["theta1"]
    assert (w["bound"], w["value"]) == ("lower", -5.0)
    assert summary["final"]["theta1"] == pytest.approx(-5.0, abs=0.05)
    assert w["unconstrained_optimum"] == pytest.approx(-9.0, abs=0.1)
    assert w["outside_by"] == pytest.approx(4.0, abs=0.1)
    assert w["outside_percent"] == pytest.approx(100.0, abs=2.5)
    lines = [line for line in err.splitlines() if line.startswith("warning: estimator ")]
    assert len(lines) == len(entries)
    assert any("theta1 ends at its lower bound -5" in line for line in lines)
    assert "BoxWarning" not in err and "Traceback" not in err


def test_rls_has_no_box_and_never_warns(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    # RLS ends at theta1 = -9, outside the model's box, but it has no box of its own.
    out = tmp_path / "o"
    assert call([str(_narrow_model(tmp_path)), str(write_csv(tmp_path / "d.csv")), *RLS,
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["final"]["theta1"] == pytest.approx(-9.0, abs=0.1)
    assert summary["box_warnings"] == []
    assert "warning: estimator" not in capsys.readouterr().err


def test_an_estimate_inside_the_box_is_not_flagged(tmp_path: Path) -> None:
    out = tmp_path / "o"
    assert call(["manipulator", str(write_csv(tmp_path / "d.csv")), *RLS,
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["box_warnings"] == []
    # every standard deviation a number, the Fisher ones alongside
    rls = summary["identifiability"]["estimators"]["rls"]
    assert rls["std_source"] == "hac_newey_west"
    assert all(isinstance(v, float) for v in rls["std"].values())


def test_an_estimator_without_a_deviation_prints_na(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    assert call(["manipulator", str(write_csv(tmp_path / "d.csv")), "--method", "hopfield",
                 "--beta", "0.1", "--out", str(out)]) == 0
    text = (out / "summary.json").read_text()
    hop = json.loads(text)["identifiability"]["estimators"]["hopfield"]
    assert hop["std_source"] == "not_available"
    assert set(hop["std"].values()) == {None} and '"std": {' in text
    assert all(isinstance(v, float) for v in hop["fisher_std"].values())
    err = capsys.readouterr().err
    assert "n/a" in err and "nan" not in err.lower().replace("--nan", "")


@pytest.mark.parametrize("window,expected", [
    # nan failed in round() with a traceback (exit 1); the others were accepted and the
    # windowed diagnostics silently dropped ("window_s": null).
    ("nan", "--diagnostics-window must be a finite positive number of seconds; got nan"),
    ("inf", "--diagnostics-window must be a finite positive number of seconds; got inf"),
    ("-1", "--diagnostics-window must be a finite positive number of seconds; got -1.0"),
    ("0", "--diagnostics-window must be a finite positive number of seconds; got 0.0"),
    ("1e9", "--diagnostics-window 1e+09 s is not shorter than the record (0.5 s, 500 "
            "samples)"),
    ("1e-9", "--diagnostics-window 1e-09 s spans 0 samples; a window needs at least 6"),
])
def test_a_diagnostics_window_that_gives_no_windows_is_one_line(
        window: str, expected: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from hopfield_id.cli import main

    data = write_csv(tmp_path / "rec.csv", N=500)
    rc = main(["estimate", "manipulator", str(data), *RLS, "--diagnostics-window", window,
               "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert expected in err and len(err.strip().splitlines()) == 1, err
    assert main(["estimate", "manipulator", str(data), *RLS, "--diagnostics-window", "0.1",
                 "--out", str(tmp_path / "ok")]) == 0
    summary = json.loads((tmp_path / "ok" / "summary.json").read_text())
    assert json.dumps(summary).count('"window_s": 0.1') == 1
