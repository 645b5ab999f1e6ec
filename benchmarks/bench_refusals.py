"""How fast, and in how little memory, staxbt refuses each case of the refusal corpus.

    python benchmarks/bench_refusals.py

Each case runs as a new user would run it, ``python -m staxbt.<command> ...`` in a fresh process;
the figures are its wall time and peak resident memory. Goal: every case under 5 s and 1 GB.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from refusal_corpus import cases


def main() -> None:
    rows = []
    for name, command, args, files in cases():
        with tempfile.TemporaryDirectory() as tmp:
            for filename, data in files.items():
                (Path(tmp) / filename).write_bytes(data)
            argv = [sys.executable, "-m", f"staxbt.{command}",
                    *[a.replace("{dir}", tmp) for a in args]]
            start = time.perf_counter()
            proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            _, status, usage = os.wait4(proc.pid, 0)
            wall = time.perf_counter() - start
            err = proc.stderr.read().decode(errors="replace").strip().splitlines()
            proc.stderr.close()
            code = os.waitstatus_to_exitcode(status)
            rows.append((name, code, wall, usage.ru_maxrss / 1024, err[0] if err else ""))
    width = max(len(r[0]) for r in rows)
    for name, code, wall, mib, line in rows:
        print(f"{name:{width}s}  exit {code}  {wall:5.2f} s  {mib:6.0f} MiB  {line[:70]}")
    print(f"{len(rows)} cases: exit 2 for {sum(r[1] == 2 for r in rows)}; slowest "
          f"{max(r[2] for r in rows):.2f} s; most memory {max(r[3] for r in rows):.0f} MiB")


if __name__ == "__main__":
    main()
