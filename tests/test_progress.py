"""Progress of long commands (issue 16, part 7): a bar with an ETA on a terminal, a plain
line every few seconds in a log, never silent for longer than the interval."""

from __future__ import annotations

import io
import re
import time

import pytest

from hopfield_id.progress import Progress, advance, current, expect, note, tracking


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


LINE = re.compile(r"^demo: (\d+)/(\d+) steps \(\d+%\), elapsed [\d.]+ s, "
                  r"(ETA [\d.?]+ s|done)( \[.*\])?$")


def test_log_lines_every_interval_with_an_eta() -> None:
    log = io.StringIO()
    with Progress(6, "demo", stream=log, interval=0.05, heartbeat=False) as p:
        for k in range(6):
            time.sleep(0.03)
            p.update(1, note=f"step {k}")
    lines = log.getvalue().splitlines()
    assert all(LINE.match(x) for x in lines), lines
    # the first unit at once, then at most one line per interval, and the last one
    assert lines[0].startswith("demo: 1/6") and "ETA" in lines[0]
    assert lines[-1].startswith("demo: 6/6") and "done [step 5]" in lines[-1]
    assert 2 <= len(lines) < 6
    eta = float(re.search(r"ETA ([\d.]+) s", lines[0]).group(1))
    assert eta == pytest.approx(5 * 0.03, rel=0.8)  # 5 steps left at ~0.03 s each


def test_heartbeat_keeps_a_long_step_from_being_silent() -> None:
    log = io.StringIO()
    with Progress(2, "demo", stream=log, interval=0.05) as p:
        p.update(1, note="short")
        time.sleep(0.32)  # one long step: no update for six intervals
        p.update(1)
    lines = log.getvalue().splitlines()
    assert sum(x.startswith("demo: 1/2") for x in lines) >= 4, lines
    assert lines[-1].startswith("demo: 2/2") and "done" in lines[-1]
    assert len([x for x in lines if x.startswith("demo: 2/2")]) == 1


def test_a_terminal_gets_a_bar() -> None:
    tty = _Terminal()
    with Progress(3, "demo", stream=tty, heartbeat=False) as p:
        p.update(2, note="half")
        p.update(1)
    text = tty.getvalue()
    assert "demo" in text and "3/3" in text and "\r" in text  # a tqdm bar, redrawn
    assert "half" in text


def test_the_hook_reports_to_the_current_tracker_or_nowhere() -> None:
    advance(1, "nobody listens")  # no tracker: nothing happens, nothing fails
    expect(3)
    note("still nobody")
    assert current() is None
    log = io.StringIO()
    with Progress(1, "demo", stream=log, heartbeat=False) as outer:
        assert current() is outer
        # library code asked for no tracker of its own joins the current one
        with tracking(None, 2, "inner") as inner:
            assert inner is outer and outer.total == 3
            advance(2, "inner work")
        assert current() is outer
        advance(1)
    assert current() is None
    assert log.getvalue().splitlines()[-1].startswith("demo: 3/3")
    # a disabled tracker counts and writes nothing
    with tracking(False, 2, "quiet") as quiet:
        quiet.update(2)
        assert quiet.done == 2 and not quiet.enabled


def test_compare_reports_progress_in_a_log(capsys: pytest.CaptureFixture[str],
                                           tmp_path) -> None:
    from hopfield_id.cli import main
    from hopfield_id.estimators.registry import ESTIMATORS

    assert main(["compare", "manipulator", "--quick", "--estimators", "rls,kf", "--tune",
                 "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.startswith("compare manipulator:")]
    # one unit per tuning replay (the grids), 1 + 3 evaluation and timing replays per
    # estimator, 1 for the diagnostics
    total = len(ESTIMATORS["rls"].grid) + len(ESTIMATORS["kf"].grid) + 2 * 4 + 1
    assert lines and lines[-1].startswith(f"compare manipulator: {total}/{total} replays")
    assert "ETA" in lines[0] and "tuning" in lines[0]


def test_example_reports_progress_in_a_log(capsys: pytest.CaptureFixture[str],
                                           tmp_path) -> None:
    from hopfield_id.cli import main

    assert main(["example", "emps", "--quick", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.startswith("example emps:")]
    assert lines and lines[-1].startswith("example emps: 6/6 steps (100%)")
    assert "EMPS identifiability and uncertainty" in err
    assert main(["example", "emps", "--quick", "--no-progress", "--out", str(tmp_path),
                 "--overwrite"]) == 0
    assert "example emps:" not in capsys.readouterr().err


def test_reproduce_reports_its_stages_in_a_log(capsys: pytest.CaptureFixture[str],
                                               tmp_path) -> None:
    from hopfield_id.cli import main

    assert main(["reproduce", "manipulator", "--quick", "--out", str(tmp_path / "o")]) == 0
    lines = [x for x in capsys.readouterr().err.splitlines()
             if x.startswith("reproduce manipulator:")]
    assert lines and lines[-1].startswith("reproduce manipulator: 4/4 steps (100%)")
    assert main(["reproduce", "manipulator", "--quick", "--no-progress", "--out",
                 str(tmp_path / "o"), "--overwrite"]) == 0
    assert "reproduce manipulator:" not in capsys.readouterr().err


def test_the_heartbeat_writes_within_an_interval_of_silence() -> None:
    log = io.StringIO()
    with Progress(2, "slow", stream=log, interval=0.5):
        time.sleep(1.8)  # one long step: the heartbeat must speak meanwhile
    assert log.getvalue().count("slow: 0/2 steps") >= 2
