"""The check / model command bodies, and a whole tree file loaded from disk."""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
from pathlib import Path

from staxbt.bt.cli import main_check, main_model, main_table
from staxbt.bt.loader import load_tree

from bt_support import S, line_of

DATA = Path(__file__).parent / "data"


def test_check_accepts_a_valid_file(registry):
    out, err = io.StringIO(), io.StringIO()
    assert main_check(DATA / "recovery_demo.xml", registry, stdout=out, stderr=err) == 0
    assert out.getvalue() == (f"OK: {DATA / 'recovery_demo.xml'}: main tree 'Search' is valid "
                              "(2 trees)\n")
    assert err.getvalue() == ""


def test_check_prints_each_problem_and_returns_2(registry):
    path = DATA / "broken.xml"
    text = path.read_text()
    out, err = io.StringIO(), io.StringIO()
    assert main_check(path, registry, stdout=out, stderr=err) == 2
    lines = err.getvalue().splitlines()
    assert lines[0].startswith(f"{path}:{line_of(text, 'num_attempts=')}: port 'num_attempts' "
                               "expects a whole number, got 'three'")
    assert lines[1] == (f"{path}:{line_of(text, '<Scriptd/>')}: unknown node type <Scriptd> — "
                        "did you mean <Scripted>?")
    assert lines[2] == f"{path}: 2 problems; the tree was not loaded"
    assert out.getvalue() == ""


def test_check_reports_an_unreadable_file_without_a_traceback(registry, tmp_path):
    err = io.StringIO()
    assert main_check(tmp_path / "missing.xml", registry, stderr=err) == 2
    assert "cannot read the tree file" in err.getvalue()


def test_model_writes_a_groot2_file(registry, tmp_path):
    out = io.StringIO()
    target = tmp_path / "model.xml"
    assert main_model(registry, target, stdout=out) == 0
    assert out.getvalue() == f"wrote the Groot2 node model to {target}\n"
    ids = {e.attrib["ID"] for e in ET.parse(target).getroot().find("TreeNodesModel")}
    assert {"RecoveryNode", "Scripted"} <= ids


def test_model_and_table_to_a_stream(registry):
    stream = io.StringIO()
    assert main_model(registry, stream) == 0
    assert stream.getvalue().startswith('<root BTCPP_format="4">')
    stream = io.StringIO()
    assert main_table(registry, stream) == 0
    assert stream.getvalue().startswith("| Node | Kind | Description | Ports |")


def test_model_reports_an_unwritable_path(registry, tmp_path):
    err = io.StringIO()
    assert main_model(registry, tmp_path / "no" / "dir" / "model.xml", stderr=err) == 2
    assert "cannot write the Groot2 node model" in err.getvalue()


def test_demo_file_runs_with_recovery_and_remapped_scopes(registry, log):
    loaded = load_tree(DATA / "recovery_demo.xml", registry)
    loaded.tree.tick()
    assert loaded.root.status == S
    assert log.take() == [("tick", "move"), ("tick", "reset_arm"), ("tick", "move")]
    source = loaded.source_of(loaded.find("move")[0])
    text = (DATA / "recovery_demo.xml").read_text()
    assert (source.line, source.tree_id) == (line_of(text, 'name="move"'), "ExecuteWithRecovery")
    assert source.path == "Search/search/execute/Timeout/recover/move"
    assert dict(loaded.blackboard_seeds) == {"/execute/budget_ms": "2000"}
