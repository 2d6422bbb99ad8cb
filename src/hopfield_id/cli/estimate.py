"""``hopfield-id estimate MODEL DATA``: online estimates from a recording.

Parses the arguments, resolves the model (a robot through
[`hopfield_id.data.robot_files.resolve_robot`][]), builds the record
([`hopfield_id.data.robot_files.model_record_from_file`][])
and the estimator ([`hopfield_id.estimators.registry.ESTIMATORS`][]), replays it
(`hopfield_id.simulation.estimation`), diagnoses identifiability and uncertainty
([`hopfield_id.studies.diagnostics.diagnose`][]), validates on ``--validate`` records
([`hopfield_id.studies.validation.validate`][]) and writes the outputs
(`hopfield_id.report.estimate.write_outputs`).
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import math
import sys
import types
import typing
import warnings
from pathlib import Path
from typing import Any

from ..data.assemble import TIME_UNITS
from ..data.recordings import SAMPLING_RTOL
from ..errors import BoxWarning, SettingError
from ..estimators.registry import ALIASES, ESTIMATORS, PROBLEM_SETTINGS
from ._out import add_output_arguments, output_dir
from ._terms import Flag, FlagSpelling

NAME = "estimate"
#: Library arguments set by an option of another name (see ``hopfield_id.cli._terms``).
ARGUMENT_DESTS = {"derivatives.method": "derivatives", "cutoff_hz": "cutoff"}
#: The method run when ``--method`` is not given.
DEFAULT_METHOD = "recommended"
#: Settings that come from the model (box, start, outputs) or the record (sample period),
#: or define an entry, never from flags; ``detect_changes`` stays on (what
#: ``recommended_estimator`` builds).
_NOT_FLAGS = {*PROBLEM_SETTINGS, "expansion_point", "variant"}


def _setting_flags() -> dict[str, tuple[Any, str, list[str]]]:
    """Every user setting of every estimator: name -> (type, help, methods using it)."""
    flags: dict[str, tuple[Any, str, list[str]]] = {}
    for name, entry in ESTIMATORS.items():
        fields = {f.name: f for f in entry.cls.settings()}
        for setting in entry.user_settings:
            if setting in _NOT_FLAGS:
                continue
            f = fields[setting]
            kind = _flag_type(declared_type(entry.cls, setting))
            doc = f.metadata.get("doc", "")
            unit = f.metadata.get("unit", "")
            if setting in flags:
                flags[setting][2].append(name)
            else:
                flags[setting] = (kind, doc + (f" [{unit}]" if unit else ""), [name])
    return flags


def declared_type(cls: type, name: str) -> Any:
    """The type ``cls`` declares for its field ``name``, resolved in the declaring
    module (only that field's annotation is evaluated: others may name types imported
    for type checking only)."""
    for klass in cls.__mro__:
        annotations = inspect.get_annotations(klass)
        if name in annotations:
            holder = types.SimpleNamespace(__annotations__={name: annotations[name]})
            module = vars(sys.modules[klass.__module__])
            return typing.get_type_hints(holder, globalns=module)[name]
    raise LookupError(f"{cls.__name__} declares no field {name!r}")


def _flag_type(kind: Any) -> Any:
    """The argparse type of a setting declared ``kind``: its own type for bool, int and
    str (``int | None`` as int), a number or None for ``float | None``, else a float
    (numbers, and matrices given as one number)."""
    args = typing.get_args(kind) or (kind,)
    present = [a for a in args if a is not type(None)]
    base = present[0] if len(present) == 1 else None
    if base in (bool, int, str):
        return base
    if base is float and len(args) > 1:
        return _float_or_none
    return float


def _float_or_none(text: str) -> float | None:
    # argparse shows an ArgumentTypeError's own message (else the function's name).
    if text.lower() == "none":
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number or None, got {text!r}") from None


def _flag(setting: str) -> str:
    flag = setting.replace('_', '-')
    kind = _setting_flags().get(setting, (None,))[0]
    return f"--no-{flag}" if kind is bool else f"--{flag}"


def required_flags(name: str) -> tuple[str, ...]:
    """The flags ``--method name`` cannot do without: settings with no default in the
    class or the registry's command-line defaults."""
    entry = ESTIMATORS[name]
    fields = {f.name: f for f in entry.cls.settings()}
    return tuple(_flag(s) for s in entry.user_settings
                 if fields[s].default is dataclasses.MISSING and s not in entry.cli_defaults
                 and s not in _NOT_FLAGS)


def usage(name: str) -> str:
    """``--method NAME --flag VALUE ...``: the shortest command line of an estimator."""
    metavars = " ".join(f"{f} {f[2:].upper().replace('-', '_')}" for f in required_flags(name))
    return f"--method {name}" + (f" {metavars}" if metavars else "")


def signal_family_usages() -> list[str]:
    """The estimators for models not affine in their parameters, as command lines."""
    return [usage(n) for n, e in ESTIMATORS.items() if e.family == "signals"]


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register the sub-command."""
    p = subparsers.add_parser(
        NAME,
        help="estimate a model's parameters online from a recorded data file",
        description=(
            "Replay a recording (CSV, Parquet or MAT) through an online estimator and write "
            "estimates.csv, figures and summary.json. MODEL is a built-in model name or a "
            ".toml model file. Estimators fed regression samples need a model affine in "
            "its parameters; highorder_hopfield, nonlinear_gradient and ekf take any model."
        ),
    )
    p.add_argument("model", metavar="MODEL",
                   help="built-in model name, .toml model file, robot file (.toml with a "
                        "[robot] table, see docs/robots.md) or a named robot (robot:panda)")
    p.add_argument("data", metavar="DATA", type=Path, help=".csv, .parquet or .mat recording")
    p.add_argument("--method", type=ESTIMATORS.canonical, choices=list(ESTIMATORS),
                   default=DEFAULT_METHOD,
                   help=f"estimator (default {DEFAULT_METHOD}: bounded, no setting to "
                        "choose; --memory SECONDS makes it forget; aliases: " + ", ".join(
                            f"{a} for {e}" for a, e in ALIASES.items()) + "); the settings that "
                        "decide the result have no default: " + "; ".join(
                            f"{n}: {', '.join(required_flags(n)) or '(none)'}"
                            for n in ESTIMATORS))
    group = p.add_argument_group("estimator settings (each applies to the methods named)")
    for setting, (kind, doc, methods) in _setting_flags().items():
        if kind is bool:
            # A switch that is on by default: the flag turns it off.
            group.add_argument(f"--no-{setting.replace('_', '-')}", dest=setting,
                               action="store_const", const=False, default=None,
                               help=f"do not {doc} ({', '.join(methods)})")
            continue
        group.add_argument(f"--{setting.replace('_', '-')}", dest=setting, type=kind,
                           default=None, metavar="SECONDS" if doc.endswith("[s]") else None,
                           help=f"{doc} ({', '.join(methods)})")
    p.add_argument("--map", action="append", default=[], metavar="SIGNAL=COLUMN",
                   help="take model signal SIGNAL from file column COLUMN (repeatable)")
    p.add_argument("--time", default="t", help="time column (default t)")
    p.add_argument("--time-unit", choices=list(TIME_UNITS), default="s",
                   help="unit of the time column and of --sample-period (default s); "
                        "converted to seconds, the unit of every model")
    p.add_argument("--sample-period", type=float, default=None,
                   help="sample period in s (required if the file has no time column)")
    p.add_argument("--nan-policy", choices=("error", "drop", "hold"), default="error",
                   help="non-finite values: error (default), drop rows, or hold last value")
    p.add_argument("--resample", choices=("linear",), default=None,
                   help="interpolate onto a regular grid (needed after --nan-policy drop "
                        "leaves gaps, or for irregular time stamps)")
    p.add_argument("--sampling-rtol", type=float, default=SAMPLING_RTOL,
                   help="largest deviation of a time step from the median step, relative "
                        f"(default {SAMPLING_RTOL:g}: logger jitter passes, a dropped sample "
                        "does not)")
    p.add_argument("--derivatives", choices=("butterworth", "savgol", "svf"), default=None,
                   help="how to get missing derivatives (default when one is missing: svf for a "
                        "model affine in its parameters, butterworth for one that is not)")
    p.add_argument("--cutoff", type=float, default=None,
                   help="Butterworth cut-off in Hz (default: a tenth of the sampling rate)")
    p.add_argument("--butterworth-order", type=int, default=4,
                   help="Butterworth filter order (default 4)")
    p.add_argument("--svf-cutoff", type=float, default=None,
                   help="state-variable-filter pole in rad/s (default 0.05/Ts: the filtered "
                        "regression is exact up to O((cutoff*Ts)^2), 3 %% bias at "
                        "cutoff*Ts = 0.63)")
    p.add_argument("--svf-order", type=int, default=2,
                   help="state-variable-filter order (default 2)")
    p.add_argument("--window", type=int, default=None,
                   help="Savitzky-Golay window in samples (odd; default 21)")
    p.add_argument("--validate", action="append", default=[], type=Path, metavar="OTHER",
                   help="a second recording (same columns) to validate the final estimate "
                        "on: RMS error, NRMSE and fit %% as MATLAB's compare defines it, "
                        "100 (1 - |y - yhat| / |y - mean y|) (repeatable)")
    p.add_argument("--diagnostics-window", type=float, default=None, metavar="SECONDS",
                   help="sliding-window length of the identifiability diagnostics (default "
                        "a tenth of the record); positive, shorter than the record and at "
                        "least two samples per parameter")
    add_output_arguments(p, "./results/estimate")
    p.add_argument("--no-progress", action="store_true", help="never show a progress bar")


def _parse_map(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        signal, sep, column = item.partition("=")
        if not sep or not signal.strip() or not column.strip():
            raise SettingError(f"--map expects SIGNAL=COLUMN, got {item!r}")
        out[signal.strip()] = column.strip()
    return out


def _load_model(args: argparse.Namespace) -> tuple[Any, dict[str, str]]:
    """The model and its channel map (the model file's ``[channels]``, then ``--map``)."""
    from ..data.robot_files import is_robot_reference, resolve_robot
    from ..model.builtin import resolve_model
    from ..model.modelfile import load_model_file

    channels: dict[str, str] = {}
    if is_robot_reference(args.model):
        robot = resolve_robot(args.model)
        model, channels = robot.model, dict(robot.channels)
    elif Path(args.model).suffix == ".toml":
        mf = load_model_file(args.model)
        model, channels = mf.model, dict(mf.channels)
    else:
        model = resolve_model(args.model)
    channels.update(_parse_map(args.map))
    return model, channels


def check_flags(args: argparse.Namespace, model: Any) -> dict[str, Any]:
    """The settings given as flags for ``--method``, checked before any data is read:
    flags of other methods are refused (they would be silently ignored), and so is a
    regression estimator on a model not affine in its parameters."""
    entry = ESTIMATORS[args.method]
    given = {k: getattr(args, k) for k in _setting_flags() if getattr(args, k) is not None}
    foreign = sorted(set(given) - set(entry.user_settings))
    if foreign:
        flags = ", ".join(_flag(k) for k in foreign)
        own = [_flag(k) for k in entry.user_settings if k not in _NOT_FLAGS]
        raise SettingError(f"{flags} do(es) not apply to --method {args.method}; its settings "
                           "are " + (", ".join(own) or "(none)"))
    if entry.family == "regression" and not model.is_affine:
        from ..errors import NonlinearParameterError

        raise NonlinearParameterError(
            f"model {model.name!r} is not affine in its parameters, so --method "
            f"{args.method} (fed regression samples) does not apply; run the same command "
            "with one of the estimators fed the measured signals, a value in place of each "
            "UPPERCASE word (missing derivatives are computed by --derivatives butterworth "
            "unless another offline method is given): " + "; ".join(signal_family_usages()))
    return given


def make_estimator(args: argparse.Namespace, model: Any, sample_period: float) -> Any:
    """The estimator chosen by ``--method`` for ``model``, from its flags (see
    `check_flags`), on the model's box from its nominal values, for samples
    ``sample_period`` seconds apart (the record's). ``--method recommended`` is then what
    ``recommended_estimator(model, sample_period=sample_period, memory=args.memory)``
    builds."""
    from ..estimators.registry import Problem

    entry = ESTIMATORS[args.method]
    given = check_flags(args, model)
    try:
        problem = Problem(model=model, lower=model.box.lower, upper=model.box.upper,
                          theta0=model.theta_nominal, sample_period=sample_period)
        return entry.build_from(problem, given)
    except SettingError as exc:
        # Said in flags here, where the method's flags are known (``run`` raises it).
        flags = FlagSpelling({s: Flag(_flag(s), _setting_flags()[s][0] is not bool)
                              for s in entry.user_settings if s not in _NOT_FLAGS})
        raise SettingError(f"--method {args.method}: {exc.message(flags)}",
                           argument=exc.argument) from None


def _record(args: argparse.Namespace, model: Any, channels: dict[str, str], path: Path) -> Any:
    """The record of ``path`` with the command's data options."""
    from ..data.assemble import DerivativeSettings
    from ..data.robot_files import model_record_from_file

    derivatives = DerivativeSettings(
        method=args.derivatives, cutoff_hz=args.cutoff,
        butterworth_order=args.butterworth_order, svf_cutoff=args.svf_cutoff,
        svf_order=args.svf_order, window=args.window)
    return model_record_from_file(
        model, path, channels=channels, time=args.time, sample_period=args.sample_period,
        nan_policy=args.nan_policy, sampling_rtol=args.sampling_rtol,
        resample=args.resample, derivatives=derivatives, time_unit=args.time_unit)


def _check_diagnostics_window(window: float | None, record: Any = None) -> None:
    """Refuse a ``--diagnostics-window`` that gives no windowed diagnostics.

    Called once before the data is read (finite, positive) and once with the record
    (long enough for a full-rank window, shorter than the record). The library drops the
    windows silently in the second case; on the command line the user asked for them, so
    the command stops (exit 2) rather than write a summary with ``"window_s": null``.

    Parameters
    ----------
    window : float or None
        The flag's value in seconds (None: the default, a tenth of the record).
    record : Record, optional
        The estimation record, once read.

    Raises
    ------
    SettingError
        The window is not finite and positive, spans fewer samples than a full-rank
        window needs (two per parameter), or is not shorter than the record.
    """
    if window is None:
        return
    if not (math.isfinite(window) and window > 0.0):
        raise SettingError(f"--diagnostics-window must be a finite positive number of "
                           f"seconds; got {window!r}")
    if record is None:
        return
    ts = record.sample_period
    samples = len(record) - record.warmup  # what the diagnostics see
    width = round(window / ts)
    need = 2 * len(record.model.parameter_names)
    if width >= samples:
        raise SettingError(
            f"--diagnostics-window {window:g} s is not shorter than the record "
            f"({samples * ts:.6g} s, {samples} samples); give a shorter window, or omit "
            "it for a tenth of the record")
    if width < need:
        raise SettingError(
            f"--diagnostics-window {window:g} s spans {width} samples; a window needs at "
            f"least {need} (two per parameter), {need * ts:.6g} s at this sample period")


def run(args: argparse.Namespace) -> int:
    """Estimate, write the outputs, print the final estimate (stdout) and the
    identifiability, uncertainty and validation tables (stderr)."""
    from ..report.estimate import saturation_warning, summary_text, write_outputs
    from ..simulation.estimation import replay
    from ..studies.diagnostics import diagnose
    from ..studies.validation import validate

    model, channels = _load_model(args)
    check_flags(args, model)  # before any data is read
    _check_diagnostics_window(args.diagnostics_window)
    out = output_dir(args, Path("results") / "estimate")
    record = _record(args, model, channels, args.data)
    _check_diagnostics_window(args.diagnostics_window, record)  # before the estimation
    estimator = make_estimator(args, model, record.sample_period)
    others = [_record(args, model, channels, path) for path in args.validate]
    progress = not args.no_progress and sys.stderr.isatty()
    result = replay({args.method: estimator}, record, progress=progress)
    run_ = result.estimates[args.method]
    final = estimator.theta(run_.final_state)
    # A model not affine in theta has no regressors: its sensitivities (the Jacobian) are
    # taken at the final estimate, where the question "is it determined?" is asked.
    with warnings.catch_warnings():
        # Said once, as one line after the tables (saturation_warning), not as a
        # Python warning with its source line.
        warnings.simplefilter("ignore", BoxWarning)
        diagnostics = diagnose(record, result.estimates, {args.method: estimator},
                               at=None if model.is_affine else final,
                               at_name="final estimate", window=args.diagnostics_window)
    validation = [validate(other, final) for other in others]
    summary = write_outputs(result, args.method, estimator, out, diagnostics=diagnostics,
                            fit=validate(record, final), validation=validation)
    print(json.dumps({k: summary[k] for k in ("final", "method", "samples",
                                              "prediction_error_rms")}, indent=1))
    print(f"{NAME}: wrote {out}/ (estimates.csv, summary.json, estimates.png, prediction.png, "
          "residuals.png)")
    sys.stdout.flush()  # the tables follow the summary, also when both go to one pipe
    print(summary_text(summary, diagnostics), file=sys.stderr)
    warning = saturation_warning(summary)
    if warning:
        print(warning, file=sys.stderr)
    return 0
