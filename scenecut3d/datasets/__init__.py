"""Datasets: items with a common interface — ``.id``, ``.frame()``, ``.ground_truth()``, ``.kinds()``.

* :func:`synthetic_dataset` — the project's generated scenes (exact ground truth), as items;
* :class:`NYUDepthV2` — ``nyu_depth_v2_labeled.mat`` with the official 654-frame test split and
  Gupta et al.'s 560×425 crop as an option (needs ``h5py``);
* :func:`read_index` — an ``index.json`` of frames (id, rgb, depth, depth_scale, intrinsics, gt);
* :func:`read_folder` — a folder of colour/depth/ground-truth PNGs; :func:`read_tum`,
  :func:`read_icl` — TUM RGB-D and ICL-NUIM sequences; :func:`open_dataset` — any of the three,
  told from the files (all :class:`FrameRef` items in a :class:`Sequence`, also what
  :mod:`scenecut3d.batch` segments);
* :func:`load_dataset` — any of these from a short text spec (what the benchmarks take).

``ground_truth()`` is an (H, W) int32 instance image with 0 = void, or ``None`` when the item has
none; ``kinds()`` maps instance ids to ``"plane"``/``"object"`` where that is known (else ``{}``).

Examples
--------
>>> from scenecut3d.datasets import load_dataset
>>> items = load_dataset("synthetic:1000-1001")
>>> [item.id for item in items]
['synthetic/1000', 'synthetic/1001']
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..frame import Frame
from .folder import IndexEntry, Item, read_index
from .nyu import NYU_CROP, NYU_CROP_INTRINSICS, NYU_INTRINSICS, NYUDepthV2, NYUItem, nyu_split
from .sequences import CAMERAS, FrameRef, Sequence, open_dataset, read_folder, read_icl, read_tum
from .synthetic import SyntheticScene, default_scene, generate_scene, write_scene

__all__ = ["SyntheticScene", "generate_scene", "default_scene", "write_scene",
           "Item", "IndexEntry", "read_index",
           "FrameRef", "Sequence", "CAMERAS", "read_folder", "read_tum", "read_icl", "open_dataset",
           "NYUDepthV2", "NYUItem", "NYU_INTRINSICS", "NYU_CROP", "NYU_CROP_INTRINSICS", "nyu_split",
           "SyntheticItem", "synthetic_dataset", "load_dataset", "DEFAULT_SYNTHETIC_SEEDS"]

#: The synthetic evaluation set of the benchmarks and the README: seeds 1000..1019 (disjoint from the
#: seeds the boundary weights are fitted on and from the tests' seed 0).
DEFAULT_SYNTHETIC_SEEDS = tuple(range(1000, 1020))


@functools.lru_cache(maxsize=2)
def _scene(seed: int, width: int, height: int, noise: bool) -> SyntheticScene:
    return generate_scene(seed, width, height, noise=noise)


@dataclass(frozen=True)
class SyntheticItem:
    """A generated scene as a dataset item (rendered on first use; the two most recent are cached)."""

    seed: int
    width: int = 640
    height: int = 480
    noise: bool = True

    @property
    def id(self) -> str:
        size = "" if (self.width, self.height) == (640, 480) else f"@{self.width}x{self.height}"
        return f"synthetic/{self.seed}{size}{'' if self.noise else '/clean'}"

    def scene(self) -> SyntheticScene:
        """The :class:`SyntheticScene` (shared cache: treat as read-only)."""
        return _scene(int(self.seed), int(self.width), int(self.height), bool(self.noise))

    def frame(self) -> Frame:
        return self.scene().frame()

    def ground_truth(self) -> np.ndarray:
        """(H, W) int32 instances, 0 = void (nothing hit)."""
        return self.scene().instances.copy()

    def kinds(self) -> dict[int, str]:
        return dict(self.scene().kinds)


def synthetic_dataset(seeds=DEFAULT_SYNTHETIC_SEEDS, width: int = 640, height: int = 480, *,
                      noise: bool = True) -> list[SyntheticItem]:
    """Generated scenes of the given seeds as items (``generate_scene(seed, width, height, noise=noise)``)."""
    seeds = [int(s) for s in seeds]
    if any(s < 0 for s in seeds):
        raise ValueError("seeds must be >= 0")
    return [SyntheticItem(s, int(width), int(height), bool(noise)) for s in seeds]


def _parse_seeds(text: str) -> list[int]:
    seeds = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                if hi < lo:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            elif part:
                seeds.append(int(part))
        except ValueError:
            raise ValueError(f"bad seed list {text!r}: expected e.g. '1000-1019' or '1,2,5'") from None
    return seeds


def load_dataset(spec, *, with_gt: bool = False) -> list:
    """Items of a dataset named by a short spec.

    ``spec`` is one of:

    * ``"synthetic"`` (seeds 1000..1019) or ``"synthetic:1000-1019"``, ``"synthetic:1,2,5"``;
    * ``"nyu:PATH"`` — the NYU test split at 640×480; ``"nyu-crop:PATH"`` — in Gupta et al.'s crop;
    * ``"index:PATH"`` or a path to a ``.json`` file — an ``index.json``;
    * ``"folder:PATH"`` — :func:`read_folder`; a path to a folder — :func:`open_dataset` (a folder
      of frames, a TUM RGB-D or an ICL-NUIM sequence).

    With ``with_gt``, only the items that have ground truth are kept.
    """
    spec = os.fspath(spec)
    kind, _, rest = spec.partition(":")
    if kind == "synthetic":
        items = synthetic_dataset(_parse_seeds(rest) if rest else DEFAULT_SYNTHETIC_SEEDS)
    elif kind in ("nyu", "nyu-crop") and rest:
        items = list(NYUDepthV2(rest, "test", crop=kind == "nyu-crop"))
    elif kind == "index" and rest:
        items = read_index(rest)
    elif kind == "folder" and rest:
        items = read_folder(rest)
    elif Path(spec).is_dir():
        items = open_dataset(spec)
    elif spec.endswith(".json"):
        items = read_index(spec)
    elif spec.endswith(".mat"):
        items = list(NYUDepthV2(spec, "test"))
    else:
        raise ValueError(f"unknown dataset {spec!r}: expected 'synthetic[:SEEDS]', 'nyu:PATH', 'nyu-crop:PATH', "
                         "'index:PATH', 'folder:PATH', an index.json path or a folder")
    if with_gt:
        items = [i for i in items if _has_gt(i)]
    return items


def _has_gt(item) -> bool:
    if isinstance(item, (IndexEntry, FrameRef)):
        return item.gt is not None
    return isinstance(item, (SyntheticItem, NYUItem)) or item.ground_truth() is not None
