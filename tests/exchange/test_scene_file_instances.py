"""Scene files that name one model many times: the entries share one model object (one upload, one instanced draw),
each with its own transform; a bad entry among them is still one error line naming it."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fixtures.gpu_scenes import view_dependent_model

from strata.core.errors import InputError
from strata.exchange.model_file import write_model_glb
from strata.exchange.scene_file import load_scene
from strata.render.gpu.renderer import instance_groups


def test_entries_naming_one_model_share_its_model_object(tmp_path):
    write_model_glb(tmp_path / "a.glb", view_dependent_model())
    write_model_glb(tmp_path / "b.glb", view_dependent_model(seed=4))
    entries = [{"model": "a.glb", "transform": np.diag([0.3, 0.3, 0.3, 1.0]).tolist()} for _ in range(5)]
    entries[2]["transform"][0][3] = 2.0
    entries.insert(3, {"model": "b.glb"})
    entries.append({"model": "./a.glb"})  # the same file by another name
    (tmp_path / "crowd.json").write_text(json.dumps({"objects": entries}))
    scene = load_scene(tmp_path / "crowd.json")
    a = [o for o in scene.objects if o.name == "a.glb"]
    assert len(a) == 6 and all(o.model is a[0].model for o in a)
    assert scene.objects[3].model is not a[0].model
    assert a[2].transform[0, 3] == pytest.approx(2.0) and a[0].transform[0, 3] == 0.0
    assert sorted(len(g) for g in instance_groups(scene)) == [1, 6]


def test_a_bad_entry_among_instances_names_its_index(tmp_path):
    write_model_glb(tmp_path / "a.glb", view_dependent_model())
    entries = [{"model": "a.glb"}, {"model": "a.glb", "transform": [[1, 0, 0]]}, {"model": "a.glb"}]
    (tmp_path / "bad.json").write_text(json.dumps({"objects": entries}))
    with pytest.raises(InputError, match=r"objects\[1\]\.transform"):
        load_scene(tmp_path / "bad.json")
    (tmp_path / "missing.json").write_text(json.dumps({"objects": [{"model": "a.glb"}, {"model": "gone.glb"}]}))
    with pytest.raises(InputError, match=r"objects\[1\]\.model"):
        load_scene(tmp_path / "missing.json")
