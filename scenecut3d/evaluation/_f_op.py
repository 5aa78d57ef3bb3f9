"""Precision-recall for objects and parts (F-op, SEISM's ``fop``)."""

from __future__ import annotations

import numpy as np

from ._contingency import PRF, _check_pair, _f, _Table

#: SEISM ``fop`` threshold for a region to be an object (both directions).
GAMMA_OBJ = 0.9
#: SEISM ``fop`` threshold for a region to be a part.
GAMMA_PART = 0.25
#: SEISM ``fop`` weight given to parts.
BETA = 0.1
#: SEISM ``fop`` keeps the largest regions up to this fraction of the area.
AREA_PERCENTILE = 0.99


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
