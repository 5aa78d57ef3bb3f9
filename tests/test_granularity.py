"""Granularity: SceneCutConfig.min_segment_pixels, reliable depth, and plane size relative to the view."""

import numpy as np
import pytest

from scenecut3d import SceneCut, SceneCutConfig
from scenecut3d.energies import flat_enough, image_spread, large_enough_plane, visible_area
from scenecut3d.geometry import region_moments
from scenecut3d.frame import Frame, Intrinsics
from scenecut3d.sensor import MIXED_PIXEL_STEP, reliable_depth
from scenecut3d.synthetic import default_scene, generate_scene


@pytest.fixture(scope="module")
def scenes():
    return [default_scene(), generate_scene(1)]


@pytest.mark.parametrize("min_pixels", [300, 1200])
def test_no_segment_has_fewer_reliable_points_than_the_granularity(scenes, min_pixels):
    for scene in scenes:
        frame = scene.frame()
        seg = SceneCut(SceneCutConfig(min_segment_pixels=min_pixels))(frame)
        reliable = reliable_depth(frame.depth)
        counts = np.bincount(seg.labels[reliable], minlength=len(seg) + 1)
        assert (counts[1:] >= min_pixels).all(), sorted(counts[1:])[:5]
        assert all(s.point_count > 0 for s in seg.segments)


def test_finer_granularity_gives_more_segments_and_keeps_small_ones(scenes):
    frame = scenes[0].frame()
    fine = SceneCut(SceneCutConfig(min_segment_pixels=0))(frame)
    default = SceneCut()(frame)
    coarse = SceneCut(SceneCutConfig(min_segment_pixels=3000))(frame)
    assert len(fine) > len(default) > len(coarse)
    assert min(s.pixel_count for s in fine.segments) < 300


def test_granularity_is_given_at_640x480_and_scales_with_the_frame(scenes):
    frame = scenes[0].frame().reduced(2)  # 320×240: 1200 at 640×480 is 300 here
    seg = SceneCut(SceneCutConfig(min_segment_pixels=1200))(frame)
    counts = np.bincount(seg.labels[reliable_depth(frame.depth)], minlength=len(seg) + 1)
    assert (counts[1:] >= 300).all()


def test_reliable_depth_drops_holes_and_both_sides_of_a_depth_edge():
    depth = np.full((6, 8), 2.0, dtype=np.float32)
    depth[:, 4:] = 3.0  # a 1 m step: the mixed pixels are columns 3 and 4
    depth[0, 0] = np.nan
    depth[5, 1] = 0.0 + np.inf
    depth[2, 6] = 3.0 * (1 + MIXED_PIXEL_STEP / 2)  # sensor noise, not an edge
    reliable = reliable_depth(depth)
    expected = np.ones_like(reliable)
    expected[:, 3:5] = False
    expected[0, 0] = expected[5, 1] = False
    np.testing.assert_array_equal(reliable, expected)
    assert reliable_depth(np.full((1, 1), 1.0, dtype=np.float32)).all()


def _reliable_depth_in_numpy(depth, max_step):
    """The definition, in numpy's float32: a pair of 4-neighbours with a depth each steps when
    |z₁ − z₂| > min(s·z₁, s·z₂); a step marks both pixels."""
    z = np.asarray(depth, dtype=np.float32)
    reliable = np.isfinite(z)
    z = np.where(reliable, z, np.nan)
    limit = max_step * z
    for first, second in ((np.s_[:-1], np.s_[1:]), (np.s_[:, :-1], np.s_[:, 1:])):
        with np.errstate(invalid="ignore"):
            step = np.abs(z[second] - z[first]) > np.minimum(limit[first], limit[second])
        reliable[first] &= ~step
        reliable[second] &= ~step
    return reliable


@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (9, 1), (2, 2), (17, 23), (0, 4)])
def test_reliable_depth_is_the_float32_step_test(shape):
    rng = np.random.default_rng(sum(shape))
    for _ in range(20):
        depth = rng.uniform(0.3, 5.0, shape).astype(np.float32)
        for share, value in ((0.15, np.nan), (0.05, np.inf), (0.05, -np.inf), (0.05, 0.0)):
            depth[rng.random(shape) < share] = value
        flat = depth.ravel()
        if flat.size > 1:  # neighbours exactly at the step and one float32 beyond it
            at = rng.integers(0, flat.size - 1, 4)
            flat[at + 1] = flat[at] * np.float32(1 + MIXED_PIXEL_STEP)
            beyond = rng.integers(0, flat.size - 1, 4)
            flat[beyond + 1] = np.nextafter(flat[beyond] * np.float32(1 + MIXED_PIXEL_STEP), np.float32(np.inf))
        for max_step in (MIXED_PIXEL_STEP, 0.0, 0.3):
            for given in (depth, depth.astype(np.float64), np.asfortranarray(depth)):
                np.testing.assert_array_equal(reliable_depth(given, max_step), _reliable_depth_in_numpy(given, max_step))


def test_reliable_depth_refuses_what_is_no_depth_image():
    with pytest.raises(ValueError, match=r"depth must have shape \(H, W\)"):
        reliable_depth(np.ones(5, np.float32))
    for max_step in (-0.1, float("nan")):
        with pytest.raises(ValueError, match="max_step"):
            reliable_depth(np.ones((2, 2), np.float32), max_step)


def _frame_with_regions(depth, labels):
    h, w = depth.shape
    intrinsics = Intrinsics(w, h, 525.0 * w / 640, 525.0 * w / 640, (w - 1) / 2, (h - 1) / 2)
    frame = Frame.from_arrays(np.zeros(depth.shape + (3,), np.uint8), depth, intrinsics)
    n = int(labels.max()) + 1
    normals = np.full(depth.shape + (3,), np.nan, np.float32)
    return frame, region_moments(frame.xyz, normals, np.zeros(depth.shape + (3,), np.float32), labels, n)


def test_image_spread_measures_a_rectangle_however_much_of_it_is_hidden():
    depth = np.full((480, 640), 1.0, dtype=np.float32)
    labels = np.full((480, 640), -1, dtype=np.int32)
    labels[100:300, 100:400] = 0  # a 200 × 300 px rectangle at 1 m: 0.145 m², 0.195 of the image
    labels[100:300:2, 100:400] = 1  # the same outline, every second row hidden
    frame, moments = _frame_with_regions(depth, labels)
    np.testing.assert_allclose(image_spread(moments, frame.shape)[:2], 200 * 300 / (480 * 640), rtol=0.02)


def test_a_surface_spanning_the_view_is_large_enough_to_be_a_plane():
    depth = np.full((480, 640), 1.0, dtype=np.float32)
    labels = np.full((480, 640), -1, dtype=np.int32)
    labels[:, :] = 3
    labels[0:240, 0:320] = 0     # a quarter of the view (0.28 m² at 1 m)
    labels[300:340, 400:640] = 1  # 9600 points, 0.035 m², 3 % of the view: an object
    labels[400:480:8, 0:640] = 2  # 6400 points scattered over 80 rows: spans 17 % of the view
    frame, moments = _frame_with_regions(depth, labels)
    area = moments.count / 525.0**2
    pixels = moments.count
    config = SceneCutConfig()
    ok = large_enough_plane(moments, pixels, area, frame, config)
    np.testing.assert_array_equal(ok[:3], [True, False, False])
    np.testing.assert_array_equal(large_enough_plane(moments, pixels, area, frame, config.replace(min_plane_share=0.15))[:3],
                                  [True, False, True])
    strict = config.replace(min_plane_share=1.0, min_plane_area=0.5)
    np.testing.assert_array_equal(large_enough_plane(moments, pixels, area, frame, strict)[:3], [False, False, False])
    few = config.replace(min_plane_inliers=20000)
    np.testing.assert_array_equal(large_enough_plane(moments, pixels, area, frame, few)[:3], [True, False, False])
    # Region 2's 6400 points cover 80 rows of the view: as pixels, enough for 20 000 inliers.
    np.testing.assert_array_equal(large_enough_plane(moments, 8 * pixels, 8 * area, frame, few.replace(min_plane_share=0.15))[:3],
                                  [True, True, True])


def test_visible_area_counts_the_pixels_without_depth():
    depth = np.full((480, 640), 2.0, dtype=np.float32)
    depth[100:300:2] = np.nan  # a dark wall: every second row without depth
    labels = np.full((480, 640), -1, dtype=np.int32)
    labels[100:300, 100:400] = 0  # 200 × 300 px at 2 m, facing the camera
    frame, moments = _frame_with_regions(depth, labels)
    plane_offset = np.array([-2.0, 0.0])  # z = 2: n = (0, 0, 1), d = −2
    full = 200 * 300 * 2.0**2 / 525.0**2
    np.testing.assert_allclose(visible_area(moments, plane_offset, np.array([60000, 1]), frame.intrinsics)[0], full, rtol=1e-4)
    np.testing.assert_allclose(visible_area(moments, plane_offset, moments.count, frame.intrinsics)[0], full / 2, rtol=1e-4)


def test_a_room_with_dark_surfaces_keeps_its_planes():
    """Floor, walls and table top lose the depth of half their 16 × 16 px blocks (dark or glossy
    patches); each is still mostly one plane, not an object."""
    scene = default_scene()
    depth = scene.depth.copy()
    rng = np.random.default_rng(0)
    h, w = depth.shape
    lost = np.kron(rng.random((h // 16 + 1, w // 16 + 1)) >= 0.5, np.ones((16, 16), bool))[:h, :w]
    surfaces = [i for i, kind in scene.kinds.items() if kind == "plane"]
    depth[lost & np.isin(scene.instances, surfaces)] = np.nan
    seg = SceneCut()(Frame.from_arrays(scene.color, depth, scene.intrinsics))
    for surface in surfaces:
        ids, counts = np.unique(seg.labels[scene.instances == surface], return_counts=True)
        assert seg[int(ids[counts.argmax()])].kind == "plane", scene.names[surface]


def test_a_close_table_top_is_a_plane():
    """A table seen from 0.6 m fills the view but is far below the paper's 0.5 m²."""
    scene = default_scene()
    frame = scene.frame()
    z = frame.depth
    h, w = z.shape
    # a horizontal plane 0.4 m below the camera, 0.45 m² visible, no objects
    intr = frame.intrinsics
    v = np.arange(h)[:, None].repeat(w, 1)
    ray_y = (v - intr.cy) / intr.fy
    with np.errstate(divide="ignore"):
        depth = np.where(ray_y > 0.05, 0.4 / ray_y, np.nan).astype(np.float32)
    depth[depth > 1.2] = np.nan
    depth[:40] = 3.0  # and a strip of wall far behind it
    color = np.full((h, w, 3), 150, np.uint8)
    table = Frame.from_arrays(color, depth, intr)
    seg = SceneCut()(table)
    table_pixels = np.isfinite(depth) & (depth < 2)
    assert seg.planes and max(abs(s.plane[1]) for s in seg.planes) > 0.99  # a horizontal plane
    table_plane = next(s for s in seg.planes if abs(s.plane[1]) > 0.99)
    assert table_plane.area < 0.5
    assert (seg.labels[table_pixels] == table_plane.id).mean() > 0.95
    paper = SceneCut(SceneCutConfig(min_plane_area=0.5, min_plane_share=1.0))(table)
    assert not any(abs(s.plane[1]) > 0.99 for s in paper.planes)


def test_cli_granularity_options(tmp_path, capsys):
    import json

    from scenecut3d.cli import main

    counts = {}
    for n in (0, 2000):
        out = tmp_path / f"demo{n}"
        assert main(["demo", "-o", str(out), "--min-segment-pixels", str(n), "--min-plane-area", "0.3"]) == 0
        summary = json.loads((out / "segments.json").read_text())
        assert summary["config"]["min_segment_pixels"] == n and summary["config"]["min_plane_area"] == 0.3
        counts[n] = len(summary["segments"])
    assert counts[0] > counts[2000]
    assert main(["demo", "-o", str(tmp_path / "bad"), "--min-plane-share", "0"]) == 2
    assert "--min-plane-share must be positive" in capsys.readouterr().err


def test_flat_enough_follows_the_sensor_noise_at_the_surface_depth():
    rng = np.random.default_rng(0)
    depth = np.full((240, 320), 1.0, dtype=np.float32)
    depth[:, :160] += rng.normal(0, 0.005, (240, 160)).astype(np.float32)  # a plane with 5 mm noise
    u = np.arange(160, 320)
    depth[:, 160:] = 1.0 + 0.25 * ((u - 240) / 80.0) ** 2  # a bent sheet: 25 cm sag over 0.3 m
    labels = np.zeros((240, 320), dtype=np.int32)
    labels[:, 160:] = 1
    frame, moments = _frame_with_regions(depth, labels)
    _, _, rms = moments.fit_planes()
    np.testing.assert_array_equal(flat_enough(moments, rms, SceneCutConfig()), [True, False])
    assert flat_enough(moments, rms, SceneCutConfig(max_plane_rms=1.0)).all()


# -- a surface continued across a weak contour ----------------------------------------------------

def _continuation_case(line_strength=0.1, step=0.0, far_is_plane=False, bend=0.00001, tilt=0.0):
    """A table whose far rows bend away from its plane (as a depth camera's low-frequency error
    bends them: ``bend`` × rows² m), split from it by a contour of ``line_strength``, with a 2 cm
    book on it; ``tilt`` (degrees) turns the table's fitted plane about the image's x axis, and the
    far end's the other way, as a far surface's quantised depth tilts the fits of its pieces apart."""
    from scenecut3d.boundary import BoundaryMap
    from scenecut3d.geometry import estimate_normals, region_moments
    from scenecut3d.hierarchy import build_hierarchy
    from scenecut3d.segmentation import _group_contours, _plane_continuations

    h, w = 120, 160
    v = np.arange(h, dtype=np.float32)[:, None] * np.ones((1, w), np.float32)
    depth = 1 / (0.6 + 0.004 * v)  # a plane: inverse depth linear in the row; 1.67 m at the top, 0.93 m at the bottom
    far = v < 60
    depth[far] -= bend * (60 - v[far]) ** 2 + step  # by default 3.6 cm off the plane at the top row
    book = np.zeros((h, w), bool)
    book[80:100, 60:100] = True
    depth[book] -= 0.02
    intrinsics = Intrinsics(w, h, 130.0, 130.0, (w - 1) / 2, (h - 1) / 2)
    frame = Frame.from_arrays(np.full((h, w, 3), 128, np.uint8), depth.astype(np.float32), intrinsics)
    normals, _ = estimate_normals(frame)
    strength = np.zeros((h, w), np.float32)
    strength[59:61] = line_strength
    outline = np.zeros((h, w), bool)
    outline[79:101, 59:101] = True
    outline[81:99, 61:99] = False
    strength[outline] = 0.9
    orientation = np.full((h, w), np.pi / 2, np.float32)  # across a horizontal contour: along v
    orientation[79:101, 59:61] = orientation[79:101, 99:101] = 0.0  # the book's sides
    hierarchy = build_hierarchy(BoundaryMap(strength, orientation))
    region = {name: hierarchy.leaf_labels[row, col] for name, (row, col) in
              {"table": (110, 20), "far": (10, 20), "book": (90, 80)}.items()}
    assert len(set(region.values())) == 3
    group_of_leaf = np.zeros(hierarchy.n_leaves, np.int64)  # any other watershed region is table
    group_of_leaf[region["table"]], group_of_leaf[region["far"]], group_of_leaf[region["book"]] = 0, 1, 2
    table = (hierarchy.leaf_labels == region["table"]) & ~book
    x = frame.xyz[table].astype(np.float64)
    normal = np.linalg.svd(x - x.mean(axis=0))[2][2]
    normal *= -np.sign(normal @ x.mean(axis=0))  # toward the camera

    def turned(n, degrees):
        a = np.deg2rad(degrees)
        return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]) @ n

    normal = turned(normal, tilt)
    planes = np.array([[*normal, -normal @ x.mean(axis=0)], [np.nan] * 4, [np.nan] * 4])
    if far_is_plane:  # the far end as a plane of its own, fitted on its points
        y = frame.xyz[hierarchy.leaf_labels == region["far"]].astype(np.float64)
        far_normal = np.linalg.svd(y - y.mean(axis=0))[2][2]
        far_normal = turned(far_normal * -np.sign(far_normal @ y.mean(axis=0)), -tilt)
        planes[1] = [*far_normal, -far_normal @ y.mean(axis=0)]
    contours = _group_contours(frame, normals, hierarchy, group_of_leaf)
    moments = region_moments(frame, normals, np.zeros((h, w, 3), np.float32), group_of_leaf[hierarchy.leaf_labels], 3)
    return _plane_continuations(frame, normals, contours, group_of_leaf, hierarchy.leaf_labels, moments, planes,
                                np.array([True, far_is_plane, False]), SceneCutConfig())


def test_the_far_end_of_a_bent_table_continues_it_and_a_book_on_it_does_not():
    np.testing.assert_array_equal(_continuation_case(), [0, 0, 2])


def test_a_strong_contour_or_a_depth_step_keeps_a_surface_apart():
    np.testing.assert_array_equal(_continuation_case(line_strength=0.8), [0, 1, 2])
    np.testing.assert_array_equal(_continuation_case(step=0.03), [0, 1, 2])


def test_a_table_top_cut_in_two_planes_by_a_weak_contour_is_one_plane():
    target = _continuation_case(far_is_plane=True)
    assert target[0] == target[1] and target[2] == 2  # the smaller plane joins the larger; the book stays
    np.testing.assert_array_equal(_continuation_case(line_strength=0.8, far_is_plane=True), [0, 1, 2])


def test_two_planes_whose_union_is_flat_are_one_plane_however_their_fits_tilt_apart():
    # the table's fit turned 15°: the far end's points and normals no longer lie on it, their union still is flat
    target = _continuation_case(far_is_plane=True, tilt=15.0)
    assert target[0] == target[1] and target[2] == 2
    # far rows curving 1 m toward the camera (another surface): their union is no plane
    np.testing.assert_array_equal(_continuation_case(far_is_plane=True, tilt=15.0, bend=0.0003), [0, 1, 2])
    np.testing.assert_array_equal(_continuation_case(far_is_plane=True, tilt=15.0, line_strength=0.8), [0, 1, 2])


def test_a_plane_that_took_in_planes_is_refitted_on_all_of_them_and_not_on_objects():
    from scenecut3d.geometry import region_moments
    from scenecut3d.segmentation import _refit_joined_planes

    # the plane z = 2 in three pieces (groups 0-2), a box 30 cm in front (group 3) joined to it as well
    depth = np.full((120, 160), 2.0, dtype=np.float32)
    labels = np.zeros((120, 160), dtype=np.int32)
    labels[:, 60:110], labels[:, 110:], labels[40:60, 20:40] = 1, 2, 3
    depth[40:60, 20:40] = 1.7
    frame, moments = _frame_with_regions(depth, labels)
    normals = np.tile([[0.3, 0.0, -0.95]], (4, 1)) / np.linalg.norm([0.3, 0.0, -0.95])  # pieces' tilted fits
    offsets = np.full(4, 2.0)
    target, is_plane = np.array([0, 0, 0, 0]), np.array([True, True, True, False])
    _refit_joined_planes(moments, target, is_plane, normals, offsets)
    np.testing.assert_allclose(normals[0], [0, 0, -1], atol=1e-6)  # the box left out: exactly z = 2
    assert offsets[0] == pytest.approx(2.0, abs=1e-6)
    assert np.allclose(normals[1:], normals[1])  # only the plane that took the others in changes
    # nothing joined: nothing refitted
    before = normals.copy()
    _refit_joined_planes(moments, np.arange(4), is_plane, normals, offsets)
    np.testing.assert_array_equal(normals, before)


# -- parts of one object joined by a convex connection ---------------------------------------------

def _parts_case(shape="ridge", line_strength=0.3, step=0.0):
    """Two object segments side by side, split by a vertical contour of ``line_strength``: the
    two faces of a box seen across its edge (``"ridge"``: the edge nearest the camera, a convex
    connection), or two boxes pressed together (``"crease"``: a concave one); ``step`` moves
    the right one back. Returns the target of each group after :func:`_convex_unions`."""
    from scenecut3d.boundary import BoundaryMap
    from scenecut3d.geometry import estimate_normals
    from scenecut3d.hierarchy import build_hierarchy
    from scenecut3d.segmentation import _convex_unions, _group_contours

    h, w = 480, 640  # the scale the convexity's reach is given at
    u = np.arange(w, dtype=np.float32)[None, :] * np.ones((h, 1), np.float32)
    slope = 0.001 if shape == "ridge" else -0.001  # 1 mm per column: faces at ±27° to the image plane
    depth = 1.0 + slope * np.abs(u - 320) + step * (u >= 320)
    intrinsics = Intrinsics(w, h, 520.0, 520.0, (w - 1) / 2, (h - 1) / 2)
    frame = Frame.from_arrays(np.full((h, w, 3), 128, np.uint8), depth.astype(np.float32), intrinsics)
    normals, _ = estimate_normals(frame)
    strength = np.zeros((h, w), np.float32)
    strength[:, 319:321] = line_strength
    hierarchy = build_hierarchy(BoundaryMap(strength, np.zeros((h, w), np.float32)))
    left, right = hierarchy.leaf_labels[240, 80], hierarchy.leaf_labels[240, 560]
    assert left != right
    group_of_leaf = np.zeros(hierarchy.n_leaves, np.int64)
    for leaf in range(hierarchy.n_leaves):  # other watershed regions: the side their pixels lie on
        cols = np.nonzero(hierarchy.leaf_labels == leaf)[1]
        group_of_leaf[leaf] = int(cols.mean() >= 320)
    contours = _group_contours(frame, normals, hierarchy, group_of_leaf)
    points = np.bincount(group_of_leaf[hierarchy.leaf_labels].ravel(), minlength=2)
    return _convex_unions(contours, np.arange(2), np.array([False, False]), points)


def test_the_faces_of_a_box_are_one_object_and_two_boxes_pressed_together_are_two():
    np.testing.assert_array_equal(_parts_case("ridge"), [0, 0])
    np.testing.assert_array_equal(_parts_case("crease"), [0, 1])


def test_a_strong_contour_or_a_depth_step_keeps_convex_parts_apart():
    np.testing.assert_array_equal(_parts_case("ridge", line_strength=0.8), [0, 1])
    np.testing.assert_array_equal(_parts_case("ridge", step=0.05), [0, 1])


def _contours_in_numpy(frame, normals, leaf, group_of_leaf, reach):
    """The contour pixel pairs by their definition, in numpy: row pairs then column pairs, raster order;
    (groups, leaves, meets, measured, convex, oriented)."""
    from scenecut3d.segmentation import _CONCAVITY_TOLERANCE, _CONTINUOUS_STEP

    group = group_of_leaf[leaf]
    h, w = group.shape
    rows, cols = np.nonzero(group[:, :-1] != group[:, 1:])
    down_rows, down_cols = np.nonzero(group[:-1] != group[1:])
    pixel = np.concatenate([rows * w + cols, down_rows * w + down_cols])
    neighbour = pixel + np.concatenate([np.ones_like(rows), np.full_like(down_rows, w)])
    first = np.concatenate([rows * w + np.maximum(cols - reach + 1, 0), np.maximum(down_rows - reach + 1, 0) * w + down_cols])
    second = np.concatenate([rows * w + np.minimum(cols + reach, w - 1), np.minimum(down_rows + reach, h - 1) * w + down_cols])
    xyz, normals = frame.xyz.reshape(-1, 3), normals.reshape(-1, 3)
    za, zb = xyz[pixel, 2], xyz[neighbour, 2]
    with np.errstate(invalid="ignore"):
        meets = np.abs(za - zb) <= _CONTINUOUS_STEP * np.minimum(za, zb)
        convexity = np.einsum("ij,ij->i", normals[first] - normals[second], xyz[first] - xyz[second])
        flat = np.einsum("ij,ij->i", normals[first], normals[second]) >= np.cos(np.deg2rad(_CONCAVITY_TOLERANCE))
    return (np.stack([group.ravel()[pixel], group.ravel()[neighbour]]), np.stack([leaf.ravel()[pixel], leaf.ravel()[neighbour]]),
            meets, np.isfinite(za) & np.isfinite(zb), (convexity > 0) | flat, np.isfinite(convexity))


def test_the_contours_between_groups_are_those_of_their_definition(scenes):
    from scenecut3d import segmentation

    for scene in scenes:
        seg = SceneCut()(scene.frame())
        leaf = seg.hierarchy.leaf_labels
        for group_of_leaf in (np.arange(seg.hierarchy.tree.num_leaves()) % 5,  # every leaf in one of five groups
                              np.asarray(seg.labels.ravel()[np.unique(leaf.ravel(), return_index=True)[1]], np.int64)):
            contours = segmentation._group_contours(seg.frame, seg.normals, seg.hierarchy, group_of_leaf)
            expected = _contours_in_numpy(seg.frame, seg.normals, leaf, group_of_leaf, reach=4)
            assert contours.sides.shape[1] > 1000 and contours.convex.any() and not contours.convex.all()
            sides, leaves, *flags = expected
            for name, want in zip(("sides", "meets", "measured", "convex", "oriented"), [sides] + flags):
                got = getattr(contours, name)
                assert got.dtype == want.dtype, name
                np.testing.assert_array_equal(got, want, err_msg=name)
            tree = seg.hierarchy.tree
            np.testing.assert_array_equal(contours.level, seg.hierarchy.altitudes[tree.lowest_common_ancestor(*leaves)])


def test_contour_pairs_refuses_leaves_outside_the_groups():
    from scenecut3d import _native

    leaf = np.zeros((3, 4), np.int32)
    leaf[2, 1] = 5
    xyz = np.ones((3, 4, 3), np.float32)
    with pytest.raises(ValueError, match=r"leaf_labels must be in \[0, L=2\), got 5 at pixel \(2, 1\)"):
        _native.contour_pairs(leaf, np.arange(2), xyz, xyz, 4, 0.01, 0.98)
    with pytest.raises(ValueError, match=r"normals must have shape \(H, W, 3\) with \(H, W\) = \(3, 4\)"):
        _native.contour_pairs(np.zeros((3, 4), np.int32), np.arange(2), xyz[:2], xyz, 4, 0.01, 0.98)
    with pytest.raises(ValueError, match="reach must be >= 1"):
        _native.contour_pairs(np.zeros((3, 4), np.int32), np.arange(2), xyz, xyz, 0, 0.01, 0.98)


def test_a_union_is_named_by_its_part_with_the_most_points():
    from scenecut3d.segmentation import _Contours, _convex_unions

    n = 20  # three objects in a row, 0 | 1 | 2, and a plane 3 beside 2: convex, continuous, weak contours
    sides = np.concatenate([np.tile([[0], [1]], n), np.tile([[1], [2]], n), np.tile([[2], [3]], n)], axis=1)
    yes = np.ones(3 * n, bool)
    contours = _Contours(sides, np.full(3 * n, 0.2), yes, yes, yes, yes)
    target = _convex_unions(contours, np.arange(4), np.array([False, False, False, True]), np.array([5, 50, 7, 900]))
    np.testing.assert_array_equal(target, [1, 1, 1, 3])


# -- absorbed fringes off the plane that took them -------------------------------------------------

def _fringe_case():
    """A wall at 2 m (segment 1, a plane) with a box at 1 m (segment 2) in its middle and a floor
    plane (segment 3) below, 60 × 80 px. Absorbed small regions (scored label −1), all labelled wall:
    a mixed-pixel ring at 1.5 m round the box, a 2 × 2 patch at 1.5 m far from anything but the wall,
    a 2 × 2 patch on the wall itself, and a row just above the floor that lies on the floor's plane."""
    from scenecut3d.frame import backproject

    h, w = 60, 80
    intrinsics = Intrinsics(w, h, 60.0, 60.0, (w - 1) / 2, (h - 1) / 2)
    depth = np.full((h, w), 2.0, np.float32)
    labels = np.ones((h, w), np.int32)
    depth[20:30, 30:40], labels[20:30, 30:40] = 1.0, 2
    v, _ = np.mgrid[0:h, 0:w]
    floor_depth = 1.0 * intrinsics.fy / np.maximum(v - intrinsics.cy, 1e-6)  # the plane y = 1 m
    floor = v >= 50
    depth[floor], labels[floor] = floor_depth[floor], 3
    absorbed = np.zeros((h, w), bool)
    ring = np.zeros((h, w), bool)
    ring[19:31, 29:41] = True
    ring[20:30, 30:40] = False
    depth[ring], absorbed[ring] = 1.5, True
    depth[5:7, 5:7], absorbed[5:7, 5:7] = 1.5, True  # off the wall, 20 px from the box
    absorbed[5:7, 70:72] = True  # on the wall
    depth[49], absorbed[49] = floor_depth[49], True  # on the floor's plane, 1 px above it
    frame = Frame(backproject(depth, intrinsics), np.zeros((h, w, 3), np.uint8), intrinsics)
    scored = np.where(absorbed, -1, 0).astype(np.int32)
    planes = np.array([[0.0, 0.0, -1.0, 2.0], [np.nan] * 4, [0.0, -1.0, 0.0, 1.0]])
    return frame, labels, scored, planes, ring


def test_mixed_pixels_a_plane_took_go_to_the_object_they_outline():
    from scenecut3d.segmentation import _fringes_off_planes

    frame, labels, scored, planes, ring = _fringe_case()
    out = _fringes_off_planes(frame, labels, scored, planes, SceneCutConfig())
    assert (out[ring] == 2).all()  # the ring round the box
    assert (out[5:7, 5:7] == 1).all()  # off the wall but no segment near: it stays
    assert (out[5:7, 70:72] == 1).all()  # on the wall: it stays
    assert (out[49] == 3).all()  # on the floor's plane, beside it: the floor takes it
    changed = ring.copy()
    changed[49] = True
    np.testing.assert_array_equal(out[~changed], labels[~changed])  # nothing else moves
    assert labels[ring].tolist() == [1] * int(ring.sum())  # the input is not modified


def test_only_absorbed_points_off_a_plane_move():
    from scenecut3d.segmentation import _fringes_off_planes

    frame, labels, scored, planes, ring = _fringe_case()
    unabsorbed = np.zeros_like(scored)  # the same pixels, but regions of their own that the cut put in the wall
    np.testing.assert_array_equal(_fringes_off_planes(frame, labels, unabsorbed, planes, SceneCutConfig()), labels)
    objects_only = np.full_like(planes, np.nan)  # no plane: nothing is off one
    np.testing.assert_array_equal(_fringes_off_planes(frame, labels, scored, objects_only, SceneCutConfig()), labels)


def test_no_plane_of_a_generated_scene_keeps_an_off_plane_fringe_beside_an_object(scenes):
    """On the pipeline's segmentations: no absorbed point off its plane has an object within the reach."""
    from scenecut3d.segmentation import _OFF_PLANE_SIGMAS
    from scenecut3d.sensor import axial_noise

    for scene in scenes:
        seg = SceneCut()(scene.frame())
        xyz = seg.frame.xyz.reshape(-1, 3).astype(np.float64)
        absorbed = seg.hierarchy.scored_labels.ravel() < 0
        kind = {s.id: s.kind for s in seg.segments}
        for plane in seg.planes:
            points = xyz[plane.indices]
            tolerance = _OFF_PLANE_SIGMAS * np.sqrt(seg.config.sigma_d ** 2 + axial_noise(points[:, 2]) ** 2)
            off = plane.indices[(np.abs(points @ plane.plane[:3] + plane.plane[3]) > tolerance) & absorbed[plane.indices]]
            rows, cols = np.divmod(off, seg.labels.shape[1])
            reach = max(1, round(np.sqrt(seg.config.scaled("min_segment_pixels", seg.labels.size)) / 2))
            for r, c in zip(rows, cols):
                near = seg.labels[max(r - reach, 0):r + reach + 1, max(c - reach, 0):c + reach + 1]
                assert not any(kind[i] == "object" for i in np.unique(near).tolist() if i != plane.id)
