"""Light directions from a sphere photographed with the object: a chrome (mirror) sphere or a matte one.

Directions are in Strata's camera coordinates (x right, y down, z forward), pointing from the surface toward
a distant light, so a light on the camera's side has ``l_z < 0``.

**The sphere's circle** (centre ``(cx, cy)``, radius ``r`` in pixels, pixel centres at integers) is given
once by the user or fitted to a mask: the mask's boundary pixels ``(x_k, y_k)`` (object pixels with a
4-neighbour outside) satisfy ``x² + y² + D x + E y + F = 0`` in the least-squares sense (a linear system),
so ``cx = -D/2``, ``cy = -E/2`` and ``r = sqrt(cx² + cy² - F) + 1/2``: boundary pixel centres lie on
average half a pixel inside the true edge.

**Sphere normals.** Under the orthographic approximation (no ``K``), the pixel ``(x, y)`` of the circle sees
the normal ``n = (u, w, -sqrt(1 - u² - w²))`` with ``u = (x - cx)/r``, ``w = (y - cy)/r``; the visible
hemisphere faces the camera (``n_z < 0``), and the direction toward the camera is ``v = (0, 0, -1)``
everywhere. With intrinsics ``K`` the estimate is perspective: the sphere's centre lies on the ray ``c``
through the circle's centre at unit distance, its radius is ``R = sin α`` where ``α`` is the angle between
the rays through ``(cx, cy)`` and ``(cx + r, cy)``; a pixel's unit ray ``d`` meets the sphere at
``t d`` with ``t = d·c - sqrt((d·c)² - 1 + R²)``, so ``n = (t d - c)/R`` and ``v = -d``. (The exact image of
an off-axis sphere is an ellipse; the circle is the near-axis approximation, good where the sphere is small
and near the image centre, as in practice.) The perspective form matters for a sphere far from the
principal point, where the view rays are no longer parallel.

**Chrome sphere** (RTI practice). A mirror reflects the light into the camera where the normal bisects ``v``
and ``l``, so with the highlight's normal ``n`` the light is the mirror image of the view direction:
``l = 2 (n·v) n - v``. The highlight is found on the image median-filtered over 3×3 pixels (so a lone hot pixel
cannot set the peak): its pixels inside the circle brighter than ``t = peak - 0.1 (peak - median)`` form
blobs, the largest is kept (the sphere's dim reflections of the room and stray glints are dropped), and its
centroid, weighted by the unfiltered intensity above ``t``, locates the highlight to a fraction of a pixel.

**Accuracy on real data** (the UW set's chrome sphere, ``tests/capture/test_light_estimation.py``): 2.12° median
(8.5° max) from the set's ``lights.txt``, which is itself an estimate from the same sphere, not ground truth.
Most of the gap is one common rotation of 2.9° between the two sets (their circle would be centred 2.8 px off
the mask's); without it the median is 1.6°, and our directions fit the buddha's shading (ρ n·l, least squares)
slightly better than the file's. No variant of the highlight (threshold, weighting, colour space), the circle
or a perspective model moved the median below 2.1° (the variants and their numbers are in that test's comment).

**Matte sphere** (thesis §6.2). A Lambertian sphere with ambient light shows ``c = ρ (n·l) + a`` at its lit
pixels: linear in ``b = ρ l`` and ``a``, ``[nᵀ 1] [b; a] = c`` over many pixels is solved by least squares,
then ``l = b/|b|``, ``ρ = |b|``. Shadowed pixels (``n·l ≤ 0``) obey ``c = a`` instead and saturated ones
are clipped, so both would bias the fit: saturated pixels are dropped up front, and the fit is repeated on
the pixels its previous estimate lights (``n·l > cos 85°``) until that set stops changing. ``c`` must be
linear in radiance (decode sRGB first: :func:`luminance`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from strata.core.errors import InputError

HIGHLIGHT_LEVEL = 0.1  # the highlight blob: pixels within 10 % of the peak, measured from the median
MIN_HIGHLIGHT_CONTRAST = 0.2  # peak minus median inside the circle, in units of full scale
RIM = 0.97  # pixels beyond this fraction of the radius are left out: their normals are ill-conditioned
LIT_COS = math.cos(math.radians(85.0))  # pixels the matte fit uses must face the light by at least this
SATURATED = 0.98  # linear intensity at or above this fraction of full scale counts as clipped
MAX_ITERATIONS = 20
MIN_MATTE_PIXELS = 20


@dataclass(frozen=True)
class Circle:
    """A sphere's outline in the image: centre ``(cx, cy)`` and radius ``r`` in pixels."""

    cx: float
    cy: float
    r: float

    def validated(self, width: int, height: int, source: str) -> Circle:
        """Return self if the circle lies inside a ``width`` × ``height`` image, else raise naming the field."""
        for name in ("cx", "cy", "r"):
            if not math.isfinite(getattr(self, name)):
                raise InputError(source, f"circle.{name}", "not a finite number")
        if self.r <= 1.0:
            raise InputError(source, "circle.r", f"radius {self.r:g} px is too small for a sphere")
        if self.cx - self.r < -0.5 or self.cx + self.r > width - 0.5:
            raise InputError(source, "circle.cx", f"the circle at x = {self.cx:g} with radius {self.r:g} "
                             f"crosses the image's left or right edge (width {width})")
        if self.cy - self.r < -0.5 or self.cy + self.r > height - 0.5:
            raise InputError(source, "circle.cy", f"the circle at y = {self.cy:g} with radius {self.r:g} "
                             f"crosses the image's top or bottom edge (height {height})")
        return self


def circle_from_mask(mask: np.ndarray, source: str = "mask") -> Circle:
    """Least-squares circle through the boundary pixels of a boolean sphere mask (see the module docstring)."""
    mask = np.asarray(mask, dtype=bool)
    boundary = mask & ~ndimage.binary_erosion(mask, border_value=0)
    ys, xs = np.nonzero(boundary)
    if len(xs) < 8:
        raise InputError(source, "mask", f"{len(xs)} boundary pixels: too few to fit the sphere's circle")
    xs, ys = xs.astype(np.float64), ys.astype(np.float64)
    A = np.stack([xs, ys, np.ones_like(xs)], 1)
    (D, E, F), *_ = np.linalg.lstsq(A, -(xs * xs + ys * ys), rcond=None)
    cx, cy = -D / 2, -E / 2
    r2 = cx * cx + cy * cy - F
    if not r2 > 0:
        raise InputError(source, "mask", "its boundary is not a circle")
    return Circle(float(cx), float(cy), float(math.sqrt(r2) + 0.5)).validated(mask.shape[1], mask.shape[0], source)


def luminance(pixels: np.ndarray, srgb: bool = True) -> np.ndarray:
    """BT.709 luma in linear light, in [0, 1], from uint8 pixels (H×W or H×W×C; sRGB-decoded if ``srgb``)."""
    p = np.asarray(pixels, dtype=np.float64) / 255.0
    if srgb:
        p = np.where(p <= 0.04045, p / 12.92, ((p + 0.055) / 1.055) ** 2.4)
    if p.ndim == 2:
        return p
    if p.shape[2] >= 3:
        return p[:, :, :3] @ np.array([0.2126, 0.7152, 0.0722])
    return p[:, :, 0]


def sphere_geometry(xs: np.ndarray, ys: np.ndarray, circle: Circle,
                    K: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals ``n`` and unit directions toward the camera ``v`` (N×3 each) at pixels (xs, ys).

    Pixels off the sphere are given its rim normal (orthographic) or the ray's closest point (perspective).
    """
    xs, ys = np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)
    if K is None:
        u, w = (xs - circle.cx) / circle.r, (ys - circle.cy) / circle.r
        n = np.stack([u, w, -np.sqrt(np.clip(1.0 - u * u - w * w, 0.0, None))], -1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        return n, np.broadcast_to(np.array([0.0, 0.0, -1.0]), n.shape).copy()
    Kinv = np.linalg.inv(np.asarray(K, dtype=np.float64))

    def ray(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        d = np.stack([x, y, np.ones_like(x)], -1) @ Kinv.T
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    c = ray(np.array(circle.cx), np.array(circle.cy))
    R = math.sqrt(1.0 - float(c @ ray(np.array(circle.cx + circle.r), np.array(circle.cy))) ** 2)
    d = ray(xs, ys)
    dc = d @ c
    t = dc - np.sqrt(np.clip(dc * dc - 1.0 + R * R, 0.0, None))
    n = (t[..., None] * d - c) / R
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return n, -d


def highlight(intensity: np.ndarray, circle: Circle, source: str = "image") -> tuple[float, float]:
    """Pixel position (x, y) of the mirror highlight inside ``circle`` (see the module docstring)."""
    intensity = _intensity(intensity, source)
    inside = _disc(intensity.shape, circle, 1.0, source)
    smooth = ndimage.median_filter(intensity, size=3)
    values = smooth[inside]
    peak, median = float(values.max()), float(np.median(values))
    if peak - median < MIN_HIGHLIGHT_CONTRAST:
        raise InputError(source, "highlight", f"no highlight on the sphere (brightest {peak:g}, median "
                         f"{median:g}, after a 3×3 median filter)")
    level = peak - HIGHLIGHT_LEVEL * (peak - median)
    bright = inside & (smooth >= level)
    labels, count = ndimage.label(bright)
    sizes = ndimage.sum_labels(bright, labels, np.arange(1, count + 1))
    ys, xs = np.nonzero(labels == 1 + int(np.argmax(sizes)))
    weights = np.clip(intensity[ys, xs] - level, 0.0, None) + 1e-12
    return float(xs @ weights / weights.sum()), float(ys @ weights / weights.sum())


def chrome_light(intensity: np.ndarray, circle: Circle, K: np.ndarray | None = None,
                 source: str = "image") -> np.ndarray:
    """Unit light direction (camera coordinates) from one image of a mirror sphere: ``l = 2 (n·v) n - v``."""
    x, y = highlight(intensity, circle, source)
    n, v = sphere_geometry(np.array([x]), np.array([y]), circle, K)
    n, v = n[0], v[0]
    light = 2.0 * float(n @ v) * n - v
    return light / np.linalg.norm(light)


@dataclass(frozen=True)
class MatteFit:
    """Result of :func:`matte_light`: unit ``direction``, albedo × intensity ``rho``, ``ambient``, and the RMS
    residual over the ``pixels`` the final fit used."""

    direction: np.ndarray
    rho: float
    ambient: float
    rms: float
    pixels: int


def matte_light(intensity: np.ndarray, circle: Circle, K: np.ndarray | None = None, mask: np.ndarray | None = None,
                source: str = "image") -> MatteFit:
    """Fit ``c = ρ (n·l) + a`` over a matte sphere's lit, unsaturated pixels (see the module docstring).

    ``intensity`` is linear in radiance (H×W); ``mask`` optionally restricts the pixels further (e.g. to
    exclude a stand in front of the sphere).
    """
    intensity = _intensity(intensity, source)
    usable = _disc(intensity.shape, circle, RIM, source) & (intensity < SATURATED)
    if mask is not None:
        usable &= np.asarray(mask, dtype=bool)
    ys, xs = np.nonzero(usable)
    c = intensity[ys, xs]
    n, _ = sphere_geometry(xs, ys, circle, K)
    A = np.concatenate([n, np.ones((len(c), 1))], 1)
    use = np.ones(len(c), dtype=bool)
    for _ in range(MAX_ITERATIONS):
        if use.sum() < MIN_MATTE_PIXELS:
            raise InputError(source, "sphere", f"only {int(use.sum())} lit, unsaturated sphere pixels: too few "
                             "to fit a light")
        sol, *_ = np.linalg.lstsq(A[use], c[use], rcond=None)
        b, ambient = sol[:3], float(sol[3])
        rho = float(np.linalg.norm(b))
        if rho == 0.0:
            raise InputError(source, "sphere", "its shading does not vary: no light direction to fit")
        lit = n @ (b / rho) > LIT_COS
        if np.array_equal(lit, use):
            break
        use = lit
    residual = A[use] @ sol - c[use]
    return MatteFit(b / rho, rho, ambient, float(np.sqrt(np.mean(residual ** 2))), int(use.sum()))


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in degrees between unit directions (…×3 each)."""
    return np.degrees(np.arccos(np.clip(np.sum(np.asarray(a) * np.asarray(b), -1), -1.0, 1.0)))


def _intensity(intensity: np.ndarray, source: str) -> np.ndarray:
    intensity = np.asarray(intensity, dtype=np.float64)
    if intensity.ndim == 3 and intensity.shape[2] == 1:
        intensity = intensity[:, :, 0]
    if intensity.ndim != 2:
        raise InputError(source, "image", f"expected one channel of intensities, got shape {intensity.shape}")
    if not np.all(np.isfinite(intensity)) or intensity.min() < 0.0 or intensity.max() > 1.0:
        raise InputError(source, "image", "intensities must be finite and in [0, 1] (see luminance())")
    return intensity


def _disc(shape: tuple[int, int], circle: Circle, fraction: float, source: str) -> np.ndarray:
    """Boolean image of the pixels whose centres lie within ``fraction × r`` of the circle's centre."""
    circle.validated(shape[1], shape[0], source)
    ys, xs = np.mgrid[:shape[0], :shape[1]]
    return (xs - circle.cx) ** 2 + (ys - circle.cy) ** 2 < (fraction * circle.r) ** 2
