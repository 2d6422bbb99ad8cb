"""Errors that suggest a command suggest one that runs, and name what is not finite.

Each suggestion is taken from the error text the command prints, applied to the same
command line, and run: it must not end in another usage error. The model is the
cascaded tanks in their physical form (level equations divided by the tank areas, so
not affine in the parameters), the problem a newcomer brings.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import sympy

from hopfield_id.cli import main
from hopfield_id.errors import DataError
from hopfield_id.model.modelfile import model_from_toml_text
from hopfield_id.model.nonfinite import first_nonfinite_sample, innermost_nonfinite

TANKS = """
name = "tanks"
description = "cascaded tanks, physical form"
states = ["h1", "h2"]
inputs = ["u"]

[constants]
g = 9.81

[parameters.k]
nominal = 1.0
lower = 0.1
upper = 5.0

[parameters.a1]
nominal = 0.05
lower = 0.01
upper = 0.2

[parameters.a2]
nominal = 0.05
lower = 0.01
upper = 0.2

[parameters.A1]
nominal = 1.0
lower = 0.5
upper = 2.0

[parameters.A2]
nominal = 1.0
lower = 0.5
upper = 2.0

[equations]
h1 = "(k*u - a1*sqrt(2*g*h1))/A1"
h2 = "(a1*sqrt(2*g*h1) - a2*sqrt(2*g*h2))/A2"
"""

# The same tanks written affine in (k1, k2, k3, k4).
TANKS_AFFINE = """
name = "tanks_affine"
states = ["h1", "h2"]
inputs = ["u"]

[parameters.k1]
nominal = 0.2
lower = 0.01
upper = 1.0

[parameters.k2]
nominal = 1.0
lower = 0.1
upper = 5.0

[parameters.k3]
nominal = 0.2
lower = 0.01
upper = 1.0

[parameters.k4]
nominal = 0.2
lower = 0.01
upper = 1.0

[equations]
h1 = "-k1*sqrt(h1) + k2*u"
h2 = "k3*sqrt(h1) - k4*sqrt(h2)"
"""

# A value for each UPPERCASE word the suggestions leave to the user.
PLACEHOLDERS = {"PROCESS_NOISE": "1e-4", "MEASUREMENT_NOISE": "1e-4", "BETA": "1",
                "GAIN": "1"}


def _tanks_csv(path: Path, negative: slice | None = None) -> Path:
    """Levels of the physical tanks (k, a1, a2, A1, A2 = 1.2, 0.06, 0.04, 1.1, 0.9),
    400 samples 0.5 s apart, with no derivative columns; h1 = -0.02 on ``negative``."""
    from scipy.integrate import solve_ivp

    k, a1, a2, A1, A2, g = 1.2, 0.06, 0.04, 1.1, 0.9, 9.81
    t = np.arange(400) * 0.5

    def u(s: np.ndarray) -> np.ndarray:
        return 0.6 + 0.3 * np.sin(0.05 * s) + 0.2 * np.sin(0.21 * s)

    def f(s: float, h: np.ndarray) -> list[float]:
        q1, q2 = a1 * np.sqrt(2 * g * h[0]), a2 * np.sqrt(2 * g * h[1])
        return [(k * u(s) - q1) / A1, (q1 - q2) / A2]

    h = solve_ivp(f, (0, t[-1]), [3.0, 4.0], t_eval=t, rtol=1e-9, atol=1e-9).y
    assert h.min() > 2.0  # far from the domain's edge
    if negative is not None:
        h[0, negative] = -0.02
    pd.DataFrame({"t": t, "h1": h[0], "h2": h[1], "u": u(t)}).to_csv(path, index=False)
    return path


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _no_paths_or_tracebacks(err: str) -> None:
    assert "Traceback" not in err
    assert "Warning:" not in err  # Python's own display: "file.py:12: RuntimeWarning: ..."
    assert "site-packages" not in err and ".cache" not in err
    assert not re.search(r"(^|[\s'(])/\w", err), err  # no absolute path at all


@pytest.fixture
def tanks(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A fresh folder with tanks.toml, tanks_affine.toml and tanks.csv, made current so
    that every message names relative paths only."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tanks.toml").write_text(TANKS)
    (tmp_path / "tanks_affine.toml").write_text(TANKS_AFFINE)
    _tanks_csv(tmp_path / "tanks.csv")
    return tmp_path


def _suggested_methods(err: str) -> list[list[str]]:
    """The ``--method ...`` command lines listed after the error's last colon."""
    listing = err.strip().rsplit(": ", 1)[1]
    lines = [item.split() for item in listing.split("; ")]
    assert lines and all(line[0] == "--method" for line in lines), err
    return lines


def test_non_affine_suggestions_run_as_printed(tanks: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(["estimate", "tanks.toml", "tanks.csv"], capsys)
    assert code == 2 and "not affine in its parameters" in err
    assert "run the same command with" in err
    _no_paths_or_tracebacks(err)
    suggestions = _suggested_methods(err)
    assert len(suggestions) >= 5  # ekf, three high-order networks, nonlinear_gradient
    for k, words in enumerate(suggestions):
        unknown = [w for w in words if w.isupper() and w not in PLACEHOLDERS]
        assert not unknown, f"a new placeholder {unknown}: give it a value in PLACEHOLDERS"
        filled = [PLACEHOLDERS.get(w, w) for w in words]
        code, out, err = _run(["estimate", "tanks.toml", "tanks.csv", *filled,
                               "--out", f"out{k}"], capsys)
        assert code == 0, (words, err)
        assert '"final"' in out
        _no_paths_or_tracebacks(err)
        assert (tanks / f"out{k}" / "summary.json").is_file()


def test_svf_on_a_non_affine_model_suggests_methods_that_run(
        tanks: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["estimate", "tanks.toml", "tanks.csv", "--method", "nonlinear_gradient",
            "--gain", "1"]
    code, _, err = _run([*argv, "--derivatives", "svf"], capsys)
    assert code == 2, err
    match = re.search(r"--derivatives (\w+) or (\w+)$", err.strip())
    assert match, err
    for method in match.groups():
        code, _, err = _run([*argv, "--derivatives", method, "--out", method], capsys)
        assert code == 0, (method, err)


def test_a_negative_level_names_the_square_root_and_the_sample(
        tanks: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Long enough to stay below zero through a smoothing window of 21 samples.
    _tanks_csv(tanks / "negative.csv", negative=slice(100, 140))
    for derivatives in ([], ["--derivatives", "svf"]):  # the default is svf here
        code, _, err = _run(["estimate", "tanks_affine.toml", "negative.csv",
                             *derivatives], capsys)
        assert code == 2
        assert ("negative.csv: at sample 100 (t = 50 s), sqrt(h1) = nan for h1 = -0.02, "
                "in the regressor of 'k1' in the equation for 'h1'") in err, err
        assert "sqrt(max(h1, 0))" in err
        _no_paths_or_tracebacks(err)
    # Not affine: the same square root, named in the equation itself.
    code, _, err = _run(["estimate", "tanks.toml", "negative.csv", "--method",
                         "nonlinear_gradient", "--gain", "1", "--derivatives", "savgol"],
                        capsys)
    assert code == 2
    assert re.search(r"negative\.csv: at sample 1\d\d \(t = [\d.]+ s\), sqrt\(h1\) = nan "
                     r"for h1 = -[\d.e-]+ \(h1 as filtered by --derivatives savgol\), in "
                     r"the equation for 'h1'", err), err
    _no_paths_or_tracebacks(err)


def test_identifiability_warnings_name_no_file(tanks: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    # k5 multiplies the same signal as k2: only k2 + k5 is determined.
    text = TANKS_AFFINE.replace('"-k1*sqrt(h1) + k2*u"', '"-k1*sqrt(h1) + k2*u + k5*u"')
    text += "\n[parameters.k5]\nnominal = 1.0\nlower = 0.1\nupper = 5.0\n"
    (tanks / "dup.toml").write_text(text)
    code, _, err = _run(["estimate", "dup.toml", "tanks.csv"], capsys)
    assert code == 0, err
    assert ("hopfield-id estimate: warning: model 'tanks_affine': parameters 'k2', 'k5' "
            "have identical or proportional regressor columns") in err
    assert ".py" not in err
    _no_paths_or_tracebacks(err)


def test_generated_code_raises_no_runtime_warning() -> None:
    model = model_from_toml_text(TANKS_AFFINE)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        values = model.linear_regression().compiled(np.array([[-1.0, 1.0, 1.0, 0.0, 0.0]]))
    assert np.isnan(values[0, 0]) and values[0, 1] == 1.0  # -sqrt(h1) and u


def test_innermost_nonfinite_sub_expressions() -> None:
    x, k = sympy.symbols("x k", real=True)
    node, value = innermost_nonfinite(3 * sympy.log(x) + k, {"x": 0.0, "k": 1.0})
    assert node == sympy.log(x) and value == -np.inf
    node, value = innermost_nonfinite(k * sympy.sqrt(1 + 1 / x), {"x": 0.0, "k": 1.0})
    assert node == 1 / x and value == np.inf
    node, value = innermost_nonfinite(sympy.sqrt(x - 2) * k, {"x": 1.0, "k": 1.0})
    assert node == sympy.sqrt(x - 2) and np.isnan(value)
    assert innermost_nonfinite(sympy.exp(-1 / x**2), {"x": 0.0}) is None  # exp(-inf) = 0


def test_a_parameter_can_keep_an_equation_finite() -> None:
    # exp(-k/x**2) is 0 at x = 0 for k > 0, although 1/x**2 is infinite there: no refusal.
    text = TANKS.replace('"(k*u - a1*sqrt(2*g*h1))/A1"', '"(k*u - exp(-a1/h1**2))/A1"')
    model = model_from_toml_text(text)
    Z = np.ones((5, len(model.signals)))
    Z[2, model.signals.index("h1")] = 0.0
    assert first_nonfinite_sample(model, Z) is None
    Z[2, model.signals.index("h2")] = -1.0  # sqrt(h2) in the other equation
    found = first_nonfinite_sample(model, Z)
    assert found is not None and found.sample == 2 and found.expression == "sqrt(h2)"
    assert found.entry == "the equation for 'h2'" and found.arguments == (("h2", -1.0),)


def test_ekf_stops_at_a_non_finite_prediction() -> None:
    # Straight to the estimator (no record check): the run stops at the sample where the
    # prediction is NaN, with the estimator's refusal, not a LinAlgError from Numba.
    from hopfield_id.estimators.ekf import ExtendedKalmanFilter

    model = model_from_toml_text(TANKS)
    ekf = ExtendedKalmanFilter(model, process_noise=1e-6, measurement_noise=1e-4,
                               initial_covariance=1e-2)
    Z = np.ones((20, len(model.signals)))
    Z[7, model.signals.index("h1")] = -0.5
    with pytest.raises(DataError, match="became non-finite at sample 7"):
        ekf.run(Z, 0.5)


# -- the data hints of `estimate` -----------------------------------------------------------
def _advice(line: str) -> list[list[tuple[str, str | None]]]:
    """The alternatives the last "give"/"use"/"pass" of an error line advises, each a list
    of (flag, value or None) to apply together ("--nan-policy drop with --resample
    linear")."""
    starts = (list(re.finditer(r"\b(?:give|use|pass) (?=--)", line))
              or list(re.finditer(r"\bwith (?=--)", line)))  # "compute them with --flag"
    assert starts, line
    text = line[starts[-1].end():]
    alternatives = []
    for alternative in re.split(r",? or (?=--)", text):
        pairs = re.findall(r"(--[a-z-]+)(?: ([^\s,;()-][^\s,;()]*))?", alternative)
        alternatives.append([(flag, value or None) for flag, value in pairs])
    return alternatives


def _applied(argv: list[str], advice: list[tuple[str, str | None]],
             values: dict[str, str]) -> list[str] | None:
    """``argv`` with the advised flags set (None if a value is a placeholder without one
    in ``values``)."""
    out = list(argv)
    for flag, value in advice:
        if value is not None and value.isupper():
            if value not in values:
                return None
            value = values[value]
        words = [flag] if value is None else [flag, value]
        if flag in out:
            i = out.index(flag)
            out[i:i + len(words)] = words
        else:
            out += words
    return out


def _nan_inside(path: Path) -> None:
    from test_estimate_cli import write_csv

    frame = pd.read_csv(write_csv(path, N=300))
    frame.loc[30, "u"] = np.nan
    frame.to_csv(path, index=False)


def _hint_cases() -> list[tuple[Any, list[str], dict[str, str]]]:
    import test_cli_terms as terms

    placeholders = {"_renamed_time": {"COLUMN": "time"}}  # the file's time column
    cases = [(make, extra, placeholders.get(make.__name__, {}))
             for make, extra, _, _ in terms.CASES if make is not terms._all_nan]
    return [*cases, (_nan_inside, [], {})]


@pytest.mark.parametrize(("make", "extra", "values"), _hint_cases(),
                         ids=lambda c: getattr(c, "__name__", "").strip("_") or None)
def test_every_data_hint_runs_as_printed(make: Any, extra: list[str], values: dict[str, str],
                                         tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    from test_estimate_cli import RLS

    monkeypatch = pytest.MonkeyPatch()
    monkeypatch.chdir(tmp_path)
    try:
        make(tmp_path / "d.csv")
        argv = ["estimate", "manipulator", "d.csv", *RLS, *extra, "--no-progress"]
        code, _, err = _run([*argv, "--out", "o"], capsys)
        assert code == 2, err
        line = err.strip().splitlines()[-1]
        ran = 0
        for k, advice in enumerate(_advice(line)):
            fixed = _applied(argv, advice, values)
            if fixed is None:
                continue
            code, _, err = _run([*fixed, "--out", f"o{k}"], capsys)
            assert code == 0, (line, fixed, err)
            ran += 1
        assert ran, line
    finally:
        monkeypatch.undo()


def test_a_robot_files_derivative_hints_run_as_printed(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("pinocchio")
    from _robot_urdfs import ARM2_URDF

    monkeypatch.chdir(tmp_path)
    (tmp_path / "arm2.urdf").write_text(ARM2_URDF)
    (tmp_path / "arm.toml").write_text('[robot]\nurdf = "arm2.urdf"\nmargin = 0.5\n')
    t = np.arange(600) * 2e-3
    frame = {"t": t}
    for j in (1, 2):  # positions and torques only: the derivatives must be computed
        frame[f"q{j}"] = 0.4 * np.sin(2.1 * j * t) + 0.1 * np.sin(7.3 * t + j)
        frame[f"tau{j}"] = 2.0 * np.cos(1.7 * j * t) + 0.3 * np.sin(11.0 * t)
    pd.DataFrame(frame).to_csv(tmp_path / "arm.csv", index=False)
    argv = ["estimate", "arm.toml", "arm.csv", "--method", "rls", "--forgetting-factor", "1",
            "--no-progress"]
    for extra in ([], ["--derivatives", "svf"]):
        code, _, err = _run([*argv, *extra, "--out", "o"], capsys)
        assert code == 2, err
        line = err.strip().splitlines()[-1]
        assert "--derivatives butterworth or savgol" in line, line
        _no_paths_or_tracebacks(err)
        for k, advice in enumerate(_advice(line)):
            fixed = _applied([*argv, *extra], advice, {})
            assert fixed is not None
            code, _, err = _run([*fixed, "--out", f"o{len(extra)}{k}"], capsys)
            assert code == 0, (line, fixed, err)


def test_the_manipulator_study_points_to_a_sweep_that_exists(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from hopfield_id.cli import build_parser
    from hopfield_id.studies.sweep import load_preset

    monkeypatch.chdir(tmp_path)
    code, _, err = _run(["reproduce", "manipulator", "--study", "--quick", "--out", "o"],
                        capsys)
    assert code == 2, err
    command = re.search(r"`(hopfield-id [^`]+)`", err)
    assert command, err
    words = command.group(1).split()[1:]
    # The command parses as printed (with and without --quick) and names a packaged
    # design; running the sweep itself is the sweep tests' business (minutes).
    for argv in (words, [*words, "--quick"]):
        args = build_parser().parse_args(argv)
        assert args.command == "sweep"
        design = load_preset(args.preset, quick=args.quick)
        assert design.name == "beta-study"
