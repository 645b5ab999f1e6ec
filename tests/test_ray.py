"""``--executor ray`` (staxbt.executors): the local pool's rows, a killed worker, resuming.

Each test runs ``python -m staxbt.bench`` as a user would, on a local Ray instance of two CPUs
that the command starts itself.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from helpers import interruptible

pytest.importorskip("ray")

ROOT = Path(__file__).resolve().parent.parent
TIMING = ("mean_decision_s", "max_decision_s", "wall_s")  # the only columns that may differ


def _bench(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "staxbt.bench", "--robot", "foss", "--workers", "2",
            "--out", str(out), *extra]


def _rows(out: Path) -> list[dict]:
    with (out / "trials.csv").open() as f:
        return list(csv.DictReader(f))


def _keyed(rows: list[dict]) -> dict[tuple, dict]:
    return {(r["policy"], r["n_objects"], r["scene_index"]):
            {k: v for k, v in r.items() if k not in TIMING} for r in rows}


def test_ray_gives_the_local_pools_rows(tmp_path) -> None:
    sweep = ("--policies", "darss,baseline", "--objects", "6", "--trials", "4")
    for executor in ("local", "ray"):
        done = subprocess.run(_bench(tmp_path / executor, *sweep, "--executor", executor),
                              cwd=ROOT, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
    local, ray = _rows(tmp_path / "local"), _rows(tmp_path / "ray")
    assert len(local) == len(ray) == 8
    assert _keyed(local) == _keyed(ray)


def _task_workers() -> list[int]:
    """Ray worker processes running one of the sweep's tasks (their title: ray::_call)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if (entry / "cmdline").read_bytes().startswith(b"ray::_call"):
                    pids.append(int(entry.name))
            except OSError:
                continue
    return pids


def _sweep_killing_a_worker(out: Path, *extra: str) -> tuple[subprocess.CompletedProcess, int]:
    """The sweep, with one worker killed (SIGKILL) while it runs a trial."""
    proc = subprocess.Popen(_bench(out, "--policies", "darss", "--objects", "10", "--trials",
                                   "10", "--executor", "ray", *extra),
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = 0
    deadline = time.monotonic() + 300
    while proc.poll() is None and not killed and time.monotonic() < deadline:
        pids = _task_workers()
        if pids:
            os.kill(pids[0], signal.SIGKILL)
            killed = pids[0]
        time.sleep(0.05)
    stdout, stderr = proc.communicate(timeout=600)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr), killed


def test_a_killed_worker_is_retried_and_the_sweep_has_every_trial(tmp_path) -> None:
    done, killed = _sweep_killing_a_worker(tmp_path / "retried")
    assert killed, "no task ever ran"
    assert done.returncode == 0, done.stderr
    rows = _rows(tmp_path / "retried")
    assert sorted(int(r["scene_index"]) for r in rows) == list(range(10))
    assert not [r for r in rows if r["failure_reason"].startswith("lost")]
    # The retried trial is the same trial: every row as the local pool makes it.
    local = subprocess.run(_bench(tmp_path / "local", "--policies", "darss", "--objects", "10",
                                  "--trials", "10"), cwd=ROOT, capture_output=True, text=True,
                           timeout=600)
    assert local.returncode == 0, local.stderr
    assert _keyed(rows) == _keyed(_rows(tmp_path / "local"))


def test_a_trial_lost_for_good_is_a_failed_row_that_says_why(tmp_path) -> None:
    done, killed = _sweep_killing_a_worker(tmp_path / "lost", "--retries", "0")
    assert killed and done.returncode == 0, done.stderr
    rows = _rows(tmp_path / "lost")
    assert sorted(int(r["scene_index"]) for r in rows) == list(range(10))
    lost = [r for r in rows if r["failure_reason"].startswith("lost: ")]
    assert len(lost) == 1 and lost[0]["success"] == "0", [r["failure_reason"] for r in rows]
    assert "Worker" in lost[0]["failure_reason"] or "died" in lost[0]["failure_reason"]


def test_an_interrupted_ray_sweep_resumes_without_repeating_a_trial(tmp_path) -> None:
    out = tmp_path / "resumed"
    sweep = _bench(out, "--policies", "darss", "--objects", "10", "--trials", "12",
                   "--executor", "ray")
    proc = subprocess.Popen(sweep, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=interruptible)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "trials.csv").exists() and len(_rows(out)) >= 3:
            proc.send_signal(signal.SIGINT)
            break
        time.sleep(0.1)
    _, stderr = proc.communicate(timeout=120)
    first = _rows(out)
    assert proc.returncode == 130 and 3 <= len(first) < 12, (proc.returncode, stderr)
    again = subprocess.run(sweep, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    rows = _rows(out)
    assert rows[:len(first)] == first  # what was done stays, once
    assert sorted(int(r["scene_index"]) for r in rows) == list(range(12))


def test_a_dataset_made_on_ray_is_the_local_one(tmp_path) -> None:
    files = {}
    for executor in ("local", "ray"):
        out = tmp_path / executor
        done = subprocess.run([sys.executable, "-m", "staxbt.learn", "dataset", "--count", "3",
                               "--sensor", "ideal", "--seed", "3", "--out", str(out),
                               "--workers", "2", "--executor", executor, "--quiet"],
                              cwd=ROOT, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        with np.load(out / "shard-00000.npz") as data:
            files[executor] = {k: data[k] for k in data.files}
    assert files["local"].keys() == files["ray"].keys()
    assert all((files["local"][k] == files["ray"][k]).all() for k in files["local"])


def test_a_task_that_raises_is_retried_then_comes_back_failed_with_its_reason() -> None:
    import math

    from staxbt.executors import Failed, run_tasks

    out = list(run_tasks(math.sqrt, [4.0, -1.0, 9.0], 2, executor="ray", retries=1))
    failed = [r for r in out if isinstance(r, Failed)]
    assert sorted(r for r in out if not isinstance(r, Failed)) == [2.0, 3.0]
    assert len(failed) == 1 and failed[0].item == -1.0
    assert failed[0].reason == "ValueError: math domain error", failed[0].reason
