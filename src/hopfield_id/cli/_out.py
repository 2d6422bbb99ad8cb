"""The output folder of a command: ``--out`` and ``--overwrite``, checked before any work.

An explicit ``--out`` that already holds files is refused unless ``--overwrite`` (results
are never replaced without a word). The default folder (``results/<command>``) is a
scratch place: an earlier run there is replaced, and standard error says so.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..report.outputs import prepare_output_dir

__all__ = ["add_output_arguments", "output_dir"]


def add_output_arguments(p: argparse.ArgumentParser, default: str) -> None:
    """``--out DIR`` (default ``default``) and ``--overwrite``."""
    p.add_argument("--out", type=Path, default=None,
                   help=f"output directory (default {default}, replaced on every run); an "
                        "existing --out is refused unless --overwrite")
    p.add_argument("--overwrite", action="store_true",
                   help="write into an --out that already holds results (the files this "
                        "command writes are replaced, others are left)")


def output_dir(args: argparse.Namespace, default: Path,
               owned: tuple[str, ...] | None = None) -> Path:
    """The checked output folder of ``args`` (created), or a ``SettingError``.

    ``owned`` names the entries of the default folder this command writes, when the
    folder is shared (``reproduce all`` writes into ``results/``); default: all of it.
    """
    if args.out is not None:
        return prepare_output_dir(args.out, overwrite=args.overwrite)
    earlier = ([default / n for n in owned if (default / n).exists()] if owned is not None
               else default.is_dir() and any(default.iterdir()))
    if earlier:
        print(f"hopfield-id {args.command}: replacing the results of an earlier run in "
              f"{default}/ (give --out to keep several)", file=sys.stderr)
    return prepare_output_dir(default, overwrite=True, follow_links=False)
