"""The rosbridge v2 wire: the peer's server against roslibpy (through Bridge) and a raw client.

Everything here goes over a real loopback websocket: RosbridgeServer(port=0) on one side,
roslibpy 2.1's asyncio transport or a plain ``websockets`` client on the other.
"""

from __future__ import annotations

import itertools
import json
import math
import socket
import sys
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
import roslibpy
from websockets.sync.client import ClientConnection, connect

from staxbt.robots.fetch.actionlib import (
    ACTIVE,
    PREEMPTED,
    RECALLED,
    REJECTED,
    SUCCEEDED,
    ActionClient,
    ActionSilentError,
)
from staxbt.robots.fetch.bridge import (
    Bridge,
    BridgeError,
    BridgeTimeoutError,
    ServiceCallError,
    parse_bridge_url,
    same_stamp,
)
from staxbt.robots.fetch.peer.actionlib_server import ActionServer, GoalHandle
from staxbt.robots.fetch.peer.rosbridge import (
    RosbridgeServer,
    decode_uint8,
    dumps,
    encode_uint8,
    ros_time,
    to_seconds,
)

FJT = "control_msgs/FollowJointTrajectory"
ARM = "arm_controller/follow_joint_trajectory"


@pytest.fixture
def server() -> Iterator[RosbridgeServer]:
    s = RosbridgeServer(port=0)
    s.start()
    yield s
    s.stop()


@pytest.fixture
def bridge(server: RosbridgeServer) -> Iterator[Bridge]:
    b = Bridge(server.url, connect_timeout=3.0)
    b.connect()
    yield b
    b.close()


@pytest.fixture
def raw(server: RosbridgeServer) -> Iterator[ClientConnection]:
    with connect(server.url, open_timeout=3.0) as ws:
        yield ws


def send(ws: ClientConnection, **msg: object) -> None:
    ws.send(json.dumps(msg))


def recv_op(ws: ClientConnection, op: str, timeout: float = 2.0) -> dict:
    """The next message with ``op`` (others are skipped)."""
    deadline = time.monotonic() + timeout
    while True:
        msg = json.loads(ws.recv(timeout=max(0.01, deadline - time.monotonic())))
        if msg["op"] == op:
            return msg


def wait_until(cond, timeout: float = 2.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.002)


def strict_json(text: str) -> object:
    """JSON as other languages read it: NaN/Infinity tokens are an error."""
    def refuse(token: str) -> None:
        raise ValueError(f"non-standard JSON token {token}")
    return json.loads(text, parse_constant=refuse)


# --- encoding -------------------------------------------------------------------------------


def test_encoding_follows_rosbridge_message_conversion() -> None:
    assert ros_time(1.5) == {"secs": 1, "nsecs": 500_000_000}
    assert ros_time(0.0) == {"secs": 0, "nsecs": 0}
    assert ros_time(2.9999999999) == {"secs": 3, "nsecs": 0}  # rounds up into the next second
    epoch = ros_time(1_700_000_000.123456789)
    assert epoch["secs"] == 1_700_000_000 and abs(epoch["nsecs"] - 123_456_789) < 1000
    assert to_seconds({"secs": 3, "nsecs": 250_000_000}) == 3.25
    assert to_seconds({"sec": 3, "nanosec": 500_000_000}) == 3.5
    with pytest.raises(ValueError, match="not a ROS time"):
        to_seconds({"seconds": 1})
    assert encode_uint8(b"\x00\x01\xff") == "AAH/"
    assert encode_uint8(bytes(4)) == "AAAAAA=="
    assert decode_uint8("AAH/") == b"\x00\x01\xff" and decode_uint8([0, 1, 255]) == b"\x00\x01\xff"
    assert dumps({"a": [1.0, math.nan, math.inf, -math.inf]}) == '{"a":[1.0,null,null,null]}'
    assert json.dumps(math.nan) == "NaN"  # what plain json would have written
    assert dumps({"p": np.array([1.5, np.nan], dtype=np.float32), "n": np.int64(7),
                  "d": np.array([0, 1, 255], dtype=np.uint8), "t": (1, 2)}) == (
        '{"p":[1.5,null],"n":7,"d":"AAH/","t":[1,2]}')


def test_parse_bridge_url() -> None:
    assert parse_bridge_url("ws://10.42.0.1:9090") == ("10.42.0.1", 9090)
    assert parse_bridge_url("ws://fetch1") == ("fetch1", 9090)
    assert parse_bridge_url("ws://[::1]:9191/") == ("::1", 9191)
    for bad in ("http://fetch1:9090", "fetch1:9090", "ws://:9090", "ws://fetch1:99999",
                "ws://fetch1:9090/ros"):
        with pytest.raises(ValueError, match="bad rosbridge URL"):
            parse_bridge_url(bad)


# --- the protocol, seen by a raw client -----------------------------------------------------


def test_publish_writes_nan_as_null_and_uint8_as_base64(server, raw) -> None:
    server.advertise("/head_camera/rgb/image_raw", "sensor_msgs/Image")
    send(raw, op="subscribe", id="s1", topic="/head_camera/rgb/image_raw",
         type="sensor_msgs/Image")
    wait_until(lambda: server.subscribers("/head_camera/rgb/image_raw") == 1)
    server.publish("/head_camera/rgb/image_raw", {
        "header": {"seq": 1, "stamp": ros_time(12.25), "frame_id": "cam"},
        "height": 1, "width": 3, "encoding": "mono8", "step": 3,
        "data": b"\x00\x7f\xff", "k": [1.0, math.nan, math.inf],
    })
    text = raw.recv(timeout=2.0)
    msg = strict_json(text)
    assert msg["op"] == "publish" and msg["topic"] == "/head_camera/rgb/image_raw"
    assert "id" not in msg  # rosbridge's publish to a subscriber carries no id
    assert msg["msg"]["data"] == "AH//" and decode_uint8(msg["msg"]["data"]) == b"\x00\x7f\xff"
    assert msg["msg"]["k"] == [1.0, None, None]
    assert msg["msg"]["header"]["stamp"] == {"secs": 12, "nsecs": 250_000_000}


def test_bad_messages_get_status_errors_and_the_connection_survives(server, raw) -> None:
    send(raw, op="frobnicate", id="x1")
    status = recv_op(raw, "status")
    assert status["level"] == "error" and status["id"] == "x1"
    assert "Unknown operation: frobnicate" in status["msg"]
    raw.send("{not json")
    assert "not JSON" in recv_op(raw, "status")["msg"]
    send(raw, topic="/x")
    assert "without an op" in recv_op(raw, "status")["msg"]
    server.advertise("/joint_states", "sensor_msgs/JointState")
    for extra, word in (({"compression": "png"}, "compression"),
                        ({"compression": "cbor"}, "compression"),
                        ({"fragment_size": 1000}, "fragment_size")):
        send(raw, op="subscribe", id="s2", topic="/joint_states", **extra)
        status = recv_op(raw, "status")
        assert status["level"] == "error" and status["id"] == "s2" and word in status["msg"]
    assert server.subscribers("/joint_states") == 0
    send(raw, op="subscribe", id="s3", topic="/joint_states", type="std_msgs/String")
    assert "type sensor_msgs/JointState" in recv_op(raw, "status")["msg"]
    send(raw, op="subscribe", id="s4", topic="/never_advertised")
    assert "Cannot infer topic type" in recv_op(raw, "status")["msg"]
    send(raw, op="call_service", id="c1", service="/rosapi/get_time")
    response = recv_op(raw, "service_response")
    assert response["id"] == "c1" and response["result"] is True
    assert abs(to_seconds(response["values"]["time"]) - time.time()) < 5.0


def test_throttle_rate_drops_messages_inside_the_window(server) -> None:
    server.advertise("/joint_states", "sensor_msgs/JointState")
    with connect(server.url) as slow, connect(server.url) as fast:
        send(slow, op="subscribe", id="slow", topic="/joint_states", throttle_rate=100)
        send(fast, op="subscribe", id="fast", topic="/joint_states")
        wait_until(lambda: server.subscribers("/joint_states") == 2)
        start = time.monotonic()
        for seq in range(100):  # 200 Hz for 0.5 s
            server.publish("/joint_states", {"header": {"seq": seq}})
            time.sleep(max(0.0, start + (seq + 1) * 0.005 - time.monotonic()))
        got_fast = [recv_op(fast, "publish")["msg"]["header"]["seq"] for _ in range(100)]
        got_slow, times = [], []
        try:
            while True:
                got_slow.append(recv_op(slow, "publish", 0.3)["msg"]["header"]["seq"])
                times.append(time.monotonic())
        except TimeoutError:
            pass
    assert got_fast == list(range(100))  # the other client's subscription is not throttled
    assert 4 <= len(got_slow) <= 7, got_slow  # one per 100 ms over 0.5 s
    assert got_slow[0] == 0 and got_slow == sorted(got_slow)
    assert all(b - a >= 18 for a, b in itertools.pairwise(got_slow))  # ≥ 90 ms


def test_queue_length_keeps_the_newest_and_ids_merge(server, raw) -> None:
    server.advertise("/odom", "nav_msgs/Odometry")
    send(raw, op="subscribe", id="q", topic="/odom", throttle_rate=200, queue_length=2)
    wait_until(lambda: server.subscribers("/odom") == 1)
    for seq in range(10):  # a burst: only the newest two may survive the queue
        server.publish("/odom", {"seq": seq})
    got = []
    try:
        while True:
            got.append(recv_op(raw, "publish", 0.5)["msg"]["seq"])
    except TimeoutError:
        pass
    assert got[-2:] == [8, 9] and len(got) <= 3, got
    # A second id on the same topic: one subscription, and unsubscribing one id keeps it.
    send(raw, op="subscribe", id="q2", topic="/odom")
    send(raw, op="unsubscribe", id="q", topic="/odom")
    time.sleep(0.05)
    assert server.subscribers("/odom") == 1
    server.publish("/odom", {"seq": 10})
    assert recv_op(raw, "publish")["msg"]["seq"] == 10
    send(raw, op="unsubscribe", id="q2", topic="/odom")
    wait_until(lambda: server.subscribers("/odom") == 0)


def test_latched_topic_reaches_late_subscribers(server, raw) -> None:
    server.advertise("/tf_static", "tf2_msgs/TFMessage", latch=True)
    server.publish("/tf_static", {"transforms": [{"child_frame_id": "head_camera_link"}]})
    send(raw, op="subscribe", id="tf", topic="/tf_static")
    msg = recv_op(raw, "publish")["msg"]
    assert msg["transforms"][0]["child_frame_id"] == "head_camera_link"


# --- roslibpy through Bridge ----------------------------------------------------------------


def test_pub_sub_both_ways_with_two_clients(server, bridge, raw) -> None:
    server.advertise("/joint_states", "sensor_msgs/JointState")
    heard: list[dict] = []
    server.on_publish("/cmd_vel", "geometry_msgs/Twist", heard.append)
    joints = bridge.latest("/joint_states", "sensor_msgs/JointState")
    send(raw, op="subscribe", id="js", topic="joint_states")  # relative name, as ROS resolves
    wait_until(lambda: server.subscribers("/joint_states") == 2)
    server.publish("/joint_states", {"name": ["torso_lift_joint"], "position": [0.25]})
    assert joints.get(2.0) == {"name": ["torso_lift_joint"], "position": [0.25]}
    echoed = recv_op(raw, "publish")
    assert echoed["topic"] == "joint_states" and echoed["msg"]["position"] == [0.25]
    assert joints.count == 1 and joints.age() < 1.0
    cmd_vel = bridge.publisher("/cmd_vel", "geometry_msgs/Twist")
    cmd_vel({"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0, "y": 0, "z": 0.5}})
    # A raw client may publish without advertising: ROS accepts it, and so does the peer.
    send(raw, op="publish", topic="/cmd_vel", msg={"linear": {"x": -0.2}})
    wait_until(lambda: len(heard) == 2)
    heard.sort(key=lambda m: m["linear"]["x"])  # two connections: no order between them
    assert heard[0] == {"linear": {"x": -0.2}}
    assert heard[1]["linear"]["x"] == 0.1 and heard[1]["angular"]["z"] == 0.5
    # A client's publish reaches other clients' subscriptions too, as on a ROS graph.
    send(raw, op="subscribe", id="cv", topic="/cmd_vel")
    wait_until(lambda: server.subscribers("/cmd_vel") == 1)
    cmd_vel({"linear": {"x": 0.3}})
    assert recv_op(raw, "publish")["msg"] == {"linear": {"x": 0.3}}


def test_latest_rate_newer_and_close(server, bridge) -> None:
    server.advertise("/odom", "nav_msgs/Odometry")
    odom = bridge.latest("/odom", "nav_msgs/Odometry")
    counter = bridge.counter("/odom", "nav_msgs/Odometry")
    assert odom.get(0.05) is None and odom.age() == math.inf
    wait_until(lambda: server.subscribers("/odom") == 1)
    for k in range(21):  # 100 Hz
        server.publish("/odom", {"k": k})
        time.sleep(0.01)
    wait_until(lambda: odom.count == 21)
    assert counter.stop() == 21
    assert odom.get(0) == {"k": 20}
    assert 60 < odom.rate() < 110
    assert odom.get(0.05, newer=True) is None  # nothing new since the call
    threading.Timer(0.05, server.publish, ("/odom", {"k": 21})).start()
    assert odom.get(1.0, newer=True) == {"k": 21}
    odom.close()
    wait_until(lambda: server.subscribers("/odom") == 0)


def test_two_subscriptions_to_one_topic_close_independently(server, bridge) -> None:
    server.advertise("/robot_state", "fetch_driver_msgs/RobotState")
    a = bridge.latest("/robot_state", "fetch_driver_msgs/RobotState")
    b = bridge.latest("/robot_state", "fetch_driver_msgs/RobotState", throttle_ms=0)
    wait_until(lambda: server.subscribers("/robot_state") == 1)
    a.close()  # roslibpy's Topic.unsubscribe would also have silenced b
    time.sleep(0.05)
    server.publish("/robot_state", {"runstopped": False})
    assert b.get(2.0) == {"runstopped": False}
    assert a.count == 0


def test_service_calls(server, bridge) -> None:
    gate = threading.Event()

    def add(req: dict) -> dict:
        gate.wait(2.0)  # a slow robot handler: the websocket must not stall behind it
        return {"sum": req["a"] + req["b"]}

    def broken(req: dict) -> dict:
        raise RuntimeError("controller manager is down")

    server.advertise_service("/add_two_ints", "rospy_tutorials/AddTwoInts", add)
    server.advertise_service("/query_controller_states",
                             "robot_controllers_msgs/QueryControllerStates", broken)
    server.advertise("/joint_states", "sensor_msgs/JointState")
    joints = bridge.latest("/joint_states", "sensor_msgs/JointState")
    wait_until(lambda: server.subscribers("/joint_states") == 1)
    result: dict = {}
    caller = threading.Thread(target=lambda: result.update(
        bridge.call("/add_two_ints", "rospy_tutorials/AddTwoInts", {"a": 2, "b": 3}, 3.0)))
    caller.start()
    time.sleep(0.05)
    server.publish("/joint_states", {"position": [1.0]})
    assert joints.get(0.5) == {"position": [1.0]}  # delivered while the handler blocks
    gate.set()
    caller.join(3.0)
    assert result == {"sum": 5}
    with pytest.raises(ServiceCallError, match="controller manager is down"):
        bridge.call("/query_controller_states", "robot_controllers_msgs/QueryControllerStates",
                    {}, 2.0)
    with pytest.raises(ServiceCallError, match="/nope does not exist"):
        bridge.call("/nope", "std_srvs/Empty", {}, 2.0)


def test_service_provided_by_a_client(server, bridge, raw) -> None:
    service = roslibpy.Service(bridge.ros, "/set_mode", "std_srvs/SetBool")

    def handle(request: dict, response: dict) -> bool:
        response["success"] = bool(request["data"])
        response["message"] = "ok"
        return True

    service.advertise(handle)
    wait_until(lambda: "/set_mode" in bridge.ros.get_services())
    send(raw, op="call_service", id="m1", service="/set_mode", args={"data": True})
    response = recv_op(raw, "service_response")
    assert response == {"op": "service_response", "service": "/set_mode",
                        "values": {"success": True, "message": "ok"}, "result": True, "id": "m1"}


def test_rosapi_answers_roslibpy(server, bridge, raw) -> None:
    server.advertise("/joint_states", "sensor_msgs/JointState")
    server.on_publish("/cmd_vel", "geometry_msgs/Twist", lambda msg: None)
    server.advertise_service("/query_controller_states",
                             "robot_controllers_msgs/QueryControllerStates", lambda r: {})
    ros = bridge.ros
    topics = ros.get_topics()
    assert {"/joint_states", "/cmd_vel"} <= set(topics)
    assert ros.get_topic_type("/joint_states") == "sensor_msgs/JointState"
    assert ros.get_topic_type("/nothing") == ""
    services = ros.get_services()
    assert {"/query_controller_states", "/rosapi/topics", "/rosapi/get_time"} <= set(services)
    assert ros.get_service_type("/query_controller_states") == (
        "robot_controllers_msgs/QueryControllerStates")
    assert abs(ros.get_time().to_sec() - time.time()) < 5.0
    send(raw, op="call_service", id="t", service="/rosapi/topics")
    values = recv_op(raw, "service_response")["values"]
    pairs = dict(zip(values["topics"], values["types"], strict=True))
    assert pairs["/cmd_vel"] == "geometry_msgs/Twist"


def test_snapshot_matches_stamps_and_names_missing_topics(server, bridge) -> None:
    rgb, depth = "/head_camera/rgb/image_raw", "/head_camera/depth_registered/image_raw"
    server.advertise(rgb, "sensor_msgs/Image")
    server.advertise(depth, "sensor_msgs/Image")

    def camera() -> None:
        wait_until(lambda: server.subscribers(rgb) and server.subscribers(depth))
        for t in (1.0, 2.0, 3.0):
            server.publish(rgb, {"header": {"stamp": ros_time(t)}, "encoding": "rgb8"})
            time.sleep(0.01)
        server.publish(depth, {"header": {"stamp": ros_time(2.0)}, "encoding": "16UC1"})

    threading.Thread(target=camera, daemon=True).start()
    msgs = bridge.snapshot({rgb: "sensor_msgs/Image", depth: "sensor_msgs/Image"},
                           timeout=3.0, match=same_stamp)
    assert to_seconds(msgs[rgb]["header"]["stamp"]) == 2.0
    assert msgs[depth]["encoding"] == "16UC1"
    wait_until(lambda: server.subscribers(rgb) == 0 and server.subscribers(depth) == 0)
    with pytest.raises(BridgeError, match="no message on /head_camera/depth") as err:
        bridge.snapshot({depth: "sensor_msgs/Image"}, timeout=0.2)
    assert isinstance(err.value, BridgeTimeoutError) and server.url in str(err.value)


# --- faults and lifecycle -------------------------------------------------------------------


def test_dropped_connection_is_lost_within_1_5_s(server, bridge) -> None:
    server.advertise("/joint_states", "sensor_msgs/JointState")
    joints = bridge.latest("/joint_states", "sensor_msgs/JointState")
    publish = bridge.publisher("/cmd_vel", "geometry_msgs/Twist")
    assert bridge.lost() is None
    start = time.monotonic()
    server.drop_connections()
    wait_until(lambda: bridge.lost() is not None, timeout=1.5)
    assert time.monotonic() - start < 1.5
    reason = bridge.lost()
    assert server.url in reason and "dropped" in reason
    with pytest.raises(BridgeError, match="lost"):
        bridge.check()
    with pytest.raises(BridgeError):
        publish({"linear": {"x": 0.0}})
    with pytest.raises(BridgeError):
        joints.get(1.0)
    time.sleep(1.2)  # roslibpy would have reconnected by now (1 s backoff); Bridge does not
    assert not bridge.ros.is_connected and bridge.lost() == reason


def test_a_hung_bridge_is_lost_by_its_silence(server) -> None:
    with Bridge(server.url, lost_after=1.0) as bridge:
        start = time.monotonic()
        server.freeze_connections()  # no close, no data: only the pings notice
        wait_until(lambda: bridge.lost() is not None, timeout=1.5)
        assert time.monotonic() - start <= 1.1
        assert "no answer to websocket pings" in bridge.lost()


def test_server_stop_is_a_clean_close(server) -> None:
    bridge = Bridge(server.url)
    bridge.connect()
    server.stop()
    wait_until(lambda: bridge.lost() is not None)
    assert "closed by the bridge (code 1001" in bridge.lost()
    bridge.close()


def test_unreachable_bridge_fails_fast_and_names_the_url() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # free once closed: nothing listens there
    url = f"ws://127.0.0.1:{port}"
    bridge = Bridge(url, connect_timeout=0.3)
    start = time.monotonic()
    with pytest.raises(BridgeError, match="connection refused") as err:
        bridge.connect()
    assert time.monotonic() - start < 1.5 and url in str(err.value)
    bridge.close()


def test_cycles_leave_no_threads_behind() -> None:
    before = set(threading.enumerate())
    server = RosbridgeServer(port=0)
    server.advertise("/joint_states", "sensor_msgs/JointState")
    server.advertise_service("/ping", "std_srvs/Trigger", lambda r: {"success": True})
    for _ in range(3):
        server.start()  # the same server restarts: a new loop thread, and maybe a new port
        for _ in range(2):
            with Bridge(server.url) as bridge:
                joints = bridge.latest("/joint_states", "sensor_msgs/JointState")
                wait_until(lambda: server.subscribers("/joint_states") == 1)
                server.publish("/joint_states", {"position": [0.5]})
                assert joints.get(2.0) == {"position": [0.5]}
                assert bridge.call("/ping", "std_srvs/Trigger", {}, 2.0) == {"success": True}
        server.stop()
        server.stop()  # idempotent
    deadline = time.monotonic() + 2.0
    while set(threading.enumerate()) - before and time.monotonic() < deadline:
        time.sleep(0.01)
    assert set(threading.enumerate()) - before == set()
    # The asyncio transport: Twisted's reactor, which cannot restart, was never involved.
    assert "twisted.internet.reactor" not in sys.modules


# --- actionlib ------------------------------------------------------------------------------


@pytest.fixture
def arm(server: RosbridgeServer) -> Iterator[dict]:
    """An action server whose robot policy is decided per test through ``behaviour``."""
    state: dict = {"goals": [], "cancelled": [], "behaviour": None}

    def on_goal(handle: GoalHandle) -> None:
        state["goals"].append(handle)
        if state["behaviour"] is not None:
            state["behaviour"](handle)

    def on_cancel(handle: GoalHandle) -> None:
        state["cancelled"].append(handle)
        handle.preempt({"error_code": 0, "error_string": "cancelled"}, "cancelled")

    srv = ActionServer(server, ARM, FJT, on_goal, on_cancel, status_period=0.1,
                       keep_finished=0.3)
    srv.start()
    state["server"] = srv
    yield state
    srv.stop()


def test_goal_accept_feedback_succeed(arm, bridge) -> None:
    def behaviour(handle: GoalHandle) -> None:
        handle.accept()

        def run() -> None:
            time.sleep(0.15)
            handle.feedback({"actual": {"positions": [0.1]}})
            time.sleep(0.15)
            handle.succeed({"error_code": 0, "error_string": ""}, "reached")

        threading.Thread(target=run, daemon=True).start()

    arm["behaviour"] = behaviour
    client = ActionClient(bridge, ARM, FJT, silent_after=1.0)
    assert client.wait_for_server(2.0) and client.status_age() < 0.5
    goal = client.send({"trajectory": {"joint_names": ["shoulder_pan_joint"], "points": []}})
    seen = []
    result = goal.wait(3.0, poll=lambda: seen.append(goal.status))
    assert result.status == SUCCEEDED and result.succeeded and result.text == "reached"
    assert result.result == {"error_code": 0, "error_string": ""}
    assert ACTIVE in seen and goal.done()
    assert goal.latest_feedback() == {"actual": {"positions": [0.1]}}
    handle = arm["goals"][0]
    assert handle.id == goal.id and handle.goal["trajectory"]["joint_names"] == [
        "shoulder_pan_joint"]
    assert handle.stamp > 0  # stamp 0 from the client means "now" to the server
    # The finished goal stays in the status list for keep_finished, then goes.
    status = bridge.latest(f"/{ARM}/status", "actionlib_msgs/GoalStatusArray")
    listed = status.get(1.0, newer=True)["status_list"]
    assert [(s["goal_id"]["id"], s["status"]) for s in listed] == [(goal.id, SUCCEEDED)]
    time.sleep(0.45)
    assert status.get(1.0, newer=True)["status_list"] == []


def test_cancel_preempts_and_reject_rejects(arm, bridge) -> None:
    arm["behaviour"] = lambda h: h.accept() if h.goal.get("ok") else h.reject(
        {"error_code": -1, "error_string": "bad"}, "invalid goal")
    client = ActionClient(bridge, ARM, FJT)
    assert client.wait_for_server(2.0)
    goal = client.send({"ok": True})
    wait_until(lambda: goal.status == ACTIVE)
    goal.cancel()
    result = goal.wait(2.0)
    assert result.status == PREEMPTED and result.text == "cancelled"
    assert arm["cancelled"][0].id == goal.id
    rejected = client.send({"ok": False}).wait(2.0)
    assert rejected.status == REJECTED and rejected.result["error_code"] == -1


def test_cancel_all_and_cancel_before_the_goal(arm, bridge, raw) -> None:
    arm["behaviour"] = lambda h: h.accept()
    client = ActionClient(bridge, ARM, FJT)
    assert client.wait_for_server(2.0)
    goals = [client.send({"n": n}) for n in range(3)]
    wait_until(lambda: all(g.status == ACTIVE for g in goals))
    client.cancel_all()  # empty id, zero stamp: every goal
    assert [g.wait(2.0).status for g in goals] == [PREEMPTED] * 3
    # A cancel that overtakes its goal recalls the goal when it arrives, without on_goal.
    zero = {"secs": 0, "nsecs": 0}
    send(raw, op="subscribe", id="r", topic=f"/{ARM}/result")
    send(raw, op="publish", topic=f"/{ARM}/cancel", msg={"stamp": zero, "id": "early"})
    send(raw, op="publish", topic=f"/{ARM}/goal",
         msg={"header": {"seq": 0, "stamp": zero, "frame_id": ""},
              "goal_id": {"stamp": zero, "id": "early"}, "goal": {}})
    result = recv_op(raw, "publish")["msg"]
    assert result["status"]["goal_id"]["id"] == "early"
    assert result["status"]["status"] == RECALLED
    assert len(arm["goals"]) == 3


def test_a_new_goal_while_one_runs(arm, bridge) -> None:
    def behaviour(handle: GoalHandle) -> None:  # the robot's policy: the new goal replaces
        for old in arm["goals"][:-1]:
            if old.active:
                old.preempt({"error_code": 0, "error_string": "replaced"}, "replaced")
        handle.accept()
        if handle.goal["n"] == 2:
            threading.Timer(0.1, handle.succeed, ({"error_code": 0},)).start()

    arm["behaviour"] = behaviour
    client = ActionClient(bridge, ARM, FJT)
    assert client.wait_for_server(2.0)
    first = client.send({"n": 1})
    wait_until(lambda: first.status == ACTIVE)
    second = client.send({"n": 2})
    assert second.wait(2.0).status == SUCCEEDED
    assert first.wait(0.5).status == PREEMPTED and first.wait(0.0).text == "replaced"
    assert [h.goal["n"] for h in arm["goals"]] == [1, 2]


def test_silent_status_raises_and_poll_and_timeout(arm, bridge) -> None:
    arm["behaviour"] = lambda h: h.accept()
    client = ActionClient(bridge, ARM, FJT, silent_after=0.4)
    assert client.wait_for_server(2.0)
    goal = client.send({})
    with pytest.raises(TimeoutError, match=r"not finished within 0\.2 s"):
        goal.wait(0.2)

    class WatchdogError(Exception):
        pass

    def watchdog() -> None:
        raise WatchdogError

    with pytest.raises(WatchdogError):
        goal.wait(1.0, poll=watchdog)
    arm["server"].silent = True
    start = time.monotonic()
    with pytest.raises(ActionSilentError, match="no status for"):
        goal.wait(5.0)
    assert 0.3 < time.monotonic() - start < 0.8
    arm["goals"][0].succeed({})  # results still go out while the status is silent
    assert goal.wait(1.0).status == SUCCEEDED


def test_lost_bridge_while_waiting_for_a_goal(arm, server, bridge) -> None:
    arm["behaviour"] = lambda h: h.accept()
    client = ActionClient(bridge, ARM, FJT)
    assert client.wait_for_server(2.0)
    goal = client.send({})
    threading.Timer(0.1, server.drop_connections).start()
    with pytest.raises(BridgeError, match="lost"):
        goal.wait(3.0)
