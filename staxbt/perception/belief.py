"""The belief a policy reads: what perception makes of the observations so far.

:func:`perceive` turns one observation (and the previous belief) into a :class:`Belief`: the
visible objects' estimates, the target's visible pixels and visibility, the occupancy
distributions of every aspect ratio and their history P'_t (the paper's min(P_t, P'_{t-1}) on
exact frames, one that a single bad frame cannot wipe out on a real camera's:
:class:`~staxbt.perception.occupancy.History`).

A frame from a real camera (a sensor model, 16UC1 millimetres, holes) is first restored
(:mod:`staxbt.perception.depth`); the belief keeps the restored frame, so every policy reads
metres everywhere. A frame with too little depth raises
:class:`~staxbt.perception.depth.NoUsableDepthError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from types import MappingProxyType

import numpy as np

from staxbt.config import Config
from staxbt.perception.depth import needs_restoring, restore
from staxbt.perception.objects import ObservedObject, estimate_objects
from staxbt.perception.occupancy import Occupancy, OccupancyModel, history, occupancy_model
from staxbt.perception.rectify import (
    effective_sensor,
    nearest_around,
    needs_rectifying,
    rectify,
    seen_backs,
)
from staxbt.perception.segmentation import WINDOW_MARGIN, segment
from staxbt.perception.tracking import Tracks, segment_chroma
from staxbt.perception.visibility import target_mask, target_segments, visibility
from staxbt.render.camera import Camera, opening_window
from staxbt.render.observation import Observation
from staxbt.world.action import Action
from staxbt.world.geometry import Prism, collide


@dataclass(frozen=True)
class Belief:
    """Everything a policy may know at one step (never the true state)."""

    step: int
    observation: Observation  # the frame perception used (restored when it came noisy)
    objects: tuple[ObservedObject, ...]
    target_mask: np.ndarray
    visibility: float
    occupancy: MappingProxyType  # aspect ratio -> Occupancy (P_t, this observation)
    memory: MappingProxyType  # aspect ratio -> History (P'_t and what extends it)
    target_ratio: float
    delivered: Observation | None = None  # the camera's own frame, when perception redrew it
    tracks: Tracks | None = None  # the objects' identities (RGB-D segmentation)
    target_bound: Prism | None = None  # where the seen target lies (OccupancyModel.bound)
    felt: tuple[Prism, ...] = ()  # where the tool met something no estimate explains
    blocked: tuple[Action, ...] = ()  # moves that met something, or pushes seen to do nothing
    lost: tuple[Action, ...] = ()  # suction moves that lost their object: not grasped there again
    # The moves of the steps since the last one not done as asked (stopped, a physical outcome),
    # oldest first, a blocked one as a move of nothing: the shelf as it was after any of them
    # is known exactly.
    moves: tuple[Action, ...] = ()
    _by_id: dict[str, ObservedObject] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_id", {o.id: o for o in self.objects})

    @cached_property
    def history(self) -> MappingProxyType:
        """Aspect ratio -> 1-D P'_t."""
        return MappingProxyType({r: h.value for r, h in self.memory.items()})

    @property
    def p_target(self) -> np.ndarray:
        """P'_t of the target's aspect ratio (1-D over image columns)."""
        return self.history[self.target_ratio]

    @property
    def target_seen(self) -> bool:
        return bool(self.target_mask.any())

    @property
    def redrawn(self) -> bool:
        """Perception drew this frame itself: segmented it from RGB-D, or rectified it from
        another camera pose (its estimates move by millimetres from frame to frame)."""
        return self.tracks is not None or (self.delivered is not None
                                           and self.delivered.camera != self.observation.camera)

    def object(self, object_id: str) -> ObservedObject:
        return self._by_id[object_id]

    def has(self, object_id: str) -> bool:
        return object_id in self._by_id


def perceive(observation: Observation, config: Config, previous: Belief | None = None,
             felt: Prism | None = None, blocked: Action | None = None,
             done: Action | None = None, lost: Action | None = None) -> Belief:
    """The belief after ``observation``; ``previous`` carries the occupancy history, the
    objects' identities and what the tool felt; ``felt`` is where the last step's tool met
    something, ``blocked`` the move that met it (not proposed again: where the estimates are
    wrong, it would end the same way again), ``lost`` the suction move whose object came off
    the cup (no move of it grasped there is proposed again), ``done`` the last step's move as
    far as it is known exactly (``Outcome.known_move``; None after a step that was not: the
    chain of :attr:`Belief.moves` starts again). A push done as asked whose object is seen
    not to have moved counts as blocked (:func:`_unmoved`)."""
    frame, config, rectified, backs = _in_view(observation, config)
    restored = restore(frame, config) if needs_restoring(frame, config) else None
    frame = restored.observation if restored else frame
    mask = target_mask(frame, config.target)
    objects = tuple(estimate_objects(frame, config, target_segments(frame, mask),
                                     restored.shapes if restored else None,
                                     restored.measured if restored else None,
                                     rays_past=not rectified, backs=backs))
    tracks = previous.tracks if previous else None
    if config.perception.segmentation == "rgbd":
        if tracks is not None and done is not None:
            tracks = tracks.moved(_carried(previous, done.object_id), (done.dx, done.dy, done.dz))
        names, tracks = (tracks or Tracks()).assign(objects, segment_chroma(frame.rgb,
                                                                            frame.segmentation))
        objects = tuple(replace(o, id=names[o.label]) for o in objects)
        frame = replace(frame, labels=names)
    if done is not None and previous is not None and _unmoved(previous, objects, done, config):
        blocked, done = done, None
    model = occupancy_model(config, frame.camera)
    depth = occupancy_depth(frame, mask, rectified)
    occupancy = model.compute(depth, [o.inner for o in objects], mask)
    if config.perception.occupancy == "learned":
        occupancy = _learned(occupancy, model, depth, mask, config)
    ratio = config.target.aspect_ratio
    pixels_alone = frame.target_pixels_alone
    if pixels_alone is None and mask.any():
        pixels_alone = _expected_pixels(model, occupancy[ratio], ratio)
    memory = {r: history(previous.memory.get(r) if previous else None, occ.p1d,
                         robust=restored is not None and config.perception.history == "robust")
              for r, occ in occupancy.items()}
    bound = model.bound(occupancy[ratio])
    touched = _unexplained((*(previous.felt if previous else ()), *([felt] if felt else [])),
                           [o.inner for o in objects], config)
    return Belief(step=previous.step + 1 if previous else 0, observation=frame,
                  objects=objects, target_mask=mask, visibility=visibility(mask, pixels_alone),
                  occupancy=MappingProxyType(occupancy), memory=MappingProxyType(memory),
                  target_ratio=ratio, delivered=observation if frame is not observation else None,
                  tracks=tracks, target_bound=bound, felt=touched,
                  blocked=_once((*(previous.blocked if previous else ()),
                                 *([blocked] if blocked else []))),
                  lost=_once((*(previous.lost if previous else ()), *([lost] if lost else []))),
                  moves=(*(previous.moves if previous else ()), done) if done else ())


def occupancy_depth(frame: Observation, mask: np.ndarray, rectified: bool) -> np.ndarray:
    """The depth image the occupancy distribution reads (exact or learned)."""
    # On a rectified frame, each pixel as near as its neighbourhood (nearest_around); the
    # target's own pixels keep their depth: they are what the poses must explain.
    return np.where(mask, frame.depth, nearest_around(frame.depth)) if rectified \
        else frame.depth


def _learned(occupancy: dict[float, Occupancy], model: OccupancyModel, depth: np.ndarray,
             mask: np.ndarray, config: Config) -> dict[float, Occupancy]:
    """The exact occupancy with LAX-RAY's P_t in place of its own, in the exact one's units
    (a pose's mean silhouette pixels) so that both read alike wherever they meet."""
    from staxbt.perception.laxray import LearnedModelError, load  # torch: only if learned

    net = load(config.perception.learned_model or None)
    if set(net.ratios) != set(occupancy):
        raise LearnedModelError(f"{net.path}: trained for aspect ratios {list(net.ratios)}, the "
                                f"config has {list(occupancy)}")
    learned = net.p1d(depth, mask)
    return {r: replace(occ, p1d=learned[r] * model.mean_silhouette(r))
            for r, occ in occupancy.items()}


def _carried(belief: Belief, object_id: str) -> set[str]:
    """``object_id`` and every object the belief has resting on it, however high."""
    ids = {o.label: o.id for o in belief.objects}
    out = {object_id}
    while more := {o.id for o in belief.objects if ids.get(o.support) in out} - out:
        out |= more
    return out


def _unmoved(previous: Belief, objects: tuple[ObservedObject, ...], done: Action,
             config: Config) -> bool:
    """``done`` is a push whose object's seen edges moved less than half as far as asked:
    what the tool pushed stood against something (an estimate's gap that is not there). A
    robot that cannot feel a push stop reports it done; proposed again, it would do nothing
    again."""
    if done.kind != "push" or not previous.has(done.object_id):
        return False
    after = next((o for o in objects if o.id == done.object_id), None)
    if after is None:
        return False
    before = previous.object(done.object_id)
    shifts = [getattr(after.inner, edge) - getattr(before.inner, edge)
              for k, edge in enumerate(("x0", "x1")) if before.x_known[k] and after.x_known[k]]
    if not shifts or abs(done.dx) < config.perception.judged_push:
        return False
    return float(np.mean(shifts)) * np.sign(done.dx) < abs(done.dx) / 2


def _once(actions: tuple[Action, ...]) -> tuple[Action, ...]:
    return tuple(dict.fromkeys(actions))


def _unexplained(felt: tuple[Prism, ...], seen: list[Prism], config: Config) -> tuple[Prism, ...]:
    """The felt volumes that no seen object accounts for, each once: one that reaches into an
    object's certain part was that object, whose estimate now stands for it (and may be moved,
    which a felt volume may not). The target never moves: what the tool felt of it stays."""
    tol = config.actions.contact_tolerance
    out: list[Prism] = []
    for f in felt:
        if f not in out and not any(collide(f, s, tol) for s in seen):
            out.append(f)
    return tuple(out)


def _in_view(obs: Observation, config: Config) -> tuple[Observation, Config, bool,
                                                       dict[int, float]]:
    """The frame segmented (RGB-D segmentation) and drawn into the level view when its camera
    is elsewhere, the config whose sensor model describes the frame that results, whether it
    was drawn (rectified), and, if so, the bounds on the objects' backs its camera saw."""
    if config.perception.segmentation == "rgbd":
        obs = replace(obs, segmentation=segment(obs.rgb, obs.depth, obs.camera, config),
                      labels={}, target_label=None, target_pixels_alone=None)
    view = Camera.from_config(config.camera)
    rectified = needs_rectifying(obs.camera, view)
    backs: dict[int, float] = {}
    if rectified:
        # The backs from the opening's box alone (they read each segment and the rows just
        # above it). The drawing from the whole frame: the shelf's panel around the opening is
        # part of what depth restoration reads the frame's depth scale from. Without it
        # restored depths moved by a tenth of a millimetre on `carmine` head frames, and that
        # was enough to turn the REVEAL trial of tests/test_head_run.py into a failure.
        opening = _opening(obs, config)
        backs = seen_backs(opening, opening.segmentation, config.sensor)
        obs = replace(rectify(obs, obs.segmentation, view, config.sensor), labels=obs.labels,
                      target_label=obs.target_label)
    if rectified or config.perception.segmentation == "rgbd":
        # Neither frame is exact any more (resampled, or cut by a segmenter that can miss an
        # edge by a pixel): perception restores it, as it does a real camera's.
        config = replace(config, sensor=effective_sensor(config.sensor, rectified))
    return obs, config, rectified, backs


def _opening(obs: Observation, config: Config) -> Observation:
    """The frame's box around the shelf opening, seen by that window's camera: every object
    pixel lies in it (``opening_window``)."""
    rows, cols = opening_window(obs.camera, config.shelf, WINDOW_MARGIN)
    return replace(obs, rgb=obs.rgb[rows, cols], depth=obs.depth[rows, cols],
                   segmentation=obs.segmentation[rows, cols],
                   camera=obs.camera.cropped(rows, cols))


def _expected_pixels(model, occ: Occupancy, ratio: float) -> float | None:
    """Mean silhouette size of the poses that explain the visible target."""
    sizes = model.silhouette_pixels(ratio)[occ.possible.ravel()]
    return float(sizes.mean()) if len(sizes) else None
