"""Running a sweep: the local and Dask executors, part files, resume and consolidation.

Results are written as they arrive, one part file per chunk under ``OUT/parts/``
(written to a temporary name and renamed, so a killed process never leaves half a
file). [`consolidate`][hopfield_id.studies.sweep.consolidate] reads every part, keeps one row per
run id and writes
``runs.parquet`` (``runs.csv`` without pyarrow). ``resume=True`` skips run ids found in
the table or in any part; lost chunks (a worker died and Dask gave up on the task) are
submitted again, and anything still missing is reported, never invented.
"""

from __future__ import annotations

import json
import math
import os
import socket
import sys
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba
import pandas as pd

from ..._safe_write import make_output_dirs, open_output, write_text
from ...errors import Arg, DataError, SettingError
from ...progress import Progress
from .compute import ChunkTask, chunk_id, compute_chunk
from .design import NEUTRAL_KEYS, Design, Run, chunks, design_hash, expand

__all__ = ["SweepResult", "check_scheduler", "completed_ids", "consolidate", "run_sweep",
           "table_format", "verify_results"]

RESUBMITS = 2  # extra submissions of a chunk whose task Dask gave up on
#: Seconds to wait for a ``tcp://`` scheduler to answer (its handshake and the client's
#: connection together), so that the command fails within 10 s of its start.
CONNECT_TIMEOUT = 6.0
#: Default seconds a Dask sweep waits with no worker before it stops (the runs not
#: computed are reported missing).
WORKER_TIMEOUT = 60.0
_POLL = 0.05  # seconds between looks at the futures
#: The column of every part file and table naming the design its rows belong to.
DESIGN_COLUMN = "design_hash"


def table_format() -> str:
    """``"parquet"`` when pyarrow is importable, else ``"csv"``."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return "csv"
    return "parquet"


def _write_table(df: pd.DataFrame, path: Path, root: Path) -> None:
    """Write a table or a part file into the sweep folder ``root`` (never through a link
    planted there; a killed process leaves no half file)."""
    if path.suffix == ".parquet":
        with open_output(path, "wb", root=root, what="sweep table") as f:
            df.to_parquet(f, index=False)
    else:
        with open_output(path, "w", root=root, newline="", what="sweep table") as f:
            df.to_csv(f, index=False, float_format="%.17g", lineterminator="\n")


def _read_table(path: Path) -> pd.DataFrame:
    if path.suffix == ".parquet":
        return pd.read_parquet(path)
    return pd.read_csv(path, keep_default_na=False, na_values=[""])


def _read_part(path: Path) -> pd.DataFrame | None:
    """A part file's rows, or None (with a message) when it cannot be read: its runs are
    then computed again, and the file is set aside as ``*.unreadable``."""
    try:
        df = _read_table(path)
        if "run_id" not in df.columns:
            raise ValueError("no run_id column")
        return df
    except Exception as exc:  # pyarrow, pandas and OS errors alike: the file is unusable
        aside = path.with_name(path.name + ".unreadable")
        os.replace(path, aside)
        print(f"sweep: part file {path} is unreadable ({type(exc).__name__}: {exc}); "
              f"moved to {aside.name}, its runs will be computed again", file=sys.stderr)
        return None


def _read_any(path: Path) -> pd.DataFrame | None:
    if path.parent.name == "parts":
        return _read_part(path)
    try:
        df = _read_table(path)
        if "run_id" not in df.columns:
            raise ValueError("no run_id column")
        return df
    except Exception as exc:
        raise DataError(f"the sweep table {path} is unreadable ({type(exc).__name__}: "
                        f"{exc}); remove it (and {path.parent / 'parts'}) to start the "
                        "sweep again, or choose another --out") from exc


def _tables(out: Path) -> list[Path]:
    parts = sorted((out / "parts").glob("part-*.*")) if (out / "parts").is_dir() else []
    main = [p for p in (out / "runs.parquet", out / "runs.csv") if p.exists()]
    return main + [p for p in parts if p.suffix in (".parquet", ".csv")]


def code_stamp() -> str:
    """Version and digest of the code that computes a run (estimator kernels, engine,
    high-order numerics, scenarios, metrics, the chunk computation). A resumed sweep must
    not mix rows computed by different code: run ids hash only the settings."""
    from ..._version import __version__
    from ...model.codegen import dependency_stamp

    package = Path(__file__).resolve().parents[2]
    studies = package / "studies"
    files = [*sorted((package / "estimators").rglob("*.py")), *sorted(
        (package / "simulation").glob("*.py")), studies / "scenarios.py",
        studies / "comparison.py", studies / "metrics.py", studies / "sweep" / "compute.py",
        studies / "sweep" / "features.py", studies / "sweep" / "setups.py"]
    return f"{__version__}+{dependency_stamp(files)}"


def _short(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _describe_difference(before: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """What differs between two ``design.json`` contents, one item per setting."""
    diff = []
    for k in sorted((set(before) | set(now)) - set(NEUTRAL_KEYS)):
        a, b = before.get(k), now.get(k)
        if a == b:
            continue
        if k == "estimators" and isinstance(a, list) and isinstance(b, list):
            old = {e.get("key"): e for e in a if isinstance(e, dict)}
            new = {e.get("key"): e for e in b if isinstance(e, dict)}
            for key in sorted(set(old) | set(new), key=str):
                if key not in new:
                    diff.append(f"estimator {key} removed")
                elif key not in old:
                    diff.append(f"estimator {key} added")
                else:
                    diff += [f"estimators.{key}.{f}: {_short(old[key].get(f))} -> "
                             f"{_short(new[key].get(f))}"
                             for f in sorted(set(old[key]) | set(new[key]))
                             if old[key].get(f) != new[key].get(f)]
            continue
        diff.append(f"{k}: {_short(a)} -> {_short(b)}")
    return diff


def _check_same_design(out: Path, design: Design, resume: bool) -> None:
    """A resumed sweep must be the design that wrote ``out``: other rows would be merged
    into its table and its summary (a best point outside the new grid)."""
    path = out / "design.json"
    if not (resume and path.exists()):
        return
    try:
        before = json.loads(path.read_text())
    except (ValueError, OSError) as exc:
        raise DataError(f"{path} is unreadable ({exc}); a sweep cannot be resumed without "
                        "it: choose another --out") from exc
    # JSON round trip so that tuples and lists, inf and "inf" compare alike.
    now = json.loads(json.dumps(design.describe()))
    diff = _describe_difference(before, now)
    if diff:
        raise SettingError(f"{out} holds a sweep of another design; --resume continues the "
                           "same design only. Differences: " + "; ".join(diff[:5])
                           + ("; ..." if len(diff) > 5 else "")
                           + ". Choose another --out for the new design")


def _check_code_stamp(out: Path, resume: bool) -> None:
    path = out / "code.json"
    now = code_stamp()
    if resume and path.exists():
        before = json.loads(path.read_text()).get("code_stamp")
        if before != now:
            raise SettingError(
                f"{out} holds runs computed by other code (stamp {before}, now {now}); "
                "resuming would mix their numbers with new ones; choose another --out"
            )
    write_text(path, json.dumps({"code_stamp": now}, indent=2))


def _foreign(df: pd.DataFrame, dhash: str, ids: set[str]) -> str | None:
    """Why the rows ``df`` are not results of the design ``dhash`` with run ids ``ids``
    (None: they are)."""
    if DESIGN_COLUMN not in df.columns:
        return f"it records no {DESIGN_COLUMN}"
    hashes = sorted(set(df[DESIGN_COLUMN].astype(str)) - {dhash})
    if hashes:
        return f"its rows are of design {hashes[0]}, not of this design {dhash}"
    strangers = sorted(set(df["run_id"].astype(str)) - ids)
    if strangers:
        return (f"{len(strangers)} of its run ids are not runs of this design (e.g. "
                f"{strangers[0]})")
    return None


def verify_results(out: Path, design: Design) -> list[Path]:
    """Check every table and part file in ``out`` against ``design`` by content.

    A part file that does not belong (another design's hash, run ids outside the design,
    no design column) is moved to ``out/rejected/`` and reported on standard error; its
    runs, if they are this design's, are computed again. A consolidated table that does
    not belong is refused: ``design.json`` was replaced, and mixing grids would give a
    summary of neither design.

    Returns
    -------
    list of Path
        The part files set aside (their new paths).

    Raises
    ------
    SettingError
        The table ``runs.*`` holds rows of another design.
    """
    out = Path(out)
    dhash = design_hash(design)
    ids = {r.run_id for r in expand(design)}
    rejected = []
    for path in _tables(out):
        df = _read_any(path)
        if df is None:
            continue
        why = _foreign(df, dhash, ids)
        if why is None:
            continue
        if path.parent.name != "parts":
            raise SettingError(
                f"{path} holds results of another design ({why}): the folder's design.json "
                "does not describe its table, so resuming would mix two grids; choose "
                "another --out for this design")
        aside = make_output_dirs(out / "rejected", root=out) / path.name
        os.replace(path, aside)
        print(f"sweep: part file {path} does not belong to this sweep ({why}); moved to "
              f"{aside}, its runs are not used", file=sys.stderr)
        rejected.append(aside)
    return rejected


def completed_ids(out: Path) -> set[str]:
    """Run ids already recorded in ``out`` (table and part files)."""
    ids: set[str] = set()
    for p in _tables(Path(out)):
        df = _read_any(p)
        if df is not None:
            ids.update(df["run_id"].astype(str))
    return ids


def consolidate(out: Path, order: Sequence[str] = ()) -> pd.DataFrame:
    """Merge the table and every part into one table with each run id once.

    Rows are sorted by ``order`` (the design's run ids; others go last). The part files
    are removed once the table is safely written.
    """
    out = Path(out)
    paths = _tables(out)
    frames = [f for f in (_read_any(p) for p in paths) if f is not None and len(f)]
    if not frames:
        return pd.DataFrame(columns=["run_id"])
    df = pd.concat(frames, ignore_index=True, sort=False)
    df = df.drop_duplicates("run_id", keep="first")
    rank = {rid: i for i, rid in enumerate(order)}
    df = df.assign(_o=df["run_id"].map(rank).fillna(math.inf)).sort_values(
        "_o", kind="stable").drop(columns="_o").reset_index(drop=True)
    target = out / f"runs.{table_format()}"
    _write_table(df, target, out)
    for p in paths:
        if p.parent.name == "parts" or p != target:
            p.unlink(missing_ok=True)
    return df


@dataclass(frozen=True)
class SweepResult:
    """Outcome of [`run_sweep`][hopfield_id.studies.sweep.run_sweep].

    Attributes
    ----------
    table : DataFrame
        One row per run (the consolidated ``runs.*``).
    runs : int
        Runs in the design.
    computed : int
        Runs computed by this call (the rest were resumed or lost).
    missing : tuple of str
        Run ids of the design absent from the table (lost; rerun with ``resume``).
    seconds : float
        Wall time of the computation (excluding consolidation and figures).
    out : Path
    rejected : tuple of Path
        Part files set aside in ``out/rejected/`` by a resume: not of this design.
    """

    table: pd.DataFrame
    runs: int
    computed: int
    missing: tuple[str, ...]
    seconds: float
    out: Path
    rejected: tuple[Path, ...] = ()

    def to_pandas(self) -> pd.DataFrame:
        """The consolidated table, one row per run (a copy of `table`; the columns
        of ``runs.parquet``/``runs.csv``)."""
        return self.table.copy()

    to_dataframe = to_pandas

    @property
    def runs_per_second(self) -> float:
        """Throughput of this call."""
        return self.computed / self.seconds if self.seconds > 0 else math.nan


def _write_part(out: Path, cid: str, rows: list[dict[str, Any]], dhash: str) -> Path:
    parts = make_output_dirs(out / "parts", root=out)
    path = parts / f"part-{cid}-{uuid.uuid4().hex[:8]}.{table_format()}"
    df = pd.DataFrame(rows)
    df.insert(1, DESIGN_COLUMN, dhash)
    _write_table(df, path, out)
    return path


def run_sweep(
    design: Design,
    out: str | Path,
    *,
    scheduler: Any = "local",
    resume: bool = False,
    workers: int | None = None,
    progress: bool | Any = True,
    on_chunk: Callable[[int, list[dict[str, Any]]], None] | None = None,
    limit: int | None = None,
    worker_timeout: float = WORKER_TIMEOUT,
) -> SweepResult:
    """Run every run of ``design`` not yet in ``out`` and consolidate the table.

    Parameters
    ----------
    design : Design
    out : path
        Output directory (created).
    scheduler : ``"local"``, ``"dask"``, ``"tcp://host:port"`` or a ``distributed.Client``
        ``local``: chunks one after the other in this process, each batch on Numba
        threads; ``dask``: a new ``distributed.LocalCluster`` (``workers`` processes, one
        thread each); ``tcp://...``: an existing scheduler.
    resume : bool
        Skip runs already recorded in ``out``. Without it an existing table in ``out``
        is an error (choose another directory or resume).
    workers : int, optional
        Local: Numba threads; ``dask``: worker processes (default 2).
    progress : bool or a text stream
        Show progress on stderr (or on the given stream).
    on_chunk : callable, optional
        Called as ``on_chunk(chunks_done, rows)`` after each chunk is written (tests use it
        to interrupt or to kill a worker).
    limit : int, optional
        Compute at most this many chunks (an interrupted sweep, for tests and trials).
    worker_timeout : float
        Dask: seconds with no worker after which the sweep stops; the runs not computed
        are reported in ``missing`` (the command exits 1). Default 60.

    Raises
    ------
    SettingError
        A scheduler that is not one of the forms above or does not answer, ``out``
        holding another sweep (without ``resume``, or of another design or code).
    """
    check_scheduler(scheduler)
    if not (isinstance(worker_timeout, int | float) and worker_timeout > 0):
        raise SettingError(f"worker_timeout must be a number of seconds > 0; got "
                           f"{worker_timeout!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = expand(design)
    done = completed_ids(out)
    if done and not resume:
        raise SettingError(f"{out} already holds results of a sweep; ",
                           Arg("resume", True, verb=True), " to continue it, or choose "
                           "another ", Arg("out"))
    _check_same_design(out, design, resume)
    rejected = verify_results(out, design) if resume else []
    if rejected:
        done = completed_ids(out)
    _check_code_stamp(out, resume)
    todo = [r for r in runs if r.run_id not in done]
    plan = chunks(todo, design.chunk_size)
    if limit is not None:
        plan = plan[:limit]
    write_text(out / "design.json", json.dumps(design.describe(), indent=2))
    stream = progress if progress not in (True, False) else None
    bar = Progress(sum(len(c) for c in plan), f"sweep {design.name}", unit="run",
                   stream=stream, enabled=progress is not False and bool(plan))
    t0 = time.perf_counter()
    computed = 0
    try:
        if plan:
            if isinstance(scheduler, str) and scheduler == "local":
                computed = _run_local(design, out, plan, workers, bar, on_chunk)
            else:
                computed = _run_dask(design, out, plan, scheduler, workers, bar, on_chunk,
                                     float(worker_timeout))
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    order = [r.run_id for r in runs]
    table = consolidate(out, order)
    present = set(table["run_id"].astype(str))
    missing = tuple(r.run_id for r in runs if r.run_id not in present)
    return SweepResult(table, len(runs), computed, missing, seconds, out, tuple(rejected))


def _run_local(design: Design, out: Path, plan: list[list[Run]], workers: int | None,
               bar: Progress, on_chunk: Callable | None) -> int:
    previous = numba.get_num_threads()
    if workers is not None:
        if not 1 <= workers <= numba.config.NUMBA_NUM_THREADS:
            raise SettingError(f"--workers must be between 1 and "
                               f"{numba.config.NUMBA_NUM_THREADS} locally; got {workers}")
        numba.set_num_threads(workers)
    n = 0
    try:
        for i, chunk in enumerate(plan):
            rows = compute_chunk(ChunkTask(design.scenario, tuple(chunk),
                                         features=design.features))
            _write_part(out, chunk_id(chunk), rows, design_hash(design))
            n += len(rows)
            bar.update(len(rows))
            if on_chunk is not None:
                on_chunk(i + 1, rows)
    finally:
        numba.set_num_threads(previous)
    return n


def check_scheduler(scheduler: Any) -> None:
    """Refuse a scheduler that is not ``"local"``, ``"dask"``, ``"tcp://host:port"`` (a
    port number in 1..65535) or a ``distributed.Client``, before any work."""
    if isinstance(scheduler, str):
        if scheduler in ("local", "dask"):
            return
        if scheduler.startswith("tcp://"):
            host, sep, port = scheduler[len("tcp://"):].rpartition(":")
            if not (sep and host and port.isdigit() and 1 <= int(port) <= 65535):
                raise SettingError(f"--scheduler {scheduler!r}: a Dask scheduler address is "
                                   "tcp://HOST:PORT with a port number in 1..65535, e.g. "
                                   "tcp://127.0.0.1:8786")
            return
    else:
        try:
            from distributed import Client
        except ImportError:
            Client = None
        if Client is not None and isinstance(scheduler, Client):
            return
    raise SettingError(f"--scheduler must be local, dask or tcp://host:port; got "
                       f"{scheduler!r}")


def _client(scheduler: Any, workers: int | None) -> tuple[Any, Any, int | None]:
    """(client, cluster to close or None, Numba threads per task)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise SettingError("the dask scheduler needs dask[distributed] "
                           "(pip install 'hopfield-id[dask]'), or use --scheduler local"
                           ) from exc
    if isinstance(scheduler, Client):
        return scheduler, None, None
    if scheduler == "dask":
        n = 2 if workers is None else int(workers)
        if n < 1:
            raise SettingError(f"--workers must be >= 1; got {workers}")
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0")
        threads = max(1, (os.cpu_count() or 1) // n)
        return Client(cluster), cluster, threads
    unanswered = (f"no Dask scheduler answered at {scheduler} within "
                  f"{CONNECT_TIMEOUT:g} s")
    fix = (f"start one there (`dask scheduler`, then `dask worker {scheduler}`), or use "
           "--scheduler dask for a local cluster; then run again with --resume")
    deadline = time.monotonic() + CONNECT_TIMEOUT
    why = _probe(scheduler, CONNECT_TIMEOUT)
    if why is not None:
        raise SettingError(f"{unanswered} ({why}); {fix}")
    # Client's own time-out covers the connection, not a peer that starts a handshake
    # and stalls: the client is made on a helper thread and given up after the deadline.
    made: list[Any] = []
    failed: list[BaseException] = []

    def connect() -> None:
        try:
            made.append(Client(scheduler, timeout=CONNECT_TIMEOUT))
        except BaseException as exc:  # reported on the calling thread
            failed.append(exc)

    helper = threading.Thread(target=connect, name="hopfield-id dask connect", daemon=True)
    helper.start()
    helper.join(max(deadline - time.monotonic(), 1.0))
    if made:
        return made[0], None, None
    if failed and isinstance(failed[0], KeyboardInterrupt):
        raise failed[0]
    # Whatever the peer sent made no client (a bogus frame length gives a MemoryError).
    what = type(failed[0]).__name__ if failed else "no handshake"
    raise SettingError(f"{unanswered} ({what}); {fix}")


def _probe(address: str, timeout: float) -> str | None:
    """Why ``tcp://host:port`` is not a scheduler that answers within ``timeout`` s, or
    None. A Dask scheduler sends its handshake as soon as it accepts a connection; a
    listener that accepts and stays silent would keep ``distributed.Client`` waiting
    past its own time-out, so the first byte is awaited here, with a deadline."""
    host, _, port = address[len("tcp://"):].rpartition(":")
    host = host.strip("[]")
    deadline = time.monotonic() + timeout
    try:
        with socket.create_connection((host, int(port)), timeout=timeout) as sock:
            sock.settimeout(max(deadline - time.monotonic(), 0.001))
            first = sock.recv(1)
    except TimeoutError:
        return "it accepted the connection but sent nothing"
    except OSError as exc:
        return f"{type(exc).__name__}: {exc.strerror or exc}"
    if not first:
        return "it closed the connection without a handshake"
    return None


def _worker_count(client: Any) -> int:
    try:
        return len(client.scheduler_info().get("workers", {}))
    except (OSError, TimeoutError):  # the scheduler itself is gone
        return 0


def _run_dask(design: Design, out: Path, plan: list[list[Run]], scheduler: Any,
              workers: int | None, bar: Progress, on_chunk: Callable | None,
              worker_timeout: float) -> int:
    from distributed.client import ClosedClientError

    client, cluster, threads = _client(scheduler, workers)
    owns_client = isinstance(scheduler, str)  # a Client passed in stays open
    tally = _Tally()
    # What a scheduler that goes away raises from submit, done, result or
    # scheduler_info: the sweep stops with the runs computed so far, which are saved.
    lost_scheduler = (ClosedClientError, OSError, TimeoutError)

    def submit(chunk: list[Run], attempt: int) -> Any:
        task = ChunkTask(design.scenario, tuple(chunk), threads, design.features)
        return client.submit(compute_chunk, task, pure=False,
                             key=f"hopfield-sweep-{chunk_id(chunk)}-{attempt}")

    # Polled rather than iterated with as_completed: a cluster that lost every worker
    # never completes a future, and the loop must notice that and stop.
    pending: dict[str, tuple[Any, list[Run], int]] = {}
    try:
        try:
            _dask_loop(client, plan, pending, submit, design, out, bar, on_chunk,
                       worker_timeout, tally)
        except lost_scheduler as exc:
            lost = sum(len(c) for _, c, _ in pending.values())
            print(f"sweep: the Dask scheduler was lost ({type(exc).__name__}: "
                  f"{str(exc)[:200]}); stopping with {lost} runs not computed (the runs "
                  "computed so far are saved). Restart it and run again with --resume",
                  file=sys.stderr)
    finally:
        try:
            if owns_client:
                client.close()
            if cluster is not None:
                cluster.close()
        except lost_scheduler:  # closing a client of a scheduler that is gone
            pass
    return tally.runs


@dataclass
class _Tally:
    """Runs written and chunks done by a Dask sweep, kept when its loop is cut short."""

    runs: int = 0
    chunks: int = 0


def _dask_loop(client: Any, plan: list[list[Run]],
               pending: dict[str, tuple[Any, list[Run], int]], submit: Callable,
               design: Design, out: Path, bar: Progress, on_chunk: Callable | None,
               worker_timeout: float, tally: _Tally) -> None:
    """Submit every chunk, then collect the results as they finish, counting them in
    ``tally``."""
    for chunk in plan:
        fut = submit(chunk, 0)
        pending[fut.key] = (fut, chunk, 0)
    idle_since: float | None = None
    away_since: float | None = None
    last_look = -math.inf
    while pending:
        finished = [k for k, (f, _, _) in pending.items() if f.done()]
        if not finished:
            now = time.monotonic()
            if now - last_look >= 1.0:
                last_look = now
                status = getattr(client, "status", "running")
                if status in ("closed", "closing", "failed"):
                    raise OSError(f"the client is {status}")
                # A client that lost its scheduler tries to reconnect for its own
                # (30 s) time-out; the sweep gives it CONNECT_TIMEOUT.
                if status == "running":
                    away_since = None
                elif away_since is None:
                    away_since = now
                elif now - away_since >= CONNECT_TIMEOUT:
                    raise OSError(f"no answer from the scheduler for {CONNECT_TIMEOUT:g} s")
                if _worker_count(client):
                    idle_since = None
                elif idle_since is None:
                    idle_since = now
                elif now - idle_since >= worker_timeout:
                    lost = sum(len(c) for _, c, _ in pending.values())
                    print(f"sweep: no Dask worker for {worker_timeout:g} s; stopping "
                          f"with {len(pending)} chunks ({lost} runs) not computed. "
                          "Start workers and run again with --resume",
                          file=sys.stderr)
                    for f, _, _ in pending.values():
                        f.cancel()
                    break
            time.sleep(_POLL)
            continue
        for key in finished:
            fut, chunk, attempt = pending.pop(key)
            cid = chunk_id(chunk)
            try:
                rows = fut.result()
            except Exception as exc:  # the task itself never raises: the worker was lost
                fut.release()
                if attempt < RESUBMITS:
                    new = submit(chunk, attempt + 1)
                    pending[new.key] = (new, chunk, attempt + 1)
                else:
                    print(f"sweep: chunk {cid} lost after {attempt + 1} attempts "
                          f"({type(exc).__name__}: {exc}); its {len(chunk)} runs are "
                          "missing, run again with --resume", file=sys.stderr)
                continue
            fut.release()
            _write_part(out, cid, rows, design_hash(design))
            tally.runs += len(rows)
            tally.chunks += 1
            bar.update(len(rows))
            if on_chunk is not None:
                on_chunk(tally.chunks, rows)
