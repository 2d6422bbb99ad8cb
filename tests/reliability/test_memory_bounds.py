"""Inputs that would exhaust memory end in one-line refusals, before or instead of the
allocation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hopfield_id.data.recordings import MAX_FILE_BYTES, load_recording
from hopfield_id.errors import DataError

from ._guard import run_guarded


def _load(path: Path) -> int:
    return len(load_recording(path).time)


@pytest.fixture(scope="module", autouse=True)
def _readers_imported(tmp_path_factory: pytest.TempPathFactory) -> None:
    # The guarded children fork from here: pandas' modules must be loaded already, or
    # a child's small memory limit would fail their import instead of the read.
    path = tmp_path_factory.mktemp("warm") / "small.csv"
    path.write_text("t,x\n0,1\n0.01,2\n")
    _load(path)


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".mat"])
def test_a_data_file_beyond_the_size_limit_is_refused_unread(suffix: str,
                                                             tmp_path: Path) -> None:
    path = tmp_path / f"huge{suffix}"
    with open(path, "wb") as f:  # sparse: no disk is written
        f.write(b"t,x\n0,1\n")
        f.truncate(MAX_FILE_BYTES + 1)
    outcome = run_guarded(_load, path, memory=64 << 20)
    assert outcome.kind == "raised" and outcome.error_type is DataError, outcome.describe()
    assert "more than the 1 GiB supported" in outcome.message
    assert outcome.seconds < 1.0


def test_a_file_whose_numbers_do_not_fit_in_memory_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "big.csv"
    rows = np.column_stack([np.arange(400_000) * 0.01, np.ones(400_000)])
    np.savetxt(path, rows, delimiter=",", header="t,x", comments="", fmt="%.6f")
    # Below what pandas needs for the frame of this 8 MB file: it runs out of memory.
    outcome = run_guarded(_load, path, memory=4 << 20)
    if outcome.kind == "returned":
        pytest.skip("the file fitted in memory here")
    assert outcome.kind == "raised" and outcome.error_type is DataError, outcome.describe()
    assert "do not fit in memory" in outcome.message
