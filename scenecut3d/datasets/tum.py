"""TUM RGB-D sequences: ``rgb.txt``/``depth.txt`` lists paired by time, ``groundtruth.txt`` poses."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from .sequences import _TUM_DEPTH_SCALE, CAMERAS, FrameRef, Sequence, _Camera, _check_root, _dataset_name

__all__ = ["read_tum", "associate"]


def _read_tum_list(path: Path, columns: int) -> tuple[np.ndarray, list]:
    """Timestamps and the first ``columns`` fields (timestamp text included) of a TUM list file (``#`` comments)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise ValueError(f"cannot read {os.fspath(path)!r}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{os.fspath(path)!r} is not a text file") from None
    stamps, rest = [], []
    for number, line in enumerate(text.splitlines(), start=1):
        fields = line.replace(",", " ").split()
        if not fields or fields[0].startswith("#"):
            continue
        if len(fields) < columns:
            raise ValueError(f"{os.fspath(path)}:{number}: expected {columns} fields, got {len(fields)}")
        try:
            stamps.append(float(fields[0]))
        except ValueError:
            raise ValueError(f"{os.fspath(path)}:{number}: bad timestamp {fields[0]!r}") from None
        rest.append(fields[:columns])
    return np.asarray(stamps, dtype=float), rest


def associate(first, second, max_difference: float = 0.02, offset: float = 0.0) -> np.ndarray:
    """Pair timestamps as TUM's ``associate.py``: closest pairs first, each timestamp used once.

    Parameters
    ----------
    first, second : (N,), (M,) float
        Timestamps in seconds.
    max_difference : float
        Largest ``|first - (second + offset)|`` of a pair.
    offset : float
        Added to ``second``.

    Returns
    -------
    (K, 2) int64
        Index pairs ``(i, j)`` into ``first`` and ``second``, sorted by ``first[i]``.
    """
    first, second = np.asarray(first, dtype=float), np.asarray(second, dtype=float) + offset
    order = np.argsort(second, kind="stable")
    sorted_second = second[order]
    lo = np.searchsorted(sorted_second, first - max_difference, side="left")
    hi = np.searchsorted(sorted_second, first + max_difference, side="right")
    counts = hi - lo
    i = np.repeat(np.arange(len(first)), counts)
    # the k-th candidate of first[i] is sorted_second[lo[i] + k]
    within = np.arange(len(i)) - np.repeat(np.cumsum(counts) - counts, counts)
    j = order[np.repeat(lo, counts) + within]
    diff = np.abs(first[i] - second[j])
    keep = diff < max_difference
    i, j, diff = i[keep], j[keep], diff[keep]
    used_i, used_j, pairs = set(), set(), []
    for k in np.lexsort((second[j], first[i], diff)):
        if i[k] not in used_i and j[k] not in used_j:
            used_i.add(i[k])
            used_j.add(j[k])
            pairs.append((i[k], j[k]))
    pairs.sort(key=lambda p: first[p[0]])
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


def _quaternion_pose(values) -> np.ndarray:
    """4×4 from TUM's ``tx ty tz qx qy qz qw``."""
    t, (x, y, z, w) = values[:3], values[3:] / np.linalg.norm(values[3:])
    pose = np.eye(4)
    pose[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    pose[:3, 3] = t
    return pose


def _tum_camera(root: Path) -> str | None:
    """The name of the TUM camera in a sequence's folder name (``rgbd_dataset_freiburg1_xyz`` → ``tum_fr1``)."""
    match = re.search(r"freiburg([123])", root.resolve().name)
    return f"tum_fr{match.group(1)}" if match else None


def read_tum(path, *, intrinsics=None, camera: str | None = None, depth_scale: float | None = None,
             max_difference: float = 0.02) -> Sequence:
    """Read a TUM RGB-D sequence folder (``rgb.txt``, ``depth.txt``, optional ``groundtruth.txt``).

    Parameters
    ----------
    path : str or path-like
    intrinsics, camera : optional
        As :func:`read_folder`: ``intrinsics``, else ``intrinsics.json`` in the folder, else
        ``camera``, else the calibration of the sensor in the folder name
        (``rgbd_dataset_freiburg1_xyz`` → ``tum_fr1``).
    depth_scale : float, optional
        Raw depth units per metre (default: the intrinsics file's, else the camera's, else 5000,
        TUM's; see the module documentation).
    max_difference : float
        Largest time difference (s) between an associated colour and depth image, and between
        a colour image and its ground-truth pose.

    Returns
    -------
    Sequence of FrameRef
        One frame per associated pair, names the colour timestamps; poses from ``groundtruth.txt``
        (nearest within ``max_difference``, else None).
    """
    root = _check_root(path)
    for name in ("rgb.txt", "depth.txt"):
        if not (root / name).is_file():
            raise ValueError(f"dataset {os.fspath(root)!r}: a TUM sequence needs {name}")
    intr, scale = _Camera(root, intrinsics, camera, depth_scale, _TUM_DEPTH_SCALE, _tum_camera(root))({}, None)
    if intr is None:
        raise ValueError(f"dataset {os.fspath(root)!r}: cannot tell the TUM camera from the folder name; "
                         f"give intrinsics or a camera ({', '.join(c for c in CAMERAS if c.startswith('tum'))})")
    rgb_t, rgb_files = _read_tum_list(root / "rgb.txt", 2)
    depth_t, depth_files = _read_tum_list(root / "depth.txt", 2)
    pairs = associate(rgb_t, depth_t, max_difference)
    if not len(pairs):
        raise ValueError(f"dataset {os.fspath(root)!r}: no colour and depth timestamps within {max_difference} s")
    poses = [None] * len(pairs)
    if (root / "groundtruth.txt").is_file():
        gt_t, gt_values = _read_tum_list(root / "groundtruth.txt", 8)
        try:
            gt = np.array([g[1:] for g in gt_values], dtype=float)
        except ValueError:
            raise ValueError(f"{os.fspath(root / 'groundtruth.txt')}: poses must be 7 numbers") from None
        for k, g in associate(rgb_t[pairs[:, 0]], gt_t, max_difference):
            poses[k] = _quaternion_pose(gt[g])
    dataset = _dataset_name(root)
    frames = [FrameRef(dataset, rgb_files[i][0], root / rgb_files[i][1], root / depth_files[j][1], intr, scale,
                       pose=pose, timestamp=float(rgb_t[i]))
              for (i, j), pose in zip(pairs, poses)]
    return Sequence(root, "tum", frames)
