"""Gray-box models described in TOML files.

A model file declares the signals, the uncertain parameters and the equations
$\\dot x = f(x, u, \\theta)$ of a [`GrayBoxModel`][hopfield_id.model.GrayBoxModel]. The
equations are strings parsed by `hopfield_id.expressions.parse_expression`, which
never executes them, so model files from untrusted sources are safe to load.

Format
------

```toml
name = "manipulator"                 # required
description = "single-link manipulator"
states = ["x", "xdot"]               # required, non-empty
inputs = ["u"]                       # optional, default []

[constants]                          # optional: known values, substituted
g = 9.81

[parameters.theta1]                  # required: one table per parameter, in order
nominal = -9.81                      # required
lower = -14.0                        # required, lower < nominal < upper
upper = -6.0                         # required
unit = "1/s^2"                       # optional
description = "-g/l"                 # optional

[equations]                          # required: one per state, its derivative
x = "xdot"
xdot = "theta1*sin(x) + theta2*xdot + theta3*u"

[derivatives]                        # optional: names of measured derivatives
xdot = "xddot"                       # default: x -> xdot, xdot -> xddot

[outputs]                            # optional: measured outputs by equation, in
tau = "M*qddot + Fv*qdot + Fc*sign(qdot) + offset"   # states, inputs, derivatives

[estimation]                         # optional
regressed = ["xdot"]                 # default: equations that contain a parameter

[channels]                           # optional: model signal -> data-file column
x = "qm"
```

Expressions may use the declared states, inputs, parameters and constants, the numbers
``pi`` and ``E``, ``+ - * / **`` and the functions listed in
`hopfield_id.expressions.FUNCTIONS`. Names must be identifiers in Unicode NFKC
normal form, may not be Python keywords, may not start with ``__`` and may not be one of
`hopfield_id.expressions.RESERVED_NAMES` (see
`hopfield_id.expressions.name_problem`).

Files are at most `MAX_FILE_BYTES` long and nest arrays and inline tables at most
`MAX_NESTING` levels deep.

Errors
------
Every problem raises a [`ModelError`][hopfield_id.errors.ModelError]: invalid TOML, unknown or
missing keys (at any level, including sub-tables) and bad values raise
[`ModelFileError`][hopfield_id.errors.ModelFileError], bad equations
[`ExpressionError`][hopfield_id.errors.ExpressionError]. Both carry ``source``, ``line`` and
``column`` and print as ``file:line:column: reason``. Columns inside equation strings
are exact unless the string uses backslash escapes.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import sympy

from ..errors import ExpressionError, ModelError, ModelFileError
from .expressions import (
    MAX_EXACT_DIGITS,
    name_problem,
    parse_expression,
    substitute,
    syntax_nodes,
)
from .graybox import GrayBoxModel, default_derivative_name
from .parameters import Parameter
from .tomlfile import (
    MAX_FILE_BYTES,
    MAX_NESTING,
    TomlDocument,
    parse_toml,
    read_toml_text,
    short_int,
)

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_MODEL_NODES",
    "MAX_NESTING",
    "ModelFile",
    "ModelFileError",
    "load_model",
    "load_model_file",
    "model_file_from_toml_text",
    "model_from_toml_text",
]

_TOP_KEYS = {
    "name": "model identifier (string, required)",
    "description": "free text",
    "states": "list of state names (required)",
    "inputs": "list of input names",
    "constants": "table of known constants",
    "parameters": "one table per uncertain parameter (required)",
    "equations": "table state = expression of its derivative (required)",
    "derivatives": "table state = name of its measured derivative",
    "outputs": "table output = expression of a measured output",
    "estimation": "table of estimation settings",
    "channels": "table model signal = data-file column",
}
_REQUIRED_TOP_KEYS = ("name", "states", "parameters", "equations")
_PARAMETER_KEYS = ("nominal", "lower", "upper", "unit", "description")
_REQUIRED_PARAMETER_KEYS = ("nominal", "lower", "upper")
_ESTIMATION_KEYS = ("regressed",)



@dataclass(frozen=True)
class ModelFile:
    """A loaded model file.

    Attributes
    ----------
    model : GrayBoxModel
        The model.
    channels : dict of str to str
        Model signal name -> column name in data files (only the signals listed).
    path : pathlib.Path or None
        The file, if the model was loaded from one.
    """

    model: GrayBoxModel
    channels: dict[str, str] = field(default_factory=dict)
    path: Path | None = None


# -- public API ---------------------------------------------------------------------------
def load_model_file(path: str | os.PathLike[str]) -> ModelFile:
    """Load a TOML model file with its channel map.

    Parameters
    ----------
    path : str or path-like
        The file (UTF-8 TOML in the format of this module's docstring).

    Returns
    -------
    ModelFile

    Raises
    ------
    ModelFileError, ExpressionError
        The file is invalid; the message names file, line and column.
    OSError
        The file cannot be read.
    """
    path = Path(path)
    source = str(path)
    text = read_toml_text(path, what="model file")
    return model_file_from_toml_text(text, source=source, path=path)


def load_model(path: str | os.PathLike[str]) -> GrayBoxModel:
    """Load the [`GrayBoxModel`][hopfield_id.model.GrayBoxModel] of a TOML model file (see
    [`load_model_file`][hopfield_id.model.load_model_file])."""
    return load_model_file(path).model


def model_from_toml_text(text: str, *, source: str = "<string>") -> GrayBoxModel:
    """Build a [`GrayBoxModel`][hopfield_id.model.GrayBoxModel] from the text of a model file.

    Parameters
    ----------
    text : str
        TOML text in the format of this module's docstring.
    source : str
        Name used for the text in error messages.

    Returns
    -------
    GrayBoxModel
    """
    return model_file_from_toml_text(text, source=source).model


def model_file_from_toml_text(
    text: str, *, source: str = "<string>", path: Path | None = None
) -> ModelFile:
    """Build a [`ModelFile`][hopfield_id.model.ModelFile] from the text of a model file.

    Parameters
    ----------
    text : str
        TOML text in the format of this module's docstring.
    source : str
        Name used for the text in error messages.
    path : pathlib.Path, optional
        Stored in the result.

    Returns
    -------
    ModelFile
    """
    if not isinstance(text, str):
        raise ModelFileError(f"model text must be a string, got {type(text).__name__}")
    # Every number is checked by the loader, at its key and with its own limits.
    document = parse_toml(text, source=source, what="model file", check_integers=False)
    return _Loader(document).build(document.data, path)


# -- building the model -------------------------------------------------------------------
def _describe(value: Any) -> str:
    kinds = {bool: "boolean", int: "integer", float: "float", str: "string"}
    kinds.update({list: "array", dict: "table"})
    return kinds.get(type(value), type(value).__name__)


#: Most syntax-tree nodes of all the equations and outputs of one model file together.
#: SymPy builds, analyses and prints each node (about 1 ms apiece, more for a function of
#: a numeric multiple such as ``sin(3*x)``), so this bounds the whole build.
MAX_MODEL_NODES = 2_000


class _Loader:
    def __init__(self, document: TomlDocument) -> None:
        self.source = document.source
        self.scanner = document.keys
        self.nodes = 0  # syntax-tree nodes of the expressions parsed so far

    def error(self, reason: str, *path: str, value: bool = False) -> ModelFileError:
        location = self.scanner.find(*path) if path else None
        if location is None:
            return ModelFileError(reason, source=self.source)
        column = location.column
        if value and location.value_column >= 0 and location.line == location.value_line:
            column = location.value_column + 1
        return ModelFileError(reason, source=self.source, line=location.line, column=column)

    # -- value checks ------------------------------------------------------------------
    def check_keys(
        self,
        table: Mapping[str, Any],
        allowed: tuple[str, ...] | Mapping[str, str],
        path: tuple[str, ...],
        what: str,
    ) -> None:
        for key in table:
            if key not in allowed:
                listing = ", ".join(allowed)
                raise self.error(
                    f"unknown key {key!r} in {what}; allowed keys: {listing}", *path, key
                )

    def table(self, document: Mapping[str, Any], key: str, *path: str) -> dict[str, Any]:
        value = document.get(key, {})
        if not isinstance(value, dict):
            dotted = ".".join((*path, key))
            raise self.error(
                f"{dotted!r} must be a table, got {_describe(value)}", *path, key, value=True
            )
        return value

    def string(self, value: Any, *path: str) -> str:
        if not isinstance(value, str):
            dotted = ".".join(path)
            raise self.error(
                f"{dotted!r} must be a string, got {_describe(value)}", *path, value=True
            )
        return value

    def number(self, value: Any, *path: str) -> float:
        # TOML booleans are not numbers even though Python's bool is an int.
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            dotted = ".".join(path)
            raise self.error(
                f"{dotted!r} must be a number, got {_describe(value)}", *path, value=True
            )
        try:
            return float(value)
        except OverflowError:
            dotted = ".".join(path)
            raise self.error(
                f"{dotted!r} = {short_int(value)} is too large for a floating-point "
                "number (at most about 1.8e308); write it in the units where it is of "
                "moderate size",
                *path,
                value=True,
            ) from None

    def names(self, value: Any, *path: str) -> list[str]:
        dotted = ".".join(path)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.error(f"{dotted!r} must be an array of strings", *path, value=True)
        return list(value)

    def identifier(self, name: str, what: str, *path: str) -> None:
        problem = name_problem(name)
        if problem is not None:
            raise self.error(f"{what} {name!r} {problem}", *path)

    # -- the document ------------------------------------------------------------------
    def build(self, document: dict[str, Any], path: Path | None) -> ModelFile:
        self.check_keys(document, _TOP_KEYS, (), "the model file")
        missing = [k for k in _REQUIRED_TOP_KEYS if k not in document]
        if missing:
            details = "; ".join(f"{k}: {_TOP_KEYS[k]}" for k in missing)
            raise ModelFileError(
                f"missing required key(s) {', '.join(missing)} ({details})", source=self.source
            )

        name = self.string(document["name"], "name")
        description = self.string(document.get("description", ""), "description")
        states = self.names(document["states"], "states")
        inputs = self.names(document.get("inputs", []), "inputs")
        if not states:
            raise self.error("'states' must list at least one state", "states", value=True)

        seen: dict[str, str] = {}

        def declare(symbol: str, what: str, *where: str) -> None:
            self.identifier(symbol, what, *where)
            if symbol in seen:
                raise self.error(
                    f"{what} {symbol!r} is already declared as a {seen[symbol]}", *where
                )
            seen[symbol] = what

        for s in states:
            declare(s, "state", "states")
        for u in inputs:
            declare(u, "input", "inputs")

        constants: dict[str, float] = {}
        for key, value in self.table(document, "constants").items():
            declare(key, "constant", "constants", key)
            constants[key] = self.number(value, "constants", key)
            if not math.isfinite(constants[key]):
                raise self.error(
                    f"constant {key!r} must be finite, got {value}", "constants", key, value=True
                )

        parameters = self.parameters(self.table(document, "parameters"), declare)
        equations = self.equations(
            self.table(document, "equations"), states, [*seen], constants
        )
        derivatives = {
            state: self.string(value, "derivatives", state)
            for state, value in self.table(document, "derivatives").items()
        }
        for state in derivatives:
            if state not in states:
                raise self.error(
                    f"[derivatives] names {state!r}, which is not a state; states are "
                    f"{', '.join(states)}",
                    "derivatives",
                    state,
                )
            self.identifier(derivatives[state], "derivative name", "derivatives", state)
        measured_derivatives = [derivatives.get(s, default_derivative_name(s)) for s in states]
        outputs = self.outputs(
            self.table(document, "outputs"),
            [*seen, *(d for d in measured_derivatives if d not in seen)], constants, declare,
            inputs)

        estimation = self.table(document, "estimation")
        self.check_keys(estimation, _ESTIMATION_KEYS, ("estimation",), "[estimation]")
        regressed = None
        if "regressed" in estimation:
            regressed = self.names(estimation["regressed"], "estimation", "regressed")
            for s in regressed:
                if s not in states and s not in outputs:
                    raise self.error(
                        f"estimation.regressed names {s!r}, which is neither a state nor an "
                        f"output; states are {', '.join(states)}"
                        + (f", outputs {', '.join(outputs)}" if outputs else ""),
                        "estimation",
                        "regressed",
                        value=True,
                    )

        try:
            model = GrayBoxModel(
                name=name,
                states=states,
                inputs=inputs,
                parameters=parameters,
                equations=equations,
                constants=constants or None,
                derivative_names=derivatives or None,
                outputs=outputs or None,
                regressed=regressed,
                description=description,
            )
        except ExpressionError:
            raise
        except ModelError as exc:
            raise ModelFileError(str(exc), source=self.source) from exc

        channels = self.channels(self.table(document, "channels"), model)
        return ModelFile(model=model, channels=channels, path=path)

    def parameters(self, table: dict[str, Any], declare: Callable[..., None]) -> list[Parameter]:
        if not table:
            raise self.error(
                "no parameters declared; add a table [parameters.NAME] with nominal, lower "
                "and upper for each uncertain parameter",
                "parameters",
            )
        out = []
        for pname, spec in table.items():
            declare(pname, "parameter", "parameters", pname)
            where = ("parameters", pname)
            if not isinstance(spec, dict):
                raise self.error(
                    f"parameter {pname!r} must be a table with keys "
                    f"{', '.join(_PARAMETER_KEYS)}, got {_describe(spec)}",
                    *where,
                    value=True,
                )
            self.check_keys(spec, _PARAMETER_KEYS, where, f"parameter {pname!r}")
            missing = [k for k in _REQUIRED_PARAMETER_KEYS if k not in spec]
            if missing:
                raise self.error(
                    f"parameter {pname!r} lacks required key(s) {', '.join(missing)}", *where
                )
            values = {k: self.number(spec[k], *where, k) for k in _REQUIRED_PARAMETER_KEYS}
            texts = {k: self.string(spec.get(k, ""), *where, k) for k in ("unit", "description")}
            try:
                out.append(Parameter(pname, **values, **texts))
            except ModelError as exc:
                raise self.error(str(exc), *where) from None
        return out

    def equations(
        self,
        table: dict[str, Any],
        states: list[str],
        names: list[str],
        constants: Mapping[str, float],
    ) -> dict[str, sympy.Expr]:
        for key in table:
            if key not in states:
                raise self.error(
                    f"equation for {key!r}, which is not a state; states are {', '.join(states)}",
                    "equations",
                    key,
                )
        missing = [s for s in states if s not in table]
        if missing:
            raise self.error(
                f"no equation for state(s) {', '.join(missing)}; add "
                f"'{missing[0]} = \"<expression of d{missing[0]}/dt>\"' under [equations]",
                "equations",
            )
        out: dict[str, sympy.Expr] = {}
        for state in states:
            value = table[state]
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                out[state] = self.numeric_equation(value, state)
                continue
            out[state] = self.expression("equations", state, value, names, constants,
                                         f"the equation for {state!r}")
        return out

    def expression(self, table: str, key: str, value: Any, names: list[str],
                   constants: Mapping[str, float], what: str) -> sympy.Expr:
        """Parse the expression string ``[table] key`` with located errors."""
        text = self.string(value, table, key)
        start = self.scanner.string_start(table, key)
        line, offset = start if start is not None else (None, 0)
        # Counted before SymPy sees the text, so the refusal costs no symbolic work.
        self.nodes += syntax_nodes(text)
        if self.nodes > MAX_MODEL_NODES:
            raise self.error(
                f"[{table}] {key}: the equations and outputs have more than "
                f"{MAX_MODEL_NODES} syntax-tree nodes in all (the model-file limit); "
                "split the model or write it with fewer terms",
                table, key)
        try:
            expr = parse_expression(
                text, names=names, source=self.source, line=line, column_offset=offset
            )
        except ExpressionError as exc:
            reason = exc.reason
            if reason.startswith("undefined symbol"):
                reason += " Otherwise declare" if reason.endswith("?") else "; declare"
                reason += (
                    " it as a state, an input, a [constants] entry or a parameter "
                    "table [parameters.NAME]"
                )
            raise ExpressionError(
                f"in {what}: {reason}",
                source=exc.source,
                line=exc.line,
                column=exc.column,
            ) from None
        self.check_constants(expr, constants, key, table)
        return expr

    def outputs(self, table: dict[str, Any], names: list[str], constants: Mapping[str, float],
                declare: Callable[..., None], inputs: list[str]) -> dict[str, sympy.Expr]:
        """``[outputs]``: measured outputs given by equations (``tau = "M*qddot + ..."``)."""
        out: dict[str, sympy.Expr] = {}
        for key, value in table.items():
            if key not in inputs:  # an output may predict a measured input (inverse dynamics)
                declare(key, "output", "outputs", key)
            out[key] = self.expression("outputs", key, value, [n for n in names if n != key],
                                       constants, f"the output equation for {key!r}")
        return out

    def numeric_equation(self, value: int | float, state: str) -> sympy.Expr:
        where = ("equations", state)
        if isinstance(value, float):
            if not math.isfinite(value):
                raise self.error(
                    f"'equations.{state}' must be finite, got {value}", *where, value=True
                )
            return sympy.Float(value)
        # The bound of integer literals inside expressions applies here too.
        if len(str(abs(value))) > MAX_EXACT_DIGITS:
            raise self.error(
                f"'equations.{state}' = {short_int(value)} has more than "
                f"{MAX_EXACT_DIGITS} digits",
                *where,
                value=True,
            )
        return sympy.Integer(value)

    def check_constants(
        self, expr: sympy.Expr, constants: Mapping[str, float], state: str,
        table: str = "equations",
    ) -> None:
        """Refuse, at the equation, constants that make it evaluate beyond the bounds of
        the parser (``exp(exp(c))`` with ``c = 1e300``): GrayBoxModel substitutes them."""
        used = {s: constants[s.name] for s in expr.free_symbols if s.name in constants}
        if not used:
            return
        try:
            substitute(expr, used)
        except ExpressionError as exc:
            start = self.scanner.string_start(table, state)
            location = self.scanner.find(table, state)
            line = start[0] if start is not None else None
            column = start[1] + 1 if start is not None else None
            if line is None and location is not None:
                line, column = location.line, location.column
            names = ", ".join(sorted(s.name for s in used))
            what = "the equation" if table == "equations" else "the output equation"
            raise ExpressionError(
                f"in {what} for {state!r} with the [constants] {names}: {exc.reason}",
                source=self.source,
                line=line,
                column=column,
            ) from None

    def channels(self, table: dict[str, Any], model: GrayBoxModel) -> dict[str, str]:
        known = [*model.states, *model.inputs]
        for s in model.states:
            d = model.derivative_names.get(s, default_derivative_name(s))
            if d not in known:
                known.append(d)
        known.extend(o for o in model.outputs if o not in known)
        out: dict[str, str] = {}
        used: dict[str, str] = {}
        for signal, column in table.items():
            if signal not in known:
                raise self.error(
                    f"[channels] maps {signal!r}, which is not a signal of the model; "
                    f"signals are {', '.join(known)}",
                    "channels",
                    signal,
                )
            column = self.string(column, "channels", signal)
            if column in used:
                raise self.error(
                    f"[channels] maps both {used[column]!r} and {signal!r} to column {column!r}",
                    "channels",
                    signal,
                    value=True,
                )
            used[column] = signal
            out[signal] = column
        return out
