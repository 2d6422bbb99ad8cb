"""Hostile data files: each gives a DataError that says what is wrong, or correct data.

Files are written to a temporary folder and loaded with
:func:`hopfield_id.data.recordings.load_recording` in a forked child bounded to
:data:`~._guard.TIME_LIMIT` seconds and :data:`~._guard.MEMORY_LIMIT` bytes. A file that
loads must give exactly the numbers written into it (or raise): none of the cases may
load shifted, renamed or reinterpreted columns silently.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hopfield_id.data.recordings import load_recording
from hopfield_id.errors import DataError

from ._guard import MEMORY_LIMIT, TIME_LIMIT, run_guarded, warm_text_columns

GOOD = "t,x,u\n0.0,1.5,-2.0\n0.1,2.5,-3.0\n0.2,3.5,-4.0\n"

#: id -> (file contents, load_recording keywords, regex the DataError must match)
ERROR_CASES: dict[str, tuple[str | bytes, dict[str, Any], str]] = {
    "semicolon separated": (
        "t;x;u\n0.0;1.5;-2.0\n0.1;2.5;-3.0\n",
        {},
        r"separated by ';' \(header 't;x;u'\).*read with ','",
    ),
    "semicolons and decimal commas": (
        "t;x;u\n0,0;1,5;-2,0\n0,1;2,5;-3,0\n",
        {},
        r"separated by ';'.*decimal comma",
    ),
    "tab separated with decimal commas": (
        "t\tx\n0,0\t1,5\n0,1\t2,5\n",
        {},
        r"separated by tabs.*decimal comma",
    ),
    "decimal commas in a comma-separated file": (
        "t,x\n0,0,1,5\n0,1,2,5\n",
        {},
        r"header has 2 fields but line 2 has 4.*decimal comma",
    ),
    "one field too many per row": (
        "t,x\n0,1,5\n1,1,6\n",
        {},
        r"header has 2 fields but line 2 has 3",
    ),
    "quoted decimal commas": (
        't,x\n0.0,"1,5"\n0.1,"2,5"\n',
        {},
        r"column 'x' is not numeric \(first such value '1,5' on line 2\).*decimal comma",
    ),
    "trailing space in a column name": (
        "t,x ,u\n0.0,1,2\n0.1,3,4\n",
        {"channels": ["x", "u"]},
        r"no channel 'x'; available channels: 'x ', 'u'; did you mean 'x '",
    ),
    "trailing space in the time column": (
        "t ,x\n0.0,1\n0.1,3\n",
        {},
        r"no time column 't' \(columns: 't ', 'x'\).*did you mean 't '",
    ),
    "duplicate column names": (
        "t,x,x\n0.0,1,2\n0.1,3,4\n",
        {},
        r"duplicate column name 'x'",
    ),
    "text in a numeric column": (
        "t,x\n0.0,1\n0.1,oops\n",
        {},
        r"column 'x' is not numeric \(first such value 'oops' on line 3\)",
    ),
    "empty file": ("", {}, r"file is empty"),
    "header only": ("t,x\n", {}, r"no samples"),
    "value beyond the float range": (
        "t,x\n0.0,1e400\n0.1,2\n",
        {},
        r"channel 'x' has a non-finite value \(inf\) at index 0",
    ),
    "nan in time": ("t,x\n0.0,1\nnan,2\n0.2,3\n", {}, r"channel 't' has a non-finite value"),
    "time going backwards": ("t,x\n0.0,1\n0.2,2\n0.1,3\n", {}, r"strictly increasing"),
    "latin-1 bytes": (b"t,x\n0.0,1\n0.1,2\n0.2,\xe9\n", {}, r"cannot parse"),
    "binary garbage": (bytes(range(256)) * 64, {}, r"cannot parse as CSV"),
    "NUL bytes": (
        "t,x\n0.0,1\x00\n0.1,2\n",
        {},
        r"column 'x' is not numeric \(first such value '1\\x00' on line 2\)",
    ),
    "10^5 columns": (
        ",".join(f"c{k}" for k in range(100_000)) + "\n" + ",".join(["1"] * 100_000) + "\n",
        {},
        r"the file has 100000 columns; at most 10000 are supported",
    ),
    "time step beyond the float range": (
        "t,x\n-1.7e308,1.0\n1.7e308,2.0\n1.75e308,3.0\n",
        {},
        r"the time step from index 0 to 1 \(t = -1.7e\+308 to 1.7e\+308\) exceeds the "
        r"float range",
    ),
}


def _write(path: Path, contents: str | bytes) -> None:
    if isinstance(contents, str):
        path.write_text(contents, encoding="utf-8")
    else:
        path.write_bytes(contents)


@pytest.fixture(scope="module", autouse=True)
def _warm_allocators() -> None:
    warm_text_columns()


def _load(path: Path, kwargs: dict[str, Any]) -> dict[str, Any]:
    recording = load_recording(path, **kwargs)
    return {"time": recording.time, **{n: recording.channel(n) for n in recording.names}}


@pytest.mark.parametrize("case", list(ERROR_CASES))
def test_hostile_data_file_is_refused_with_a_clear_message(case: str, tmp_path: Path) -> None:
    contents, kwargs, pattern = ERROR_CASES[case]
    path = tmp_path / "data.csv"
    _write(path, contents)
    outcome = run_guarded(_load, path, kwargs)
    assert outcome.kind == "raised", outcome.describe()
    assert outcome.error_type is not None and issubclass(outcome.error_type, DataError), (
        outcome.describe()
    )
    assert outcome.message.startswith(str(path)), outcome.message
    assert re.search(pattern, outcome.message), outcome.message
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT


#: id -> (file contents, the columns it must load to)
GOOD_CASES: dict[str, tuple[str | bytes, dict[str, list[float]]]] = {
    "plain": (GOOD, {"x": [1.5, 2.5, 3.5], "u": [-2.0, -3.0, -4.0]}),
    "byte-order mark and CRLF": (
        "\ufeff" + GOOD.replace("\n", "\r\n"),
        {"x": [1.5, 2.5, 3.5], "u": [-2.0, -3.0, -4.0]},
    ),
    "trailing commas": (
        "t,x,\n0.0,1,\n0.1,2,\n",
        {"x": [1.0, 2.0]},
    ),
    "a column named x.1 next to x": (
        "t,x,x.1\n0.0,1,2\n0.1,3,4\n",
        {"x": [1.0, 3.0], "x.1": [2.0, 4.0]},
    ),
}


@pytest.mark.parametrize("case", list(GOOD_CASES))
def test_valid_data_file_loads_exactly(case: str, tmp_path: Path) -> None:
    contents, columns = GOOD_CASES[case]
    path = tmp_path / "data.csv"
    _write(path, contents)
    outcome = run_guarded(_load, path, {})
    assert outcome.kind == "returned", outcome.describe()
    loaded = outcome.value
    assert set(loaded) == {"time", *columns}
    for name, values in columns.items():
        np.testing.assert_array_equal(loaded[name], values)
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT


def _derivative_file(path: Path, step: float) -> Path:
    """A state, its derivative and an input, sampled 3000 times at ``step`` seconds (the
    signals themselves are those of a 1 ms record: only the time column is hostile)."""
    k = np.arange(3000)
    t = k * 1e-3
    x = np.sin(3 * t) + 0.5 * np.sin(7.3 * t + 1)
    xd = 3 * np.cos(3 * t) + 3.65 * np.cos(7.3 * t + 1)
    xdd = -9 * np.sin(3 * t) - 26.645 * np.sin(7.3 * t + 1)
    u = (xdd + 9.0 * np.sin(x) + 0.5 * xd) / 1.3
    rows = "".join(f"{float(kk) * step!r},{float(a)!r},{float(b)!r},{float(c)!r},"
                   f"{float(d)!r}\n" for kk, a, b, c, d in zip(k, x, xd, u, xdd, strict=True))
    path.write_text("t,x,xdot,u,xddot\n" + rows)
    return path


def _assemble(path: Path) -> int:
    from hopfield_id.data.assemble import record_from_file
    from hopfield_id.model.builtin import get_model

    return len(record_from_file(get_model("manipulator"), path))


@pytest.mark.parametrize("step", [5e-324, 1e-320, 2.5e-310])
def test_the_time_unit_check_fails_closed_when_it_cannot_compute(
        step: float, tmp_path: Path) -> None:
    path = _derivative_file(tmp_path / "tiny_steps.csv", step)
    outcome = run_guarded(_assemble, path)
    assert outcome.kind == "raised" and outcome.error_type is DataError, outcome.describe()
    assert re.search(r"tiny_steps.csv: the time column cannot be checked against the "
                     r"measured derivative 'xdot'.*check the time column and its unit",
                     outcome.message), outcome.message
    assert outcome.seconds < TIME_LIMIT and outcome.peak_bytes < MEMORY_LIMIT


def test_the_time_unit_check_still_passes_a_good_file(tmp_path: Path) -> None:
    assert _assemble(_derivative_file(tmp_path / "good.csv", 1e-3)) == 3000
