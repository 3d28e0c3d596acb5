"""Relighting quality on held-out lights: dynamic textures against PTM and hemispherical harmonics.

A fixed-camera capture under m distant lights (image space = texture space) is split into folds; each fold's
images are held out, every method is fitted on the rest and renders the held-out lights, and the renders
are compared with the photographs inside the object mask. Every method is evaluated as it would be
stored: each coefficient plane (the dynamic texture's mean and basis images, PTM's and HSH's coefficient
images) is packed to signed 8 bits with its own scale and bias, and bytes per pixel count exactly those
planes (plus the dynamic texture's coefficient look-up table, float16).

Light directions are taken into the surface frame of the fixed camera, x right, y up, z toward the camera
(``l_surface = (l_x, −l_y, −l_z)`` of the brief's camera-frame direction), so lights in front of the object
lie on the upper hemisphere that PTM, HSH and the hemispherical LUT expect.

Methods: the dynamic texture (thesis ch. 4: mean + per-channel basis in linear YUV, chroma at half
resolution, coefficients as functions of the light direction baked into the LUT of
:mod:`strata.model.direction_lut`, chosen by validation on the training lights or named, see
:mod:`strata.model.coefficient_fit`) at several basis counts or with its counts chosen within a byte budget;
RGB and LRGB PTM; HSH of order 2 and 3.
Scores: PSNR and SSIM of the sRGB-encoded 8-bit images over the mask.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace

import numpy as np
from skimage.metrics import structural_similarity

from strata.core.colour import linear_to_srgb8, srgb_to_linear
from strata.model import reflectance_fit as rf
from strata.model.dynamic_texture import DynamicTextureConfig, quantize_basis
from strata.model.relightable import DEFAULT_BUDGET, LUT_RESOLUTION, fit_relightable, fit_relightable_report

# Basis counts (Y, U, V) evaluated by default. In linear light the chroma channels scale with the shading too,
# so they need more than one basis image once Y has a few.
DEFAULT_BASES = ((1, 1, 1), (2, 1, 1), (3, 2, 2), (4, 3, 3), (6, 2, 2), (8, 4, 4))


def to_surface_frame(lights: np.ndarray) -> np.ndarray:
    """Camera-frame light directions (x right, y down, z forward) → x right, y up, z toward the camera."""
    return np.asarray(lights, dtype=np.float64) * np.array([1.0, -1.0, -1.0])


def stored(planes: np.ndarray) -> np.ndarray:
    """What 8-bit storage with per-plane scale and bias gives back for (P, H, W) planes."""
    return quantize_basis(planes).unpack()


@dataclass(frozen=True)
class Method:
    """A relighting method: ``fit(images, lights) → render(light) → linear image``, and its byte count."""

    name: str
    fit: Callable[[np.ndarray, np.ndarray], tuple[Callable[[np.ndarray], np.ndarray], int]]


def dynamic_texture_method(basis: tuple[int, int, int], coefficients: str = "auto") -> Method:
    """The dynamic texture with fixed Y/U/V counts; coefficient functions chosen by validation (``"auto"``) or
    a named candidate of :mod:`strata.model.coefficient_fit` (then named in the method's name)."""

    def fit_dt(images: np.ndarray, lights: np.ndarray):
        model = fit_relightable(images, lights, DynamicTextureConfig(basis=basis), LUT_RESOLUTION,
                                coefficients=coefficients).stored()
        return model.texture_at, model.nbytes()

    suffix = "" if coefficients == "auto" else f" {coefficients}"
    return Method(f"DT {basis[0]}/{basis[1]}/{basis[2]}{suffix}", fit_dt)


def auto_dynamic_texture_method(budget: float = DEFAULT_BUDGET, coefficients: str = "auto",
                                reports: list | None = None) -> Method:
    """The dynamic texture with its basis counts chosen within ``budget`` bytes per pixel (``--basis auto``);
    each fit's :class:`strata.model.relightable.RelightFitReport` is appended to ``reports`` if given."""

    def fit_dt(images: np.ndarray, lights: np.ndarray):
        model, report = fit_relightable_report(images, lights, None, basis="auto", budget=budget,
                                               coefficients=coefficients)
        if reports is not None:
            reports.append(report)
        model = model.stored()
        return model.texture_at, model.nbytes()

    suffix = "" if coefficients == "auto" else f" {coefficients}"
    return Method(f"DT auto ≤{budget:g}{suffix}", fit_dt)


def _stored_model(model):
    """The model with every coefficient image (H, W, ...) replaced by its 8-bit storage."""
    changes = {}
    for f in fields(model):
        value = getattr(model, f.name)
        if isinstance(value, np.ndarray) and value.ndim >= 3:
            flat = value.reshape(*value.shape[:2], -1)
            changes[f.name] = np.moveaxis(stored(np.moveaxis(flat, -1, 0)), 0, -1).reshape(value.shape)
    return replace(model, **changes)


def _coefficient_method(name: str, fit_model, evaluate) -> Method:
    """PTM- or HSH-style methods, whose coefficient images are stored as 8-bit planes."""

    def fit_baseline(images: np.ndarray, lights: np.ndarray):
        model = _stored_model(fit_model(images, lights))
        return (lambda light: evaluate(model, light)), model.nbytes

    return Method(name, fit_baseline)


def baseline_methods() -> list[Method]:
    return [
        _coefficient_method("PTM (RGB)", rf.fit_ptm, rf.evaluate_ptm),
        _coefficient_method("PTM (LRGB)", rf.fit_lrgb_ptm, rf.evaluate_lrgb_ptm),
        _coefficient_method("HSH order 2", lambda images, lights: rf.fit_hsh(images, lights, 2), rf.evaluate_hsh),
        _coefficient_method("HSH order 3", lambda images, lights: rf.fit_hsh(images, lights, 3), rf.evaluate_hsh),
    ]


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """PSNR (dB) of two 8-bit images over the mask."""
    d = a[mask].astype(np.float64) - b[mask].astype(np.float64)
    mse = float(np.mean(d * d))
    return float("inf") if mse == 0 else 10.0 * np.log10(255.0**2 / mse)


def masked_ssim(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """Mean SSIM over the mask's pixels (the SSIM map is computed on the mask's bounding box)."""
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    box = np.s_[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
    _, full = structural_similarity(a[box], b[box], channel_axis=2, data_range=255, full=True)
    return float(full.mean(axis=2)[mask[box]].mean())


def folds(count: int, holdout: int) -> list[np.ndarray]:
    """Rotating folds of ``holdout`` images each, spread over the capture, so every image is held out once."""
    n_folds = -(-count // holdout)
    return [np.arange(f, count, n_folds) for f in range(n_folds)]


def evaluate_relighting(photos: list[np.ndarray], lights: np.ndarray, mask: np.ndarray, holdout: int = 1,
                        methods: list[Method] | None = None, progress=None) -> list[dict]:
    """Per method: mean PSNR and SSIM over all held-out images, and bytes per pixel.

    ``photos`` are the sRGB 8-bit H×W×3 images, ``lights`` their camera-frame directions (m×3).
    """
    methods = methods or [*(dynamic_texture_method(b) for b in DEFAULT_BASES), *baseline_methods()]
    linear = np.stack([srgb_to_linear(p[..., :3] / 255.0) for p in photos]).astype(np.float32)
    surface = to_surface_frame(lights)
    h, w = mask.shape
    scores = {m.name: {"psnr": [], "ssim": [], "bytes": []} for m in methods}
    for held in folds(len(photos), holdout):
        train = np.setdiff1d(np.arange(len(photos)), held)
        for method in methods:
            render, nbytes = method.fit(linear[train], surface[train])
            for j in held:
                image = linear_to_srgb8(render(surface[j]))
                scores[method.name]["psnr"].append(psnr(image, photos[j][..., :3], mask))
                scores[method.name]["ssim"].append(masked_ssim(image, photos[j][..., :3], mask))
                scores[method.name]["bytes"].append(nbytes)
            if progress is not None:
                progress()
    return [{"method": name, "psnr": float(np.mean(s["psnr"])), "ssim": float(np.mean(s["ssim"])),
             "bytes_per_pixel": float(np.mean(s["bytes"])) / (h * w), "held_out": len(s["psnr"])}
            for name, s in scores.items()]
