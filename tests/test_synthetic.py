"""Tests of the procedural synthetic scenes (scenecut3d.synthetic)."""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest
from scipy import ndimage

from scenecut3d.synthetic import SyntheticScene, default_scene, generate_scene, write_scene
from scenecut3d.frame import Frame, Intrinsics, backproject, read_image

SHAPES = ("box_", "cylinder_", "sphere_", "cone_", "torus_", "capsule_")
FB = 575.0 * 0.075  # focal × baseline of the simulated disparity sensor


@functools.lru_cache(maxsize=None)
def scene_of(seed: int, width: int = 640, height: int = 480, noise: bool = True) -> SyntheticScene:
    return generate_scene(seed, width, height, noise=noise)


def points(scene: SyntheticScene, depth: np.ndarray) -> np.ndarray:
    return backproject(np.where(depth > 0, depth, np.nan).astype(np.float32), scene.intrinsics)


def ids_named(scene, prefix):
    return [i for i, n in scene.names.items() if n.startswith(prefix)]


def touching_pairs(scene, prefixes=("box_",), tol=0.01):
    """Pairs of object instances with 4-adjacent pixels whose clean 3D points are within ``tol``."""
    xyz = points(scene, scene.clean_depth)
    ids = [i for i, n in scene.names.items() if scene.kinds[i] == "object" and n.startswith(prefixes)]
    inst = scene.instances
    found = set()
    for (a, b), (pa, pb) in (
        ((inst[:, :-1], inst[:, 1:]), (xyz[:, :-1], xyz[:, 1:])),
        ((inst[:-1], inst[1:]), (xyz[:-1], xyz[1:])),
    ):
        m = (a != b) & np.isin(a, ids) & np.isin(b, ids)
        close = np.linalg.norm(pa[m] - pb[m], axis=1) < tol
        found.update(zip(np.minimum(a[m], b[m])[close].tolist(), np.maximum(a[m], b[m])[close].tolist()))
    return found


# -- determinism, types -------------------------------------------------------------------------


def _assert_same(a: SyntheticScene, b: SyntheticScene):
    for field in ("color", "depth", "instances", "pose", "clean_depth"):
        x, y = getattr(a, field), getattr(b, field)
        assert x.dtype == y.dtype and np.array_equal(x, y), field
    assert a.intrinsics == b.intrinsics
    assert a.kinds == b.kinds and a.names == b.names
    assert a.planes.keys() == b.planes.keys()
    assert all(np.array_equal(a.planes[k], b.planes[k]) for k in a.planes)


def test_deterministic_by_seed():
    _assert_same(generate_scene(0), default_scene())


def test_default_scene_is_a_fresh_copy():
    s = default_scene()
    s.color[:] = 0
    s.names.clear()
    t = default_scene()
    assert t.color.any() and t.names
    _assert_same(t, scene_of(0))


def test_seeds_differ():
    a, b = scene_of(0), scene_of(1)
    assert not np.array_equal(a.color, b.color)
    assert not np.array_equal(a.clean_depth, b.clean_depth)
    assert not np.allclose(a.pose, b.pose)


def test_shapes_and_dtypes():
    s = scene_of(0)
    h, w = 480, 640
    assert s.color.shape == (h, w, 3) and s.color.dtype == np.uint8
    assert s.depth.shape == (h, w) and s.depth.dtype == np.float32
    assert s.clean_depth.shape == (h, w) and s.clean_depth.dtype == np.float32
    assert s.instances.shape == (h, w) and s.instances.dtype == np.int32
    assert s.pose.shape == (4, 4)
    np.testing.assert_allclose(s.pose[:3, :3] @ s.pose[:3, :3].T, np.eye(3), atol=1e-12)
    np.testing.assert_array_equal(s.pose[3], [0, 0, 0, 1])
    assert s.intrinsics == Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    assert np.isfinite(s.depth).all() and np.isfinite(s.clean_depth).all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_instance_has_kind_and_name(seed):
    s = scene_of(seed)
    present = set(np.unique(s.instances).tolist()) - {0}
    assert present == set(s.kinds) == set(s.names)
    assert present == set(range(1, len(present) + 1))  # compact ids 1..N
    assert set(s.kinds.values()) <= {"plane", "object"}
    assert len(set(s.names.values())) == len(s.names)
    assert set(s.planes) == {i for i, k in s.kinds.items() if k == "plane"}


# -- geometry -----------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_clean_plane_pixels_lie_on_their_plane(seed):
    s = scene_of(seed)
    xyz = points(s, s.clean_depth)
    for i, plane in s.planes.items():
        assert plane.shape == (4,)
        assert abs(np.linalg.norm(plane[:3]) - 1) < 1e-9 and plane[3] > 0
        residual = xyz[s.instances == i] @ plane[:3] + plane[3]
        assert np.abs(residual).max() < 1e-4, s.names[i]


@pytest.mark.parametrize("seed", [0, 1])
def test_noisy_plane_pixels_within_a_few_sigma(seed):
    s = scene_of(seed)
    xyz = points(s, s.depth)
    for i, plane in s.planes.items():
        m = (s.instances == i) & (s.depth > 0)
        z_clean, z = s.clean_depth[m].astype(float), s.depth[m].astype(float)
        sigma = 0.0012 + 0.0019 * (z_clean - 0.4) ** 2
        half_step = z**2 / FB / 8 / 2  # disparity quantisation at 1/8 px
        ray = np.linalg.norm(xyz[m], axis=1) / z  # a depth error moves the point along the ray
        residual = np.abs(xyz[m] @ plane[:3] + plane[3])
        assert (residual <= (6 * sigma + half_step) * ray + 1e-6).all(), s.names[i]
        assert np.mean(np.abs(z - z_clean) / (sigma + half_step)) < 1.5


def test_depth_is_z_along_integer_pixel_rays():
    # the ray through pixel (u, v) must back-project with Frame's convention: a floor/wall pixel's
    # clean depth matches the analytic intersection of that ray with the plane
    s = scene_of(0)
    k = s.intrinsics
    v, u = np.mgrid[0 : k.height, 0 : k.width]
    rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u, float)], axis=-1)
    for i, plane in s.planes.items():
        m = s.instances == i
        z = -plane[3] / (rays[m] @ plane[:3])
        np.testing.assert_allclose(s.clean_depth[m], z, rtol=1e-6, atol=1e-6)


# -- scene content ------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_scene_content(seed):
    s = scene_of(seed)
    names = list(s.names.values())
    kind_of = {n: s.kinds[i] for i, n in s.names.items()}
    assert kind_of.get("floor") == "plane"
    walls = [n for n in names if n.startswith("wall_")]
    assert len(walls) >= 2 and all(kind_of[n] == "plane" for n in walls)
    assert kind_of.get("table_top") == "plane"
    objects = [n for n in names if n.startswith(SHAPES)]
    assert len(objects) >= 3 and all(kind_of[n] == "object" for n in objects)
    pictures = [n for n in names if n.startswith("picture_")]
    assert pictures and all(kind_of[n] == "object" for n in pictures)
    for n in ("ceiling", "table_base", "cabinet", "cabinet_top"):
        assert n not in kind_of or kind_of[n] == ("object" if n in ("table_base", "cabinet") else "plane")
    # the floor is big; each wall is its own instance with its own (vertical) plane
    floor = ids_named(s, "floor")[0]
    assert np.count_nonzero(s.instances == floor) > 0.03 * s.instances.size
    wall_planes = [s.planes[i] for i in ids_named(s, "wall_")]
    assert all(np.abs(p - q).max() > 1e-3 for j, p in enumerate(wall_planes) for q in wall_planes[:j])
    up = s.planes[floor][:3]
    for i in ids_named(s, "wall_"):
        assert abs(s.planes[i][:3] @ up) < 1e-9  # walls are vertical
    np.testing.assert_allclose(s.planes[ids_named(s, "table_top")[0]][:3], up, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_touching_boxes(seed):
    s = scene_of(seed)
    pairs = touching_pairs(s)
    assert pairs, "no two box instances touch in the image"
    for a, b in pairs:
        assert s.kinds[a] == s.kinds[b] == "object"
        ca = s.color[s.instances == a].mean(axis=0)
        cb = s.color[s.instances == b].mean(axis=0)
        assert np.abs(ca - cb).max() > 10  # different colours


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pictures_are_thin_and_contrast_with_their_wall(seed):
    s = scene_of(seed)
    xyz = points(s, s.clean_depth)
    for i in ids_named(s, "picture_"):
        m = s.instances == i
        # lies 2-5 mm in front of one of the wall planes
        dist = {w: np.median(xyz[m] @ s.planes[w][:3] + s.planes[w][3]) for w in ids_named(s, "wall_")}
        if not dist:
            continue
        w, d = min(dist.items(), key=lambda kv: abs(kv[1]))
        assert 0.0019 < d < 0.0051
        wall_colour = s.color[s.instances == w].astype(float).mean(axis=0)
        assert np.abs(s.color[m].astype(float).mean(axis=0) - wall_colour).sum() > 40


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_floor_is_fragmented(seed):
    s = scene_of(seed)
    floor = s.instances == [i for i, n in s.names.items() if n == "floor"][0]
    _, components = ndimage.label(floor)
    holes = ndimage.binary_fill_holes(floor) & ~floor
    assert components > 1 or holes.any()


# -- sensor model -------------------------------------------------------------------------------


def test_noisy_depth_has_holes_and_clean_depth_does_not():
    s = scene_of(0)
    holes = s.depth == 0
    assert 0.005 < holes.mean() < 0.15
    np.testing.assert_array_equal(s.clean_depth == 0, s.instances == 0)
    valid = s.depth[~holes]
    assert valid.min() >= 0.4 and valid.max() <= 8.0
    # holes inside objects' masks still carry their ground-truth label
    assert (s.instances[holes] > 0).mean() > 0.99


def test_projector_shadow_is_left_of_occluding_edges():
    # projector at +x: the background just left of a much closer surface loses its depth
    s = scene_of(0)
    z = s.clean_depth
    jump = z[:, 1:] - z[:, :-1]  # >0: the right pixel is farther
    holes = s.depth == 0
    rows, cols = np.nonzero(jump < -0.2)  # background on the left, foreground on the right
    left_bg = holes[rows, cols].mean()
    rows, cols = np.nonzero(jump > 0.2)  # foreground on the left, background on the right
    right_bg = holes[rows, cols + 1].mean()
    assert left_bg > 0.8 and right_bg < 0.2


def test_noise_false():
    clean, noisy = scene_of(0, noise=False), scene_of(0)
    np.testing.assert_array_equal(clean.depth, clean.clean_depth)
    np.testing.assert_array_equal(clean.clean_depth, noisy.clean_depth)
    np.testing.assert_array_equal(clean.instances, noisy.instances)
    np.testing.assert_array_equal(clean.pose, noisy.pose)
    diff = np.abs(clean.color.astype(int) - noisy.color.astype(int))
    assert 0.5 < diff.mean() < 4
    assert clean.color.std() > 20  # shaded and textured, not flat


# -- Frame, files, resolutions ------------------------------------------------------------------


def test_frame():
    s = scene_of(0)
    f = s.frame()
    assert isinstance(f, Frame) and f.shape == (480, 640)
    np.testing.assert_array_equal(f.valid, s.depth > 0)
    np.testing.assert_array_equal(f.depth[f.valid], s.depth[s.depth > 0])
    np.testing.assert_array_equal(f.color, s.color)
    assert f.intrinsics == s.intrinsics


def test_write_scene_round_trip(tmp_path):
    s = scene_of(0)
    paths = write_scene(s, tmp_path / "out", "scene0")
    assert set(paths) == {"color", "depth", "labels", "json"}
    for key, suffix in (("color", "_color.png"), ("depth", "_depth.png"), ("labels", "_labels.png"), ("json", ".json")):
        assert paths[key].endswith("scene0" + suffix)
    meta = json.loads(open(paths["json"], encoding="utf-8").read())
    f = Frame.from_files(paths["color"], paths["depth"], meta["intrinsics"], depth_scale=1000)
    assert f.intrinsics == s.intrinsics
    np.testing.assert_array_equal(f.color, s.color)
    np.testing.assert_array_equal(f.valid, s.depth > 0)
    assert np.abs(f.depth[f.valid] - s.depth[s.depth > 0]).max() <= 0.001
    labels = read_image(paths["labels"])
    assert labels.dtype == np.uint16
    np.testing.assert_array_equal(labels, s.instances)
    assert {int(k): v for k, v in meta["kinds"].items()} == s.kinds
    assert {int(k): v for k, v in meta["names"].items()} == s.names
    planes = {int(k): np.array(v) for k, v in meta["planes"].items()}
    assert planes.keys() == s.planes.keys()
    assert all(np.array_equal(planes[k], s.planes[k]) for k in planes)


@pytest.mark.parametrize("size", [(320, 240), (1280, 960)])
def test_other_resolutions(size):
    w, h = size
    s = scene_of(0, w, h, noise=w < 1000)
    assert s.color.shape == (h, w, 3) and s.depth.shape == s.instances.shape == (h, w)
    k = s.intrinsics
    assert (k.width, k.height) == (w, h)
    assert k.fx == k.fy == 525.0 * w / 640 and k.cx == (w - 1) / 2 and k.cy == (h - 1) / 2
    # same layout and camera as at 640×480
    np.testing.assert_array_equal(s.pose, scene_of(0).pose)
    xyz = points(s, s.clean_depth)
    for i, plane in s.planes.items():
        assert np.abs(xyz[s.instances == i] @ plane[:3] + plane[3]).max() < 1e-4
    assert s.frame().shape == (h, w)


def test_custom_intrinsics_and_arguments():
    k = Intrinsics(400, 300, 300.0, 310.0, 190.0, 160.0)
    s = generate_scene(3, intrinsics=k, n_objects=2)
    assert s.intrinsics == k and s.depth.shape == (300, 400)
    xyz = points(s, s.clean_depth)
    for i, plane in s.planes.items():
        assert np.abs(xyz[s.instances == i] @ plane[:3] + plane[3]).max() < 1e-4
    assert len(ids_named(s, "box_")) == 2  # n_objects=2 is the touching pair
    with pytest.raises(ValueError):
        generate_scene(0, 320, 240, intrinsics=k)
    with pytest.raises(ValueError):
        generate_scene(0, n_objects=-1)
    empty = generate_scene(4, 160, 120, n_objects=0)
    assert not [n for n in empty.names.values() if n.startswith(SHAPES)]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_camera_pose(seed):
    s = scene_of(seed)
    rot, position = s.pose[:3, :3], s.pose[:3, 3]
    assert 1.0 <= position[2] <= 1.8
    pitch = np.degrees(np.arcsin(-rot[2, 2]))  # optical axis (camera z) below the horizon
    assert 10 - 1e-6 <= pitch <= 35 + 1e-6
    # the floor plane in the camera frame is at the camera height
    floor = ids_named(s, "floor")[0]
    assert abs(s.planes[floor][3] - position[2]) < 1e-9


def test_negative_seed_is_rejected():
    with pytest.raises(ValueError):
        generate_scene(-1)
