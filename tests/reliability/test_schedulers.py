"""Dask schedulers that misbehave end a sweep in one line, within bounds, with a
``summary.json`` of what completed and the hint to resume."""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from hopfield_id.cli import main
from hopfield_id.errors import SettingError
from hopfield_id.studies.sweep import execute as ex
from hopfield_id.studies.sweep import load_design, run_sweep

from ._guard import TIME_LIMIT

distributed = pytest.importorskip("distributed")

SWEEP = """name = "tiny"
[scenario]
builtin = "manipulator"
quick = true
t_end = 1.0
[estimators.hopfield]
grid.beta = [0.1]
[design]
seeds = 2
chunk_size = 1
"""


def _listener(behaviour: str) -> Iterator[int]:
    """A TCP listener on 127.0.0.1 that accepts and then stays silent, closes at once,
    or sends bytes that are no handshake and stays silent."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held: list[socket.socket] = []
    stop = threading.Event()

    def accept() -> None:
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            if behaviour == "close":
                conn.close()
                continue
            if behaviour == "garbage":
                conn.sendall(b"\x00\x01 not dask\n")
            held.append(conn)

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    try:
        yield server.getsockname()[1]
    finally:
        stop.set()
        thread.join()
        for c in held:
            c.close()
        server.close()


@pytest.fixture(params=["silent", "close", "garbage"])
def bad_scheduler(request: pytest.FixtureRequest) -> Iterator[tuple[str, int]]:
    for port in _listener(request.param):
        yield request.param, port


def _design_file(tmp_path: Path) -> Path:
    path = tmp_path / "SWEEP.toml"
    path.write_text(SWEEP)
    return path


def test_a_scheduler_that_accepts_but_never_answers_fails_in_one_line(
        bad_scheduler: tuple[str, int], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    behaviour, port = bad_scheduler
    t0 = time.perf_counter()
    rc = main(["sweep", str(_design_file(tmp_path)), "--scheduler",
               f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "out")])
    seconds = time.perf_counter() - t0
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    # Besides the progress lines, one line: the error.
    lines = [line for line in err.splitlines() if not line.startswith("sweep tiny: ")]
    assert "Traceback" not in err and len(lines) == 1, err
    err = lines[0]
    assert f"no Dask scheduler answered at tcp://127.0.0.1:{port}" in err
    assert "--resume" in err
    # The documented promise: an error within 10 s of the start.
    assert seconds <= TIME_LIMIT, seconds
    if behaviour == "silent":
        assert "sent nothing" in err
    if behaviour == "close":
        assert seconds < 3.0


def test_the_connection_wait_is_bounded_by_its_setting(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(ex, "CONNECT_TIMEOUT", 1.0)
    design = load_design(_design_file(tmp_path))
    for port in _listener("garbage"):
        t0 = time.perf_counter()
        with pytest.raises(SettingError, match="within 1 s"):
            run_sweep(design, tmp_path / "out", scheduler=f"tcp://127.0.0.1:{port}",
                      progress=False)
        assert time.perf_counter() - t0 < 4.0


def _cluster_without_workers() -> distributed.LocalCluster:
    """An in-process scheduler with no workers. Distributed waits 10 s for the thread of
    its event loop to start and raises a bare AssertionError when it has not (seen once
    in a full run of the suite on the shared 2-core machine, never alone): that is the
    test's set-up failing, not the sweep under test, so it is tried again."""
    for attempt in range(3):
        try:
            return distributed.LocalCluster(n_workers=0, processes=False, protocol="tcp://",
                                            dashboard_address=":0")
        except AssertionError:
            if attempt == 2:
                raise
    raise AssertionError("unreachable")


def test_a_cluster_without_workers_writes_a_summary_and_exits_1(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with _cluster_without_workers() as cluster:
        t0 = time.perf_counter()
        rc = main(["sweep", str(_design_file(tmp_path)), "--scheduler",
                   cluster.scheduler_address, "--worker-timeout", "1.5",
                   "--out", str(tmp_path / "out")])
        seconds = time.perf_counter() - t0
    captured = capsys.readouterr()
    assert rc == 1, captured.err
    assert "Traceback" not in captured.err and "KeyError" not in captured.err
    assert "no Dask worker for 1.5 s" in captured.err and "--resume" in captured.err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["completed"] == 0 and summary["missing"] == summary["runs"] == 2
    assert seconds < TIME_LIMIT


#: Bound on a sweep whose scheduler is lost mid-run (seconds).
LOST_SCHEDULER_LIMIT = 45.0


def test_a_scheduler_lost_mid_sweep_keeps_what_completed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    design = load_design(_design_file(tmp_path))
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                       protocol="tcp://", dashboard_address=":0")

    def lose_the_scheduler(done: int, rows: list) -> None:
        if done == 1:
            cluster.close()

    t0 = time.perf_counter()
    try:
        result = run_sweep(design, tmp_path / "out", scheduler=cluster.scheduler_address,
                           progress=False, on_chunk=lose_the_scheduler, worker_timeout=2.0)
    finally:
        cluster.close()
    seconds = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert result.computed >= 1 and len(result.missing) == result.runs - result.computed
    assert "Traceback" not in err
    assert ("scheduler was lost" in err or "no Dask worker" in err) and "--resume" in err
    # Ended, not hung (it waited forever before): the 6 s connection bound plus Dask's own
    # reconnection attempts and close; measured 10-22 s on the shared 2-core machine.
    assert seconds < LOST_SCHEDULER_LIMIT
