"""The outcome of a ``sim`` step: the settled state against the first-order prediction."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from staxbt.config import DEFAULT, ShelfConfig, SimConfig
from staxbt.robots.base import Outcome
from staxbt.robots.sim.state import SUPPORT_GAP
from staxbt.world.action import Action
from staxbt.world.first_order import MoveResult
from staxbt.world.objects import ShelfObject
from staxbt.world.state import ShelfState


def classify(action: Action, before: ShelfState, prediction: MoveResult, after: ShelfState,
             tilts: dict[str, float], lost: list[tuple[str, str]],
             missed: bool = False, sim: SimConfig = DEFAULT.sim,
             touched: Sequence[tuple[str, str, str]] = ()) -> Outcome:
    """The step's outcome: the settled state ``after`` against the first-order prediction.

    Worst first: "suction_lost" (the object fell off the cup), "toppled" (an object tilted more than
    ``sim.topple_angle``), "off_support" (the moved object rests on something else than intended),
    "knocked" (another object moved more than ``sim.knock_distance``, the moved one ended more
    than ``sim.done_tolerance`` from the prediction, or a link of the arm met an object:
    ``touched`` holds (link, object, segment) of each contact the plan did not foresee),
    "stopped" (a push that the first-order model ends at a contact), else "done". When the cup
    found nothing to grip (``missed``) and nothing moved, the outcome is "refused" (as if not
    executed), so that the next ranked action is tried instead of the same one again.
    ``details`` lists every finding per object.
    """
    moved = action.object_id
    details: list[tuple[str, str]] = list(lost)
    error = _distance(after.get(moved), prediction.state.get(moved))
    details.append((moved, f"ended {error * 1000:.1f} mm from the first-order prediction"))
    toppled = [oid for oid, angle in tilts.items() if angle > math.radians(sim.topple_angle)]
    details += [(oid, f"toppled: tilted {math.degrees(tilts[oid]):.0f} deg") for oid in toppled]
    intended = prediction.state.support[moved]
    off_support = after.support[moved] != intended
    if off_support:
        details.append((moved, f"rests on {after.support[moved]}, not on {intended}"))
    knocked = []
    for obj in after.all_objects():
        shift = _distance(obj, before.get(obj.id))
        if obj.id != moved and obj.id not in toppled and shift > sim.knock_distance:
            knocked.append(obj.id)
            details.append((obj.id, f"knocked {shift * 100:.1f} cm"))
        if not _on_shelf(obj, after.shelf) and _on_shelf(before.get(obj.id), before.shelf):
            details.append((obj.id, "left the shelf"))
    if missed and after == before:
        # The vacuum never held anything and nothing was touched: as if not executed.
        return Outcome("refused", lost[0][1], details=tuple(details))
    status, reason = "done", ""
    if prediction.status == "stopped":
        status, reason = "stopped", prediction.reason
    details += [(oid, f"touched by the arm's {link} in {segment}")
                for link, oid, segment in touched]
    if knocked or error > sim.done_tolerance or touched:
        status = "knocked"
        reason = (f"{', '.join(knocked)} moved" if knocked
                  else f"{moved} ended {error * 100:.1f} cm from where it should"
                  if error > sim.done_tolerance else "")
    if off_support:
        status, reason = "off_support", f"{moved} rests on {after.support[moved]}"
    if toppled:
        status, reason = "toppled", f"{', '.join(toppled)} toppled"
    if lost:
        status, reason = "suction_lost", f"{moved} fell off the suction cup ({lost[0][1]})"
    if touched:  # whatever it led to, the contact the plan did not foresee is named
        link, oid, segment = touched[0]
        met = f"the arm's {link} met {oid} in {segment}"
        reason = f"{met}: {reason}" if reason else met
    return Outcome(status, reason, blocked_by=prediction.blocked_by, details=tuple(details))


def _on_shelf(obj: ShelfObject, shelf: ShelfConfig) -> bool:
    """Whether ``obj``'s footprint centre is over the shelf floor and it is not below it."""
    (x0, x1), (y0, y1) = shelf.x_range, shelf.y_range
    x, y, z = obj.position
    return x0 <= x <= x1 and y0 <= y <= y1 and z >= -SUPPORT_GAP


def _distance(a: ShelfObject, b: ShelfObject) -> float:
    return float(np.linalg.norm(np.subtract(a.position, b.position)))


