"""Precision-recall for regions over pixel pairs (F-region, the paper's "F region" column)."""

from __future__ import annotations

import numpy as np

from ._contingency import PRF, _check_pair, _f, _safe_ratio, _Table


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
