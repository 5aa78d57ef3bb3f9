"""Boundary precision-recall against ground-truth instance borders (BSDS convention, distance transforms)."""

from __future__ import annotations

import numbers
from typing import NamedTuple

import numpy as np
from scipy import ndimage

from ..labels import label_borders
from ._contingency import PRF, _as_label_image, _check_void, _f, _safe_ratio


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
    return label_borders(_as_label_image(labels, "labels"))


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
        borders = label_borders(gt, void=void)  # borders between two non-void regions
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
