"""scenecut3d.geometry and the native core it wraps, on frames ray-cast from known geometry."""

from __future__ import annotations

import numpy as np
import pytest

from scenecut3d import _native, _pcl_methods
from scenecut3d import geometry as g
from scenecut3d.frame import Frame, Intrinsics

H, W, F, CX, CY = 480, 640, 525.0, 319.5, 239.5


# -- synthetic frames ------------------------------------------------------------------------------


def render(planes=(), spheres=(), h=H, w=W):
    """Ray-cast camera-frame primitives through the integer pixel centres of the PrimeSense camera.

    ``planes``: (n, d) with n·x + d = 0; ``spheres``: (centre, radius). Returns the float32 depth
    (0 where nothing is hit) and the index of the primitive seen at every pixel (-1: none).
    """
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = np.stack([(u - CX) / F, (v - CY) / F, np.ones((h, w))], -1)  # z = 1: the ray parameter is the depth
    best, ident = np.full((h, w), np.inf), np.full((h, w), -1)

    def keep(t, k):
        t = np.where(np.isfinite(t) & (t > 1e-9), t, np.inf)
        closer = t < best
        best[closer], ident[closer] = t[closer], k

    with np.errstate(divide="ignore", invalid="ignore"):
        for k, (n, d) in enumerate(planes):
            keep(-d / (rays @ np.asarray(n, float)), k)
        for k, (c, r) in enumerate(spheres, start=len(planes)):
            c = np.asarray(c, float)
            a, b = (rays * rays).sum(-1), -2 * (rays @ c)
            disc = b * b - 4 * a * (c @ c - r * r)
            keep(np.where(disc >= 0, (-b - np.sqrt(disc)) / (2 * a), np.inf), k)
    return np.where(np.isfinite(best), best, 0).astype(np.float32), ident


def frame_of(depth, color=None) -> Frame:
    if color is None:
        color = np.full(depth.shape + (3,), 128, np.uint8)
    h, w = depth.shape
    return Frame.from_arrays(color, depth, Intrinsics(w, h, F, F, CX, CY), depth_scale=1.0)


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


TILTED_N = unit([0.2, -0.5, -1.0])  # faces the camera: n·x + 2 = 0 has the origin on its positive side
TILTED_D = 2.0


@pytest.fixture(scope="module")
def plane_frame():
    depth, _ = render(planes=[(TILTED_N, TILTED_D)])
    return frame_of(depth)


@pytest.fixture(scope="module")
def sphere_scene():
    centre, radius = np.array([0.1, -0.05, 2.0]), 0.5
    depth, ident = render(spheres=[(centre, radius)])
    return frame_of(depth), centre, radius


def angles_deg(normals, reference):
    return np.degrees(np.arccos(np.clip((normals * reference).sum(-1), -1.0, 1.0)))


# -- normals ---------------------------------------------------------------------------------------


def test_plane_normals_within_a_degree(plane_frame):
    normals, curvature = g.estimate_normals(plane_frame)
    assert normals.shape == (H, W, 3) and normals.dtype == np.float32
    assert curvature.shape == (H, W) and curvature.dtype == np.float32
    ok = np.isfinite(normals).all(-1)
    assert ok.mean() > 0.8
    assert np.percentile(angles_deg(normals[ok], TILTED_N), 99.9) < 1.0
    assert np.allclose(np.linalg.norm(normals[ok], axis=-1), 1, atol=1e-4)
    # Facing the camera, and undefined on the smoothing_size-pixel border.
    assert ((normals[ok] * plane_frame.xyz[ok]).sum(-1) < 0).all()
    assert np.isnan(normals[:10]).all() and np.isnan(normals[:, -10:]).all()
    # Curvature: defined wherever the normal is, ~0 on a plane.
    assert np.array_equal(np.isfinite(curvature), ok)
    assert np.median(curvature[ok]) < 1e-4 and np.percentile(curvature[ok], 90) < 1e-3  # PCL's float32 round-off


def test_frame_and_array_inputs_agree(plane_frame):
    a = g.estimate_normals(plane_frame)
    b = g.estimate_normals(plane_frame.xyz.astype(np.float64))  # float64 is converted
    c = _native.integral_normals(plane_frame.xyz)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    for x, y in zip(a, c):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("method", g.NORMAL_METHODS)
def test_normals_on_several_threads_are_the_same(sphere_scene, method):
    """Each thread's band of rows gets PCL's normals of the whole cloud's integral images: bit for bit
    those of one thread, for any number of bands, any window and with holes and the border."""
    frame, _, _ = sphere_scene
    xyz = frame.xyz.copy()
    xyz[np.random.default_rng(1).random(xyz.shape[:2]) < 0.05] = np.nan
    for smoothing_size in (4.0, 10.0, 25.5):
        one = g.estimate_normals(xyz, smoothing_size=smoothing_size, method=method)
        assert np.isfinite(one[0]).any()
        for threads in (2, 3, 7):
            several = g.estimate_normals(xyz, smoothing_size=smoothing_size, method=method, threads=threads)
            for a, b in zip(one, several):
                np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("rows", [21, 22, 23])  # an interior of 1, 2 and 3 rows: fewer bands than threads
def test_normals_of_a_few_rows_on_more_threads_than_rows(rows):
    xyz = np.zeros((rows, 40, 3), np.float32)  # a slanted plane
    xyz[..., 0], xyz[..., 1], xyz[..., 2] = np.arange(40) * 0.01, np.arange(rows)[:, None] * 0.01, 1.0 + np.arange(40) * 0.002
    one = g.estimate_normals(xyz)
    for a, b in zip(one, g.estimate_normals(xyz, threads=8)):
        np.testing.assert_array_equal(a, b)
    assert np.isfinite(one[0]).all(-1).sum() == (rows - 20) * 20  # the interior, 10 px from every border


def test_normal_threads_are_checked():
    xyz = np.ones((30, 30, 3), np.float32)
    with pytest.raises(ValueError, match="threads"):
        g.estimate_normals(xyz, threads=0)
    with pytest.raises(TypeError, match="threads"):
        g.estimate_normals(xyz, threads=2.0)
    with pytest.raises(ValueError, match=r"threads must be in \[1, 64\], got 65"):
        _native.integral_normals(xyz, 0.02, 10.0, "covariance", 65)


@pytest.mark.parametrize("method", ["average_3d_gradient", "simple_3d_gradient", "average_depth_change"])
def test_other_methods(plane_frame, method):
    normals, curvature = g.estimate_normals(plane_frame, method=method)
    ok = np.isfinite(normals).all(-1)
    assert ok.mean() > 0.8
    assert ((normals[ok] * plane_frame.xyz[ok]).sum(-1) < 0).all()
    assert np.isnan(curvature).all()  # only the covariance method computes one
    if method != "average_depth_change":  # that one only looks at depth differences: biased on slanted planes
        assert np.percentile(angles_deg(normals[ok], TILTED_N), 99) < 1.0


def test_sphere_normals_are_radial(sphere_scene, plane_frame):
    frame, centre, radius = sphere_scene
    normals, curvature = g.estimate_normals(frame)
    ok = np.isfinite(normals).all(-1)
    assert ok.sum() > 20000
    radial = (frame.xyz[ok] - centre) / radius
    err = angles_deg(normals[ok], radial)
    assert np.median(err) < 1.0 and np.percentile(err, 95) < 3.0
    # A sphere is curved everywhere, more than the plane.
    plane_curvature = g.estimate_normals(plane_frame)[1]
    assert np.median(curvature[ok]) > 5 * np.nanmedian(plane_curvature)


def test_holes_and_far_points_have_no_normal(plane_frame):
    xyz = plane_frame.xyz.copy()
    xyz[200:220, 300:330] = np.nan
    xyz[100, 100, 0] = np.nan  # one non-finite coordinate invalidates the point
    normals, _ = g.estimate_normals(xyz)
    assert np.isnan(normals[200:220, 300:330]).all() and np.isnan(normals[100, 100]).all()
    # Millimetres instead of metres: PCL's depth-dependent window would leave its integral image.
    normals_mm, curvature_mm = g.estimate_normals(plane_frame.xyz * 1000)
    assert np.isnan(normals_mm).all() and np.isnan(curvature_mm).all()


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (2, 2), (5, 5), (21, 21), (22, 40)])
def test_tiny_images(shape):
    xyz = np.zeros(shape + (3,), np.float32)
    xyz[..., 2] = 1.0
    normals, curvature = g.estimate_normals(xyz)
    assert normals.shape == shape + (3,) and curvature.shape == shape
    if min(shape) < 21:  # no pixel 10 pixels away from every border
        assert np.isnan(normals).all()
    edges = g.organized_edges(xyz, np.zeros(shape + (3,), np.uint8), np.nan_to_num(normals))
    assert edges.shape == shape


def test_all_invalid_frame():
    xyz = np.full((60, 80, 3), np.nan, np.float32)
    normals, curvature = g.estimate_normals(xyz)
    assert np.isnan(normals).all() and np.isnan(curvature).all()
    assert (g.organized_edges(xyz, edge_types=g.EDGE_ALL & ~g.EDGE_RGB_CANNY) == 0).all()


# -- region moments --------------------------------------------------------------------------------


def reference_moments(xyz, normals, colors, labels, n_regions):
    x = xyz.reshape(-1, 3).astype(np.float64)
    nrm = normals.reshape(-1, 3).astype(np.float64)
    c = colors.reshape(-1, 3).astype(np.float64)
    lab = labels.ravel()
    valid = (lab >= 0) & np.isfinite(x).all(1)
    valid_n = valid & np.isfinite(nrm).all(1)
    out = {}
    for key, mask, data in (("x", valid, x), ("n", valid_n, nrm)):
        out["count" if key == "x" else "count_n"] = np.bincount(lab[mask], minlength=n_regions)
        s = np.zeros((n_regions, 3))
        np.add.at(s, lab[mask], data[mask])
        ss = np.zeros((n_regions, 3, 3))
        np.add.at(ss, lab[mask], data[mask][:, :, None] * data[mask][:, None, :])
        out[f"sum_{key}"], out[f"sum_{key}{key}"] = s, ss
    out["sum_c"], out["sum_cc"] = np.zeros((n_regions, 3)), np.zeros((n_regions, 3))
    np.add.at(out["sum_c"], lab[valid], c[valid])
    np.add.at(out["sum_cc"], lab[valid], c[valid] ** 2)
    out["sum_z3"] = np.bincount(lab[valid], weights=x[valid, 2] ** 3, minlength=n_regions)
    v, u = np.divmod(np.flatnonzero(valid), labels.shape[1])
    out["sum_image"] = np.stack([np.bincount(lab[valid], weights=w, minlength=n_regions)
                                 for w in (u, v, u * u, u * v, v * v)], axis=1).astype(np.float64)
    return out


@pytest.fixture(scope="module")
def moment_inputs(sphere_scene):
    frame, _, _ = sphere_scene
    rng = np.random.default_rng(0)
    xyz = frame.xyz.copy()
    xyz[rng.random((H, W)) < 0.05] = np.nan  # holes (the sphere's background is invalid too)
    xyz[5, 5, 1] = np.inf
    normals, _ = g.estimate_normals(frame)
    colors = rng.random((H, W, 3)).astype(np.float32)
    n_regions = 50  # labels 0..46: regions 47..49 stay empty
    labels = rng.integers(-1, 47, size=(H, W)).astype(np.int32)
    return xyz, normals, colors, labels, n_regions


def test_region_moments_match_numpy(moment_inputs):
    xyz, normals, colors, labels, n_regions = moment_inputs
    m = g.region_moments(xyz, normals, colors, labels, n_regions)
    ref = reference_moments(xyz, normals, colors, labels, n_regions)
    assert m.n_regions == len(m) == n_regions
    assert m.count.dtype == np.int64 and m.count_n.dtype == np.int64
    np.testing.assert_array_equal(m.count, ref["count"])
    np.testing.assert_array_equal(m.count_n, ref["count_n"])
    assert (m.count[47:] == 0).all() and (m.sum_xx[47:] == 0).all()
    assert (m.count_n <= m.count).all() and (m.count_n < m.count).any()
    for key in ("sum_x", "sum_xx", "sum_n", "sum_nn", "sum_c", "sum_cc", "sum_z3", "sum_image"):
        got = getattr(m, key)
        assert got.dtype == np.float64 and got.shape == ref[key].shape
        np.testing.assert_allclose(got, ref[key], rtol=1e-9, atol=1e-9, err_msg=key)
    np.testing.assert_array_equal(m.sum_xx, m.sum_xx.transpose(0, 2, 1))
    # The native function returns the same sums as a dict.
    raw = _native.region_moments(xyz, normals, colors, labels, n_regions)
    assert set(raw) == {"count", "sum_x", "sum_xx", "count_n", "sum_n", "sum_nn", "sum_c", "sum_cc", "sum_z3", "sum_image"}
    np.testing.assert_array_equal(raw["sum_xx"], m.sum_xx)


def test_region_moments_wide_labels_and_edge_cases(moment_inputs):
    xyz, normals, colors, labels, n_regions = moment_inputs
    a = g.region_moments(xyz, normals, colors, labels.astype(np.int64), n_regions)
    b = g.region_moments(xyz, normals, colors, labels, n_regions)
    np.testing.assert_array_equal(a.sum_x, b.sum_x)
    empty = g.region_moments(xyz, normals, colors, np.full((H, W), -1, np.int32), 0)
    assert empty.n_regions == 0 and empty.sum_xx.shape == (0, 3, 3)
    # A label that would wrap into range when narrowed to int32 is refused.
    wide = labels.astype(np.int64)
    wide[0, 0] = 2**32
    with pytest.raises(ValueError, match="labels"):
        g.region_moments(xyz, normals, colors, wide, n_regions)


def raster_order_sums(xyz, normals, colors, labels, n_regions):
    """Every sum of :func:`region_moments` as a pixel-by-pixel pass forms it: float64 terms added to
    their region's sum in raster order (``np.add.at`` and ``np.bincount`` add in index order)."""
    lab = labels.ravel()
    x = xyz.reshape(-1, 3).astype(np.float64)
    point = (lab >= 0) & np.isfinite(x).all(axis=1)
    nrm = normals.reshape(-1, 3).astype(np.float64)
    with_normal = point & np.isfinite(nrm).all(axis=1)
    c = colors.reshape(-1, 3).astype(np.float64)
    v, u = (a.astype(np.float64) for a in np.divmod(np.arange(lab.size), labels.shape[1]))

    def add(terms, mask):
        out = np.zeros((n_regions,) + terms.shape[1:])
        np.add.at(out, lab[mask], terms[mask])
        return out

    def outer(a):
        return a[:, :, None] * a[:, None, :]

    return {"count": np.bincount(lab[point], minlength=n_regions), "count_n": np.bincount(lab[with_normal], minlength=n_regions),
            "sum_x": add(x, point), "sum_xx": add(outer(x), point), "sum_n": add(nrm, with_normal), "sum_nn": add(outer(nrm), with_normal),
            "sum_c": add(c, point), "sum_cc": add(c * c, point), "sum_z3": add(x[:, 2] * x[:, 2] * x[:, 2], point),
            "sum_image": add(np.stack([u, v, u * u, u * v, v * v], axis=1), point)}


@pytest.mark.parametrize("run", [1, 7, 640])
def test_region_moments_are_the_raster_order_sums_bit_for_bit(moment_inputs, run):
    # Its float64 sums are those of adding pixel after pixel to the region's sums in raster order
    # (labels in runs of 1 and 7 pixels and whole rows; a pass summing in another order fails here).
    xyz, normals, colors, _, n_regions = moment_inputs
    rng = np.random.default_rng(run)
    labels = np.repeat(rng.integers(-1, 9, size=(H, -(-W // run))), run, axis=1)[:, :W].astype(np.int32)
    labels[rng.random((H, W)) < 0.01] = 3  # runs broken by single pixels
    normals = normals.copy()
    normals[rng.random((H, W)) < 0.05] = np.nan
    m = _native.region_moments(xyz, normals, colors, labels, n_regions)
    ref = raster_order_sums(xyz, normals, colors, labels, n_regions)
    for key, value in ref.items():
        np.testing.assert_array_equal(m[key].reshape(value.shape), value, err_msg=key)
    assert (m["count"][:9] > 0).all() and (m["count_n"] < m["count"])[:9].all()


def test_take_and_sum_groups(moment_inputs):
    xyz, normals, colors, labels, n_regions = moment_inputs
    m = g.region_moments(xyz, normals, colors, labels, n_regions)
    group = np.arange(n_regions) % 4 - 1  # groups -1 (dropped), 0, 1, 2
    merged = m.sum_groups(group, 3)
    relabelled = np.where(labels >= 0, group[np.maximum(labels, 0)], -1).astype(np.int32)
    direct = g.region_moments(xyz, normals, colors, relabelled, 3)
    assert merged.n_regions == 3
    np.testing.assert_array_equal(merged.count, direct.count)
    np.testing.assert_array_equal(merged.count_n, direct.count_n)
    for key in ("sum_x", "sum_xx", "sum_n", "sum_nn", "sum_c", "sum_cc"):
        np.testing.assert_allclose(getattr(merged, key), getattr(direct, key), rtol=1e-9, err_msg=key)
    rows = m.take([3, 1, 3])
    assert rows.n_regions == 3 and np.array_equal(rows.count, m.count[[3, 1, 3]])
    assert m.take(slice(10, 20)).n_regions == 10
    assert m.take(np.arange(n_regions) < 5).n_regions == 5
    with pytest.raises(ValueError):
        m.sum_groups(np.full(n_regions, 3), 3)
    with pytest.raises(ValueError):
        m.sum_groups(np.zeros(n_regions - 1, int), 3)
    with pytest.raises(TypeError):
        m.sum_groups(np.zeros(n_regions), 3)
    with pytest.raises(IndexError):
        m.take([n_regions])


def test_fit_planes_recovers_planes():
    planes = [(unit([0.0, -1.0, -0.3]), 1.0), (unit([0.5, 0.1, -1.0]), 3.0)]
    depth, ident = render(planes=planes)
    frame = frame_of(depth)
    normals, _ = g.estimate_normals(frame)
    colors = np.zeros((H, W, 3), np.float32)
    labels = ident.astype(np.int32).copy()
    labels[:2, :2] = 2  # region 2: 4 collinear-ish pixels... and region 3: 2 pixels
    labels[-1, :2] = 3
    m = g.region_moments(frame, normals, colors, labels, 5)
    n, d, rms = m.fit_planes()
    assert n.shape == (5, 3) and d.shape == (5,) and rms.shape == (5,)
    for k, (n_true, d_true) in enumerate(planes):
        assert angles_deg(n[k], n_true) < 0.01
        assert abs(d[k] - d_true) < 1e-4 and rms[k] < 1e-4
    assert np.isfinite(n[2]).all()  # 4 points are enough
    assert np.isnan(n[3]).all() and np.isnan(d[3]) and np.isnan(rms[3])  # 2 points are not
    assert np.isnan(n[4]).all()  # empty
    assert (d[:3] >= 0).all()
    np.testing.assert_allclose(np.linalg.norm(n[:3], axis=1), 1)

    # Gaussian noise along the normal: the RMS distance is its standard deviation.
    rng = np.random.default_rng(1)
    sigma = 0.005
    noisy = frame.xyz + (rng.normal(0, sigma, (H, W, 1)) * planes[0][0]).astype(np.float32)
    n, d, rms = g.region_moments(noisy, normals, colors, labels, 5).fit_planes()
    assert angles_deg(n[0], planes[0][0]) < 0.2 and rms[0] == pytest.approx(sigma, rel=0.02)
    # A plane seen from its back side is reported facing the camera.
    flipped = g.region_moments(-frame.xyz, normals, colors, labels, 5).fit_planes()
    assert (flipped[1][:2] >= 0).all()


# -- edges -----------------------------------------------------------------------------------------


def step_depth(near_left=True):
    depth = np.full((H, W), 2.0, np.float32)
    if near_left:
        depth[:, :320] = 1.5
    else:
        depth[:, 320:] = 1.5
    return depth


def test_constants():
    assert (g.EDGE_NAN_BOUNDARY, g.EDGE_OCCLUDING, g.EDGE_OCCLUDED, g.EDGE_HIGH_CURVATURE, g.EDGE_RGB_CANNY) == (1, 2, 4, 8, 16)
    assert g.EDGE_ALL == 31
    # geometry states them without loading the native module that runs PCL's edge detection
    names = ("EDGE_NAN_BOUNDARY", "EDGE_OCCLUDING", "EDGE_OCCLUDED", "EDGE_HIGH_CURVATURE", "EDGE_RGB_CANNY", "EDGE_ALL")
    assert [getattr(g, name) for name in names] == [getattr(_pcl_methods, name) for name in names]


@pytest.mark.parametrize("near_left", [True, False])
def test_depth_step_edges(near_left):
    frame = frame_of(step_depth(near_left))
    edges = g.organized_edges(frame, edge_types=g.EDGE_OCCLUDING | g.EDGE_OCCLUDED)
    assert edges.dtype == np.uint8 and edges.shape == (H, W)
    near_col, far_col = (319, 320) if near_left else (320, 319)
    rows = np.arange(1, H - 1)  # PCL skips the one-pixel image border
    assert (edges[rows, near_col] == g.EDGE_OCCLUDING).all()
    assert (edges[rows, far_col] == g.EDGE_OCCLUDED).all()
    expected = np.zeros((H, W), np.uint8)
    expected[rows, near_col], expected[rows, far_col] = g.EDGE_OCCLUDING, g.EDGE_OCCLUDED
    np.testing.assert_array_equal(edges, expected)
    # All edge types on a uniformly grey, fronto-parallel step: the same depth edges, and the
    # high-curvature detector may only fire next to the step.
    full = g.organized_edges(frame)
    np.testing.assert_array_equal(full & (g.EDGE_OCCLUDING | g.EDGE_OCCLUDED), expected)
    assert not (full & g.EDGE_RGB_CANNY).any()
    assert not (full[:, :300] & g.EDGE_HIGH_CURVATURE).any() and not (full[:, 340:] & g.EDGE_HIGH_CURVATURE).any()


def test_nan_boundary_and_search_across_holes():
    depth = np.full((H, W), 2.0, np.float32)
    depth[:, 400:] = 0  # nothing on the right
    depth[:, 200:210] = 0  # a 10-pixel gap with the same surface across it
    edges = g.organized_edges(frame_of(depth), edge_types=g.EDGE_NAN_BOUNDARY | g.EDGE_OCCLUDING | g.EDGE_OCCLUDED)
    rows = np.arange(1, H - 1)
    assert (edges[rows, 399] == g.EDGE_NAN_BOUNDARY).all()
    assert not edges[:, 195:215].any()  # same depth across the gap: no edge
    # Across the gap the far side is found (max_search_neighbors=50 > 10) and a depth jump is an edge.
    depth[:, 210:400] = 3.0
    edges = g.organized_edges(frame_of(depth), edge_types=g.EDGE_OCCLUDING | g.EDGE_OCCLUDED)
    assert (edges[rows, 199] == g.EDGE_OCCLUDING).all() and (edges[rows, 210] == g.EDGE_OCCLUDED).all()
    edges = g.organized_edges(frame_of(depth), edge_types=g.EDGE_OCCLUDING | g.EDGE_OCCLUDED, max_search_neighbors=5)
    assert not edges[:, 199].any()


def test_rgb_canny_edges():
    color = np.zeros((H, W, 3), np.uint8)
    color[:, 320:] = 200
    frame = frame_of(np.full((H, W), 2.0, np.float32), color)
    edges = g.organized_edges(frame, edge_types=g.EDGE_RGB_CANNY)
    cols = np.nonzero(edges.any(0))[0]
    assert edges.any() and cols.min() >= 316 and cols.max() <= 323
    assert np.isin(np.unique(edges), [0, g.EDGE_RGB_CANNY]).all()
    assert not g.organized_edges(frame, edge_types=g.EDGE_RGB_CANNY, rgb_canny_low=1000, rgb_canny_high=2000).any()
    with pytest.raises(ValueError, match="colour"):
        g.organized_edges(frame.xyz, edge_types=g.EDGE_RGB_CANNY)


def test_high_curvature_edges_at_a_crease():
    # A ridge pointing at the camera: z = 2√2 − |x|, the two planes meet along the centre column.
    depth, _ = render(planes=[(unit([-1.0, 0.0, -1.0]), 2.0), (unit([1.0, 0.0, -1.0]), 2.0)])
    frame = frame_of(depth)
    normals, _ = g.estimate_normals(frame)
    edges = g.organized_edges(frame, normals=normals, edge_types=g.EDGE_HIGH_CURVATURE)
    cols = np.nonzero(edges.any(0))[0]
    assert edges.any() and np.abs(cols - 319.5).max() < 15
    assert np.isin(np.unique(edges), [0, g.EDGE_HIGH_CURVATURE]).all()


# -- validation ------------------------------------------------------------------------------------

GOOD_XYZ = np.zeros((8, 9, 3), np.float32)
GOOD_N = np.zeros((8, 9, 3), np.float32)
GOOD_C = np.zeros((8, 9, 3), np.float32)
GOOD_L = np.zeros((8, 9), np.int32)
GOOD_RGB = np.zeros((8, 9, 3), np.uint8)


@pytest.mark.parametrize(
    "call, error",
    [
        # integral_normals
        (lambda: _native.integral_normals(GOOD_XYZ.astype(np.float64)), TypeError),
        (lambda: _native.integral_normals(GOOD_XYZ.astype(np.int32)), TypeError),
        (lambda: _native.integral_normals(GOOD_XYZ.tolist()), TypeError),
        (lambda: _native.integral_normals(GOOD_XYZ[..., :2]), ValueError),
        (lambda: _native.integral_normals(GOOD_XYZ[0]), ValueError),
        (lambda: _native.integral_normals(GOOD_XYZ[None]), ValueError),
        (lambda: _native.integral_normals(np.zeros((0, 5, 3), np.float32)), ValueError),
        (lambda: _native.integral_normals(GOOD_XYZ, method="nope"), ValueError),
        (lambda: _native.integral_normals(GOOD_XYZ, normal_smoothing_size=0.0), ValueError),
        (lambda: _native.integral_normals(GOOD_XYZ, max_depth_change_factor=float("nan")), ValueError),
        # region_moments
        (lambda: _native.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L.astype(np.int64), 1), TypeError),
        (lambda: _native.region_moments(GOOD_XYZ, GOOD_N, GOOD_C.astype(np.uint8), GOOD_L, 1), TypeError),
        (lambda: _native.region_moments(GOOD_XYZ, GOOD_N[:, :-1], GOOD_C, GOOD_L, 1), ValueError),
        (lambda: _native.region_moments(GOOD_XYZ, GOOD_N, GOOD_C[:-1], GOOD_L, 1), ValueError),
        (lambda: _native.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L[:, :, None], 1), ValueError),
        (lambda: _native.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L.T, 1), ValueError),
        (lambda: _native.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L, 0), ValueError),
        (lambda: _native.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L - 2, 5), ValueError),
        (lambda: _native.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L, -1), ValueError),
        (lambda: _native.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L, 1.5), TypeError),
        # organized_edges
        (lambda: _pcl_methods.organized_edges(GOOD_XYZ, GOOD_RGB.astype(np.float32), GOOD_N), TypeError),
        (lambda: _pcl_methods.organized_edges(GOOD_XYZ, GOOD_RGB[:4], GOOD_N), ValueError),
        (lambda: _pcl_methods.organized_edges(GOOD_XYZ, GOOD_RGB, GOOD_N[:, :4]), ValueError),
        (lambda: _pcl_methods.organized_edges(GOOD_XYZ, GOOD_RGB, GOOD_N, edge_types=32), ValueError),
        (lambda: _pcl_methods.organized_edges(GOOD_XYZ, GOOD_RGB, GOOD_N, depth_discontinuity=-1.0), ValueError),
        (lambda: _pcl_methods.organized_edges(GOOD_XYZ, GOOD_RGB, GOOD_N, max_search_neighbors=-1), ValueError),
        (lambda: _pcl_methods.organized_edges(GOOD_XYZ, GOOD_RGB, GOOD_N, rgb_canny_low=float("inf")), ValueError),
        (lambda: _pcl_methods.organized_edges(GOOD_XYZ, None, GOOD_N), TypeError),
        # the Python wrappers
        (lambda: g.estimate_normals(GOOD_XYZ.astype(np.int32)), TypeError),
        (lambda: g.estimate_normals(GOOD_XYZ.astype(complex)), TypeError),
        (lambda: g.estimate_normals(GOOD_XYZ[..., 0]), ValueError),
        (lambda: g.estimate_normals(GOOD_XYZ, method="fast"), ValueError),
        (lambda: g.estimate_normals(GOOD_XYZ, method=3), TypeError),
        (lambda: g.estimate_normals(GOOD_XYZ, smoothing_size=-1), ValueError),
        (lambda: g.estimate_normals(GOOD_XYZ, smoothing_size="10"), TypeError),
        (lambda: g.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L.astype(float), 1), TypeError),
        (lambda: g.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L.astype(bool), 1), TypeError),
        (lambda: g.region_moments(GOOD_XYZ, GOOD_N, GOOD_C.astype(np.uint8), GOOD_L, 1), TypeError),
        (lambda: g.region_moments(GOOD_XYZ, GOOD_N[:4], GOOD_C, GOOD_L, 1), ValueError),
        (lambda: g.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L[:4], 1), ValueError),
        (lambda: g.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L, 0), ValueError),
        (lambda: g.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L.astype(np.int16) - 3, 1), ValueError),
        (lambda: g.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L, -3), ValueError),
        (lambda: g.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, GOOD_L, 2.0), TypeError),
        (lambda: g.organized_edges(GOOD_XYZ, GOOD_RGB.astype(np.float32), GOOD_N), TypeError),
        (lambda: g.organized_edges(GOOD_XYZ, GOOD_RGB[:, :3], GOOD_N), ValueError),
        (lambda: g.organized_edges(GOOD_XYZ, GOOD_RGB, GOOD_N[..., :1]), ValueError),
        (lambda: g.organized_edges(GOOD_XYZ, GOOD_RGB, GOOD_N, edge_types=-1), ValueError),
        (lambda: g.organized_edges(GOOD_XYZ, GOOD_RGB, GOOD_N, edge_types=64), ValueError),
        (lambda: g.organized_edges(GOOD_XYZ, GOOD_RGB, GOOD_N, hc_canny_low=-0.1), ValueError),
        (lambda: g.organized_edges(GOOD_XYZ, GOOD_RGB, GOOD_N, max_search_neighbors=2.5), TypeError),
    ],
)
def test_bad_input_raises(call, error):
    with pytest.raises(error):
        call()


def test_error_messages_name_the_argument():
    with pytest.raises(ValueError, match=r"normals must have shape \(H, W, 3\)"):
        _native.region_moments(GOOD_XYZ, GOOD_N[:, :4], GOOD_C, GOOD_L, 1)
    with pytest.raises(TypeError, match="xyz must have dtype float32, got float64"):
        _native.integral_normals(GOOD_XYZ.astype(np.float64))
    with pytest.raises(ValueError, match=r"got 7 at pixel \(2, 3\)"):
        labels = GOOD_L.copy()
        labels[2, 3] = 7
        _native.region_moments(GOOD_XYZ, GOOD_N, GOOD_C, labels, 3)


def test_non_contiguous_inputs(plane_frame):
    xyz = np.asfortranarray(plane_frame.xyz)
    strided = plane_frame.xyz[::2, ::2]
    for a, b in zip(_native.integral_normals(xyz), _native.integral_normals(plane_frame.xyz)):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(_native.integral_normals(strided), _native.integral_normals(strided.copy())):
        np.testing.assert_array_equal(a, b)
    read_only = plane_frame.xyz.copy()
    read_only.flags.writeable = False
    np.testing.assert_array_equal(_native.integral_normals(read_only)[0], _native.integral_normals(plane_frame.xyz)[0])
