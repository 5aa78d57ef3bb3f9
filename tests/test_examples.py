"""The reconstruction examples, run as scripts on 5 frames of ../shared's ICL-NUIM living room
(skipped when that folder is absent)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from scipy.spatial import cKDTree

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DATASET = Path(__file__).resolve().parents[2] / "shared" / "data" / "synthetic" / "iclnuim_livingroom1"
FRAMES = 5


@pytest.mark.parametrize("script", ["reconstruct_planes_objects.py", "remove_objects.py"])
def test_help(script, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(EXAMPLES))
    spec = importlib.util.spec_from_file_location(script[:-3], EXAMPLES / script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    with pytest.raises(SystemExit) as exit_info:
        module.main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "--max-frames" in out and "iclnuim_livingroom1" in out


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    if not (DATASET / "trajectory.log").is_file():
        pytest.skip(f"the ICL-NUIM living room frames are not available ({DATASET} is absent)")
    root = tmp_path_factory.mktemp("examples")
    procs = {
        "split": subprocess.Popen([sys.executable, str(EXAMPLES / "reconstruct_planes_objects.py"), str(DATASET),
                                   "-o", str(root / "split"), "--max-frames", str(FRAMES)],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
        "static": subprocess.Popen([sys.executable, str(EXAMPLES / "remove_objects.py"), str(DATASET),
                                    "-o", str(root / "static"), "--max-frames", str(FRAMES), "--full"],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
    }
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, (name, out, err)
    return root


def vertices(path):
    mesh = o3d.io.read_triangle_mesh(str(path))
    assert len(mesh.triangles) > 1000 and mesh.has_vertex_colors(), path
    return np.asarray(mesh.vertices)


def test_planes_and_objects_are_reconstructed_apart(outputs):
    planes = vertices(outputs / "split" / "planes_mesh.ply")
    objects = vertices(outputs / "split" / "objects_mesh.ply")
    # two different parts of the room: most of each mesh is away from the other
    near = cKDTree(planes).query(objects, distance_upper_bound=0.02)[0] < 0.02
    assert near.mean() < 0.5
    world = json.loads((outputs / "split" / "segments_world.json").read_text(encoding="utf-8"))
    assert sorted(world) == [f"{k:05d}" for k in range(FRAMES)]
    for frame in world.values():
        assert frame["planes"] and frame["objects"]
        for plane in frame["planes"]:
            assert np.linalg.norm(plane["plane"][:3]) == pytest.approx(1.0)
        for obj in frame["objects"]:
            assert np.all(np.asarray(obj["min"]) <= obj["centroid"]) and np.all(np.asarray(obj["centroid"]) <= obj["max"])
    # the camera barely moves over 5 frames: the largest plane is the same in world coordinates
    first, last = world["00000"]["planes"][0]["plane"], world[f"{FRAMES - 1:05d}"]["planes"][0]["plane"]
    assert np.dot(first[:3], last[:3]) > 0.99 and abs(first[3] - last[3]) < 0.05


def test_removing_objects_removes_their_surfaces(outputs):
    objects = cKDTree(vertices(outputs / "split" / "objects_mesh.ply"))
    full = vertices(outputs / "static" / "full_mesh.ply")
    static = vertices(outputs / "static" / "static_mesh.ply")
    near_full = (objects.query(full, distance_upper_bound=0.01)[0] < 0.01).sum()
    near_static = (objects.query(static, distance_upper_bound=0.01)[0] < 0.01).sum()
    assert near_static < 0.3 * near_full
    assert len(static) < len(full)
    # what remains is the structure: the static mesh lies on the full one
    assert np.median(cKDTree(full).query(static)[0]) < 0.01
