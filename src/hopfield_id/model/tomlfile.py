"""Bounded reading of untrusted TOML files: model, scenario, sweep and robot files.

Every TOML file the package reads goes through `load_toml` (or `read_toml_text`
and `parse_toml`), which bounds the work before `tomllib` runs: the file is at
most `MAX_FILE_BYTES` long, arrays, inline tables and dotted keys nest at most
`MAX_NESTING` levels, and integers outside TOML's 64-bit range are refused with the
key that holds them (they would overflow where a float is needed). Each problem raises a
[`ModelFileError`][hopfield_id.errors.ModelFileError] naming the file, and the line and column
where known, instead of the ``RecursionError``, ``OverflowError`` or ``ValueError`` the
parser or the caller would otherwise raise.

The returned `TomlDocument` also locates keys (`TomlDocument.line`), so that
the loaders can report unknown keys and bad values at ``file:line``.
"""

from __future__ import annotations

import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ModelFileError

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_NESTING",
    "TomlDocument",
    "load_toml",
    "parse_toml",
    "read_toml_text",
]

#: Largest TOML file accepted, in bytes of UTF-8 (a model of 10 000 parameters takes
#: about 600 kB).
MAX_FILE_BYTES = 4 * 2**20
#: Deepest nesting of arrays, inline tables and dotted keys accepted. Python's TOML parser
#: recurses once per level of arrays and inline tables and would fail with RecursionError
#: at a depth that depends on the caller's stack; the files need two or three levels.
MAX_NESTING = 32
#: TOML integers are 64-bit signed (TOML 1.0: larger ones "must" be refused); tomllib
#: accepts any size, which then overflows where a float is needed.
INT_RANGE = (-(2**63), 2**63 - 1)


@dataclass(frozen=True)
class TomlDocument:
    """A parsed TOML file with the positions of its keys.

    Attributes
    ----------
    data : dict
        The document, as `tomllib.loads` returns it.
    text : str
        The text it was parsed from.
    source : str
        Name of the file in messages.
    keys : _Scanner
        Positions of the keys (`line` and `position` read it).
    """

    data: dict[str, Any]
    text: str
    source: str
    keys: _Scanner

    def position(self, *path: str, value: bool = False) -> tuple[int | None, int | None]:
        """(line, column) of the key at ``path`` (or of its nearest located ancestor),
        1-based; with ``value``, the column of its value when it is on the same line;
        (None, None) if nothing is located (e.g. a key inside an inline table's parent
        that is not in the text)."""
        location = self.keys.find(*path)
        if location is None:
            return None, None
        column = location.column
        if value and location.value_column >= 0 and location.line == location.value_line:
            column = location.value_column + 1
        return location.line, column

    def line(self, *path: str) -> int | None:
        """1-based line of the key at ``path`` (or of its nearest located ancestor)."""
        return self.position(*path)[0]


def read_toml_text(path: str | os.PathLike[str], *, what: str = "TOML file") -> str:
    """The text of a TOML file, read at most `MAX_FILE_BYTES` + 1 bytes far.

    Parameters
    ----------
    path : str or path-like
    what : str
        The kind of file, in messages ("model file", "sweep file", ...).

    Returns
    -------
    str

    Raises
    ------
    ModelFileError
        The file is larger than `MAX_FILE_BYTES` or not UTF-8.
    OSError
        The file cannot be read.
    """
    path = Path(path)
    source = str(path)
    with path.open("rb") as stream:
        # Read one byte past the limit: st_size is 0 for pipes and devices.
        data = stream.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:
        size = max(path.stat().st_size, len(data))
        raise _too_large(size, source, what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ModelFileError(f"{what}s must be UTF-8 encoded", source=source,
                             line=line) from None


def parse_toml(text: str, *, source: str = "<string>", what: str = "TOML file",
               check_integers: bool = True) -> TomlDocument:
    """Parse TOML text within bounded time and memory.

    Parameters
    ----------
    text : str
    source : str
        Name of the text in messages (the file).
    what : str
        The kind of file, in messages.
    check_integers : bool
        Refuse integers outside TOML's 64-bit range, at their key. The model-file loader
        turns this off: it checks every number itself (an equation may be an exact
        integer of up to 100 digits).

    Returns
    -------
    TomlDocument

    Raises
    ------
    ModelFileError
        The text is too long, nests too deep, is not valid TOML or holds an integer out
        of range; the message names ``source`` and, where known, line and column.
    """
    if not isinstance(text, str):
        raise ModelFileError(f"{what} text must be a string, got {type(text).__name__}",
                             source=source)
    if len(text) > MAX_FILE_BYTES // 4:
        size = len(text.encode("utf-8", errors="surrogatepass"))
        if size > MAX_FILE_BYTES:
            raise _too_large(size, source, what)
    text = text.removeprefix("\ufeff")
    scanner = _Scanner(text)
    if scanner.too_deep is not None:
        line, column = scanner.too_deep
        raise ModelFileError(
            f"arrays, inline tables or dotted keys are nested more than {MAX_NESTING} levels "
            f"deep; {what}s need only a few levels",
            source=source, line=line, column=column,
        )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _decode_error(exc, text, source) from None
    except ValueError as exc:
        # Integers beyond Python's digit limit for str -> int (4300 digits).
        line, column = _long_number_position(text)
        # Python's text suggests sys.set_int_max_str_digits, which is no fix for a file.
        reason = ("invalid TOML: an integer of more than 4000 digits; TOML integers are "
                  "64-bit (at most 19 digits): write a float, or use units in which the "
                  "value is of moderate size" if line is not None else f"invalid TOML: {exc}")
        raise ModelFileError(reason, source=source, line=line, column=column) from None
    except (RecursionError, MemoryError) as exc:
        raise ModelFileError(
            f"invalid TOML: the document is too complex to parse ({type(exc).__name__})",
            source=source,
        ) from None
    document = TomlDocument(data, text, source, scanner)
    if check_integers:
        _check_integers(document)
    return document


def load_toml(path: str | os.PathLike[str], *, what: str = "TOML file",
              check_integers: bool = True) -> TomlDocument:
    """`read_toml_text` then `parse_toml` (the file named in messages).

    Raises
    ------
    ModelFileError
        See `read_toml_text` and `parse_toml`.
    OSError
        The file cannot be read.
    """
    return parse_toml(read_toml_text(path, what=what), source=str(path), what=what,
                      check_integers=check_integers)


def short_int(value: int) -> str:
    """An integer for a message: in full up to 30 digits, else its head and digit count."""
    text = str(value) if value.bit_length() < 4000 else None
    if text is None:
        return f"(an integer of {value.bit_length()} bits)"
    if len(text) <= 30:
        return text
    return f"{text[:12]}... ({len(text.lstrip('-'))} digits)"


def _check_integers(document: TomlDocument) -> None:
    """Refuse the first integer outside `INT_RANGE`, at its key."""
    # Iterative: a document may hold MAX_NESTING levels of arrays inside any number of
    # table levels, and a recursion would depend on the caller's stack.
    stack: list[tuple[tuple[str, ...], Any]] = [((), document.data)]
    low, high = INT_RANGE
    while stack:
        path, value = stack.pop()
        if isinstance(value, dict):
            stack.extend(((*path, str(k)), v) for k, v in reversed(value.items()))
        elif isinstance(value, list):
            stack.extend((path, v) for v in reversed(value))
        elif isinstance(value, int) and not isinstance(value, bool) and not (
                low <= value <= high):
            line, column = document.position(*path, value=True)
            dotted = ".".join(path)
            raise ModelFileError(
                f"{dotted!r} = {short_int(value)} is too large: TOML integers are 64-bit "
                f"(at most {high:,}); write a float such as 1.0e20, or use units in which "
                "the value is of moderate size",
                source=document.source, line=line, column=column,
            )


def _too_large(size: int, source: str, what: str) -> ModelFileError:
    return ModelFileError(
        f"the {what} is too large ({size / 2**20:.1f} MiB; at most "
        f"{MAX_FILE_BYTES // 2**20} MiB are accepted)",
        source=source,
    )


_LONG_NUMBER = re.compile(r"[0-9_]{4000,}")


def _long_number_position(text: str) -> tuple[int | None, int | None]:
    """(line, column) of the first run of 4000 or more digits, for tomllib's ValueError."""
    match = _LONG_NUMBER.search(text)
    if match is None:
        return None, None
    line = text.count("\n", 0, match.start()) + 1
    column = match.start() - (text.rfind("\n", 0, match.start()) + 1) + 1
    return line, column


# -- TOML errors ----------------------------------------------------------------------------
_TOML_POSITION = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")
_TOML_END = re.compile(r"\s*\(at end of document\)\s*$")


def _decode_error(exc: tomllib.TOMLDecodeError, text: str, source: str) -> ModelFileError:
    message = str(exc)
    line = getattr(exc, "lineno", None)
    column = getattr(exc, "colno", None)
    # Python < 3.14 only puts the position into the message.
    match = _TOML_POSITION.search(message)
    if match:
        line, column = int(match[1]), int(match[2])
        message = message[: match.start()]
    elif _TOML_END.search(message):
        message = message[: _TOML_END.search(message).start()] + " at end of file"
        lines = text.split("\n")
        line, column = len(lines), len(lines[-1]) + 1
    else:
        message = getattr(exc, "msg", message)
    return ModelFileError(f"invalid TOML: {message}", source=source, line=line, column=column)


# -- locating keys in the TOML text ---------------------------------------------------------
@dataclass(frozen=True)
class _Location:
    line: int  # 1-based line of the key (or table header)
    column: int  # 1-based column of the key
    value_line: int  # 1-based line where the value starts
    value_column: int  # 0-based character index of the value on value_line (-1: header)


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _parse_key(line: str, pos: int) -> tuple[tuple[str, ...], int] | None:
    """Dotted key at ``line[pos:]`` -> (parts, position after it), or None."""
    parts: list[str] = []
    n = len(line)
    while True:
        while pos < n and line[pos] in " \t":
            pos += 1
        if pos >= n:
            return None
        ch = line[pos]
        if ch == '"':
            end = pos + 1
            while end < n and line[end] != '"':
                end += 2 if line[end] == "\\" else 1
            if end >= n:
                return None
            try:
                # tomllib decodes the escapes exactly as it did for the document itself.
                parts.append(tomllib.loads(f"k = {line[pos : end + 1]}")["k"])
            except tomllib.TOMLDecodeError:
                return None
            pos = end + 1
        elif ch == "'":
            end = line.find("'", pos + 1)
            if end < 0:
                return None
            parts.append(line[pos + 1 : end])
            pos = end + 1
        else:
            match = _BARE_KEY.match(line, pos)
            if not match:
                return None
            parts.append(match[0])
            pos = match.end()
        while pos < n and line[pos] in " \t":
            pos += 1
        if pos < n and line[pos] == ".":
            pos += 1
            continue
        return tuple(parts), pos


class _Scanner:
    """Finds the line of every key of a TOML document, well enough for error messages.

    tomllib does not report positions of parsed values, so the text is scanned again,
    skipping strings, comments and multi-line values. Keys inside inline tables are not
    recorded; lookups fall back to the enclosing key.
    """

    def __init__(self, text: str) -> None:
        self.lines = text.split("\n")
        self.locations: dict[tuple[str, ...], _Location] = {}
        self._multiline: str | None = None  # open ''' or """ delimiter
        self._depth = 0  # open [ and { of a value spanning lines
        #: (line, column) where a value first nests deeper than MAX_NESTING, or None.
        self.too_deep: tuple[int, int] | None = None
        self._lineno = 0
        table: tuple[str, ...] = ()
        for index, line in enumerate(self.lines):
            lineno = self._lineno = index + 1
            if self._multiline is not None or self._depth > 0:
                self._scan_value(line, 0)
                continue
            stripped = line.lstrip(" \t")
            start = len(line) - len(stripped)
            if not stripped or stripped.startswith("#"):
                continue
            if stripped.startswith("["):
                double = stripped.startswith("[[")
                parsed = _parse_key(line, start + (2 if double else 1))
                if parsed is not None:
                    table = parsed[0]
                    self._record(table, _Location(lineno, start + 1, lineno, -1))
                continue
            parsed = _parse_key(line, start)
            if parsed is None:
                continue
            parts, pos = parsed
            if pos >= len(line) or line[pos] != "=":
                continue
            pos += 1
            while pos < len(line) and line[pos] in " \t":
                pos += 1
            self._record((*table, *parts), _Location(lineno, start + 1, lineno, pos))
            self._scan_value(line, pos)

    def _record(self, path: tuple[str, ...], location: _Location) -> None:
        if len(path) > MAX_NESTING:
            # Recording every prefix of a long dotted key takes time quadratic in its
            # length (17 s for 30 000 parts); such a key is refused instead.
            if self.too_deep is None:
                self.too_deep = (location.line, location.column)
            return
        self.locations.setdefault(path, location)
        # A dotted key or header (``[solver.options]``, ``solver.rtol = 1``) also defines
        # its parents; they are located where they first appear, so that an unknown
        # parent is reported at a line.
        parent = _Location(location.line, location.column, location.line, -1)
        for k in range(1, len(path)):
            self.locations.setdefault(path[:k], parent)

    def _scan_value(self, line: str, pos: int) -> None:
        n = len(line)
        if self._multiline is not None:
            end = self._find_closing(line, pos, self._multiline)
            if end < 0:
                return
            pos, self._multiline = end, None
        while pos < n:
            ch = line[pos]
            if ch == "#":
                return
            if line.startswith(('"""', "'''"), pos):
                delimiter = line[pos : pos + 3]
                end = self._find_closing(line, pos + 3, delimiter)
                if end < 0:
                    self._multiline = delimiter
                    return
                pos = end
            elif ch in "\"'":
                end = self._find_closing(line, pos + 1, ch)
                pos = n if end < 0 else end
            else:
                if ch in "[{":
                    self._depth += 1
                    if self._depth > MAX_NESTING and self.too_deep is None:
                        self.too_deep = (self._lineno, pos + 1)
                elif ch in "]}":
                    self._depth = max(self._depth - 1, 0)
                pos += 1

    @staticmethod
    def _find_closing(line: str, pos: int, delimiter: str) -> int:
        """Index just after ``delimiter`` closing a string, -1 if not on this line."""
        escapes = delimiter.startswith('"')
        while pos < len(line):
            if escapes and line[pos] == "\\":
                pos += 2
                continue
            if line.startswith(delimiter, pos):
                end = pos + len(delimiter)
                # TOML lets up to two quotes precede a closing triple delimiter.
                while len(delimiter) == 3 and line.startswith(delimiter[0], end):
                    end += 1
                return end
            pos += 1
        return -1

    def find(self, *path: str) -> _Location | None:
        """Location of ``path`` or of its nearest located ancestor."""
        while path:
            location = self.locations.get(tuple(path))
            if location is not None:
                return location
            path = path[:-1]
        return None

    def string_start(self, *path: str) -> tuple[int, int] | None:
        """(line, column offset) where the content of the string value at ``path`` starts."""
        location = self.locations.get(tuple(path))
        if location is None or location.value_column < 0:
            return None
        line = self.lines[location.value_line - 1]
        col = location.value_column
        if line.startswith(('"""', "'''"), col):
            if not line[col + 3 :].strip():
                # TOML drops a newline right after the opening delimiter.
                return location.value_line + 1, 0
            return location.value_line, col + 3
        if line.startswith(('"', "'"), col):
            return location.value_line, col + 1
        return location.value_line, col


