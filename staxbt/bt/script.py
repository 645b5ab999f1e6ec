"""BehaviorTree.CPP v4's script language: parsed at load, run against the blackboard.

A script is what ``<Script code="..."/>``, ``<Precondition if="...">`` and the pre/post
condition attributes (``_skipIf``, ``_onSuccess``, ...) hold::

    skip_destack := false; tries := 0
    tries += 1; done := tries >= 3 && skip_destack == false
    mode == 'fast' ? speed := 2.0 : speed := 0.5

The grammar is parsed with Lark (LALR), from a tokenizer that follows BT.CPP's
``script_tokenizer.cpp`` (``'single-quoted'`` strings, ``0x1F`` hex, ``@key`` for the root
blackboard, ``3abc`` an invalid token). The operators and their binding, low to high, are
BT.CPP's ``script_parser.cpp``: assignment ``:= = += -= *= /=``; ternary ``?:``; ``||``;
``&&``; chained comparisons ``== != < <= > >=``; ``| ^``; ``&``; ``+ - ..``; ``* /``; prefix
``- ~ !``. Statements are separated by ``;`` (or nothing, as in BT.CPP).

Values follow BT.CPP's ``operators.hpp``: literals ``3`` and ``0x10`` are integers, ``true``
is the number 1.0, every arithmetic result is a real number; ``..`` joins strings and numbers;
a string compared with a number is read as a number (``'true'`` is 1, an enum name its value);
``&&`` and ``||`` need numbers that are 0 or 1 and evaluate both sides; ``=`` assigns only an
entry that exists, ``:=`` creates it; an assignment converts to the entry's current type as
``Any::copyInto`` does.

Where BT.CPP would throw at the first tick, staxbt refuses at load: an assignment to
something other than a blackboard key (``a + b := 1``), or an empty script.

Holds: :class:`ScriptSyntaxError`, :class:`ScriptRuntimeError`, :class:`Program`,
:func:`parse_script`, :class:`Environment`, :data:`NODE_STATUS_ENUMS`.
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from functools import cache, lru_cache
from typing import Any

from lark import Lark, Token, Tree
from lark.exceptions import UnexpectedInput
from lark.lexer import Lexer

#: BT.CPP's ``registerScriptingEnums<NodeStatus>()``: the statuses by name.
NODE_STATUS_ENUMS: Mapping[str, int] = {"IDLE": 0, "RUNNING": 1, "SUCCESS": 2, "FAILURE": 3,
                                        "SKIPPED": 4}
# float's epsilon, as BT.CPP's IsSame compares doubles with it.
_EPSILON = 1.1920928955078125e-07
_INT64 = (-(2**63), 2**63 - 1)


class ScriptSyntaxError(ValueError):
    """A script that does not parse: what is wrong and at which column (1-based)."""

    def __init__(self, problem: str, column: int) -> None:
        super().__init__(f"column {column}: {problem}")
        self.problem = problem
        self.column = column


class ScriptRuntimeError(RuntimeError):
    """A script that parsed but cannot run on these values (BT.CPP throws the same)."""


# ---------------------------------------------------------------------------------------------
# Tokens, as BT.CPP's tokenizer makes them.

_TWO_CHAR = {"..": "DOTDOT", "&&": "ANDAND", "||": "OROR", "==": "EQ", "!=": "NE", "<=": "LE",
             ">=": "GE", ":=": "ASSIGN", "+=": "ASSIGN", "-=": "ASSIGN", "*=": "ASSIGN",
             "/=": "ASSIGN"}
_ONE_CHAR = {"+": "PLUS", "-": "MINUS", "*": "STAR", "/": "SLASH", "&": "AMP", "|": "PIPE",
             "^": "CARET", "~": "TILDE", "!": "BANG", "<": "LT", ">": "GT", "=": "ASSIGN",
             "?": "QUESTION", ":": "COLON", "(": "LPAR", ")": "RPAR", ";": "_SEMI"}


def _ident_start(c: str) -> bool:
    return c.isascii() and (c.isalpha() or c in "_@")


def _ident_char(c: str) -> bool:
    return c.isascii() and (c.isalnum() or c == "_")


def _scan_number(text: str, i: int) -> tuple[int, str]:
    """End of the number starting at ``i`` and its kind: INT, REAL, HEX or an error."""
    n = len(text)
    if text.startswith(("0x", "0X"), i):
        j = i + 2
        while j < n and text[j] in "0123456789abcdefABCDEF":
            j += 1
        if j == i + 2 or (j < n and (text[j] == "." or _ident_char(text[j]))):
            while j < n and (_ident_char(text[j]) or text[j] == "."):
                j += 1
            return j, "BAD"
        return j, "HEX"
    j, kind = i, "INT"
    while j < n and text[j].isdigit():
        j += 1
    if j < n and text[j] == "." and not text.startswith("..", j):
        if j + 1 < n and text[j + 1].isdigit():
            kind, j = "REAL", j + 1
            while j < n and text[j].isdigit():
                j += 1
        else:
            j += 1
            while j < n and (_ident_char(text[j]) or text[j] == "."):
                j += 1
            return j, "BAD"
    if j < n and text[j] in "eE":
        kind, j = "REAL", j + 1
        if j < n and text[j] in "+-":
            j += 1
        if j >= n or not text[j].isdigit():
            return j, "BAD"
        while j < n and text[j].isdigit():
            j += 1
    if j < n and _ident_start(text[j]):
        while j < n and _ident_char(text[j]):
            j += 1
        return j, "BAD"
    return j, kind


def tokenize(text: str) -> Iterator[Token]:
    """BT.CPP's tokens of ``text`` as Lark tokens; raises :class:`ScriptSyntaxError`."""
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in " \t\n\r":
            i += 1
            continue
        if c == "'":
            end = text.find("'", i + 1)
            if end < 0:
                raise ScriptSyntaxError("the string is not closed (a ' is missing)", i + 1)
            yield _token("STRING", text[i + 1:end], i)
            i = end + 1
        elif c.isdigit():
            end, kind = _scan_number(text, i)
            if kind == "BAD":
                raise ScriptSyntaxError(f"invalid token '{text[i:end]}'", i + 1)
            yield _token(kind, text[i:end], i)
            i = end
        elif _ident_start(c):
            end = i + 1
            while end < n and _ident_char(text[end]):
                end += 1
            word = text[i:end]
            yield _token("BOOL" if word in ("true", "false") else "NAME", word, i)
            i = end
        elif text[i:i + 2] in _TWO_CHAR:
            yield _token(_TWO_CHAR[text[i:i + 2]], text[i:i + 2], i)
            i += 2
        elif c in _ONE_CHAR:
            yield _token(_ONE_CHAR[c], c, i)
            i += 1
        else:
            raise ScriptSyntaxError(f"invalid character {c!r}", i + 1)


def _token(kind: str, value: str, index: int) -> Token:
    return Token(kind, value, start_pos=index, line=1, column=index + 1)


class _BtLexer(Lexer):
    """Feeds Lark the tokens of :func:`tokenize`."""

    def __init__(self, _conf: Any) -> None:
        pass

    def lex(self, data: str) -> Iterator[Token]:  # type: ignore[override]
        yield from tokenize(data)


# Low to high binding, as script_parser.cpp's binding powers.
_GRAMMAR = r"""
start: _SEMI* statement (_SEMI* statement)* _SEMI*
?statement: expr
?expr: NAME ASSIGN expr          -> assign
     | ternary
?ternary: or_expr QUESTION expr COLON ternary  -> ternary
     | or_expr
?or_expr: or_expr OROR and_expr   -> binary
     | and_expr
?and_expr: and_expr ANDAND cmp    -> binary
     | cmp
?cmp: bitor (_cmp_op bitor)+      -> compare
     | bitor
!_cmp_op: EQ | NE | LT | GT | LE | GE
?bitor: bitor (PIPE | CARET) bitand  -> binary
     | bitand
?bitand: bitand AMP add           -> binary
     | add
?add: add (PLUS | MINUS | DOTDOT) mul  -> binary
     | mul
?mul: mul (STAR | SLASH) unary    -> binary
     | unary
?unary: (MINUS | TILDE | BANG) unary  -> prefix
     | atom
?atom: INT -> integer
     | HEX -> integer
     | REAL -> real
     | BOOL -> boolean
     | STRING -> string
     | NAME -> name
     | LPAR expr RPAR -> group

%declare NAME ASSIGN QUESTION COLON OROR ANDAND EQ NE LT GT LE GE PIPE CARET AMP PLUS MINUS
%declare DOTDOT STAR SLASH TILDE BANG INT HEX REAL BOOL STRING LPAR RPAR _SEMI
"""


@cache
def _parser() -> Lark:
    return Lark(_GRAMMAR, parser="lalr", lexer=_BtLexer, maybe_placeholders=False)


_EXPECTED_WORDS = {"NAME": "a name", "INT": "a number", "STRING": "a string",
                   "LPAR": "'('", "RPAR": "')'", "COLON": "':'", "MINUS": "'-'"}


def _syntax_error(text: str, error: UnexpectedInput) -> ScriptSyntaxError:
    token = getattr(error, "token", None)
    if token is None or token.type == "$END":
        where = len(text) + 1
        got = "the end of the script"
    else:
        where = token.column
        got = f"'{token.value}'"
    if token is not None and token.type == "ASSIGN":
        return ScriptSyntaxError(f"only a blackboard name can stand left of '{token.value}'",
                                 where)
    expected = sorted(getattr(error, "expected", ()) or ())
    hint = ", ".join(_EXPECTED_WORDS[e] for e in expected if e in _EXPECTED_WORDS)
    problem = f"unexpected {got}" + (f" (expected {hint})" if hint else "")
    return ScriptSyntaxError(problem, where)


# ---------------------------------------------------------------------------------------------
# Values and evaluation.

Value = Any  # int (BT.CPP int64), float (double), str, or any other blackboard object


def _is_number(value: Value) -> bool:
    return isinstance(value, int | float)  # bool is an int: BT.CPP stores bools as int64


def _to_int(value: Value) -> int:
    """BT.CPP ``Any::cast<int64_t>``: a real number only if it has no fraction."""
    if isinstance(value, float):
        if not value.is_integer() or not _INT64[0] <= value <= _INT64[1]:
            raise ScriptRuntimeError("Invalid floating point to integer conversion")
        return int(value)
    return int(value)


def _to_bool(value: Value) -> bool:
    """BT.CPP ``Any::cast<bool>`` of a number: only 0 and 1 are booleans."""
    if _is_number(value) and value in (0, 1):
        return bool(value)
    raise ScriptRuntimeError("Logic operators are not allowed if one of the operands is not "
                             "castable to bool")


def _string_to_double(text: str, enums: Mapping[str, int]) -> float:
    if text == "true":
        return 1.0
    if text == "false":
        return 0.0
    if text in enums:
        return float(enums[text])
    return _parse_double(text)


_DOUBLE = re.compile(r"-?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|inf(?:inity)?|nan)",
                     re.IGNORECASE)


def _parse_double(text: str) -> float:
    """std::from_chars of a double: a leading number (no '+' or blank before it)."""
    match = _DOUBLE.match(text)
    if match is None:
        raise ScriptRuntimeError(f"Any failed string to number conversion ('{text}')")
    return float(match.group())


def _text(value: Value) -> str:
    """BT.CPP ``cast<std::string>``: reals as ``%f`` (``2.500000``), integers plainly."""
    if isinstance(value, float):
        return f"{value:f}"
    return str(int(value)) if _is_number(value) else str(value)


def _divide(a: float, b: float) -> float:
    if b == 0:
        return math.nan if a == 0 or math.isnan(a) else math.copysign(math.inf, a) * \
            math.copysign(1.0, b)
    return a / b


_ARITHMETIC: dict[str, Callable[[float, float], float]] = {
    "+": operator.add, "-": operator.sub, "*": operator.mul, "/": _divide}
_BITWISE: dict[str, Callable[[int, int], int]] = {
    "&": operator.and_, "|": operator.or_, "^": operator.xor}
_COMPARE: dict[str, Callable[[Any, Any], bool]] = {
    "==": lambda a, b: _same(a, b), "!=": lambda a, b: not _same(a, b),
    "<": operator.lt, ">": operator.gt, "<=": operator.le, ">=": operator.ge}


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return abs(a - b) <= _EPSILON
    return a == b


class Environment:
    """What a script runs against: the blackboard through a key resolver, and the enums.

    ``resolve`` maps a script name to the py_trees key it means in the node's scope (the
    loader's SubTree scopes); ``storage`` is the blackboard's dictionary.
    """

    def __init__(self, storage: dict[str, Any], resolve: Callable[[str], str],
                 enums: Mapping[str, int]) -> None:
        self.storage = storage
        self.resolve = resolve
        self.enums = enums

    def read(self, name: str) -> Value:
        if name in self.enums:
            return float(self.enums[name])
        key = self.resolve(name)
        if key not in self.storage:
            raise ScriptRuntimeError(f"Variable not found: {name}")
        return self.storage[key]


@dataclass(frozen=True)
class Program:
    """A parsed script: its text and its statements, ready to run."""

    text: str
    statements: tuple[Tree, ...] = field(repr=False)

    def run(self, env: Environment) -> Value:
        """Run every statement; the last one's value (BT.CPP's script result)."""
        value: Value = None
        for statement in self.statements:
            value = _evaluate(statement, env)
        return value

    def test(self, env: Environment) -> bool:
        """The script's result as a condition (BT.CPP's ``.cast<bool>()``)."""
        return _condition(self.run(env), env)


def _condition(value: Value, env: Environment) -> bool:
    if isinstance(value, str):
        return bool(_string_to_double(value, env.enums))
    if value is None:
        raise ScriptRuntimeError("the script gave no value to test")
    return _to_bool(value)


@lru_cache(maxsize=1024)
def parse_script(text: str) -> Program:
    """Parse a script; raises :class:`ScriptSyntaxError` with its column. Cached: the loader
    checks a script, then builds its node, from the same text."""
    if not text.strip():
        raise ScriptSyntaxError("the script is empty", 1)
    try:
        tree = _parser().parse(text)
    except ScriptSyntaxError:
        raise
    except UnexpectedInput as error:
        raise _syntax_error(text, error) from None
    return Program(text, tuple(tree.children))


def _evaluate(node: Tree | Token, env: Environment) -> Value:
    kind = node.data if isinstance(node, Tree) else node.type
    return _EVALUATORS[kind](node, env)


def _integer(node: Tree, _env: Environment) -> int:
    text = str(node.children[0])
    value = int(text, 16) if text[:2] in ("0x", "0X") else int(text)
    if not _INT64[0] <= value <= _INT64[1]:
        # from_chars leaves the value 0 on overflow: BT.CPP's literal is 0.
        return 0
    return value


def _prefix(node: Tree, env: Environment) -> Value:
    op, operand = node.children
    value = _evaluate(operand, env)
    if isinstance(value, str):
        raise ScriptRuntimeError("Invalid operator for std::string")
    if not _is_number(value):
        raise ScriptRuntimeError("ExprUnaryArithmetic: undefined")
    if op == "-":
        return -float(value)
    if op == "~":
        if not _INT64[0] <= value <= _INT64[1]:
            raise ScriptRuntimeError("Number out of range for bitwise operation")
        return float(~int(value))
    return float(not value)


def _binary(node: Tree, env: Environment) -> Value:
    left_node, op, right_node = node.children
    left, right = _evaluate(left_node, env), _evaluate(right_node, env)
    op = str(op)
    for side, value in (("left", left), ("right", right)):
        if value is None:
            raise ScriptRuntimeError(f"The {side} operand of the operator [{op}] is not "
                                     "initialized")
    if _is_number(left) and _is_number(right):
        return _numeric(op, left, right)
    if isinstance(left, str) and isinstance(right, str) and op == "+":
        return left + right
    strings = isinstance(left, str) + isinstance(right, str)
    if op == ".." and strings and (strings == 2 or _is_number(left) or _is_number(right)):
        return _text(left) + _text(right)
    raise ScriptRuntimeError("Operation not permitted")


def _numeric(op: str, left: Value, right: Value) -> Value:
    if op in _ARITHMETIC:
        return _ARITHMETIC[op](float(left), float(right))
    if op in _BITWISE:
        try:
            return float(_BITWISE[op](_to_int(left), _to_int(right)))
        except ScriptRuntimeError:
            raise ScriptRuntimeError("Binary operators are not allowed if one of the operands "
                                     "is not an integer") from None
    if op in ("&&", "||"):
        a, b = _to_bool(left), _to_bool(right)
        return float(a and b) if op == "&&" else float(a or b)
    raise ScriptRuntimeError("Operation not permitted")  # '..' of two numbers


def _compare(node: Tree, env: Environment) -> float:
    operands = node.children[0::2]
    ops = [str(op) for op in node.children[1::2]]
    left = _evaluate(operands[0], env)
    for op, operand in zip(ops, operands[1:], strict=True):
        right = _evaluate(operand, env)
        for side, value in (("left", left), ("right", right)):
            if value is None:
                raise ScriptRuntimeError(f"The {side} operand of the operator [{op}] is not "
                                         "initialized")
        a, b = _comparable(left, right, env)
        if not _COMPARE[op](a, b):
            return 0.0
        left = right
    return 1.0


def _comparable(left: Value, right: Value, env: Environment) -> tuple[Any, Any]:
    if _is_number(left) and _is_number(right):
        return float(left), float(right)
    if isinstance(left, str) and isinstance(right, str):
        return left, right
    if isinstance(left, str) and _is_number(right):
        return _string_to_double(left, env.enums), float(right)
    if _is_number(left) and isinstance(right, str):
        return float(left), _string_to_double(right, env.enums)
    raise ScriptRuntimeError(f"Can't mix different types in Comparison. Left operand "
                             f"[{type(left).__name__}] right operand [{type(right).__name__}]")


def _ternary(node: Tree, env: Environment) -> Value:
    condition, _q, then, _c, otherwise = node.children
    value = _evaluate(condition, env)
    if isinstance(value, str):
        truth = _parse_double(value) != 0.0
    elif _is_number(value):
        truth = float(value) != 0.0
    else:
        raise ScriptRuntimeError("the condition of '?' is not a number or a string")
    return _evaluate(then if truth else otherwise, env)


def _assign(node: Tree, env: Environment) -> Value:
    name, op, expression = node.children
    name, op = str(name), str(op)
    key = env.resolve(name)
    if key not in env.storage and op != ":=":
        raise ScriptRuntimeError(f"The blackboard entry [{name}] doesn't exist, yet. If you "
                                 "want to create a new one, use the operator [:=] instead of "
                                 "[=]")
    value = _evaluate(expression, env)
    if value is None:
        raise ScriptRuntimeError(f"The right operand of the operator [{op}] is not initialized")
    current = env.storage.get(key)
    if op in (":=", "="):
        new = _converted(name, value, current, env)
    else:
        new = _converted(name, _compound(op, value, current, name), current, env)
    env.storage[key] = new
    return new


def _compound(op: str, value: Value, current: Value, name: str) -> Value:
    if current is None:
        raise ScriptRuntimeError(f"The left operand of the operator [{op}] is not initialized")
    if _is_number(value):
        if not _is_number(current):
            raise ScriptRuntimeError("This Assignment operator can't be used with a "
                                     "non-numeric type")
        return _ARITHMETIC[op[0]](float(current), float(value))
    if isinstance(value, str) and op == "+=":
        return _text(current) + value
    raise ScriptRuntimeError(f"Operator not supported for strings (entry [{name}])")


def _converted(name: str, value: Value, current: Value, env: Environment) -> Value:
    """``Any::copyInto``: keep the entry's type where it has one."""
    if current is None:
        return value
    if isinstance(value, str) and not isinstance(current, str):
        if _is_number(current):
            return _copy_number(_string_to_double(value, env.enums), current)
        raise ScriptRuntimeError(f"Error assigning a value to entry [{name}]: the right "
                                 f"operand is a string, can't convert to "
                                 f"{type(current).__name__}")
    if type(value) is type(current) or (isinstance(value, str) and isinstance(current, str)):
        return value
    if _is_number(value) and _is_number(current):
        return _copy_number(value, current)
    raise ScriptRuntimeError(f"Error assigning a value to entry [{name}] with type "
                             f"[{type(current).__name__}]: the right operand has type "
                             f"[{type(value).__name__}] and can't be converted")


def _copy_number(value: Value, current: Value) -> Value:
    # An int entry (a bool is one: BT.CPP keeps it as int64) takes only whole numbers.
    return float(value) if isinstance(current, float) else _to_int(value)


_EVALUATORS: dict[str, Callable[[Any, Environment], Value]] = {
    "integer": _integer,
    "real": lambda node, _env: float(str(node.children[0])),
    "boolean": lambda node, _env: 1.0 if node.children[0] == "true" else 0.0,
    "string": lambda node, _env: str(node.children[0]),
    "name": lambda node, env: env.read(str(node.children[0])),
    "group": lambda node, env: _evaluate(node.children[1], env),
    "prefix": _prefix,
    "binary": _binary,
    "compare": _compare,
    "ternary": _ternary,
    "assign": _assign,
}
