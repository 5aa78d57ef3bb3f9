"""Segmentation covering (SC) and its swapped version (SSC, the paper's Table I column)."""

from __future__ import annotations

import numpy as np

from ._contingency import _check_pair, _Table


def _covering(t: _Table, over_segments: bool) -> float:
    iou = t.vals / (t.a[t.rows] + t.b[t.cols] - t.vals)
    if over_segments:
        best = np.zeros(t.n_seg)
        np.maximum.at(best, t.rows, iou)
        return float(best @ t.a) / t.n
    best = np.zeros(t.n_gt)
    np.maximum.at(best, t.cols, iou)
    return float(best @ t.b) / t.n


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
