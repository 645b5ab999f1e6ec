"""ROS1 actionlib servers over the rosbridge peer: what the simulated Fetch's controllers speak.

An :class:`ActionServer` listens on ``<ns>/goal`` and ``<ns>/cancel`` and publishes
``<ns>/status`` (a ``GoalStatusArray`` at least every ``status_period`` s and right after every
change), ``<ns>/feedback`` and ``<ns>/result``, with the message layouts of ``actionlib_msgs``.
Goals follow actionlib's server-side state machine (``ServerGoalHandle``):

* PENDING → ACTIVE (``accept``) or REJECTED (``reject``) or RECALLED (``preempt``);
* ACTIVE → SUCCEEDED / ABORTED / PREEMPTED (``succeed`` / ``abort`` / ``preempt``);
* a cancel request turns PENDING into RECALLING and ACTIVE into PREEMPTING and then calls
  ``on_cancel``; from there ``preempt`` ends the goal RECALLED or PREEMPTED.

A cancel with an empty id and a zero stamp cancels every goal; a non-zero stamp cancels every
goal stamped at or before it; a cancel for an id not seen yet recalls that goal when it arrives.
Finished goals stay in the status list for ``keep_finished`` s (actionlib's
``status_list_timeout``, 5 s). What to do with a new goal while another runs is the robot's
policy (``on_goal`` sees both).

Callbacks run on the rosbridge server's worker threads (goals in order, cancels in order);
the robot may finish goals from any thread.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from staxbt.robots.fetch.actionlib import (
    ABORTED,
    ACTIVE,
    PENDING,
    PREEMPTED,
    PREEMPTING,
    RECALLED,
    RECALLING,
    REJECTED,
    STATUS_NAMES,
    SUCCEEDED,
    TERMINAL,
    action_types,
)
from staxbt.robots.fetch.peer.rosbridge import RosbridgeServer, ros_time, to_seconds

LOG = logging.getLogger(__name__)

__all__ = ["ActionServer", "GoalHandle"]

# actionlib's ServerGoalHandle transitions: method → {from: to}.
_ACCEPT = {PENDING: ACTIVE, RECALLING: PREEMPTING}
_REJECT = {PENDING: REJECTED, RECALLING: REJECTED}
_SUCCEED = {ACTIVE: SUCCEEDED, PREEMPTING: SUCCEEDED}
_ABORT = {ACTIVE: ABORTED, PREEMPTING: ABORTED}
_PREEMPT = {PENDING: RECALLED, RECALLING: RECALLED, ACTIVE: PREEMPTED, PREEMPTING: PREEMPTED}
_CANCEL_REQUEST = {PENDING: RECALLING, ACTIVE: PREEMPTING}


class GoalHandle:
    """One goal on an :class:`ActionServer`: its id, the goal message, and its status.

    The transition methods return False (and log) when the goal's status does not allow them,
    as actionlib does, so that a robot racing a cancel does not crash.
    """

    def __init__(self, server: ActionServer, goal_id: str, stamp: float, goal: dict) -> None:
        self.id = goal_id
        self.stamp = stamp  # seconds (ROS time) of the goal id, "now" if the client sent zero
        self.goal = goal
        self._server = server
        self._status = PENDING
        self._text = ""
        self._finished: float | None = None  # monotonic time the goal ended

    @property
    def status(self) -> int:
        """The actionlib status (PENDING, ACTIVE, ...)."""
        return self._status

    @property
    def text(self) -> str:
        return self._text

    @property
    def cancel_requested(self) -> bool:
        """Whether a client asked to cancel this goal (PREEMPTING or RECALLING)."""
        return self._status in (PREEMPTING, RECALLING)

    @property
    def active(self) -> bool:
        """Whether the robot should still be working on the goal (ACTIVE or PREEMPTING)."""
        return self._status in (ACTIVE, PREEMPTING)

    def accept(self) -> bool:
        """PENDING → ACTIVE (RECALLING → PREEMPTING)."""
        return self._server._transition(self, _ACCEPT, "accept", None, "")

    def reject(self, result: dict, text: str = "") -> bool:
        """PENDING → REJECTED, with a result."""
        return self._server._transition(self, _REJECT, "reject", result, text)

    def succeed(self, result: dict, text: str = "") -> bool:
        """ACTIVE → SUCCEEDED, with a result."""
        return self._server._transition(self, _SUCCEED, "succeed", result, text)

    def abort(self, result: dict, text: str = "") -> bool:
        """ACTIVE → ABORTED, with a result."""
        return self._server._transition(self, _ABORT, "abort", result, text)

    def preempt(self, result: dict, text: str = "") -> bool:
        """End the goal as cancelled: ACTIVE/PREEMPTING → PREEMPTED, PENDING/RECALLING →
        RECALLED."""
        return self._server._transition(self, _PREEMPT, "preempt", result, text)

    def feedback(self, feedback: dict) -> None:
        """Publish a feedback message for this goal."""
        self._server._feedback(self, feedback)

    def __repr__(self) -> str:
        return f"GoalHandle({self.id!r}, {STATUS_NAMES.get(self._status, self._status)})"


class ActionServer:
    """A ROS1 action server at ``ns`` for ``action_type`` (e.g.
    ``"control_msgs/FollowJointTrajectory"``) on a :class:`RosbridgeServer`.

    ``on_goal(handle)`` is called for every new goal; the robot accepts or rejects it and later
    succeeds, aborts or preempts it. ``on_cancel(handle)`` is called when a client asks to cancel
    a goal; without it the goal is preempted at once with an empty result. ``silent = True``
    stops the status topic (a fault the peer injects); feedback and results still go out.
    """

    def __init__(
        self,
        server: RosbridgeServer,
        ns: str,
        action_type: str,
        on_goal: Callable[[GoalHandle], None],
        on_cancel: Callable[[GoalHandle], None] | None = None,
        status_period: float = 0.2,
        *,
        keep_finished: float = 5.0,
    ) -> None:
        self.server = server
        self.ns = "/" + ns.strip("/")
        self.action_type = action_type
        self.status_period = status_period
        self.keep_finished = keep_finished
        self.silent = False
        self._types = action_types(action_type)
        self._on_goal = on_goal
        self._on_cancel = on_cancel
        self._lock = threading.RLock()
        self._goals: dict[str, GoalHandle] = {}  # in arrival order, as actionlib lists them
        # Cancels for ids not seen yet: id → (monotonic time, so it expires).
        self._early_cancels: dict[str, float] = {}
        self._last_cancel = 0.0  # the newest non-zero cancel stamp (ROS seconds)
        self._seq = {"status": 0, "feedback": 0, "result": 0}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _topic(self, name: str) -> str:
        return f"{self.ns}/{name}"

    # -- lifecycle -----------------------------------------------------------------------------

    def start(self) -> None:
        """Advertise the server's topics, listen for goals and start the status heartbeat."""
        if self._thread is not None:
            return
        for name in ("status", "feedback", "result"):
            self.server.advertise(self._topic(name), self._types[name])
        self.server.on_publish(self._topic("goal"), self._types["goal"], self._goal_message)
        self.server.on_publish(self._topic("cancel"), self._types["cancel"], self._cancel_message)
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._heartbeat, name=f"actionlib-status {self.ns}", daemon=True
        )
        self._thread.start()

    def stop(self) -> None:
        """Stop listening and publishing (idempotent); goals are forgotten."""
        if self._thread is None:
            return
        self.server.remove_on_publish(self._topic("goal"), self._goal_message)
        self.server.remove_on_publish(self._topic("cancel"), self._cancel_message)
        self._stop.set()
        self._thread.join(2.0)
        self._thread = None
        for name in ("status", "feedback", "result"):
            self.server.unadvertise(self._topic(name))
        with self._lock:
            self._goals.clear()
            self._early_cancels.clear()

    def goals(self) -> list[GoalHandle]:
        """The goals in the status list, oldest first."""
        with self._lock:
            return list(self._goals.values())

    # -- incoming (rosbridge worker threads) ---------------------------------------------------

    def _goal_message(self, msg: dict) -> None:
        goal_id = msg.get("goal_id") or {}
        gid = str(goal_id.get("id") or "")
        stamp = _stamp(goal_id.get("stamp"))
        now = self.server.clock()
        if not gid:  # actionlib's server names goals that come without an id
            gid = f"{self.ns}-{time.monotonic_ns()}-{now:.3f}"
        with self._lock:
            if gid in self._goals:
                LOG.debug("%s: duplicate goal %s ignored", self.ns, gid)
                return
            handle = GoalHandle(self, gid, stamp or now, msg.get("goal") or {})
            self._goals[gid] = handle
            self._prune()
            recalled = self._early_cancels.pop(gid, None) is not None or (
                stamp != 0.0 and stamp <= self._last_cancel
            )
        if recalled:  # cancelled before it arrived: actionlib recalls it without on_goal
            handle.preempt({}, "cancelled before the goal arrived")
            return
        self._publish_status()
        self._on_goal(handle)

    def _cancel_message(self, msg: dict) -> None:
        gid = str(msg.get("id") or "")
        stamp = _stamp(msg.get("stamp"))
        hit = []
        with self._lock:
            for handle in self._goals.values():
                if (not gid and stamp == 0.0) or handle.id == gid or (
                    stamp != 0.0 and handle.stamp <= stamp
                ):
                    old = handle._status
                    new = _CANCEL_REQUEST.get(old)
                    if new is not None:
                        handle._status = new
                        hit.append(handle)
            if gid and gid not in self._goals:
                self._early_cancels[gid] = time.monotonic()
            self._last_cancel = max(self._last_cancel, stamp)
        if not hit:
            return
        self._publish_status()
        for handle in hit:
            if self._on_cancel is not None:
                self._on_cancel(handle)
            else:
                handle.preempt({}, "cancelled")

    # -- outgoing ------------------------------------------------------------------------------

    def _transition(
        self, handle: GoalHandle, table: dict[int, int], verb: str, result: dict | None, text: str
    ) -> bool:
        with self._lock:
            new = table.get(handle._status)
            if new is None:
                LOG.warning("%s: cannot %s goal %s: it is %s", self.ns, verb, handle.id,
                            STATUS_NAMES.get(handle._status, handle._status))
                return False
            handle._status, handle._text = new, text
            if new in TERMINAL:
                handle._finished = time.monotonic()
                # actionlib publishes the result, then the status.
                self._publish("result", {
                    "header": self._header("result"), "status": self._goal_status(handle),
                    "result": result or {},
                })
            self._publish_status()
            return True

    def _feedback(self, handle: GoalHandle, feedback: dict) -> None:
        with self._lock:
            self._publish("feedback", {
                "header": self._header("feedback"), "status": self._goal_status(handle),
                "feedback": feedback,
            })

    def _goal_status(self, handle: GoalHandle) -> dict[str, Any]:
        return {"goal_id": {"stamp": ros_time(handle.stamp), "id": handle.id},
                "status": handle._status, "text": handle._text}

    def _header(self, topic: str) -> dict[str, Any]:
        self._seq[topic] += 1
        return {"seq": self._seq[topic], "stamp": ros_time(self.server.clock()), "frame_id": ""}

    def _publish_status(self) -> None:
        if self.silent:
            return
        with self._lock:
            self._prune()
            self._publish("status", {
                "header": self._header("status"),
                "status_list": [self._goal_status(h) for h in self._goals.values()],
            })

    def _publish(self, name: str, msg: dict) -> None:
        try:
            self.server.publish(self._topic(name), msg)
        except ValueError:  # stopped: the topic is no longer advertised
            LOG.debug("%s: %s after stop() dropped", self.ns, name)

    def _prune(self) -> None:
        now = time.monotonic()
        for gid in [g for g, h in self._goals.items()
                    if h._finished is not None and now - h._finished > self.keep_finished]:
            del self._goals[gid]
        for gid in [g for g, t in self._early_cancels.items() if now - t > self.keep_finished]:
            del self._early_cancels[gid]

    def _heartbeat(self) -> None:
        self._publish_status()
        while not self._stop.wait(self.status_period):
            self._publish_status()


def _stamp(stamp: Any) -> float:
    """Seconds of a message's time field (0 for a missing or malformed one)."""
    if not isinstance(stamp, dict):
        return 0.0
    try:
        return to_seconds(stamp)
    except (TypeError, ValueError):
        return 0.0
