"""Shared pytest fixtures."""

from pathlib import Path

import pytest


@pytest.fixture
def real_c3d_dir() -> Path:
    """Folder of public C3D files from other labs (``../shared/real-c3d`` beside the
    checkout); the test is skipped when it is absent."""
    folder = Path(__file__).resolve().parents[2] / "shared" / "real-c3d"
    if not folder.is_dir() or not any(folder.glob("*.c3d")):
        pytest.skip(f"real C3D files not found at {folder}")
    return folder
