"""Every documentation page can be followed literally: its commands run, in order, in a
fresh folder.

For each page of ``docs/`` the ```` ```bash ```` and ```` ```python ```` blocks run in the
order they appear, in a new temporary folder that holds what a clone of the repository
gives a reader (``examples/`` and the bundled data under ``src/hopfield_id/data``).
``bash`` blocks run under ``bash -e`` with ``hopfield-id`` and ``python`` being the package
under test; the ``python`` blocks of a page share one namespace, as they do for a reader
typing them into one session. A block that is not run is preceded by
``<!-- not run: REASON -->`` on the page; every other block must succeed.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import hopfield_id

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: Pages with runnable blocks and whether running them takes more than about a minute
#: ("slow": kept out of the default run).
PAGES = {
    "getting-started.md": "default",
    "model-files.md": "slow",
    "choosing-an-estimator.md": "default",
    "architecture.md": "default",
    "emps.md": "default",
    "tutorial.md": "slow",
    "robots.md": "slow",
    "adaptive.md": "slow",
}
FENCE = re.compile(r"^```(?P<lang>bash|python)\s*\n(?P<code>.*?)^```\s*$", re.M | re.S)
NOT_RUN = re.compile(r"<!--\s*not run:\s*(?P<reason>.+?)\s*-->\s*$")
#: Seconds one page may take (the slow pages simulate a robot or a closed loop).
PAGE_TIMEOUT = 900


def blocks(page: Path) -> list[tuple[str, str, str | None]]:
    """(language, code, reason not to run or None) of each fenced block, in page order."""
    text = page.read_text(encoding="utf-8")
    found = []
    for m in FENCE.finditer(text):
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        skip = NOT_RUN.search(before)
        found.append((m["lang"], m["code"], skip["reason"] if skip else None))
    return found


def _pages_with_commands() -> list[str]:
    pages = []
    for page in sorted(DOCS.rglob("*.md")):
        if "generated" in page.relative_to(DOCS).parts:
            continue
        if any(reason is None for _, _, reason in blocks(page)):
            pages.append(page.relative_to(DOCS).as_posix())
    return pages


def test_every_page_with_commands_is_run() -> None:
    with_commands = set(_pages_with_commands())
    assert with_commands == set(PAGES), (sorted(with_commands - set(PAGES)),
                                         sorted(set(PAGES) - with_commands))


def test_skipped_blocks_say_why() -> None:
    for name in PAGES:
        for _lang, _code, reason in blocks(DOCS / name):
            assert reason is None or len(reason) > 15, (name, reason)


def _fresh_folder(tmp_path: Path) -> tuple[Path, dict[str, str]]:
    """A folder as a clone gives it, and an environment whose commands are the tested ones."""
    work = tmp_path / "reader"
    shutil.copytree(ROOT / "examples", work / "examples",
                    ignore=shutil.ignore_patterns("__pycache__"))
    data = Path(hopfield_id.__file__).resolve().parent / "data"
    shutil.copytree(data, work / "src" / "hopfield_id" / "data",
                    ignore=shutil.ignore_patterns("__pycache__", "*.py"))
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    # a wrapper, not a symbolic link: a virtual environment's interpreter finds its
    # packages from the path it is started by
    python = bin_dir / "python"
    python.write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n', encoding="utf-8")
    python.chmod(0o755)
    cli = bin_dir / "hopfield-id"
    cli.write_text(f"#!{sys.executable}\nimport sys\nfrom hopfield_id.cli import main\n"
                   "sys.exit(main())\n", encoding="utf-8")
    cli.chmod(0o755)
    package_root = Path(hopfield_id.__file__).resolve().parents[1]
    env = {**os.environ, "MPLBACKEND": "Agg",
           "PATH": os.pathsep.join([str(bin_dir), os.environ.get("PATH", "")]),
           "PYTHONPATH": os.pathsep.join(
               [str(package_root), *filter(None, [os.environ.get("PYTHONPATH")])])}
    return work, env


def _run_in_order(name: str, tmp_path: Path) -> None:
    """Run the page's blocks in order; python blocks share one interpreter session."""
    work, env = _fresh_folder(tmp_path)
    steps = [(n, lang, code) for n, (lang, code, reason)
             in enumerate(blocks(DOCS / name), start=1) if reason is None]
    assert steps, f"{name} has no block to run"
    # One interpreter reads the python blocks from a pipe, one per line of a JSON protocol,
    # so a later block sees what an earlier one defined, as in a reader's session.
    driver = (
        "import json, sys, traceback\n"
        "ns = {'__name__': '__main__'}\n"
        "for line in sys.stdin:\n"
        "    code = json.loads(line)\n"
        "    try:\n"
        "        exec(compile(code, '<docs block>', 'exec'), ns)\n"
        "    except BaseException:\n"
        "        traceback.print_exc()\n"
        "        print('\\x00FAILED', flush=True)\n"
        "        sys.exit(1)\n"
        "    print('\\x00DONE', flush=True)\n")
    session: subprocess.Popen[str] | None = None
    try:
        for number, lang, code in steps:
            if lang == "bash":
                proc = subprocess.run(["bash", "-e", "-c", code], cwd=work, env=env,
                                      capture_output=True, text=True, timeout=PAGE_TIMEOUT)
                assert proc.returncode == 0, (
                    f"{name}, block {number} (bash) failed:\n{code}\n{proc.stdout[-3000:]}\n"
                    f"{proc.stderr[-3000:]}")
                continue
            if session is None:
                session = subprocess.Popen(
                    [sys.executable, "-u", "-c", driver], cwd=work, env=env, text=True,
                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
            assert session.stdin is not None and session.stdout is not None
            session.stdin.write(json.dumps(code) + "\n")
            session.stdin.flush()
            output = []
            for line in session.stdout:
                if line.startswith("\x00DONE"):
                    break
                if line.startswith("\x00FAILED"):
                    pytest.fail(f"{name}, block {number} (python) failed:\n{code}\n"
                                + "".join(output)[-4000:])
                output.append(line)
            else:
                pytest.fail(f"{name}, block {number} (python): the session ended:\n"
                            + "".join(output)[-4000:])
    finally:
        if session is not None:
            session.kill()
            session.wait()


@pytest.mark.parametrize("name", [
    pytest.param(name, marks=[pytest.mark.slow, pytest.mark.timeout(2 * PAGE_TIMEOUT)]
                 if kind == "slow" else [])
    for name, kind in PAGES.items()])
def test_page_can_be_followed_literally(name: str, tmp_path: Path) -> None:
    _run_in_order(name, tmp_path)
