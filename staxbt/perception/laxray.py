"""LAX-RAY (paper §4.1): the occupancy distribution learned from depth, trained here.

``[perception] occupancy = "learned"`` replaces the distribution P_t that the history and the
policies read (every aspect ratio) by this network's; the exact computation still gives the
seen target's bound and its expected size (:mod:`staxbt.perception.occupancy`), which ask
which poses are possible, not how likely a column is.

The network is a small fully convolutional encoder-decoder over the level view's depth image as
the exact occupancy reads it (restored, rectified) with its no-depth pixels and the target's
visible pixels as two more channels. It works at half the frame's resolution, with a column
context at its coarsest level (a hidden target's columns depend on each column's whole depth
profile) and a learned 2x upsampling at the end, so its output is one logit per pixel of the
frame and aspect ratio. A softmax over each ratio's pixels is its 2-D distribution; the column
sums are P_t, with columns under ``cutoff`` of the uniform share ruled out (zero), as the exact
distribution rules them out. ``python -m staxbt.learn`` makes the data, trains and evaluates.

torch is needed only here (``pip install -e '.[learn]'``), imported when a model is loaded.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "staxbt-laxray/1"
DEFAULT_MODEL = Path(__file__).resolve().parents[2] / "assets" / "laxray.pt"
DEPTH_SCALE = 2.0  # m: depth is fed divided by this (the shelf's back lies within 1.6 m)


class LearnedModelError(Exception):
    """The weights file is missing, unreadable or not a LAX-RAY model for this camera."""


def network_inputs(depth: np.ndarray, target_mask: np.ndarray | None) -> np.ndarray:
    """(3, H, W) float32: depth / DEPTH_SCALE (0 where none), no-depth, target pixels."""
    depth = np.asarray(depth, np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    mask = np.zeros(depth.shape, bool) if target_mask is None else target_mask
    return np.stack([np.where(valid, depth, 0.0) / DEPTH_SCALE, ~valid, mask]).astype(np.float32)


def build_network(ratios: int, width: int = 16) -> Any:
    """The untrained network: ``ratios`` output channels, ``width`` channels at its base."""
    import torch
    from torch import nn
    from torch.nn import functional

    def conv(cin: int, cout: int, stride: int = 1) -> nn.Module:
        return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1), nn.ReLU(inplace=True))

    w = width

    def _up(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        return functional.interpolate(x, size=like.shape[-2:], mode="nearest")

    class LaxRay(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.e1 = conv(3, w // 2, 2)  # 1/2
            self.e2 = conv(w // 2, w, 2)  # 1/4
            self.e3 = conv(w, 2 * w, 2)  # 1/8
            self.e4 = conv(2 * w, 2 * w, 2)  # 1/16
            self.column = nn.Sequential(nn.Conv1d(2 * w, 2 * w, 5, 1, 2), nn.ReLU(inplace=True))
            self.d3 = conv(4 * w, 2 * w)
            self.d2 = conv(3 * w, w)
            self.d1 = conv(w + w // 2, w // 2)
            self.out = nn.ConvTranspose2d(w // 2, ratios, 2, 2)
            self.skip = nn.Conv2d(3, ratios, 1)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            e1 = self.e1(x)
            e2 = self.e2(e1)
            e3 = self.e3(e2)
            e4 = self.e4(e3)
            e4 = e4 + self.column(e4.mean(dim=2)).unsqueeze(2)
            d3 = self.d3(torch.cat([_up(e4, e3), e3], 1))
            d2 = self.d2(torch.cat([_up(d3, e2), e2], 1))
            d1 = self.d1(torch.cat([_up(d2, e1), e1], 1))
            return self.out(d1) + self.skip(x)

    return LaxRay()


def distributions(logits: Any) -> Any:
    """(B, R, H, W) logits -> per ratio a distribution over the frame's pixels."""
    b, r, h, w = logits.shape
    return logits.reshape(b, r, h * w).softmax(dim=-1).reshape(b, r, h, w)


def column_distribution(p2d: np.ndarray, cutoff: float) -> np.ndarray:
    """A 2-D distribution's column sums, columns under ``cutoff`` of the uniform share zeroed
    and the rest renormalised to 1."""
    p = p2d.sum(axis=0).astype(np.float64)
    p = np.where(p >= cutoff / len(p), p, 0.0)
    total = p.sum()
    return p / total if total > 0 else p


class LearnedOccupancy:
    """A trained LAX-RAY: P_t of every aspect ratio from a depth image and the target mask."""

    def __init__(self, checkpoint: dict[str, Any], path: Path) -> None:
        import torch

        self.path = path
        self.ratios = tuple(float(r) for r in checkpoint["ratios"])
        self.size = tuple(int(s) for s in checkpoint["size"])
        self.cutoff = float(checkpoint["cutoff"])
        self.card = dict(checkpoint.get("card", {}))
        self.net = build_network(len(self.ratios), int(checkpoint["width"]))
        try:
            self.net.load_state_dict(checkpoint["state"])
        except (RuntimeError, KeyError, TypeError) as exc:
            raise LearnedModelError(f"{path}: the weights do not fit the network: "
                                    f"{str(exc).splitlines()[0]}") from None
        self.net.eval()
        # One frame at a time, beside the rest of perception: one thread (more only contend
        # with the benchmark's other workers).
        torch.set_num_threads(1)
        self._torch = torch

    def predict(self, inputs: np.ndarray) -> np.ndarray:
        """(B, 3, H, W) network inputs -> (B, R, H, W) float32 2-D distributions."""
        torch = self._torch
        with torch.inference_mode():
            return distributions(self.net(torch.from_numpy(inputs))).numpy()

    def p1d(self, depth: np.ndarray, target_mask: np.ndarray | None,
            ) -> dict[float, np.ndarray]:
        """Aspect ratio -> the 1-D distribution over columns (sums to 1, or 0 everywhere)."""
        if depth.shape != self.size:
            raise LearnedModelError(f"{self.path}: trained on {self.size[1]}x{self.size[0]} "
                                    f"frames, given {depth.shape[1]}x{depth.shape[0]}")
        p2d = self.predict(network_inputs(depth, target_mask)[None])[0]
        return {r: column_distribution(p2d[k], self.cutoff) for k, r in enumerate(self.ratios)}


def load(path: str | Path | None = None) -> LearnedOccupancy:
    """The model in ``path`` (default: the shipped ``assets/laxray.pt``), or LearnedModelError
    naming the file and what is wrong with it."""
    return _load(Path(path) if path else DEFAULT_MODEL)


@lru_cache(maxsize=4)
def _load(path: Path) -> LearnedOccupancy:
    try:
        import torch
    except ImportError:
        raise LearnedModelError("the learned occupancy needs torch: pip install -e '.[learn]'"
                                ) from None
    if not path.is_file():
        raise LearnedModelError(f"{path}: no such weights file (train one with python -m "
                                "staxbt.learn train, or ship assets/laxray.pt)")
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for a damaged file
        raise LearnedModelError(f"{path}: not a readable torch file "
                                f"({type(exc).__name__}: {str(exc).splitlines()[0][:120]})"
                                ) from None
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != FORMAT:
        raise LearnedModelError(f"{path}: not a LAX-RAY model (format {FORMAT!r} expected)")
    missing = [k for k in ("ratios", "size", "cutoff", "width", "state") if k not in checkpoint]
    if missing:
        raise LearnedModelError(f"{path}: the model lacks {', '.join(missing)}")
    return LearnedOccupancy(checkpoint, path)
