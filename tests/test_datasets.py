"""scenecut3d.datasets: NYU Depth v2 (a tiny HDF5 file in NYU's exact layout), folders, index files, synthetic items."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from scenecut3d.datasets import (
    NYU_CROP,
    NYU_CROP_INTRINSICS,
    NYU_INTRINSICS,
    IndexEntry,
    Item,
    NYUDepthV2,
    nyu_split,
    read_folder,
    read_index,
)
from scenecut3d.datasets.nyu import N_LABELED, instance_ground_truth
from scenecut3d.evaluation import contingency, load_dataset
from scenecut3d.synthetic import SyntheticItem, synthetic_dataset, write_scene
from scenecut3d.frame import Frame, Intrinsics

try:
    import h5py
except ImportError:  # the NYU reader's optional dependency (in the dev extra)
    h5py = None
needs_h5py = pytest.mark.skipif(h5py is None, reason="h5py is not installed (pip install h5py)")

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"
N_FRAMES = 10  # indices 1..10: the test split keeps 1, 2 and 9
NYU_CLASS = {"plane": 21, "object": 5}  # any two NYU class ids


def same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """True if two label images are the same partition up to renumbering (0 = 0 in both)."""
    if not np.array_equal(a == 0, b == 0):
        return False
    t = contingency(a, b, void=None)
    return t.table.nnz == len(t.seg_sizes) == len(t.gt_sizes)


def nyu_labels(scene):
    """NYU-style (class, instance-within-class) maps of a synthetic scene; a band of rows left unlabeled."""
    labels = np.zeros(scene.instances.shape, np.uint16)
    instances = np.zeros(scene.instances.shape, np.uint8)
    counter = {}
    for k in np.unique(scene.instances):
        if k == 0:
            continue
        cls = NYU_CLASS[scene.kinds[int(k)]]
        counter[cls] = counter.get(cls, 0) + 1  # instance numbers repeat across classes, as in NYU
        mask = scene.instances == k
        labels[mask], instances[mask] = cls, counter[cls]
    labels[200:210] = 0
    return labels, instances


def write_nyu_mat(path: Path, frames: dict, n: int = N_FRAMES) -> None:
    """An HDF5 file laid out as MATLAB v7.3 writes nyu_depth_v2_labeled.mat (512-byte user block, every array transposed).

    ``frames``: 1-based index -> (color (480, 640, 3) uint8, depth (480, 640) float32 m, labels uint16, instances uint8).
    """
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
    with h5py.File(path, "w", userblock_size=512) as f:
        def dataset(name, shape, dtype, matlab_class):
            d = f.create_dataset(name, shape=(n, *shape), dtype=dtype, chunks=(1, *shape), compression="gzip",
                                 compression_opts=1)
            d.attrs["MATLAB_class"] = np.bytes_(matlab_class)
            return d

        images = dataset("images", (3, 640, 480), np.uint8, "uint8")
        depths = dataset("depths", (640, 480), np.float32, "single")
        raw = dataset("rawDepths", (640, 480), np.float32, "single")
        labels = dataset("labels", (640, 480), np.uint16, "uint16")
        instances = dataset("instances", (640, 480), np.uint8, "uint8")
        for index, (color, depth, lab, inst) in frames.items():
            i = index - 1
            images[i] = color.transpose(2, 1, 0)  # MATLAB 480x640x3xN, column-major
            filled = np.where(depth > 0, depth, np.float32(2.0))  # 'depths' has its holes filled
            depths[i], raw[i] = filled.T, depth.T
            labels[i], instances[i] = lab.T, inst.T
    with open(path, "r+b") as f:  # MATLAB's text header in the user block
        f.write(header.ljust(116) + b"\x00" * 8 + b"\x00\x02IM")


@pytest.fixture(scope="module")
def nyu_scene(scene):
    """The 640x480 synthetic scene of seed 0 with its depth holes as zeros, and its NYU-style label maps."""
    depth = np.nan_to_num(scene.depth, nan=0.0).astype(np.float32)
    labels, instances = nyu_labels(scene)
    return scene, depth, labels, instances


@pytest.fixture(scope="module")
def nyu_file(tmp_path_factory, nyu_scene):
    scene, depth, labels, instances = nyu_scene
    frames = {1: (scene.color, depth, labels, instances),
              2: (scene.color[:, ::-1].copy(), depth[:, ::-1].copy(), labels[:, ::-1].copy(), instances[:, ::-1].copy())}
    path = tmp_path_factory.mktemp("nyu") / "nyu_depth_v2_labeled.mat"
    write_nyu_mat(path, frames)
    return path


# ------------------------------------------------------------------------------------------------
# NYU Depth v2


def test_official_splits():
    test, train = nyu_split("test"), nyu_split("train")
    assert nyu_split() == test and nyu_split("all") == list(range(1, N_LABELED + 1))
    assert len(test) == 654 and len(train) == 795
    assert test[:6] == [1, 2, 9, 14, 15, 16]
    assert sorted(test + train) == list(range(1, N_LABELED + 1))
    assert test == sorted(test)


@pytest.mark.skipif(not (SHARED / "nyu_meta" / "splits.mat").is_file(), reason="../shared NYU metadata not available")
def test_shipped_split_is_the_official_one():
    from scipy.io import loadmat

    splits = loadmat(SHARED / "nyu_meta" / "splits.mat")
    assert nyu_split("test") == splits["testNdxs"].ravel().tolist()
    assert nyu_split("train") == splits["trainNdxs"].ravel().tolist()


@pytest.mark.skipif(not (SHARED / "index.json").is_file(), reason="../shared real frames not available")
def test_crop_intrinsics_match_the_authors_nyu_frames():
    entries = [e for e in json.loads((SHARED / "index.json").read_text()) if e["id"].startswith("nyu_labeled/")]
    assert entries
    for e in entries:
        assert Intrinsics(**e["intrinsics"]) == NYU_CROP_INTRINSICS, e["id"]


def test_instance_ground_truth_pairs():
    labels = np.array([[0, 3, 3, 7], [7, 7, 3, 0]], np.uint16)
    instances = np.array([[5, 1, 2, 1], [1, 2, 1, 9]], np.uint8)
    gt = instance_ground_truth(labels, instances)
    # (3, 1), (3, 2), (7, 1), (7, 2): four regions; label 0 is void whatever its instance.
    np.testing.assert_array_equal(gt, [[0, 1, 2, 3], [3, 4, 1, 0]])
    assert gt.dtype == np.int32
    assert (instance_ground_truth(np.zeros((2, 2), np.uint16), np.ones((2, 2), np.uint8)) == 0).all()
    with pytest.raises(ValueError):
        instance_ground_truth(labels, instances[:1])


@needs_h5py
def test_nyu_full_frame(nyu_file, nyu_scene):
    scene, depth, labels, instances = nyu_scene
    nyu = NYUDepthV2(nyu_file, split=[1, 2])
    assert len(nyu) == 2 and [item.id for item in nyu] == ["nyu/0001", "nyu/0002"]
    item = nyu[0]
    assert isinstance(item, Item)
    frame = item.frame()
    assert frame.intrinsics == NYU_INTRINSICS
    np.testing.assert_array_equal(frame.color, scene.color)
    filled = np.where(depth > 0, depth, np.float32(2.0))
    np.testing.assert_array_equal(frame.depth, filled)
    gt = item.ground_truth()
    assert gt.shape == (480, 640) and gt.dtype == np.int32
    void = labels == 0
    assert (gt[void] == 0).all() and (gt[~void] > 0).all()
    assert same_partition(gt, np.where(void, 0, scene.instances))
    np.testing.assert_array_equal(item.class_labels(), labels)
    # the second frame is the mirror image: proves the frame index and the transposes
    np.testing.assert_array_equal(nyu[1].frame().color, scene.color[:, ::-1])
    assert same_partition(nyu[1].ground_truth(), gt[:, ::-1])
    assert item.kinds() == {}


@needs_h5py
def test_nyu_raw_depth(nyu_file, nyu_scene):
    _, depth, _, _ = nyu_scene
    frame = NYUDepthV2(nyu_file, split=[1], raw_depth=True)[0].frame()
    np.testing.assert_array_equal(np.isnan(frame.depth), depth == 0)
    np.testing.assert_array_equal(frame.depth[depth > 0], depth[depth > 0])


@needs_h5py
def test_nyu_crop(nyu_file, nyu_scene):
    scene = nyu_scene[0]
    full = NYUDepthV2(nyu_file, split=[1])[0]
    cropped = NYUDepthV2(nyu_file, split=[1], crop=True)[0]
    frame, full_frame = cropped.frame(), full.frame()
    assert frame.shape == (425, 560)
    assert (frame.intrinsics.cx, frame.intrinsics.cy) == pytest.approx((284.5824, 207.7362))
    np.testing.assert_array_equal(frame.color, scene.color[45:470, 40:600])
    # The crop's camera is the full camera shifted: the cropped points are the full frame's points.
    np.testing.assert_allclose(frame.xyz, full_frame.xyz[NYU_CROP], rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(cropped.ground_truth() > 0, full.ground_truth()[NYU_CROP] > 0)
    assert same_partition(cropped.ground_truth(), instance_ground_truth(*map(lambda a: a[NYU_CROP], nyu_scene[2:])))


@needs_h5py
def test_nyu_test_split_on_a_subset_file(nyu_file):
    with pytest.warns(UserWarning, match="beyond"):
        nyu = NYUDepthV2(nyu_file)  # the official test split; the file has 10 frames
    assert [item.id for item in nyu] == ["nyu/0001", "nyu/0002", "nyu/0009"]
    assert nyu.n_frames == N_FRAMES
    assert (nyu[2].ground_truth() == 0).all()  # an empty frame: everything void
    with pytest.raises(ValueError, match="no valid pixel"):
        nyu[2].frame()
    with pytest.warns(UserWarning):
        assert len(load_dataset(f"nyu-crop:{nyu_file}")) == 3


@needs_h5py
def test_nyu_pickles_and_closes(nyu_file):
    nyu = NYUDepthV2(nyu_file, split=[2])
    copy = pickle.loads(pickle.dumps(nyu))
    np.testing.assert_array_equal(copy[0].frame().color, nyu[0].frame().color)
    nyu.close()
    assert nyu[0].ground_truth().shape == (480, 640)  # reopens on use
    with pytest.warns(UserWarning, match="1439 of the 1449"), NYUDepthV2(nyu_file, split="all") as everything:
        assert len(everything) == N_FRAMES


@needs_h5py
def test_nyu_bad_files_and_splits(tmp_path, nyu_file):
    with pytest.raises(ValueError, match="not found"):
        NYUDepthV2(tmp_path / "missing.mat")
    (tmp_path / "text.mat").write_text("not hdf5")
    with pytest.raises(ValueError, match="HDF5"):
        NYUDepthV2(tmp_path / "text.mat")
    with h5py.File(tmp_path / "partial.mat", "w") as f:
        f.create_dataset("images", shape=(1, 3, 640, 480), dtype=np.uint8)
    with pytest.raises(ValueError, match="depths"):
        NYUDepthV2(tmp_path / "partial.mat")
    with h5py.File(tmp_path / "shape.mat", "w") as f:
        f.create_dataset("images", shape=(1, 480, 640, 3), dtype=np.uint8)  # not transposed
        for name in ("depths", "labels", "instances"):
            f.create_dataset(name, shape=(1, 640, 480), dtype=np.float32)
    with pytest.raises(ValueError, match="shape"):
        NYUDepthV2(tmp_path / "shape.mat")
    with pytest.raises(ValueError, match="1-based"):
        NYUDepthV2(nyu_file, split=[0])
    with pytest.raises(ValueError, match="split"):
        NYUDepthV2(nyu_file, split="val")
    with pytest.raises(TypeError):
        NYUDepthV2(nyu_file, split=[1.5])


# ------------------------------------------------------------------------------------------------
# Folders and index files


def test_read_folder_flat_layout_of_write_scene(tmp_path, small_scene):
    write_scene(small_scene, tmp_path / "scenes", "room")
    (tmp_path / "scenes" / "stray_color.png").write_bytes((tmp_path / "scenes" / "room_color.png").read_bytes())
    items = read_folder(tmp_path / "scenes")
    assert [i.id for i in items] == ["scenes/room"]  # the colour image without depth is skipped
    item = items[0]
    frame = item.frame()
    assert frame.intrinsics == small_scene.intrinsics
    np.testing.assert_array_equal(frame.color, small_scene.color)
    valid = np.isfinite(small_scene.depth) & (small_scene.depth > 0)
    np.testing.assert_allclose(frame.depth[valid], small_scene.depth[valid], atol=6e-4)  # millimetre PNG
    np.testing.assert_array_equal(item.ground_truth(), small_scene.instances)
    assert item.kinds() == small_scene.kinds
    assert read_folder(tmp_path / "scenes", with_gt=True) == items
    assert load_dataset(tmp_path / "scenes") == items


def write_subfolders(root: Path, scene, stems=("0001", "0002"), gt_stems=("0002",), depth_scale=5000.0):
    from PIL import Image

    for sub in ("rgb", "depth", "gt"):
        (root / sub).mkdir(parents=True)
    depth = np.round(np.nan_to_num(scene.depth, nan=0.0) * depth_scale).astype(np.uint16)
    for stem in stems:
        Image.fromarray(scene.color).save(root / "rgb" / f"{stem}.png")
        Image.fromarray(depth).save(root / "depth" / f"{stem}.png")
    for stem in gt_stems:
        Image.fromarray(scene.instances.astype(np.uint16)).save(root / "gt" / f"{stem}.png")
    Image.fromarray(scene.color).save(root / "rgb" / "0003.jpg")  # no depth: skipped
    (root / "intrinsics.json").write_text(json.dumps({**scene.intrinsics.to_dict(), "depth_scale": depth_scale}))


def test_read_folder_subfolders(tmp_path, small_scene):
    write_subfolders(tmp_path / "tum", small_scene)
    items = read_folder(tmp_path / "tum")
    assert [i.id for i in items] == ["tum/0001", "tum/0002"]
    assert items[0].ground_truth() is None and items[0].kinds() == {}
    assert items[1].depth_scale == 5000.0
    np.testing.assert_array_equal(items[1].ground_truth(), small_scene.instances)
    frame = items[1].frame()
    valid = np.isfinite(small_scene.depth) & (small_scene.depth > 0)
    np.testing.assert_allclose(frame.depth[valid], small_scene.depth[valid], atol=1.1e-4)
    assert [i.id for i in read_folder(tmp_path / "tum", with_gt=True)] == ["tum/0002"]
    other = Intrinsics(320, 240, 300.0, 300.0, 160.0, 120.0)
    overridden = read_folder(tmp_path / "tum", intrinsics=other, depth_scale=1000.0)
    assert overridden[0].frame().intrinsics == other and overridden[0].depth_scale == 1000.0
    assert read_folder(tmp_path / "tum", intrinsics=other.to_dict())[0].frame().intrinsics == other


def test_read_folder_errors(tmp_path, small_scene):
    with pytest.raises(ValueError, match="not a folder"):
        read_folder(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no frames"):
        read_folder(tmp_path / "empty")
    write_subfolders(tmp_path / "nocam", small_scene)
    (tmp_path / "nocam" / "intrinsics.json").unlink()
    with pytest.raises(ValueError, match="no camera"):
        read_folder(tmp_path / "nocam")
    with pytest.raises(ValueError, match="depth_scale"):
        read_folder(tmp_path / "nocam", intrinsics=small_scene.intrinsics, depth_scale=-1.0)


def test_read_index(tmp_path, small_scene):
    paths = write_scene(small_scene, tmp_path, "a")
    index = [{"id": "set/a", "rgb": Path(paths["color"]).name, "depth": Path(paths["depth"]).name, "depth_scale": 1000,
              "intrinsics": small_scene.intrinsics.to_dict(), "gt": Path(paths["labels"]).name},
             {"id": "set/b", "rgb": Path(paths["color"]).name, "depth": Path(paths["depth"]).name, "depth_scale": 1000,
              "intrinsics": small_scene.intrinsics.to_dict()}]
    (tmp_path / "index.json").write_text(json.dumps(index))
    entries = read_index(tmp_path / "index.json")
    assert [e.id for e in entries] == ["set/a", "set/b"] and all(isinstance(e, IndexEntry) for e in entries)
    assert entries[1].ground_truth() is None
    np.testing.assert_array_equal(entries[0].ground_truth(), small_scene.instances)
    assert isinstance(entries[0].frame(), Frame)
    assert [e.id for e in load_dataset(f"index:{tmp_path / 'index.json'}", with_gt=True)] == ["set/a"]
    assert len(load_dataset(tmp_path / "index.json")) == 2


# ------------------------------------------------------------------------------------------------
# Synthetic items and dataset specs


def test_synthetic_items(small_scene):
    items = synthetic_dataset([0], 320, 240)
    assert items == [SyntheticItem(0, 320, 240)] and items[0].id == "synthetic/0@320x240"
    item = items[0]
    assert isinstance(item, Item)
    np.testing.assert_array_equal(item.frame().xyz, small_scene.frame().xyz, strict=True)
    np.testing.assert_array_equal(item.ground_truth(), small_scene.instances)
    assert item.kinds() == small_scene.kinds
    assert SyntheticItem(5).id == "synthetic/5" and SyntheticItem(5, noise=False).id == "synthetic/5/clean"
    with pytest.raises(ValueError):
        synthetic_dataset([-1])


def test_load_dataset_specs():
    assert [i.id for i in load_dataset("synthetic:1000-1002,7")] == ["synthetic/1000", "synthetic/1001",
                                                                    "synthetic/1002", "synthetic/7"]
    assert [i.seed for i in load_dataset("synthetic")] == list(range(1000, 1020))
    for bad in ("synthetic:9-3", "synthetic:a", "nosuch:thing", "nyu:"):
        with pytest.raises(ValueError):
            load_dataset(bad)


# -- the depth-scale order: argument, sidecar, intrinsics file, camera, default ----------------------


def test_single_frame_depth_scale_order(tmp_path):
    from scenecut3d.datasets.sequences import CAMERAS, frame_camera

    k = CAMERAS["tum_fr2"]
    (tmp_path / "k.json").write_text(json.dumps({**k.to_dict(), "depth_scale": 4000}))
    (tmp_path / "plain.json").write_text(json.dumps(k.to_dict()))
    assert frame_camera(camera="tum_fr2") == (k, 5000.0)
    assert frame_camera(camera="primesense") == (CAMERAS["primesense"], 1000.0)
    assert frame_camera(tmp_path / "k.json") == (k, 4000.0)
    assert frame_camera({**k.to_dict(), "depth_scale": 4000}) == (k, 4000.0)
    assert frame_camera(tmp_path / "plain.json") == (k, 1000.0)
    assert frame_camera(tmp_path / "k.json", depth_scale=2.0) == (k, 2.0)
    assert frame_camera(camera="tum_fr2", depth_scale=1000) == (k, 1000.0)
    with pytest.raises(ValueError, match=r"depth_scale must be a positive number, got -1.0 \(.*k.json\)"):
        (tmp_path / "k.json").write_text(json.dumps({**k.to_dict(), "depth_scale": -1}))
        frame_camera(tmp_path / "k.json")


def test_dataset_depth_scale_order(tmp_path, small_scene):
    from scenecut3d.datasets.sequences import CAMERAS

    root = tmp_path / "frames"
    write_subfolders(root, small_scene, depth_scale=2000.0)  # intrinsics.json: depth_scale 2000
    own = tmp_path / "own.json"
    own.write_text(json.dumps({**small_scene.intrinsics.to_dict(), "depth_scale": 4000}))
    assert read_folder(root)[0].depth_scale == 2000.0
    assert read_folder(root, intrinsics=own)[0].depth_scale == 4000.0  # the given file's, not the folder's
    assert read_folder(root, intrinsics=own, depth_scale=3.0)[0].depth_scale == 3.0
    assert read_folder(root, camera="tum_fr2")[0].depth_scale == 2000.0  # the intrinsics file before the camera
    (root / "intrinsics.json").write_text(json.dumps(small_scene.intrinsics.to_dict()))
    assert read_folder(root, intrinsics=small_scene.intrinsics)[0].depth_scale == 1000.0
    flat = tmp_path / "flat"
    write_scene(small_scene, flat, "a")  # its sidecar says 1000
    (flat / "b.json").write_text(json.dumps({"intrinsics": small_scene.intrinsics.to_dict()}))
    for name in ("color", "depth"):
        (flat / f"b_{name}.png").write_bytes((flat / f"a_{name}.png").read_bytes())
    a, b = read_folder(flat, intrinsics=own)
    assert (a.depth_scale, b.depth_scale) == (1000.0, 4000.0)  # the sidecar before the intrinsics file
    a, b = read_folder(flat, camera="tum_fr2")
    assert (a.depth_scale, b.depth_scale) == (1000.0, 5000.0)  # the camera's when nothing else says
    assert b.intrinsics == small_scene.intrinsics != CAMERAS["tum_fr2"]  # the sidecar's camera


def test_frame_ref_strict(tmp_path, small_scene):
    from scenecut3d import DepthScaleWarning

    write_scene(small_scene, tmp_path, "a")
    ref = read_folder(tmp_path, depth_scale=1)[0]
    with pytest.warns(DepthScaleWarning, match="a_depth.png.*median valid depth"):
        ref.frame()
    with pytest.raises(ValueError, match="a_depth.png.*median valid depth"):
        ref.frame(strict=True)
