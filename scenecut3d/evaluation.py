"""Supervised evaluation of flat segmentations against a ground-truth partition.

Region measures (as reported in Table I of SceneCut, ICRA 2018):

* segmentation covering ``sc`` and its swapped version ``ssc`` (the paper's
  "SSC" column is the covering of the ground truth by the segmentation),
* precision-recall for regions over pixel pairs ``fr`` (the "F region"
  column),
* precision-recall for objects and parts ``fop``,

all computed, as in SEISM, from the intersection (contingency) table between
the segmentation and the ground truth.  The table is built with one
``np.bincount`` over combined ``(segment, gt)`` keys (``np.unique`` when the
label range is too sparse), so a 640x480 frame is evaluated in milliseconds.

Boundary measures: precision-recall of a boundary map against the
ground-truth instance borders with a distance tolerance (BSDS convention),
computed with distance transforms instead of a bipartite matching.

Conventions
-----------
* Ground-truth pixels equal to ``void`` (default 0) are removed before
  anything is counted: they belong to no region of either partition and
  ``N`` is the number of non-void pixels.  ``void=None`` means there is no
  void label.
* Every segmentation label is a region, **including 0**.  The SceneCut
  pipeline writes 0 for "unassigned" pixels; those pixels are scored as one
  more region (all unassigned pixels together), which is what a flat
  segmentation means.  Map them to unique ids first if you want them scored
  as singletons, or to the void label of the ground truth if you want them
  ignored (edit ``gt``, not ``labels``).
* A segmentation label whose pixels all lie on ground-truth void does not
  exist for the evaluation (it is not counted in ``n_segments``).
* Region indices in the table are in order of first appearance in C
  (row-major) scanning order, like SEISM's ``relabel``.  The only place
  where the order matters is the tie-break between regions of exactly equal
  area at the 99 % area cut-off of ``fop``; using first appearance makes the
  result independent of the label values.

References
----------
.. [1] J. Pont-Tuset and F. Marques, "Supervised evaluation of image
   segmentation and object proposal techniques," IEEE TPAMI, vol. 38,
   no. 7, pp. 1465-1478, 2016.  Code: SEISM,
   https://github.com/jponttuset/seism (``src/measures/sc.hpp``,
   ``pri_fr.hpp``, ``fop.hpp``).
.. [2] P. Arbelaez, M. Maire, C. Fowlkes and J. Malik, "Contour detection
   and hierarchical image segmentation," IEEE TPAMI, vol. 33, no. 5,
   pp. 898-916, 2011.
"""

from __future__ import annotations

import numbers
from typing import NamedTuple

import numpy as np
from scipy import ndimage, sparse

__all__ = [
    "PRF",
    "Contingency",
    "BoundaryPRCurve",
    "contingency",
    "segmentation_covering",
    "swapped_segmentation_covering",
    "f_region",
    "f_op",
    "instance_boundaries",
    "boundary_prf",
    "boundary_pr_curve",
    "evaluate",
    "GAMMA_OBJ",
    "GAMMA_PART",
    "BETA",
    "AREA_PERCENTILE",
]

#: SEISM ``fop`` threshold for a region to be an object (both directions).
GAMMA_OBJ = 0.9
#: SEISM ``fop`` threshold for a region to be a part.
GAMMA_PART = 0.25
#: SEISM ``fop`` weight given to parts.
BETA = 0.1
#: SEISM ``fop`` keeps the largest regions up to this fraction of the area.
AREA_PERCENTILE = 0.99


class PRF(NamedTuple):
    """Precision, recall and F-measure (harmonic mean)."""

    precision: float
    recall: float
    f: float


class Contingency(NamedTuple):
    """Intersection table between a segmentation and a ground truth.

    Attributes
    ----------
    table : scipy.sparse.coo_matrix, shape (n_segments, n_gt), int64
        ``table[i, j]`` is the number of non-void pixels in segment ``i``
        and ground-truth region ``j``.  Rows and columns are in order of first
        appearance (row-major scan of the non-void pixels); entries are
        sorted row-major and all stored entries are non-zero.
    seg_sizes : ndarray of int64, shape (n_segments,)
        Non-void area of each segment (row sums).
    gt_sizes : ndarray of int64, shape (n_gt,)
        Area of each ground-truth region (column sums).
    seg_labels : ndarray, shape (n_segments,)
        Original segmentation label of each row.
    gt_labels : ndarray, shape (n_gt,)
        Original ground-truth label of each column.
    """

    table: sparse.coo_matrix
    seg_sizes: np.ndarray
    gt_sizes: np.ndarray
    seg_labels: np.ndarray
    gt_labels: np.ndarray

    @property
    def n_pixels(self) -> int:
        """Number of evaluated (non-void) pixels ``N``."""
        return int(self.seg_sizes.sum())


class BoundaryPRCurve(NamedTuple):
    """Boundary precision-recall curve of one image.

    The raw counts allow dataset-level (ODS) aggregation: sum the four count
    arrays over images, then compute P, R and F per threshold and take the
    maximum F.
    """

    thresholds: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    f: np.ndarray
    ods_f: float
    ods_threshold: float
    n_pred_matched: np.ndarray
    n_pred: np.ndarray
    n_gt_matched: np.ndarray
    n_gt: np.ndarray


# ----------------------------------------------------------------------------
# Input validation
# ----------------------------------------------------------------------------
def _as_label_image(x, name: str) -> np.ndarray:
    arr = np.asarray(x)
    if arr.dtype == np.bool_ or not np.issubdtype(arr.dtype, np.integer):
        raise TypeError(f"{name} must be an integer array, got dtype {arr.dtype}")
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array, got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} is empty (shape {arr.shape})")
    return arr


def _check_void(void):
    if void is None:
        return None
    if isinstance(void, (bool, np.bool_)) or not isinstance(void, numbers.Integral):
        raise TypeError(f"void must be an integer label or None, got {void!r}")
    return int(void)


def _check_pair(labels, gt, void):
    labels = _as_label_image(labels, "labels")
    gt = _as_label_image(gt, "gt")
    if labels.shape != gt.shape:
        raise ValueError(
            f"labels and gt must have the same shape, got {labels.shape} and {gt.shape}"
        )
    return labels, gt, _check_void(void)


# ----------------------------------------------------------------------------
# Contingency table
# ----------------------------------------------------------------------------
def _first_positions(index: np.ndarray, k: int) -> np.ndarray:
    """Position of the first occurrence of each value of ``index`` in [0, k)
    (``index.size`` for absent values); only run starts are scanned."""
    n = index.size
    starts = np.flatnonzero(index[1:] != index[:-1]) + 1
    starts = np.concatenate((np.zeros(1, dtype=starts.dtype), starts))
    first = np.full(k, n, dtype=np.intp)
    np.minimum.at(first, index[starts], starts)
    return first


def _compact(x: np.ndarray):
    """Map the values of 1-D integer ``x`` to 0..k-1 in first-appearance order.

    Returns ``(index, values, sizes)`` with ``values[index] == x``.
    """
    n = x.size
    lo, hi = x.min(), x.max()
    span = int(hi) - int(lo) + 1
    if span <= max(4 * n, 1 << 16):
        # Dense label range: bincount-based relabelling, O(n + span).
        if x.dtype.kind == "u":
            off = (x - lo).astype(np.intp, copy=False)
        else:
            off = x.astype(np.intp) - int(lo)
        counts = np.bincount(off, minlength=span)
        present = np.flatnonzero(counts)
        # Renumber in order of first appearance (SEISM's scanning-order relabel).
        present = present[np.argsort(_first_positions(off, span)[present])]
        lut = np.empty(span, dtype=np.intp)
        lut[present] = np.arange(present.size)
        if x.dtype.kind == "u":
            values = present.astype(x.dtype) + lo
        else:
            values = (present + int(lo)).astype(x.dtype)
        return lut[off], values, counts[present].astype(np.int64)
    values, index = np.unique(x, return_inverse=True)
    index = index.reshape(-1)
    k = values.size
    sizes = np.bincount(index, minlength=k).astype(np.int64)
    order = np.argsort(_first_positions(index, k))
    rank = np.empty(k, dtype=np.intp)
    rank[order] = np.arange(k)
    return rank[index], values[order], sizes[order]


class _Table:
    """Non-zero entries of the intersection table (internal, row-major)."""

    __slots__ = ("rows", "cols", "vals", "a", "b", "n", "seg_labels", "gt_labels")

    def __init__(self, labels, gt, void):
        seg = labels.reshape(-1)
        g = gt.reshape(-1)
        if void is not None:
            keep = g != void
            if not keep.any():
                raise ValueError("gt is entirely void: nothing to evaluate")
            if not keep.all():
                seg = seg[keep]
                g = g[keep]
        s_idx, self.seg_labels, self.a = _compact(seg)
        g_idx, self.gt_labels, self.b = _compact(g)
        self.n = int(seg.size)
        ns, ng = self.a.size, self.b.size
        key = s_idx * ng + g_idx
        if ns * ng <= max(4 * self.n, 1 << 20):
            counts = np.bincount(key, minlength=ns * ng)
            nz = np.flatnonzero(counts)
            vals = counts[nz]
        else:
            nz, vals = np.unique(key, return_counts=True)
        self.rows = nz // ng
        self.cols = nz % ng
        self.vals = vals.astype(np.int64)

    @property
    def n_seg(self) -> int:
        return int(self.a.size)

    @property
    def n_gt(self) -> int:
        return int(self.b.size)


def contingency(labels, gt, void=0) -> Contingency:
    """Intersection (contingency) table of a segmentation and a ground truth.

    Parameters
    ----------
    labels : (H, W) array_like of int
        Segmentation.  Every value, including 0, is a region.
    gt : (H, W) array_like of int
        Ground-truth partition.
    void : int or None, optional
        Ground-truth label of pixels to ignore (default 0).  They are removed
        before counting.  ``None``: no void label.

    Returns
    -------
    Contingency
        ``(table, seg_sizes, gt_sizes, seg_labels, gt_labels)`` where
        ``table`` is a ``scipy.sparse.coo_matrix`` of shape
        ``(n_segments, n_gt)``, rows = segments, columns = ground-truth
        regions (SEISM's ``intersection_matrix(partition, gt)``).

    Raises
    ------
    TypeError
        If an input is not an integer array.
    ValueError
        If the inputs are not 2-D, are empty, differ in shape, or ``gt`` is
        entirely void.

    References
    ----------
    .. [1] J. Pont-Tuset and F. Marques, "Supervised evaluation of image
       segmentation and object proposal techniques," IEEE TPAMI 38(7),
       2016.
    """
    t = _Table(*_check_pair(labels, gt, void))
    table = sparse.coo_matrix((t.vals, (t.rows, t.cols)), shape=(t.n_seg, t.n_gt))
    return Contingency(table, t.a, t.b, t.seg_labels, t.gt_labels)


# ----------------------------------------------------------------------------
# Region measures on the table
# ----------------------------------------------------------------------------
def _covering(t: _Table, over_segments: bool) -> float:
    iou = t.vals / (t.a[t.rows] + t.b[t.cols] - t.vals)
    if over_segments:
        best = np.zeros(t.n_seg)
        np.maximum.at(best, t.rows, iou)
        return float(best @ t.a) / t.n
    best = np.zeros(t.n_gt)
    np.maximum.at(best, t.cols, iou)
    return float(best @ t.b) / t.n


def _safe_ratio(num: float, den: float) -> float:
    # 0/0 means there was nothing to get wrong: the score is perfect.
    return 1.0 if den == 0 else num / den


def _f(p: float, r: float) -> float:
    return 0.0 if p + r == 0 else 2.0 * p * r / (p + r)


def _fr(t: _Table) -> PRF:
    sum_nij2 = int(np.dot(t.vals, t.vals))
    sum_a2 = int(np.dot(t.a, t.a))
    sum_b2 = int(np.dot(t.b, t.b))
    n11 = (sum_nij2 - t.n) // 2
    n10 = (sum_a2 - sum_nij2) // 2
    n01 = (sum_b2 - sum_nij2) // 2
    p = _safe_ratio(n11, n11 + n10)
    r = _safe_ratio(n11, n11 + n01)
    return PRF(p, r, _f(p, r))


def _candidates(sizes: np.ndarray, n: int, area_percentile: float) -> np.ndarray:
    """SEISM's candidate regions: largest first while the area *before* the
    region is under ``area_percentile``; equal areas: later index first (the
    reverse iteration of a ``std::multimap``)."""
    k = sizes.size
    frac = sizes / n
    order = np.lexsort((-np.arange(k), -frac))
    before = np.zeros(k)
    # np.cumsum is a sequential sum, exactly like SEISM's running curr_pct.
    before[1:] = np.cumsum(frac[order])[:-1]
    cand = np.empty(k, dtype=bool)
    cand[order] = before < area_percentile
    return cand


_NOT_CLASSIFIED, _OBJECT, _PART = 0, 1, 2


def _fop(t: _Table, gamma_obj, gamma_part, beta, area_percentile) -> PRF:
    rows, cols, vals = t.rows, t.cols, t.vals
    prec = vals / t.a[rows]  # fraction of the segment inside the gt region
    rec = vals / t.b[cols]  # fraction of the gt region inside the segment
    cand_s = _candidates(t.a, t.n, area_percentile)
    cand_g = _candidates(t.b, t.n, area_percentile)
    both = cand_s[rows] & cand_g[cols]
    p_obj, r_obj = prec >= gamma_obj, rec >= gamma_obj
    is_obj = both & p_obj & r_obj
    seg_part = both & p_obj & ~r_obj & (rec >= gamma_part)
    gt_part = both & r_obj & ~p_obj & (prec >= gamma_part)

    # OBJECT overrides PART; with gamma_obj > 0.5 each region has at most one
    # partner above gamma_obj, so SEISM's scan order does not matter.
    cls_s = np.zeros(t.n_seg, dtype=np.int8)
    cls_s[rows[seg_part]] = _PART
    cls_s[rows[is_obj]] = _OBJECT
    cls_g = np.zeros(t.n_gt, dtype=np.int8)
    cls_g[cols[gt_part]] = _PART
    cls_g[cols[is_obj]] = _OBJECT

    # Degrees of over/under-segmentation (all regions, objects discarded).
    frag_g = np.bincount(cols, weights=np.where(p_obj & ~r_obj, rec, 0.0), minlength=t.n_gt)
    frag_s = np.bincount(rows, weights=np.where(r_obj & ~p_obj, prec, 0.0), minlength=t.n_seg)

    unc_s = (cls_s == _NOT_CLASSIFIED) & cand_s
    unc_g = (cls_g == _NOT_CLASSIFIED) & cand_g
    precision = (
        np.count_nonzero(cls_s == _OBJECT)
        + float(frag_s[unc_s].sum())
        + beta * np.count_nonzero(cls_s == _PART)
    ) / np.count_nonzero(cand_s)
    recall = (
        np.count_nonzero(cls_g == _OBJECT)
        + float(frag_g[unc_g].sum())
        + beta * np.count_nonzero(cls_g == _PART)
    ) / np.count_nonzero(cand_g)
    return PRF(float(precision), float(recall), _f(float(precision), float(recall)))


def _check_fop_params(gamma_obj, gamma_part, beta, area_percentile):
    if not 0.5 < gamma_obj <= 1.0:
        raise ValueError(f"gamma_obj must be in (0.5, 1], got {gamma_obj}")
    if not 0.0 < gamma_part <= gamma_obj:
        raise ValueError(f"gamma_part must be in (0, gamma_obj], got {gamma_part}")
    if not 0.0 <= beta <= 1.0:
        raise ValueError(f"beta must be in [0, 1], got {beta}")
    if not 0.0 < area_percentile <= 1.0:
        raise ValueError(f"area_percentile must be in (0, 1], got {area_percentile}")


def segmentation_covering(labels, gt, void=0) -> float:
    """Segmentation covering (SC): covering of the segmentation by the ground truth.

    .. math:: SC = \\frac{1}{N} \\sum_{S} |S| \\max_{G} \\frac{|S \\cap G|}{|S \\cup G|}

    summed over the segments ``S`` (SEISM ``sc`` applied to
    ``intersection_matrix(partition, gt)``).  Over-segmentation is not
    penalised much by this direction; see :func:`swapped_segmentation_covering`.

    Parameters
    ----------
    labels : (H, W) array_like of int
        Segmentation; label 0 is a normal region.
    gt : (H, W) array_like of int
        Ground truth.
    void : int or None, optional
        Ground-truth label ignored everywhere (default 0).

    Returns
    -------
    float
        SC in [0, 1]; 1 iff the partitions are identical on non-void pixels.

    Raises
    ------
    TypeError, ValueError
        On invalid inputs (see :func:`contingency`).

    References
    ----------
    .. [1] P. Arbelaez, M. Maire, C. Fowlkes and J. Malik, "Contour detection
       and hierarchical image segmentation," IEEE TPAMI 33(5), 2011.
    .. [2] J. Pont-Tuset and F. Marques, "Supervised evaluation of image
       segmentation and object proposal techniques," IEEE TPAMI 38(7), 2016.
    """
    return _covering(_Table(*_check_pair(labels, gt, void)), over_segments=True)


def swapped_segmentation_covering(labels, gt, void=0) -> float:
    """Swapped segmentation covering (SSC): covering of the ground truth by the segmentation.

    .. math:: SSC = \\frac{1}{N} \\sum_{G} |G| \\max_{S} \\frac{|G \\cap S|}{|G \\cup S|}

    summed over the ground-truth regions ``G``.  This is SEISM's ``ssc``
    (``sc`` on the transposed intersection matrix), the "SSC" column of
    SceneCut's Table I and the covering reported on BSDS by Arbelaez et al.
    Without void, ``ssc(a, b) == sc(b, a)``.

    Parameters
    ----------
    labels : (H, W) array_like of int
        Segmentation; label 0 is a normal region.
    gt : (H, W) array_like of int
        Ground truth.
    void : int or None, optional
        Ground-truth label ignored everywhere (default 0).

    Returns
    -------
    float
        SSC in [0, 1].

    Raises
    ------
    TypeError, ValueError
        On invalid inputs (see :func:`contingency`).

    References
    ----------
    .. [1] J. Pont-Tuset and F. Marques, "Supervised evaluation of image
       segmentation and object proposal techniques," IEEE TPAMI 38(7), 2016.
    .. [2] P. Arbelaez, M. Maire, C. Fowlkes and J. Malik, "Contour detection
       and hierarchical image segmentation," IEEE TPAMI 33(5), 2011.
    """
    return _covering(_Table(*_check_pair(labels, gt, void)), over_segments=False)


def f_region(labels, gt, void=0) -> PRF:
    """Precision-recall for regions over pairs of pixels (SEISM ``fr``).

    With ``n_ij`` the intersection table, ``a_i`` the segment sizes, ``b_j``
    the ground-truth sizes and ``N`` the number of pixels::

        n11 = (sum n_ij^2 - N) / 2        same region in both
        n10 = (sum a_i^2 - sum n_ij^2) / 2  same segment, different gt region
        n01 = (sum b_j^2 - sum n_ij^2) / 2  same gt region, different segment
        P = n11 / (n11 + n10),  R = n11 / (n11 + n01),  F = 2PR / (P + R)

    The pair counts are exact integers.  When a denominator is 0 (every
    segment, resp. ground-truth region, is a single pixel) the ratio is set
    to 1.0 (SEISM would return NaN).

    Parameters
    ----------
    labels : (H, W) array_like of int
        Segmentation; label 0 is a normal region.
    gt : (H, W) array_like of int
        Ground truth.
    void : int or None, optional
        Ground-truth label ignored everywhere (default 0).

    Returns
    -------
    PRF
        ``(precision, recall, f)``.

    Raises
    ------
    TypeError, ValueError
        On invalid inputs (see :func:`contingency`).

    References
    ----------
    .. [1] J. Pont-Tuset and F. Marques, "Supervised evaluation of image
       segmentation and object proposal techniques," IEEE TPAMI 38(7), 2016.
    .. [2] P. Arbelaez, M. Maire, C. Fowlkes and J. Malik, "Contour detection
       and hierarchical image segmentation," IEEE TPAMI 33(5), 2011.
    """
    return _fr(_Table(*_check_pair(labels, gt, void)))


def f_op(
    labels,
    gt,
    void=0,
    *,
    gamma_obj: float = GAMMA_OBJ,
    gamma_part: float = GAMMA_PART,
    beta: float = BETA,
    area_percentile: float = AREA_PERCENTILE,
) -> PRF:
    """Precision-recall for objects and parts (SEISM ``fop``).

    A faithful vectorised port of SEISM's ``ObjectsAndPartsF::calculate``
    for one ground truth:

    1. Candidates: in each partition the regions are taken largest first
       (equal areas: later first-appearance index first) and a region is a
       candidate while the area fraction of the regions before it is
       ``< area_percentile``; the rest are ignored in the classification and
       in the denominators.
    2. For each candidate pair with ``p = |S∩G|/|S|`` and ``r = |S∩G|/|G|``:
       ``p, r >= gamma_obj`` -> S and G are OBJECTs; else ``p >= gamma_obj,
       r >= gamma_part`` -> S is a PART (unless already an object);
       else ``r >= gamma_obj, p >= gamma_part`` -> G is a PART.
    3. For every pair (candidate or not): if ``p >= gamma_obj > r``, ``r`` is
       added to G's fragmentation; if ``r >= gamma_obj > p``, ``p`` is added
       to S's.
    4. ``P = (#obj_S + sum frag_S(unclassified candidates) + beta #part_S) /
       #cand_S`` and symmetrically for ``R`` with the ground truth;
       ``F = 2PR/(P+R)`` (0 if both are 0).

    Parameters
    ----------
    labels : (H, W) array_like of int
        Segmentation; label 0 is a normal region.
    gt : (H, W) array_like of int
        Ground truth.
    void : int or None, optional
        Ground-truth label ignored everywhere (default 0).
    gamma_obj, gamma_part, beta, area_percentile : float, optional
        SEISM's constants 0.9, 0.25, 0.1 and 0.99.  ``gamma_obj`` must be
        > 0.5, which makes each region's object/part partner unique and the
        result independent of SEISM's scan order.

    Returns
    -------
    PRF
        ``(precision, recall, f)``.

    Raises
    ------
    TypeError, ValueError
        On invalid inputs (see :func:`contingency`) or parameters.

    References
    ----------
    .. [1] J. Pont-Tuset and F. Marques, "Supervised evaluation of image
       segmentation and object proposal techniques," IEEE TPAMI 38(7), 2016.
    .. [2] J. Pont-Tuset and F. Marques, "Measures and meta-measures for the
       supervised evaluation of image segmentation," CVPR 2013.
    .. [3] P. Arbelaez, M. Maire, C. Fowlkes and J. Malik, "Contour detection
       and hierarchical image segmentation," IEEE TPAMI 33(5), 2011.
    """
    _check_fop_params(gamma_obj, gamma_part, beta, area_percentile)
    t = _Table(*_check_pair(labels, gt, void))
    return _fop(t, gamma_obj, gamma_part, beta, area_percentile)


def evaluate(labels, gt, void=0) -> dict:
    """All region measures of one frame from a single contingency table.

    Parameters
    ----------
    labels : (H, W) array_like of int
        Segmentation; label 0 ("unassigned" in the pipeline) is one more
        region.
    gt : (H, W) array_like of int
        Ground truth.
    void : int or None, optional
        Ground-truth label ignored everywhere (default 0).

    Returns
    -------
    dict
        ``sc``, ``ssc``, ``fr_precision``, ``fr_recall``, ``fr``,
        ``fop_precision``, ``fop_recall``, ``fop`` (floats) and
        ``n_segments`` (segments with at least one non-void pixel), ``n_gt``
        (non-void ground-truth regions) (ints).

    Raises
    ------
    TypeError, ValueError
        On invalid inputs (see :func:`contingency`).

    See Also
    --------
    segmentation_covering, swapped_segmentation_covering, f_region, f_op

    References
    ----------
    .. [1] J. Pont-Tuset and F. Marques, "Supervised evaluation of image
       segmentation and object proposal techniques," IEEE TPAMI 38(7), 2016.
    .. [2] P. Arbelaez, M. Maire, C. Fowlkes and J. Malik, "Contour detection
       and hierarchical image segmentation," IEEE TPAMI 33(5), 2011.
    """
    t = _Table(*_check_pair(labels, gt, void))
    fr = _fr(t)
    fop = _fop(t, GAMMA_OBJ, GAMMA_PART, BETA, AREA_PERCENTILE)
    return {
        "sc": _covering(t, over_segments=True),
        "ssc": _covering(t, over_segments=False),
        "fr_precision": fr.precision,
        "fr_recall": fr.recall,
        "fr": fr.f,
        "fop_precision": fop.precision,
        "fop_recall": fop.recall,
        "fop": fop.f,
        "n_segments": t.n_seg,
        "n_gt": t.n_gt,
    }


# ----------------------------------------------------------------------------
# Boundaries
# ----------------------------------------------------------------------------
def instance_boundaries(labels) -> np.ndarray:
    """Pixels on a border between two different labels.

    4-neighbourhood; the border between vertically (horizontally) adjacent
    pixels with different labels is marked on the lower (right) pixel, so
    borders are one pixel thick and a straight border is a single line.

    Parameters
    ----------
    labels : (H, W) array_like of int
        Label image.

    Returns
    -------
    (H, W) ndarray of bool

    Raises
    ------
    TypeError, ValueError
        If ``labels`` is not a non-empty 2-D integer array.

    References
    ----------
    .. [1] P. Arbelaez, M. Maire, C. Fowlkes and J. Malik, "Contour detection
       and hierarchical image segmentation," IEEE TPAMI 33(5), 2011.
    """
    labels = _as_label_image(labels, "labels")
    return _borders(labels, None)


def _borders(labels: np.ndarray, void) -> np.ndarray:
    dv = labels[1:, :] != labels[:-1, :]
    dh = labels[:, 1:] != labels[:, :-1]
    if void is not None:
        nv = labels != void
        dv &= nv[1:, :] & nv[:-1, :]
        dh &= nv[:, 1:] & nv[:, :-1]
    out = np.zeros(labels.shape, dtype=bool)
    out[1:, :] |= dv
    out[:, 1:] |= dh
    return out


def _check_tolerance(tolerance) -> float:
    tolerance = float(tolerance)
    if not np.isfinite(tolerance) or tolerance < 0:
        raise ValueError(f"tolerance must be a finite fraction >= 0, got {tolerance}")
    return tolerance


def _check_map(x, gt_shape, name):
    arr = np.asarray(x)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array, got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} is empty (shape {arr.shape})")
    if arr.shape != gt_shape:
        raise ValueError(f"{name} and gt must have the same shape, got {arr.shape} and {gt_shape}")
    if arr.dtype != np.bool_ and not (
        np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    ):
        raise TypeError(f"{name} must be a bool or real array, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating) and np.isnan(arr).any():
        raise ValueError(f"{name} contains NaN")
    return arr


class _BoundaryGT:
    """Ground-truth borders, judged zone and distance to the borders."""

    def __init__(self, gt, tolerance, void):
        h, w = gt.shape
        self.tol_px = tolerance * float(np.hypot(h, w))
        borders = _borders(gt, void)  # borders between two non-void regions
        if void is not None and (gt == void).any():
            if (gt == void).all():
                raise ValueError("gt is entirely void: nothing to evaluate")
            self.valid = ndimage.distance_transform_edt(gt != void) > self.tol_px
        else:
            self.valid = np.ones(gt.shape, dtype=bool)
        if borders.any():
            self.dist_to_gt = ndimage.distance_transform_edt(~borders)
        else:
            self.dist_to_gt = np.full(gt.shape, np.inf)
        self.judged_gt = borders & self.valid


def boundary_prf(
    boundary, gt, tolerance: float = 0.0075, void=0, *, threshold: float = 0.5
) -> PRF:
    """Boundary precision-recall against the ground-truth instance borders.

    The ground-truth borders are :func:`instance_boundaries` of ``gt``
    restricted to borders between two non-void regions.  A predicted
    boundary pixel is correct if a ground-truth border pixel lies within
    ``tolerance * diagonal`` pixels (Euclidean); a ground-truth border pixel
    is recalled if a predicted pixel lies within the same distance.

    This is the *distance-transform approximation* of the BSDS benchmark
    (``scipy.ndimage.distance_transform_edt``): matches are not one-to-one,
    so one predicted pixel may account for several ground-truth pixels and
    vice versa (double boundaries are not penalised), and the prediction is
    not thinned.  Scores are therefore somewhat higher than BSDS's
    ``correspondPixels`` bipartite matching.

    Pixels within the tolerance distance of a void ground-truth pixel are not
    judged (neither false positives nor misses), but they still count as
    matches for judged pixels.

    Parameters
    ----------
    boundary : (H, W) array_like of bool or float
        Predicted boundary map; non-bool maps are thresholded with
        ``boundary >= threshold``.
    gt : (H, W) array_like of int
        Ground-truth instance labels.
    tolerance : float, optional
        Matching distance as a fraction of the image diagonal (BSDS default
        0.0075, i.e. 6 px at 640x480).
    void : int or None, optional
        Ground-truth void label (default 0).
    threshold : float, optional
        Threshold for non-bool maps (default 0.5).

    Returns
    -------
    PRF
        ``(precision, recall, f)``.  No predicted pixel: precision 1; no
        ground-truth border pixel: recall 1.

    Raises
    ------
    TypeError, ValueError
        On invalid inputs, negative tolerance, or an all-void ``gt``.

    References
    ----------
    .. [1] P. Arbelaez, M. Maire, C. Fowlkes and J. Malik, "Contour detection
       and hierarchical image segmentation," IEEE TPAMI 33(5), 2011.
    .. [2] J. Pont-Tuset and F. Marques, "Supervised evaluation of image
       segmentation and object proposal techniques," IEEE TPAMI 38(7), 2016.
    """
    gt = _as_label_image(gt, "gt")
    boundary = _check_map(boundary, gt.shape, "boundary")
    pred = boundary if boundary.dtype == np.bool_ else boundary >= threshold
    g = _BoundaryGT(gt, _check_tolerance(tolerance), _check_void(void))
    judged_pred = pred & g.valid
    n_pred = int(np.count_nonzero(judged_pred))
    n_pred_matched = int(np.count_nonzero(g.dist_to_gt[judged_pred] <= g.tol_px))
    n_gt = int(np.count_nonzero(g.judged_gt))
    if pred.any() and n_gt:
        dist_to_pred = ndimage.distance_transform_edt(~pred)
        n_gt_matched = int(np.count_nonzero(dist_to_pred[g.judged_gt] <= g.tol_px))
    else:
        n_gt_matched = 0
    p = _safe_ratio(n_pred_matched, n_pred)
    r = _safe_ratio(n_gt_matched, n_gt)
    return PRF(p, r, _f(p, r))


def boundary_pr_curve(
    prob_map, gt, thresholds=99, tolerance: float = 0.0075, void=0
) -> BoundaryPRCurve:
    """Boundary precision-recall curve over thresholds and its best F (ODS).

    Equivalent to :func:`boundary_prf` at every threshold (``prob_map >= t``)
    but computed in one pass: precision needs one distance transform of the
    ground-truth borders; recall at every threshold follows from one
    maximum filter of ``prob_map`` over the disc of radius
    ``tolerance * diagonal`` (a ground-truth pixel is recalled at ``t`` iff
    the largest probability within the disc is ``>= t``).

    Parameters
    ----------
    prob_map : (H, W) array_like of float
        Boundary probability.
    gt : (H, W) array_like of int
        Ground-truth instance labels.
    thresholds : int or 1-D array_like, optional
        Number of thresholds evenly spaced in (0, 1) as in BSDS
        (``linspace(1/(n+1), n/(n+1), n)``, default 99), or the thresholds.
    tolerance : float, optional
        Matching distance as a fraction of the image diagonal.
    void : int or None, optional
        Ground-truth void label (default 0).

    Returns
    -------
    BoundaryPRCurve
        Per-threshold precision, recall, F and counts; ``ods_f`` is the
        maximum F of this image and ``ods_threshold`` where it is reached.
        (For a dataset, sum the counts over images before taking the max.)

    Raises
    ------
    TypeError, ValueError
        On invalid inputs.

    References
    ----------
    .. [1] P. Arbelaez, M. Maire, C. Fowlkes and J. Malik, "Contour detection
       and hierarchical image segmentation," IEEE TPAMI 33(5), 2011.
    .. [2] J. Pont-Tuset and F. Marques, "Supervised evaluation of image
       segmentation and object proposal techniques," IEEE TPAMI 38(7), 2016.
    """
    gt = _as_label_image(gt, "gt")
    prob = _check_map(prob_map, gt.shape, "prob_map").astype(np.float64)
    if isinstance(thresholds, numbers.Integral) and not isinstance(thresholds, bool):
        if thresholds < 1:
            raise ValueError(f"thresholds must be >= 1, got {thresholds}")
        thr = np.linspace(1.0 / (thresholds + 1), thresholds / (thresholds + 1), thresholds)
    else:
        thr = np.asarray(thresholds, dtype=np.float64)
        if thr.ndim != 1 or thr.size == 0:
            raise ValueError("thresholds must be a positive int or a non-empty 1-D array")
    g = _BoundaryGT(gt, _check_tolerance(tolerance), _check_void(void))

    # Precision: judged predicted pixels, matched or not, counted per threshold.
    p_judged = np.sort(prob[g.valid])
    p_matched = np.sort(prob[g.valid & (g.dist_to_gt <= g.tol_px)])
    n_pred = p_judged.size - np.searchsorted(p_judged, thr, side="left")
    n_pred_matched = p_matched.size - np.searchsorted(p_matched, thr, side="left")

    # Recall: max probability within the tolerance disc of each judged gt pixel.
    r = int(np.floor(g.tol_px))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    footprint = np.sqrt((yy * yy + xx * xx).astype(np.float64)) <= g.tol_px
    near = ndimage.maximum_filter(prob, footprint=footprint, mode="constant", cval=-np.inf)
    m = np.sort(near[g.judged_gt])
    n_gt = np.full(thr.size, m.size)
    n_gt_matched = m.size - np.searchsorted(m, thr, side="left")

    with np.errstate(divide="ignore", invalid="ignore"):
        precision = np.where(n_pred > 0, n_pred_matched / np.maximum(n_pred, 1), 1.0)
        recall = np.where(n_gt > 0, n_gt_matched / np.maximum(n_gt, 1), 1.0)
        s = precision + recall
        f = np.where(s > 0, 2 * precision * recall / np.where(s > 0, s, 1), 0.0)
    best = int(np.argmax(f))
    return BoundaryPRCurve(
        thresholds=thr,
        precision=precision,
        recall=recall,
        f=f,
        ods_f=float(f[best]),
        ods_threshold=float(thr[best]),
        n_pred_matched=n_pred_matched,
        n_pred=n_pred,
        n_gt_matched=n_gt_matched,
        n_gt=n_gt,
    )
