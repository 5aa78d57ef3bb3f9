"""Object-level overlap and boundary precision-recall with a one-to-one (Hungarian) matching (OCID/OSD protocol)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from .._validate import integer, number
from ._contingency import _as_label_image, _check_void, _f, _safe_ratio

#: Boundary tolerance as a fraction of the image diagonal (3 px at 640x480), as in UOIS-Net-3D / UCN.
BOUNDARY_TOLERANCE = 0.003
#: F-measure a matched true object must exceed to count in ``share_75``.
DETECTION_THRESHOLD = 0.75


class ObjectMetrics(NamedTuple):
    """Object-level scores of one frame (see :func:`object_metrics`)."""

    overlap_precision: float
    overlap_recall: float
    overlap_f: float
    boundary_precision: float
    boundary_recall: float
    boundary_f: float
    share_75: float
    n_pred_objects: int
    n_gt_objects: int
    n_detected_75: int


# ----------------------------------------------------------------------------
def _object_ids(value, name: str):
    """``None`` or the given ids as a sorted int64 array (any iterable of integers, e.g. a set or dict keys)."""
    if value is None:
        return None
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise TypeError(f"{name} must be None or an iterable of integer labels, got {type(value).__name__}")
    arr = np.asarray(list(value) if not isinstance(value, np.ndarray) else value)
    if arr.size == 0:
        return np.zeros(0, dtype=np.int64)
    if arr.dtype.kind in "ui":
        if arr.ndim != 1:
            raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
        return np.unique(arr.astype(np.int64))
    return np.unique(np.array([integer(v, name, minimum=None) for v in arr.ravel().tolist()], dtype=np.int64))


def _object_index(labels: np.ndarray, ids, valid: np.ndarray, void) -> tuple[np.ndarray, int]:
    """(H, W) int32 map: 0..n-1 for the object labels (in increasing label order) on ``valid`` pixels, -1 elsewhere."""
    is_object = valid.copy()
    if ids is not None:
        is_object &= np.isin(labels, ids)
    elif void is not None:
        is_object &= labels != void
    index = np.full(labels.shape, -1, dtype=np.int32)
    values = labels[is_object].astype(np.int64)
    if values.size == 0:
        return index, 0
    lo = int(values.min())
    span = int(values.max()) - lo + 1
    if span <= max(4 * values.size, 1 << 16):  # dense labels: a look-up table
        present = np.flatnonzero(np.bincount(values - lo, minlength=span))
        lut = np.zeros(span, dtype=np.int32)
        lut[present] = np.arange(present.size, dtype=np.int32)
        index[is_object] = lut[values - lo]
        return index, int(present.size)
    present, inverse = np.unique(values, return_inverse=True)
    index[is_object] = inverse.reshape(-1)
    return index, int(present.size)


def _borders(index: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One-pixel borders of every object of an index map, in one pass.

    The border of a mask is the set of pixels whose membership differs from that of their right, lower or
    lower-right neighbour (neighbours outside the image are not compared): the DAVIS/BSDS ``seg2bmap``
    convention, borders offset half a pixel towards the origin, the image frame not a border. So a pixel
    lies on the border of object k iff k is among the labels of the pixel and of those neighbours and
    these labels are not all equal.

    Returns ``(pixels, objects, counts)``: every (flat pixel index, object) border membership, and the
    number of border pixels of each object.
    """
    right, down, diag = index.copy(), index.copy(), index.copy()
    right[:, :-1] = index[:, 1:]
    down[:-1, :] = index[1:, :]
    diag[:-1, :-1] = index[1:, 1:]
    mixed = np.flatnonzero(((index != right) | (index != down) | (index != diag)).reshape(-1))
    v = [a.reshape(-1)[mixed] for a in (index, right, down, diag)]
    pixels, objects = [], []
    for c in range(4):  # each distinct object label of a mixed pixel once
        keep = v[c] >= 0
        for prev in range(c):
            keep &= v[c] != v[prev]
        pixels.append(mixed[keep])
        objects.append(v[c][keep])
    pixels, objects = np.concatenate(pixels), np.concatenate(objects)
    return pixels, objects, np.bincount(objects, minlength=n)[:n]


def _points(pixels: np.ndarray, objects: np.ndarray, k: int, width: int) -> np.ndarray:
    """(m, 2) row/column coordinates of object k's border pixels."""
    rows, cols = np.divmod(pixels[objects == k], width)
    return np.stack([rows, cols], axis=1)


def _hits(points: np.ndarray, targets: np.ndarray, radius: float) -> int:
    """How many of ``points`` lie within Euclidean distance ``radius`` of one of ``targets`` (the disc
    dilation ``x² + y² <= radius²`` of the published code)."""
    if len(points) == 0 or len(targets) == 0:
        return 0
    # squared pixel distances are integers: any bound in (r, sqrt(r² + 1)) keeps exactly those <= r
    d, _ = cKDTree(targets).query(points, k=1, distance_upper_bound=math.sqrt(radius * radius + 0.5))
    return int(np.count_nonzero(np.isfinite(d)))


# ----------------------------------------------------------------------------
def object_metrics(pred_labels, gt_labels, pred_objects=None, gt_objects=None, void=0, *,
                   tolerance: float = BOUNDARY_TOLERANCE, threshold: float = DETECTION_THRESHOLD) -> ObjectMetrics:
    """Object-level Overlap and Boundary precision/recall/F and the share of objects found at F > 0.75.

    The measures of the unseen-object instance segmentation literature (OSD, OCID; UOIS-Net-3D [1]_,
    UCN [2]_, after Dave et al. [3]_), implemented from the formulas of UOIS-Net-3D's and UCN's published
    evaluation code (``multilabel_metrics`` and ``boundary_overlap``, with DAVIS's ``seg2bmap`` borders [4]_):

    1. Only object labels count: ``pred_objects`` of ``pred_labels`` and ``gt_objects`` of ``gt_labels``.
       Ground-truth ``void`` pixels are removed from both sides first (a predicted object is restricted
       to the non-void pixels, and its border is that of the restricted mask). Predicted object pixels on
       a non-object ground-truth region (a plane, the table) stay: they are false positives.
    2. For every true object ``G_i`` and predicted object ``P_j``, ``F_ij = 2 |G_i ∩ P_j| / (|G_i| + |P_j|)``
       (the harmonic mean of the pair's precision and recall); the one-to-one matching maximising the sum of
       ``F_ij`` is found by the Hungarian method (:func:`scipy.optimize.linear_sum_assignment`). Pairs with
       no common pixel are not matches.
    3. **Overlap**: ``P = Σ_matches |G_i ∩ P_j| / Σ_j |P_j|``, ``R = Σ_matches |G_i ∩ P_j| / Σ_i |G_i|``,
       ``F = 2PR / (P + R)``.
    4. **Boundary**: the one-pixel border ``B(M)`` of a mask ``M`` marks every pixel whose membership differs
       from that of its right, lower or lower-right neighbour (inside the image; ``seg2bmap``). With the
       tolerance ``r = ceil(tolerance × image diagonal)`` pixels (3 px at 640×480) and the disc dilation
       ``D_r``, ``P = Σ_matches |B(P_j) ∩ D_r(B(G_i))| / Σ_j |B(P_j)|`` and
       ``R = Σ_matches |B(G_i) ∩ D_r(B(P_j))| / Σ_i |B(G_i)|``: a predicted border pixel is correct if it
       lies within ``r`` (Euclidean) of its matched true object's border, and vice versa.
    5. ``share_75``: the number of true objects whose match has ``F_ij > threshold``, divided by the number
       of true objects.

    Edge cases, as in the published code: no object on either side scores 1 everywhere; true objects
    but no predicted one: precisions 1, recalls 0, F 0, share 0; predicted objects but no true one:
    precisions 0, recalls 1, F 0, share 0. A border-less object set (an object filling the whole image)
    gives boundary precision or recall 1 (nothing to get wrong). Average the returned values over frames
    for a dataset figure, as the literature does.

    Parameters
    ----------
    pred_labels : (H, W) array_like of int
        Predicted labels.
    gt_labels : (H, W) array_like of int
        Ground-truth instance labels.
    pred_objects : iterable of int, optional
        The labels of ``pred_labels`` that are objects (e.g. the ids of a segmentation's ``"object"``
        segments). Default: every label other than ``void`` (every label when ``void`` is None).
        Ids absent from the image are ignored.
    gt_objects : iterable of int, optional
        The labels of ``gt_labels`` that are objects (e.g. the instances of kind ``"object"``). Default:
        every non-void label. A void label listed here stays void.
    void : int or None, optional
        Ground-truth label of unscored pixels (default 0); also the default background label of
        ``pred_labels``. None: no void.
    tolerance : float, optional
        Boundary tolerance as a fraction of the image diagonal, rounded up to whole pixels (default 0.003).
    threshold : float, optional
        Matched F-measure above which a true object counts as detected in ``share_75`` (default 0.75).

    Returns
    -------
    ObjectMetrics
        ``overlap_precision``, ``overlap_recall``, ``overlap_f``, ``boundary_precision``,
        ``boundary_recall``, ``boundary_f``, ``share_75`` (floats in [0, 1]), ``n_pred_objects`` and
        ``n_gt_objects`` (objects with at least one non-void pixel) and ``n_detected_75`` (true objects
        matched at F > ``threshold``). ``._asdict()`` gives a dict.

    Raises
    ------
    TypeError
        If a label image is not an integer array, an object list is not an iterable of integers,
        ``void`` is not an integer or None, or ``tolerance``/``threshold`` is not a number.
    ValueError
        If the label images are not 2-D, are empty or differ in shape, ``gt_labels`` is entirely void,
        ``tolerance`` is negative or ``threshold`` is outside [0, 1].

    See Also
    --------
    swapped_segmentation_covering : the region measure of the SceneCut paper.

    References
    ----------
    .. [1] C. Xie, Y. Xiang, A. Mousavian and D. Fox, "Unseen object instance segmentation for robotic
       environments," IEEE T-RO 37(5), 2021 (UOIS-Net-3D). Code: https://github.com/chrisdxie/uois,
       ``src/evaluation.py``.
    .. [2] Y. Xiang, C. Xie, A. Mousavian and D. Fox, "Learning RGB-D feature embeddings for unseen object
       instance segmentation," CoRL 2020 (UCN). Code: https://github.com/NVlabs/UnseenObjectClustering,
       ``lib/utils/evaluation.py``.
    .. [3] A. Dave, P. Tokmakov and D. Ramanan, "Towards segmenting anything that moves," ICCV Workshops
       2019.
    .. [4] F. Perazzi et al., "A benchmark dataset and evaluation methodology for video object
       segmentation," CVPR 2016 (DAVIS boundary measure, ``f_boundary.py``).

    Examples
    --------
    One true object (label 1) on a plane (label 2); the prediction splits it in two halves and labels
    the plane 3, which is not an object:

    >>> import numpy as np
    >>> from scenecut3d.evaluation import object_metrics
    >>> gt = np.full((40, 60), 2)
    >>> gt[10:30, 10:30] = 1
    >>> pred = np.full((40, 60), 3)
    >>> pred[10:30, 10:20], pred[10:30, 20:30] = 1, 2
    >>> m = object_metrics(pred, gt, pred_objects=[1, 2], gt_objects=[1])
    >>> m.overlap_precision, m.overlap_recall, round(m.overlap_f, 4), m.share_75
    (0.5, 0.5, 0.5, 0.0)
    >>> m.n_pred_objects, m.n_gt_objects
    (2, 1)
    >>> object_metrics(gt, gt, gt_objects=[1], pred_objects=[1]).boundary_f
    1.0
    """
    pred = _as_label_image(pred_labels, "pred_labels")
    gt = _as_label_image(gt_labels, "gt_labels")
    if pred.shape != gt.shape:
        raise ValueError(f"pred_labels and gt_labels must have the same shape, got {pred.shape} and {gt.shape}")
    void = _check_void(void)
    pred_ids = _object_ids(pred_objects, "pred_objects")
    gt_ids = _object_ids(gt_objects, "gt_objects")
    tolerance = number(tolerance, "tolerance", minimum=0.0)
    threshold = number(threshold, "threshold", minimum=0.0, maximum=1.0)

    valid = np.ones(gt.shape, dtype=bool) if void is None else gt != void
    if not valid.any():
        raise ValueError("gt_labels is entirely void: nothing to evaluate")
    p_index, n_pred = _object_index(pred, pred_ids, valid, void)
    g_index, n_gt = _object_index(gt, gt_ids, valid, void)

    if n_pred == 0 or n_gt == 0:
        if n_pred == n_gt:  # nothing predicted, nothing to find
            return ObjectMetrics(1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0, 0, 0)
        p, r = (1.0, 0.0) if n_pred == 0 else (0.0, 1.0)
        return ObjectMetrics(p, r, 0.0, p, r, 0.0, 0.0, n_pred, n_gt, 0)

    # Overlap: the (n_gt, n_pred) intersection table, its F-measures and the Hungarian matching.
    p_flat, g_flat = p_index.reshape(-1), g_index.reshape(-1)
    p_sizes = np.bincount(p_flat[p_flat >= 0], minlength=n_pred)
    g_sizes = np.bincount(g_flat[g_flat >= 0], minlength=n_gt)
    both = (p_flat >= 0) & (g_flat >= 0)
    tp = np.bincount(g_flat[both].astype(np.int64) * n_pred + p_flat[both], minlength=n_gt * n_pred).reshape(n_gt, n_pred)
    f_pair = 2.0 * tp / (g_sizes[:, None] + p_sizes[None, :])
    rows, cols = linear_sum_assignment(f_pair, maximize=True)
    matched = tp[rows, cols] > 0
    rows, cols = rows[matched], cols[matched]
    tp_sum = int(tp[rows, cols].sum())
    op = tp_sum / int(p_sizes.sum())
    orec = tp_sum / int(g_sizes.sum())
    n_detected = int(np.count_nonzero(f_pair[rows, cols] > threshold))

    # Boundary: borders of every object (denominators) and tolerance hits of every matched pair.
    radius = float(math.ceil(tolerance * math.hypot(*gt.shape)))
    width = gt.shape[1]
    p_pixels, p_objects, p_counts = _borders(p_index, n_pred)
    g_pixels, g_objects, g_counts = _borders(g_index, n_gt)
    p_hits = g_hits = 0
    for i, j in zip(rows.tolist(), cols.tolist()):
        pts_p = _points(p_pixels, p_objects, j, width)
        pts_g = _points(g_pixels, g_objects, i, width)
        p_hits += _hits(pts_p, pts_g, radius)
        g_hits += _hits(pts_g, pts_p, radius)
    p_border, g_border = int(p_counts.sum()), int(g_counts.sum())
    bp = _safe_ratio(p_hits, p_border)
    br = _safe_ratio(g_hits, g_border)
    return ObjectMetrics(float(op), float(orec), _f(op, orec), float(bp), float(br), _f(bp, br),
                         n_detected / n_gt, n_pred, n_gt, n_detected)
