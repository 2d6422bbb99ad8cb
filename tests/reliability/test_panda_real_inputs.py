"""Hostile record folders for ``hopfield-id example panda-real``.

A folder of the wrong files, a damaged bounds table or a record too short to identify
from is one line on standard error naming the file and the fix, exit code 2, within
:data:`~._guard.TIME_LIMIT` seconds (the check comes before any estimator is compiled).
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from hopfield_id.cli import main

from ._guard import TIME_LIMIT

DATA = Path(__file__).resolve().parents[2] / "data" / "panda_gaz2019"
RECORD = ("exciting_traj_time.txt", "exciting_traj_positions.txt",
          "exciting_traj_velocity.txt", "exciting_traj_torques.txt")
BOUNDS = "bounds_gM_friction.csv"

pytestmark = pytest.mark.skipif(not (DATA / RECORD[0]).is_file(),
                                reason="the record of Gaz et al. 2019 is not in this checkout")


def _bounds(text: str | bytes) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        path = folder / BOUNDS
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return edit


def _first_rows(rows: int) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        for name in RECORD:
            lines = (DATA / name).read_text().splitlines()
            keep = rows if name == RECORD[0] else 7 * rows
            (folder / name).write_text("\n".join(lines[:keep]) + "\n")
    return edit


def _six_joints(folder: Path) -> None:
    for name in RECORD[1:]:
        lines = (DATA / name).read_text().splitlines()
        (folder / name).write_text("\n".join(v for k, v in enumerate(lines) if k % 7 != 6)
                                   + "\n")


def _bounds_row(old: str, new: str) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        text = (DATA / BOUNDS).read_text()
        assert old in text
        (folder / BOUNDS).write_text(text.replace(old, new, 1))
    return edit


#: id -> (edit of a copy of the record's folder, text the message must hold)
CASES: dict[str, tuple[Callable[[Path], None], str]] = {
    "bounds file of random bytes": (_bounds(bytes(range(256)) * 2),
                                    "is not a bounds table"),
    "empty bounds file": (_bounds(""), "is not a bounds table"),
    "bounds file of one column": (_bounds("name\nfc1\nfc2\n"), "has 1 column(s)"),
    "a bounds row with an extra field": (_bounds_row("fc1,", "fc1,abc,"),
                                         "is not a bounds table"),
    "bounds that are not numbers": (_bounds_row("fc1,0,", "fc1,zero,"),
                                    "line 72: bounds 'zero', '100' are not numbers"),
    "lower bound above the upper": (_bounds_row("fc1,0,100", "fc1,100,0"),
                                    "do not enclose an interval; give lower < upper"),
    "NaN bound": (_bounds_row("fc1,0,100", "fc1,nan,100"), "do not enclose an interval"),
    "a record of 30 rows": (_first_rows(30), "the record has 30 rows; example panda-real "
                                             "needs at least 2000"),
    "a record of 6 joints": (_six_joints, "the record has 6 joints per row; the Panda has 7"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_damaged_record_folder_is_one_line(case: str, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    edit, expected = CASES[case]
    folder = tmp_path / "record"
    folder.mkdir()
    for name in (*RECORD, BOUNDS):
        shutil.copy(DATA / name, folder / name)
    edit(folder)
    start = time.perf_counter()
    rc = main(["example", "panda-real", "--data", str(folder), "--out", str(tmp_path / "out")])
    seconds = time.perf_counter() - start
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("hopfield-id example: error: ") and err.count("\n") == 1, err
    assert expected in err, err
    assert seconds <= TIME_LIMIT, f"{seconds:.1f} s"
