"""Turning depth and segmentation images into pictures a person can look at."""

from __future__ import annotations

import colorsys
from pathlib import Path

import numpy as np
from PIL import Image


def depth_to_rgb(depth: np.ndarray, near: float | None = None,
                 far: float | None = None) -> np.ndarray:
    """Grey levels, near = bright; the range defaults to the image's own."""
    finite = depth[np.isfinite(depth)]
    near = float(finite.min()) if near is None else near
    far = float(finite.max()) if far is None else far
    scaled = 1.0 - np.clip((depth - near) / max(far - near, 1e-9), 0.0, 1.0)
    grey = (40 + 215 * scaled).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=-1)


def label_color(label: int) -> tuple[int, int, int]:
    """A distinct colour per label (golden-ratio hues); label 0 (shelf) is dark grey."""
    if label == 0:
        return (50, 50, 50)
    hue = (label * 0.618033988749895) % 1.0
    r, g, b = colorsys.hsv_to_rgb(hue, 0.75, 0.95)
    return (int(r * 255), int(g * 255), int(b * 255))


def segmentation_to_rgb(segmentation: np.ndarray) -> np.ndarray:
    """Each label in its :func:`label_color`."""
    labels = np.unique(segmentation)
    palette = np.zeros((int(labels.max()) + 1, 3), np.uint8)
    for label in labels:
        palette[label] = label_color(int(label))
    return palette[segmentation]


def save_png(image: np.ndarray, path: str | Path, scale: int = 1) -> None:
    """Write ``image`` (H, W, 3) uint8 as PNG, each pixel repeated ``scale`` times."""
    if scale > 1:
        image = np.kron(image, np.ones((scale, scale, 1), np.uint8))
    Image.fromarray(image).save(path)


def figure_rgb(figure) -> np.ndarray:
    """The pixels of a matplotlib ``Figure`` (H, W, 3) uint8, drawn off-screen (no pyplot, so
    no global state and no display needed)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def label_objects(ax, segmentation: np.ndarray, names: dict[int, str],
                  fontsize: float = 8) -> None:
    """Each named label's name on a matplotlib image axes, at the centre of its visible
    pixels (a label with none is left out)."""
    for label, name in names.items():
        rows, cols = np.nonzero(segmentation == label)
        if len(rows):
            ax.text(cols.mean() + 0.5, rows.mean() + 0.5, name, fontsize=fontsize, ha="center",
                    va="center", color="black",
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none",
                          "alpha": 0.8})


def titled_panels(panels: list[np.ndarray], titles: list[str], title: str = "",
                  scale: int = 2):
    """The images left to right, each under its title, ``title`` above all, as a matplotlib
    ``Figure`` (one figure pixel per image pixel at ``scale``: nothing is resampled); its
    image axes are ``figure.axes``, in order."""
    from matplotlib.figure import Figure

    gap, head = 16, 24 + 30 * bool(title)
    widths = [im.shape[1] * scale for im in panels]
    height = max(im.shape[0] for im in panels) * scale
    size = (sum(widths) + gap * (len(panels) + 1), head + height + gap)
    figure = Figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    x = gap
    for im, w, name in zip(panels, widths, titles, strict=True):
        h = im.shape[0] * scale
        ax = figure.add_axes((x / size[0], 1 - (head + h) / size[1], w / size[0], h / size[1]))
        ax.imshow(im, interpolation="nearest")
        ax.set_title(name, fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
        x += w + gap
    if title:
        figure.text(0.5, 1 - 8 / size[1], title, ha="center", va="top", fontsize=11,
                    fontweight="bold")
    return figure
