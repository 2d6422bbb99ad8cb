"""Errors said in the command line's terms.

The library's errors name the arguments they concern as [`Arg`][hopfield_id.errors.Arg]
parts (``pass resample='linear'`` in Python). On the command line the same part is the
flag that sets that argument (``give --resample linear``). The flag of each argument is
read from the command's parser (an option's ``dest`` is the library's parameter name),
plus the command's own table for arguments whose flag has another name
(``derivatives.method`` is ``--derivatives``). An argument with no flag keeps its Python
spelling.
"""

from __future__ import annotations

import argparse
import dataclasses

from ..errors import Arg, HopfieldIDError, Placeholder

__all__ = ["Flag", "FlagSpelling", "in_cli_terms"]


@dataclasses.dataclass(frozen=True)
class Flag:
    """An option of a command: its long name and whether it takes a value."""

    option: str
    takes_value: bool


def _value(value: object) -> str:
    if isinstance(value, Placeholder):
        return value.name.upper()
    return str(value)


@dataclasses.dataclass(frozen=True)
class FlagSpelling:
    """Writes an [`Arg`][hopfield_id.errors.Arg] as the flag that sets it.

    ``give --flag value or other`` for a flag with a value, ``pass --switch`` for a switch;
    an argument the command has no flag for stays as Python writes it.
    """

    flags: dict[str, Flag]

    @classmethod
    def of(cls, parser: argparse.ArgumentParser,
           aliases: dict[str, str] | None = None) -> FlagSpelling:
        """The spelling of ``parser``'s options; ``aliases`` maps a library argument to
        the ``dest`` of the option that sets it, where the two names differ."""
        flags: dict[str, Flag] = {}
        for action in parser._actions:  # argparse keeps no public list of its options
            longs = [o for o in action.option_strings if o.startswith("--")]
            if not longs or action.dest in flags or isinstance(action, argparse._HelpAction):
                continue
            flags[action.dest] = Flag(longs[0], action.nargs != 0)
        for argument, dest in (aliases or {}).items():
            if dest in flags:
                flags[argument] = flags[dest]
        return cls(flags)

    def __call__(self, part: Arg) -> str:
        """The flag spelling of ``part``."""
        from ..errors import python_spelling

        flag = self.flags.get(part.name)
        if flag is None:
            return python_spelling(part)
        text = flag.option
        if part.values and flag.takes_value:
            text += " " + " or ".join(_value(v) for v in part.values)
        if part.verb:
            text = ("give " if flag.takes_value else "pass ") + text
        return text


def in_cli_terms(error: HopfieldIDError, spelling: FlagSpelling) -> str:
    """``error``'s message with its arguments written as the command's flags."""
    return error.message(spelling)
