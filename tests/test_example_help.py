"""``hopfield-id example EXAMPLE --help`` describes that example only."""

from __future__ import annotations

import pytest

from hopfield_id.cli import main


def _help(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    with pytest.raises(SystemExit) as stop:
        main(["example", *args, "--help"])
    assert stop.value.code == 0
    return capsys.readouterr().out


def test_each_example_has_its_own_help(capsys: pytest.CaptureFixture[str]) -> None:
    emps = _help(capsys, "emps")
    panda = _help(capsys, "panda")
    assert "EMPS benchmark" in emps and "DATA_EMPS.mat" in emps
    assert "Franka" not in emps and "--closed-loop" not in emps
    assert "Franka Panda" in panda and "--closed-loop" in panda and "1 % torque" in panda
    assert "DATA_EMPS" not in panda
    overview = _help(capsys)
    assert "emps" in overview and "panda" in overview
    assert "DATA_EMPS.mat" not in overview and "payload_mass.png" not in overview


def test_closed_loop_on_emps_is_refused_in_one_line(capsys: pytest.CaptureFixture[str],
                                                     tmp_path) -> None:
    assert main(["example", "emps", "--closed-loop", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "--closed-loop is an option of 'example panda'" in err
    assert "Traceback" not in err
