"""Smoke runs of benchmarks/accuracy.py, speed.py and fusion.py on tiny settings (they print and write; they never assert)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def run(script: str, *args, cwd: Path) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, str(BENCH / script), *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_accuracy_on_a_folder_dataset(tmp_path, small_scene):
    from scenecut3d.synthetic import write_scene

    write_scene(small_scene, tmp_path / "frames", "room")
    out = tmp_path / "out"
    proc = run("accuracy.py", "--dataset", tmp_path / "frames", "--dataset", "synthetic:1000", "--methods",
               "pcl,fh,bds", "--out", out, cwd=tmp_path)
    assert "Accuracy (mean over frames" in proc.stdout and "bds (level" in proc.stdout
    report = json.loads((out / "accuracy.json").read_text())
    assert [s["name"] for s in report["sets"]] == [str(tmp_path / "frames"), "synthetic:1000"]
    frame = report["sets"][0]["frames"][0]
    assert frame["id"] == "frames/room" and set(frame) >= {"pcl", "fh", "bds", "bds_ssc_by_level"}
    assert (out / "accuracy.png").stat().st_size > 0


def test_accuracy_nyu_table_layout(tmp_path, scene):
    pytest.importorskip("h5py")
    import numpy as np
    from test_datasets import nyu_labels, write_nyu_mat

    labels, instances = nyu_labels(scene)
    depth = np.nan_to_num(scene.depth, nan=0.0).astype(np.float32)
    path = tmp_path / "nyu.mat"
    write_nyu_mat(path, {1: (scene.color, depth, labels, instances)})
    proc = run("accuracy.py", "--nyu", path, "--methods", "scenecut3d,pcl,bds", "--out", tmp_path / "out", cwd=tmp_path)
    assert "Table I layout: NYU test (560x425 crop) (1 frames)" in proc.stdout
    assert "Connected Components [10]" in proc.stdout and "51.34" in proc.stdout
    assert "skipped" in proc.stdout  # the file's empty frames 2 and 9 have no valid depth


def test_speed_smoke(tmp_path):
    proc = run("speed.py", "--frames", "1", "--repeats", "1", "--no-sizes", "--methods", "scenecut3d,pcl",
               "--out", tmp_path, cwd=tmp_path)
    assert "Speed of scenecut3d per stage" in proc.stdout and "total / PCL baseline" in proc.stdout
    assert json.loads((tmp_path / "speed.json").read_text())["speed"]["summary"]["methods_s"]["pcl"] > 0


def test_fusion_smoke(tmp_path):
    proc = run("fusion.py", "--seeds", "3", "--frames", "3", "--size", "160x120", "--voxel", "0.04",
               "--pipeline-rounds", "1", "--out", tmp_path, cwd=tmp_path)
    assert "generated sequences, 3 frames of 160x120" in proc.stdout and "fusion, streamed" in proc.stdout
    report = json.loads((tmp_path / "fusion.json").read_text())
    assert report["generated"][0]["mesh_vertices"] > 0
    assert report["pipeline"]["frames"] == 3 and report["pipeline"]["ms_per_frame"]["fusion, streamed"] > 0
