"""Pinhole camera in the OpenCV convention used throughout Strata.

A world point X maps to camera coordinates ``x_c = R X + t`` (x right, y down, z forward) and to pixels by
``u ~ K x_c``; pixel centres sit at integer coordinates, so pixel (0, 0) covers [-0.5, 0.5]². The camera
centre is ``C = -Rᵀ t`` and the ray through pixel u has direction ``Rᵀ K⁻¹ (u, 1)``. Lens distortion is not
modelled: importers reject distorted cameras instead of silently ignoring the distortion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from strata.core import fields
from strata.core.errors import InputError

ORTHONORMAL_TOLERANCE = 1e-5


@dataclass(frozen=True, eq=False)
class Camera:
    """Intrinsics ``K`` (3×3), rotation ``R`` (3×3, world→camera), translation ``t`` (3,), image size."""

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    width: int
    height: int
    name: str = field(default="")

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", np.asarray(self.K, dtype=np.float64).reshape(3, 3))
        object.__setattr__(self, "R", np.asarray(self.R, dtype=np.float64).reshape(3, 3))
        object.__setattr__(self, "t", np.asarray(self.t, dtype=np.float64).reshape(3))
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    # -- construction and checks -------------------------------------------------------------------

    def validated(self, source: str) -> Camera:
        """Return self after checking every field; raise :class:`InputError` naming ``source`` otherwise."""
        for name in ("K", "R", "t"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise InputError(source, f"{self.name or 'camera'}.{name}", "contains a non-finite number")
        if self.width <= 0 or self.height <= 0:
            raise InputError(source, f"{self.name or 'camera'}.width/height", "image size must be positive")
        K = self.K
        if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0.0, 0.0, 1.0]) or K[1, 0] != 0:
            raise InputError(source, f"{self.name or 'camera'}.K", "not an upper-triangular pinhole matrix "
                             "with positive focal lengths and last row (0, 0, 1)")
        err, det = rotation_error(self.R)
        if err > ORTHONORMAL_TOLERANCE or det < 0:
            raise InputError(source, f"{self.name or 'camera'}.R", f"not a rotation (|RRᵀ - I| = {err:.2g}, "
                             f"det = {det:.3f})")
        return self

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str) -> Camera:
        """Read the native ``cameras.json`` entry ``{"file", "K", "R", "t", "width", "height"}`` (typed by
        :mod:`strata.core.fields`). A ``"distortion"`` list must be all zeros: distorted cameras are refused."""
        d = fields.json_object(d, source, "camera entry")
        name = fields.string(d["file"], source, "camera.file") if "file" in d else "camera"
        K, R, t = (fields.numbers(d.get(key, fields.MISSING), source, f"{name}.{key}", shape)
                   for key, shape in (("K", (3, 3)), ("R", (3, 3)), ("t", (3,))))
        width, height = (fields.integer(d.get(key, fields.MISSING), source, f"{name}.{key}", minimum=1)
                         for key in ("width", "height"))
        if "distortion" in d:
            coefficients = fields.numbers(d["distortion"], source, f"{name}.distortion", (None,))
            if np.any(coefficients != 0):
                raise InputError(source, f"{name}.distortion", "lens distortion is not supported: undistort the "
                                 "images first and give the pinhole camera (or all-zero coefficients)")
        return cls(K, R, t, width, height, name).validated(source)

    def to_dict(self) -> dict[str, Any]:
        return {"file": self.name, "K": self.K.tolist(), "R": self.R.tolist(), "t": self.t.tolist(),
                "width": self.width, "height": self.height}

    def with_name(self, name: str) -> Camera:
        return Camera(self.K, self.R, self.t, self.width, self.height, name)

    # -- geometry ----------------------------------------------------------------------------------

    @property
    def centre(self) -> np.ndarray:
        """Camera centre in world coordinates, ``C = -Rᵀ t``."""
        return -self.R.T @ self.t

    @property
    def P(self) -> np.ndarray:
        """The 3×4 projection matrix ``K [R | t]``."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    def to_camera(self, X: np.ndarray) -> np.ndarray:
        """World points (n, 3) → camera coordinates (n, 3)."""
        return np.asarray(X, dtype=np.float64) @ self.R.T + self.t

    def project(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (n, 3) → pixel coordinates (n, 2) and depth z_c (n,). Points behind give NaN pixels."""
        xc = self.to_camera(X)
        h = xc @ self.K.T
        z = xc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = h[:, :2] / np.where(z > 0, h[:, 2], np.nan)[:, None]
        return uv, z

    def pixel_to_ray(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (n, 2) → (origin (3,), unit world directions (n, 3)) of the viewing rays."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        homog = np.hstack([uv, np.ones((len(uv), 1))])
        d = np.linalg.solve(self.K, homog.T).T @ self.R
        return self.centre, d / np.linalg.norm(d, axis=1, keepdims=True)

    def in_image(self, uv: np.ndarray) -> np.ndarray:
        """Whether pixel coordinates fall on the image, pixel (0, 0) covering [-0.5, 0.5]²."""
        u, v = uv[:, 0], uv[:, 1]
        with np.errstate(invalid="ignore"):
            return (u >= -0.5) & (u < self.width - 0.5) & (v >= -0.5) & (v < self.height - 0.5)

    def in_frustum(self, X: np.ndarray, near: float = 0.0) -> np.ndarray:
        """Whether world points are in front of the camera (depth > near) and project onto the image."""
        uv, z = self.project(X)
        return (z > near) & self.in_image(uv)

    @property
    def focal(self) -> float:
        """Geometric mean focal length in pixels."""
        return math.sqrt(self.K[0, 0] * self.K[1, 1])


def rotation_error(R: np.ndarray) -> tuple[float, float]:
    """(max |RRᵀ - I|, det R) of a finite 3×3 matrix, without overflow warnings (huge entries give inf)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.abs(R @ R.T - np.eye(3)).max()), float(np.linalg.det(R))


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray, K: np.ndarray, width: int, height: int,
            name: str = "") -> Camera:
    """Camera at ``eye`` looking at ``target`` with image-up close to ``up`` (world), OpenCV axes."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)  # image right = forward × up for a y-down image
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return Camera(K, R, -R @ eye, width, height, name)


def intrinsics(focal: float, width: int, height: int) -> np.ndarray:
    """K for square pixels and the principal point at the image centre."""
    return np.array([[focal, 0.0, (width - 1) / 2], [0.0, focal, (height - 1) / 2], [0.0, 0.0, 1.0]])
