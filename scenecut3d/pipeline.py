"""The SceneCut pipeline: Frame → BoundaryMap → Hierarchy → NodeScores → Cut → Segmentation.

Normals, boundaries, the hierarchy and PCL's plane proposals run on the frame reduced to at most
``config.working_max_pixels`` pixels; moments, plane fits and labels use every pixel. PCL's normals
take two threads (bands of rows); a second thread then runs what does not wait for the stage
before: the frame's HSV colours, its reliable depth and PCL's plane proposals (pooled at full
resolution) beside the boundary and hierarchy stages, so the "planes" timing is only the wait for
them. :meth:`SceneCut.stream`, whose frames overlap already, runs these stages in its workers' own
threads, one each.
"""

from __future__ import annotations

import time
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from typing import Iterator

from .boundary import DEFAULT_OBJECTNESS_SCALE, BoundaryDetector, detector_from_config
from .config import SceneCutConfig
from .energies import hsv_cone, pool_plane_proposals, propose_planes, score_nodes
from .frame import as_frame, reduction_factor, upsample
from .geometry import estimate_normals
from .hierarchy import build_hierarchy
from .segmentation import Segmentation, assemble_segmentation
from .sensor import reliable_depth
from .treecut import optimal_cut

__all__ = ["SceneCut", "segment_pointcloud"]


class SceneCut:
    """Joint object and planar-surface segmentation of one RGB-D frame (Pham et al., ICRA 2018).

    Reusable: build once, call on every frame.

    Parameters
    ----------
    config : SceneCutConfig, optional
    boundary_detector : callable, optional
        ``detector(frame, normals) -> BoundaryMap``; defaults to the detector that
        ``config.boundary_model`` names (:func:`scenecut3d.boundary.detector_from_config`), built
        once here. When ``config.objectness_scale`` is None, the detector's ``objectness_scale``
        calibrates Eq. 7 (:data:`~scenecut3d.boundary.DEFAULT_OBJECTNESS_SCALE` for a detector
        without one); ``self.config`` holds the value used.

    Examples
    --------
    >>> from scenecut3d import SceneCut
    >>> from scenecut3d.synthetic import default_scene
    >>> seg = SceneCut()(default_scene().frame())
    >>> seg.labels.shape
    (480, 640)
    """

    def __init__(self, config: SceneCutConfig | None = None, boundary_detector: BoundaryDetector | None = None):
        if config is not None and not isinstance(config, SceneCutConfig):
            raise TypeError(f"config must be a SceneCutConfig, got {type(config).__name__}")
        config = config or SceneCutConfig()
        self.boundary_detector = boundary_detector or detector_from_config(config)
        if config.objectness_scale is None:  # the detector's calibration of Eq. 7
            config = config.replace(objectness_scale=getattr(self.boundary_detector, "objectness_scale", DEFAULT_OBJECTNESS_SCALE))
        self.config = config

    def __call__(self, data, intrinsics=None, depth_scale: float | None = None) -> Segmentation:
        """Segment a frame: anything :func:`segment_pointcloud` takes (an Open3D ``RGBDImage``, a ``(color, depth)``
        pair, an organized cloud, a :class:`Frame`)."""
        return self._segment(data, intrinsics, depth_scale, ThreadPoolExecutor(max_workers=1), normal_threads=2)

    def _segment(self, data, intrinsics, depth_scale, side: Executor, normal_threads: int) -> Segmentation:
        """The pipeline, with ``side`` running the stages that do not wait for the one before, and
        PCL's normals on ``normal_threads`` threads."""
        timings = {}
        clock = time.perf_counter()

        def lap(stage):
            nonlocal clock
            now = time.perf_counter()
            timings[stage] = now - clock
            clock = now

        config = self.config
        frame = as_frame(data, intrinsics, depth_scale)
        factor = reduction_factor(frame.shape, config.working_max_pixels)
        work = frame.reduced(factor)
        lap("input")
        with side:
            # PCL's normals (normal_threads bands of rows, GIL released) first; then the work on the
            # frame alone and PCL's plane proposals run beside the boundary and hierarchy stages.
            work_normals, _ = estimate_normals(work.xyz, max_depth_change_factor=config.max_depth_change_factor,
                                               smoothing_size=config.normal_smoothing_size, threads=normal_threads)
            normals = upsample(work_normals, factor, frame.shape)
            lap("normals")
            colors_job = side.submit(hsv_cone, frame.color)
            reliable_job = side.submit(reliable_depth, frame.depth) if config.min_segment_pixels else None  # 0: nothing absorbed
            planes_job = (side.submit(lambda: _pcl_plane_proposals(frame, work, work_normals, normals, colors_job.result(),
                                                                   factor, config))
                          if config.pcl_plane_candidates else None)
            boundary = self.boundary_detector(work, work_normals)
            lap("boundary")
            reliable = reliable_job.result() if reliable_job else None
            hierarchy = build_hierarchy(boundary, config, factor, frame.shape, reliable)
            lap("hierarchy")
            proposals = planes_job.result() if planes_job else None
            lap("planes")
        colors = colors_job.result()
        scores = score_nodes(frame, normals, hierarchy, config, proposals, colors)
        lap("scores")
        cut = optimal_cut(hierarchy.tree, scores.node_score)
        lap("treecut")
        segmentation = assemble_segmentation(frame, normals, boundary, hierarchy, scores, cut, config, timings)
        lap("result")
        segmentation.timings.update(timings)
        return segmentation

    def stream(self, frames, intrinsics=None, depth_scale: float | None = None, *, workers: int | None = None,
               buffer: int | None = None) -> Iterator[Segmentation]:
        """Segment an iterable of frames, overlapping consecutive frames on several threads.

        Parameters
        ----------
        frames : iterable
            Any mix of what :meth:`__call__` takes (Open3D ``RGBDImage``, ``(color, depth)`` pairs,
            :class:`Frame`); read lazily, possibly endless.
        intrinsics, depth_scale : optional
            As for :meth:`__call__`, for every frame.
        workers : int, optional
            Threads that segment frames at the same time; default: the CPU cores available.
            The native stages (PCL, the boundary model) release the GIL, so frames overlap.
        buffer : int, optional
            Most frames taken from ``frames`` and not yet yielded (default ``workers + 1``): memory
            stays flat however long the stream, and ``frames`` is read no faster than it is segmented.

        Yields
        ------
        Segmentation
            One per frame, in input order, equal to ``self(frame, intrinsics, depth_scale)``.

        Raises
        ------
        Exception
            What a frame raised (its type kept), its message prefixed with ``frame i of the stream``
            (``i`` counts from 0; also ``error.frame_index``), after the frames before it; an error
            of ``frames`` itself likewise. The stream then ends: frames not yet started are
            dropped and its threads stop; so they do when the loop is left early.

        Examples
        --------
        >>> from scenecut3d import SceneCut
        >>> from scenecut3d.synthetic import generate_scene
        >>> frames = (generate_scene(seed, 160, 120).frame() for seed in range(3))
        >>> [seg.labels.shape for seg in SceneCut().stream(frames, workers=2)]
        [(120, 160), (120, 160), (120, 160)]
        """
        from ._stream import check_stream_arguments, segment_stream

        workers, buffer = check_stream_arguments(workers, buffer)
        try:
            frames = iter(frames)
        except TypeError:
            raise TypeError(f"frames must be an iterable of frames, got {type(frames).__name__}") from None
        # The frames overlap already: a second thread per frame would add its memory, not speed.
        return segment_stream(lambda frame: self._segment(frame, intrinsics, depth_scale, _InCallerThread(),
                                                          normal_threads=1), frames, workers, buffer)


class _InCallerThread(Executor):
    """An executor that runs each call at once, in the thread that submits it. An exception is the
    future's, as a thread pool's would be; an interruption (KeyboardInterrupt, SystemExit) is raised at once."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as error:
            future.set_exception(error)
        return future


def _pcl_plane_proposals(frame, work, work_normals, normals, colors, factor: int, config: SceneCutConfig):
    """PCL's plane proposals on the reduced frame ``work``, pooled at the frame's resolution."""
    labels, planes = propose_planes(work, work_normals, config)
    return pool_plane_proposals(frame, normals, upsample(labels, factor, frame.shape), planes, config, colors)


def segment_pointcloud(rgbd, intrinsics=None, config: SceneCutConfig | None = None, *, depth_scale: float | None = None) -> Segmentation:
    """Segment one RGB-D frame into object instances and planar surfaces.

    Parameters
    ----------
    rgbd : open3d.geometry.RGBDImage, open3d.t.geometry.RGBDImage, (color, depth), path of a .pcd, (xyz, color), organized open3d PointCloud or Frame
        The frame. Arrays and paths are read as in :meth:`scenecut3d.Frame.from_arrays` and
        :meth:`scenecut3d.Frame.from_files`; an organized PCD file (``"cloud.pcd"``) as in
        :meth:`scenecut3d.Frame.from_pcd`; an ``(xyz, color)`` pair (H×W×3 floating-point points,
        H×W×3 colour; told from ``(color, depth)`` by its second array's three channels) as in
        :meth:`scenecut3d.Frame.from_points`; an organized Open3D ``PointCloud`` (one point per
        pixel, with ``intrinsics``) as in :meth:`scenecut3d.Frame.from_open3d`.
    intrinsics : open3d.camera.PinholeCameraIntrinsic, Intrinsics, dict or JSON path, optional
        Defaults to Open3D's PrimeSense camera (640×480, fx = fy = 525, cx = 319.5, cy = 239.5);
        for a PCD file or an ``(xyz, color)`` pair, to the camera fitted to the points.
    config : SceneCutConfig, optional
    depth_scale : float, optional
        Raw depth units per metre for integer depth (default 1000).

    Returns
    -------
    Segmentation

    Raises
    ------
    TypeError, ValueError
        For input that cannot be segmented, naming the problem (wrong dtype or shape, mismatched
        sizes, no valid depth, bad intrinsics or depth scale); every case and its outcome is listed
        in ``docs/robustness.md``. Degenerate but valid frames (one pixel, one row, no plane) give a
        valid, possibly single-segment, segmentation.

    References
    ----------
    T. T. Pham, T.-T. Do, N. Sünderhauf, I. Reid, "SceneCut: Joint Geometric and Object
    Segmentation for Indoor Scenes", ICRA 2018.

    Examples
    --------
    >>> import scenecut3d
    >>> from scenecut3d.synthetic import default_scene
    >>> scene = default_scene()
    >>> seg = scenecut3d.segment_pointcloud((scene.color, scene.depth), scene.intrinsics)
    >>> len(seg.planes) > 0
    True
    """
    return SceneCut(config)(rgbd, intrinsics, depth_scale)
