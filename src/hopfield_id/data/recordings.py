"""Measured recordings: loading, validation and renaming of sampled signals.

A [`Recording`][hopfield_id.data.Recording] is a regularly sampled multichannel time series,

$$
t_k = t_0 + k\\,T_s,\\qquad x_c[k] = x_c(t_k),\\qquad k = 0,\\dots,N-1,
$$

read from a CSV, Parquet or MATLAB file by [`load_recording`][hopfield_id.data.load_recording]. The
loader checks what the
estimators rely on (strictly increasing, regular time; finite values) and fails with a
[`DataError`][hopfield_id.errors.DataError] that names the file, the channel and the first
offending sample, instead of letting a NaN or a dropped sample surface later as a diverging
estimate. Column names appear in messages with ``repr``, so that a stray space is visible.

CSV files are read with ``,`` as the separator and ``.`` as the decimal mark. Files that
use ``;`` or tabs, or decimal commas, are recognised and refused with a message that says
so (pandas would otherwise read them as one text column, or shift the columns by turning
the extra fields into an index), as are duplicate column names (which pandas renames to
``x.1``) and files with more than `MAX_COLUMNS` columns.
"""

from __future__ import annotations

import csv
import difflib
import errno
import math
import pathlib
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from ..errors import Arg, DataError, Placeholder, SettingError

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["MAX_COLUMNS", "PERIOD_RTOL", "SAMPLING_RTOL", "Recording", "column_names",
           "load_recording"]

#: Most columns a CSV file may have (the header is checked before the file is parsed).
MAX_COLUMNS = 10_000
#: Largest data file read, in bytes: its numbers must fit in memory several times over
#: (the file, pandas' frame, the float arrays); a larger file is refused before reading.
MAX_FILE_BYTES = 1 << 30
#: Default largest deviation of one time step from the median step, relative: realistic
#: logger jitter passes, a dropped or duplicated sample (100 %) does not.
SAMPLING_RTOL = 0.05
#: Largest relative difference between the mean step of a time column and a given
#: ``sample_period`` (a mean over many steps is precise; a wrong period biases everything).
PERIOD_RTOL = 1e-3

NanPolicy = Literal["error", "drop", "hold"]
Resample = Literal["linear"]

_NAN_POLICIES = ("error", "drop", "hold")
_RESAMPLE_METHODS = ("linear",)


def _frozen_vector(values: object, what: str, source: str) -> np.ndarray:
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{source}: {what} is not numeric ({exc})") from None
    if array.ndim != 1:
        raise DataError(f"{source}: {what} must be 1-D, got shape {array.shape}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Recording:
    """A regularly sampled multichannel recording.

    Parameters
    ----------
    time : numpy.ndarray, shape (N,)
        Sample times $t_k$ in seconds, finite and strictly increasing.
    channels : dict of str to numpy.ndarray
        Signals $x_c[k]$, each 1-D of length $N$, keyed by name.
    source : str
        Where the data came from (file path or a description); used in error messages.
    constants : dict of str to float, optional
        Scalars stored with the data, e.g. the drive gain ``gtau`` of a MAT-file or the
        ``Ts`` column of a CSV that is filled only in its first row.

    Notes
    -----
    Arrays are copied and made read-only, so a recording can be shared between estimators
    without defensive copies. Construction checks shapes and the time axis but not the
    regularity of sampling; [`load_recording`][hopfield_id.data.load_recording] does that.
    """

    time: np.ndarray
    channels: dict[str, np.ndarray]
    source: str
    constants: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        source = str(self.source)
        object.__setattr__(self, "source", source)
        time = _frozen_vector(self.time, "time", source)
        if time.size == 0:
            raise DataError(f"{source}: recording has no samples")
        if not np.all(np.isfinite(time)):
            bad = int(np.flatnonzero(~np.isfinite(time))[0])
            raise DataError(f"{source}: time is not finite at index {bad} ({time[bad]})")
        steps = np.diff(time)
        if np.any(steps <= 0):
            bad = int(np.flatnonzero(steps <= 0)[0]) + 1
            raise DataError(
                f"{source}: time must be strictly increasing; t[{bad}] = {time[bad]:.12g} "
                f"<= t[{bad - 1}] = {time[bad - 1]:.12g}"
            )
        if not isinstance(self.channels, Mapping):
            raise DataError(f"{source}: channels must be a mapping name -> array")
        channels: dict[str, np.ndarray] = {}
        for name, values in self.channels.items():
            if not isinstance(name, str) or not name:
                raise DataError(f"{source}: channel names must be non-empty strings, got {name!r}")
            array = _frozen_vector(values, f"channel {name!r}", source)
            if array.shape != time.shape:
                raise DataError(
                    f"{source}: channel {name!r} has {array.size} samples, time has {time.size}"
                )
            channels[name] = array
        constants: dict[str, float] = {}
        for name, value in dict(self.constants).items():
            try:
                constants[str(name)] = float(value)
            except (TypeError, ValueError):
                raise DataError(
                    f"{source}: constant {name!r} must be a number, got {value!r}"
                ) from None
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "channels", channels)
        object.__setattr__(self, "constants", constants)

    @property
    def names(self) -> tuple[str, ...]:
        """Channel names in file order."""
        return tuple(self.channels)

    @property
    def n_samples(self) -> int:
        """Number of samples $N$."""
        return int(self.time.size)

    def __len__(self) -> int:
        return self.n_samples

    @property
    def sample_period(self) -> float:
        """Sample period $T_s = (t_{N-1} - t_0)/(N-1)$ in seconds.

        The mean step is used rather than the median because time stamps stored in files are
        often rounded (EMPS steps jitter by 4e-8 s); rounding errors do not accumulate in the
        end-to-end span, so the mean is the better estimate of the true period.

        Raises
        ------
        DataError
            If the recording has fewer than two samples.
        """
        if self.time.size < 2:
            raise DataError(f"{self.source}: a sample period needs at least two samples")
        return float((self.time[-1] - self.time[0]) / (self.time.size - 1))

    def channel(self, name: str) -> np.ndarray:
        """Return one channel (read-only array of shape ``(N,)``).

        Raises
        ------
        DataError
            If there is no such channel; the message names the file and the channels present.
        """
        try:
            return self.channels[name]
        except KeyError:
            raise DataError(
                f"no channel {name!r} in {self.source}; available channels: "
                f"{_names(self.channels)}{_did_you_mean(name, self.channels)}"
            ) from None

    def rescaled_time(self, seconds_per_unit: float) -> Recording:
        """The same recording with its time axis multiplied by ``seconds_per_unit`` (a
        time column in milliseconds becomes seconds with 1e-3)."""
        if not (math.isfinite(seconds_per_unit) and seconds_per_unit > 0):
            raise SettingError(f"seconds_per_unit must be finite and > 0, got "
                               f"{seconds_per_unit!r}")
        return Recording(time=np.asarray(self.time) * seconds_per_unit,
                         channels=dict(self.channels), source=self.source,
                         constants=dict(self.constants))

    def select(self, mapping: Mapping[str, str] | Sequence[str]) -> Recording:
        """Keep some channels, renaming file columns to model signal names.

        Parameters
        ----------
        mapping : mapping of str to str, or sequence of str
            ``{file_column: model_signal}`` (the direction of `pandas.DataFrame.rename`),
            e.g. ``{"qm": "q", "force": "u"}``; a sequence keeps the named channels unchanged.
            Channels not mentioned are dropped. Time and constants are kept.

        Returns
        -------
        Recording
            A new recording with only the selected channels, in the order given.

        Raises
        ------
        DataError
            If a column does not exist, or two columns would get the same name.
        """
        if isinstance(mapping, str):
            raise SettingError(
                f"select expects a mapping or a sequence of names, got the string {mapping!r}"
            )
        pairs = list(mapping.items()) if isinstance(mapping, Mapping) else [(n, n) for n in mapping]
        selected: dict[str, np.ndarray] = {}
        for old, new in pairs:
            values = self.channel(old)
            if new in selected:
                raise DataError(f"{self.source}: select maps more than one column to {new!r}")
            selected[new] = values
        return Recording(
            time=self.time, channels=selected, source=self.source, constants=self.constants
        )

    def to_dataframe(self) -> pd.DataFrame:
        """Return the channels as a `pandas.DataFrame` indexed by time ``"t"``.

        ``source`` and ``constants`` are kept in `pandas.DataFrame.attrs`.
        """
        import pandas as pd

        frame = pd.DataFrame(
            {name: np.array(values) for name, values in self.channels.items()},
            index=pd.Index(np.array(self.time), name="t"),
        )
        frame.attrs["source"] = self.source
        frame.attrs["constants"] = dict(self.constants)
        return frame


def _names(names: Sequence[str] | Mapping[str, object]) -> str:
    """Column names for a message, each with ``repr`` so that spaces show."""
    return ", ".join(map(repr, names)) or "(none)"


def _did_you_mean(name: str, available: Sequence[str] | Mapping[str, object]) -> str:
    """A hint naming the column ``name`` was probably meant to be, or ``""``."""
    candidates = [str(c) for c in available]
    same = [c for c in candidates if c.strip() == name.strip() and c != name]
    if same:
        return f"; did you mean {same[0]!r} (note the spaces)?"
    close = difflib.get_close_matches(name, candidates, n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


# ---------------------------------------------------------------------------------------------
# Readers: each returns (columns, constants) with columns as float arrays of one common length.

_DECIMAL_COMMA = re.compile(r"^\s*[-+]?\d+,\d+(?:[eE][-+]?\d+)?\s*$")
# Bytes of a CSV file looked at to recognise its format.
_HEAD_BYTES = 1 << 20


def _numeric_column(name: str, values: object, source: str) -> np.ndarray:
    try:
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        pass
    # Find the first value that is not a number, to show it.
    texts = [str(v) for v in np.asarray(values, dtype=object).ravel()]
    where = ""
    for row, text in enumerate(texts):
        try:
            float(text)
        except ValueError:
            # Row 0 of a table is line 2 of its file (after the header).
            where = f" (first such value {text!r} on line {row + 2})"
            break
    hint = ""
    if any(_DECIMAL_COMMA.match(t) for t in texts[:1000]):
        hint = (
            "; its values use a decimal comma: save the file with '.' as the decimal "
            "mark, e.g. pandas.read_csv(path, decimal=',').to_csv(new_path, index=False)"
        )
    raise DataError(f"{source}: column {name!r} is not numeric{where}{hint}") from None


def _csv_head(path: pathlib.Path) -> list[str]:
    """The first lines of a CSV file (up to 1 MiB, undecodable bytes replaced)."""
    with path.open("rb") as stream:
        data = stream.read(_HEAD_BYTES)
    return data.decode("utf-8-sig", errors="replace").splitlines()[:50]


def _fields(line: str) -> list[str]:
    return next(csv.reader([line]), [])


def _csv_layout_problem(lines: list[str], n_columns: int) -> str | None:
    """Why a CSV read with the defaults of pandas gave wrong columns, or None."""
    lines = [line for line in lines if line.strip()]
    if not lines:
        return None
    header, rows = lines[0], lines[1:]
    decimal_commas = any(re.search(r"\d,\d", row) for row in rows)
    comma_note = " and to use decimal commas (1,5)" if decimal_commas else ""
    fix = (
        "; save it with ',' separators and '.' decimals, e.g. pandas.read_csv(path, "
        f"sep={{sep!r}}{', decimal=' + repr(',') if decimal_commas else ''})"
        ".to_csv(new_path, index=False)"
    )
    for sep, what in ((";", "';'"), ("\t", "tabs")):
        if n_columns == 1 and sep in header:
            return (
                f"the file seems to be separated by {what} (header {header!r}){comma_note}, "
                "but CSV files are read with ',' as the separator" + fix.format(sep=sep)
            )
    width = len(_fields(header))
    if rows and len(_fields(rows[0])) > width:
        # More fields in the first row than in the header: pandas turns the extra
        # leading fields into an index and shifts every column, without a warning (a
        # later row of another length is a ParserError instead).
        row = rows[0]
        reason = (
            f"the header has {width} fields but line 2 has {len(_fields(row))} "
            f"({row[:60]!r})"
        )
        if decimal_commas:
            return (
                reason + "; the rows seem to use decimal commas, which the ',' separator "
                "splits in two: write the file with '.' as the decimal mark"
            )
        return reason + "; every row needs exactly one value per header name"
    return None


def _check_file_size(path: pathlib.Path) -> None:
    try:
        size = path.stat().st_size
    except OSError:
        return  # the reader reports a file it cannot open
    if size > MAX_FILE_BYTES:
        raise DataError(
            f"{path}: the file has {size / 2**30:.1f} GiB, more than the "
            f"{MAX_FILE_BYTES >> 30} GiB supported; split the record or keep fewer columns"
        )


def _out_of_memory(path: pathlib.Path) -> DataError:
    return DataError(f"{path}: the file's numbers do not fit in memory; split the record "
                     "or keep fewer columns")


def _read_csv(path: pathlib.Path) -> tuple[dict[str, object], dict[str, float]]:
    _check_file_size(path)
    import pandas as pd

    head = _csv_head(path)
    if head:
        header = _fields(head[0])
        if len(header) > MAX_COLUMNS:
            raise DataError(
                f"{path}: the file has {len(header)} columns; at most {MAX_COLUMNS} are "
                "supported"
            )
        counts = {name: header.count(name) for name in header if name}
        duplicates = [name for name, k in counts.items() if k > 1]
        if duplicates:
            # pandas would rename the second one to 'x.1' without a word.
            raise DataError(
                f"{path}: duplicate column name {duplicates[0]!r} in the header; give "
                "every column its own name"
            )
    try:
        frame = pd.read_csv(path)
    except MemoryError:
        raise _out_of_memory(path) from None
    except OSError as exc:
        if exc.errno == errno.ENOMEM:  # pandas' C reader reports it so
            raise _out_of_memory(path) from None
        raise
    except pd.errors.EmptyDataError:
        raise DataError(f"{path}: file is empty") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        problem = _csv_layout_problem(head, 0) if head else None
        detail = f"; {problem}" if problem else ""
        raise DataError(f"{path}: cannot parse as CSV ({exc}){detail}") from None
    problem = _csv_layout_problem(head, frame.shape[1])
    if problem is not None:
        raise DataError(f"{path}: {problem}")
    return _split_frame(frame, str(path))


def _split_frame(frame: pd.DataFrame, source: str) -> tuple[dict[str, object], dict[str, float]]:
    """Separate a table into columns and constants (value in row 0 only)."""
    columns: dict[str, object] = {}
    constants: dict[str, float] = {}
    n_rows = len(frame)
    for raw_name in frame.columns:
        name = str(raw_name)
        series = frame[raw_name]
        is_na = series.isna().to_numpy()
        # A trailing delimiter on every line makes pandas invent an empty "Unnamed: k" column.
        if name.startswith("Unnamed:") and is_na.all():
            continue
        # Benchmark CSVs (cascaded tanks) store scalars such as Ts in row 0 of an otherwise
        # empty column; treating it as a channel would fail the NaN check on row 1.
        if n_rows >= 2 and not is_na[0] and is_na[1:].all():
            value = _numeric_column(name, series.iloc[:1], source)[0]
            if math.isfinite(value):
                constants[name] = float(value)
                continue
        columns[name] = series
    return columns, constants


def _read_parquet(path: pathlib.Path) -> tuple[dict[str, object], dict[str, float]]:
    _check_file_size(path)
    try:
        import pyarrow  # noqa: F401  (pandas needs it as the parquet engine)
    except ImportError:
        raise DataError(
            f"{path}: reading Parquet files needs pyarrow; install it with "
            "`pip install hopfield-id[parquet]`"
        ) from None
    import pandas as pd

    try:
        frame = pd.read_parquet(path, engine="pyarrow")
    except MemoryError:
        raise _out_of_memory(path) from None
    except (OSError, ValueError) as exc:
        raise DataError(f"{path}: cannot read as Parquet ({exc})") from None
    return _split_frame(frame, str(path))


def _read_mat(
    path: pathlib.Path, wanted: set[str] | None
) -> tuple[dict[str, object], dict[str, float]]:
    _check_file_size(path)
    import scipy.io

    try:
        contents = scipy.io.loadmat(path)
    except MemoryError:
        raise _out_of_memory(path) from None
    except NotImplementedError:
        raise DataError(
            f"{path}: MATLAB v7.3 (HDF5) files are not supported; save with -v7 or convert"
        ) from None
    except (ValueError, OSError, TypeError) as exc:
        raise DataError(f"{path}: cannot read as a MAT-file ({exc})") from None
    columns: dict[str, object] = {}
    constants: dict[str, float] = {}
    for name, value in contents.items():
        if name.startswith("__"):
            continue  # loadmat's header, version and globals entries
        array = np.asarray(value)
        numeric = array.dtype.kind in "biuf"
        if numeric and array.size == 1:
            constants[name] = float(array.reshape(()))
            continue
        vector = np.squeeze(array)
        if numeric and vector.ndim == 1:
            columns[name] = vector.astype(float)
            continue
        if wanted is not None and name not in wanted:
            continue  # the caller did not ask for it, so its shape does not matter
        raise DataError(
            f"{path}: variable {name!r} (shape {array.shape}, dtype {array.dtype}) is neither "
            "a numeric vector nor a scalar; choose the other variables with channels=[...]"
        )
    return columns, constants


# ---------------------------------------------------------------------------------------------


def _check_options(
    nan_policy: str, resample: str | None, sample_period: float | None, sampling_rtol: float
) -> None:
    if nan_policy not in _NAN_POLICIES:
        raise SettingError(f"nan_policy must be one of {_NAN_POLICIES}, got {nan_policy!r}")
    if resample is not None and resample not in _RESAMPLE_METHODS:
        raise SettingError(f"resample must be None or one of {_RESAMPLE_METHODS}, got {resample!r}")
    if sample_period is not None and not (
        isinstance(sample_period, (int, float, np.floating, np.integer))
        and math.isfinite(sample_period)
        and sample_period > 0
    ):
        raise SettingError(f"sample_period must be a positive finite number, got {sample_period!r}")
    if not (math.isfinite(sampling_rtol) and sampling_rtol > 0):
        raise SettingError(f"sampling_rtol must be a positive finite number, got {sampling_rtol!r}")


def _apply_nan_policy(
    time: np.ndarray,
    time_name: str,
    columns: dict[str, np.ndarray],
    rows: np.ndarray,
    nan_policy: str,
    source: str,
    resample: str | None = None,
) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    """Return (time, columns, original row numbers) with only finite values left."""
    named = [(time_name, time), *columns.items()]
    keep = np.ones(time.size, dtype=bool)
    for _, values in named:
        keep &= np.isfinite(values)
    # Dropping a row between two kept ones leaves a gap in the time grid, which the
    # sampling check refuses unless the rows are resampled: the advice says both.
    kept = np.flatnonzero(keep)
    gap = kept.size > 0 and not keep[kept[0]:kept[-1] + 1].all()
    drop: tuple[str | Arg, ...] = (Arg("nan_policy", "drop"),)
    if gap and resample is None:
        drop += (" with ", Arg("resample", "linear"))
    if nan_policy == "drop":
        if not keep.any():
            raise DataError(f"{source}: ", Arg("nan_policy", "drop"), " removed every row")
        return time[keep], {n: v[keep] for n, v in columns.items()}, rows[keep]
    for name, values in named:
        bad = ~np.isfinite(values)
        if not bad.any():
            continue
        first = int(np.flatnonzero(bad)[0])
        where = f"index {first}" + (f" (t = {time[first]:.12g})" if name != time_name else "")
        if nan_policy == "error" or name == time_name:
            hint: tuple[str | Arg, ...] = (
                ("time values cannot be filled in; use ", *drop)
                if name == time_name
                else ("use ", Arg("nan_policy", "hold"), ", or ", *drop, ", to accept it")
            )
            raise DataError(
                f"{source}: channel {name!r} has a non-finite value ({float(values[first])}) at "
                f"{where}; ", *hint
            )
        if first == 0:
            raise DataError(
                f"{source}: channel {name!r} starts with a non-finite value at {where}; ",
                Arg("nan_policy", "hold"), " has no earlier value to hold (use ", *drop, ")"
            )
        # Zero-order hold: each bad sample takes the value of the last finite sample before it.
        last_good = np.maximum.accumulate(np.where(bad, 0, np.arange(values.size)))
        columns[name] = values[last_good]
    return time, columns, rows


def _resample_linear(
    time: np.ndarray, columns: dict[str, np.ndarray], period: float
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    # The tiny slack keeps the last sample when the span is an exact multiple of the period
    # up to rounding.
    n = math.floor((time[-1] - time[0]) / period * (1 + 1e-12) + 1e-9) + 1
    grid = time[0] + period * np.arange(n)
    return grid, {name: np.interp(grid, time, values) for name, values in columns.items()}


def column_names(path: str | pathlib.Path) -> tuple[str, ...]:
    """Names of the data columns of a ``.csv``, ``.parquet`` or ``.mat`` file (values are
    not validated; single-value columns, which become constants, are left out).

    Raises
    ------
    DataError
        Missing or unreadable file, unsupported suffix.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        raw, _ = _read_csv(path)
    elif suffix == ".parquet":
        raw, _ = _read_parquet(path)
    elif suffix == ".mat":
        raw, _ = _read_mat(path, None)
    else:
        raise DataError(
            f"{path}: unsupported file type {path.suffix!r}; use .csv, .parquet or .mat"
        )
    return tuple(raw)


def load_recording(
    path: str | pathlib.Path,
    *,
    time: str | None = "t",
    sample_period: float | None = None,
    nan_policy: NanPolicy = "error",
    channels: Sequence[str] | None = None,
    resample: Resample | None = None,
    sampling_rtol: float = SAMPLING_RTOL,
) -> Recording:
    """Load a recording from a ``.csv``, ``.parquet`` or ``.mat`` file and validate it.

    Parameters
    ----------
    path : str or pathlib.Path
        File to read; the suffix selects the reader (pandas for CSV and Parquet, the latter
        with pyarrow; `scipy.io.loadmat` for MAT-files, where ``(N, 1)`` columns are
        squeezed and ``(1, 1)`` scalars go to `Recording.constants`). In tables, a
        column filled only in its first row (like ``Ts`` in the cascaded tanks benchmark) is a
        constant too, and an empty ``Unnamed: k`` column left by trailing commas is ignored.
    time : str or None, default ``"t"``
        Name of the time column. ``None``, or a name absent from the file, means the file has
        no time axis: ``sample_period`` is then required and $t_k = k\\,T_s$.
    sample_period : float, optional
        $T_s$ in seconds. Required without a time column. With a time column it is
        checked against the measured period, or used as the grid step when resampling.
    nan_policy : {"error", "drop", "hold"}, default ``"error"``
        What to do with non-finite values in time or the selected channels: raise a
        [`DataError`][hopfield_id.errors.DataError] naming the channel and the first bad index and
        time; drop every
        row with a non-finite value (time is then checked again, so a gap needs
        ``resample``); or hold the last finite value (zero-order hold; a leading non-finite
        value is an error, and time itself cannot be held).
    channels : sequence of str, optional
        Channels to keep (default: all). Other columns are not validated.
    resample : {"linear"}, optional
        If the sampling is irregular (or disagrees with ``sample_period``), interpolate every
        channel linearly with `numpy.interp` onto $t_0 + k\\,T_s$, with
        $T_s$ = ``sample_period`` or else the median step. Without it, irregular
        sampling is an error.
    sampling_rtol : float, default 0.05
        Sampling is regular when $\\max_k |\\Delta t_k - \\operatorname{median}\\Delta t|$
        is at most ``sampling_rtol`` times the median step. The default accepts the
        timestamp jitter of real loggers (EMPS: 4e-5 of the step; software loggers and
        timestamps printed to four decimals at 1 kHz: several per cent) while catching
        dropped or duplicated samples (a deviation of 100 %); tighten it to check a
        synthetic grid. Jitter within the default moves estimates by about 2e-5
        (relative; manipulator, ±2.5 % uniform jitter, ``tests/test_estimate_cli.py``). With
        ``sample_period`` and a time column, the mean step must match ``sample_period``
        within `PERIOD_RTOL` (or ``sampling_rtol`` if smaller): a wrong period scales
        every estimate.

    Returns
    -------
    Recording
        Validated recording; ``source`` is the path.

    Raises
    ------
    DataError
        Unreadable or empty file, missing time column or channel, non-numeric data,
        non-increasing or irregular time, non-finite values (per ``nan_policy``), or pyarrow
        missing for Parquet (the message says ``pip install hopfield-id[parquet]``).
    SettingError
        An option is out of range (unknown ``nan_policy``, non-positive ``sample_period``...).

    Examples
    --------
    >>> from hopfield_id.data import data_path
    >>> tanks = load_recording(data_path("dataBenchmark.csv"), time=None, sample_period=4.0)
    >>> tanks.names, tanks.constants
    (('uEst', 'uVal', 'yEst', 'yVal'), {'Ts': 4.0})
    """
    _check_options(nan_policy, resample, sample_period, sampling_rtol)
    path = pathlib.Path(path)
    source = str(path)
    if not path.is_file():
        raise DataError(f"{source}: no such file")
    suffix = path.suffix.lower()
    if isinstance(channels, str):
        raise SettingError(f"channels must be a sequence of names, got the string {channels!r}")
    wanted = None if channels is None else {*channels, *([time] if time else [])}
    if suffix == ".csv":
        raw, constants = _read_csv(path)
    elif suffix == ".parquet":
        raw, constants = _read_parquet(path)
    elif suffix == ".mat":
        raw, constants = _read_mat(path, wanted)
    else:
        raise DataError(
            f"{source}: unsupported file type {path.suffix!r}; use .csv, .parquet or .mat"
        )

    if time is not None and time not in raw:
        if time in constants:
            raise DataError(f"{source}: time column {time!r} holds a single value")
        if sample_period is None:
            hint: tuple[str | Arg, ...] = ()
            if "Ts" in constants:
                ts = constants["Ts"]
                hint = (f"; the file stores Ts = {ts!r}, ", Arg("sample_period", ts, verb=True))
            raise DataError(
                f"{source}: no time column {time!r} (columns: {_names(raw)})"
                f"{_did_you_mean(time, raw)}; ",
                Arg("time", Placeholder("column", quoted=True), verb=True), ", or ",
                Arg("sample_period", Placeholder("Ts")), " for a file without a time column",
                *hint, argument="time"
            )
        time = None
    if time is None and sample_period is None:
        raise SettingError(f"{source}: without a time column, ", Arg("sample_period"),
                           " is required")

    names = [n for n in raw if n != time] if channels is None else list(channels)
    missing = [n for n in names if n not in raw]
    if missing:
        held = [n for n in missing if n in constants]
        if held:
            raise DataError(
                f"{source}: {', '.join(map(repr, held))} hold a single value (row 0 only) and "
                "are in Recording.constants, not channels"
            )
        available = [n for n in raw if n != time]
        raise DataError(
            f"{source}: no channel {', '.join(map(repr, missing))}; available channels: "
            f"{_names(available)}{_did_you_mean(missing[0], available)}"
        )
    if not names:
        raise DataError(f"{source}: no data channels")
    columns = {n: _numeric_column(n, raw[n], source) for n in names}
    n_rows = next(iter(columns.values())).size
    for n, values in columns.items():
        if values.ndim != 1 or values.size != n_rows:
            raise DataError(
                f"{source}: channel {n!r} has shape {values.shape}, expected ({n_rows},)"
            )
    if n_rows == 0:
        raise DataError(f"{source}: no samples")

    if time is not None:
        time_name = time
        t = _numeric_column(time, raw[time], source)
        if t.shape != (n_rows,):
            raise DataError(f"{source}: time {time!r} has shape {t.shape}, expected ({n_rows},)")
    else:
        assert sample_period is not None  # refused above without a time column
        time_name = "<time>"
        t = float(sample_period) * np.arange(n_rows)

    rows = np.arange(n_rows)
    t, columns, rows = _apply_nan_policy(t, time_name, columns, rows, nan_policy, source,
                                         resample)
    if t.size < 2:
        raise DataError(f"{source}: need at least two samples, got {t.size}")

    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise DataError(
            f"{source}: time must be strictly increasing; at index {rows[k]} t = {t[k]:.12g} "
            f"follows t = {t[k - 1]:.12g} (index {rows[k - 1]})"
        )
    if not np.all(np.isfinite(steps)):
        k = int(np.flatnonzero(~np.isfinite(steps))[0]) + 1
        raise DataError(f"{source}: the time step from index {rows[k - 1]} to {rows[k]} "
                        f"(t = {t[k - 1]:.12g} to {t[k]:.12g}) exceeds the float range; "
                        "check the time column and its unit")
    median = float(np.median(steps))
    deviation = np.abs(steps - median)
    worst = int(np.argmax(deviation))
    # Written as "not within", so that a NaN (an arithmetic failure) is refused too.
    irregular = not deviation[worst] <= sampling_rtol * median
    mismatch = False
    if sample_period is not None and time is not None:
        measured = (t[-1] - t[0]) / (t.size - 1)
        tol = min(sampling_rtol, PERIOD_RTOL)
        mismatch = not abs(measured - sample_period) <= tol * sample_period
    if irregular or mismatch:
        if resample is None:
            if irregular:
                raise DataError(
                    f"{source}: irregular sampling; the step from index {rows[worst]} to "
                    f"{rows[worst + 1]} is {steps[worst]:.12g} s, off the median step "
                    f"{median:.12g} s by {deviation[worst]:.12g} s (relative "
                    f"{deviation[worst] / median:.3g} > ", Arg("sampling_rtol", sampling_rtol),
                    "); ", Arg("resample", "linear", verb=True), " to interpolate",
                    argument="resample"
                )
            raise DataError(
                f"{source}: time column gives a sample period of {measured:.12g} s but ",
                Arg("sample_period", sample_period), "; ",
                Arg("resample", "linear", verb=True), " to interpolate", argument="resample"
            )
        t, columns = _resample_linear(t, columns, sample_period or median)
    return Recording(time=t, channels=columns, source=source, constants=constants)
