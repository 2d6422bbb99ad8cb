r"""Measured joint logs of a robot arm: positions, velocities and torques with their own clock.

A robot records $(t_k, q_k, \dot q_k, \tau_k)$ per joint, usually at about a fixed
rate but with jitter, gaps and rows read twice. [`JointLog`][hopfield_id.data.joint_logs.JointLog]
keeps the record as it
was taken (time stamps included, irregular or not) and derives what identification needs:

* [`JointLog.accelerations`][hopfield_id.data.joint_logs.JointLog.accelerations] -- $\ddot q$ from
  the logged velocity by a zero-phase
  Butterworth low-pass and a central difference, on a uniform grid laid over the record's
  own time stamps;
* [`JointLog.without_stale_rows`][hopfield_id.data.joint_logs.JointLog.without_stale_rows] -- the
  record without rows that repeat the previous
  row exactly (a logger re-reading a state it already had);
* [`JointLog.split`][hopfield_id.data.joint_logs.JointLog.split] -- the identification / validation
  split by row count.

Readers:

* [`read_joint_text_log`][hopfield_id.data.joint_logs.read_joint_text_log] -- the one-value-per-line
  text files of Gaz et al. (2019):
  ``*_time.txt``, ``*_positions.txt``, ``*_velocity.txt``, ``*_torques.txt``;
* [`read_joint_csv`][hopfield_id.data.joint_logs.read_joint_csv] -- a CSV with a time column and one
  column per joint and signal;
* [`read_joint_bag`][hopfield_id.data.joint_logs.read_joint_bag] -- a ROS 2 bag of
  ``sensor_msgs/msg/JointState`` (read with the
  ``rosbags`` package, no ROS installation needed);
  [`write_joint_bag`][hopfield_id.data.joint_logs.write_joint_bag] writes one.
"""

from __future__ import annotations

import math
import os
import pathlib
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..errors import DataError, SettingError
from .derivatives import butterworth_derivatives
from .recordings import MAX_COLUMNS, _csv_head, _csv_layout_problem, _fields

__all__ = [
    "MAX_LOG_BYTES",
    "JointLog",
    "read_joint_bag",
    "read_joint_csv",
    "read_joint_text_log",
    "write_joint_bag",
]

#: Largest log file read (bytes): about 10⁷ samples of a 7-joint arm in text form. A bigger
#: file is refused before it is parsed, so a wrong path cannot exhaust memory.
MAX_LOG_BYTES = 2 * 1024**3

SIGNALS = ("q", "dq", "tau")


def _frozen(values: object, what: str, source: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        raw = np.asarray(values)
        # NumPy would read True as 1.0 and "1.5" as 1.5, and drop an imaginary part.
        if raw.dtype.kind in "bUSczmMV":
            raise TypeError
        array = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"{source}: {what} must be real numbers") from None
    if array.shape != shape:
        raise DataError(f"{source}: {what} has shape {array.shape}, expected {shape}")
    bad = ~np.isfinite(array)
    if bad.any():
        k = int(np.argwhere(bad)[0][0])
        raise DataError(f"{source}: {what} is not finite at row {k}")
    array.flags.writeable = False
    return array


@dataclass(frozen=True)
class JointLog:
    r"""A measured joint record: time stamps, positions, velocities and torques.

    Parameters
    ----------
    time : array_like, shape (N,)
        Time stamps $t_k$ in seconds, finite and non-decreasing (irregular steps are
        the record's own; equal stamps are kept, e.g. a state read twice).
    q, dq, tau : array_like, shape (N, n)
        Joint positions [rad or m], velocities [rad/s or m/s] and torques [N m or N], in
        the sign convention $\tau = M(q)\ddot q + c(q,\dot q) + g(q) + \tau_f(\dot q)$.
    joint_names : sequence of str
        The ``n`` joint names, in the order of the columns.
    source : str
        Where the record came from (for messages).

    Notes
    -----
    Arrays are copied and made read-only.
    """

    time: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    joint_names: tuple[str, ...]
    source: str = "joint log"

    def __post_init__(self) -> None:
        source = str(self.source)
        object.__setattr__(self, "source", source)
        if isinstance(self.joint_names, str) or not isinstance(self.joint_names, Sequence):
            raise DataError(f"{source}: joint_names must be a sequence of names, e.g. "
                            f"('joint1', 'joint2'), got {self.joint_names!r}")
        names = tuple(str(n) for n in self.joint_names)
        if not names or len(set(names)) != len(names):
            raise DataError(f"{source}: joint_names must be distinct names, got {names}")
        object.__setattr__(self, "joint_names", names)
        shape = np.shape(self.time)
        if len(shape) != 1:
            raise DataError(f"{source}: time must be one stamp per row, shape (N,), got "
                            f"shape {shape}")
        t = _frozen(self.time, "time", source, shape)
        n_rows, n = t.size, len(names)
        if n_rows < 2:
            raise DataError(f"{source}: a joint log needs at least 2 rows, got {n_rows}")
        object.__setattr__(self, "time", _frozen(t, "time", source, (n_rows,)))
        for name in SIGNALS:
            object.__setattr__(self, name, _frozen(getattr(self, name), name, source,
                                                   (n_rows, n)))
        steps = np.diff(self.time)
        if np.any(steps < 0):
            k = int(np.flatnonzero(steps < 0)[0]) + 1
            raise DataError(
                f"{source}: time stamps go backwards at row {k} ({self.time[k]:.9g} s after "
                f"{self.time[k - 1]:.9g} s); sort the log by time first"
            )
        if self.time[-1] <= self.time[0]:
            raise DataError(f"{source}: the time stamps do not advance")

    # -- shape -----------------------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        """Number of rows $N$."""
        return int(self.time.size)

    @property
    def n_joints(self) -> int:
        """Number of joints $n$."""
        return len(self.joint_names)

    def __len__(self) -> int:
        return self.n_samples

    def sample_steps(self) -> dict[str, float]:
        """Statistics of the time steps [s]: ``min``, ``median``, ``mean``, ``max``, ``std``."""
        d = np.diff(self.time)
        return {"min": float(d.min()), "median": float(np.median(d)), "mean": float(d.mean()),
                "max": float(d.max()), "std": float(d.std())}

    # -- derived signals ----------------------------------------------------------------------
    def stale_rows(self) -> np.ndarray:
        """Boolean mask of rows equal to the previous row in every joint's q, q̇ and τ."""
        same = np.ones(self.n_samples - 1, dtype=bool)
        for name in SIGNALS:
            x = getattr(self, name)
            same &= np.all(x[1:] == x[:-1], axis=1)
        return np.concatenate(([False], same))

    def without_stale_rows(self) -> JointLog:
        """The log without the rows that
        [`stale_rows`][hopfield_id.data.joint_logs.JointLog.stale_rows] marks."""
        return self.rows(~self.stale_rows())

    def rows(self, index: np.ndarray | slice) -> JointLog:
        """The log restricted to ``index`` (a slice, integer indices or a boolean mask)."""
        try:
            time = self.time[index]
        except IndexError as exc:
            raise SettingError(f"index: {exc}; give a slice, integer indices in "
                               f"[0, {self.n_samples}) or a boolean mask of {self.n_samples} "
                               "rows") from None
        return JointLog(time, self.q[index], self.dq[index], self.tau[index],
                        self.joint_names, self.source)

    def split(self, fraction: float) -> tuple[JointLog, JointLog]:
        """The first ``fraction`` of the rows and the rest (identification, validation)."""
        if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not (
                0 < fraction < 1):
            raise SettingError(f"fraction must be a number in (0, 1), got {fraction!r}")
        k = int(fraction * self.n_samples)
        if k < 2 or self.n_samples - k < 2:
            raise SettingError(
                f"fraction={fraction} leaves fewer than 2 rows on one side of {self.n_samples}")
        return self.rows(slice(0, k)), self.rows(slice(k, None))

    def accelerations(self, *, cutoff: float = 10.0, order: int = 4,
                      grid_step: float | None = None) -> np.ndarray:
        r"""Joint accelerations $\ddot q$ from the logged velocity.

        The velocity is interpolated linearly onto a uniform grid of step
        $h$ over $[t_0, t_{N-1}]$ (default $h$ the median logged step, so
        the filter's cut-off means what it says despite jitter), low-passed by a zero-phase
        Butterworth filter of ``order`` and cut-off ``cutoff`` (forward and backward,
        [`hopfield_id.data.butterworth_derivatives`][]), differentiated by central
        differences on the grid and interpolated back to the logged stamps:

        $$
        \ddot q(t_k) = \mathcal I_{t_k}\Big[\frac{\bar v_{i+1} - \bar v_{i-1}}{2h}\Big],
        \qquad \bar v = \mathrm{filtfilt}\big(B, \mathcal I_{\text{grid}}[\dot q]\big).
        $$

        Parameters
        ----------
        cutoff : float, default 10.0
            Cut-off in hertz. On the Panda record of Gaz et al. (2019) 5–10 Hz give the
            lowest validation torque error; 2 Hz and 20 Hz are worse (``docs/real-robot.md``).
        order : int, default 4
            Butterworth order.
        grid_step : float, optional
            Grid step $h$ in seconds (default: the median logged step).

        Returns
        -------
        numpy.ndarray, shape (N, n)
        """
        h = float(np.median(np.diff(self.time))) if grid_step is None else grid_step
        if (isinstance(h, bool) or not isinstance(h, (int, float, np.integer, np.floating))
                or not math.isfinite(h) or h <= 0):
            raise SettingError(f"grid_step must be a positive number of seconds, got {h!r}")
        h = float(h)
        span = self.time[-1] - self.time[0]
        ratio = span / h
        count = math.floor(ratio) + 1 if math.isfinite(ratio) else math.inf
        if count > 50 * self.n_samples + 1000:
            raise SettingError(
                f"grid_step={h:g} s makes {count} grid points for {self.n_samples} rows; "
                "give a grid_step near the logged step")
        try:
            grid = self.time[0] + h * np.arange(count)
            v = np.column_stack([np.interp(grid, self.time, self.dq[:, j])
                                 for j in range(self.n_joints)])
            _, a_grid = butterworth_derivatives(v, h, cutoff=cutoff, order=order,
                                                n_derivatives=1, axis=0)
            out = np.column_stack([np.interp(self.time, grid, a_grid[:, j])
                                   for j in range(self.n_joints)])
        except MemoryError:
            gap = float(np.max(np.diff(self.time)))
            raise DataError(
                f"{self.source}: the uniform grid of {count} points x {self.n_joints} joints "
                f"(step {h:.3g} s; the largest gap between rows is {gap:.3g} s) does not fit "
                "in memory; split the log at its gaps (rows()) or give a larger grid_step"
            ) from None
        if not np.all(np.isfinite(out)):
            raise DataError(
                f"{self.source}: the accelerations overflow the float range (grid step "
                f"{h:.3g} s, largest velocity {np.max(np.abs(self.dq)):.3g}); give the time "
                "stamps in seconds and the velocities in units of moderate size")
        return out

    def to_pandas(self) -> pd.DataFrame:
        """One row per sample: ``t``, then ``q_<joint>``, ``dq_<joint>``, ``tau_<joint>``."""
        data: dict[str, np.ndarray] = {"t": self.time}
        for name in SIGNALS:
            x = getattr(self, name)
            for j, joint in enumerate(self.joint_names):
                data[f"{name}_{joint}"] = x[:, j]
        return pd.DataFrame(data)


def _path(value: object, what: str) -> pathlib.Path:
    if not isinstance(value, (str, os.PathLike)):
        raise SettingError(f"{what} must be a path (str or pathlib.Path), got {value!r}")
    return pathlib.Path(value)


def _out_of_memory(path: pathlib.Path) -> DataError:
    return DataError(f"{str(path)!r}: the file's numbers do not fit in memory; split the "
                     "record into shorter files")


def _check_file(path: pathlib.Path, what: str) -> pathlib.Path:
    if not path.is_file():
        raise DataError(f"{what}: {str(path)!r} is not a file")
    size = path.stat().st_size
    if size > MAX_LOG_BYTES:
        raise DataError(f"{what}: {str(path)!r} is {size} bytes, above the limit of "
                        f"{MAX_LOG_BYTES} bytes for a joint log")
    return path


def _loadtxt(path: pathlib.Path) -> np.ndarray:
    try:
        with warnings.catch_warnings():
            # an empty file is reported below, in one line, not as a warning first
            warnings.simplefilter("ignore", UserWarning)
            values = np.loadtxt(path, dtype=float, ndmin=1)
    except MemoryError:
        raise _out_of_memory(path) from None
    except ValueError as exc:
        raise DataError(f"{str(path)!r}: not one number per line ({exc})") from None
    if values.size == 0:
        raise DataError(f"{str(path)!r}: the file holds no numbers")
    if values.ndim != 1:
        raise DataError(f"{str(path)!r}: {values.shape[1]} numbers per line; the layout is "
                        "one number per line (row k of joint j on line n*k + j)")
    return values


def read_joint_text_log(folder: str | pathlib.Path, *, prefix: str = "exciting_traj",
                        joint_names: Sequence[str] | None = None) -> JointLog:
    """Read the text layout of Gaz et al. (2019): one value per line, sample-major.

    The folder holds ``<prefix>_time.txt`` (N lines) and ``<prefix>_positions.txt``,
    ``<prefix>_velocity.txt``, ``<prefix>_torques.txt`` (N·n lines each: row k is lines
    n·k+1 … n·k+n, joints 1…n).

    Parameters
    ----------
    folder : str or Path
        The folder of the four files.
    prefix : str, default "exciting_traj"
        Their common prefix.
    joint_names : sequence of str, optional
        Names of the n joints (default ``joint1`` … ``jointn``).

    Returns
    -------
    JointLog
    """
    folder = _path(folder, "folder")
    if not folder.is_dir():
        raise DataError(f"folder: {str(folder)!r} is not a folder")
    if not isinstance(prefix, str):
        raise SettingError(f"prefix must be a string, got {prefix!r}")
    if joint_names is not None and (isinstance(joint_names, str)
                                    or not isinstance(joint_names, Sequence)):
        raise SettingError(f"joint_names must be a sequence of names, got {joint_names!r}")
    files = {k: _check_file(folder / f"{prefix}_{k}.txt", "read_joint_text_log")
             for k in ("time", "positions", "velocity", "torques")}
    t = _loadtxt(files["time"])
    values = {k: _loadtxt(files[k]) for k in ("positions", "velocity", "torques")}
    n_rows = t.size
    sizes = {v.size for v in values.values()}
    if len(sizes) != 1 or next(iter(sizes)) % n_rows:
        raise DataError(
            f"{str(folder)!r}: the signal files hold {sorted(sizes)} values, not one common "
            f"multiple of the {n_rows} time stamps")
    n = next(iter(sizes)) // n_rows
    names = tuple(joint_names) if joint_names is not None else tuple(
        f"joint{j + 1}" for j in range(n))
    if len(names) != n:
        raise SettingError(f"joint_names has {len(names)} names, the files hold {n} joints")
    return JointLog(t, values["positions"].reshape(n_rows, n),
                    values["velocity"].reshape(n_rows, n),
                    values["torques"].reshape(n_rows, n), names, str(folder))


def read_joint_csv(path: str | pathlib.Path, *, time: str = "t") -> JointLog:
    """Read a CSV with a time column and columns ``q_<joint>``, ``dq_<joint>``, ``tau_<joint>``.

    The layout is the one [`JointLog.to_pandas`][hopfield_id.data.joint_logs.JointLog.to_pandas]
    writes: the joints are the names after
    ``q_``, in column order, and each needs its ``dq_`` and ``tau_`` column.

    Parameters
    ----------
    path : str or Path
        The CSV file.
    time : str, default "t"
        Name of the time column, in seconds.
    """
    path = _check_file(_path(path, "path"), "read_joint_csv")
    if not isinstance(time, str):
        raise SettingError(f"time must be the name of the time column, got {time!r}")
    head = _csv_head(path)
    header = _fields(head[0]) if head else []
    if len(header) > MAX_COLUMNS:
        raise DataError(f"{str(path)!r}: the header has more than {MAX_COLUMNS} columns "
                        f"({len(header)} counted); at most {MAX_COLUMNS} are read")
    seen: set[str] = set()
    for name in header:
        if name in seen:
            # pandas would rename the second one 'x.1' and the log would use the first
            raise DataError(f"{str(path)!r}: duplicate column name {name!r} in the header; "
                            "give every column its own name")
        seen.add(name)
    try:
        # compression=None: a file is read as the text it holds, whatever its suffix says
        frame = pd.read_csv(path, compression=None)
    except MemoryError:
        raise _out_of_memory(path) from None
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        detail = " ".join(str(exc).split())  # pandas' messages span lines
        raise DataError(f"{str(path)!r}: not a CSV file ({detail})") from None
    problem = _csv_layout_problem(head, frame.shape[1])
    if problem is not None:
        raise DataError(f"{str(path)!r}: {problem}")
    if len(frame) < 2:
        raise DataError(f"{str(path)!r}: {len(frame)} data row(s); a joint log needs at least "
                        "2")
    columns = [str(c) for c in frame.columns]
    shown = ", ".join(columns[:20]) + (f", ... ({len(columns)} in all)" if len(columns) > 20
                                       else "")
    if time not in columns:
        raise DataError(f"{str(path)!r}: no time column {time!r}; columns: {shown}")
    joints = [c[2:] for c in columns if c.startswith("q_")]
    if not joints:
        raise DataError(f"{str(path)!r}: no q_<joint> column; columns: {shown}")
    present = set(columns)
    missing = [f"{s}_{j}" for j in joints for s in ("dq", "tau") if f"{s}_{j}" not in present]
    if missing:
        raise DataError(f"{str(path)!r}: missing column(s) {', '.join(missing[:10])}")
    wanted = [time, *(f"{s}_{j}" for s in SIGNALS for j in joints)]
    kinds = {c: frame[c].dtype.kind for c in wanted}
    wrong = [c for c in wanted if kinds[c] not in "iuf"]
    if wrong:
        c = wrong[0]
        what = "true/false values" if kinds[c] == "b" else "values that are not numbers"
        raise DataError(f"{str(path)!r}: column {c!r} holds {what}; every column must hold "
                        "numbers")
    arrays = {s: frame[[f"{s}_{j}" for j in joints]].to_numpy(dtype=float) for s in SIGNALS}
    t = frame[time].to_numpy(dtype=float)
    return JointLog(t, arrays["q"], arrays["dq"], arrays["tau"], tuple(joints), str(path))


def _typestore():
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise SettingError(
            "reading ROS 2 bags needs the rosbags package: pip install 'hopfield-id[robots]'"
        ) from None
    return get_typestore(Stores.ROS2_HUMBLE)


def read_joint_bag(path: str | pathlib.Path, *, topic: str | None = None,
                   joints: Sequence[str] | None = None) -> JointLog:
    """Read ``sensor_msgs/msg/JointState`` messages from a ROS 2 bag.

    Time is the message header's stamp (the time the state was measured), or the bag's
    receive time where the header stamp is zero. Joints are matched by name in every
    message, so messages may list them in any order; messages that lack a requested joint
    or one of position, velocity and effort for it are refused.

    Parameters
    ----------
    path : str or Path
        The bag folder (with ``metadata.yaml``) or its storage file.
    topic : str, optional
        The JointState topic (default: the only one in the bag).
    joints : sequence of str, optional
        Joint names to keep, in this order (default: the names of the first message).
    """
    path = _path(path, "path")
    if not path.exists():
        raise DataError(f"read_joint_bag: {str(path)!r} does not exist")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise DataError(f"read_joint_bag: {str(path)!r} is a folder without metadata.yaml, "
                        "not a ROS 2 bag; give the bag's folder or its storage file")
    if joints is not None and (isinstance(joints, str) or not isinstance(joints, Sequence)):
        raise SettingError(f"joints must be a sequence of joint names, got {joints!r}")
    if path.is_file():
        with path.open("rb") as stream:
            magic = stream.read(13)
        # rosbags' ROS 1 reader allocates what a damaged record header declares (up to 4 GB)
        if magic.startswith(b"#ROSBAG"):
            raise DataError(f"read_joint_bag: {str(path)!r} is a ROS 1 bag; convert it to a "
                            "ROS 2 bag first (rosbags-convert)")
    store = _typestore()
    from rosbags.highlevel import AnyReader, AnyReaderError

    kind = "sensor_msgs/msg/JointState"
    rows: list[tuple[float, list[float], list[float], list[float]]] = []
    names: tuple[str, ...] | None = tuple(joints) if joints is not None else None
    try:
        with AnyReader([path], default_typestore=store) as reader:
            conns = [c for c in reader.connections if c.msgtype == kind]
            topics = sorted({c.topic for c in conns})
            if topic is None:
                if len(topics) != 1:
                    raise DataError(
                        f"{str(path)!r}: {len(topics)} {kind} topics ({', '.join(topics)}); "
                        "give topic=")
                topic = topics[0]
            elif topic not in topics:
                raise DataError(f"{str(path)!r}: no {kind} topic {topic!r}; topics: "
                                f"{', '.join(topics) or 'none'}")
            chosen = [c for c in conns if c.topic == topic]
            for conn, stamp, raw in reader.messages(connections=chosen):
                msg = reader.deserialize(raw, conn.msgtype)
                t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
                t = t if t > 0 else 1e-9 * stamp
                if names is None:
                    names = tuple(msg.name)
                where = {n: i for i, n in enumerate(msg.name)}
                try:
                    idx = [where[n] for n in names]
                except KeyError as exc:
                    raise DataError(f"{str(path)!r}: a message at t = {t:.9g} s has no joint "
                                    f"{exc.args[0]!r}") from None
                parts = []
                for field_name in ("position", "velocity", "effort"):
                    values = np.asarray(getattr(msg, field_name), dtype=float)
                    if values.size != len(msg.name):
                        raise DataError(
                            f"{str(path)!r}: a message at t = {t:.9g} s has {values.size} "
                            f"{field_name} values for {len(msg.name)} joints")
                    parts.append(values[idx].tolist())
                rows.append((t, *parts))
    except AnyReaderError as exc:
        raise DataError(f"{str(path)!r}: not a readable ROS 2 bag ({exc})") from None
    except MemoryError:
        raise DataError(f"{str(path)!r}: the bag's records do not fit in memory (a damaged "
                        "file declares sizes it does not hold, or the bag is too large)") from None
    if not rows or names is None:
        raise DataError(f"{str(path)!r}: no {kind} message on {topic!r}")
    rows.sort(key=lambda r: r[0])
    t = np.array([r[0] for r in rows])
    return JointLog(t, np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
                    np.array([r[3] for r in rows]), names, str(path))


def write_joint_bag(log: JointLog, path: str | pathlib.Path, *,
                    topic: str = "/joint_states") -> pathlib.Path:
    """Write ``log`` as ``sensor_msgs/msg/JointState`` messages to a new ROS 2 bag folder.

    Header stamps and receive times are the log's time stamps (rounded to nanoseconds).
    The folder must not exist yet.
    """
    if not isinstance(log, JointLog):
        raise SettingError(f"log must be a JointLog, got {type(log).__name__}")
    if not isinstance(topic, str) or not topic.strip() or topic != topic.strip():
        raise SettingError(f"topic must be a non-empty ROS topic name such as "
                           f"'/joint_states', got {topic!r}")
    path = _path(path, "path")
    if path.exists() or path.is_symlink():
        raise DataError(f"write_joint_bag: {str(path)!r} exists; give a new folder")
    # Header stamps hold int32 seconds and the receive time int64 nanoseconds.
    if not (-(2.0**31) <= log.time[0] and log.time[-1] < 2.0**31):
        raise DataError(f"write_joint_bag: the log's time stamps [{log.time[0]:.9g}, "
                        f"{log.time[-1]:.9g}] s do not fit a ROS time (int32 seconds); "
                        "shift them to start near 0")
    store = _typestore()
    from rosbags.rosbag2 import Writer

    JointState = store.types["sensor_msgs/msg/JointState"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    with Writer(path, version=8) as writer:
        conn = writer.add_connection(topic, JointState.__msgtype__, typestore=store)
        for k in range(log.n_samples):
            ns = round(log.time[k] * 1e9)
            msg = JointState(
                header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                name=list(log.joint_names), position=log.q[k].copy(),
                velocity=log.dq[k].copy(), effort=log.tau[k].copy())
            writer.write(conn, ns, store.serialize_cdr(msg, JointState.__msgtype__))
    return path
