"""Recordings in Foxglove's schemas: a recorded trial decodes through the schema libraries
(mcap-protobuf-support's decoder for the protobuf channels, jsonschema for the JSON ones, never
staxbt's reader), and what it shows is the trial: one entity per believed and per true object,
the occupancy grid of P_t, the camera where it was, its calibration, every arm link on sim."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer
from PIL import Image

from staxbt.bt import foxglove
from staxbt.bt.recorder import (
    FOXGLOVE_TOPICS,
    JSON_TOPICS,
    decode_image,
    read_recording,
    write_recording,
)
from staxbt.bt.schemas import SCHEMAS
from staxbt.bt.trial import run_tree_trial
from staxbt.config import DEFAULT
from staxbt.motion.tool import DEFAULT_TOOL
from staxbt.perception.belief import perceive
from staxbt.perception.occupancy import pose_grid
from staxbt.robots.foss import FossRobot
from staxbt.world.scene import Scene

from foxglove_decode import decode_all, matrix, transforms
from helpers import box, generated, make_state, target_at

LAYOUT = Path(__file__).resolve().parent.parent / "foxglove" / "staxbt.json"


def _rgba(c) -> tuple:
    return (round(c.r, 6), round(c.g, 6), round(c.b, 6), round(c.a, 6))


def _cells(grid) -> dict[str, np.ndarray]:
    """A foxglove.Grid's fields as (rows, columns) arrays, read from its own field table."""
    types = {7: "<f4", 1: "u1"}  # PackedElementField FLOAT32, UINT8
    dtype = np.dtype({"names": [f.name for f in grid.fields],
                      "formats": [types[f.type] for f in grid.fields],
                      "offsets": [f.offset for f in grid.fields], "itemsize": grid.cell_stride})
    assert grid.row_stride == grid.cell_stride * grid.column_count
    cells = np.frombuffer(grid.data, dtype=dtype).reshape(-1, grid.column_count)
    return {name: cells[name] for name in dtype.names}


# --- a foss trial -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def foss_trial(tmp_path_factory):
    scene = generated(8, 1, 5)[0]
    path = tmp_path_factory.mktemp("foss") / "trial.mcap"
    robot = FossRobot(DEFAULT, scene)
    result = run_tree_trial(robot, DEFAULT, scene, horizon=16, seed=scene.seed, record=path)
    first = perceive(FossRobot(DEFAULT, scene).observe(), DEFAULT)  # the trial's first look
    messages, channels = decode_all(path)
    return scene, robot, result, first, messages, channels, path


def test_every_topic_is_in_its_official_schema(foss_trial):
    *_, messages, channels, _ = foss_trial
    for topic, cls in FOXGLOVE_TOPICS.items():
        if topic.startswith("/camera/depth_raw"):
            continue  # only a camera model or a redrawn frame delivers a raw depth
        assert channels[topic] == ("protobuf", "protobuf", cls.DESCRIPTOR.full_name), topic
        assert all(type(m).DESCRIPTOR.full_name == cls.DESCRIPTOR.full_name
                   for m in messages[topic])
    for topic, name in JSON_TOPICS.items():
        assert channels[topic] == ("json", "jsonschema", name), topic


def test_the_scene_has_an_entity_per_believed_and_per_true_object(foss_trial):
    scene, robot, result, _, messages, *_ = foss_trial
    beliefs = messages["/belief"]
    scenes = messages["/scene"]
    assert len(scenes) == len(beliefs) + 1  # the truth at the start, then one per look
    true_ids = {o.id for o in scene.state.all_objects()}
    for update, belief in zip(scenes[1:], beliefs, strict=True):
        assert [d.type for d in update.deletions] == [1]  # ALL: the last scene replaced
        by_role: dict[str, list] = {}
        for entity in update.entities:
            by_role.setdefault(entity.id.split("/")[0], []).append(entity)
        believed = [e for e in by_role["belief"] if e.id != "belief/target"]
        assert sorted(e.id for e in believed) == sorted(f"belief/{o['id']}"
                                                        for o in belief["objects"])
        assert {e.id.removeprefix("truth/") for e in by_role["truth"]} == true_ids
        assert len(by_role["shelf"]) == 1 and len(by_role["shelf"][0].cubes) >= 5
        belief_colors = {_rgba(p.color) for e in believed for p in [*e.cubes, *e.cylinders]}
        truth_colors = {_rgba(p.color) for e in by_role["truth"]
                        for p in [*e.cubes, *e.cylinders]}
        assert belief_colors and truth_colors and not belief_colors & truth_colors
        for entity in [*believed, *by_role["truth"]]:
            assert entity.frame_id == "shelf" and entity.texts  # its id written above it
    # The last scene's truth is the shelf as the trial left it.
    final = robot.true_state()
    for entity in scenes[-1].entities:
        if entity.id.startswith("truth/"):
            obj = final.get(entity.id.removeprefix("truth/"))
            (solid,) = [*entity.cubes, *entity.cylinders]
            p = obj.prism
            centre = ((p.x0 + p.x1) / 2, (p.y0 + p.y1) / 2, (p.z0 + p.z1) / 2)
            assert np.allclose([solid.pose.position.x, solid.pose.position.y,
                                solid.pose.position.z], centre)
            assert np.allclose([solid.size.x, solid.size.y, solid.size.z],
                               [p.x1 - p.x0, p.y1 - p.y0, p.z1 - p.z0])
    assert result.steps >= 1


def test_the_floor_grid_is_the_occupancy_distribution(foss_trial):
    *_, first, messages, _, _ = foss_trial
    grids = messages["/occupancy"]
    assert len(grids) == len(messages["/belief"])
    grid = grids[0]
    cells = _cells(grid)
    possible = first.occupancy[first.target_ratio].possible
    assert cells["probability"].shape == possible.shape
    # Uniform over the poses P_t is made of, nothing elsewhere: it sums to one.
    assert np.isclose(cells["probability"].sum(), 1.0, atol=1e-5)
    assert np.array_equal(cells["probability"] > 0, possible)
    assert np.allclose(cells["probability"][possible], 1.0 / possible.sum())
    # Coloured by the probability: the empty poses dark and nearly clear, the others not.
    rgba = np.stack([cells[c] for c in ("red", "green", "blue", "alpha")], axis=-1)
    assert np.array_equal(rgba, foxglove.cell_colors(cells["probability"].astype(float)))
    assert (rgba[~possible] == foxglove.GRID_EMPTY).all()
    assert (rgba[possible][:, 3] > foxglove.GRID_EMPTY[3]).all()
    # On the floor, the cells centred on the pose grid.
    xs = grid.pose.position.x + grid.cell_size.x * (np.arange(grid.column_count) + 0.5)
    assert np.allclose(xs, pose_grid(DEFAULT)[0]) and grid.frame_id == "shelf"


def test_the_camera_is_where_it_was_and_calibrated(foss_trial):
    *_, first, messages, _, _ = foss_trial
    cam = first.observation.camera
    camera_tf = [t for t in transforms(messages) if t.child_frame_id == "camera"]
    assert len(camera_tf) == len(messages["/camera/rgb"])  # one per look
    assert camera_tf[0].parent_frame_id == "shelf"
    assert np.allclose(matrix(camera_tf[0]), cam.extrinsics, atol=1e-9)
    calibration = messages["/camera/calibration"][0]
    assert (calibration.width, calibration.height) == (cam.width, cam.height)
    k = np.reshape(calibration.K, (3, 3))
    # Pixel centres at whole numbers in Foxglove, at half ones in staxbt.
    assert np.allclose(k, cam.intrinsics - [[0, 0, 0.5], [0, 0, 0.5], [0, 0, 0]])
    assert np.allclose(np.reshape(calibration.P, (3, 4))[:, :3], k)
    # A point seen by the camera lands where Foxglove's pinhole model puts it.
    point = np.array([0.05, -0.1, 0.12])
    u, v, _ = cam.project(point[None])
    local = np.linalg.inv(matrix(camera_tf[0])) @ [*point, 1.0]
    projected = k @ local[:3] / local[2]
    assert np.allclose(projected[:2], [u[0] - 0.5, v[0] - 0.5])
    frames = {m.frame_id for topic in ("/camera/rgb", "/camera/depth", "/camera/segmentation",
                                       "/camera/calibration") for m in messages[topic]}
    assert frames == {"camera"}


def test_the_images_decode_as_perception_saw_them(foss_trial):
    *_, first, messages, _, _ = foss_trial
    obs = first.observation
    rgb = np.asarray(Image.open(io.BytesIO(messages["/camera/rgb"][0].data)))
    assert messages["/camera/rgb"][0].format == "png" and np.array_equal(rgb, obs.rgb)
    depth = messages["/camera/depth"][0]
    assert (depth.encoding, depth.width, depth.height, depth.step) == \
        ("32FC1", obs.camera.width, obs.camera.height, 4 * obs.camera.width)
    assert np.array_equal(np.frombuffer(depth.data, "<f4").reshape(depth.height, depth.width),
                          obs.depth)
    seg = messages["/camera/segmentation"][0]
    assert seg.encoding == "16UC1" and np.array_equal(
        np.frombuffer(seg.data, "<u2").reshape(seg.height, seg.width), obs.segmentation)


def test_the_tool_frame_follows_the_executed_move(foss_trial):
    _, robot, _, _, messages, _, _ = foss_trial
    tools = [t for t in transforms(messages) if t.child_frame_id == "tool"]
    assert tools and np.allclose(matrix(tools[-1]), robot.frames()["tool"])
    action, outcome = next((a, o) for a, o in reversed(robot.history) if o.executed)
    assert outcome.status == "done"
    assert np.allclose(matrix(tools[-1])[:3, 3],
                       np.add(action.q, (action.dx, action.dy, action.dz)))


def test_a_recovered_copy_keeps_every_schema_and_encoding(foss_trial, tmp_path):
    *_, messages, channels, path = foss_trial
    copy = tmp_path / "copy.mcap"
    assert write_recording(read_recording(path), copy) == sum(len(v) for v in messages.values())
    again, again_channels = decode_all(copy)
    assert again_channels == channels
    assert {t: len(v) for t, v in again.items()} == {t: len(v) for t, v in messages.items()}
    # Byte for byte (the two files' decoders build classes of their own).
    assert [m.SerializeToString() for m in again["/scene"]] == \
        [m.SerializeToString() for m in messages["/scene"]]


def test_recordings_with_json_images_still_read(tmp_path):
    """A recording made before the Foxglove schemas: JSON images, base64 pixels."""
    import base64

    path = tmp_path / "old.mcap"
    pixels = np.arange(12, dtype="<f4").reshape(3, 4)
    with path.open("wb") as handle:
        writer = Writer(handle)
        writer.start(profile="staxbt", library="staxbt")
        schema = writer.register_schema("staxbt.TrialStart", "jsonschema", b"{}")
        image = writer.register_schema("foxglove.RawImage", "jsonschema", b"{}")
        start = writer.register_channel("/trial/start", "json", schema)
        depth = writer.register_channel("/camera/depth", "json", image)
        writer.add_message(start, 0, json.dumps({"tick": 0, "t": 0.0}).encode(), 0)
        writer.add_message(depth, 1, json.dumps({
            "width": 4, "height": 3, "encoding": "32FC1", "step": 16,
            "data": base64.b64encode(pixels.tobytes()).decode()}).encode(), 1)
        writer.finish()
    rec = read_recording(path)
    assert np.array_equal(decode_image(rec.topic("/camera/depth")[0]), pixels)


# --- sim: the arm ------------------------------------------------------------------------------


def test_on_sim_every_arm_link_has_its_transform(tmp_path):
    from staxbt.robots.sim import SimRobot

    scene = Scene(make_state([box("wall", (0.14, 0.06, 0.16), (0.0, 0.1, 0.0))],
                             target=target_at(0.0, -0.1)), seed=1)
    robot = SimRobot(DEFAULT, scene)
    links = [link.name for link in robot.world.arm.get_links()]
    path = tmp_path / "sim.mcap"
    result = run_tree_trial(robot, DEFAULT, scene, horizon=4, seed=1, record=path)
    assert result.steps >= 1
    messages, _ = decode_all(path)
    last: dict[str, np.ndarray] = {}
    sent: dict[str, int] = {}
    for t in transforms(messages):
        assert t.parent_frame_id == "shelf"
        last[t.child_frame_id] = matrix(t)
        sent[t.child_frame_id] = sent.get(t.child_frame_id, 0) + 1
    assert set(last) == {*links, "tool", "camera"}
    assert sent["wrist_roll_link"] > 2  # the arm moved tick by tick, and was recorded so
    # Where the trial left the arm: its forward kinematics at the final joints.
    fk = robot.stations.arms[robot.station].link_poses(robot.q)
    for name in links:
        assert np.allclose(last[name], fk[name], atol=1e-4), name
    assert np.allclose(last["tool"], robot.tool_pose(), atol=1e-4)
    assert np.allclose(last["tcp"][:3, 3], last["tool"][:3, 3], atol=5e-3)
    in_gripper = np.linalg.inv(last["gripper_link"]) @ last["tcp"]  # the URDF's tool mount
    assert np.allclose(in_gripper[:3, 3], DEFAULT_TOOL.tcp_in_gripper, atol=1e-5)
    scenes = messages["/scene"]
    truth = [e for e in scenes[-1].entities if e.id.startswith("truth/")]
    assert len(truth) == len(list(robot.true_state().all_objects()))


# --- the layout -------------------------------------------------------------------------------


def _panels(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _panels(node["first"]) + _panels(node["second"])


def test_the_layout_opens_a_trial_with_its_panels():
    layout = json.loads(LAYOUT.read_text())
    assert set(layout) >= {"configById", "layout", "globalVariables", "playbackConfig"}
    panels = _panels(layout["layout"])
    assert sorted(panels) == sorted(layout["configById"])  # every panel placed, none missing
    kinds = {p.split("!")[0] for p in panels}
    assert kinds >= {"3D", "Image", "Plot", "StateTransitions"}
    config = layout["configById"]
    three_d = config["3D!scene"]
    assert three_d["followTf"] == foxglove.ROOT
    assert {"/scene", "/occupancy"} <= set(three_d["topics"])
    assert three_d["topics"]["/occupancy"]["colorMode"] == "rgba-fields"
    topics = {*FOXGLOVE_TOPICS, *JSON_TOPICS}
    for key, panel in config.items():
        if key.startswith("Image!"):
            assert panel["imageMode"]["imageTopic"] in FOXGLOVE_TOPICS
            assert panel["imageMode"]["calibrationTopic"] == "/camera/calibration"
        for path in panel.get("paths", []):
            topic, field = path["value"].split(".", 1)
            assert topic in topics
            assert field in SCHEMAS[JSON_TOPICS[topic]]["properties"]  # a field it holds
