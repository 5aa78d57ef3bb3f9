import json

import numpy as np
import open3d as o3d
import pytest
from PIL import Image

from scenecut3d import DepthScaleWarning
from scenecut3d.frame import Frame, Intrinsics, as_frame, read_intrinsics

K = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
PLANE = np.array([0.2, -0.3, -1.0])  # tilted plane n·x + d = 0, 1.5 .. 5 m away
PLANE_N = PLANE / np.linalg.norm(PLANE)
PLANE_D = 2.5


def plane_depth(intr=K, n=PLANE_N, d=PLANE_D):
    u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u, dtype=float)], -1)
    return -d / (rays @ n)


def colour(h=480, w=640):
    rng = np.random.default_rng(1)
    return rng.integers(0, 256, (h, w, 3), dtype=np.uint8)


def distance_to_plane(xyz):
    pts = xyz[np.isfinite(xyz[..., 2])]
    return np.abs(pts @ PLANE_N + PLANE_D)


def test_from_arrays_millimetres_lies_on_plane():
    depth = plane_depth()
    assert depth.max() > 3.0  # far pixels must survive: Open3D's default truncation is 3 m
    frame = Frame.from_arrays(colour(), np.round(depth * 1000).astype(np.uint16), K)
    assert frame.xyz.shape == (480, 640, 3) and frame.xyz.dtype == np.float32
    assert frame.valid.all()
    assert distance_to_plane(frame.xyz).max() < 1e-3  # mm quantisation
    np.testing.assert_allclose(frame.depth, depth, atol=6e-4)


def test_zero_depth_is_nan_and_pixels_keep_their_place():
    depth = (plane_depth() * 1000).astype(np.uint16)
    depth[100:120, 200:260] = 0
    frame = Frame.from_arrays(colour(), depth, K)
    assert np.isnan(frame.xyz[100:120, 200:260]).all()
    assert np.isfinite(frame.xyz[99, 200]).all()
    u, v = 400, 300
    z = frame.depth[v, u]
    np.testing.assert_allclose(frame.xyz[v, u], [(u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z], rtol=1e-6)


def test_matches_open3d_organized_backprojection():
    depth = np.round(plane_depth() * 1000).astype(np.uint16)
    rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
        o3d.geometry.Image(colour()), o3d.geometry.Image(depth), depth_scale=1000.0, depth_trunc=1e6,
        convert_rgb_to_intensity=False)
    cloud = o3d.geometry.PointCloud.create_from_rgbd_image(rgbd, K.to_open3d(), project_valid_depth_only=False)
    frame = Frame.from_open3d(rgbd, K.to_open3d())
    np.testing.assert_allclose(frame.xyz.reshape(-1, 3), np.asarray(cloud.points), atol=1e-5)
    np.testing.assert_array_equal(frame.color, colour())


def test_legacy_rgbd_default_intrinsic_is_primesense():
    depth = np.round(plane_depth() * 1000).astype(np.uint16)
    rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
        o3d.geometry.Image(colour()), o3d.geometry.Image(depth), depth_trunc=1e6, convert_rgb_to_intensity=False)
    frame = as_frame(rgbd)
    assert frame.intrinsics == Intrinsics.primesense()
    assert distance_to_plane(frame.xyz).max() < 1e-3


def test_tensor_rgbd_raw_depth_scale_5000():
    depth = np.round(plane_depth() * 5000).clip(0, 65535).astype(np.uint16)
    rgbd = o3d.t.geometry.RGBDImage(o3d.t.geometry.Image(colour()), o3d.t.geometry.Image(depth))
    frame = Frame.from_open3d(rgbd, K, depth_scale=5000)
    assert frame.valid.sum() == (depth > 0).sum()
    assert distance_to_plane(frame.xyz).max() < 5e-4


def test_from_files_png_round_trip(tmp_path):
    depth = np.round(plane_depth() * 1000).astype(np.uint16)
    Image.fromarray(colour()).save(tmp_path / "c.png")
    Image.fromarray(depth).save(tmp_path / "d.png")
    (tmp_path / "k.json").write_text(json.dumps(K.to_dict()))
    frame = Frame.from_files(tmp_path / "c.png", tmp_path / "d.png", tmp_path / "k.json", depth_scale=1000)
    reference = Frame.from_arrays(colour(), depth, K)
    np.testing.assert_array_equal(frame.xyz, reference.xyz)
    np.testing.assert_array_equal(frame.color, reference.color)
    same = as_frame((str(tmp_path / "c.png"), str(tmp_path / "d.png")), str(tmp_path / "k.json"))
    np.testing.assert_array_equal(same.xyz, reference.xyz)


def test_open3d_intrinsic_json(tmp_path):
    path = str(tmp_path / "k.json")
    o3d.io.write_pinhole_camera_intrinsic(path, o3d.camera.PinholeCameraIntrinsic(1280, 720, 900.0, 901.0, 640.5, 360.25))
    assert read_intrinsics(path) == Intrinsics(1280, 720, 900.0, 901.0, 640.5, 360.25)


def test_float_depth_is_metres_and_colour_conversions():
    depth = plane_depth().astype(np.float32)
    grey = np.full((480, 640), 0.5, dtype=np.float32)
    frame = Frame.from_arrays(grey, depth, K)
    assert frame.color.dtype == np.uint8 and (frame.color == 128).all()
    assert distance_to_plane(frame.xyz).max() < 1e-5


@pytest.mark.parametrize(
    "make, error, match",
    [
        (lambda: Frame.from_arrays(colour(), np.zeros((480, 640), np.uint16), K), ValueError, "no valid pixel"),
        (lambda: Frame.from_arrays(colour(), np.full((480, 640), np.nan), K), ValueError, "no valid pixel"),
        (lambda: Frame.from_arrays(colour(), np.ones((480, 641), np.uint16), K), ValueError, "colour is 640×480 but depth is 641×480"),
        (lambda: Frame.from_arrays(colour(240, 320), np.ones((240, 320), np.uint16), K), ValueError, "intrinsics are 640×480"),
        (lambda: Frame.from_arrays(colour(240, 320), np.ones((240, 320), np.uint16)), ValueError, "pass the camera's intrinsics"),
        (lambda: Frame.from_arrays(colour(), np.ones((480, 640, 3), np.uint16), K), ValueError, "depth must be H×W"),
        (lambda: Frame.from_arrays(colour(), np.ones((480, 640), bool), K), TypeError, "depth must be"),
        (lambda: Frame.from_arrays(colour(), -np.ones((480, 640)), K), ValueError, "negative"),
        (lambda: Frame.from_arrays(colour().astype(np.int32), np.ones((480, 640), np.uint16), K), TypeError, "colour must be"),
        (lambda: Frame.from_arrays(np.full((480, 640, 3), np.nan), np.ones((480, 640), np.uint16), K), ValueError, "NaN"),
        (lambda: Frame.from_arrays(colour(), np.ones((480, 640), np.uint16), K, depth_scale=0), ValueError, "depth_scale"),
        (lambda: Intrinsics(640, 480, 0.0, 525.0, 319.5, 239.5), ValueError, "focal lengths must be positive"),
        (lambda: Intrinsics(640, 480, -525.0, 525.0, 319.5, 239.5), ValueError, "focal lengths must be positive"),
        (lambda: Intrinsics(640, 480, 525.0, 525.0, float("nan"), 239.5), ValueError, "cx must be finite"),
        (lambda: Intrinsics(0, 480, 525.0, 525.0, 319.5, 239.5), ValueError, "width"),
        (lambda: read_intrinsics({"width": 640, "height": 480, "fx": 525.0}), ValueError, "missing intrinsics field 'fy'"),
        (lambda: as_frame(42), TypeError, "cannot segment a int"),
    ],
)
def test_bad_input_is_named(make, error, match):
    with pytest.raises(error, match=match):
        make()


def test_unreadable_files_are_value_errors(tmp_path):
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    Image.fromarray(colour()).save(tmp_path / "c.png")
    with pytest.raises(ValueError, match="not found"):
        Frame.from_files(tmp_path / "c.png", tmp_path / "missing.png", K)
    with pytest.raises(ValueError, match="cannot read image"):
        Frame.from_files(tmp_path / "c.png", tmp_path / "broken.png", K)
    (tmp_path / "k.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_intrinsics(tmp_path / "k.json")
    with pytest.raises(ValueError, match="single-channel"):
        Frame.from_files(tmp_path / "c.png", tmp_path / "c.png", K)


# -- metric scale: implausible depth warns, and is refused with strict -------------------------------


def test_depth_scale_warning_is_exported():
    import scenecut3d

    assert issubclass(scenecut3d.DepthScaleWarning, UserWarning)


def sparse_depth():
    depth = np.zeros((480, 640), np.uint16)
    depth[::10, ::10] = 2000  # 1 % valid
    return depth


@pytest.mark.parametrize(("depth", "scale", "needles"), [
    (lambda: np.round(plane_depth() * 1000).astype(np.uint16), 1, ["median valid depth", "1000 (millimetres", "depth_scale="]),
    (lambda: np.round(plane_depth() * 1000).astype(np.uint16), 50000, ["median valid depth", "1000 (millimetres"]),
    (lambda: plane_depth().astype(np.float32), 1000, ["1 (metres", "--depth-scale"]),
    (lambda: np.full((480, 640), 40, np.uint8), None, ["8-bit", "16-bit or float"]),
    (sparse_depth, None, ["1.0% of the pixels have valid depth"]),
])
def test_implausible_depth_warns_and_strict_refuses(depth, scale, needles):
    with pytest.warns(DepthScaleWarning) as caught:
        Frame.from_arrays(colour(), depth(), K, depth_scale=scale)
    assert len(caught) == 1
    for needle in needles:
        assert needle in str(caught[0].message)
    assert caught[0].filename == __file__  # points at the caller
    with pytest.raises(ValueError, match=needles[0].replace("(", r"\(")):
        Frame.from_arrays(colour(), depth(), K, depth_scale=scale, strict=True)


def test_plausible_depth_does_not_warn(recwarn):
    depth = plane_depth()
    Frame.from_arrays(colour(), np.round(depth * 1000).astype(np.uint16), K, strict=True)
    Frame.from_arrays(colour(), np.round(depth * 5000).astype(np.uint16), K, depth_scale=5000, strict=True)
    near = np.full((480, 640), 0.3)
    near[:, :200] = 0  # a near table top with holes
    Frame.from_arrays(colour(), near, K, strict=True)
    assert not recwarn.list


def test_float_depth_with_a_depth_scale_is_divided():
    depth = plane_depth()
    metres = Frame.from_arrays(colour(), depth.astype(np.float32), K)
    millimetres = Frame.from_arrays(colour(), (depth * 1000).astype(np.float32), K, depth_scale=1000)
    np.testing.assert_allclose(millimetres.depth, metres.depth, rtol=1e-6)


def test_from_files_names_the_depth_file(tmp_path):
    Image.fromarray(colour()).save(tmp_path / "c.png")
    Image.fromarray(np.full((480, 640), 40, np.uint8)).save(tmp_path / "d8.png")
    with pytest.warns(DepthScaleWarning, match="d8.png' is 8-bit"):
        Frame.from_files(tmp_path / "c.png", tmp_path / "d8.png", K)
    with pytest.raises(ValueError, match="d8.png' is 8-bit"):
        Frame.from_files(tmp_path / "c.png", tmp_path / "d8.png", K, strict=True)


def open3d_rgbd(depth_m, **options):
    return o3d.geometry.RGBDImage.create_from_color_and_depth(
        o3d.geometry.Image(colour()), o3d.geometry.Image(np.round(depth_m * 1000).astype(np.uint16)), **options)


def test_open3d_defaults_warn_naming_the_fix():
    rgbd = open3d_rgbd(plane_depth() * 1.25)  # depth_trunc=3.0, convert_rgb_to_intensity=True
    assert (np.asarray(rgbd.depth) == 0).mean() > 0.5  # a room's far half is gone
    with pytest.warns(DepthScaleWarning) as caught:
        frame = Frame.from_open3d(rgbd, K.to_open3d())
    message = str(caught[0].message)
    assert "depth_trunc=float('inf')" in message and "convert_rgb_to_intensity=False" in message
    assert frame.valid.mean() < 0.5
    with pytest.raises(ValueError, match="depth_trunc"):
        Frame.from_open3d(rgbd, K.to_open3d(), strict=True)


def test_open3d_without_truncation_or_with_a_near_scene_does_not_warn(recwarn):
    full = Frame.from_open3d(open3d_rgbd(plane_depth(), depth_trunc=float("inf"), convert_rgb_to_intensity=False),
                             K.to_open3d(), strict=True)
    assert full.valid.all()
    near = plane_depth() * (2.5 / plane_depth().max())  # everything nearer than 3 m: nothing truncated
    near[:, :320] = 0
    Frame.from_open3d(open3d_rgbd(near, convert_rgb_to_intensity=False), K.to_open3d(), strict=True)
    assert not recwarn.list


# -- intrinsics layouts --------------------------------------------------------------------------------


def test_open3d_pinhole_camera_parameters_json(tmp_path):
    params = o3d.camera.PinholeCameraParameters()
    params.intrinsic = o3d.camera.PinholeCameraIntrinsic(1280, 720, 900.0, 901.0, 640.5, 360.25)
    params.extrinsic = np.eye(4)
    o3d.io.write_pinhole_camera_parameters(str(tmp_path / "params.json"), params)
    assert "extrinsic" in json.loads((tmp_path / "params.json").read_text())
    assert read_intrinsics(tmp_path / "params.json") == Intrinsics(1280, 720, 900.0, 901.0, 640.5, 360.25)


@pytest.mark.parametrize("key", ["K", "k"])
def test_ros_camera_info(key):
    info = {"width": 640, "height": 480, key: [525.0, 0, 319.5, 0, 525.0, 239.5, 0, 0, 1], "D": [0.0] * 5}
    assert read_intrinsics(info) == K


@pytest.mark.parametrize("matrix", [K.matrix, K.matrix.tolist()])
def test_bare_camera_matrix_takes_the_image_size(matrix):
    depth = np.round(plane_depth() * 1000).astype(np.uint16)
    np.testing.assert_array_equal(as_frame((colour(), depth), matrix).xyz, Frame.from_arrays(colour(), depth, K).xyz)


@pytest.mark.parametrize(("make", "match"), [
    (lambda: read_intrinsics({"width": 640, "height": 480, "K": [525.0, 1.0, 319.5, 0, 525.0, 239.5, 0, 0, 1]}), "no skew"),
    (lambda: read_intrinsics({"width": 640, "height": 480, "intrinsic_matrix": K.matrix.ravel().tolist()}),
     "column-major"),  # row-major numbers where Open3D writes column-major
    (lambda: read_intrinsics({"height": 480, "K": K.matrix.ravel().tolist()}), "missing intrinsics field 'width'"),
    (lambda: Frame.from_arrays(colour(), np.ones((480, 641), np.uint16), K), "registered to colour"),
])
def test_bad_camera_matrices_and_unregistered_depth(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_all_finite_is_isfinite_all_over_the_last_axis():
    from scenecut3d.frame import all_finite

    rng = np.random.default_rng(3)
    for shape in ((7, 9, 3), (50, 3), (3,)):
        values = rng.normal(size=shape).astype(np.float32)
        bad = rng.random(shape) < 0.2
        values[bad] = rng.choice([np.nan, np.inf, -np.inf], size=int(bad.sum()))
        expected = np.isfinite(values).all(axis=-1)
        np.testing.assert_array_equal(all_finite(values), expected)
        if values.ndim > 1:
            assert expected.any() and not expected.all()  # both kinds of row are checked


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int32, np.uint8, np.int64, bool])
@pytest.mark.parametrize("channels", [None, 1, 3, 5])
def test_upsample_repeats_every_pixel_k_times(dtype, channels):
    from scenecut3d.frame import upsample

    rng = np.random.default_rng(7)
    shape = (9, 11) if channels is None else (9, 11, channels)
    image = (rng.normal(size=shape) * 100).astype(dtype)
    if np.issubdtype(np.dtype(dtype), np.floating):
        image[rng.random(shape) < 0.1] = np.nan
    for k, full in ((2, (17, 21)), (3, (27, 33)), (4, (33, 41))):
        for layout in (image, image[::-1], np.asfortranarray(image)):
            out = upsample(layout, k, full)
            assert out.dtype == image.dtype and out.shape == full + shape[2:]
            rows, cols = np.arange(full[0]) // k, np.arange(full[1]) // k
            np.testing.assert_array_equal(out, layout[rows[:, None], cols[None, :]])
