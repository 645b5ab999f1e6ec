"""`python -m staxbt.debug FILE.mcap --btlog OUT.btlog`: a recorded trial in BT.CPP's FileLogger2
format, read back here by a reader written from the format's description (not staxbt's code):

    "BTCPP4-FileLogger2", a protocol byte (1), int32 LE length N, N bytes of XML, int64 LE first
    timestamp (µs since the epoch), then 9-byte transitions: 6-byte LE µs after the first,
    uint16 LE node uid, uint8 status (0 IDLE, 1 RUNNING, 2 SUCCESS, 3 FAILURE, 4 SKIPPED).
"""

from __future__ import annotations

import json
import struct
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from staxbt.bt.recorder import read_recording
from staxbt.bt.trial import DEFAULT_TREE, run_tree_trial
from staxbt.config import DEFAULT
from staxbt.debug import main as debug_main
from staxbt.robots.foss import FossRobot

from helpers import generated

DATA = Path(__file__).parent / "bt" / "data" / "scripting"
EXPECTED = json.loads((DATA / "btcpp_expected.json").read_text())
CODES = {"INVALID": 0, "RUNNING": 1, "SUCCESS": 2, "FAILURE": 3}


def read_btlog(path: Path) -> tuple[str, int, list[tuple[int, int, int]]]:
    data = path.read_bytes()
    assert data[:18] == b"BTCPP4-FileLogger2" and data[18] == 1
    (size,) = struct.unpack("<i", data[19:23])
    xml = data[23:23 + size].decode("utf-8")
    (first,) = struct.unpack("<q", data[23 + size:31 + size])
    body = data[31 + size:]
    assert len(body) % 9 == 0
    records = [(int.from_bytes(body[i:i + 6], "little"),
                int.from_bytes(body[i + 6:i + 8], "little"), body[i + 8])
               for i in range(0, len(body), 9)]
    return xml, first, records


def record(tmp_path: Path, tree: Path, objects: int = 8, horizon: int = 16) -> Path:
    scene = generated(objects, 1, 5)[0]
    path = tmp_path / "trial.mcap"
    run_tree_trial(FossRobot(DEFAULT, scene), DEFAULT, scene, tree, horizon=horizon,
                   seed=scene.seed, record=path)
    return path


def to_btlog(mcap: Path, tmp_path: Path, capsys) -> Path:
    out = tmp_path / "trial.btlog"
    assert debug_main([str(mcap), "--btlog", str(out)]) == 0
    assert "transitions" in capsys.readouterr().out
    return out


def test_a_default_trial_reads_back_as_the_recording_says(tmp_path, capsys):
    before = time.time()
    mcap = record(tmp_path, DEFAULT_TREE)
    xml, first, records = read_btlog(to_btlog(mcap, tmp_path, capsys))
    rec = read_recording(mcap)
    assert before * 1e6 <= first <= time.time() * 1e6

    # The XML: every node once, uids 1..n, every transition's uid among them.
    root = ET.fromstring(xml)
    uids = sorted(int(e.attrib["_uid"]) for e in root.iter() if "_uid" in e.attrib)
    assert uids == list(range(1, len(uids) + 1))
    assert {uid for _, uid, _ in records} <= set(uids)
    paths = {e.attrib["_fullpath"] for e in root.iter("SubTree")}
    assert paths == {e.attrib["_fullpath"] for e in root.iter("BehaviorTree")} - {""}
    used = {e.tag for tree in root.iter("BehaviorTree") for e in tree.iter()} - {"BehaviorTree"}
    models = {e.attrib["ID"] for e in root.find("TreeNodesModel")}
    assert used - {"SubTree"} <= models

    # Replaying the transitions gives each node the status the recording holds after each
    # tick, and every status a node showed while ticked is among its transitions that tick.
    status = {}
    times = [round(tick["t"] * 1e6) for tick in rec.ticks]
    assert [t for t, _, _ in records] == sorted(t for t, _, _ in records)
    for k, tick in enumerate(rec.ticks):
        end = times[k + 1] if k + 1 < len(times) else float("inf")
        window = [(uid, code) for t, uid, code in records if times[k] <= t < end]
        for uid, code in window:
            status[uid] = code
        for node in tick["nodes"]:
            if node["status"] != "INVALID" and node["uid"] != 1:
                assert (node["uid"], CODES[node["status"]]) in window or \
                    status.get(node["uid"]) == CODES[node["status"]]
        after = {int(uid): CODES[s] for uid, s in tick["after"].items()}
        last = k == len(rec.ticks) - 1
        for uid in uids:
            if uid == 1 and last:
                continue  # BT.CPP resets a finished root to IDLE
            assert status.get(uid, 0) == after.get(uid, 0), (k, uid)
    assert records[-2][1:] == (1, CODES[rec.ticks[-1]["root"]]) and records[-1][1:] == (1, 0)


@pytest.mark.parametrize("name", sorted(n for n, e in EXPECTED.items() if "btlog" in e))
def test_the_btlog_is_the_one_btcpp_writes(name, tmp_path, capsys):
    # The same tree run by BT.CPP 4.10 under its FileLogger2 (tests/bt/btcpp/expected.py):
    # the same instances, uids and ports, and the same transitions in the same order.
    expected = EXPECTED[name]["btlog"]
    mcap = record(tmp_path, DATA / f"{name}.xml", objects=4, horizon=4)
    xml, _, records = read_btlog(to_btlog(mcap, tmp_path, capsys))

    def shape(element: ET.Element) -> tuple:
        return (element.tag, element.attrib,
                [shape(c) for c in element if c.tag != "TreeNodesModel"])

    assert shape(ET.fromstring(xml)) == shape(ET.fromstring(expected["trees"] + "</root>"))
    assert [[uid, code] for _, uid, code in records] == expected["transitions"]


def test_a_name_without_btlog_is_refused(tmp_path, capsys):
    mcap = record(tmp_path, DEFAULT_TREE, horizon=2)
    assert debug_main([str(mcap), "--btlog", str(tmp_path / "trial.log")]) == 2
    assert "Groot2 reads only files ending in .btlog — name it trial.btlog" in \
        capsys.readouterr().err
