"""Every region measure of one frame from a single contingency table."""

from __future__ import annotations

from ._contingency import _check_pair, _Table
from ._covering import _covering
from ._f_op import AREA_PERCENTILE, BETA, GAMMA_OBJ, GAMMA_PART, _fop
from ._f_region import _fr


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
