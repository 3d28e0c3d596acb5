"""The README's demo command, run small: it makes its own input and reports what it measured."""

from __future__ import annotations

import json

from strata.cli import main


def test_demo_runs_the_pipeline_on_its_own_input(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), "--views", "12", "--resolution", "64", "--faces", "2000"]) == 0
    summary = json.loads((out / "demo.json").read_text())
    assert summary["views"] == 12
    assert summary["reprojection_iou_mean"] > 0.9
    assert summary["mi_voxel_volume_iou"] > 0.95
    assert (out / "hull.ply").stat().st_size > 0 and (out / "hull.png").stat().st_size > 0
    assert "silhouette IoU" in capsys.readouterr().out
