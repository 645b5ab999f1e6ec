"""The bluction tool's segments for each action kind, against hand-computed endpoints."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from staxbt.config import DEFAULT
from staxbt.motion.path import Segment, tool_path
from staxbt.world.action import Action
from staxbt.world.objects import ShelfObject

BOX = ShelfObject.cuboid("box", (0.08, 0.10, 0.12), (0.10, -0.05, 0.0))
SUCTION_NAMES = ["approach", "contact", "vacuum on", "lift", "pull out", "translate", "push in",
                 "lower", "vacuum off", "rise", "retract"]

# Hand-computed from the default config and tool: approach_distance 0.10 (entry at y = 0.35),
# pull_out_margin 0.02, contact_gap 0.01; the push point lies 0.058 m behind the TCP (+y) and
# 0.018 m above it, the blade face 0.0125 m beside the tool's mid-plane, push gap 5 mm.


def _ends(segments: list[Segment]) -> list[tuple]:
    return [(s.name, s.start, s.end) for s in segments]


def _assert_chain(segments: list[Segment]) -> None:
    for a, b in itertools.pairwise(segments):
        assert np.allclose(a.end, b.start), f"{a.name} -> {b.name} is not continuous"


def test_push_plus_x_segments() -> None:
    segments = tool_path(Action("push", "box", dx=0.10), BOX, DEFAULT)
    assert [s.name for s in segments] == ["approach", "insert", "push", "back off", "retract"]
    # face x = 0.10 - 0.04 = 0.06; mid-plane 0.06 - 0.0175 = 0.0425; TCP z = min(0.12 / 2,
    # 0.04) - 0.018 = 0.022. The blade's middle level with the face's (TCP y = -0.05 - 0.058)
    # would put its tip 2 cm behind the back face (y = -0.10): the tip stops 5 mm behind it,
    # TCP y = -0.10 - 0.005 + 0.012.
    contact = (0.0425, -0.093, 0.022)
    expected = [
        ("approach", (0.0425, 0.35, 0.022), (0.0425, 0.007, 0.022)),
        ("insert", (0.0425, 0.007, 0.022), contact),
        ("push", contact, (0.1475, -0.093, 0.022)),  # dx + the 5 mm gap
        ("back off", (0.1475, -0.093, 0.022), (0.1425, -0.093, 0.022)),  # 5 mm off the face
        ("retract", (0.1425, -0.093, 0.022), (0.1425, 0.35, 0.022)),
    ]
    for (name, start, end), (e_name, e_start, e_end) in zip(_ends(segments), expected,
                                                             strict=True):
        assert name == e_name
        assert start == pytest.approx(e_start, abs=1e-9)
        assert end == pytest.approx(e_end, abs=1e-9)
    assert not any(s.vacuum for s in segments)
    _assert_chain(segments)


def test_push_minus_x_uses_the_other_face() -> None:
    segments = tool_path(Action("push", "box", dx=-0.05), BOX, DEFAULT)
    push = segments[2]
    # face x = 0.14; mid-plane 0.14 + 0.0175 = 0.1575; pushed by 0.05 + 0.005 towards -x.
    assert push.start[0] == pytest.approx(0.1575)
    assert push.end[0] == pytest.approx(0.1025)
    assert segments[3].end[0] == pytest.approx(0.1075)


def test_push_blade_centres_on_a_deep_object() -> None:
    deep = ShelfObject.cuboid("box", (0.08, 0.16, 0.12), (0.10, -0.05, 0.0))
    contact = tool_path(Action("push", "box", dx=0.1), deep, DEFAULT)[1].end
    assert contact[1] == pytest.approx(-0.05 - 0.058)  # the blade's middle at the face's


def test_push_tip_stays_off_the_back_wall() -> None:
    back = ShelfObject.cuboid("box", (0.06, 0.06, 0.06), (0.0, -0.22, 0.0))
    contact = tool_path(Action("push", "box", dx=0.1), back, DEFAULT)[1].end
    # -0.22 - 0.058 would put the tip through the wall: clamped to -0.25 + 0.012 + 0.005.
    assert contact[1] == pytest.approx(-0.233)
    assert contact[2] == pytest.approx(0.03 - 0.018)  # push height h/2 for a short object


def test_rearrange_segments() -> None:
    action = Action("rearrange", "box", dx=-0.20, dy=-0.10, lift_z=0.17, place_z=0.14,
                    q=(0.10, -0.05, 0.12))
    segments = tool_path(action, BOX, DEFAULT)
    assert [s.name for s in segments] == SUCTION_NAMES
    expected_points = [
        (0.10, 0.35, 0.13),  # entry: contact_gap (0.01) above the top (0.12)
        (0.10, -0.05, 0.13),  # above the cup point q
        (0.10, -0.05, 0.12),  # on it
        (0.10, -0.05, 0.12),  # vacuum on
        (0.10, -0.05, 0.17),  # lifted to lift_z
        (0.10, 0.32, 0.17),  # pulled out: back (y0 = -0.10) to 0.27 = 0.25 + 0.02
        (-0.10, 0.32, 0.14),  # translated by dx, down to place_z
        (-0.10, -0.15, 0.14),  # pushed in by dy
        (-0.10, -0.15, 0.12),  # lowered: top at 0.12 + dz
        (-0.10, -0.15, 0.12),  # vacuum off
        (-0.10, -0.15, 0.13),  # risen contact_gap off the top
        (-0.10, 0.35, 0.13),  # retracted
    ]
    assert [s.start for s in segments] == [pytest.approx(p) for p in expected_points[:-1]]
    assert segments[-1].end == pytest.approx(expected_points[-1])
    assert [s.vacuum for s in segments] == [False, False, True, True, True, True, True, True,
                                            False, False, False]
    assert [s.mode for s in segments].count("dwell") == 2
    assert segments[2].length == 0 and segments[8].length == 0
    _assert_chain(segments)


def test_off_centre_cup_pulls_the_back_out_just_as_far() -> None:
    action = Action("rearrange", "box", dx=0.0, dy=0.0, lift_z=0.13, place_z=0.13,
                    q=(0.12, -0.03, 0.12))
    pulled = tool_path(action, BOX, DEFAULT)[SUCTION_NAMES.index("pull out")].end
    # The back is 0.07 behind the cup: it ends at 0.27 when the cup is at 0.34.
    assert pulled == pytest.approx((0.12, 0.34, 0.13))


def test_destack_lowers_onto_the_floor() -> None:
    top = ShelfObject.cuboid("top", (0.06, 0.06, 0.08), (0.0, 0.0, 0.10))
    action = Action("destack", "top", dx=0.2, dy=-0.1, dz=-0.10, lift_z=0.19, place_z=0.10,
                    q=(0.0, 0.0, 0.18))
    segments = tool_path(action, top, DEFAULT)
    lower = segments[SUCTION_NAMES.index("lower")]
    assert lower.start == pytest.approx((0.2, -0.1, 0.10))
    assert lower.end == pytest.approx((0.2, -0.1, 0.08))
    assert segments[SUCTION_NAMES.index("lift")].end == pytest.approx((0.0, 0.0, 0.19))


def test_stack_ends_on_the_support() -> None:
    action = Action("stack", "box", dx=-0.1, dy=0.05, dz=0.15, support="base", lift_z=0.30,
                    place_z=0.30, q=(0.10, -0.05, 0.12))
    segments = tool_path(action, BOX, DEFAULT)
    assert segments[SUCTION_NAMES.index("lower")].end == pytest.approx((0.0, 0.0, 0.27))
    assert segments[SUCTION_NAMES.index("translate")].end[2] == pytest.approx(0.30)


def test_cup_must_land_on_the_top_face() -> None:
    action = Action("rearrange", "box", dx=0.1, lift_z=0.13, place_z=0.13, q=(0.3, 0.0, 0.12))
    with pytest.raises(ValueError, match="misses the top face"):
        tool_path(action, BOX, DEFAULT)


def test_action_must_name_the_object() -> None:
    with pytest.raises(ValueError, match="moves"):
        tool_path(Action("push", "other", dx=0.1), BOX, DEFAULT)
