"""Shared fixtures: one Fetch arm for the whole session (loading SAPIEN takes a moment)."""

from __future__ import annotations

import pytest

from staxbt.motion.kinematics import FetchArm


@pytest.fixture(scope="session")
def arm() -> FetchArm:
    return FetchArm()
