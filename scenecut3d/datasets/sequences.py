"""Sequences of RGB-D frames on disk, whatever their layout: the frame references, the camera and
depth-scale order, poses, and :func:`open_dataset` (a folder of frames, a TUM RGB-D sequence, an
ICL-NUIM / Open3D folder, told from the files; one reader module per layout).

Every reader returns a :class:`Sequence` (a list, with ``root``, ``kind`` and ``poses``) of
:class:`FrameRef` items. A :class:`FrameRef` has the common dataset interface
(:class:`scenecut3d.datasets.index.Item`): ``.id`` (``"<folder name>/<name>"``), ``.frame()``,
``.ground_truth()`` (None without one) and ``.kinds()``; plus ``.name`` (the frame's name in its
dataset — file stem or TUM timestamp — which batch output folders are named after) and ``.pose``
(camera-to-world, or None). The same folders therefore serve batch segmentation
(:mod:`scenecut3d.batch`) and evaluation (:func:`scenecut3d.evaluation.load_dataset`).

Layouts
-------
* **folder** (:func:`~scenecut3d.datasets.folder.read_folder`), one of

  - sub-folders: colour images in ``rgb/`` (or ``color/``, ``colour/``, ``image/``, ``images/``),
    depth in ``depth/`` (or ``depths/``), optional ground truth in ``gt/`` (or ``labels/``,
    ``instances/``), matched by file stem (``rgb/0001.png``, ``depth/0001.png``, ``gt/0001.png``);
  - flat: ``{stem}_color.png`` (or ``_rgb``, ``_colour``), ``{stem}_depth.png`` and optional
    ``{stem}_labels.png`` (or ``_gt``, ``_instances``), as
    :func:`scenecut3d.synthetic.write_scene` writes them;
  - clouds (when neither of the above has a frame): organized ``{stem}.pcd`` files
    (:meth:`scenecut3d.Frame.from_pcd`; each frame's camera is the one given, else fitted to its
    points; coordinates in metres unless a ``depth_scale`` is given), optional ``{stem}_labels.png``.

  Either layout may have per-frame ``{stem}.json`` sidecars (``write_scene``'s: ``"intrinsics"``,
  ``"depth_scale"``, ``"kinds"`` — the ground-truth instance types, ``{"1": "plane"}``), an
  ``intrinsics.json`` and a ``trajectory.log`` (poses). Frames are in natural order of their
  stems; a colour image without a depth image (or the reverse) is skipped.
* **tum** (:func:`~scenecut3d.datasets.tum.read_tum`): ``rgb.txt`` and ``depth.txt`` (``timestamp filename`` lines), each
  colour image paired with the depth image nearest in time within 0.02 s as TUM's
  ``associate.py`` does; poses from ``groundtruth.txt`` when present. Depth scale 5000.
* **icl** (:func:`~scenecut3d.datasets.icl.read_icl`): the sub-folder layout with a ``trajectory.log`` (Open3D's
  camera-to-world log format) giving the pose of every frame, as Open3D's reconstruction system
  and ICL-NUIM's Open3D copies use.

* **bag** (:func:`~scenecut3d.datasets.rosbag.read_bag`): a ROS 1 ``.bag`` or a ROS 2 bag folder,
  colour and depth topics paired by header stamp, intrinsics from CameraInfo, poses from tf or a
  pose topic (needs ``pip install 'scenecut3d[ros]'``).

:func:`open_dataset` tells the layout from the files.

Camera and depth scale
----------------------
The intrinsics of a frame are, in this order of precedence:

1. the ``intrinsics`` argument (the CLI's ``--intrinsics``);
2. the ``"intrinsics"`` of the frame's ``{stem}.json`` sidecar;
3. ``intrinsics.json`` in the dataset folder;
4. the ``camera`` argument, a name from :data:`CAMERAS` (the CLI's ``--camera``);
5. TUM only: the published calibration of the sensor named in the folder name
   (``freiburg1``/``2``/``3``), else ``ValueError``;
6. Open3D's default, :meth:`scenecut3d.Intrinsics.primesense`, for 640×480 frames; a frame of
   another size is a ``ValueError`` ("no camera") when the dataset is read.

The depth scale (raw units per metre) of a frame is the first of (:func:`frame_camera` and the
CLI's ``segment`` use the same order, without the sidecar and the dataset folder):

1. the ``depth_scale`` argument (the CLI's ``--depth-scale``);
2. the ``"depth_scale"`` of the frame's ``{stem}.json`` sidecar;
3. the ``"depth_scale"`` of the intrinsics file: the ``intrinsics`` argument's JSON (or dict),
   else ``intrinsics.json`` in the dataset folder;
4. the camera's, :data:`CAMERA_DEPTH_SCALES`: of the ``camera`` argument, else (TUM) of the
   sensor named in the folder name — 5000 for TUM's cameras, 1000 for PrimeSense;
5. the layout's default: 5000 for a TUM sequence, else :data:`DEFAULT_DEPTH_SCALE` (1000, millimetres).

TUM's freiburg1 and freiburg2 images are distorted; no undistortion is done.
"""

from __future__ import annotations

import dataclasses
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._cameras import CAMERA_TABLE
from ..frame import Frame, Intrinsics, _intrinsics_from_any, _parse_intrinsics, read_intrinsics, read_json_object
from .index import read_ground_truth, read_kinds

__all__ = ["CAMERAS", "CAMERA_DEPTH_SCALES", "DEFAULT_DEPTH_SCALE", "FrameRef", "Sequence", "open_dataset",
           "read_trajectory_log", "camera_intrinsics", "frame_camera"]

# Published calibrations (TUM RGB-D "file formats" page: ROS default, fr1, fr2, fr3 colour cameras), from the
# table the CLI lists the names of without importing numpy.
CAMERAS = {name: Intrinsics(*calibration) for name, (calibration, _) in CAMERA_TABLE.items()}
#: Raw depth units per metre of each camera of :data:`CAMERAS`: TUM's PNGs are 1/5000 m, PrimeSense's millimetres.
CAMERA_DEPTH_SCALES = {name: depth_scale for name, (_, depth_scale) in CAMERA_TABLE.items()}
#: Depth scale when nothing gives one: millimetres (NYU, Kinect, RealSense).
DEFAULT_DEPTH_SCALE = 1000.0
_TUM_DEPTH_SCALE = 5000.0



def camera_intrinsics(name: str) -> Intrinsics:
    """The intrinsics of a known camera: one of :data:`CAMERAS`."""
    if name not in CAMERAS:
        raise ValueError(f"unknown camera {name!r}: expected one of {', '.join(CAMERAS)}")
    return CAMERAS[name]


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return a is not None and b is not None and np.array_equal(a, b)
    return a == b


@dataclass(frozen=True, eq=False)
class FrameRef:
    """One frame on disk: where its images are and its camera, read lazily (a dataset :class:`Item`).

    Attributes
    ----------
    dataset : str
        The dataset folder's name.
    name : str
        A name unique in the dataset, usable as a folder name (file stem or TUM timestamp).
    color, depth : Path
        The colour and depth images; for an organized ``.pcd`` cloud both are its file.
    intrinsics : Intrinsics or None
        None for a cloud whose camera is fitted to its points when it is read.
    depth_scale : float
        Raw depth units per metre (a cloud's coordinate units per metre).
    gt : Path or None
        Single-channel instance image, 0 = void.
    gt_info : Path or None
        JSON with ``{"kinds": {id: type}}`` (a sidecar) or ``{"instances": {id: {"type": ...}}}``.
    pose : (4, 4) float64 or None
        Camera-to-world transform, when the dataset has a trajectory.
    timestamp : float or None
        TUM colour timestamp in seconds.
    """

    dataset: str
    name: str
    color: Path
    depth: Path
    intrinsics: Intrinsics
    depth_scale: float
    gt: Path | None = None
    gt_info: Path | None = None
    pose: np.ndarray | None = None
    timestamp: float | None = None

    @property
    def id(self) -> str:
        """``"<dataset>/<name>"``, unique across datasets (as ``"nyu/0001"``, ``"synthetic/1000"``)."""
        return f"{self.dataset}/{self.name}"

    def frame(self, strict: bool = False) -> Frame:
        """Read the images into a :class:`~scenecut3d.Frame` (``ValueError`` naming the file if one is unreadable).

        Implausible depth is a :class:`~scenecut3d.DepthScaleWarning`, or a ``ValueError`` if ``strict``.
        """
        if Path(self.depth).suffix.lower() == ".pcd":  # an organized cloud: colour and depth in one file
            return Frame.from_pcd(self.depth, self.intrinsics, self.depth_scale, strict=strict)
        return Frame.from_files(self.color, self.depth, self.intrinsics, self.depth_scale, strict=strict)

    def ground_truth(self) -> np.ndarray | None:
        """(H, W) int32 instance labels, 0 = void; None when the frame has none."""
        return None if self.gt is None else read_ground_truth(self.gt)

    def kinds(self) -> dict[int, str]:
        """Instance id → "plane" | "object" from ``gt_info`` (empty without one)."""
        return {} if self.gt_info is None else read_kinds(self.gt_info)

    def __eq__(self, other):
        if not isinstance(other, FrameRef):
            return NotImplemented
        return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in dataclasses.fields(self))

    def __hash__(self):
        return hash((self.dataset, self.name, self.color, self.depth))


class Sequence(list):
    """The frames of one dataset, in order: a list of :class:`FrameRef`.

    Attributes
    ----------
    root : Path
    kind : {"folder", "tum", "icl", "bag"}
    frames : list of FrameRef
        The frames, as a plain list.
    poses : (N, 4, 4) float64 or None
    """

    def __init__(self, root, kind: str, frames=()):
        super().__init__(frames)
        self.root = Path(root)
        self.kind = kind

    @property
    def frames(self) -> list:
        return list(self)

    @property
    def poses(self) -> np.ndarray | None:
        """(N, 4, 4) camera-to-world poses, or None unless every frame has one."""
        if not self or any(f.pose is None for f in self):
            return None
        return np.stack([f.pose for f in self])

    def __repr__(self) -> str:
        return f"Sequence({os.fspath(self.root)!r}, {self.kind!r}, {len(self)} frames)"


def _natural_key(name: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def _as_intrinsics(intrinsics) -> tuple[Intrinsics | None, float | None]:
    """The intrinsics argument as :class:`Intrinsics`, and the ``depth_scale`` of its JSON file or dict."""
    if intrinsics is None:
        return None, None
    if isinstance(intrinsics, (dict, str, os.PathLike)):
        source = "intrinsics dict" if isinstance(intrinsics, dict) else os.fspath(intrinsics)
        data = intrinsics if isinstance(intrinsics, dict) else read_json_object(source, "intrinsics file")
        scale = data.get("depth_scale")
        return _parse_intrinsics(data, source), None if scale is None else _check_scale(scale, source)
    return _intrinsics_from_any(intrinsics), None


def _check_scale(scale, source: str) -> float:
    try:
        value = float(scale)
    except (TypeError, ValueError):
        raise ValueError(f"depth_scale must be a positive number, got {scale!r} ({source})") from None
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"depth_scale must be a positive number, got {value} ({source})")
    return value


def _intrinsics_in(data: dict, path: Path, what: str) -> Intrinsics:
    try:
        return read_intrinsics(data)
    except (TypeError, ValueError) as e:
        raise ValueError(f"bad intrinsics in {what} {os.fspath(path)!r}: {e}") from None


class _Camera:
    """Resolves each frame's intrinsics and depth scale in the documented order of precedence.

    ``root`` None (a single frame) has no ``intrinsics.json``; ``camera`` None with ``fallback``
    (a TUM sequence's sensor from its folder name) uses ``fallback`` as the camera.
    """

    def __init__(self, root: Path | None, intrinsics, camera: str | None, depth_scale, default_scale: float,
                 fallback: str | None = None):
        if intrinsics is not None and camera is not None:
            raise ValueError("give intrinsics or a camera name, not both")
        self.intrinsics, self.file_scale = _as_intrinsics(intrinsics)
        camera = camera if camera is not None else fallback
        self.camera = camera_intrinsics(camera) if camera is not None else None
        self.camera_scale = CAMERA_DEPTH_SCALES[camera] if camera is not None else None
        self.depth_scale = None if depth_scale is None else _check_scale(depth_scale, "argument")
        self.default_scale = default_scale
        self.folder_intrinsics = None
        path = root / "intrinsics.json" if root is not None else None
        if path is not None and path.is_file() and (self.intrinsics is None or self.file_scale is None):
            data = read_json_object(path, "intrinsics file")
            if self.intrinsics is None:
                self.folder_intrinsics = _intrinsics_in(data, path, "intrinsics file")
            if self.file_scale is None and data.get("depth_scale") is not None:
                self.file_scale = _check_scale(data["depth_scale"], os.fspath(path))

    def __call__(self, meta: dict, sidecar: Path | None) -> tuple[Intrinsics | None, float]:
        intrinsics = self.intrinsics
        if intrinsics is None and meta.get("intrinsics") is not None:
            intrinsics = _intrinsics_in(meta["intrinsics"], sidecar, "sidecar")
        intrinsics = intrinsics or self.folder_intrinsics or self.camera
        sidecar_scale = None if meta.get("depth_scale") is None else _check_scale(meta["depth_scale"], os.fspath(sidecar))
        # the depth-scale order of the module documentation
        scale = next(s for s in (self.depth_scale, sidecar_scale, self.file_scale, self.camera_scale, self.default_scale)
                     if s is not None)
        return intrinsics, scale


def frame_camera(intrinsics=None, camera: str | None = None, depth_scale: float | None = None
                 ) -> tuple[Intrinsics | None, float]:
    """The intrinsics (None: none given) and depth scale of a single frame, in the module's order.

    Parameters
    ----------
    intrinsics : Intrinsics, dict, JSON path or open3d PinholeCameraIntrinsic, optional
        A JSON file's or dict's ``"depth_scale"`` is the depth scale unless ``depth_scale`` is given.
    camera : str, optional
        A name from :data:`CAMERAS` (not together with ``intrinsics``); its depth scale is
        :data:`CAMERA_DEPTH_SCALES`'s.
    depth_scale : float, optional
        Raw depth units per metre; default as above, else :data:`DEFAULT_DEPTH_SCALE`.
    """
    return _Camera(None, intrinsics, camera, depth_scale, DEFAULT_DEPTH_SCALE)({}, None)


def _check_root(path) -> Path:
    root = Path(path)
    if not root.exists():
        raise ValueError(f"not a folder: {os.fspath(root)!r} does not exist")
    if not root.is_dir():
        raise ValueError(f"not a folder: {os.fspath(root)!r} is a file")
    return root


def _dataset_name(root: Path) -> str:
    return Path(os.path.abspath(root)).name


def _with_trajectory(frames: list, root: Path) -> list:
    poses = read_trajectory_log(root / "trajectory.log")
    if len(poses) != len(frames):
        raise ValueError(f"dataset {os.fspath(root)!r}: trajectory.log has {len(poses)} poses for {len(frames)} frames")
    return [dataclasses.replace(f, pose=pose) for f, pose in zip(frames, poses)]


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


def open_dataset(path, kind: str | None = None, *, intrinsics=None, camera: str | None = None,
                 depth_scale: float | None = None, **bag_options) -> Sequence:
    """Read a dataset folder, telling its layout from its files unless ``kind`` is given.

    ``rgb.txt`` + ``depth.txt`` → TUM; image subfolders with a ``trajectory.log`` → ICL-NUIM;
    a ``.bag`` file or a folder with ``metadata.yaml`` → a ROS bag
    (:func:`~scenecut3d.datasets.rosbag.read_bag`, which takes the ``bag_options``: topics,
    ``max_time_difference``); otherwise a folder of frames. ``depth_scale`` None keeps each
    reader's default.
    """
    from .folder import _has_subfolders, read_folder
    from .icl import read_icl
    from .rosbag import is_bag, read_bag
    from .tum import read_tum

    if kind == "bag" or (kind is None and is_bag(path)):
        return read_bag(path, intrinsics=intrinsics, camera=camera, depth_scale=depth_scale, **bag_options)
    if bag_options:
        raise ValueError(f"{', '.join(sorted(bag_options))}: options of ROS bags, not of a dataset folder")
    root = _check_root(path)
    if kind is None:
        if (root / "rgb.txt").is_file() and (root / "depth.txt").is_file():
            kind = "tum"
        elif (root / "trajectory.log").is_file() and _has_subfolders(root):
            kind = "icl"
        else:
            kind = "folder"
    readers = {"folder": read_folder, "tum": read_tum, "icl": read_icl}
    if kind not in readers:
        raise ValueError(f"unknown dataset kind {kind!r}: expected one of {', '.join(readers)}, bag")
    return readers[kind](root, intrinsics=intrinsics, camera=camera, depth_scale=depth_scale)
