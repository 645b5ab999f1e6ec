"""Write tests/bt/data/scripting/btcpp_expected.json from BehaviorTree.CPP itself.

    g++ -std=c++17 tests/bt/btcpp/btrun.cpp -I BTCPP/include -L BTCPP/build \
        -lbehaviortree_cpp -Wl,-rpath,BTCPP/build -o /tmp/btrun
    python tests/bt/btcpp/expected.py /tmp/btrun

BTCPP is a checkout of BehaviorTree.CPP 4.10.0 (commit 879522c7) built with CMake; the
conformance test (tests/bt/test_bt_scripting.py) compares staxbt with the file this writes, so
CI needs no C++ toolchain.
"""

import json
import subprocess
import sys
from pathlib import Path

DATA = Path(__file__).parent.parent / "data" / "scripting"


def main(runner: str) -> None:
    keys = json.loads((DATA / "keys.json").read_text())
    expected = {}
    for name, names in sorted(keys.items()):
        out = subprocess.run([runner, str(DATA / f"{name}.xml"), "100", *names],
                             capture_output=True, text=True, check=False).stdout
        expected[name] = json.loads(out.replace("\n", " "))
    (DATA / "btcpp_expected.json").write_text(json.dumps(expected, indent=1) + "\n")
    print(f"wrote {len(expected)} results")


if __name__ == "__main__":
    main(sys.argv[1])
