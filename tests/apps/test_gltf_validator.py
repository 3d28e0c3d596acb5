"""glTF hygiene (issue 14): Khronos glTF-Validator (npm ``gltf-validator``, pinned in web/package-lock.json, run by
node through web/validate.mjs) on each kind of model file the writers make: 0 errors and 0 warnings (unlit files:
the one warning the validator gives KHR_materials_unlit beside another material extension).

Kinds: a view-dependent model with its capture's +Y-up rotation (``write_model_glb`` with an orientation), a
relightable model standing on its image plane with the capture camera (``write_model_glb`` with a plane), a
displaced model without and with a dynamic texture (``write_displaced_glb``; the three tiers over the unit quad,
a +z height field), the view-dependent and three-tier ones with ``KHR_materials_unlit`` (``--unlit``), and a relief
as ``strata relief build`` writes it (projective, over a grid base whose normals
converge on the capture's camera, on its image plane with the camera). Skips when node or the validator
(``make web``) is missing.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from strata.core.camera import Camera
from strata.core.colour import srgb_to_linear
from strata.eval.relight import to_surface_frame
from strata.exchange.model_file import write_displaced_glb, write_model_glb
from strata.model.dynamic_texture import DynamicTextureConfig
from strata.model.image_plane import image_plane
from strata.model.orientation import capture_orientation
from strata.model.relief import height_field_displacement, projective_displacement
from strata.model.relightable import fit_relightable
from strata.synthetic.turntable import turntable_cameras
from tests.fixtures.displacement_maps import sphere_map
from tests.fixtures.gpu_scenes import view_dependent_model
from tests.fixtures.lit_captures import relief_capture

pytestmark = pytest.mark.web

WEB = Path(__file__).resolve().parents[2] / "web"
SCRIPT = WEB / "validate.mjs"
CAPTURE = Camera(np.array([[30.0, 0.0, 11.0], [0.0, 27.0, 8.5], [0.0, 0.0, 1.0]]),
                 Rotation.from_euler("xyz", [-15, 35, 100], degrees=True).as_matrix(), np.array([0.3, 0.1, 2.0]),
                 24, 24)


def _relightable():
    photos, lights = relief_capture(count=8, size=24)
    linear = np.stack([srgb_to_linear(p / 255.0) for p in photos]).astype(np.float32)
    return fit_relightable(linear, to_surface_frame(lights), DynamicTextureConfig(basis=(3, 1, 1)), 8).stored()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("gltf")
    model = _relightable()
    plane = image_plane(CAPTURE)
    y, x = np.mgrid[0:24, 0:24] / 24
    relief = height_field_displacement(model.mesh, 0.08 * np.sin(9 * x) * np.cos(7 * y))
    built = projective_displacement(plane, 0.1 * plane.depth * (1 + np.sin(9 * x) * np.cos(7 * y)), cell=8)
    return {
        "view-dependent": write_model_glb(d / "view.glb", view_dependent_model(),
                                          capture_orientation(turntable_cameras(12), np.zeros(3))),
        "relightable": write_model_glb(d / "relight.glb", replace(model, mesh=plane.quad()),
                                       capture_orientation([CAPTURE], plane.translation), plane),
        "displaced": write_displaced_glb(d / "displaced.glb", sphere_map(1, 64)),
        "view-dependent, unlit": write_model_glb(d / "unlit.glb", view_dependent_model(),
                                                 capture_orientation(turntable_cameras(12), np.zeros(3)), unlit=True),
        "three-tier": write_displaced_glb(d / "three.glb", relief, model),
        "three-tier, unlit": write_displaced_glb(d / "three_unlit.glb", relief, model, unlit=True),
        "relief": write_displaced_glb(d / "relief.glb", built, replace(model, mesh=built.base),
                                      capture_orientation([CAPTURE], plane.translation), plane),
    }


def validate(paths: list[Path]) -> list[dict]:
    node = shutil.which("node")
    if node is None or not (WEB / "node_modules" / "gltf-validator").is_dir():
        pytest.skip("needs node and the glTF-Validator (make web)")
    out = subprocess.run([node, str(SCRIPT), *map(str, paths)], capture_output=True, text=True, timeout=120, check=True)
    return [json.loads(line) for line in out.stdout.splitlines()]


@pytest.mark.parametrize("kind", ["view-dependent", "view-dependent, unlit", "relightable", "displaced", "three-tier",
                                  "three-tier, unlit", "relief"])
def test_the_validator_finds_no_errors_or_warnings(files, kind):
    (report,) = validate([files[kind]])
    serious = [m for m in report["messages"] if m["severity"] <= 1]
    print(f"{kind}: {report['errors']} errors, {report['warnings']} warnings, {report['infos']} infos, "
          f"{report['hints']} hints: {sorted({m['code'] for m in report['messages']})}")
    if "unlit" in kind:
        # the validator cautions against KHR_materials_unlit beside any other material extension, as it does for
        # VRMC_materials_mtoon's same use of it: the fallback for viewers that do not know the other one
        cautions = [m for m in serious if m["code"] == "MULTIPLE_EXTENSIONS"
                    and m["pointer"] == "/materials/0/extensions/KHR_materials_unlit"]
        assert len(cautions) == report["warnings"] == 1, serious
        serious = [m for m in serious if m not in cautions]
    assert report["errors"] == 0 and not serious, serious
