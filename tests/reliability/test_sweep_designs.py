"""Hostile sweep designs, output folders and schedulers (issue 11, items 8, 11, 12, 16).

Each design is parsed in a forked child bounded to :data:`~._guard.TIME_LIMIT` seconds and
:data:`~._guard.MEMORY_LIMIT` bytes and must be refused with a :class:`SettingError` that
names the file, the key and the fix, before any run is computed. The command line must
print the same message in one line (exit 2, no traceback). A resumed sweep must be the
design that wrote its folder; an unreadable part file is recomputed, never trusted.
"""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from hopfield_id.cli import main
from hopfield_id.errors import DataError, SettingError
from hopfield_id.studies.sweep import (
    check_scheduler,
    design_from_dict,
    expand,
    load_design,
    run_sweep,
)
from hopfield_id.studies.sweep import execute as ex
from hopfield_id.studies.sweep.execute import completed_ids

from ._guard import MEMORY_LIMIT, TIME_LIMIT, run_guarded

SMALL = """name = "small"
[scenario]
builtin = "manipulator"
quick = true
t_end = 1.0
[estimators.hopfield]
grid.beta = [0.1, 1.0]
[design]
seeds = 2
chunk_size = 2
"""

#: id -> (text replaced in SMALL, its replacement, regex the error must match)
REFUSED: dict[str, tuple[str, str, str]] = {
    "text grid value": ("grid.beta = [0.1, 1.0]", 'grid.beta = ["abc"]',
                        r"\[estimators.hopfield\] grid.beta: values must be numbers; "
                        r"got 'abc'"),
    "boolean grid value": ("grid.beta = [0.1, 1.0]", "grid.beta = [true]",
                           r"grid.beta: values must be numbers.*got True"),
    "misspelt setting": ("grid.beta", "grid.betta",
                         r"hopfield has no setting \['betta'\]; its settings are "
                         r"\['beta', 'centre_gain'"),
    "setting of another method": ("grid.beta = [0.1, 1.0]", "gain = 3.0",
                                  r"hopfield has no setting \['gain'\]"),
    "text bounds of a random draw": ("grid.beta = [0.1, 1.0]",
                                     'random.beta = { uniform = ["a", "b"] }\nsamples = 2',
                                     r"random.beta.uniform: must be \[low, high\]"),
    "text choice": ("grid.beta = [0.1, 1.0]",
                    'random.beta = { choice = ["x", 1.0] }\nsamples = 2',
                    r"random.beta.choice: values must be numbers"),
    "10^8 seeds": ("seeds = 2", "seeds = 100000000",
                   r"design.seeds: 100,000,000 seeds give more than the 500,000 runs"),
    "a large product": ("seeds = 2", "seeds = 1000\nsnr_db = [inf, 40.0, 30.0, 20.0]\n"
                                     "initial_error = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]",
                        r"expands to 56,000 runs|expands to [\d,]+ runs"),
    "a record of 5e9 samples": ("t_end = 1.0", "t_end = 1e7",
                                r"\[scenario\]: t_end / sample_period = 1e\+07 / 0.002 gives "
                                r"5,000,000,001 samples per record, more than the 10,000,000"),
}


def _write(tmp_path: Path, old: str, new: str) -> Path:
    assert old in SMALL
    path = tmp_path / "design.toml"
    path.write_text(SMALL.replace(old, new))
    return path


def _parse(path: Path) -> int:
    return len(expand(load_design(path)))


@pytest.mark.parametrize("case", list(REFUSED))
def test_hostile_design_is_refused_before_any_run(case: str, tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    old, new, pattern = REFUSED[case]
    if case == "a large product":  # the same rule at a limit a test can reach quickly
        from hopfield_id.studies.sweep import design

        monkeypatch.setattr(design, "MAX_RUNS", 10_000)
        pattern = r"\[design\]: expands to 56,000 runs \(1 scenario points x 4 noise levels"
    path = _write(tmp_path, old, new)
    outcome = run_guarded(_parse, path)
    assert outcome.kind == "raised", outcome.describe()
    assert outcome.error_type is SettingError, outcome.describe()
    assert outcome.message.startswith(str(path)), outcome.message
    assert re.search(pattern, outcome.message), outcome.message
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT


@pytest.mark.parametrize("case", ["text grid value", "misspelt setting", "10^8 seeds",
                                  "a record of 5e9 samples"])
def test_the_command_says_it_in_one_line(case: str, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    old, new, pattern = REFUSED[case]
    path = _write(tmp_path, old, new)
    t0 = time.perf_counter()
    rc = main(["sweep", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2 and time.perf_counter() - t0 < TIME_LIMIT
    assert err.startswith("hopfield-id sweep: error: ") and "Traceback" not in err
    assert re.search(pattern, err), err
    assert not (tmp_path / "out" / "runs.parquet").exists()


# ------------------------------------------------------------------ resume


def _interrupted(design: Any, out: Path) -> None:
    """A sweep stopped by Ctrl-C after its first chunk (one part file, no table)."""
    def stop(done: int, rows: list[dict[str, Any]]) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(design, out, progress=False, on_chunk=stop)


@pytest.mark.parametrize("change,expected", [
    (("grid.beta = [0.1, 1.0]", "grid.beta = [0.1, 1.0, 0.5]"),
     r"estimators.hopfield.grid: \{\"beta\": \[0.1, 1.0\]\} -> \{\"beta\": \[0.1, 1.0, 0.5\]\}"),
    (("seeds = 2", "seeds = 3"), r"seeds: \[0, 1\] -> \[0, 1, 2\]"),
    (("t_end = 1.0", "t_end = 1.5"), r"scenario: .*\"t_end\": 1.0.* -> .*\"t_end\": 1.5"),
    (("[estimators.hopfield]", "[estimators.gradient]\ngrid.gain = [1.0]\n"
                               "[estimators.hopfield]"), r"estimator gradient added"),
])
def test_resume_with_another_design_is_refused_naming_the_difference(
        change: tuple[str, str], expected: str, tmp_path: Path) -> None:
    first = _write(tmp_path, "name", "name")
    out = tmp_path / "out"
    run_sweep(load_design(first), out, progress=False)
    before = pd.read_parquet(out / "runs.parquet")
    second = _write(tmp_path, *change)
    with pytest.raises(SettingError, match="holds a sweep of another design") as info:
        run_sweep(load_design(second), out, resume=True, progress=False)
    assert re.search(expected, str(info.value)), str(info.value)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), before)


def test_resume_of_the_same_design_under_another_name_continues(tmp_path: Path) -> None:
    path = _write(tmp_path, "name", "name")
    out = tmp_path / "out"
    design = load_design(path)
    _interrupted(design, out)
    renamed = design_from_dict({**design.raw, "name": "renamed",
                                "description": "a new text"}, base_dir=tmp_path)
    res = run_sweep(renamed, out, resume=True, progress=False)
    assert res.runs == 4 and res.computed == 2 and not res.missing
    full = run_sweep(design, tmp_path / "full", progress=False).table
    pd.testing.assert_frame_equal(res.table, full, check_exact=True)


def test_an_emptied_part_file_is_set_aside_and_its_runs_recomputed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    design = load_design(_write(tmp_path, "name", "name"))
    out = tmp_path / "out"
    _interrupted(design, out)
    (part,) = (out / "parts").glob("part-*.parquet")
    part.write_bytes(b"")
    assert completed_ids(out) == set()
    err = capsys.readouterr().err
    assert "is unreadable" in err and "its runs will be computed again" in err
    assert part.with_name(part.name + ".unreadable").exists() and not part.exists()
    res = run_sweep(design, out, resume=True, progress=False)
    assert res.computed == 4 and not res.missing
    full = run_sweep(design, tmp_path / "full", progress=False).table
    pd.testing.assert_frame_equal(res.table, full, check_exact=True)


def test_a_corrupt_table_is_a_data_error_naming_it(tmp_path: Path) -> None:
    design = load_design(_write(tmp_path, "name", "name"))
    out = tmp_path / "out"
    run_sweep(design, out, progress=False)
    (out / "runs.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(DataError, match=r"runs.parquet is unreadable.*remove it"):
        run_sweep(design, out, resume=True, progress=False)


# ------------------------------------------------------------------ content, not names

OTHER = ("grid.beta = [0.1, 1.0]", "grid.beta = [0.3, 3.0]")


def _design(tmp_path: Path, name: str, change: tuple[str, str] = ("name", "name")) -> Any:
    folder = tmp_path / name
    folder.mkdir(exist_ok=True)
    return load_design(_write(folder, *change))


def _forged_part(out: Path, design: Any, tmp_path: Path, forge: str) -> Path:
    """A part file dropped into ``out/parts``: another design's, or this design's with
    a forged run id or without its design column."""
    other = tmp_path / f"other-{forge}"
    _interrupted(design, other)
    (part,) = (other / "parts").glob("part-*.parquet")
    df = pd.read_parquet(part)
    if forge == "run id":
        df.loc[0, "run_id"] = "0123456789abcdef"
    elif forge == "no design column":
        df = df.drop(columns=[ex.DESIGN_COLUMN])
    target = out / "parts" / "part-0000000000000000-deadbeef.parquet"
    df.to_parquet(target, index=False)
    return target


@pytest.mark.parametrize("forge", ["another design", "run id", "no design column"])
def test_a_part_that_does_not_belong_is_set_aside_and_reported(
        forge: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    design = _design(tmp_path, "a")
    source = _design(tmp_path, "b", OTHER) if forge == "another design" else design
    out = tmp_path / "out"
    _interrupted(design, out)
    planted = _forged_part(out, source, tmp_path, forge)
    capsys.readouterr()
    res = run_sweep(design, out, resume=True, progress=False)
    err = capsys.readouterr().err
    assert f"part file {planted} does not belong to this sweep" in err, err
    assert res.rejected == (out / "rejected" / planted.name,) and res.rejected[0].exists()
    assert not planted.exists() and not res.missing
    full = run_sweep(design, tmp_path / "full", progress=False).table
    pd.testing.assert_frame_equal(res.table, full, check_exact=True)
    assert set(res.table[ex.DESIGN_COLUMN]) == {ex.design_hash(design)}


def test_a_swapped_design_file_is_refused_instead_of_mixing_grids(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    first, second = _design(tmp_path, "a"), _design(tmp_path, "b", OTHER)
    out = tmp_path / "out"
    run_sweep(first, out, progress=False)
    before = pd.read_parquet(out / "runs.parquet")
    run_sweep(second, tmp_path / "b-out", limit=0, progress=False)
    (out / "design.json").write_text((tmp_path / "b-out" / "design.json").read_text())
    with pytest.raises(SettingError, match=r"runs.parquet holds results of another design "
                                           r"\(its rows are of design [0-9a-f]{16}, not of "
                                           r"this design [0-9a-f]{16}\).*another --out"):
        run_sweep(second, out, resume=True, progress=False)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), before)
    # The command line says it in one line.
    rc = main(["sweep", str(tmp_path / "b" / "design.toml"), "--out", str(out), "--resume"])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "holds results of another design" in err


def test_a_design_whose_runs_all_fail_writes_its_outputs_and_exits_1(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path, "grid.beta = [0.1, 1.0]", "grid.beta = [-1.0, -2.0]")
    rc = main(["sweep", str(path), "--out", str(tmp_path / "out")])
    captured = capsys.readouterr()
    assert rc == 1 and "Traceback" not in captured.err
    assert "4 runs failed" in captured.err and "beta must be finite and > 0" in captured.err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["completed"] == 0 and summary["failed"] == 4 and summary["best"] is None


# ------------------------------------------------------------------ schedulers


@pytest.mark.parametrize("scheduler,pattern", [
    ("tcp://x:notaport", r"tcp://HOST:PORT with a port number in 1..65535"),
    ("tcp://127.0.0.1", r"tcp://HOST:PORT"),
    ("tcp://:8786", r"tcp://HOST:PORT"),
    ("tcp://h:70000", r"port number in 1..65535"),
    ("slurm", r"must be local, dask or tcp://host:port; got 'slurm'"),
    (3, r"must be local, dask or tcp://host:port; got 3"),
])
def test_a_malformed_scheduler_is_refused(scheduler: Any, pattern: str) -> None:
    with pytest.raises(SettingError, match=pattern):
        check_scheduler(scheduler)


def test_the_command_refuses_a_malformed_scheduler_before_work(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path, "name", "name")
    rc = main(["sweep", str(path), "--out", str(tmp_path / "out"),
               "--scheduler", "tcp://x:notaport"])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and "tcp://HOST:PORT" in err
    assert not (tmp_path / "out").exists()


def test_a_scheduler_that_does_not_answer(tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("distributed")
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(ex, "CONNECT_TIMEOUT", 1.0)
    design = load_design(_write(tmp_path, "name", "name"))
    t0 = time.perf_counter()
    with pytest.raises(SettingError, match=rf"no Dask scheduler answered at "
                                           rf"tcp://127.0.0.1:{port} within 1 s"):
        run_sweep(design, tmp_path / "out", scheduler=f"tcp://127.0.0.1:{port}",
                  progress=False)
    assert time.perf_counter() - t0 < TIME_LIMIT


def test_dask_without_distributed_installed(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import fails as if absent
    design = load_design(_write(tmp_path, "name", "name"))
    with pytest.raises(SettingError, match=r"needs dask\[distributed\].*--scheduler local"):
        run_sweep(design, tmp_path / "out", scheduler="dask", progress=False)


def test_a_cluster_with_no_worker_times_out_and_reports_the_missing_runs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    distributed = pytest.importorskip("distributed")
    design = load_design(_write(tmp_path, "name", "name"))
    with distributed.LocalCluster(n_workers=0, processes=True,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client:
        t0 = time.perf_counter()
        res = run_sweep(design, tmp_path / "out", scheduler=client, progress=False,
                        worker_timeout=1.5)
        seconds = time.perf_counter() - t0
    assert seconds < TIME_LIMIT
    assert res.computed == 0 and len(res.missing) == res.runs == 4
    err = capsys.readouterr().err
    assert "no Dask worker for 1.5 s" in err and "2 chunks (4 runs) not computed" in err


def test_worker_timeout_is_checked() -> None:
    design = design_from_dict({"scenario": {"builtin": "manipulator", "quick": True},
                               "estimators": {"gradient": {"grid": {"gain": [1.0]}}}})
    with pytest.raises(SettingError, match="worker_timeout must be a number of seconds > 0"):
        run_sweep(design, "unused", worker_timeout=0)


# ------------------------------------------------------------------ located keys


@pytest.mark.parametrize("old,new,line,expected", [
    ("seeds = 2", "sedds = 2", 9,
     r"\[design\]: unknown key\(s\) \['sedds'\] \(did you mean 'seeds'\?\); allowed: "),
    ("quick = true", "quik = true", 4,
     r"\[scenario\]: unknown key\(s\) \['quik'\] \(did you mean 'quick'\?\)"),
    ('name = "small"', 'nmae = "small"', 1,
     r"top level: unknown key\(s\) \['nmae'\] \(did you mean 'name'\?\)"),
    ("grid.beta", "grid.betta", 7, r"\[estimators.hopfield\]: hopfield has no setting "
                                   r"\['betta'\]"),
])
def test_an_unknown_key_of_a_sweep_file_is_refused_at_its_line(
        old: str, new: str, line: int, expected: str, tmp_path: Path) -> None:
    path = _write(tmp_path, old, new)
    assert SMALL.splitlines()[line - 1].startswith(old.split(" ")[0])
    with pytest.raises(SettingError) as info:
        load_design(path)
    message = str(info.value)
    assert message.startswith(f"{path}:{line}: "), message
    assert re.search(expected, message), message
