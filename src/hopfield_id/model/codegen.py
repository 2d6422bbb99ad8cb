"""Turn SymPy expressions into fast numeric functions, once.

Two flavours are generated from the same expressions:

* a vectorised NumPy function ``vectorized(Z) -> (N, K)`` evaluating every expression on
  every row of a sample matrix, used to build regression samples from a whole record;
* a scalar Numba function ``scalar(z, out)`` filling ``out[k]`` for one sample, used by
  compiled loops (streaming, co-simulation); ``row(z, out)``, the same with NumPy's
  division-by-zero rule, and ``rows(Z, out)``, its compiled loop over the rows of a
  record: what regression samples are built with
  ([`samples`][hopfield_id.model.LinearRegression.samples]), so that a record and one streamed
  sample go through the same machine code and agree bit for bit (NumPy's vectorised
  ``sin``/``exp``/``pow`` may differ from the C library's in the last bit).

The generated source is written to a file in a cache directory and imported from there,
because Numba's on-disk cache only works for functions that live in a real file; the file
name is a hash of the source, so identical expressions share one compiled artefact.
SymPy is only used here, at build time; nothing generated calls SymPy.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import sympy
from sympy.printing.numpy import NumPyPrinter
from sympy.printing.pycode import PythonCodePrinter

from .._numba_cache import note_once, private_directory, trusted_directory
from .._safe_write import write_text
from ..errors import ModelError

__all__ = [
    "MAX_COMPILED_ROW_NODES",
    "MAX_SCALAR_NODES",
    "CompiledExpressions",
    "cache_directory",
    "compile_expressions",
    "expression_nodes",
]

#: Most nodes (SymPy tree nodes, summed over the non-zero expressions) for which ``row``
#: and ``rows`` are Numba-compiled; larger expression lists get NumPy ``row``/``rows``
#: built on ``vectorized``. Numba's compile time grows with the generated statements
#: (about 10 ms per node, and faster than linearly), NumPy's costs no compilation.
MAX_COMPILED_ROW_NODES = 400
#: Most nodes for which the Numba ``scalar`` function (used inside compiled loops:
#: co-simulation, closed loops, filters) may be compiled; beyond it, reading ``scalar``
#: raises a ``hopfield_id.errors.ModelError`` instead of compiling for minutes.
MAX_SCALAR_NODES = 2_000

_MODULES: dict[str, ModuleType] = {}


def cache_directory() -> Path | None:
    """Directory holding generated modules and Numba's cache for them (None: none is
    safe, and generated modules are loaded from memory, uncached).

    ``HOPFIELD_ID_CACHE_DIR`` overrides it; otherwise ``$XDG_CACHE_HOME/hopfield_id`` or
    ``~/.cache/hopfield_id``. When that cannot be written, the private folder
    ``$TMPDIR/hopfield_id-<uid>/generated``. Either is used only if it is a real folder
    owned by this user that nobody else can write (the modules in it are imported, and
    Numba's cache beside them is a pickle), else a one-line note goes to standard error.
    """
    env = os.environ.get("HOPFIELD_ID_CACHE_DIR")
    if env:
        base = Path(env)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        base = (Path(xdg) if xdg else Path.home() / ".cache") / "hopfield_id"
    path = base / "generated"
    try:
        path.mkdir(parents=True, exist_ok=True, mode=0o700)
        tempfile.TemporaryFile(dir=path).close()  # a fresh name: no link can be planted
    except OSError:
        return private_directory("generated")
    why = trusted_directory(path)
    if why is not None:
        note_once(f"not using the cache folder {path}: {why}; generated modules are not "
                  "cached on disk")
        return None
    return path


# numpy.maximum/minimum's rule (a NaN argument wins), so that the scalar and the
# vectorised functions agree on every input. Emitted only into sources that use them, so
# the sources (and Numba caches) of models without min/max are unchanged.
_HELPERS = {
    "_hid_max": (
        "@numba.njit(cache=True, fastmath=False, inline=\"always\")\n"
        "def _hid_max(a, b):\n"
        "    return a if (a >= b or a != a) else b\n"
    ),
    "_hid_min": (
        "@numba.njit(cache=True, fastmath=False, inline=\"always\")\n"
        "def _hid_min(a, b):\n"
        "    return a if (a <= b or a != a) else b\n"
    ),
}


def _fold(function: str, args: Sequence[str]) -> str:
    """``f(f(a, b), c)``: a left fold of a binary function over printed arguments."""
    text = args[0]
    for arg in args[1:]:
        text = f"{function}({text}, {arg})"
    return text


class _ScalarPrinter(PythonCodePrinter):
    """Python/``math`` printer whose output Numba compiles."""

    def __init__(self, settings: dict[str, Any] | None = None) -> None:
        super().__init__(settings)
        self.helpers: set[str] = set()

    def _print_Integer(self, expr: sympy.Integer) -> str:
        # Numba types an integer literal as int64 and refuses a larger one (a constant such
        # as 5**30 in a user's equation); Python, and so the vectorised function, converts it
        # to the nearest float when it meets a float, which is what the literal says here.
        p = int(expr)
        return str(p) if -(2**63) <= p < 2**63 else repr(float(p))

    def _print_Rational(self, expr: sympy.Rational) -> str:
        p, q = int(expr.p), int(expr.q)
        if -(2**63) <= p < 2**63 and q < 2**63:
            return super()._print_Rational(expr)
        # p / q of Python integers is correctly rounded: the same float as the vectorised
        # function computes.
        return repr(p / q)

    def _print_Max(self, expr: sympy.Expr) -> str:
        # PythonCodePrinter prints max(...), whose NaN rule differs from numpy.maximum.
        self.helpers.add("_hid_max")
        return _fold("_hid_max", [self._print(a) for a in expr.args])

    def _print_Min(self, expr: sympy.Expr) -> str:
        self.helpers.add("_hid_min")
        return _fold("_hid_min", [self._print(a) for a in expr.args])

    def _print_sign(self, expr: sympy.Expr) -> str:
        arg = self._print(expr.args[0])
        return f"(0.0 if ({arg}) == 0 else math.copysign(1.0, {arg}))"

    def _print_Heaviside(self, expr: sympy.Expr) -> str:
        arg = self._print(expr.args[0])
        return f"(1.0 if ({arg}) > 0 else (0.5 if ({arg}) == 0 else 0.0))"


class _VectorPrinter(NumPyPrinter):
    def _print_Heaviside(self, expr: sympy.Expr) -> str:
        arg = self._print(expr.args[0])
        return f"numpy.heaviside({arg}, 0.5)"

    # NumPyPrinter prints functools.reduce(numpy.maximum, [...]) without importing
    # functools (the generated module would not run); the same left fold as the scalar
    # printer, written out.
    def _print_Max(self, expr: sympy.Expr) -> str:
        return _fold("numpy.maximum", [self._print(a) for a in expr.args])

    def _print_Min(self, expr: sympy.Expr) -> str:
        return _fold("numpy.minimum", [self._print(a) for a in expr.args])


def _as_expr(e: object) -> sympy.Basic:
    # Never sympify: on a string it would run Python. Model strings go through
    # hopfield_id.expressions; here only SymPy objects and plain numbers are accepted.
    if isinstance(e, sympy.Basic):
        return e
    if isinstance(e, (int, np.integer)) and not isinstance(e, bool):
        return sympy.Integer(int(e))
    if isinstance(e, (float, np.floating)):
        return sympy.Float(float(e))
    raise TypeError(f"expected a SymPy expression or a number, got {type(e).__name__}")


def _rename(args: Sequence[sympy.Symbol], exprs: Sequence[sympy.Basic]) -> list[sympy.Basic]:
    # User symbol names may clash with Python keywords or with ``math``/``numpy``.
    mapping = {s: sympy.Symbol(f"_z{k}", real=True) for k, s in enumerate(args)}
    return [_as_expr(e).xreplace(mapping) for e in exprs]


# Above this many zero outputs (wide, sparse regressors) the generated functions fill
# zeros with one loop instead of one statement each: Numba's compile time grows faster
# than linearly with the number of statements (500 zero lines took 16 s). Sources with
# fewer zeros, every shipped model among them, are generated as before.
_ZERO_LOOP = 32


def expression_nodes(exprs: Sequence[sympy.Basic], limit: int) -> int:
    """Nodes of the SymPy trees of ``exprs`` (shared sub-trees counted again), or
    ``limit + 1`` as soon as the count passes ``limit``: the measure of generated code."""
    count = 0
    for e in exprs:
        for _ in sympy.preorder_traversal(e):
            count += 1
            if count > limit:
                return limit + 1
    return count


def _source(n_args: int, exprs: Sequence[sympy.Basic], numba_rows: bool = True) -> str:
    scalar = _ScalarPrinter({"fully_qualified_modules": True, "standard": "python3"})
    vector = _VectorPrinter({"fully_qualified_modules": True})
    zeros = sum(1 for e in exprs if e == 0)
    sparse = zeros > _ZERO_LOOP
    outputs = [(k, e) for k, e in enumerate(exprs) if not (sparse and e == 0)]
    body = [f"    out[{k}] = {scalar.doprint(e)}" for k, e in outputs]
    lines = [
        "# Generated by hopfield_id.codegen; do not edit.",
        "import math",
        "import numba",
        "import numpy",
        "",
        "",
    ]
    for name in sorted(scalar.helpers):
        lines += [_HELPERS[name], ""]
    lines += [
        "@numba.njit(cache=True, fastmath=False)",
        "def scalar(z, out):",
    ]
    for k in range(n_args):
        lines.append(f"    _z{k} = z[{k}]")
    if sparse:
        lines += [f"    for _k in range({len(exprs)}):", "        out[_k] = 0.0"]
    lines += body
    lines.append("    return")
    # ``row`` is ``scalar`` with NumPy's error model: a division by zero gives an infinity
    # or a NaN, as the vectorised function does, instead of raising ZeroDivisionError, so
    # that regression samples keep NumPy's semantics (a non-finite sample the estimators
    # refuse with their own message). ``scalar`` keeps Numba's default for the compiled
    # loops that already use it.
    lines += ["", "", "@numba.njit(cache=True, fastmath=False, error_model=\"numpy\")",
              "def row(z, out):"]
    for k in range(n_args):
        lines.append(f"    _z{k} = z[{k}]")
    if sparse:
        lines += [f"    for _k in range({len(exprs)}):", "        out[_k] = 0.0"]
    lines += body
    lines += ["    return"]
    if numba_rows:
        lines += [
            "",
            "",
            "@numba.njit(cache=True, fastmath=False, error_model=\"numpy\")",
            "def rows(Z, out):",
            "    for _i in range(Z.shape[0]):",
            "        row(Z[_i], out[_i])",
            "    return",
        ]
    else:
        # Too large for Numba to compile in bounded time: ``row`` and ``rows`` are the
        # vectorised function, so a record and a streamed sample still agree bit for
        # bit; NumPy's division rule without its warnings, as the compiled ``row`` has.
        lines += [
            "",
            "",
            "def numpy_rows(Z, out):",
            "    with numpy.errstate(all=\"ignore\"):",
            "        out[...] = vectorized(Z)",
            "",
            "",
            "def numpy_row(z, out):",
            "    with numpy.errstate(all=\"ignore\"):",
            "        out[...] = vectorized(z.reshape(1, -1))[0]",
        ]
    lines += ["", "", "def vectorized(Z):", "    N = Z.shape[0]"]
    for k in range(n_args):
        lines.append(f"    _z{k} = Z[:, {k}]")
    allocate = "zeros" if sparse else "empty"
    lines.append(f"    out = numpy.{allocate}((N, {len(exprs)}))")
    for k, e in outputs:
        lines.append(f"    out[:, {k}] = {vector.doprint(e)}")
    lines.append("    return out")
    return "\n".join(lines) + "\n"


def dependency_stamp(files: Sequence[str | os.PathLike[str]]) -> str:
    """Digest of the Numba version and of the given source files.

    Generated code that calls jitted functions of other modules gets their machine code
    inlined into its own cache entry, and Numba only re-validates a cache entry against
    the file that defines the function. A generated source that embeds this stamp changes
    its name, and so its cache, whenever one of the files it depends on changes.
    """
    import numba

    h = hashlib.sha256(numba.__version__.encode())
    for f in sorted(str(Path(f)) for f in files):
        h.update(Path(f).read_bytes())
    return h.hexdigest()[:16]


def load_generated(
    source: str,
    *,
    prefix: str = "hopfield_id_generated",
    depends_on: Sequence[str | os.PathLike[str]] = (),
) -> ModuleType:
    """Write ``source`` to the cache directory (named by its hash) and import it.

    Parameters
    ----------
    source : str
        Python source whose jitted functions use ``cache=True``.
    prefix : str
        Start of the module name.
    depends_on : sequence of path
        Source files whose jitted code the module calls (see `dependency_stamp`).
    """
    if depends_on:
        source = f"# depends on {dependency_stamp(depends_on)}\n" + source
    digest = hashlib.sha256(source.encode()).hexdigest()[:24]
    name = f"{prefix}_{digest}"
    if name in _MODULES:
        return _MODULES[name]
    folder = cache_directory()
    if folder is None:
        # Nowhere safe to keep it: executed from memory, so Numba cannot cache it either.
        module = ModuleType(name)
        module.__file__ = f"<generated {name}>"
        sys.modules[name] = module
        exec(compile(source.replace("cache=True", "cache=False"), module.__file__, "exec"),
             module.__dict__)
        _MODULES[name] = module
        return module
    path = folder / f"{name}.py"
    if not path.exists() or path.read_text() != source:
        write_text(path, source, root=folder)
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    _MODULES[name] = module
    return module


@dataclass(frozen=True)
class CompiledExpressions:
    """A list of expressions over ordered argument symbols, compiled once.

    Attributes
    ----------
    arguments : tuple of str
        Names of the arguments, in the column order expected by the functions.
    expressions : tuple of sympy.Expr
        The expressions, for display.
    scalar : numba dispatcher
        ``scalar(z, out)`` writes expression ``k`` evaluated at the 1-D sample ``z`` to
        ``out[k]``.
    vectorized : callable
        ``vectorized(Z)`` returns an ``(N, K)`` array for an ``(N, len(arguments))`` input.
    row : numba dispatcher or function
        ``row(z, out)``: ``scalar`` with NumPy's error model (a division by zero gives an
        infinity or a NaN instead of raising); above `MAX_COMPILED_ROW_NODES`
        nodes, ``vectorized`` on one row, so that no compilation is needed.
    rows : numba dispatcher or function
        ``rows(Z, out)`` writes ``row`` of each row of a C-contiguous float64 ``Z`` to the
        same row of ``out`` (``(N, K)``, C-contiguous), bit for bit what ``row`` gives.
    compiled_scalar : numba dispatcher
        ``scalar`` without the size check.
    nodes : int
        Nodes of the expressions' SymPy trees (zeros excluded), capped at
        ``MAX_SCALAR_NODES + 1``: the size of the generated code.
    """

    arguments: tuple[str, ...]
    expressions: tuple[sympy.Expr, ...]
    compiled_scalar: Any = field(repr=False)
    vectorized: Any
    row: Any
    rows: Any
    nodes: int = 0

    @property
    def scalar(self) -> Any:
        """The Numba ``scalar(z, out)`` (see the class docstring).

        Raises
        ------
        ModelError
            The expressions have more than `MAX_SCALAR_NODES` nodes: Numba would
            compile them for minutes.
        """
        if self.nodes > MAX_SCALAR_NODES:
            raise ModelError(
                f"the model's expressions have more than {MAX_SCALAR_NODES} operations, "
                "too many to compile for a simulation loop (at most "
                f"{MAX_SCALAR_NODES}); regression samples (estimate, samples()) still "
                "work, or write the model with fewer terms"
            )
        return self.compiled_scalar

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        """Evaluate on rows of ``Z`` (vectorised NumPy path).

        NumPy's floating-point warnings are not raised: a NaN or an infinity is left in
        the result, as the compiled ``row`` leaves it, for the caller's check to report
        with its expression and sample (a ``RuntimeWarning`` would point at a line of the
        generated file instead).
        """
        Z = np.ascontiguousarray(Z, dtype=float)
        with np.errstate(all="ignore"):
            if Z.ndim == 1:
                return self.vectorized(Z[None, :])[0]
            return self.vectorized(Z)


def compile_expressions(
    arguments: Sequence[sympy.Symbol], expressions: Sequence[sympy.Expr]
) -> CompiledExpressions:
    """Compile ``expressions`` as functions of ``arguments``.

    Parameters
    ----------
    arguments : sequence of sympy.Symbol
        Ordered inputs; every free symbol of the expressions must be among them.
    expressions : sequence of sympy.Expr
        Outputs, flattened in the order the caller wants.

    Returns
    -------
    CompiledExpressions

    Raises
    ------
    ModelError
        The expressions are too large or too deeply nested for Python to compile the
        generated source (its parser and compiler recurse on nested operations).
    """
    args = list(arguments)
    exprs = [_as_expr(e) for e in expressions]
    free = set().union(*(e.free_symbols for e in exprs)) if exprs else set()
    missing = free - set(args)
    if missing:
        names = ", ".join(sorted(str(s) for s in missing))
        raise ValueError(f"expressions use symbols that are not arguments: {names}")
    nodes = expression_nodes([e for e in exprs if e != 0], MAX_SCALAR_NODES)
    numba_rows = nodes <= MAX_COMPILED_ROW_NODES
    try:
        module = load_generated(_source(len(args), _rename(args, exprs), numba_rows))
    except (RecursionError, MemoryError, SyntaxError) as exc:
        # A sum of thousands of terms is a left-deep chain that Python's compiler
        # refuses ("maximum recursion depth exceeded during compilation").
        raise ModelError(
            f"the model's expressions are too large or too deeply nested to compile "
            f"({type(exc).__name__}: {exc}); write the model with fewer terms or nested "
            "operations"
        ) from None
    return CompiledExpressions(
        arguments=tuple(str(a) for a in args),
        expressions=tuple(exprs),
        compiled_scalar=module.scalar,
        vectorized=module.vectorized,
        row=module.row if numba_rows else module.numpy_row,
        rows=module.rows if numba_rows else module.numpy_rows,
        nodes=nodes,
    )
