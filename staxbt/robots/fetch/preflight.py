"""``python -m staxbt.fetch check``: is everything a trial needs there, and how fast?

One line per item: the bridge (connect latency), every topic staxbt reads (its rate, or that
it is missing), the action servers (their status rate), the tf frames the camera's pose is
chained through, the valve on CAN (heartbeat rate, command round trip) and the calibration
file. Missing items name how to fix them. The verdict is all or nothing.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from staxbt.config import Config
from staxbt.robots.fetch.bridge import Bridge, BridgeError
from staxbt.robots.fetch.calibration import Calibration, CalibrationError
from staxbt.robots.fetch.tf import TfBuffer, TfError
from staxbt.robots.fetch.valve import Valve, ValveError, open_bus, parse_can

LISTEN = 1.0  # s each rate is measured over


@dataclass(frozen=True)
class Item:
    """One line of the report."""

    ok: bool
    name: str
    detail: str

    def line(self) -> str:
        return f"{'ok     ' if self.ok else 'MISSING'} {self.name:48s} {self.detail}"


def _topics(config: Config) -> list[tuple[str, str, str]]:
    fc = config.fetch
    driver = "start the robot's drivers (fetch_bringup) or set [fetch] "
    return [(fc.joint_states_topic, "sensor_msgs/JointState", driver + "joint_states_topic"),
            (fc.odom_topic, "nav_msgs/Odometry", driver + "odom_topic"),
            (fc.robot_state_topic, "fetch_driver_msgs/RobotState",
             driver + "robot_state_topic"),
            ("/tf", "tf2_msgs/TFMessage", "start robot_state_publisher"),
            (fc.rgb_topic, "sensor_msgs/Image",
             "start the head camera (head_camera.launch) or set [fetch] rgb_topic"),
            (fc.depth_topic, "sensor_msgs/Image",
             "start the head camera with depth_registration or set [fetch] depth_topic"),
            (fc.camera_info_topic, "sensor_msgs/CameraInfo",
             "start the head camera or set [fetch] camera_info_topic")]


def check(config: Config, *, can: bool = True, listen: float = LISTEN,
          report: Callable[[Item], None] = lambda item: print(item.line(), flush=True)
          ) -> bool:
    """Check the robot, reporting each item as it is measured; True when all are there."""
    items: list[Item] = []

    def add(item: Item) -> None:
        items.append(item)
        report(item)

    fc = config.fetch
    bridge = Bridge(fc.bridge, connect_timeout=fc.connect_timeout, lost_after=fc.bridge_timeout)
    started = time.perf_counter()
    try:
        bridge.connect()
    except BridgeError as exc:
        add(Item(False, f"rosbridge {fc.bridge}", f"{exc}: on the robot run `roslaunch "
                 "rosbridge_server rosbridge_websocket.launch`"))
        _check_valve(config, add) if can else None
        _check_calibration(config, add)
        return False
    try:
        add(Item(True, f"rosbridge {fc.bridge}",
                 f"connected in {1000 * (time.perf_counter() - started):.0f} ms"))
        _check_topics(config, bridge, listen, add)
        _check_actions(config, bridge, listen, add)
        _check_tf(config, bridge, listen, add)
    finally:
        bridge.close()
    if can:
        _check_valve(config, add)
    _check_calibration(config, add)
    return all(item.ok for item in items)


def _rate(count: int, seconds: float) -> str:
    return f"{count / seconds:.1f} Hz"


def _check_topics(config: Config, bridge: Bridge, listen: float,
                  add: Callable[[Item], None]) -> None:
    try:
        listed = set(bridge.ros.get_topics(callback=None) or [])
    except Exception:
        listed = set()
    counters = {topic: bridge.counter(topic, kind) for topic, kind, _ in _topics(config)}
    time.sleep(listen)
    for topic, kind, fix in _topics(config):
        n = counters[topic].stop()
        if n > 0:
            add(Item(True, topic, f"{_rate(n, listen)} ({kind})"))
        else:
            where = "advertised but silent" if topic in listed else "not published"
            add(Item(False, topic, f"{where} within {listen:g} s: {fix}"))


def _check_actions(config: Config, bridge: Bridge, listen: float,
                   add: Callable[[Item], None]) -> None:
    fc = config.fetch
    for ns, kind in ((fc.arm_action, "actionlib_msgs/GoalStatusArray"),
                     (fc.head_action, "actionlib_msgs/GoalStatusArray")):
        counter = bridge.counter(f"/{ns.lstrip('/')}/status", kind)
        time.sleep(listen)
        n = counter.stop()
        if n > 0:
            add(Item(True, f"action {ns}", f"status {_rate(n, listen)}"))
        else:
            add(Item(False, f"action {ns}", f"no status within {listen:g} s: start the "
                     "robot's controllers (robot_controllers) or set [fetch] "
                     f"{'arm_action' if ns == fc.arm_action else 'head_action'}"))


def _check_tf(config: Config, bridge: Bridge, listen: float,
              add: Callable[[Item], None]) -> None:
    fc = config.fetch
    buffer = TfBuffer()
    bridge.subscribe("/tf", "tf2_msgs/TFMessage", buffer.on_message)
    bridge.subscribe("/tf_static", "tf2_msgs/TFMessage", buffer.on_static)
    info = bridge.latest(fc.camera_info_topic, "sensor_msgs/CameraInfo").get(timeout=listen)
    camera = ((info or {}).get("header") or {}).get("frame_id") or "head_camera_rgb_optical_frame"
    time.sleep(listen / 2)
    for frame in (fc.base_frame, camera):
        try:
            buffer.lookup(fc.odom_frame, frame)
            add(Item(True, f"tf {fc.odom_frame} -> {frame}", "chained"))
        except TfError as exc:
            add(Item(False, f"tf {fc.odom_frame} -> {frame}", f"{exc}: start "
                     "robot_state_publisher and the base driver"))


def _check_valve(config: Config, add: Callable[[Item], None]) -> None:
    fc = config.fetch
    name = f"valve on {fc.can}"
    try:
        interface, channel = parse_can(fc.can)
        bus = open_bus(interface, channel, fc.can_bitrate)
    except (ValueError, ValveError) as exc:
        add(Item(False, name, f"{exc}: bring the CAN interface up (`ip link set can0 up type "
                 "can bitrate 500000`) or pass --can INTERFACE:CHANNEL"))
        return
    valve = Valve(bus, hold_kpa=fc.hold_kpa, part_kpa=fc.part_kpa,
                  evacuation_s=fc.evacuation_s, heartbeat_timeout_s=fc.valve_timeout)
    try:
        started = time.perf_counter()
        deadline = started + max(1.0, 3 * fc.valve_timeout)
        while valve.silent() is not None and time.perf_counter() < deadline:
            time.sleep(0.01)
        silent = valve.silent()
        if silent is not None:
            add(Item(False, name, f"{silent}: power the valve node and check its wiring and "
                     "bitrate"))
            return
        add(Item(True, name, f"answering after {1000 * (time.perf_counter() - started):.0f} ms; "
                 f"vacuum {valve.pressure_kpa:.1f} kPa, "
                 f"{'holding' if valve.holding else 'nothing held'}"))
    finally:
        valve.close()


def _check_calibration(config: Config, add: Callable[[Item], None]) -> None:
    path = config.fetch.calibration
    try:
        cal = Calibration.load(path)
        add(Item(True, f"calibration {path}", f"{cal.method}, residual {cal.residual_mm:.1f} mm"))
    except CalibrationError as exc:
        add(Item(False, f"calibration {path}", str(exc)))
