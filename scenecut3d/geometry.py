"""Geometry of an organized frame: normals, per-region moments and depth/colour edges.

Thin, validating wrappers around the PCL-based native core :mod:`scenecut3d._native` and, for PCL's
edges, connected components and LCCP, :mod:`scenecut3d._pcl_methods` (loaded when first used, with
PCL's feature and segmentation libraries). Every
function takes (H, W, ...) arrays aligned with the frame's pixels, checks them and raises a
clear :class:`TypeError` (wrong kind of array) or :class:`ValueError` (wrong shape or value)
before any native code runs. The native functions release the GIL, so several frames can be
processed by several Python threads at once.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from . import _native
from ._validate import boolean, float_image, image_shape, integer, number
from .frame import Frame

__all__ = [
    "estimate_normals",
    "RegionMoments",
    "region_moments",
    "organized_edges",
    "detect_planes",
    "ConnectedComponentsParameters",
    "organized_connected_components",
    "LCCPParameters",
    "lccp_segmentation",
    "NORMAL_METHODS",
    "EDGE_NAN_BOUNDARY",
    "EDGE_OCCLUDING",
    "EDGE_OCCLUDED",
    "EDGE_HIGH_CURVATURE",
    "EDGE_RGB_CANNY",
    "EDGE_ALL",
]

#: Edge label bits of :func:`organized_edges` (PCL's ``OrganizedEdgeBase::EDGELABEL_*`` values, as
#: ``scenecut3d._pcl_methods`` gives them).
EDGE_NAN_BOUNDARY: int = 1  # border of a hole with nothing across it
EDGE_OCCLUDING: int = 2  # foreground side of a depth discontinuity
EDGE_OCCLUDED: int = 4  # background side of a depth discontinuity
EDGE_HIGH_CURVATURE: int = 8  # Canny on the normals' x and y
EDGE_RGB_CANNY: int = 16  # Canny on the grey image
EDGE_ALL: int = 31

#: Accepted ``method`` values of :func:`estimate_normals` (PCL ``IntegralImageNormalEstimation``).
NORMAL_METHODS = ("covariance", "average_3d_gradient", "average_depth_change", "simple_3d_gradient")


def _xyz_of(frame_or_xyz, name: str = "xyz") -> np.ndarray:
    if isinstance(frame_or_xyz, Frame):
        return frame_or_xyz.xyz
    return float_image(frame_or_xyz, name)


# -- normals ---------------------------------------------------------------------------------------


def estimate_normals(xyz, *, max_depth_change_factor: float = 0.02, smoothing_size: float = 10.0,
                     method: str = "covariance", threads: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Surface normals of an organized cloud by integral images (PCL ``IntegralImageNormalEstimation``).

    Each normal is computed over a square window of about ``smoothing_size + z / 10`` pixels
    (depth-dependent smoothing) that stops at depth discontinuities; the
    ``smoothing_size``-pixel image border gets no normal.

    Parameters
    ----------
    xyz : Frame or (H, W, 3) float array
        Camera-frame points in metres, NaN where invalid (float64 is converted to float32).
    max_depth_change_factor : float, optional
        Neighbouring pixels whose depths differ by more than
        ``2 · max_depth_change_factor · (|z| + 1)`` metres are across a discontinuity.
    smoothing_size : float, optional
        Base window size in pixels (PCL's ``normal_smoothing_size``).
    method : {"covariance", "average_3d_gradient", "average_depth_change", "simple_3d_gradient"}
        PCL's estimation method. Only ``"covariance"`` (PCL ``COVARIANCE_MATRIX``) computes a curvature.
    threads : int, optional
        Bands of rows estimated at once (1 to 64), each by PCL's estimator on the whole cloud (which
        builds its own integral images, about an eighth of the work). The normals do not depend on it.

    Returns
    -------
    normals : (H, W, 3) float32
        Unit normals oriented toward the camera at the origin (``n · x < 0``); NaN where undefined
        (invalid points, the border, isolated points, points farther than about ``10 · (smoothing_size + 2)`` m).
    curvature : (H, W) float32
        Surface variation ``λ0 / (λ0 + λ1 + λ2)`` of the window's covariance (0 on a plane);
        NaN where the normal is undefined and for every method but ``"covariance"``.

    References
    ----------
    S. Holzer, R. B. Rusu, M. Dixon, S. Gedikli, N. Navab, "Adaptive neighborhood selection for
    real-time surface normal estimation from organized point cloud data using integral images",
    IROS 2012.

    Examples
    --------
    >>> from scenecut3d.synthetic import default_scene
    >>> frame = default_scene().frame()
    >>> normals, curvature = estimate_normals(frame)
    >>> normals.shape, curvature.shape
    ((480, 640, 3), (480, 640))
    >>> normals, _ = estimate_normals(frame.xyz, smoothing_size=20.0)
    """
    xyz = _xyz_of(xyz)
    max_depth_change_factor = number(max_depth_change_factor, "max_depth_change_factor", positive=True)
    smoothing_size = number(smoothing_size, "smoothing_size", positive=True)
    if not isinstance(method, str):
        raise TypeError(f"method must be a string, got {type(method).__name__}")
    if method not in NORMAL_METHODS:
        raise ValueError(f"method must be one of {', '.join(NORMAL_METHODS)}; got {method!r}")
    threads = integer(threads, "threads", minimum=1)
    return _native.integral_normals(xyz, max_depth_change_factor, smoothing_size, method, threads)


# -- region moments --------------------------------------------------------------------------------


@dataclass(eq=False)
class RegionMoments:
    """Summed moments of the points, normals and colours of R regions (float64 sums).

    Sums of any union of regions are the sums of its rows, so plane fits and Eq. 8's goodness of
    fit of any union cost O(1) once the leaves' moments are known.

    Attributes
    ----------
    count : (R,) int64
        Points with a finite xyz.
    sum_x : (R, 3) float64
        Σ x over those points.
    sum_xx : (R, 3, 3) float64
        Σ x xᵀ over those points (symmetric).
    count_n : (R,) int64
        Points with a finite xyz and a finite normal.
    sum_n : (R, 3) float64
        Σ n over those points.
    sum_nn : (R, 3, 3) float64
        Σ n nᵀ over those points (symmetric).
    sum_c : (R, 3) float64
        Σ c of the colours over the points with a finite xyz.
    sum_cc : (R, 3) float64
        Per-channel Σ c² over the same points.
    sum_z3 : (R,) float64
        Σ z³ over the same points: a region on the plane (n, d) covers Σ z³ / (fx fy |d|) m².
    sum_image : (R, 5) float64
        Σu, Σv, Σu², Σuv, Σv² of the same points' pixel coordinates (u the column, v the row).
    n_regions : int
        R.
    """

    count: np.ndarray
    sum_x: np.ndarray
    sum_xx: np.ndarray
    count_n: np.ndarray
    sum_n: np.ndarray
    sum_nn: np.ndarray
    sum_c: np.ndarray
    sum_cc: np.ndarray
    sum_z3: np.ndarray
    sum_image: np.ndarray
    n_regions: int

    _ARRAYS = ("count", "sum_x", "sum_xx", "count_n", "sum_n", "sum_nn", "sum_c", "sum_cc", "sum_z3", "sum_image")

    def __len__(self) -> int:
        return self.n_regions

    def take(self, index) -> "RegionMoments":
        """The moments of the regions selected by ``index`` (integer indices, a boolean mask or a slice).

        Examples
        --------
        >>> import numpy as np
        >>> v, u = np.mgrid[0:4, 0:6].astype(np.float32)
        >>> xyz = np.dstack([u * 0.01, v * 0.01, np.ones((4, 6), np.float32)])  # a wall 1 m away
        >>> m = region_moments(xyz, np.zeros_like(xyz), np.zeros_like(xyz), (u >= 3).astype(np.int32), 2)
        >>> m.take([1]).count
        array([12])
        """
        if isinstance(index, slice):
            rows = np.arange(self.n_regions)[index]
        else:
            rows = np.asarray(index)
            if rows.dtype == bool:
                if rows.shape != (self.n_regions,):
                    raise ValueError(f"a boolean index must have shape ({self.n_regions},), got {rows.shape}")
                rows = np.flatnonzero(rows)
            elif rows.size == 0:
                rows = rows.astype(np.intp)
            elif not np.issubdtype(rows.dtype, np.integer):
                raise TypeError(f"index must be integers, a boolean mask or a slice, got dtype {rows.dtype}")
            if rows.ndim > 1:
                raise ValueError(f"index must be one-dimensional, got shape {rows.shape}")
            if rows.size and (rows.min() < -self.n_regions or rows.max() >= self.n_regions):
                raise IndexError(f"region index out of range for {self.n_regions} regions")
        rows = np.atleast_1d(rows)
        return RegionMoments(**{k: getattr(self, k)[rows] for k in self._ARRAYS}, n_regions=len(rows))

    def sum_groups(self, group_of_region, n_groups: int) -> "RegionMoments":
        """Sum the regions' rows into ``n_groups`` groups.

        Parameters
        ----------
        group_of_region : (R,) integer array
            The group of every region, in ``[0, n_groups)``; ``-1`` leaves the region out.
        n_groups : int
            Number of groups (rows of the result); empty groups get zero sums.

        Returns
        -------
        RegionMoments
            ``n_groups`` rows.

        Examples
        --------
        >>> import numpy as np
        >>> v, u = np.mgrid[0:4, 0:6].astype(np.float32)
        >>> xyz = np.dstack([u * 0.01, v * 0.01, np.ones((4, 6), np.float32)])
        >>> m = region_moments(xyz, np.zeros_like(xyz), np.zeros_like(xyz), (u >= 3).astype(np.int32), 2)
        >>> m.sum_groups(np.array([0, 0]), 1).count                    # both halves in one group
        array([24])
        """
        n_groups = integer(n_groups, "n_groups")
        groups = np.asarray(group_of_region)
        if groups.dtype == bool or not np.issubdtype(groups.dtype, np.integer):
            raise TypeError(f"group_of_region must be an integer array, got dtype {groups.dtype}")
        if groups.shape != (self.n_regions,):
            raise ValueError(f"group_of_region must have shape ({self.n_regions},), got {groups.shape}")
        if groups.size and (groups.min() < -1 or groups.max() >= n_groups):
            raise ValueError(f"group_of_region values must be -1 or in [0, {n_groups})")
        keep = groups >= 0
        target = groups[keep].astype(np.intp)
        out = {}
        for key in self._ARRAYS:
            rows = getattr(self, key)
            summed = np.zeros((n_groups,) + rows.shape[1:], dtype=rows.dtype)
            np.add.at(summed, target, rows[keep])
            out[key] = summed
        return RegionMoments(**out, n_regions=n_groups)

    def centroids(self) -> np.ndarray:
        """(R, 3) mean point of every region (NaN for empty regions)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.sum_x / self.count[:, None]

    def covariances(self) -> np.ndarray:
        """(R, 3, 3) covariance ``Σxxᵀ/N − μμᵀ`` of every region's points (NaN for empty regions)."""
        mean = self.centroids()
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.sum_xx / self.count[:, None, None] - mean[:, :, None] * mean[:, None, :]

    def fit_planes(self, min_points: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Least-squares plane of every region, from its moments only.

        The plane through the centroid μ whose normal is the eigenvector of the smallest
        eigenvalue λ0 of the points' covariance (total least squares).

        Parameters
        ----------
        min_points : int, optional
            Regions with fewer points (at least 3) get NaN.

        Returns
        -------
        normals : (R, 3) float64
            Unit normals n, oriented so that the camera (the origin) is on the positive side:
            ``n · x + d = 0`` with ``d >= 0`` (n points toward the camera).
        offsets : (R,) float64
            d.
        rms : (R,) float64
            Root-mean-square point-to-plane distance, ``sqrt(λ0)``.

        Examples
        --------
        >>> import numpy as np
        >>> v, u = np.mgrid[0:4, 0:6].astype(np.float32)
        >>> xyz = np.dstack([u * 0.01, v * 0.01, np.ones((4, 6), np.float32)])  # the plane z = 1
        >>> m = region_moments(xyz, np.zeros_like(xyz), np.zeros_like(xyz), np.zeros((4, 6), np.int32), 1)
        >>> normals, d, rms = m.fit_planes()
        >>> (normals + 0.0).round(6).tolist(), d.round(6).tolist(), rms.round(6).tolist()
        ([[0.0, 0.0, -1.0]], [1.0], [0.0])
        """
        min_points = max(3, integer(min_points, "min_points"))
        normals = np.full((self.n_regions, 3), np.nan)
        offsets = np.full(self.n_regions, np.nan)
        rms = np.full(self.n_regions, np.nan)
        ok = self.count >= min_points
        if not ok.any():
            return normals, offsets, rms
        mean = self.sum_x[ok] / self.count[ok, None]
        cov = self.sum_xx[ok] / self.count[ok, None, None] - mean[:, :, None] * mean[:, None, :]
        cov = 0.5 * (cov + cov.transpose(0, 2, 1))
        finite = np.isfinite(cov).all(axis=(1, 2))
        cov[~finite] = 0.0
        eigenvalues, eigenvectors = np.linalg.eigh(cov)
        n = eigenvectors[:, :, 0]
        d = -np.einsum("ij,ij->i", n, mean)
        flip = d < 0
        n[flip] *= -1
        d[flip] *= -1
        r = np.sqrt(np.maximum(eigenvalues[:, 0], 0.0))
        n[~finite], d[~finite], r[~finite] = np.nan, np.nan, np.nan
        normals[ok], offsets[ok], rms[ok] = n, d, r
        return normals, offsets, rms


def region_moments(xyz, normals, colors, labels, n_regions: int) -> RegionMoments:
    """Per-region moments of points, normals, colours and pixel coordinates in one O(pixels) pass.

    Parameters
    ----------
    xyz : Frame or (H, W, 3) float array
        Points in metres, NaN where invalid. Pixels with a non-finite point are not counted.
    normals : (H, W, 3) float array
        Normals; pixels with a non-finite normal are left out of ``count_n``, ``sum_n``, ``sum_nn`` only.
    colors : (H, W, 3) float array
        Colour in whatever float space the caller scores in (e.g. HSV in [0, 1]). Must be finite
        where xyz is (a NaN colour makes its region's colour sums NaN).
    labels : (H, W) integer array
        Region of every pixel in ``[0, n_regions)``; ``-1`` ignores the pixel.
    n_regions : int
        R, from 0 to max(H·W, 2**20) (regions beyond the pixel count are empty).

    Returns
    -------
    RegionMoments

    Raises
    ------
    ValueError
        On mismatched shapes, more than 2**28 pixels, ``n_regions`` out of range or a label outside
        ``{-1} ∪ [0, n_regions)``.
    TypeError
        On non-floating xyz/normals/colors or non-integer labels.

    Examples
    --------
    >>> import numpy as np
    >>> v, u = np.mgrid[0:4, 0:6].astype(np.float32)
    >>> xyz = np.dstack([u * 0.01, v * 0.01, np.ones((4, 6), np.float32)])
    >>> labels = (u >= 3).astype(np.int32)                              # left and right halves
    >>> m = region_moments(xyz, np.zeros_like(xyz), np.zeros_like(xyz), labels, labels.max() + 1)
    >>> m.count
    array([12, 12])
    """
    xyz = _xyz_of(xyz)
    shape = xyz.shape[:2]
    normals = float_image(normals, "normals", 3, shape)
    colors = float_image(colors, "colors", 3, shape)
    n_regions = integer(n_regions, "n_regions")
    labels_array = np.asarray(labels)
    if labels_array.dtype == bool or not np.issubdtype(labels_array.dtype, np.integer):
        raise TypeError(f"labels must be an integer array, got dtype {labels_array.dtype}")
    image_shape(labels_array, "labels", None, shape)
    if labels_array.dtype != np.int32:
        # Check before narrowing so that a wide label cannot wrap into range.
        if labels_array.size and (labels_array.min() < -1 or labels_array.max() >= n_regions):
            bad = (labels_array < -1) | (labels_array >= n_regions)
            row, col = np.argwhere(bad)[0]
            raise ValueError(f"labels must be -1 (ignored) or in [0, n_regions={n_regions}), "
                             f"got {labels_array[row, col]} at pixel ({row}, {col})")
    labels_array = np.ascontiguousarray(labels_array, dtype=np.int32)
    sums = _native.region_moments(xyz, normals, colors, labels_array, n_regions)
    return RegionMoments(**sums, n_regions=n_regions)


# -- edges -----------------------------------------------------------------------------------------


def organized_edges(frame_or_xyz, rgb=None, normals=None, *, depth_discontinuity: float = 0.02,
                    max_search_neighbors: int = 50, edge_types: int = EDGE_ALL, hc_canny_low: float = 0.4,
                    hc_canny_high: float = 1.1, rgb_canny_low: float = 40.0,
                    rgb_canny_high: float = 100.0) -> np.ndarray:
    """Depth, curvature and colour edges of an organized frame (PCL ``OrganizedEdgeFromRGBNormals``).

    Parameters
    ----------
    frame_or_xyz : Frame or (H, W, 3) float array
        The frame, or its points in metres (NaN where invalid).
    rgb : (H, W, 3) uint8, optional
        Colour; defaults to the frame's. Needed only for ``EDGE_RGB_CANNY``.
    normals : (H, W, 3) float array, optional
        Normals (:func:`estimate_normals`); computed with the default parameters when omitted and
        ``EDGE_HIGH_CURVATURE`` is requested.
    depth_discontinuity : float, optional
        A neighbour whose depth differs by more than ``depth_discontinuity · z`` makes an edge.
    max_search_neighbors : int, optional
        How far (pixels) to look across a hole for the surface on the other side.
    edge_types : int, optional
        Bitwise OR of the ``EDGE_*`` constants to detect.
    hc_canny_low, hc_canny_high : float, optional
        Hysteresis thresholds of the Canny detector on the normals (PCL defaults 0.4, 1.1).
    rgb_canny_low, rgb_canny_high : float, optional
        Hysteresis thresholds of the Canny detector on the grey image (PCL defaults 40, 100).

    Returns
    -------
    (H, W) uint8
        Bitmask of ``EDGE_NAN_BOUNDARY`` (1), ``EDGE_OCCLUDING`` (2, the nearer side of a depth
        jump), ``EDGE_OCCLUDED`` (4, the farther side), ``EDGE_HIGH_CURVATURE`` (8) and
        ``EDGE_RGB_CANNY`` (16). The one-pixel image border has no depth edge.

    References
    ----------
    C. Choi, A. J. B. Trevor, H. I. Christensen, "RGB-D edge detection and edge-based registration",
    IROS 2013.

    Examples
    --------
    >>> from scenecut3d.synthetic import default_scene
    >>> frame = default_scene().frame()
    >>> edges = organized_edges(frame)
    >>> depth_edges = organized_edges(frame, edge_types=EDGE_OCCLUDING | EDGE_OCCLUDED)
    >>> occluding = (edges & EDGE_OCCLUDING) != 0
    >>> bool(occluding.any())
    True
    """
    xyz = _xyz_of(frame_or_xyz)
    shape = xyz.shape[:2]
    edge_types = integer(edge_types, "edge_types")
    if edge_types > EDGE_ALL:
        raise ValueError(f"edge_types must be a bitwise OR of the EDGE_* constants (0..{EDGE_ALL}), got {edge_types}")
    if rgb is None and isinstance(frame_or_xyz, Frame):
        rgb = frame_or_xyz.color
    if rgb is None:
        if edge_types & EDGE_RGB_CANNY:
            raise ValueError("EDGE_RGB_CANNY needs a colour image: pass rgb, a Frame, or leave EDGE_RGB_CANNY out of edge_types")
        rgb = np.zeros(shape + (3,), dtype=np.uint8)
    else:
        rgb = np.asarray(rgb)
        if rgb.dtype != np.uint8:
            raise TypeError(f"rgb must be a uint8 array, got dtype {rgb.dtype}")
        image_shape(rgb, "rgb", 3, shape)
        rgb = np.ascontiguousarray(rgb)
    if normals is None:
        if edge_types & EDGE_HIGH_CURVATURE:
            normals, _ = estimate_normals(xyz)
        else:
            normals = np.full(shape + (3,), np.nan, dtype=np.float32)
    else:
        normals = float_image(normals, "normals", 3, shape)
    from . import _pcl_methods

    return _pcl_methods.organized_edges(
        xyz, rgb, normals,
        depth_discontinuity=number(depth_discontinuity, "depth_discontinuity", positive=True),
        max_search_neighbors=integer(max_search_neighbors, "max_search_neighbors"),
        edge_types=edge_types,
        hc_canny_low=number(hc_canny_low, "hc_canny_low", minimum=0.0),
        hc_canny_high=number(hc_canny_high, "hc_canny_high", minimum=0.0),
        rgb_canny_low=number(rgb_canny_low, "rgb_canny_low", minimum=0.0),
        rgb_canny_high=number(rgb_canny_high, "rgb_canny_high", minimum=0.0),
    )


# -- planes ----------------------------------------------------------------------------------------


def detect_planes(frame_or_xyz, normals, *, min_inliers: int = 1000, angular_threshold_deg: float = 3.0,
                  distance_threshold: float = 0.02, max_curvature: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """Planar regions of an organized frame (PCL ``OrganizedMultiPlaneSegmentation::segmentAndRefine``).

    Parameters
    ----------
    frame_or_xyz : Frame or (H, W, 3) float array
    normals : (H, W, 3) float array
        Unit normals facing the camera (:func:`estimate_normals`).
    min_inliers : int, optional
        Smallest plane, in points.
    angular_threshold_deg : float, optional
        Largest angle between neighbouring normals within a plane.
    distance_threshold : float, optional
        Largest difference of plane offsets between neighbours (metres).
    max_curvature : float, optional
        Largest curvature of a plane's seed region.

    Returns
    -------
    labels : (H, W) int32
        0 for no plane, ``i + 1`` for the inliers of plane i.
    planes : (P, 4) float64
        Least-squares ``(n_x, n_y, n_z, d)`` of each plane's inliers, ``n · x + d = 0``, ``d >= 0``.

    References
    ----------
    A. J. B. Trevor, S. Gedikli, R. B. Rusu, H. I. Christensen, "Efficient organized point cloud
    segmentation with connected components", SPME workshop, ICRA 2013.
    """
    xyz = _xyz_of(frame_or_xyz)
    normals = float_image(normals, "normals", 3, xyz.shape[:2])
    if min(xyz.shape[:2]) < 2:
        return np.zeros(xyz.shape[:2], dtype=np.int32), np.zeros((0, 4))
    angle = number(angular_threshold_deg, "angular_threshold_deg", positive=True)
    if angle > 180:
        raise ValueError(f"angular_threshold_deg must be at most 180, got {angle}")
    return _native.organized_planes(
        xyz, normals, integer(min_inliers, "min_inliers"), angle,
        number(distance_threshold, "distance_threshold", positive=True),
        number(max_curvature, "max_curvature", minimum=0.0))


def _values(parameters, cls) -> dict:
    """The fields of ``cls`` in ``parameters`` (an instance of ``cls`` or of a subclass with more fields)."""
    if not isinstance(parameters, cls):
        raise TypeError(f"parameters must be a {cls.__name__}, got {type(parameters).__name__}")
    return {f.name: getattr(parameters, f.name) for f in fields(cls)}


@dataclass(frozen=True)
class ConnectedComponentsParameters:
    """Parameters of :func:`organized_connected_components` (Trevor et al. 2013), checked when built.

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
    """

    min_inliers: int = 1000
    angular_threshold_deg: float = 3.0
    distance_threshold: float = 0.02
    max_curvature: float = 0.001
    cluster_distance: float = 0.01
    min_cluster_size: int = 1000
    large_plane_size: int = 10000

    def __post_init__(self):
        for name in ("min_inliers", "min_cluster_size", "large_plane_size"):
            object.__setattr__(self, name, integer(getattr(self, name), name))
        for name in ("angular_threshold_deg", "distance_threshold", "cluster_distance"):
            object.__setattr__(self, name, number(getattr(self, name), name, positive=True))
        object.__setattr__(self, "max_curvature", number(self.max_curvature, "max_curvature", minimum=0.0))
        if self.angular_threshold_deg > 180:
            raise ValueError(f"angular_threshold_deg must be at most 180, got {self.angular_threshold_deg}")


def organized_connected_components(frame_or_xyz, normals,
                                   parameters: ConnectedComponentsParameters | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Planes and object clusters by organized connected components (PCL, Trevor et al. 2013).

    ``OrganizedMultiPlaneSegmentation::segmentAndRefine``, then an
    ``OrganizedConnectedComponentSegmentation`` with a ``EuclideanClusterComparator`` over every
    point except those of planes with more than ``large_plane_size`` inliers (PCL's
    ``apps/src/organized_segmentation_demo.cpp``).

    Parameters
    ----------
    frame_or_xyz : Frame or (H, W, 3) float array
    normals : (H, W, 3) float array
        Unit normals facing the camera (:func:`estimate_normals`).
    parameters : ConnectedComponentsParameters, optional

    Returns
    -------
    labels : (H, W) int32
        0 unassigned, 1..P planes, P+1.. objects.
    planes : (P, 4) float64
        ``(n_x, n_y, n_z, d)`` of plane label ``i + 1`` in row i: ``n · x + d = 0``, ``|n| = 1``,
        ``d >= 0``; least-squares fits to the plane's inliers.

    References
    ----------
    A. J. B. Trevor, S. Gedikli, R. B. Rusu, H. I. Christensen, "Efficient organized point cloud
    segmentation with connected components", SPME workshop, ICRA 2013.
    """
    xyz = _xyz_of(frame_or_xyz)
    normals = float_image(normals, "normals", 3, xyz.shape[:2])
    from . import _pcl_methods

    parameters = parameters or ConnectedComponentsParameters()
    return _pcl_methods.organized_connected_components(xyz, normals, **_values(parameters, ConnectedComponentsParameters))


@dataclass(frozen=True)
class LCCPParameters:
    """Parameters of :func:`lccp_segmentation`, checked when built.

    Parameters
    ----------
    voxel_resolution, seed_resolution : float
        Supervoxel voxel size and seed spacing (metres, or transformed units with
        ``use_single_camera_transform``).
    color_importance, spatial_importance, normal_importance : float
        Supervoxel distance weights.
    use_single_camera_transform : bool
        Voxelise in (x/z, y/z, log z), PCL's own default for organized clouds.
    use_supervoxel_refinement : bool
        Two refinement passes of the supervoxels.
    concavity_tolerance_deg : float
        Largest angle of a concave connection still merged (degrees).
    smoothness_threshold : float
        Step invalidation factor of LCCP's smoothness check.
    min_segment_size : int
        Segments of fewer supervoxels are merged into their largest neighbour.
    use_extended_convexity, use_sanity_criterion : bool
        LCCP's k = 1 extended convexity and sanity criterion.
    """

    voxel_resolution: float = 0.0075
    seed_resolution: float = 0.03
    color_importance: float = 0.0
    spatial_importance: float = 1.0
    normal_importance: float = 4.0
    use_single_camera_transform: bool = True
    use_supervoxel_refinement: bool = False
    concavity_tolerance_deg: float = 10.0
    smoothness_threshold: float = 0.1
    min_segment_size: int = 0
    use_extended_convexity: bool = False
    use_sanity_criterion: bool = False

    def __post_init__(self):
        for key in ("voxel_resolution", "seed_resolution"):
            object.__setattr__(self, key, number(getattr(self, key), key, positive=True))
        for key in ("color_importance", "spatial_importance", "normal_importance", "concavity_tolerance_deg",
                    "smoothness_threshold"):
            object.__setattr__(self, key, number(getattr(self, key), key, minimum=0.0))
        for key in ("use_single_camera_transform", "use_supervoxel_refinement", "use_extended_convexity",
                    "use_sanity_criterion"):
            object.__setattr__(self, key, boolean(getattr(self, key), key))
        object.__setattr__(self, "min_segment_size", integer(self.min_segment_size, "min_segment_size"))
        if self.seed_resolution < self.voxel_resolution:
            raise ValueError(f"seed_resolution ({self.seed_resolution}) must be at least voxel_resolution "
                             f"({self.voxel_resolution})")
        if self.concavity_tolerance_deg > 180:
            raise ValueError(f"concavity_tolerance_deg must be at most 180, got {self.concavity_tolerance_deg}")


def lccp_segmentation(frame, parameters: LCCPParameters | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Locally Convex Connected Patches on supervoxels (PCL ``LCCPSegmentation`` on ``SupervoxelClustering``).

    Parameters
    ----------
    frame : Frame
        Its points and colours.
    parameters : LCCPParameters, optional

    Returns
    -------
    segments, supervoxels : (H, W) int32
        0 where the point is invalid or in no supervoxel, else 1..K in row-major order of each
        label's first pixel.

    References
    ----------
    S. C. Stein, M. Schoeler, J. Papon, F. Wörgötter, "Object partitioning using local convexity", CVPR 2014.
    J. Papon, A. Abramov, M. Schoeler, F. Wörgötter, "Voxel cloud connectivity segmentation —
    supervoxels for point clouds", CVPR 2013.
    """
    if not isinstance(frame, Frame):
        raise TypeError(f"frame must be a Frame, got {type(frame).__name__}")
    from . import _pcl_methods

    parameters = parameters or LCCPParameters()
    return _pcl_methods.lccp_segmentation(frame.xyz, frame.color, **_values(parameters, LCCPParameters))
