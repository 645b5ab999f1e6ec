"""Running ``python -m staxbt.fetch peer`` and ``python -m staxbt.run --robot fetch`` as the
user does, in separate processes, reading their output line by line with the time of each."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from staxbt.world.scene import Scene, save_scenes

from helpers import box, interruptible, make_state, target_at

RATE = 10  # simulated seconds per wall-clock second: the tests' trials take seconds
START_TIMEOUT = 60.0


@dataclass
class Lines:
    """A process's merged stdout and stderr, each line with its arrival time."""

    proc: subprocess.Popen
    lines: list[tuple[float, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append((time.monotonic(), line.rstrip("\n")))

    def wait_for(self, prefix: str, timeout: float) -> tuple[float, str]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for t, line in list(self.lines):
                if line.startswith(prefix) or (prefix.startswith("*") and prefix[1:] in line):
                    return t, line
            if self.proc.poll() is not None and not self._thread.is_alive():
                break
            time.sleep(0.05)
        raise AssertionError(f"no line {prefix!r} within {timeout} s:\n{self.text}")

    def finish(self, timeout: float) -> int:
        code = self.proc.wait(timeout=timeout)
        self._thread.join(timeout=5)
        return code

    @property
    def text(self) -> str:
        return "\n".join(line for _, line in self.lines)


def _spawn(args: list[str], cwd: Path) -> Lines:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", *args], cwd=cwd, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            preexec_fn=interruptible)
    return Lines(proc)


class PeerProcess:
    """``python -m staxbt.fetch peer`` on a free port; ``command`` is the line it printed."""

    def __init__(self, cwd: Path, *extra: str) -> None:
        self.cwd = cwd
        self.out = _spawn(["staxbt.fetch", "peer", "--port", "0", "--rate", str(RATE),
                           *extra], cwd)
        _, self.command = self.out.wait_for("python -m staxbt.run --robot fetch",
                                            START_TIMEOUT)
        words = self.command.split()
        self.bridge = words[words.index("--bridge") + 1]
        self.can = words[words.index("--can") + 1]
        self.calibration = words[words.index("--calibration") + 1]

    def run(self, *extra: str) -> Lines:
        """The printed command (as a new user would type it) plus ``extra`` options."""
        return _spawn([*self.command.split()[2:], *extra], self.cwd)

    def stop(self) -> str:
        """SIGINT, as Ctrl-C; the peer's last line: the valve's state at the end."""
        if self.out.proc.poll() is None:
            self.out.proc.send_signal(signal.SIGINT)
        self.out.finish(timeout=30)
        return self.out.lines[-1][1] if self.out.lines else ""


def interrupted_recording(cwd: Path, timeout: float) -> tuple[int, Lines]:
    """A trial against a fresh peer, recorded to ``cwd/trial.mcap`` and stopped by Ctrl-C once
    its first step is printed: its exit status and its output."""
    peer = PeerProcess(cwd)
    try:
        run = peer.run("--record", str(cwd / "trial.mcap"))
        run.wait_for("step  1:", timeout)
        run.proc.send_signal(signal.SIGINT)
        try:
            return run.finish(15), run
        except subprocess.TimeoutExpired:
            run.proc.send_signal(signal.SIGUSR1)  # staxbt.cli: every thread's stack
            time.sleep(2.0)
            run.proc.kill()
            run.finish(15)
            raise AssertionError(f"still running 15 s after Ctrl-C:\n{run.text}") from None
    finally:
        peer.stop()


def stack_scene(path: Path) -> Path:
    """A box on a low board that spans the shelf, in front of the target: the first action can
    only be a suction move of the box (the board carries it and has no room to be pushed)."""
    state = make_state([box("board", (0.76, 0.10, 0.015), (0.0, 0.0, 0.0), (200, 60, 60)),
                        box("top", (0.12, 0.08, 0.11), (0.0, 0.0, 0.015), (60, 60, 200))],
                       target=target_at(0.0, -0.15), support={"top": "board"})
    save_scenes(path, [Scene(state, seed=7)])
    return path
