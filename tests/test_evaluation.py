"""Tests for scenecut3d.evaluation (SEISM region measures, boundary P/R)."""

import math
import time

import numpy as np
import pytest
from scipy import sparse

from scenecut3d.evaluation import (
    boundary_pr_curve,
    boundary_prf,
    contingency,
    evaluate,
    f_op,
    f_region,
    instance_boundaries,
    segmentation_covering,
    swapped_segmentation_covering,
)

REGION_KEYS = ("sc", "ssc", "fr_precision", "fr_recall", "fr", "fop_precision", "fop_recall", "fop")


# ----------------------------------------------------------------------------
# Slow, obviously-correct reference: a literal pure-Python transcription of
# SEISM (intersection_matrix.hpp, sc.hpp, pri_fr.hpp, fop.hpp), one gt.
# ----------------------------------------------------------------------------
def ref_matrix(labels, gt, void):
    """Intersection matrix [segment][gt], regions relabelled in scanning order."""
    seg_ids, gt_ids, counts = {}, {}, {}
    for row_s, row_g in zip(np.asarray(labels).tolist(), np.asarray(gt).tolist()):
        for s, g in zip(row_s, row_g):
            if void is not None and g == void:
                continue
            i = seg_ids.setdefault(s, len(seg_ids))
            j = gt_ids.setdefault(g, len(gt_ids))
            counts[i, j] = counts.get((i, j), 0) + 1
    return [[counts.get((i, j), 0) for j in range(len(gt_ids))] for i in range(len(seg_ids))]


def ref_sc(m):
    n1, n2 = len(m), len(m[0])
    a = [sum(m[i][j] for j in range(n2)) for i in range(n1)]
    b = [sum(m[i][j] for i in range(n1)) for j in range(n2)]
    n = sum(a)
    total = 0.0
    for i in range(n1):
        best = 0.0
        for j in range(n2):
            best = max(best, m[i][j] / (a[i] + b[j] - m[i][j]))
        total += best * a[i]
    return total / n


def ref_transpose(m):
    return [list(col) for col in zip(*m)]


def ref_fr(m):
    n1, n2 = len(m), len(m[0])
    a = [sum(m[i][j] for j in range(n2)) for i in range(n1)]
    b = [sum(m[i][j] for i in range(n1)) for j in range(n2)]
    n = sum(a)
    s2 = sum(m[i][j] ** 2 for i in range(n1) for j in range(n2))
    n11 = (s2 - n) // 2
    n10 = (sum(x * x for x in a) - s2) // 2
    n01 = (sum(x * x for x in b) - s2) // 2
    p = 1.0 if n11 + n10 == 0 else n11 / (n11 + n10)
    r = 1.0 if n11 + n01 == 0 else n11 / (n11 + n01)
    return p, r, (0.0 if p + r == 0 else 2 * p * r / (p + r))


def ref_candidates(areas, n):
    # std::multimap<float64, uint32> iterated in reverse: largest first, and for
    # equal keys the reverse of insertion order.
    k = len(areas)
    order = sorted(range(k), key=lambda i: areas[i] / n)  # stable sort
    cand = [0] * k
    curr = 0.0
    for i in reversed(order):
        cand[i] = 1 if curr < 0.99 else 0
        curr += areas[i] / n
    return cand


def ref_fop(m, g_obj=0.9, g_part=0.25, beta=0.1):
    NC, OBJ, PART = 0, 1, 2
    n_part, n_gt = len(m), len(m[0])
    a = [sum(m[jj][ii] for ii in range(n_gt)) for jj in range(n_part)]
    b = [sum(m[jj][ii] for jj in range(n_part)) for ii in range(n_gt)]
    n = sum(a)
    cand_p, cand_g = ref_candidates(a, n), ref_candidates(b, n)
    cls_p, cls_g = [NC] * n_part, [NC] * n_gt
    prec_p, rec_g = [0.0] * n_part, [0.0] * n_gt
    for ii in range(n_gt):
        for jj in range(n_part):
            recall = m[jj][ii] / b[ii]
            precision = m[jj][ii] / a[jj]
            if cand_g[ii] and cand_p[jj]:
                if recall >= g_obj and precision >= g_obj:
                    cls_g[ii] = OBJ
                    cls_p[jj] = OBJ
                elif recall >= g_part and precision >= g_obj:
                    if cls_p[jj] == NC:
                        cls_p[jj] = PART
                elif recall >= g_obj and precision >= g_part:
                    cls_g[ii] = PART
            if precision >= g_obj and recall < g_obj:
                rec_g[ii] += recall
            elif recall >= g_obj and precision < g_obj:
                prec_p[jj] += precision
    obj_p = sum(c == OBJ for c in cls_p)
    part_p = sum(c == PART for c in cls_p)
    under = sum(prec_p[jj] for jj in range(n_part) if cls_p[jj] == NC and cand_p[jj])
    obj_g = sum(c == OBJ for c in cls_g)
    part_g = sum(c == PART for c in cls_g)
    over = sum(rec_g[ii] for ii in range(n_gt) if cls_g[ii] == NC and cand_g[ii])
    p = (obj_p + under + beta * part_p) / sum(cand_p)
    r = (obj_g + over + beta * part_g) / sum(cand_g)
    return p, r, (0.0 if p == 0 and r == 0 else 2 * p * r / (p + r))


def ref_evaluate(labels, gt, void):
    m = ref_matrix(labels, gt, void)
    fr, fop = ref_fr(m), ref_fop(m)
    return {
        "sc": ref_sc(m),
        "ssc": ref_sc(ref_transpose(m)),
        "fr_precision": fr[0],
        "fr_recall": fr[1],
        "fr": fr[2],
        "fop_precision": fop[0],
        "fop_recall": fop[1],
        "fop": fop[2],
        "n_segments": len(m),
        "n_gt": len(m[0]),
    }


def ref_boundary_prf(pred, gt, tolerance, void):
    """Brute force: every pair of pixels, Euclidean distance, same rules."""
    h, w = gt.shape
    tol = tolerance * math.hypot(h, w)
    gt_b = instance_boundaries(gt)
    if void is not None:
        nv = gt != void
        # borders are only between two non-void pixels
        gt_b = np.zeros_like(gt_b)
        for r in range(h):
            for c in range(w):
                if r > 0 and nv[r, c] and nv[r - 1, c] and gt[r, c] != gt[r - 1, c]:
                    gt_b[r, c] = True
                if c > 0 and nv[r, c] and nv[r, c - 1] and gt[r, c] != gt[r, c - 1]:
                    gt_b[r, c] = True
    voids = [(r, c) for r in range(h) for c in range(w) if void is not None and gt[r, c] == void]
    gts = [(r, c) for r in range(h) for c in range(w) if gt_b[r, c]]
    preds = [(r, c) for r in range(h) for c in range(w) if pred[r, c]]

    def near(p, pts):
        return any(math.hypot(p[0] - q[0], p[1] - q[1]) <= tol for q in pts)

    judged = lambda p: not near(p, voids)  # noqa: E731
    jp = [p for p in preds if judged(p)]
    jg = [g for g in gts if judged(g)]
    mp = sum(near(p, gts) for p in jp)
    mg = sum(near(g, preds) for g in jg)
    p = 1.0 if not jp else mp / len(jp)
    r = 1.0 if not jg else mg / len(jg)
    return p, r, (0.0 if p + r == 0 else 2 * p * r / (p + r))


def random_pair(rng):
    """Small random (labels, gt) with structure: merges, splits, noise, void."""
    h, w = (int(v) for v in rng.integers(1, 14, size=2))
    k = int(rng.integers(1, 7))
    if rng.random() < 0.25:  # unstructured
        gt = rng.integers(0, k + 1, size=(h, w))
        seg = rng.integers(0, k + 2, size=(h, w))
        return seg, gt
    bh, bw = (int(v) for v in rng.integers(1, 6, size=2))
    coarse = rng.integers(0, k + 1, size=(-(-h // bh), -(-w // bw)))
    gt = np.kron(coarse, np.ones((bh, bw), dtype=int))[:h, :w]
    seg = rng.permutation(k + 3)[gt] % int(rng.integers(1, k + 3))  # relabel + merges
    for _ in range(int(rng.integers(0, 3))):  # splits: paste rectangles
        r0, c0 = int(rng.integers(0, h)), int(rng.integers(0, w))
        seg[r0 : r0 + int(rng.integers(1, 5)), c0 : c0 + int(rng.integers(1, 5))] = rng.integers(0, 20)
    flips = rng.random((h, w)) < rng.choice([0.0, 0.02, 0.1])  # tiny regions
    seg = np.where(flips, rng.integers(0, 30, size=(h, w)), seg)
    return seg, gt


# ----------------------------------------------------------------------------
# Hand-computed cases
# ----------------------------------------------------------------------------
# gt: two 4-px regions          seg: S1 = 6 px (cols 0-2), S2 = 2 px (col 3)
#   1 1 2 2                       1 1 1 2
#   1 1 2 2                       1 1 1 2
# N = 8; intersections S1∩G1 = 4, S1∩G2 = 2, S2∩G2 = 2.
GT_A = np.array([[1, 1, 2, 2], [1, 1, 2, 2]])
SEG_A = np.array([[1, 1, 1, 2], [1, 1, 1, 2]])


def test_hand_case_covering():
    # IoU(S1,G1) = 4/(6+4-4) = 2/3, IoU(S1,G2) = 2/(6+4-2) = 1/4, IoU(S2,G2) = 2/(2+4-2) = 1/2
    # SC  = (6 * 2/3 + 2 * 1/2) / 8 = 5/8
    # SSC = (4 * 2/3 + 4 * 1/2) / 8 = 7/12
    assert segmentation_covering(SEG_A, GT_A) == pytest.approx(5 / 8)
    assert swapped_segmentation_covering(SEG_A, GT_A) == pytest.approx(7 / 12)


def test_hand_case_f_region():
    # sum n_ij^2 = 16 + 4 + 4 = 24 -> n11 = (24 - 8)/2 = 8
    # sum a_i^2  = 36 + 4 = 40     -> n10 = (40 - 24)/2 = 8
    # sum b_j^2  = 16 + 16 = 32    -> n01 = (32 - 24)/2 = 4
    # P = 8/16 = 1/2, R = 8/12 = 2/3, F = 2(1/2)(2/3)/(7/6) = 4/7
    p, r, f = f_region(SEG_A, GT_A)
    assert (p, r, f) == pytest.approx((1 / 2, 2 / 3, 4 / 7))


def test_hand_case_f_op():
    # All four regions are candidates (N < 100 px: the 99 % cut cannot drop any).
    # (S1,G1): p = 4/6, r = 1   -> r >= .9, .25 <= p < .9: G1 is a PART; frag(S1) += 2/3
    # (S1,G2): p = 2/6, r = 1/2 -> nothing
    # (S2,G2): p = 1,   r = 1/2 -> p >= .9, .25 <= r < .9: S2 is a PART; frag(G2) += 1/2
    # P = (0 objects + 2/3 [S1 unclassified] + 0.1 * 1 part) / 2 = 23/60
    # R = (0 objects + 1/2 [G2 unclassified] + 0.1 * 1 part) / 2 = 3/10
    # F = 2PR/(P+R) = 69/205
    p, r, f = f_op(SEG_A, GT_A)
    assert (p, r, f) == pytest.approx((23 / 60, 3 / 10, 69 / 205))


def test_hand_case_evaluate_dict():
    res = evaluate(SEG_A, GT_A)
    assert set(res) == set(REGION_KEYS) | {"n_segments", "n_gt"}
    assert res["n_segments"] == 2 and res["n_gt"] == 2
    assert res["sc"] == pytest.approx(5 / 8)
    assert res["ssc"] == pytest.approx(7 / 12)
    assert res["fr"] == pytest.approx(4 / 7)
    assert res["fop"] == pytest.approx(69 / 205)
    assert all(isinstance(res[k], float) for k in REGION_KEYS)
    assert isinstance(res["n_segments"], int) and isinstance(res["n_gt"], int)


def test_single_region_segmentation():
    # gt:  1 1 1 2      |G1| = 6, |G2| = 1, |G3| = 1, N = 8; seg = one region of 8 px.
    #      1 1 1 3
    # SSC = sum_G |G| * (|G|/N) / N = (36 + 1 + 1)/64 = 38/64
    # SC  = 8 * max_G |G|/8 / 8 = 6/8
    # FR: sum n^2 = 38, n11 = 15, n10 = (64-38)/2 = 13, n01 = 0 -> P = 15/28, R = 1
    # FOP: candidates all (N < 100); (S,G1): p = 6/8 < .9, r = 1 -> G1 PART, frag(S) += 3/4
    #      (S,G2), (S,G3): p = 1/8 < .25 -> not parts, frag(S) += 1/8 each (S unclassified)
    #      P = (3/4 + 1/8 + 1/8) / 1 = 1;  R = (0.1 [G1 part] + 0 + 0) / 3 = 1/30
    gt = np.array([[1, 1, 1, 2], [1, 1, 1, 3]])
    seg = np.full_like(gt, 4)
    assert swapped_segmentation_covering(seg, gt) == pytest.approx(38 / 64)
    assert segmentation_covering(seg, gt) == pytest.approx(6 / 8)
    assert f_region(seg, gt)[:2] == pytest.approx((15 / 28, 1.0))
    p, r, f = f_op(seg, gt)
    assert (p, r) == pytest.approx((1.0, 1 / 30))
    assert f == pytest.approx(2 * (1 / 30) / (1 + 1 / 30))


def test_segmentation_label_zero_is_an_ordinary_region():
    # An all-zero segmentation ("everything unassigned") is the flat one-region segmentation.
    gt = np.array([[1, 1, 1, 2], [1, 1, 1, 3]])
    assert evaluate(np.zeros_like(gt), gt) == evaluate(np.full_like(gt, 7), gt)
    # ... and zeros mixed with other labels form one region, not singletons.
    seg = np.array([[0, 0, 0, 5], [0, 0, 0, 6]])
    assert evaluate(seg, gt)["sc"] == 1.0
    assert evaluate(seg, gt)["n_segments"] == 3


def test_fop_area_cutoff_drops_smallest_one_percent():
    # 10x10 gt: G_big = 99 px, G_small = 1 px; seg = one region.
    # GT candidates: G_big (area before it 0), G_small: area before = 0.99, not < 0.99 -> dropped.
    # (S, G_big): p = 0.99, r = 1 -> OBJECT.  P = 1/1, R = 1/1, F = 1.
    gt = np.ones((10, 10), dtype=int)
    gt[9, 9] = 2
    seg = np.zeros_like(gt)
    assert f_op(seg, gt) == pytest.approx((1.0, 1.0, 1.0))
    # Without the cut (area_percentile=1) G_small counts as a missed candidate: R = 1/2.
    assert f_op(seg, gt, area_percentile=1.0)[1] == pytest.approx(0.5)


def test_fop_area_cutoff_tie_break_follows_scan_order():
    # 10x20 gt: big = 196 px (label 5), A = 2 px at (0,0),(0,1) (label 7),
    # B = 2 px at (9,18),(9,19) (label 9).  Fractions 0.98, 0.01, 0.01: after big and one
    # 2-px region the running area is 0.99, so only one of A, B is a candidate.  SEISM takes
    # equal areas in reverse insertion (= scan) order: B (seen last) is the candidate.
    # seg: S' = B plus (9,17) (3 px), S1 = the rest (197 px).
    #   (S1,big): p = 195/197, r = 195/196 -> OBJECT
    #   (S',B):   p = 2/3, r = 1           -> B is a PART (B is a candidate); frag(S') += 2/3
    #   S' is a candidate (area before it 0.985) and unclassified.
    #   P = (1 + 2/3)/2 = 5/6, R = (1 + 0.1)/2 = 11/20, F = 55/83
    gt = np.full((10, 20), 5)
    gt[0, 0:2] = 7
    gt[9, 18:20] = 9
    seg = np.ones_like(gt)
    seg[9, 17:20] = 2
    assert f_op(seg, gt) == pytest.approx((5 / 6, 11 / 20, 55 / 83))
    assert f_op(seg, gt, void=None) == pytest.approx((5 / 6, 11 / 20, 55 / 83))
    # The label values do not decide the tie (swap ids of A and B): same result.
    gt_swapped = np.where(gt == 7, 9, np.where(gt == 9, 7, gt))
    assert f_op(seg, gt_swapped) == f_op(seg, gt)
    # Rotated by 180 degrees, B is seen first, so A is the candidate: A is unclassified with
    # no fragments -> R = 1/2, P = 5/6, F = 5/8.
    assert f_op(seg[::-1, ::-1], gt[::-1, ::-1]) == pytest.approx((5 / 6, 1 / 2, 5 / 8))
    # Both agree with the literal SEISM transcription.
    for s, g in ((seg, gt), (seg[::-1, ::-1], gt[::-1, ::-1])):
        assert f_op(s, g) == pytest.approx(ref_fop(ref_matrix(s, g, 0)), abs=1e-12)


def test_fop_region_matched_only_by_a_dropped_region_gets_no_credit():
    # 10x20 gt: big = 196 px (label 5), X = 2 px at (0,0),(0,1), G = 2 px at (4,10),(4,11).
    #   GT candidates: big, then the tie X/G in reverse scan order -> G; X is dropped.
    # seg: S = G's pixels, C = (6,0),(6,1), D = (8,5),(8,6), big' = the other 194 px (incl. X).
    #   Fractions 0.97, 0.01 x 3; reverse scan order D, C, S -> S is dropped (area before 0.99).
    # (big',big): p = 192/194, r = 192/196 -> OBJECT.  (S,G): p = r = 1 but S is not a
    # candidate: no classification and, both ratios being >= 0.9, no fragment credit either.
    # C, D: p = 1, r = 2/196 against big -> unclassified, no fragments.
    # P = (1 object + 0 + 0)/3 = 1/3, R = (1 object + 0 [G])/2 = 1/2, F = 2/5.
    gt = np.full((10, 20), 5)
    gt[0, 0:2] = 7
    gt[4, 10:12] = 9
    seg = np.ones_like(gt)
    seg[4, 10:12] = 3
    seg[6, 0:2] = 4
    seg[8, 5:7] = 6
    assert f_op(seg, gt) == pytest.approx((1 / 3, 1 / 2, 2 / 5))
    assert f_op(seg, gt) == pytest.approx(ref_fop(ref_matrix(seg, gt, 0)), abs=1e-12)


def test_identity_gives_one_for_all():
    rng = np.random.default_rng(1)
    gt = np.kron(rng.integers(0, 6, size=(6, 8)), np.ones((5, 5), dtype=int))
    gt[rng.random(gt.shape) < 0.05] = 0  # void speckle, also 1-px holes
    for seg in (gt, gt * 3 + 11, rng.permutation(100)[gt]):
        res = evaluate(seg, gt)
        for key in REGION_KEYS:
            assert res[key] == pytest.approx(1.0), key
        assert res["n_segments"] == res["n_gt"] == len(np.unique(gt[gt != 0]))
    assert evaluate(gt, gt, void=None)["fop"] == pytest.approx(1.0)


def test_void_pixels_never_change_scores():
    # GT_A with a void column appended: whatever the segmentation says there, the scores
    # are those of the 2x4 case.
    ref = evaluate(SEG_A, GT_A)
    rng = np.random.default_rng(2)
    gt = np.hstack([GT_A, np.zeros((2, 1), dtype=int)])
    for _ in range(5):
        seg = np.hstack([SEG_A, rng.integers(0, 4, size=(2, 1))])
        res = evaluate(seg, gt)
        assert res == pytest.approx(ref)
    # A segment living only on void is not a segment.
    seg = np.hstack([SEG_A, np.full((2, 1), 99)])
    assert evaluate(seg, gt)["n_segments"] == 2
    # Another void label.
    gt255 = np.where(gt == 0, 255, gt)
    assert evaluate(seg, gt255, void=255) == pytest.approx(ref)
    # Void scattered inside regions: equal to evaluating the non-void pixels only.
    gt = np.kron(rng.integers(1, 5, size=(4, 5)), np.ones((3, 3), dtype=int))
    seg = rng.integers(0, 4, size=gt.shape)
    mask = rng.random(gt.shape) < 0.3
    gt_void = np.where(mask, 0, gt)
    keep = ~mask
    flat = evaluate(seg[keep].reshape(1, -1), gt[keep].reshape(1, -1))
    # (the 1-row image has a different scan order, which only matters for fop ties)
    for key in ("sc", "ssc", "fr_precision", "fr_recall", "fr"):
        assert evaluate(seg, gt_void)[key] == pytest.approx(flat[key])


def test_void_none_uses_every_pixel():
    gt = np.array([[0, 0, 1, 1]])
    seg = np.array([[0, 0, 1, 1]])
    assert evaluate(seg, gt, void=None)["n_gt"] == 2
    assert evaluate(seg, gt)["n_gt"] == 1


def test_permutation_of_label_ids_changes_nothing():
    rng = np.random.default_rng(3)
    for _ in range(30):
        seg, gt = random_pair(rng)
        base = evaluate(seg, gt, void=None)
        ids_s = rng.permutation(1000)[: seg.max() + 1] - 500
        ids_g = rng.choice(np.arange(-(2**40), 2**40, 2**30), size=gt.max() + 1, replace=False)
        res = evaluate(ids_s[seg], ids_g[gt], void=None)
        assert res == base  # exactly: same table in the same (scan) order
        res_u = evaluate(seg.astype(np.uint8), gt.astype(np.uint16), void=None)
        assert res_u == base


def test_sc_ssc_swap_symmetry():
    rng = np.random.default_rng(4)
    for _ in range(30):
        a, b = random_pair(rng)
        assert segmentation_covering(a, b, void=None) == pytest.approx(
            swapped_segmentation_covering(b, a, void=None), abs=1e-14
        )
        p, r, _ = f_region(a, b, void=None)
        assert f_region(b, a, void=None)[:2] == pytest.approx((r, p), abs=1e-14)


def test_contingency_table():
    c = contingency(SEG_A, GT_A)
    assert isinstance(c.table, sparse.coo_matrix)
    np.testing.assert_array_equal(c.table.toarray(), [[4, 2], [0, 2]])
    np.testing.assert_array_equal(c.seg_sizes, [6, 2])
    np.testing.assert_array_equal(c.gt_sizes, [4, 4])
    np.testing.assert_array_equal(c.seg_labels, [1, 2])
    np.testing.assert_array_equal(c.gt_labels, [1, 2])
    assert c.n_pixels == 8
    # Rows/columns in first-appearance order, not label order; void removed.
    gt = np.array([[0, 9, 9], [3, 3, 0]])
    seg = np.array([[5, 8, 2], [2, 8, 5]])
    c = contingency(seg, gt)
    np.testing.assert_array_equal(c.seg_labels, [8, 2])
    np.testing.assert_array_equal(c.gt_labels, [9, 3])
    np.testing.assert_array_equal(c.table.toarray(), [[1, 1], [1, 1]])
    assert c.n_pixels == 4
    rng = np.random.default_rng(5)
    for _ in range(30):
        seg, gt = random_pair(rng)
        void = 0 if (gt != 0).any() else None
        np.testing.assert_array_equal(contingency(seg, gt, void).table.toarray(), ref_matrix(seg, gt, void))


def test_matches_reference_implementation():
    rng = np.random.default_rng(6)
    n_checked = 0
    for _ in range(400):
        seg, gt = random_pair(rng)
        void = None if rng.random() < 0.3 else 0
        if void == 0 and not (gt != 0).any():
            with pytest.raises(ValueError):
                evaluate(seg, gt, void)
            continue
        res, ref = evaluate(seg, gt, void), ref_evaluate(seg, gt, void)
        assert res["n_segments"] == ref["n_segments"] and res["n_gt"] == ref["n_gt"]
        for key in REGION_KEYS:
            assert res[key] == pytest.approx(ref[key], abs=1e-12), (key, seg, gt, void)
        n_checked += 1
    assert n_checked > 300


def test_reference_cases_exercising_the_area_cutoff():
    # 12x12 images with many 1-px regions so that regions fall beyond 99 % of the area.
    rng = np.random.default_rng(7)
    dropped = 0
    for _ in range(60):
        gt = np.kron(rng.integers(1, 4, size=(3, 3)), np.ones((4, 4), dtype=int))
        seg = gt.copy()
        for arr in (gt, seg):
            idx = rng.choice(arr.size, size=int(rng.integers(1, 4)), replace=False)
            arr.flat[idx] = 50 + np.arange(idx.size) + rng.integers(0, 3)
        m = ref_matrix(seg, gt, 0)
        b = [sum(col) for col in zip(*m)]
        dropped += len(b) - sum(ref_candidates(b, sum(b)))
        assert f_op(seg, gt) == pytest.approx(ref_fop(m), abs=1e-12)
    assert dropped > 0


# ----------------------------------------------------------------------------
# Degenerate inputs
# ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "func",
    [evaluate, segmentation_covering, swapped_segmentation_covering, f_region, f_op, contingency],
)
def test_invalid_inputs_raise(func):
    gt = np.array([[1, 2], [1, 2]])
    with pytest.raises(TypeError, match="labels"):
        func(gt.astype(float), gt)
    with pytest.raises(TypeError, match="gt"):
        func(gt, gt.astype(float))
    with pytest.raises(TypeError, match="labels"):
        func(gt > 1, gt)
    with pytest.raises(ValueError, match="2-D"):
        func(gt.ravel(), gt.ravel())
    with pytest.raises(ValueError, match="2-D"):
        func(gt[None], gt[None])
    with pytest.raises(ValueError, match="same shape"):
        func(gt[:, :1], gt)
    with pytest.raises(ValueError, match="empty"):
        func(np.zeros((0, 3), int), np.zeros((0, 3), int))
    with pytest.raises(ValueError, match="void"):
        func(gt, np.zeros_like(gt))
    with pytest.raises(TypeError, match="void"):
        func(gt, gt, void=1.5)


def test_invalid_fop_parameters():
    with pytest.raises(ValueError, match="gamma_obj"):
        f_op(SEG_A, GT_A, gamma_obj=0.5)
    with pytest.raises(ValueError, match="gamma_part"):
        f_op(SEG_A, GT_A, gamma_part=0.95)


def test_single_pixel_image():
    one = np.array([[3]])
    res = evaluate(one, one)
    assert all(res[k] == 1.0 for k in REGION_KEYS)


# ----------------------------------------------------------------------------
# Boundaries
# ----------------------------------------------------------------------------
def test_instance_boundaries_lower_right_side():
    labels = np.array(
        [
            [1, 1, 2],
            [1, 1, 2],
            [3, 3, 3],
        ]
    )
    expected = np.array(
        [
            [0, 0, 1],
            [0, 0, 1],
            [1, 1, 1],
        ],
        dtype=bool,
    )
    np.testing.assert_array_equal(instance_boundaries(labels), expected)
    assert not instance_boundaries(np.ones((4, 5), int)).any()
    with pytest.raises(TypeError):
        instance_boundaries(labels.astype(float))
    with pytest.raises(ValueError):
        instance_boundaries(np.zeros((0, 2), int))


def _split_gt(h=40, w=40, col=20):
    gt = np.ones((h, w), dtype=int)
    gt[:, col:] = 2
    return gt  # gt border: column `col`, h pixels


def test_boundary_prf_shifted_boundary():
    gt = _split_gt()
    pred = np.zeros(gt.shape, bool)
    pred[:, 22] = True  # shifted by 2 px
    diag = math.hypot(40, 40)  # 56.57 px
    assert boundary_prf(pred, gt, tolerance=2.5 / diag) == pytest.approx((1, 1, 1))
    assert boundary_prf(pred, gt, tolerance=0.05) == pytest.approx((1, 1, 1))  # 2.83 px
    assert boundary_prf(pred, gt, tolerance=1.5 / diag) == pytest.approx((0, 0, 0))
    assert boundary_prf(pred, gt, tolerance=0.0) == pytest.approx((0, 0, 0))
    # Exact boundary at zero tolerance.
    assert boundary_prf(instance_boundaries(gt), gt, tolerance=0.0) == pytest.approx((1, 1, 1))
    # Half the border predicted: P = 1, R = 1/2, F = 2/3.
    half = np.zeros(gt.shape, bool)
    half[:20, 20] = True
    assert boundary_prf(half, gt, tolerance=0.0) == pytest.approx((1, 0.5, 2 / 3))


def test_boundary_prf_float_map_threshold():
    gt = _split_gt()
    prob = np.zeros(gt.shape)
    prob[:, 21] = 0.7  # true boundary, 1 px off
    prob[:, 5] = 0.3  # spurious
    assert boundary_prf(prob, gt, tolerance=0.05) == pytest.approx((1, 1, 1))
    # threshold 0.2: 40 spurious pixels more -> P = 40/80
    assert boundary_prf(prob, gt, tolerance=0.05, threshold=0.2) == pytest.approx((0.5, 1, 2 / 3))
    assert boundary_prf(prob, gt, tolerance=0.05, threshold=0.7)[0] == 1.0  # >= threshold


def test_boundary_prf_void_excluded():
    gt = _split_gt()
    gt[:, :8] = 0  # void strip; the void/1 border at column 8 is not a gt border
    prob = np.zeros(gt.shape)
    prob[:, 21] = 0.7
    prob[:, 5] = 0.3  # inside void: not judged
    prob[:, 9] = 0.3  # 1 px from void, within tolerance (2.83 px): not judged
    assert boundary_prf(prob, gt, tolerance=0.05, threshold=0.2) == pytest.approx((1, 1, 1))
    assert boundary_prf(prob, gt, tolerance=0.05, threshold=0.2, void=None)[0] < 1
    # A gt border close to void that nobody predicts is not a miss.
    gt2 = gt.copy()
    gt2[:, 8:9] = 3  # borders at columns 8 (void/3: none) and 9 (3/1: 2 px from void)
    pred = prob >= 0.5
    assert boundary_prf(pred, gt2, tolerance=0.05) == pytest.approx((1, 1, 1))
    with pytest.raises(ValueError, match="void"):
        boundary_prf(pred, np.zeros_like(gt))


def test_boundary_prf_empty_conventions():
    gt = _split_gt()
    none = np.zeros(gt.shape, bool)
    assert boundary_prf(none, gt) == (1.0, 0.0, 0.0)  # nothing predicted
    flat = np.ones_like(gt)
    assert boundary_prf(none, flat) == (1.0, 1.0, 1.0)  # nothing to find, nothing predicted
    some = none.copy()
    some[3, 3] = True
    assert boundary_prf(some, flat) == (0.0, 1.0, 0.0)


def test_boundary_prf_invalid_inputs():
    gt = _split_gt()
    with pytest.raises(ValueError, match="same shape"):
        boundary_prf(np.zeros((3, 3), bool), gt)
    with pytest.raises(ValueError, match="tolerance"):
        boundary_prf(np.zeros(gt.shape, bool), gt, tolerance=-0.1)
    with pytest.raises(TypeError, match="gt"):
        boundary_prf(np.zeros(gt.shape, bool), gt.astype(float))
    with pytest.raises(ValueError, match="NaN"):
        boundary_prf(np.full(gt.shape, np.nan), gt)


def test_boundary_prf_matches_brute_force():
    rng = np.random.default_rng(8)
    for _ in range(25):
        h, w = (int(v) for v in rng.integers(2, 11, size=2))
        gt = np.kron(rng.integers(0, 4, size=(4, 4)), np.ones((3, 3), dtype=int))[:h, :w]
        if not (gt != 0).any():
            gt[0, 0] = 1
        pred = rng.random((h, w)) < 0.25
        tolerance = float(rng.choice([0.0, 0.05, 0.1, 0.2]))
        void = None if rng.random() < 0.3 else 0
        assert boundary_prf(pred, gt, tolerance, void) == pytest.approx(
            ref_boundary_prf(pred, gt, tolerance, void), abs=1e-12
        )


def test_boundary_pr_curve_matches_prf_at_each_threshold():
    rng = np.random.default_rng(9)
    gt = np.kron(rng.integers(0, 5, size=(6, 7)), np.ones((7, 7), dtype=int))
    prob = np.clip(0.6 * instance_boundaries(gt) + 0.5 * rng.random(gt.shape), 0, 1)
    thresholds = np.linspace(0.05, 0.95, 19)
    curve = boundary_pr_curve(prob, gt, thresholds=thresholds, tolerance=0.02)
    for t, p, r, f in zip(thresholds, curve.precision, curve.recall, curve.f):
        assert (p, r, f) == pytest.approx(boundary_prf(prob, gt, 0.02, threshold=t), abs=1e-12)
    assert curve.ods_f == pytest.approx(curve.f.max())
    assert curve.ods_threshold in thresholds
    assert np.all(np.diff(curve.n_pred) <= 0)
    assert len(boundary_pr_curve(prob, gt).thresholds) == 99


def test_boundary_pr_curve_hand_case():
    gt = _split_gt()
    prob = np.zeros(gt.shape)
    prob[:, 21] = 0.8
    prob[:, 5] = 0.3
    c = boundary_pr_curve(prob, gt, thresholds=[0.2, 0.5, 0.9], tolerance=0.05)
    np.testing.assert_allclose(c.precision, [0.5, 1.0, 1.0])  # t=0.9: nothing predicted
    np.testing.assert_allclose(c.recall, [1.0, 1.0, 0.0])
    np.testing.assert_allclose(c.f, [2 / 3, 1.0, 0.0])
    assert c.ods_f == 1.0 and c.ods_threshold == 0.5
    np.testing.assert_array_equal(c.n_pred, [80, 40, 0])
    np.testing.assert_array_equal(c.n_gt, [40, 40, 40])


# ----------------------------------------------------------------------------
# Full-size sanity (no wall-clock assertion)
# ----------------------------------------------------------------------------
def test_full_frame_runs():
    h, w = 480, 640
    yy, xx = np.mgrid[:h, :w]
    rng = np.random.default_rng(10)
    seg = (yy // 48) * 10 + (xx // 64) + 1  # 100 segments, ids 1..100
    seg = np.where(rng.random((h, w)) < 0.01, 0, seg)  # some "unassigned" pixels
    gt = ((yy + 13) // 96) * 7 + ((xx + 29) // 91) + 1
    gt[:20] = 0
    t0 = time.perf_counter()
    res = evaluate(seg, gt)
    elapsed = time.perf_counter() - t0
    assert res["n_segments"] == 101
    assert all(0.0 <= res[k] <= 1.0 for k in REGION_KEYS)
    prf = boundary_prf(instance_boundaries(seg), gt)
    assert all(0.0 <= v <= 1.0 for v in prf)
    curve = boundary_pr_curve(rng.random((h, w)), gt, thresholds=5)
    assert curve.f.shape == (5,)
    print(f"evaluate on 640x480 with 101 segments: {elapsed * 1e3:.1f} ms")
