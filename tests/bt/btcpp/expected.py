"""Write tests/bt/data/scripting/btcpp_expected.json from BehaviorTree.CPP itself.

    g++ -std=c++17 tests/bt/btcpp/btrun.cpp -I BTCPP/include -L BTCPP/build \
        -lbehaviortree_cpp -Wl,-rpath,BTCPP/build -o /tmp/btrun
    g++ -std=c++17 tests/bt/btcpp/btlog.cpp -I BTCPP/include -I BTCPP/3rdparty -L BTCPP/build \
        -lbehaviortree_cpp -Wl,-rpath,BTCPP/build -o /tmp/btlog
    python tests/bt/btcpp/expected.py /tmp/btrun /tmp/btlog

For each tree: the status, tick count and blackboard entries btrun prints, and from the
.btlog that BT.CPP's FileLogger2 writes, its trees (the XML before <TreeNodesModel>) and its
transitions as [uid, status] pairs.

BTCPP is a checkout of BehaviorTree.CPP 4.10.0 (commit 879522c7) built with CMake; the
conformance test (tests/bt/test_bt_scripting.py) compares staxbt with the file this writes, so
CI needs no C++ toolchain.
"""

import json
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

DATA = Path(__file__).parent.parent / "data" / "scripting"


def btlog(logger: str, tree: Path) -> dict | None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "t.btlog"
        done = subprocess.run([logger, str(tree), str(out)], capture_output=True, check=False)
        if done.returncode != 0:
            return None  # BT.CPP threw
        data = out.read_bytes()
    size = struct.unpack_from("<i", data, 19)[0]
    xml = data[23:23 + size].decode()
    rest = data[23 + size + 8:]
    pairs = [[int.from_bytes(rest[i + 6:i + 8], "little"), rest[i + 8]]
             for i in range(0, len(rest), 9)]
    return {"trees": xml[:xml.index("<TreeNodesModel>")].strip(), "transitions": pairs}


def main(runner: str, logger: str) -> None:
    keys = json.loads((DATA / "keys.json").read_text())
    expected = {}
    for name, names in sorted(keys.items()):
        out = subprocess.run([runner, str(DATA / f"{name}.xml"), "100", *names],
                             capture_output=True, text=True, check=False).stdout
        expected[name] = json.loads(out.replace("\n", " "))
        log = btlog(logger, DATA / f"{name}.xml")
        if log is not None:
            expected[name]["btlog"] = log
    (DATA / "btcpp_expected.json").write_text(json.dumps(expected, indent=1) + "\n")
    print(f"wrote {len(expected)} results")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
