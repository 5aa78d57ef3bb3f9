"""Frames listed in an ``index.json`` file.

The index is a JSON list of entries ``{"id", "rgb", "depth", "depth_scale", "intrinsics": {width,
height, fx, fy, cx, cy}, optional "gt" (uint16 PNG of instances, 0 = void) and "gt_info" (JSON
with ``{"instances": {"1": {"type": "plane" | "object", ...}}}``)}``, paths relative to the index.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..frame import Frame, read_image, read_intrinsics

__all__ = ["IndexEntry", "read_index"]


@dataclass(frozen=True)
class IndexEntry:
    """One frame of an index: paths and camera, read lazily."""

    id: str
    rgb: Path
    depth: Path
    depth_scale: float
    intrinsics: dict
    gt: Path | None = None
    gt_info: Path | None = None

    def frame(self) -> Frame:
        return Frame.from_files(self.rgb, self.depth, read_intrinsics(self.intrinsics), self.depth_scale)

    def ground_truth(self) -> np.ndarray | None:
        """(H, W) int32 instance labels, 0 = void; None when the entry has none."""
        if self.gt is None:
            return None
        labels = read_image(self.gt)
        if labels.ndim != 2:
            raise ValueError(f"ground truth {str(self.gt)!r} must be a single-channel image")
        return labels.astype(np.int32)

    def kinds(self) -> dict[int, str]:
        """Instance id → "plane" | "object" from ``gt_info`` (empty without one)."""
        if self.gt_info is None:
            return {}
        with open(self.gt_info, encoding="utf-8") as f:
            info = json.load(f)
        return {int(k): v["type"] for k, v in info.get("instances", {}).items()}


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
