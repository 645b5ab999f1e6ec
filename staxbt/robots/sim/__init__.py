"""``sim``: the shelf in SAPIEN physics with a Fetch arm and the bluction tool.

:class:`SimRobot` (:mod:`.robot`) runs actions in the physics world (:mod:`.world`), rebuilds
the true state from it (:mod:`.state`), judges each step (:mod:`.outcomes`) and draws frames
with the project's ray caster or SAPIEN's camera (:mod:`.camera`).
"""

from staxbt.robots.sim.robot import SimRobot
from staxbt.robots.sim.world import ShelfWorld, SimError

__all__ = ["ShelfWorld", "SimError", "SimRobot"]
