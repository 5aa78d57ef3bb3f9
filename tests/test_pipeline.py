"""End-to-end behaviour of the SceneCut pipeline on generated scenes with exact ground truth."""

import numpy as np
import open3d as o3d
import pytest
from scipy import ndimage as ndi

import scenecut3d
from scenecut3d import SceneCut, SceneCutConfig
from scenecut3d.evaluation.baselines import pcl_connected_components
from scenecut3d.synthetic import generate_scene
from scenecut3d.evaluation import swapped_segmentation_covering

SEEDS = (0, 1, 2, 3)


@pytest.fixture(scope="module")
def runs():
    cut = SceneCut()
    out = []
    for seed in SEEDS:
        scene = generate_scene(seed)
        out.append((scene, cut(scene.frame())))
    return out


@pytest.fixture(scope="module")
def geometric_runs():
    """The same scenes through the hand-crafted boundary detector."""
    cut = SceneCut(SceneCutConfig(boundary_model="geometric"))
    return [(scene, cut(scene.frame())) for scene in (generate_scene(seed) for seed in SEEDS)]


def instance_ids(scene, prefix):
    return [i for i, name in scene.names.items() if name.startswith(prefix)]


def dominant_segment(seg, mask):
    ids, counts = np.unique(seg.labels[mask], return_counts=True)
    return int(ids[np.argmax(counts)]), counts.max() / mask.sum()


def angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(abs(np.dot(a, b)), -1, 1)))


def test_labels_cover_the_frame_and_segments_agree_with_them(runs):
    for scene, seg in runs:
        h, w = scene.depth.shape
        assert seg.labels.shape == (h, w) and seg.labels.dtype == np.int32
        assert (seg.labels > 0).all()  # every pixel of a synthetic room can be assigned
        assert [s.id for s in seg.segments] == list(range(1, len(seg.segments) + 1))
        kinds = [s.kind for s in seg.segments]
        assert kinds == sorted(kinds, key=lambda k: k != "plane")  # planes first
        assert sum(s.pixel_count for s in seg.segments) == h * w
        valid = seg.frame.valid.ravel()
        for s in seg.segments:
            assert s.pixel_count == (seg.labels == s.id).sum()
            assert (seg.labels.ravel()[s.indices] == s.id).all() and valid[s.indices].all()
            assert s.point_count == (valid & (seg.labels.ravel() == s.id)).sum()
            if s.kind == "plane":
                assert np.linalg.norm(s.plane[:3]) == pytest.approx(1.0) and s.plane[3] > 0 and s.area > 0
            else:
                assert s.plane is None and s.area is None


def test_fragmented_floor_is_one_plane_segment(runs):
    """Pieces of the floor separated by furniture take one candidate plane and merge (Eq. 5)."""
    good = fragmented = 0
    for scene, seg in runs:
        (floor,) = instance_ids(scene, "floor")
        mask = scene.instances == floor
        pieces, _ = ndi.label(mask)
        large = np.flatnonzero(np.bincount(pieces.ravel())[1:] > 1500) + 1
        segment_id, share = dominant_segment(seg, mask)
        segment = seg[segment_id]
        truth = scene.planes[floor]
        merged = sum(dominant_segment(seg, pieces == p)[0] == segment_id for p in large)
        fragmented += merged >= 2
        good += (segment.kind == "plane" and share > 0.6 and (merged >= 2 or len(large) < 2)
                 and angle_deg(segment.plane[:3], truth[:3]) < 3 and abs(segment.plane[3] - truth[3]) < 0.05)
    # Hard cast shadows and strong floor textures can still split a piece off as an object.
    assert good >= len(runs) - 1
    assert fragmented >= 1


@pytest.mark.parametrize("detector, kept_share", [("default", 0.6), ("geometric", 0.75)])
def test_pictures_on_walls_are_not_absorbed_by_the_wall(runs, geometric_runs, detector, kept_share):
    """The colour term keeps a flat picture out of its wall's plane (it may split into parts).

    The shipped model's calibration (objectness_scale 0.02) keeps 3 of these 5 pictures out, the
    hand-crafted detector's (0.25) 4: a lower objectness scale lets well-fitting planes absorb more.
    """
    kept_out, whole, total = 0, 0, 0
    for scene, seg in (runs if detector == "default" else geometric_runs):
        for picture in instance_ids(scene, "picture"):
            mask = scene.instances == picture
            if mask.sum() < 3000:
                continue
            total += 1
            ring = ndi.binary_dilation(mask, iterations=6) & ~mask
            wall = np.bincount(scene.instances[ring]).argmax()
            wall_segment = dominant_segment(seg, scene.instances == wall)[0]
            kept_out += (seg.labels[mask] == wall_segment).mean() < 0.3
            segment_id, share = dominant_segment(seg, mask)
            whole += share > 0.7 and (scene.instances[seg.labels == segment_id] == picture).mean() > 0.7
    assert total >= 4
    assert kept_out >= kept_share * total
    assert whole >= 1


def test_touching_boxes_are_split(runs):
    checked = 0
    for scene, seg in runs:
        boxes = instance_ids(scene, "box")
        xyz = scene.frame().xyz
        for i, a in enumerate(boxes):
            for b in boxes[i + 1:]:
                ma, mb = scene.instances == a, scene.instances == b
                if min(ma.sum(), mb.sum()) < 1500:
                    continue
                contact = ndi.binary_dilation(ma, iterations=2) & mb
                if not contact.any():
                    continue
                near = ndi.binary_dilation(contact, iterations=2) & ma
                gap = np.nanmin(np.linalg.norm(xyz[near][:, None] - xyz[contact][None], axis=2))
                if gap > 0.02:
                    continue
                assert dominant_segment(seg, ma)[0] != dominant_segment(seg, mb)[0]
                checked += 1
    assert checked >= 2


def test_more_accurate_than_pcl_connected_components(runs):
    ours = [swapped_segmentation_covering(seg.labels, scene.instances) for scene, seg in runs]
    pcl = [swapped_segmentation_covering(pcl_connected_components(seg.frame), scene.instances) for scene, seg in runs]
    assert np.mean(ours) > 0.75
    assert np.mean(ours) > np.mean(pcl) + 0.15
    assert min(ours) > 0.6


def test_segment_pointcloud_from_open3d_rgbd():
    scene = generate_scene(5, 320, 240)
    depth_mm = np.round(scene.depth * 1000).astype(np.uint16)
    rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
        o3d.geometry.Image(scene.color), o3d.geometry.Image(depth_mm), depth_scale=1000.0, depth_trunc=1e6,
        convert_rgb_to_intensity=False)
    seg = scenecut3d.segment_pointcloud(rgbd, scene.intrinsics.to_open3d())
    assert seg.labels.shape == (240, 320)
    assert swapped_segmentation_covering(seg.labels, scene.instances) > 0.6
    assert set(seg.timings) >= {"normals", "boundary", "hierarchy", "scores", "treecut"}


def test_one_plane_frame_is_one_plane_segment():
    h, w = 240, 320
    intr = scenecut3d.Intrinsics(w, h, 260.0, 260.0, (w - 1) / 2, (h - 1) / 2)
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    n = np.array([0.0, -0.5, -1.0]) / np.linalg.norm([0.0, -0.5, -1.0])
    depth = -2.0 / (((u - intr.cx) / intr.fx) * n[0] + ((v - intr.cy) / intr.fy) * n[1] + n[2])
    color = np.full((h, w, 3), 150, dtype=np.uint8)
    seg = scenecut3d.segment_pointcloud((color, depth.astype(np.float32)), intr)
    assert len(seg.planes) == 1 and len(seg.segments) == 1
    assert angle_deg(seg.planes[0].plane[:3], n) < 1 and seg.planes[0].plane[3] == pytest.approx(2.0, abs=0.01)


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (5, 1), (3, 4)])
def test_tiny_frames_give_a_valid_segmentation(shape):
    h, w = shape
    intr = scenecut3d.Intrinsics(w, h, 500.0, 500.0, (w - 1) / 2, (h - 1) / 2)
    seg = scenecut3d.segment_pointcloud((np.zeros((h, w, 3), np.uint8), np.full((h, w), 1500, np.uint16)), intr)
    assert seg.labels.shape == shape and (seg.labels > 0).all()
    assert sum(s.pixel_count for s in seg.segments) == h * w


def test_bad_input_and_config_are_named():
    scene = generate_scene(0, 320, 240)
    with pytest.raises(ValueError, match="no valid pixel"):
        scenecut3d.segment_pointcloud((scene.color, np.zeros_like(scene.depth)), scene.intrinsics)
    with pytest.raises(ValueError, match="colour is"):
        scenecut3d.segment_pointcloud((scene.color[:, :-1], scene.depth), scene.intrinsics)
    with pytest.raises(TypeError, match="SceneCutConfig"):
        SceneCut(config={"sigma_d": 0.02})
    with pytest.raises(ValueError, match="sigma_d"):
        SceneCutConfig(sigma_d=-1)


@pytest.mark.parametrize("stage", ["propose_planes", "hsv_cone", "reliable_depth"])
def test_a_failure_on_the_second_thread_reaches_the_caller(monkeypatch, stage):
    """The stages the pipeline runs beside others raise in the caller's thread, with their own type,
    and no thread is left behind."""
    import threading

    import scenecut3d.pipeline as pipeline

    class Failure(RuntimeError):
        pass

    def fail(*args, **kwargs):
        raise Failure(f"{stage} failed")

    frame = generate_scene(0, 160, 120).frame()
    cut = SceneCut()
    before = threading.active_count()
    monkeypatch.setattr(pipeline, stage, fail)
    with pytest.raises(Failure, match=f"{stage} failed"):
        cut(frame)
    assert threading.active_count() == before
    monkeypatch.undo()
    assert cut(frame).labels.shape == (120, 160)


def test_reusable_and_deterministic():
    frame = generate_scene(4, 320, 240).frame()
    cut = SceneCut()
    first, second = cut(frame), cut(frame)
    np.testing.assert_array_equal(first.labels, second.labels)


def test_version_and_typing_marker():
    from importlib import metadata, resources

    assert scenecut3d.__version__ == metadata.version("scenecut3d")
    marker = resources.files("scenecut3d") / "py.typed"
    assert marker.is_file() and marker.read_bytes() == b""
    assert "py.typed" in [entry.name for entry in resources.files("scenecut3d").iterdir()]


def test_source_records_input_files_and_depth_scale(tmp_path):
    from PIL import Image

    scene = generate_scene(6, 160, 120)
    color, depth = tmp_path / "color.png", tmp_path / "depth.png"
    Image.fromarray(scene.color).save(color)
    Image.fromarray(np.round(np.nan_to_num(scene.depth) * 5000).astype(np.uint16)).save(depth)
    seg = scenecut3d.segment_pointcloud((str(color), depth), scene.intrinsics, depth_scale=5000)
    assert seg.source == {"color": str(color), "depth": str(depth), "depth_scale": 5000.0}
    summary = seg.to_dict()
    assert summary["depth_scale"] == 5000.0 and summary["source"] == {"color": str(color), "depth": str(depth)}
    assert scenecut3d.segment_pointcloud(seg.frame.reduced(2)).source == seg.source  # the frame carries it
    from_points = scenecut3d.Frame(seg.frame.xyz, seg.frame.color, seg.frame.intrinsics)
    assert scenecut3d.segment_pointcloud(from_points).to_dict()["depth_scale"] is None
