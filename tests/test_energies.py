"""Node scores (scenecut3d.energies): Eq. 7 and 8 of Pham et al. (ICRA 2018), checked against direct computations."""

from __future__ import annotations

import math

import cv2
import higra as hg
import numpy as np
import pytest

from scenecut3d.boundary import GeometricBoundaryDetector
from scenecut3d.config import SceneCutConfig
from scenecut3d.energies import hsv_cone, objectness, plane_log_likelihood, pool_plane_proposals, propose_planes, score_nodes
from scenecut3d.geometry import region_moments
from scenecut3d.hierarchy import build_hierarchy


def geometric_config(**params) -> SceneCutConfig:
    """A config with the hand-crafted detector's calibration of Eq. 7, as SceneCut resolves it."""
    params.setdefault("objectness_scale", GeometricBoundaryDetector.objectness_scale)
    return SceneCutConfig(**params)


def kinect_noise(z):
    """Nguyen, Izadi & Lovell (3DIMPVT 2012) axial noise, written out independently of the package."""
    return 0.0012 + 0.0019 * (z - 0.4) ** 2


def angle_deg(a, b):
    return math.degrees(math.acos(min(1.0, abs(float(np.dot(a, b))))))


def leaves_under(tree, node):
    """(n_leaves,) bool: the leaves of the subtree rooted at ``node`` (higra order: parents above children)."""
    parents = tree.parents()
    inside = np.zeros(len(parents), dtype=bool)
    inside[node] = True
    for v in range(node - 1, -1, -1):
        inside[v] = inside[parents[v]]
    return inside[: tree.num_leaves()]


@pytest.fixture(scope="module")
def hierarchy(small_frame, small_normals):
    return build_hierarchy(GeometricBoundaryDetector()(small_frame, small_normals), geometric_config())


@pytest.fixture(scope="module")
def scores(small_frame, small_normals, hierarchy):
    config = geometric_config()
    proposals = pool_plane_proposals(small_frame, small_normals, *propose_planes(small_frame, small_normals, config), config)
    return score_nodes(small_frame, small_normals, hierarchy, config, proposals)


# -- Eq. 8 from moments == Eq. 8 per pixel ---------------------------------------------------------


@pytest.fixture(scope="module")
def random_regions(small_frame, small_normals):
    """Random block regions of the real frame, with extra NaN holes, one unused region and ignored (-1) pixels."""
    rng = np.random.default_rng(7)
    h, w = small_frame.shape
    xyz = small_frame.xyz.copy()
    xyz[rng.random((h, w)) < 0.05] = np.nan  # extra holes on top of the sensor's
    n_regions = 9
    blocks = rng.integers(-1, n_regions - 1, size=(h // 16 + 1, w // 16 + 1))  # region n_regions-1 stays empty
    labels = np.kron(blocks, np.ones((16, 16), dtype=np.int64))[:h, :w].astype(np.int32)
    colors = hsv_cone(small_frame.color)
    return xyz, small_normals, colors, labels, n_regions


def _planes_to_score(small_scene, rng):
    gt = np.array(list(small_scene.planes.values()))
    normals = rng.normal(size=(3, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    random_planes = np.concatenate([normals, rng.uniform(0.5, 3.0, size=(3, 1))], axis=1)
    planes = np.concatenate([gt, random_planes])
    colors = hsv_cone(rng.integers(0, 256, size=(1, len(planes), 3), dtype=np.uint8))[0].astype(np.float64)
    normal_sigmas = rng.uniform(0.2, 1.0, len(planes))
    color_sigmas = rng.uniform(0.05, 0.5, len(planes))
    return planes, colors, normal_sigmas, color_sigmas


def direct_log_likelihood(xyz, normals, colors, mask, plane, plane_color, sigma_n, sigma_c, sigma_d, depth_noise):
    """Σ_{x∈R} log g(x, p) of Eq. 8, pixel by pixel."""
    x = xyz[mask].astype(np.float64)
    n = normals[mask].astype(np.float64)
    c = colors[mask].astype(np.float64)
    point = np.isfinite(x).all(axis=1)
    x, n, c = x[point], n[point], c[point]
    n = n[np.isfinite(n).all(axis=1)]
    sigma_d2 = sigma_d**2
    if depth_noise and len(x):
        sigma_d2 += kinect_noise(np.sqrt(np.mean(x[:, 2] ** 2))) ** 2
    log_g_distance = -((x @ plane[:3] + plane[3]) ** 2) / sigma_d2
    log_g_normal = -((1 - n @ plane[:3]) ** 2) / sigma_n**2
    log_g_colour = -((c - plane_color) ** 2).sum(axis=1) / sigma_c**2
    return log_g_distance.sum() + log_g_normal.sum() + log_g_colour.sum()


@pytest.mark.parametrize("depth_noise", [True, False])
def test_plane_log_likelihood_equals_per_pixel_sum(random_regions, small_scene, depth_noise):
    xyz, normals, colors, labels, n_regions = random_regions
    config = geometric_config(depth_noise=depth_noise)
    planes, plane_colors, normal_sigmas, color_sigmas = _planes_to_score(small_scene, np.random.default_rng(3))
    moments = region_moments(xyz, normals, colors, labels, n_regions)
    got = plane_log_likelihood(moments, planes, plane_colors, normal_sigmas, color_sigmas, config)
    assert got.shape == (n_regions, len(planes))
    expected = np.array([
        [direct_log_likelihood(xyz, normals, colors, labels == r, planes[p], plane_colors[p], normal_sigmas[p],
                               color_sigmas[p], config.sigma_d, depth_noise) for p in range(len(planes))]
        for r in range(n_regions)
    ])
    assert np.isfinite(got).all()
    assert (expected[:-1] < 0).all() and (expected[-1] == 0).all()  # the last region is empty
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-9)


def test_depth_noise_widens_sigma_d_only_on_the_distance_term(random_regions, small_scene):
    xyz, normals, colors, labels, n_regions = random_regions
    planes, plane_colors, normal_sigmas, color_sigmas = _planes_to_score(small_scene, np.random.default_rng(4))
    moments = region_moments(xyz, normals, colors, labels, n_regions)
    paper = plane_log_likelihood(moments, planes, plane_colors, normal_sigmas, color_sigmas, geometric_config(depth_noise=False))
    widened = plane_log_likelihood(moments, planes, plane_colors, normal_sigmas, color_sigmas, geometric_config(depth_noise=True))
    # A wider σd can only raise the likelihood; with huge σn and σc only the distance term is left,
    # and the ratio of the two is the ratio of the σd² used.
    assert (widened[:-1] > paper[:-1]).all()
    huge = np.full(len(planes), 1e12)
    d_paper = plane_log_likelihood(moments, planes, plane_colors, huge, huge, geometric_config(depth_noise=False))
    d_widened = plane_log_likelihood(moments, planes, plane_colors, huge, huge, geometric_config(depth_noise=True))
    for r in range(n_regions - 1):
        z = xyz[labels == r][:, 2]
        rms_z = np.sqrt(np.nanmean(z.astype(np.float64) ** 2))
        ratio = (0.02**2 + kinect_noise(rms_z) ** 2) / 0.02**2
        np.testing.assert_allclose(d_paper[r] / d_widened[r], ratio, rtol=1e-6)


# -- moments summed up the tree ------------------------------------------------------------------


def test_node_moments_equal_moments_of_the_node_pixels(scores, hierarchy, small_frame, small_normals):
    tree = hierarchy.tree
    rng = np.random.default_rng(11)
    leaves = rng.choice(hierarchy.n_leaves, 3, replace=False)
    internal = rng.choice(np.arange(hierarchy.n_leaves, hierarchy.n_nodes - 1), 4, replace=False)
    colors = hsv_cone(small_frame.color).astype(np.float64)
    xyz = small_frame.xyz.astype(np.float64)
    normals = small_normals.astype(np.float64)
    m = scores.moments
    for node in [*leaves, *internal, tree.root()]:
        mask = leaves_under(tree, node)[hierarchy.leaf_labels]
        assert scores.pixels[node] == mask.sum()
        point = mask & np.isfinite(xyz).all(axis=2)
        with_normal = point & np.isfinite(normals).all(axis=2)
        x, n, c = xyz[point], normals[with_normal], colors[point]
        close = dict(rtol=1e-9, atol=1e-6)
        assert m.count[node] == point.sum()
        assert m.count_n[node] == with_normal.sum()
        np.testing.assert_allclose(m.sum_x[node], x.sum(axis=0), **close)
        np.testing.assert_allclose(m.sum_xx[node], x.T @ x, **close)
        np.testing.assert_allclose(m.sum_n[node], n.sum(axis=0), **close)
        np.testing.assert_allclose(m.sum_nn[node], n.T @ n, **close)
        np.testing.assert_allclose(m.sum_c[node], c.sum(axis=0), **close)
        np.testing.assert_allclose(m.sum_cc[node], (c**2).sum(axis=0), **close)
        np.testing.assert_allclose(m.sum_z3[node], (x[:, 2] ** 3).sum(), **close)
        v, u = np.nonzero(point)
        np.testing.assert_allclose(m.sum_image[node], [u.sum(), v.sum(), (u * u).sum(), (u * v).sum(), (v * v).sum()], **close)
    assert scores.pixels[tree.root()] == small_frame.shape[0] * small_frame.shape[1]


# -- Eq. 7 -----------------------------------------------------------------------------------------


def test_objectness_on_a_hand_built_tree():
    # leaves 0..4; node 5 = {0, 1} formed at 0.3, node 6 = {2, 3} at 0.1, root 7 = {5, 6, 4} at 0.7
    tree = hg.Tree(np.array([5, 5, 6, 6, 7, 7, 7, 7]))
    altitudes = np.array([0, 0, 0, 0, 0, 0.3, 0.1, 0.7])
    f = objectness(altitudes, tree.parents())
    leaf_prior = math.exp(-(0.3**2) / 0.2**2)  # l_R = b_in = 0 for leaves
    expected = [
        0.3 * leaf_prior, 0.3 * leaf_prior,  # leaves of node 5: b_ex 0.3, b_in 0
        0.1 * leaf_prior, 0.1 * leaf_prior,  # leaves of node 6
        0.7 * leaf_prior,                    # leaf 4 merges straight into the root
        0.4,                                 # node 5: b_ex 0.7, b_in = l_R = 0.3 = l_mid → prior 1
        0.6 * math.exp(-(0.2**2) / 0.2**2),  # node 6: b_ex 0.7, b_in = l_R = 0.1
        0.3 * math.exp(-(0.4**2) / 0.2**2),  # root: b_ex = 1 by convention, b_in = l_R = 0.7
    ]
    np.testing.assert_allclose(f, expected, rtol=1e-12)
    # l_mid and σl are honoured: the root at l_mid gets the full |b_ex - b_in|.
    np.testing.assert_allclose(objectness(altitudes, tree.parents(), l_mid=0.7, sigma_l=0.5)[7], 0.3, rtol=1e-12)
    np.testing.assert_allclose(objectness(altitudes, tree.parents(), l_mid=0.7, sigma_l=0.5)[5],
                               0.4 * math.exp(-(0.4**2) / 0.5**2), rtol=1e-12)


def test_objectness_does_not_modify_the_altitudes():
    tree = hg.Tree(np.array([2, 2, 2]))
    altitudes = np.array([0.0, 0.0, 0.5])
    objectness(altitudes, tree.parents())
    np.testing.assert_array_equal(altitudes, [0.0, 0.0, 0.5])


def test_size_limits_give_min_objectness(scores, hierarchy):
    config = geometric_config()
    n_pixels = 320 * 240
    low, high = 1000 * n_pixels // (640 * 480), 150_000 * n_pixels // (640 * 480)  # scaled from 640×480
    scale = GeometricBoundaryDetector.objectness_scale
    floor = scale * config.min_objectness  # the clamp applies to Eq. 7 before the detector's calibration
    raw = scale * objectness(hierarchy.levels, hierarchy.parents, config.l_mid, config.sigma_l)
    small, large = scores.pixels < low, scores.pixels > high
    assert small.any() and large.any() and (~small & ~large).any()
    assert (scores.objectness[small | large] == floor).all()
    np.testing.assert_array_equal(scores.objectness[~small & ~large], np.maximum(raw, floor)[~small & ~large])
    assert scores.objectness[hierarchy.tree.root()] == floor  # the whole frame is too large
    np.testing.assert_allclose(scores.object_score, scores.moments.count * np.log(scores.objectness))


def test_size_limits_follow_the_config(small_frame, small_normals, hierarchy, scores):
    raw = np.maximum(objectness(hierarchy.levels, hierarchy.parents), SceneCutConfig().min_objectness)
    unlimited = score_nodes(small_frame, small_normals, hierarchy,
                            geometric_config(min_object_pixels=0, max_object_pixels=10**9, pcl_plane_candidates=False))
    np.testing.assert_array_equal(unlimited.objectness, GeometricBoundaryDetector.objectness_scale * raw)
    # objectness_scale multiplies f(R) of Eq. 7 (1 is the paper's)
    paper = score_nodes(small_frame, small_normals, hierarchy, geometric_config(
        min_object_pixels=0, max_object_pixels=10**9, pcl_plane_candidates=False, objectness_scale=1.0))
    np.testing.assert_array_equal(paper.objectness, raw)
    # min_object_pixels is given at 640×480: 4000 there is 1000 pixels of this 320×240 frame.
    stricter = score_nodes(small_frame, small_normals, hierarchy, geometric_config(min_object_pixels=4000, pcl_plane_candidates=False))
    floor = GeometricBoundaryDetector.objectness_scale * 1e-3
    between = (scores.pixels >= 250) & (scores.pixels < 1000) & (scores.objectness > floor)
    assert between.any()
    assert (stricter.objectness[between] == floor).all()
    assert (stricter.objectness[scores.pixels >= 1000] == scores.objectness[scores.pixels >= 1000]).all()


# -- HSV cone --------------------------------------------------------------------------------------


def test_hsv_cone_wraps_hue():
    rgb = np.array([[[255, 0, 0], [255, 0, 1], [255, 1, 0], [0, 255, 0], [128, 128, 128]]], dtype=np.uint8)
    cone = hsv_cone(rgb)[0].astype(np.float64)
    assert hsv_cone(rgb).dtype == np.float32
    np.testing.assert_allclose(cone[0], [1, 0, 1], atol=1e-6)  # red: h = 0, s = v = 1
    # hue 359.8° (a touch of blue) and 0.2° (a touch of green) are both next to pure red
    assert np.linalg.norm(cone[1] - cone[0]) < 0.01
    assert np.linalg.norm(cone[2] - cone[0]) < 0.01
    assert np.linalg.norm(cone[1] - cone[2]) < 0.01
    assert cone[1][1] < 0 < cone[2][1]  # on either side of the hue origin
    np.testing.assert_allclose(cone[3], [math.cos(math.radians(120)), math.sin(math.radians(120)), 1], atol=1e-6)
    np.testing.assert_allclose(cone[4], [0, 0, 128 / 255], atol=1e-6)  # grey: on the axis
    assert np.linalg.norm(cone[3] - cone[0]) > 1.5


def test_hsv_cone_accepts_any_leading_shape():
    rng = np.random.default_rng(5)
    image = rng.integers(0, 256, size=(2, 4, 5, 3), dtype=np.uint8)
    expected = np.stack([hsv_cone(im) for im in image])
    np.testing.assert_allclose(hsv_cone(image), expected)
    np.testing.assert_allclose(hsv_cone(image[0, 1]), expected[0, 1])  # (N, 3)
    np.testing.assert_allclose(hsv_cone(image[0, 1, 2]), expected[0, 1, 2])  # (3,)


# -- plane candidates ------------------------------------------------------------------------------


def _matching_candidate(candidates, plane, max_angle=3.0, max_offset=0.04):
    for i, c in enumerate(candidates):
        if angle_deg(c[:3], plane[:3]) <= max_angle and abs(c[3] - plane[3]) <= max_offset:
            return i
    return None


@pytest.mark.parametrize("use_pcl", [True, False])
def test_candidates_include_the_floor_and_table_top(small_frame, small_normals, small_scene, hierarchy, scores, use_pcl):
    if use_pcl:
        candidates = scores.candidates
    else:
        candidates = score_nodes(small_frame, small_normals, hierarchy, geometric_config(pcl_plane_candidates=False)).candidates
    assert 1 <= len(candidates) <= geometric_config().max_plane_candidates
    np.testing.assert_allclose(np.linalg.norm(candidates[:, :3], axis=1), 1, atol=1e-9)
    found = {}
    for iid, name in small_scene.names.items():
        if name in ("floor", "table_top"):
            found[name] = _matching_candidate(candidates, small_scene.planes[iid])
    assert set(found) == {"floor", "table_top"}
    assert None not in found.values(), (found, candidates)
    assert found["floor"] != found["table_top"]


def test_scores_from_given_colours_and_pooled_proposals_are_the_same(small_frame, small_normals, hierarchy, scores):
    """What the pipeline computes beside other stages (the frame's colours, PCL's pooled proposals)
    gives the scores computed inside score_nodes."""
    config = geometric_config()
    colors = hsv_cone(small_frame.color)
    proposals = pool_plane_proposals(small_frame, small_normals, *propose_planes(small_frame, small_normals, config),
                                     config, colors)
    given = score_nodes(small_frame, small_normals, hierarchy, config, proposals, colors)
    for field in ("candidates", "plane_score", "object_score", "node_planes"):
        np.testing.assert_array_equal(getattr(given, field), getattr(scores, field), err_msg=field)
    assert (given.candidate_nodes == -1).any()  # PCL's proposals among the candidates
    with pytest.raises(TypeError, match="pool_plane_proposals"):
        score_nodes(small_frame, small_normals, hierarchy, config, propose_planes(small_frame, small_normals, config))


def test_no_two_candidates_are_the_same_plane(scores):
    c = scores.candidates
    for i in range(len(c)):
        for j in range(i + 1, len(c)):
            same_direction = angle_deg(c[i, :3], c[j, :3]) <= geometric_config().duplicate_plane_angle
            assert not (same_direction and abs(c[i, 3] - c[j, 3]) <= geometric_config().sigma_d), (i, j, c[i], c[j])


def test_node_candidates_are_not_redundant(small_frame, small_normals, hierarchy):
    """The documented duplicate rule, from each candidate node's own pixels: a later candidate is never
    explained by an earlier one (normals within ``duplicate_plane_angle`` and RMS within σd, widened)."""
    config = geometric_config(pcl_plane_candidates=False)
    s = score_nodes(small_frame, small_normals, hierarchy, config)
    assert (s.candidate_nodes >= 0).all() and len(s.candidates) >= 2
    points = []
    for node in s.candidate_nodes:
        mask = leaves_under(hierarchy.tree, node)[hierarchy.leaf_labels]
        x = small_frame.xyz[mask].astype(np.float64)
        points.append(x[np.isfinite(x).all(axis=1)])
    for i, plane_i in enumerate(s.candidates):
        x = points[i]
        own_rms = np.sqrt(np.mean((x @ plane_i[:3] + plane_i[3]) ** 2))
        slack = np.sqrt(config.sigma_d**2 + kinect_noise(np.sqrt(np.mean(x[:, 2] ** 2))) ** 2)
        for k in range(i):
            plane_k = s.candidates[k]
            rms_k = np.sqrt(np.mean((x @ plane_k[:3] + plane_k[3]) ** 2))
            aligned = angle_deg(plane_i[:3], plane_k[:3]) <= config.duplicate_plane_angle
            assert not (aligned and rms_k <= own_rms + slack), (i, k)


def test_pcl_planes_keep_at_full_resolution_only_the_pixels_near_them():
    """PCL's proposals come from the reduced frame; upsampled, their labels reach onto the edges of
    the boxes standing on the table, which must not count in the table's fit."""
    from scenecut3d.frame import Frame, Intrinsics, upsample
    from scenecut3d.geometry import estimate_normals

    h, w = 240, 320
    depth = np.full((h, w), 1.2, np.float32)  # a table top facing the camera
    boxes = np.zeros((h, w), bool)
    for row in range(30, 210, 45):
        for col in range(25, 300, 45):
            boxes[row + 1:row + 18, col + 1:col + 18] = True  # odd corners: their edges fall inside reduced pixels
    depth[boxes] = 1.05
    intrinsics = Intrinsics(w, h, 262.5, 262.5, (w - 1) / 2, (h - 1) / 2)
    frame = Frame.from_arrays(np.full((h, w, 3), 100, np.uint8), depth, intrinsics)
    work = frame.reduced(2)
    work_normals, _ = estimate_normals(work.xyz)
    labels, planes = propose_planes(work, work_normals, SceneCutConfig(min_plane_inliers=1000))
    assert len(planes) >= 1
    table = int(np.argmax(np.bincount(labels.ravel())[1:])) + 1
    full_labels = upsample(labels, 2, frame.shape)
    assert (full_labels[boxes] == table).any()  # the upsampled labels reach onto the boxes
    normals = upsample(work_normals, 2, frame.shape)
    pool = pool_plane_proposals(frame, normals, full_labels, planes)
    fitted = int(np.argmax(pool.own.count))
    assert pool.own.count[fitted] == ((full_labels == table) & ~boxes).sum()
    np.testing.assert_allclose(pool.own.sum_x[fitted, 2] / pool.own.count[fitted], 1.2, atol=1e-4)


def test_hsv_cone_is_opencvs_hsv_per_pixel_whatever_the_layout():
    # Every 7th of the 2**24 colours: the cone of OpenCV's HSV (hue in radians by np.deg2rad). Its
    # scalar code (an (N, 1, 3) image) and its vector code differ by at most an ulp of hue.
    codes = np.arange(0, 2**24, 7, dtype=np.uint32)
    rgb = np.stack([codes >> 16, (codes >> 8) & 255, codes & 255], axis=-1).astype(np.uint8)
    hsv = cv2.cvtColor(rgb.reshape(-1, 1, 3).astype(np.float32) * np.float32(1 / 255), cv2.COLOR_RGB2HSV)[:, 0]
    hue = np.deg2rad(hsv[:, 0])
    cone = hsv_cone(rgb)
    np.testing.assert_array_equal(cone[:, 2], hsv[:, 2])
    angle = np.arctan2(cone[:, 1], cone[:, 0]).astype(np.float64) % (2 * np.pi)
    saturated = hsv[:, 1] > 0.05
    np.testing.assert_allclose(np.hypot(cone[:, 0], cone[:, 1]), hsv[:, 1], rtol=1e-6, atol=1e-7)
    wrapped = np.abs((angle - hue.astype(np.float64) + np.pi) % (2 * np.pi) - np.pi)
    assert wrapped[saturated].max() < 1e-5
    # A colour's cone does not depend on where it lies: shifted rows, a Fortran-ordered image, a crop.
    for shift in (1, 5, 63):
        assert hsv_cone(rgb[shift:]).tobytes() == cone[shift:].tobytes()
    image = np.asfortranarray(rgb[: 1000 * 2396].reshape(1000, 2396, 3))
    assert hsv_cone(image).tobytes() == cone[: image.shape[0] * image.shape[1]].tobytes()
    assert hsv_cone(image[3:7, 11:500]).tobytes() == np.ascontiguousarray(hsv_cone(image)[3:7, 11:500]).tobytes()
    before = image.copy()
    hsv_cone(image)
    assert (image == before).all()  # the input is not written


def test_keep_plane_inliers_is_numpys_float32_distance_test():
    from scenecut3d import _native

    rng = np.random.default_rng(5)
    xyz = rng.normal(size=(60, 80, 3)).astype(np.float32)
    xyz[rng.random((60, 80)) < 0.1] = np.nan  # no point: never an inlier
    planes = rng.normal(size=(5, 4)).astype(np.float32)
    planes[:, :3] /= np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
    labels = rng.integers(0, 6, size=(60, 80)).astype(np.int32)
    kept = labels.copy()
    _native.keep_plane_inliers(kept, xyz, planes, 0.3)
    plane = planes[np.maximum(labels, 1) - 1]
    with np.errstate(invalid="ignore"):
        near = np.abs(np.einsum("hwi,hwi->hw", xyz, plane[..., :3]) + plane[..., 3]) <= 0.3
    np.testing.assert_array_equal(kept, np.where(near & (labels > 0), labels, 0))
    assert 0 < np.count_nonzero(kept) < np.count_nonzero(labels)  # the test separates something


def test_keep_plane_inliers_refuses_bad_labels_and_buffers():
    from scenecut3d import _native

    xyz = np.zeros((3, 4, 3), np.float32)
    planes = np.zeros((2, 4), np.float32)
    labels = np.zeros((3, 4), np.int32)
    labels[1, 2] = 3
    before = labels.copy()
    with pytest.raises(ValueError, match=r"labels must be in \[0, P=2\], got 3 at pixel \(1, 2\)"):
        _native.keep_plane_inliers(labels, xyz, planes, 0.1)
    np.testing.assert_array_equal(labels, before)  # nothing changed
    with pytest.raises(ValueError, match="writable C-contiguous"):
        _native.keep_plane_inliers(np.zeros((4, 3), np.int32).T, xyz, planes, 0.1)
    with pytest.raises(ValueError, match="max_distance must not be NaN"):
        _native.keep_plane_inliers(np.zeros((3, 4), np.int32), xyz, planes, float("nan"))
