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
5. *Turntable* (with the turntable prior): the cameras are adjusted as one camera before an object turned
   about one axis, R_i = Rot(b, θ_i), t_i = q (:mod:`strata.capture.turntable`), every point re-triangulated
   from the database through the adjusted cameras and adjusted again, until no view turns by more than
   :data:`TURNTABLE_STILL`. A partial model the merge left out (sharing fewer than two views) is adjusted as
   a turntable of its own and joined through one shared view, the scale given by the camera's distance from
   the axis (:func:`_join_on_axis`). On a narrow field of view the free adjustment of a merged ring does not converge
   and leaves the views' silhouettes disagreeing (the dino: hull reprojection IoU 0.71) while its features
   reproject to 0.66 px; the axis takes that freedom away. The result is kept only where it explains the
   features nearly as well as the free cameras (mean error ≤ :data:`TURNTABLE_MAX_RATIO` times theirs, keeping
   ≥ :data:`TURNTABLE_MIN_KEPT` of their observations): a ring that is no turntable keeps its free cameras.
6. *Undistortion* to PINHOLE: COLMAP's undistorted pinhole (same focal, the largest image without blank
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
from strata.capture.turntable import PRINCIPAL_POINT, Turntable, adjust_turntable, fit_turntable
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
# The turntable adjustment is kept when its mean reprojection error is at most this many times the free
# model's: 0.87–0.89 on the dino ring and 0.40–0.72 on the synthetic box's ring (turntables), against 2.0 (and
# 59 % of the observations kept) and 1.4 (85 % kept) on a synthetic ring alternating between two elevations.
TURNTABLE_MAX_RATIO = 1.5
TURNTABLE_MIN_KEPT = 0.9  # ... and it keeps at least this fraction of the free model's observations
TURNTABLE_ROUNDS = 3  # re-triangulations: the dino's worst seed settled after two (centres 5.7 → 0.4 → 0.3 %)
AXIS_AGREEMENT = 2.0  # degrees: partial turntables are joined only if their axes agree so well (dino: 0.09°)
TURNTABLE_STILL = 0.01  # degrees: a round that turns no view by more than this ends them
FILTER_MAX_ERROR = 4.0  # px: COLMAP's mapper drops observations farther than this from their projection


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
    turntable_adjust: bool = True  # with `turntable`: adjust as one camera turning about one axis, if that fits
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
    free_error: float | None = None  # px, before the turntable adjustment, where it was tried
    turntable: bool = False  # whether the turntable adjustment was kept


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


def _add_views(base: pycolmap.Reconstruction, moved: pycolmap.Reconstruction, new: Sequence[int],
               db: pycolmap.Database) -> None:
    """Add the views ``new`` of ``moved`` (already in ``base``'s frame) to ``base`` with their poses, no points."""
    pycolmap = import_pycolmap()
    for i in new:
        image = moved.image(i)
        if not base.exists_camera(image.camera_id):  # per-photo intrinsics: bring its camera along
            base.add_camera_with_trivial_rig(moved.cameras[image.camera_id])
        added = pycolmap.Image(name=image.name, keypoints=db.read_keypoints(i)[:, :2], camera_id=image.camera_id,
                               image_id=i)
        base.add_image_with_trivial_frame(added, image.cam_from_world())


def _merge(models: list[pycolmap.Reconstruction], database: Path, image_dir: Path, work: Path,
           options: pycolmap.IncrementalPipelineOptions
           ) -> tuple[pycolmap.Reconstruction, list[pycolmap.Reconstruction]]:
    """The largest model with every other model that shares ≥ 2 views with it merged in (docstring, step 4),
    and the models left out."""
    pycolmap = import_pycolmap()
    base, rest, refused = models[0], list(models[1:]), []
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
            _add_views(base, moved, new, db)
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
                refused.append(other)
    db.close()
    return base, rest + refused


def turntable_adjusted(model: pycolmap.Reconstruction, order: Sequence[str]
                       ) -> tuple[pycolmap.Reconstruction, Turntable] | None:
    """A copy of ``model`` adjusted as a turntable (:mod:`strata.capture.turntable`) and the turntable (in the
    copy's frame, view i at R = Rot(b, θ_i), t = q), or None where its camera model has no turntable
    projection, the views do not turn far enough to find an axis, or it has no points.

    ``order`` names the photos in ring order; the first registered one is the reference view.
    """
    pycolmap = import_pycolmap()
    ids = sorted(model.reg_image_ids(), key=lambda i: order.index(model.image(i).name))
    cam_ids = sorted({model.image(i).camera_id for i in ids})
    models = {model.cameras[c].model.name for c in cam_ids}
    if len(models) != 1 or next(iter(models)) not in PRINCIPAL_POINT or not model.num_points3D():
        return None
    poses = [model.image(i).cam_from_world() for i in ids]
    R = [p.rotation.matrix() for p in poses]
    t = [np.asarray(p.translation) for p in poses]
    start = fit_turntable(R, t)
    if start is None:
        return None
    view_of = {image_id: v for v, image_id in enumerate(ids)}
    point_ids = list(model.point3D_ids())
    views, point_index, uv, elements = [], [], [], []
    for j, pid in enumerate(point_ids):
        for el in model.point3D(pid).track.elements:
            views.append(view_of[el.image_id])
            point_index.append(j)
            uv.append(model.image(el.image_id).point2D(el.point2D_idx).xy)
            elements.append((pid, el.image_id, el.point2D_idx))
    X = np.array([model.point3D(pid).xyz for pid in point_ids])
    Y = X @ R[0].T + t[0]  # into the reference view's camera frame
    result = adjust_turntable(next(iter(models)), [np.asarray(model.cameras[c].params) for c in cam_ids],
                              np.array([cam_ids.index(model.image(i).camera_id) for i in ids]), np.array(views),
                              np.array(point_index), np.array(uv), Y, start)
    out = pycolmap.Reconstruction(model)
    for c, params in zip(cam_ids, result.params, strict=True):
        out.cameras[c].params = params
    for image_id, (rot, trans) in zip(ids, result.poses(), strict=True):
        image = out.image(image_id)
        out.frame(image.frame_id).set_cam_from_world(image.camera_id,
                                                     pycolmap.Rigid3d(pycolmap.Rotation3d(rot), trans))
    for pid, x in zip(point_ids, result.points, strict=True):
        out.point3D(pid).xyz = x
    # As COLMAP's mapper does after each adjustment, observations the cameras no longer explain are dropped
    # (a point left with fewer than two goes with them).
    for (pid, image_id, idx), error in zip(elements, result.errors, strict=True):
        if error > FILTER_MAX_ERROR and out.exists_point3D(pid):
            if out.point3D(pid).track.length() <= 2:
                out.delete_point3D(pid)
            else:
                out.delete_observation(image_id, idx)
    out.update_point_3d_errors()
    return out, result.turntable


def _join_on_axis(model: pycolmap.Reconstruction, table: Turntable, other: pycolmap.Reconstruction,
                  other_table: Turntable, database: Path) -> list[int]:
    """Add to ``model`` the views of ``other`` (a partial model, adjusted as a turntable too) it lacks, when the
    two share at least one view, and return their ids.

    Both are turntables seen by one camera, so one shared view i relates them: X_a = s Q X_b + T with
    Q = R_a,iᵀ R_b,i, s = |q_a| / |q_b| (q ⟂ b: the camera's distance from the axis, the same in both) and
    T = R_a,iᵀ (s q_b − q_a); with several shared views Q is their chordal mean and T their mean. Refused
    when Q does not carry one axis onto the other within :data:`AXIS_AGREEMENT`.
    """
    pycolmap = import_pycolmap()
    common = model.find_common_reg_image_ids(other)
    new = [i for i in other.reg_image_ids() if not model.exists_image(i)]
    if not common or not new:
        return []
    Ra = [model.image(i).cam_from_world().rotation.matrix() for i, _ in common]
    Rb = [other.image(j).cam_from_world().rotation.matrix() for _, j in common]
    U, _, Vt = np.linalg.svd(sum(ra.T @ rb for ra, rb in zip(Ra, Rb, strict=True)))
    Q = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    if np.degrees(np.arccos(min(1.0, abs(float((Q @ other_table.axis) @ table.axis))))) > AXIS_AGREEMENT:
        return []
    s = float(np.linalg.norm(table.centre) / np.linalg.norm(other_table.centre))
    T = np.mean([ra.T @ (s * other_table.centre - table.centre) for ra in Ra], axis=0)
    moved = pycolmap.Reconstruction(other)
    moved.transform(pycolmap.Sim3d(s, pycolmap.Rotation3d(Q), T))
    db = pycolmap.Database.open(database)
    try:
        _add_views(model, moved, new, db)
    finally:
        db.close()
    return new


def _turntable(model: pycolmap.Reconstruction, left: Sequence[pycolmap.Reconstruction], order: Sequence[str],
               database: Path, image_dir: Path, work: Path, options: pycolmap.IncrementalPipelineOptions,
               ) -> pycolmap.Reconstruction | None:
    """The turntable adjustment, then rounds of: the partial models ``left`` out of the merge joined on the
    axis, every point re-triangulated from the database's matches through the adjusted cameras, and adjusted
    again (module docstring, step 5)."""
    pycolmap = import_pycolmap()
    adjusted = turntable_adjusted(model, order)
    others = [a for a in (turntable_adjusted(m, order) for m in left) if a is not None]
    for k in range(TURNTABLE_ROUNDS):
        if adjusted is None:
            return None
        adjusted, table = adjusted
        before = {i: adjusted.image(i).cam_from_world().rotation.matrix() for i in adjusted.reg_image_ids()}
        joined = [i for other, other_table in others for i in _join_on_axis(adjusted, table, other, other_table,
                                                                             database)]
        out = work / f"turntable{k}"
        out.mkdir()
        points = pycolmap.triangulate_points(adjusted, database, image_dir, out, clear_points=True,
                                             options=options, refine_intrinsics=False)
        adjusted = turntable_adjusted(points, order)
        if adjusted is not None and not joined and max(
                np.degrees(np.arccos(np.clip((np.trace(adjusted[0].image(i).cam_from_world().rotation.matrix().T @ r)
                                              - 1) / 2, -1, 1))) for i, r in before.items()) < TURNTABLE_STILL:
            break
    return None if adjusted is None else adjusted[0]


STAGES = ("features", "matching", "mapping", "merging", "turntable", "undistorting")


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
    model, left = _merge(models, database, image_dir, work, options) if config.merge else (models[0], [])
    stage("turntable")
    free_error, turned = None, False
    if config.turntable and config.turntable_adjust:
        adjusted = _turntable(model, left, names, database, image_dir, work, options)
        free_error = float(model.compute_mean_reprojection_error())
        if adjusted is not None and adjusted.compute_mean_reprojection_error() <= TURNTABLE_MAX_RATIO * free_error \
                and adjusted.compute_num_observations() >= TURNTABLE_MIN_KEPT * model.compute_num_observations():
            model, turned = adjusted, True
    registered = {model.image(i).name for i in model.reg_image_ids()}
    kept = [n for n in names if n in registered]
    stage("undistorting")
    capture = write_undistorted(model, image_dir, kept, dest, masks, str(folder))
    error = float(model.compute_mean_reprojection_error())
    return CamerasResult(capture, len(photos), [n for n in names if n not in registered], error,
                         float(np.median([c.K[0, 0] for c in capture.cameras])), sizes, n_pairs, free_error, turned)
