"""Library hints said in the command line's terms.

The library's messages name the Python arguments that fix a problem
(``pass resample='linear'``); on the command line the same fix is a flag
(``--resample linear``). Only the spellings below are rewritten, each for the exact form
the library writes, so a message that merely contains similar words stays as it is.
"""

from __future__ import annotations

import re

__all__ = ["in_cli_terms"]

_REWRITES: tuple[tuple[re.Pattern[str], str], ...] = (
    (re.compile(r"pass time='<column>', or time=None with sample_period=<Ts>"),
     "give --time COLUMN, or --sample-period TS for a file without a time column"),
    (re.compile(r"pass sample_period=([^\s;,)]+)"), r"give --sample-period \1"),
    (re.compile(r"pass resample='linear'"), "give --resample linear"),
    (re.compile(r"nan_policy='(\w+)' or '(\w+)'"), r"--nan-policy \1 or \2"),
    (re.compile(r"nan_policy='(\w+)'"), r"--nan-policy \1"),
    (re.compile(r"\(use '(\w+)'\)"), r"(use --nan-policy \1)"),
    (re.compile(r"sampling_rtol=([^\s;,)]+)"), r"--sampling-rtol \1"),
    (re.compile(r"pass time_unit='(\w+)'"), r"give --time-unit \1"),
    # The sweep's library message names both spellings; the command needs only its own.
    (re.compile(r"pass resume=True \(--resume\)"), "pass --resume"),
)


def in_cli_terms(message: str) -> str:
    """``message`` with the library's Python hints replaced by the command's flags."""
    for pattern, replacement in _REWRITES:
        message = pattern.sub(replacement, message)
    return message
