"""Tests of the safe expression parser."""

from __future__ import annotations

import ast
import builtins
import math
import sys
import time
from collections.abc import Iterator

import pytest
import sympy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hopfield_id.errors import ExpressionError, ModelError
from hopfield_id.model.expressions import FUNCTIONS, MAX_LENGTH, parse_expression

NAMES = {"x", "xdot", "u", "theta1", "theta2", "θ1"}
x, xdot, u, theta1, theta2 = (
    sympy.Symbol(n, real=True) for n in ("x", "xdot", "u", "theta1", "theta2")
)


def parse(text: str, **kwargs: object) -> sympy.Expr:
    return parse_expression(text, names=NAMES, **kwargs)


# -- accepted expressions -------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("theta1*sin(x) + theta2*xdot + 2*u", theta1 * sympy.sin(x) + theta2 * xdot + 2 * u),
        ("x - u", x - u),
        ("-x", -x),
        ("+x", x),
        ("x**2", x**2),
        ("x**-1", 1 / x),
        ("(x + u)*(x - u)", (x + u) * (x - u)),
        ("x/u", x / u),
        ("2**3", sympy.Integer(8)),
        ("1/3", sympy.Rational(1, 3)),
        ("pi", sympy.pi),
        ("E**x", sympy.exp(x)),
        ("u + x*theta1*exp(theta2*x)", u + x * theta1 * sympy.exp(theta2 * x)),
        ("  x", x),
        ("(x +\n u)", x + u),
        ("x  # trailing comment", x),
    ],
)
def test_accepted(text: str, expected: sympy.Expr) -> None:
    assert sympy.simplify(parse(text) - expected) == 0


def test_symbols_are_real_and_shared() -> None:
    expr = parse("x + x*u")
    assert all(s.is_real for s in expr.free_symbols)
    assert {s.name for s in expr.free_symbols} == {"x", "u"}
    assert expr == x + x * u


def test_numbers_are_exact_integers_and_floats() -> None:
    assert parse("3") == sympy.Integer(3)
    assert isinstance(parse("3"), sympy.Integer)
    value = parse("2.5")
    assert isinstance(value, sympy.Float)
    assert float(value) == 2.5
    assert float(parse("1e-3")) == 1e-3
    assert parse("1/2") == sympy.Rational(1, 2)


def test_unicode_identifier() -> None:
    assert parse("θ1*x") == sympy.Symbol("θ1", real=True) * x


_FUNCTION_CASES = {
    "sin": sympy.sin,
    "cos": sympy.cos,
    "tan": sympy.tan,
    "asin": sympy.asin,
    "acos": sympy.acos,
    "atan": sympy.atan,
    "sinh": sympy.sinh,
    "cosh": sympy.cosh,
    "tanh": sympy.tanh,
    "exp": sympy.exp,
    "log": sympy.log,
    "sqrt": sympy.sqrt,
    "abs": sympy.Abs,
    "sign": sympy.sign,
    "heaviside": sympy.Heaviside,
}


@pytest.mark.parametrize("name", sorted(_FUNCTION_CASES))
def test_unary_functions_map_to_sympy(name: str) -> None:
    assert parse(f"{name}(x)") == _FUNCTION_CASES[name](x)


def test_multi_argument_functions() -> None:
    assert parse("atan2(x, u)") == sympy.atan2(x, u)
    assert parse("min(x, u)") == sympy.Min(x, u)
    assert parse("max(x, u, 1)") == sympy.Max(x, u, 1)


def test_function_table_is_covered() -> None:
    assert set(FUNCTIONS) == set(_FUNCTION_CASES) | {"atan2", "min", "max"}


def test_declared_name_shadows_constant() -> None:
    assert parse_expression("pi", names={"pi"}) == sympy.Symbol("pi", real=True)


def test_long_sums_are_not_limited_by_depth() -> None:
    text = " + ".join(f"{i}*x" for i in range(400))
    assert parse(text) == sum(range(400)) * x
    text = "*".join(["x"] * 300)
    assert parse(text) == x**300


# -- rejected constructs --------------------------------------------------------------------
REJECTED = [
    ("x.real", "attribute"),
    ("x.__class__", "attribute"),
    ("x[0]", "subscript"),
    ("x[1:2]", "subscript"),
    ("lambda: 1", "lambda"),
    ("[a for a in x]", "comprehension"),
    ("{a for a in x}", "comprehension"),
    ("{a: 1 for a in x}", "comprehension"),
    ("(a for a in x)", "generator"),
    ("x < u", "comparison"),
    ("x == u", "comparison"),
    ("x and u", "boolean"),
    ("not x", "not"),
    ("x if u else 1", "conditional"),
    ("f'{x}'", "f-string"),
    ("(y := 1)", ":="),
    ("'text'", "string"),
    ("b'text'", "bytes"),
    ("1j", "complex"),
    ("True", "boolean"),
    ("None", "literal"),
    ("...", "literal"),
    ("[x, u]", "list"),
    ("(x, u)", "tuple"),
    ("{x}", "set"),
    ("{1: x}", "dict"),
    ("sin(*x)", "starred"),
    ("sin(x=1)", "keyword"),
    ("sin(**x)", "'**'"),
    ("x // u", "'//'"),
    ("x % u", "'%'"),
    ("x @ u", "'@'"),
    ("x ^ 2", "x**2"),
    ("x & u", "'&'"),
    ("x << 2", "'<<'"),
    ("~x", "'~'"),
    ("__import__('os')", "reserved"),
    ("__builtins__", "reserved"),
    ("foo(x)", "unknown function 'foo'; allowed: abs, acos"),
    ("q + x", "undefined symbol 'q' (declared: theta1, theta2, u, x, xdot"),
    ("x(1)", "not a function"),
    ("sin", "without arguments"),
    ("sin(x, u)", "takes 1 argument, got 2"),
    ("atan2(x)", "takes 2 arguments, got 1"),
    ("max(x)", "takes 2 to 10 arguments, got 1"),
    ("sin(x)(u)", "only named functions"),
    ("x.sin(u)", "attribute"),
    ("await x", "await"),
    ("(yield x)", "yield"),
    ("", "empty"),
    ("   ", "empty"),
    ("x +", "syntax error"),
    ("(x", "never closed"),
    ("x u", "syntax error"),
    ("x = 1", "syntax error"),
    ("import os", "syntax error"),
    ("x\x00", "null"),
    ("1/0", "division by zero"),
    ("x/(1 - 1)", "division by zero"),
    ("0**-1", "zoo"),
    ("log(0)", "zoo"),
    ("sqrt(-1)", "non-real"),
    ("1e999", "too large"),
    ("x**(10**6)", "too large"),
]


@pytest.mark.parametrize(("text", "fragment"), REJECTED)
def test_rejected(text: str, fragment: str) -> None:
    with pytest.raises(ExpressionError) as info:
        parse(text, source="model.toml", line=7, column_offset=4)
    error = info.value
    assert fragment in error.reason
    assert error.source == "model.toml"
    assert error.line == 7
    assert str(error).startswith("model.toml:7")
    if text.strip():
        assert error.column is not None and error.column >= 5


def test_expression_error_is_a_model_and_value_error() -> None:
    with pytest.raises(ModelError):
        parse("x.y")
    with pytest.raises(ValueError):
        parse("x.y")


def test_non_string_rejected() -> None:
    with pytest.raises(ExpressionError, match="must be a string"):
        parse_expression(3, names=NAMES)  # type: ignore[arg-type]


def test_undefined_symbol_suggests_close_name() -> None:
    with pytest.raises(ExpressionError, match="did you mean 'theta1'"):
        parse("thta1*x")


# -- positions ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "line", "column"),
    [
        ("q", 1, 1),
        ("x + q", 1, 5),
        ("x + sin(x).y", 1, 5),
        ("x + foo(x)", 1, 5),
        ("x + u[0]", 1, 5),
        ("x ^ 2", 1, 3),
        ("x + u // 2", 1, 7),
        ("(x)   %   2", 1, 7),
        ("θ1 + q", 1, 6),  # columns count characters, not UTF-8 bytes
        ("  q", 1, 3),
        ("(x +\n  q)", 2, 3),
        ("(x +\n  u +\n    x.y)", 3, 5),
        ("x +", 1, 4),
        ("x + )", 1, 5),
        ("sin(x, y=1)", 1, 8),
        ("x**1001", 1, 2),
    ],
)
def test_positions(text: str, line: int, column: int) -> None:
    with pytest.raises(ExpressionError) as info:
        parse(text)
    assert (info.value.line, info.value.column) == (line, column), str(info.value)


def test_positions_with_offset() -> None:
    with pytest.raises(ExpressionError) as info:
        parse("x + q", source="f.toml", line=12, column_offset=8)
    assert (info.value.line, info.value.column) == (12, 13)
    assert str(info.value).startswith("f.toml:12:13: undefined symbol 'q'")
    # Continuation lines start at the beginning of the file's line, so no offset there.
    with pytest.raises(ExpressionError) as info:
        parse("(x +\n q)", source="f.toml", line=12, column_offset=8)
    assert (info.value.line, info.value.column) == (13, 2)


# -- resource exhaustion ----------------------------------------------------------------------
@pytest.mark.parametrize(
    "text",
    [
        "9**9**9",
        "2**2**2**2**2",
        "(10**1000)**1000",
        "10**99*10**99",
        "9" * 200,
        "9" * 5000,
        "2.0**1000*2.0**1000*2.0**1000*2.0**1000",
        "exp(exp(exp(1000.0)))",
        "cosh(1e300)",
        "sinh(10**50)",
        "((x+1)**1000)**1000",
        "x**999*x**999",
        "x" + "+x" * MAX_LENGTH,
        "-" * 5000 + "x",
        "sin(" * 150 + "x" + ")" * 150,
        "(" * 300 + "x" + ")" * 300,
        "+".join(["x**2"] * 2000),
        "max(" + ",".join(f"x*{i}" for i in range(50)) + ")",
        # Numbers SymPy keeps unevaluated (a power with a numeric but not Number exponent,
        # exp of one, a number's power of a sum): cos, sinh or a comparison of them needed
        # as many digits as they are large (drawn by the fuzzers below, each > 10 min).
        "min(u, theta1, cos(1000000 ** E ** 10))",
        "cosh((-7.413096990314933e+90 ** E) ** -7.413096990314933e+90 ** E)",
        "tan(-sinh(5.171008346307071e+16 ** E))",
        "15472734883314344 ** (-(15472734883314344 + 15472734883314344) ** (u + "
        "15472734883314344))",
        "(E**900)**900",
        "10**(E**7)",
        "exp(E**8)",
        "x**(u + 2000)",
    ],
)
def test_resource_bounds(text: str) -> None:
    start = time.perf_counter()
    with pytest.raises(ExpressionError):
        parse(text)
    assert time.perf_counter() - start < 2.0


@pytest.mark.parametrize("text", ["(E**100)**5", "10**(E**6)", "1e6**(E**3)", "exp(E**7)",
                                  "2**(u + 3)", "sqrt(2)**sqrt(3)", "exp(700)"])
def test_numbers_kept_unevaluated_within_the_bounds_are_taken(text: str) -> None:
    start = time.perf_counter()
    assert isinstance(parse(text), sympy.Expr)
    assert time.perf_counter() - start < 2.0


def test_costly_but_bounded_inputs_finish_quickly() -> None:
    # The largest exact numbers allowed, repeated as often as the length limit permits.
    text = "+".join(f"sqrt({10**99 + 2 * i + 1})" for i in range(90))
    start = time.perf_counter()
    parse(text)
    assert time.perf_counter() - start < 5.0


# -- fuzzing ----------------------------------------------------------------------------------
_SENTINEL_CALLS: list[object] = []
_EXEC_EVENTS: list[str] = []
_WATCHING = False


def _sentinel(*args: object, **kwargs: object) -> object:
    _SENTINEL_CALLS.append(args)
    return 0


# Frames that compile strings for their own definitions, not for the parsed text: a module
# imported lazily inside the watched call builds its namedtuples and dataclasses with exec.
_BENIGN_EXEC_FRAMES = ("<frozen importlib", "dataclasses.py", "collections/__init__.py")


def _audit(event: str, args: tuple[object, ...]) -> None:
    # Executing code compiled from a string (eval/exec) shows up as an "exec" event whose
    # code object has a pseudo file name like "<string>"; module imports have real files.
    # An exec whose stack runs through one of the benign frames above is not counted.
    if _WATCHING and event == "exec" and args:
        filename = getattr(args[0], "co_filename", "")
        if filename.startswith("<"):
            import traceback

            files = [f.filename for f in traceback.extract_stack()]
            if not any(b in f for f in files for b in _BENIGN_EXEC_FRAMES):
                _EXEC_EVENTS.append(filename)


_AUDIT_INSTALLED = False


@pytest.fixture(scope="module")
def watch_execution() -> Iterator[None]:
    global _AUDIT_INSTALLED
    if not _AUDIT_INSTALLED:
        # Audit hooks cannot be removed; this one is inert while _WATCHING is False.
        sys.addaudithook(_audit)
        _AUDIT_INSTALLED = True
    builtins.hopfield_sentinel = _sentinel  # type: ignore[attr-defined]
    # Warm SymPy up so lazy imports do not happen while watching.
    parse("sin(x)+cos(x)+tan(x)+exp(x)+log(x)+sqrt(x)+abs(x)+sign(x)+max(x,u)+atan2(x,u)")
    yield
    del builtins.hopfield_sentinel  # type: ignore[attr-defined]


def _check_safe(text: str) -> None:
    global _WATCHING
    # Per text: one event must not fail every later case (and name the wrong text).
    _SENTINEL_CALLS.clear()
    _EXEC_EVENTS.clear()
    _WATCHING = True
    try:
        result = parse_expression(text, names=NAMES, source="fuzz", line=1)
    except ExpressionError as error:
        assert error.source == "fuzz"
        assert error.line is not None and error.line >= 1
        assert error.column is None or error.column >= 1
    else:
        assert isinstance(result, sympy.Expr)
    finally:
        _WATCHING = False
    assert not _SENTINEL_CALLS, f"code was executed for {text!r}"
    assert not _EXEC_EVENTS, f"code was executed for {text!r}"


_NAME_POOL = [
    "x",
    "u",
    "theta1",
    "q",
    "pi",
    "E",
    "sin",
    "exp",
    "max",
    "atan2",
    "__import__",
    "__builtins__",
    "__class__",
    "hopfield_sentinel",
    "eval",
    "exec",
    "open",
    "print",
]
_names = st.sampled_from(_NAME_POOL).map(lambda n: ast.Name(id=n, ctx=ast.Load()))
_constants = st.one_of(
    st.integers(min_value=-(10**120), max_value=10**120),
    st.floats(allow_nan=True, allow_infinity=True),
    st.complex_numbers(max_magnitude=1e6, allow_nan=False),
    st.booleans(),
    st.none(),
    st.just(...),
    st.text(max_size=5),
    st.binary(max_size=5),
    st.sampled_from([9, 99, 999, 10**6, 1000, 1001, 0, -1]),
).map(lambda v: ast.Constant(value=v))
_binops = st.sampled_from(
    [
        ast.Add,
        ast.Sub,
        ast.Mult,
        ast.Div,
        ast.Pow,
        ast.Pow,
        ast.FloorDiv,
        ast.Mod,
        ast.MatMult,
        ast.BitXor,
        ast.BitAnd,
        ast.LShift,
    ]
)
_unaryops = st.sampled_from([ast.USub, ast.UAdd, ast.Not, ast.Invert])
_no_args = ast.arguments(
    posonlyargs=[], args=[], vararg=None, kwonlyargs=[], kw_defaults=[], kwarg=None, defaults=[]
)


def _extend(children: st.SearchStrategy[ast.expr]) -> st.SearchStrategy[ast.expr]:
    load = ast.Load()
    pair = st.tuples(children, children)
    return st.one_of(
        st.builds(lambda op, ab: ast.BinOp(left=ab[0], op=op(), right=ab[1]), _binops, pair),
        st.builds(lambda op, a: ast.UnaryOp(op=op(), operand=a), _unaryops, children),
        st.builds(
            lambda f, args: ast.Call(func=f, args=args, keywords=[]),
            _names,
            st.lists(children, max_size=3),
        ),
        st.builds(
            lambda f, a, v: ast.Call(func=f, args=[a], keywords=[ast.keyword(arg="k", value=v)]),
            _names,
            children,
            children,
        ),
        st.builds(
            lambda f, a: ast.Call(func=f, args=[ast.Starred(value=a, ctx=load)], keywords=[]),
            _names,
            children,
        ),
        st.builds(
            lambda a, attr: ast.Attribute(value=a, attr=attr, ctx=load),
            children,
            st.sampled_from(["real", "__class__", "__globals__", "system"]),
        ),
        st.builds(
            lambda a, attr, args: ast.Call(
                func=ast.Attribute(value=a, attr=attr, ctx=load), args=args, keywords=[]
            ),
            children,
            st.sampled_from(["__subclasses__", "system", "evalf"]),
            st.lists(children, max_size=2),
        ),
        st.builds(lambda a, i: ast.Subscript(value=a, slice=i, ctx=load), children, children),
        st.builds(lambda body: ast.Lambda(args=_no_args, body=body), children),
        st.builds(
            lambda elt, it: ast.ListComp(
                elt=elt,
                generators=[
                    ast.comprehension(
                        target=ast.Name(id="i", ctx=ast.Store()), iter=it, ifs=[], is_async=0
                    )
                ],
            ),
            children,
            children,
        ),
        st.builds(lambda ab: ast.Compare(left=ab[0], ops=[ast.Lt()], comparators=[ab[1]]), pair),
        st.builds(lambda ab: ast.BoolOp(op=ast.And(), values=list(ab)), pair),
        st.builds(
            lambda a, b, c: ast.IfExp(test=a, body=b, orelse=c), children, children, children
        ),
        st.builds(lambda items: ast.Tuple(elts=items, ctx=load), st.lists(children, max_size=3)),
        st.builds(lambda items: ast.List(elts=items, ctx=load), st.lists(children, max_size=3)),
        st.builds(
            lambda v: ast.NamedExpr(target=ast.Name(id="y", ctx=ast.Store()), value=v), children
        ),
        st.builds(
            lambda v: ast.JoinedStr(values=[ast.FormattedValue(value=v, conversion=-1)]), children
        ),
    )


def test_execution_watch_detects_eval(watch_execution: None) -> None:
    # Guards against a vacuous fuzz test: the watch must notice code being run.
    global _WATCHING
    _WATCHING = True
    try:
        eval("hopfield_sentinel()")
    finally:
        _WATCHING = False
    detected = bool(_SENTINEL_CALLS) and bool(_EXEC_EVENTS)
    _SENTINEL_CALLS.clear()
    _EXEC_EVENTS.clear()
    assert detected


_trees = st.recursive(st.one_of(_names, _constants), _extend, max_leaves=25)


# Trees made of allowed constructs only, to stress constant folding (huge powers,
# overflowing functions) rather than the whitelist.
_allowed_leaves = st.one_of(
    st.sampled_from(["x", "u", "theta1", "pi", "E"]).map(lambda n: ast.Name(id=n, ctx=ast.Load())),
    st.one_of(
        st.integers(min_value=-(10**30), max_value=10**30),
        st.sampled_from([0, 1, 2, 9, 10, 999, 1000, 1001, 10**6]),
        st.floats(min_value=-1e300, max_value=1e300),
    ).map(lambda v: ast.Constant(value=v)),
)


def _allowed_extend(children: st.SearchStrategy[ast.expr]) -> st.SearchStrategy[ast.expr]:
    ops = st.sampled_from([ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.Pow])

    def call(name: str) -> st.SearchStrategy[ast.expr]:
        spec = FUNCTIONS[name]
        args = st.lists(children, min_size=spec.min_args, max_size=min(spec.max_args, 3))
        func = ast.Name(id=name, ctx=ast.Load())
        return args.map(lambda a: ast.Call(func=func, args=a, keywords=[]))

    return st.one_of(
        st.builds(lambda a, op, b: ast.BinOp(left=a, op=op(), right=b), children, ops, children),
        st.builds(lambda a: ast.UnaryOp(op=ast.USub(), operand=a), children),
        st.sampled_from(sorted(FUNCTIONS)).flatmap(call),
    )


_allowed_trees = st.recursive(_allowed_leaves, _allowed_extend, max_leaves=20)


def _unparse(node: ast.expr) -> str | None:
    try:
        return ast.unparse(ast.fix_missing_locations(ast.Expression(body=node)))
    except (ValueError, TypeError, AttributeError, RecursionError):
        return None


_TOKENS = [
    "x", "u", "theta1", "q", "1", "9", "2.5", "1e309", "0", "(", ")", "[", "]", "{", "}", ",",
    ".", ":", "=", ":=", "+", "-", "*", "**", "/", "//", "^", "@", "~", "<", "==", " ", "\n",
    "'s'", '"', "lambda", "for", "in", "if", "else", "and", "not", "yield", "await", "sin",
    "exp", "max", "__import__", "__class__", "hopfield_sentinel", "eval", "#", "\\", "θ", "j",
    "\x00", "\t",
]  # fmt: skip


@settings(
    max_examples=400,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(_trees)
def test_fuzz_random_syntax_trees(watch_execution: None, tree: ast.expr) -> None:
    text = _unparse(tree)
    if text is not None:
        _check_safe(text)


@settings(
    max_examples=400,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(_allowed_trees)
def test_fuzz_allowed_constructs(watch_execution: None, tree: ast.expr) -> None:
    text = _unparse(tree)
    if text is not None:
        start = time.perf_counter()
        _check_safe(text)
        assert time.perf_counter() - start < 2.0, text


@settings(
    max_examples=400,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(st.lists(st.sampled_from(_TOKENS), max_size=30).map("".join))
def test_fuzz_token_soup(watch_execution: None, text: str) -> None:
    _check_safe(text)


@settings(
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(st.text(max_size=60))
def test_fuzz_random_text(watch_execution: None, text: str) -> None:
    _check_safe(text)


@pytest.mark.parametrize(
    "text",
    [
        "hopfield_sentinel()",
        "__import__('builtins').hopfield_sentinel()",
        "sin.__globals__['hopfield_sentinel']()",
        "(lambda: hopfield_sentinel())()",
        "[hopfield_sentinel() for i in x]",
        "f'{hopfield_sentinel()}'",
        "x if hopfield_sentinel() else u",
        "max(x, hopfield_sentinel())",
        "eval('hopfield_sentinel()')",
        "().__class__.__bases__[0].__subclasses__()",
        "sin(x).func(hopfield_sentinel())",
    ],
)
def test_known_injection_attempts_do_not_execute(watch_execution: None, text: str) -> None:
    with pytest.raises(ExpressionError):
        parse_expression(text, names=NAMES)
    _check_safe(text)


# -- agreement with Python arithmetic ---------------------------------------------------------
_arith_leaves = st.one_of(
    st.sampled_from(["x", "u"]),
    st.integers(min_value=1, max_value=9).map(str),
    st.sampled_from(["0.5", "2.25", "1.5e1"]),
)


def _arith_extend(children: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
    return st.one_of(
        st.tuples(children, st.sampled_from(["+", "-", "*", "/"]), children).map(
            lambda t: f"({t[0]} {t[1]} {t[2]})"
        ),
        st.tuples(children, st.integers(min_value=0, max_value=3)).map(
            lambda t: f"({t[0]})**{t[1]}"
        ),
        st.tuples(st.sampled_from(["sin", "cos", "atan", "tanh"]), children).map(
            lambda t: f"{t[0]}({t[1]})"
        ),
        children.map(lambda c: f"-{c}"),
    )


@settings(max_examples=150, deadline=None)
@given(st.recursive(_arith_leaves, _arith_extend, max_leaves=12))
def test_valid_expressions_agree_with_python(text: str) -> None:
    point = {"x": 0.7, "u": -1.3}
    namespace = {"sin": math.sin, "cos": math.cos, "atan": math.atan, "tanh": math.tanh}
    try:
        # The test, not the library, evaluates the text to get a reference value.
        expected = eval(text, {"__builtins__": {}}, {**namespace, **point})
    except (ZeroDivisionError, OverflowError):
        return
    try:
        expr = parse_expression(text, names={"x", "u"})
    except ExpressionError as error:
        # Only exact division by zero may be refused.
        assert any(w in error.reason for w in ("zoo", "nan", "division by zero")), error
        return
    value = complex(expr.subs({sympy.Symbol(k, real=True): v for k, v in point.items()}).evalf())
    assert value.imag == pytest.approx(0.0, abs=1e-9)
    assert value.real == pytest.approx(expected, rel=1e-9, abs=1e-9)
