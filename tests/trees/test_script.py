"""The script subset (behaviors.script): BT.CPP's operators and precedence, assignment rules,
errors with a column, and nothing of Python reachable (no eval)."""

from __future__ import annotations

from typing import Any

import pytest

from behaviors.script import ScriptError, ScriptSyntaxError, parse


class Env(dict):
    def exists(self, name: str) -> bool:
        return name in self

    def get(self, name: str, default: Any = None) -> Any:
        return self[name]

    def set(self, name: str, value: Any) -> None:
        self[name] = value


def run(code: str, **variables: Any) -> tuple[Any, Env]:
    env = Env(variables)
    return parse(code).run(env), env


def test_declare_then_compute() -> None:
    _, env = run("A:=1; B:=A+2")
    assert env == {"A": 1, "B": 3}


@pytest.mark.parametrize(
    ("code", "value"),
    [
        ("2 + 3 * 4", 14),
        ("(2 + 3) * 4", 20),
        ("10 / 4", 2.5),
        ("-2 * 3 + 1", -5),
        ("7 - 2 - 1", 4),
        ("1 < 2 && 2 <= 2 && 3 > 2 && 3 >= 4", False),
        ("1 == 1 || 1 / 0 == 1", True),  # || short-circuits like BT.CPP's
        ("!(1 != 1)", True),
        ("'a' .. 'b' .. 3", "ab3"),
        ("'ab' + 'c'", "abc"),
        ("2 > 1 ? 'yes' : 'no'", "yes"),
        ("'3' == 3", True),  # a numeric string meets a number as that number
        ("'abc' < 'abd'", True),
        ("1.5e2", 150.0),
        ("true && !false", True),
    ],
)
def test_operators_and_precedence(code: str, value: Any) -> None:
    assert run(code)[0] == value


def test_assignment_rules() -> None:
    _, env = run("n := 1; n = n + 1; n += 3; n *= 2; n -= 1; n /= 3")
    assert env["n"] == 3.0
    _, env = run("speed = 1", speed=0.5)
    assert env["speed"] == 1.0 and isinstance(env["speed"], float)  # a float entry stays float
    with pytest.raises(ScriptError, match="variable 'm' does not exist .*m := "):
        run("m = 1")
    with pytest.raises(ScriptError, match="holds a number; cannot assign string 'x'"):
        run("A := 1; A = 'x'")
    with pytest.raises(ScriptError, match="variable 'q' does not exist"):
        run("q + 1")


@pytest.mark.parametrize(
    ("code", "message"),
    [
        ("A := 1 / 0", "division by zero"),
        ("A := 1e308 * 10", "not a finite number"),
        ("A := 'a' * 2", "operator \\* needs numbers"),
        ("'a' && true", "is not a condition"),
        ("1 < 'x'", "cannot order"),
    ],
)
def test_runtime_errors(code: str, message: str) -> None:
    with pytest.raises(ScriptError, match=message):
        run(code)


@pytest.mark.parametrize(
    ("code", "column"),
    [
        ("A := ", 6),
        ("A := 1 +", 9),
        ("A := 'abc", 6),
        ("A := #", 6),
        ("1 2", 3),
        ("(1", 3),
        ("", 1),
        ("__import__('os')", 11),
        ("open('f').read()", 10),
        ("A.b := 1", 2),
        ("x := [1]", 6),
        ("true := 1", 1),
        ("A := 1e999", 6),
    ],
)
def test_syntax_errors_give_the_column(code: str, column: int) -> None:
    with pytest.raises(ScriptSyntaxError) as exc:
        parse(code)
    assert exc.value.column == column, str(exc.value)


def test_accesses_are_listed_in_evaluation_order() -> None:
    prog = parse("a := b + 1; c += a")
    assert [(x.name, x.write) for x in prog.accesses] == [
        ("b", False),
        ("a", True),
        ("a", False),
        ("c", False),
        ("c", True),
    ]
