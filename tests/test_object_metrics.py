"""Object-level Overlap / Boundary P-R-F and %75 (scenecut3d.evaluation.object_metrics): hand-made cases whose
numbers are worked out by hand, and a brute-force reference of the published formulas (UOIS-Net-3D / UCN)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from scenecut3d.evaluation import ObjectMetrics, object_metrics

H, W = 480, 640  # tolerance ceil(0.003 * 800) = 3 px

# A rectangle [a, b) x [c, d) has 2 h + 2 w border pixels (h = b - a, w = d - c) in the seg2bmap
# convention (pixels whose right / lower / lower-right neighbour differs).


def scene(objects: dict, plane_label=1, shape=(H, W)) -> np.ndarray:
    """A label image: ``plane_label`` everywhere, then each ``label: (a, b, c, d)`` rectangle."""
    img = np.full(shape, plane_label, dtype=np.int32)
    for label, (a, b, c, d) in objects.items():
        img[a:b, c:d] = label
    return img


A = (100, 120, 100, 120)  # 20 x 20: 400 px, border 80
B = (300, 310, 400, 410)  # 10 x 10: 100 px, border 40, far from A


def close(m: ObjectMetrics, **expected):
    for k, v in expected.items():
        assert getattr(m, k) == pytest.approx(v, abs=1e-12), (k, getattr(m, k), v)


# ------------------------------------------------------------------------------------------------
# Hand-made cases


def test_identity_scores_one():
    gt = scene({2: A, 3: B})
    m = object_metrics(gt, gt, pred_objects=[2, 3], gt_objects=[2, 3])
    assert m == ObjectMetrics(1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2, 2, 2)
    # other label values, same partition: the same scores
    pred = np.where(gt == 2, 17, np.where(gt == 3, 5, 9))
    assert object_metrics(pred, gt, pred_objects={17, 5}, gt_objects=[2, 3]) == m
    assert object_metrics(gt, gt, gt_objects=[2, 3], pred_objects=np.array([2, 3]))._asdict()["overlap_f"] == 1.0


def test_split_object():
    # one true object predicted as two halves of 200 px: one half is matched
    gt = scene({2: A})
    pred = scene({2: (100, 120, 100, 110), 3: (100, 120, 110, 120)})
    m = object_metrics(pred, gt, pred_objects=[2, 3], gt_objects=[2])
    # overlap: matched TP 200 over all 400 predicted object pixels, over the 400 true ones
    # boundary: of the matched half's 60 border pixels all but 13 of its inner side (rows 103..116) are
    # within 3 px of the true border (47); of the true 80, the left side (21), the top and bottom rows
    # up to 3 px beyond the half (2 x 13) are within 3 px of the half's border (47); the other half's 60
    # border pixels count as predicted but are unmatched
    close(m, overlap_precision=0.5, overlap_recall=0.5, overlap_f=0.5, boundary_precision=47 / 120,
          boundary_recall=47 / 80, boundary_f=2 * 47 / 200, share_75=0.0, n_pred_objects=2, n_gt_objects=1,
          n_detected_75=0)


def test_missing_object():
    gt = scene({2: A, 3: B})
    pred = scene({2: A})
    m = object_metrics(pred, gt, pred_objects=[2], gt_objects=[2, 3])
    close(m, overlap_precision=1.0, overlap_recall=400 / 500, overlap_f=2 * 0.8 / 1.8, boundary_precision=1.0,
          boundary_recall=80 / 120, boundary_f=2 * (2 / 3) / (5 / 3), share_75=0.5, n_pred_objects=1, n_gt_objects=2)


def test_extra_predicted_object():
    # a predicted object on the plane, where no true object is: a false positive of 100 px, 40 border px
    gt = scene({2: A})
    pred = scene({2: A, 3: B})
    m = object_metrics(pred, gt, pred_objects=[2, 3], gt_objects=[2])
    close(m, overlap_precision=400 / 500, overlap_recall=1.0, overlap_f=2 * 0.8 / 1.8, boundary_precision=80 / 120,
          boundary_recall=1.0, share_75=1.0, n_pred_objects=2, n_gt_objects=1, n_detected_75=1)


def test_no_objects_on_either_side():
    gt = scene({})
    both_empty = object_metrics(gt, gt, pred_objects=[], gt_objects=[])
    assert both_empty == ObjectMetrics(1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0, 0, 0)
    # true objects, nothing predicted: nothing wrong was said (P 1), nothing found (R 0, F 0)
    gt2 = scene({2: A})
    m = object_metrics(gt2, gt2, pred_objects=[], gt_objects=[2])
    assert m == ObjectMetrics(1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0, 1, 0)
    # predicted objects, none true: P 0, R 1, F 0
    m = object_metrics(gt2, gt2, pred_objects=[2], gt_objects=[])
    assert m == ObjectMetrics(0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1, 0, 0)
    # ids that are not in the image are not objects
    assert object_metrics(gt2, gt2, pred_objects=[2, 99], gt_objects=[2, 42]).n_pred_objects == 1


def test_default_objects_are_the_non_void_labels():
    gt = scene({2: A, 3: B}, plane_label=0)
    m = object_metrics(gt, gt)
    assert m.n_gt_objects == 2 and m.overlap_f == 1.0 and m.boundary_f == 1.0
    # void None: every label is an object, the background too
    assert object_metrics(gt, gt, void=None).n_gt_objects == 3


def test_void_pixels_are_ignored():
    gt = scene({2: A}, plane_label=1)
    gt[90:130, 90:130][gt[90:130, 90:130] == 1] = 0  # a void ring around the object
    gt[400:420, 10:30] = 0  # a void patch
    pred = scene({2: (90, 130, 90, 130), 5: (400, 420, 10, 30)}, plane_label=1)  # bleeds into the void ring;
    m = object_metrics(pred, gt, pred_objects=[2, 5], gt_objects=[2])  # 5 lies entirely on void
    assert m == ObjectMetrics(1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1, 1, 1)
    with pytest.raises(ValueError, match="entirely void"):
        object_metrics(pred, np.zeros_like(gt))


def test_planes_are_not_objects():
    gt = scene({2: A, 3: (200, 400, 0, 640)}, plane_label=1)  # 3: a table plane
    pred = scene({7: A, 8: (200, 400, 0, 640)}, plane_label=9)
    m = object_metrics(pred, gt, pred_objects=[7], gt_objects=[2])
    assert m == ObjectMetrics(1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1, 1, 1)
    # a plane predicted as an object: its pixels on a true (non-object) plane are false positives
    m = object_metrics(pred, gt, pred_objects=[7, 8], gt_objects=[2])
    close(m, overlap_precision=400 / (400 + 200 * 640), overlap_recall=1.0, share_75=1.0, n_pred_objects=2)
    assert m.boundary_precision < 0.1 and m.boundary_recall == 1.0


@pytest.mark.parametrize("shift, boundary_f", [(1, 1.0), (3, 1.0)])
def test_boundary_within_tolerance(shift, boundary_f):
    square = (100, 200, 100, 200)
    gt = scene({2: square})
    pred = scene({2: (100, 200, 100 + shift, 200 + shift)})
    m = object_metrics(pred, gt, pred_objects=[2], gt_objects=[2])
    assert m.boundary_f == boundary_f
    assert m.overlap_f == pytest.approx((100 - shift) / 100)


def test_boundary_beyond_tolerance():
    gt = scene({2: (100, 200, 100, 200)})  # border: the 101 x 101 ring rows 99..199, columns 99..199 (400 px)
    pred = scene({2: (100, 200, 105, 205)})  # shifted 5 px > 3 px
    m = object_metrics(pred, gt, pred_objects=[2], gt_objects=[2])
    # predicted border hits: top and bottom rows 96 + 3 px each (columns 104..202), 3 px at each end of
    # the left side (rows 100..102, 196..198, within 3 px of the true top and bottom rows), none of the
    # right side; the true border, by symmetry, as many
    assert m.boundary_precision == m.boundary_recall == 204 / 400
    assert m.boundary_f == pytest.approx(204 / 400)
    # a wider tolerance (0.0075: 6 px at 640x480) takes it in
    assert object_metrics(pred, gt, [2], [2], tolerance=0.0075).boundary_f == 1.0


def test_tolerance_scales_with_the_image():
    # 1280x960: ceil(0.003 * 1600) = 5 px, so a 5-px shift is within the tolerance
    gt = scene({2: (200, 400, 200, 400)}, shape=(960, 1280))
    pred = scene({2: (200, 400, 205, 405)}, shape=(960, 1280))
    assert object_metrics(pred, gt, [2], [2]).boundary_f == 1.0
    pred = scene({2: (200, 400, 206, 406)}, shape=(960, 1280))
    assert object_metrics(pred, gt, [2], [2]).boundary_f < 1.0


def test_threshold_of_share_75():
    gt = scene({2: A})
    pred = scene({2: (100, 120, 100, 117)})  # F = 2 * 340 / (400 + 340) = 0.919
    assert object_metrics(pred, gt, [2], [2]).share_75 == 1.0
    assert object_metrics(pred, gt, [2], [2], threshold=0.95).share_75 == 0.0


def test_invalid_inputs():
    gt = scene({2: A})
    with pytest.raises(TypeError, match="pred_labels"):
        object_metrics(gt.astype(float), gt)
    with pytest.raises(TypeError, match="gt_labels"):
        object_metrics(gt, gt > 1)
    with pytest.raises(ValueError, match="same shape"):
        object_metrics(gt[:10], gt)
    with pytest.raises(ValueError, match="2-D"):
        object_metrics(gt[0], gt[0])
    with pytest.raises(TypeError, match="pred_objects"):
        object_metrics(gt, gt, pred_objects="2")
    with pytest.raises(TypeError, match="gt_objects"):
        object_metrics(gt, gt, gt_objects=[2.5])
    with pytest.raises(TypeError, match="gt_objects"):
        object_metrics(gt, gt, gt_objects=5)
    with pytest.raises(TypeError, match="void"):
        object_metrics(gt, gt, void=1.5)
    with pytest.raises(ValueError, match="tolerance"):
        object_metrics(gt, gt, tolerance=-0.1)
    with pytest.raises(TypeError, match="tolerance"):
        object_metrics(gt, gt, tolerance="3")
    with pytest.raises(ValueError, match="threshold"):
        object_metrics(gt, gt, threshold=1.5)


# ------------------------------------------------------------------------------------------------
# Brute-force reference: loops over every pair, the published formulas written out pixel by pixel


def ref_border(mask: np.ndarray) -> np.ndarray:
    h, w = mask.shape
    out = np.zeros_like(mask)
    for y in range(h):
        for x in range(w):
            for dy, dx in ((0, 1), (1, 0), (1, 1)):
                if y + dy < h and x + dx < w and mask[y, x] != mask[y + dy, x + dx]:
                    out[y, x] = True
    return out


def ref_dilate(mask: np.ndarray, r: float) -> np.ndarray:
    out = np.zeros_like(mask)
    n = int(r)
    for y, x in zip(*np.nonzero(mask)):
        for dy in range(-n, n + 1):
            for dx in range(-n, n + 1):
                if dy * dy + dx * dx <= r * r and 0 <= y + dy < mask.shape[0] and 0 <= x + dx < mask.shape[1]:
                    out[y + dy, x + dx] = True
    return out


def reference(pred, gt, pred_objects, gt_objects, void, tolerance=0.003, threshold=0.75) -> ObjectMetrics:
    valid = gt != void
    pred_masks = [(pred == j) & valid for j in pred_objects if ((pred == j) & valid).any()]
    gt_masks = [(gt == i) & valid for i in gt_objects if ((gt == i) & valid).any()]
    ng, npred = len(gt_masks), len(pred_masks)
    if ng == 0 and npred == 0:
        return ObjectMetrics(1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0, 0, 0)
    if npred == 0:
        return ObjectMetrics(1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0, ng, 0)
    if ng == 0:
        return ObjectMetrics(0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, npred, 0, 0)
    r = math.ceil(tolerance * math.hypot(*gt.shape))
    tp = np.zeros((ng, npred))
    f = np.zeros((ng, npred))
    bhits = np.zeros((ng, npred, 2))
    for i, g in enumerate(gt_masks):
        for j, p in enumerate(pred_masks):
            tp[i, j] = np.count_nonzero(g & p)
            prec, rec = tp[i, j] / p.sum(), tp[i, j] / g.sum()
            if prec + rec > 0:
                assert 2 * prec * rec / (prec + rec) == pytest.approx(2 * tp[i, j] / (g.sum() + p.sum()))
            f[i, j] = 2 * tp[i, j] / (g.sum() + p.sum())  # the harmonic mean, written as the implementation does
            gb, pb = ref_border(g), ref_border(p)
            bhits[i, j] = (pb & ref_dilate(gb, r)).sum(), (gb & ref_dilate(pb, r)).sum()
    rows, cols = linear_sum_assignment(f, maximize=True)
    keep = tp[rows, cols] > 0
    rows, cols = rows[keep], cols[keep]
    op = tp[rows, cols].sum() / sum(p.sum() for p in pred_masks)
    orec = tp[rows, cols].sum() / sum(g.sum() for g in gt_masks)
    pb_all = sum(ref_border(p).sum() for p in pred_masks)
    gb_all = sum(ref_border(g).sum() for g in gt_masks)
    bp = bhits[rows, cols, 0].sum() / pb_all if pb_all else 1.0
    br = bhits[rows, cols, 1].sum() / gb_all if gb_all else 1.0

    def fm(a, b):
        return 0.0 if a + b == 0 else 2 * a * b / (a + b)

    det = int((f[rows, cols] > threshold).sum())
    return ObjectMetrics(op, orec, fm(op, orec), bp, br, fm(bp, br), det / ng, npred, ng, det)


def blocky(rng, shape, n_labels, block) -> np.ndarray:
    coarse = rng.integers(0, n_labels, size=(shape[0] // block + 1, shape[1] // block + 1))
    img = np.kron(coarse, np.ones((block, block), dtype=np.int64))[: shape[0], : shape[1]]
    noise = rng.random(shape) < 0.08
    img[noise] = rng.integers(0, n_labels, size=int(noise.sum()))
    return img


@pytest.mark.parametrize("seed", range(12))
def test_matches_brute_force_reference(seed):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(10, 18)), int(rng.integers(10, 22)))
    gt = blocky(rng, shape, int(rng.integers(2, 7)), int(rng.integers(2, 5)))
    pred = blocky(rng, shape, int(rng.integers(2, 9)), int(rng.integers(1, 5))) + 3
    gt_objects = [int(v) for v in np.unique(gt) if v != 0 and rng.random() < 0.8]
    pred_objects = [int(v) for v in np.unique(pred) if rng.random() < 0.8]
    tolerance = float(rng.choice([0.003, 0.05, 0.1, 0.15]))
    got = object_metrics(pred, gt, pred_objects, gt_objects, void=0, tolerance=tolerance)
    want = reference(pred, gt, pred_objects, gt_objects, 0, tolerance=tolerance)
    for k in ObjectMetrics._fields:
        assert getattr(got, k) == pytest.approx(getattr(want, k), abs=1e-12), (k, got, want)


@pytest.mark.parametrize("seed", range(8))
def test_matches_brute_force_reference_near_the_truth(seed):
    # predictions close to the truth (relabelled, a few pixels changed, a void region): matches at F > 0.75
    rng = np.random.default_rng(100 + seed)
    shape = (int(rng.integers(12, 20)), int(rng.integers(12, 24)))
    gt = blocky(rng, shape, int(rng.integers(3, 8)), int(rng.integers(3, 6)))
    pred = (gt * 7 + 2).copy()
    flip = rng.random(shape) < 0.06
    pred[flip] = rng.integers(0, 60, size=int(flip.sum()))
    gt_objects = [int(v) for v in np.unique(gt) if v not in (0, 1)]  # 1: a "plane"
    pred_objects = [int(v) for v in np.unique(pred) if v != 9]  # 9 = 1 * 7 + 2: the predicted plane
    got = object_metrics(pred, gt, pred_objects, gt_objects, void=0, tolerance=0.05)
    want = reference(pred, gt, pred_objects, gt_objects, 0, tolerance=0.05)
    assert want.n_detected_75 > 0
    for k in ObjectMetrics._fields:
        assert getattr(got, k) == pytest.approx(getattr(want, k), abs=1e-12), (k, got, want)
