"""Shared fixtures: the real data folder (required: a missing folder fails the run)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from corpus import DataFile, DataMissing, data_dir, motion_files


@pytest.fixture(scope="session")
def data() -> Path:
    try:
        return data_dir()
    except DataMissing as e:  # fail, never skip: a green run must have read real files
        pytest.fail(str(e))


@pytest.fixture(scope="session")
def real_files(data: Path) -> list[DataFile]:
    files = motion_files(data)
    assert len(files) >= 40, f"expected the shared corpus, found only {len(files)} motion files"
    return files


@pytest.fixture(scope="module")
def work():
    """A scratch folder shared by the cases of one fuzz test."""
    with tempfile.TemporaryDirectory() as d:
        yield Path(d)
