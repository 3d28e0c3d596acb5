"""Shared fixtures: the real data sets in ../shared/data (tests skip with a reason where one is absent)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

DATA = Path(os.environ.get("STRATA_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))


def _data_dir(name: str) -> Path:
    path = DATA / name
    if not path.is_dir():
        pytest.skip(f"shared data set {name} not found at {path}")
    return path


@pytest.fixture(scope="session")
def lego_dir() -> Path:
    return _data_dir("nerf_synthetic_lego_train")


@pytest.fixture(scope="session")
def dino_dir() -> Path:
    return _data_dir("middlebury_dinoSparseRing")


@pytest.fixture(scope="session")
def chessboard_dir() -> Path:
    return _data_dir("opencv_chessboard_left")
