"""``--robot fetch`` end to end against ``python -m staxbt.fetch peer``: every byte over the
real protocols (rosbridge v2 JSON on a websocket, CAN frames from the DBC over socketcand), the
two programs in their own processes, as a user runs them."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from staxbt.bt.recorder import read_recording

from fetch_wire import PeerProcess, interrupted_recording, stack_scene

TRIAL_TIMEOUT = 180
# The default shelf's trial: 5-11 steps, 24-65 s over the wire here, 164 s with two benchmark
# workers on the same 2 cores; its horizon of 20 steps would take about twice the longest.
DEFAULT_TRIAL_TIMEOUT = 480


def _outcomes(path) -> list[dict]:
    return read_recording(path).topic("/robot/outcome")


def _no_traceback(text: str) -> None:
    assert "Traceback" not in text, text


def _valve(line: str) -> dict[str, str]:
    """The peer's last line: 'peer: valve vacuum=on pressure=... kPa holding=box commands=n'."""
    assert line.startswith("peer: valve "), line
    return dict(re.findall(r"(\w+)=(\S+)", line))


def _nothing_dropped(peer_text: str, run_text: str) -> None:
    """The software let go of an object only to place it: every release the peer saw the
    vacuum switched off for was one of the robot's placements."""
    released = [line for line in peer_text.splitlines()
                if "lets go of" in line and "the vacuum was switched off" in line]
    placements = [line for line in run_text.splitlines()
                  if line.startswith("fetch: vacuum off: placing")]
    assert len(released) <= len(placements), (released, placements)


@pytest.fixture
def stack(tmp_path):
    return stack_scene(tmp_path / "stack.json")


def _recorded_trial(tmp_path, *peer_args: str,
                    timeout: float = TRIAL_TIMEOUT) -> tuple[str, str, str]:
    """A recorded trial against a fresh peer that must end in its verdict, exit at once with
    the verdict's status, read back with ``staxbt.debug`` (the same verdict, one recorded
    step per printed one) and leave nothing held or dropped: the verdict, the run's and
    the peer's output."""
    peer = PeerProcess(tmp_path, *peer_args)
    try:
        run = peer.run("--record", str(tmp_path / "trial.mcap"))
        code = run.finish(timeout)
    finally:
        last = peer.stop()
    _no_traceback(run.text)
    ended, line = next(((t, line) for t, line in run.lines
                        if line.startswith(("SUCCESS: ", "FAILURE: "))), (0.0, run.text))
    verdict = line.split(":")[0]
    assert (verdict, code) in (("SUCCESS", 0), ("FAILURE", 1)), run.text
    assert run.lines[-1][0] - ended < 2.0  # the process exits at once after the trial
    assert "fetch: vacuum off: placing seen" in run.text
    debug = subprocess.run([sys.executable, "-m", "staxbt.debug", str(tmp_path / "trial.mcap")],
                           capture_output=True, text=True, timeout=120)
    assert debug.returncode == 0, debug.stderr
    assert "robot fetch" in debug.stdout and f"verdict: {verdict}" in debug.stdout
    steps = re.findall(r"^step +\d+: ", run.text, re.MULTILINE)
    assert len(read_recording(tmp_path / "trial.mcap").topic("/step")) == len(steps) > 0
    assert _valve(last)["holding"] == "nothing"
    _nothing_dropped(peer.out.text, run.text)
    return verdict, run.text, peer.out.text


def test_the_default_trial_over_the_wire_reveals_the_target_and_reads_back(tmp_path):
    # The default 10-object shelf and the default tree, as a user first runs them. Which moves
    # DARSS makes varies from run to run (the wire's timing moves the base's last millimetre,
    # README "What is simplified"); benchmarks/bench_wire_trials.py measures how often it
    # reveals the target (README "The real Fetch": every one of its last 40 trials).
    verdict, run, _ = _recorded_trial(tmp_path, timeout=DEFAULT_TRIAL_TIMEOUT)
    assert verdict == "SUCCESS", run


def test_a_stack_trial_over_the_wire_lifts_the_top_off_first(tmp_path, stack):
    # A box on a board in front of the target: one suction move reveals it, so the first
    # step's kind and what the peer's cup held are certain.
    verdict, run, peer = _recorded_trial(tmp_path, "--scene", str(stack))
    assert verdict == "SUCCESS", run
    # The robot names objects by its own tracks; the peer by their true ids.
    assert re.search(r"step +1: (destack|rearrange|stack) seen\d+ .* -> done", run)
    assert "peer: the cup holds top" in peer


# Each fault, the scene it needs (a suction move for the valve's faults) and what it must end in:
# a step's outcome (status, words of its reason) in the recording, or the trial's robot fault.
FAULTS = {
    "invalid-joints": (False, ("kinematic_failure", "INVALID_JOINTS (-2)"), None),
    "tolerance": (False, ("aborted", "PATH_TOLERANCE_VIOLATED (-4)"), None),
    "preempt": (False, ("preempted", "preempted"), None),
    "runstop": (False, ("run_stopped", "run-stopped"), None),
    "no-seal": (True, ("suction_lost", "no seal"), None),
    "vacuum-lost": (True, ("suction_lost", "vacuum lost while carrying"), None),
    "can-silent": (True, None, "robot fault: the suction valve is silent"),
    "silent-status": (False, None, "robot fault: the arm controller is silent"),
    "nan-joints": (False, None, "robot fault: invalid joint state: shoulder_pan_joint is null"),
    "drop-socket": (False, None, "robot fault: lost the ROS bridge"),
    "base-stuck": (False, None, "robot fault: the base made no progress for 5 s"),
}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_each_fault_ends_in_its_outcome_and_drops_nothing(fault, tmp_path, stack):
    suction, outcome, failure = FAULTS[fault]
    scene = ["--scene", str(stack)] if suction else []
    peer = PeerProcess(tmp_path, "--fault", fault, *scene)
    try:
        run = peer.run("--max-steps", "2", "--record", str(tmp_path / "trial.mcap"))
        code = run.finish(TRIAL_TIMEOUT)
    finally:
        last = peer.stop()
    _no_traceback(run.text + peer.out.text)
    assert f"fault {fault}" in peer.out.text or fault in ("no-seal", "vacuum-lost", "can-silent")
    if outcome is not None:  # logged by the robot; recorded too when it ended an action's step
        status, words = outcome
        logged = [line for line in run.text.splitlines()
                  if line.startswith(f"fetch: {status}: ") and words in line]
        recorded = [o for o in _outcomes(tmp_path / "trial.mcap")
                    if o["status"] == status and words in o["reason"]]
        assert logged or recorded, run.text
        assert code in (0, 1)
    if failure is not None:
        assert code == 1
        assert failure in run.text, run.text
    valve = _valve(last)
    _nothing_dropped(peer.out.text, run.text)
    if fault == "can-silent":  # the valve went silent holding the top box: still held
        assert valve["vacuum"] == "on" and valve["holding"] == "top", last
    if fault == "no-seal":
        assert valve["holding"] == "nothing" and valve["vacuum"] == "off", last
    if fault == "runstop":
        assert "run-stop released: going on" in run.text


def test_a_lost_bridge_is_reported_within_two_seconds(tmp_path):
    peer = PeerProcess(tmp_path, "--fault", "drop-socket")
    try:
        run = peer.run("--max-steps", "2")
        dropped, _ = peer.out.wait_for("peer: fault drop-socket", TRIAL_TIMEOUT)
        reported, _ = run.wait_for("FAILURE: robot fault: lost the ROS bridge", 10)
        assert run.finish(30) == 1
    finally:
        peer.stop()
    assert reported - dropped < 2.0


def test_ctrl_c_mid_trial_exits_cleanly_and_keeps_the_recording(tmp_path):
    code, run = interrupted_recording(tmp_path, TRIAL_TIMEOUT)
    assert code == 130, run.text
    assert "interrupted" in run.text
    _no_traceback(run.text)
    recording = read_recording(tmp_path / "trial.mcap")
    assert recording.topic("/trial/end")[0]["interrupted"] is True
    assert len(recording.topic("/step")) >= 1


def _check(peer: PeerProcess, tmp_path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "staxbt.fetch", "check", "--bridge", peer.bridge,
                           "--can", peer.can, "--calibration", str(tmp_path / peer.calibration)],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)


def test_check_passes_against_the_peer_and_names_what_is_missing(tmp_path):
    peer = PeerProcess(tmp_path)
    try:
        ok = _check(peer, tmp_path)
    finally:
        peer.stop()
    assert ok.returncode == 0, ok.stdout + ok.stderr
    lines = ok.stdout.splitlines()
    assert any(re.match(r"ok +/joint_states +\d+\.\d Hz", line) for line in lines), ok.stdout
    assert any(line.startswith("ok") and "valve on socketcand" in line for line in lines)
    assert not any(line.startswith("MISSING") for line in lines)

    peer = PeerProcess(tmp_path, "--missing", "/odom")
    try:
        bad = _check(peer, tmp_path)
    finally:
        peer.stop()
    assert bad.returncode == 1
    missing = [line for line in bad.stdout.splitlines() if line.startswith("MISSING")]
    assert missing and all("/odom" in line or "odom ->" in line for line in missing), bad.stdout
    _no_traceback(bad.stdout + bad.stderr)


def test_check_without_a_robot_fails_in_one_line_per_item(tmp_path):
    out = subprocess.run([sys.executable, "-m", "staxbt.fetch", "check", "--bridge",
                          "ws://127.0.0.1:9", "--can", "socketcand:127.0.0.1:9:valve",
                          "--calibration", str(tmp_path / "none.toml")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1
    lines = [line for line in out.stdout.splitlines() if line.startswith("MISSING")]
    assert len(lines) == 3, out.stdout  # the bridge, the valve, the calibration
    assert "rosbridge_websocket.launch" in lines[0]
    _no_traceback(out.stdout + out.stderr)
