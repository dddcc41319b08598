"""A safe subset of BehaviorTree.CPP v4's script language (``Script code="..."``, the
pre/post-condition attributes), parsed by a small tokenizer and a recursive-descent parser and
evaluated over the blackboard. No Python ``eval``: only the operations below exist.

Subset (``docs/trees.md`` has the user-facing table)::

    program    := statement (';' statement)* ';'?
    statement  := NAME (':=' | '=' | '+=' | '-=' | '*=' | '/=') expr | expr
    expr       := or ('?' expr ':' expr)?
    or         := and ('||' and)*
    and        := compare ('&&' compare)*
    compare    := concat (('==' | '!=' | '<' | '<=' | '>' | '>=') concat)?
    concat     := sum ('..' sum)*
    sum        := product (('+' | '-') product)*
    product    := unary (('*' | '/') unary)*
    unary      := ('!' | '-') unary | atom
    atom       := NUMBER | 'string' | true | false | NAME | @NAME | '(' expr ')'

``NAME`` is a blackboard entry of the node's (sub)tree, ``@NAME`` one of the root blackboard.
``:=`` creates or overwrites an entry, ``=`` and the compound forms need it to exist. Numbers are
ints or floats (``/`` is real division); every result must be finite. This module is pure: the
caller supplies an ``Env`` that reads and writes the blackboard.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

__all__ = ["Env", "Program", "ScriptError", "ScriptSyntaxError", "parse", "truthy"]


class ScriptError(ValueError):
    """A script that cannot run: an unknown variable, a type mismatch, division by zero."""


class ScriptSyntaxError(ScriptError):
    """A script that does not parse; ``column`` is 1-based within the code."""

    def __init__(self, message: str, column: int) -> None:
        super().__init__(f"{message} at column {column}")
        self.column = column


class Env(Protocol):
    """Where a script's variables live (the blackboard, seen from one node)."""

    def exists(self, name: str) -> bool: ...

    def get(self, name: str) -> Any: ...

    def set(self, name: str, value: Any) -> None: ...


# --- tokens ---------------------------------------------------------------------------------------
_TOKEN = re.compile(
    r"""\s*(?:
      (?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
    | (?P<str>'[^']*')
    | (?P<name>@?[A-Za-z_][A-Za-z0-9_]*)
    | (?P<op>:=|\+=|-=|\*=|/=|==|!=|<=|>=|&&|\|\||\.\.|[-+*/<>!=?:;()])
    )""",
    re.VERBOSE,
)


@dataclass(frozen=True)
class _Tok:
    kind: str  # num, str, name, op, end
    text: str
    col: int


def _tokenize(code: str) -> list[_Tok]:
    toks: list[_Tok] = []
    pos = 0
    while True:
        while pos < len(code) and code[pos].isspace():
            pos += 1
        if pos >= len(code):
            break
        m = _TOKEN.match(code, pos)
        if not m or m.end() == pos:
            if code[pos] == "'":
                raise ScriptSyntaxError("unterminated string", pos + 1)
            raise ScriptSyntaxError(f"unexpected character {code[pos]!r}", pos + 1)
        kind = m.lastgroup or "op"
        toks.append(_Tok(kind, m.group(kind), m.start(kind) + 1))
        pos = m.end()
    toks.append(_Tok("end", "", len(code) + 1))
    return toks


# --- values ---------------------------------------------------------------------------------------
def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _kind(v: Any) -> str:
    if isinstance(v, bool):
        return "bool"
    if _is_num(v):
        return "number"
    if isinstance(v, str):
        return "string"
    return type(v).__name__


def truthy(v: Any) -> bool:
    """A value as a condition: bools, numbers (non-zero) and the strings true/false/1/0."""
    if isinstance(v, bool):
        return v
    if _is_num(v):
        return v != 0
    if isinstance(v, str) and v.strip().lower() in ("true", "false", "1", "0"):
        return v.strip().lower() in ("true", "1")
    raise ScriptError(f"{_kind(v)} {v!r} is not a condition (true/false or a number)")


def _finite(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        raise ScriptError("the result is not a finite number")
    return v


def _as_num(v: Any, op: str) -> int | float:
    if _is_num(v):
        return v  # type: ignore[no-any-return]
    raise ScriptError(f"operator {op} needs numbers, got {_kind(v)} {v!r}")


def _arith(op: str, a: Any, b: Any) -> Any:
    if op == "+" and isinstance(a, str) and isinstance(b, str):
        return a + b
    x, y = _as_num(a, op), _as_num(b, op)
    if op == "+":
        return _finite(x + y)
    if op == "-":
        return _finite(x - y)
    if op == "*":
        return _finite(x * y)
    if y == 0:
        raise ScriptError("division by zero")
    return _finite(x / y)


def _coerce_pair(a: Any, b: Any) -> tuple[Any, Any]:
    """A numeric string meets a number as that number (as BT.CPP's Any converts)."""
    if isinstance(a, str) and _is_num(b):
        try:
            return float(a), b
        except ValueError:
            return a, b
    if _is_num(a) and isinstance(b, str):
        try:
            return a, float(b)
        except ValueError:
            return a, b
    return a, b


def _compare(op: str, a: Any, b: Any) -> bool:
    a, b = _coerce_pair(a, b)
    if op == "==":
        return bool(a == b) and _kind(a) == _kind(b)
    if op == "!=":
        return not (bool(a == b) and _kind(a) == _kind(b))
    if not ((_is_num(a) and _is_num(b)) or (isinstance(a, str) and isinstance(b, str))):
        raise ScriptError(f"cannot order {_kind(a)} {a!r} and {_kind(b)} {b!r} with {op}")
    if op == "<":
        return bool(a < b)
    if op == "<=":
        return bool(a <= b)
    if op == ">":
        return bool(a > b)
    return bool(a >= b)


# --- syntax tree ----------------------------------------------------------------------------------
Node = Callable[[Env], Any]
"""A compiled expression: evaluates over an Env."""


@dataclass(frozen=True)
class Access:
    """One variable access in evaluation order, for the loader's data-flow check."""

    name: str
    write: bool


class _Parser:
    def __init__(self, code: str) -> None:
        self.toks = _tokenize(code)
        self.i = 0
        self.accesses: list[Access] = []

    def peek(self) -> _Tok:
        return self.toks[self.i]

    def take(self) -> _Tok:
        t = self.toks[self.i]
        self.i += 1
        return t

    def accept(self, *ops: str) -> _Tok | None:
        t = self.peek()
        if t.kind == "op" and t.text in ops:
            self.i += 1
            return t
        return None

    def expect(self, op: str) -> None:
        t = self.peek()
        if not (t.kind == "op" and t.text == op):
            raise ScriptSyntaxError(f"expected '{op}', found {_describe(t)}", t.col)
        self.i += 1

    def program(self) -> list[Node]:
        stmts: list[Node] = []
        while self.peek().kind != "end":
            if self.accept(";"):
                continue
            stmts.append(self.statement())
            t = self.peek()
            if t.kind != "end" and not (t.kind == "op" and t.text == ";"):
                raise ScriptSyntaxError(f"expected ';' or the end, found {_describe(t)}", t.col)
        if not stmts:
            raise ScriptSyntaxError("empty script", 1)
        return stmts

    def statement(self) -> Node:
        t, nxt = self.peek(), self.toks[self.i + 1]
        if (
            t.kind == "name"
            and nxt.kind == "op"
            and nxt.text in (":=", "=", "+=", "-=", "*=", "/=")
        ):
            if t.text in ("true", "false"):
                raise ScriptSyntaxError(f"cannot assign to {t.text}", t.col)
            self.i += 2
            value = self.expr()
            return self._assign(t.text, nxt.text, value)
        return self.expr()

    def _assign(self, name: str, op: str, value: Node) -> Node:
        if op != ":=":
            self.accesses.append(Access(name, write=False))
        self.accesses.append(Access(name, write=True))

        def run(env: Env) -> Any:
            new = value(env)
            if op == ":=" and not env.exists(name):
                env.set(name, _finite(new))
                return new
            if not env.exists(name):
                raise ScriptError(
                    f"variable '{name}' does not exist (create it with {name} := ...)"
                )
            old = env.get(name)
            if op != ":=" and op != "=":
                new = _arith(op[0], old, new)
            if old is not None and _kind(old) != _kind(new):
                raise ScriptError(
                    f"variable '{name}' holds a {_kind(old)}; cannot assign {_kind(new)} {new!r}"
                )
            if isinstance(old, float) and isinstance(new, int):
                new = float(new)  # a float entry stays a float (float ports read it)
            env.set(name, _finite(new))
            return new

        return run

    def expr(self) -> Node:
        cond = self.or_()
        if self.accept("?"):
            yes = self.expr()
            self.expect(":")
            no = self.expr()
            return lambda env: yes(env) if truthy(cond(env)) else no(env)
        return cond

    def or_(self) -> Node:
        left = self.and_()
        while self.accept("||"):
            right, prev = self.and_(), left
            left = _bind2(lambda a, b, env: truthy(a(env)) or truthy(b(env)), prev, right)
        return left

    def and_(self) -> Node:
        left = self.compare()
        while self.accept("&&"):
            right, prev = self.compare(), left
            left = _bind2(lambda a, b, env: truthy(a(env)) and truthy(b(env)), prev, right)
        return left

    def compare(self) -> Node:
        left = self.concat()
        t = self.accept("==", "!=", "<", "<=", ">", ">=")
        if t:
            right, op = self.concat(), t.text
            return _bind2(lambda a, b, env: _compare(op, a(env), b(env)), left, right)
        return left

    def concat(self) -> Node:
        left = self.sum()
        while self.accept(".."):
            right, prev = self.sum(), left
            left = _bind2(lambda a, b, env: _text(a(env)) + _text(b(env)), prev, right)
        return left

    def sum(self) -> Node:
        left = self.product()
        while t := self.accept("+", "-"):
            right, prev, op = self.product(), left, t.text
            left = _bind2(lambda a, b, env, op=op: _arith(op, a(env), b(env)), prev, right)
        return left

    def product(self) -> Node:
        left = self.unary()
        while t := self.accept("*", "/"):
            right, prev, op = self.unary(), left, t.text
            left = _bind2(lambda a, b, env, op=op: _arith(op, a(env), b(env)), prev, right)
        return left

    def unary(self) -> Node:
        if self.accept("!"):
            inner = self.unary()
            return lambda env: not truthy(inner(env))
        if self.accept("-"):
            inner = self.unary()
            return lambda env: -_as_num(inner(env), "-")
        return self.atom()

    def atom(self) -> Node:
        t = self.take()
        if t.kind == "num":
            value: Any = float(t.text) if any(c in t.text for c in ".eE") else int(t.text)
            if isinstance(value, float) and not math.isfinite(value):
                raise ScriptSyntaxError(f"number {t.text} is not finite", t.col)
            return lambda env: value
        if t.kind == "str":
            text = t.text[1:-1]
            return lambda env: text
        if t.kind == "name":
            if t.text in ("true", "false"):
                flag = t.text == "true"
                return lambda env: flag
            name = t.text
            self.accesses.append(Access(name, write=False))

            def read(env: Env) -> Any:
                if not env.exists(name):
                    raise ScriptError(f"variable '{name}' does not exist")
                return env.get(name)

            return read
        if t.kind == "op" and t.text == "(":
            inner = self.expr()
            self.expect(")")
            return inner
        raise ScriptSyntaxError(f"expected a value, found {_describe(t)}", t.col)


def _bind2(fn: Callable[..., Any], a: Node, b: Node) -> Node:
    return lambda env: fn(a, b, env)


def _text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and v.is_integer():
        return str(v)
    return str(v)


def _describe(t: _Tok) -> str:
    return "the end" if t.kind == "end" else f"'{t.text}'"


@dataclass(frozen=True)
class Program:
    """A parsed script: its source, its statements and the variables it reads and writes."""

    code: str
    statements: tuple[Node, ...]
    accesses: tuple[Access, ...]

    def run(self, env: Env) -> Any:
        """Run every statement in order; the value of the last one."""
        value: Any = None
        for stmt in self.statements:
            value = stmt(env)
        return value

    def test(self, env: Env) -> bool:
        """Run as a condition (``ScriptCondition``, ``_skipIf`` ...)."""
        return truthy(self.run(env))


def parse(code: str) -> Program:
    """Parse ``code``; ScriptSyntaxError (with the column) when it is not in the subset."""
    p = _Parser(code)
    stmts = p.program()
    return Program(code=code, statements=tuple(stmts), accesses=tuple(p.accesses))
