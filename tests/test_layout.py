"""The package's layout: the runtime stages import nothing from the evaluation or the generators."""

from __future__ import annotations

import subprocess
import sys

import pytest

SEGMENT_A_FRAME = """
import sys
import numpy as np
import scenecut3d

v, u = np.mgrid[0:240, 0:320]
depth = np.where((abs(u - 160) < 30) & (abs(v - 150) < 30), 1400, 2000).astype(np.uint16)  # a box before a wall
color = np.dstack([u % 256, v % 256, np.full_like(u, 128)]).astype(np.uint8)
intrinsics = scenecut3d.Intrinsics(320, 240, 262.5, 262.5, 159.5, 119.5)
seg = scenecut3d.segment_pointcloud((color, depth), intrinsics, depth_scale=1000)
seg.to_dict()
seg.overlay()
print(" ".join(sorted(m for m in sys.modules if m.split(".")[0] in ("scenecut3d", "skimage", "h5py", "torch"))))
"""


@pytest.fixture(scope="module")
def modules_of_a_segmentation() -> set:
    out = subprocess.run([sys.executable, "-c", SEGMENT_A_FRAME], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return set(out.stdout.split())


@pytest.mark.parametrize("package", ["scenecut3d.evaluation", "scenecut3d.synthetic", "scenecut3d.datasets",
                                     "skimage", "h5py", "torch"])
def test_a_segmentation_imports_no_evaluation_generator_or_reader(modules_of_a_segmentation, package):
    assert "scenecut3d.pipeline" in modules_of_a_segmentation  # the probe did segment
    assert not {m for m in modules_of_a_segmentation if m == package or m.startswith(package + ".")}
