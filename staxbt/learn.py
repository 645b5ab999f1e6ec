"""``python -m staxbt.learn``: LAX-RAY's data, training and evaluation (paper §4.1, §5).

    python -m staxbt.learn dataset --count 6000 --sensor carmine --seed 0 --out runs/lax/carmine
    python -m staxbt.learn train --data runs/lax/carmine runs/lax/ideal --out runs/lax/model
    python -m staxbt.learn eval --data runs/lax/heldout-carmine [--model FILE]

**dataset**: frames of generated shelves (6 to 20 objects) and of shelves reached from them by
up to six random feasible first-order actions (so mid-search frames, the target partly seen
included, are in it too), each seen by the configured camera under ``--sensor`` and perceived
as a trial would (restored, rectified), with the exact occupancy of the *exact* frame of the
same shelf as its label: the network learns what the geometry says, from what the camera
gives. Frame i depends only on (seed, i), so a dataset is the same however many workers made
it; shards of ``SHARD`` frames (``shard-00000.npz`` ...) are written whole or not at all, and a
command run again makes only the missing ones.

**train**: the network of :mod:`staxbt.perception.laxray` with Adam (its rate decayed along a
cosine over ``--steps``) on the sum over aspect
ratios of two cross-entropies against the exact distribution (less its entropy, so a perfect
fit scores 0): the 2-D one on 4x4 blocks of pixels and the 1-D one over columns. It streams
the shards (one in memory at a time), shows a progress bar, keeps ``checkpoint.pt`` in
``--out`` (every ``--save-every`` steps, on Ctrl-C, at the end) and resumes from it with
``--resume``; it stops after ``--steps`` steps or ``--minutes`` minutes and writes the model
``laxray.pt`` beside it.

**eval**: per frame, the total variation distance between the learned and the exact 1-D
distributions (both normalised), and whether the target's true column keeps a probability
above zero; the same for the exact computation run on the frame itself (under a sensor model
it is not the label's). Exit status: 0, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from staxbt.actions.generate import generate_actions
from staxbt.actions.planning import scene_from_state
from staxbt.cli import CliError, add_config_argument, load_config, register_bad_input, run_cli
from staxbt.config import SENSOR_MODELS, Config
from staxbt.executors import EXECUTORS, ExecutorError, Failed, run_tasks
from staxbt.perception.belief import Belief, occupancy_depth, perceive
from staxbt.perception.laxray import (
    DEFAULT_MODEL,
    FORMAT,
    LearnedModelError,
    build_network,
    column_distribution,
    distributions,
    load,
    network_inputs,
)
from staxbt.perception.rectify import needs_rectifying
from staxbt.render.camera import Camera
from staxbt.render.observation import observe_state
from staxbt.render.renderer import visibility_for
from staxbt.render.sensor import Sensor
from staxbt.world.first_order import apply_action
from staxbt.world.generate import generate_scene
from staxbt.world.state import ShelfState

register_bad_input(LearnedModelError, ExecutorError)

SHARD = 200  # frames per shard file
POOL = 4  # the 2-D label's blocks: POOL x POOL pixels
OBJECTS = (6, 20)  # objects per generated shelf, inclusive
MAX_ACTIONS = 6  # random feasible actions from a generated shelf
DEPTH_UNIT = 1e-4  # m: stored depth is uint16 in tenths of a millimetre (0: none)
CUTOFF = 0.05  # of the uniform share: columns below it are ruled out (zero)


# --- dataset --------------------------------------------------------------------------------

@dataclass(frozen=True)
class Frame:
    """One labelled frame."""

    depth: np.ndarray  # (H, W) metres, NaN where none: what the occupancy reads
    mask: np.ndarray  # (H, W) bool: the target's visible pixels
    label_2d: np.ndarray  # (R, H/POOL, W/POOL) the exact distribution, in blocks, sums to 1
    label_1d: np.ndarray  # (R, W) the exact 1-D distribution, sums to 1 (or all 0)
    frame_1d: np.ndarray  # (R, W) the exact computation on this frame itself, normalised
    target_u: int  # the true target's column (its centre)
    n_objects: int


def _normalised(p: np.ndarray) -> np.ndarray:
    total = p.sum()
    return p / total if total > 0 else np.zeros_like(p)


def _config_for(config: Config, sensor: str) -> Config:
    return replace(config, sensor=replace(config.sensor, model=sensor))


def _random_state(state: ShelfState, rng: np.random.Generator, config: Config,
                  camera: Camera) -> ShelfState:
    """``state`` after up to MAX_ACTIONS random feasible first-order actions."""
    for _ in range(int(rng.integers(0, MAX_ACTIONS + 1))):
        actions = generate_actions(scene_from_state(state), config, camera)
        order = rng.permutation(len(actions))
        for k in order[:8]:  # the first few drawn; one that is refused gives way to the next
            result = apply_action(state, actions[int(k)], config.actions)
            if result.status == "done":
                state = result.state
                break
    return state


def _labels(belief: Belief) -> tuple[np.ndarray, np.ndarray]:
    ratios = sorted(belief.occupancy)
    p2d = [_normalised(belief.occupancy[r].p2d) for r in ratios]
    h, w = p2d[0].shape
    blocks = np.stack([p.reshape(h // POOL, POOL, w // POOL, POOL).sum(axis=(1, 3))
                       for p in p2d])
    return blocks.astype(np.float32), np.stack([p.sum(axis=0) for p in p2d]).astype(np.float32)


def exact_config(config: Config) -> Config:
    """The config whose perception gives the labels: exact frames, the simulator's labels, the
    exact occupancy."""
    exact = _config_for(config, "ideal")
    return replace(exact, perception=replace(exact.perception, occupancy="exact",
                                              segmentation="simulator"))


def frame_state(rng: np.random.Generator, exact: Config, level: Camera) -> ShelfState:
    """The shelf of a frame: generated, then moved at random (the first draws of ``rng``)."""
    n = int(rng.integers(OBJECTS[0], OBJECTS[1] + 1))
    scene = generate_scene(n, int(rng.integers(2**62)), exact, visibility_for(exact))
    return _random_state(scene.state, rng, exact, level)


def make_frame(index: int, seed: int, config: Config) -> Frame:
    """Frame ``index`` of the dataset of ``seed``, under ``config``'s sensor model."""
    rng = np.random.default_rng((seed, index))
    exact = exact_config(config)
    level = Camera.from_config(config.camera)
    state = frame_state(rng, exact, level)
    truth = perceive(observe_state(state, level), exact)
    label_2d, label_1d = _labels(truth)
    sensing = replace(config, perception=replace(config.perception, occupancy="exact"))
    camera = Camera.sensing(sensing.camera, sensing.sensor)
    frame = Sensor(sensing.sensor, int(rng.integers(2**62))).apply(observe_state(state, camera))
    seen = perceive(frame, sensing)
    rectified = needs_rectifying(camera, level)
    depth = occupancy_depth(seen.observation, seen.target_mask, rectified)
    t = state.target.prism
    u, _, _ = level.project(np.array([(t.x0 + t.x1) / 2, (t.y0 + t.y1) / 2, t.z1 / 2]))
    frame_1d = np.stack([_normalised(seen.occupancy[r].p1d) for r in sorted(seen.occupancy)])
    return Frame(np.asarray(depth, np.float64), seen.target_mask.copy(), label_2d, label_1d,
                 frame_1d.astype(np.float32), int(np.clip(u, 0, level.width - 1)),
                 len(state.objects))


def _pack(frames: list[Frame], ratios: list[float]) -> dict[str, np.ndarray]:
    depth = np.stack([f.depth for f in frames])
    stored = np.where(np.isfinite(depth) & (depth > 0),
                      np.clip(np.round(depth / DEPTH_UNIT), 1, 65535), 0).astype(np.uint16)
    return {"depth": stored, "mask": np.packbits(np.stack([f.mask for f in frames]), axis=-1),
            "label_2d": np.stack([f.label_2d for f in frames]),
            "label_1d": np.stack([f.label_1d for f in frames]),
            "frame_1d": np.stack([f.frame_1d for f in frames]),
            "target_u": np.array([f.target_u for f in frames], np.int32),
            "n_objects": np.array([f.n_objects for f in frames], np.int32),
            "ratios": np.array(ratios)}


def unpack_inputs(shard: dict[str, np.ndarray]) -> np.ndarray:
    """(N, 3, H, W) network inputs of a shard's frames."""
    width = shard["label_1d"].shape[-1]
    depth = shard["depth"].astype(np.float64) * DEPTH_UNIT
    depth[shard["depth"] == 0] = np.nan
    masks = np.unpackbits(shard["mask"], axis=-1, count=width).astype(bool)
    return np.stack([network_inputs(d, m) for d, m in zip(depth, masks, strict=True)])


def _shard_path(out: Path, k: int) -> Path:
    return out / f"shard-{k:05d}.npz"


def _write_shard(job: tuple[Path, int, int, int, Config]) -> int:
    out, k, count, seed, config = job
    frames = [make_frame(i, seed, config) for i in range(k * SHARD, min((k + 1) * SHARD, count))]
    path = _shard_path(out, k)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **_pack(frames, sorted(config.occupancy.aspect_ratios)))
    os.replace(tmp, path)  # whole or not at all
    return len(frames)


def make_dataset(out: Path, count: int, sensor: str, seed: int, config: Config,
                 workers: int = 1, progress: bool = True, executor: str = "local",
                 address: str | None = None) -> int:
    """Write the missing shards of a dataset (one task each, on ``executor``); returns the
    frames written now, or CliError naming the shards lost for good (made by a rerun)."""
    if count < 1:
        raise CliError(f"--count must be at least 1, got {count}")
    if sensor not in SENSOR_MODELS:
        raise CliError(f"--sensor must be one of {', '.join(SENSOR_MODELS)}, got {sensor!r}")
    out.mkdir(parents=True, exist_ok=True)
    config = _config_for(config, sensor)
    meta = {"count": count, "sensor": sensor, "seed": seed, "shard": SHARD,
            "camera": [config.camera.width, config.camera.height]}
    _check_meta(out, meta)
    shards = -(-count // SHARD)
    jobs = [(out, k, count, seed, config) for k in range(shards)
            if not _shard_path(out, k).exists()]
    bar = _bar(sum(min(SHARD, count - job[1] * SHARD) for job in jobs), "frame", progress)
    written, lost = 0, []
    for n in run_tasks(_write_shard, jobs, workers, executor=executor, address=address):
        if isinstance(n, Failed):
            lost.append(f"shard {n.item[1]} ({n.reason})")
            continue
        written += n
        bar.update(n)
    bar.close()
    if lost:
        raise CliError(f"{out}: {len(lost)} shard(s) lost, run the command again to make them: "
                       + "; ".join(lost))
    return written


def _check_meta(out: Path, meta: dict) -> None:
    path = out / "dataset.json"
    if path.exists():
        old = json.loads(path.read_text())
        if old != meta:
            raise CliError(f"{path}: this folder holds another dataset ({old}); use another "
                           "--out or the same arguments to finish it")
    else:
        path.write_text(json.dumps(meta, indent=1) + "\n")


def read_shards(folders: Sequence[Path]) -> list[Path]:
    """Every shard of the dataset folders, or CliError naming one that has none."""
    paths = []
    for folder in folders:
        found = sorted(folder.glob("shard-*[0-9].npz"))
        if not found:
            raise CliError(f"{folder}: no dataset shards (make them with python -m "
                           "staxbt.learn dataset)")
        paths += found
    return paths


def load_shard(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise CliError(f"{path}: not a readable dataset shard ({exc})") from None


# --- training -------------------------------------------------------------------------------

def loss_terms(logits, label_2d, label_1d):
    """Per-frame loss (B,): the two cross-entropies less the labels' entropies, summed over the
    aspect ratios that have a distribution (a frame with no possible pose has none)."""
    import torch
    from torch.nn import functional

    p = distributions(logits)
    blocks = functional.avg_pool2d(p, POOL) * POOL * POOL
    cols = p.sum(dim=2)
    tiny = 1e-12

    def kl(q, pred, dims):
        return (q * (torch.log(q + tiny) - torch.log(pred + tiny))).sum(dim=dims)

    has = (label_1d.sum(dim=-1) > 0.5).float()
    per = kl(label_2d, blocks, (2, 3)) + kl(label_1d, cols, (2,))
    return (per * has).sum(dim=1)


def _batches(paths: list[Path], batch: int, rng: np.random.Generator) -> Iterator[tuple]:
    """An epoch: shards in a random order, each shard's frames shuffled, in batches."""
    import torch

    for k in rng.permutation(len(paths)):
        shard = load_shard(paths[int(k)])
        inputs = unpack_inputs(shard)
        order = rng.permutation(len(inputs))
        for start in range(0, len(order), batch):
            pick = order[start:start + batch]
            yield (torch.from_numpy(inputs[pick]), torch.from_numpy(shard["label_2d"][pick]),
                   torch.from_numpy(shard["label_1d"][pick]))


@dataclass
class TrainSettings:
    steps: int = 6000
    minutes: float = 30.0
    batch: int = 8
    lr: float = 2e-3
    width: int = 16
    seed: int = 0
    save_every: int = 200


def train(data: Sequence[Path], out: Path, settings: TrainSettings, ratios: Sequence[float],
          size: tuple[int, int], resume: bool = False, progress: bool = True) -> dict:
    """Train (or go on training) and write ``out/laxray.pt``; returns the run's summary."""
    import torch

    paths = read_shards(data)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(settings.seed)
    net = build_network(len(ratios), settings.width)
    opt = torch.optim.Adam(net.parameters(), lr=settings.lr)
    state = {"step": 0, "epoch": 0, "seconds": 0.0, "losses": []}
    ckpt = out / "checkpoint.pt"
    if resume and ckpt.exists():
        saved = torch.load(ckpt, map_location="cpu", weights_only=False)
        net.load_state_dict(saved["net"])
        opt.load_state_dict(saved["opt"])
        state = saved["state"]
    elif resume:
        raise CliError(f"{ckpt}: no checkpoint to resume from")

    def save() -> None:
        tmp = ckpt.with_suffix(".tmp")
        torch.save({"net": net.state_dict(), "opt": opt.state_dict(), "state": state}, tmp)
        os.replace(tmp, ckpt)

    bar = _bar(settings.steps, "step", progress, initial=state["step"])
    start = time.perf_counter() - state["seconds"]
    budget = settings.minutes * 60.0
    try:
        while state["step"] < settings.steps and time.perf_counter() - start < budget:
            rng = np.random.default_rng((settings.seed, state["epoch"]))
            skip = state.get("in_epoch", 0)
            for i, (x, q2, q1) in enumerate(_batches(paths, settings.batch, rng)):
                if i < skip:
                    continue  # resumed mid-epoch: the batches already taken
                for group in opt.param_groups:  # cosine decay over the run's steps
                    group["lr"] = settings.lr * 0.5 * (1 + np.cos(np.pi * state["step"]
                                                                  / settings.steps))
                loss = loss_terms(net(x), q2, q1).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
                state["step"] += 1
                state["in_epoch"] = i + 1
                state["losses"].append(loss.item())
                state["seconds"] = time.perf_counter() - start
                bar.update(1)
                bar.set_postfix(loss=f"{np.mean(state['losses'][-50:]):.3f}")
                if state["step"] % settings.save_every == 0:
                    save()
                if state["step"] >= settings.steps or state["seconds"] >= budget:
                    break
            else:
                state["epoch"] += 1
                state["in_epoch"] = 0
    finally:
        state["seconds"] = time.perf_counter() - start
        save()
        bar.close()
    frames = sum(json.loads((d / "dataset.json").read_text())["count"] for d in data)
    summary = {"steps": state["step"], "epochs": round(state["step"] * settings.batch / frames, 2),
               "seconds": round(state["seconds"], 1), "frames": frames,
               "batch": settings.batch, "lr": settings.lr, "width": settings.width,
               "seed": settings.seed, "final_loss": float(np.mean(state["losses"][-200:]))
               if state["losses"] else None, "data": [str(d) for d in data],
               "command": "python -m staxbt.learn " + " ".join(sys.argv[1:])}
    write_model(out / "laxray.pt", net, ratios, size, settings.width, {"training": summary})
    return summary


def write_model(path: Path, net, ratios: Sequence[float], size: tuple[int, int], width: int,
                card: dict) -> None:
    import torch

    torch.save({"format": FORMAT, "ratios": [float(r) for r in ratios], "size": list(size),
                "width": width, "cutoff": CUTOFF, "state": net.state_dict(), "card": card},
               path)


# --- evaluation -----------------------------------------------------------------------------

def tv(p: np.ndarray, q: np.ndarray) -> float:
    """Total variation distance of two 1-D distributions (each normalised first)."""
    return 0.5 * float(np.abs(_normalised(p) - _normalised(q)).sum())


def _predicted(data: Sequence[Path], net, limit: int | None) -> Iterator[tuple]:
    """(shard, index in it, predicted 2-D distributions) of the frames of ``data``, at most
    ``limit``, predicted 16 at a time."""
    seen = 0
    for path in read_shards(data):
        shard = load_shard(path)
        inputs = unpack_inputs(shard)
        for start in range(0, len(inputs), 16):
            for j, p2d in enumerate(net.predict(inputs[start:start + 16])):
                if limit is not None and seen >= limit:
                    return
                seen += 1
                yield shard, start + j, p2d


def _mean(values: list) -> float | None:
    return float(np.mean(values)) if values else None


def evaluate(data: Sequence[Path], model_path: Path | None = None, limit: int | None = None,
             cutoff: float | None = None) -> dict:
    """The learned and the frame's exact distribution against the label, every aspect ratio
    and the target's own: mean TV, and the share of frames keeping the true column
    (``cutoff``: in place of the model's own)."""
    net = load(model_path)
    cutoff = net.cutoff if cutoff is None else cutoff
    tvs: dict[str, list[float]] = {"learned": [], "frame": []}
    keeps: dict[str, list[bool]] = {"learned": [], "frame": []}
    per_ratio: dict[float, list[float]] = {r: [] for r in net.ratios}
    frames = 0
    for shard, i, p2d in _predicted(data, net, limit):
        frames += 1
        ratios = [float(r) for r in shard["ratios"]]
        learned = [column_distribution(p2d[net.ratios.index(r)], cutoff) for r in ratios]
        for k, r in enumerate(ratios):
            if shard["label_1d"][i][k].sum() > 0:
                per_ratio[r].append(tv(learned[k], shard["label_1d"][i][k]))
        k = ratios.index(1.0) if 1.0 in ratios else 0  # the target's own aspect ratio
        label, u = shard["label_1d"][i][k], int(shard["target_u"][i])
        if label.sum() <= 0:
            continue
        for name, p in (("learned", learned[k]), ("frame", shard["frame_1d"][i][k])):
            tvs[name].append(tv(p, label))
            keeps[name].append(bool(p[u] > 0))
    return {"frames": frames, "scored": len(tvs["learned"]),
            "tv_learned": _mean(tvs["learned"]), "tv_frame_exact": _mean(tvs["frame"]),
            "keeps_true_learned": _mean(keeps["learned"]),
            "keeps_true_frame_exact": _mean(keeps["frame"]),
            "tv_learned_by_ratio": {str(r): _mean(v) for r, v in per_ratio.items()}}


# --- shipping -------------------------------------------------------------------------------

# A fixed sample the shipped model's card scores, for a test to score again.
SAMPLE = {"count": 16, "sensor": "ideal", "seed": 7}


def sample_metrics(model: Path, config: Config, workdir: Path) -> dict:
    """The metrics of ``model`` on :data:`SAMPLE` (generated into ``workdir``)."""
    folder = workdir / "sample"
    make_dataset(folder, SAMPLE["count"], SAMPLE["sensor"], SAMPLE["seed"], config,
                 progress=False)
    return evaluate([folder], model)


CUTOFFS = (0.0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7)  # of the uniform share
KEEP = 0.98  # the least share of frames whose true column the cutoff must keep


def calibrate(data: Sequence[Path], model: Path, limit: int = 400) -> tuple[float, list]:
    """The cutoff with the least mean TV among those that keep the true target column in at
    least KEEP of the frames of ``data`` (training data, never the held-out frames), and the
    scores of every one tried."""
    scores = []
    for c in CUTOFFS:
        m = evaluate(data, model, limit, cutoff=c)
        scores.append({"cutoff": c, "tv": m["tv_learned"], "keeps": m["keeps_true_learned"]})
    ok = [x for x in scores if x["keeps"] is not None and x["keeps"] >= KEEP] or scores[:1]
    return min(ok, key=lambda x: x["tv"])["cutoff"], scores


def ship(model: Path, out: Path, heldout: Sequence[Path], config: Config, command: str,
         workdir: Path, calibration: Sequence[Path] = ()) -> dict:
    """``model`` with its card (training, held-out and sample metrics) as ``out``, and the
    card as Markdown beside it; with ``calibration`` data, its cutoff chosen on them first."""
    import torch

    checkpoint = load(model)  # checks it
    card = dict(checkpoint.card)
    raw = torch.load(model, map_location="cpu", weights_only=True)
    if calibration:
        raw["cutoff"], card["calibration"] = calibrate(calibration, model)
        card["calibration_data"] = [str(d) for d in calibration]
        workdir.mkdir(parents=True, exist_ok=True)
        model = workdir / "calibrated.pt"  # what the held-out frames score
        torch.save(raw, model)
    card["heldout"] = {str(d): evaluate([d], model) for d in heldout}
    card["command"] = command
    raw["card"] = card
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save(raw, out)
    card["sample"] = sample_metrics(out, config, workdir)
    raw["card"] = card
    torch.save(raw, out)
    out.with_suffix(".md").write_text(card_markdown(card, out))
    return card


def card_markdown(card: dict, path: Path) -> str:
    t = card.get("training", {})
    lines = [f"# Model card: {path.name} (LAX-RAY, staxbt.perception.laxray)", "",
             "A small fully convolutional network predicting the target's occupancy "
             "distribution of every aspect ratio from the level view's depth image, its "
             "no-depth pixels and the target's visible pixels (paper §4.1). Written by "
             "`python -m staxbt.learn ship`; the numbers below are its own.", "",
             "## Data", "",
             f"Frames from the project's generator (6 to 20 objects, up to {MAX_ACTIONS} random "
             "feasible actions from each generated shelf), labelled with the exact occupancy "
             "of the exact frame: " + ", ".join(f"`{d}`" for d in t.get("data", []))
             + f" ({t.get('frames')} frames; made by `python -m staxbt.learn dataset`, "
             "README \"LAX-RAY\").", "",
             "## Training", "",
             f"- trained by: `{t.get('command', '')}`",
             f"- shipped by: `{card.get('command', '')}`",
             f"- steps {t.get('steps')}, batch {t.get('batch')}, Adam lr {t.get('lr')}, width "
             f"{t.get('width')}, seed {t.get('seed')}",
             f"- training time {t.get('seconds')} s on this project's 2-core CPU machine",
             f"- final loss (mean of the last 200 steps) {t.get('final_loss', 0):.3f}", "",
             "## Metrics", "",
             "| frames | scored | mean TV learned | mean TV exact on the frame | true column "
             "kept, learned | kept, exact on the frame |", "|---|---|---|---|---|---|"]
    for name, m in [*card.get("heldout", {}).items(), ("sample " + json.dumps(SAMPLE),
                                                        card.get("sample", {}))]:
        lines.append(f"| {name} ({m.get('frames')}) | {m.get('scored')} | "
                     f"{_fmt(m.get('tv_learned'))} | {_fmt(m.get('tv_frame_exact'))} | "
                     f"{_fmt(m.get('keeps_true_learned'))} | "
                     f"{_fmt(m.get('keeps_true_frame_exact'))} |")
    if card.get("calibration"):
        lines += ["", "## The column cutoff", "",
                  f"Chosen on {', '.join(card.get('calibration_data', []))} (training frames): "
                  f"the least mean TV among the cutoffs keeping the true column in at least "
                  f"{KEEP:.0%} of the frames.", "", "| cutoff (of the uniform share) | mean TV | "
                  "true column kept |", "|---|---|---|"]
        lines += [f"| {x['cutoff']:g} | {_fmt(x['tv'])} | {_fmt(x['keeps'])} |"
                  for x in card["calibration"]]
    lines += ["", "TV: total variation distance between the 1-D distribution and the exact "
              "one of the exact frame (the label), target aspect ratio 1, frames where that "
              "has a possible pose. Kept: the share of those frames whose true target column "
              "keeps a probability above zero.", ""]
    return "\n".join(lines)


def _fmt(x: float | None) -> str:
    return "–" if x is None else f"{x:.3f}"


# --- the command ----------------------------------------------------------------------------

def _bar(total: int, unit: str, show: bool, initial: int = 0):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit=unit, file=sys.stderr, disable=not show,
                smoothing=0.05)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m staxbt.learn", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_argument(parser)
    sub = parser.add_subparsers(dest="command", required=True)
    d = sub.add_parser("dataset", help="labelled frames, in shards")
    d.add_argument("--count", type=int, required=True, help="frames")
    d.add_argument("--sensor", default="ideal", help=f"one of {', '.join(SENSOR_MODELS)}")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--out", type=Path, required=True)
    d.add_argument("--workers", type=int, default=1)
    d.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="local: a process pool of --workers; ray: one Ray task per shard")
    d.add_argument("--address", help="ray: an existing cluster's address")
    t = sub.add_parser("train", help="train the network on dataset folders")
    t.add_argument("--data", type=Path, nargs="+", required=True)
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--resume", action="store_true", help="go on from --out/checkpoint.pt")
    defaults = TrainSettings()
    for name in ("steps", "minutes", "batch", "lr", "width", "seed", "save_every"):
        value = getattr(defaults, name)
        t.add_argument(f"--{name.replace('_', '-')}", type=type(value), default=value)
    e = sub.add_parser("eval", help="the learned distribution against the exact one")
    e.add_argument("--data", type=Path, nargs="+", required=True)
    e.add_argument("--model", type=Path, default=None, help=f"default {DEFAULT_MODEL}")
    e.add_argument("--limit", type=int, default=None, help="at most this many frames")
    s = sub.add_parser("ship", help="a trained model with its card, for assets/")
    s.add_argument("--model", type=Path, required=True, help="a trained laxray.pt")
    s.add_argument("--out", type=Path, default=DEFAULT_MODEL)
    s.add_argument("--heldout", type=Path, nargs="*", default=[],
                   help="held-out dataset folders to score on the card")
    s.add_argument("--work", type=Path, default=Path("runs/lax/ship"), help="scratch folder")
    s.add_argument("--calibrate", type=Path, nargs="*", default=[],
                   help="training dataset folders to choose the column cutoff on")
    for p in (d, t, e):
        p.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def _main(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    if args.command == "dataset" and args.address and args.executor != "ray":
        raise CliError("--address is for --executor ray")
    if args.command == "dataset":
        n = make_dataset(args.out, args.count, args.sensor, args.seed, config, args.workers,
                         not args.quiet, args.executor, args.address)
        print(f"{args.out}: {n} frames written")
    elif args.command == "train":
        settings = TrainSettings(**{k: getattr(args, k) for k in
                                    ("steps", "minutes", "batch", "lr", "width", "seed",
                                     "save_every")})
        summary = train(args.data, args.out, settings, sorted(config.occupancy.aspect_ratios),
                        (config.camera.height, config.camera.width), args.resume,
                        not args.quiet)
        print(json.dumps(summary, indent=1))
        print(f"model: {args.out / 'laxray.pt'}")
    elif args.command == "ship":
        command = "python -m staxbt.learn " + " ".join(sys.argv[1:])
        card = ship(args.model, args.out, args.heldout, config, command, args.work,
                    args.calibrate)
        print(json.dumps(card, indent=1))
        print(f"shipped {args.out} and {args.out.with_suffix('.md')}")
    else:
        print(json.dumps(evaluate(args.data, args.model, args.limit), indent=1))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_cli(lambda: _main(args))


if __name__ == "__main__":
    sys.exit(main())
