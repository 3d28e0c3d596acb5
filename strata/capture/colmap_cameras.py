"""Perspective cameras from plain photos through pycolmap, and undistortion of COLMAP cameras to pinholes.

**Method** (`strata cameras`, issue 17). Structure from motion with COLMAP's CPU pipeline (pycolmap):

1. *Features*: SIFT on each photo (DoG peak threshold :attr:`CamerasConfig.peak_threshold`, lower than
   COLMAP's 0.0067 so that weakly textured objects give enough keypoints), optionally only inside a mask
   (grey > ``--threshold`` dilated, :func:`strata.capture.segment.threshold_recipe`),
   so that a dark background's noise does not compete for matches.
2. *Matching*: descriptors matched by nearest neighbour with the ratio test and cross check, then verified
   two-view geometry (E / F / H by RANSAC) and *guided* matching: the verified epipolar geometry is used to
   look for further matches near each epipolar line. Pairs: every pair (exhaustive, the default up to
   :data:`EXHAUSTIVE_MAX` photos), each photo with its next ``overlap`` photos (sequential), or, with the
   turntable prior, each photo with its ``neighbours`` nearest in the closed ring (i, i ± 1, …, i ± k mod n).
   The ring also keeps apart photos of a near-symmetric object from opposite sides, which look alike.
3. *Incremental mapping*: an initial pair (triangulation angle ≥ ``init_min_tri_angle``), then images
   registered one by one by absolute pose (P3P RANSAC on 2D–3D matches, ≥ ``abs_pose_min_inliers``),
   triangulation, local and global bundle adjustment minimising Σ ‖π(K, R X + t) − u‖² (robust loss).
   Intrinsics: one camera for all photos (``shared_intrinsics``) or one per photo; the principal point is
   held at the image centre (COLMAP's default: it is poorly constrained by a narrow field of view).
4. *Merging*: the mapper may leave several partial models that share views. Two models sharing ≥ 2 views
   are related by the similarity X_a = s Q X_b + T read off those views: each shared view i has R_a,i Q =
   R_b,i (Q is their chordal mean, projected onto SO(3)), s is the median ratio of the distances between
   the shared centres, T = mean(C_a − s Q C_b). The smaller model's other views are added to the larger one
   with their poses carried over, every point is re-triangulated from the database's matches and the whole
   is bundle adjusted (Cauchy loss). Repeated until no model can be merged; the largest model is kept.
5. *Undistortion* to PINHOLE: COLMAP's undistorted pinhole (same focal, the largest image without blank
   pixels); each output pixel p is mapped to the distorted photo by u = π_d(π_p⁻¹(p)) and sampled (bilinear
   for colour, nearest for masks). Cameras without distortion parameters are copied as they are.

**Conventions.** COLMAP's cam_from_world (R, t) is OpenCV's world → camera transform, x right, y down, z
forward, which is Strata's x_c = R X + t directly. COLMAP puts the centre of the top-left pixel at (0.5,
0.5) and Strata at (0, 0), so Strata's principal point is (c_x − 0.5, c_y − 0.5).
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import cv2
import numpy as np

from strata.capture.capture import Capture
from strata.capture.factorization import align_similarity
from strata.capture.segment import threshold_recipe
from strata.core.camera import Camera
from strata.core.errors import InputError
from strata.core.images import list_images, read_image, read_mask, write_png

if TYPE_CHECKING:
    import pycolmap

EXHAUSTIVE_MAX = 50  # up to this many photos every pair is matched (n(n-1)/2 pairs); beyond, sequential
MATCHINGS = ("auto", "exhaustive", "sequential")
CAMERA_MODELS = ("SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL", "OPENCV")
DISTORTION_FREE = ("SIMPLE_PINHOLE", "PINHOLE")
MIN_PHOTOS = 3
BA_ITERATIONS = 500  # the merged model's adjustment: COLMAP's 100 stop short of convergence on the dino
MERGE_MAX_ERROR = 2.0  # px: a merged model whose mean reprojection error exceeds this is refused


@dataclass(frozen=True)
class CamerasConfig:
    """Settings of :func:`estimate_cameras`; defaults chosen on Middlebury's dino ring (docs/architecture.md)."""

    matching: str = "auto"  # "exhaustive", "sequential" or "auto" (exhaustive up to EXHAUSTIVE_MAX photos)
    overlap: int = 10  # sequential matching: each photo with its next `overlap`
    turntable: bool = False  # photos in ring order: match each to its `neighbours` nearest, around the loop
    neighbours: int = 3
    shared_intrinsics: bool = False  # one camera (K, distortion) for every photo
    camera_model: str = "SIMPLE_RADIAL"  # COLMAP's model while estimating; the output is always PINHOLE
    threshold: float | None = None  # features only where grey > threshold (dilated), e.g. a black background
    peak_threshold: float = 0.002
    max_features: int = 16384
    guided_matching: bool = True
    min_inliers: int = 15  # verified matches a pair needs to count
    init_min_tri_angle: float = 4.0  # degrees; COLMAP's 16 rejects every pair of a 23° ring of a small object
    init_min_inliers: int = 50  # verified matches of the initial pair (COLMAP: 100)
    abs_pose_min_inliers: int = 12
    merge: bool = True
    threads: int = 2
    seed: int = 1

    def validated(self) -> CamerasConfig:
        if self.matching not in MATCHINGS:
            raise InputError("--matching", "matching", f"expected one of {', '.join(MATCHINGS)}, got {self.matching}")
        if self.camera_model not in CAMERA_MODELS:
            raise InputError("--camera-model", "camera_model",
                             f"expected one of {', '.join(CAMERA_MODELS)}, got {self.camera_model}")
        if self.threshold is not None and not 0 < self.threshold < 1:
            raise InputError("--threshold", "threshold", f"expected a grey level in (0, 1), got {self.threshold}")
        for name in ("overlap", "neighbours", "max_features", "min_inliers", "init_min_inliers", "abs_pose_min_inliers",
                     "threads"):
            if getattr(self, name) < 1:
                raise InputError(f"--{name.replace('_', '-')}", name, f"expected ≥ 1, got {getattr(self, name)}")
        return self


@dataclass(frozen=True)
class CamerasResult:
    """The registered views (a capture of undistorted photos, in the input's order) and the summary."""

    capture: Capture
    total: int
    unregistered: list[str]
    reprojection_error: float  # px, mean over the kept model's observations
    focal: float  # px, median f_x of the output cameras
    models: list[int]  # views in each model the mapper made (before merging), largest first
    pairs: int  # verified image pairs


@dataclass(frozen=True)
class CameraComparison:
    """Estimated cameras against known ones (the same views): focal error and centre errors after alignment."""

    focal_error: float  # relative: median estimated f_x over the reference's median f_x, minus 1
    centre_errors: np.ndarray  # per view, after the best similarity of the centres, over the reference's radius
    radius: float  # RMS distance of the reference centres from their mean


def compare_cameras(estimated: Sequence[Camera], reference: Sequence[Camera]) -> CameraComparison:
    """How far ``estimated`` is from ``reference``, view by view, up to the similarity SfM cannot fix."""
    ours = np.array([c.centre for c in estimated])
    truth = np.array([c.centre for c in reference])
    s, rot, t = align_similarity(ours, truth)
    radius = float(np.sqrt(((truth - truth.mean(axis=0)) ** 2).sum(axis=1).mean()))
    errors = np.linalg.norm(s * ours @ rot.T + t - truth, axis=1) / radius
    focal = np.median([c.K[0, 0] for c in estimated]) / np.median([c.K[0, 0] for c in reference]) - 1.0
    return CameraComparison(float(focal), errors, radius)


def import_pycolmap() -> ModuleType:
    """pycolmap, or an InputError saying how to install it (public: the COLMAP reader undistorts through it)."""
    # Imported where used: pycolmap is a large wheel, and the rest of strata works without it.
    try:
        import pycolmap
    except ImportError:
        raise InputError("pycolmap", "import", "pycolmap is not installed (pip install pycolmap==4.2.1)") from None
    pycolmap.logging.minloglevel = 2  # COLMAP logs every step through glog; the CLI shows stages instead
    return pycolmap


def pinhole_camera(R: np.ndarray, t: np.ndarray, pinhole: pycolmap.Camera, name: str) -> Camera:
    """A Strata camera from a COLMAP PINHOLE camera (pixel centres shifted by half a pixel)."""
    fx, fy, cx, cy = (float(v) for v in pinhole.params)
    K = np.array([[fx, 0.0, cx - 0.5], [0.0, fy, cy - 0.5], [0.0, 0.0, 1.0]])
    return Camera(K, R, t, int(pinhole.width), int(pinhole.height), name)


def undistorted(camera: pycolmap.Camera, pixels: np.ndarray, mask: np.ndarray | None = None
                ) -> tuple[pycolmap.Camera, np.ndarray, np.ndarray | None]:
    """(PINHOLE camera, undistorted pixels, undistorted mask or None) of a pycolmap camera and its photo."""
    pycolmap = import_pycolmap()
    if camera.model.name in DISTORTION_FREE:
        fx, fy, cx, cy = (camera.params[0], camera.params[0], *camera.params[1:3]) if len(camera.params) == 3 \
            else camera.params
        pinhole = pycolmap.Camera(model="PINHOLE", width=camera.width, height=camera.height, params=[fx, fy, cx, cy])
        return pinhole, pixels, mask
    pinhole = pycolmap.undistort_camera(pycolmap.UndistortCameraOptions(), camera)
    u, v = np.meshgrid(np.arange(pinhole.width, dtype=np.float64) + 0.5,
                       np.arange(pinhole.height, dtype=np.float64) + 0.5)
    rays = pinhole.cam_from_img(np.column_stack([u.ravel(), v.ravel()]))
    src = camera.img_from_cam(np.column_stack([rays, np.ones(len(rays))]), check_cheirality=False) - 0.5
    map_x = src[:, 0].reshape(u.shape).astype(np.float32)
    map_y = src[:, 1].reshape(u.shape).astype(np.float32)
    out = cv2.remap(pixels, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    out_mask = None if mask is None else cv2.remap(mask.astype(np.uint8) * 255, map_x, map_y, cv2.INTER_NEAREST,
                                                    borderMode=cv2.BORDER_CONSTANT) >= 128
    return pinhole, out, out_mask


def write_undistorted(reconstruction: pycolmap.Reconstruction, image_dir: Path, names: Sequence[str], dest: Path,
                      masks: dict[str, Path] | None = None, source: str = "") -> Capture:
    """Undistort the registered views ``names`` of a pycolmap reconstruction into ``dest`` (images/, masks/).

    Photos whose camera has no distortion are copied byte for byte; the others are written as PNG.
    """
    by_name = {image.name: image for image in reconstruction.images.values() if image.has_pose}
    (dest / "images").mkdir(parents=True)
    if masks is not None:
        (dest / "masks").mkdir()
    images, cameras, mask_paths = [], [], []
    for name in names:
        image = by_name[name]
        camera = reconstruction.cameras[image.camera_id]
        pose = image.cam_from_world()
        src = image_dir / name
        mask = None if masks is None else read_mask(masks[name])
        copy = camera.model.name in DISTORTION_FREE and src.suffix.lower() in (".png", ".jpg", ".jpeg")
        pixels = np.zeros((camera.height, camera.width, 1), np.uint8) if copy else read_image(src)
        pinhole, pixels, mask = undistorted(camera, pixels, mask)
        out = dest / "images" / (Path(name).name if copy else Path(name).stem + ".png")
        if copy:
            shutil.copyfile(src, out)
        else:
            write_png(out, pixels)
        if mask is not None:
            mask_paths.append(dest / "masks" / (out.stem + ".png"))
            write_png(mask_paths[-1], mask)
        images.append(out)
        cameras.append(pinhole_camera(pose.rotation.matrix(), pose.translation, pinhole, out.name).validated(
            source))
    return Capture(images, cameras, mask_paths if masks is not None else None, None, source)


def photos_in(folder: Path) -> tuple[list[Path], dict[str, Path] | None]:
    """The photos of a folder (or of its ``images/``), sorted by name, and their masks from ``masks/`` if any.

    Every photo is decoded here, so an unreadable one is named before any work starts.
    """
    if not folder.is_dir():
        raise InputError(folder, "PHOTOS", "no such folder")
    image_dir = folder / "images" if (folder / "images").is_dir() else folder
    photos = list_images(image_dir)
    if not photos:
        raise InputError(image_dir, "photos", "no photos (PNG/JPEG/…) in this folder")
    if len(photos) < MIN_PHOTOS:
        raise InputError(image_dir, "photos", f"{len(photos)} photo{'s' if len(photos) > 1 else ''}: structure "
                         f"from motion needs at least {MIN_PHOTOS}")
    stems = [p.stem for p in photos]
    if len(set(stems)) != len(stems):
        twice = next(s for s in stems if stems.count(s) > 1)
        raise InputError(image_dir, twice, "two photos share this name; the capture needs one photo per name")
    sizes = {}
    for p in photos:
        pixels = read_image(p)
        sizes[p.name] = pixels.shape[:2]
    mask_dir = folder / "masks"
    if not mask_dir.is_dir():
        return photos, None
    masks = {}
    for p in photos:
        found = [m for m in list_images(mask_dir) if m.stem == p.stem]
        if not found:
            raise InputError(mask_dir, p.stem, "no mask for this photo (masks/ must hold one per photo)")
        if read_mask(found[0]).shape != sizes[p.name]:
            raise InputError(found[0], "size", f"differs from its photo {p.name}")
        masks[p.name] = found[0]
    return photos, masks


def ring_pairs(names: Sequence[str], neighbours: int) -> list[tuple[str, str]]:
    """Each photo with its ``neighbours`` nearest on either side of the closed ring, each pair once."""
    n = len(names)
    pairs = {tuple(sorted((names[i], names[(i + d) % n]))) for i in range(n) for d in range(1, neighbours + 1)}
    return sorted(p for p in pairs if p[0] != p[1])


def _feature_masks(photos: Sequence[Path], threshold: float | None, folder: Path) -> Path | None:
    """COLMAP's feature masks (``<photo name>.png``, 0 = no features) in ``folder``; None when not masked.

    Only ``--threshold`` masks features. The photos' own masks are carried to the output but not used here:
    measured on the synthetic box (tests), features inside the exact silhouettes gave a folded model (centres
    124 % of the radius off) with one of two seeds, and all features gave < 1 % with both.
    """
    if threshold is None:
        return None
    folder.mkdir()
    for p in photos:
        m = threshold_recipe(read_image(p), threshold)
        write_png(folder / (p.name + ".png"), m)
    return folder


def _similarity(a: pycolmap.Reconstruction, b: pycolmap.Reconstruction, common: Sequence[tuple[int, int]]
                ) -> tuple[float, np.ndarray, np.ndarray] | None:
    """(s, Q, T) with X_a = s Q X_b + T from the views both models hold (module docstring, step 4)."""
    if len(common) < 2:
        return None
    Ra = [a.image(i).cam_from_world().rotation.matrix() for i, _ in common]
    Rb = [b.image(j).cam_from_world().rotation.matrix() for _, j in common]
    U, _, Vt = np.linalg.svd(sum(ra.T @ rb for ra, rb in zip(Ra, Rb, strict=True)))
    Q = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    Ca = np.array([a.image(i).projection_center() for i, _ in common])
    Cb = np.array([b.image(j).projection_center() for _, j in common])
    i, j = np.triu_indices(len(common), 1)
    db = np.linalg.norm(Cb[i] - Cb[j], axis=1)
    if not np.all(db > 0):
        return None
    s = float(np.median(np.linalg.norm(Ca[i] - Ca[j], axis=1) / db))
    return s, Q, (Ca - s * (Q @ Cb.T).T).mean(axis=0)


def _merge(models: list[pycolmap.Reconstruction], database: Path, image_dir: Path, work: Path,
           options: pycolmap.IncrementalPipelineOptions) -> pycolmap.Reconstruction:
    """The largest model with every other model that shares ≥ 2 views with it merged in (docstring, step 4)."""
    pycolmap = import_pycolmap()
    base, rest = models[0], list(models[1:])
    db = pycolmap.Database.open(database)
    merged_any = True
    while merged_any and rest:
        merged_any = False
        for other in list(rest):
            common = base.find_common_reg_image_ids(other)
            new = [i for i in other.reg_image_ids() if not base.exists_image(i)]
            sim = _similarity(base, other, common) if new else None
            if sim is None:
                continue
            s, Q, T = sim
            kept = pycolmap.Reconstruction(base)
            moved = pycolmap.Reconstruction(other)
            moved.transform(pycolmap.Sim3d(s, pycolmap.Rotation3d(Q), T))
            for i in new:
                image = moved.image(i)
                if not base.exists_camera(image.camera_id):  # per-photo intrinsics: bring its camera along
                    base.add_camera_with_trivial_rig(moved.cameras[image.camera_id])
                added = pycolmap.Image(name=image.name, keypoints=db.read_keypoints(i)[:, :2],
                                       camera_id=image.camera_id, image_id=i)
                base.add_image_with_trivial_frame(added, image.cam_from_world())
            rest.remove(other)
            merged_any = True
            out = work / f"merged{len(rest)}"
            out.mkdir()
            # Intrinsics and poses are refined by the bundle adjustment below, with a robust loss.
            candidate = pycolmap.triangulate_points(base, database, image_dir, out, clear_points=True,
                                                    options=options, refine_intrinsics=False)
            ba = pycolmap.BundleAdjustmentOptions()
            ba.print_summary = False
            ba.ceres.loss_function_type = pycolmap.LossFunctionType.CAUCHY
            ba.ceres.solver_options.max_num_iterations = BA_ITERATIONS
            pycolmap.bundle_adjustment(candidate, ba)
            # A merge is kept only if the joined model still explains its points (a wrong similarity leaves
            # none, or errors far above the mapper's); otherwise the base model stays as it was.
            if candidate.num_points3D() and candidate.compute_mean_reprojection_error() <= MERGE_MAX_ERROR:
                base = candidate
            else:
                base = kept
    db.close()
    return base


STAGES = ("features", "matching", "mapping", "merging", "undistorting")


def estimate_cameras(folder: str | Path, work: Path, config: CamerasConfig | None = None,
                     stage: Callable[[str], None] = lambda _: None) -> CamerasResult:
    """Cameras for the photos in ``folder`` (or its ``images/``, with ``masks/`` carried over).

    ``work`` is an empty scratch folder the caller owns (a temporary one; never beside the photos): COLMAP's
    database and sparse models go to ``work/colmap``, and the undistorted registered views, which the returned
    capture points at, to ``work/views``. ``stage(name)`` is called as each of :data:`STAGES` begins.
    InputError when no model registers.
    """
    config = (config or CamerasConfig()).validated()
    pycolmap = import_pycolmap()
    folder = Path(folder)
    photos, masks = photos_in(folder)
    image_dir = photos[0].parent
    names = [p.name for p in photos]
    dest = work / "views"
    work = work / "colmap"
    work.mkdir()
    database = work / "database.db"
    stage("features")
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = config.camera_model
    feature_masks = _feature_masks(photos, config.threshold, work / "feature_masks")
    if feature_masks is not None:
        reader.mask_path = str(feature_masks)
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.num_threads = config.threads
    extraction.sift.peak_threshold = config.peak_threshold
    extraction.sift.max_num_features = config.max_features
    mode = pycolmap.CameraMode.SINGLE if config.shared_intrinsics else pycolmap.CameraMode.PER_IMAGE
    pycolmap.set_random_seed(config.seed)
    pycolmap.extract_features(database, image_dir, image_names=names, camera_mode=mode, reader_options=reader,
                              extraction_options=extraction, device=pycolmap.Device.cpu)
    stage("matching")
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = config.threads
    matching.guided_matching = config.guided_matching
    verification = pycolmap.TwoViewGeometryOptions()
    verification.min_num_inliers = config.min_inliers
    verification.ransac.random_seed = config.seed
    kind = config.matching if config.matching != "auto" else \
        "exhaustive" if len(photos) <= EXHAUSTIVE_MAX else "sequential"
    common = {"matching_options": matching, "verification_options": verification, "device": pycolmap.Device.cpu}
    if config.turntable:
        pairs = work / "pairs.txt"
        pairs.write_text("".join(f"{a} {b}\n" for a, b in ring_pairs(names, config.neighbours)))
        pycolmap.match_image_pairs(database, pairing_options=pycolmap.ImportedPairingOptions(
            match_list_path=str(pairs)), **common)
    elif kind == "exhaustive":
        pycolmap.match_exhaustive(database, **common)
    else:
        pycolmap.match_sequential(database, pairing_options=pycolmap.SequentialPairingOptions(
            overlap=config.overlap, quadratic_overlap=False), **common)
    db = pycolmap.Database.open(database)
    n_pairs = sum(len(tvg.inlier_matches) >= config.min_inliers for tvg in db.read_two_view_geometries()[1])
    db.close()
    stage("mapping")
    options = pycolmap.IncrementalPipelineOptions()
    options.num_threads = config.threads
    options.random_seed = config.seed
    options.min_num_matches = config.min_inliers
    options.min_model_size = MIN_PHOTOS
    options.mapper.init_min_tri_angle = config.init_min_tri_angle
    options.mapper.abs_pose_min_num_inliers = config.abs_pose_min_inliers
    options.mapper.abs_pose_min_inlier_ratio = 0.1
    # Two-view tracks carry the only links across the ring's steepest steps (side views of the dino).
    options.triangulation.ignore_two_view_tracks = False
    (work / "sparse").mkdir()
    models = sorted(pycolmap.incremental_mapping(database, image_dir, work / "sparse", options).values(),
                    key=lambda r: -r.num_reg_images())
    if not models:
        raise InputError(folder, "photos", f"no model: none of the {len(photos)} photos could be registered "
                         f"({n_pairs} matched pairs); try --turntable, --threshold or more overlap")
    stage("merging")
    sizes = [r.num_reg_images() for r in models]
    model = _merge(models, database, image_dir, work, options) if config.merge else models[0]
    registered = {model.image(i).name for i in model.reg_image_ids()}
    kept = [n for n in names if n in registered]
    stage("undistorting")
    capture = write_undistorted(model, image_dir, kept, dest, masks, str(folder))
    error = float(model.compute_mean_reprojection_error())
    return CamerasResult(capture, len(photos), [n for n in names if n not in registered], error,
                         float(np.median([c.K[0, 0] for c in capture.cameras])), sizes, n_pairs)
