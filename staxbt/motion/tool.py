"""The bluction tool: where its suction cup and its blades are, and how it is held.

The tool is a straight 24 cm shaft held in the Fetch gripper, pointing along the gripper's x
axis (see ``assets/fetch/fetch_arm.urdf``). At its tip a suction cup faces down; two thin
vertical blades flank the shaft's last 14 cm, so the tool can push with a flat face to either
side without rolling over.

The **tool centre point** (TCP) is the centre of the suction cup's face. Its frame is parallel
to the gripper's: x along the tool towards the tip, z up when the tool is level. Every motion of
staxbt keeps the tool in the **working orientation**: level, pointing into the shelf (shelf -y),
cup down, so the TCP frame's axes are (-y, +x, +z) of the shelf frame.

All lengths are metres; offsets are in the TCP frame unless said otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WORKING_ROTATION = np.array([[0.0, 1.0, 0.0],
                             [-1.0, 0.0, 0.0],
                             [0.0, 0.0, 1.0]])
"""Rotation of the TCP frame in the shelf frame in the working orientation (columns: TCP x, y,
z axes = shelf -y, +x, +z)."""


@dataclass(frozen=True)
class BluctionTool:
    """Geometry of the bluction tool that the tool path needs (must match the URDF)."""

    # TCP in gripper_link's frame (the URDF's tool mount and tcp_joint).
    tcp_in_gripper: tuple[float, float, float] = (0.228, 0.0, -0.045)
    tip_overhang: float = 0.012  # the tool's tip lies this far beyond the TCP along TCP x
    cup_radius: float = 0.01
    half_width: float = 0.0125  # outer faces of the blades, the widest part, at TCP y = ±this
    blade_bottom: float = 0.003  # blades' lower edges above the cup face
    blade_height: float = 0.052
    blade_length: float = 0.14  # along TCP x, ending at the tip
    # Where a push meets the object: on a blade's outer face, half-way along the blade and this
    # far above its lower edge (low on the blade, so the cup stays clear of the floor).
    push_point_height: float = 0.015
    tail: float = 0.258  # the shaft's back end (at the gripper) this far behind the TCP
    top: float = 0.055  # the tool's top (blades and shaft) this far above the cup face

    def extent(self, tcp: np.ndarray | tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        """The tool's axis-aligned box (lo, hi corners in the shelf frame, m) with its TCP at
        ``tcp`` in the working orientation."""
        x, y, z = (float(v) for v in tcp)
        lo = np.array([x - self.half_width, y - self.tip_overhang, z])
        hi = np.array([x + self.half_width, y + self.tail, z + self.top])
        return lo, hi

    @property
    def push_point(self) -> np.ndarray:
        """The push contact point on the tool's mid-plane, in the TCP frame (the blade face is
        ``half_width`` to either side of it)."""
        x = self.tip_overhang - self.blade_length / 2
        return np.array([x, 0.0, self.blade_bottom + self.push_point_height])


DEFAULT_TOOL = BluctionTool()


def working_pose(position: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """4x4 TCP pose in the shelf frame: the working orientation at ``position`` (metres)."""
    pose = np.eye(4)
    pose[:3, :3] = WORKING_ROTATION
    pose[:3, 3] = position
    return pose


def tcp_offset_in_shelf(offset_tcp: np.ndarray) -> np.ndarray:
    """A TCP-frame offset expressed in the shelf frame, for the working orientation."""
    return WORKING_ROTATION @ np.asarray(offset_tcp, dtype=float)
