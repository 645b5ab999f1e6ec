"""The config module: DESIGN.md §2 defaults, TOML round trip, validation naming the field."""

from __future__ import annotations

import dataclasses

import pytest

from staxbt.config import DEFAULT, Config, ConfigError
from staxbt.render.camera import Camera


def test_defaults_are_those_of_the_design():
    c = DEFAULT
    assert (c.shelf.width, c.shelf.depth, c.shelf.height) == (0.80, 0.50, 0.50)
    assert (c.camera.width, c.camera.height, c.camera.fx, c.camera.fy) == (320, 240, 277, 277)
    assert c.camera.principal_point == (160, 120)
    assert c.camera.position == (0.0, 1.10, 0.25)
    assert (c.target.width, c.target.height, c.target.aspect_ratio) == (0.06, 0.06, 1.0)
    assert c.objects.cuboid_width == (0.05, 0.16) and c.objects.cuboid_height == (0.06, 0.22)
    assert c.objects.cylinder_radius == (0.03, 0.07)
    assert c.episode.visibility_threshold == 0.80
    assert c.horizon(8) == 16
    assert c.episode.hardware_horizon == 20
    assert c.actions.bins == 8
    assert c.occupancy.aspect_ratios == (1.0, 2.0, 4.0)
    assert c.shelf.max_stack_top == pytest.approx(0.40)


def test_shelf_opening_is_in_view_with_margin():
    """DESIGN.md §2: the opening spans roughly columns 29-290 and rows 38-201."""
    cam = Camera.from_config(DEFAULT.camera)
    corners = [(x, 0.25, z) for x in (-0.4, 0.4) for z in (0.0, 0.5)]
    u, v, depth = cam.project(corners)
    # The pixels the opening's edges fall in (pixel k covers [k, k + 1)).
    assert sorted(int(x) for x in u) == [29, 29, 290, 290]
    assert sorted(int(x) for x in v) == [38, 38, 201, 201]
    assert (u > 0).all() and (u < 320).all() and (v > 0).all() and (v < 240).all()
    assert depth == pytest.approx([0.85] * 4)


def test_toml_round_trip(tmp_path):
    changed = DEFAULT.with_overrides(actions={"bins": 6}, camera={"fx": 300.0, "fy": 300.0})
    path = tmp_path / "c.toml"
    changed.save(path)
    loaded = Config.load(path)
    assert loaded == changed
    assert loaded.actions.bins == 6 and loaded.camera.fx == 300.0


def test_partial_toml_keeps_defaults(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[episode]\nvisibility_threshold = 0.9\n")
    loaded = Config.load(path)
    assert loaded.episode.visibility_threshold == 0.9
    assert loaded.shelf == DEFAULT.shelf


@pytest.mark.parametrize(("text", "fragment"), [
    ("[objects]\ncuboid_width = [-0.05, 0.16]\n", "[objects] cuboid_width"),
    ("[shelf]\nwidth = -0.8\n", "[shelf] width"),
    ("[camera]\nfx = 90.0\nfy = 90.0\nposition = [0.0, 0.4, 0.25]\n", "[camera]"),
    ("[camera]\nposition = [0.0, 0.2, 0.25]\n", "[camera] position"),
    ("[actions]\nbins = 'eight'\n", "[actions] bins"),
    ("[actions]\nbinz = 8\n", "[actions] binz: unknown field"),
    ("[nonsense]\nx = 1\n", "unknown section [nonsense]"),
    ("[episode]\nvisibility_threshold = 1.5\n", "[episode] visibility_threshold"),
    ("[target]\naspect_ratio = 3.0\n", "[target] aspect_ratio"),
    ("not toml at all = = =\n", "not valid TOML"),
    ("[sim]\nrenderer = 'vulkan'\n", "[sim] renderer"),
    ("[sim]\nbase_stations = []\n", "[sim] base_stations"),
    ("[sim]\nbase_torsos = [0.5]\n", "[sim] base_torsos"),
    ("[sim]\nbase_torsos = [0.2, 0.2]\n", "[sim] base_torsos"),
    ("[sim]\nobject_friction = [0.2, 0.5]\n", "[sim] object_friction"),
    ("[sim]\nsuction_force = 0\n", "[sim] suction_force"),
    ("[perception]\njudged_push = 0\n", "[perception] judged_push"),
    ("[motion]\nfoss_reach = 'yes'\n", "[motion] foss_reach"),
    ("[motion]\nik_step = 0\n", "[motion] ik_step"),
    ("[motion]\npush_gap = -0.001\n", "[motion] push_gap"),
    ("[motion]\nmax_start_attempts = 0\n", "[motion] max_start_attempts"),
    ("[motion]\ninterpolation_tolerance = [0.001, 0.0]\n", "[motion] interpolation_tolerance"),
])
def test_invalid_config_names_the_field(tmp_path, text, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        Config.load(path)
    assert str(path) in str(err.value)
    assert fragment in str(err.value)


def test_camera_that_cannot_see_the_shelf_is_rejected():
    with pytest.raises(ConfigError, match="cannot see the whole shelf"):
        DEFAULT.with_overrides(camera={"fx": 600.0, "fy": 600.0})


def test_config_is_immutable():
    with pytest.raises(dataclasses.FrozenInstanceError):
        DEFAULT.shelf.width = 1.0  # type: ignore[misc]
