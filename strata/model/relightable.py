"""A relightable texture: a dynamic model whose coefficients are looked up by light direction (ch. 4, §4.4).

For a fixed camera, image space is texture space, and the mesh is one quad of the image's aspect ratio in the
surface frame (x right, y up, z toward the camera). The training images' coefficients, as functions of the
light direction in that frame, are baked into an octahedral look-up table over the hemisphere
(:mod:`strata.model.dynamic_model`).

**Chosen by validation** (:mod:`strata.model.coefficient_fit`). The dynamic texture is fitted here from the
Y/U/V stacks' Gram matrices (the same mean + PCA basis as
:func:`strata.model.dynamic_texture.fit_dynamic_texture`, without masks). From those m×m matrices alone,
every training image is held out in turn (at most 48 rotating folds): the PCA of the others, its
projection, and every coefficient-function candidate fitted to the others' coefficients give its exact
held-out error in linear YUV for every basis count. Channel errors are weighted to linear RGB (the squared
column norms of the YUV → RGB matrix, times the box factor² for the pixels a chroma texel covers), and each
held-out image's error becomes a PSNR, the measure relighting is judged by.

* ``basis="auto"``: the Y/U/V counts whose stored size (:func:`model_bytes`, as :meth:`DynamicModel.nbytes`
  counts it) is within ``budget`` bytes per pixel and whose **basis** best explains the held-out images (the
  mean held-out PSNR of their projection onto the others' basis). The coefficient error is left out of this
  choice: a held-out light leaves a gap twice the spacing of the training lights, so leave-one-out overstates
  how badly the coefficients of the later basis images are predicted between lights, and chose too few.
* The coefficient functions: :func:`strata.model.coefficient_fit.select` over the candidates' held-out PSNRs
  at those counts. The winner, refitted to all m lights (its λ by closed-form leave-one-out), is baked into
  the table, so renderers and the file format are unchanged.
* **The table** (:func:`choose_table`): its resolution R ∈ :data:`TABLE_RESOLUTIONS` (within the budget) and its
  bake (point samples or least squares, :func:`strata.model.direction_lut.build_lut`), by
  :data:`TABLE_FOLDS`-fold validation over the training lights: the winning function is refitted without each
  fold, baked, and looked up at the fold's lights; the error is against their coefficients, weighted to
  linear RGB. A 32² table's bilinear look-up limited the smoothest materials (SynthRTI material 1: 52.8 dB
  with the function 2 dB above it), while a sharper table can lose where the function overfits (material 5):
  only validation tells them apart.

:class:`RelightFitReport` says what was chosen and the held-out scores behind it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from strata.core.colour import YUV_TO_RGB, rgb_to_yuv
from strata.core.errors import InputError
from strata.core.mesh import TriangleMesh, quad
from strata.model.coefficient_fit import (
    AUTO_CANDIDATES,
    CANDIDATES,
    candidate,
    fit_function,
    rotating_folds,
    select,
    validate,
)
from strata.model.direction_lut import BAKES, Bake, DirectionLUT, build_lut, check_directions, check_distinct, lookup
from strata.model.dynamic_model import DynamicModel
from strata.model.dynamic_texture import (
    ChannelBasis,
    DynamicTexture,
    DynamicTextureConfig,
    downsample_box,
    gram_matrix,
    top_eigenpairs,
)
from strata.model.reflectance_fit import PLANE_HEADER_BYTES

LUT_RESOLUTION = 32
# The coefficient tables' resolutions that validation chooses among (within the byte budget), and its folds.
TABLE_RESOLUTIONS = (32, 40, 48, 56, 64)
TABLE_FOLDS = 8
# Bytes per pixel of PTM-LRGB (nine 8-bit planes): the default budget of an automatic basis.
DEFAULT_BUDGET = 9.0
# Fewer lights than this are not validated: the old cubic RBF and the given basis are used.
MIN_VALIDATION_LIGHTS = 5


def image_quad(size: tuple[int, int]) -> TriangleMesh:
    """The quad of an H×W image, its longer side 1 unit long."""
    h, w = size
    return quad(w / max(w, h), h / max(w, h))


def model_bytes(size: tuple[int, int], factors: tuple[int, int, int], counts: tuple[int, int, int],
                lut_resolution: int = LUT_RESOLUTION) -> int:
    """Bytes of the stored model (:meth:`DynamicModel.nbytes`) for an H×W texture with ``counts`` basis
    images per channel: 1 + k 8-bit planes per channel, each with its scale and bias, and the float16 LUT."""
    planes = sum((1 + k) * (-(-size[0] // f)) * (-(-size[1] // f)) + (1 + k) * PLANE_HEADER_BYTES
                 for f, k in zip(factors, counts, strict=True))
    return planes + 2 * lut_resolution * lut_resolution * sum(counts)


def channel_weights(factors: tuple[int, int, int]) -> np.ndarray:
    """Per Y/U/V channel, the linear-RGB squared error (summed over R, G, B and the full-resolution pixels it
    covers) of a unit error in one of its texels."""
    return (YUV_TO_RGB ** 2).sum(axis=0) * np.asarray(factors, dtype=np.float64) ** 2


@dataclass(frozen=True)
class RelightFitReport:
    """What :func:`fit_relightable_report` chose and why.

    ``loo_psnr``: each candidate's held-out PSNR (linear RGB, dB) at the chosen basis; empty when not
    validated. ``smoothing``: the chosen function's λ per coefficient (relative to mean Φ; inf = terms
    only)."""

    basis: tuple[int, int, int]
    coefficients: str
    auto_basis: bool
    budget: float | None
    bytes_per_pixel: float
    loo_psnr: dict[str, float] = field(default_factory=dict)
    smoothing: tuple[float, ...] = ()
    held_out: int = 0
    folds: int = 0
    too_few: bool = False  # fewer than MIN_VALIDATION_LIGHTS lights: nothing was validated
    basis_psnr: float | None = None  # held-out images projected onto the others' basis (linear RGB, dB)
    table: tuple[int, str] = (LUT_RESOLUTION, "samples")  # the coefficient table's resolution and bake
    table_errors: dict[str, float] = field(default_factory=dict)  # each table option's held-out error, relative

    @property
    def validated(self) -> bool:
        return bool(self.loo_psnr)

    def record(self) -> dict:
        """The choice as JSON values, for the model file (``DynamicModel.fit``)."""
        finite = [float(v) if np.isfinite(v) else None for v in self.smoothing]  # None: λ = ∞, terms only
        return {"basis": list(self.basis), "autoBasis": self.auto_basis, "budget": self.budget,
                "bytesPerPixel": round(float(self.bytes_per_pixel), 4), "coefficients": self.coefficients,
                "smoothing": finite[:1], "heldOutPsnr": {k: round(float(v), 3) for k, v in self.loo_psnr.items()},
                "heldOutLights": self.held_out,
                "table": {"resolution": self.table[0], "bake": self.table[1],
                          "heldOutError": {k: round(float(v), 4) for k, v in self.table_errors.items()}}}

    def summary(self) -> str:
        counts = "/".join(map(str, self.basis))
        head = f"basis auto: {counts}" if self.auto_basis else f"basis {counts}"
        budget = f" ≤ {self.budget:g}" if self.auto_basis and self.budget is not None else ""
        if self.auto_basis and self.basis_psnr is not None:
            budget += f"; the basis that best explains held-out lights, {self.basis_psnr:.1f} dB"
        lam = ""
        if self.smoothing and candidate(self.coefficients).kernel:
            value = self.smoothing[0]
            lam = " (λ = 0)" if value == 0 else " (λ = ∞: terms only)" if not np.isfinite(value) else \
                f" (λ = {value:.2g})"
        table = f", {self.table[0]}² {self.table[1]} table" if self.table_errors else ""
        text = f"{head} ({self.bytes_per_pixel:.2f} B/px{budget}), {self.coefficients} coefficients{lam}{table}"
        if not self.validated:
            return text + (" (not validated: too few lights)" if self.too_few else " (as named, not validated)")
        others = ", ".join(f"{k} {v:.1f}" for k, v in sorted(self.loo_psnr.items(), key=lambda kv: -kv[1])
                           if k != self.coefficients)
        return (f"{text}, held-out {self.loo_psnr[self.coefficients]:.1f} dB over {self.held_out} training "
                f"lights (linear RGB; {others})")


def _stacks(images: np.ndarray, factors: tuple[int, int, int], chunk: int
            ) -> tuple[list[np.ndarray], list[np.ndarray], list[tuple[int, int]]]:
    """Per channel: the image-major m×n stack centred on its mean, the mean, and the channel's h×w."""
    m, h, w = images.shape[:3]
    low = [(-(-h // f), -(-w // f)) for f in factors]
    stacks = [np.empty((m, a * b), dtype=np.float32) for a, b in low]
    for i in range(m):
        img = np.asarray(images[i], dtype=np.float32)
        if not np.isfinite(img).all():
            raise InputError(f"image {i}", "pixels", f"{np.count_nonzero(~np.isfinite(img).all(axis=2))} "
                             "texel(s) are not finite (NaN or infinity)")
        yuv = rgb_to_yuv(img)
        for c, f in enumerate(factors):
            stacks[c][i] = downsample_box(yuv[..., c], None, f)[0].ravel()
    means = []
    for stack in stacks:
        mean = stack.sum(axis=0, dtype=np.float64) / m
        mean = mean.astype(np.float32)
        for s in range(0, stack.shape[1], chunk):
            stack[:, s:s + chunk] -= mean[s:s + chunk]
        means.append(mean)
    return stacks, means, low


def _image_errors(errors: list[np.ndarray], weights: np.ndarray) -> np.ndarray:
    """Per held-out image, the weighted error of every count triple: (m, K_Y + 1, K_U + 1, K_V + 1)."""
    return (weights[0] * errors[0][:, :, None, None] + weights[1] * errors[1][:, None, :, None]
            + weights[2] * errors[2][:, None, None, :])


def _image_psnr(per_image: np.ndarray, texel_components: int) -> np.ndarray:
    """Held-out PSNR (linear RGB, dB) of each image from its squared error summed over texel components."""
    return -10.0 * np.log10(np.maximum(per_image / texel_components, 1e-30))


def fit_relightable(images: np.ndarray, lights: np.ndarray, config: DynamicTextureConfig | None = None,
                    lut_resolution: int | None = None, *, basis: Literal["auto"] | None = None,
                    budget: float = DEFAULT_BUDGET, coefficients: str = "auto") -> DynamicModel:
    """Fit to linear RGB ``images`` (m, H, W, 3) lit from surface-frame ``lights`` (m, 3).

    ``config.basis`` gives the Y/U/V counts unless ``basis="auto"`` (chosen under ``budget`` bytes per pixel);
    ``coefficients`` is a candidate of :data:`strata.model.coefficient_fit.CANDIDATES` or ``"auto"``
    (chosen by validation); ``lut_resolution`` fixes the table (point-sampled) instead of validating it.
    :func:`fit_relightable_report` also says what was chosen."""
    return fit_relightable_report(images, lights, config, lut_resolution, basis=basis, budget=budget,
                                  coefficients=coefficients)[0]


def fit_relightable_report(images: np.ndarray, lights: np.ndarray, config: DynamicTextureConfig | None = None,
                           lut_resolution: int | None = None, *, basis: Literal["auto"] | None = None,
                           budget: float = DEFAULT_BUDGET, coefficients: str = "auto"
                           ) -> tuple[DynamicModel, RelightFitReport]:
    """:func:`fit_relightable`, and the :class:`RelightFitReport` of its choices."""
    config = config or DynamicTextureConfig()
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[3] != 3 or len(images) < 1:
        raise InputError("images", "shape", f"expected (m, H, W, 3) linear RGB images, got {images.shape}")
    if basis not in (None, "auto"):
        raise InputError("relightable fit", "basis", f"expected None or 'auto', got {basis!r}")
    if coefficients != "auto":
        candidate(coefficients)
    if basis == "auto" and not budget > 0:
        raise InputError("relightable fit", "budget", f"expected a positive number of bytes per pixel, got {budget}")
    m, size = len(images), images.shape[1:3]
    d = check_directions(lights, "lights", "light")
    if len(d) != m:
        raise InputError("lights", "count", f"{len(d)} lights for {m} images")
    check_distinct(d, "lights", "light")
    factors = tuple(int(f) for f in config.factor)
    stacks, means, low = _stacks(images, factors, config.chunk_texels)
    grams = [gram_matrix(s, config.chunk_texels) for s in stacks]
    pixels = size[0] * size[1]
    allowed = budget * pixels
    base_resolution = LUT_RESOLUTION if lut_resolution is None else lut_resolution

    fixed = tuple(min(int(k), m) for k in config.basis)
    if basis == "auto":
        kmax = []
        for c in range(3):
            k = 0
            while k < m - 2 and model_bytes(size, factors, tuple(k + 1 if j == c else 0 for j in range(3)),
                                            base_resolution) <= allowed:
                k += 1
            kmax.append(k)
        kmax = tuple(kmax)
    else:
        kmax = fixed
    names = AUTO_CANDIDATES if coefficients == "auto" else (coefficients,)
    validated = m >= MIN_VALIDATION_LIGHTS and (coefficients == "auto" or basis == "auto")
    weights = channel_weights(factors)
    scores: dict[str, float] = {}
    held = folds = 0
    basis_psnr = None
    if validated:
        v = validate(grams, d, kmax, [c for c in CANDIDATES if c.name in names], channel_weights=weights)
        held, folds = m, v.folds
        nbytes = None
        if basis == "auto":
            grids = np.meshgrid(*(np.arange(k + 1) for k in kmax), indexing="ij")
            nbytes = np.vectorize(lambda a, b, c: model_bytes(size, factors, (a, b, c), base_resolution))(*grids)
        counts = kmax
        if nbytes is not None:
            # the counts whose basis best explains held-out images (see the module docstring)
            score = _image_psnr(_image_errors(v.truncation, weights), 3 * pixels).mean(axis=0)
            score = np.where(nbytes <= allowed, score, -np.inf)
            i = np.lexsort((nbytes.ravel(), -score.ravel()))[0]  # ties go to the smaller model
            counts = tuple(int(a) for a in np.unravel_index(i, score.shape))
            basis_psnr = float(score.ravel()[i])
        per_image = {n: _image_psnr(_image_errors([e[:, k:k + 1] for e, k in zip(v.errors[n], counts, strict=True)],
                                                  weights), 3 * pixels).reshape(m) for n in names}
        chosen = select(per_image)
        scores = {n: float(per_image[n].mean()) for n in names}
    else:
        chosen = "rbf" if coefficients == "auto" else coefficients
        counts = fixed
        if basis == "auto":  # too few lights to validate: the largest Y count within the budget, no chroma
            counts = (kmax[0], 0, 0)

    channels = []
    for c, ((h, w), stack) in enumerate(zip(low, stacks, strict=True)):
        lam, vec = top_eigenpairs(grams[c], counts[c]) if counts[c] else (np.zeros(0), np.zeros((m, 0)))
        planes = ((vec / np.sqrt(lam)).T.astype(np.float32) @ stack if len(lam)
                  else np.zeros((0, h * w), dtype=np.float32))
        channels.append(ChannelBasis(mean=means[c].reshape(h, w), basis=planes.reshape(-1, h, w),
                                     coefficients=(vec * np.sqrt(lam)).astype(np.float32), eigenvalues=lam,
                                     factor=factors[c]))
    texture = DynamicTexture(channels=tuple(channels), size=size)
    y = np.concatenate([ch.coefficients for ch in texture.channels], axis=1)
    lut, smoothing = None, ()
    table: tuple[int, Bake] = (base_resolution, "samples")
    table_errors: dict[str, float] = {}
    if y.shape[1]:
        if m < 3:
            raise InputError("lights", "count", f"need at least 3 lights for a coefficient table, got {m}")
        column_weights = np.repeat(weights, [len(ch.basis) for ch in texture.channels])
        if validated and lut_resolution is None:
            options = [(r, bake) for r in TABLE_RESOLUTIONS for bake in BAKES
                       if r == LUT_RESOLUTION or model_bytes(size, factors, counts, r) <= allowed]
            table, table_errors = choose_table(d, y, chosen, column_weights, options)
        function, _ = fit_function(d, y, chosen, column_weights=column_weights)
        lut = build_lut(function, table[0], "hemisphere", table[1])
        smoothing = tuple(float(s) for s in function.smoothing)
    model = DynamicModel(image_quad(texture.size), texture, lut, "light")
    report = RelightFitReport(basis=model.basis_counts, coefficients=chosen, auto_basis=basis == "auto",
                              budget=budget if basis == "auto" else None,
                              bytes_per_pixel=model.nbytes() / pixels, loo_psnr=scores, smoothing=smoothing,
                              too_few=m < MIN_VALIDATION_LIGHTS, basis_psnr=basis_psnr,
                              held_out=held, folds=folds, table=table, table_errors=table_errors)
    return model, report


def choose_table(dirs: np.ndarray, values: np.ndarray, chosen: str, column_weights: np.ndarray,
                 options: list[tuple[int, Bake]], n_folds: int = TABLE_FOLDS
                 ) -> tuple[tuple[int, Bake], dict[str, float]]:
    """The table option (resolution, bake) whose look-ups best predict held-out lights' coefficients.

    ``values`` (m, k) are the coefficients at the m unit ``dirs``; in each of ``n_folds`` rotating folds the
    function ``chosen`` is fitted to the others and every option's table is baked from it; the error is the
    ``column_weights``-weighted squared difference at the held-out lights. Returns the winner (the smaller
    table on a tie) and every option's error relative to the winner's, keyed ``"R/bake"``."""
    errors = dict.fromkeys(options, 0.0)
    for held in rotating_folds(len(dirs), min(n_folds, len(dirs))):
        train = np.setdiff1d(np.arange(len(dirs)), held)
        function, _ = fit_function(dirs[train], values[train], chosen, column_weights=column_weights)
        for r, bake in options:
            lut: DirectionLUT = build_lut(function, r, "hemisphere", bake)
            errors[(r, bake)] += float((column_weights * (lookup(lut, dirs[held]) - values[held]) ** 2).sum())
    best = min(options, key=lambda o: (errors[o], o[0]))
    scale = max(errors[best], 1e-30)
    return best, {f"{r}/{bake}": errors[(r, bake)] / scale for r, bake in options}
