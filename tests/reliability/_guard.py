"""Run one hostile case in a forked child under a time and memory bound.

The child raises its address-space limit (``RLIMIT_AS``) to its size at the fork plus
``memory`` bytes, so a case that would allocate more fails inside the child with
``MemoryError`` instead of thrashing the machine, and the parent kills it after
``timeout`` seconds. What the case returned or raised comes back through a pipe, with the
child's wall time and its peak resident memory above the fork (``VmHWM - VmRSS``).

Forking (not spawning) keeps the imports of the parent, so a case costs milliseconds of
overhead instead of the ~1.5 s of importing NumPy, SymPy and Numba again. Cases must not
start threads of their own before the fork (none of the calls tested here does).
"""

from __future__ import annotations

import importlib
import multiprocessing
import resource
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

#: Wall-time bound of every hostile case, in seconds (issue 11).
TIME_LIMIT = 10.0
#: Memory bound of every hostile case above the process it forks from, in bytes.
MEMORY_LIMIT = 1 << 30


def warm_text_columns() -> None:
    """Read a CSV text column once in this (the parent) process.

    pandas keeps text columns in pyarrow, whose allocator reserves a large address range
    on first use; reserved in the parent, it is part of the size each forked child starts
    from, and ``RLIMIT_AS`` bounds only what a case allocates beyond it.
    """
    import io

    import pandas as pd

    pd.read_csv(io.StringIO("t,label\n0.0,a\n0.1,b\n"))


def _status_kib(field: str) -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"{field} not in /proc/self/status")


@dataclass(frozen=True)
class Outcome:
    """What a guarded case did.

    Attributes
    ----------
    kind : {"returned", "raised", "timeout", "crashed"}
    value : Any
        The returned value (``kind == "returned"``), else None.
    error_type : type or None
        Class of the exception raised (``kind == "raised"``).
    message : str
        ``str`` of the exception, or a description of the crash or timeout.
    seconds : float
        Wall time of the case in the child.
    peak_bytes : int
        Peak resident memory of the child above its size at the fork.
    """

    kind: str
    value: Any
    error_type: type[BaseException] | None
    message: str
    seconds: float
    peak_bytes: int

    def describe(self) -> str:
        """One line for assertion messages."""
        what = self.error_type.__name__ if self.error_type is not None else self.kind
        return (
            f"{what}: {self.message[:300]} ({self.seconds:.2f} s, "
            f"{self.peak_bytes / 2**20:.0f} MiB)"
        )


def _child(conn: Any, fn: Callable[..., Any], args: tuple[Any, ...], memory: int) -> None:
    base_rss = _status_kib("VmRSS") * 1024
    size = _status_kib("VmSize") * 1024
    resource.setrlimit(resource.RLIMIT_AS, (size + memory, resource.RLIM_INFINITY))
    start = time.perf_counter()
    try:
        value = fn(*args)
        result: tuple[Any, ...] = ("returned", value, None, None, "")
    except BaseException as exc:  # everything, so the parent can judge it
        message = str(exc) or traceback.format_exc(limit=3)
        kind = type(exc)
        result = ("raised", None, kind.__module__, kind.__qualname__, message)
    seconds = time.perf_counter() - start
    peak = max(_status_kib("VmHWM") * 1024 - base_rss, 0)
    try:
        conn.send((*result, seconds, peak))
    except Exception as exc:  # an unpicklable return value
        conn.send(("raised", None, type(exc).__module__, type(exc).__qualname__,
                   f"result not picklable: {exc}", seconds, peak))
    conn.close()


def _resolve(module: str, qualname: str) -> type[BaseException]:
    obj: Any = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


def run_guarded(
    fn: Callable[..., Any],
    *args: Any,
    timeout: float = TIME_LIMIT,
    memory: int = MEMORY_LIMIT,
) -> Outcome:
    """Run ``fn(*args)`` in a forked child bounded by ``timeout`` seconds and ``memory``
    bytes above the parent's size; ``fn`` must be picklable only in its result."""
    ctx = multiprocessing.get_context("fork")
    receiver, sender = ctx.Pipe(duplex=False)
    process = ctx.Process(target=_child, args=(sender, fn, args, memory), daemon=True)
    start = time.perf_counter()
    process.start()
    sender.close()
    try:
        if receiver.poll(timeout):
            kind, value, module, qualname, message, seconds, peak = receiver.recv()
        else:
            kind, value, module, qualname = "timeout", None, None, None
            message, seconds, peak = f"no answer within {timeout} s", timeout, 0
    except EOFError:
        kind, value, module, qualname = "crashed", None, None, None
        message, seconds, peak = "child died without an answer", time.perf_counter() - start, 0
    finally:
        if process.is_alive():
            process.kill()
        process.join()
        receiver.close()
    if kind == "crashed":
        message += f" (exit code {process.exitcode})"
    error_type = _resolve(module, qualname) if kind == "raised" else None
    return Outcome(kind, value, error_type, message, seconds, peak)
