"""Trial recordings: every tick, appended to an MCAP file as it happens (Foxglove opens it).

Channels in Foxglove's own schemas (protobuf, ``foxglove-schemas-protobuf``; what each shows:
:mod:`staxbt.bt.foxglove`):

* ``/tf`` (foxglove.FrameTransforms): the camera at each observation, the tool and the arm's
  links whenever they moved (checked after every tick), each a child of ``shelf``;
* ``/scene`` (foxglove.SceneUpdate): the shelf, the believed objects and, where a simulator
  knows them, the true ones, at the start and at each observation;
* ``/occupancy`` (foxglove.Grid): the target's pose distribution on the floor, per observation;
* ``/camera/calibration`` (foxglove.CameraCalibration), ``/camera/rgb``
  (foxglove.CompressedImage), ``/camera/depth`` and ``/camera/segmentation``
  (foxglove.RawImage): each new observation, as perception used it (the depth restored when it
  came from a noisy camera); ``/camera/depth_raw`` (foxglove.RawImage): the depth as such a
  camera delivered it (frame ``camera_raw`` with ``/camera/depth_raw/calibration`` where
  perception redrew the frame from another pose).

staxbt's own channels (JSON, each with the JSON Schema of :mod:`staxbt.bt.schemas`):

* ``/trial/start`` and ``/trial/end``: what the trial was (scene, seed, robot, tree XML, config)
  and how it ended;
* ``/bt/tick``: each node's status in that tick — captured while the tick runs, so a status a
  parent reset in the same tick is kept — its feedback message and XML line, and the
  blackboard keys that changed;
* ``/camera/info``: the observation's camera and labels (what ``debug --export`` rebuilds
  observations from);
* ``/belief``: the occupancy distributions and their history, the visibility, the objects;
* ``/policy/ranked``, ``/motion/plan``, ``/robot/outcome``, ``/step``: rankings, motion plans,
  outcomes and each executed step's action, outcome, visibility and timings.

Records are written unchunked and committed after every tick together with a provisional end
of file (:mod:`staxbt.bt.tailfile`), so the file on disk is at every moment one that any MCAP
reader opens, holding every tick completed so far, even after a SIGKILL. :func:`read_recording`
also reads a file torn some other way, and recordings made before the Foxglove schemas (JSON
images). Ctrl-C and SIGTERM close the file properly (the run command calls
:meth:`Recorder.close`).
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
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import json_format
from google.protobuf.message import DecodeError
from mcap.exceptions import McapError
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import register_schema
from PIL import Image

from staxbt.bt import foxglove
from staxbt.bt.btlog import preorder
from staxbt.bt.loader import LoadedTree
from staxbt.bt.schemas import SCHEMAS
from staxbt.bt.tailfile import CommittedFile
from staxbt.config import Config
from staxbt.perception.belief import Belief
from staxbt.render.observation import Observation
from staxbt.robots.base import Outcome
from staxbt.world.action import Action

PROFILE = "staxbt"
# Foxglove's schemas, protobuf-encoded.
FOXGLOVE_TOPICS = {
    "/tf": FrameTransforms, "/scene": SceneUpdate, "/occupancy": Grid,
    "/camera/calibration": CameraCalibration, "/camera/depth_raw/calibration": CameraCalibration,
    "/camera/rgb": CompressedImage, "/camera/depth": RawImage,
    "/camera/segmentation": RawImage, "/camera/depth_raw": RawImage,
}
# staxbt's own, JSON-encoded with the JSON Schemas of staxbt.bt.schemas.
JSON_TOPICS = {
    "/trial/start": "staxbt.TrialStart", "/trial/end": "staxbt.TrialEnd",
    "/bt/tick": "staxbt.Tick", "/camera/info": "staxbt.CameraInfo", "/belief": "staxbt.Belief",
    "/policy/ranked": "staxbt.Ranking", "/motion/plan": "staxbt.MotionPlan",
    "/step": "staxbt.Step", "/robot/outcome": "staxbt.Outcome",
}
TOPICS = {**{t: c.DESCRIPTOR.full_name for t, c in FOXGLOVE_TOPICS.items()}, **JSON_TOPICS}
RAW_FRAME = "camera_raw"  # the delivered depth's camera, where perception redrew the frame
FRAME_TOLERANCE = 1e-6  # m (and rad, near enough): a frame that moved less is not sent again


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


class _StatusVisitor(py_trees.visitors.VisitorBase):
    """Collects each node's status as it is ticked (before a parent can reset it)."""

    def __init__(self) -> None:
        super().__init__(full=False)
        self.seen: dict = {}

    def initialise(self) -> None:
        self.seen = {}

    def run(self, behaviour: py_trees.behaviour.Behaviour) -> None:
        self.seen[behaviour.id] = (behaviour.status.value, behaviour.feedback_message,
                                   getattr(behaviour, "decided_by", None))


@dataclass
class Recorder:
    """Writes one trial to an MCAP file, tick by tick. ``robot`` (optional) gives its frames
    (``frames()``) and, on a simulator, the truth (``true_state()``); with ``config`` (the
    trial's) the 3-D scene and the occupancy grid are recorded too."""

    path: Path
    loaded: LoadedTree
    robot: Any = None
    config: Config | None = None
    _handle: CommittedFile | None = None
    _writer: Writer | None = None
    _channels: dict[str, int] = field(default_factory=dict)
    _visitor: _StatusVisitor = field(default_factory=_StatusVisitor)
    _last: dict[str, Any] = field(default_factory=dict)
    _order: list[py_trees.behaviour.Behaviour] = field(default_factory=list)  # BT.CPP uid order
    _uids: dict[Any, int] = field(default_factory=dict)
    _frames: dict[str, np.ndarray] = field(default_factory=dict)  # as last sent on /tf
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
        self._order = preorder(self.loaded.root)
        self._uids = {node.id: uid for uid, node in enumerate(self._order, 1)}
        self.write("/trial/start", {"unix_time": time.time(), **start})
        self._robot_frames()
        if self.config is not None:
            self._proto("/scene", foxglove.scene(self.config, None, self._truth(), self._ns()))
        self._flush()

    def _ns(self) -> int:
        """Now, in nanoseconds since the trial began (log time and message stamps alike)."""
        return int((time.perf_counter() - self._start) * 1e9)

    def write(self, topic: str, message: dict) -> None:
        """One JSON message on a staxbt channel, stamped with the tick and the time."""
        if self._writer is None or self._closed:
            return
        ns = self._ns()
        message = {"tick": self._tick, "t": round(ns * 1e-9, 6), **message}
        self._writer.add_message(self._channels[topic], log_time=ns, publish_time=ns,
                                 data=json.dumps(message, default=str).encode())

    def _proto(self, topic: str, message: Any) -> None:
        """One message in a Foxglove schema (stamped by its builder with the same clock)."""
        if self._writer is None or self._closed:
            return
        ns = self._ns()
        self._writer.add_message(self._channels[topic], log_time=ns, publish_time=ns,
                                 data=message.SerializeToString())

    def _flush(self) -> None:
        if self._handle is not None and not self._closed:
            self._handle.commit()

    def _truth(self) -> Any:
        true_state = getattr(self.robot, "true_state", None)
        return true_state() if callable(true_state) else None

    def _robot_frames(self) -> None:
        """The tool and arm links on /tf, those that moved since they were last sent."""
        frames = getattr(self.robot, "frames", None)
        if not callable(frames):
            return
        moved = {name: np.asarray(pose, dtype=float) for name, pose in frames().items()
                 if name not in self._frames
                 or not np.allclose(self._frames[name], pose, atol=FRAME_TOLERANCE)}
        if moved:
            self._frames.update(moved)
            self._proto("/tf", foxglove.transforms(moved, self._ns()))

    # --- per tick ---------------------------------------------------------------------------

    def after_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        """Record the tick that just ran (a post-tick handler of the tree)."""
        self._tick += 1
        nodes = []
        # The order in which the nodes finished their ticks: with the tree's shape, the order
        # of their transitions (btlog.py).
        finished = {node_id: k for k, node_id in enumerate(self._visitor.seen)}
        for node in self.loaded.root.iterate():
            if node.id not in self._visitor.seen:
                continue
            status, feedback, decided_by = self._visitor.seen[node.id]
            source = self.loaded.source_of(node) if node.id in self.loaded.sources else None
            nodes.append({"id": str(node.id), "uid": self._uids[node.id],
                          "order": finished[node.id], "pre": decided_by, "name": node.name,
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
        # Every node's status once the tick is over (INVALID left out): with the statuses
        # captured while it ran, the transitions a BT.CPP logger would have seen (btlog.py).
        after = {str(self._uids[node.id]): node.status.value for node in self._order
                 if node.status != py_trees.common.Status.INVALID}
        self.write("/bt/tick", {"root": tree.root.status.value, "nodes": nodes,
                                "after": after, "blackboard": changes})
        self._robot_frames()
        self._flush()

    def on_event(self, event: str, value: Any) -> None:
        """What a node produced during the tick (a :class:`TrialContext` listener)."""
        if event == "belief":
            self.observation(value.observation)
            if value.delivered is not None:
                self.delivered_depth(value.delivered, value.observation)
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

    def delivered_depth(self, obs: Observation, used: Observation | None = None) -> None:
        """The depth as the camera delivered it (16UC1 millimetres or 32FC1 metres), beside
        the restored depth perception used; framed by its own camera where perception drew
        the frame it used from another pose (``used``)."""
        ns = self._ns()
        frame = foxglove.CAMERA
        if used is not None and obs.camera != used.camera:
            frame = RAW_FRAME
            self._proto("/tf", foxglove.transforms({frame: obs.camera.extrinsics}, ns))
            self._proto("/camera/depth_raw/calibration",
                        foxglove.calibration(obs.camera, ns, frame))
        mm = np.issubdtype(obs.depth.dtype, np.integer)
        self._proto("/camera/depth_raw", foxglove.raw_image(
            obs.depth.astype("<u2" if mm else "<f4"), "16UC1" if mm else "32FC1", ns, frame))

    def observation(self, obs: Observation) -> None:
        """An observation: the camera's pose and calibration, the images, the labels."""
        ns = self._ns()
        cam = obs.camera
        self._proto("/tf", foxglove.transforms({foxglove.CAMERA: cam.extrinsics}, ns))
        self._proto("/camera/calibration", foxglove.calibration(cam, ns))
        self._proto("/camera/rgb", foxglove.png_image(obs.rgb, ns))
        self._proto("/camera/depth", foxglove.raw_image(obs.depth.astype("<f4"), "32FC1", ns))
        self._proto("/camera/segmentation", foxglove.raw_image(
            np.clip(obs.segmentation, 0, 65535).astype("<u2"), "16UC1", ns))
        self.write("/camera/info", {
            "width": cam.width, "height": cam.height, "fx": cam.fx, "fy": cam.fy, "cx": cam.cx,
            "cy": cam.cy, "position": list(cam.position),
            "rotation": None if cam.rotation is None else [list(r) for r in cam.rotation],
            "labels": {str(k): v for k, v in obs.labels.items()},
            "target_label": None if obs.target_label is None else int(obs.target_label),
            "target_pixels_alone": obs.target_pixels_alone})

    def belief(self, belief: Belief) -> None:
        if self.config is not None:
            ns = self._ns()
            self._proto("/scene", foxglove.scene(self.config, belief, self._truth(), ns))
            self._proto("/occupancy", foxglove.occupancy_grid(self.config, belief, ns))
        self.write("/belief", {
            "step": belief.step, "visibility": belief.visibility,
            "target_ratio": belief.target_ratio,
            "occupancy": {str(r): o.p1d.round(6).tolist() for r, o in belief.occupancy.items()},
            "history": {str(r): h.round(6).tolist() for r, h in belief.history.items()},
            "objects": [{"id": o.id, "label": int(o.label), "shape": o.shape,
                         "support": o.support if not isinstance(o.support, int) else
                         belief.observation.labels.get(o.support, o.support),
                         "columns": [int(c) for c in o.columns]} for o in belief.objects]})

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


@dataclass(frozen=True)
class ChannelInfo:
    """A channel as its file declares it: message encoding and schema."""

    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes


@dataclass
class Recording:
    """A recording read back: messages per topic, in order, as dicts (a protobuf message as
    its JSON mapping, bytes in base64); ``complete`` if it was closed. ``records`` keeps every
    message as it was written (topic, log time, publish time, bytes) and ``channels`` each
    topic's encoding and schema, for a faithful copy (:func:`write_recording`)."""

    messages: dict[str, list[dict]]
    complete: bool
    records: list[tuple[str, int, int, bytes]] = field(default_factory=list)
    channels: dict[str, ChannelInfo] = field(default_factory=dict)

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
    schemas: dict[int, Any] = {}
    channels: dict[int, tuple[str, ChannelInfo, Any]] = {}
    rec = Recording({}, False)
    protobuf = DecoderFactory()
    complete = False
    try:
        for record in _records(data):
            kind = type(record).__name__
            if kind == "Schema":
                schemas[record.id] = record
            elif kind == "Channel":
                schema = schemas.get(record.schema_id)
                info = ChannelInfo(record.message_encoding, schema.name if schema else "",
                                   schema.encoding if schema else "",
                                   bytes(schema.data) if schema else b"")
                decode = (protobuf.decoder_for(record.message_encoding, schema)
                          if record.message_encoding == "protobuf" else None)
                channels[record.id] = (record.topic, info, decode)
                rec.channels[record.topic] = info
            elif kind == "Message" and record.channel_id in channels:
                topic, info, decode = channels[record.channel_id]
                rec.messages.setdefault(topic, []).append(_decoded(record.data, info, decode))
                rec.records.append((topic, record.log_time, record.publish_time,
                                    bytes(record.data)))
            elif kind == "Footer":
                complete = True
    except (struct.error, ValueError, EOFError, json.JSONDecodeError, DecodeError, McapError):
        pass  # a record cut short: everything before it is kept
    if "/trial/start" not in rec.messages:
        raise RecordingError(f"{path}: not a staxbt recording (no /trial/start message)")
    # A killed trial's file ends in a provisional footer: complete only if the trial ended.
    rec.complete = complete and "/trial/end" in rec.messages
    return rec


def _decoded(data: bytes, info: ChannelInfo, decode: Any) -> dict:
    if info.message_encoding == "json":
        return json.loads(data)
    if decode is None:
        raise ValueError(f"no decoder for {info.message_encoding} messages")
    return json_format.MessageToDict(decode(bytes(data)), preserving_proto_field_name=True,
                                     always_print_fields_with_no_presence=True)


def write_recording(rec: Recording, path: str | Path) -> int:
    """Write ``rec`` as a complete, chunked and indexed MCAP file; the number of messages.

    Every message is copied as it was written, on its channel with its encoding and schema
    and its times, in log-time order.
    """
    order = sorted(enumerate(rec.records), key=lambda item: (item[1][1], item[0]))
    with Path(path).open("wb") as handle:
        writer = Writer(handle, compression=CompressionType.NONE, chunk_size=256 * 1024)
        writer.start(profile=PROFILE, library="staxbt")
        schema_ids: dict[tuple[str, str, bytes], int] = {}
        channel_ids: dict[str, int] = {}
        for topic, info in rec.channels.items():
            key = (info.schema_name, info.schema_encoding, info.schema_data)
            if key not in schema_ids:
                schema_ids[key] = writer.register_schema(
                    name=info.schema_name, encoding=info.schema_encoding,
                    data=info.schema_data) if info.schema_name else 0
            channel_ids[topic] = writer.register_channel(
                topic=topic, message_encoding=info.message_encoding, schema_id=schema_ids[key])
        for _, (topic, log_time, publish_time, data) in order:
            writer.add_message(channel_ids[topic], log_time=log_time, publish_time=publish_time,
                               data=data)
        writer.finish()
    return len(order)


def _register(writer: Writer) -> dict[str, int]:
    """Register every topic's schema and channel; topic -> channel id."""
    schemas: dict[str, int] = {}
    channels = {}
    for topic, message_class in FOXGLOVE_TOPICS.items():
        name = message_class.DESCRIPTOR.full_name
        if name not in schemas:
            schemas[name] = register_schema(writer, message_class)  # its FileDescriptorSet
        channels[topic] = writer.register_channel(topic=topic, message_encoding="protobuf",
                                                  schema_id=schemas[name])
    for topic, name in JSON_TOPICS.items():
        if name not in schemas:
            schemas[name] = writer.register_schema(name=name, encoding="jsonschema",
                                                   data=json.dumps(SCHEMAS[name]).encode())
        channels[topic] = writer.register_channel(topic=topic, message_encoding="json",
                                                  schema_id=schemas[name])
    return channels


def _records(data: bytes) -> Iterator[Any]:
    reader = StreamReader(io.BytesIO(data), skip_magic=False)
    try:
        yield from reader.records
    except Exception as exc:  # the mcap reader raises its own errors on a torn record
        raise ValueError(str(exc)) from exc


def decode_image(message: dict) -> np.ndarray:
    """The pixels of a /camera/* image message (Foxglove's protobuf images as
    :func:`read_recording` gives them, and the JSON ones of older recordings)."""
    raw = base64.b64decode(message["data"])
    if message.get("format") == "png":
        return np.asarray(Image.open(io.BytesIO(raw)))
    dtype = {"32FC1": "<f4", "16UC1": "<u2"}[message["encoding"]]
    return np.frombuffer(raw, dtype=dtype).reshape(int(message["height"]),
                                                   int(message["width"]))
