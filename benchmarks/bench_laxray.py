"""LAX-RAY inference time: one 320x240 frame, all aspect ratios, on one core.

    python benchmarks/bench_laxray.py                 # the shipped assets/laxray.pt
    python benchmarks/bench_laxray.py --model runs/lax/model/laxray.pt

Times ``LearnedOccupancy.p1d`` (network inputs, the network, the softmax and the column
distributions of every aspect ratio) on held-out-like frames made by the dataset generator
(10 frames, ``carmine``), median over 5 rounds of all of them, after a warm-up.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import one_core

one_core()

import numpy as np  # noqa: E402

from staxbt import learn  # noqa: E402
from staxbt.config import DEFAULT  # noqa: E402
from staxbt.perception.laxray import load  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", type=Path, default=None)
    args = parser.parse_args()
    net = load(args.model)
    with tempfile.TemporaryDirectory() as tmp:
        learn.make_dataset(Path(tmp), 10, "carmine", 5, DEFAULT, progress=False)
        shard = learn.load_shard(Path(tmp) / "shard-00000.npz")
    depth = shard["depth"].astype(np.float64) * learn.DEPTH_UNIT
    masks = np.unpackbits(shard["mask"], axis=-1, count=depth.shape[-1]).astype(bool)
    for d, m in zip(depth[:3], masks[:3], strict=True):
        net.p1d(d, m)  # warm-up
    times = []
    for _ in range(5):
        for d, m in zip(depth, masks, strict=True):
            start = time.perf_counter()
            net.p1d(d, m)
            times.append(time.perf_counter() - start)
    print(f"LAX-RAY {net.path.name}: {len(net.ratios)} aspect ratios at "
          f"{net.size[1]}x{net.size[0]}, one core: median {1000 * statistics.median(times):.1f} "
          f"ms, 95th percentile {1000 * float(np.percentile(times, 95)):.1f} ms per frame "
          f"({len(times)} calls)")


if __name__ == "__main__":
    main()
