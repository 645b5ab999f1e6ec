"""Builders for hand-made shelves used across the tests."""

from __future__ import annotations

import signal
from functools import lru_cache

from staxbt.config import DEFAULT, Config
from staxbt.world.objects import FLOOR, ShelfObject
from staxbt.world.state import ShelfState


def target_at(x: float, y: float, size: float = 0.06) -> ShelfObject:
    return ShelfObject.cuboid("target", (size, size, size), (x, y, 0.0), (30, 180, 60))


def box(oid: str, size, position, color=(200, 60, 60)) -> ShelfObject:
    return ShelfObject.cuboid(oid, size, position, color)


def cyl(oid: str, radius: float, height: float, position, color=(60, 60, 200)) -> ShelfObject:
    return ShelfObject.make_cylinder(oid, radius, height, position, color)


def make_state(objects, target=None, support=None, config: Config = DEFAULT) -> ShelfState:
    """A state with every object on the floor unless ``support`` says otherwise."""
    target = target or target_at(0.3, -0.2)
    sup = {o.id: FLOOR for o in objects}
    sup.update(support or {})
    sup[target.id] = FLOOR
    return ShelfState(config.shelf, tuple(objects), target, sup)


@lru_cache(maxsize=32)
def generated(n: int, count: int, seed: int) -> tuple:
    """A cached set of generated scenes (tests share them instead of regenerating)."""
    from staxbt.render.renderer import visibility_for
    from staxbt.world.generate import generate_scenes

    return tuple(generate_scenes(n, count, seed, DEFAULT, visibility_for(DEFAULT)))


def observe(state):
    from staxbt.render.camera import Camera
    from staxbt.render.observation import observe_state

    return observe_state(state, Camera.from_config(DEFAULT.camera))


def stacked_shelf():
    """A stack in the middle, a cuboid and a cylinder beside it, a lone small box in front; the
    target in make_state's default place, in view."""
    return make_state(
        [box("base", (0.10, 0.10, 0.12), (0.0, 0.0, 0.0)),
         box("top", (0.06, 0.06, 0.08), (0.0, 0.0, 0.12)),
         box("a", (0.08, 0.08, 0.12), (0.2, -0.05, 0.0)),
         cyl("c", 0.04, 0.10, (-0.25, 0.05, 0.0)),
         box("s", (0.06, 0.06, 0.06), (-0.1, 0.15, 0.0))],
        support={"top": "base"})


def interruptible() -> None:
    """``preexec_fn`` of a child a test will Ctrl-C: SIGINT as a terminal's foreground job has
    it. A shell's background job (a CI runner's, say) starts with SIGINT ignored, and Python
    then keeps ignoring it: the child would never see the interrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
