"""The folder layout: colour, depth and ground-truth images side by side or in sub-folders, or
organized ``.pcd`` clouds (see :mod:`scenecut3d.datasets.sequences` for the layouts and the
camera order)."""

from __future__ import annotations

import os
from pathlib import Path

from ..frame import Intrinsics, read_json_object
from .sequences import DEFAULT_DEPTH_SCALE, FrameRef, Sequence, _Camera, _check_root, _check_scale, _dataset_name, _natural_key, _with_trajectory

__all__ = ["read_folder"]

_IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg")
_COLOR_DIRS = ("rgb", "color", "colour", "image", "images")
_DEPTH_DIRS = ("depth", "depths")
_GT_DIRS = ("gt", "labels", "instances")
_COLOR_SUFFIXES = ("_color", "_rgb", "_colour")
_GT_SUFFIXES = ("_labels", "_gt", "_instances")
_CLOUD_EXTENSION = ".pcd"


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


def _has_subfolders(root: Path) -> bool:
    return _first_dir(root, _COLOR_DIRS) is not None and _first_dir(root, _DEPTH_DIRS) is not None


def _scan(root: Path) -> list[tuple[str, Path, Path, Path | None]]:
    """(stem, colour, depth, ground truth or None) of every frame of a folder, in natural order of stems."""
    frames = []
    if _has_subfolders(root):
        colors, depths = _images(_first_dir(root, _COLOR_DIRS)), _images(_first_dir(root, _DEPTH_DIRS))
        gt_dir = _first_dir(root, _GT_DIRS)
        gts = _images(gt_dir, (".png",)) if gt_dir is not None else {}
        frames = [(stem, colors[stem], depths[stem], gts.get(stem)) for stem in colors.keys() & depths.keys()]
    else:
        files = _images(root)

        def find(stem, suffixes):
            return next((files[stem + s] for s in suffixes if stem + s in files), None)

        for name in files:
            if name.endswith("_depth"):
                stem = name[: -len("_depth")]
                color = find(stem, _COLOR_SUFFIXES)
                if color is not None:
                    frames.append((stem, color, files[name], find(stem, _GT_SUFFIXES)))
    if not frames:
        # organized clouds, each its frame's colour and depth: <stem>.pcd with optional <stem>_labels.png
        files = _images(root, (".png",))
        frames = [(p.stem, p, p, next((files[p.stem + s] for s in _GT_SUFFIXES if p.stem + s in files), None))
                  for p in sorted(root.iterdir()) if p.is_file() and p.suffix.lower() == _CLOUD_EXTENSION]
    if not frames:
        raise ValueError(f"no frames in {os.fspath(root)!r}: expected rgb/ and depth/ sub-folders with matching file "
                         "names, <stem>_color.png and <stem>_depth.png files, organized <stem>.pcd clouds, or a TUM "
                         "sequence's rgb.txt and depth.txt")
    return sorted(frames, key=lambda f: _natural_key(f[0]))


def _image_size(path: Path) -> tuple[int, int] | None:
    from PIL import Image

    try:
        with Image.open(path) as image:
            return image.size
    except Exception:  # noqa: BLE001 - an unreadable image is reported when the frame is read
        return None


def _folder_frames(root: Path, camera: _Camera) -> list[FrameRef]:
    dataset, primesense = _dataset_name(root), Intrinsics.primesense()
    out = []
    for stem, color, depth, gt in _scan(root):
        sidecar = root / f"{stem}.json"
        meta = read_json_object(sidecar, "sidecar") if sidecar.is_file() else {}
        intrinsics, scale = camera(meta, sidecar)
        if color.suffix.lower() == _CLOUD_EXTENSION:
            # a cloud's camera is fitted to its points unless one is given; its coordinates are metres
            # unless the depth_scale argument or the sidecar says otherwise
            sidecar_scale = meta.get("depth_scale")
            scale = camera.depth_scale or (1.0 if sidecar_scale is None else _check_scale(sidecar_scale, os.fspath(sidecar)))
        elif intrinsics is None:
            size = _image_size(color)
            if size is not None and size != (primesense.width, primesense.height):
                raise ValueError(
                    f"no camera for frame {stem!r} of {os.fspath(root)!r} ({size[0]}×{size[1]}; Open3D's default "
                    "camera is 640×480 only): pass intrinsics or a camera, or add intrinsics.json to the folder or "
                    f"an \"intrinsics\" object to {stem}.json")
            intrinsics = primesense
        info = sidecar if gt is not None and "kinds" in meta else None
        out.append(FrameRef(dataset, stem, color, depth, intrinsics, scale, gt, info))
    return out


def read_folder(path, *, intrinsics=None, camera: str | None = None, depth_scale: float | None = None,
                with_gt: bool = False) -> Sequence:
    """The frames of a folder of colour, depth and (optionally) ground-truth images.

    See the module documentation for the two layouts (sub-folders, or flat ``{stem}_color.png`` /
    ``{stem}_depth.png`` pairs with optional ``{stem}.json`` sidecars).

    Parameters
    ----------
    path : str or path-like
    intrinsics : Intrinsics, dict, JSON path or open3d PinholeCameraIntrinsic, optional
        The camera of every frame. Otherwise, in order: each frame's sidecar, the folder's
        ``intrinsics.json``, ``camera``, Open3D's PrimeSense default (640×480 frames only).
    camera : str, optional
        A name from :data:`CAMERAS`, used for frames without a sidecar or ``intrinsics.json``
        camera (not together with ``intrinsics``).
    depth_scale : float, optional
        Raw depth units per metre (default: the sidecar's, else the intrinsics file's, else the
        camera's, else 1000; see the module documentation).
    with_gt : bool
        Keep only the frames that have a ground-truth image.

    Returns
    -------
    Sequence of FrameRef
        In natural order of the stems (``f2`` before ``f10``); ``id`` is ``"<folder name>/<stem>"``,
        ``name`` the stem; poses from a ``trajectory.log`` when present.

    Raises
    ------
    ValueError
        The folder does not exist, holds no frame, has a bad sidecar, trajectory or depth scale,
        or a frame that is not 640×480 has no camera.
    """
    root = _check_root(path)
    frames = _folder_frames(root, _Camera(root, intrinsics, camera, depth_scale, DEFAULT_DEPTH_SCALE))
    if (root / "trajectory.log").is_file():
        frames = _with_trajectory(frames, root)
    if with_gt:
        frames = [f for f in frames if f.gt is not None]
    return Sequence(root, "folder", frames)
