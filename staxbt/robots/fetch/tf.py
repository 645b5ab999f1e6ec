"""A small tf buffer over rosbridge: the latest transform of every frame, chained on demand.

``/tf`` and ``/tf_static`` (tf2_msgs/TFMessage) are subscribed through the bridge; each message
replaces the transform of its child frame (static ones never expire). :meth:`TfBuffer.lookup`
walks both frames up to their common ancestor, as tf2 does for the latest transforms. No
interpolation in time: staxbt looks up only while the robot stands still, and asks for
transforms stamped no earlier than the image (``not_before``), so a head that was still
turning when the last transform went out is never paired with a later image.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from staxbt.robots.fetch.frames import from_transform

STATIC = float("inf")  # the stamp of a /tf_static transform: never too old


class TfError(LookupError):
    """A transform that tf cannot give (a missing frame, no common root)."""


class TfBuffer:
    """The latest transforms, fed by :meth:`on_message` (a TFMessage dict)."""

    def __init__(self) -> None:
        # child -> (parent, pose, time received, stamp in s: STATIC for /tf_static)
        self._parents: dict[str, tuple[str, np.ndarray, float, float]] = {}
        self._lock = threading.Lock()

    def on_message(self, msg: dict, *, static: bool = False) -> None:
        now = time.monotonic()
        for t in msg.get("transforms") or []:
            try:
                child = str(t["child_frame_id"]).lstrip("/")
                parent = str(t["header"]["frame_id"]).lstrip("/")
                pose = from_transform(t["transform"])
                stamp = t["header"].get("stamp") or {}
                seconds = STATIC if static else (float(stamp.get("secs", 0))
                                                 + 1e-9 * float(stamp.get("nsecs", 0)))
            except (KeyError, TypeError, ValueError, AttributeError):
                continue  # a malformed transform is skipped, as tf2 rejects it
            with self._lock:
                self._parents[child] = (parent, pose, now, seconds)

    def on_static(self, msg: dict) -> None:
        """A /tf_static message."""
        self.on_message(msg, static=True)

    def lookup(self, target: str, source: str, not_before: float = 0.0) -> np.ndarray:
        """T_target_source: poses in ``source`` expressed in ``target``; TfError if there is
        none, or if a transform on the way is stamped before ``not_before`` (s)."""
        target, source = target.lstrip("/"), source.lstrip("/")
        with self._lock:
            up_source = self._to_root(source, not_before)
            up_target = self._to_root(target, not_before)
        common = next((f for f, _ in up_source if f in dict(up_target)), None)
        if common is None:
            known = ", ".join(sorted(self._parents)) or "none"
            raise TfError(f"no transform between {target!r} and {source!r} (frames known: "
                          f"{known})")
        return np.linalg.inv(dict(up_target)[common]) @ dict(up_source)[common]

    def _to_root(self, frame: str, not_before: float) -> list[tuple[str, np.ndarray]]:
        """(ancestor, T_ancestor_frame) from ``frame`` itself up to its root."""
        chain = [(frame, np.eye(4))]
        pose = np.eye(4)
        while frame in self._parents and len(chain) <= len(self._parents):
            parent, step, _, stamp = self._parents[frame]
            if stamp < not_before:
                raise TfError(f"the transform {parent} -> {frame} is stamped {stamp:.3f}, "
                              f"before {not_before:.3f}")
            pose = step @ pose
            chain.append((parent, pose))
            frame = parent
        return chain
