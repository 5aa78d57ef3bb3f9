"""Dataset readers: items with a common interface — ``.id``, ``.frame()``, ``.ground_truth()``, ``.kinds()``.

* :class:`NYUDepthV2` — ``nyu_depth_v2_labeled.mat`` with the official 654-frame test split and
  Gupta et al.'s 560×425 crop as an option (needs ``h5py``);
* :func:`read_index` — an ``index.json`` of frames (id, rgb, depth, depth_scale, intrinsics, gt);
* :func:`read_folder` — a folder of colour/depth/ground-truth PNGs; :func:`read_tum`,
  :func:`read_icl` — TUM RGB-D and ICL-NUIM sequences; :func:`open_dataset` — any of the three,
  told from the files (all :class:`FrameRef` items in a :class:`Sequence`, also what
  :mod:`scenecut3d.batch` segments);

:func:`scenecut3d.evaluation.load_dataset` reads any of these, or generated scenes, from a short
text spec (what the benchmarks take).

``ground_truth()`` is an (H, W) int32 instance image with 0 = void, or ``None`` when the item has
none; ``kinds()`` maps instance ids to ``"plane"``/``"object"`` where that is known (else ``{}``).

Examples
--------
>>> from scenecut3d.datasets import CAMERAS
>>> CAMERAS["tum_fr1"].fx
517.3
"""

from __future__ import annotations

from .folder import read_folder
from .icl import read_icl
from .index import IndexEntry, Item, read_index
from .nyu import NYU_CROP, NYU_CROP_INTRINSICS, NYU_INTRINSICS, NYUDepthV2, NYUItem, nyu_split
from .sequences import CAMERAS, FrameRef, Sequence, open_dataset, read_trajectory_log
from .tum import associate, read_tum

__all__ = ["Item", "IndexEntry", "read_index",
           "FrameRef", "Sequence", "CAMERAS", "read_folder", "read_tum", "read_icl", "open_dataset", "associate",
           "read_trajectory_log",
           "NYUDepthV2", "NYUItem", "NYU_INTRINSICS", "NYU_CROP", "NYU_CROP_INTRINSICS", "nyu_split"]

