"""Evaluation sets named by a short text spec: the readers of :mod:`scenecut3d.datasets` and
the generated scenes of :mod:`scenecut3d.synthetic` behind one string (what the benchmarks take)."""

from __future__ import annotations

import os
from pathlib import Path

from ..datasets import FrameRef, IndexEntry, NYUDepthV2, NYUItem, open_dataset, read_folder, read_index

__all__ = ["load_dataset"]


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
        from ..synthetic import DEFAULT_SYNTHETIC_SEEDS, synthetic_dataset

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
    from ..synthetic import SyntheticItem

    return isinstance(item, (SyntheticItem, NYUItem)) or item.ground_truth() is not None
