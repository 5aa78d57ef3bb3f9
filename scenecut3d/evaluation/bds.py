"""The "BDS" protocol of SceneCut's Table I: one horizontal cut of the pipeline's own UCM at the
level that is best for a whole dataset (an oracle on the labels).

:func:`horizontal_cut_scores` scores every level of :data:`BDS_LEVELS` on one frame;
:func:`best_level` picks the level with the best mean over the frames; :class:`HorizontalCut`
applies one level as a method (``method(frame) -> labels``).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from .._validate import number
from ._evaluate import evaluate

__all__ = ["BDS_LEVELS", "HorizontalCut", "horizontal_cut_scores", "best_level"]


#: UCM levels the benchmarks search for the best dataset scale: 0.02, 0.04, ..., 0.90.
BDS_LEVELS = tuple(round(0.02 * k, 2) for k in range(1, 46))


class HorizontalCut:
    """One horizontal cut of scenecut3d's own Ultrametric Contour Map at a fixed ``level``.

    With the level that maximises the mean covering over a dataset (:func:`best_level`, chosen on
    the ground truth: an oracle), this is the SceneCut paper's "BDS horizontal cut" row of Table I
    (the best dataset scale; 0.3 for the paper's boundaries on NYU, the default here). The cut
    merges every pair of regions whose UCM contour is below ``level``; labels are 1..K.

    Parameters
    ----------
    level : float
        UCM level in [0, 1].
    config : SceneCutConfig, optional
        The pipeline that builds the UCM.

    Examples
    --------
    >>> from scenecut3d import SceneCut
    >>> from scenecut3d.synthetic import default_scene
    >>> seg = SceneCut()(default_scene().frame())
    >>> cut = HorizontalCut(0.3)
    >>> labels = cut.cut(seg)         # reuses the Segmentation's hierarchy (no second pipeline run)
    >>> labels.shape, int(labels.min())
    ((480, 640), 1)
    """

    name: ClassVar[str] = "bds"

    def __init__(self, level: float = 0.3, config=None):
        level = number(level, "level", minimum=0.0)
        if level > 1:
            raise ValueError(f"level must be in [0, 1], got {level}")
        self.level = level
        from .baselines import SceneCutMethod

        self._method = SceneCutMethod(config)

    def cut(self, segmentation_or_hierarchy) -> np.ndarray:
        """Labels of the cut of an existing :class:`~scenecut3d.segmentation.Segmentation` or :class:`~scenecut3d.hierarchy.Hierarchy`."""
        hierarchy = getattr(segmentation_or_hierarchy, "hierarchy", segmentation_or_hierarchy)
        return hierarchy.horizontal_cut(self.level)

    def __call__(self, frame) -> np.ndarray:
        return self.cut(self._method.segment(frame))

    def __repr__(self) -> str:
        return f"HorizontalCut(level={self.level})"


def horizontal_cut_scores(segmentation_or_hierarchy, gt: np.ndarray, levels=BDS_LEVELS, void=0) -> list[dict]:
    """:func:`scenecut3d.evaluation.evaluate` of the horizontal cut at every level of ``levels`` (one frame)."""
    hierarchy = getattr(segmentation_or_hierarchy, "hierarchy", segmentation_or_hierarchy)
    return [evaluate(hierarchy.horizontal_cut(float(level)), gt, void) for level in levels]


def best_level(scores_per_frame, levels=BDS_LEVELS, metric: str = "ssc") -> tuple[float, list[float]]:
    """The level whose mean ``metric`` over the frames is highest (the "best dataset scale").

    Parameters
    ----------
    scores_per_frame : sequence of sequences of dict
        Per frame, :func:`horizontal_cut_scores` at every level of ``levels``.

    Returns
    -------
    level : float
        The best level (the lowest one on ties).
    curve : list of float
        Mean ``metric`` at every level.
    """
    scores_per_frame = list(scores_per_frame)
    if not scores_per_frame:
        raise ValueError("best_level needs at least one frame")
    levels = [float(v) for v in levels]
    if any(len(s) != len(levels) for s in scores_per_frame):
        raise ValueError("every frame needs one score per level")
    curve = [float(np.mean([s[i][metric] for s in scores_per_frame])) for i in range(len(levels))]
    return levels[int(np.argmax(curve))], curve
