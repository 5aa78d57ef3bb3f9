"""RGB-D sequences on disk: folders of frames, TUM RGB-D sequences and ICL-NUIM / Open3D folders.

Three layouts are read, each into a :class:`Sequence` of lazily loaded :class:`FrameRef`:

* **folder** (:func:`read_folder`): ``{stem}_color.png`` + ``{stem}_depth.png`` pairs (as
  :func:`scenecut3d.datasets.synthetic.write_scene` writes them, with an optional ``{stem}.json``
  sidecar holding ``intrinsics`` and ``depth_scale``), or ``rgb/`` (also ``image/``, ``color/``)
  and ``depth/`` subfolders with matching file stems. Intrinsics: given, else ``intrinsics.json``
  in the folder, else each frame's sidecar; depth scale: given, else the sidecar's, else 1000.
* **tum** (:func:`read_tum`): ``rgb.txt`` and ``depth.txt`` (``timestamp filename`` lines), each
  colour image paired with the depth image nearest in time within 0.02 s as TUM's
  ``associate.py`` does; poses from ``groundtruth.txt`` when present. Depth scale 5000.
  Intrinsics: given, else ``intrinsics.json``, else TUM's published calibration of the sensor
  named in the folder name (``freiburg1``/``2``/``3``).
* **icl** (:func:`read_icl`): ``rgb/`` (or ``image/``) + ``depth/`` subfolders, an optional
  ``intrinsics.json`` and a ``trajectory.log`` (Open3D's camera-to-world log format) giving the
  pose of every frame, as Open3D's reconstruction system and ICL-NUIM's Open3D copies use.
  Depth scale 1000.

Without intrinsics, frames fall back to :meth:`scenecut3d.Intrinsics.primesense` (640×480 only),
Open3D's default. TUM's freiburg1 and freiburg2 images are distorted; no undistortion is done.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..frame import Frame, Intrinsics, read_intrinsics

__all__ = ["CAMERAS", "FrameRef", "Sequence", "open_dataset", "read_folder", "read_tum", "read_icl",
           "read_trajectory_log", "associate", "camera_intrinsics"]

# Published calibrations (TUM RGB-D "file formats" page: ROS default, fr1, fr2, fr3 colour cameras).
CAMERAS = {
    "primesense": Intrinsics.primesense(),
    "tum_fr1": Intrinsics(640, 480, 517.3, 516.5, 318.6, 255.3),
    "tum_fr2": Intrinsics(640, 480, 520.9, 521.0, 325.1, 249.7),
    "tum_fr3": Intrinsics(640, 480, 535.4, 539.2, 320.1, 247.6),
}

_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
_COLOR_FOLDERS = ("rgb", "image", "color")


def camera_intrinsics(name: str) -> Intrinsics:
    """The intrinsics of a known camera: one of :data:`CAMERAS`."""
    if name not in CAMERAS:
        raise ValueError(f"unknown camera {name!r}: expected one of {', '.join(CAMERAS)}")
    return CAMERAS[name]


@dataclass(frozen=True, eq=False)
class FrameRef:
    """One frame of a sequence: where its images are and how to read them.

    Attributes
    ----------
    id : str
        A name unique in the sequence, usable as a folder name (file stem or TUM timestamp).
    color, depth : Path
    intrinsics : Intrinsics or None
        None: the ``sidecar``'s, else Open3D's PrimeSense default (640×480 only).
    depth_scale : float or None
        Raw depth units per metre; None: the ``sidecar``'s, else 1000.
    pose : (4, 4) float64 or None
        Camera-to-world transform, when the sequence has a trajectory.
    timestamp : float or None
        TUM colour timestamp in seconds.
    sidecar : Path or None
        A ``write_scene`` JSON with ``intrinsics`` and ``depth_scale``, read by :meth:`load`.
    """

    id: str
    color: Path
    depth: Path
    intrinsics: Intrinsics | None = None
    depth_scale: float | None = None
    pose: np.ndarray | None = None
    timestamp: float | None = None
    sidecar: Path | None = None

    def load(self) -> Frame:
        """Read the images into a :class:`~scenecut3d.Frame` (``ValueError`` naming the file if one is unreadable)."""
        intrinsics, depth_scale = self.intrinsics, self.depth_scale
        if self.sidecar is not None and (intrinsics is None or depth_scale is None):
            try:
                meta = json.loads(Path(self.sidecar).read_text(encoding="utf-8"))
                intrinsics = intrinsics or read_intrinsics(meta["intrinsics"])
                depth_scale = depth_scale or float(meta.get("depth_scale", 1000.0))
            except OSError as e:
                raise ValueError(f"cannot read {os.fspath(self.sidecar)!r}: {e.strerror or e}") from None
            except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as e:
                raise ValueError(f"bad frame sidecar {os.fspath(self.sidecar)!r}: {e}") from None
        return Frame.from_files(self.color, self.depth, intrinsics, depth_scale if depth_scale is not None else 1000.0)


@dataclass(eq=False)
class Sequence:
    """The frames of one dataset, in order.

    Attributes
    ----------
    root : Path
    kind : {"folder", "tum", "icl"}
    frames : list of FrameRef
    """

    root: Path
    kind: str
    frames: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.frames)

    def __iter__(self):
        return iter(self.frames)

    def __getitem__(self, i):
        return self.frames[i]

    @property
    def poses(self) -> np.ndarray | None:
        """(N, 4, 4) camera-to-world poses, or None unless every frame has one."""
        if not self.frames or any(f.pose is None for f in self.frames):
            return None
        return np.stack([f.pose for f in self.frames])


def _natural_key(name: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def _as_intrinsics(intrinsics, camera: str | None) -> Intrinsics | None:
    if intrinsics is not None and camera is not None:
        raise ValueError("give intrinsics or a camera name, not both")
    if camera is not None:
        return camera_intrinsics(camera)
    if intrinsics is None or isinstance(intrinsics, Intrinsics):
        return intrinsics
    if isinstance(intrinsics, (dict, str, os.PathLike)):
        return read_intrinsics(intrinsics)
    if hasattr(intrinsics, "get_focal_length") and hasattr(intrinsics, "get_principal_point"):
        return Intrinsics.from_open3d(intrinsics)
    raise TypeError(f"cannot use {type(intrinsics).__name__} as intrinsics")


def _folder_intrinsics(root: Path) -> Intrinsics | None:
    path = root / "intrinsics.json"
    return read_intrinsics(path) if path.is_file() else None


def _check_root(path) -> Path:
    root = Path(path)
    if not root.exists():
        raise ValueError(f"dataset not found: {os.fspath(root)!r}")
    if not root.is_dir():
        raise ValueError(f"dataset {os.fspath(root)!r} is not a folder")
    return root


def _images(folder: Path) -> dict:
    """Stem → path of the images in ``folder``."""
    return {p.stem: p for p in folder.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES and p.is_file()}


def _color_folder(root: Path) -> Path | None:
    return next((root / name for name in _COLOR_FOLDERS if (root / name).is_dir()), None)


def _subfolder_frames(root: Path, intrinsics, depth_scale) -> list:
    color_dir = _color_folder(root)
    colors, depths = _images(color_dir), _images(root / "depth")
    stems = sorted(colors.keys() & depths.keys(), key=_natural_key)
    if not stems:
        raise ValueError(f"dataset {os.fspath(root)!r}: no colour image in {color_dir.name}/ has a depth image "
                         "with the same name in depth/")
    return [FrameRef(stem, colors[stem], depths[stem], intrinsics, depth_scale) for stem in stems]


def read_folder(path, *, intrinsics=None, camera: str | None = None, depth_scale: float | None = None) -> Sequence:
    """Read a folder of ``{stem}_color.png`` / ``{stem}_depth.png`` pairs, or of ``rgb/`` + ``depth/`` images.

    Parameters
    ----------
    path : str or path-like
    intrinsics : Intrinsics, dict, JSON path or open3d PinholeCameraIntrinsic, optional
    camera : str, optional
        A name from :data:`CAMERAS`, instead of ``intrinsics``.
    depth_scale : float, optional
        Raw depth units per metre (default: each frame's sidecar, else 1000).

    Returns
    -------
    Sequence
        Frames in natural order of their stems; poses from a ``trajectory.log`` when present.
    """
    root = _check_root(path)
    intr = _as_intrinsics(intrinsics, camera) or _folder_intrinsics(root)
    if _color_folder(root) is not None and (root / "depth").is_dir():
        frames = _subfolder_frames(root, intr, depth_scale)
    else:
        colors = {p.name[: -len("_color.png")]: p for p in root.glob("*_color.png")}
        stems = sorted((stem for stem in colors if (root / f"{stem}_depth.png").is_file()), key=_natural_key)
        if not stems:
            raise ValueError(f"dataset {os.fspath(root)!r}: no *_color.png / *_depth.png pair, no rgb/ + depth/ "
                             "subfolders, no TUM rgb.txt/depth.txt")
        frames = []
        for stem in stems:
            sidecar = root / f"{stem}.json"
            frames.append(FrameRef(stem, colors[stem], root / f"{stem}_depth.png", intr, depth_scale,
                                   sidecar=sidecar if sidecar.is_file() else None))
    if (root / "trajectory.log").is_file():
        frames = _with_poses(frames, read_trajectory_log(root / "trajectory.log"), root)
    return Sequence(root, "folder", frames)


def read_icl(path, *, intrinsics=None, camera: str | None = None, depth_scale: float = 1000.0) -> Sequence:
    """Read an ICL-NUIM / Open3D folder: ``rgb/`` (or ``image/``) + ``depth/``, ``trajectory.log``.

    Frames pair colour and depth images by file stem; the k-th pose of ``trajectory.log`` is the
    k-th frame's (natural order). Intrinsics: given, else ``intrinsics.json``, else PrimeSense.
    """
    root = _check_root(path)
    if _color_folder(root) is None or not (root / "depth").is_dir():
        raise ValueError(f"dataset {os.fspath(root)!r}: an ICL-NUIM folder needs rgb/ (or image/) and depth/ subfolders")
    if not (root / "trajectory.log").is_file():
        raise ValueError(f"dataset {os.fspath(root)!r}: no trajectory.log")
    intr = _as_intrinsics(intrinsics, camera) or _folder_intrinsics(root)
    frames = _subfolder_frames(root, intr, depth_scale)
    return Sequence(root, "icl", _with_poses(frames, read_trajectory_log(root / "trajectory.log"), root))


def _with_poses(frames: list, poses: np.ndarray, root: Path) -> list:
    if len(poses) != len(frames):
        raise ValueError(f"dataset {os.fspath(root)!r}: trajectory.log has {len(poses)} poses for {len(frames)} frames")
    return [FrameRef(f.id, f.color, f.depth, f.intrinsics, f.depth_scale, pose, f.timestamp, f.sidecar)
            for f, pose in zip(frames, poses)]


def read_trajectory_log(path) -> np.ndarray:
    """(N, 4, 4) camera-to-world poses from Open3D's ``.log`` trajectory format.

    Each pose is a metadata line (three integers) followed by the four rows of the matrix, as
    ``open3d.io.write_pinhole_camera_trajectory`` writes them.
    """
    path = Path(path)
    try:
        lines = [line.split() for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]
    except OSError as e:
        raise ValueError(f"cannot read trajectory {os.fspath(path)!r}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise ValueError(f"trajectory {os.fspath(path)!r} is not a text file") from None
    if len(lines) % 5:
        raise ValueError(f"trajectory {os.fspath(path)!r}: {len(lines)} lines is not a multiple of 5 (metadata + 4 rows per pose)")
    poses = np.empty((len(lines) // 5, 4, 4))
    for k in range(len(poses)):
        rows = lines[5 * k + 1: 5 * k + 5]
        try:
            poses[k] = np.array(rows, dtype=float)
        except ValueError:
            raise ValueError(f"trajectory {os.fspath(path)!r}: pose {k} (line {5 * k + 2}) is not a 4×4 matrix of numbers") from None
    return poses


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


def _tum_camera(root: Path) -> Intrinsics | None:
    match = re.search(r"freiburg([123])", root.resolve().name)
    return CAMERAS[f"tum_fr{match.group(1)}"] if match else None


def read_tum(path, *, intrinsics=None, camera: str | None = None, depth_scale: float = 5000.0,
             max_difference: float = 0.02) -> Sequence:
    """Read a TUM RGB-D sequence folder (``rgb.txt``, ``depth.txt``, optional ``groundtruth.txt``).

    Parameters
    ----------
    path : str or path-like
    intrinsics, camera : optional
        As :func:`read_folder`; default ``intrinsics.json`` in the folder, else the calibration
        of the sensor in the folder name (``rgbd_dataset_freiburg1_xyz`` → ``tum_fr1``).
    depth_scale : float
        Raw depth units per metre; TUM's depth PNGs use 5000.
    max_difference : float
        Largest time difference (s) between an associated colour and depth image, and between
        a colour image and its ground-truth pose.

    Returns
    -------
    Sequence
        One frame per associated pair, ids the colour timestamps; poses from ``groundtruth.txt``
        (nearest within ``max_difference``, else None).
    """
    root = _check_root(path)
    for name in ("rgb.txt", "depth.txt"):
        if not (root / name).is_file():
            raise ValueError(f"dataset {os.fspath(root)!r}: a TUM sequence needs {name}")
    intr = _as_intrinsics(intrinsics, camera) or _folder_intrinsics(root) or _tum_camera(root)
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
    frames = [FrameRef(rgb_files[i][0], root / rgb_files[i][1], root / depth_files[j][1], intr, depth_scale, pose,
                       float(rgb_t[i]))
              for (i, j), pose in zip(pairs, poses)]
    return Sequence(root, "tum", frames)


def open_dataset(path, kind: str | None = None, *, intrinsics=None, camera: str | None = None,
                 depth_scale: float | None = None) -> Sequence:
    """Read a dataset folder, telling its layout from its files unless ``kind`` is given.

    ``rgb.txt`` + ``depth.txt`` → TUM; image subfolders with a ``trajectory.log`` → ICL-NUIM;
    otherwise a folder of frames. ``depth_scale`` None keeps each reader's default.
    """
    root = _check_root(path)
    if kind is None:
        if (root / "rgb.txt").is_file() and (root / "depth.txt").is_file():
            kind = "tum"
        elif (root / "trajectory.log").is_file() and _color_folder(root) is not None and (root / "depth").is_dir():
            kind = "icl"
        else:
            kind = "folder"
    readers = {"folder": read_folder, "tum": read_tum, "icl": read_icl}
    if kind not in readers:
        raise ValueError(f"unknown dataset kind {kind!r}: expected one of {', '.join(readers)}")
    extra = {} if depth_scale is None else {"depth_scale": depth_scale}
    return readers[kind](root, intrinsics=intrinsics, camera=camera, **extra)
