"""Safe parsing of model expression strings into SymPy expressions.

Model files are data, possibly written by someone else, so their equations must never be
run as Python. `parse_expression` therefore does not use ``eval``, ``exec``,
``sympy.sympify`` or ``sympy.parse_expr`` (all of which execute Python). It only lets
`ast.parse` build a syntax tree -- which executes nothing -- and converts that tree
node by node against a whitelist:

* numbers: ``int`` and ``float`` literals (``1``, ``2.5``, ``1e-3``); integers become exact
  `sympy.Integer`, floats `sympy.Float`;
* names: the declared ``names`` plus the constants ``pi`` and ``E``;
* operators ``+ - * / **``, unary ``-`` and ``+``, parentheses;
* calls of the functions in `FUNCTIONS` with the right number of positional
  arguments.

Everything else -- attribute access, subscripts, lambdas, comprehensions, comparisons,
boolean operators, strings, f-strings, ``:=``, starred or keyword arguments, complex
literals, ... -- raises [`ExpressionError`][hopfield_id.errors.ExpressionError] naming the source,
the 1-based line and column of the offending construct and the reason.

Because SymPy folds constant sub-expressions eagerly, hostile input could still exhaust
time or memory (``9**9**9``, ``exp(exp(1e300))``, deep nesting). The parser bounds the
text length (`MAX_LENGTH`), the syntax tree (`MAX_NODES`, `MAX_DEPTH`),
exact numbers (`MAX_EXACT_DIGITS`), floating-point magnitudes
(`MAX_FLOAT_EXPONENT`) and constant powers (`MAX_POWER`), and checks each
bound *before* SymPy does the corresponding work. `substitute` applies the same
bounds when known constants are put into a parsed expression.

Identifiers are compared as written. Python folds identifiers with Unicode NFKC
normalisation (fullwidth ``ａ`` and ``a`` are one name to `ast.parse`), so a name
whose spelling changes under NFKC is refused both where it is declared
(`name_problem`) and where an expression uses it.
"""

from __future__ import annotations

import ast
import difflib
import keyword
import math
import unicodedata
import warnings
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass

import sympy

from ..errors import ExpressionError

__all__ = [
    "CONSTANTS",
    "FUNCTIONS",
    "MAX_DEPTH",
    "MAX_EXACT_DIGITS",
    "MAX_FLOAT_EXPONENT",
    "MAX_LENGTH",
    "MAX_NODES",
    "MAX_POWER",
    "RESERVED_NAMES",
    "name_problem",
    "parse_expression",
    "substitute",
]

#: Longest accepted expression text, in characters.
MAX_LENGTH = 10_000
#: Most syntax-tree nodes (operands, operations, calls) accepted in one expression.
MAX_NODES = 2_000
#: Deepest accepted nesting. Chains of ``+``/``-`` or of ``*``/``/`` count as one level,
#: so long sums and products are not limited by it.
MAX_DEPTH = 100
#: Most decimal digits in the numerator or denominator of an exact number.
MAX_EXACT_DIGITS = 100
#: Largest ``|log10|`` of the magnitude of a floating-point number.
MAX_FLOAT_EXPONENT = 1_000
#: Largest ``|exponent|`` of a power whose exponent is a number.
MAX_POWER = 1_000


@dataclass(frozen=True)
class _Function:
    build: Callable[..., sympy.Expr]
    min_args: int
    max_args: int
    # exp, sinh and cosh of a large float would make SymPy evaluate an astronomically
    # large number, so their numeric arguments are bounded as well.
    grows_exponentially: bool = False

    def arity(self) -> str:
        if self.min_args == self.max_args:
            n = self.min_args
            return f"{n} argument" + ("" if n == 1 else "s")
        return f"{self.min_args} to {self.max_args} arguments"


# SymPy compares the arguments of Min/Max pairwise, so their number is kept small.
_VARIADIC = 10

#: Functions callable in expressions, mapped to how they are built in SymPy.
FUNCTIONS: dict[str, _Function] = {
    "sin": _Function(sympy.sin, 1, 1),
    "cos": _Function(sympy.cos, 1, 1),
    "tan": _Function(sympy.tan, 1, 1),
    "asin": _Function(sympy.asin, 1, 1),
    "acos": _Function(sympy.acos, 1, 1),
    "atan": _Function(sympy.atan, 1, 1),
    "atan2": _Function(sympy.atan2, 2, 2),
    "sinh": _Function(sympy.sinh, 1, 1, grows_exponentially=True),
    "cosh": _Function(sympy.cosh, 1, 1, grows_exponentially=True),
    "tanh": _Function(sympy.tanh, 1, 1),
    "exp": _Function(sympy.exp, 1, 1, grows_exponentially=True),
    "log": _Function(sympy.log, 1, 1),
    "sqrt": _Function(sympy.sqrt, 1, 1),
    "abs": _Function(sympy.Abs, 1, 1),
    "sign": _Function(sympy.sign, 1, 1),
    "heaviside": _Function(sympy.Heaviside, 1, 1),
    "min": _Function(sympy.Min, 2, _VARIADIC),
    "max": _Function(sympy.Max, 2, _VARIADIC),
}

#: Named constants usable without declaration.
CONSTANTS: dict[str, sympy.Expr] = {"pi": sympy.pi, "E": sympy.E}

#: Names that declared symbols should avoid because expressions give them a meaning.
RESERVED_NAMES: frozenset[str] = frozenset(FUNCTIONS) | frozenset(CONSTANTS)



def name_problem(name: str) -> str | None:
    """Why ``name`` cannot be declared as a symbol of model expressions, or None.

    Parameters
    ----------
    name : str
        A state, input, parameter or constant name.

    Returns
    -------
    str or None
        A reason to append to ``"<what> 'name' "`` in an error message, e.g. ``"is a
        Python keyword; ..."``; None if the name is usable.

    Examples
    --------
    >>> name_problem("theta1") is None
    True
    >>> name_problem("lambda")
    'is a Python keyword, which expressions cannot use; choose another name'
    """
    if not isinstance(name, str) or not name.isidentifier():
        return "is not a valid identifier"
    folded = unicodedata.normalize("NFKC", name)
    if folded != name:
        return (
            f"is written {folded!r} after Unicode NFKC normalisation, which Python applies "
            f"to identifiers, so expressions could not tell it from {folded!r}; name it "
            f"{folded!r} or choose another name"
        )
    if keyword.iskeyword(name):
        return "is a Python keyword, which expressions cannot use; choose another name"
    if name.startswith("__"):
        return "starts with '__'; names starting with '__' are reserved"
    if name in RESERVED_NAMES:
        return (
            "is reserved for the expression function or constant of that name; choose "
            "another name"
        )
    return None


# A numeric argument above this makes exp/sinh/cosh exceed 10**MAX_FLOAT_EXPONENT.
_MAX_EXP_ARGUMENT = MAX_FLOAT_EXPONENT * math.log(10.0)
_LOG2_10 = math.log2(10.0)
_MAX_EXACT_BITS = int(MAX_EXACT_DIGITS * _LOG2_10) + 1
_MAX_FLOAT_BITS = int(MAX_FLOAT_EXPONENT * _LOG2_10) + 1

_OPERATOR_SYMBOLS: dict[type[ast.AST], str] = {
    ast.Add: "+",
    ast.Sub: "-",
    ast.Mult: "*",
    ast.Div: "/",
    ast.Pow: "**",
    ast.FloorDiv: "//",
    ast.Mod: "%",
    ast.MatMult: "@",
    ast.LShift: "<<",
    ast.RShift: ">>",
    ast.BitAnd: "&",
    ast.BitOr: "|",
    ast.BitXor: "^",
    ast.Invert: "~",
    ast.Not: "not",
    ast.UAdd: "+",
    ast.USub: "-",
}
_ADDITIVE = (ast.Add, ast.Sub)
_MULTIPLICATIVE = (ast.Mult, ast.Div)

_CONSTRUCT_NAMES: dict[type[ast.AST], str] = {
    ast.Attribute: "attribute access",
    ast.Subscript: "subscripts (indexing)",
    ast.Slice: "slices",
    ast.Lambda: "lambda expressions",
    ast.ListComp: "list comprehensions",
    ast.SetComp: "set comprehensions",
    ast.DictComp: "dict comprehensions",
    ast.GeneratorExp: "generator expressions",
    ast.Compare: "comparisons",
    ast.BoolOp: "boolean operators (and/or)",
    ast.IfExp: "conditional expressions (x if c else y)",
    ast.JoinedStr: "f-strings",
    ast.FormattedValue: "f-strings",
    ast.NamedExpr: "assignment expressions (:=)",
    ast.Starred: "starred expressions",
    ast.List: "lists",
    ast.Tuple: "tuples",
    ast.Set: "sets",
    ast.Dict: "dicts",
    ast.Await: "await",
    ast.Yield: "yield",
    ast.YieldFrom: "yield from",
    ast.keyword: "keyword arguments",
}


class _Source:
    """Maps positions reported by `ast` to positions in the caller's file."""

    def __init__(self, text: str, source: str | None, line: int | None, column_offset: int) -> None:
        self.lines = text.split("\n")
        self.source = source
        self.line = line
        self.column_offset = column_offset

    def error(self, reason: str, lineno: int | None, char_col: int | None) -> ExpressionError:
        """Build an error at a 1-based line and 0-based character column of the text."""
        if lineno is None or lineno < 1:
            lineno = 1
        line = lineno if self.line is None else self.line + lineno - 1
        column = None
        if char_col is not None:
            # Only the first line is preceded by other text on the same line of the file
            # (e.g. ``x = "`` in TOML); continuation lines start at the file's column 1.
            column = max(char_col, 0) + 1 + (self.column_offset if lineno == 1 else 0)
        return ExpressionError(reason, source=self.source, line=line, column=column)

    def char_col(self, lineno: int, byte_col: int) -> int:
        # ast reports UTF-8 byte offsets; users count characters (think of ``θ1``).
        if 1 <= lineno <= len(self.lines):
            encoded = self.lines[lineno - 1].encode("utf-8")
            return len(encoded[:byte_col].decode("utf-8", errors="ignore"))
        return byte_col

    def spelling(self, node: ast.Name) -> str:
        """The identifier of ``node`` as written (ast reports its NFKC form)."""
        lineno, end = node.lineno, getattr(node, "end_col_offset", None)
        if end is None or getattr(node, "end_lineno", lineno) != lineno:
            return node.id
        if not 1 <= lineno <= len(self.lines):
            return node.id
        encoded = self.lines[lineno - 1].encode("utf-8")
        return encoded[node.col_offset : end].decode("utf-8", errors="replace")

    def at(self, node: ast.AST, reason: str) -> ExpressionError:
        lineno = getattr(node, "lineno", None)
        col = getattr(node, "col_offset", None)
        if lineno is None or col is None:
            return self.error(reason, None, None)
        return self.error(reason, lineno, self.char_col(lineno, col))

    def operator_at(self, node: ast.BinOp, symbol: str, reason: str) -> ExpressionError:
        """Error pointing at the operator token of ``node`` rather than its left operand."""
        left, right = node.left, node.right
        start = (getattr(left, "end_lineno", None), getattr(left, "end_col_offset", None))
        stop = (getattr(right, "lineno", None), getattr(right, "col_offset", None))
        if None not in start and None not in stop:
            lineno, col = start
            while lineno <= stop[0] and 1 <= lineno <= len(self.lines):
                encoded = self.lines[lineno - 1].encode("utf-8")
                end = stop[1] if lineno == stop[0] else len(encoded)
                segment = encoded[col:end]
                # Between the operands lie only blanks, parentheses, comments and the
                # operator; a comment repeating the symbol would merely shift the column.
                found = segment.find(symbol.encode("utf-8"))
                if found >= 0:
                    return self.error(reason, lineno, self.char_col(lineno, col + found))
                lineno, col = lineno + 1, 0
        return self.at(node, reason)


def parse_expression(
    text: str,
    *,
    names: Collection[str],
    source: str | None = None,
    line: int | None = None,
    column_offset: int = 0,
) -> sympy.Expr:
    """Parse a model expression into a SymPy expression without executing any code.

    Parameters
    ----------
    text : str
        The expression, in Python syntax restricted as described in the module docstring,
        e.g. ``"theta1*sin(x) + theta2*xdot + theta3*u"``.
    names : collection of str
        Symbols the expression may use (states, inputs, parameters, constants). Each
        becomes ``sympy.Symbol(name, real=True)``. A declared name shadows the constants
        ``pi`` and ``E``; function names are only looked up in calls.
    source : str, optional
        File (or other origin) reported in errors.
    line : int, optional
        Line of ``source`` on which ``text`` starts; errors report lines relative to it.
        Without it, lines are counted within ``text`` from 1.
    column_offset : int
        Number of characters preceding ``text`` on its first line in ``source``; added to
        columns reported on that line.

    Returns
    -------
    sympy.Expr
        The expression, built from SymPy objects with SymPy's normal automatic evaluation.

    Raises
    ------
    ExpressionError
        For any text that is not a valid, whitelisted expression or that exceeds the
        resource bounds; the message names ``source``, line and 1-based column. No other
        exception is raised for string input.

    Examples
    --------
    >>> parse_expression("a*sin(x) + 2", names={"a", "x"})
    a*sin(x) + 2
    """
    where = _Source(text if isinstance(text, str) else "", source, line, column_offset)
    if not isinstance(text, str):
        raise where.error(f"an expression must be a string, got {type(text).__name__}", 1, None)
    if len(text) > MAX_LENGTH:
        raise where.error(
            f"expression is too long ({len(text)} characters; at most {MAX_LENGTH} allowed)",
            1,
            None,
        )
    if "\x00" in text:
        before = text[: text.index("\x00")]
        raise where.error(
            "expression contains a null character",
            before.count("\n") + 1,
            len(before) - (before.rfind("\n") + 1),
        )
    if not text.strip():
        raise where.error("expression is empty", 1, None)

    # Python would reject the indentation of a leading blank; the file still counts it.
    first_line = text.split("\n", 1)[0]
    indent = len(first_line) - len(first_line.lstrip(" \t\f"))
    body_text = text[indent:]
    where = _Source(body_text, source, line, column_offset + indent)

    try:
        with warnings.catch_warnings():
            # The tokenizer warns about e.g. invalid escapes in string literals; under
            # ``-W error`` that would surface as a different exception type.
            warnings.simplefilter("ignore")
            tree = ast.parse(body_text, mode="eval")
    except SyntaxError as exc:
        raise _syntax_error(where, exc) from None
    except (RecursionError, MemoryError):
        raise where.error("expression is too deeply nested", 1, None) from None
    except ValueError as exc:  # e.g. integer literal beyond Python's digit limit
        raise where.error(f"invalid expression: {exc}", 1, None) from None

    _check_size(tree.body, where)
    declared = {str(n) for n in names}
    converter = _Converter(where, declared)
    try:
        result = converter.convert(tree.body)
        _check_result(result, where)
        return result
    except ExpressionError:
        raise
    except RecursionError:
        raise where.error("expression is too deeply nested", 1, None) from None
    except (ArithmeticError, ValueError, TypeError, AttributeError, MemoryError) as exc:
        # SymPy may refuse some combinations (e.g. a function of an invalid argument);
        # report them as a bad expression instead of leaking an internal error.
        node = converter.current
        raise where.at(node, f"cannot build expression: {type(exc).__name__}: {exc}") from None


def _check_result(expr: sympy.Expr, where: _Source) -> None:
    # SymPy merges powers, e.g. (x**999)**999 -> x**998001, so a bound checked per
    # operator can be exceeded by the result; such powers would make any later expand()
    # practically endless.
    for sub in sympy.preorder_traversal(expr):
        if sub in _NOT_FINITE:
            raise where.error(f"the expression contains {sub} (division by zero?)", 1, 0)
        if sub.is_Pow and sub.exp.is_Number:
            exponent = sub.exp
            if abs(exponent) > MAX_POWER or (exponent.is_Rational and exponent.q > MAX_POWER):
                raise where.error(
                    f"the expression simplifies to a power with exponent {_short(exponent)}; "
                    f"exponents must satisfy |exponent| <= {MAX_POWER}",
                    1,
                    0,
                )


def _syntax_error(where: _Source, exc: SyntaxError) -> ExpressionError:
    message = exc.msg or "invalid syntax"
    lineno = exc.lineno if exc.lineno and exc.lineno > 0 else 1
    # SyntaxError offsets are 1-based character columns of the decoded line.
    if exc.offset and exc.offset > 0:
        col = exc.offset - 1
    else:
        # Python reports offset 0 when the text ended too early; point just past its end.
        lineno = min(lineno, len(where.lines))
        col = len(where.lines[lineno - 1].rstrip())
        if message == "invalid syntax":
            message = "expression ends unexpectedly"
    return where.error(f"syntax error: {message}", lineno, col)


def _effective_children(node: ast.AST) -> list[tuple[ast.AST, int]]:
    """Children with the depth increment they add (0 along a chain of the same operator)."""
    out = []
    for child in ast.iter_child_nodes(node):
        step = 1
        if (
            isinstance(node, ast.BinOp)
            and child is node.left
            and isinstance(child, ast.BinOp)
            and _same_chain(node.op, child.op)
        ):
            step = 0
        out.append((child, step))
    return out


def _same_chain(a: ast.operator, b: ast.operator) -> bool:
    return (isinstance(a, _ADDITIVE) and isinstance(b, _ADDITIVE)) or (
        isinstance(a, _MULTIPLICATIVE) and isinstance(b, _MULTIPLICATIVE)
    )


def syntax_nodes(text: str) -> int:
    """Syntax-tree nodes of an expression text, counted as `MAX_NODES` counts them,
    at most ``MAX_NODES + 1``; 0 for text that does not parse (`parse_expression`
    reports it). Cheap: the tree is built, nothing of SymPy runs."""
    if not isinstance(text, str) or len(text) > MAX_LENGTH or "\x00" in text:
        return 0
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, RecursionError, MemoryError, ValueError):
        return 0
    count = 0
    stack: list[ast.AST] = [tree.body]
    while stack and count <= MAX_NODES:
        node = stack.pop()
        if isinstance(node, (ast.expr, ast.keyword)):
            count += 1
        stack.extend(ast.iter_child_nodes(node))
    return count


def _check_size(root: ast.AST, where: _Source) -> None:
    # Iterative on purpose: the conversion recurses, so depth must be known to be safe
    # before it starts.
    stack = [(root, 1)]
    count = 0
    while stack:
        node, depth = stack.pop()
        # Operator and context nodes (Add(), Load()) cost nothing; count real terms only.
        if isinstance(node, (ast.expr, ast.keyword)):
            count += 1
        if count > MAX_NODES:
            raise where.at(
                node, f"expression is too large (more than {MAX_NODES} syntax-tree nodes)"
            )
        if depth > MAX_DEPTH:
            raise where.at(node, f"expression is nested too deeply (more than {MAX_DEPTH} levels)")
        for child, step in _effective_children(node):
            stack.append((child, depth + step))


def _exact_bits(number: sympy.Rational) -> int:
    return max(abs(int(number.p)).bit_length(), abs(int(number.q)).bit_length())


def _float_log2(number: sympy.Float) -> int | None:
    """Approximate binary exponent of a non-zero finite Float, ``None`` for 0/inf/nan."""
    _, mantissa, exponent, bitcount = number._mpf_
    if not mantissa:
        return None
    return int(exponent) + int(bitcount)


def _log2_abs(number: sympy.Number) -> float | None:
    """``log2(|number|)`` without float overflow, ``None`` for zero or non-finite values."""
    if number.is_Rational:
        if number.p == 0:
            return None
        return (abs(int(number.p)).bit_length() - int(number.q).bit_length()) + 0.0
    if number.is_Float:
        return _float_log2(number)
    return None


def _numeric_log2_abs(value: sympy.Expr) -> float | None:
    """``log2(|value|)`` of a numeric expression (a Number, ``E**10``, ``sqrt(2)``,
    ``exp(3)*pi``) from 15 digits: to rounding inside the float range, within 1 (its
    binary exponent) beyond it; ``None`` for zero or what does not evaluate to a finite
    number.

    Its parts have passed the parser's size bounds, so the evaluation is cheap; the power
    built from it has not, which is what this measures.
    """
    approx = sympy.Abs(value.evalf(15))
    if not approx.is_Float:
        return None
    log2 = _float_log2(approx)
    if log2 is None or abs(log2) >= 1000:
        return log2
    return math.log2(float(approx))


_NOT_FINITE = (sympy.zoo, sympy.nan, sympy.oo, -sympy.oo)


def _short(value: sympy.Expr) -> str:
    text = str(value)
    return text if len(text) <= 60 else text[:57] + "..."


class _Converter:
    """Recursive tree-to-SymPy conversion; depth is bounded by `_check_size`."""

    def __init__(self, where: _Source, declared: set[str]) -> None:
        self.where = where
        self.declared = declared
        self.symbols: dict[str, sympy.Symbol] = {}
        self.current: ast.AST | None = None

    # -- dispatch --------------------------------------------------------------------
    def convert(self, node: ast.AST) -> sympy.Expr:
        self.current = node
        if isinstance(node, ast.Constant):
            return self._constant(node)
        if isinstance(node, ast.Name):
            return self._name(node)
        if isinstance(node, ast.BinOp):
            return self._binop(node)
        if isinstance(node, ast.UnaryOp):
            return self._unaryop(node)
        if isinstance(node, ast.Call):
            return self._call(node)
        what = _CONSTRUCT_NAMES.get(type(node), f"'{type(node).__name__}' syntax")
        raise self.where.at(node, f"{what} not allowed in a model expression")

    # -- leaves ------------------------------------------------------------------------
    def _constant(self, node: ast.Constant) -> sympy.Expr:
        value = node.value
        # bool is a subclass of int, but True/False have no place in a physical model.
        if isinstance(value, bool):
            raise self.where.at(node, f"boolean literal {value!r} not allowed")
        if isinstance(value, int):
            if abs(value).bit_length() > _MAX_EXACT_BITS:
                raise self.where.at(
                    node,
                    f"integer literal too large (more than {MAX_EXACT_DIGITS} digits)",
                )
            return sympy.Integer(value)
        if isinstance(value, float):
            if not math.isfinite(value):
                raise self.where.at(node, "number literal too large (overflows to infinity)")
            return sympy.Float(value)
        if isinstance(value, complex):
            raise self.where.at(node, "complex literals not allowed; models are real")
        if isinstance(value, (str, bytes)):
            kind = "string" if isinstance(value, str) else "bytes"
            raise self.where.at(node, f"{kind} literals not allowed in a model expression")
        raise self.where.at(node, f"literal {value!r} not allowed in a model expression")

    def _check_spelling(self, node: ast.Name) -> None:
        written = self.where.spelling(node)
        if written != node.id:
            raise self.where.at(
                node,
                f"identifier {written!r} is read as {node.id!r} (Python applies Unicode "
                f"NFKC normalisation to identifiers); write {node.id!r}",
            )

    def _name(self, node: ast.Name) -> sympy.Expr:
        self._check_spelling(node)
        name = node.id
        if name.startswith("__"):
            raise self.where.at(
                node, f"name {name!r} not allowed (names starting with '__' are reserved)"
            )
        if name in self.declared:
            symbol = self.symbols.get(name)
            if symbol is None:
                symbol = self.symbols[name] = sympy.Symbol(name, real=True)
            return symbol
        if name in CONSTANTS:
            return CONSTANTS[name]
        if name in FUNCTIONS:
            raise self.where.at(
                node, f"function {name!r} used without arguments; call it as {name}(...)"
            )
        declared = ", ".join(sorted(self.declared)) or "nothing"
        reason = f"undefined symbol {name!r} (declared: {declared})"
        close = difflib.get_close_matches(name, sorted(self.declared), n=1)
        if close:
            reason += f"; did you mean {close[0]!r}?"
        raise self.where.at(node, reason)

    # -- operators -----------------------------------------------------------------------
    def _binop(self, node: ast.BinOp) -> sympy.Expr:
        self._check_operator(node)
        if isinstance(node.op, (*_ADDITIVE, *_MULTIPLICATIVE)):
            # Walk the left spine of a chain like a+b-c+... iteratively: such chains are
            # exempt from the depth limit, so recursing along them could overflow.
            chain = [node]
            left = node.left
            while isinstance(left, ast.BinOp) and _same_chain(node.op, left.op):
                self._check_operator(left)
                chain.append(left)
                left = left.left
            result = self.convert(left)
            for link in reversed(chain):
                right = self.convert(link.right)
                self.current = link
                if isinstance(link.op, ast.Div) and right.is_zero:
                    # x/0 would silently become zoo*x, so catch it at the operator.
                    raise self.where.operator_at(link, "/", "division by zero")
                result = self._checked(link, self._arith(link.op, result, right))
            return result
        # Only ** is left after _check_operator.
        base = self.convert(node.left)
        exponent = self.convert(node.right)
        self.current = node
        self._check_power(node, base, exponent)
        return self._checked(node, base**exponent)

    def _check_operator(self, node: ast.BinOp) -> None:
        if isinstance(node.op, (*_ADDITIVE, *_MULTIPLICATIVE, ast.Pow)):
            return
        symbol = _OPERATOR_SYMBOLS.get(type(node.op), type(node.op).__name__)
        reason = f"operator '{symbol}' not allowed; use + - * / **"
        if isinstance(node.op, ast.BitXor):
            reason = "operator '^' is not a power here; write x**2 instead of x^2"
        raise self.where.operator_at(node, symbol, reason)

    @staticmethod
    def _arith(op: ast.operator, a: sympy.Expr, b: sympy.Expr) -> sympy.Expr:
        if isinstance(op, ast.Add):
            return a + b
        if isinstance(op, ast.Sub):
            return a - b
        if isinstance(op, ast.Mult):
            return a * b
        return a / b

    def _check_power(self, node: ast.BinOp, base: sympy.Expr, exponent: sympy.Expr) -> None:
        if not exponent.is_Number:
            if exponent.is_number and base.is_number:
                self._check_numeric_power(node, base, exponent)
                return
            # SymPy splits a number's power of a sum, b**(c + u) = b**c * b**u, and builds
            # b**c at once: its number term is bounded as an exponent.
            exponent = exponent.as_coeff_Add()[0]
            if not exponent.is_Number or exponent.is_zero:
                return
        if abs(exponent) > MAX_POWER:
            raise self.where.operator_at(
                node,
                "**",
                f"exponent {_short(exponent)} too large (|exponent| <= {MAX_POWER} allowed)",
            )
        if exponent.is_Rational and exponent.q > MAX_POWER:
            raise self.where.operator_at(
                node,
                "**",
                f"exponent {_short(exponent)} has too large a denominator (at most {MAX_POWER})",
            )
        if base.is_Number:
            log2_base = _log2_abs(base)
            if log2_base is None:
                return
            # Predict the size of the result before SymPy computes it exactly.
            bits = abs(float(exponent)) * abs(log2_base)
            limit = (
                _MAX_EXACT_BITS
                if (base.is_Rational and exponent.is_Rational)
                else (_MAX_FLOAT_BITS)
            )
            if bits > limit:
                raise self.where.operator_at(
                    node, "**", "result of the power is too large a number"
                )
        elif base.is_number:
            self._check_numeric_power(node, base, exponent)

    def _check_numeric_power(self, node: ast.BinOp, base: sympy.Expr,
                             exponent: sympy.Expr) -> None:
        """A power of numbers that are not both Numbers (``1e6**(E**10)``,
        ``(E**900)**900``): SymPy keeps it unevaluated, and a later evaluation (a
        comparison, ``cos`` of it) needs as many digits as the result is large, so its
        size is predicted from 15 digits of base and exponent and bounded like a
        number's: $|b^e| \\le 2^{|e|\\,|\\log_2|b||}$ for a real base and exponent."""
        log2_base = _numeric_log2_abs(base)
        log2_exp = _numeric_log2_abs(exponent)
        if log2_base is None or log2_exp is None:
            return
        bits = 2.0**log2_exp * abs(log2_base) if log2_exp < 1000 else math.inf
        if bits > _MAX_FLOAT_BITS:
            raise self.where.operator_at(
                node, "**", "result of the power is too large a number"
            )

    def _unaryop(self, node: ast.UnaryOp) -> sympy.Expr:
        if isinstance(node.op, ast.USub):
            operand = self.convert(node.operand)
            self.current = node
            return -operand
        if isinstance(node.op, ast.UAdd):
            return self.convert(node.operand)
        symbol = _OPERATOR_SYMBOLS.get(type(node.op), type(node.op).__name__)
        raise self.where.at(node, f"operator '{symbol}' not allowed; use + - * / **")

    # -- calls -------------------------------------------------------------------------
    def _call(self, node: ast.Call) -> sympy.Expr:
        func = node.func
        if not isinstance(func, ast.Name):
            if isinstance(func, ast.Attribute):
                raise self.where.at(func, "attribute access not allowed in a model expression")
            raise self.where.at(func, "only named functions can be called")
        self._check_spelling(func)
        name = func.id
        if name.startswith("__"):
            raise self.where.at(
                func, f"name {name!r} not allowed (names starting with '__' are reserved)"
            )
        spec = FUNCTIONS.get(name)
        if spec is None:
            allowed = ", ".join(sorted(FUNCTIONS))
            reason = f"unknown function {name!r}; allowed: {allowed}"
            if name in self.declared:
                reason = f"{name!r} is a symbol, not a function; allowed functions: {allowed}"
            raise self.where.at(func, reason)
        if node.keywords:
            keyword = node.keywords[0]
            what = "keyword arguments" if keyword.arg is not None else "'**' arguments"
            raise self.where.at(keyword, f"{what} not allowed in a call of {name}()")
        for arg in node.args:
            if isinstance(arg, ast.Starred):
                raise self.where.at(arg, f"starred arguments not allowed in a call of {name}()")
        if not spec.min_args <= len(node.args) <= spec.max_args:
            raise self.where.at(
                func, f"function {name!r} takes {spec.arity()}, got {len(node.args)}"
            )
        args = [self.convert(arg) for arg in node.args]
        self.current = node
        if spec.grows_exponentially:
            arg = args[0]
            # A numeric argument that is not a Number (2e16**E) is measured from 15 digits:
            # SymPy keeps exp of it unevaluated, and evaluating it later needs as many
            # digits as the result is large.
            if arg.is_Number:
                large = bool(arg.is_finite) and abs(float(arg)) > _MAX_EXP_ARGUMENT
            else:
                log2_arg = _numeric_log2_abs(arg) if arg.is_number else None
                large = log2_arg is not None and log2_arg > math.log2(_MAX_EXP_ARGUMENT)
            if large:
                raise self.where.at(
                    node.args[0],
                    f"argument of {name}() too large (|argument| <= "
                    f"{_MAX_EXP_ARGUMENT:.0f} allowed for a number)",
                )
        return self._checked(node, spec.build(*args))

    # -- results -------------------------------------------------------------------------
    def _checked(self, node: ast.AST, value: sympy.Expr) -> sympy.Expr:
        """Reject results that are not usable finite real numbers or are too large."""
        if value.is_Number or value in (sympy.zoo, sympy.nan):
            if value in _NOT_FINITE:
                raise self.where.at(
                    node, f"expression evaluates to {value} (division by zero or similar)"
                )
            if value.is_Rational and _exact_bits(value) > _MAX_EXACT_BITS:
                raise self.where.at(
                    node, f"exact number too large (more than {MAX_EXACT_DIGITS} digits)"
                )
            if value.is_Float:
                log2 = _float_log2(value)
                if log2 is not None and abs(log2) > _MAX_FLOAT_BITS:
                    raise self.where.at(
                        node, f"number too large or small (beyond 1e±{MAX_FLOAT_EXPONENT})"
                    )
        elif value.is_number and value.is_extended_real is False:
            raise self.where.at(node, f"expression evaluates to non-real number {_short(value)}")
        return value


# -- substitution of known values ----------------------------------------------------------
def _check_number(value: sympy.Expr) -> str | None:
    """Why the numeric result ``value`` is refused, or None (the bounds of the parser)."""
    if value in _NOT_FINITE:
        return f"evaluates to {value} (division by zero or similar)"
    if value.is_Rational and _exact_bits(value) > _MAX_EXACT_BITS:
        return f"gives an exact number with more than {MAX_EXACT_DIGITS} digits"
    if value.is_Float:
        log2 = _float_log2(value)
        if log2 is not None and abs(log2) > _MAX_FLOAT_BITS:
            return f"gives a number beyond 1e±{MAX_FLOAT_EXPONENT}"
    return None


_GROWS_EXPONENTIALLY = {
    spec.build: name for name, spec in FUNCTIONS.items() if spec.grows_exponentially
}


def _check_arguments(func: type, args: tuple[sympy.Expr, ...]) -> str | None:
    """Why building ``func(*args)`` would be unbounded work, or None."""
    name = _GROWS_EXPONENTIALLY.get(func)
    if name is not None:
        arg = args[0]
        if arg.is_Number and arg.is_finite and abs(float(arg)) > _MAX_EXP_ARGUMENT:
            return (
                f"makes the argument of {name}() too large ({_short(arg)}; |argument| <= "
                f"{_MAX_EXP_ARGUMENT:.0f} allowed for a number)"
            )
    if func is sympy.Pow:
        base, exponent = args
        if base.is_Number and exponent.is_Number:
            log2_base = _log2_abs(base)
            if log2_base is not None and abs(float(exponent)) * abs(log2_base) > _MAX_FLOAT_BITS:
                return f"makes a power too large a number ({_short(base)}**{_short(exponent)})"
    return None


def substitute(expr: sympy.Expr, values: Mapping[sympy.Symbol, float]) -> sympy.Expr:
    """Put known values into an expression, with the bounds of `parse_expression`.

    The result is that of ``expr.xreplace(values)`` (values as `sympy.Float`):
    the tree is rebuilt bottom-up in the same way. SymPy evaluates a function of a
    number as soon as it is built, so ``exp(exp(c))`` with ``c = 1e300`` would overflow
    or run for a long time; each node is checked before it is built (arguments of
    ``exp``, ``sinh``, ``cosh``; powers of numbers) and after (finite, within the number
    bounds).

    Parameters
    ----------
    expr : sympy.Expr
    values : mapping of sympy.Symbol to float

    Returns
    -------
    sympy.Expr

    Raises
    ------
    ExpressionError
        Without a position (``line`` is None); ``reason`` says what the values make the
        expression do.
    """
    rule = {symbol: sympy.Float(float(v)) for symbol, v in values.items()}
    if not rule:
        return expr

    def rebuild(node: sympy.Basic) -> tuple[sympy.Basic, bool]:
        if node in rule:
            return rule[node], True
        args, changed = [], False
        for arg in node.args:
            new, arg_changed = rebuild(arg)
            args.append(new)
            changed |= arg_changed
        if not changed:
            return node, False
        built = tuple(args)
        reason = _check_arguments(node.func, built)
        if reason is None:
            result = node.func(*built)
            if result.is_Number or result in _NOT_FINITE:
                reason = _check_number(result)
            if reason is None:
                return result, True
        raise ExpressionError(f"substituting the constants {reason}")

    try:
        return rebuild(expr)[0]
    except ExpressionError:
        raise
    except RecursionError:
        raise ExpressionError("expression is too deeply nested") from None
    except (ArithmeticError, ValueError, TypeError, MemoryError) as exc:
        raise ExpressionError(
            f"substituting the constants fails: {type(exc).__name__}: {exc}"
        ) from None
