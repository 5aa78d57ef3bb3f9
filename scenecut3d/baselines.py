"""Baseline segmentation methods, each a callable ``method(frame) -> labels`` (H×W int32).

So far: PCL's organized connected-component segmentation (Trevor et al. 2013), the baseline
of the SceneCut paper's object-segmentation comparison.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from scenecut3d import _native
from scenecut3d.geometry import _float_image, _integer, _number, _xyz_of, estimate_normals

__all__ = ["PCLConnectedComponents", "pcl_connected_components"]


@dataclass(frozen=True)
class PCLConnectedComponents:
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
    min_inliers : int
        Smallest plane (points). PCL's demo: 10000 for planes, 1000 for clusters.
    angular_threshold_deg : float
        Largest angle between neighbouring normals within a plane.
    distance_threshold : float
        Largest difference of plane offsets between neighbours (metres, scaled by z²).
    max_curvature : float
        Largest curvature (λ0 / Σλ) of a plane's points.
    cluster_distance : float
        Largest distance between neighbouring points of one object (metres).
    min_cluster_size : int
        Smallest object (points).
    large_plane_size : int
        Planes with more inliers than this are excluded from the object clustering.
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
    >>> method = PCLConnectedComponents(min_cluster_size=500)          # doctest: +SKIP
    >>> labels = method(frame)                                          # doctest: +SKIP
    >>> labels, planes = method.segment(frame)                          # doctest: +SKIP
    """

    min_inliers: int = 1000
    angular_threshold_deg: float = 3.0
    distance_threshold: float = 0.02
    max_curvature: float = 0.001
    cluster_distance: float = 0.01
    min_cluster_size: int = 1000
    large_plane_size: int = 10000
    normal_smoothing_size: float = 10.0
    max_depth_change_factor: float = 0.02

    def __post_init__(self):
        for name in ("min_inliers", "min_cluster_size", "large_plane_size"):
            object.__setattr__(self, name, _integer(getattr(self, name), name))
        for name in ("angular_threshold_deg", "distance_threshold", "cluster_distance",
                     "normal_smoothing_size", "max_depth_change_factor"):
            object.__setattr__(self, name, _number(getattr(self, name), name, positive=True))
        object.__setattr__(self, "max_curvature", _number(self.max_curvature, "max_curvature", minimum=0.0))
        if self.angular_threshold_deg > 180:
            raise ValueError(f"angular_threshold_deg must be at most 180, got {self.angular_threshold_deg}")

    @property
    def name(self) -> str:
        return "pcl_connected_components"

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
        xyz = _xyz_of(frame, "frame")
        if normals is None:
            normals, _ = estimate_normals(xyz, max_depth_change_factor=self.max_depth_change_factor,
                                          smoothing_size=self.normal_smoothing_size)
        else:
            normals = _float_image(normals, "normals", 3, xyz.shape[:2])
        params = {k: v for k, v in asdict(self).items() if k not in ("normal_smoothing_size", "max_depth_change_factor")}
        return _native.organized_connected_components(xyz, normals, **params)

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
    >>> labels = pcl_connected_components(frame, min_cluster_size=500)   # doctest: +SKIP
    """
    return PCLConnectedComponents(**params)(frame, normals)

