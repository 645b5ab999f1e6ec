"""``python -m staxbt.scene``: its commands, outputs and exit codes."""

from __future__ import annotations

import numpy as np
from PIL import Image

from staxbt.actions.overlay import overlay_size
from staxbt.scene import main


def test_generate_check_render(tmp_path, capsys):
    out = tmp_path / "s.jsonl"
    assert main(["generate", "--objects", "7", "--count", "2", "--seed", "3", "--out",
                 str(out)]) == 0
    assert len(out.read_text().splitlines()) == 2
    assert main(["check", str(out)]) == 0
    text = capsys.readouterr().out
    assert "scene 1: 7 objects" in text and "target visibility 0.000" in text
    png = tmp_path / "s.png"
    assert main(["render", str(out), "--index", "1", "--out", str(png), "--scale", "1"]) == 0
    image = np.asarray(Image.open(png))
    assert image.shape[1] > 3 * 320 and image.shape[0] > 240  # three panels, titled


def test_bad_input_is_one_line_and_exit_status_2(tmp_path, capsys):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"format": "staxbt.scene/1", "shelf": 3}\n')
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {bad}:1:")
    assert main(["render", str(tmp_path / "none.jsonl"), "--out", "x.png"]) == 2
    assert main(["generate", "--objects", "0", "--out", str(bad)]) == 2
    config = tmp_path / "c.toml"
    config.write_text("[shelf]\nwidth = -1.0\n")
    assert main(["--config", str(config), "check", str(bad)]) == 2
    assert "[shelf] width" in capsys.readouterr().err


def test_belief_overlay_shows_pink_occupancy(tmp_path):
    out = tmp_path / "s.jsonl"
    assert main(["generate", "--objects", "8", "--seed", "1", "--out", str(out)]) == 0
    png = tmp_path / "b.png"
    assert main(["belief", str(out), "--out", str(png), "--scale", "1"]) == 0
    image = np.asarray(Image.open(png)).astype(int)
    width, height = overlay_size(320, 240, scale=1, titled=True)
    assert image.shape == (height, width, 3)
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    pink = (r > 180) & (g < 120) & (b > 120)
    assert pink[:height - 250].sum() > 50  # the 2-D distribution tints the image
    assert pink[height - 250:].sum() > 20  # and P_t's bars are drawn below it
