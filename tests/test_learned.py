"""LAX-RAY (staxbt.perception.laxray, python -m staxbt.learn): its data, training, shipped
model and errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from staxbt import learn
from staxbt.config import DEFAULT, ConfigError
from staxbt.perception.belief import perceive
from staxbt.perception.laxray import DEFAULT_MODEL, LearnedModelError, load
from staxbt.render.camera import Camera
from staxbt.render.observation import observe_state

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("lax") / "carmine"
    learn.make_dataset(out, 6, "carmine", 3, DEFAULT, progress=False)
    return out


def test_dataset_labels_are_the_exact_occupancy_of_the_exact_frame(tiny: Path) -> None:
    shard = learn.load_shard(tiny / "shard-00000.npz")
    assert len(shard["label_1d"]) == 6
    exact = learn.exact_config(DEFAULT)
    level = Camera.from_config(DEFAULT.camera)
    for i in range(6):
        # Frame i's shelf, made again from its seed alone, perceived on its exact frame.
        state = learn.frame_state(np.random.default_rng((3, i)), exact, level)
        belief = perceive(observe_state(state, level), exact)
        for k, ratio in enumerate(sorted(belief.occupancy)):
            occ = belief.occupancy[ratio]
            p1d = occ.p1d / occ.p1d.sum() if occ.p1d.sum() > 0 else occ.p1d
            np.testing.assert_allclose(shard["label_1d"][i][k], p1d, atol=1e-6)
            p2d = occ.p2d / occ.p2d.sum() if occ.p2d.sum() > 0 else occ.p2d
            blocks = p2d.reshape(60, 4, 80, 4).sum(axis=(1, 3))
            np.testing.assert_allclose(shard["label_2d"][i][k], blocks, atol=1e-6)
        assert shard["n_objects"][i] == len(state.objects)


def test_the_dataset_is_the_same_whatever_made_it_and_resumes(tiny: Path, tmp_path) -> None:
    again = tmp_path / "again"
    assert learn.make_dataset(again, 6, "carmine", 3, DEFAULT, progress=False) == 6
    assert learn.make_dataset(again, 6, "carmine", 3, DEFAULT, progress=False) == 0  # whole
    a, b = (learn.load_shard(d / "shard-00000.npz") for d in (tiny, again))
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    with pytest.raises(learn.CliError, match="holds another dataset"):
        learn.make_dataset(again, 6, "ideal", 3, DEFAULT, progress=False)


def _dataset_loss(net, folder: Path) -> float:
    shard = learn.load_shard(folder / "shard-00000.npz")
    x = torch.from_numpy(learn.unpack_inputs(shard))
    with torch.no_grad():
        return float(learn.loss_terms(net(x), torch.from_numpy(shard["label_2d"]),
                                      torch.from_numpy(shard["label_1d"])).mean())


def test_a_few_training_steps_lower_the_loss_and_a_run_resumes(tiny: Path, tmp_path) -> None:
    # 40 steps of 3 frames (a few seconds): measured 14.7 -> 11.1.
    settings = learn.TrainSettings(steps=40, batch=3, lr=5e-3, seed=1, save_every=10)
    torch.manual_seed(settings.seed)
    before = _dataset_loss(learn.build_network(3, settings.width), tiny)
    learn.train([tiny], tmp_path, settings, [1.0, 2.0, 4.0], (240, 320), progress=False)
    after = _dataset_loss(load(tmp_path / "laxray.pt").net, tiny)
    assert after < 0.85 * before, (before, after)
    # Going on from the checkpoint takes the steps that are left, no more.
    more = learn.TrainSettings(steps=44, batch=3, lr=5e-3, seed=1, save_every=10)
    summary = learn.train([tiny], tmp_path, more, [1.0, 2.0, 4.0], (240, 320), resume=True,
                          progress=False)
    assert summary["steps"] == 44


def test_the_shipped_model_loads_and_scores_its_cards_sample_again(tmp_path) -> None:
    model = load()
    assert model.ratios == tuple(sorted(DEFAULT.occupancy.aspect_ratios))
    assert DEFAULT_MODEL.stat().st_size <= 10 * 2**20
    card = model.card["sample"]
    got = learn.sample_metrics(DEFAULT_MODEL, DEFAULT, tmp_path)
    assert got["frames"] == card["frames"] == learn.SAMPLE["count"]
    for key in ("tv_learned", "tv_frame_exact", "keeps_true_learned"):
        assert got[key] == pytest.approx(card[key], abs=1e-4), key


def test_the_learned_occupancy_gives_the_belief_its_distribution() -> None:
    config = DEFAULT.with_overrides(perception={"occupancy": "learned"})
    level = Camera.from_config(DEFAULT.camera)
    state = learn.frame_state(np.random.default_rng((11, 0)), learn.exact_config(DEFAULT), level)
    obs = observe_state(state, level)
    exact, learned = perceive(obs, DEFAULT), perceive(obs, config)
    for ratio, occ in learned.occupancy.items():
        # The learned P_t, in the exact one's units; the poses (bound, expected size) exact.
        assert np.isclose(occ.p1d.sum(), learned_scale(ratio), rtol=1e-6) or not occ.p1d.any()
        assert np.array_equal(occ.possible, exact.occupancy[ratio].possible)
    assert not np.array_equal(learned.p_target, exact.p_target)


def learned_scale(ratio: float) -> float:
    from staxbt.perception.occupancy import occupancy_model

    return occupancy_model(DEFAULT, Camera.from_config(DEFAULT.camera)).mean_silhouette(ratio)


def test_a_missing_or_damaged_weights_file_is_one_clear_error(tmp_path) -> None:
    missing = tmp_path / "none.pt"
    with pytest.raises(LearnedModelError, match="no such weights file"):
        load(missing)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a model at all")
    with pytest.raises(LearnedModelError, match="not a readable torch file"):
        load(junk)
    other = tmp_path / "other.pt"
    torch.save({"format": "something else"}, other)
    with pytest.raises(LearnedModelError, match="not a LAX-RAY model"):
        load(other)
    wrong = tmp_path / "wrong.pt"
    torch.save({"format": "staxbt-laxray/1", "ratios": [1.0, 2.0, 4.0], "size": [240, 320],
                "cutoff": 0.05, "width": 16, "state": {"e1.0.weight": torch.zeros(1)}}, wrong)
    with pytest.raises(LearnedModelError, match="do not fit the network"):
        load(wrong)
    # From the command line: one line naming the file, exit status 2, no traceback.
    config = tmp_path / "learned.toml"
    config.write_text(f'[perception]\noccupancy = "learned"\nlearned_model = "{junk}"\n')
    out = subprocess.run([sys.executable, "-m", "staxbt.run", "--robot", "foss", "--config",
                          str(config)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, out.stdout + out.stderr
    assert out.stderr.startswith("error: ") and str(junk) in out.stderr
    assert "Traceback" not in out.stderr


def test_an_unknown_occupancy_is_refused_by_the_config() -> None:
    with pytest.raises(ConfigError, match=r"\[perception\] occupancy"):
        DEFAULT.with_overrides(perception={"occupancy": "guessed"})
