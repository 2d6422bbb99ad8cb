r"""Robot files and named robots, and recorded robot data, read as records of a robot model.

A [`RobotModel`][hopfield_id.robots.RobotModel] has the regression interface of a gray-box model
(``parameters``, ``box``, ``signals``, ``linear_regression().samples(Z)``), so the package's
regression estimators, [`replay`][hopfield_id.simulation.replay],
[`diagnose`][hopfield_id.studies.diagnostics.diagnose],
[`validate`][hopfield_id.studies.validation.validate]
and [`OnlineEstimator`][hopfield_id.simulation.OnlineEstimator] take it as they are. This module
reads
what is robot specific:

* robot files ([`load_robot_file`][hopfield_id.data.robot_files.load_robot_file]) and named robots
  (``robot:panda``), resolved by
  [`resolve_robot`][hopfield_id.data.robot_files.resolve_robot], which is what ``hopfield-id
  estimate`` calls for a robot;
* [`robot_record_from_file`][hopfield_id.data.robot_files.robot_record_from_file] — a recorded
  CSV/Parquet/MAT file of joint positions,
  velocities, accelerations and torques as a record of a robot model.

The record of a *simulated* run is `hopfield_id.simulation.robot_plant.robot_record`;
both weight the joints' equations the same way
([`torque_scale_of`][hopfield_id.data.robot_files.torque_scale_of],
[`weighted`][hopfield_id.data.robot_files.weighted]).

**Robot files** are TOML with a ``[robot]`` table (unknown keys are refused with the file and
line, and a suggestion)::

    [robot]
    example = "panda"          # an example-robot-data robot; or urdf = "arm.urdf"
    # variant = "panda"        # example-robot-data file name without .urdf
    joints = ["panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4",
              "panda_joint5", "panda_joint6", "panda_joint7"]   # the others are locked
    margin = 0.5               # relative box margin (required)
    friction = ["viscous", "coulomb", "offset"]
    # locked = {panda_finger_joint1 = 0.02}
    # identification_states = 200
    # seed = 0
    # name = "panda"

    [robot.friction_bounds]    # replace the friction boxes (scalars or one per joint)
    viscous = [0.0, 2.0]
    coulomb = [0.0, 2.0]
    offset = [-1.0, 1.0]

    [robot.payload]            # a payload slot: mass <= 3 kg within 0.2 m of the last joint
    mass = 3.0
    radius = 0.2

    [channels]                 # model signal = file column (optional)
    tau1 = "joint1_torque"

``urdf`` is relative to the robot file. Named robots (`ROBOTS`, ``robot:<name>`` on
the command line) are the same specifications built in; ``robot:panda`` is the model of
``hopfield-id example panda``.
"""

from __future__ import annotations

import difflib
import functools
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..data.assemble import TIME_UNITS, DerivativeSettings, record_from_file
from ..data.derivatives import butterworth_derivatives, savgol_derivatives
from ..data.record import Record
from ..data.recordings import (
    SAMPLING_RTOL,
    NanPolicy,
    Resample,
    column_names,
    load_recording,
)
from ..errors import Arg, DataError, HopfieldIDError, ModelFileError, SettingError
from ..model.graybox import GrayBoxModel, RegressionSamples
from ..model.tomlfile import MAX_FILE_BYTES, load_toml, parse_toml, read_toml_text

if TYPE_CHECKING:  # the robots layer needs Pinocchio, an optional extra: imported on use
    from ..robots import RobotModel

__all__ = ["ROBOTS", "ROBOT_PREFIX", "RobotFile", "RobotSpec", "is_robot_reference",
           "load_robot_file", "model_record_from_file", "resolve_robot",
           "robot_record_from_file", "robot_spec_from_toml_text"]

#: Prefix of a named robot on the command line (``robot:panda``).
ROBOT_PREFIX = "robot:"

_ROBOT_KEYS = ("example", "variant", "urdf", "joints", "locked", "margin", "friction",
               "friction_bounds", "payload", "identification_states", "seed", "name")
_TOP_KEYS = ("robot", "channels")
_PAYLOAD_KEYS = ("mass", "radius")
_FRICTION_BOUND_KEYS = ("viscous", "coulomb", "offset")
#: A line that opens the ``[robot]`` table or sets a ``robot`` key (for files that the
#: TOML reader refuses, see ``is_robot_reference``).
_ROBOT_LINE = re.compile(r"^[ \t]*(\[[ \t]*robot[ \t]*[\].]|robot[ \t]*[.=])", re.MULTILINE)


@dataclass(frozen=True)
class RobotSpec:
    """What a robot model is built from: the settings of
    [`RobotModel.from_urdf`][hopfield_id.robots.RobotModel.from_urdf] and where the
    URDF comes from. Hashable, so equal specifications share one built model
    ([`build`][hopfield_id.data.robot_files.RobotSpec.build] is cached: building the Panda's base
    parameters takes seconds).

    Attributes
    ----------
    margin : float
        Relative box margin.
    example, variant : str, optional
        An example-robot-data robot (and file variant).
    urdf : str, optional
        A URDF path (absolute, or relative to the working directory).
    joints : tuple of str, optional
        Joints kept (the others locked).
    locked : tuple of (str, float)
        Positions of locked joints.
    friction : tuple of str
        Friction kinds.
    friction_bounds : tuple of (kind, lower, upper)
        Friction boxes; bounds are floats or tuples of one float per joint.
    payload : tuple of (mass, radius), optional
        A payload slot ([`PayloadBounds`][hopfield_id.robots.PayloadBounds]).
    identification_states : int, optional
    seed : int
    name : str, optional
    """

    margin: float
    example: str | None = None
    variant: str | None = None
    urdf: str | None = None
    joints: tuple[str, ...] | None = None
    locked: tuple[tuple[str, float], ...] = ()
    friction: tuple[str, ...] = ("viscous", "coulomb", "offset")
    friction_bounds: tuple[tuple[str, Any, Any], ...] = ()
    payload: tuple[float, float] | None = None
    identification_states: int | None = None
    seed: int = 0
    name: str | None = None

    def __post_init__(self) -> None:
        if (self.example is None) == (self.urdf is None):
            raise SettingError("a robot needs exactly one of example (an example-robot-data "
                               "name) and urdf (a file path)")
        if self.variant is not None and self.example is None:
            raise SettingError("variant applies to example robots only; remove it or give "
                               "example")

    def urdf_path(self) -> Path:
        """The URDF file this specification names."""
        from ..robots import example_robot_urdf

        if self.example is not None:
            return example_robot_urdf(self.example, self.variant)
        assert self.urdf is not None
        return Path(self.urdf)

    def build(self) -> RobotModel:
        """The robot model (cached per specification)."""
        return _build(self)

    def describe(self) -> dict[str, Any]:
        """JSON-serialisable settings."""
        return {
            "example": self.example, "variant": self.variant, "urdf": self.urdf,
            "joints": None if self.joints is None else list(self.joints),
            "locked": dict(self.locked), "margin": self.margin,
            "friction": list(self.friction),
            "friction_bounds": {k: [_jsonable(lo), _jsonable(hi)]
                                for k, lo, hi in self.friction_bounds},
            "payload": None if self.payload is None else dict(zip(_PAYLOAD_KEYS, self.payload,
                                                                  strict=True)),
            "identification_states": self.identification_states, "seed": self.seed,
            "name": self.name,
        }


def _jsonable(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


@functools.lru_cache(maxsize=8)
def _build(spec: RobotSpec) -> RobotModel:
    from ..robots import PayloadBounds, RobotModel

    return RobotModel.from_urdf(
        spec.urdf_path(), margin=spec.margin, joints=spec.joints,
        locked_configuration=dict(spec.locked) or None, friction=spec.friction,
        payload=None if spec.payload is None else PayloadBounds(*spec.payload),
        friction_bounds={k: (lo, hi) for k, lo, hi in spec.friction_bounds} or None,
        identification_states=spec.identification_states, seed=spec.seed, name=spec.name)


#: Named robots (``robot:<name>``). ``panda``: the Franka Panda of example-robot-data with
#: its 7 arm joints (fingers locked at 0 and merged into link 7), viscous, Coulomb and
#: offset friction in explicit boxes (the URDF's friction values are placeholders), a
#: payload slot of up to 3 kg within 0.2 m of the last joint, margin 0.5.
ROBOTS: dict[str, RobotSpec] = {
    "panda": RobotSpec(
        example="panda", joints=tuple(f"panda_joint{i}" for i in range(1, 8)), margin=0.5,
        friction=("viscous", "coulomb", "offset"),
        friction_bounds=(("viscous", 0.0, 2.0), ("coulomb", 0.0, 2.0), ("offset", -1.0, 1.0)),
        payload=(3.0, 0.2)),
}


@dataclass(frozen=True)
class RobotFile:
    """A resolved robot: the model, the channel map of its data files, and its origin.

    Attributes
    ----------
    model : RobotModel
    spec : RobotSpec
    channels : dict of str to str
        Model signal -> data-file column (a robot file's ``[channels]``).
    source : str
        The file, or ``robot:<name>``.
    """

    model: Any
    spec: RobotSpec
    channels: dict[str, str] = field(default_factory=dict)
    source: str = ""


# -- records -------------------------------------------------------------------------------
def torque_scale_of(value: Any, tau: np.ndarray, n: int) -> np.ndarray | None:
    """The per-joint equation scale $s_j$ of ``torque_scale`` (None, ``"rms"`` of the
    torques ``tau`` (S, n), or n positive numbers), checked."""
    if value is None:
        return None
    if isinstance(value, str):
        if value != "rms":
            raise SettingError(f"torque_scale must be None, 'rms' or {n} positive numbers; "
                               f"got {value!r}")
        scale = np.sqrt(np.mean(tau**2, axis=0))
        if not np.all(scale > 0):
            raise DataError("torque_scale='rms': a joint's torque is zero over the whole "
                            "record; give the scales explicitly")
        return scale
    try:
        scale = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise SettingError(f"torque_scale must be None, 'rms' or {n} positive numbers; got "
                           f"{value!r}") from None
    if not np.all(np.isfinite(scale) & (scale > 0)):
        raise SettingError(f"torque_scale must be finite and > 0, got {scale}")
    return scale


def weighted(samples: RegressionSamples, scale: np.ndarray | None) -> RegressionSamples:
    r"""Joint $j$'s rows divided by $s_j$: $(A_{kj}/s_j, y_{kj}/s_j)$."""
    if scale is None:
        return samples
    return RegressionSamples(A=np.ascontiguousarray(samples.A / scale[None, :, None]),
                             y=np.ascontiguousarray(samples.y / scale[None, :]))


def robot_record_from_file(
    model: RobotModel,
    path: str | Path,
    *,
    channels: Mapping[str, str] | None = None,
    time: str | None = "t",
    sample_period: float | None = None,
    nan_policy: NanPolicy = "error",
    sampling_rtol: float = SAMPLING_RTOL,
    resample: Resample | None = None,
    derivatives: DerivativeSettings | None = None,
    time_unit: str = "s",
    torque_scale: Any = None,
) -> Record:
    """The record of a robot model in a data file (CSV, Parquet or MAT).

    The file holds joint positions ``q1..qN`` and torques ``tau1..tauN`` (or columns mapped
    to them by ``channels``), and velocities ``qd1..qN`` and accelerations ``qdd1..qN``
    unless ``derivatives`` computes them from the positions: ``butterworth`` (zero-phase
    low-pass and central differences) or ``savgol``, and then, as for gray-box models
    ([`DerivativeSettings`][hopfield_id.data.assemble.DerivativeSettings], ``filter_all``), the
    positions
    and torques go through the same low-pass so both sides of the regression are filtered
    alike. The derivative-free state-variable filter needs a symbolic regressor and is not
    available for robots.

    Parameters
    ----------
    model : RobotModel
    path : str or Path
    channels, time, sample_period, nan_policy, sampling_rtol, resample, time_unit
        As for [`record_from_file`][hopfield_id.data.assemble.record_from_file].
    derivatives : DerivativeSettings, optional
        How to obtain missing velocities and accelerations (default: measured columns).
    torque_scale : None, "rms" or array_like (N,)
        As for [`robot_record`][hopfield_id.simulation.robot_record.robot_record].

    Raises
    ------
    DataError
        A signal has no column (the message lists the file's columns), or velocities are
        missing and no derivative method was chosen.
    """
    settings = derivatives or DerivativeSettings()
    if time_unit not in TIME_UNITS:
        raise SettingError(f"time unit must be one of {', '.join(TIME_UNITS)}; got "
                           f"{time_unit!r}")
    if settings.method == "svf":
        raise SettingError(
            f"derivatives 'svf': the state-variable filter path filters a symbolic regressor, "
            f"and robot {model.name!r} has a numeric one; use ",
            Arg("derivatives.method", "butterworth", "savgol"),
            ", or record the velocities and accelerations")
    channels = dict(channels or {})
    unknown = sorted(set(channels) - set(model.signals))
    if unknown:
        raise SettingError(f"channels name unknown signal(s) {', '.join(unknown)}; robot "
                           f"{model.name!r} has signals {', '.join(model.signals)}")
    N = model.n_joints
    column = {s: channels.get(s, s) for s in model.signals}
    available = set(column_names(path)) - ({time} if time else set())
    offline = settings.method in ("butterworth", "savgol")
    derived = [s for s in model.signals[N: 3 * N]
               if offline or column[s] not in available]
    direct = [s for s in model.signals if s not in derived]
    absent = [s for s in direct if column[s] not in available]
    if absent:
        raise DataError(
            f"{path}: no column for signal(s) "
            f"{', '.join(f'{s!r} (column {column[s]!r})' for s in absent)}; available "
            f"columns: {', '.join(map(repr, sorted(available))) or '(none)'}; map a signal "
            "to a column")
    if derived and not offline:
        raise DataError(
            f"{path}: no column for {', '.join(derived)}; record the joint velocities and "
            "accelerations, or compute them from the positions with ",
            Arg("derivatives.method", "butterworth", "savgol"))
    mapping = {column[s]: s for s in direct}
    rec = load_recording(path, time=time, sample_period=sample_period, nan_policy=nan_policy,
                         channels=list(mapping), sampling_rtol=sampling_rtol,
                         resample=resample).select(mapping)
    if TIME_UNITS[time_unit] != 1.0:
        rec = rec.rescaled_time(TIME_UNITS[time_unit])
    ts = rec.sample_period
    Z = np.zeros((rec.n_samples, len(model.signals)))
    for j, s in enumerate(model.signals):
        if s in direct:
            Z[:, j] = rec.channel(s)
    info: dict[str, Any] = {"source": str(path), "sample_period": ts,
                            "derivatives": settings.method or "measured"}
    if offline:
        info["differentiated"] = {s: {"of": f"q{j % N + 1}", "order": 1 + j // N}
                                  for j, s in enumerate(model.signals[N: 3 * N])}
        for j in range(N):
            q = Z[:, j]
            if settings.method == "butterworth":
                cutoff = settings.cutoff_hz if settings.cutoff_hz is not None else 0.1 / ts
                out = butterworth_derivatives(q, ts, cutoff=cutoff,
                                              order=settings.butterworth_order, n_derivatives=2)
                tau = butterworth_derivatives(Z[:, 3 * N + j], ts, cutoff=cutoff,
                                              order=settings.butterworth_order,
                                              n_derivatives=0)[0]
                info.update(cutoff_hz=cutoff, order=settings.butterworth_order)
            else:
                window = settings.window or 21
                out = savgol_derivatives(q, ts, window=window, polyorder=3, n_derivatives=2)
                tau = savgol_derivatives(Z[:, 3 * N + j], ts, window=window, polyorder=3,
                                         n_derivatives=0)[0]
                info.update(window=window, polyorder=3)
            Z[:, N + j], Z[:, 2 * N + j] = out[1], out[2]
            if settings.filter_all:
                Z[:, j], Z[:, 3 * N + j] = out[0], tau
    scale = torque_scale_of(torque_scale, Z[:, 3 * N:], N)
    samples = weighted(model.linear_regression().samples(Z), scale)
    info["torque_scale"] = None if scale is None else scale.tolist()
    return Record(model=model, t=np.array(rec.time), signals=Z, sample_period=ts,
                  regression=samples, info=info)


def model_record_from_file(model: Any, path: str | Path, **options: Any) -> Record:
    """The record of any model in a data file:
    [`record_from_file`][hopfield_id.data.assemble.record_from_file]
    for a gray-box model,
    [`robot_record_from_file`][hopfield_id.data.robot_files.robot_record_from_file] for a robot
    model (the same
    keyword options; ``derivatives`` ``svf`` is for gray-box models only)."""
    if isinstance(model, GrayBoxModel):
        return record_from_file(model, path, **options)
    return robot_record_from_file(model, path, **options)


# -- robot files ---------------------------------------------------------------------------
class _Lines:
    """Lines of ``key =`` and ``[table]`` headers in a TOML text (for located errors)."""

    def __init__(self, text: str) -> None:
        self.keys: dict[tuple[str, str], int] = {}
        self.tables: dict[str, int] = {}
        table = ""
        for number, raw in enumerate(text.splitlines(), start=1):
            line = raw.split("#", 1)[0].strip()
            if line.startswith("[") and "]" in line:
                table = line.strip("[] ")
                self.tables.setdefault(table, number)
            elif "=" in line:
                key = line.split("=", 1)[0].strip().strip('"\'')
                self.keys.setdefault((table, key), number)

    def of(self, table: str, key: str | None = None) -> int | None:
        """Line of ``key`` in ``table`` (dotted names), else of the table, else of the key
        that holds the table inline in its parent; None if nothing matches."""
        if key is not None:
            found = self.keys.get((table, key)) or self.tables.get(
                f"{table}.{key}" if table else key)
            if found is not None:
                return found
        if table in self.tables:
            return self.tables[table]
        if "." in table:
            parent, last = table.rsplit(".", 1)
            return self.of(parent, last)
        return self.keys.get(("", table)) if table else None


def _hint(name: str, choices: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _refuse_unknown(table: Mapping[str, Any], allowed: Sequence[str], name: str,
                    lines: _Lines, source: str) -> None:
    """Refuse keys of ``table`` (dotted ``name``, "" for the top level) not in ``allowed``."""
    for key in table:
        if key not in allowed:
            where = f"[{name}]" if name else "the top level"
            raise ModelFileError(f"unknown key {key!r} in {where}{_hint(key, allowed)}; "
                                 f"known keys: {', '.join(allowed)}", source=source,
                                 line=lines.of(name, key))


def _number(value: Any, what: str, source: str, line: int | None, *,
            positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ModelFileError(f"{what} must be a finite number, got {value!r}", source=source,
                             line=line)
    if positive and not value > 0:
        raise ModelFileError(f"{what} must be > 0, got {value!r}", source=source, line=line)
    return float(value)


def _strings(value: Any, what: str, source: str, line: int | None) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ModelFileError(f"{what} must be a list of strings, got {value!r}", source=source,
                             line=line)
    return tuple(value)


def _bound(value: Any, what: str, source: str, line: int | None) -> Any:
    if isinstance(value, list):
        return tuple(_number(v, what, source, line) for v in value)
    return _number(value, what, source, line)


def robot_spec_from_toml_text(text: str, *, source: str = "<robot file>",
                              base_dir: Path | None = None) -> tuple[RobotSpec, dict[str, str]]:
    """Parse a robot file's text (module docs) into a
    [`RobotSpec`][hopfield_id.data.robot_files.RobotSpec] and its channels.

    Parameters
    ----------
    text : str
    source : str
        Name used in error messages (the file).
    base_dir : Path, optional
        Folder a relative ``urdf`` is relative to (default: the working directory).

    Raises
    ------
    ModelFileError
        Invalid TOML, no ``[robot]`` table, an unknown key (with a suggestion), a missing or
        ill-typed value; each with the file and line.
    """
    # Bounded (size, nesting, 64-bit integers) like every TOML file the package reads.
    doc = parse_toml(text, source=source, what="robot file").data
    lines = _Lines(text)
    _refuse_unknown(doc, _TOP_KEYS, "", lines, source)
    robot = doc.get("robot")
    if not isinstance(robot, dict):
        raise ModelFileError("a robot file needs a [robot] table (see docs/robots.md)",
                             source=source, line=1)
    _refuse_unknown(robot, _ROBOT_KEYS, "robot", lines, source)

    def line(key: str) -> int | None:
        return lines.of("robot", key)

    kw: dict[str, Any] = {}
    for key in ("example", "variant", "urdf", "name"):
        if key in robot:
            if not isinstance(robot[key], str) or not robot[key]:
                raise ModelFileError(f"robot.{key} must be a non-empty string, got "
                                     f"{robot[key]!r}", source=source, line=line(key))
            kw[key] = robot[key]
    if ("example" in kw) == ("urdf" in kw):
        raise ModelFileError("[robot] needs exactly one of example = \"<example-robot-data "
                             "name>\" and urdf = \"<file>\"", source=source,
                             line=lines.of("robot"))
    if "example" in kw:
        from ..robots import example_robot_names

        names = example_robot_names()
        if kw["example"] not in names:
            raise ModelFileError(f"robot.example {kw['example']!r} is not an "
                                 f"example-robot-data robot{_hint(kw['example'], names)}; "
                                 f"installed: {', '.join(names)}", source=source,
                                 line=line("example"))
    if "variant" in kw and "example" not in kw:
        raise ModelFileError("robot.variant applies to example robots; remove it",
                             source=source, line=line("variant"))
    if "urdf" in kw:
        path = Path(kw["urdf"])
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        if not path.is_file():
            raise ModelFileError(f"robot.urdf: file {str(path)!r} does not exist (a relative "
                                 "path is relative to the robot file)", source=source,
                                 line=line("urdf"))
        kw["urdf"] = str(path)
    if "margin" not in robot:
        raise ModelFileError("[robot] needs margin = <relative box margin, e.g. 0.5>",
                             source=source, line=lines.of("robot"))
    kw["margin"] = _number(robot["margin"], "robot.margin", source, line("margin"),
                           positive=True)
    if "joints" in robot:
        kw["joints"] = _strings(robot["joints"], "robot.joints", source, line("joints"))
    if "friction" in robot:
        kw["friction"] = _strings(robot["friction"], "robot.friction", source,
                                  line("friction"))
    if "locked" in robot:
        locked = robot["locked"]
        if not isinstance(locked, dict):
            raise ModelFileError(f"robot.locked must be a table joint = position, got "
                                 f"{locked!r}", source=source, line=line("locked"))
        kw["locked"] = tuple((str(k), _number(v, f"robot.locked.{k}", source, line("locked")))
                             for k, v in locked.items())
    for key in ("identification_states", "seed"):
        if key in robot:
            v = robot[key]
            if isinstance(v, bool) or not isinstance(v, int) or (
                    key == "identification_states" and v < 1) or (key == "seed" and v < 0):
                raise ModelFileError(f"robot.{key} must be a non-negative integer"
                                     f"{' >= 1' if key == 'identification_states' else ''}, "
                                     f"got {v!r}", source=source, line=line(key))
            kw[key] = v
    if "friction_bounds" in robot:
        fb = robot["friction_bounds"]
        if not isinstance(fb, dict):
            raise ModelFileError("robot.friction_bounds must be a table kind = [lower, upper]",
                                 source=source, line=line("friction_bounds"))
        _refuse_unknown(fb, _FRICTION_BOUND_KEYS, "robot.friction_bounds", lines, source)
        bounds = []
        for kind, pair in fb.items():
            at = lines.of("robot.friction_bounds", kind)
            if not isinstance(pair, list) or len(pair) != 2:
                raise ModelFileError(f"robot.friction_bounds.{kind} must be [lower, upper] "
                                     "(each a number or one number per joint), got "
                                     f"{pair!r}", source=source, line=at)
            bounds.append((kind, _bound(pair[0], f"robot.friction_bounds.{kind}", source, at),
                           _bound(pair[1], f"robot.friction_bounds.{kind}", source, at)))
        kw["friction_bounds"] = tuple(bounds)
    if "payload" in robot:
        pl = robot["payload"]
        if not isinstance(pl, dict):
            raise ModelFileError("robot.payload must be a table with mass and radius",
                                 source=source, line=line("payload"))
        _refuse_unknown(pl, _PAYLOAD_KEYS, "robot.payload", lines, source)
        missing = [k for k in _PAYLOAD_KEYS if k not in pl]
        if missing:
            raise ModelFileError(f"[robot.payload] needs {' and '.join(missing)} (largest "
                                 "payload mass in kg, radius in m of the ball about the last "
                                 "joint that contains it)", source=source,
                                 line=lines.of("robot.payload") or line("payload"))
        kw["payload"] = tuple(_number(pl[k], f"robot.payload.{k}", source,
                                      lines.of("robot.payload", k), positive=True)
                              for k in _PAYLOAD_KEYS)
    channels = doc.get("channels", {})
    if not isinstance(channels, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in channels.items()):
        raise ModelFileError("[channels] must map signal names to column names (strings)",
                             source=source, line=lines.of("channels"))
    return RobotSpec(**kw), dict(channels)


def load_robot_file(path: str | Path) -> RobotFile:
    """Read a robot file (module docs) and build its model.

    Raises
    ------
    ModelFileError
        A problem of the file, with the file and line; errors of the model itself (an
        unknown joint, an empty box) are reported at the line of the key concerned.
    """
    path = Path(path)
    source = str(path)
    try:
        text = read_toml_text(path, what="robot file")
    except OSError as exc:
        raise ModelFileError(f"cannot read the robot file ({exc.strerror})",
                             source=source) from None
    spec, channels = robot_spec_from_toml_text(text, source=source, base_dir=path.parent)
    lines = _Lines(text)
    try:
        model = spec.build()
    except HopfieldIDError as exc:
        message = str(exc)
        key = next((k for k in _ROBOT_KEYS if message.startswith(k)), None)
        line = lines.of("robot", key) if key is not None else lines.of("robot")
        raise ModelFileError(message, source=source, line=line) from None
    unknown = sorted(set(channels) - set(model.signals))
    if unknown:
        raise ModelFileError(f"[channels] names unknown signal {unknown[0]!r}"
                             f"{_hint(unknown[0], model.signals)}; signals: "
                             f"{', '.join(model.signals)}", source=source,
                             line=lines.of("channels", unknown[0]))
    return RobotFile(model=model, spec=spec, channels=channels, source=source)


def is_robot_reference(reference: str | Path) -> bool:
    """Whether ``reference`` names a robot: ``robot:<name>``, or a ``.toml`` file with a
    ``[robot]`` table. A file the bounded TOML reader refuses (too large, too deep, not
    valid TOML) is a robot file when a line of it starts a ``robot`` table or key, so
    that the robot-file reader reports the problem; else the model-file reader does."""
    text = str(reference)
    if text.startswith(ROBOT_PREFIX):
        return True
    path = Path(text)
    if path.suffix != ".toml" or not path.is_file():
        return False
    try:
        # Integers are left to the reader of the file's kind, which locates them.
        return "robot" in load_toml(path, what="robot file", check_integers=False).data
    except OSError:
        return False
    except ModelFileError:
        try:
            with path.open("rb") as stream:
                head = stream.read(MAX_FILE_BYTES).decode("utf-8", errors="replace")
        except OSError:
            return False
        return _ROBOT_LINE.search(head) is not None


def resolve_robot(reference: str | Path) -> RobotFile:
    """The robot named by ``reference``: ``robot:<name>`` (`ROBOTS`) or a robot file.

    Raises
    ------
    SettingError
        An unknown ``robot:`` name (the message lists the known ones).
    ModelFileError
        A robot file's problem, located.
    """
    text = str(reference)
    if text.startswith(ROBOT_PREFIX):
        name = text[len(ROBOT_PREFIX):]
        if name not in ROBOTS:
            prefixed = [ROBOT_PREFIX + n for n in ROBOTS]
            raise SettingError(f"unknown robot {text!r}{_hint(text, prefixed)}; named "
                               f"robots: {', '.join(ROBOT_PREFIX + n for n in ROBOTS)}, or "
                               "give a robot file (.toml with a [robot] table)")
        spec = ROBOTS[name]
        return RobotFile(model=spec.build(), spec=spec, channels={}, source=text)
    return load_robot_file(text)
