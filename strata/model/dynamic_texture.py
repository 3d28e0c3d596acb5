"""Dynamic texture: a mean plus a PCA basis per Y/U/V channel, fitted to m images in texture space (thesis §4.2,
§4.3, §4.5.2; missing texels as in §6.1.2).

Per channel c ∈ {Y, U, V} (linear BT.709 YUV of linear RGB, :mod:`strata.core.colour`), at its own resolution
(an integer box factor f_c: each low-resolution texel is the average, in linear light, of the valid full-resolution
texels of its f_c×f_c block), let t_j ∈ ℝⁿ be image j's texels and T = [t_1 … t_m] (n×m). With the per-texel mean
t̄ and the centred stack X = T − t̄1ᵀ, the m×m Gram matrix G = XᵀX = Σ_chunks X_cᵀ X_c is accumulated over
chunks of texels (float32 products, float64 sums). Its eigen-decomposition G = M Λ Mᵀ (λ_1 ≥ λ_2 ≥ …) gives
the top-k basis

    B = X M_k Λ_k^(−1/2)   (orthonormal columns: BᵀB = I_k),

and image j's coefficients y_j = Bᵀ(t_j − t̄) = Λ_k^(1/2) M_kᵀ e_j, so t_j ≈ t̄ + B y_j, the best rank-k
approximation of X in the least-squares sense (§4.2; the thesis's B = TM_k, Y = M_kᵀ, scaled so that B is
orthonormal, which makes the per-basis 8-bit scales of §4.5.2 comparable). Eigenpairs with λ ≤ 10⁻⁶ λ_1 are
dropped, so k may come out below the requested count: the float32 chunk products put errors of ~10⁻⁷ λ_1 into
G, so such directions are not determined by the data (their σ is under 0.1 % of σ_1).

The stack is built in one pass over the images (each image loaded once, and converted to YUV and box-averaged
a band of rows at a time), stored once, image-major (m×n float32 per channel; which entries are missing, one
bit each); the Gram matrix, the basis and the EM updates work on texel chunks of it, so besides the stack
only O(m·chunk) temporaries exist. (A full SVD of T needs T plus its n×m factor plus workspace.) Where the
stacks would pass a memory bound (:func:`fit_plan`) they live in scratch files instead
(:class:`~strata.core.scratch.ScratchMatrix`), read one block of whole chunks at a time: G and the centring
see the same chunks in the same order, so mean, G and the coefficients come out the same to the bit, and the
basis Λ^(−1/2) Mᵀ A, a product per block, to rounding.

Missing texels (invalid in an image's mask, or outside it for every full-resolution texel of a block):

* ``"mean"``: fill with the texel's mean over the images where it is valid (§6.1.2), then fit as above.
* ``"em"``: EM PCA in its zero-noise limit (iterative low-rank imputation, Roweis 1998): start from the mean
  fill, then repeat: fit the rank-k projector P = M_k M_kᵀ of the current centred stack, replace the missing
  entries by the reconstruction X P, re-centre. It stops after ``em_iterations`` rounds or when the RMS change
  of the missing entries in one round falls below ``em_tolerance`` × the RMS of the valid centred entries; the
  basis is then fitted to the final fill. Rounds and final change are recorded per channel.

Texels valid in no image at all get the value 0 (no observation to fill from).

**Chroma floor** (``chroma_floor`` φ). The channels are fitted Y first. A chroma channel c whose first
eigenvalue per unit of texel weight (texel count, or with camera-space weights their sum) is below φ times the
luma's, λ₁(c)/n_c < φ λ₁(Y)/n_Y, keeps its mean alone: its largest variation across the images is too small
to be worth basis images (a grey object's chroma under changing view).

**Camera space** (thesis §7.1.3; ``texel_weights``). The fit above minimises the error of the *texels*, each
texel counting once. What a viewer sees is the error of the *pictures*, in which a texel counts as often as
the photo pixels it covers: with a per-texel weight w_t (the pixels it covers summed over the views,
:attr:`strata.model.view_textures.ViewTextures.coverage`) the objective becomes Σ_t w_t ‖x_t − B_t y‖², x_t ∈
ℝᵐ the texel's centred values over the images. With Z = X diag(√w) its minimiser is the projection of X onto
the top-k eigenvectors M_k of the weighted Gram matrix G_w = Z Zᵀ = Σ_t w_t x_t x_tᵀ: X_k = M_k M_kᵀ X, so only
G changes (B = Λ^(−1/2) M_kᵀ X as before, now orthonormal in the w-weighted inner product). A chroma texel of
factor f takes the sum of its block's weights. The EM fill stays unweighted. It is exact for one photo per
texel pixel-aligned; across views it weights every view of a texel alike (each view's own footprint would
need per-view weights, which the Gram form does not allow).

Reconstruction: per channel t̄ + B y, the channels of factor f > 1 upsampled bilinearly to full resolution
(low-resolution texel i centred at full-resolution coordinate f·i + (f − 1)/2, clamped at the borders), then
converted back to linear RGB.

Quantization (§4.5.2): each basis image b is stored as signed 8-bit q = round((b − β)/s) ∈ [−127, 127] with
bias β = (max b + min b)/2 and scale s = (max b − min b)/254, unpacked as s·q + β, so every texel's error is at
most s/2 (half a step); or as float16. :func:`quantization_error` reports the RMS each adds to the
reconstruction of the training images, in linear RGB.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from strata.core.colour import rgb_to_yuv, yuv_to_rgb
from strata.core.errors import InputError
from strata.core.memory import size_text
from strata.core.scratch import ScratchMatrix

CHANNELS = ("Y", "U", "V")
Quantization = Literal["float32", "float16", "int8"]
RELATIVE_EIGEN_FLOOR = 1e-6


@dataclass(frozen=True)
class DynamicTextureConfig:
    """Fitting options: basis images per channel (Y, U, V), box downsampling factor per channel, missing-texel
    method, EM iteration limit and tolerance, the texel chunk size of the streamed linear algebra, and the
    chroma floor (a chroma channel whose variation across the images is below this fraction of the luma's
    gets no basis images, only its mean; 0: every channel gets what ``basis`` asks)."""

    basis: tuple[int, int, int] = (16, 4, 4)
    factor: tuple[int, int, int] = (1, 2, 2)
    missing: Literal["mean", "em"] = "mean"
    em_iterations: int = 30
    em_tolerance: float = 1e-4
    chunk_texels: int = 1 << 16
    chroma_floor: float = 0.0

    def __post_init__(self) -> None:
        if len(self.basis) != 3 or any(int(k) != k or k < 0 for k in self.basis):
            raise InputError("DynamicTextureConfig", "basis", f"need 3 counts ≥ 0, got {self.basis}")
        if len(self.factor) != 3 or any(int(f) != f or f < 1 for f in self.factor):
            raise InputError("DynamicTextureConfig", "factor", f"need 3 integer factors ≥ 1, got {self.factor}")
        if self.missing not in ("mean", "em"):
            raise InputError("DynamicTextureConfig", "missing", f"must be 'mean' or 'em', got {self.missing!r}")
        if self.em_iterations < 1 or not self.em_tolerance >= 0:
            raise InputError("DynamicTextureConfig", "em_iterations",
                             "need em_iterations ≥ 1 and em_tolerance ≥ 0")
        if self.chunk_texels < 1:
            raise InputError("DynamicTextureConfig", "chunk_texels", "must be ≥ 1")
        if not 0 <= self.chroma_floor < 1:
            raise InputError("DynamicTextureConfig", "chroma_floor", f"must be in [0, 1), got {self.chroma_floor}")


@dataclass(frozen=True)
class ChannelBasis:
    """One channel's fit at its own resolution: mean (h×w), basis (k×h×w, orthonormal when flattened),
    training coefficients (m×k), eigenvalues (k, descending), box factor, EM rounds run and last RMS change."""

    mean: np.ndarray
    basis: np.ndarray
    coefficients: np.ndarray
    eigenvalues: np.ndarray
    factor: int
    em_rounds: int = 0
    em_change: float = 0.0

    @property
    def shape(self) -> tuple[int, int]:
        return self.mean.shape

    def texture(self, y: np.ndarray) -> np.ndarray:
        """t̄ + B y at this channel's resolution (h×w float32)."""
        k = len(self.basis)
        y = np.asarray(y, dtype=np.float32).reshape(k)
        return self.mean + np.tensordot(y, self.basis, axes=1) if k else self.mean.copy()


@dataclass(frozen=True)
class DynamicTexture:
    """Mean + basis + coefficients for the Y, U and V channels of an H×W texture (``size`` = (H, W))."""

    channels: tuple[ChannelBasis, ChannelBasis, ChannelBasis]
    size: tuple[int, int]

    @property
    def count(self) -> int:
        """Number of training images."""
        return len(self.channels[0].coefficients)

    def reconstruct(self, coefficients: Sequence[np.ndarray]) -> np.ndarray:
        """Linear RGB H×W×3 float32 texture for one coefficient vector per channel (lengths k_Y, k_U, k_V)."""
        yuv = np.empty((*self.size, 3), dtype=np.float32)
        for c, (ch, y) in enumerate(zip(self.channels, coefficients, strict=True)):
            yuv[..., c] = upsample_bilinear(ch.texture(y), ch.factor, self.size)
        return yuv_to_rgb(yuv)

    def reconstruct_training(self, j: int) -> np.ndarray:
        """Linear RGB reconstruction of training image j from its stored coefficients."""
        return self.reconstruct([ch.coefficients[j] for ch in self.channels])

    def nbytes(self, quantization: Quantization = "int8") -> int:
        """Bytes needed to store it: basis at ``quantization`` (int8 adds a float32 scale and bias per basis
        image), mean and coefficient tables (m×k) as float32."""
        per_texel = {"float32": 4, "float16": 2, "int8": 1}[quantization]
        total = 0
        for ch in self.channels:
            k, texels = len(ch.basis), ch.mean.size
            total += 4 * texels + per_texel * k * texels + 4 * ch.coefficients.size
            if quantization == "int8":
                total += 2 * 4 * k
        return total


# ---------------------------------------------------------------------------------------------------------
# Resampling.


def downsample_box(values: np.ndarray, weights: np.ndarray | None, factor: int) -> tuple[np.ndarray, np.ndarray]:
    """Weighted f×f box average of an H×W image: (ceil(H/f)×ceil(W/f) averages, summed weights).

    ``weights`` None means all ones. Blocks running over the border are averaged over their texels inside; a
    block of zero weight gets 0.
    """
    h, w = values.shape
    if weights is None and h % factor == 0 and w % factor == 0:
        shape = (h // factor, factor, w // factor, factor)
        avg = values.reshape(shape).mean(axis=(1, 3), dtype=np.float32)
        return avg, np.full(avg.shape, factor * factor, dtype=np.float32)
    if weights is None:
        weights = np.ones((h, w), dtype=np.float32)
    if factor == 1:
        return np.where(weights > 0, values, 0).astype(np.float32), weights.astype(np.float32)
    hp, wp = -(-h // factor) * factor, -(-w // factor) * factor
    vw = np.zeros((hp, wp), dtype=np.float64)
    ww = np.zeros((hp, wp), dtype=np.float64)
    ww[:h, :w] = weights
    vw[:h, :w] = np.where(weights > 0, values, 0) * weights
    shape = (hp // factor, factor, wp // factor, factor)
    s, n = vw.reshape(shape).sum(axis=(1, 3)), ww.reshape(shape).sum(axis=(1, 3))
    avg = np.divide(s, n, out=np.zeros_like(s), where=n > 0)
    return avg.astype(np.float32), n.astype(np.float32)


def _axis_weights(low: int, factor: int, full: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = (np.arange(full) - (factor - 1) / 2.0) / factor
    x = np.clip(x, 0.0, low - 1)
    i0 = np.floor(x).astype(np.intp)
    i1 = np.minimum(i0 + 1, low - 1)
    return i0, i1, (x - i0).astype(np.float32)


def upsample_bilinear(image: np.ndarray, factor: int, size: tuple[int, int]) -> np.ndarray:
    """Bilinear upsampling of a box-downsampled h×w image back to ``size`` (see the module docstring)."""
    if factor == 1:
        return image.astype(np.float32, copy=False)
    r0, r1, fr = _axis_weights(image.shape[0], factor, size[0])
    c0, c1, fc = _axis_weights(image.shape[1], factor, size[1])
    rows = image[r0] * (1 - fr)[:, None] + image[r1] * fr[:, None]
    return (rows[:, c0] * (1 - fc) + rows[:, c1] * fc).astype(np.float32)


# ---------------------------------------------------------------------------------------------------------
# Linear algebra on image-major stacks A (m×n, A = Xᵀ): in memory, or a ScratchMatrix read in column blocks.

Stack = np.ndarray | ScratchMatrix


def column_blocks(stack: Stack, write: bool = False) -> Iterator[tuple[int, np.ndarray]]:
    """(start, columns) over a stack: an array is one block (a view, so edits land in it); a scratch matrix is
    read a block at a time and, with ``write``, each block is written back as the caller left it."""
    if isinstance(stack, np.ndarray):
        yield 0, stack
    else:
        yield from stack.blocks(write)


def _chunks(block: np.ndarray, chunk: int) -> Iterator[tuple[int, np.ndarray]]:
    for s in range(0, block.shape[1], chunk):
        yield s, block[:, s:s + chunk]


def gram_matrix(stack: Stack, chunk_texels: int, texel_weights: np.ndarray | None = None) -> np.ndarray:
    """G = A diag(w) Aᵀ (m×m float64) for an image-major stack A (m×n) and texel weights w (n,) (default 1),
    accumulated over texel chunks (a scratch matrix's blocks are whole chunks, so the sums are the same)."""
    m = stack.shape[0]
    g = np.zeros((m, m), dtype=np.float64)
    for start, block in column_blocks(stack):
        for s, a in _chunks(block, chunk_texels):
            if texel_weights is None:
                g += (a @ a.T).astype(np.float64)
            else:
                w = texel_weights[start + s:start + s + a.shape[1]].astype(np.float32)
                g += ((a * w) @ a.T).astype(np.float64)
    return g


def top_eigenpairs(gram: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k largest eigenvalues (descending) of a symmetric Gram matrix and their eigenvectors (m×k),
    without those at or below 10⁻⁶ λ_1."""
    lam, vec = np.linalg.eigh(gram)
    lam, vec = lam[::-1], vec[:, ::-1]
    floor = RELATIVE_EIGEN_FLOOR * max(lam[0], 0.0) if len(lam) else 0.0
    keep = min(k, int(np.count_nonzero(lam > floor)) if floor > 0 else 0)
    return lam[:keep].copy(), vec[:, :keep].copy()


def _basis_from(stack: Stack, lam: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """B (k×n) = Λ^(−1/2) Mᵀ A: orthonormal basis images as rows."""
    w = (vec / np.sqrt(lam)).T.astype(np.float32)
    if isinstance(stack, np.ndarray):
        return w @ stack
    basis = np.empty((len(w), stack.shape[1]), np.float32)
    for start, block in column_blocks(stack):
        basis[:, start:start + block.shape[1]] = w @ block
    return basis


def _missing_at(missing: np.ndarray, start: int, width: int) -> np.ndarray:
    """Columns [start, start + width) of a bit-packed m×n missing-entry mask, as bool (m, width)."""
    first = start // 8
    bits = np.unpackbits(missing[:, first:(start + width + 7) // 8], axis=1)
    return bits[:, start - 8 * first:start - 8 * first + width].astype(bool)


def _recentre(stack: Stack, mean: np.ndarray, chunk: int) -> None:
    for start, block in column_blocks(stack, write=True):
        for s, a in _chunks(block, chunk):
            d = a.mean(axis=0)
            a -= d
            mean[start + s:start + s + a.shape[1]] += d


def _em_fill(stack: Stack, missing: np.ndarray, mean: np.ndarray, k: int, config: DynamicTextureConfig
             ) -> tuple[int, float]:
    """Iterative rank-k imputation of the missing entries (bit-packed) of a centred stack, in place; (rounds,
    last change)."""
    chunk = config.chunk_texels
    m, n = stack.shape
    n_missing, valid_sq = _missing_stats(stack, missing, chunk)
    scale = np.sqrt(valid_sq / max(1, m * n - n_missing))
    rounds, change = 0, 0.0
    while n_missing and k and rounds < config.em_iterations:
        rounds += 1
        _, vec = top_eigenpairs(gram_matrix(stack, chunk), k)
        sq = _impute(stack, missing, (vec @ vec.T).astype(np.float32), chunk)
        _recentre(stack, mean, chunk)
        change = float(np.sqrt(sq / n_missing))
        if change <= config.em_tolerance * scale:
            break
    return rounds, change


def _missing_stats(stack: Stack, missing: np.ndarray, chunk: int) -> tuple[int, float]:
    """The number of missing entries and the sum of squares of the others."""
    n_missing, valid_sq = 0, 0.0
    for start, block in column_blocks(stack):
        for s, a in _chunks(block, chunk):
            miss = _missing_at(missing, start + s, a.shape[1])
            n_missing += int(np.count_nonzero(miss))
            valid_sq += float(np.sum(np.where(miss, 0, a) ** 2, dtype=np.float64))
    return n_missing, valid_sq


def _impute(stack: Stack, missing: np.ndarray, proj: np.ndarray, chunk: int) -> float:
    """Missing entries replaced by their rank-k reconstruction ``proj`` A, in place; the sum of squared changes."""
    sq = 0.0
    for start, block in column_blocks(stack, write=True):
        for s, a in _chunks(block, chunk):
            new = np.where(_missing_at(missing, start + s, a.shape[1]), proj @ a, a)
            sq += float(np.sum((new - a) ** 2, dtype=np.float64))
            a[...] = new
    return sq


def _centre(stack: Stack, mean: np.ndarray, missing: np.ndarray | None, chunk: int) -> None:
    """A ← A − t̄ᵀ, and 0 at the missing entries (their mean fill, centred)."""
    for start, block in column_blocks(stack, write=True):
        for s, a in _chunks(block, chunk):
            a -= mean[start + s:start + s + a.shape[1]]
            if missing is not None:
                a[_missing_at(missing, start + s, a.shape[1])] = 0.0


# ---------------------------------------------------------------------------------------------------------
# Fitting.

# Per full-resolution texel, the bytes one image's load holds at once (the image and its mask, its finiteness,
# its rows in the stacks' resolutions, a stored view's unpacking; the conversion takes only a band of rows).
IMAGE_BYTES_PER_TEXEL = 32
# A scratch block is read into one buffer, then centred or multiplied a chunk at a time (chunk temporaries aside).
BLOCK_COPIES = 1


@dataclass(frozen=True)
class FitPlan:
    """Where the stacks of a fit live: ``count`` images of ``texels`` values (all channels at their own
    resolutions, or with ``by_channel`` the largest channel's: each channel's stack is filled and fitted before
    the next one's, the images loaded once a channel), ``stack_bytes`` held at once; in memory, or
    (``block`` > 0) in a scratch file read in blocks of ``block`` texels, ``passes`` of them over the largest
    channel."""

    count: int
    texels: int
    stack_bytes: int
    block: int = 0
    passes: int = 1

    bits: int = 0
    by_channel: bool = False

    @property
    def in_memory(self) -> bool:
        return self.block == 0

    @property
    def least_bytes(self) -> int:
        """What the stacks hold in memory at the most: all of them, or the masks and one block."""
        return self.stack_bytes if self.in_memory else self.bits + BLOCK_COPIES * 4 * self.count * self.block

    def summary(self) -> str:
        each = ", a channel at a time" if self.by_channel else ""
        if self.in_memory:
            return (f"{self.count} views × {self.texels / 1e6:.2f} M texels in memory ({size_text(self.stack_bytes)})"
                    + each)
        return (f"{self.passes} passes of {self.block / 1e6:.2f} M texels × {self.count} views through "
                f"{size_text(self.stack_bytes - self.bits)} of scratch files" + each)


def _low_sizes(size: tuple[int, int], config: DynamicTextureConfig) -> list[tuple[int, int]]:
    return [(-(-size[0] // f), -(-size[1] // f)) for f in config.factor]


# Texels of an image converted at once (a band of whole rows), when loading it into the stacks, and what a
# band's conversion holds a texel (its YUV, weights, and a channel's float64 box sums).
BAND_TEXELS = 1 << 20
BAND_BYTES_PER_TEXEL = 64


def _band_rows(size: tuple[int, int], config: DynamicTextureConfig) -> int:
    """Rows of a conversion band: about :data:`BAND_TEXELS` texels, a multiple of every factor."""
    step = int(np.lcm.reduce(config.factor))
    return max(1, BAND_TEXELS // (size[1] * step)) * step


def fit_plan(count: int, size: tuple[int, int], config: DynamicTextureConfig, memory: float | None = None,
             masks: bool = True) -> FitPlan:
    """How a fit of ``count`` H×W images lays out its stacks within ``memory`` bytes (None: no bound, all
    channels loaded together): with a bound, one channel at a time, in memory when its stack fits, else in
    scratch files read in blocks of as many whole chunks as fit (at least one).

    The stacks take 4 bytes per image and texel of a channel (their bit-packed missing-entry masks one more
    bit, in memory either way); a block of b texels takes :data:`BLOCK_COPIES` · 4 · m · b bytes. A bounded fit
    loads each image three times, once a channel: the streamed views are read back from scratch files, far
    cheaper than holding every channel's stack (lego's 100 views at full-resolution chroma: 1.2 GiB, against
    0.4 GiB a channel)."""
    low = _low_sizes(size, config)
    by_channel = memory is not None
    held = [h * w for h, w in low]
    texels = max(held) if by_channel else sum(held)
    values = 4 * count * texels
    bits = (max if by_channel else sum)(count * -(-n // 8) for n in held) if masks else 0
    if memory is None or values + bits <= memory:
        return FitPlan(count, texels, values + bits, bits=bits, by_channel=by_channel)
    chunk = config.chunk_texels
    chunks = int(max(memory - bits, 0) // (BLOCK_COPIES * 4 * count * chunk))
    block = min(max(1, chunks) * chunk, -(-max(held) // chunk) * chunk)
    return FitPlan(count, texels, values + bits, block, -(-max(held) // block), bits, by_channel)


def fit_bytes(size: tuple[int, int], config: DynamicTextureConfig) -> int:
    """Bytes a fit holds besides its stacks: one image's load (:data:`IMAGE_BYTES_PER_TEXEL`) and the
    conversion of a band of it (:data:`BAND_BYTES_PER_TEXEL` a texel), each channel's sums,
    counts and mean (at most 20 bytes a texel) and its basis (4 bytes a texel an image)."""
    low = _low_sizes(size, config)
    band = min(_band_rows(size, config), size[0]) * size[1]
    return (IMAGE_BYTES_PER_TEXEL * size[0] * size[1] + BAND_BYTES_PER_TEXEL * band
            + sum((20 + 4 * k) * h * w for k, (h, w) in zip(config.basis, low, strict=True)))


def _load_checked(load: Callable[[int], np.ndarray], mask_of: Callable[[int], np.ndarray] | None, i: int,
                  size: tuple[int, int] | None) -> tuple[np.ndarray, np.ndarray | None]:
    img = np.asarray(load(i))
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"image {i}", "shape", f"expected H×W×3 linear RGB, got shape {img.shape}")
    if size is not None and img.shape[:2] != size:
        raise InputError(f"image {i}", "shape", f"size {img.shape[0]}×{img.shape[1]} differs from image 0's "
                         f"{size[0]}×{size[1]}")
    img = img.astype(np.float32, copy=False)
    mask = None
    if mask_of is not None:
        mask = np.asarray(mask_of(i))
        if mask.shape != img.shape[:2]:
            raise InputError(f"mask {i}", "shape", f"expected {img.shape[0]}×{img.shape[1]}, got {mask.shape}")
        mask = mask.astype(bool, copy=False)
    finite = np.isfinite(img).all(axis=2)
    bad = np.count_nonzero(~finite if mask is None else (~finite & mask))
    if bad:
        raise InputError(f"image {i}", "pixels", f"{bad} valid texel(s) are not finite (NaN or infinity)")
    if not finite.all():
        img = np.where(finite[..., None], img, 0.0).astype(np.float32)
    return img, mask


def fit_dynamic_texture(load: Callable[[int], np.ndarray], count: int,
                        config: DynamicTextureConfig | None = None,
                        masks: Callable[[int], np.ndarray] | Sequence[np.ndarray] | None = None,
                        texel_weights: np.ndarray | None = None, memory: float | None = None) -> DynamicTexture:
    """Fit a dynamic texture to ``count`` images, ``load(i)`` → H×W×3 float32 linear RGB in texture space.

    ``masks`` (a callable or sequence, H×W bool, True = valid) marks the texels each image observes; the
    others are missing and filled as ``config.missing`` says. ``texel_weights`` (H×W, ≥ 0) fits in camera
    space (see the module). ``memory`` bounds the stacks' bytes in memory (:func:`fit_plan`; None: no bound):
    with a bound the channels are fitted one after another and past it their stacks go to scratch files, with
    the same result. Each image is loaded once, or with a bound once a channel. Raises
    :class:`InputError` naming the image index and field for images of different sizes, masks of the wrong
    shape and non-finite valid texels.
    """
    config = config or DynamicTextureConfig()
    if count < 1:
        raise InputError("images", "count", f"need at least one image, got {count}")
    mask_of = None if masks is None else (masks if callable(masks) else masks.__getitem__)

    first, mask0 = _load_checked(load, mask_of, 0, None)
    size = first.shape[:2]
    channel_weights = [None] * 3
    if texel_weights is not None:
        tw = np.asarray(texel_weights, dtype=np.float64)
        if tw.shape != size or not (np.isfinite(tw) & (tw >= 0)).all():
            raise InputError("texel weights", "shape", f"expected finite weights ≥ 0 of shape {size}, got "
                             f"{tw.shape}" + ("" if tw.shape != size else " with negative or non-finite values"))
        # a low-resolution texel stands for its f×f block: the sum of their weights
        channel_weights = [downsample_box(tw, tw, f)[1].ravel() for f in config.factor]  # summed weights
    low = _low_sizes(size, config)
    plan = fit_plan(count, size, config, memory, mask_of is not None)
    channels = []
    for group in ((0,), (1,), (2,)) if plan.by_channel else ((0, 1, 2),):
        stacks: dict[int, Stack | None] = {c: np.empty((count, low[c][0] * low[c][1]), dtype=np.float32)
                                           if plan.in_memory else ScratchMatrix(count, low[c][0] * low[c][1],
                                                                                plan.block) for c in group}
        # bit-packed: a mask costs an eighth of a bool array, and the fit reads it a chunk at a time
        missing = {c: np.zeros((count, -(-low[c][0] * low[c][1] // 8)), dtype=np.uint8) for c in group} \
            if mask_of is not None else None
        sums = {c: np.zeros(low[c][0] * low[c][1], dtype=np.float64) for c in group}
        counts = {c: np.zeros(low[c][0] * low[c][1], dtype=np.int32) for c in group}
        try:
            for i in range(count):
                img, mask = (first, mask0) if i == 0 and first is not None else _load_checked(load, mask_of, i, size)
                first = mask0 = None
                for c, (values, valid) in _converted(img, mask, group, low, config).items():
                    stacks[c][i] = values
                    sums[c] += values
                    counts[c] += valid
                    if missing is not None:
                        missing[c][i] = np.packbits(~valid)
                del img, mask
            for c in group:  # in order: the chroma floor compares U and V with Y
                luma = None if not channels or not len(channels[0].eigenvalues) else \
                    _variation(channels[0].eigenvalues[0], channel_weights[0], low[0])
                channels.append(_fit_channel(stacks, c, missing, sums[c], counts[c], channel_weights[c], low[c],
                                             count, config, luma))
        finally:
            for s in stacks.values():
                if isinstance(s, ScratchMatrix):
                    s.close()
    return DynamicTexture(channels=tuple(channels), size=size)


def _converted(img: np.ndarray, mask: np.ndarray | None, group: Sequence[int], low: list[tuple[int, int]],
               config: DynamicTextureConfig) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Channels ``group`` of one image in YUV at their own resolutions: per channel the box-filtered values and
    where any texel of a box was valid (flat arrays)."""
    size = img.shape[:2]
    out = {c: (np.empty(low[c][0] * low[c][1], np.float32), np.empty(low[c][0] * low[c][1], bool)) for c in group}
    rows = _band_rows(size, config)
    # converted a band of rows at a time (the blocks of every factor lie inside one band), so a large texture's YUV
    # and box sums are never all in memory at once
    for r in range(0, size[0], rows):
        yuv = rgb_to_yuv(img[r:r + rows])
        weights = None if mask is None else mask[r:r + rows].astype(np.float32)
        for c in group:
            f = config.factor[c]
            # an unmasked image that its factor does not divide is averaged with unit weights as a whole: so is
            # each band of it (not by the faster mean that a band's whole blocks would allow)
            whole = weights is not None or (size[0] % f == 0 and size[1] % f == 0)
            values, n = downsample_box(yuv[..., c], weights if whole else np.ones(yuv.shape[:2], np.float32), f)
            at = r // f * low[c][1]
            out[c][0][at:at + values.size], out[c][1][at:at + values.size] = values.ravel(), n.ravel() > 0
    return out


def _variation(first: float, weights: np.ndarray | None, shape: tuple[int, int]) -> float:
    """A channel's first eigenvalue (its largest variation across the images) per unit of texel weight: an
    eigenvalue sums over the texels, and a chroma channel at half resolution has a quarter of them (weighted,
    each carries its block's summed weight)."""
    return first / (float(weights.sum()) if weights is not None else shape[0] * shape[1])


def _fit_channel(stacks: dict[int, Stack | None], c: int, missing: dict[int, np.ndarray] | None, sums: np.ndarray,
                 counts: np.ndarray, weights: np.ndarray | None, shape: tuple[int, int], count: int,
                 config: DynamicTextureConfig, luma: float | None = None) -> ChannelBasis:
    """Channel c's mean, basis and coefficients from its stack, which is centred in place and then let go. A
    chroma channel whose variation is below ``config.chroma_floor`` × ``luma`` (the fitted Y's) keeps its mean
    alone: on a grey object its basis images fit noise (the Middlebury dinos' chroma varies 1–2 % as much as
    their luma, lego's and the demo turntable's 4–12 %; docs/architecture.md, issue 12)."""
    stack, chunk = stacks[c], config.chunk_texels
    mean = np.divide(sums, counts, out=np.zeros_like(sums), where=counts > 0).astype(np.float32)
    miss = None if missing is None else missing[c]
    _centre(stack, mean, miss, chunk)
    k = min(config.basis[c], count)
    rounds, change = 0, 0.0
    if config.missing == "em" and miss is not None:
        rounds, change = _em_fill(stack, miss, mean, k, config)
    lam, vec = top_eigenpairs(gram_matrix(stack, chunk, weights), k) if k else (np.zeros(0), np.zeros((count, 0)))
    if c > 0 and len(lam) and luma is not None and _variation(lam[0], weights, shape) < config.chroma_floor * luma:
        lam, vec = lam[:0], vec[:, :0]
    basis = _basis_from(stack, lam, vec) if len(lam) else np.zeros((0, shape[0] * shape[1]), dtype=np.float32)
    if isinstance(stack, ScratchMatrix):
        stack.close()
    stacks[c] = None  # free the stack before the next channel's work
    coeffs = (vec * np.sqrt(lam)).astype(np.float32)
    return ChannelBasis(mean=mean.reshape(shape), basis=basis.reshape(-1, *shape), coefficients=coeffs,
                        eigenvalues=lam, factor=config.factor[c], em_rounds=rounds, em_change=change)


# ---------------------------------------------------------------------------------------------------------
# Quantization (§4.5.2).


@dataclass(frozen=True)
class QuantizedBasis:
    """Signed 8-bit basis images (k×h×w int8) with a float32 scale and bias per image: b ≈ scale·q + bias."""

    data: np.ndarray
    scale: np.ndarray
    bias: np.ndarray

    def unpack(self) -> np.ndarray:
        return (self.data.astype(np.float32) * self.scale[:, None, None] + self.bias[:, None, None]).astype(
            np.float32)


def quantize_basis(basis: np.ndarray) -> QuantizedBasis:
    """Pack k×h×w basis images into signed 8 bits, each with its own scale and bias (error ≤ scale/2)."""
    b = np.asarray(basis, dtype=np.float32)
    flat = b.reshape(len(b), -1)
    hi = flat.max(axis=1) if flat.size else np.zeros(len(b), np.float32)
    lo = flat.min(axis=1) if flat.size else np.zeros(len(b), np.float32)
    bias = ((hi + lo) / 2).astype(np.float32)
    scale = ((hi - lo) / 254).astype(np.float32)
    safe = np.where(scale > 0, scale, 1).astype(np.float32)
    q = np.clip(np.rint((b - bias[:, None, None]) / safe[:, None, None]), -127, 127).astype(np.int8)
    return QuantizedBasis(data=q, scale=scale, bias=bias)


def quantized(texture: DynamicTexture, quantization: Quantization) -> DynamicTexture:
    """The texture with every basis replaced by what its storage at ``quantization`` gives back."""
    if quantization == "float32":
        return texture

    def store(b: np.ndarray) -> np.ndarray:
        return quantize_basis(b).unpack() if quantization == "int8" else b.astype(np.float16).astype(np.float32)

    return replace(texture, channels=tuple(replace(ch, basis=store(ch.basis)) for ch in texture.channels))


def quantization_error(texture: DynamicTexture) -> dict[str, float]:
    """RMS (linear RGB, over all texels of all training images) that int8 and float16 basis storage add to the
    training images' reconstruction."""
    out = {}
    for q in ("int8", "float16"):
        lossy = quantized(texture, q)
        sq = 0.0
        for j in range(texture.count):
            d = [b.texture(y) - a.texture(y) for a, b, y in
                 zip(texture.channels, lossy.channels, (ch.coefficients[j] for ch in texture.channels), strict=True)]
            diff = np.stack([upsample_bilinear(dc, ch.factor, texture.size) for dc, ch in
                             zip(d, texture.channels, strict=True)], axis=-1)
            sq += float(np.sum(yuv_to_rgb(diff) ** 2, dtype=np.float64))
        out[q] = float(np.sqrt(sq / (texture.count * texture.size[0] * texture.size[1] * 3)))
    return out
