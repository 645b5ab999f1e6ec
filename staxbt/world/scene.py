"""Scene files: JSON (one scene) or JSON Lines (one scene per line), format ``staxbt.scene/1``.

A scene holds the shelf dimensions, the occluding objects and the target::

    {"format": "staxbt.scene/1", "seed": 7,
     "shelf": {"width": 0.8, "depth": 0.5, "height": 0.5},
     "objects": [{"id": "box0", "shape": "cuboid", "size": [0.1, 0.08, 0.2],
                  "position": [0.0, 0.1, 0.0], "color": [200, 40, 40], "support": "floor"},
                 {"id": "cyl1", "shape": "cylinder", "radius": 0.03, "height": 0.1,
                  "position": [0.0, 0.1, 0.2], "color": [40, 40, 200], "support": "box0"}],
     "target": {"id": "target", "shape": "cuboid", "size": [0.06, 0.06, 0.06],
                "position": [0.0, -0.1, 0.0], "color": [30, 180, 60], "support": "floor"}}

``position`` is the centre of the bottom face in the shelf frame (metres). Loading checks the
whole file before returning anything: a bad file raises one :class:`SceneError` naming the
file (and line, for JSON Lines), the object and the rule.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from staxbt.config import LIMITS, ShelfConfig
from staxbt.world.objects import FLOOR, SHAPES, ShelfObject
from staxbt.world.state import ShelfState

FORMAT = "staxbt.scene/1"


class SceneError(ValueError):
    """A scene file cannot be used; the message says where and why."""


@dataclass(frozen=True)
class Scene:
    """A validated shelf state plus where it came from."""

    state: ShelfState
    seed: int | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_objects(self) -> int:
        return len(self.state.objects)


# --- writing -------------------------------------------------------------------------------


def _object_to_json(obj: ShelfObject, support: str) -> dict[str, Any]:
    out: dict[str, Any] = {"id": obj.id, "shape": obj.shape}
    if obj.shape == "cylinder":
        out["radius"] = obj.radius
        out["height"] = obj.height
    else:
        out["size"] = list(obj.size)
    out["position"] = list(obj.position)
    out["color"] = list(obj.color)
    out["support"] = support
    return out


def scene_to_json(scene: Scene) -> dict[str, Any]:
    state = scene.state
    data: dict[str, Any] = {"format": FORMAT}
    if scene.seed is not None:
        data["seed"] = scene.seed
    data.update(scene.meta)
    data["shelf"] = {"width": state.shelf.width, "depth": state.shelf.depth,
                     "height": state.shelf.height}
    data["objects"] = [_object_to_json(o, state.support[o.id]) for o in state.objects]
    data["target"] = _object_to_json(state.target, state.support[state.target.id])
    return data


def dumps(scene: Scene) -> str:
    """One line of canonical JSON: the same scene always gives the same bytes."""
    return json.dumps(scene_to_json(scene), separators=(",", ":"))


def save_scenes(path: str | Path, scenes: list[Scene]) -> None:
    """Write ``.jsonl`` (one scene per line) or, for a single scene, ``.json``."""
    path = Path(path)
    if path.suffix == ".json":
        if len(scenes) != 1:
            raise SceneError(f"{path}: a .json file holds one scene; use .jsonl for {len(scenes)}")
        path.write_text(json.dumps(scene_to_json(scenes[0]), indent=1) + "\n")
        return
    path.write_text("".join(dumps(s) + "\n" for s in scenes))


# --- reading -------------------------------------------------------------------------------


def load_scenes(path: str | Path, shelf_defaults: ShelfConfig | None = None) -> list[Scene]:
    """Read and validate every scene of a .json or .jsonl file (all or nothing)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > LIMITS.scene_file_bytes:
            raise SceneError(f"{path}: {size} bytes is larger than a scene file may be "
                             f"({LIMITS.scene_file_bytes // 2**20} MiB)")
        data = path.read_bytes()
    except OSError as exc:
        raise SceneError(f"{path}: cannot read: {exc.strerror}") from None
    defaults = shelf_defaults or ShelfConfig()
    if path.suffix == ".json":
        return [_parse_scene(_utf8(data, f"{path}"), f"{path}", defaults)]
    scenes = []
    for number, line in enumerate(data.splitlines(), start=1):
        if line.strip():
            where = f"{path}:{number}"
            scenes.append(_parse_scene(_utf8(line, where), where, defaults))
    if not scenes:
        raise SceneError(f"{path}: holds no scene")
    return scenes


def load_scene(path: str | Path, index: int = 0,
               shelf_defaults: ShelfConfig | None = None) -> Scene:
    scenes = load_scenes(path, shelf_defaults)
    if not 0 <= index < len(scenes):
        raise SceneError(f"{path}: --index {index} is out of range: the file holds "
                         f"{len(scenes)} scene(s), indices 0..{len(scenes) - 1}")
    return scenes[index]


def parse_scene(text: str, where: str = "scene",
                shelf_defaults: ShelfConfig | None = None) -> Scene:
    return _parse_scene(text, where, shelf_defaults or ShelfConfig())


def _utf8(data: bytes, where: str) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(f"{where}: not UTF-8 text (byte {exc.start} is 0x{data[exc.start]:02x}):"
                         " a scene file is JSON") from None


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    keys = [k for k, _ in pairs]
    twice = next((k for k in keys if keys.count(k) > 1), None)
    if twice is not None:
        raise SceneError(f"the key {twice!r} appears twice in one object")
    return dict(pairs)


def _parse_scene(text: str, where: str, defaults: ShelfConfig) -> Scene:
    try:
        data = json.loads(text, object_pairs_hook=_unique_keys)
    except RecursionError:
        raise SceneError(f"{where}: JSON nested too deeply to be a scene") from None
    except json.JSONDecodeError as exc:
        raise SceneError(f"{where}: malformed JSON at line {exc.lineno} column {exc.colno}: "
                         f"{exc.msg}") from None
    except SceneError as exc:
        raise SceneError(f"{where}: {exc}") from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        raise SceneError(f"{where}: a value JSON cannot hold here: {exc}") from None
    if not isinstance(data, dict):
        raise SceneError(f"{where}: a scene must be a JSON object")
    fmt = data.get("format")
    if fmt != FORMAT:
        raise SceneError(f"{where}: unknown format {fmt!r}: this version of staxbt reads "
                         f"{FORMAT!r}")
    shelf = _parse_shelf(data.get("shelf"), where, defaults)
    objects_data = data.get("objects")
    if not isinstance(objects_data, list):
        raise SceneError(f"{where}: field 'objects' must be a list of objects")
    if not objects_data:
        raise SceneError(f"{where}: field 'objects' is empty: a search needs at least one "
                         "occluding object")
    if "target" not in data:
        raise SceneError(f"{where}: missing field 'target'")
    objects, support = [], {}
    for i, item in enumerate(objects_data):
        obj, sup = _parse_object(item, f"{where}: objects[{i}]")
        objects.append(obj)
        support[obj.id] = sup
    target, target_support = _parse_object(data["target"], f"{where}: target")
    support[target.id] = target_support
    _check_ids(objects, target, where)
    state = ShelfState(shelf, tuple(objects), target, support)
    problems = state.violations()
    if problems:
        more = f" (and {len(problems) - 1} more problem(s))" if len(problems) > 1 else ""
        raise SceneError(f"{where}: {problems[0]}{more}")
    seed = data.get("seed")
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool)
                             or not 0 <= seed < 2**64):
        raise SceneError(f"{where}: field 'seed' must be an integer in [0, 2^64), got "
                         f"{str(seed)[:24]}")
    meta = {k: v for k, v in data.items()
            if k not in ("format", "seed", "shelf", "objects", "target")}
    return Scene(state, seed, meta)


def _parse_shelf(data: Any, where: str, defaults: ShelfConfig) -> ShelfConfig:
    if data is None:
        raise SceneError(f"{where}: missing field 'shelf'")
    if not isinstance(data, dict):
        raise SceneError(f"{where}: field 'shelf' must be an object")
    values = {}
    for key in ("width", "depth", "height"):
        if key not in data:
            raise SceneError(f"{where}: shelf: missing field {key!r}")
        values[key] = _number(data[key], f"{where}: shelf.{key}", positive=True)
    return replace(defaults, **values)


def _parse_object(data: Any, where: str) -> tuple[ShelfObject, str]:
    if not isinstance(data, dict):
        raise SceneError(f"{where}: must be a JSON object")
    for key in ("id", "shape", "position", "color", "support"):
        if key not in data:
            label = f" {data['id']!r}" if isinstance(data.get("id"), str) else ""
            raise SceneError(f"{where}{label}: missing field {key!r}")
    oid = data["id"]
    if not isinstance(oid, str) or not oid or oid == FLOOR:
        raise SceneError(f"{where}: 'id' must be a non-empty string other than 'floor'")
    where = f"{where} {oid!r}"
    shape = data["shape"]
    if shape not in SHAPES:
        raise SceneError(f"{where}: 'shape' must be one of {list(SHAPES)}, got {shape!r}")
    position = _vector(data["position"], 3, f"{where}: position")
    color = _color(data["color"], f"{where}: color")
    support = data["support"]
    if not isinstance(support, str) or not support:
        raise SceneError(f"{where}: 'support' must be 'floor' or the id of the object beneath")
    if shape == "cylinder":
        for key in ("radius", "height"):
            if key not in data:
                raise SceneError(f"{where}: a cylinder needs field {key!r}")
        radius = _number(data["radius"], f"{where}: radius", positive=True)
        height = _number(data["height"], f"{where}: height", positive=True)
        return ShelfObject.make_cylinder(oid, radius, height, position, color), support
    if "size" not in data:
        raise SceneError(f"{where}: a cuboid needs field 'size' = [w, d, h]")
    size = _vector(data["size"], 3, f"{where}: size")
    if min(size) < LIMITS.min_size:
        raise SceneError(f"{where}: size: every dimension must be positive, at least "
                         f"{LIMITS.min_size} m, got {list(size)}")
    return ShelfObject.cuboid(oid, size, position, color), support


def _check_ids(objects: list[ShelfObject], target: ShelfObject, where: str) -> None:
    seen: set[str] = set()
    for obj in [*objects, target]:
        if obj.id in seen:
            raise SceneError(f"{where}: object {obj.id!r}: unique ids: the id is used twice")
        seen.add(obj.id)


def _number(value: Any, where: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SceneError(f"{where}: must be a finite number, got {str(value)[:24]}")
    if abs(value) > LIMITS.length:
        raise SceneError(f"{where}: {value!r} m is beyond any shelf (at most {LIMITS.length} m)")
    if positive and value < LIMITS.min_size:
        raise SceneError(f"{where}: must be positive, at least {LIMITS.min_size} m (the "
                         f"scene's resolution), got {value!r}")
    return float(value)


def _vector(value: Any, n: int, where: str) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != n:
        raise SceneError(f"{where}: must be a list of {n} numbers, got {value!r}")
    return tuple(_number(v, where) for v in value)


def _color(value: Any, where: str) -> tuple[int, int, int]:
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255
                       for c in value)):
        raise SceneError(f"{where}: must be [r, g, b] with integers 0-255, got {value!r}")
    return tuple(value)
