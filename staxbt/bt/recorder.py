"""Trial recordings: every tick, appended to an MCAP file as it happens (Foxglove opens it).

Channels (JSON messages, one JSON schema each):

* ``/trial/start`` and ``/trial/end``: what the trial was (scene, seed, robot, tree XML, config)
  and how it ended;
* ``/bt/tick``: each node's status in that tick — captured while the tick runs, so a status a
  parent reset in the same tick is kept — its feedback message and XML line, and the
  blackboard keys that changed;
* ``/camera/rgb`` (foxglove.CompressedImage), ``/camera/depth`` and ``/camera/segmentation``
  (foxglove.RawImage), ``/camera/info``: each new observation, as perception used it (the
  depth restored when it came from a noisy camera); ``/camera/depth_raw`` (foxglove.RawImage):
  the depth as such a camera delivered it;
* ``/belief``: the occupancy distributions and their history, the visibility, the objects;
* ``/policy/ranked``, ``/motion/plan``, ``/step``: rankings, motion plans, and each executed
  step's action, outcome, visibility and timings.

Records are written unchunked and committed after every tick together with a provisional end
of file (:mod:`staxbt.bt.tailfile`), so the file on disk is at every moment one that any MCAP
reader opens, holding every tick completed so far, even after a SIGKILL. :func:`read_recording`
also reads a file torn some other way. Ctrl-C and SIGTERM close the file properly (the run
command calls :meth:`Recorder.close`).
"""

from __future__ import annotations

import base64
import io
import json
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from PIL import Image

from staxbt.bt.loader import LoadedTree
from staxbt.bt.tailfile import CommittedFile
from staxbt.perception.belief import Belief
from staxbt.render.observation import Observation
from staxbt.robots.base import Outcome
from staxbt.world.action import Action

PROFILE = "staxbt"
_IMAGE_SCHEMAS = {
    "foxglove.CompressedImage": {"type": "object", "properties": {
        "timestamp": {"type": "object"}, "frame_id": {"type": "string"},
        "format": {"type": "string"}, "data": {"type": "string", "contentEncoding": "base64"}}},
    "foxglove.RawImage": {"type": "object", "properties": {
        "timestamp": {"type": "object"}, "frame_id": {"type": "string"},
        "width": {"type": "integer"}, "height": {"type": "integer"},
        "encoding": {"type": "string"}, "step": {"type": "integer"},
        "data": {"type": "string", "contentEncoding": "base64"}}},
}
TOPICS = {
    "/trial/start": "staxbt.TrialStart", "/trial/end": "staxbt.TrialEnd",
    "/bt/tick": "staxbt.Tick", "/camera/rgb": "foxglove.CompressedImage",
    "/camera/depth": "foxglove.RawImage", "/camera/segmentation": "foxglove.RawImage",
    "/camera/depth_raw": "foxglove.RawImage",
    "/camera/info": "staxbt.CameraInfo", "/belief": "staxbt.Belief",
    "/policy/ranked": "staxbt.Ranking", "/motion/plan": "staxbt.MotionPlan",
    "/step": "staxbt.Step", "/robot/outcome": "staxbt.Outcome",
}


def action_json(action: Action | None) -> dict | None:
    if action is None:
        return None
    return {"kind": action.kind, "object_id": action.object_id, "dx": action.dx,
            "dy": action.dy, "dz": action.dz, "support": action.support,
            "lift_z": action.lift_z, "place_z": action.place_z, "q": list(action.q),
            "columns": list(action.columns) if action.columns else None,
            "text": action.describe()}


def action_from_json(d: dict | None) -> Action | None:
    """The action :func:`action_json` wrote."""
    if not d:
        return None
    return Action(d["kind"], d["object_id"], dx=d["dx"], dy=d["dy"], dz=d["dz"],
                  support=d["support"], lift_z=d["lift_z"], place_z=d["place_z"],
                  q=tuple(d["q"]), columns=tuple(d["columns"]) if d["columns"] else None)


def outcome_details_json(outcome: Outcome) -> list[list[str]]:
    """An outcome's (object id, finding) pairs, as JSON."""
    return [[str(k), str(v)] for k, v in outcome.details]


def summary(value: Any) -> Any:
    """A short, JSON-safe picture of a blackboard value."""
    if isinstance(value, Belief):
        return f"Belief(step {value.step}, visibility {value.visibility:.3f}, " \
               f"{len(value.objects)} objects)"
    if isinstance(value, Action):
        return value.describe()
    if isinstance(value, list | tuple):
        head = summary(value[0]) if value else None
        return f"[{len(value)} items" + (f", first: {head}]" if value else "]")
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    if hasattr(value, "status") and hasattr(value, "reason"):
        return f"{value.status}: {value.reason}" if value.reason else value.status
    if hasattr(value, "action") and hasattr(value, "duration"):
        return f"motion of {value.action.describe()} ({value.duration:.1f} s)"
    return type(value).__name__


def _stamp(seconds: float) -> dict:
    return {"sec": int(seconds), "nsec": int((seconds % 1) * 1e9)}


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


class _StatusVisitor(py_trees.visitors.VisitorBase):
    """Collects each node's status as it is ticked (before a parent can reset it)."""

    def __init__(self) -> None:
        super().__init__(full=False)
        self.seen: dict = {}

    def initialise(self) -> None:
        self.seen = {}

    def run(self, behaviour: py_trees.behaviour.Behaviour) -> None:
        self.seen[behaviour.id] = (behaviour.status.value, behaviour.feedback_message)


@dataclass
class Recorder:
    """Writes one trial to an MCAP file, tick by tick."""

    path: Path
    loaded: LoadedTree
    _handle: CommittedFile | None = None
    _writer: Writer | None = None
    _channels: dict[str, int] = field(default_factory=dict)
    _visitor: _StatusVisitor = field(default_factory=_StatusVisitor)
    _last: dict[str, Any] = field(default_factory=dict)
    _tick: int = 0
    _start: float = field(default_factory=time.perf_counter)
    _closed: bool = False

    def open(self, start: dict) -> None:
        # Kept open across ticks and closed by close(): no context manager can span the trial.
        self._handle = CommittedFile(self.path)
        self._writer = Writer(self._handle, compression=CompressionType.NONE, use_chunking=False)
        self._writer.start(profile=PROFILE, library="staxbt")
        self._channels = _register(self._writer)
        self.loaded.tree.visitors.append(self._visitor)
        self.write("/trial/start", start)
        self._flush()

    def write(self, topic: str, message: dict) -> None:
        if self._writer is None or self._closed:
            return
        now = time.perf_counter() - self._start
        ns = int(now * 1e9)
        message = {"tick": self._tick, "t": round(now, 6), **message}
        self._writer.add_message(self._channels[topic], log_time=ns, publish_time=ns,
                                 data=json.dumps(message, default=str).encode())

    def _flush(self) -> None:
        if self._handle is not None and not self._closed:
            self._handle.commit()

    # --- per tick ---------------------------------------------------------------------------

    def after_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        """Record the tick that just ran (a post-tick handler of the tree)."""
        self._tick += 1
        nodes = []
        for node in self.loaded.root.iterate():
            if node.id not in self._visitor.seen:
                continue
            status, feedback = self._visitor.seen[node.id]
            source = self.loaded.source_of(node) if node.id in self.loaded.sources else None
            nodes.append({"id": str(node.id), "name": node.name,
                          "type": type(node).__name__, "status": status,
                          "feedback": feedback,
                          "line": source.line if source else None,
                          "path": source.path if source else None})
        storage = py_trees.blackboard.Blackboard.storage
        changes = {}
        for key, value in storage.items():
            text = summary(value)
            if self._last.get(key, object()) != text:
                changes[key] = text
                self._last[key] = text
        self.write("/bt/tick", {"root": tree.root.status.value, "nodes": nodes,
                                "blackboard": changes})
        self._flush()

    def on_event(self, event: str, value: Any) -> None:
        """What a node produced during the tick (a :class:`TrialContext` listener)."""
        if event == "belief":
            self.observation(value.observation)
            if value.delivered is not None:
                self.delivered_depth(value.delivered)
            self.belief(value)
        elif event == "ranked":
            self.write("/policy/ranked", {"count": len(value),
                                          "actions": [action_json(a) for a in value[:30]]})
        elif event == "outcome":
            action, outcome = value
            self.write("/robot/outcome", {"action": action_json(action),
                                          "status": outcome.status, "reason": outcome.reason,
                                          "segment": outcome.segment,
                                          "details": outcome_details_json(outcome)})
        elif event == "motion":
            self.write("/motion/plan", {"action": action_json(value.action),
                                        "duration": value.duration,
                                        "segments": _segments(value.plan)})

    def delivered_depth(self, obs: Observation) -> None:
        """The depth as the camera delivered it (16UC1 millimetres or 32FC1 metres), beside
        the restored depth perception used."""
        mm = np.issubdtype(obs.depth.dtype, np.integer)
        self._raw_image("/camera/depth_raw", _stamp(time.perf_counter() - self._start),
                        obs.depth.astype("<u2" if mm else "<f4"), "16UC1" if mm else "32FC1")

    def observation(self, obs: Observation) -> None:
        stamp = _stamp(time.perf_counter() - self._start)
        png = io.BytesIO()
        Image.fromarray(obs.rgb).save(png, format="PNG")
        self.write("/camera/rgb", {"timestamp": stamp, "frame_id": "camera", "format": "png",
                                   "data": _b64(png.getvalue())})
        self._raw_image("/camera/depth", stamp, obs.depth.astype("<f4"), "32FC1")
        self._raw_image("/camera/segmentation", stamp,
                        np.clip(obs.segmentation, 0, 65535).astype("<u2"), "16UC1")
        cam = obs.camera
        self.write("/camera/info", {
            "width": cam.width, "height": cam.height, "fx": cam.fx, "fy": cam.fy, "cx": cam.cx,
            "cy": cam.cy, "position": list(cam.position),
            "labels": {str(k): v for k, v in obs.labels.items()},
            "target_label": obs.target_label, "target_pixels_alone": obs.target_pixels_alone})

    def _raw_image(self, topic: str, stamp: dict, pixels: np.ndarray, encoding: str) -> None:
        """One foxglove.RawImage of a single-channel image already in its wire dtype."""
        h, w = pixels.shape
        self.write(topic, {"timestamp": stamp, "frame_id": "camera", "width": w, "height": h,
                           "encoding": encoding, "step": pixels.itemsize * w,
                           "data": _b64(pixels.tobytes())})

    def belief(self, belief: Belief) -> None:
        self.write("/belief", {
            "step": belief.step, "visibility": belief.visibility,
            "target_ratio": belief.target_ratio,
            "occupancy": {str(r): o.p1d.round(6).tolist() for r, o in belief.occupancy.items()},
            "history": {str(r): h.round(6).tolist() for r, h in belief.history.items()},
            "objects": [{"id": o.id, "label": o.label, "shape": o.shape,
                         "support": o.support if not isinstance(o.support, int) else
                         belief.observation.labels.get(o.support, o.support),
                         "columns": list(o.columns)} for o in belief.objects]})

    def step(self, record: dict) -> None:
        self.write("/step", record)
        self._flush()

    def close(self, end: dict) -> None:
        if self._closed or self._writer is None:
            return
        self.write("/trial/end", end)
        self._writer.finish()
        self._closed = True
        if self._handle is not None:
            self._handle.close()


def _segments(plan: Any) -> list | None:
    segments = getattr(plan, "segments", None)
    if not segments:
        return None
    return [{"name": getattr(s, "name", str(s)), "start": list(getattr(s, "start", ())),
             "end": list(getattr(s, "end", ()))} for s in segments]


# --- reading -------------------------------------------------------------------------------


@dataclass
class Recording:
    """A recording read back: messages per topic, in order; ``complete`` if it was closed."""

    messages: dict[str, list[dict]]
    complete: bool

    def topic(self, name: str) -> list[dict]:
        return self.messages.get(name, [])

    @property
    def start(self) -> dict:
        return self.topic("/trial/start")[0]

    @property
    def end(self) -> dict | None:
        ends = self.topic("/trial/end")
        return ends[0] if ends else None

    @property
    def ticks(self) -> list[dict]:
        return self.topic("/bt/tick")


class RecordingError(ValueError):
    """A file that is not a staxbt recording."""


def read_recording(path: str | Path) -> Recording:
    """Read every complete record of a recording, also of one cut short by a crash."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read: {exc.strerror}") from None
    channels: dict[int, str] = {}
    messages: dict[str, list[dict]] = {}
    complete = False
    try:
        for record in _records(data):
            kind = type(record).__name__
            if kind == "Channel":
                channels[record.id] = record.topic
            elif kind == "Message" and record.channel_id in channels:
                topic = channels[record.channel_id]
                messages.setdefault(topic, []).append(json.loads(record.data))
            elif kind == "Footer":
                complete = True
    except (struct.error, ValueError, EOFError, json.JSONDecodeError):
        pass  # a record cut short: everything before it is kept
    if "/trial/start" not in messages:
        raise RecordingError(f"{path}: not a staxbt recording (no /trial/start message)")
    # A killed trial's file ends in a provisional footer: complete only if the trial ended.
    return Recording(messages, complete and "/trial/end" in messages)


def write_recording(rec: Recording, path: str | Path) -> int:
    """Write ``rec`` as a complete, chunked and indexed MCAP file; the number of messages.

    Messages keep their topics, schemas and times (from each message's ``t``) and go out in
    time order.
    """
    order = sorted(((m.get("t", 0.0), i, topic, m) for topic, ms in rec.messages.items()
                    if topic in TOPICS for i, m in enumerate(ms)), key=lambda x: (x[0], x[1]))
    with Path(path).open("wb") as handle:
        writer = Writer(handle, compression=CompressionType.NONE, chunk_size=256 * 1024)
        writer.start(profile=PROFILE, library="staxbt")
        channels = _register(writer)
        for t, _, topic, message in order:
            ns = int(float(t) * 1e9)
            writer.add_message(channels[topic], log_time=ns, publish_time=ns,
                               data=json.dumps(message, default=str).encode())
        writer.finish()
    return len(order)


def _register(writer: Writer) -> dict[str, int]:
    """Register every topic's schema and channel; topic -> channel id."""
    schemas: dict[str, int] = {}
    channels = {}
    for topic, schema in TOPICS.items():
        if schema not in schemas:
            body = _IMAGE_SCHEMAS.get(schema, {"type": "object"})
            schemas[schema] = writer.register_schema(
                name=schema, encoding="jsonschema", data=json.dumps(body).encode())
        channels[topic] = writer.register_channel(
            topic=topic, message_encoding="json", schema_id=schemas[schema])
    return channels


def _records(data: bytes) -> Iterator[Any]:
    reader = StreamReader(io.BytesIO(data), skip_magic=False)
    try:
        yield from reader.records
    except Exception as exc:  # the mcap reader raises its own errors on a torn record
        raise ValueError(str(exc)) from exc


def decode_image(message: dict) -> np.ndarray:
    """The pixels of a /camera/* message."""
    raw = base64.b64decode(message["data"])
    if message.get("format") == "png":
        return np.asarray(Image.open(io.BytesIO(raw)))
    dtype = {"32FC1": "<f4", "16UC1": "<u2"}[message["encoding"]]
    return np.frombuffer(raw, dtype=dtype).reshape(message["height"], message["width"])
