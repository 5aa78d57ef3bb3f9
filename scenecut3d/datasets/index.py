"""Frames on disk listed by an ``index.json`` file, and the common interface of dataset items.

Every dataset item (:class:`Item`) has ``.id``, ``.frame()`` and ``.ground_truth()`` (``None``
without one), plus ``.kinds()``. This module reads ``index.json`` files into :class:`IndexEntry`
items; folders of frames, TUM RGB-D and ICL-NUIM sequences are read by
:mod:`scenecut3d.datasets.folder`, :mod:`~scenecut3d.datasets.tum` and :mod:`~scenecut3d.datasets.icl`
into :class:`~scenecut3d.datasets.sequences.FrameRef` items,
which share the ground-truth readers below.

**index.json** — a JSON list of entries ``{"id", "rgb", "depth", "depth_scale", "intrinsics": {width,
height, fx, fy, cx, cy}, optional "gt" (uint16 PNG of instances, 0 = void) and "gt_info" (JSON
with ``{"instances": {"1": {"type": "plane" | "object", ...}}}``)}``, paths relative to the index.

Ground-truth images are single-channel instance ids, 0 = void.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from ..frame import Frame, Intrinsics, read_image, read_intrinsics

__all__ = ["Item", "IndexEntry", "read_index", "read_ground_truth", "read_kinds"]


@runtime_checkable
class Item(Protocol):
    """The common interface of dataset items (index entries, folder/TUM/ICL frames, NYU, synthetic scenes)."""

    @property
    def id(self) -> str: ...

    def frame(self) -> Frame: ...

    def ground_truth(self) -> np.ndarray | None: ...


@dataclass(frozen=True)
class IndexEntry:
    """One ``index.json`` entry: paths and camera, read lazily.

    ``intrinsics`` is a dict (flat or Open3D layout) or an :class:`~scenecut3d.frame.Intrinsics`;
    ``gt_info`` a JSON file with ``{"instances": {id: {"type": ...}}}`` or ``{"kinds": {id: type}}``.
    """

    id: str
    rgb: Path
    depth: Path
    depth_scale: float
    intrinsics: dict | Intrinsics
    gt: Path | None = None
    gt_info: Path | None = None

    def frame(self) -> Frame:
        intrinsics = self.intrinsics if isinstance(self.intrinsics, Intrinsics) else read_intrinsics(self.intrinsics)
        return Frame.from_files(self.rgb, self.depth, intrinsics, self.depth_scale)

    def ground_truth(self) -> np.ndarray | None:
        """(H, W) int32 instance labels, 0 = void; None when the entry has none."""
        return None if self.gt is None else read_ground_truth(self.gt)

    def kinds(self) -> dict[int, str]:
        """Instance id → "plane" | "object" from ``gt_info`` (empty without one)."""
        return {} if self.gt_info is None else read_kinds(self.gt_info)


def read_ground_truth(path) -> np.ndarray:
    """(H, W) int32 instance labels, 0 = void, from a single-channel label image."""
    labels = read_image(path)
    if labels.ndim != 2:
        raise ValueError(f"ground truth {os.fspath(path)!r} must be a single-channel image")
    return labels.astype(np.int32)


def read_kinds(path) -> dict[int, str]:
    """Instance id → type from a JSON file with ``{"instances": {id: {"type": ...}}}`` or ``{"kinds": {id: type}}``."""
    with open(path, encoding="utf-8") as f:
        info = json.load(f)
    if "instances" in info:
        return {int(k): v["type"] for k, v in info["instances"].items()}
    return {int(k): str(v) for k, v in info.get("kinds", {}).items()}


def read_index(path, *, with_gt: bool = False) -> list[IndexEntry]:
    """Read an ``index.json``; with ``with_gt`` keep only the entries that have ground truth."""
    path = Path(path)
    try:
        entries = json.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise ValueError(f"cannot read index {os.fspath(path)!r}: {e.strerror or e}") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"index {os.fspath(path)!r} is not valid JSON: {e}") from None
    if not isinstance(entries, list):
        raise ValueError(f"index {os.fspath(path)!r} must hold a JSON list of frames")
    root = path.parent
    out = []
    for i, e in enumerate(entries):
        try:
            out.append(IndexEntry(
                id=str(e["id"]), rgb=root / e["rgb"], depth=root / e["depth"], depth_scale=float(e["depth_scale"]),
                intrinsics=dict(e["intrinsics"]), gt=root / e["gt"] if e.get("gt") else None,
                gt_info=root / e["gt_info"] if e.get("gt_info") else None))
        except (KeyError, TypeError) as err:
            raise ValueError(f"index {os.fspath(path)!r}, entry {i}: missing or bad field {err}") from None
    return [e for e in out if e.gt is not None] if with_gt else out
