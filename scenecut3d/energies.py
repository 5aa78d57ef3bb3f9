"""Node scores: region moments summed up the tree, plane candidates, objectness and goodness of fit.

Every node's score is the best of ψ(R, object) = |R| log f(R) (Eq. 2 and 7) and ψ(R, p) =
Σ_{x∈R} log g(x, p) (Eq. 2 and 8) over all candidate planes p. The region moments of the leaves
are computed once (native core) and summed up the tree, so each of these costs O(1) per node and
candidate, whatever the region's size.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import higra as hg
import numpy as np

from . import _native
from .config import SceneCutConfig
from .frame import Frame
from .geometry import RegionMoments, detect_planes, region_moments
from .hierarchy import Hierarchy
from .sensor import axial_noise

__all__ = ["NodeScores", "score_nodes", "propose_planes", "PlanePool", "pool_plane_proposals", "objectness", "plane_log_likelihood", "hsv_cone", "large_enough_plane", "visible_area", "flat_enough", "image_spread"]


#: Pixels per block of OpenCV's vector code, or a multiple of it (4 to 16 float32 lanes).
_HSV_BLOCK = 64


def hsv_cone(rgb: np.ndarray) -> np.ndarray:
    """(…, 3) uint8 RGB → (…, 3) float32 HSV cone coordinates ``(s cos 2πh, s sin 2πh, v)``, so hue wraps around."""
    rgb = np.asarray(rgb)
    n = rgb.size // 3
    # One row padded to a multiple of _HSV_BLOCK pixels: OpenCV converts every pixel with its vector
    # code, so a colour's HSV does not depend on where it lies (its scalar code for a row's remainder
    # can differ by an ulp of hue), at 15 times the speed of one pixel per row.
    row = np.zeros((1, -(-n // _HSV_BLOCK) * _HSV_BLOCK, 3), dtype=np.float32)
    np.multiply(rgb.reshape(-1, 3), np.float32(1 / 255), out=row[0, :n], dtype=np.float32)
    hsv = cv2.cvtColor(row, cv2.COLOR_RGB2HSV)[0, :n]
    # np.deg2rad's float32 product x·(π/180): equal to it on every finite float32 (checked), without its slower loop.
    hue = hsv[:, 0] * np.float32(np.float32(np.pi) / np.float32(180))
    cone = np.empty_like(hsv)
    np.multiply(hsv[:, 1], np.cos(hue), out=cone[:, 0])
    np.multiply(hsv[:, 1], np.sin(hue), out=cone[:, 1])
    cone[:, 2] = hsv[:, 2]
    return cone.reshape(rgb.shape)


def objectness(levels: np.ndarray, parents: np.ndarray, l_mid: float = 0.3, sigma_l: float = 0.2) -> np.ndarray:
    """Eq. 7: ``f(R) = |b_ex − b_in| exp(−(l_R − l_mid)² / σl²)``.

    ``b_in`` is the UCM level at which R is formed (the strongest of its internal contours that
    merged it, :attr:`Hierarchy.levels`; 0 for a watershed region), ``b_ex`` the level at which it
    merges into its parent (1 for the root), and the region's level ``l_R`` is ``b_in``, the level
    where it appears.
    """
    b_in = levels
    b_ex = levels[parents].copy()
    root = parents == np.arange(len(parents))
    b_ex[root] = 1.0
    return np.abs(b_ex - b_in) * np.exp(-((b_in - l_mid) ** 2) / sigma_l**2)


def _quadratic(second_moments: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """``vᵀ M_k v`` for every node k (M: (K, 3, 3)) and vector v (V: (P, 3)) → (K, P)."""
    outer = (vectors[:, :, None] * vectors[:, None, :]).reshape(len(vectors), 9)
    return second_moments.reshape(len(second_moments), 9) @ outer.T


def _squared_distances(moments: RegionMoments, planes: np.ndarray) -> np.ndarray:
    """``Σ (n·x + d)²`` over each region's points, for every plane → (R, P)."""
    n, d = planes[:, :3], planes[:, 3]
    count = moments.count.astype(np.float64)[:, None]
    return np.maximum(_quadratic(moments.sum_xx, n) + 2 * d[None, :] * (moments.sum_x @ n.T) + count * d[None, :] ** 2, 0)


def _depth_sigma2(moments: RegionMoments, config: SceneCutConfig) -> np.ndarray:
    """σd² of every region: the configured σd², widened by the sensor's axial noise² at its RMS depth."""
    sigma2 = np.full(len(moments.count), config.sigma_d**2)
    if config.depth_noise:
        with np.errstate(invalid="ignore", divide="ignore"):
            rms_z = np.sqrt(moments.sum_xx[:, 2, 2] / moments.count)
        sigma2 = sigma2 + np.nan_to_num(axial_noise(rms_z)) ** 2
    return sigma2


def _bend(moments: RegionMoments, plane_normals: np.ndarray) -> np.ndarray:
    """``Σ (1 − n·n_x)²`` over each region's points with a normal, for every plane normal → (R, P)."""
    return moments.count_n.astype(np.float64)[:, None] - 2 * (moments.sum_n @ plane_normals.T) + _quadratic(moments.sum_nn, plane_normals)


def plane_log_likelihood(moments: RegionMoments, planes: np.ndarray, plane_colors: np.ndarray,
                         normal_sigmas: np.ndarray, color_sigmas: np.ndarray, config: SceneCutConfig) -> np.ndarray:
    """Eq. 8 summed over each region: ``Σ_{x∈R} log g(x, p)`` for every region and plane → (R, P).

    ``planes`` (P, 4), ``plane_colors`` (P, 3) mean HSV-cone colours, ``normal_sigmas`` and
    ``color_sigmas`` (P,) the σn and σc of each plane (the paper's constants, or their per-plane
    widening: ``SceneCutConfig.normal_spread`` and ``color_spread``).

    With the moments of R (N = count, Σx, Σxxᵀ, Σn, Σnnᵀ, Σc, Σc²) and a plane (n, d, colour c_p):
    ``Σ(n·x + d)² = nᵀ(Σxxᵀ)n + 2d n·Σx + N d²``, ``Σ(1 − n·n_x)² = N_n − 2 n·Σn_x + nᵀ(Σn_x n_xᵀ)n`` and
    ``Σ‖c − c_p‖² = ΣΣc² − 2 c_p·Σc + N‖c_p‖²``, each divided by its σ² (Pham et al. 2018, Eq. 8);
    with ``config.depth_noise`` σd² of each region grows by the sensor's axial noise² at its RMS depth.
    """
    count = moments.count.astype(np.float64)[:, None]
    distance = _squared_distances(moments, planes)
    bend = _bend(moments, planes[:, :3])
    color = moments.sum_cc.sum(axis=1)[:, None] - 2 * (moments.sum_c @ plane_colors.T) + count * (plane_colors**2).sum(axis=1)[None, :]
    return -(
        distance / _depth_sigma2(moments, config)[:, None]
        + np.maximum(bend, 0) / normal_sigmas[None, :] ** 2
        + np.maximum(color, 0) / color_sigmas[None, :] ** 2
    )


@dataclass(eq=False)
class NodeScores:
    """Per-node quantities of the hierarchy (K nodes, P plane candidates).

    Attributes
    ----------
    pixels : (K,) int64
        Pixels of each node's region (valid depth or not).
    moments : RegionMoments
        Region moments of every node (sums over the node's leaves).
    node_planes : (K, 4)
        Least-squares plane n·x + d = 0 of every node (NaN with fewer than 3 points).
    node_rms : (K,)
        RMS point-to-plane distance of that fit.
    objectness : (K,)
        f(R), Eq. 7.
    object_score : (K,)
        ψ(R, object) = |R| log f(R), |R| counting valid points.
    candidates, candidate_colors : (P, 4), (P, 3)
        Plane candidates: equation and mean HSV-cone colour.
    candidate_normal_sigmas, candidate_color_sigmas, candidate_nodes : (P,)
        Their σn and σc in Eq. 8, and the node each was fitted on (−1: found by PCL's
        multi-plane segmentation).
    plane_score : (K, P)
        ψ(R, p) = Σ log g(x, p) for every node and candidate.
    """

    pixels: np.ndarray
    moments: RegionMoments
    node_planes: np.ndarray
    node_rms: np.ndarray
    objectness: np.ndarray
    object_score: np.ndarray
    candidates: np.ndarray
    candidate_colors: np.ndarray
    candidate_normal_sigmas: np.ndarray
    candidate_color_sigmas: np.ndarray
    candidate_nodes: np.ndarray
    plane_score: np.ndarray

    @property
    def best_plane(self) -> np.ndarray:
        """(K,) index of each node's best candidate plane, −1 when there is none."""
        if self.plane_score.shape[1] == 0:
            return np.full(len(self.pixels), -1)
        return self.plane_score.argmax(axis=1)

    @property
    def node_label(self) -> np.ndarray:
        """(K,) the label each node takes when selected: −1 object, else its best plane's index."""
        best = self.best_plane
        if self.plane_score.shape[1] == 0:
            return best
        plane_best = self.plane_score[np.arange(len(best)), best]
        return np.where(plane_best > self.object_score, best, -1)

    @property
    def node_score(self) -> np.ndarray:
        """(K,) ψ of each node under its best label."""
        if self.plane_score.shape[1] == 0:
            return self.object_score
        return np.maximum(self.object_score, self.plane_score.max(axis=1))


def _moment_matrix(m: RegionMoments) -> np.ndarray:
    """(R, 38) float64: each region's moments in one row, for ``hg.accumulate_sequential`` to sum up the tree."""
    return np.concatenate(
        [m.count[:, None], m.sum_x, m.sum_xx.reshape(-1, 9), m.count_n[:, None], m.sum_n,
         m.sum_nn.reshape(-1, 9), m.sum_c, m.sum_cc, m.sum_z3[:, None], m.sum_image], axis=1
    ).astype(np.float64)


def _moments_from_matrix(a: np.ndarray) -> RegionMoments:
    k = len(a)
    return RegionMoments(
        count=np.rint(a[:, 0]).astype(np.int64), sum_x=a[:, 1:4], sum_xx=a[:, 4:13].reshape(k, 3, 3),
        count_n=np.rint(a[:, 13]).astype(np.int64), sum_n=a[:, 14:17], sum_nn=a[:, 17:26].reshape(k, 3, 3),
        sum_c=a[:, 26:29], sum_cc=a[:, 29:32], sum_z3=a[:, 32], sum_image=a[:, 33:38], n_regions=k,
    )


@dataclass(eq=False)
class PlanePool:
    """Plane proposals with the moments of the points they were fitted on (:func:`pool_plane_proposals`)."""

    planes: np.ndarray
    own: RegionMoments
    source_node: np.ndarray  # the proposing node, −1 for PCL's multi-plane segmentation
    pixels: np.ndarray  # pixels of the region each was fitted on, with depth or not


def image_spread(moments: RegionMoments, shape: tuple[int, int]) -> np.ndarray:
    """(R,) the share of the image that each region's points span: ``12 sqrt(det C) / (H W)``, C the
    covariance of their pixel coordinates (from :attr:`RegionMoments.sum_image`). An a × b rectangle
    spans ab pixels; a table seen between the objects on it spans about its outline."""
    count = moments.count.astype(np.float64)
    image_sums = moments.sum_image
    with np.errstate(invalid="ignore", divide="ignore"):
        mu, mv = image_sums[:, 0] / count, image_sums[:, 1] / count
        cuu = image_sums[:, 2] / count - mu * mu
        cuv = image_sums[:, 3] / count - mu * mv
        cvv = image_sums[:, 4] / count - mv * mv
        return 12 * np.sqrt(np.maximum(cuu * cvv - cuv * cuv, 0)) / (shape[0] * shape[1])


def propose_planes(frame: Frame, normals: np.ndarray, config: SceneCutConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Plane proposals of PCL's organized multi-plane segmentation, with the config's thresholds.

    Returns ``(labels, planes)`` as :func:`scenecut3d.geometry.detect_planes`.
    """
    config = config or SceneCutConfig()
    return detect_planes(
        frame, normals, min_inliers=config.scaled("min_plane_inliers", frame.shape[0] * frame.shape[1]),
        angular_threshold_deg=config.pcl_plane_angle, distance_threshold=config.sigma_d,
        max_curvature=config.pcl_plane_curvature)


def _redundant(own: RegionMoments, planes: np.ndarray, config: SceneCutConfig) -> np.ndarray:
    """(P, P) bool: plane k explains the points plane i was fitted on nearly as well as plane i does.

    True when the normals differ by at most ``duplicate_plane_angle`` and the RMS distance of i's
    points to k exceeds their RMS distance to i by at most σd (widened by the sensor noise).
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(_squared_distances(own, planes) / own.count[:, None])
    slack = np.sqrt(_depth_sigma2(own, config))
    aligned = planes[:, :3] @ planes[:, :3].T >= np.cos(np.deg2rad(config.duplicate_plane_angle))
    return aligned & (rms <= np.diagonal(rms)[:, None] + slack[:, None])


def _merge_coplanar(own: RegionMoments, planes: np.ndarray, config: SceneCutConfig) -> np.ndarray:
    """Group index of every plane: a plane redundant with an earlier group's first plane joins that group."""
    redundant = _redundant(own, planes, config)
    group = np.arange(len(planes))
    for i in range(len(planes)):
        earlier = np.flatnonzero(redundant[i, :i] & (group[:i] == np.arange(i)))
        if len(earlier):
            group[i] = earlier[0]
    return np.unique(group, return_inverse=True)[1]


def pool_plane_proposals(frame: Frame, normals: np.ndarray, labels: np.ndarray, planes: np.ndarray,
                         config: SceneCutConfig | None = None, colors: np.ndarray | None = None) -> PlanePool:
    """Plane proposals (e.g. :func:`propose_planes`) as :func:`score_nodes` takes them: coplanar ones
    (a table top split by the objects on it) merged and refitted on their points.

    Parameters
    ----------
    frame : Frame
    normals : (H, W, 3) float32
    labels : (H, W) int
        0 none, i + 1 for the inliers of plane i, at the frame's resolution. Labels upsampled from a
        reduced frame are fine: a plane keeps the pixels within PCL's distance threshold (σd) of it,
        as its inliers were, not the edges of the things on it that the upsampling adds (a few such
        pixels 10 cm off make a table too rough to be a plane).
    planes : (P, 4)
    config : SceneCutConfig, optional
    colors : (H, W, 3) float32, optional
        :func:`hsv_cone` of the frame's colours, computed when not given.
    """
    config = config or SceneCutConfig()
    colors = hsv_cone(frame.color) if colors is None else colors
    if len(planes):
        labels = np.array(labels, dtype=np.int32, order="C")
        _native.keep_plane_inliers(labels, frame.xyz, planes.astype(np.float32), config.sigma_d)
    pieces = region_moments(frame.xyz, normals, colors, labels - 1, len(planes))
    group = _merge_coplanar(pieces, planes, config)
    n_groups = int(group.max()) + 1 if len(group) else 0
    own = pieces.sum_groups(group, n_groups)
    plane_normals, offsets, _ = own.fit_planes()
    return PlanePool(np.concatenate([plane_normals, offsets[:, None]], axis=1), own, np.full(n_groups, -1), own.count)


def flat_enough(moments: RegionMoments, rms: np.ndarray, config: SceneCutConfig) -> np.ndarray:
    """Whether surfaces of these moments, fitted by a plane with ``rms`` (m), are flat enough to be
    planes: ``rms ≤ max_plane_rms + 2 noise(z)``, noise the sensor's axial noise at their RMS depth."""
    with np.errstate(invalid="ignore", divide="ignore"):
        rms_z = np.sqrt(moments.sum_xx[:, 2, 2] / moments.count)
        return rms <= config.max_plane_rms + 2 * axial_noise(rms_z)


def visible_area(moments: RegionMoments, offsets: np.ndarray, pixels: np.ndarray, intrinsics) -> np.ndarray:
    """(R,) area (m²) of each region on its plane ``n·x + d = 0``: ``Σ z³ / (fx fy |d|)`` over its
    points (a pixel at depth z covers z² / (fx fy) m² of the image plane, divided by the cosine
    ``|d| / z`` of the view angle), times ``pixels / points``: pixels the sensor saw no depth in
    (a dark or glossy wall) cover the surface like those it did."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return moments.sum_z3 / (intrinsics.fx * intrinsics.fy * np.abs(offsets)) * (pixels / moments.count)


def large_enough_plane(moments: RegionMoments, pixels: np.ndarray, area: np.ndarray, frame: Frame,
                       config: SceneCutConfig) -> np.ndarray:
    """Whether surfaces of these moments, ``pixels`` and visible ``area`` (m², :func:`visible_area`)
    are large enough to be planes.

    A plane needs ``min_plane_inliers`` pixels (scaled to the frame's size; those without depth
    count, as in its area) and either ``min_plane_area`` m² (the paper's absolute size) or to span
    ``min_plane_share`` of the image (:func:`image_spread`): the size relative to what the camera
    sees, so that a small table seen from close by, around the objects on it, is a plane.
    """
    with np.errstate(invalid="ignore"):
        return ((pixels >= config.scaled("min_plane_inliers", frame.shape[0] * frame.shape[1]))
                & ((area >= config.min_plane_area) | (image_spread(moments, frame.shape) >= config.min_plane_share)))


def _select_candidates(pool: PlanePool, config: SceneCutConfig, frame: Frame) -> np.ndarray:
    """Proposals passing the size, fit and area filters, near-duplicates merged, in pool order by size."""
    own, planes = pool.own, pool.planes
    count = own.count.astype(np.float64)
    n, d = planes[:, :3], planes[:, 3]
    with np.errstate(invalid="ignore", divide="ignore"):
        squared = np.einsum("pi,pij,pj->p", n, own.sum_xx, n) + 2 * d * np.einsum("pi,pi->p", own.sum_x, n) + count * d**2
        rms = np.sqrt(np.maximum(squared, 0) / count)
        agreement = np.einsum("pi,pi->p", own.sum_n, n) / own.count_n
    area = visible_area(own, d, pool.pixels, frame.intrinsics)
    ok = (
        large_enough_plane(own, pool.pixels, area, frame, config)
        & np.isfinite(planes).all(axis=1)
        & flat_enough(own, rms, config)
        & (agreement >= config.min_plane_normal_agreement)
    )
    proposals = np.flatnonzero(ok)
    # PCL's planes first (robust fits), then the nodes', each group largest first.
    proposals = proposals[np.lexsort((-count[proposals], pool.source_node[proposals] >= 0))]
    redundant = _redundant(own.take(proposals), planes[proposals], config)
    # Greedy: each proposal no kept one makes redundant is kept; the loop runs once per kept proposal.
    kept: list[int] = []
    blocked = np.zeros(len(proposals), dtype=bool)
    i = 0
    while i < len(proposals):
        free = np.flatnonzero(~blocked[i:])
        if not len(free):
            break
        i += int(free[0])
        kept.append(i)
        if len(kept) == config.max_plane_candidates:
            break
        blocked |= redundant[:, i]
        i += 1
    return proposals[np.asarray(kept, dtype=np.int64)]


def _concat_moments(parts: list[RegionMoments]) -> RegionMoments:
    return _moments_from_matrix(np.concatenate([_moment_matrix(m) for m in parts], axis=0))


def score_nodes(frame: Frame, normals: np.ndarray, hierarchy: Hierarchy, config: SceneCutConfig | None = None,
                proposals: PlanePool | None = None, colors: np.ndarray | None = None) -> NodeScores:
    """Compute every node's object and plane scores (Eq. 2, 5, 7, 8).

    Parameters
    ----------
    frame : Frame
    normals : (H, W, 3) float32
        Unit normals toward the camera, NaN where undefined.
    hierarchy : Hierarchy
    config : SceneCutConfig, optional
    proposals : PlanePool, optional
        Extra plane proposals, e.g. PCL's: ``pool_plane_proposals(frame, normals, *propose_planes(frame, normals))``.
        Tree nodes always propose too.
    colors : (H, W, 3) float32, optional
        :func:`hsv_cone` of the frame's colours, computed when not given.

    Returns
    -------
    NodeScores

    References
    ----------
    T. T. Pham, T.-T. Do, N. Sünderhauf, I. Reid, "SceneCut: Joint Geometric and Object
    Segmentation for Indoor Scenes", ICRA 2018, Eq. 2, 5, 7 and 8.
    """
    config = config or SceneCutConfig()
    tree = hierarchy.tree
    n_leaves = hierarchy.n_leaves
    if proposals is not None and not isinstance(proposals, PlanePool):
        raise TypeError(f"proposals must be a PlanePool, got {type(proposals).__name__}: pass "
                        "pool_plane_proposals(frame, normals, labels, planes) for (labels, planes)")
    colors = hsv_cone(frame.color) if colors is None else colors
    # Absorbed small regions (scored label −1) count in their leaf's size, not in its moments.
    leaf = region_moments(frame.xyz, normals, colors, hierarchy.scored_labels, n_leaves)
    leaf_pixels = np.bincount(hierarchy.leaf_labels.ravel(), minlength=n_leaves).astype(np.float64)
    leaf_matrix = np.concatenate([_moment_matrix(leaf), leaf_pixels[:, None]], axis=1)
    node_matrix = np.asarray(hg.accumulate_sequential(tree, leaf_matrix, hg.Accumulators.sum))
    moments = _moments_from_matrix(node_matrix[:, :-1])
    pixels = np.rint(node_matrix[:, -1]).astype(np.int64)

    plane_normals, offsets, rms = moments.fit_planes()
    node_planes = np.concatenate([plane_normals, offsets[:, None]], axis=1)
    pool = PlanePool(node_planes, moments, np.arange(len(node_planes)), pixels)
    if proposals is not None:
        pool = PlanePool(np.concatenate([proposals.planes, node_planes]), _concat_moments([proposals.own, moments]),
                         np.concatenate([proposals.source_node, pool.source_node]), np.concatenate([proposals.pixels, pixels]))
    chosen = _select_candidates(pool, config, frame)
    candidates = pool.planes[chosen]
    candidate_nodes = pool.source_node[chosen]
    own = pool.own.take(chosen)
    own_count = own.count[:, None].astype(np.float64)
    candidate_colors = (own.sum_c / own_count).reshape(-1, 3)
    color_spread = np.sqrt(np.maximum((own.sum_cc / own_count - candidate_colors**2).sum(axis=1), 0))
    color_sigmas = np.maximum(config.sigma_c, config.color_spread * color_spread)
    own_bend = np.diagonal(_bend(own, candidates[:, :3])) / np.maximum(own.count_n, 1)
    normal_sigmas = np.maximum(config.sigma_n, config.normal_spread * np.sqrt(np.maximum(own_bend, 0)))
    plane_score = plane_log_likelihood(moments, candidates, candidate_colors, normal_sigmas, color_sigmas, config)

    if config.objectness_scale is None:
        raise ValueError("config.objectness_scale is None: it is the boundary detector's calibration, which SceneCut "
                         "resolves; pass a config with it set (e.g. GeometricBoundaryDetector.objectness_scale)")
    f = config.objectness_scale * objectness(hierarchy.levels, tree.parents(), config.l_mid, config.sigma_l)
    n_pixels = frame.shape[0] * frame.shape[1]
    size_ok = (pixels >= config.scaled("min_object_pixels", n_pixels)) & (pixels <= config.scaled("max_object_pixels", n_pixels))
    floor = config.objectness_scale * config.min_objectness
    f = np.where(size_ok, np.maximum(f, floor), floor)
    object_score = moments.count * np.log(f)
    return NodeScores(pixels, moments, node_planes, rms, f, object_score, candidates,
                      candidate_colors, normal_sigmas, color_sigmas, candidate_nodes, plane_score)
