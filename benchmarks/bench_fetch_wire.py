"""The Fetch over the wire: a camera frame, an arm goal and a whole step, beside ``sim``.

    python benchmarks/bench_fetch_wire.py                  # 20 frames, 20 goals, 3 steps
    python benchmarks/bench_fetch_wire.py --steps 5 --rate 20 --wire-rate 1

The peer (``python -m staxbt.fetch peer``: the rosbridge-v2 server, the simulated Fetch in
SAPIEN and the valve on socketcand) runs in a subprocess on loopback, as the robot's bridge
runs on another machine; this process is the robot's side (roslibpy, perception, planning).
With two cores or more each process is pinned to a core of its own (the peer to the last, this
one, and ``sim``, to the first). Times are wall-clock, medians and 90th percentiles over the
runs unless a row says otherwise. It prints Markdown tables.

1. **Camera** (a peer at ``--wire-rate``, default 1: real time). ``Bridge.snapshot`` of the
   640x480 rgb8 / 16UC1 / camera_info topics with the robot's stamp matcher, then
   ``camera.observation`` (decimation 2), as ``FetchRobot._snapshot`` does (without tf):

   - *wait for a frame*: the subscribe call → the stamp of the frame delivered (the peer's
     clock mapped onto this one through the stamps of /joint_states, 100 Hz, as they arrive;
     good to about a millisecond). The peer's camera renders on demand, at most at 15 Hz, from
     its first physics tick after someone subscribes, so this is the subscription's latency
     plus up to one tick, not a 15 Hz phase (a camera that streams anyway adds 0-67 ms); a set
     matched on a later frame than the first (a topic subscribed too late for the first
     frame) waits a 15 Hz period more, and is counted below the table;
   - *peer render + send*: that stamp → the first byte here of the set's first message: the
     peer's ray caster and carmine sensor model at 640x480, base64 + JSON, its websocket send;
   - *transfer + parse*: that first byte → the last message of the set parsed by roslibpy and
     matched by ``snapshot()`` (websocket frames, JSON parsing, the matcher);
   - *decode*: ``camera.observation()`` (base64 → arrays, decimated to 320x240);
   - the *payload* is the three websocket messages as sent (JSON text). For scale, the peer's
     two costs measured in this process, on the same shelf from the same camera model: the
     render (``observe_state`` + ``Sensor.apply``) and the encoding (base64 + JSON).
2. **Arm goal** (same peer): a FollowJointTrajectory goal for arm_with_torso_controller that
   holds the joints (read by name from /joint_states), one point at time_from_start 0.02 s;
   send → result received by ``Goal.wait``, minus the goal's own duration 0.02 s / rate (what
   is left includes the peer's 240 Hz physics steps: a goal starts on the next one and ends
   on one, up to 2 x 4.2 ms of simulated time, / rate).
3. **A whole step** (a peer at ``--rate``, default 10: at 20 a drive of the base now and then
   stops a centimetre past its 5 mm tolerance, /odom coming at 50 Hz of wall time, 0.4
   simulated s apart, and a grasp can miss): ``--steps`` steps of ``FetchRobot``
   against the peer, and of ``SimRobot`` on the same shelf (the generated ``--objects`` shelf of
   ``--seed``) with the same configuration (the Fetch's: RGB-D segmentation, carmine sensor),
   each choosing its own actions from its own frames: perceive, ``--policy`` ranks, the first
   action that plans is executed (``start`` + ``step`` to the outcome). Per phase, the mean
   over the steps:

   - *observe*: ``observe()``; on the Fetch the torso down, the drive to the observation pose,
     the head, the snapshot (the camera's pose from tf);
   - *perceive*, *rank*: ``perceive()`` and ``policy.rank()``, the same code on both;
   - *plan*: the ``plan()`` call of the executed action (refused plans before it are in
     *step*, not here);
   - *execute*: ``start()`` and ``step()`` until the outcome; on the Fetch the drive to the
     station, the torso, one goal per piece, the valve (in wall time: the valve is hardware,
     not simulated time); on ``sim`` the physics of the motion and 0.5 s of settling;
   - *step*: all of it, refused plans included.

   Columns: the Fetch's wall time; its *motion / rate*: the executed plan's ``Motion.duration``
   (the arm's planned motion, vacuum dwells included, simulated s) / ``--rate``, 0 where no
   motion is planned; *overhead* = wall − motion / rate; *peer moving*: the wall time in which
   the peer's /joint_states or /odom showed a joint, the head or the base moving (measured, so
   also the drives, the torso and the head, which no plan's duration holds); *nothing
   moving* = wall − peer moving (the wire, the valve, this process's work); then ``sim``'s
   wall time and its planned motion (simulated s, the drive between stations included). Below
   the table, the rate the peer's clock achieved over the steps, and each step's action. The
   Fetch's actions can differ from run to run: where its drives end depends on timing, and
   with it the frames.
"""

from __future__ import annotations

import argparse
import base64
import itertools
import math
import os
import queue
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from _common import single_threaded

single_threaded()  # before numpy loads; the peer's subprocess inherits it

import numpy as np  # noqa: E402

from staxbt.config import DEFAULT, Config  # noqa: E402
from staxbt.perception.belief import Belief, perceive  # noqa: E402
from staxbt.policies.base import PolicyBase, make_policy  # noqa: E402
from staxbt.render.camera import Camera  # noqa: E402
from staxbt.render.observation import observe_state  # noqa: E402
from staxbt.render.renderer import visibility_for  # noqa: E402
from staxbt.render.sensor import Sensor  # noqa: E402
from staxbt.robots.base import Motion, Outcome  # noqa: E402
from staxbt.robots.fetch.actionlib import ActionClient  # noqa: E402
from staxbt.robots.fetch.arm import CONTROLLER_JOINTS, Piece, goal_message  # noqa: E402
from staxbt.robots.fetch.bridge import Bridge, same_stamp  # noqa: E402
from staxbt.robots.fetch.camera import observation  # noqa: E402
from staxbt.robots.fetch.peer.fetch_sim import PERIODS, CameraModel, camera_info  # noqa: E402
from staxbt.robots.fetch.peer.rosbridge import dumps, encode_uint8, to_seconds  # noqa: E402
from staxbt.robots.fetch.robot import FetchRobot  # noqa: E402
from staxbt.robots.sim import SimRobot  # noqa: E402
from staxbt.run import _fetch_config  # noqa: E402
from staxbt.world.generate import generate_scene, scene_seed  # noqa: E402
from staxbt.world.scene import Scene  # noqa: E402

RGB, DEPTH, INFO = ("/head_camera/rgb/image_raw", "/head_camera/depth_registered/image_raw",
                    "/head_camera/rgb/camera_info")
CAMERA_TOPICS = {RGB: "sensor_msgs/Image", DEPTH: "sensor_msgs/Image",
                 INFO: "sensor_msgs/CameraInfo"}
ARM = "arm_with_torso_controller/follow_joint_trajectory"
HOLD_S = 0.02  # s: the held goal's one point
GAP_S = 0.1  # s between two frames or two goals
PEER_START_S = 120.0  # s the peer may take to print its command
PHASES = ("observe", "perceive", "rank", "plan", "execute", "step")


# --- the peer in its own process ---------------------------------------------------------

_CORES = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
# With two cores or more, the peer (the robot's computer) gets one and this process (the
# robot's client) another, as if they were two machines.
PEER_CORE, CLIENT_CORE = (_CORES[-1], _CORES[0]) if len(_CORES) >= 2 else (None, None)


def _pin(core: int | None) -> Callable[[], None] | None:
    """A function that pins the calling process to ``core`` (None: no pinning)."""
    if core is None:
        return None
    return lambda: os.sched_setaffinity(0, {core})


@dataclass
class PeerProcess:
    """A running ``python -m staxbt.fetch peer`` and where it listens."""

    bridge: str
    can: str
    calibration: Path
    log: list[str]


@contextmanager
def peer_process(rate: float, objects: int, seed: int) -> Iterator[PeerProcess]:
    """Start the peer in a subprocess (its own working directory), stop it with SIGINT."""
    with tempfile.TemporaryDirectory(prefix="bench_fetch_wire_") as tmp:
        calibration = Path(tmp) / "peer_calibration.toml"
        cmd = [sys.executable, "-m", "staxbt.fetch", "peer", "--port", "0", "--rate", f"{rate:g}",
               "--objects", str(objects), "--seed", str(seed), "--calibration-out",
               str(calibration)]
        proc = subprocess.Popen(cmd, cwd=tmp, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, preexec_fn=_pin(PEER_CORE))
        lines: queue.Queue[str | None] = queue.Queue()
        log: list[str] = []

        def read() -> None:
            assert proc.stdout is not None
            for line in proc.stdout:
                log.append(line.rstrip())
                lines.put(line)
            lines.put(None)

        reader = threading.Thread(target=read, name="peer-log", daemon=True)
        reader.start()
        try:
            deadline = time.monotonic() + PEER_START_S
            while True:
                try:
                    line = lines.get(timeout=max(0.1, deadline - time.monotonic()))
                except queue.Empty:
                    raise RuntimeError(f"the peer printed no command in {PEER_START_S:g} s"
                                       ) from None
                if line is None:
                    raise RuntimeError("the peer ended before it listened:\n" + "\n".join(log))
                found = re.search(r"--bridge (\S+) --can (\S+)", line)
                if found:
                    break
            try:
                yield PeerProcess(found.group(1), found.group(2), calibration, log)
            except BaseException:
                print("the peer's output:\n  " + "\n  ".join(log[-20:]), file=sys.stderr)
                raise
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            reader.join(timeout=5)


# --- statistics ----------------------------------------------------------------------------


def _p(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else math.nan


def _ms(values: list[float]) -> str:
    """`median | p90` in milliseconds."""
    return f"{1000 * _p(values, 50):.1f} | {1000 * _p(values, 90):.1f}"


# --- 1. one RGB-D snapshot ---------------------------------------------------------------


@dataclass(frozen=True)
class Arrival:
    """One message of a watched topic as it came: its stamp (the peer's clock, s), the first
    byte of its websocket message, when roslibpy had parsed it, the message's size (bytes)."""

    topic: str
    stamp: float
    first_byte: float
    parsed: float
    size: int


class TimedBridge(Bridge):
    """A :class:`Bridge` that timestamps the websocket messages of ``watched`` topics.

    It wraps the connection's autobahn callbacks (``onMessageBegin``: the first frame of a
    message; ``onMessage``: the whole message, before roslibpy parses it) after ``connect``;
    callbacks of one connection run in order on roslibpy's loop thread.
    """

    def __init__(self, url: str, watched: set[str]) -> None:
        super().__init__(url)
        self.watched = watched
        self.arrivals: list[Arrival] = []
        self.clock: list[tuple[float, float]] = []  # (arrival, stamp) of /joint_states
        self._begin = 0.0
        self._size = 0

    def connect(self) -> None:
        super().connect()
        proto = self._proto  # the autobahn protocol of this connection
        begin, message = proto.onMessageBegin, proto.onMessage

        def on_begin(is_binary: bool) -> None:
            self._begin = time.perf_counter()
            begin(is_binary)

        def on_message(payload: bytes, is_binary: bool) -> None:
            self._size = len(payload)
            message(payload, is_binary)

        proto.onMessageBegin, proto.onMessage = on_begin, on_message
        super().subscribe("/joint_states", "sensor_msgs/JointState", self._on_joints)

    def _on_joints(self, msg: dict) -> None:
        self.clock.append((time.perf_counter(), to_seconds(msg["header"]["stamp"])))

    def subscribe(self, topic: str, msg_type: str, callback: Callable[[dict], None],
                  **options: Any) -> Any:
        if topic not in self.watched:
            return super().subscribe(topic, msg_type, callback, **options)

        def timed(msg: dict) -> None:
            self.arrivals.append(Arrival(topic, to_seconds(msg["header"]["stamp"]),
                                         self._begin, time.perf_counter(), self._size))
            callback(msg)

        return super().subscribe(topic, msg_type, timed, **options)

    def wall_of(self, stamp: float, rate: float) -> float:
        """This process's clock when the peer's clock read ``stamp``: from the last
        /joint_states stamped at or before it (its arrival, plus the rest at ``rate``)."""
        before = [(a, s) for a, s in self.clock if s <= stamp]
        if not before:
            return math.nan
        arrival, s = before[-1]
        return arrival + (stamp - s) / rate


@dataclass
class SnapshotTimes:
    """The figures of the snapshots (s, bytes)."""

    wait: list[float] = field(default_factory=list)
    render_send: list[float] = field(default_factory=list)
    transfer: list[float] = field(default_factory=list)
    decode: list[float] = field(default_factory=list)
    total: list[float] = field(default_factory=list)
    later_frame: int = 0  # sets matched on a frame after the first delivered
    payload: int = 0
    raw: int = 0


def bench_snapshots(bridge: TimedBridge, rate: float, count: int) -> SnapshotTimes:
    """``count`` snapshots as the robot takes them, timed."""
    out = SnapshotTimes()
    shelf_camera = np.eye(4)  # tf is not what is measured here
    for _ in range(count):
        time.sleep(GAP_S)
        first = len(bridge.arrivals)
        start = time.perf_counter()
        msgs = bridge.snapshot(CAMERA_TOPICS, timeout=5.0, match=same_stamp)
        matched = time.perf_counter()
        observation(msgs[RGB], msgs[DEPTH], msgs[INFO], shelf_camera, 2)
        decoded = time.perf_counter()
        stamp = to_seconds(msgs[DEPTH]["header"]["stamp"])
        got = [a for a in bridge.arrivals[first:] if start <= a.first_byte and a.parsed <= matched]
        in_set = [a for a in got if a.stamp == stamp]
        captured = bridge.wall_of(stamp, rate)
        out.wait.append(captured - start)
        out.render_send.append(min(a.first_byte for a in in_set) - captured)
        out.transfer.append(max(a.parsed for a in in_set) - min(a.first_byte for a in in_set))
        out.decode.append(decoded - matched)
        out.total.append(decoded - start)
        out.later_frame += min(a.stamp for a in got) < stamp
        out.payload = sum(a.size for a in in_set)
        out.raw = sum(len(base64.b64decode(msgs[t]["data"])) for t in (RGB, DEPTH))
    return out


def peer_side_costs(scene: Scene, config: Config, repeat: int = 5) -> tuple[list[float],
                                                                             list[float]]:
    """The peer's two costs per frame, measured here: the 640x480 render with the carmine
    model (from the configured camera pose) and base64 + JSON of the three messages."""
    m = CameraModel()
    design = Camera.from_config(config.camera)
    camera = Camera(m.width, m.height, m.fx, m.fy, m.cx, m.cy, design.position, design.rotation)
    sensor = Sensor(replace(config.sensor, model="carmine"), scene.seed or 0)
    render, encode = [], []
    for _ in range(repeat):
        start = time.perf_counter()
        frame = sensor.apply(observe_state(scene.state, camera))
        render.append(time.perf_counter() - start)
        start = time.perf_counter()
        header = {"seq": 0, "stamp": {"secs": 0, "nsecs": 0}, "frame_id": "head_camera"}
        for msg in (
                {"header": header, "height": m.height, "width": m.width, "encoding": "rgb8",
                 "is_bigendian": 0, "step": 3 * m.width, "data": encode_uint8(
                     np.ascontiguousarray(frame.rgb, dtype=np.uint8).tobytes())},
                {"header": header, "height": m.height, "width": m.width, "encoding": "16UC1",
                 "is_bigendian": 0, "step": 2 * m.width, "data": encode_uint8(
                     np.asarray(frame.depth, dtype="<u2").tobytes())},
                camera_info(m, header)):
            dumps(msg).encode()
        encode.append(time.perf_counter() - start)
    return render, encode


# --- 2. a trajectory goal's round trip ---------------------------------------------------


def bench_goals(bridge: Bridge, rate: float, count: int) -> tuple[list[float], int]:
    """Round trips of goals that hold the joints; the times and how many did not succeed."""
    client = ActionClient(bridge, ARM, "control_msgs/FollowJointTrajectory")
    if not client.wait_for_server(5.0):
        raise RuntimeError(f"no action server {ARM}")
    joints = bridge.latest("/joint_states", "sensor_msgs/JointState")
    times, failed = [], 0
    try:
        for _ in range(count):
            time.sleep(GAP_S)
            msg = joints.get(timeout=5.0)
            if msg is None:
                raise RuntimeError("no /joint_states")
            by_name = dict(zip(msg["name"], msg["position"], strict=True))
            q = np.array([float(by_name[j]) for j in CONTROLLER_JOINTS])
            goal = goal_message(Piece("hold", np.array([0.0, HOLD_S]), np.vstack((q, q))))
            start = time.perf_counter()
            result = client.send(goal).wait(10.0)
            times.append(time.perf_counter() - start - HOLD_S / rate)
            failed += not result.succeeded
    finally:
        joints.close()
        client.close()
    return times, failed


# --- 3. whole steps ------------------------------------------------------------------------


@dataclass
class Step:
    """One step's phases: wall windows (start, end) on this clock, and what happened."""

    windows: dict[str, tuple[float, float]] = field(default_factory=dict)
    action: str = ""
    outcome: str = ""
    motion: float = 0.0  # s of simulated motion the executed plan holds
    refused: int = 0  # plans refused before the executed one

    def wall(self, phase: str) -> float:
        start, end = self.windows[phase]
        return end - start


class PeerWatch:
    """The peer's clock and motion, from /joint_states and /odom as they arrive."""

    def __init__(self, bridge: Bridge) -> None:
        self.clock: list[tuple[float, float]] = []  # (arrival, stamp)
        self.moving: list[tuple[float, bool]] = []  # joints or head moving, per arrival
        self.base: list[tuple[float, bool]] = []
        self._head: list[float] | None = None
        self._subs = [bridge.subscribe("/joint_states", "sensor_msgs/JointState", self._joints),
                      bridge.subscribe("/odom", "nav_msgs/Odometry", self._odom)]
        deadline = time.monotonic() + 5.0
        while not (self.clock and self.base):
            if time.monotonic() > deadline:
                raise RuntimeError("no /joint_states or /odom from the peer")
            time.sleep(0.01)

    def _joints(self, msg: dict) -> None:
        now = time.perf_counter()
        names = list(msg["name"])
        velocity = dict(zip(names, msg.get("velocity") or [0.0] * len(names), strict=True))
        position = dict(zip(names, msg["position"], strict=True))
        head = [float(position.get(j, 0.0)) for j in ("head_pan_joint", "head_tilt_joint")]
        moving = any(abs(float(velocity.get(j) or 0.0)) > 1e-6 for j in CONTROLLER_JOINTS)
        moving |= self._head is not None and max(abs(a - b) for a, b in
                                                 zip(head, self._head, strict=True)) > 1e-6
        self._head = head
        self.clock.append((now, to_seconds(msg["header"]["stamp"])))
        self.moving.append((now, moving))

    def _odom(self, msg: dict) -> None:
        twist = msg["twist"]["twist"]
        moving = abs(float(twist["linear"]["x"])) > 1e-9 or abs(float(twist["angular"]["z"])) > 1e-9
        self.base.append((time.perf_counter(), moving))

    def stamp_at(self, wall: float) -> float:
        """The peer's clock at ``wall`` (the last /joint_states stamp that had arrived)."""
        before = [s for a, s in self.clock if a <= wall]
        return before[-1] if before else math.nan

    def moving_s(self, start: float, end: float) -> float:
        """Wall seconds within [start, end] in which a joint, the head or the base moved: from
        each message that shows motion, until the next one but at most one period later."""
        spans = []
        for series, period in ((self.moving, PERIODS["joint_states"]),
                               (self.base, PERIODS["odom"])):
            for (a, moving), (b, _) in itertools.pairwise(series):
                b = min(b, a + period)
                if moving and b > start and a < end:
                    spans.append((max(a, start), min(b, end)))
        total, reach = 0.0, -math.inf
        for a, b in sorted(spans):
            if b > reach:
                total += b - max(a, reach)
                reach = b
        return total

    def close(self) -> None:
        for sub in self._subs:
            sub.close()


def run_steps(robot: Any, config: Config, policy: PolicyBase, count: int,
              seed: int) -> list[Step]:
    """``count`` steps: observe, perceive, rank, plan the first action that plans, execute."""
    policy.reset(seed=seed)
    on_event = getattr(robot, "on_event", None)
    belief: Belief | None = None
    steps = []

    def timed(step: Step, phase: str, fn: Callable[[], Any]) -> Any:
        start = time.perf_counter()
        value = fn()
        step.windows[phase] = (start, time.perf_counter())
        return value

    for _ in range(count):
        step = Step()
        begin = time.perf_counter()
        frame = timed(step, "observe", robot.observe)
        belief = timed(step, "perceive", lambda f=frame, b=belief: perceive(f, config, b))
        if on_event is not None:
            on_event("belief", belief)
        ranked = timed(step, "rank", lambda b=belief: policy.rank(b))
        motion: Motion | None = None
        for action in ranked:
            planned = timed(step, "plan", lambda a=action: robot.plan(a))
            if isinstance(planned, Motion):
                motion = planned
                break
            step.refused += 1
        steps.append(step)
        if motion is None:
            step.outcome = f"no action of {len(ranked)} planned"
            step.windows.pop("plan", None)
            step.windows["step"] = (begin, time.perf_counter())
            break
        step.action, step.motion = motion.action.describe(), motion.duration

        def execute(m: Motion = motion) -> Outcome:
            robot.start(m)
            while (outcome := robot.step()) is None:
                pass
            return outcome

        outcome: Outcome = timed(step, "execute", execute)
        step.outcome = outcome.status
        step.windows["step"] = (begin, time.perf_counter())
        if outcome.kinematic:
            robot.reset_arm()  # as the episode's recovery does; not counted in any phase
    return steps


def _mean(steps: list[Step], phase: str, fn: Callable[[Step], float]) -> float:
    """The mean of ``fn`` over the steps that had ``phase``."""
    values = [fn(s) for s in steps if phase in s.windows]
    return statistics.fmean(values) if values else math.nan


# --- output --------------------------------------------------------------------------------


def print_wire(snap: SnapshotTimes, render: list[float], encode: list[float],
               goals: list[float], failed: int, rate: float) -> None:
    n = len(snap.total)
    print(f"Fetch over the wire (peer in a subprocess on loopback, --rate {rate:g}), "
          "median | p90 in ms\n")
    print("| | median (ms) | p90 (ms) |")
    print("|---|---|---|")
    rows = [
        (f"640x480 RGB-D snapshot → Observation, total ({n} frames)", snap.total),
        ("  wait for a frame (subscribe → frame stamp)", snap.wait),
        ("  peer render + send (stamp → first byte here)", snap.render_send),
        ("  transfer + parse (first byte → set parsed and matched)", snap.transfer),
        ("  decode (camera.observation, to 320x240)", snap.decode),
        ("  (the peer's render at 640x480 with the carmine model, measured here)", render),
        ("  (the peer's base64 + JSON of the three messages, measured here)", encode),
        (f"trajectory goal round trip − 0.02 s / rate ({len(goals)} goals)", goals),
    ]
    for label, values in rows:
        print(f"| {label} | {_ms(values)} |")
    print(f"\npayload per snapshot: {snap.payload / 1e3:.0f} kB of JSON over the websocket "
          f"({snap.raw / 1e3:.0f} kB of image bytes, base64); {snap.later_frame} of {n} sets "
          f"matched on a later frame than the first delivered; {failed} goal(s) did not succeed")


def print_steps(fetch: list[Step], sim: list[Step], watch: PeerWatch, rate: float,
                objects: int, seed: int, policy: str) -> None:
    print(f"\nA whole step, Fetch (peer --rate {rate:g}) beside sim: {objects}-object shelf, "
          f"seed {seed}, {policy}; mean per step over {len(fetch)} / {len(sim)} step(s), s\n")
    print("| phase | fetch wall | fetch motion / rate | fetch overhead | fetch peer moving | "
          "fetch nothing moving | sim wall | sim motion (simulated s) |")
    print("|---|---|---|---|---|---|---|---|")
    for phase in PHASES:
        has_motion = phase in ("execute", "step")
        wall = _mean(fetch, phase, lambda s, p=phase: s.wall(p))
        motion = _mean(fetch, phase, lambda s: s.motion / rate) if has_motion else 0.0
        moving = _mean(fetch, phase, lambda s, p=phase: watch.moving_s(*s.windows[p]))
        sim_wall = _mean(sim, phase, lambda s, p=phase: s.wall(p))
        sim_motion = _mean(sim, phase, lambda s: s.motion) if has_motion else 0.0
        print(f"| {phase} | {wall:.3f} | {motion:.3f} | {wall - motion:.3f} | {moving:.3f} | "
              f"{wall - moving:.3f} | {sim_wall:.3f} | {sim_motion:.2f} |")
    spans = [s.windows["step"] for s in fetch if "step" in s.windows]
    if spans:
        start, end = spans[0][0], spans[-1][1]
        achieved = (watch.stamp_at(end) - watch.stamp_at(start)) / (end - start)
        print(f"\nthe peer's clock ran {achieved:.1f} simulated s per wall s over the Fetch's "
              f"steps (asked: {rate:g})")
    for name, steps in (("fetch", fetch), ("sim", sim)):
        for k, s in enumerate(steps, 1):
            print(f"{name} step {k}: {s.action or '-'} -> {s.outcome} (motion {s.motion:.1f} s, "
                  f"{s.refused} plan(s) refused first)")


# --- main ----------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--snapshots", type=int, default=20, help="camera frames")
    parser.add_argument("--goals", type=int, default=20, help="trajectory goals")
    parser.add_argument("--steps", type=int, default=3, help="whole steps on each robot")
    parser.add_argument("--rate", type=float, default=10.0,
                        help="the peer's simulated s per wall s for the steps")
    parser.add_argument("--wire-rate", type=float, default=1.0,
                        help="the peer's rate for the frames and goals (1: real time)")
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--policy", default="darss")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    pin = _pin(CLIENT_CORE)
    if pin is not None:
        pin()
    # The shelf the peer generates (python -m staxbt.fetch peer --objects N --seed S).
    scene = generate_scene(args.objects, scene_seed(args.objects, args.seed, 0), DEFAULT,
                           visibility_for(DEFAULT))

    with peer_process(args.wire_rate, args.objects, args.seed) as peer:
        bridge = TimedBridge(peer.bridge, set(CAMERA_TOPICS))
        bridge.connect()
        try:
            snap = bench_snapshots(bridge, args.wire_rate, args.snapshots)
            goals, failed = bench_goals(bridge, args.wire_rate, args.goals)
        finally:
            bridge.close()
    render, encode = peer_side_costs(scene, _fetch_config(DEFAULT))
    print_wire(snap, render, encode, goals, failed, args.wire_rate)

    with peer_process(args.rate, args.objects, args.seed) as peer:
        config = _fetch_config(DEFAULT.with_overrides(fetch={
            "bridge": peer.bridge, "can": peer.can, "calibration": str(peer.calibration)}))
        camera = Camera.from_config(config.camera)
        robot_log: list[str] = []
        robot = FetchRobot(config, log=robot_log.append)
        try:
            watch = PeerWatch(robot.bridge)
            fetch = run_steps(robot, config, make_policy(args.policy, config, camera),
                              args.steps, scene.seed or 0)
            watch.close()
        finally:
            robot.close()
        peer_log = [line for line in peer.log if line.startswith("peer:")]
    sim = run_steps(SimRobot(config, scene), config, make_policy(args.policy, config, camera),
                    args.steps, scene.seed or 0)
    print_steps(fetch, sim, watch, args.rate, args.objects, args.seed, args.policy)
    if robot_log or peer_log:
        print("\nwhat the Fetch and the peer said during the steps:")
    for line in robot_log + peer_log:
        print(f"  {line}")
    print(f"\n({time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    main()
