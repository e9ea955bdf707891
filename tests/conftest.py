"""Shared pytest fixtures. Fixtures that build data are session-scoped and shared between xdist workers."""

from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[2] / "shared"
MINI_DATAROOT = SHARED / "data" / "nuscenes-mini-keyframes"


@pytest.fixture(scope="session")
def mini_dataroot() -> Path:
    """The nine real nuScenes-mini keyframe scenes in ../shared; skips when absent (a user's clone)."""
    if not (MINI_DATAROOT / "v1.0-mini" / "scene.json").exists():
        pytest.skip("../shared/data/nuscenes-mini-keyframes is absent")
    return MINI_DATAROOT
