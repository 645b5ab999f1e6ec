"""JSON Schemas (draft 2020-12) of the recorder's own channels, stored in every recording.

Each names the fields its messages hold, with their types, so that Foxglove's message paths
(``/step.visibility``, ``/bt/tick.root``) and any validator read a trial without staxbt. Every
message also carries ``tick`` (the ticks recorded before it) and ``t`` (seconds since the
trial began), which :data:`COMMON` adds.
"""

from __future__ import annotations

from typing import Any

_NUM = {"type": "number"}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}
_OPT_NUM = {"type": ["number", "null"]}
_OPT_INT = {"type": ["integer", "null"]}
_OPT_STR = {"type": ["string", "null"]}
_VEC3 = {"type": "array", "items": _NUM, "minItems": 3, "maxItems": 3}
_STATUS = {"enum": ["SUCCESS", "FAILURE", "RUNNING", "INVALID"]}
_ANY: dict[str, Any] = {}  # a blackboard value's summary: any JSON value

COMMON = {"tick": _INT, "t": _NUM}


def _object(properties: dict[str, Any], *, optional: tuple[str, ...] = (),
            open_: bool = False) -> dict[str, Any]:
    return {"type": "object", "properties": properties,
            "required": [k for k in properties if k not in optional],
            "additionalProperties": open_}


ACTION = {"type": ["object", "null"], "properties": {
    "kind": _STR, "object_id": _STR, "dx": _NUM, "dy": _NUM, "dz": _NUM, "support": _STR,
    "lift_z": _NUM, "place_z": _NUM, "q": _VEC3,
    "columns": {"type": ["array", "null"], "items": _INT, "minItems": 2, "maxItems": 2},
    "text": _STR}, "required": ["kind", "object_id", "dx", "dy", "dz", "support", "lift_z",
                                "place_z", "q", "columns", "text"],
    "additionalProperties": False}
_DETAILS = {"type": "array", "items": {"type": "array", "items": _STR, "minItems": 2,
                                       "maxItems": 2}}
_PER_RATIO = {"type": "object", "additionalProperties": {"type": "array", "items": _NUM}}


def _message(title: str, properties: dict[str, Any], **kw: Any) -> dict[str, Any]:
    schema = _object({**COMMON, **properties}, **kw)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
            **schema}


SCHEMAS: dict[str, dict[str, Any]] = {
    "staxbt.TrialStart": _message("What the trial was", {
        "scene": _STR, "seed": _OPT_INT, "robot": _STR, "policy": _OPT_STR, "tree_file": _STR,
        "tree_xml": _STR, "horizon": _INT, "threshold": _NUM, "config": {"type": "object"},
        "tree": {"type": "array", "items": _object({
            "id": _STR, "name": _STR, "type": _STR, "depth": _INT, "line": _OPT_INT})}},
        open_=True),  # a caller's meta (run_tree_trial's ``meta``) may add fields
    "staxbt.TrialEnd": _message("How the trial ended", {
        "verdict": {"enum": ["success", "failure"]}, "steps": _INT, "failure": _STR,
        "ticks": _INT, "wall_s": _NUM, "interrupted": _BOOL, "fault": _STR}),
    "staxbt.Tick": _message("Each node's status in one tick", {
        "root": _STATUS, "nodes": {"type": "array", "items": _object({
            "id": _STR, "uid": _INT, "order": _INT, "pre": _OPT_STR, "name": _STR,
            "type": _STR, "status": _STATUS, "feedback": _STR, "line": _OPT_INT,
            "path": _OPT_STR})},
        "after": {"type": "object", "additionalProperties": _STATUS},
        "blackboard": {"type": "object", "additionalProperties": _ANY}}),
    "staxbt.CameraInfo": _message("The observation's camera and labels", {
        "width": _INT, "height": _INT, "fx": _NUM, "fy": _NUM, "cx": _NUM, "cy": _NUM,
        "position": _VEC3,
        "rotation": {"type": ["array", "null"], "items": _VEC3, "minItems": 3, "maxItems": 3},
        "labels": {"type": "object", "additionalProperties": _STR},
        "target_label": _OPT_INT, "target_pixels_alone": _OPT_NUM}),
    "staxbt.Belief": _message("What perception made of the observation", {
        "step": _INT, "visibility": _NUM, "target_ratio": _NUM, "occupancy": _PER_RATIO,
        "history": _PER_RATIO, "objects": {"type": "array", "items": _object({
            "id": _STR, "label": _INT, "shape": _STR,
            "support": {"type": ["string", "integer", "null"]},
            "columns": {"type": "array", "items": _INT, "minItems": 2, "maxItems": 2}})}}),
    "staxbt.Ranking": _message("A policy's ranked actions (the first 30)", {
        "count": _INT, "actions": {"type": "array", "items": ACTION}}),
    "staxbt.MotionPlan": _message("A planned motion", {
        "action": ACTION, "duration": _NUM,
        "segments": {"type": ["array", "null"], "items": _object({
            "name": _STR, "start": {"type": "array", "items": _NUM},
            "end": {"type": "array", "items": _NUM}})}}),
    "staxbt.Step": _message("One executed step", {
        "step": _INT, "action": _STR, "outcome": _STR, "visibility": _NUM, "decision_s": _NUM,
        "wall_s": _NUM, "action_detail": ACTION, "outcome_reason": _STR,
        "outcome_details": _DETAILS}, optional=("outcome_reason", "outcome_details")),
    "staxbt.Outcome": _message("The robot's outcome of planning or executing an action", {
        "action": ACTION, "status": _STR, "reason": _STR, "segment": _OPT_STR,
        "details": _DETAILS}),
}
