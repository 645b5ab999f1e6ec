"""Where a solid lands in the image without rendering it: its silhouette's column span."""

from __future__ import annotations

import math

from staxbt.render.camera import Camera
from staxbt.world.geometry import Prism


def column_span(prism: Prism, camera: Camera) -> tuple[int, int] | None:
    """First and last image column whose centre ray meets ``prism`` (None: none does).

    A box's silhouette spans the projections of its corners; a cylinder's the two rays
    tangent to its circle. Column u's centre ray has x-slope -(u + 0.5 - cx) / fx.
    """
    px, py, _ = camera.position
    if prism.circle:
        slopes = _tangent_slopes(prism, px, py)
        if slopes is None:
            return None
        s_lo, s_hi = slopes
    else:
        corners = [(x - px) / (py - y) for x in (prism.x0, prism.x1) for y in (prism.y0, prism.y1)
                   if py - y > 0]
        if not corners:
            return None
        s_lo, s_hi = min(corners), max(corners)
    first = math.ceil(camera.cx - 0.5 - camera.fx * s_hi)
    last = math.floor(camera.cx - 0.5 - camera.fx * s_lo)
    first, last = max(first, 0), min(last, camera.width - 1)
    return (first, last) if first <= last else None


def _tangent_slopes(prism: Prism, px: float, py: float) -> tuple[float, float] | None:
    """Slopes s of the lines x = px + s * depth tangent to the prism's circle."""
    cx, cy = prism.centre
    r = prism.radius
    t, a = py - cy, cx - px  # centre at depth t, lateral offset a
    # (a - s t)^2 = r^2 (1 + s^2)  ->  (t^2 - r^2) s^2 - 2 a t s + a^2 - r^2 = 0
    qa, qb, qc = t * t - r * r, -2 * a * t, a * a - r * r
    if qa <= 0:
        return None  # the camera is inside the cylinder's depth range: not a shelf case
    disc = qb * qb - 4 * qa * qc
    root = math.sqrt(max(disc, 0.0))
    return ((-qb - root) / (2 * qa), (-qb + root) / (2 * qa))
