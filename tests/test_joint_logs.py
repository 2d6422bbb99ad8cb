"""Joint logs: the text, CSV and ROS 2 bag readers, stale rows, and accelerations on the
record's own (irregular) time stamps."""

from __future__ import annotations

from pathlib import Path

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

PANDA_DATA = Path(__file__).resolve().parents[1] / "data" / "panda_gaz2019"


def _jittered_log(n_rows: int = 3000, seed: int = 0) -> tuple[JointLog, np.ndarray]:
    """Two joints q = sin(2π f t) on jittered stamps (±0.3 ms around 1 ms), and the exact
    accelerations."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(np.r_[0.0, 1e-3 + rng.uniform(-3e-4, 3e-4, n_rows - 1)])
    w = 2 * np.pi * np.array([0.5, 1.3])
    q = np.sin(w * t[:, None])
    dq = w * np.cos(w * t[:, None])
    ddq = -(w**2) * np.sin(w * t[:, None])
    tau = 2.0 * q + 0.1 * dq
    return JointLog(t, q, dq, tau, ("a", "b"), "test"), ddq


def test_accelerations_on_jittered_stamps_match_the_exact_ones() -> None:
    log, ddq = _jittered_log()
    a = log.accelerations(cutoff=10.0)
    inner = slice(300, -300)  # the filter's edge transients (module docs)
    assert np.max(np.abs(a[inner] - ddq[inner])) / np.max(np.abs(ddq)) < 2e-3
    # With velocity noise of 0.1 % of its range, the low-pass is what makes q̈ usable:
    # differencing the noisy velocity on its stamps amplifies the noise by 1/h.
    noisy = log.dq + 1e-3 * np.random.default_rng(1).normal(size=log.dq.shape)
    noisy_log = JointLog(log.time, log.q, noisy, log.tau, log.joint_names)
    err = np.max(np.abs(noisy_log.accelerations()[inner] - ddq[inner])) / np.max(np.abs(ddq))
    naive = np.gradient(noisy, log.time, axis=0)
    assert err < 5e-3
    assert np.max(np.abs(naive[inner] - ddq[inner])) / np.max(np.abs(ddq)) > 10 * err


def test_stale_rows_are_the_exact_repeats() -> None:
    log, _ = _jittered_log(50)
    q, dq, tau = log.q.copy(), log.dq.copy(), log.tau.copy()
    for k in (5, 6, 20):
        q[k], dq[k], tau[k] = q[k - 1], dq[k - 1], tau[k - 1]
    tau[30] = tau[29]  # torque repeated alone: not stale
    stale = JointLog(log.time, q, dq, tau, log.joint_names).stale_rows()
    assert np.flatnonzero(stale).tolist() == [5, 6, 20]
    assert JointLog(log.time, q, dq, tau, log.joint_names).without_stale_rows().n_samples == 47


def test_csv_and_bag_round_trips_are_exact(tmp_path: Path) -> None:
    log, _ = _jittered_log(200)
    log.to_pandas().to_csv(tmp_path / "log.csv", index=False)
    back = read_joint_csv(tmp_path / "log.csv")
    assert back.joint_names == log.joint_names
    for name in ("time", "q", "dq", "tau"):
        np.testing.assert_array_equal(getattr(back, name), getattr(log, name))
    write_joint_bag(log, tmp_path / "bag")
    bag = read_joint_bag(tmp_path / "bag")
    assert bag.joint_names == log.joint_names
    np.testing.assert_allclose(bag.time, log.time, rtol=0, atol=1e-9)  # ns stamps
    for name in ("q", "dq", "tau"):
        np.testing.assert_array_equal(getattr(bag, name), getattr(log, name))


def test_bag_joints_are_matched_by_name(tmp_path: Path) -> None:
    log, _ = _jittered_log(20)
    write_joint_bag(log, tmp_path / "bag")
    swapped = read_joint_bag(tmp_path / "bag", joints=["b", "a"])
    np.testing.assert_array_equal(swapped.q, log.q[:, ::-1])
    with pytest.raises(DataError, match="no joint 'c'"):
        read_joint_bag(tmp_path / "bag", joints=["c"])
    with pytest.raises(DataError, match="no sensor_msgs/msg/JointState topic"):
        read_joint_bag(tmp_path / "bag", topic="/other")


def test_text_layout_is_sample_major(tmp_path: Path) -> None:
    log, _ = _jittered_log(30)
    for key, x in (("time", log.time), ("positions", log.q), ("velocity", log.dq),
                   ("torques", log.tau)):
        np.savetxt(tmp_path / f"exciting_traj_{key}.txt", x.reshape(-1))
    back = read_joint_text_log(tmp_path)
    np.testing.assert_array_equal(back.q, log.q)
    assert back.joint_names == ("joint1", "joint2")
    np.savetxt(tmp_path / "exciting_traj_torques.txt", log.tau.reshape(-1)[:-1])
    with pytest.raises(DataError, match="common multiple"):
        read_joint_text_log(tmp_path)


def test_bad_logs_are_refused_with_the_reason() -> None:
    log, _ = _jittered_log(10)
    t = log.time.copy()
    t[4] = t[2]
    with pytest.raises(DataError, match="backwards at row 4"):
        JointLog(t, log.q, log.dq, log.tau, log.joint_names)
    q = log.q.copy()
    q[3, 1] = np.nan
    with pytest.raises(DataError, match="q is not finite at row 3"):
        JointLog(log.time, q, log.dq, log.tau, log.joint_names)
    with pytest.raises(SettingError, match="fraction"):
        log.split(1.5)
    with pytest.raises(SettingError, match="grid_step"):
        log.accelerations(grid_step=-1.0)


@pytest.mark.skipif(not PANDA_DATA.is_dir(), reason="the repository's Panda record")
def test_the_measured_panda_record_reads_with_its_documented_facts() -> None:
    log = read_joint_text_log(PANDA_DATA)
    assert (log.n_samples, log.n_joints) == (20544, 7)
    assert int(log.stale_rows().sum()) == 1131  # SOURCE.md
    steps = log.sample_steps()
    assert steps["median"] == pytest.approx(1e-3, abs=1e-9)
    assert steps["max"] == pytest.approx(8.81e-3, abs=1e-6)
    first, second = log.split(0.7)
    assert (first.n_samples, second.n_samples) == (14380, 6164)
