"""BT.CPP v4 scripting: the language, Script / Precondition / the condition attributes, and
`python -m staxbt.trees run` — against what BehaviorTree.CPP 4.10 itself gives.

The trees are tests/bt/data/scripting/*.xml; tests/bt/data/scripting/btcpp_expected.json holds
the status, tick count and blackboard entries BT.CPP 4.10.0 printed for each
(tests/bt/btcpp/expected.py says how it was made), so CI needs no C++ build.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import py_trees
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from staxbt.bt.loader import TreeLoadError, load_tree
from staxbt.bt.ports import input_port
from staxbt.bt.registry import builtin_registry
from staxbt.bt.script import (
    Environment,
    ScriptRuntimeError,
    ScriptSyntaxError,
    parse_script,
)
from staxbt.bt.scripting import TreeScriptError
from staxbt.trees import main as trees_main

DATA = Path(__file__).parent / "data" / "scripting"
EXPECTED = json.loads((DATA / "btcpp_expected.json").read_text())


def run_tree(path: Path, capsys, *args: str) -> tuple[int, dict | None, str]:
    code = trees_main(["run", str(path), "--json", "--blackboard", "--period", "0", *args])
    out = capsys.readouterr()
    return code, (json.loads(out.out) if out.out.strip() else None), out.err


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_a_tree_gives_what_btcpp_gives(name, capsys):
    expected = EXPECTED[name]
    code, report, err = run_tree(DATA / f"{name}.xml", capsys)
    if "error" in expected:  # BT.CPP threw while ticking: staxbt stops with a clean error
        assert code == 2 and report is None
        assert err.startswith("error at tick 1: ") and f"{name}.xml:3:" in err
        return
    assert code == 0
    assert (report["status"], report["ticks"]) == (expected["status"], expected["ticks"])
    for key, value in expected.items():
        if key in ("status", "ticks", "btlog"):  # the .btlog is tests/test_btlog.py's
            continue
        ours = report["blackboard"].get(key)
        if value is None or isinstance(value, str):
            assert ours == value, key
        else:
            assert isinstance(ours, int | float) and math.isclose(ours, value), key


def test_the_conformance_set_covers_scripting():
    texts = {path.name: path.read_text() for path in DATA.glob("*.xml")}
    assert len(EXPECTED) >= 15 and set(EXPECTED) == {name[:-4] for name in texts}
    assert sum("<SubTree" in text for text in texts.values()) >= 2
    uses = " ".join(texts.values())
    for construct in ("<Script ", "<ScriptCondition", "<Precondition", "_skipIf", "_successIf",
                      "_failureIf", "_while", "_onSuccess", "_onFailure", "_onHalted", "_post"):
        assert construct in uses, construct


def test_run_prints_the_status_and_tick_count_as_json(capsys):
    code = trees_main(["run", str(DATA / "precondition_running_child.xml"), "--json",
                       "--period", "0"])
    assert code == 0
    assert capsys.readouterr().out == '{"status": "SUCCESS", "ticks": 3}\n'


def test_run_stops_at_max_ticks(capsys):
    # on_halted_reactive fails at tick 4; two ticks leave it RUNNING.
    code, report, _ = run_tree(DATA / "on_halted_reactive.xml", capsys, "--max-ticks", "2")
    assert code == 0 and (report["status"], report["ticks"]) == ("RUNNING", 2)


def test_run_refuses_a_tree_that_needs_a_robot(capsys):
    code = trees_main(["run", "trees/stax_ray.xml"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("trees/stax_ray.xml:14: <Perceive> is a staxbt node, which needs a "
                          "robot")


def test_run_reports_a_script_error_with_its_line(tmp_path, capsys):
    tree = tmp_path / "bad.xml"
    tree.write_text('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Sequence>\n'
                    '  <Script code="n := 0"/>\n  <Script code="n := n + \'a\'"/>\n'
                    "</Sequence>\n</BehaviorTree>\n</root>\n")
    code = trees_main(["run", str(tree)])
    err = capsys.readouterr().err
    assert code == 2
    assert err == (f"error at tick 1: {tree}:5: Script \"n := n + 'a'\": Operation not "
                   "permitted\n")


def test_run_reports_a_syntax_error_with_line_and_column(tmp_path, capsys):
    tree = tmp_path / "bad.xml"
    tree.write_text('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n'
                    '<Script code="n := (1 + 2"/>\n</BehaviorTree>\n</root>\n')
    assert trees_main(["run", str(tree)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{tree}:3: <Script> code=\"n := (1 + 2\": script error at column "
                          "12: unexpected the end of the script (expected ')')")


# --- the language, on cases whose answer is known -------------------------------------------


def evaluate(text: str, storage: dict | None = None, enums: dict | None = None):
    storage = {} if storage is None else storage
    return parse_script(text).run(Environment(storage, lambda name: name, enums or {}))


@pytest.mark.parametrize(("text", "value"), [
    ("1 + 2 * 3", 7.0),            # * binds tighter than +
    ("(1 + 2) * 3", 9.0),
    ("10 - 4 - 3", 3.0),           # left associative
    ("-2 * 3", -6.0),              # prefix binds tightest
    ("1 | 2 == 3", 1.0),           # BT.CPP: | binds tighter than ==: (1 | 2) == 3
    ("2 < 3 < 4", 1.0),            # chained comparison
    ("3 > 2 > 2", 0.0),
    ("1 == 1 && 0 == 1", 0.0),
    ("0 || 1", 1.0),
    ("5 > 3 ? 'yes' : 'no'", "yes"),
    ("0 ? 1 : 0 ? 2 : 3", 3),      # the else branch nests to the right
    ("'a' .. 'b' .. 1", "ab1"),
    ("2.5 .. ''", "2.500000"),     # reals as %f, as BT.CPP's cast<std::string>
    ("'x' + 'y'", "xy"),
    ("0x10 & 0x18", 16.0),
    ("~0", -1.0),
    ("!0", 1.0),
    ("7 / 2", 3.5),
    ("3", 3),                      # an integer literal stays an integer
    ("true", 1.0),                 # true is the number 1.0
    ("'true' == 1", 1.0),          # a string compared with a number is read as one
    ("'abc' < 'abd'", 1.0),
    ("3 == 3.00000001", 1.0),      # doubles compare within float's epsilon, as IsSame
])
def test_expressions(text, value):
    result = evaluate(text)
    assert result == value and type(result) is type(value)


def test_the_last_statement_is_the_value_and_statements_need_no_semicolon():
    storage: dict = {}
    assert evaluate("a := 1; b := a + 1 c := b * 10", storage) == 20.0
    assert storage == {"a": 1, "b": 2.0, "c": 20.0}


def test_assignment_operators_and_types():
    storage: dict = {}
    evaluate("n := 3; n += 1; s := 'a'; s += 'b'; r := 0.5; r *= 4", storage)
    assert storage == {"n": 4, "s": "ab", "r": 2.0}
    assert type(storage["n"]) is int  # an int entry stays int (Any::copyInto)
    with pytest.raises(ScriptRuntimeError, match="Invalid floating point"):
        evaluate("n += 0.5", storage)
    with pytest.raises(ScriptRuntimeError, match="doesn't exist, yet"):
        evaluate("m = 1", storage)
    with pytest.raises(ScriptRuntimeError, match="can't be converted"):
        evaluate("s = 3", storage)


def test_enums_and_the_root_blackboard():
    storage = {"@limit": 4}
    assert evaluate("FAST * 2", enums={"FAST": 3}) == 6.0
    assert evaluate("@limit > 3", storage) == 1.0


@pytest.mark.parametrize(("text", "message"), [
    ("2 && 1", "not castable to bool"),
    ("'a' - 1", "Operation not permitted"),
    ("-'a'", "Invalid operator for std::string"),
    ("1.5 | 1", "not an integer"),
    ("missing + 1", "Variable not found: missing"),
])
def test_runtime_errors(text, message):
    with pytest.raises(ScriptRuntimeError, match=message):
        evaluate(text)


@pytest.mark.parametrize(("text", "column", "problem"), [
    ("x := 3abc", 6, "invalid token '3abc'"),
    ("x := 1.e3", 6, "invalid token '1.e3'"),
    ("x := 'open", 6, "the string is not closed"),
    ("a + b := 1", 7, "only a blackboard name"),
    ("x := #", 6, "invalid character '#'"),
    ("   ", 1, "the script is empty"),
])
def test_syntax_errors_say_where(text, column, problem):
    with pytest.raises(ScriptSyntaxError) as caught:
        parse_script(text)
    assert caught.value.column == column and problem in caught.value.problem


_atoms = st.integers(min_value=0, max_value=50).map(str)


def _expressions():
    return st.recursive(_atoms, lambda inner: st.one_of(
        st.tuples(inner, st.sampled_from(["+", "-", "*"]), inner).map(" ".join),
        inner.map(lambda e: f"({e})"),
        inner.map(lambda e: f"-{e}" if not e.startswith("-") else e)), max_leaves=8)


@settings(max_examples=200, deadline=None)
@given(_expressions())
def test_arithmetic_agrees_with_python_on_generated_expressions(text):
    # + - * and unary minus bind as in Python; BT.CPP computes in doubles.
    expected = float(eval(text))  # the text holds digits and operators only
    assert evaluate(text) == pytest.approx(expected)


# --- ports as BT.CPP parses them --------------------------------------------------------------


@pytest.mark.parametrize(("text", "value"), [("3", 3), ("-1", -1), ("2.5", 2), ("2abc", 2),
                                             ("0x5", 0), ("3 ", 3)])
def test_int_literals_read_as_btcpp_reads_them(text, value):
    # BT.CPP 4.10 loads each of these (std::from_chars reads the leading number).
    assert input_port("n", "int").parse_literal(text) == value


@pytest.mark.parametrize("text", ["+3", " 3", "three", "", "2147483648", "--1"])
def test_int_literals_btcpp_refuses(text):
    with pytest.raises(ValueError, match="expects a whole number"):
        input_port("n", "int").parse_literal(text)


@pytest.mark.parametrize(("text", "value"), [("true", True), ("True", True), ("TRUE", True),
                                             ("1", True), ("false", False), ("False", False),
                                             ("FALSE", False), ("0", False)])
def test_bool_literals(text, value):
    assert input_port("b", "bool").parse_literal(text) is value


@pytest.mark.parametrize("text", ["tRue", " true", "true ", "yes", "on", "2"])
def test_bool_literals_btcpp_refuses(text):
    with pytest.raises(ValueError, match="expects true or false"):
        input_port("b", "bool").parse_literal(text)


def test_a_script_number_reaches_a_typed_port():
    # Scripts compute in doubles; an int port reads 3.0 as 3, as BT.CPP's Any::cast does.
    xml = ('<root BTCPP_format="4"><BehaviorTree ID="M"><Sequence>'
           '<Script code="n := 1 + 2"/>'
           '<Repeat num_cycles="{n}"><Script code="k := 1"/></Repeat>'
           "</Sequence></BehaviorTree></root>")
    py_trees.blackboard.Blackboard.clear()
    loaded = load_tree(xml, builtin_registry())
    for _ in range(3):
        loaded.tree.tick()
    assert loaded.root.status == py_trees.common.Status.SUCCESS


def test_a_failing_while_script_stops_the_tick_with_its_source():
    # A script error while ticking names the node's line, the attribute and the script.
    xml = ('<root BTCPP_format="4"><BehaviorTree ID="M">'
           '<RetryUntilSuccessful num_attempts="3" _while="missing"><AlwaysFailure/>'
           "</RetryUntilSuccessful></BehaviorTree></root>")
    py_trees.blackboard.Blackboard.clear()
    loaded = load_tree(xml, builtin_registry())
    with pytest.raises(TreeScriptError, match="_while \"missing\": Variable not found"):
        loaded.tree.tick()


def test_script_errors_in_subtree_literals_are_found_at_load():
    xml = ('<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M">'
           '<SubTree ID="S" _skipIf="(("/></BehaviorTree>'
           '<BehaviorTree ID="S"><AlwaysSuccess/></BehaviorTree></root>')
    with pytest.raises(TreeLoadError, match=r'<SubTree> _skipIf="\(\(": script error at '
                                            "column 3"):
        load_tree(xml, builtin_registry())


def test_run_halts_what_still_runs_and_reports_a_failing_on_halted(tmp_path, capsys):
    tree = tmp_path / "halt.xml"
    tree.write_text('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n'
                    '<RetryUntilSuccessful num_attempts="-1" _onHalted="missing += 1">\n'
                    "  <AlwaysFailure/>\n</RetryUntilSuccessful>\n</BehaviorTree>\n</root>\n")
    assert trees_main(["run", str(tree), "--max-ticks", "2", "--period", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error at halting after tick 2: {tree}:3: _onHalted \"missing += "
                          "1\": The blackboard entry [missing] doesn't exist")


def test_a_registered_enum_reads_as_its_number_in_a_tree():
    registry = builtin_registry()
    registry.register_enum("GENTLE", 2)
    xml = ('<root BTCPP_format="4"><BehaviorTree ID="M">'
           '<Script code="speed := GENTLE * 0.25"/></BehaviorTree></root>')
    py_trees.blackboard.Blackboard.clear()
    loaded = load_tree(xml, registry)
    loaded.tree.tick()
    assert py_trees.blackboard.Blackboard.storage["/speed"] == 0.5
    with pytest.raises(ValueError, match="cannot be a script name"):
        registry.register_enum("true", 1)
