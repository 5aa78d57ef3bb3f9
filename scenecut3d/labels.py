"""Label images on the frame's pixel grid: where labels change, a palette, a tinted picture.

The one home of these for the segmentation's overlay, the evaluation's boundary measures, the
boundary model's training target and the benchmarks' pictures.
"""

from __future__ import annotations

import colorsys

import numpy as np

__all__ = ["label_borders", "segment_palette", "tint_labels"]


def label_borders(labels: np.ndarray, *, void=None, both_sides: bool = False) -> np.ndarray:
    """Pixels where the label changes to a 4-neighbour's.

    Parameters
    ----------
    labels : (H, W) integer array
    void : int, optional
        A label whose borders do not count (nor does a border with it).
    both_sides : bool
        Mark the pixels on both sides of each border. By default only the lower (right) pixel of
        a vertical (horizontal) pair is marked, so borders are one pixel thick.

    Returns
    -------
    (H, W) bool

    Examples
    --------
    >>> import numpy as np
    >>> labels = np.array([[1, 1, 2], [1, 1, 2], [0, 0, 2]])
    >>> label_borders(labels).astype(int)
    array([[0, 0, 1],
           [0, 0, 1],
           [1, 1, 1]])
    >>> label_borders(labels, void=0, both_sides=True).astype(int)
    array([[0, 1, 1],
           [0, 1, 1],
           [0, 0, 0]])
    """
    labels = np.asarray(labels)
    across_rows = labels[1:, :] != labels[:-1, :]
    across_columns = labels[:, 1:] != labels[:, :-1]
    if void is not None:
        counted = labels != void
        across_rows &= counted[1:, :] & counted[:-1, :]
        across_columns &= counted[:, 1:] & counted[:, :-1]
    out = np.zeros(labels.shape, dtype=bool)
    out[1:, :] |= across_rows
    out[:, 1:] |= across_columns
    if both_sides:
        out[:-1, :] |= across_rows
        out[:, :-1] |= across_columns
    return out


def segment_palette(n: int) -> np.ndarray:
    """(n, 3) uint8 distinct colours (golden-ratio hues), entry 0 black.

    Examples
    --------
    >>> segment_palette(3)
    array([[  0,   0,   0],
           [ 36,  96, 242],
           [156, 242,  36]], dtype=uint8)
    """
    hues = (np.arange(n) * 0.618033988749895) % 1.0
    colors = np.array([colorsys.hsv_to_rgb(h, 0.85, 0.95) for h in hues]).reshape(-1, 3) * 255
    colors[:1] = 0
    return colors.astype(np.uint8)


def tint_labels(color: np.ndarray, labels: np.ndarray, *, alpha: float = 0.55, planes: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 3) uint8 picture: ``color`` tinted by a :func:`segment_palette` colour per label,
    label 0 left as it is, borders (:func:`label_borders`) black.

    Labels are numbered 1..K in order of their value first, so any integer labels work. Pixels
    of ``planes`` (an (H, W) bool mask) get a pale tint with diagonal stripes, so planes and
    objects are told apart at a glance.
    """
    labels = np.asarray(labels)
    _, index = np.unique(labels, return_inverse=True)
    index = index.reshape(labels.shape) + (0 if (labels == 0).any() else 1)
    tint = segment_palette(int(index.max()) + 1)[index].astype(np.float32)
    if planes is not None:
        v, u = np.mgrid[0:labels.shape[0], 0:labels.shape[1]]
        tint[planes] = 0.5 * tint[planes] + 127.5
        tint[planes & (((u + v) // 3) % 4 == 0)] *= 0.6
    out = (1 - alpha) * color.astype(np.float32) + alpha * tint
    unlabelled = labels == 0
    out[unlabelled] = color[unlabelled]
    out[label_borders(labels)] = 0
    return np.clip(out, 0, 255).astype(np.uint8)
