"""Frames on disk: an ``index.json`` file, or a folder of colour/depth/ground-truth images.

Every reader returns items with the common dataset interface (:class:`Item`): ``.id``,
``.frame()`` and ``.ground_truth()`` (``None`` without one), plus ``.kinds()``.

**index.json** — a JSON list of entries ``{"id", "rgb", "depth", "depth_scale", "intrinsics": {width,
height, fx, fy, cx, cy}, optional "gt" (uint16 PNG of instances, 0 = void) and "gt_info" (JSON
with ``{"instances": {"1": {"type": "plane" | "object", ...}}}``)}``, paths relative to the index.

**A folder** (:func:`read_folder`), in one of two layouts:

* sub-folders: colour images in ``rgb/`` (or ``color/``, ``colour/``, ``image/``, ``images/``), depth
  in ``depth/`` (or ``depths/``), optional ground truth in ``gt/`` (or ``labels/``, ``instances/``),
  matched by file stem (``rgb/0001.png``, ``depth/0001.png``, ``gt/0001.png``);
* flat: ``<stem>_color.png`` (or ``_rgb``, ``_colour``), ``<stem>_depth.png`` and optional
  ``<stem>_labels.png`` (or ``_gt``, ``_instances``), what
  :func:`scenecut3d.datasets.synthetic.write_scene` writes.

The camera comes from the ``intrinsics`` argument, else a per-frame ``<stem>.json`` sidecar with an
``"intrinsics"`` object (and optionally ``"depth_scale"``; again ``write_scene``'s format), else an
``intrinsics.json`` in the folder (which may also hold ``"depth_scale"``). Depth images hold raw
units: metres = value / ``depth_scale`` (argument, sidecar, ``intrinsics.json``, else 1000).
Ground-truth images are single-channel instance ids, 0 = void; a sidecar ``"kinds"`` object
(``{"1": "plane"}``) gives their types.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from ..frame import Frame, Intrinsics, read_image, read_intrinsics

__all__ = ["Item", "IndexEntry", "read_index", "read_folder"]


@runtime_checkable
class Item(Protocol):
    """The common interface of dataset items (index entries, folders, NYU, synthetic scenes)."""

    @property
    def id(self) -> str: ...

    def frame(self) -> Frame: ...

    def ground_truth(self) -> np.ndarray | None: ...


@dataclass(frozen=True)
class IndexEntry:
    """One frame on disk (an ``index.json`` entry or a frame of a folder): paths and camera, read lazily.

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


_COLOR_DIRS = ("rgb", "color", "colour", "image", "images")
_DEPTH_DIRS = ("depth", "depths")
_GT_DIRS = ("gt", "labels", "instances")
_COLOR_SUFFIXES = ("_color", "_rgb", "_colour")
_GT_SUFFIXES = ("_labels", "_gt", "_instances")
_IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg")


def _images(folder: Path, extensions=_IMAGE_EXTENSIONS) -> dict[str, Path]:
    """stem -> path of the image files directly in ``folder`` (PNG preferred over JPEG for one stem)."""
    out = {}
    for p in sorted(folder.iterdir()):
        if p.is_file() and p.suffix.lower() in extensions:
            if p.stem not in out or p.suffix.lower() == ".png":
                out[p.stem] = p
    return out


def _first_dir(root: Path, names) -> Path | None:
    return next((root / n for n in names if (root / n).is_dir()), None)


def _read_json(path: Path, what: str) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise ValueError(f"cannot read {what} {os.fspath(path)!r}: {e.strerror or e}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{what} {os.fspath(path)!r} is not valid JSON: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{what} {os.fspath(path)!r} must hold a JSON object")
    return data


def read_folder(path, *, intrinsics=None, depth_scale: float | None = None, with_gt: bool = False) -> list[IndexEntry]:
    """The frames of a folder of colour, depth and (optionally) ground-truth images, sorted by stem.

    See the module documentation for the two layouts and where the camera and depth scale come
    from. Colour images without a depth image (or the reverse) are skipped.

    Parameters
    ----------
    path : str or PathLike
        The folder.
    intrinsics : Intrinsics, dict or JSON path, optional
        The camera of every frame (overrides sidecars and ``intrinsics.json``).
    depth_scale : float, optional
        Raw depth units per metre (overrides sidecars and ``intrinsics.json``; default 1000).
    with_gt : bool
        Keep only the frames that have a ground-truth image.

    Returns
    -------
    list of IndexEntry
        ``id`` is ``"<folder name>/<stem>"``.

    Raises
    ------
    ValueError
        The folder does not exist, holds no frame, or a frame has no camera.
    """
    root = Path(path)
    if not root.is_dir():
        raise ValueError(f"not a folder: {os.fspath(root)!r}")
    color_dir, depth_dir = _first_dir(root, _COLOR_DIRS), _first_dir(root, _DEPTH_DIRS)
    frames = {}  # stem -> (rgb, depth, gt)
    if color_dir is not None and depth_dir is not None:
        colors, depths = _images(color_dir), _images(depth_dir, (".png",))
        gt_dir = _first_dir(root, _GT_DIRS)
        gts = _images(gt_dir, (".png",)) if gt_dir is not None else {}
        frames = {stem: (colors[stem], depths[stem], gts.get(stem)) for stem in sorted(colors.keys() & depths.keys())}
    else:
        files = _images(root)

        def find(stem, suffixes):
            return next((files[stem + s] for s in suffixes if stem + s in files), None)

        for name in sorted(files):
            if not name.endswith("_depth"):
                continue
            stem = name[: -len("_depth")]
            rgb = find(stem, _COLOR_SUFFIXES)
            if rgb is not None:
                frames[stem] = (rgb, files[name], find(stem, _GT_SUFFIXES))
    if not frames:
        raise ValueError(f"no frames in {os.fspath(root)!r}: expected rgb/ and depth/ sub-folders with matching file "
                         "names, or <stem>_color.png and <stem>_depth.png files")

    folder_camera, folder_scale = None, None
    if (root / "intrinsics.json").is_file():
        data = _read_json(root / "intrinsics.json", "intrinsics file")
        folder_camera = data
        folder_scale = data.get("depth_scale")
    if intrinsics is not None and not isinstance(intrinsics, (Intrinsics, dict)):
        intrinsics = read_intrinsics(intrinsics)  # a path: read once, errors now
    if isinstance(intrinsics, dict):
        intrinsics = read_intrinsics(intrinsics)

    out = []
    for stem, (rgb, depth, gt) in frames.items():
        if with_gt and gt is None:
            continue
        sidecar = root / f"{stem}.json"
        meta = _read_json(sidecar, "sidecar") if sidecar.is_file() else {}
        camera = intrinsics if intrinsics is not None else meta.get("intrinsics", folder_camera)
        if camera is None:
            raise ValueError(f"no camera for frame {stem!r} of {os.fspath(root)!r}: pass intrinsics=..., or add "
                             "intrinsics.json to the folder or an \"intrinsics\" object to "
                             f"{stem}.json")
        camera = camera if isinstance(camera, Intrinsics) else read_intrinsics(camera)
        scale = depth_scale if depth_scale is not None else meta.get("depth_scale", folder_scale)
        scale = 1000.0 if scale is None else float(scale)
        if not np.isfinite(scale) or scale <= 0:
            raise ValueError(f"depth_scale must be a positive number, got {scale}")
        info = sidecar if gt is not None and sidecar.is_file() and "kinds" in meta else None
        out.append(IndexEntry(id=f"{root.name}/{stem}", rgb=rgb, depth=depth, depth_scale=scale, intrinsics=camera,
                              gt=gt, gt_info=info))
    return out
