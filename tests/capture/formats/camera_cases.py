"""Random cameras for the importers' round-trip tests, and the comparison those tests make."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from strata.core.camera import Camera


def random_cameras(rng: np.random.Generator, names: list[str], width: int, height: int, skew: bool = False,
                   focal: float | None = None) -> list[Camera]:
    """Random poses; random intrinsics (with a skew term if asked), or square pixels on the image centre."""
    cams = []
    for name in names:
        if focal is not None:
            K = np.array([[focal, 0.0, (width - 1) / 2], [0.0, focal, (height - 1) / 2], [0.0, 0.0, 1.0]])
        else:
            K = np.array([[rng.uniform(20, 60), rng.uniform(-1, 1) if skew else 0.0, rng.uniform(0.35, 0.6) * width],
                          [0.0, rng.uniform(20, 60), rng.uniform(0.35, 0.6) * height], [0.0, 0.0, 1.0]])
        cams.append(Camera(K, Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3), width, height, name))
    return cams


def assert_same_cameras(a: list[Camera], b: list[Camera], atol: float = 1e-9, names: bool = True) -> None:
    assert len(a) == len(b)
    if names:
        assert [c.name for c in a] == [c.name for c in b]
    for ca, cb in zip(a, b, strict=True):
        for key in ("K", "R", "t"):
            np.testing.assert_allclose(getattr(cb, key), getattr(ca, key), rtol=0, atol=atol)
        assert (ca.width, ca.height) == (cb.width, cb.height)
