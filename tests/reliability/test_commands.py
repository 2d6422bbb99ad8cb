"""Refusals of the commands that the other reliability tests do not reach (issue 11):
a flag of another method, a missing model file, Ctrl-C during a sweep, a sweep folder
that already holds results. Each is one line on standard error with the fix in the
command's own terms, and the documented exit code."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from hopfield_id.cli import main

from ._guard import TIME_LIMIT

TS = 1e-3
SWEEP = """name = "small"
[scenario]
builtin = "manipulator"
quick = true
t_end = 1.0
[estimators.gradient]
grid.gain = [1.0]
[design]
seeds = 1
"""


def _data(path: Path) -> Path:
    """A short record of the built-in manipulator model."""
    t = np.arange(500) * TS
    x = np.sin(3 * t)
    xd = 3 * np.cos(3 * t)
    xdd = -9 * np.sin(3 * t)
    u = (xdd + 9.0 * np.sin(x) + 0.5 * xd) / 1.3
    pd.DataFrame({"t": t, "x": x, "xdot": xd, "u": u, "xddot": xdd}).to_csv(path, index=False)
    return path


def _one_line_error(capsys: pytest.CaptureFixture[str], command: str) -> str:
    err = capsys.readouterr().err
    assert err.startswith(f"hopfield-id {command}: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


def test_a_flag_of_another_method_is_refused(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    # --gain belongs to the gradient law; Hopfield would silently ignore it.
    data = _data(tmp_path / "d.csv")
    out = tmp_path / "out"
    rc = main(["estimate", "manipulator", str(data), "--method", "hopfield", "--gain", "3",
               "--out", str(out)])
    err = _one_line_error(capsys, "estimate")
    assert rc == 2
    assert "error: --gain do(es) not apply to --method hopfield; its settings are --beta" in err
    assert not out.exists()


@pytest.mark.parametrize("command", ["estimate", "compare"])
def test_a_missing_model_or_scenario_file_is_one_line(command: str, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    missing = tmp_path / "missing.toml"
    argv = (["estimate", str(missing), str(_data(tmp_path / "d.csv"))] if command == "estimate"
            else ["compare", str(missing)])
    rc = main([*argv, "--out", str(tmp_path / "out")])
    err = _one_line_error(capsys, command)
    assert rc == 2 and str(missing) in err, err
    assert "No such file or directory" in err, err
    assert not (tmp_path / "out").exists()


def test_ctrl_c_during_a_sweep_exits_130_with_the_resume_hint(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from hopfield_id.report import sweep as report_sweep

    def interrupted(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(report_sweep, "sweep", interrupted)
    path = tmp_path / "s.toml"
    path.write_text(SWEEP)
    rc = main(["sweep", str(path), "--out", str(tmp_path / "out")])
    err = _one_line_error(capsys, "sweep")
    assert rc == 130
    assert err == ("hopfield-id sweep: interrupted (run the same command with --resume to "
                   "continue where it stopped)\n")


def test_a_sweep_folder_with_results_asks_for_resume_in_flags(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "s.toml"
    path.write_text(SWEEP)
    argv = ["sweep", str(path), "--out", str(tmp_path / "out")]
    assert main(argv) == 0
    capsys.readouterr()
    t0 = time.perf_counter()
    rc = main(argv)
    err = _one_line_error(capsys, "sweep")
    assert rc == 2 and time.perf_counter() - t0 < TIME_LIMIT
    # The library says "pass resume=True (--resume)"; the command says only its flag.
    assert "already holds results of a sweep; pass --resume to continue it, or choose " \
           "another --out" in err, err
    assert "resume=True" not in err
    assert main([*argv, "--resume"]) == 0


@pytest.mark.parametrize(("argv", "expected"), [
    (["compare", "manipulator", "--quick", "--seed", "-1"],
     "--seed must be an integer >= 0 (a NumPy random seed), got -1"),
    (["weights", "nonlip", "--order", "2", "--expansion-point", "nan,inf"],
     "--expansion-point must be finite numbers, got 'nan,inf'"),
    (["weights", "nonlip", "--order", "2", "--expansion-point", "1,-inf"],
     "--expansion-point must be finite numbers, got '1,-inf'"),
])
def test_an_out_of_range_number_is_one_line_before_any_work(
        argv: list[str], expected: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    t0 = time.perf_counter()
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and expected in captured.err, captured.err
    assert len(captured.err.strip().splitlines()) == 1 and "nan" not in captured.out
    assert not (tmp_path / "results").exists() and time.perf_counter() - t0 < 10
