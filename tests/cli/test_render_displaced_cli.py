"""`strata render` of a scene file that mixes a displaced model with an ordinary mesh (issue 11: displaced
models take part in scenes, and their depth meets the other objects')."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from fixtures.displacement_maps import sphere_map

from strata.cli import main
from strata.exchange.model_file import write_displaced_glb

pytestmark = pytest.mark.gpu


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scene")
    write_displaced_glb(folder / "sphere.glb", sphere_map(1, 64))
    wall = trimesh.Trimesh([[-3, -3, 0.6], [3, -3, 0.6], [3, 3, 0.6], [-3, 3, 0.6]], [[0, 1, 2], [0, 2, 3]])
    wall.export(folder / "wall.ply")
    cameras = [{"file": "front.png", "K": [[60, 0, 47.5], [0, 60, 35.5], [0, 0, 1]],
                "R": [[1, 0, 0], [0, -1, 0], [0, 0, -1]], "t": [0, 0, 5], "width": 96, "height": 72}]
    (folder / "cameras.json").write_text(json.dumps(cameras))
    for name, objects in (("both", [{"model": "sphere.glb"}, {"mesh": "wall.ply"}]),
                          ("sphere", [{"model": "sphere.glb"}]), ("wall", [{"mesh": "wall.ply"}])):
        (folder / f"{name}.json").write_text(json.dumps({"objects": objects}))
    return folder


@pytest.mark.parametrize("technique", ["software", "tetra"])
def test_a_scene_with_a_displaced_model_composes_by_depth(scene_dir, tmp_path, technique):
    depth = {}
    for name in ("both", "sphere", "wall"):
        out = tmp_path / name
        assert main(["render", str(scene_dir / f"{name}.json"), "--cameras", str(scene_dir / "cameras.json"),
                     "-o", str(out), "--technique", technique, "--aov", "depth"]) == 0
        depth[name] = np.load(out / "front.depth.npy")
    np.testing.assert_allclose(depth["both"], np.minimum(depth["sphere"], depth["wall"]), rtol=1e-5)
    cap = depth["sphere"] < depth["wall"]
    assert cap.sum() > 50 and (np.isfinite(depth["sphere"]) & ~cap).sum() > 50  # the cap pokes through the wall
