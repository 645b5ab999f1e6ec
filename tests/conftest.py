"""Shared fixtures: the default config and its camera."""

from __future__ import annotations

import pytest

from staxbt.config import DEFAULT, Config
from staxbt.render.camera import Camera


@pytest.fixture
def config() -> Config:
    return DEFAULT


@pytest.fixture
def camera() -> Camera:
    return Camera.from_config(DEFAULT.camera)
