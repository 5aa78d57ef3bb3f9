"""The intersection (contingency) table of a segmentation and a ground truth, as SEISM builds it."""

from __future__ import annotations

import numbers
from typing import NamedTuple

import numpy as np
from scipy import sparse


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


def _safe_ratio(num: float, den: float) -> float:
    # 0/0 means there was nothing to get wrong: the score is perfect.
    return 1.0 if den == 0 else num / den


def _f(p: float, r: float) -> float:
    return 0.0 if p + r == 0 else 2.0 * p * r / (p + r)
