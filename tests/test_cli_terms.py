"""The command line names flags, from the arguments the library's errors carry.

Each library error names the arguments it concerns as :class:`~hopfield_id.errors.Arg`
parts; the command spells them as its own flags (read from its parser), never by editing
the message's text. One case per hint the library gives on bad data or settings: the
command exits with 2, prints one line without a traceback, names the flag and not the
Python argument.
"""

from __future__ import annotations

import json
import pickle
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hopfield_id.cli import main
from hopfield_id.data.recordings import SAMPLING_RTOL
from hopfield_id.errors import Arg, DataError, Placeholder, SettingError, python_spelling
from test_estimate_cli import RLS, write_csv, write_nonlip_csv


def _no_time_with_ts(path: Path) -> None:
    frame = pd.read_csv(write_csv(path, N=300)).drop(columns="t")
    frame["Ts"] = [1e-3, *([np.nan] * (len(frame) - 1))]
    frame.to_csv(path, index=False)


def _irregular(path: Path) -> None:
    frame = pd.read_csv(write_csv(path, N=300))
    frame.drop(index=41).to_csv(path, index=False)


def _nan_first(path: Path) -> None:
    frame = pd.read_csv(write_csv(path, N=300))
    frame.loc[0, "u"] = np.nan
    frame.to_csv(path, index=False)


def _nan_time(path: Path) -> None:
    frame = pd.read_csv(write_csv(path, N=300))
    frame.loc[10, "t"] = np.nan
    frame.to_csv(path, index=False)


def _all_nan(path: Path) -> None:
    frame = pd.read_csv(write_csv(path, N=300))
    frame["u"] = np.nan
    frame.to_csv(path, index=False)


def _ms(path: Path) -> None:
    frame = pd.read_csv(write_csv(path, N=2000))
    frame["t"] *= 1000.0
    frame.drop(columns="xddot").to_csv(path, index=False)


def _no_derivative(path: Path) -> None:
    frame = pd.read_csv(write_nonlip_csv(path, N=300))
    frame.drop(columns="xdot").to_csv(path, index=False)


def _renamed_time(path: Path) -> None:
    pd.read_csv(write_csv(path, N=300)).rename(columns={"t": "time"}).to_csv(path,
                                                                           index=False)


# (file, extra arguments, what the line says, the Python spelling it must not say)
CASES: list[tuple[Callable[[Path], None], list[str], str, str]] = [
    (_renamed_time, [], "give --time COLUMN, or --sample-period TS for a file without a "
     "time column", "time="),
    (_no_time_with_ts, [], "the file stores Ts = 0.001, give --sample-period 0.001",
     "sample_period="),
    (_irregular, [], f"> --sampling-rtol {SAMPLING_RTOL!r}); give --resample linear to "
     "interpolate",
     "resample="),
    (_nan_first, ["--nan-policy", "hold"], "--nan-policy hold has no earlier value to hold "
     "(use --nan-policy drop)", "nan_policy="),
    (_nan_time, [], "time values cannot be filled in; use --nan-policy drop with "
     "--resample linear", "nan_policy="),
    (_all_nan, ["--nan-policy", "drop"], "--nan-policy drop removed every row",
     "nan_policy="),
    (_ms, [], "the time looks like it is in 'ms', not 's'; give --time-unit ms",
     "time_unit="),
]


@pytest.mark.parametrize(("make", "extra", "expected", "python"), CASES,
                         ids=[c[0].__name__.strip("_") for c in CASES])
def test_a_data_hint_names_the_flag(make: Callable[[Path], None], extra: list[str],
                                    expected: str, python: str, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "d.csv"
    make(path)
    rc = main(["estimate", "manipulator", str(path), *RLS, *extra, "--no-progress",
               "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err, err
    line = err.strip().splitlines()[-1]
    assert line.startswith("hopfield-id estimate: error: "), err
    assert expected in line, line
    assert python not in line, line


def test_a_missing_derivative_of_a_model_not_affine_names_the_flag(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "n.csv"
    _no_derivative(path)
    argv = ["estimate", "nonlip", str(path), "--method", "ekf", "--process-noise", "1e-6",
            "--measurement-noise", "1e-4", "--initial-covariance", "1", "--no-progress"]
    # The filtered regression needs an affine model: asked for, it is refused by its flag.
    rc = main([*argv, "--derivatives", "svf", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err, err
    assert "compute them with --derivatives butterworth or savgol" in err, err
    assert "derivatives.method" not in err
    # By default the missing derivative is computed offline (Butterworth).
    assert main([*argv, "--out", str(tmp_path / "p")]) == 0
    summary = json.loads((tmp_path / "p" / "summary.json").read_text())
    assert summary["signals"]["derivatives"] == "butterworth", summary["signals"]


def test_a_setting_names_its_flag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_csv(tmp_path / "d.csv", N=300)
    rc = main(["estimate", "manipulator", str(path), "--method", "hopfield", "--beta", "-1",
               "--no-progress", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err, err
    assert "--method hopfield: --beta must be finite and > 0, got -1.0" in err, err


# -- the parts themselves -------------------------------------------------------------------
def test_python_spells_the_parts_as_a_call_would() -> None:
    assert python_spelling(Arg("resample", "linear", verb=True)) == "pass resample='linear'"
    assert python_spelling(Arg("nan_policy", "drop", "hold")) == \
        "nan_policy='drop' or 'hold'"
    assert python_spelling(Arg("time", Placeholder("column", quoted=True))) == \
        "time='<column>'"
    assert python_spelling(Arg("sample_period", Placeholder("Ts"))) == "sample_period=<Ts>"
    assert python_spelling(Arg("memory")) == "memory"


def test_an_error_carries_its_argument_and_survives_pickling() -> None:
    error = DataError("f.csv: ", Arg("nan_policy", "drop"), " removed every row")
    assert str(error) == "f.csv: nan_policy='drop' removed every row"
    assert error.argument == "nan_policy"
    assert SettingError("two: ", Arg("a"), Arg("b"), argument="b").argument == "b"
    assert SettingError("no argument").argument is None
    again = pickle.loads(pickle.dumps(error))
    assert type(again) is DataError and str(again) == str(error)
    assert again.argument == "nan_policy" and again.parts == error.parts


def test_the_flag_spelling_is_read_from_the_parser() -> None:
    import argparse

    from hopfield_id.cli._terms import FlagSpelling

    parser = argparse.ArgumentParser()
    parser.add_argument("--sample-period", type=float)
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--derivatives")
    spell = FlagSpelling.of(parser, {"derivatives.method": "derivatives"})
    assert spell(Arg("sample_period", 0.5, verb=True)) == "give --sample-period 0.5"
    assert spell(Arg("resume", True, verb=True)) == "pass --resume"
    assert spell(Arg("derivatives.method", "svf")) == "--derivatives svf"
    # No flag: the Python spelling stays.
    assert spell(Arg("theta0", verb=True)) == "pass theta0"
