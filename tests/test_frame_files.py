"""``scene belief --rgb --depth --intrinsics --camera-pose``: a frame saved from a real camera.

The frames are the project's own renderings written as a user's camera would save them (RGB
PNG in OpenCV's BGR order, depth as 16-bit millimetres or float metres), with intrinsics and
pose files in each accepted format; every bad file is refused with exit status 2, one line
naming the problem, and no picture written.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
import tomli_w
from PIL import Image
from scipy.spatial.transform import Rotation

from staxbt.actions.overlay import overlay_size
from staxbt.config import DEFAULT
from staxbt.perception.belief import perceive
from staxbt.render.camera import Camera, tilted
from staxbt.render.frame_files import load_frame
from staxbt.render.observation import observe_state, without_segmentation
from staxbt.render.renderer import visibility_for
from staxbt.scene import main
from staxbt.world.generate import generate_scene

W, H = 320, 240
POSITION = (0.0, 1.15, 0.55)
TILT = 17.0
INTRINSICS = {"width": W, "height": H, "fx": 277.0, "fy": 277.0, "cx": 160.0, "cy": 120.0}
K = [277.0, 0.0, 160.0, 0.0, 277.0, 120.0, 0.0, 0.0, 1.0]
REAL = DEFAULT.with_overrides(perception={"segmentation": "rgbd"}, sensor={"model": "carmine"})


def _scene():
    return generate_scene(10, 3, DEFAULT, visibility_for(DEFAULT))


def _tilted_camera() -> Camera:
    return Camera(W, H, 277.0, 277.0, 160.0, 120.0, POSITION, tilted(TILT))


def _quaternion(r: np.ndarray) -> list[float]:
    return [float(v) for v in Rotation.from_matrix(r).as_quat()]  # (x, y, z, w)


def _yaml(data, indent: str = "") -> str:
    """Block-style YAML of a table of numbers, strings, lists and tables (PyYAML is only
    needed to read it)."""
    lines = []
    for key, value in data.items():
        if isinstance(value, dict):
            lines.append(f"{indent}{key}:\n{_yaml(value, indent + '  ')}")
        else:
            lines.append(f"{indent}{key}: {json.dumps(value)}\n")
    return "".join(lines)


def _write_rgb(path: Path, rgb: np.ndarray) -> Path:
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return path


def _write_mm(path: Path, depth: np.ndarray) -> Path:
    assert cv2.imwrite(str(path), np.round(np.nan_to_num(depth) * 1000).astype(np.uint16))
    return path


def _write(path: Path, data) -> Path:
    if path.suffix == ".json":
        path.write_text(json.dumps(data))
    elif path.suffix == ".toml":
        path.write_text(tomli_w.dumps(data))
    else:
        path.write_text(_yaml(data))
    return path


@pytest.fixture(scope="module")
def frame(tmp_path_factory) -> dict[str, Path]:
    """Good files of one tilted frame (the Fetch head camera's pose), in every format."""
    d = tmp_path_factory.mktemp("frame")
    obs = observe_state(_scene().state, _tilted_camera())
    depth = obs.depth.astype(np.float32)
    files = {"rgb.png": _write_rgb(d / "rgb.png", obs.rgb),
             "rgb.jpg": _write_rgb(d / "rgb.jpg", obs.rgb),
             "depth.png": _write_mm(d / "depth.png", depth)}
    rgba = np.concatenate([obs.rgb[..., ::-1], np.full((H, W, 1), 255, np.uint8)], axis=2)
    cv2.imwrite(str(d / "rgba.png"), rgba)
    files["rgba.png"] = d / "rgba.png"
    cv2.imwrite(str(d / "depth.tiff"), depth)
    files["depth.tiff"] = d / "depth.tiff"
    np.save(d / "depth.npy", depth)
    files["depth.npy"] = d / "depth.npy"
    files["intrinsics.json"] = _write(d / "intrinsics.json", INTRINSICS)
    files["intrinsics.toml"] = _write(d / "intrinsics.toml", INTRINSICS)
    files["intrinsics.yaml"] = _write(d / "intrinsics.yaml", INTRINSICS)
    files["camera_info.yaml"] = _write(d / "camera_info.yaml", {  # ROS 2's topic echo
        "header": {"frame_id": "camera_color_optical_frame"}, "height": H, "width": W,
        "distortion_model": "plumb_bob", "d": [0.0] * 5, "k": K})
    (d / "camera_info.yaml").write_text((d / "camera_info.yaml").read_text() + "---\n")
    files["camera_info_ros1.json"] = _write(d / "camera_info_ros1.json",
                                            {"width": W, "height": H, "K": K})
    files["calibration.yaml"] = _write(d / "calibration.yaml", {  # camera_calibration's
        "image_width": W, "image_height": H, "camera_name": "head_camera",
        "camera_matrix": {"rows": 3, "cols": 3, "data": K}})
    rotation = np.array(tilted(TILT))
    files["pose.json"] = _write(d / "pose.json", {"position": list(POSITION), "tilt": TILT})
    files["pose.yaml"] = _write(d / "pose.yaml", {"position": list(POSITION),
                                                  "quaternion": _quaternion(rotation)})
    files["pose.toml"] = _write(d / "pose.toml", {"position": list(POSITION),
                                                  "rotation": rotation.tolist()})
    files["pose_ros.yaml"] = _write(d / "pose_ros.yaml", {  # geometry_msgs/Pose's spelling
        "position": dict(zip("xyz", POSITION, strict=True)),
        "orientation": dict(zip("xyzw", _quaternion(rotation), strict=True))})
    return files


def _argv(files: dict[str, Path], out: Path, rgb="rgb.png", depth="depth.png",
          intrinsics="intrinsics.json", pose="pose.json") -> list[str]:
    def path(name: str | Path) -> str:
        return str(name if isinstance(name, Path) else files[name])

    return ["belief", "--rgb", path(rgb), "--depth", path(depth), "--intrinsics",
            path(intrinsics), "--camera-pose", path(pose), "--out", str(out), "--scale", "1"]


@pytest.mark.parametrize(("rgb", "depth", "intrinsics", "pose", "extra"), [
    ("rgb.png", "depth.png", "intrinsics.json", "pose.json", []),
    ("rgb.jpg", "depth.tiff", "intrinsics.toml", "pose.yaml", []),
    ("rgba.png", "depth.npy", "intrinsics.yaml", "pose.toml", ["--sensor", "l515"]),
    ("rgb.png", "depth.png", "camera_info.yaml", "pose_ros.yaml", ["--depth-scale", "0.001"]),
    ("rgb.png", "depth.npy", "camera_info_ros1.json", "pose.json", []),
    ("rgb.png", "depth.png", "calibration.yaml", "pose.yaml", []),
])
def test_saved_frames_in_every_format_are_perceived(frame, tmp_path, capsys, rgb, depth,
                                                    intrinsics, pose, extra):
    out = tmp_path / "belief.png"
    assert main([*_argv(frame, out, rgb, depth, intrinsics, pose), *extra]) == 0
    text = capsys.readouterr().out
    assert f"frame {W}x{H}" in text and "drawn into the level view" in text
    assert "object(s) seen" in text and "target visibility estimate" in text
    picture = np.asarray(Image.open(out))
    width, height = overlay_size(320, 240, scale=1, titled=True)
    assert picture.shape == (height, width, 3)  # the overlay of the level view


def test_a_saved_level_frame_is_perceived_as_the_frame_in_memory(tmp_path):
    camera = Camera.from_config(DEFAULT.camera)
    obs = without_segmentation(observe_state(_scene().state, camera))
    rgb = _write_rgb(tmp_path / "rgb.png", obs.rgb)
    np.save(tmp_path / "depth.npy", obs.depth)
    _write_mm(tmp_path / "depth.png", obs.depth)
    # OpenCV's principal point: staxbt's less half a pixel (pixel centres at whole numbers).
    intrinsics = _write(tmp_path / "i.json", {"width": camera.width, "height": camera.height,
                                              "fx": camera.fx, "fy": camera.fy,
                                              "cx": camera.cx - 0.5, "cy": camera.cy - 0.5})
    pose = _write(tmp_path / "p.json", {"position": list(camera.position), "tilt": 0.0})
    loaded = load_frame(rgb, tmp_path / "depth.npy", intrinsics, pose, 0.001)
    assert loaded.camera == camera and loaded.camera.level
    assert np.array_equal(loaded.rgb, obs.rgb)  # BGR on disk, RGB in memory
    assert np.array_equal(loaded.depth, obs.depth)
    assert not loaded.segmentation.any() and loaded.target_label is None
    expected = perceive(obs, REAL)
    assert len(expected.objects) >= 5
    for depth in ("depth.npy", "depth.png"):  # float metres; millimetres
        belief = perceive(load_frame(rgb, tmp_path / depth, intrinsics, pose, 0.001), REAL)
        assert len(belief.objects) == len(expected.objects), depth
        assert belief.target_seen == expected.target_seen


# --- refusals -------------------------------------------------------------------------------

Case = Callable[[dict[str, Path], Path], list[str]]


def _bad_rgb(image: np.ndarray, name: str = "bad.png") -> Case:
    def case(files, d):
        cv2.imwrite(str(d / name), image)
        return _argv(files, d / "out.png", rgb=d / name)
    return case


def _bad_depth(depth: np.ndarray, name: str = "bad.png", scale: str | None = None) -> Case:
    def case(files, d):
        if name.endswith(".npy"):
            np.save(d / name, depth)
        else:
            assert cv2.imwrite(str(d / name), depth)
        extra = ["--depth-scale", scale] if scale else []
        return [*_argv(files, d / "out.png", depth=d / name), *extra]
    return case


def _bad_file(option: str, name: str, content: str | bytes | dict | list) -> Case:
    def case(files, d):
        path = d / name
        if isinstance(content, str):
            path.write_text(content)
        elif isinstance(content, bytes):
            path.write_bytes(content)
        elif path.suffix in (".json", ".toml", ".yaml"):
            _write(path, content)
        return _argv(files, d / "out.png", **{option: path})
    return case


def _intrinsics(**fields) -> dict:
    return {k: v for k, v in {**INTRINSICS, **fields}.items() if v is not None}


def _pose(**fields) -> dict:
    return {k: v for k, v in {"position": list(POSITION), "tilt": TILT, **fields}.items()
            if v is not None}


def _args(*args: str) -> Case:
    return lambda files, d: [a.format(out=d / "out.png", **{k.replace(".", "_"): v
                                                             for k, v in files.items()})
                             for a in args]


def _with(*extra: str) -> Case:
    return lambda files, d: [*_argv(files, d / "out.png"), *extra]


_RGB = np.full((H, W, 3), 120, np.uint8)
_MM = np.full((H, W), 900, np.uint16)
_REFLECTION = (np.array(tilted(TILT)) @ np.diag([1.0, 1.0, -1.0])).tolist()
_SHEARED = (np.array(tilted(TILT)) + np.diag([0.05, 0.0, 0.0])).tolist()
_COLUMN_MAJOR = [277.0, 0.0, 0.0, 0.0, 277.0, 0.0, 160.0, 120.0, 1.0]
_SPARSE = np.zeros((H, W), np.uint16)
_SPARSE[:, :64] = 900  # a fifth of the pixels return depth

BAD: list[tuple[str, Case, str]] = [
    # the command line
    ("no form", _args("belief", "--out", "{out}"), "nothing to perceive"),
    ("both forms", _args("belief", "s.jsonl", "--rgb", "{rgb_png}", "--out", "{out}"),
     "not both"),
    ("missing options", _args("belief", "--rgb", "{rgb_png}", "--depth", "{depth_png}",
                              "--out", "{out}"), "missing --intrinsics, --camera-pose"),
    ("index with a frame", _with("--index", "2"), "--index picks a scene"),
    ("ideal sensor", _with("--sensor", "ideal"), "--sensor must be one of carmine, l515"),
    ("not a png", lambda files, d: _argv(files, d / "out.jpg"), "pictures are written as PNG"),
    ("depth scale 0", _with("--depth-scale", "0"), "--depth-scale must be"),
    ("depth scale 2", _with("--depth-scale", "2"), "--depth-scale must be"),
    ("depth scale nan", _with("--depth-scale", "nan"), "--depth-scale must be"),
    # RGB
    ("rgb missing", lambda files, d: _argv(files, d / "out.png", rgb=d / "none.png"),
     "none.png: no such file"),
    ("rgb grey", _bad_rgb(_RGB[..., 0]), "a grey image"),
    ("rgb 16-bit", _bad_rgb(_RGB.astype(np.uint16) * 256), "16-bit colour"),
    ("rgb not an image", _bad_file("rgb", "bad.png", b"\x89PNG\r\n\x1a\n truncated"),
     "not an image OpenCV can read"),
    ("rgb empty", _bad_file("rgb", "bad.png", b""), "an empty file"),
    ("rgb too large", _bad_rgb(np.zeros((2049, 2049, 3), np.uint8)),
     "2049x2049 pixels; at most 4194304"),
    # depth
    ("depth missing", lambda files, d: _argv(files, d / "out.png", depth=d / "none.png"),
     "none.png: no such file"),
    ("depth 8-bit", _bad_depth(np.full((H, W), 90, np.uint8)), "8-bit depth"),
    ("depth 3 channels", _bad_depth(np.full((H, W, 3), 900, np.uint16)), "3 channels"),
    ("depth other size", _bad_depth(np.full((H // 2, W // 2), 900, np.uint16)),
     "register the depth"),
    ("depth all zero", _bad_depth(np.zeros((H, W), np.uint16)), "no pixel has depth"),
    ("depth all nan", _bad_depth(np.full((H, W), np.nan, np.float32), "bad.npy"),
     "no pixel has depth"),
    ("depth float millimetres", _bad_depth(_MM.astype(np.float32), "bad.tiff"),
     "float depth must be metres, not millimetres"),
    ("depth wrong scale", _bad_depth(_MM, scale="1"), "is --depth-scale the camera's"),
    ("depth too sparse", _bad_depth(_SPARSE), "no usable depth: 20% of the pixels"),
    ("depth npy not numpy", _bad_file("depth", "bad.npy", b"not numpy"),
     "not a NumPy .npy array"),
    ("depth npy 1-D", _bad_depth(np.ones(W, np.float32), "bad.npy"), "depth is an image"),
    # intrinsics
    ("intrinsics missing", lambda files, d: _argv(files, d / "out.png",
                                                  intrinsics=d / "none.json"),
     "none.json: no such file"),
    ("intrinsics fields missing", _bad_file("intrinsics", "i.json",
                                            _intrinsics(fy=None, cx=None)), "missing fy, cx"),
    ("camera info without height", _bad_file("intrinsics", "i.yaml",
                                             {"width": W, "K": K}), "missing height"),
    ("calibration without matrix", _bad_file("intrinsics", "i.yaml",
                                             {"image_width": W, "image_height": H}),
     "missing camera_matrix.data"),
    ("focal length zero", _bad_file("intrinsics", "i.toml", _intrinsics(fx=0.0)),
     "focal lengths must be positive"),
    ("focal length negative", _bad_file("intrinsics", "i.json", _intrinsics(fy=-277.0)),
     "focal lengths must be positive"),
    ("focal length absurd", _bad_file("intrinsics", "i.json", _intrinsics(fx=1.0)),
     "field of view"),
    ("principal point outside", _bad_file("intrinsics", "i.json", _intrinsics(cx=400.0)),
     "principal point (cx, cy) = (400, 120) lies outside"),
    ("intrinsics other size", _bad_file("intrinsics", "i.json",
                                        _intrinsics(width=640, height=480, cx=320, cy=240)),
     "640x480 differ from the images' 320x240"),
    ("K column-major", _bad_file("intrinsics", "i.json", {"width": W, "height": H,
                                                          "K": _COLUMN_MAJOR}),
     "row-major pinhole matrix"),
    ("intrinsics not a number", _bad_file("intrinsics", "i.json", _intrinsics(fx="277")),
     "fx must be a number"),
    ("intrinsics not json", _bad_file("intrinsics", "i.json", '{"width": 320,'), "not JSON"),
    ("intrinsics not toml", _bad_file("intrinsics", "i.toml", "width = = 3"), "not TOML"),
    ("intrinsics not yaml", _bad_file("intrinsics", "i.yaml", "width: [320\n"), "not YAML"),
    ("intrinsics a list", _bad_file("intrinsics", "i.yaml", "- 320\n- 240\n"),
     "must be a table of fields"),
    ("intrinsics not utf-8", _bad_file("intrinsics", "i.json", b"\xff\xfe{}"), "not UTF-8"),
    ("intrinsics unknown suffix", _bad_file("intrinsics", "i.txt", "fx 277"),
     "name the file .json, .toml, .yaml or .yml"),
    # camera pose
    ("pose missing", lambda files, d: _argv(files, d / "out.png", pose=d / "none.json"),
     "none.json: no such file"),
    ("pose without position", _bad_file("pose", "p.json", _pose(position=None)),
     "missing position"),
    ("pose position of 2", _bad_file("pose", "p.json", _pose(position=[0.0, 1.15])),
     "position must be a list of 3 numbers"),
    ("pose without orientation", _bad_file("pose", "p.yaml", _pose(tilt=None)),
     "missing the orientation"),
    ("pose two orientations", _bad_file("pose", "p.json", _pose(quaternion=[0, 0, 0, 1])),
     "give one orientation"),
    ("quaternion not unit", _bad_file("pose", "p.json",
                                      _pose(tilt=None, quaternion=[0.0, 0.0, 0.0, 0.9])),
     "has norm 0.9000, not 1"),
    ("rotation not orthonormal", _bad_file("pose", "p.toml", _pose(tilt=None,
                                                                   rotation=_SHEARED)),
     "is not orthonormal"),
    ("rotation a reflection", _bad_file("pose", "p.json", _pose(tilt=None,
                                                                rotation=_REFLECTION)),
     "a reflection, not a rotation"),
    ("tilt out of range", _bad_file("pose", "p.json", _pose(tilt=95.0)), "tilt must be degrees"),
    ("pose too close", _bad_file("pose", "p.json", _pose(position=[0.0, 0.6, 0.25], tilt=0.0)),
     "cannot see the whole shelf"),
    ("pose looking away", _bad_file("pose", "p.yaml", _pose(position=[0.0, 1.1, 0.25],
                                                            tilt=None,
                                                            quaternion=[0.0, 0.0, 0.0, 1.0])),
     "cannot see the whole shelf"),
]


@pytest.mark.parametrize(("make", "phrase"), [(m, p) for _, m, p in BAD],
                         ids=[name for name, _, _ in BAD])
def test_every_bad_file_is_refused_in_one_line(frame, tmp_path, capsys, make, phrase):
    argv = make(frame, tmp_path)
    capsys.readouterr()
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # refused before anything was done
    err = captured.err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert phrase in err, err
    bad = [a for a in argv if a.startswith(str(tmp_path)) and Path(a).stem != "out"]
    assert all(a in err for a in bad), err  # the message names the bad file
    assert not list(tmp_path.glob("out.*"))  # and no picture was written


def test_yaml_without_pyyaml_is_refused_in_one_line(frame, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "yaml", None)  # import yaml raises ImportError
    assert main(_argv(frame, tmp_path / "out.png", intrinsics="camera_info.yaml")) == 2
    err = capsys.readouterr().err
    assert "reading YAML needs PyYAML" in err and err.count("\n") == 1
    assert main(_argv(frame, tmp_path / "out.png")) == 0  # JSON and TOML need nothing
