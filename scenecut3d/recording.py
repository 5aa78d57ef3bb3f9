"""Rerun recordings (``.rrd``) of segmentations, to look at them in the Rerun viewer.

A :class:`Recorder` writes one recording, frame by frame: the colour image, the depth image
(metres), the label image as a segmentation image whose annotation context names every segment
("plane 3", "object 7") and gives it its :func:`~scenecut3d.labels.segment_palette` colour, each
segment's point cloud, each plane's outline, the pinhole camera and, for a sequence with poses,
the camera's pose in the world and its path. :func:`record` records a list of segmentations;
the CLI's ``--rerun out.rrd`` (``segment`` and ``batch``) uses the same recorder. Open the file
with ``rerun out.rrd``. Needs the optional extra: ``pip install 'scenecut3d[viz]'``.

Entities
--------
Geometry is in the package's camera coordinates (metres, x right, y down, z forward) under
``world/camera``, which the frame's pose places in the world.

``world/camera``
    ``Transform3D``: the camera-to-world pose of the frame (none without a pose); the
    ``AnnotationContext`` of the frame's segments (class id = segment id).
``world/camera/image``
    ``Pinhole``: the frame's intrinsics, image plane of the frame's size.
``world/camera/image/color``, ``.../depth``, ``.../segmentation``
    ``Image`` (RGB), ``DepthImage`` (float32 metres, ``meter=1``, 0 where invalid) and
    ``SegmentationImage`` (uint16 segment ids, 0 unassigned).
``world/camera/segments/<plane_003 | object_012>``
    ``Points3D``: the segment's valid points (class id = segment id), in the order of
    :attr:`~scenecut3d.Segment.indices`; named as in GLB and PLY exports
    (:func:`scenecut3d.export.segment_name`).
``world/camera/segments/<plane_003>/outline``
    ``LineStrips3D``: the plane's outline, a closed polygon on :attr:`~scenecut3d.Segment.plane`:
    the convex hull of the segment's points projected onto it (holes and concave parts not shown).
``world/camera_path``
    ``LineStrips3D`` (static): the camera positions of the posed frames, in frame order.

Every frame is on the ``frame`` timeline (its index) and, when its time is known (TUM), on the
``stamp`` timeline. A segment of one frame that the next frame lacks is cleared there, so the
viewer shows each frame's segments only. A recording without any pose has the camera fixed at
the world's origin, whose axes are then the camera's (``RDF``).

The file is written atomically: from the first frame on, the recording streams into a temporary
file beside it, which :meth:`Recorder.close` syncs and renames into place; a recording that fails or is interrupted leaves no
``.rrd`` behind.
"""

from __future__ import annotations

import contextlib
import os
import uuid
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ._validate import integer, number, positive_integer

__all__ = ["Recorder", "record", "batch_result_logger", "VIZ_INSTALL", "APPLICATION_ID"]

VIZ_INSTALL = "pip install 'scenecut3d[viz]'"
#: The application id of every recording (the viewer groups recordings by it).
APPLICATION_ID = "scenecut3d"

_CAMERA = "world/camera"
_IMAGE = f"{_CAMERA}/image"
_SEGMENTS = f"{_CAMERA}/segments"
_PATH = "world/camera_path"
_POSE = "pose"  # not an entity path: the camera's Transform3D
_POINT_COLORS = ("image", "segment")


def _import_rerun():
    try:
        import rerun
    except ImportError as e:
        raise ImportError(f"Rerun recordings need rerun-sdk, which is not installed: {VIZ_INSTALL}") from e
    return rerun


def _plane_outline(points: np.ndarray, plane) -> np.ndarray | None:
    """(K + 1, 3) closed polygon: the convex hull of ``points`` projected onto ``plane``, on the plane.

    None when the points span no area (fewer than three, or collinear).
    """
    from scipy.spatial import ConvexHull, QhullError

    normal, offset = np.asarray(plane[:3], dtype=np.float64), float(plane[3])
    first = np.cross(normal, np.eye(3)[np.argmin(np.abs(normal))])
    first /= np.linalg.norm(first)
    basis = np.stack([first, np.cross(normal, first)])
    points = points.astype(np.float64)
    try:
        # the coordinates in the plane of the points' orthogonal projections onto it (the basis is orthogonal to the normal)
        corners = points[ConvexHull(points @ basis.T).vertices]
    except (QhullError, ValueError):
        return None
    corners -= (corners @ normal + offset)[:, None] * normal
    return np.concatenate([corners, corners[:1]])


class Recorder:
    """Writes segmentations, frame by frame, into one Rerun recording file.

    Parameters
    ----------
    path : path-like
        The ``.rrd`` file; its folder is created if needed. It is streamed into a temporary file
        beside it from the first frame on, and appears only when :meth:`close` succeeds (used as
        a context manager: when the block ends without an exception); an existing file is
        replaced then.
    point_colors : {"image", "segment"}
        The points' colours: their pixels' (default), or their segment's palette colour.
    point_stride : int
        Record the points of every ``point_stride``-th pixel row and column only (default 1:
        every point). A 640×480 frame takes about 4 MB of the file with every point, about
        half of it the points.
    recording_id : str, optional
        Rerun's recording id (a UUID); a new random one by default.

    Raises
    ------
    ImportError
        Without rerun-sdk (``pip install 'scenecut3d[viz]'``).
    ValueError
        For a path that does not end in ``.rrd`` or that is a folder.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from scenecut3d import SceneCut
    >>> from scenecut3d.synthetic import generate_scene
    >>> seg = SceneCut()(generate_scene(0, 160, 120).frame())
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "seg.rrd"
    >>> with Recorder(path) as recorder:
    ...     recorder.log(0, seg)
    >>> path.stat().st_size > 0
    True
    """

    def __init__(self, path, *, point_colors: str = "image", point_stride: int = 1, recording_id: str | None = None):
        rr = _import_rerun()
        path = Path(path)
        if path.suffix != ".rrd":
            raise ValueError(f"a Rerun recording's file name ends in .rrd, got {os.fspath(path)!r}")
        if path.is_dir():
            raise ValueError(f"recording path {os.fspath(path)!r} is a folder")
        if point_colors not in _POINT_COLORS:
            raise ValueError(f"point_colors must be one of {', '.join(_POINT_COLORS)}, got {point_colors!r}")
        self.path = path
        self._rr = rr
        self._point_colors = point_colors
        self._point_stride = positive_integer(point_stride, "point_stride")
        self._recording_id = recording_id or uuid.uuid4()
        self._stack = contextlib.ExitStack()
        self._stream = None  # opened by the first frame (after a batch has removed its folder's temporary files)
        self._logged: dict = {}  # frame index -> the entity paths logged there (_POSE: its pose)
        self._positions: dict = {}  # frame index -> camera position in the world
        self._stamps: dict = {}  # frame index -> its timestamp, or None
        self._closed = self._aborted = False

    def _open(self):
        """The recording stream, streaming into the temporary file of :attr:`path` from the first call on."""
        from .export import atomic_path

        if self._closed:
            raise ValueError(f"the recording {os.fspath(self.path)!r} is closed")
        if self._stream is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self._stack.enter_context(atomic_path(self.path))
            self._stream = self._rr.RecordingStream(APPLICATION_ID, recording_id=self._recording_id)
            try:
                self._stream.save(tmp, default_blueprint=_blueprint(self._rr))
            except BaseException as e:
                self._abort(e)
                raise
        return self._stream

    # -- logging -------------------------------------------------------------------------------

    def log(self, frame_index: int, segmentation, pose=None, *, timestamp: float | None = None) -> None:
        """Record one segmentation at ``frame_index``.

        Parameters
        ----------
        frame_index : int
            The frame's place on the ``frame`` timeline (>= 0); frames may come in any order.
        segmentation : Segmentation
        pose : (4, 4) array, optional
            Camera-to-world transform of the frame (rigid).
        timestamp : float, optional
            Seconds since the Unix epoch (TUM's timestamps): the frame's place on the ``stamp`` timeline.
        """
        from .segmentation import Segmentation

        if not isinstance(segmentation, Segmentation):
            raise TypeError(f"segmentation must be a Segmentation, got {type(segmentation).__name__}")
        self._log(frame_index, segmentation.frame, segmentation.labels, [(s.id, s.kind) for s in segmentation.segments],
                  {s.id: s.plane for s in segmentation.planes}, pose, timestamp)

    def log_outputs(self, frame_index: int, folder, frame, pose=None, *, timestamp: float | None = None) -> None:
        """Record a segmentation written to disk by :func:`scenecut3d.export.write_outputs`.

        ``labels.png`` and ``segments.json`` of ``folder`` (what :mod:`scenecut3d.batch` writes
        per frame), with the :class:`~scenecut3d.Frame` that was segmented, give the same
        recording as :meth:`log` of the segmentation.

        Raises
        ------
        ValueError
            When the files are missing or unreadable, or do not fit ``frame``.
        """
        labels, segments, planes = _read_outputs(Path(folder))
        if labels.shape != frame.shape:
            raise ValueError(f"{os.fspath(folder)}: labels.png is {labels.shape[1]}×{labels.shape[0]} but the frame is "
                             f"{frame.shape[1]}×{frame.shape[0]}")
        self._log(frame_index, frame, labels, segments, planes, pose, timestamp)

    def _log(self, frame_index, frame, labels: np.ndarray, segments: list, planes: dict, pose, timestamp) -> None:
        from ._validate import rigid_pose as check_pose
        from .export import segment_name
        from .frame import Frame
        from .labels import segment_palette

        rr = self._rr
        if not isinstance(frame, Frame):
            raise TypeError(f"frame must be a Frame, got {type(frame).__name__}")
        frame_index = integer(frame_index, "frame_index")
        pose = None if pose is None else check_pose(pose)
        timestamp = None if timestamp is None else number(timestamp, "timestamp")
        labels = np.asarray(labels)
        if labels.shape != frame.shape:
            raise ValueError(f"labels are {labels.shape} but the frame is {frame.shape}")
        if labels.size and labels.max() > np.iinfo(np.uint16).max:
            raise ValueError("more than 65535 segments do not fit a segmentation image's class ids")
        labels = labels.astype(np.uint16)
        palette = segment_palette(max((s_id for s_id, _ in segments), default=0) + 1)

        stream = self._open()
        self._stamps[frame_index] = timestamp
        self._set_time(frame_index)
        logged = self._logged.setdefault(frame_index, set())
        if pose is not None:
            stream.log(_CAMERA, rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]))
            self._positions[frame_index] = pose[:3, 3].copy()
            logged.add(_POSE)
        stream.log(_CAMERA, rr.AnnotationContext(
            [rr.AnnotationInfo(id=s_id, label=f"{kind} {s_id}", color=palette[s_id]) for s_id, kind in segments]))
        k = frame.intrinsics
        stream.log(_IMAGE, rr.Pinhole(focal_length=[k.fx, k.fy], principal_point=[k.cx, k.cy],
                                      resolution=[k.width, k.height], camera_xyz=rr.ViewCoordinates.RDF))
        stream.log(f"{_IMAGE}/color", rr.Image(frame.color))
        stream.log(f"{_IMAGE}/depth", rr.DepthImage(np.nan_to_num(frame.depth, nan=0.0), meter=1.0))
        stream.log(f"{_IMAGE}/segmentation", rr.SegmentationImage(labels))

        xyz, rgb = frame.xyz.reshape(-1, 3), frame.color.reshape(-1, 3)
        for (s_id, kind), indices in zip(segments, _segment_indices(labels, frame.valid, [s for s, _ in segments])):
            entity = f"{_SEGMENTS}/{segment_name(SimpleNamespace(id=s_id, kind=kind))}"
            outline = None if s_id not in planes else _plane_outline(xyz[indices], planes[s_id])  # of every point
            if self._point_stride > 1:
                rows, columns = np.divmod(indices, frame.shape[1])
                indices = indices[(rows % self._point_stride == 0) & (columns % self._point_stride == 0)]
            colors = rgb[indices] if self._point_colors == "image" else None  # None: the class colour
            stream.log(entity, rr.Points3D(xyz[indices], colors=colors, class_ids=s_id))
            logged.add(entity)
            if outline is not None:
                stream.log(f"{entity}/outline", rr.LineStrips3D([outline], colors=palette[s_id], class_ids=s_id))
                logged.add(f"{entity}/outline")

    def _clear_what_ends(self) -> None:
        """Clear each entity (and pose) at the first logged frame after one that has it, if that one lacks it.

        Done once all frames are in, since a batch's frames arrive in any order.
        """
        rr, stream = self._rr, self._stream
        indices = sorted(self._logged)
        for before, index in zip(indices, indices[1:]):
            ended = self._logged[before] - self._logged[index]
            if not ended:
                continue
            self._set_time(index)
            for entity in sorted(ended):
                if entity == _POSE:  # a frame without a pose is not where the last one was
                    stream.log(_CAMERA, rr.Transform3D.cleared())
                else:
                    stream.log(entity, rr.Clear(recursive=False))

    def _set_time(self, frame_index: int) -> None:
        self._stream.reset_time()
        self._stream.set_time("frame", sequence=frame_index)
        if self._stamps.get(frame_index) is not None:
            self._stream.set_time("stamp", timestamp=self._stamps[frame_index])

    # -- finishing -----------------------------------------------------------------------------

    def close(self) -> Path:
        """Finish the recording (the camera path, the world's axes) and move it into place.

        Returns
        -------
        Path
            The recording file.
        """
        if self._aborted:
            raise ValueError(f"the recording {os.fspath(self.path)!r} was aborted: it has no file")
        if self._closed:
            return self.path
        rr, stream = self._rr, self._open()  # a recording without frames is still a recording
        try:
            self._clear_what_ends()
            if len(self._positions) >= 2:
                path = np.array([self._positions[i] for i in sorted(self._positions)])
                stream.log(_PATH, rr.LineStrips3D([path]), static=True)
            if not self._positions:
                stream.log("world", rr.ViewCoordinates.RDF, static=True)  # the world is the camera's frame
            stream.flush()
            stream.disconnect()  # closes the file, with its footer
        except BaseException as e:
            self._abort(e)
            raise
        self._closed = True
        self._stack.close()  # syncs the file and renames it into place
        return self.path

    def abort(self) -> None:
        """Discard the recording: no file is written."""
        if not self._closed:
            self._abort(RuntimeError("recording aborted"))

    def _abort(self, error: BaseException) -> None:
        self._closed = self._aborted = True
        if self._stream is not None:
            with contextlib.suppress(Exception):
                self._stream.disconnect()
        # the temporary file is removed as for any failed atomic write
        self._stack.__exit__(type(error), error, error.__traceback__)

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is None:
            self.close()
        elif not self._closed:
            self._abort(exc)

    def __repr__(self) -> str:
        return f"Recorder({os.fspath(self.path)!r}{', closed' if self._closed else ''})"


def _segment_indices(labels: np.ndarray, valid: np.ndarray, ids: list) -> list:
    """For each id, the flat indices of its pixels with a valid point, ascending (:attr:`Segment.indices`)."""
    flat = np.flatnonzero(valid.ravel())
    values = labels.ravel()[flat]
    order = np.argsort(values, kind="stable")
    bounds = np.searchsorted(values[order], [[i, i + 1] for i in ids]).reshape(-1, 2)
    return [flat[order[lo:hi]] for lo, hi in bounds]


def _read_outputs(folder: Path) -> tuple:
    """``labels.png``, ``[(id, kind)]`` and ``{id: plane equation}`` of a :func:`~scenecut3d.export.write_outputs` folder."""
    import json

    from PIL import Image

    from ._validate import rigid_pose as check_pose
    from .export import LABELS_FILE, SUMMARY_FILE

    try:
        with Image.open(folder / LABELS_FILE) as image:
            labels = np.asarray(image)
        summary = json.loads((folder / SUMMARY_FILE).read_text(encoding="utf-8"))
        entries = summary["segments"]
        segments = [(int(e["id"]), str(e["kind"])) for e in entries]
        planes = {int(e["id"]): np.array(e["plane"], dtype=np.float64) for e in entries if e["kind"] == "plane"}
        if summary.get("coordinates", {}).get("frame") == "world":  # written with world_frame: back to the camera's
            pose = check_pose(summary["pose"]["camera_to_world"])
            # n_w . (R p + t) + d_w = 0  <=>  (R^T n_w) . p + (d_w + n_w . t) = 0
            planes = {i: np.append(pose[:3, :3].T @ plane[:3], plane[3] + plane[:3] @ pose[:3, 3])
                      for i, plane in planes.items()}
    except OSError as e:
        raise ValueError(f"cannot read the segmentation in {os.fspath(folder)!r}: {e.strerror or e}") from None
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"cannot read the segmentation in {os.fspath(folder)!r}: bad {SUMMARY_FILE} or "
                         f"{LABELS_FILE} ({type(e).__name__}: {e})") from None
    if labels.ndim != 2:
        raise ValueError(f"{os.fspath(folder / LABELS_FILE)!r} is not a single-channel label image")
    return labels, segments, planes


def record(segmentations, path, *, poses=None, timestamps=None, point_colors: str = "image",
           point_stride: int = 1) -> Path:
    """Write segmentations, frames 0, 1, …, into the Rerun recording ``path`` (``.rrd``).

    Parameters
    ----------
    segmentations : iterable of Segmentation
    path : path-like
    poses : sequence of (4, 4) arrays (or None entries), optional
        Camera-to-world pose of each frame, as ``Sequence.poses``.
    timestamps : sequence of float, optional
        Seconds since the Unix epoch of each frame.
    point_colors, point_stride
        As for :class:`Recorder`.

    Returns
    -------
    Path
        The recording; nothing is written when anything fails.
    """
    segmentations = list(segmentations)
    for name, values in (("poses", poses), ("timestamps", timestamps)):
        if values is not None and len(values) != len(segmentations):
            raise ValueError(f"{len(values)} {name} for {len(segmentations)} segmentations")
    with Recorder(path, point_colors=point_colors, point_stride=point_stride) as recorder:
        for index, seg in enumerate(segmentations):
            recorder.log(index, seg, None if poses is None else poses[index],
                         timestamp=None if timestamps is None else timestamps[index])
    return recorder.path


def batch_result_logger(recorder: Recorder, sequence, out):
    """An ``on_result`` callback for :func:`scenecut3d.batch.segment_dataset` that records each finished frame.

    Runs in the batch's own process, whatever the engine: a frame segmented now or earlier
    (``done`` or ``skipped``) is read back from ``out/<frame name>/`` with its input frame (read
    again) and its pose and timestamp from ``sequence``, at its index in ``sequence``. A frame
    that cannot be read back is a warning, and the recording goes on.

    Parameters
    ----------
    recorder : Recorder
    sequence : Sequence
        The dataset the batch segments (:func:`~scenecut3d.datasets.sequences.open_dataset`).
    out : path-like
        The batch's output folder.
    """
    from .frame import DepthScaleWarning

    refs = {ref.name: (index, ref) for index, ref in enumerate(sequence)}
    out = Path(out)

    def log(result) -> None:
        if result.status not in ("done", "skipped") or result.id not in refs:
            return
        index, ref = refs[result.id]
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DepthScaleWarning)  # told once, when it was segmented
                frame = ref.frame()
            recorder.log_outputs(index, out / ref.name, frame, ref.pose, timestamp=ref.timestamp)
        except (OSError, ValueError) as e:
            warnings.warn(f"frame {ref.name} is not in the recording: {e}", RuntimeWarning, stacklevel=2)

    return log


def _blueprint(rr):
    """The viewer's default layout: the 3D world beside the colour image (segments on top) and the depth."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial3DView(origin="world", name="3D"),
        rrb.Vertical(rrb.Spatial2DView(origin=_IMAGE, name="segments",
                                       contents=["$origin/color", "$origin/segmentation"]),
                     rrb.Spatial2DView(origin=_IMAGE, name="depth", contents=["$origin/depth"])),
        column_shares=[2, 1]))
