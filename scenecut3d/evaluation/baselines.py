"""Baseline segmentation methods, runnable through one interface: ``method(frame) -> labels``.

Every method is a small object with a ``name`` and ``__call__(frame) -> (H, W) int32 labels``
(a :class:`~scenecut3d.frame.Frame`, or anything :func:`scenecut3d.as_frame` accepts); most also
have a ``segment(frame)`` that returns what else they compute. Pixel ``(v, u)`` of the labels is
pixel ``(v, u)`` of the frame; 0 is "unassigned" where a method leaves pixels out (invalid depth,
noise), which :mod:`scenecut3d.evaluation` scores as one more region.

========================  =================================================================
name                      method
========================  =================================================================
``scenecut3d``            :class:`SceneCutMethod`: this package's pipeline (Pham et al. 2018)
``pcl``                   :class:`PCLConnectedComponents`: organized connected components
                          (Trevor et al. 2013), from the native core
``fh``                    :class:`FelzenszwalbHuttenlocher`: graph-based colour segmentation
                          (Felzenszwalb & Huttenlocher 2004), scikit-image
``open3d_ransac_dbscan``  :class:`Open3DRansacDBSCAN`: iterative RANSAC planes, then DBSCAN
                          clusters of the rest (Open3D)
``bds``                   :class:`HorizontalCut`: one horizontal cut of scenecut3d's own UCM at
                          a fixed level; the paper's "BDS" row when the level is the best one
                          for a dataset (:func:`best_level`)
``lccp``                  :class:`LCCP`: locally convex connected patches on supervoxels
                          (Stein et al. 2014, Papon et al. 2013), PCL via the native core
========================  =================================================================

:data:`METHODS` maps each name to its class and :func:`make_method` builds one by name.

Examples
--------
>>> from scenecut3d.evaluation.baselines import make_method
>>> from scenecut3d.synthetic import default_scene
>>> frame = default_scene().frame()
>>> labels = make_method("fh")(frame)
>>> labels.shape, labels.dtype
((480, 640), dtype('int32'))
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar, Protocol, runtime_checkable

import numpy as np

from .._validate import float_image, integer, number
from ..frame import Frame, as_frame
from ..geometry import (ConnectedComponentsParameters, LCCPParameters, estimate_normals, lccp_segmentation,
                        organized_connected_components)
from .bds import HorizontalCut

__all__ = ["Method", "METHODS", "make_method", "method_names", "SceneCutMethod", "PCLConnectedComponents",
           "pcl_connected_components", "FelzenszwalbHuttenlocher", "Open3DRansacDBSCAN", "LCCP"]


@runtime_checkable
class Method(Protocol):
    """A segmentation method: ``method(frame) -> (H, W) int32 labels``."""

    name: str

    def __call__(self, frame) -> np.ndarray: ...


def _frame(frame) -> Frame:
    return frame if isinstance(frame, Frame) else as_frame(frame)


# ------------------------------------------------------------------------------------------------
# scenecut3d


class SceneCutMethod:
    """This package's pipeline as a method: ``SceneCut(config)(frame).labels``.

    Parameters
    ----------
    config : SceneCutConfig, optional
        Defaults to ``SceneCutConfig()``.
    """

    name: ClassVar[str] = "scenecut3d"

    def __init__(self, config=None):
        from scenecut3d.pipeline import SceneCut

        self.pipeline = SceneCut(config)

    @property
    def config(self):
        return self.pipeline.config

    def segment(self, frame):
        """The full :class:`~scenecut3d.segmentation.Segmentation` (labels, planes, objects, hierarchy, timings)."""
        return self.pipeline(_frame(frame))

    def __call__(self, frame) -> np.ndarray:
        return self.segment(frame).labels

    def __repr__(self) -> str:
        return "SceneCutMethod()"


# ------------------------------------------------------------------------------------------------
# Felzenszwalb & Huttenlocher


@dataclass(frozen=True)
class FelzenszwalbHuttenlocher:
    """Graph-based segmentation of the colour image (Felzenszwalb & Huttenlocher 2004; no depth).

    ``skimage.segmentation.felzenszwalb`` on the RGB image. The defaults are the paper's own
    settings for its indoor colour example (Fig. 4: a 320×240 image, σ = 0.8, k = 300) and the
    reference implementation's minimum component size (20 pixels). Since k acts through
    k / |component|, its meaning depends on the pixel count: the frame is therefore reduced by an
    integer factor to at most ``working_max_pixels`` (320×240, which is also scenecut3d's working
    resolution; colour averaged over blocks, as :meth:`Frame.reduced`) and the labels are
    upsampled back. ``working_max_pixels=None`` runs at full resolution with the same parameters.
    Nothing was tuned on the evaluation data.

    Parameters
    ----------
    scale : float
        k, the observation scale: larger gives larger regions.
    sigma : float
        Gaussian smoothing before the graph is built.
    min_size : int
        Smallest component (pixels of the image segmented), merged away in post-processing.
    working_max_pixels : int or None
        Segment the frame reduced to at most this many pixels.

    References
    ----------
    P. F. Felzenszwalb, D. P. Huttenlocher, "Efficient graph-based image segmentation", IJCV 59(2), 2004.
    """

    scale: float = 300.0
    sigma: float = 0.8
    min_size: int = 20
    working_max_pixels: int | None = 320 * 240

    name: ClassVar[str] = "fh"

    def __post_init__(self):
        object.__setattr__(self, "scale", number(self.scale, "scale", positive=True))
        object.__setattr__(self, "sigma", number(self.sigma, "sigma", minimum=0.0))
        object.__setattr__(self, "min_size", integer(self.min_size, "min_size"))
        if self.working_max_pixels is not None:
            object.__setattr__(self, "working_max_pixels", integer(self.working_max_pixels, "working_max_pixels", 1))

    def __call__(self, frame) -> np.ndarray:
        try:
            from skimage.segmentation import felzenszwalb
        except ImportError as e:
            raise ImportError("the Felzenszwalb-Huttenlocher baseline needs scikit-image: "
                              "pip install 'scenecut3d[evaluation]'") from e

        from ..frame import reduction_factor, upsample

        frame = _frame(frame)
        factor = 1 if self.working_max_pixels is None else reduction_factor(frame.shape, self.working_max_pixels)
        color = frame.reduced(factor).color
        labels = felzenszwalb(color, scale=self.scale, sigma=self.sigma, min_size=self.min_size, channel_axis=-1)
        return upsample(labels.astype(np.int32) + 1, factor, frame.shape)


# ------------------------------------------------------------------------------------------------
# Open3D: iterative RANSAC planes, then DBSCAN


@dataclass(frozen=True)
class Open3DRansacDBSCAN:
    """Planes by iterative RANSAC, then objects by DBSCAN on what is left (Open3D).

    What an Open3D user builds from the library's own tools (its point-cloud tutorial's
    ``segment_plane`` and ``cluster_dbscan``):

    1. on the valid points, repeatedly ``segment_plane`` (``ransac_n`` = 3, ``num_iterations``)
       on a random subset of at most ``ransac_points`` of the remaining points; the plane's inliers
       are then *all* remaining points within ``distance_threshold`` of it (so the subset only
       speeds up the model search). Stop after ``max_planes`` planes, or when a plane or the
       remaining cloud has fewer than ``min_plane_points`` points;
    2. ``cluster_dbscan(eps, min_points)`` on the remaining points voxel-downsampled to
       ``voxel_size`` (DBSCAN on 300 000 Kinect points costs seconds and gigabytes); every
       remaining point takes the cluster of the nearest downsampled point within ``voxel_size``.

    Labels: 1..P planes in the order found, P+1.. clusters; 0 for invalid depth and DBSCAN noise.
    A RANSAC plane is infinite, so its inliers may be several surfaces in the same plane (the
    floor and a rug, two table tops at one height): that is the method. Deterministic: ``seed``
    seeds Open3D's RANSAC and the subsets, and ``segment_plane`` runs on one thread (Open3D's
    parallel RANSAC draws its samples in whatever order the threads run; the call sets Open3D's
    global ``set_max_threads(1)`` for its duration and restores it afterwards).

    Parameters
    ----------
    distance_threshold : float
        Plane inlier distance (m). 2 cm: Kinect noise at 3 m is about 1.5 cm.
    ransac_n, num_iterations : int
        Open3D's ``segment_plane`` parameters (its tutorial's 3 and 1000).
    ransac_points : int
        Subset size for the model search.
    max_planes, min_plane_points : int
        Stopping rule. 5000 points is SceneCut's smallest plane (at 640×480).
    voxel_size : float
        Downsampling before DBSCAN (m).
    dbscan_eps : float
        DBSCAN neighbourhood radius (m; the Open3D tutorial's 0.02).
    dbscan_min_points : int
        DBSCAN core-point neighbours (the tutorial's 10).
    seed : int
        Random seed.
    """

    distance_threshold: float = 0.02
    ransac_n: int = 3
    num_iterations: int = 1000
    ransac_points: int = 5000
    max_planes: int = 10
    min_plane_points: int = 5000
    voxel_size: float = 0.01
    dbscan_eps: float = 0.02
    dbscan_min_points: int = 10
    seed: int = 0

    name: ClassVar[str] = "open3d_ransac_dbscan"

    def __post_init__(self):
        for key in ("distance_threshold", "voxel_size", "dbscan_eps"):
            object.__setattr__(self, key, number(getattr(self, key), key, positive=True))
        for key, low in (("ransac_n", 3), ("num_iterations", 1), ("ransac_points", 3), ("max_planes", 0),
                         ("min_plane_points", 1), ("dbscan_min_points", 1), ("seed", 0)):
            object.__setattr__(self, key, integer(getattr(self, key), key, low))
        if self.ransac_points < self.ransac_n:
            raise ValueError(f"ransac_points must be at least ransac_n ({self.ransac_n}), got {self.ransac_points}")

    def segment(self, frame) -> tuple[np.ndarray, np.ndarray]:
        """Labels and the (P, 4) planes ``(n_x, n_y, n_z, d)``, ``n · x + d = 0``, ``|n| = 1``, ``d >= 0``."""
        import open3d as o3d
        from scipy.spatial import cKDTree

        frame = _frame(frame)
        valid = frame.valid
        points = frame.xyz[valid].astype(np.float64)
        labels = np.zeros(len(points), np.int32)
        rest = np.arange(len(points))
        rng = np.random.default_rng(self.seed)
        o3d.utility.random.seed(self.seed)
        planes = []
        while len(planes) < self.max_planes and len(rest) >= max(self.min_plane_points, self.ransac_n):
            subset = rest if len(rest) <= self.ransac_points else rng.choice(rest, self.ransac_points, replace=False)
            cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[subset]))
            threads = o3d.utility.get_max_threads()
            o3d.utility.set_max_threads(1)  # Open3D's parallel RANSAC draws its samples in thread order
            try:
                model, _ = cloud.segment_plane(self.distance_threshold, self.ransac_n, self.num_iterations)
            finally:
                o3d.utility.set_max_threads(threads)
            model = np.asarray(model, np.float64)
            norm = np.linalg.norm(model[:3])
            if not np.isfinite(model).all() or norm == 0:
                break
            model = model / norm
            inliers = np.abs(points[rest] @ model[:3] + model[3]) < self.distance_threshold
            if inliers.sum() < self.min_plane_points:
                break
            planes.append(model if model[3] >= 0 else -model)
            labels[rest[inliers]] = len(planes)
            rest = rest[~inliers]
        if len(rest):
            cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[rest]))
            down = cloud.voxel_down_sample(self.voxel_size)
            clusters = np.asarray(down.cluster_dbscan(self.dbscan_eps, self.dbscan_min_points), np.int64)
            if len(clusters) and clusters.max() >= 0:
                dist, nearest = cKDTree(np.asarray(down.points)).query(points[rest], distance_upper_bound=self.voxel_size)
                cluster = np.full(len(rest), -1, np.int64)
                found = np.isfinite(dist)
                cluster[found] = clusters[nearest[found]]
                keep = cluster >= 0
                labels[rest[keep]] = len(planes) + 1 + cluster[keep]
        out = np.zeros(frame.shape, np.int32)
        out[valid] = labels
        return out, np.array(planes, np.float64).reshape(-1, 4)

    def __call__(self, frame) -> np.ndarray:
        return self.segment(frame)[0]


# ------------------------------------------------------------------------------------------------
# LCCP


@dataclass(frozen=True)
class LCCP(LCCPParameters):
    """Locally Convex Connected Patches on supervoxels (PCL ``LCCPSegmentation`` on ``SupervoxelClustering``).

    Supervoxels (voxel cloud connectivity segmentation, Papon et al. 2013) of the organized
    cloud with its colour, merged across convex (and near-flat) boundaries by LCCP (Stein et al.
    2014). Parameters are the defaults of PCL's ``example_lccp_segmentation`` except
    ``use_single_camera_transform``: True voxelises the cloud in (x/z, y/z, log z), PCL's own
    default for organized clouds (the example's ``-tvoxel``), so that the resolutions are relative
    to depth — 0.0075 is then about 4 pixels across and 0.75 % in depth, 0.03 about 15 pixels.
    Without it, 7.5 mm voxels leave far Kinect points (spaced more than that) disconnected and
    the segmentation falls apart into thousands of pieces.

    Labels: 1..K segments in row-major order of their first pixel, 0 for invalid points and
    points that no supervoxel reached. Runs in C++ with the GIL released.

    Parameters: those of :class:`~scenecut3d.geometry.LCCPParameters`.

    References
    ----------
    S. C. Stein, M. Schoeler, J. Papon, F. Wörgötter, "Object partitioning using local convexity", CVPR 2014.
    J. Papon, A. Abramov, M. Schoeler, F. Wörgötter, "Voxel cloud connectivity segmentation —
    supervoxels for point clouds", CVPR 2013.
    """

    name: ClassVar[str] = "lccp"

    def segment(self, frame) -> tuple[np.ndarray, np.ndarray]:
        """(segments, supervoxels): two (H, W) int32 label images (0 = no point / no supervoxel)."""
        return lccp_segmentation(_frame(frame), self)

    def __call__(self, frame) -> np.ndarray:
        return self.segment(frame)[0]


@dataclass(frozen=True)
class PCLConnectedComponents(ConnectedComponentsParameters):
    """Planes and object clusters by organized connected components (PCL, Trevor et al. 2013).

    The pipeline of PCL's ``apps/src/organized_segmentation_demo.cpp``:

    1. integral-image normals when none are given (covariance method, depth-dependent
       smoothing; ``normal_smoothing_size`` 10 rather than the demo's 20, see below);
    2. ``OrganizedMultiPlaneSegmentation::segmentAndRefine``: connected components of pixels
       with similar normals and plane offsets, kept as planes when they have more than
       ``min_inliers`` points and a curvature below ``max_curvature``, then grown by refinement;
    3. ``OrganizedConnectedComponentSegmentation`` with a ``EuclideanClusterComparator``
       (neighbours closer than ``cluster_distance`` metres) over every point except those of
       planes with more than ``large_plane_size`` inliers; clusters of at least
       ``min_cluster_size`` points are objects.

    Labels: 0 unassigned, 1..P planes, P+1.. objects. Pixels of a small plane (a box face, a
    book) that fall in an object cluster belong to the object, as the demo's clustering over
    everything but the large planes implies; a plane left without pixels is dropped.

    Parameters
    ----------
    **parameters
        Those of :class:`~scenecut3d.geometry.ConnectedComponentsParameters`, and:
    normal_smoothing_size, max_depth_change_factor : float
        Normal estimation parameters used when no normals are passed (PCL defaults 10 and 0.02;
        the demo uses 20, which on clean data lets planes leak across smoothed creases).

    References
    ----------
    A. J. B. Trevor, S. Gedikli, R. B. Rusu, H. I. Christensen, "Efficient organized point cloud
    segmentation with connected components", 3rd Workshop on Semantic Perception, Mapping and
    Exploration (SPME), ICRA 2013.

    Examples
    --------
    >>> from scenecut3d.synthetic import default_scene
    >>> frame = default_scene().frame()
    >>> method = PCLConnectedComponents(min_cluster_size=500)
    >>> labels = method(frame)
    >>> labels, planes = method.segment(frame)
    >>> labels.shape, planes.shape[1]
    ((480, 640), 4)
    """

    normal_smoothing_size: float = 10.0
    max_depth_change_factor: float = 0.02

    def __post_init__(self):
        super().__post_init__()
        for name in ("normal_smoothing_size", "max_depth_change_factor"):
            object.__setattr__(self, name, number(getattr(self, name), name, positive=True))

    name: ClassVar[str] = "pcl"

    def segment(self, frame, normals=None) -> tuple[np.ndarray, np.ndarray]:
        """Segment a frame.

        Parameters
        ----------
        frame : Frame or (H, W, 3) float array
            The frame or its points (metres, NaN where invalid); at least 2×2 pixels.
        normals : (H, W, 3) float array, optional
            Unit normals facing the camera (:func:`scenecut3d.geometry.estimate_normals`).

        Returns
        -------
        labels : (H, W) int32
            0 unassigned, 1..P planes, P+1.. objects.
        planes : (P, 4) float64
            ``(n_x, n_y, n_z, d)`` of plane label ``i + 1`` in row i: ``n · x + d = 0``, ``|n| = 1``,
            ``d >= 0`` (the camera on the positive side); least-squares fits to the plane's inliers.
        """
        xyz = frame.xyz if isinstance(frame, Frame) else float_image(frame, "frame")
        if normals is None:
            normals, _ = estimate_normals(xyz, max_depth_change_factor=self.max_depth_change_factor,
                                          smoothing_size=self.normal_smoothing_size)
        return organized_connected_components(xyz, normals, self)

    def __call__(self, frame, normals=None) -> np.ndarray:
        """Labels of a frame (see :meth:`segment`)."""
        return self.segment(frame, normals)[0]


def pcl_connected_components(frame, normals=None, **params) -> np.ndarray:
    """Segment a frame into planes and objects with PCL's organized connected components.

    Shorthand for ``PCLConnectedComponents(**params)(frame, normals)``; see
    :class:`PCLConnectedComponents` for the method and its parameters.

    Parameters
    ----------
    frame : Frame or (H, W, 3) float array
        The frame or its points.
    normals : (H, W, 3) float array, optional
        Normals; estimated (PCL integral images) when omitted.
    **params
        Parameters of :class:`PCLConnectedComponents`.

    Returns
    -------
    (H, W) int32
        0 unassigned, 1..P planes, P+1.. objects.

    References
    ----------
    A. J. B. Trevor, S. Gedikli, R. B. Rusu, H. I. Christensen, "Efficient organized point cloud
    segmentation with connected components", SPME workshop, ICRA 2013.

    Examples
    --------
    >>> from scenecut3d.synthetic import default_scene
    >>> labels = pcl_connected_components(default_scene().frame(), min_cluster_size=500)
    >>> labels.dtype
    dtype('int32')
    """
    return PCLConnectedComponents(**params)(frame, normals)


# ------------------------------------------------------------------------------------------------
# Registry

#: name -> method class; ``METHODS[name](**params)`` builds the method.
METHODS: dict[str, Callable[..., Method]] = {
    "scenecut3d": SceneCutMethod,
    "pcl": PCLConnectedComponents,
    "fh": FelzenszwalbHuttenlocher,
    "open3d_ransac_dbscan": Open3DRansacDBSCAN,
    "bds": HorizontalCut,
    "lccp": LCCP,
}


def method_names() -> list[str]:
    """The registered method names, in :data:`METHODS` order."""
    return list(METHODS)


def make_method(name: str, **params) -> Method:
    """Build a method by name (see :data:`METHODS`), e.g. ``make_method("bds", level=0.3)``."""
    try:
        cls = METHODS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown method {name!r}; expected one of {', '.join(METHODS)}") from None
    return cls(**params)
