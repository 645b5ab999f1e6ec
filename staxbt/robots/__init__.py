"""Robots: the interface, ``foss`` (first-order), ``sim`` (SAPIEN) and ``fetch`` (hardware)."""

from __future__ import annotations

from staxbt.config import Config
from staxbt.robots.base import Robot
from staxbt.world.scene import Scene

ROBOTS = ("sim", "foss", "fetch")


class RobotUnavailableError(RuntimeError):
    """The robot cannot be used on this machine; the message says why and what to do."""


def make_robot(name: str, config: Config, scene: Scene) -> Robot:
    """A robot by name, facing ``scene`` (simulated robots build it; fetch faces the real one,
    connected as ``config.fetch`` says)."""
    if name == "foss":
        from staxbt.robots.foss import FossRobot

        return FossRobot(config, scene)
    if name == "sim":
        try:
            from staxbt.robots.sim import SimError, SimRobot
        except ImportError as exc:
            raise RobotUnavailableError(f"robot 'sim' is not available: {exc}; install SAPIEN "
                                        "(pip install sapien==3.0.3) or use --robot foss"
                                        ) from None
        try:
            return SimRobot(config, scene)
        except SimError as exc:
            raise RobotUnavailableError(f"robot 'sim': {exc}") from None
    if name == "fetch":
        from staxbt.robots.base import RobotFault
        from staxbt.robots.fetch.robot import FetchRobot

        try:
            return FetchRobot(config)
        except RobotFault as exc:
            raise RobotUnavailableError(f"robot 'fetch': {exc}") from None
    raise RobotUnavailableError(f"unknown robot {name!r}; choose one of {', '.join(ROBOTS)}")
