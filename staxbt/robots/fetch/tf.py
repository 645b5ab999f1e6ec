"""A small tf buffer over rosbridge: the latest transform of every frame, chained on demand.

``/tf`` and ``/tf_static`` (tf2_msgs/TFMessage) are subscribed through the bridge; each message
replaces the transform of its child frame (static ones never expire). :meth:`TfBuffer.lookup`
walks both frames up to their common ancestor, as tf2 does for the latest transforms. No
interpolation in time: staxbt looks up only while the robot stands still.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from staxbt.robots.fetch.frames import from_transform


class TfError(LookupError):
    """A transform that tf cannot give (a missing frame, no common root)."""


class TfBuffer:
    """The latest transforms, fed by :meth:`on_message` (a TFMessage dict)."""

    def __init__(self) -> None:
        self._parents: dict[str, tuple[str, np.ndarray, float]] = {}  # child -> parent, pose
        self._lock = threading.Lock()

    def on_message(self, msg: dict) -> None:
        now = time.monotonic()
        for t in msg.get("transforms") or []:
            try:
                child = str(t["child_frame_id"]).lstrip("/")
                parent = str(t["header"]["frame_id"]).lstrip("/")
                pose = from_transform(t["transform"])
            except (KeyError, TypeError, ValueError):
                continue  # a malformed transform is skipped, as tf2 rejects it
            with self._lock:
                self._parents[child] = (parent, pose, now)

    def frames(self) -> dict[str, float]:
        """Every known child frame with the age (s) of its latest transform."""
        now = time.monotonic()
        with self._lock:
            return {child: now - stamp for child, (_, _, stamp) in self._parents.items()}

    def lookup(self, target: str, source: str) -> np.ndarray:
        """T_target_source: poses in ``source`` expressed in ``target`` (TfError if none)."""
        target, source = target.lstrip("/"), source.lstrip("/")
        with self._lock:
            up_source = self._to_root(source)
            up_target = self._to_root(target)
        common = next((f for f, _ in up_source if f in dict(up_target)), None)
        if common is None:
            known = ", ".join(sorted(self._parents)) or "none"
            raise TfError(f"no transform between {target!r} and {source!r} (frames known: "
                          f"{known})")
        return np.linalg.inv(dict(up_target)[common]) @ dict(up_source)[common]

    def _to_root(self, frame: str) -> list[tuple[str, np.ndarray]]:
        """(ancestor, T_ancestor_frame) from ``frame`` itself up to its root."""
        chain = [(frame, np.eye(4))]
        pose = np.eye(4)
        while frame in self._parents and len(chain) <= len(self._parents):
            parent, step, _ = self._parents[frame]
            pose = step @ pose
            chain.append((parent, pose))
            frame = parent
        return chain
