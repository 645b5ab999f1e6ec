"""What a real depth camera makes of a frame: the sensor models and the depth encodings.

A simulated robot renders exact frames; :class:`Sensor` turns each into what the configured
camera would deliver (``[sensor] model``):

* ``ideal``: the exact frame, unchanged (the paper's tables).
* ``carmine``: the Fetch head camera, a structured-light Carmine 1.09. Axial noise
  sigma_z = a + b (z - z0)^2 m (Nguyen, Izadi & Lovell 2012), lateral jitter of sigma_L pixels,
  no return in the projector's shadow beside near edges and, by chance, on depth edges, 1 mm
  quantisation; delivered as 16UC1 millimetres with 0 for no return (openni2's format).
* ``l515``: the paper's RealSense L515 (lidar): noise proportional to depth, a per-frame bias,
  mixed ("flying") pixels and dropouts on depth edges, 1 mm quantisation (realsense-ros
  rescales to 16UC1 millimetres).

RGB gets per-pixel noise and a per-frame brightness gain (auto exposure) under both models.
A simulator's privileged fields (the target's label and its pixel count alone) are dropped
from a noisy frame, as no real camera supplies them; the instance segmentation stays (the
simulator's; with ``[perception] segmentation = "rgbd"`` the robot drops it too and perception
segments RGB-D itself).

:func:`depth_metres` reads any of the encodings perception accepts: 16UC1 millimetres with 0
for no return, 32FC1 metres with NaN, and float metres.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from staxbt.config import SensorConfig
from staxbt.render.observation import Observation


def depth_metres(depth: np.ndarray) -> np.ndarray:
    """Depth (H, W) in float64 metres with NaN where the camera returned nothing.

    Integer images are millimetres with 0 for no return (16UC1); float images are metres with
    NaN, inf or 0 for no return (32FC1, or the simulator's float metres).
    """
    depth = np.asarray(depth)
    if np.issubdtype(depth.dtype, np.integer):
        out = depth.astype(np.float64) / 1000.0
        out[depth <= 0] = np.nan
        return out
    out = depth.astype(np.float64)
    out[~np.isfinite(out) | (out <= 0)] = np.nan
    return out


def axial_sigma(config: SensorConfig, z: np.ndarray | float) -> np.ndarray:
    """Standard deviation (m) of one pixel's depth at depth ``z`` (m) under the model."""
    z = np.asarray(z, dtype=np.float64)
    if config.model == "carmine":
        a, b, z0 = config.carmine_axial
        return a + b * (z - z0) ** 2
    if config.model == "l515":
        return config.l515_noise_per_m * z
    return np.full(z.shape, 1e-4)  # ideal: float32 rounding and below


def depth_error_bound(config: SensorConfig, z: np.ndarray | float) -> np.ndarray:
    """A systematic error (m) every pixel of one frame may share (the l515's bias)."""
    z = np.asarray(z, dtype=np.float64)
    return config.l515_bias * z if config.model == "l515" else np.zeros(z.shape)


class Sensor:
    """The configured camera model, drawing its noise from one seeded stream per episode."""

    def __init__(self, config: SensorConfig, seed: int) -> None:
        self.config = config
        self._seed = int(seed) % 2**63
        self._frames = 0

    def apply(self, obs: Observation) -> Observation:
        """The frame as the camera would deliver it (the exact frame for ``ideal``)."""
        if self.config.model == "ideal":
            return obs
        rng = np.random.default_rng((self._seed, self._frames))
        self._frames += 1
        depth = _carmine(obs, self.config, rng) if self.config.model == "carmine" \
            else _l515(obs, self.config, rng)
        return replace(obs, depth=_millimetres(depth, self.config.quantum),
                       rgb=_noisy_rgb(obs.rgb, self.config, rng), target_label=None,
                       target_pixels_alone=None)


def _jittered(z: np.ndarray, sigma_px: float, rng: np.random.Generator) -> np.ndarray:
    """Each pixel reads the depth of a neighbour a rounded Gaussian offset away."""
    h, w = z.shape
    dv = np.rint(rng.normal(0.0, sigma_px, z.shape)).astype(np.int64)
    du = np.rint(rng.normal(0.0, sigma_px, z.shape)).astype(np.int64)
    rows = np.clip(np.arange(h)[:, None] + dv, 0, h - 1)
    cols = np.clip(np.arange(w)[None, :] + du, 0, w - 1)
    return z[rows, cols]


def _edges(z: np.ndarray, step: float) -> np.ndarray:
    """Pixels with a 4-neighbour more than ``step`` nearer or farther."""
    edge = np.zeros(z.shape, bool)
    dv = np.abs(np.diff(z, axis=0)) > step
    du = np.abs(np.diff(z, axis=1)) > step
    edge[1:] |= dv
    edge[:-1] |= dv
    edge[:, 1:] |= du
    edge[:, :-1] |= du
    return edge


def _projector_shadow(z: np.ndarray, f: float, baseline: float) -> np.ndarray:
    """Pixels the projector cannot light: a nearer surface lies on the projector's ray.

    The projector sits ``baseline`` along the camera's +x (image right), so a point at column
    u and depth z appears at u - f b / z to it; a point is shadowed when some pixel to its
    right appears at or left of it to the projector.
    """
    u = np.arange(z.shape[1])[None, :]
    u_proj = u - f * baseline / z
    right_min = np.minimum.accumulate(u_proj[:, ::-1], axis=1)[:, ::-1]
    beyond = np.hstack([right_min[:, 1:], np.full((z.shape[0], 1), np.inf)])
    return beyond < u_proj - 0.5


def _carmine(obs: Observation, c: SensorConfig, rng: np.random.Generator) -> np.ndarray:
    exact = obs.depth.astype(np.float64)
    z = _jittered(exact, c.carmine_lateral_px, rng)
    z = z + rng.normal(0.0, 1.0, z.shape) * axial_sigma(c, z)
    lost = _projector_shadow(exact, obs.camera.fx, c.carmine_baseline)
    lost |= _edges(exact, c.edge_step) & (rng.random(z.shape) < c.carmine_edge_dropout)
    z[lost] = 0.0
    return z


def _l515(obs: Observation, c: SensorConfig, rng: np.random.Generator) -> np.ndarray:
    exact = obs.depth.astype(np.float64)
    z = _jittered(exact, c.l515_lateral_px, rng)
    edge = _edges(exact, c.edge_step)
    near, far = _neighbour_range(exact)
    flying = edge & (rng.random(z.shape) < c.l515_flying_pixels)
    z = np.where(flying, near + rng.random(z.shape) * (far - near), z)
    bias = rng.uniform(-1.0, 1.0) * c.l515_bias
    z = z * (1.0 + bias) + rng.normal(0.0, 1.0, z.shape) * axial_sigma(c, z)
    z[edge & ~flying & (rng.random(z.shape) < c.l515_edge_dropout)] = 0.0
    return z


def _neighbour_range(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest and farthest depth among each pixel and its 4-neighbours."""
    pad = np.pad(z, 1, mode="edge")
    stack = np.stack([pad[1:-1, 1:-1], pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2],
                      pad[1:-1, 2:]])
    return stack.min(axis=0), stack.max(axis=0)


def _millimetres(z: np.ndarray, quantum: float) -> np.ndarray:
    """16UC1: depth rounded to ``quantum`` and written in millimetres, 0 for no return."""
    steps = np.rint(np.where(np.isfinite(z) & (z > 0), z, 0.0) / quantum) * quantum
    return np.clip(np.rint(steps * 1000.0), 0, 65535).astype(np.uint16)


def _noisy_rgb(rgb: np.ndarray | None, c: SensorConfig,
               rng: np.random.Generator) -> np.ndarray | None:
    if rgb is None:
        return None
    gain = rng.uniform(*c.rgb_gain)
    noisy = rgb.astype(np.float64) * gain + rng.normal(0.0, c.rgb_noise, rgb.shape)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
