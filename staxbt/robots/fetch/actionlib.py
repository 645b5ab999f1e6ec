"""A thin ROS1 actionlib client over rosbridge topics.

ROS1 actions are five plain topics under a namespace: the client publishes ``<ns>/goal``
(``<Action>ActionGoal``) and ``<ns>/cancel`` (``actionlib_msgs/GoalID``); the server publishes
``<ns>/status`` (``actionlib_msgs/GoalStatusArray``, periodically), ``<ns>/feedback`` and
``<ns>/result``. roslibpy's own ``roslibpy.ros1.ActionClient`` blocks in its constructor until a
status arrives and hands over only the ``result`` field, dropping the terminal status and its
text; this client keeps both (a FollowJointTrajectory ``error_code`` is in the result, ABORTED
vs SUCCEEDED is in the status) and watches the status topic so a silent server is noticed
while a goal runs.

The status constants are those of ``actionlib_msgs/GoalStatus``.
"""

from __future__ import annotations

import itertools
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from staxbt.robots.fetch.bridge import Bridge, Subscription

__all__ = [
    "ABORTED",
    "ACTIVE",
    "LOST",
    "PENDING",
    "PREEMPTED",
    "PREEMPTING",
    "RECALLED",
    "RECALLING",
    "REJECTED",
    "STATUS_NAMES",
    "SUCCEEDED",
    "TERMINAL",
    "ActionClient",
    "ActionSilentError",
    "Goal",
    "GoalResult",
    "action_types",
]

# actionlib_msgs/GoalStatus
PENDING = 0
ACTIVE = 1
PREEMPTED = 2
SUCCEEDED = 3
ABORTED = 4
REJECTED = 5
PREEMPTING = 6
RECALLING = 7
RECALLED = 8
LOST = 9
STATUS_NAMES = {
    PENDING: "PENDING", ACTIVE: "ACTIVE", PREEMPTED: "PREEMPTED", SUCCEEDED: "SUCCEEDED",
    ABORTED: "ABORTED", REJECTED: "REJECTED", PREEMPTING: "PREEMPTING", RECALLING: "RECALLING",
    RECALLED: "RECALLED", LOST: "LOST",
}
TERMINAL = frozenset({PREEMPTED, SUCCEEDED, ABORTED, REJECTED, RECALLED, LOST})

_POLL = 0.02  # seconds between poll() calls while waiting for a result
_ZERO_STAMP = {"secs": 0, "nsecs": 0}  # "now" to an actionlib server
_NODE = f"/staxbt_{os.getpid()}"
_goal_counter = itertools.count(1)
_goal_counter_lock = threading.Lock()


class ActionSilentError(RuntimeError):
    """The action server published no status for ``silent_after`` s while a goal was waiting."""


def action_types(action_type: str) -> dict[str, str]:
    """Message types of the five topics of ``action_type`` (``"pkg/Name"``, ``Action`` suffix
    optional), keyed by topic suffix."""
    base = action_type.removesuffix("Action")
    if "/" not in base:
        raise ValueError(f"action type {action_type!r} is not of the form package/Name")
    return {
        "goal": f"{base}ActionGoal",
        "cancel": "actionlib_msgs/GoalID",
        "status": "actionlib_msgs/GoalStatusArray",
        "feedback": f"{base}ActionFeedback",
        "result": f"{base}ActionResult",
    }


@dataclass(frozen=True)
class GoalResult:
    """How a goal ended: an actionlib status (SUCCEEDED, ABORTED, ...), its text, the result."""

    status: int
    text: str
    result: dict

    @property
    def succeeded(self) -> bool:
        return self.status == SUCCEEDED

    @property
    def status_name(self) -> str:
        return STATUS_NAMES.get(self.status, str(self.status))


class Goal:
    """A goal sent by :meth:`ActionClient.send`."""

    def __init__(self, client: ActionClient, goal_id: str) -> None:
        self.id = goal_id
        self._client = client
        self._sent = time.monotonic()
        self._done = threading.Event()
        self._result: GoalResult | None = None
        self._status: int | None = None
        self._text = ""
        self._feedback: dict | None = None

    @property
    def status(self) -> int | None:
        """The last status the server reported for this goal (None before the first)."""
        return self._status

    def done(self) -> bool:
        """Whether the result has arrived."""
        return self._done.is_set()

    def latest_feedback(self) -> dict | None:
        """The ``feedback`` field of the last feedback message, if any."""
        return self._feedback

    def cancel(self) -> None:
        """Ask the server to cancel this goal (it answers with PREEMPTED or RECALLED)."""
        self._client._cancel(self.id)

    def wait(self, timeout: float, *, poll: Callable[[], None] | None = None) -> GoalResult:
        """Block until the result, calling ``poll()`` about every 20 ms (it may raise).

        Raises ActionSilentError when the server's status has been silent for ``silent_after``
        s, BridgeError when the bridge is lost, TimeoutError after ``timeout`` s.
        """
        client = self._client
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if self._done.wait(max(0.0, min(_POLL, left))):
                assert self._result is not None
                return self._result
            if poll is not None:
                poll()
            client.bridge.check()
            # Silence counts from the later of the last status and the send: a server that was
            # quiet before this goal gets silent_after to show it is alive.
            silent = time.monotonic() - max(client._last_status, self._sent)
            if silent > client.silent_after:
                raise ActionSilentError(
                    f"action server {client.ns} has published no status for {silent:.2f} s "
                    f"(goal {self.id}, last status {self._status_name()})"
                )
            if time.monotonic() >= deadline:
                raise TimeoutError(
                    f"goal {self.id} on {client.ns} not finished within {timeout:g} s "
                    f"(last status {self._status_name()})"
                )

    def _status_name(self) -> str:
        return "none" if self._status is None else STATUS_NAMES.get(self._status, "?")

    def _on_status(self, status: int, text: str) -> None:
        if not self._done.is_set():
            self._status, self._text = status, text

    def _on_result(self, status: int, text: str, result: dict) -> None:
        self._status, self._text = status, text
        self._result = GoalResult(status, text, result)
        self._done.set()


class ActionClient:
    """A ROS1 actionlib client for the action server at ``ns`` (e.g.
    ``arm_controller/follow_joint_trajectory`` of ``control_msgs/FollowJointTrajectory``)."""

    def __init__(
        self, bridge: Bridge, ns: str, action_type: str, *, silent_after: float = 1.0
    ) -> None:
        self.bridge = bridge
        self.ns = ns.rstrip("/")
        self.silent_after = silent_after
        self._types = action_types(action_type)
        self._lock = threading.Lock()
        self._goals: dict[str, Goal] = {}
        self._status_seen = threading.Event()
        self._last_status = -float("inf")
        self._publish_goal = bridge.publisher(f"{self.ns}/goal", self._types["goal"])
        self._publish_cancel = bridge.publisher(f"{self.ns}/cancel", self._types["cancel"])
        self._subs: list[Subscription] = [
            bridge.subscribe(f"{self.ns}/{name}", self._types[name], handler)
            for name, handler in (
                ("status", self._on_status), ("feedback", self._on_feedback),
                ("result", self._on_result),
            )
        ]

    def wait_for_server(self, timeout: float) -> bool:
        """Whether a status message arrived within ``timeout`` s (BridgeError if lost)."""
        deadline = time.monotonic() + timeout
        while not self._status_seen.wait(min(_POLL, max(0.0, deadline - time.monotonic()))):
            self.bridge.check()
            if time.monotonic() >= deadline:
                return False
        return True

    def status_age(self) -> float:
        """Seconds since the last status message (infinite before the first)."""
        return time.monotonic() - self._last_status

    def send(self, goal: dict) -> Goal:
        """Send ``goal`` (the action's Goal message) with a fresh id and stamp 0 ("now")."""
        with _goal_counter_lock:
            n = next(_goal_counter)
        goal_id = f"{_NODE}-{n}-{time.time():.6f}"
        handle = Goal(self, goal_id)
        with self._lock:
            self._goals[goal_id] = handle
        self._publish_goal({
            "header": {"seq": 0, "stamp": _ZERO_STAMP, "frame_id": ""},
            "goal_id": {"stamp": _ZERO_STAMP, "id": goal_id},
            "goal": goal,
        })
        return handle

    def cancel_all(self) -> None:
        """Cancel every goal on the server (an empty id with stamp 0, as actionlib defines)."""
        self._publish_cancel({"stamp": _ZERO_STAMP, "id": ""})

    def close(self) -> None:
        """Unsubscribe from the server's topics (idempotent)."""
        for sub in self._subs:
            sub.close()

    def __enter__(self) -> ActionClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _cancel(self, goal_id: str) -> None:
        self._publish_cancel({"stamp": _ZERO_STAMP, "id": goal_id})

    def _goal(self, goal_status: dict) -> Goal | None:
        goal_id = goal_status.get("goal_id", {}).get("id")
        with self._lock:
            return self._goals.get(goal_id)

    # Callbacks on the bridge's loop thread: keep them short.

    def _on_status(self, msg: dict) -> None:
        self._last_status = time.monotonic()
        self._status_seen.set()
        for goal_status in msg.get("status_list", ()):
            goal = self._goal(goal_status)
            if goal is not None:
                goal._on_status(int(goal_status.get("status", LOST)), goal_status.get("text", ""))

    def _on_feedback(self, msg: dict) -> None:
        goal = self._goal(msg.get("status", {}))
        if goal is not None:
            goal._feedback = msg.get("feedback")

    def _on_result(self, msg: dict) -> None:
        status = msg.get("status", {})
        goal = self._goal(status)
        if goal is None:
            return
        with self._lock:
            self._goals.pop(goal.id, None)  # results are final; stop tracking the goal
        goal._on_result(int(status.get("status", LOST)), status.get("text", ""),
                        msg.get("result") or {})

