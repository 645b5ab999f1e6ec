"""The belief picture (like the paper's Figure 3A): check the belief by eye.

The RGB image carries the target's 2-D occupancy distribution as a pink tint and the ranked
top actions as numbered arrows, from each object to where the action would put it (push
yellow, rearrange cyan, destack orange, stack magenta; an executed action white and thicker);
the legend names each numbered action. The depth image beside it carries the same tint. Under
them, two bar charts over the image columns: P_t, the 1-D distribution of this observation, and
P'_t, its history min(P_t, P'_{t-1}), which the policies score.

Drawn with matplotlib's object API (no pyplot): :func:`belief_figure` gives the figure, whose
text a test can read, and :func:`belief_overlay` its pixels.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from staxbt.perception.belief import Belief
from staxbt.render.images import depth_to_rgb, figure_rgb, label_objects
from staxbt.world.action import Action
from staxbt.world.objects import FLOOR

PINK = np.array([255, 60, 170], float)
KIND_COLOURS = {"push": (255, 220, 0), "rearrange": (0, 220, 255), "destack": (255, 140, 0),
                "stack": (230, 0, 230)}
EXECUTED = (255, 255, 255)
P_COLOUR, HISTORY_COLOUR = "#e8368f", "#1f4e9c"
TOP = 5
_DPI = 100
# The layout, in figure pixels: left margin, gap between the panels, the legend column's
# width, the bar charts' row (with their titles and axis labels).
_MARGIN, _GAP, _LEGEND_PX, _BARS_PX = 60, 60, 500, 250


def _tint(image: np.ndarray, p2d: np.ndarray) -> np.ndarray:
    peak = float(p2d.max())
    alpha = (0.75 * p2d / peak)[..., None] if peak > 0 else np.zeros((*p2d.shape, 1))
    return (image * (1 - alpha) + PINK * alpha).astype(np.uint8)


def _rgb(colour: tuple[int, int, int]) -> tuple[float, float, float]:
    return tuple(c / 255 for c in colour)


def _arrow_ends(belief: Belief, action: Action) -> tuple[tuple[float, float], tuple[float, float]]:
    """Image points (u, v) of the object's visible centre and of where the action puts it."""
    obs = belief.observation
    obj = belief.object(action.object_id)
    rows, cols = np.nonzero(obs.segmentation == obj.label)
    start = (float(cols.mean()) + 0.5, float(rows.mean()) + 0.5)
    p = obj.estimate
    cx, cy = p.centre
    z = (p.z0 + p.z1) / 2
    u, v, _ = obs.camera.project(np.array([cx + action.dx, cy + action.dy, z + action.dz]))
    return start, (float(u), float(v))


def labelled(actions: Sequence[Action], top: int = TOP,
             executed: Action | None = None) -> list[tuple[str, Action]]:
    """The arrows drawn, with their labels: the first ``top`` of the ranking numbered 1..top,
    and the executed action (labelled with its rank when it is among them, else "executed")."""
    out = [(str(i + 1), a) for i, a in enumerate(actions[:top])]
    if executed is not None and not any(a.key == executed.key for _, a in out):
        out.append(("executed", executed))
    return out


def _draw_arrows(ax, belief: Belief, arrows: list[tuple[str, Action]],
                 executed: Action | None) -> None:
    from matplotlib import patheffects

    outline = [patheffects.withStroke(linewidth=4, foreground="black")]
    for label, action in arrows:
        if not belief.has(action.object_id):
            continue
        chosen = executed is not None and action.key == executed.key
        colour = _rgb(EXECUTED if chosen else KIND_COLOURS[action.kind])
        start, end = _arrow_ends(belief, action)
        ax.annotate("", xy=end, xytext=start, arrowprops={
            "arrowstyle": "-|>", "color": colour, "lw": 3.0 if chosen else 1.8,
            "mutation_scale": 16, "path_effects": outline})
        ax.text(*end, label if label != "executed" else "E", color="black", fontsize=9,
                fontweight="bold", ha="center", va="center",
                bbox={"boxstyle": "circle,pad=0.2", "fc": colour, "ec": "black", "lw": 0.8})


def _place(figure, size: tuple[int, int], x: int, y: int, w: int, h: int):
    """An axes at (x, y) pixels from the figure's top left, ``w`` x ``h`` pixels."""
    return figure.add_axes((x / size[0], 1 - (y + h) / size[1], w / size[0], h / size[1]))


def _image(ax, picture: np.ndarray, title: str) -> None:
    ax.imshow(picture, interpolation="nearest")
    ax.set_title(title, fontsize=10)
    ax.set_xticks([])
    ax.set_yticks([])


def _bars(ax, values: np.ndarray, colour: str, title: str) -> None:
    ax.stairs(values, np.arange(len(values) + 1), fill=True, color=colour)  # one patch: fast
    ax.set_xlim(0, len(values))
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("image column u (px)", fontsize=9)
    ax.set_ylabel("target pixels expected", fontsize=9)
    ax.tick_params(labelsize=8)
    ax.grid(alpha=0.3)


def _legend(ax, arrows: list[tuple[str, Action]], executed: Action | None, ranked_by: str,
            count: int) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    ax.set_axis_off()
    if arrows:
        shown = sum(label.isdigit() for label, _ in arrows)
        title = (f"top {shown} of {count} actions" + (f", ranked by {ranked_by}" if ranked_by
                                                        else "") if shown else "the action")
        handles = [Line2D([], [], color=_rgb(EXECUTED if executed is not None and
                                             a.key == executed.key else KIND_COLOURS[a.kind]),
                          lw=3, path_effects=_outlined()) for _, a in arrows]
        names = [f"{'E' if label == 'executed' else label}  {_short(a)}"
                 + (" (executed)" if executed is not None and a.key == executed.key
                    and label != "executed" else "") for label, a in arrows]
        ax.add_artist(ax.legend(handles, names, title=title, loc="upper left", fontsize=8,
                                title_fontsize=9, frameon=False))
    key = [Line2D([], [], color=_rgb(c), lw=3, path_effects=_outlined())
           for c in KIND_COLOURS.values()]
    key += [Line2D([], [], color="white", lw=3, path_effects=_outlined()),
            Patch(color=_rgb(tuple(PINK.astype(int)))), Patch(color=P_COLOUR),
            Patch(color=HISTORY_COLOUR)]
    ax.legend(key, [*KIND_COLOURS, "executed action", "tint: where the target could be (2-D)",
                    "P_t (this observation)", "P'_t (history)"],
              title="colours", loc="lower left", bbox_to_anchor=(0, 0.08), fontsize=8,
              title_fontsize=9, frameon=False)
    ax.text(0.02, 0.02, "arrows: from an object to where the action puts it;\n"
            "image right is shelf -x", transform=ax.transAxes, fontsize=8, va="bottom")


def _outlined() -> list:
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=5, foreground="black")]


def _short(action: Action) -> str:
    """An action's description, short enough for the legend."""
    if action.kind == "push":
        return action.describe()
    where = "the floor" if action.support == FLOOR else action.support
    dx, dy, dz = (round(d, 2) or 0.0 for d in (action.dx, action.dy, action.dz))  # no -0.00
    return f"{action.kind} {action.object_id} onto {where}: dx {dx:+.2f}, dy {dy:+.2f}, " \
        f"dz {dz:+.2f} m"


def overlay_size(width: int, height: int, scale: int = 2, titled: bool = False
                 ) -> tuple[int, int]:
    """The picture's (width, height) in pixels for a ``width`` x ``height`` camera."""
    return (_MARGIN + 2 * width * scale + _GAP + _LEGEND_PX,
            34 * titled + 26 + height * scale + _BARS_PX)


def belief_figure(belief: Belief, actions: Sequence[Action] = (),
                  executed: Action | None = None, *, scale: int = 2, top: int = TOP,
                  ranked_by: str = "", count: int | None = None, title: str = ""):
    """The belief picture as a matplotlib ``Figure``.

    ``actions`` are ranked, best first (``count``: how many were ranked, when only the head
    is given); the first ``top`` are drawn and numbered. ``executed`` is the action a step
    made, ``title`` a line above the whole picture. ``scale`` is image pixels per camera pixel.
    """
    from matplotlib.figure import Figure

    obs = belief.observation
    occ = belief.occupancy[belief.target_ratio]
    cam = obs.camera
    pw, ph = cam.width * scale, cam.height * scale
    top_px = 34 * bool(title) + 26
    size = overlay_size(cam.width, cam.height, scale, bool(title))
    figure = Figure(figsize=(size[0] / _DPI, size[1] / _DPI), dpi=_DPI)
    near, far = cam.position[1] - 0.25, cam.position[1] + 0.25
    arrows = labelled(actions, top, executed)
    # Image axes are placed by pixel, one figure pixel per picture pixel: nothing resamples.
    rgb_ax = _place(figure, size, _MARGIN, top_px, pw, ph)
    _image(rgb_ax, _tint(obs.rgb.astype(float), occ.p2d),
           f"RGB after {belief.step} step(s): visibility {belief.visibility:.2f}, "
           f"{len(belief.objects)} objects seen")
    _draw_arrows(rgb_ax, belief, arrows, executed)
    depth_ax = _place(figure, size, _MARGIN + pw + _GAP, top_px, pw, ph)
    _image(depth_ax, _tint(depth_to_rgb(obs.depth, near, far).astype(float), occ.p2d),
           "depth (near = bright), the same tint, the objects seen")
    names = {o.label: o.id for o in belief.objects}
    if obs.target_label is not None:
        names[obs.target_label] = "target"
    label_objects(depth_ax, obs.segmentation, names)
    bars_y, bars_h = top_px + ph + 40, _BARS_PX - 90
    _bars(_place(figure, size, _MARGIN, bars_y, pw, bars_h), occ.p1d, P_COLOUR,
          f"P_t: this observation (target aspect ratio {belief.target_ratio:g})")
    _bars(_place(figure, size, _MARGIN + pw + _GAP, bars_y, pw, bars_h), belief.p_target,
          HISTORY_COLOUR, "P'_t: the history min(P_t, P'_{t-1}), as the policies score it")
    _legend(_place(figure, size, _MARGIN + 2 * pw + _GAP + 10, top_px, _LEGEND_PX - 20,
                   size[1] - top_px - 10), arrows, executed, ranked_by,
            len(actions) if count is None else count)
    if title:
        figure.text(0.5, 1 - 8 / size[1], title, ha="center", va="top", fontsize=11,
                    fontweight="bold")
    return figure


def belief_overlay(belief: Belief, actions: Sequence[Action] = (),
                   executed: Action | None = None, **options) -> np.ndarray:
    """The pixels (H, W, 3) uint8 of :func:`belief_figure` (same arguments)."""
    return figure_rgb(belief_figure(belief, actions, executed, **options))

