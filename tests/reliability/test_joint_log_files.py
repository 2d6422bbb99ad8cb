"""Hostile joint logs: text layouts, CSV files, ROS 2 bags and the JointLog API.

Each case is loaded in a forked child bounded to :data:`~._guard.TIME_LIMIT` seconds and
:data:`~._guard.MEMORY_LIMIT` bytes and must give a one-line
:class:`~hopfield_id.errors.DataError` or :class:`~hopfield_id.errors.SettingError` that
says what is wrong: none may load reinterpreted columns, drop an imaginary part, read
text as numbers or return non-finite accelerations.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hopfield_id.data.joint_logs import (
    JointLog,
    read_joint_bag,
    read_joint_csv,
    read_joint_text_log,
    write_joint_bag,
)
from hopfield_id.errors import DataError, SettingError

from ._guard import MEMORY_LIMIT, TIME_LIMIT, run_guarded, warm_text_columns

N = 40
T = np.arange(N) * 1e-3
Q = np.column_stack([np.sin(T), np.cos(T)])
GOOD_CSV = "t,q_a,dq_a,tau_a\n0,1,2,3\n0.001,1.5,2.5,3.5\n0.002,2,3,4\n"


def _lines(values: np.ndarray) -> str:
    return "".join(f"{float(x)!r}\n" for x in np.ravel(values))


def _text_folder(root: Path, time: str, positions: str) -> Path:
    folder = root / "log"
    folder.mkdir()
    for key, text in (("time", time), ("positions", positions), ("velocity", _lines(Q)),
                      ("torques", _lines(Q))):
        (folder / f"exciting_traj_{key}.txt").write_text(text)
    return folder


def _text(time: str, positions: str) -> Callable[[Path], Any]:
    return lambda root: read_joint_text_log(_text_folder(root, time, positions))


def _csv(text: str | bytes, name: str = "log.csv") -> Callable[[Path], Any]:
    def load(root: Path) -> Any:
        path = root / name
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        return read_joint_csv(path)
    return load


def _wide_csv(root: Path) -> Any:
    joints = 4000
    header = "t," + ",".join(f"q_{j},dq_{j},tau_{j}" for j in range(joints))
    row = ",".join(["1"] * (3 * joints + 1))
    return _csv(f"{header}\n{row}\n{row}\n")(root)


def _nul_tail_csv(root: Path) -> Any:
    path = root / "log.csv"
    with path.open("wb") as stream:
        stream.write(GOOD_CSV.encode())
        stream.truncate(1 << 30)  # a 1 GiB file, one line of NUL bytes after the rows
    return read_joint_csv(path)


LOG = JointLog(T, Q, Q, Q, ("a", "b"))


def _bag_to_symlink(root: Path) -> Any:
    (root / "link").symlink_to(root / "outside")
    return write_joint_bag(LOG, root / "link")


def _bag_folder_without_metadata(root: Path) -> Any:
    (root / "bag").mkdir()
    return read_joint_bag(root / "bag")


def _ros1_bag(root: Path) -> Any:
    # rosbags' ROS 1 reader allocated what the random "record header" declared
    path = root / "old.bag"
    path.write_bytes(b"#ROSBAG V2.0\n" + np.random.default_rng(5).bytes(4000))
    return read_joint_bag(path)


def _bag_joints_as_text(root: Path) -> Any:
    return read_joint_bag(write_joint_bag(LOG, root / "bag"), joints="ab")


def _api(fn: Callable[[], Any]) -> Callable[[Path], Any]:
    return lambda root: fn()


#: id -> (load given a fresh folder, error class, regex the message must match)
CASES: dict[str, tuple[Callable[[Path], Any], type, str]] = {
    "text: empty files": (_text("", ""), DataError, r"the file holds no numbers"),
    "text: two numbers per line": (
        _text(_lines(T), "".join(f"{a} {b}\n" for a, b in Q)), DataError,
        r"2 numbers per line; the layout is one number per line"),
    "text: a 1 GiB time file of one NUL line": (
        lambda root: _sparse_text(root), DataError, r"not one number per line|do not fit"),
    "text: joint names as one string": (
        lambda root: read_joint_text_log(_text_folder(root, _lines(T), _lines(Q)),
                                         joint_names="ab"),
        SettingError, r"joint_names must be a sequence of names"),
    "text: folder None": (_api(lambda: read_joint_text_log(None)), SettingError,
                          r"folder must be a path"),
    "csv: duplicate velocity column": (
        _csv("t,q_a,dq_a,tau_a,dq_a\n0,1,2,3,9\n1,2,3,4,9\n"), DataError,
        r"duplicate column name 'dq_a'"),
    "csv: duplicate time column": (
        _csv("t,q_a,dq_a,tau_a,t\n0,1,2,3,9\n1,2,3,4,9\n"), DataError,
        r"duplicate column name 't'"),
    "csv: one field more per row (pandas shifts the columns)": (
        _csv("t,q_a,dq_a,tau_a\n0,1,2,3,4\n1,2,3,4,5\n"), DataError,
        r"the header has 4 fields but line 2 has 5"),
    "csv: true/false values": (_csv("t,q_a,dq_a,tau_a\n0,True,2,3\n1,False,3,4\n"),
                               DataError, r"column 'q_a' holds true/false values"),
    "csv: gzip bytes under a .gz name": (_csv(b"\x1f\x8b\x08\x00garbage", "log.csv.gz"),
                                         DataError, r"not a CSV file"),
    "csv: header only": (_csv("t,q_a,dq_a,tau_a\n"), DataError, r"0 data row\(s\)"),
    "csv: 12001 columns": (_wide_csv, DataError, r"more than 10000 columns"),
    "csv: 1 GiB of NUL bytes after the rows": (_nul_tail_csv, DataError,
                                               r"do not fit in memory|not a CSV file"),
    "bag: write to a planted dangling symlink": (_bag_to_symlink, DataError,
                                                 r"exists; give a new folder"),
    "bag: write what is not a log": (_api(lambda: write_joint_bag("log", "/nonexistent/b")),
                                     SettingError, r"log must be a JointLog"),
    "bag: empty topic": (lambda root: write_joint_bag(LOG, root / "b", topic=""),
                         SettingError, r"topic must be a non-empty ROS topic name"),
    "bag: time beyond int32 seconds": (
        lambda root: write_joint_bag(JointLog([0.0, 1e12], Q[:2], Q[:2], Q[:2], ("a", "b")),
                                     root / "b"),
        DataError, r"do not fit a ROS time"),
    "bag: a folder without metadata.yaml": (_bag_folder_without_metadata, DataError,
                                            r"without metadata.yaml, not a ROS 2 bag"),
    "bag: a ROS 1 header and random bytes": (_ros1_bag, DataError,
                                             r"is a ROS 1 bag; convert it to a ROS 2 bag"),
    "bag: joints as one string": (_bag_joints_as_text, SettingError,
                                  r"joints must be a sequence of joint names"),
    "log: joint names as one string": (_api(lambda: JointLog(T, Q, Q, Q, "ab")), DataError,
                                       r"joint_names must be a sequence of names"),
    "log: time of shape (2, N/2)": (_api(lambda: JointLog(T.reshape(2, -1), Q, Q, Q,
                                                          ("a", "b"))),
                                    DataError, r"time must be one stamp per row"),
    "log: complex positions": (_api(lambda: JointLog(T, Q + 1j, Q, Q, ("a", "b"))),
                               DataError, r"q must be real numbers"),
    "log: boolean torques": (_api(lambda: JointLog(T, Q, Q, Q > 0, ("a", "b"))),
                             DataError, r"tau must be real numbers"),
    "log: time stamps as text": (_api(lambda: JointLog(["0", "1"], Q[:2], Q[:2], Q[:2],
                                                       ("a", "b"))),
                                 DataError, r"time must be real numbers"),
    "log: rows out of range": (_api(lambda: LOG.rows(np.array([0, 10**6]))), SettingError,
                               r"index: .*give a slice, integer indices in \[0, 40\)"),
    "accelerations: grid step as text": (_api(lambda: LOG.accelerations(grid_step="0.001")),
                                         SettingError, r"grid_step must be a positive"),
    "accelerations: grid step 5e-324": (_api(lambda: LOG.accelerations(grid_step=5e-324)),
                                        SettingError, r"grid points for 40 rows"),
    "accelerations: cut-off 1e-300 Hz": (_api(lambda: LOG.accelerations(cutoff=1e-300)),
                                         SettingError, r"is not representable"),
    "accelerations: order 8 at 2 Hz of 1 kHz (coefficients lost to rounding)": (
        _api(lambda: LOG.accelerations(cutoff=2.0, order=8)), SettingError,
        r"cutoff=2 Hz with order=8 is not representable"),
    "accelerations: steps of 1e-300 s overflow": (
        _api(lambda: JointLog(T * 1e-297, Q, Q, Q, ("a", "b")).accelerations(cutoff=1e298)),
        DataError, r"the accelerations overflow the float range"),
    "accelerations: a grid over a 9000 s gap beyond memory": (
        _api(lambda: _gap_log().accelerations()), DataError,
        r"the uniform grid of 9199999 points x 7 joints .* does not fit in memory"),
}


def _gap_log() -> JointLog:
    rows = 200_000
    t = np.arange(rows) * 1e-3
    t[rows // 2:] += 9000.0
    zero = np.zeros((rows, 7))
    return JointLog(t, zero, zero, zero, tuple("abcdefg"))


def _sparse_text(root: Path) -> Any:
    folder = _text_folder(root, "", _lines(Q))
    with (folder / "exciting_traj_time.txt").open("wb") as stream:
        stream.write(b"0\n1\n")
        stream.truncate(1 << 30)
    return read_joint_text_log(folder)


#: Cases whose point is to exceed the memory bound: the child stops at it.
AT_THE_MEMORY_BOUND = {"text: a 1 GiB time file of one NUL line",
                       "csv: 1 GiB of NUL bytes after the rows",
                       "accelerations: a grid over a 9000 s gap beyond memory"}


@pytest.fixture(scope="module", autouse=True)
def _warm_allocators() -> None:
    warm_text_columns()


@pytest.mark.parametrize("case", list(CASES))
def test_a_hostile_joint_log_is_refused_in_one_line(case: str, tmp_path: Path) -> None:
    load, error, pattern = CASES[case]
    outcome = run_guarded(load, tmp_path, timeout=2 * TIME_LIMIT)
    assert outcome.kind == "raised", outcome.describe()
    assert outcome.error_type is not None and issubclass(outcome.error_type, error), (
        outcome.describe())
    assert re.search(pattern, outcome.message), outcome.message
    assert "\n" not in outcome.message, outcome.message
    assert outcome.seconds <= TIME_LIMIT, outcome.describe()
    if case not in AT_THE_MEMORY_BOUND:
        assert outcome.peak_bytes <= MEMORY_LIMIT, outcome.describe()
    assert not (tmp_path / "outside").exists()


def test_a_good_csv_and_bag_give_the_numbers_written() -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        log = _csv(GOOD_CSV)(Path(folder))
        np.testing.assert_array_equal(log.tau, [[3.0], [3.5], [4.0]])
        back = read_joint_bag(write_joint_bag(LOG, Path(folder) / "bag"))
        np.testing.assert_array_equal(back.q, LOG.q)
        np.testing.assert_allclose(back.time, LOG.time, atol=1e-9)
