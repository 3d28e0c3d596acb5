"""Shared fixtures: the real data sets in ../shared/data (tests skip with a reason where one is absent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fixtures.data import data_dir

DATA_FIXTURES = ("lego_dir", "dino_dir", "dino47_dir", "chessboard_dir", "uw_dir", "hotel_dir", "bunny_dir",
                 "synthrti_dir")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Tests that read a shared data set are marked ``data`` (``-m "not data"`` runs without ../shared)."""
    for item in items:
        if set(getattr(item, "fixturenames", ())) & set(DATA_FIXTURES):
            item.add_marker(pytest.mark.data)


@pytest.fixture(scope="session")
def lego_dir() -> Path:
    return data_dir("nerf_synthetic_lego_train")


@pytest.fixture(scope="session")
def dino_dir() -> Path:
    return data_dir("middlebury_dinoSparseRing")


@pytest.fixture(scope="session")
def dino47_dir() -> Path:
    """Middlebury's full dino: a camera file listing all 363 views, the images of the first 48."""
    return data_dir("middlebury_dino47", "dino_par.txt")


@pytest.fixture(scope="session")
def chessboard_dir() -> Path:
    return data_dir("opencv_chessboard_left")


@pytest.fixture(scope="session")
def uw_dir() -> Path:
    return data_dir("uw_cse455_psmImages")


def sphere_mask(camera, centre: np.ndarray, radius: float) -> np.ndarray:
    """Exact silhouette of a sphere: pixels whose viewing ray meets it."""
    uv = np.stack(np.meshgrid(np.arange(camera.width), np.arange(camera.height)), -1).reshape(-1, 2)
    origin, dirs = camera.pixel_to_ray(uv.astype(np.float64))
    oc = origin - centre
    b = dirs @ oc
    return (b * b - (oc @ oc - radius * radius) > 0).reshape(camera.height, camera.width)


@pytest.fixture(scope="session")
def sphere_views():
    """Twelve 320×240 views on a zig-zag ring around a unit sphere at the origin, with exact masks."""
    from strata.core.camera import intrinsics, look_at

    cams = []
    for k in range(12):
        a, el = 2 * np.pi * k / 12, 0.3 * (-1) ** k
        eye = 4 * np.array([np.cos(a) * np.cos(el), np.sin(a) * np.cos(el), np.sin(el)])
        cams.append(look_at(eye, [0, 0, 0], [0, 0, 1], intrinsics(300, 320, 240), 320, 240))
    return cams, [sphere_mask(c, np.zeros(3), 1.0) for c in cams]


@pytest.fixture(scope="session")
def hotel_dir() -> Path:
    return data_dir("cmu_hotel_factorization", "point_trajectory.mat", "hotel")


@pytest.fixture(scope="session")
def bunny_dir() -> Path:
    return data_dir("stanford_bunny")


@pytest.fixture(scope="session")
def synthrti_dir() -> Path:
    """SynthRTI's Single/Object1: eight materials, each a ``Dome`` (49 lights) and a ``Test`` (20) RTI folder."""
    return data_dir("synthrti_single_object1", "material1/Dome/dirs.lp")
