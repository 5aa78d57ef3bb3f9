"""Organized point clouds in (PCD files read by PCL, H×W×3 arrays, Open3D clouds) and labelled clouds out
(one organized PCD written by PCL, one PLY, one Open3D tensor cloud).

PCD files come from PCL itself (the native writer), from Open3D's writer, and from bytes written here
by hand after the PCD v0.7 specification (ascii and binary, padding fields, a VIEWPOINT).
"""

from __future__ import annotations

import os
import stat

import numpy as np
import open3d as o3d
import pytest

import scenecut3d
from scenecut3d import Frame, Intrinsics
from scenecut3d import _pcd
from scenecut3d.cli import main
from scenecut3d.frame import MAX_PINHOLE_RESIDUAL_PX, _pcd_color, backproject, fit_pinhole, read_pcd


def pcd_header(fields, sizes, types, width, height, data, viewpoint="0 0 0 1 0 0 0"):
    """A PCD v0.7 header (http://pointclouds.org/documentation/tutorials/pcd_file_format.html)."""
    return (f"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {' '.join(fields)}\n"
            f"SIZE {' '.join(map(str, sizes))}\nTYPE {' '.join(types)}\nCOUNT {' '.join('1' for _ in fields)}\n"
            f"WIDTH {width}\nHEIGHT {height}\nVIEWPOINT {viewpoint}\nPOINTS {width * height}\nDATA {data}\n")


def write_binary_xyzrgb(path, xyz, color, viewpoint="0 0 0 1 0 0 0"):
    """A binary PointXYZRGB PCD as PCL lays it out: x y z, a padding field, rgb as a packed float."""
    h, w = xyz.shape[:2]
    dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("_", "<f4"), ("rgb", "<u4")])
    points = np.zeros(h * w, dtype)
    for k, c in enumerate("xyz"):
        points[c] = xyz.reshape(-1, 3)[:, k]
    rgb = color.reshape(-1, 3).astype(np.uint32)
    points["rgb"] = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
    header = pcd_header(["x", "y", "z", "_", "rgb"], [4] * 5, ["F", "F", "F", "F", "F"], w, h, "binary", viewpoint)
    with open(path, "wb") as f:
        f.write(header.encode("ascii") + points.tobytes())


def write_with_pcl(path, frame, labels=None, compressed=True):
    labels = np.zeros(frame.shape, np.uint32) if labels is None else labels.astype(np.uint32)
    _pcd.write_pcd_xyzrgbl(os.fspath(path), frame.xyz, frame.color, labels, compressed=compressed)


@pytest.fixture(scope="module")
def small_pcd(tmp_path_factory, small_frame):
    """``small_frame`` as an organized binary_compressed PCD written by PCL."""
    path = tmp_path_factory.mktemp("pcd") / "small.pcd"
    write_with_pcl(path, small_frame)
    return path


# -- reading -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("compressed", [True, False])
def test_pcl_written_cloud_reads_back_point_for_point(tmp_path, small_frame, compressed):
    labels = np.arange(small_frame.xyz[:, :, 0].size, dtype=np.uint32).reshape(small_frame.shape)
    path = tmp_path / "cloud.pcd"
    write_with_pcl(path, small_frame, labels, compressed)
    assert (b"binary_compressed" if compressed else b"DATA binary\n") in path.read_bytes()[:400]
    cloud = read_pcd(path)
    assert cloud.organized and cloud.points.shape == small_frame.shape
    assert cloud.points.dtype.names == ("x", "y", "z", "rgba", "label")
    np.testing.assert_array_equal(cloud.points["label"], labels)
    frame = Frame.from_pcd(path, small_frame.intrinsics)
    np.testing.assert_array_equal(frame.xyz, small_frame.xyz)  # NaN in the same places, every value exact
    np.testing.assert_array_equal(frame.color, small_frame.color)


def test_hand_written_ascii_pcd_by_the_spec(tmp_path):
    # 3 rows × 4 columns of PointXYZRGBA (rgba an unsigned integer), one NaN point
    k = Intrinsics(4, 3, 3.0, 3.0, 1.5, 1.0)
    xyz = backproject(np.array([[1.0, 1.2, 1.4, 1.6], [1.1, np.nan, 1.3, 1.5], [2.0, 2.1, 2.2, 2.3]], np.float32), k)
    color = np.arange(36, dtype=np.uint8).reshape(3, 4, 3) * 7
    lines = []
    for (v, u), p in np.ndenumerate(xyz[:, :, 0]):
        x, y, z = ("nan" if not np.isfinite(c) else f"{c:.9g}" for c in xyz[v, u])
        r, g, b = (int(c) for c in color[v, u])
        lines.append(f"{x} {y} {z} {(255 << 24) | (r << 16) | (g << 8) | b}")
    path = tmp_path / "hand.pcd"
    path.write_text(pcd_header(["x", "y", "z", "rgba"], [4] * 4, ["F", "F", "F", "U"], 4, 3, "ascii") + "\n".join(lines) + "\n")
    frame = Frame.from_pcd(path)
    np.testing.assert_array_equal(frame.color, color)
    np.testing.assert_allclose(frame.xyz, xyz, rtol=1e-6)
    assert frame.valid.sum() == 11 and not frame.valid[1, 1]
    for name in ("fx", "fy", "cx", "cy"):
        assert getattr(frame.intrinsics, name) == pytest.approx(getattr(k, name), abs=1e-4)
    assert frame.source["intrinsics"] == "fitted" and frame.source["cloud"] == str(path)


def test_hand_written_binary_pointxyzrgb_with_padding(tmp_path, small_frame):
    path = tmp_path / "xyzrgb.pcd"
    write_binary_xyzrgb(path, small_frame.xyz, small_frame.color)
    frame = Frame.from_pcd(path)
    np.testing.assert_array_equal(frame.xyz, small_frame.xyz)
    np.testing.assert_array_equal(frame.color, small_frame.color)
    assert "_" not in read_pcd(path).points.dtype.names


def test_the_camera_is_recovered_from_the_points(tmp_path, small_scene):
    # an off-centre camera with unequal focal lengths, not the scene's own
    true = Intrinsics(320, 240, 301.7, 296.2, 151.3, 127.8)
    xyz = backproject(small_scene.frame().depth, true)
    path = tmp_path / "camera.pcd"
    write_binary_xyzrgb(path, xyz, small_scene.frame().color)
    frame = Frame.from_pcd(path)
    for name in ("fx", "fy", "cx", "cy"):
        assert getattr(frame.intrinsics, name) == pytest.approx(getattr(true, name), abs=1e-3), name
    assert frame.source["pinhole_rms_px"] < 1e-3 and frame.source["pinhole_max_px"] < 1e-2
    fit = fit_pinhole(xyz)
    assert fit.intrinsics.width == 320 and fit.intrinsics.fx == pytest.approx(true.fx, abs=1e-3)


def test_a_viewpoint_moves_the_points_into_the_sensor_frame(tmp_path, small_frame):
    # the cloud stored in a frame where the sensor sits at t, turned by 30° about y (PCL's sensor_origin_/orientation_)
    angle, t = np.radians(30), np.array([0.5, -0.2, 1.0])
    rotation = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    moved = (small_frame.xyz.astype(np.float64) @ rotation.T + t).astype(np.float32)
    path = tmp_path / "posed.pcd"
    quaternion = [np.cos(angle / 2), 0, np.sin(angle / 2), 0]  # w x y z
    write_binary_xyzrgb(path, moved, small_frame.color, " ".join(f"{v:.12g}" for v in [*t, *quaternion]))
    frame = Frame.from_pcd(path)
    np.testing.assert_allclose(frame.xyz, small_frame.xyz, atol=1e-5, equal_nan=True)
    assert frame.intrinsics.fx == pytest.approx(small_frame.intrinsics.fx, abs=1e-2)
    assert frame.source["viewpoint"]["origin"] == pytest.approx(t.tolist())
    # without the viewpoint the same points are not a pinhole projection of their pixels
    write_binary_xyzrgb(path, moved, small_frame.color)
    with pytest.raises(ValueError, match="not a pinhole projection"):
        Frame.from_pcd(path)


# -- refusals ----------------------------------------------------------------------------------------

def test_an_unorganized_cloud_is_refused_with_the_reason(tmp_path, small_frame):
    valid = small_frame.valid
    path = tmp_path / "flat.pcd"
    _pcd.write_pcd_xyzrgbl(str(path), small_frame.xyz[valid][None], small_frame.color[valid][None],
                              np.zeros((1, valid.sum()), np.uint32))
    with pytest.raises(ValueError, match="unorganized cloud.*height 1.*image grid"):
        Frame.from_pcd(path)


def test_open3d_writes_unorganized_pcds_which_are_refused(tmp_path, small_segmentation):
    path = tmp_path / "open3d.pcd"
    assert o3d.t.io.write_point_cloud(str(path), small_segmentation.to_open3d())
    cloud = read_pcd(path)
    assert not cloud.organized and {"x", "y", "z", "rgb"} <= set(cloud.points.dtype.names)
    valid = small_segmentation.frame.valid
    np.testing.assert_array_equal(_pcd_color(cloud.points, "open3d.pcd")[0], small_segmentation.frame.color[valid])
    np.testing.assert_array_equal(cloud.points["z"][0], small_segmentation.frame.xyz[valid][:, 2])
    with pytest.raises(ValueError, match="unorganized"):
        scenecut3d.segment_pointcloud(str(path))


@pytest.mark.parametrize("bend", ["distorted", "world_frame", "shuffled"])
def test_a_cloud_that_is_not_a_pinhole_projection_is_refused(small_frame, bend):
    xyz = small_frame.xyz.astype(np.float64)
    if bend == "distorted":  # radial lens distortion: r -> r (1 + 0.2 r²)
        r2 = (xyz[:, :, 0] ** 2 + xyz[:, :, 1] ** 2) / xyz[:, :, 2] ** 2
        xyz[:, :, :2] *= (1 + 0.2 * r2)[:, :, None]
    elif bend == "world_frame":  # a map frame: tilted 20° about x and moved
        a = np.radians(20)
        xyz = xyz @ np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]).T + [0, 0, 2]
    else:  # points not in pixel order
        xyz = np.random.default_rng(0).permutation(xyz.reshape(-1, 3)).reshape(xyz.shape)
    with pytest.raises(ValueError, match=r"not a pinhole projection.*px \(RMS"):
        Frame.from_points(xyz, small_frame.color)
    if bend == "shuffled":
        with pytest.raises(ValueError, match="pixel order"):
            Frame.from_points(xyz, small_frame.color)
    # given intrinsics are used anyway, with a warning that names the residual (an error if strict)
    with pytest.warns(UserWarning, match="px .RMS"):
        frame = Frame.from_points(xyz, small_frame.color, small_frame.intrinsics)
    assert frame.source["intrinsics"] == "given" and frame.source["pinhole_rms_px"] > MAX_PINHOLE_RESIDUAL_PX
    with pytest.raises(ValueError, match="through the given intrinsics"):
        Frame.from_points(xyz, small_frame.color, small_frame.intrinsics, strict=True)


def test_other_axis_conventions_are_named(small_frame):
    with pytest.raises(ValueError, match="behind the camera.*OpenGL"):
        Frame.from_points(small_frame.xyz * np.float32([1, -1, -1]), small_frame.color)
    with pytest.raises(ValueError, match="x/z falls along the columns.*x right, y down"):
        Frame.from_points(small_frame.xyz * np.float32([-1, 1, 1]), small_frame.color)


def test_bad_clouds_raise_value_errors(tmp_path, small_frame):
    with pytest.raises(ValueError, match="not found"):
        Frame.from_pcd(tmp_path / "missing.pcd")
    (tmp_path / "junk.pcd").write_text("not a point cloud\n")
    with pytest.raises(ValueError, match="junk.pcd' is not a complete PCD file"):
        Frame.from_pcd(tmp_path / "junk.pcd")
    (tmp_path / "bad_header.pcd").write_text("VERSION 0.7\nFIELDS x y\nSIZE 4\n")
    with pytest.raises(ValueError, match="PCL cannot read the header"):
        Frame.from_pcd(tmp_path / "bad_header.pcd")
    for data, body in (("binary", b"\0" * 20), ("binary_compressed", b"\1\0"), ("binary", b"")):
        truncated = tmp_path / f"truncated_{data}.pcd"  # 2×2 points of 16 bytes announced
        truncated.write_bytes(pcd_header(["x", "y", "z", "rgb"], [4] * 4, ["F"] * 4, 2, 2, data).encode() + body)
        with pytest.raises(ValueError, match="not a complete PCD file"):
            Frame.from_pcd(truncated)
    no_colour = tmp_path / "xyz.pcd"
    no_colour.write_text(pcd_header(["x", "y", "z"], [4] * 3, ["F"] * 3, 2, 2, "ascii") + "0 0 1\n1 0 1\n0 1 1\n1 1 1\n")
    with pytest.raises(ValueError, match="no colour.*PointXYZRGB"):
        Frame.from_pcd(no_colour)
    with pytest.raises(ValueError, match="no valid point"):
        Frame.from_points(np.full((4, 4, 3), np.nan, np.float32), np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="H×W×3"):
        Frame.from_points(np.zeros((16, 3), np.float32), np.zeros((16, 3), np.uint8))
    with pytest.raises(ValueError, match="valid points lie in 1 of the columns"):
        Frame.from_points(small_frame.xyz[:, :1], small_frame.color[:, :1])
    with pytest.raises(ValueError, match="intrinsics are 320×240"):
        Frame.from_points(small_frame.xyz[:100], small_frame.color[:100], small_frame.intrinsics)


# -- every input route ---------------------------------------------------------------------------------

def test_segment_pointcloud_takes_a_pcd_path_and_an_xyz_colour_pair(small_pcd, small_frame, small_segmentation):
    k = small_frame.intrinsics
    from_path = scenecut3d.segment_pointcloud(os.fspath(small_pcd), k)
    np.testing.assert_array_equal(from_path.labels, small_segmentation.labels)
    from_pair = scenecut3d.segment_pointcloud((small_frame.xyz, small_frame.color), k)
    np.testing.assert_array_equal(from_pair.labels, small_segmentation.labels)
    fitted = scenecut3d.segment_pointcloud(small_pcd)  # the camera fitted to the points
    assert fitted.frame.intrinsics.fx == pytest.approx(k.fx, abs=1e-3)
    assert fitted.to_dict()["source"]["intrinsics"] == "fitted"


def test_a_colour_depth_pair_is_never_taken_for_points(small_scene):
    color, depth = small_scene.color, small_scene.depth
    frame = scenecut3d.as_frame((color, depth), small_scene.intrinsics)
    assert "intrinsics" not in frame.source  # read as colour and depth
    # float colour with a three-channel "depth" stays a (color, depth) pair, refused for its depth
    with pytest.raises(ValueError, match="depth must be H×W"):
        scenecut3d.as_frame((color / np.float32(255), np.stack([depth] * 3, axis=2)), small_scene.intrinsics)


def test_organized_open3d_clouds_need_their_image_size(small_segmentation, small_frame):
    k = small_frame.intrinsics
    cloud = small_segmentation.to_open3d(organized=True)
    frame = Frame.from_open3d(cloud, k)
    np.testing.assert_array_equal(frame.xyz, small_frame.xyz)
    np.testing.assert_array_equal(frame.color, small_frame.color)
    legacy = cloud.to_legacy()
    np.testing.assert_array_equal(scenecut3d.as_frame(legacy, k).xyz, small_frame.xyz)
    for c in (cloud, legacy):
        with pytest.raises(ValueError, match="keeps no width and height.*pass the intrinsics"):
            Frame.from_open3d(c)
    with pytest.raises(ValueError, match="project_valid_depth_only"):
        Frame.from_open3d(small_segmentation.to_open3d(), k)  # valid points only: not organized


# -- labelled clouds out ---------------------------------------------------------------------------------

def test_labelled_pcd_round_trips_through_pcl_and_open3d(tmp_path, small_segmentation):
    seg = small_segmentation
    path = seg.export(tmp_path / "scene.pcd")
    assert path == tmp_path / "scene.pcd" and os.listdir(tmp_path) == ["scene.pcd"]
    assert b"FIELDS x y z rgba label" in path.read_bytes()[:300] and b"DATA binary_compressed" in path.read_bytes()[:400]
    cloud = read_pcd(path)
    np.testing.assert_array_equal(cloud.points["label"], seg.labels)
    np.testing.assert_array_equal(np.isnan(cloud.points["z"]), ~seg.frame.valid)
    assert (seg.labels[~seg.frame.valid] > 0).any()  # labels kept where the depth is invalid
    back = Frame.from_pcd(path)
    np.testing.assert_array_equal(back.xyz, seg.frame.xyz)
    np.testing.assert_array_equal(back.color, seg.frame.color)
    read = o3d.t.io.read_point_cloud(str(path))
    np.testing.assert_array_equal(read.point.label.numpy().ravel(), seg.labels.ravel())
    np.testing.assert_array_equal(np.isnan(read.point.positions.numpy()[:, 2]), ~seg.frame.valid.ravel())
    np.testing.assert_array_equal(read.point.colors.numpy(), seg.frame.color.reshape(-1, 3))


def test_whole_scene_ply_is_one_file_with_normals_and_labels(tmp_path, small_segmentation):
    seg = small_segmentation
    path = seg.export(tmp_path / "scene.ply")
    assert path.is_file() and os.listdir(tmp_path) == ["scene.ply"]
    header = path.read_bytes()[:600]
    assert b"property float nx" in header and b"property uchar red" in header and b"property int labels" in header
    read = o3d.t.io.read_point_cloud(str(path))
    valid = seg.frame.valid
    assert len(read.point.positions) == valid.sum()
    np.testing.assert_array_equal(read.point.labels.numpy().ravel(), seg.labels[valid])
    np.testing.assert_array_equal(read.point.positions.numpy(), seg.frame.xyz[valid])
    normals = read.point.normals.numpy()
    lengths = np.linalg.norm(normals, axis=1)
    assert (np.isclose(lengths, 1, atol=1e-4) | (lengths == 0)).all() and (lengths > 0).mean() > 0.95
    facing = np.einsum("ij,ij->i", normals, read.point.positions.numpy())
    assert (facing[lengths > 0] <= 1e-3).mean() > 0.99  # they face the camera at the origin


def test_to_open3d_carries_positions_colours_normals_and_labels(small_segmentation):
    seg = small_segmentation
    cloud = seg.to_open3d()
    valid = seg.frame.valid
    assert cloud.point.positions.dtype == o3d.core.float32 and cloud.point.labels.shape == (valid.sum(), 1)
    np.testing.assert_allclose(cloud.point.colors.numpy(), seg.frame.color[valid] / 255, atol=1e-6)
    np.testing.assert_array_equal(cloud.point.labels.numpy().ravel(), seg.labels[valid])
    # PCL's normals where it gives one; the plane's where it gives none on a plane
    pcl_normals, normals = seg.normals[valid], cloud.point.normals.numpy()
    defined = np.isfinite(pcl_normals).all(axis=1)
    np.testing.assert_array_equal(normals[defined], pcl_normals[defined])
    plane = seg.planes[0]
    on_plane = (seg.labels[valid] == plane.id) & ~defined
    assert on_plane.any()
    np.testing.assert_allclose(normals[on_plane], np.broadcast_to(plane.plane[:3], (on_plane.sum(), 3)), atol=1e-6)
    assert (np.linalg.norm(normals, axis=1) > 0).mean() > 0.95
    organized = seg.to_open3d(organized=True)
    assert len(organized.point.positions) == valid.size


def test_suffix_decides_file_or_folder(tmp_path, small_segmentation):
    seg = small_segmentation
    assert seg.export(tmp_path / "x.ply", format="ply").is_file()  # was a folder named x.ply
    files = seg.export(tmp_path / "segments", format="ply")
    assert (tmp_path / "segments").is_dir() and "summary" in files and any(p.suffix == ".ply" for p in files.values())
    files = seg.export(tmp_path / "with_cloud", format="pcd")
    assert files["pcd"].name == "scene.pcd" and read_pcd(files["pcd"]).points.shape == seg.labels.shape
    with pytest.raises(ValueError, match="format 'pcd' does not match"):
        seg.export(tmp_path / "y.ply", format="pcd")
    with pytest.raises(ValueError, match="cannot tell the export format"):
        seg.export(tmp_path / "folder")
    assert not (tmp_path / "y.ply").exists()


def test_per_segment_plys_carry_normals(tmp_path, small_segmentation):
    seg = small_segmentation
    seg.export(tmp_path, format="ply")
    plane = seg.planes[0]
    mesh = o3d.io.read_triangle_mesh(str(tmp_path / f"plane_{plane.id:03d}.ply"))
    assert mesh.has_vertex_normals() and len(mesh.triangles)
    np.testing.assert_allclose(np.asarray(mesh.vertex_normals), np.broadcast_to(plane.plane[:3], (len(mesh.vertices), 3)),
                               atol=1e-3)
    for s in seg.objects:
        header = (tmp_path / f"object_{s.id:03d}.ply").read_bytes()[:500]
        assert b"property float nx" in header


def test_pcd_writes_are_atomic_and_honour_the_umask(tmp_path, small_segmentation, monkeypatch):
    seg = small_segmentation
    with pytest.raises(ValueError, match="does not exist"):
        seg.export(tmp_path / "missing" / "scene.pcd")
    old = os.umask(0o027)
    try:
        path = seg.export(tmp_path / "scene.pcd")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
    before = path.read_bytes()

    def crash(tmp, *args, **kwargs):
        with open(tmp, "wb") as f:
            f.write(b"half a file")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(_pcd, "write_pcd_xyzrgbl", crash)
    with pytest.raises(OSError, match="cannot write scene.pcd.*No space left"):
        seg.export(tmp_path / "scene.pcd")
    assert os.listdir(tmp_path) == ["scene.pcd"] and path.read_bytes() == before


def test_pcl_writer_errors_are_os_errors(tmp_path, small_frame):
    (tmp_path / "dir.pcd").mkdir()
    with pytest.raises(OSError):
        write_with_pcl(tmp_path / "dir.pcd", small_frame)
    labels = np.zeros(small_frame.shape, np.uint32)
    with pytest.raises(ValueError, match="unit quaternion"):
        _pcd.write_pcd_xyzrgbl(str(tmp_path / "q.pcd"), small_frame.xyz, small_frame.color, labels,
                                  orientation=(2.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="labels must have shape"):
        _pcd.write_pcd_xyzrgbl(str(tmp_path / "q.pcd"), small_frame.xyz, small_frame.color, labels[1:])
    assert sorted(os.listdir(tmp_path)) == ["dir.pcd"]


# -- command line ------------------------------------------------------------------------------------

def test_cli_segments_a_cloud_and_writes_its_labelled_pcd(tmp_path, small_pcd, small_segmentation, capsys):
    out = tmp_path / "out"
    assert main(["segment", "--cloud", str(small_pcd), "--intrinsics", str(write_intrinsics(tmp_path, small_segmentation)),
                 "--pcd", "-o", str(out)]) == 0
    assert "wrote pcd" in capsys.readouterr().out
    np.testing.assert_array_equal(read_pcd(out / "scene.pcd").points["label"], small_segmentation.labels)
    with pytest.raises(SystemExit) as exit_info:
        main(["segment", "--cloud", str(small_pcd), "--color", str(small_pcd), "-o", str(out)])
    assert exit_info.value.code == 2 and "not both" in capsys.readouterr().err


def write_intrinsics(folder, seg):
    import json

    path = folder / "k.json"
    path.write_text(json.dumps(seg.frame.intrinsics.to_dict()))
    return path


def test_batch_over_a_folder_of_pcd_files(tmp_path, small_frame, small_scene):
    data = tmp_path / "clouds"
    data.mkdir()
    write_with_pcl(data / "f2.pcd", small_frame)
    write_with_pcl(data / "f10.pcd", small_frame, compressed=False)
    from scenecut3d.datasets.sequences import open_dataset

    frames = open_dataset(data)
    assert [f.name for f in frames] == ["f2", "f10"] and frames[0].intrinsics is None and frames[0].depth_scale == 1.0
    assert frames[0].frame().intrinsics.fx == pytest.approx(small_frame.intrinsics.fx, abs=1e-3)
    assert main(["batch", str(data), "-o", str(tmp_path / "out"), "--max-frames", "1", "--pcd"]) == 0
    assert (tmp_path / "out" / "f2" / "segments.json").is_file()
    # the labelled cloud comes out beside it, and PCL reads back the labels of labels.png
    from scenecut3d.frame import read_image

    cloud = read_pcd(tmp_path / "out" / "f2" / "scene.pcd")
    np.testing.assert_array_equal(cloud.points["label"], read_image(tmp_path / "out" / "f2" / "labels.png"))


def test_world_frame_pcd_carries_the_pose_as_its_viewpoint(tmp_path, small_segmentation):
    from scenecut3d.export import write_outputs

    seg = small_segmentation
    angle = np.radians(40)
    pose = np.eye(4)
    pose[:3, :3] = [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    pose[:3, 3] = [1.0, 2.0, 0.5]
    files = write_outputs(seg, tmp_path / "out", pcd=True, pose=pose, world_frame=True)
    cloud = read_pcd(files["pcd"])
    world = np.stack([cloud.points[c] for c in "xyz"], axis=-1)
    expected = seg.frame.xyz.astype(np.float64) @ pose[:3, :3].T + pose[:3, 3]
    np.testing.assert_allclose(world, expected, atol=1e-5)
    np.testing.assert_allclose(cloud.origin, pose[:3, 3], atol=1e-6)
    np.testing.assert_allclose(cloud.orientation, [np.cos(angle / 2), 0, 0, np.sin(angle / 2)], atol=1e-6)
    back = Frame.from_pcd(files["pcd"])  # moved back into the camera frame by the VIEWPOINT
    np.testing.assert_allclose(back.xyz, seg.frame.xyz, atol=1e-5)
    assert back.intrinsics.fx == pytest.approx(seg.frame.intrinsics.fx, abs=1e-2)
