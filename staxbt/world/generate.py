"""Random valid shelves with stacks and a fully hidden target.

The N objects are placed one by one, each on a random free spot of the floor or, with
probability ``stacked_share``, on top of a random stack top whose footprint holds it (up to
``max_stack_levels`` high). The target then goes to a random free floor spot among those the
objects hide completely; tall stacks cast the largest shadows, so targets often hide behind
stacks. An attempt that cannot place every object, or finds no hidden spot, is retried with the
next random numbers; after ``max_attempts`` the generator raises :class:`GenerationError`
instead of giving up silently.

Determinism: all randomness comes from :class:`random.Random` seeded per scene and only its
``random()`` method is used (Python guarantees that sequence across versions and machines);
every length is rounded to 0.1 mm, so the same (N, seed) gives byte-identical JSON anywhere.
The generator needs a visibility function (the renderer's), passed in so that the world does
not depend on rendering.
"""

from __future__ import annotations

import colorsys
import random
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from staxbt.config import Config
from staxbt.world.geometry import Prism, footprints_overlap
from staxbt.world.objects import FLOOR, ShelfObject
from staxbt.world.scene import Scene
from staxbt.world.state import ShelfState

VisibilityFn = Callable[[ShelfState], float]
_MASK64 = (1 << 64) - 1
_PLACEMENT_TRIES = 60
_TARGET_TRIES = 200
TARGET_ID = "target"


class GenerationError(RuntimeError):
    """The generator could not build a valid scene."""


def scene_seed(n_objects: int, seed: int, index: int) -> int:
    """The seed of scene ``index`` of a set generated with (``n_objects``, ``seed``)."""
    x = 0
    for part in (seed, n_objects, index):
        x = _splitmix64((x ^ (part & _MASK64)) & _MASK64)
    return x >> 1  # a non-negative 63-bit integer


def _splitmix64(x: int) -> int:
    x = (x + 0x9E3779B97F4A7C15) & _MASK64
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK64
    return x ^ (x >> 31)


class _Draw:
    """Uniform draws built on ``random()`` alone (the part of ``random`` that never changes)."""

    def __init__(self, seed: int) -> None:
        self._r = random.Random(seed)

    def uniform(self, lo: float, hi: float) -> float:
        return lo + (hi - lo) * self._r.random()

    def index(self, n: int) -> int:
        return min(int(self._r.random() * n), n - 1)

    def chance(self, p: float) -> bool:
        return self._r.random() < p


def _mm(x: float) -> float:
    return round(x, 4)


def generate_scene(n_objects: int, seed: int, config: Config, visibility: VisibilityFn,
                   max_attempts: int = 300) -> Scene:
    """One valid scene of ``n_objects`` occluders with the target fully hidden."""
    if n_objects < 1:
        raise GenerationError(f"need at least one occluding object, got {n_objects}")
    draw = _Draw(seed)
    for _ in range(max_attempts):
        state = _SceneBuilder(config, draw, visibility).build(n_objects)
        if state is not None:
            return Scene(state, seed, {"n_objects": n_objects})
    raise GenerationError(
        f"could not place {n_objects} objects with the target fully hidden in {max_attempts} "
        f"attempts (scene seed {seed}): the shelf is too small for this many objects of these "
        f"sizes, or the target cannot be hidden")


_COVER_STEP = 0.001  # m: the grid floor cover is counted on


def floor_cover(state: ShelfState) -> float:
    """The share of the shelf floor under some occluder's footprint (their union, on a 1 mm
    grid; a stacked object's footprint lies over its support's, so it adds little)."""
    (x0, x1), (y0, y1) = state.shelf.x_range, state.shelf.y_range
    xs = np.arange(x0 + _COVER_STEP / 2, x1, _COVER_STEP)
    ys = np.arange(y0 + _COVER_STEP / 2, y1, _COVER_STEP)
    covered = np.zeros((len(ys), len(xs)), bool)
    for o in state.objects:
        p = o.prism
        cols = slice(*np.searchsorted(xs, [p.x0, p.x1], side="left"))
        rows = slice(*np.searchsorted(ys, [p.y0, p.y1], side="left"))
        if p.circle:  # the grid points of the bounding box that lie in the circle
            cx, cy = p.centre
            gx, gy = np.meshgrid(xs[cols], ys[rows])
            covered[rows, cols] |= np.hypot(gx - cx, gy - cy) <= p.radius
        else:
            covered[rows, cols] = True
    return float(covered.mean())


def generate_scenes(n_objects: int, count: int, seed: int, config: Config,
                    visibility: VisibilityFn) -> list[Scene]:
    """``count`` scenes; scene i uses :func:`scene_seed` (n_objects, seed, i)."""
    return [generate_scene(n_objects, scene_seed(n_objects, seed, i), config, visibility)
            for i in range(count)]


class _SceneBuilder:
    """One attempt at a scene: the objects, then a hidden spot for the target."""

    def __init__(self, config: Config, draw: _Draw, visibility: VisibilityFn) -> None:
        self.config = config
        self.draw = draw
        self.visibility = visibility
        self.shelf = config.shelf
        self.objects: list[ShelfObject] = []
        self.support: dict[str, str] = {}
        # Until its spot is chosen the target is a point that touches nothing.
        self.target = ShelfObject.cuboid(TARGET_ID, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def build(self, n: int) -> ShelfState | None:
        while len(self.objects) < n:
            if not self._place():
                return None
        for _ in range(_TARGET_TRIES):
            target = self._target()
            if not self._floor_free(target.prism):
                continue
            self.target = target
            if self.visibility(self.state()) == 0.0:
                state = self.state()
                return state if not state.violations() else None
        return None

    def state(self) -> ShelfState:
        support = dict(self.support)
        support[self.target.id] = FLOOR
        return ShelfState(self.shelf, tuple(self.objects), self.target, support)

    # --- drawing ------------------------------------------------------------------------

    def _target(self) -> ShelfObject:
        t, gap = self.config.target, self.config.objects.min_gap
        (xmin, xmax), (ymin, ymax) = self.shelf.x_range, self.shelf.y_range
        x = self.draw.uniform(xmin + t.width / 2 + gap, xmax - t.width / 2 - gap)
        y = self.draw.uniform(ymin + t.depth / 2 + gap, ymax - t.depth / 2 - gap)
        return ShelfObject.cuboid(TARGET_ID, (t.width, t.depth, _mm(t.height)),
                                  (_mm(x), _mm(y), 0.0), t.color)

    def _color(self) -> tuple[int, int, int]:
        lo, hi = self.config.objects.forbidden_hue
        hue = (hi + self.draw.uniform(0.0, 360.0 - (hi - lo))) % 360.0
        rgb = colorsys.hsv_to_rgb(hue / 360.0, self.draw.uniform(0.45, 0.9),
                                  self.draw.uniform(0.45, 0.95))
        return tuple(round(c * 255) for c in rgb)

    def _new_id(self, shape: str) -> str:
        return f"{'cyl' if shape == 'cylinder' else 'box'}{len(self.objects)}"

    def _floor_object(self) -> ShelfObject:
        oc = self.config.objects
        cylinder = self.draw.chance(oc.cylinder_share)
        h = _mm(self.draw.uniform(*(oc.cylinder_height if cylinder else oc.cuboid_height)))
        if cylinder:
            r = _mm(self.draw.uniform(*oc.cylinder_radius))
            w = d = 2 * r
        else:
            w = _mm(self.draw.uniform(*oc.cuboid_width))
            d = _mm(self.draw.uniform(*oc.cuboid_depth))
        (xmin, xmax), (ymin, ymax) = self.shelf.x_range, self.shelf.y_range
        x = self.draw.uniform(xmin + w / 2, xmax - w / 2)
        y = self.draw.uniform(ymin + d / 2, ymax - d / 2)
        shape = "cylinder" if cylinder else "cuboid"
        size = (w, d, h)
        return ShelfObject(self._new_id(shape), shape, size, (_mm(x), _mm(y), 0.0), self._color())

    def _stacked_object(self, base: ShelfObject) -> ShelfObject | None:
        oc = self.config.objects
        room = self.shelf.max_stack_top - base.top
        cylinder = self.draw.chance(oc.cylinder_share)
        h_lo, h_hi = oc.cylinder_height if cylinder else oc.cuboid_height
        if room < h_lo:
            return None
        h = _mm(self.draw.uniform(h_lo, min(h_hi, room)))
        bw, bd = base.size[0], base.size[1]
        if cylinder:
            r_hi = min(oc.cylinder_radius[1], (base.radius if base.shape == "cylinder"
                                               else min(bw, bd) / 2))
            if r_hi < oc.cylinder_radius[0]:
                return None
            r = _mm(max(self.draw.uniform(oc.cylinder_radius[0], r_hi) - 1e-4,
                           oc.cylinder_radius[0]))
            w = d = 2 * r
        else:
            size = self._cuboid_on(base)
            if size is None:
                return None
            w, d = size
        bx, by, _ = base.position
        slack_x, slack_y = self._slack(base, w, d)
        x = _mm(bx + self.draw.uniform(-1.0, 1.0) * slack_x)
        y = _mm(by + self.draw.uniform(-1.0, 1.0) * slack_y)
        shape = "cylinder" if cylinder else "cuboid"
        return ShelfObject(self._new_id(shape), shape, (w, d, h), (x, y, _mm(base.top)),
                           self._color())

    def _cuboid_on(self, base: ShelfObject) -> tuple[float, float] | None:
        oc = self.config.objects
        if base.shape == "cylinder":  # the whole rectangle must lie inside the circle
            w_hi = min(oc.cuboid_width[1], 2 * base.radius * 0.95)
            if w_hi < oc.cuboid_width[0]:
                return None
            w = _mm(self.draw.uniform(oc.cuboid_width[0], w_hi))
            d_fit = ((2 * base.radius) ** 2 - w**2) ** 0.5
        else:
            w_hi = min(oc.cuboid_width[1], base.size[0])
            if w_hi < oc.cuboid_width[0]:
                return None
            w = _mm(max(self.draw.uniform(oc.cuboid_width[0], w_hi) - 1e-4, oc.cuboid_width[0]))
            d_fit = base.size[1]
        d_hi = min(oc.cuboid_depth[1], d_fit)
        if d_hi < oc.cuboid_depth[0]:
            return None
        return w, _mm(max(self.draw.uniform(oc.cuboid_depth[0], d_hi) - 1e-4,
                          oc.cuboid_depth[0]))

    @staticmethod
    def _slack(base: ShelfObject, w: float, d: float) -> tuple[float, float]:
        """How far (x, y) an upper object of footprint w x d may sit off the base's centre."""
        if base.shape == "cylinder":
            spare = base.radius - ((w / 2) ** 2 + (d / 2) ** 2) ** 0.5
            return (max(spare, 0.0) * 0.6,) * 2
        return (max(base.size[0] - w, 0.0) / 2 * 0.9, max(base.size[1] - d, 0.0) / 2 * 0.9)

    # --- placing ------------------------------------------------------------------------

    def _place(self) -> bool:
        """Place one more object; False when no valid place was found."""
        if self.draw.chance(self.config.objects.stacked_share) and self._try_stack():
            return True
        for _ in range(_PLACEMENT_TRIES):
            obj = self._floor_object()
            if self._floor_free(obj.prism):
                self._add(obj, FLOOR)
                return True
        return self._try_stack()

    def _try_stack(self) -> bool:
        state = self.state()
        max_levels = self.config.objects.max_stack_levels
        bases = [o for o in self.objects
                 if state.is_top(o.id) and state.level(o.id) < max_levels]
        for _ in range(min(len(bases), 6)):
            base = bases[self.draw.index(len(bases))]
            obj = self._stacked_object(base)
            if obj is None:
                continue
            candidate = self._with(obj, base.id)
            if not candidate.violations(only=obj.id):
                self._add(obj, base.id)
                return True
        return False

    def _floor_free(self, prism: Prism) -> bool:
        g = self.config.objects.min_gap
        grown = Prism(prism.x0 - g, prism.x1 + g, prism.y0 - g, prism.y1 + g, prism.z0,
                      prism.z1, prism.circle)
        (xmin, xmax), (ymin, ymax) = self.shelf.x_range, self.shelf.y_range
        if prism.x0 < xmin or prism.x1 > xmax or prism.y0 < ymin or prism.y1 > ymax:
            return False
        return not any(footprints_overlap(grown, o.prism, 0.0)
                       for o in [*self.objects, self.target])

    def _with(self, obj: ShelfObject, support: str) -> ShelfState:
        state = self.state()
        new_support = dict(state.support)
        new_support[obj.id] = support
        return replace(state, objects=(*state.objects, obj), support=new_support)

    def _add(self, obj: ShelfObject, support: str) -> None:
        self.objects.append(obj)
        self.support[obj.id] = support
