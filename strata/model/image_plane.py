"""Where a fixed-camera (relightable) model stands in its capture's world (thesis ch. 4, §4.4).

A relightable dynamic texture is fitted in image space: texel (i, j) is pixel (i, j) of every photo. Its
mesh is the photographed surface taken as flat, the plane of the image at a depth D in front of the capture's
camera (K, R, t: ``x_c = R X + t``, x right, y down, z forward; :mod:`strata.core.camera`).

**Surface frame.** The model's own frame has x right, y up, z toward the camera, origin on the optical axis at
depth D: a camera-frame point is ``x_c = S s + (0, 0, D)`` with ``S = diag(1, −1, −1)``. The dynamic texture's
light directions live in this frame (its look-up table covers the hemisphere z > 0), so a light's
camera-frame direction l_c is ``S l_c`` there — the conversion the relighting code has always used.

**The quad.** Its corners are the back-projections of the image's outer corners (pixel centres at integer
coordinates, so the image spans [−½, w − ½] × [−½, h − ½]): ``x_c = D K⁻¹ (u, v, 1)``. Seen through the
capture's camera it covers the photo exactly, texel centre on pixel centre, whatever K's principal point,
aspect or skew.

**Placement.** Model → world: ``X = Rᵀ (x_c − t) = M s + T`` with ``M = Rᵀ S`` (a rotation: det = 1) and
``T = C + D Rᵀ e_z``, C = −Rᵀ t the camera centre. A world light direction is ``l_w = Rᵀ l_c``, so in the model
frame ``Mᵀ l_w = S R Rᵀ l_c = S l_c``: the same direction whichever command gave it.

**Depth.** D = t_z, the depth of the capture world's origin, when it lies in front of the camera (calibrated
captures put the origin on the object); otherwise (t = 0, as UW, RTI and synthetic folders have) the default
``D = 1 / max(w / f_x, h / f_y)``, at which the quad's longer side is 1 unit — the unit quad of files written
before the model was placed. D only scales the model: a flat surface looks the same from its camera at any
depth.

**Files from before the placement** hold the unit quad (:func:`strata.model.relightable.image_quad`) and no
camera; :func:`legacy_image_plane` infers the camera that sees them as the photos did: at the origin, R = I,
f = max(w, h), principal point at the image centre, D = 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strata.core.camera import Camera, intrinsics
from strata.core.mesh import TriangleMesh

SURFACE_FROM_CAMERA = np.diag([1.0, -1.0, -1.0])  # S: camera frame ↔ surface frame (its own inverse)


@dataclass(frozen=True, eq=False)
class ImagePlane:
    """A fixed-camera model's place in its capture's world: the capture's ``camera``, the ``depth`` D of the
    quad, and where D came from (``"capture"``: the world origin's depth; ``"default"``)."""

    camera: Camera
    depth: float
    depth_source: str = "default"

    @property
    def rotation(self) -> np.ndarray:
        """M = Rᵀ S: surface-frame directions → world directions."""
        return self.camera.R.T @ SURFACE_FROM_CAMERA

    @property
    def translation(self) -> np.ndarray:
        """T = C + D Rᵀ e_z: the surface frame's origin in the world."""
        return self.camera.centre + self.depth * self.camera.R[2]

    @property
    def transform(self) -> np.ndarray:
        """The 4×4 model → world transform [M | T]."""
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = self.rotation, self.translation
        return m

    def quad(self) -> TriangleMesh:
        """The image's quad in the surface frame (z = 0), UV (0, 0) at the image's top-left corner."""
        c = self.camera
        corners = np.array([[-0.5, -0.5, 1.0], [c.width - 0.5, -0.5, 1.0], [c.width - 0.5, c.height - 0.5, 1.0],
                            [-0.5, c.height - 0.5, 1.0]])
        in_camera = self.depth * corners @ np.linalg.inv(c.K).T
        positions = (in_camera - [0.0, 0.0, self.depth]) @ SURFACE_FROM_CAMERA
        uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float32)
        faces = np.array([[0, 3, 2], [0, 2, 1]], dtype=np.int32)  # counter-clockwise seen from +z
        return TriangleMesh(positions.astype(np.float32), faces, uvs, np.tile(np.float32([0, 0, 1]), (4, 1)))

    def world_light(self, camera_direction: np.ndarray) -> np.ndarray:
        """A camera-frame light direction (as in ``lights.json``) in the world: l_w = Rᵀ l_c."""
        return np.asarray(camera_direction, np.float64) @ self.camera.R


def default_depth(camera: Camera) -> float:
    """D at which the quad's longer side is 1 unit: 1 / max(w / f_x, h / f_y)."""
    return 1.0 / max(camera.width / camera.K[0, 0], camera.height / camera.K[1, 1])


def image_plane(camera: Camera) -> ImagePlane:
    """The capture camera's image plane: at the world origin's depth t_z when that is in front of the camera,
    else at :func:`default_depth`."""
    if camera.t[2] > 0:
        return ImagePlane(camera, float(camera.t[2]), "capture")
    return ImagePlane(camera, default_depth(camera), "default")


def legacy_image_plane(size: tuple[int, int]) -> ImagePlane:
    """The plane a file without a recorded camera was fitted on (its unit quad seen pixel for pixel)."""
    h, w = size
    camera = Camera(intrinsics(float(max(w, h)), w, h), np.eye(3), np.zeros(3), w, h, "inferred")
    return ImagePlane(camera, 1.0, "default")
