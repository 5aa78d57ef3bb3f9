"""The pipeline on the real RGB-D frames of ../shared/data/real (skipped when that folder is absent)."""

from pathlib import Path

import numpy as np
import pytest

from scenecut3d import SceneCut
from scenecut3d.evaluation.baselines import pcl_connected_components
from scenecut3d.datasets import read_index
from scenecut3d.evaluation import swapped_segmentation_covering

INDEX = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real" / "index.json"
pytestmark = pytest.mark.skipif(not INDEX.is_file(), reason=f"real frames not available ({INDEX} is absent)")


@pytest.fixture(scope="module")
def cut():
    return SceneCut()


def test_every_real_frame_segments(cut):
    entries = read_index(INDEX)
    assert len(entries) >= 20
    for entry in entries:
        frame = entry.frame()
        seg = cut(frame)
        assert seg.labels.shape == frame.shape, entry.id
        assert (seg.labels > 0).all(), entry.id
        assert sum(s.pixel_count for s in seg.segments) == frame.valid.size, entry.id


def test_more_accurate_than_pcl_on_the_development_labels(cut):
    entries = read_index(INDEX, with_gt=True)
    assert len(entries) >= 5
    ours, pcl = [], []
    for entry in entries:
        frame, gt = entry.frame(), entry.ground_truth()
        ours.append(swapped_segmentation_covering(cut(frame).labels, gt))
        pcl.append(swapped_segmentation_covering(pcl_connected_components(frame), gt))
    assert np.mean(ours) > np.mean(pcl) + 0.05
    assert np.mean(ours) > 0.55
