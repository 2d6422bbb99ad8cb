"""Hostile scenario, sweep and robot files on the command line (issue 11).

Every TOML file the package reads goes through one bounded reader
(:mod:`hopfield_id.model.tomlfile`). Each case writes a valid file made hostile in one
way and runs the command (``hopfield_id.cli.main``) in a forked child bounded to
:data:`~._guard.TIME_LIMIT` seconds and :data:`~._guard.MEMORY_LIMIT` bytes: it must
return exit code 2 with one line on standard error that names the file and the problem,
and raise nothing (an exception escaping ``main`` would be a traceback).
"""

from __future__ import annotations

import contextlib
import importlib
import io
import re
from collections.abc import Callable
from pathlib import Path

import pytest

from hopfield_id.cli import main

from ._guard import MEMORY_LIMIT, TIME_LIMIT, run_guarded
from .test_sweep_designs import SMALL

MSD = Path(__file__).resolve().parents[2] / "examples" / "msd.toml"

SCENARIO = """[scenario]
model = "msd.toml"
x0 = [0.0, 0.0]
t_end = 1.0
sample_period = 0.01
inputs.F = { type = "sine", frequency = 1.0 }
theta = { type = "constant", value = [1.0, 0.5, 1.0] }
"""
# The small sweep file of the sweep-design tests.
SWEEP = SMALL
ROBOT = """[robot]
example = "panda"
margin = 0.5
"""

#: command -> (file text, the key whose value is made hostile, its valid value)
FILES: dict[str, tuple[str, str, str]] = {
    "compare": (SCENARIO, "t_end", "1.0"),
    "sweep": (SWEEP, "seeds", "2"),
    "estimate": (ROBOT, "margin", "0.5"),
}


def _deep_array(text: str, key: str, value: str) -> str:
    return text.replace(f"{key} = {value}", f"{key} = " + "[" * 3000 + "]" * 3000)


def _deep_table(text: str, key: str, value: str) -> str:
    return text.replace(f"{key} = {value}", f"{key} = " + "{ a = " * 3000 + "1" + " }" * 3000)


def _dotted(text: str, key: str, value: str) -> str:
    return text.replace(f"{key} = {value}", ".".join([key] * 3000) + " = 1")


def _digits(n: int) -> Callable[[str, str, str], str]:
    def make(text: str, key: str, value: str) -> str:
        return text.replace(f"{key} = {value}", f"{key} = 1" + "0" * (n - 1))
    return make


def _oversize(text: str, key: str, value: str) -> str:
    return text + "# " + "x" * (5 * 2**20) + "\n"


def _latin1(text: str, key: str, value: str) -> str:
    return text.replace(f"{key} = {value}", f"{key} = {value} # caf\udce9")


#: id -> (how the file is made hostile, regex the message must match after the file name)
HOSTILE: dict[str, tuple[Callable[[str, str, str], str], str]] = {
    "3000-deep array": (_deep_array, r":\d+:\d+: arrays, inline tables or dotted keys are "
                                     r"nested more than 32 levels deep; \w+ files need"),
    "3000-deep inline table": (_deep_table, r":\d+:\d+: .*nested more than 32 levels"),
    "3000-part dotted key": (_dotted, r":\d+:\d+: .*nested more than 32 levels"),
    "400-digit integer": (_digits(400), r":\d+:\d+: '[\w.]+' = 100000000000\.\.\. \(400 "
                                        r"digits\) is too large: TOML integers are 64-bit"),
    "5000-digit integer": (_digits(5000), r":\d+:\d+: invalid TOML: an integer of more than "
                                          r"4000 digits"),
    "5 MiB file": (_oversize, r": the \w+ file is too large \(5\.0 MiB; at most 4 MiB"),
    "not UTF-8": (_latin1, r":\d+: \w+ files must be UTF-8 encoded"),
}


@pytest.fixture(scope="module", autouse=True)
def _imported() -> None:
    # Import the commands (and the report and study modules they import) in this
    # process, so that each forked child starts with them instead of importing them.
    for command in FILES:
        importlib.import_module(f"hopfield_id.cli.{command}")


def _cli(argv: list[str]) -> tuple[int, str]:
    """``main(argv)``'s exit code and standard error (standard output discarded)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    return code, err.getvalue()


def _argv(command: str, path: Path, tmp_path: Path) -> list[str]:
    out = ["--out", str(tmp_path / "out")]
    if command == "compare":
        return ["compare", str(path), "--estimators", "rls", "--no-progress", *out]
    if command == "sweep":
        return ["sweep", str(path), *out]
    data = tmp_path / "data.csv"
    data.write_text("t,q1\n0.0,0.0\n0.001,0.0\n")
    return ["estimate", str(path), str(data), "--method", "rls", *out]


@pytest.mark.parametrize("case", list(HOSTILE))
@pytest.mark.parametrize("command", list(FILES))
def test_hostile_toml_file_is_refused_in_one_line(command: str, case: str,
                                                  tmp_path: Path) -> None:
    text, key, value = FILES[command]
    assert f"{key} = {value}" in text
    make, pattern = HOSTILE[case]
    (tmp_path / "msd.toml").write_text(MSD.read_text())
    path = tmp_path / "hostile.toml"
    # surrogateescape writes the lone surrogate of _latin1 as the Latin-1 byte 0xE9.
    path.write_bytes(make(text, key, value).encode("utf-8", errors="surrogateescape"))
    outcome = run_guarded(_cli, _argv(command, path, tmp_path))
    assert outcome.kind == "returned", outcome.describe()
    code, err = outcome.value
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"hopfield-id {command}: error: {path}"), err
    assert re.search(re.escape(str(path)) + pattern, err), err
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT
    assert not (tmp_path / "out").exists()


def test_a_scenario_naming_a_hostile_model_file_is_refused(tmp_path: Path) -> None:
    # The model file a scenario names is read by the same bounded reader.
    (tmp_path / "msd.toml").write_text("# " + "x" * (5 * 2**20) + "\n")
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO)
    outcome = run_guarded(_cli, _argv("compare", path, tmp_path))
    assert outcome.kind == "returned", outcome.describe()
    code, err = outcome.value
    assert code == 2 and err.count("\n") == 1, err
    assert f"{tmp_path / 'msd.toml'}: the model file is too large (5.0 MiB" in err, err


@pytest.mark.parametrize("command", list(FILES))
def test_an_unknown_key_is_refused_at_its_line(command: str, tmp_path: Path) -> None:
    text, key, value = FILES[command]
    (tmp_path / "msd.toml").write_text(MSD.read_text())
    line = text.splitlines().index(f"{key} = {value}") + 1
    path = tmp_path / "typo.toml"
    path.write_text(text.replace(f"{key} = {value}", f"{key}x = {value}"))
    code, err = _cli(_argv(command, path, tmp_path))
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert f"{path}:{line}" in err and f"{key}x" in err, err
    assert f"did you mean {key!r}" in err, err
