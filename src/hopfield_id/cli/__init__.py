"""The ``hopfield-id`` command line."""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Sequence
from typing import Any, TextIO

from ..errors import HopfieldIDError

__all__ = ["COMMANDS", "build_parser", "main"]

# Each entry is a module with ``add_parser(subparsers)`` and ``run(args) -> int``, and
# optionally ``ARGUMENT_DESTS``: library argument -> ``dest`` of the option that sets it,
# for the arguments whose flag has another name.
COMMANDS: tuple[str, ...] = (
    "hopfield_id.cli.reproduce",
    "hopfield_id.cli.compare",
    "hopfield_id.cli.weights",
    "hopfield_id.cli.estimate",
    "hopfield_id.cli.example",
    "hopfield_id.cli.sweep",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    parser = argparse.ArgumentParser(
        prog="hopfield-id",
        description=(
            "Online gray-box parameter estimation with Hopfield neural networks. "
            "Run 'hopfield-id COMMAND --help' for the options of a command."
        ),
    )
    from .._version import __version__

    parser.add_argument("--version", action="version", version=f"hopfield-id {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(name)
        module.add_parser(sub)
    return parser


def _subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    """The parser of sub-command ``command``."""
    for action in parser._actions:  # argparse keeps no public map of its sub-commands
        if isinstance(action, argparse._SubParsersAction):
            return action.choices[command]
    raise LookupError(command)


def _warning_printer(command: str) -> Any:
    """``warnings.showwarning`` for a command: ``hopfield-id COMMAND: warning: message``.

    Python's own display starts with the file and line that raised the warning, an
    absolute path into the installation or the cache of generated code, and repeats
    that source line; neither means anything to the user of the command.
    """
    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: TextIO | None = None, line: str | None = None) -> None:
        print(f"hopfield-id {command}: warning: {message}", file=file or sys.stderr)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    module = importlib.import_module(f"hopfield_id.cli.{args.command}")
    try:
        with warnings.catch_warnings():
            # Restored on leaving: library callers keep Python's own warning display.
            warnings.showwarning = _warning_printer(args.command)
            return int(module.run(args) or 0)
    except HopfieldIDError as exc:
        from ._terms import FlagSpelling, in_cli_terms

        spelling = FlagSpelling.of(_subparser(parser, args.command),
                                   getattr(module, "ARGUMENT_DESTS", None))
        print(f"hopfield-id {args.command}: error: {in_cli_terms(exc, spelling)}",
              file=sys.stderr)
        return 2
    except OSError as exc:
        # A path the user gave: missing, a directory where a file is expected (or the other
        # way round), not writable. Said in one line; nothing else is an OSError here.
        where = f" {exc.filename!r}" if getattr(exc, "filename", None) else ""
        print(f"hopfield-id {args.command}: error:{where} {exc.strerror or exc}; check the "
              "path and its permissions", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        hint = (" (run the same command with --resume to continue where it stopped)"
                if args.command == "sweep" else "")
        print(f"hopfield-id {args.command}: interrupted{hint}", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
