"""InstanceMap: frames integrated one by one into a TSDF map whose voxels carry instance ids."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator

import numpy as np

from .. import _native
from ._associate import FrameSegments, Registry
from ._config import FusionConfig
from ._validate import check_pose, check_poses
from ._voxels import VoxelMap

__all__ = ["InstanceMap", "fuse"]

_NO_NAME = object()  # what an exhausted names iterator gives in InstanceMap.stream


class InstanceMap:
    """A fused 3-D map of object instances and planar surfaces whose ids hold across frames.

    Each frame is segmented (:class:`scenecut3d.SceneCut`) unless it is a
    :class:`~scenecut3d.Segmentation` already, integrated into an Open3D
    ``VoxelBlockGrid`` (TSDF + colour) at its camera-to-world pose, and its segments are
    associated with the map's instances by their overlap with the map seen from the frame (see
    :mod:`scenecut3d.fusion._associate`); each voxel keeps a majority vote of the instances its
    frames gave it (:mod:`scenecut3d.fusion._voxels`).

    Parameters
    ----------
    config : FusionConfig, optional
    segmenter : callable, optional
        ``segmenter(frame) -> Segmentation`` (or any object with its ``frame``, ``labels`` and
        ``segments`` — each with ``id``, ``kind`` and camera-frame ``plane`` — attributes); by
        default a :class:`scenecut3d.SceneCut` of ``segmentation_config``, built on first use.
    segmentation_config : SceneCutConfig, optional

    Attributes
    ----------
    timings : list of dict
        Per integrated frame, seconds: ``"segmentation"`` (0 for a given Segmentation; in :meth:`stream`, on
        its thread, beside other frames' work),
        ``"fusion"`` (everything else :meth:`integrate` does) and its parts: ``"blocks"`` (the frame's blocks and
        their table), ``"lookup"`` (the map at the frame's points), ``"wait"`` (for the last frame's TSDF
        integration), ``"allocate"`` (the blocks the map lacked), ``"associate"``, ``"vote"``; and ``"tsdf"``,
        the frame's TSDF integration, which runs on a thread of its own beside the association and votes and on
        after :meth:`integrate` returns (the next frame, :meth:`mesh`, :attr:`instances` and :meth:`export` wait
        for it; its time is filled in then).

    Examples
    --------
    >>> from scenecut3d.fusion import InstanceMap, FusionConfig
    >>> from scenecut3d.synthetic import sequence
    >>> seq = sequence(0, n_frames=2, width=160, height=120)
    >>> fused = InstanceMap(FusionConfig(voxel_size=0.04, sdf_trunc=0.12, min_weight=1))
    >>> for frame, pose in zip(seq.frames, seq.poses):
    ...     labels = fused.integrate(frame, pose)
    >>> labels.shape, len(fused.instances) > 3
    ((120, 160), True)
    """

    def __init__(self, config: FusionConfig | None = None, segmenter=None, segmentation_config=None):
        if config is not None and not isinstance(config, FusionConfig):
            raise TypeError(f"config must be a FusionConfig, got {type(config).__name__}")
        if segmenter is not None and not callable(segmenter):
            raise TypeError(f"segmenter must be callable, got {type(segmenter).__name__}")
        self.config = config or FusionConfig()
        self._segmenter, self._segmentation_config = segmenter, segmentation_config
        self._voxels = VoxelMap(self.config.voxel_size, self.config.sdf_trunc, self.config.depth_max,
                                self.config.block_resolution, self.config.block_count, self.config.block_margin,
                                self.config.color)
        self._registry = Registry(self.config)
        self._frames: list = []  # per frame: (uint16 segment labels, segment id -> global id at the time, name)
        self._shape = None
        self._cache = None
        self._tsdf = None  # (future, its frame's timings, frame index) of the TSDF integration not yet waited for
        self.timings: list = []
        self.intrinsics = None

    def __len__(self) -> int:
        """Number of frames integrated."""
        return len(self._frames)

    def __repr__(self) -> str:
        return f"InstanceMap({len(self)} frames, {len(self._registry.records)} instances, voxel {self.config.voxel_size} m)"

    # -- integration ------------------------------------------------------------------------------
    def _segmenter_of(self):
        if self._segmenter is None:
            from ..pipeline import SceneCut

            self._segmenter = SceneCut(self._segmentation_config)
        return self._segmenter

    def _segment(self, frame, intrinsics, depth_scale):
        """(segmentation, seconds it took): a Segmentation passes through; anything else is segmented."""
        from ..frame import as_frame
        from ..segmentation import Segmentation

        if isinstance(frame, Segmentation):
            return frame, 0.0
        frame = as_frame(frame, intrinsics, depth_scale)
        segmenter = self._segmenter_of()
        start = time.perf_counter()
        seg = segmenter(frame)
        return seg, time.perf_counter() - start

    def integrate(self, frame, pose, *, intrinsics=None, depth_scale: float | None = None, name: str | None = None
                  ) -> np.ndarray:
        """Add one frame at its camera-to-world ``pose``; returns its (H, W) int32 labels in global ids.

        The frame's TSDF integration goes on on a thread of its own after this returns (beside the caller's next
        work, such as segmenting the next frame); the map's outputs and the next frame wait for it.

        Parameters
        ----------
        frame : Frame, Segmentation, open3d RGBDImage or (color, depth)
            Anything :func:`scenecut3d.segment_pointcloud` accepts (``intrinsics`` and
            ``depth_scale`` apply as there), or a ready :class:`~scenecut3d.Segmentation`.
        pose : (4, 4) array_like
            Camera-to-world rigid transform (camera: x right, y down, z forward; metres).
        name : str, optional
            The frame's name in :meth:`export` (default its index, ``000012``).

        Raises
        ------
        ValueError
            A missing, non-finite or non-rigid pose, or a frame of another size than the first.
        """
        pose = check_pose(pose, f"pose of frame {len(self)}")
        return self._add(*self._segment(frame, intrinsics, depth_scale), pose, name)

    def stream(self, frames, poses, *, intrinsics=None, depth_scale: float | None = None, names=None,
               workers: int | None = None) -> Iterator[np.ndarray]:
        """Integrate posed frames in order while the next ones are segmented; yields each frame's labels.

        The frames are segmented on ``workers`` threads, as :meth:`scenecut3d.SceneCut.stream` does, a few
        frames ahead of the one being integrated here: a live camera or a sequence is fused at the rate of
        the slower of the two, not of both one after the other.

        Parameters
        ----------
        frames : iterable
            What :meth:`integrate` takes; read lazily, possibly endless.
        poses : iterable of (4, 4) array_like
            The frames' camera-to-world poses, in the same order.
        intrinsics, depth_scale : optional
            As for :meth:`integrate`, for every frame.
        names : iterable of str, optional
            The frames' names (as for :meth:`integrate`).
        workers : int, optional
            Segmenting threads; default: the CPU cores available.

        Yields
        ------
        (H, W) int32 array
            Each frame's labels in global ids, as :meth:`integrate` returns them.

        Raises
        ------
        ValueError
            What :meth:`integrate` raises, and ``frames``, ``poses`` and ``names`` of different lengths
            (once the shortest ends). A frame's segmentation error names the frame (as the stream's).

        Examples
        --------
        >>> from scenecut3d.fusion import InstanceMap, FusionConfig
        >>> from scenecut3d.synthetic import sequence
        >>> seq = sequence(0, n_frames=3, width=160, height=120)
        >>> fused = InstanceMap(FusionConfig(voxel_size=0.04, sdf_trunc=0.12, min_weight=1))
        >>> [labels.shape for labels in fused.stream(seq.frames, seq.poses, workers=2)]
        [(120, 160), (120, 160), (120, 160)]
        """
        from .._stream import check_stream_arguments, segment_stream

        workers, buffer = check_stream_arguments(workers, None)
        self._segmenter_of()  # built here, not by the first worker
        poses, names = iter(poses), None if names is None else iter(names)
        count = 0
        with contextlib.closing(segment_stream(lambda f: self._segment(f, intrinsics, depth_scale), frames, workers,
                                               buffer)) as segmented:
            for seg, seg_time in segmented:
                pose, name = next(poses, None), None if names is None else next(names, _NO_NAME)
                if pose is None:
                    raise ValueError(f"frame {count} has no pose: give one pose per frame")
                if name is _NO_NAME:
                    raise ValueError(f"frame {count} has no name: give one name per frame, or none")
                yield self._add(seg, seg_time, check_pose(pose, f"pose of frame {len(self)}"), name)
                count += 1
        if next(poses, None) is not None:
            raise ValueError(f"more poses than the {count} frames")
        if names is not None and next(names, _NO_NAME) is not _NO_NAME:
            raise ValueError(f"more names than the {count} frames")

    def _add(self, seg, seg_time: float, pose: np.ndarray, name: str | None) -> np.ndarray:
        """Integrate a frame's segmentation at a checked ``pose``; its labels in global ids."""
        start = time.perf_counter()
        frame = seg.frame
        if self._shape is None:
            self._shape, self.intrinsics = frame.shape, frame.intrinsics
        elif frame.shape != self._shape:
            raise ValueError(f"frame {len(self)} is {frame.shape[1]}×{frame.shape[0]} but the map's frames are "
                             f"{self._shape[1]}×{self._shape[0]}: fuse frames of one camera and size")
        cfg = self.config
        index = len(self._frames)
        rotation, translation = pose[:3, :3], pose[:3, 3]
        lap = time.perf_counter()
        depth = frame.depth  # NaN where there is none
        blocks = self._voxels.frame_blocks(depth, frame.intrinsics.matrix, pose)
        reach = int(np.ceil(cfg.sdf_trunc / cfg.voxel_size))
        self._voxels.begin_frame(blocks, reach)  # the frame's block look-ups from a table, not the hash map
        t_blocks = time.perf_counter() - lap
        try:
            # the map as it was before this frame, at the frame's surface points (the last frame's TSDF
            # integration may still run: it writes no label)
            lap = time.perf_counter()
            # every label_stride-th pixel's labelled point within depth_max, in the world, and its viewing ray
            world, rays, seg_of_point = _native.frame_points(frame.xyz, np.ascontiguousarray(seg.labels, np.int32),
                                                             cfg.label_stride, cfg.depth_max, pose)
            flat, before = self._voxels.ray_labels(world, rays, reach)
            before = self._registry.resolve(before)
            t_lookup = time.perf_counter() - lap

            lap = time.perf_counter()
            self._finish_tsdf()  # before the hash map may grow (moving every block)
            timings = {"segmentation": seg_time, "blocks": t_blocks, "lookup": t_lookup,
                       "wait": time.perf_counter() - lap}
            lap = time.perf_counter()
            capacity = self._voxels.hashmap.capacity()
            index_of_blocks, fresh = self._voxels.allocate(blocks)
            # the TSDF integrates on a thread of its own while the instance field is worked out here, and on
            # after this call returns (it writes only the TSDF, weight and colour channels)
            tsdf = self._voxels.integrate_later(blocks, index_of_blocks, fresh, depth, frame.color,
                                                frame.intrinsics.matrix, pose)
            self._tsdf = tsdf, timings, index
            timings["allocate"] = time.perf_counter() - lap

            lap = time.perf_counter()
            ids = np.array([s.id for s in seg.segments], np.int64)
            lut_index = np.full(int(max(ids.max(initial=0), seg.labels.max(initial=0))) + 1, -1, np.int64)
            lut_index[ids] = np.arange(len(ids))
            point_segment = lut_index[seg_of_point]
            keep = point_segment >= 0
            kept_points = world[keep]
            planes = []
            for s in seg.segments:
                if s.kind == "plane" and s.plane is not None:
                    normal = rotation @ s.plane[:3]
                    planes.append(np.array([*normal, s.plane[3] - normal @ translation]))
                else:
                    planes.append(None)
            segments = FrameSegments(ids, [s.kind for s in seg.segments], planes, point_segment[keep],
                                     kept_points, translation.copy())
            assigned = self._registry.associate(index, segments, before[keep])
            timings["associate"] = time.perf_counter() - lap

            lap = time.perf_counter()
            # the points' voxels: those allocated before keep their place unless the grid grew (moving every block)
            flat = flat[keep]
            redo = slice(None) if self._voxels.hashmap.capacity() != capacity else np.flatnonzero(flat < 0)
            flat[redo] = self._voxels.flat_of(kept_points[redo])
            self._voxels.vote(flat, assigned[point_segment[keep]].astype(np.int32), self._registry.root)
            timings["vote"] = time.perf_counter() - lap
        finally:
            self._voxels.end_frame()

        lut = np.zeros(len(lut_index), np.int32)
        lut[ids] = assigned
        compact = np.uint16 if len(lut) <= 1 << 16 else np.int32  # a frame's labels are kept for labels_for
        self._frames.append((seg.labels.astype(compact), lut, f"{index:06d}" if name is None else str(name)))
        self._cache = None
        timings["fusion"] = time.perf_counter() - start
        self.timings.append(timings)
        return self.labels_for(index)

    def _finish_tsdf(self) -> None:
        """Wait for the last frame's TSDF integration (it runs on after :meth:`integrate` returns)."""
        if self._tsdf is None:
            return
        future, timings, index = self._tsdf
        self._tsdf = None
        try:
            self._voxels.finish()
        except Exception as error:
            raise RuntimeError(f"the TSDF integration of frame {index} failed: {error}") from error
        timings["tsdf"] = future.result()

    # -- results --------------------------------------------------------------------------------
    def labels_for(self, frame_index: int) -> np.ndarray:
        """(H, W) int32 labels of an integrated frame in the map's final ids (0: no instance).

        Merges made after the frame was integrated apply: the ids are the instances' current ones.
        """
        from .._validate import integer

        frame_index = integer(frame_index, "frame_index", minimum=None)
        if not -len(self) <= frame_index < len(self):
            raise IndexError(f"frame_index {frame_index} out of range: {len(self)} frames integrated")
        labels, lut, _ = self._frames[frame_index]
        return self._registry.resolve(lut)[labels]

    def frame_names(self) -> list:
        """The name of every integrated frame, in order."""
        return [name for *_, name in self._frames]

    def _summary(self):
        """(mesh data, instances), computed once per state of the map."""
        self._finish_tsdf()
        if self._cache is None:
            from ._outputs import summarise

            self._cache = summarise(self)
        return self._cache

    @property
    def instances(self) -> list:
        """The map's instances (:class:`~scenecut3d.fusion.Instance`) seen in at least ``config.min_frames`` frames, by id."""
        return self._summary()[1]

    def mesh(self):
        """The labelled TSDF mesh, a ``trimesh.Trimesh`` in world coordinates.

        Vertex colours are the fused colour; ``mesh.vertex_attributes["instance"]`` (int32) is the
        instance of every vertex (0 where no labelled voxel is near). None while the map is empty.
        """
        mesh = self._summary()[0]
        return None if mesh is None else mesh.copy()

    def export(self, folder) -> dict:
        """Write the map into ``folder`` (created if needed): see :func:`scenecut3d.fusion.write_map`."""
        from ._outputs import write_map

        self._finish_tsdf()
        return write_map(self, folder)


def fuse(frames, poses, intrinsics=None, config: FusionConfig | None = None, *, depth_scale: float | None = None,
         segmentation_config=None, names=None) -> InstanceMap:
    """Fuse posed RGB-D frames into one :class:`InstanceMap` (:meth:`InstanceMap.stream`: the next frames
    are segmented while one is integrated).

    Parameters
    ----------
    frames : iterable
        :class:`~scenecut3d.Frame` objects, :class:`~scenecut3d.Segmentation` objects, or anything
        :func:`scenecut3d.segment_pointcloud` accepts (``(color, depth)`` pairs, Open3D RGBD images),
        all of one size.
    poses : (N, 4, 4) array_like or sequence of (4, 4)
        Camera-to-world rigid transforms, one per frame.
    intrinsics : optional
        The camera for frames that do not carry one (as :func:`~scenecut3d.segment_pointcloud`).
    config : FusionConfig, optional
    depth_scale : float, optional
        For integer depth arrays, as :func:`~scenecut3d.segment_pointcloud`.
    segmentation_config : SceneCutConfig, optional
    names : sequence of str, optional
        Frame names for the exported per-frame label images.

    Returns
    -------
    InstanceMap

    Raises
    ------
    ValueError
        No poses, a pose count other than the frame count, a missing, non-finite or non-rigid
        pose, frames of different sizes.

    Examples
    --------
    >>> from scenecut3d.fusion import fuse, FusionConfig
    >>> from scenecut3d.synthetic import sequence
    >>> seq = sequence(0, n_frames=2, width=160, height=120)
    >>> fused = fuse(seq.frames, seq.poses, config=FusionConfig(voxel_size=0.04, sdf_trunc=0.12, min_weight=1))
    >>> len(fused), fused.labels_for(0).shape
    (2, (120, 160))
    """
    frames = list(frames)
    poses = check_poses(poses, len(frames))
    if names is not None:
        names = [str(n) for n in names]
        if len(names) != len(frames):
            raise ValueError(f"{len(names)} names for {len(frames)} frames")
    fused = InstanceMap(config, segmentation_config=segmentation_config)
    for _ in fused.stream(frames, poses, intrinsics=intrinsics, depth_scale=depth_scale, names=names):
        pass
    return fused
