"""Evaluation: measures of flat segmentations against a ground truth, the baselines, the BDS protocol.

One private module per measure, their functions exported here; two public submodules:
:mod:`~scenecut3d.evaluation.baselines` (the competing methods behind ``method(frame) -> labels``)
and :mod:`~scenecut3d.evaluation.bds` (the best-dataset-scale horizontal cut). The runtime
pipeline never imports this subpackage.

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

from ._boundary import BoundaryPRCurve, boundary_pr_curve, boundary_prf, instance_boundaries
from ._contingency import PRF, Contingency, contingency
from ._covering import segmentation_covering, swapped_segmentation_covering
from ._evaluate import evaluate
from ._f_op import AREA_PERCENTILE, BETA, GAMMA_OBJ, GAMMA_PART, f_op
from ._f_region import f_region
from ._objects import BOUNDARY_TOLERANCE, DETECTION_THRESHOLD, ObjectMetrics, object_metrics
from ._sets import load_dataset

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
    "ObjectMetrics",
    "object_metrics",
    "BOUNDARY_TOLERANCE",
    "DETECTION_THRESHOLD",
    "load_dataset",
    "GAMMA_OBJ",
    "GAMMA_PART",
    "BETA",
    "AREA_PERCENTILE",
]
