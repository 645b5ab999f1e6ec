"""The bluction tool's path for an action: named straight segments of the tool centre point.

Every position is the TCP (the centre of the suction cup's face, :mod:`staxbt.motion.tool`) in
the shelf frame, metres; the tool keeps the working orientation throughout, so a path is only
positions. Every path starts and ends at an **entry pose** in front of the opening
(``approach_distance`` outside it, at the height the tool works at), and the tool enters and
leaves the shelf along ±y.

A push (the blade beside the object's side face, at ``ActionConfig.push_height`` above its
bottom, its middle level with the middle of the face, but its tip never more than ``[motion]
back_face_margin`` behind the object's back face: a blade longer than the object is deep would
otherwise reach behind it and sweep along whatever stands there, which the first-order model
never checks):

- approach: from the entry pose to a standoff ``approach_distance`` in front of the insertion
  point;
- insert: into the shelf, the blade's face ``push_gap`` short of the side face;
- push: along x by ``|dx|`` plus that gap, so the object ends ``dx`` from where it was;
- back off: ``push_backoff`` away from the face, so the blade does not drag the object
  along as it leaves;
- retract: back out along +y to the entry pose.

A suction action (rearrange, destack, stack; paper §3.2's four linear motions between a grasp
and a release, the moves :func:`staxbt.world.first_order.suction_path` checks). The cup meets
the top face at the action's ``q``; ``lift_z`` and ``place_z`` are the cup's heights while the
object is carried out and in:

- approach: from the entry pose, ``contact_gap`` above the top face, to above ``q``;
  contact: down onto it; vacuum on (a dwell, no motion);
- lift: to ``lift_z``; pull out: along +y until the object's back clears the opening by
  ``pull_out_margin``; translate: by dx in x and to ``place_z``, outside the shelf; push in:
  along -y to the destination (dy); lower: until the top is ``dz`` from where it was (the
  estimate of where it meets its support);
- vacuum off (a dwell); rise: straight up ``contact_gap`` off the top face, so the
  cup does not drag the released object over as it leaves (in physics it would topple a tall
  one); retract: back out along +y to the entry pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from staxbt.config import Config
from staxbt.motion.tool import DEFAULT_TOOL, BluctionTool, tcp_offset_in_shelf
from staxbt.world.action import Action
from staxbt.world.geometry import holds_point
from staxbt.world.objects import ShelfObject

SegmentMode = Literal["line", "dwell"]
Point = tuple[float, float, float]


@dataclass(frozen=True)
class Segment:
    """One straight TCP motion (or a dwell in place, where start == end), with the vacuum
    state that holds during it (True: suction on)."""

    name: str
    start: Point
    end: Point
    vacuum: bool
    mode: SegmentMode = "line"

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.subtract(self.end, self.start)))


def tool_path(action: Action, obj: ShelfObject, config: Config,
              tool: BluctionTool = DEFAULT_TOOL) -> list[Segment]:
    """The TCP segments of ``action`` applied to ``obj`` (the object the action names)."""
    if action.object_id != obj.id:
        raise ValueError(f"action moves {action.object_id!r}, not {obj.id!r}")
    if action.kind == "push":
        return push_path(action, obj, config, tool)
    return suction_path(action, obj, config)


def entry_y(config: Config) -> float:
    """The y of every path's entry pose: ``approach_distance`` in front of the opening."""
    return config.shelf.depth / 2 + config.motion.approach_distance


def push_path(action: Action, obj: ShelfObject, config: Config,
              tool: BluctionTool = DEFAULT_TOOL) -> list[Segment]:
    """approach, insert, push, back off, retract (see the module docstring)."""
    if action.dx == 0.0:
        raise ValueError("a push needs a non-zero dx")
    sign = 1.0 if action.dx > 0 else -1.0
    x, y, bottom = obj.position
    face = x - sign * obj.size[0] / 2  # the face the blade pushes on
    # Put the push point (on the tool's mid-plane) beside the face, at the push height, half
    # the object's depth along; the TCP follows from the tool's geometry. Then keep the tip
    # off what stands behind the object and off the back wall.
    height = bottom + config.actions.push_height(obj.height)
    m = config.motion
    point = np.array([face - sign * (tool.half_width + m.push_gap), y, height])
    tcp = point - tcp_offset_in_shelf(tool.push_point)
    behind_limit = y - obj.size[1] / 2 - m.back_face_margin + tool.tip_overhang
    back_limit = -config.shelf.depth / 2 + tool.tip_overhang + m.back_wall_clearance
    tcp[1] = max(tcp[1], behind_limit, back_limit)
    contact = as_point(tcp)
    standoff = as_point(tcp + np.array([0.0, config.motion.approach_distance, 0.0]))
    entry = (contact[0], max(entry_y(config), standoff[1]), contact[2])
    pushed = as_point(tcp + np.array([sign * (abs(action.dx) + m.push_gap), 0.0, 0.0]))
    off = (pushed[0] - sign * m.push_backoff, pushed[1], pushed[2])
    retreat = (off[0], entry[1], off[2])
    return [
        Segment("approach", entry, standoff, vacuum=False),
        Segment("insert", standoff, contact, vacuum=False),
        Segment("push", contact, pushed, vacuum=False),
        Segment("back off", pushed, off, vacuum=False),
        Segment("retract", off, retreat, vacuum=False),
    ]


def suction_path(action: Action, obj: ShelfObject, config: Config) -> list[Segment]:
    """approach, contact, vacuum on, lift, pull out, translate, push in, lower, vacuum off,
    rise, retract (see the module docstring)."""
    qx, qy = action.q[0], action.q[1]
    if not holds_point(obj.prism, qx, qy, tol=1e-9):
        raise ValueError(f"the suction cup at ({qx:+.3f}, {qy:+.3f}) misses the top face of "
                         f"{obj.id}")
    grasp = (qx, qy, obj.top)
    above = (qx, qy, obj.top + config.motion.contact_gap)
    entry = (qx, entry_y(config), above[2])
    lifted = (qx, qy, action.lift_z)
    # Pulled out until the object's back clears the opening; the cup moves with it.
    out_y = config.actions.pull_out_y(config.shelf)
    pulled = (qx, qy + out_y - obj.prism.y0, action.lift_z)
    x1, y1 = qx + action.dx, qy + action.dy
    moved = (x1, pulled[1], action.place_z)
    entered = (x1, y1, action.place_z)
    placed = (x1, y1, obj.top + action.dz)
    risen = (x1, y1, placed[2] + config.motion.contact_gap)
    leave = (x1, entry_y(config), risen[2])
    return [
        Segment("approach", entry, above, vacuum=False),
        Segment("contact", above, grasp, vacuum=False),
        Segment("vacuum on", grasp, grasp, vacuum=True, mode="dwell"),
        Segment("lift", grasp, lifted, vacuum=True),
        Segment("pull out", lifted, pulled, vacuum=True),
        Segment("translate", pulled, moved, vacuum=True),
        Segment("push in", moved, entered, vacuum=True),
        Segment("lower", entered, placed, vacuum=True),
        Segment("vacuum off", placed, placed, vacuum=False, mode="dwell"),
        Segment("rise", placed, risen, vacuum=False),
        Segment("retract", risen, leave, vacuum=False),
    ]


def as_point(p: np.ndarray | tuple) -> Point:
    """A position as a plain (x, y, z) tuple of floats."""
    return (float(p[0]), float(p[1]), float(p[2]))
