"""Hierarchy stage (scenecut3d.hierarchy): working-resolution factor, upsampling and the OWT-UCM tree."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from scenecut3d.boundary import BoundaryMap
from scenecut3d.config import SceneCutConfig
from scenecut3d.frame import reduction_factor, upsample
from scenecut3d.hierarchy import build_hierarchy

# -- reduction_factor ------------------------------------------------------------------------------


@pytest.mark.parametrize(("shape", "max_pixels", "expected"), [
    ((480, 640), 76_800, 2),
    ((960, 1280), 76_800, 4),
    ((240, 320), 76_800, 1),
    ((1, 1), 76_800, 1),
    ((481, 641), 76_800, 3),  # halving leaves 241 × 321 = 77 361 > 76 800 pixels
    ((100, 100), 64, 13),  # 8 × 8 = 64 fits, 9 × 9 at k = 12 does not
])
def test_reduction_factor_examples(shape, max_pixels, expected):
    assert reduction_factor(shape, max_pixels) == expected


def test_reduction_factor_is_the_smallest_that_fits():
    rng = np.random.default_rng(0)
    for _ in range(300):
        h, w = (int(v) for v in rng.integers(1, 3000, size=2))
        max_pixels = int(rng.integers(64, 200_000))
        k = reduction_factor((h, w), max_pixels)

        def size(f):
            return math.ceil(h / f) * math.ceil(w / f)

        assert isinstance(k, int) and k >= 1
        assert size(k) <= max_pixels, (h, w, max_pixels, k)
        assert all(size(j) > max_pixels for j in range(1, k)), (h, w, max_pixels, k)


# -- upsample --------------------------------------------------------------------------------------


def test_upsample_repeats_and_crops():
    image = np.arange(6).reshape(2, 3)
    out = upsample(image, 2, (3, 5))
    assert out.shape == (3, 5)
    v, u = np.mgrid[0:3, 0:5]
    np.testing.assert_array_equal(out, image[v // 2, u // 2])
    assert upsample(image, 1, (2, 3)) is image


def test_upsample_keeps_channels():
    image = np.random.default_rng(1).random((4, 5, 3)).astype(np.float32)
    out = upsample(image, 3, (11, 13))
    assert out.shape == (11, 13, 3) and out.dtype == np.float32
    np.testing.assert_array_equal(out[10, 12], image[3, 4])
    np.testing.assert_array_equal(out[5, 7], image[1, 2])


# -- build_hierarchy on a synthetic boundary map ---------------------------------------------------

N, LO, HI, T = 64, 16, 48, 2  # a 2-pixel square outline from 16 to 48 in a 64×64 map
MID = 31  # a weak vertical line splits the square's inside in two


def square_map(inner=0.25):
    s = np.zeros((N, N), dtype=np.float32)
    s[LO:HI, LO:LO + T] = s[LO:HI, HI - T:HI] = 1.0
    s[LO:LO + T, LO:HI] = s[HI - T:HI, LO:HI] = 1.0
    if inner:
        s[LO + T:HI - T, MID:MID + 2] = inner
    return s


@pytest.fixture(scope="module")
def square():
    strength = square_map()
    return strength, build_hierarchy(BoundaryMap(strength, np.zeros_like(strength)), SceneCutConfig())


def test_leaves_cover_the_image(square):
    _, h = square
    assert h.leaf_labels.shape == (N, N) and h.leaf_labels.dtype == np.int32
    np.testing.assert_array_equal(np.unique(h.leaf_labels), np.arange(h.n_leaves))
    assert h.n_leaves >= 3  # outside, and the two halves of the inside
    assert h.n_nodes == h.tree.num_vertices() and h.factor == 1


def test_altitudes_are_an_ultrametric_in_unit_range(square):
    _, h = square
    alt = h.altitudes
    assert alt.shape == (h.n_nodes,)
    assert ((alt >= 0) & (alt <= 1)).all()
    assert (alt[: h.n_leaves] == 0).all()
    assert (alt[h.parents] >= alt).all()
    assert (h.parents[:-1] > np.arange(h.n_nodes - 1)).all()  # parents above their children
    assert alt[h.tree.root()] > 0.3  # the square's outline is a strong contour


def test_ucm_is_high_on_the_outline_and_low_elsewhere(square):
    strength, h = square
    ucm = h.ucm()
    assert ucm.shape == (N, N) and ucm.dtype == np.float32
    outline = strength == 1.0
    near_outline = ndimage.binary_dilation(outline, iterations=1)
    near_any_line = ndimage.binary_dilation(strength > 0, iterations=1)
    assert (ucm[~near_any_line] == 0).all()
    strong = ucm > 0.4
    assert strong.any() and not strong[~near_outline].any()
    # the contour is closed: every row and column that crosses the square meets it on both sides
    for r in range(LO + T, HI - T):
        assert ucm[r, LO - 1:LO + T + 1].max() > 0.4 and ucm[r, HI - T - 1:HI + 1].max() > 0.4
        assert ucm[LO - 1:LO + T + 1, r].max() > 0.4 and ucm[HI - T - 1:HI + 1, r].max() > 0.4
    # the weak inside line is a weaker contour
    inner = ucm[LO + 2 * T:HI - 2 * T, MID - 1:MID + 3].max(axis=1)
    assert (inner > 0).all() and (inner < 0.4).all()


def test_horizontal_cuts(square):
    _, h = square
    inside = np.zeros((N, N), dtype=bool)
    inside[LO + T:HI - T, LO + T:HI - T] = True
    outside = np.ones((N, N), dtype=bool)
    outside[LO:HI, LO:HI] = False

    middle = h.horizontal_cut(0.4)
    assert middle.shape == (N, N) and middle.min() == 1
    assert np.unique(middle).size == 2
    assert np.unique(middle[inside]).size == 1 and np.unique(middle[outside]).size == 1
    assert middle[inside][0] != middle[outside][0]

    low = h.horizontal_cut(0.05)
    assert np.unique(low).size > 2
    left, right = inside.copy(), inside.copy()
    left[:, MID - 1:] = False
    right[:, :MID + 3] = False
    assert low[left][0] != low[right][0]
    # each region of the finer cut lies inside one region of the coarser one (nested segmentations)
    for region in np.unique(low):
        assert np.unique(middle[low == region]).size == 1

    assert np.unique(h.horizontal_cut(1.0)).size == 1


def test_no_boundary_gives_a_single_region():
    strength = np.zeros((20, 30), dtype=np.float32)
    h = build_hierarchy(BoundaryMap(strength, strength))
    assert (h.horizontal_cut(0.0) == 1).all()
    assert (h.ucm() == 0).all()


def test_factor_two_with_a_shape_that_is_not_a_multiple():
    strength = square_map()[:32, :32]  # a corner of the outline, at half resolution
    shape = (63, 64)
    h = build_hierarchy(BoundaryMap(strength, np.zeros_like(strength)), SceneCutConfig(), factor=2, shape=shape)
    assert h.factor == 2 and h.leaf_labels.shape == shape
    np.testing.assert_array_equal(h.leaf_labels, upsample(h.leaf_labels[::2, ::2], 2, shape))
    np.testing.assert_array_equal(np.unique(h.leaf_labels), np.arange(h.n_leaves))
    ucm = h.ucm()
    assert ucm.shape == shape
    np.testing.assert_array_equal(ucm, upsample(ucm[::2, ::2], 2, shape))
    assert ucm.max() > 0.4
    assert h.horizontal_cut(0.4).shape == shape
    assert np.unique(h.horizontal_cut(0.4)).size == 2  # inside and outside of the outline's corner


def test_default_shape_is_the_map_times_the_factor():
    strength = square_map()[:32, :32]
    h = build_hierarchy(BoundaryMap(strength, np.zeros_like(strength)), factor=3)
    assert h.leaf_labels.shape == (96, 96)


@pytest.mark.parametrize(("factor", "shape"), [(2, (70, 64)), (3, (64, 64)), (1, (64, 32)), (2, (62, 64))])
def test_mismatched_factor_and_shape_raise(factor, shape):
    strength = np.zeros((32, 32), dtype=np.float32)
    with pytest.raises(ValueError, match="reduced"):
        build_hierarchy(BoundaryMap(strength, strength), factor=factor, shape=shape)


def test_single_pixel_map():
    one = np.full((1, 1), 0.7, dtype=np.float32)
    h = build_hierarchy(BoundaryMap(one, np.zeros_like(one)))
    assert h.n_leaves == 1 and h.n_nodes == 1
    np.testing.assert_array_equal(h.altitudes, [0.0])
    np.testing.assert_array_equal(h.leaf_labels, [[0]])
    np.testing.assert_array_equal(h.ucm(), [[0.0]])
    np.testing.assert_array_equal(h.horizontal_cut(0.5), [[1]])


def test_single_pixel_map_enlarged():
    one = np.zeros((1, 1), dtype=np.float32)
    h = build_hierarchy(BoundaryMap(one, one), factor=2, shape=(2, 1))
    assert h.leaf_labels.shape == (2, 1) and (h.leaf_labels == 0).all()
    assert h.ucm().shape == (2, 1)
    assert (h.horizontal_cut(0.5) == 1).all()


# -- small regions absorbed before the cut (SceneCutConfig.min_segment_pixels) --------------------

def small_square_map():
    """The square outline with, outside it, a 6×6 box outlined by a strong ring and, beside it across a
    weak line, nothing: the box's inside (16 px) merges first with the ring around it."""
    s = square_map()
    s[2:12, 2:12] = 0.9
    s[4:10, 4:10] = 0.0
    return s


def test_small_regions_are_no_leaves_of_the_tree():
    strength = small_square_map()
    boundary = BoundaryMap(strength, np.zeros_like(strength))
    n_pixels = N * N
    config = SceneCutConfig(min_segment_pixels=round(100 * 640 * 480 / n_pixels))  # 100 px of this map
    plain = build_hierarchy(boundary, config)
    filtered = build_hierarchy(boundary, config, valid=np.ones((N, N), dtype=bool))
    plain_sizes = np.bincount(plain.leaf_labels.ravel())
    sizes = np.bincount(filtered.leaf_labels.ravel())
    assert plain_sizes.min() < 100 and (sizes >= 100).all()
    assert filtered.n_leaves < plain.n_leaves
    # the box's inside joins its ring, not the region beyond the ring
    assert len(np.unique(filtered.leaf_labels[4:10, 4:10])) == 1
    assert filtered.leaf_labels[5, 5] == filtered.leaf_labels[3, 3]
    # the large regions are untouched: the square's two halves and the outside stay apart
    assert len({filtered.leaf_labels[30, 20], filtered.leaf_labels[30, 40], filtered.leaf_labels[60, 60]}) == 3
    # absorbed pixels keep their segment but not their statistics; plain watershed regions form at level 0
    assert (filtered.scored_labels[filtered.scored_labels >= 0] == filtered.leaf_labels[filtered.scored_labels >= 0]).all()
    assert (filtered.scored_labels == -1).any() and not (filtered.scored_labels[30, 20:40] == -1).any()
    assert (filtered.levels[filtered.n_leaves:] == filtered.altitudes[filtered.n_leaves:]).all()
    np.testing.assert_array_equal(plain.scored_labels, plain.leaf_labels)


def test_regions_without_depth_are_always_absorbed():
    strength = square_map()
    boundary = BoundaryMap(strength, np.zeros_like(strength))
    plain = build_hierarchy(boundary, SceneCutConfig())
    valid = plain.leaf_labels != plain.leaf_labels[30, 20]  # the square's left half: a depth shadow, 449 px
    h = build_hierarchy(boundary, SceneCutConfig(min_segment_pixels=1), valid=valid)
    assert h.leaf_labels[30, 20] == h.leaf_labels[30, 40]  # joined the right half across the weak line
    assert (h.scored_labels[~valid] == -1).all()


def test_absorbing_everything_leaves_one_region():
    strength = square_map()
    h = build_hierarchy(BoundaryMap(strength, np.zeros_like(strength)), SceneCutConfig(min_segment_pixels=10**7),
                        valid=np.ones((N, N), dtype=bool))
    assert h.n_leaves == 1 and h.n_nodes == 1 and (h.leaf_labels == 0).all()
    assert h.horizontal_cut(0.5).max() == 1


def test_valid_mask_must_match_the_frame():
    strength = square_map()
    with pytest.raises(ValueError, match="valid must be"):
        build_hierarchy(BoundaryMap(strength, strength), valid=np.ones((N, N + 1), dtype=bool))
