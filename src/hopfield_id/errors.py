"""Exception and warning types raised by hopfield-id.

Every error raised on bad input derives from :class:`HopfieldIDError` and from the
built-in type a user would expect (``ValueError`` for bad values), so callers can catch
either. Messages name the offending argument, what was expected and what was received.
"""

from __future__ import annotations


class HopfieldIDError(Exception):
    """Base class of every error raised deliberately by hopfield-id."""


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
    by the diagnostics (:func:`hopfield_id.diagnose`) when an estimator's final estimate
    sits at a bound of its own box while the record's unconstrained least-squares optimum
    lies beyond it. The message names the estimator, the parameter and the bound.
    """


class IdentifiabilityWarning(UserWarning):
    """Some parameters of a model cannot be told apart from the data.

    Raised at model build time when a parameter appears in no regressed equation (its
    estimate can only stay at the initial value) or when regressor columns are identical
    or exactly proportional (only a combination of those parameters is identifiable),
    and by the diagnostics of a record (:func:`hopfield_id.diagnose`) when a parameter is
    not excited or two columns are collinear beyond the stated thresholds. The message
    names the parameters.
    """
