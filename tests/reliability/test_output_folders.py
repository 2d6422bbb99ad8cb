"""Output folders of every command (issue 11, items 16 and 19): an existing ``--out`` is
never written into without ``--overwrite``, a file or an unwritable folder is refused
before any work, and the default folder is replaced with a note on standard error."""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from hopfield_id.cli import main

# The cheapest run of each command that writes an output folder (a few seconds each).
TS = 1e-3


def _data(path: Path) -> Path:
    t = np.arange(3000) * TS
    x = np.sin(3 * t) + 0.5 * np.sin(7.3 * t + 1)
    xd = 3 * np.cos(3 * t) + 3.65 * np.cos(7.3 * t + 1)
    xdd = -9 * np.sin(3 * t) - 26.645 * np.sin(7.3 * t + 1)
    u = (xdd + 9.0 * np.sin(x) + 0.5 * xd) / 1.3
    pd.DataFrame({"t": t, "x": x, "xdot": xd, "u": u, "xddot": xdd}).to_csv(path, index=False)
    return path


def _commands(tmp_path: Path) -> dict[str, list[str]]:
    data = _data(tmp_path / "d.csv")
    return {
        "estimate": ["estimate", "manipulator", str(data), "--method", "rls",
                     "--forgetting-factor", "1"],
        "compare": ["compare", "manipulator", "--quick", "--estimators", "rls",
                    "--no-progress"],
    }


@pytest.mark.parametrize("command", ["estimate", "compare"])
def test_an_existing_out_needs_overwrite(command: str, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    argv = _commands(tmp_path)[command]
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    t0 = time.perf_counter()
    rc = main([*argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert "already holds results; pass --overwrite" in err and time.perf_counter() - t0 < 10
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]  # nothing written
    assert main([*argv, "--out", str(out), "--overwrite"]) == 0
    assert (out / "keep.txt").read_text() == "mine" and len(list(out.iterdir())) > 1


@pytest.mark.parametrize("where", ["a file", "under a file", "read-only"])
def test_an_unusable_out_is_refused_before_any_work(where: str, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    if where == "read-only" and os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    argv = _commands(tmp_path)["estimate"]
    f = tmp_path / "f.txt"
    f.write_text("x")
    if where == "a file":
        out, expected = f, "is a file, not a folder"
    elif where == "under a file":
        out, expected = f / "sub", "is a file, not a folder"
    else:
        out = tmp_path / "ro"
        out.mkdir()
        out.chmod(0o500)
        expected = "not writable"
    rc = main([*argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and expected in err, err
    assert f.read_text() == "x"


def test_the_default_folder_is_replaced_with_a_note(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    argv = _commands(tmp_path)["estimate"]
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 0
    assert "replacing" not in capsys.readouterr().err
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "replacing the results of an earlier run in results/estimate/" in err


# ------------------------------------------------------- no write outside the output folder

def _outside(tmp_path: Path) -> Path:
    f = tmp_path / "outside" / "precious.txt"
    f.parent.mkdir(exist_ok=True)
    f.write_text("precious")
    return f


def _one_line_refusal(err: str, path: Path, words: str = "symbolic link") -> None:
    lines = [ln for ln in err.splitlines() if "error" in ln]
    assert "Traceback" not in err and len(lines) == 1, err
    assert str(path) in lines[0] and words in lines[0], err


@pytest.mark.parametrize("name", ["estimates.csv", "summary.json", "estimates.png"])
def test_a_link_planted_in_the_default_folder_is_refused(
        name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    argv = _commands(tmp_path)["estimate"]
    outside = _outside(tmp_path)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results" / "estimate").mkdir(parents=True)
    link = Path("results") / "estimate" / name
    link.symlink_to(outside)
    t0 = time.perf_counter()
    assert main(argv) == 2
    _one_line_refusal(capsys.readouterr().err, link)
    assert outside.read_text() == "precious" and link.is_symlink()
    assert time.perf_counter() - t0 < 20


@pytest.mark.parametrize("command", ["estimate", "compare"])
def test_a_link_in_an_out_folder_is_refused_even_with_overwrite(
        command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = _commands(tmp_path)[command]
    outside = _outside(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").symlink_to(outside)
    assert main([*argv, "--out", str(out), "--overwrite"]) == 2
    _one_line_refusal(capsys.readouterr().err, out / "summary.json")
    assert outside.read_text() == "precious"
    # Nothing half written is left behind under a temporary name.
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


def test_a_linked_default_folder_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    argv = _commands(tmp_path)["estimate"]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(tmp_path)
    Path("results").mkdir()
    Path("results/estimate").symlink_to(elsewhere)
    assert main(argv) == 2
    _one_line_refusal(capsys.readouterr().err, Path("results/estimate"))
    assert list(elsewhere.iterdir()) == []


def _special(kind: str, path: Path) -> Any:
    if kind == "fifo":
        os.mkfifo(path)
        return None
    if kind == "socket":
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(path))
        return s
    if kind == "folder":
        path.mkdir()
        return None
    path.symlink_to("/dev/null")  # a device, through a link
    return None


@pytest.mark.parametrize("kind", ["fifo", "socket", "folder", "device link"])
def test_a_special_file_as_destination_is_refused(
        kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = _commands(tmp_path)["estimate"]
    out = tmp_path / "out"
    out.mkdir()
    dest = out / "estimates.csv"
    held = _special(kind, dest)
    try:
        t0 = time.perf_counter()
        assert main([*argv, "--out", str(out), "--overwrite"]) == 2  # a FIFO would block
        words = {"fifo": "a FIFO", "socket": "a socket", "folder": "a folder",
                 "device link": "a symbolic link"}[kind]
        _one_line_refusal(capsys.readouterr().err, dest, words)
        assert time.perf_counter() - t0 < 20
    finally:
        if held is not None:
            held.close()


def test_a_linked_sweep_parts_folder_is_not_followed(tmp_path: Path) -> None:
    from hopfield_id.errors import OutputPathError
    from hopfield_id.studies.sweep import design_from_dict, run_sweep

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "sw"
    out.mkdir()
    (out / "parts").symlink_to(elsewhere)
    design = design_from_dict({"name": "s", "scenario": {"builtin": "manipulator",
                                                         "quick": True, "t_end": 0.5},
                               "estimators": {"rls": {"grid": {"forgetting_factor": [1.0]}}},
                               "design": {"seeds": 1}})
    with pytest.raises(OutputPathError, match=r"parts.*symbolic link"):
        run_sweep(design, out, progress=False)
    assert list(elsewhere.iterdir()) == []


# ------------------------------------------------------- the writer itself

def test_the_writer_replaces_atomically_with_the_usual_mode(tmp_path: Path) -> None:
    from hopfield_id._safe_write import open_output, write_text

    dest = tmp_path / "a.txt"
    write_text(dest, "one")
    umask = os.umask(0o022)
    os.umask(umask)
    assert dest.read_text() == "one"
    assert dest.stat().st_mode & 0o777 == 0o644 & ~umask
    with pytest.raises(RuntimeError), open_output(dest) as f:
        f.write("half")
        raise RuntimeError("killed mid-write")
    assert dest.read_text() == "one" and sorted(p.name for p in tmp_path.iterdir()) == [
        "a.txt"]


def test_the_writer_never_follows_a_folder_link_below_its_root(tmp_path: Path) -> None:
    from hopfield_id._safe_write import make_output_dirs, write_text
    from hopfield_id.errors import OutputPathError

    root = tmp_path / "root"
    (root / "sub").mkdir(parents=True)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (root / "sub" / "deep").symlink_to(elsewhere)
    with pytest.raises(OutputPathError, match=r"deep.*symbolic link"):
        write_text(root / "sub" / "deep" / "f.txt", "x", root=root)
    with pytest.raises(OutputPathError, match=r"deep.*symbolic link"):
        make_output_dirs(root / "sub" / "deep" / "more", root=root)
    assert list(elsewhere.iterdir()) == []
    # The root itself is the caller's choice and may be a link.
    linked_root = tmp_path / "linked"
    linked_root.symlink_to(root)
    write_text(linked_root / "sub" / "ok.txt", "y", root=linked_root)
    assert (root / "sub" / "ok.txt").read_text() == "y"


def test_a_checkpoint_never_writes_through_a_planted_link(tmp_path: Path) -> None:
    from hopfield_id.errors import DataError
    from hopfield_id.estimators import Hopfield
    from hopfield_id.model import get_model
    from hopfield_id.simulation.online import OnlineEstimator

    outside = _outside(tmp_path)
    model = get_model("manipulator")
    est = Hopfield(beta=2.0, lower=model.box.lower, upper=model.box.upper,
                   theta0=model.theta_nominal)
    online = OnlineEstimator(model, est)
    ck = tmp_path / "ck.npz"
    # Every name a checkpoint writer could predict: the old pid-suffixed one and ours.
    for pid in (os.getpid(), os.getpid() + 1):
        (tmp_path / f"ck.npz.tmp-{pid}").symlink_to(outside)
        (tmp_path / f".ck.npz.{pid}-{'0' * 16}.tmp").symlink_to(outside)
    online.save(ck)
    assert outside.read_text() == "precious" and not ck.is_symlink()
    assert OnlineEstimator.load(ck, model, est).samples == 0
    ck.unlink()
    ck.symlink_to(outside)
    with pytest.raises(DataError, match=r"ck\.npz.*symbolic link"):
        online.save(ck)
    assert outside.read_text() == "precious"


def test_a_linked_claims_map_folder_is_refused(tmp_path: Path) -> None:
    from hopfield_id.errors import OutputPathError
    from hopfield_id.paper.claims_map import run_map_sweep

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep.txt").write_text("mine")
    out = tmp_path / "experiment" / "claims_map_sweep"
    out.parent.mkdir()
    out.symlink_to(elsewhere)
    doc = {"name": "m", "scenario": {"builtin": "manipulator", "quick": True, "t_end": 0.5},
           "estimators": {"rls": {"grid": {"forgetting_factor": [1.0]}}},
           "design": {"seeds": 1}}
    with pytest.raises(OutputPathError, match=r"claims_map_sweep.*symbolic link"):
        run_map_sweep(doc, out)
    assert sorted(p.name for p in elsewhere.iterdir()) == ["keep.txt"]


def test_a_linked_default_sweep_folder_is_refused(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    design = tmp_path / "s.toml"
    design.write_text('name = "s"\n[scenario]\nbuiltin = "manipulator"\nquick = true\n'
                      't_end = 0.5\n[estimators.rls]\ngrid.forgetting_factor = [1.0]\n'
                      '[design]\nseeds = 1\n')
    monkeypatch.chdir(tmp_path)
    Path("results").mkdir()
    Path("results/sweep").symlink_to(elsewhere)
    assert main(["sweep", str(design)]) == 2
    _one_line_refusal(capsys.readouterr().err, Path("results/sweep"))
    assert list(elsewhere.iterdir()) == []
