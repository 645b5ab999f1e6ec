"""Object identity across frames, for segments that come without names (RGB-D segmentation).

Each segment of a new frame is matched to one of the objects seen before, or becomes a new one
(ids ``seen1``, ``seen2`` ... in order of first sight). The cue that survives a move is colour:
an object's mean chromaticity (colour over brightness, so shading and exposure leave it) is
the same wherever it goes, while its place changes only for the object the robot moved (and
what stood on it). So the cost of a match is the chromaticity distance plus, at a much lower
weight, how far the estimate's centre moved; two objects of one colour are told apart by where
they are. The object the robot moved (and what stood on it) is looked for where the move
took it (:meth:`Tracks.moved`). Matches are chosen together (the assignment problem, scipy's
``linear_sum_assignment``), and an object that is hidden now keeps its id for when it shows
again.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from staxbt.perception.objects import ObservedObject
from staxbt.perception.pixels import planes_of
from staxbt.perception.segmentation import match_instances

CHROMA_SCALE = 0.01  # chromaticity distance worth one unit of cost
PLACE_SCALE = 0.25  # m of the centre's move worth one unit of cost
CHROMA_GATE = 0.04  # a larger chromaticity distance is never the same object


@dataclass(frozen=True)
class Track:
    """One object seen before: its id, mean chromaticity and estimated centre (shelf frame)."""

    id: str
    chroma: tuple[float, float, float]
    centre: tuple[float, float, float]


@dataclass(frozen=True)
class Tracks:
    """Every object seen so far, and how many ids were handed out."""

    tracks: tuple[Track, ...] = ()
    issued: int = 0

    def assign(self, objects: Sequence[ObservedObject],
               chroma: dict[int, np.ndarray]) -> tuple[dict[int, str], Tracks]:
        """Segment label -> object id for ``objects`` of this frame, and the tracks after it."""
        labels = [o.label for o in objects]
        found = {o.label: (np.asarray(chroma[o.label]), _centre(o)) for o in objects}
        names: dict[int, str] = {}
        if self.tracks and labels:
            cost = np.array([[_cost(found[label], t) for t in self.tracks] for label in labels])
            rows, cols = linear_sum_assignment(np.minimum(cost, 1e6))
            for r, c in zip(rows, cols, strict=True):
                if cost[r, c] < np.inf:
                    names[labels[r]] = self.tracks[c].id
        issued = self.issued
        for label in labels:
            if label not in names:
                issued += 1
                names[label] = f"seen{issued}"
        updated = {t.id: t for t in self.tracks}
        for label, (c, centre) in found.items():
            updated[names[label]] = Track(names[label], tuple(float(v) for v in c),
                                          tuple(float(v) for v in centre))
        return names, Tracks(tuple(updated.values()), issued)

    def moved(self, ids: set[str], by: tuple[float, float, float]) -> Tracks:
        """The tracks with the centres of ``ids`` shifted by ``by``: where the robot's move
        took them, so that the next frame finds them there (a moved object is followed)."""
        shift = np.asarray(by, float)
        return Tracks(tuple(Track(t.id, t.chroma, tuple(float(v) for v in t.centre + shift))
                            if t.id in ids else t for t in self.tracks), self.issued)


def _centre(o: ObservedObject) -> np.ndarray:
    p = o.inner
    return np.array([(p.x0 + p.x1) / 2, (p.y0 + p.y1) / 2, (p.z0 + p.z1) / 2])


def _cost(found: tuple[np.ndarray, np.ndarray], track: Track) -> float:
    chroma, centre = found
    distance = float(np.linalg.norm(chroma - np.asarray(track.chroma)))
    if distance > CHROMA_GATE:
        return np.inf
    moved = float(np.linalg.norm(centre - np.asarray(track.centre)))
    return distance / CHROMA_SCALE + moved / PLACE_SCALE


def segment_chroma(rgb: np.ndarray, segmentation: np.ndarray) -> dict[int, np.ndarray]:
    """Each label's mean chromaticity (r, g, b shares of its pixels' mean colour)."""
    flat = segmentation.ravel().astype(np.intp, copy=False)  # once, not once per bincount
    n = int(flat.max()) + 1
    sums = np.stack([np.bincount(flat, plane, n) for plane in planes_of(rgb)], axis=1)
    return {label: sums[label] / max(sums[label].sum(), 1.0) for label in range(1, n)
            if sums[label].sum() > 0}


class IdentityAudit:
    """Identity switches over an episode, against the simulator's labels (evaluation only).

    Each true object (at least 50 visible pixels) is matched to the perceived segment that
    overlaps it at IoU >= 0.5; a switch is a true object matched under another id than the
    last time it was matched (the multi-object-tracking count).
    """

    def __init__(self) -> None:
        self.switches = 0
        self._last: dict[str, str] = {}

    def check(self, segmentation: np.ndarray, names: dict[int, str], truth: np.ndarray,
              truth_labels: dict[str, int]) -> None:
        """Count the switches of one frame (its level-view segmentation and names)."""
        true_id = {label: oid for oid, label in truth_labels.items()}
        for t, f in match_instances(segmentation, truth).items():
            oid, seen = true_id.get(t), names.get(f)
            if oid is None or seen is None:
                continue
            if self._last.get(oid, seen) != seen:
                self.switches += 1
            self._last[oid] = seen
