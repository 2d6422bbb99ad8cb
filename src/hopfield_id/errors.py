"""Exception and warning types raised by hopfield-id.

Every error raised on bad input derives from [`HopfieldIDError`][hopfield_id.errors.HopfieldIDError]
and from the
built-in type a user would expect (``ValueError`` for bad values), so callers can catch
either. Messages name the offending argument, what was expected and what was received.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

__all__ = [
    "Arg",
    "BoxWarning",
    "DataError",
    "ExpressionError",
    "HopfieldIDError",
    "IdentifiabilityWarning",
    "ModelError",
    "ModelFileError",
    "NonlinearParameterError",
    "OutputPathError",
    "Placeholder",
    "SettingError",
    "Spelling",
    "python_spelling",
]


@dataclasses.dataclass(frozen=True)
class Placeholder:
    """A value the user chooses, shown by what it stands for.

    Python spells it ``<name>`` (``'<name>'`` when ``quoted``, for a string); a command
    line spells it ``NAME``.
    """

    name: str
    quoted: bool = False


@dataclasses.dataclass(frozen=True, init=False)
class Arg:
    """An argument named in an error message, with the values it is advised to take.

    The library spells ``Arg("resample", "linear", verb=True)`` as
    ``pass resample='linear'``; the command line spells the same part
    ``give --resample linear`` (see [`Spelling`][hopfield_id.errors.Spelling]). Several values are
    alternatives: ``nan_policy='drop' or 'hold'``.

    Attributes
    ----------
    name : str
        The library's parameter name (``sample_period``; a field of a settings argument
        is written ``derivatives.method``).
    values : tuple
        The values advised or in force (empty: the argument alone).
    verb : bool
        Lead with the verb of giving it (``pass`` in Python).
    """

    name: str
    values: tuple[object, ...]
    verb: bool

    def __init__(self, name: str, *values: object, verb: bool = False) -> None:
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "verb", verb)


class Spelling(Protocol):
    """How an interface writes an argument part of a message (Python, command line)."""

    def __call__(self, part: Arg) -> str:
        """The text of ``part``."""
        ...


def _python_value(value: object) -> str:
    if isinstance(value, Placeholder):
        return f"'<{value.name}>'" if value.quoted else f"<{value.name}>"
    return repr(value)


def python_spelling(part: Arg) -> str:
    """``part`` as a Python call writes it: ``pass name='value' or 'other'``."""
    text = part.name
    if part.values:
        text += "=" + " or ".join(_python_value(v) for v in part.values)
    return f"pass {text}" if part.verb else text


class HopfieldIDError(Exception):
    """Base class of every error raised deliberately by hopfield-id.

    The message is given in parts: text, and [`Arg`][hopfield_id.errors.Arg] parts naming the
    arguments
    the error concerns, so that each interface can say them in its own terms
    (``str(error)`` is the Python spelling; the command line writes flags).

    Parameters
    ----------
    *parts : str or Arg
        The message, in order.
    argument : str, optional
        The library parameter the error is about; default: the first [`Arg`][hopfield_id.errors.Arg]
        part's.

    Attributes
    ----------
    parts : tuple of (str or Arg)
        The message's parts.
    argument : str or None
        The library parameter the error concerns (None: no single one).
    """

    def __init__(self, *parts: str | Arg, argument: str | None = None) -> None:
        self.parts = parts
        if argument is None:
            argument = next((p.name for p in parts if isinstance(p, Arg)), None)
        self.argument = argument
        super().__init__(self.message())

    def message(self, spell: Spelling = python_spelling) -> str:
        """The message with its argument parts written by ``spell``."""
        return "".join(spell(p) if isinstance(p, Arg) else str(p) for p in self.parts)

    def __reduce__(self) -> tuple[object, ...]:
        # Rebuilt from the parts in another process (sweep workers), keeping the argument.
        return (_rebuild, (type(self), self.parts, self.argument, self.__dict__))


def _rebuild(cls: type[HopfieldIDError], parts: tuple[str | Arg, ...],
             argument: str | None, state: dict[str, object]) -> HopfieldIDError:
    error = HopfieldIDError.__new__(cls)
    HopfieldIDError.__init__(error, *parts, argument=argument)
    error.__dict__.update(state)
    return error


class ModelError(HopfieldIDError, ValueError):
    """A model definition is inconsistent (undefined symbol, bad bounds, ...)."""


class NonlinearParameterError(ModelError):
    """A model is not affine in its parameters where an affine model is required."""


class _LocatedError(ModelError):
    """A model error at a position in a text (file, line, column)."""

    _default_source = "<text>"

    def __init__(
        self,
        reason: str,
        *,
        source: str | None = None,
        line: int | None = None,
        column: int | None = None,
    ) -> None:
        self.reason = reason
        self.source = source
        self.line = line
        self.column = column
        where = source or self._default_source
        if line is not None:
            where += f":{line}"
            if column is not None:
                where += f":{column}"
        super().__init__(f"{where}: {reason}")


class ExpressionError(_LocatedError):
    """A model expression string could not be parsed safely.

    Attributes
    ----------
    source : str or None
        File (or other origin) the expression came from.
    line, column : int or None
        1-based position of the offending token within ``source``.
    reason : str
        What was wrong.
    """

    _default_source = "<expression>"


class ModelFileError(_LocatedError):
    """A model file is not valid TOML or does not follow the model-file format.

    Attributes
    ----------
    reason : str
        What was wrong.
    source : str or None
        The file.
    line, column : int or None
        1-based position in the file, when known.
    """

    _default_source = "<model file>"


class DataError(HopfieldIDError, ValueError):
    """Measured or simulated data are unusable (NaN, wrong shape, non-increasing time...)."""


class SettingError(HopfieldIDError, ValueError):
    """An estimator or experiment setting is out of its valid range."""


class OutputPathError(HopfieldIDError, OSError):
    """An output path cannot be written safely: it is a symbolic link, a folder or a
    special file (device, FIFO, socket), or a folder on the way to it is a link."""


class BoxWarning(UserWarning):
    """A parameter is outside the box a bounded estimator can represent.

    Raised when a known true parameter leaves an estimator's box (simulated records), and
    by the diagnostics ([`hopfield_id.diagnose`][hopfield_id.studies.diagnostics.diagnose]) when an
    estimator's final estimate
    sits at a bound of its own box while the record's unconstrained least-squares optimum
    lies beyond it. The message names the estimator, the parameter and the bound.
    """


class IdentifiabilityWarning(UserWarning):
    """Some parameters of a model cannot be told apart from the data.

    Raised at model build time when a parameter appears in no regressed equation (its
    estimate can only stay at the initial value) or when regressor columns are identical
    or exactly proportional (only a combination of those parameters is identifiable),
    and by the diagnostics of a record
    ([`hopfield_id.diagnose`][hopfield_id.studies.diagnostics.diagnose]) when a parameter is
    not excited or two columns are collinear beyond the stated thresholds. The message
    names the parameters.
    """
