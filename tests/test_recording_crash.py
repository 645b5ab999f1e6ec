"""Recordings of killed trials: what the standard MCAP readers, --recover and --replay make
of them (a real subprocess is killed)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
from mcap.reader import NonSeekingReader, make_reader

from staxbt.bt.recorder import read_recording
from staxbt.debug import main as debug_main


def _ticks(path) -> int:
    try:
        return len(read_recording(path).ticks)
    except Exception:  # not written yet
        return 0


def _killed_trial(path, sig: int) -> int:
    """Start a recorded sim trial, let it record some ticks, send ``sig``; ticks seen."""
    proc = subprocess.Popen([sys.executable, "-m", "staxbt.run", "--record", str(path)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while _ticks(path) < 20 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        seen = _ticks(path)
        assert proc.poll() is None and seen >= 20, "the trial ended before it could be killed"
        proc.send_signal(sig)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    return seen


def _standard_ticks(path) -> tuple[int, int]:
    with open(path, "rb") as handle:
        seeking = sum(1 for _, c, _ in make_reader(handle).iter_messages() if c.topic == "/bt/tick")
    with open(path, "rb") as handle:
        streamed = sum(1 for _, c, _ in NonSeekingReader(handle).iter_messages()
                       if c.topic == "/bt/tick")
    return seeking, streamed


def test_after_sigkill_the_standard_readers_read_every_tick(tmp_path, capsys):
    path = tmp_path / "killed.mcap"
    seen = _killed_trial(path, signal.SIGKILL)
    seeking, streamed = _standard_ticks(path)
    assert seeking == streamed >= seen
    rec = read_recording(path)
    assert not rec.complete and len(rec.ticks) == seeking
    fixed = tmp_path / "fixed.mcap"
    assert debug_main([str(path), "--recover", str(fixed)]) == 0
    assert "incomplete: its trial did not end" in capsys.readouterr().out
    with open(fixed, "rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes  # indexed
        assert sum(1 for _, c, _ in reader.iter_messages() if c.topic == "/bt/tick") == seeking
    assert debug_main([str(path), "--replay"]) == 0
    out = capsys.readouterr().out
    assert "the recording is incomplete" in out and f"the {seeking} recorded ticks" in out


def test_after_sigterm_the_file_is_complete(tmp_path):
    path = tmp_path / "terminated.mcap"
    seen = _killed_trial(path, signal.SIGTERM)
    rec = read_recording(path)
    assert rec.complete and rec.end["interrupted"] and len(rec.ticks) >= seen
    with open(path, "rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None and summary.statistics.message_count > seen


def test_sigusr1_prints_every_threads_stack_and_the_trial_goes_on(tmp_path):
    # What to send a run that seems hung (kill -USR1 PID): the stacks say where it waits.
    path = tmp_path / "dumped.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "staxbt.run", "--record", str(path)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while _ticks(path) < 5 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert proc.poll() is None, "the trial ended before the signal"
        proc.send_signal(signal.SIGUSR1)
        _, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "most recent call first" in stderr and "staxbt" in stderr
    assert proc.returncode in (0, 1) and read_recording(path).complete  # it went on to its end


def test_recover_refuses_to_overwrite_its_source(tmp_path, capsys):
    path = tmp_path / "x.mcap"
    _killed_trial(path, signal.SIGKILL)
    assert debug_main([str(path), "--recover", str(path)]) == 2
    assert "is the recording itself" in capsys.readouterr().err


pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
