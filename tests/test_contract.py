"""The README is the contract: CI must run exactly its test command."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from hopfield_id.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```bash\n(.+?)\n```", text)


def test_ci_runs_the_readme_test_command() -> None:
    commands = _readme_commands()
    assert len(commands) >= 2
    install_and_run, test_command = commands[0], commands[1]
    assert "hopfield-id reproduce" in install_and_run
    assert "pytest" in test_command
    ci = (ROOT / ".ci" / "run").read_text()
    assert test_command in ci.splitlines()


def test_help_of_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    sub = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    for name in sub:
        with pytest.raises(SystemExit) as exc:
            main([name, "--help"])
        assert exc.value.code == 0
        assert "usage" in capsys.readouterr().out


def test_no_command_prints_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "reproduce" in capsys.readouterr().out


def test_readme_python_quick_start_runs() -> None:
    text = (ROOT / "README.md").read_text()
    code = "\n".join(re.findall(r"```python\n(.+?)\n```", text, re.S))
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    theta = namespace["result"].estimates["hopfield"].theta[-1]
    # The quick start promises the estimate ends close to (5.0, 0.8, 0.9).
    assert abs(theta[0] - 5.0) < 1e-2 and abs(theta[1] - 0.8) < 1e-2
    assert abs(theta[2] - 0.9) < 1e-2
    # ... and the recommended estimator, with nothing tuned, on the truth to 1e-5: at the
    # change the old information keeps the weight of 1 sample, which pulls the estimate
    # by about 1/N of the jump after N new samples.
    rec = namespace["result"].estimates["recommended"].theta[-1]
    np.testing.assert_allclose(rec, (5.0, 0.8, 0.9), rtol=1e-5)
