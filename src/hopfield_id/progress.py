"""Progress of long computations: a bar with an ETA on a terminal, plain lines in a log.

One helper for every long command (``compare``, ``compare --tune``, ``example``, and the
hook [`advance`][hopfield_id.progress.advance] for code that does not hold the tracker, such as the
paper's
reproductions). On a terminal (``stream.isatty()``) a `tqdm` bar shows the count, the
rate and the ETA; otherwise one plain line is written every ``interval`` seconds,

``compare manipulator: 12/40 replays (30%), elapsed 6.1 s, ETA 14.2 s [tuning rls]``,

plus one when the work is done. A heartbeat thread keeps either form alive while a single
step runs long (a first compilation, say), so nothing runs silently for more than
``interval`` seconds. The ETA assumes the remaining units cost what the finished ones did
on average; units may be weighted (samples replayed, not replays) to make that true.

A tracker used as a context manager becomes the *current* one: library code deeper down
reports through [`advance`][hopfield_id.progress.advance], [`expect`][hopfield_id.progress.expect]
and [`note`][hopfield_id.progress.note] without receiving it,
and those calls do nothing when no tracker is active.

Example
-------
>>> import io
>>> log = io.StringIO()
>>> with Progress(2, "demo", unit="step", stream=log, heartbeat=False) as p:
...     advance(1, note="first")
...     advance(1, note="second")
>>> print(log.getvalue().strip())
demo: 1/2 steps (50%), elapsed 0.0 s, ETA 0.0 s [first]
demo: 2/2 steps (100%), elapsed 0.0 s, done [second]
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import sys
import threading
import time
from collections.abc import Iterator
from types import TracebackType
from typing import Any, TextIO

__all__ = ["Progress", "advance", "current", "expect", "note", "tracking"]

_CURRENT: contextvars.ContextVar[Progress | None] = contextvars.ContextVar(
    "hopfield_id_progress", default=None)


def _seconds(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    if s < 60:
        return f"{s:.1f} s"
    m, sec = divmod(round(s), 60)
    return f"{m} min {sec:02d} s" if m < 60 else f"{m // 60} h {m % 60:02d} min"


class Progress:
    """Count units of work done out of ``total`` and show it (see the module docs).

    Parameters
    ----------
    total : float
        Units expected (may grow later with [`expect`][hopfield_id.progress.Progress.expect]); 0 if
        unknown yet.
    label : str
        What is running (prefix of every line, the bar's description).
    unit : str
        Name of a unit, singular ("replay", "sample"); lines add an "s".
    stream : text stream, optional
        Where to write (default ``sys.stderr``). A bar is drawn if ``stream.isatty()``.
    interval : float
        Seconds between plain lines (and the heartbeat's period), > 0.
    heartbeat : bool
        Keep the output alive from a background thread while a step runs long.
    enabled : bool
        False gives a tracker that counts but writes nothing.
    """

    def __init__(self, total: float, label: str, *, unit: str = "step",
                 stream: TextIO | None = None, interval: float = 5.0,
                 heartbeat: bool = True, enabled: bool = True) -> None:
        if not interval > 0:
            raise ValueError(f"interval must be > 0 seconds, got {interval!r}")
        self.total = float(total)
        self.label = label
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        self.interval = float(interval)
        self.enabled = enabled
        self.done = 0.0
        self.note_text = ""
        self.t0 = time.perf_counter()
        self._last_line = -math.inf
        self._last_done = -1.0
        self._lock = threading.Lock()
        self._closed = False
        self._token: contextvars.Token[Progress | None] | None = None
        self._bar: Any = None
        if enabled and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self._bar = tqdm(total=self.total or None, desc=label, unit=unit,
                             file=self.stream, dynamic_ncols=True, leave=True)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if enabled and heartbeat:
            self._thread = threading.Thread(target=self._beat, daemon=True,
                                            name=f"progress {label}")
            self._thread.start()

    # -- reporting ----------------------------------------------------------------------
    @property
    def elapsed(self) -> float:
        """Seconds since the tracker was made."""
        return time.perf_counter() - self.t0

    @property
    def eta(self) -> float:
        """Estimated seconds left: remaining units at the average cost so far (nan before
        the first unit)."""
        if self.done <= 0 or self.total <= 0:
            return math.nan
        return max(self.total - self.done, 0.0) * self.elapsed / self.done

    def line(self) -> str:
        """The plain progress line (what a log receives)."""
        units = self.unit + ("" if self.unit.endswith("s") else "s")
        total = f"{self.total:g}" if self.total > 0 else "?"
        pct = f" ({100.0 * self.done / self.total:.0f}%)" if self.total > 0 else ""
        finished = self.total > 0 and self.done >= self.total
        tail = "done" if finished else f"ETA {_seconds(self.eta)}"
        text = (f"{self.label}: {self.done:g}/{total} {units}{pct}, elapsed "
                f"{_seconds(self.elapsed)}, {tail}")
        return text + (f" [{self.note_text}]" if self.note_text else "")

    def _emit(self, force: bool = False) -> None:
        """Write a plain line if ``interval`` has passed (or ``force``); caller holds the
        lock."""
        if not self.enabled or self._bar is not None:
            return
        now = time.perf_counter()
        if force or now - self._last_line >= self.interval:
            if force and self._last_done == self.done:  # the final count once, not again
                return
            self._last_line = now
            self._last_done = self.done
            print(self.line(), file=self.stream, flush=True)

    def update(self, n: float = 1.0, note: str | None = None) -> None:
        """``n`` more units done; ``note`` says what runs now (shown after the count)."""
        with self._lock:
            if self._closed:
                return
            self.done += n
            if note is not None:
                self.note_text = note
            if self._bar is not None:
                if note is not None:
                    self._bar.set_postfix_str(note, refresh=False)
                self._bar.update(n)
                return
            self._emit(force=self.total > 0 and self.done >= self.total)

    def expect(self, n: float) -> None:
        """``n`` more units are to come (work discovered on the way)."""
        with self._lock:
            self.total += n
            if self._bar is not None:
                self._bar.total = self.total
                self._bar.refresh()

    def set_note(self, note: str) -> None:
        """Say what runs now without counting a unit."""
        with self._lock:
            self.note_text = note
            if self._bar is not None:
                self._bar.set_postfix_str(note)

    def _beat(self) -> None:
        # A bar redraws only when updated: refresh it so its clock keeps moving; a log
        # gets a line when none was written for an interval (looked at every second, so a
        # silence never lasts much longer than one interval).
        period = min(1.0, self.interval)
        while not self._stop.wait(period):
            with self._lock:
                if self._closed:
                    return
                if self._bar is not None:
                    self._bar.refresh()
                else:
                    self._emit()

    def close(self) -> None:
        """Stop the heartbeat and write the last line (or close the bar)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._bar is not None:
            self._bar.close()
        elif self.enabled and (self.done > 0 or self._last_done >= 0):
            # Nothing to report when no unit was done and no line was written (a
            # command that failed on its arguments says only its error).
            with self._lock:
                self._emit(force=True)

    # -- the current tracker ------------------------------------------------------------
    def __enter__(self) -> Progress:
        self._token = _CURRENT.set(self)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._token is not None:
            _CURRENT.reset(self._token)
            self._token = None
        self.close()


def current() -> Progress | None:
    """The tracker of the innermost ``with Progress(...)`` block, or None."""
    return _CURRENT.get()


def advance(n: float = 1.0, note: str | None = None) -> None:
    """Report ``n`` units done to the current tracker (nothing if there is none)."""
    p = _CURRENT.get()
    if p is not None:
        p.update(n, note)


def expect(n: float) -> None:
    """Announce ``n`` more units to the current tracker (nothing if there is none)."""
    p = _CURRENT.get()
    if p is not None:
        p.expect(n)


def note(text: str) -> None:
    """Tell the current tracker what runs now (nothing if there is none)."""
    p = _CURRENT.get()
    if p is not None:
        p.set_note(text)


@contextlib.contextmanager
def tracking(progress: bool | TextIO | Progress | None, total: float, label: str, *,
             unit: str = "step") -> Iterator[Progress]:
    """The tracker a function's ``progress`` argument asks for, as a context.

    ``True``: a new tracker on stderr; a text stream: a new tracker on it (both closed at
    the end of the block); a [`Progress`][hopfield_id.progress.Progress]: that one, with ``total``
    more units
    expected; ``False`` or None: the current tracker if one is active and counts the same
    ``unit`` (the caller's work is part of it), else a silent one (a caller counting
    replays must not receive samples). The tracker is current inside the block.
    """
    current = _CURRENT.get()
    if (progress is None or progress is False) and current is not None \
            and current.unit == unit:
        progress = current
    if isinstance(progress, Progress):
        progress.expect(total)
        token = _CURRENT.set(progress)
        try:
            yield progress
        finally:
            _CURRENT.reset(token)
        return
    if progress is None or progress is False:
        tracker = Progress(total, label, unit=unit, enabled=False, heartbeat=False)
    elif progress is True:
        tracker = Progress(total, label, unit=unit)
    else:
        tracker = Progress(total, label, unit=unit, stream=progress)
    with tracker:
        yield tracker
