"""ICL-NUIM / Open3D folders: image sub-folders and a ``trajectory.log`` of camera poses."""

from __future__ import annotations

import os

from .folder import _folder_frames, _has_subfolders
from .sequences import DEFAULT_DEPTH_SCALE, Sequence, _Camera, _check_root, _with_trajectory

__all__ = ["read_icl"]


def read_icl(path, *, intrinsics=None, camera: str | None = None, depth_scale: float | None = None) -> Sequence:
    """Read an ICL-NUIM / Open3D folder: ``rgb/`` (or ``image/``, ...) + ``depth/``, ``trajectory.log``.

    Frames pair colour and depth images by file stem; the k-th pose of ``trajectory.log`` is the
    k-th frame's (natural order). Camera and depth scale as :func:`read_folder`.
    """
    root = _check_root(path)
    if not _has_subfolders(root):
        raise ValueError(f"dataset {os.fspath(root)!r}: an ICL-NUIM folder needs rgb/ (or image/) and depth/ subfolders")
    if not (root / "trajectory.log").is_file():
        raise ValueError(f"dataset {os.fspath(root)!r}: no trajectory.log")
    frames = _folder_frames(root, _Camera(root, intrinsics, camera, depth_scale, DEFAULT_DEPTH_SCALE))
    return Sequence(root, "icl", _with_trajectory(frames, root))
