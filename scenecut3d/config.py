"""SceneCutConfig: every parameter of the pipeline, with the paper's values as defaults."""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
from dataclasses import dataclass

__all__ = ["SceneCutConfig"]


@dataclass(frozen=True)
class SceneCutConfig:
    """Parameters of :class:`scenecut3d.SceneCut`.

    Defaults follow Pham et al. (ICRA 2018) where the paper gives a value; the others are stated
    as this implementation's choices.

    Parameters
    ----------
    sigma_d : float
        σd of Eq. 8 in metres: point-to-plane distance scale. Paper: 0.02.
    depth_noise : bool
        Widen σd for each region to ``sqrt(σd² + noise(z)²)``, ``noise(z) = 0.0012 + 0.0019 (z - 0.4)²``
        the axial noise of a Kinect-type sensor at the region's RMS depth z (Nguyen, Izadi and
        Lovell, 3DIMPVT 2012), so that far surfaces are not rejected as planes for their sensor noise.
        False gives the paper's fixed σd.
    sigma_n : float
        σn of Eq. 8: scale of ``1 - n_x · n_p`` between a pixel's normal and the plane's. Paper: 0.3.
    sigma_c : float
        σc of Eq. 8 on HSV colour (hue, saturation, value in [0, 1], compared in the HSV cone
        ``(s cos 2πh, s sin 2πh, v)`` so that hue wraps around). Paper: 0.1.
    l_mid, sigma_l : float
        Level prior of the objectness, Eq. 7: ``exp(-(l_R - l_mid)² / σl²)``. Paper: 0.3 and 0.2.
    min_plane_inliers : int
        A node becomes a plane candidate only with at least this many pixels; those the sensor saw
        no depth in count (a dark or glossy wall), the fit being judged by its points' flatness and
        normals. Paper: 5000 valid points, stated for 640×480 frames; scaled by ``H·W / 640·480``
        for other sizes (see :meth:`scaled`). PCL's proposals need this many inliers.
    min_plane_area : float
        Smallest plane, in m² (area on the plane, from the pixels' footprints, those without depth
        at the points' mean footprint: :func:`~scenecut3d.energies.visible_area`), unless it spans
        ``min_plane_share`` of the image. Paper: 0.5; ours: 0.25, a small table top (0.5 m × 0.5 m),
        which the paper's value reported as an object.
    min_plane_share : float
        A surface whose pixels span at least this share of the image (the area of the rectangle of
        the same pixel-coordinate covariance, :func:`~scenecut3d.energies.image_spread`) is large
        enough to be a plane whatever its area: plane size relative to what the camera sees, so that
        a table seen from 0.5 m between the objects on it, a few tenths of a square metre, is a
        plane. Ours: 0.2.
    color_spread : float
        The colour scale of each plane is ``max(σc, color_spread · s_p)``, ``s_p`` the standard
        deviation of the plane's colour, so textured surfaces (wood, carpet) are not shattered.
        Ours: 1 (the authors' released code uses 2, which lets a plane proposal that includes a
        coplanar picture absorb it). Set 0 for the paper's fixed σc.
    normal_spread : float
        Likewise for σn: ``max(σn, normal_spread · s_p)`` with ``s_p`` the RMS of ``1 - n_x · n_p``
        over the plane's own pixels, since normals of far surfaces are noisy (depth quantisation
        of structured-light sensors). Set 0 for the paper's fixed σn.
    max_plane_rms : float
        Plane candidates must fit their points with an RMS distance of at most
        ``max_plane_rms + 2 noise(z)`` metres, ``noise(z) = 0.0012 + 0.0019 (z - 0.4)²`` at the
        region's RMS depth (the Kinect axial noise model, Nguyen et al. 2012). Ours: 0.02.
    min_plane_normal_agreement : float
        Smallest mean ``n_x · n_p`` of a plane candidate's pixels. Ours: 0.6; far surfaces of
        depth sensors have noisy normals, and a candidate only has to be plausible: Eq. 8 decides.
    pcl_plane_candidates : bool
        Also propose the planes PCL's ``OrganizedMultiPlaneSegmentation`` finds (Trevor et al.
        2013), with ``min_plane_inliers`` and σd as its size and distance thresholds. Robust
        proposals for surfaces whose tree nodes also hold a little clutter; the paper samples
        candidates from tree nodes only (False).
    pcl_plane_angle : float
        Its largest angle between neighbouring normals, degrees. Ours: 6 (PCL's default 3 loses
        far, noisy surfaces).
    pcl_plane_curvature : float
        Its largest seed curvature. Ours: 0.01 (PCL's default 0.001).
    max_plane_candidates : int
        Candidates kept after merging near-duplicates (largest first). Ours: 64.
    duplicate_plane_angle : float
        A proposal is dropped as a duplicate of a kept candidate whose normal is within this
        angle (degrees) and which fits the proposal's own points to within σd of the proposal's
        own fit (RMS). Ours: 10.
    objectness_scale : float, optional
        f(R) of Eq. 7 is multiplied by this, which sets the balance of Eq. 2 between objects and
        planes: a region is a plane when its mean −log g is below −log(scale · f). It depends on
        the boundary detector, since f grows with the contrast ``|b_ex − b_in|`` of the UCM levels
        the detector's map produces. None (default): the detector's own calibration, its
        ``objectness_scale`` attribute (an ONNX model's metadata; the hand-crafted
        detector's and ``boundary.DEFAULT_OBJECTNESS_SCALE``: 0.25), resolved once by ``SceneCut``. That 0.25 is for the hand-crafted detector:
        with the self-calibrated σ's above, a well-fitted plane costs about 1.5 per pixel, so
        −log 0.25 = 1.39 lets planes win where they fit; 1 → 0.25 raised the share of
        ground-truth plane pixels labelled "plane" from 0.68 to 0.84 (synthetic) and 0.31 to 0.55
        (real) at equal SSC. The shipped learned model's crisper map needs 0.02 (see the README).
        The authors' released code uses 0.5 (its objectness peaks at 0.5); the paper 1.
    min_object_pixels, max_object_pixels : int
        Regions with fewer or more pixels than these (at 640×480; scaled with the frame's size
        like ``min_plane_inliers``) get the objectness ``min_objectness``: the authors' released
        code uses 1000 and 150 000. Without the lower bound, every small texture blob is an object.
    min_objectness : float
        Lower clamp of Eq. 7's f(R) (before ``objectness_scale``), so that ``log f`` stays finite, and
        the objectness of regions outside ``min_object_pixels .. max_object_pixels``; the authors' code
        uses 0.001.
    min_segment_pixels : int
        Granularity: no segment has fewer valid, reliable depth pixels than this (at 640×480; scaled
        with the frame's size). A smaller region of the hierarchy is absorbed into the neighbour it
        merges with first before the cut (:func:`~scenecut3d.hierarchy.build_hierarchy`), without
        changing that neighbour's plane fit or scores. Pixels without depth and the mixed pixels of
        depth edges (:func:`~scenecut3d.sensor.reliable_depth`) do not count, so depth-shadow fringes
        always join a neighbour. Ours: 300, a pen seen from 1 m; 0 keeps every watershed region.
    working_max_pixels : int
        Normals, boundaries, the watershed/UCM and PCL's plane proposals run on the frame reduced
        by the smallest integer factor that leaves at most this many pixels (76 800 = 320×240, so
        640×480 runs at half and 1280×960 at quarter resolution); region statistics, plane fits
        and the labels stay at full resolution. Cost then barely grows with the frame's size.
    boundary_quantization : int
        The boundary map is quantised to this many levels before the watershed, which merges the
        shallow minima that sensor noise creates into plateaus (fewer, better leaf regions).
    normal_smoothing_size, max_depth_change_factor : float
        PCL integral-image normal estimation parameters (pixels of the working resolution;
        relative depth change).
    boundary_model : str, optional
        The boundary detector: None for the project's default, its own learned RGB-D model
        (``scenecut3d/boundary/models/boundary_rgbd.onnx``, trained on generated scenes by
        ``tools/train_boundary_model.py``; it beat the hand-crafted detector on the development
        frames, see the README); ``"geometric"`` for the hand-crafted
        :class:`~scenecut3d.boundary.GeometricBoundaryDetector`; or the path of an ONNX model run by
        :class:`~scenecut3d.boundary.OnnxBoundaryDetector` (its preprocessing read from the model's
        metadata, see ``docs/boundary_models.md``).
    boundary_fusion_weight : float, optional
        Weight ``w`` in [0, 1] of the geometric cues (depth jumps, depth holes, normal bends) fused
        into a learned boundary map: ``p = 1 - (1 - p_learned)(1 - w p_geometric)``; 0 uses the
        model's map alone. None: the model's metadata says (0.5 for the shipped model: fused, it
        labels more surfaces as planes than alone, see the README), else 0.5.
    """

    sigma_d: float = 0.02
    depth_noise: bool = True
    sigma_n: float = 0.3
    sigma_c: float = 0.1
    l_mid: float = 0.3
    sigma_l: float = 0.2
    min_plane_inliers: int = 5000
    min_plane_area: float = 0.25
    min_plane_share: float = 0.2
    color_spread: float = 1.0
    normal_spread: float = 2.0
    max_plane_rms: float = 0.02
    min_plane_normal_agreement: float = 0.6
    pcl_plane_candidates: bool = True
    pcl_plane_angle: float = 6.0
    pcl_plane_curvature: float = 0.01
    max_plane_candidates: int = 64
    duplicate_plane_angle: float = 10.0
    objectness_scale: float | None = None
    min_object_pixels: int = 1000
    max_object_pixels: int = 150_000
    min_objectness: float = 1e-3
    min_segment_pixels: int = 300
    working_max_pixels: int = 76_800
    boundary_quantization: int = 64
    normal_smoothing_size: float = 10.0
    max_depth_change_factor: float = 0.02
    boundary_model: str | None = None
    boundary_fusion_weight: float | None = None

    def __post_init__(self):
        positive = ("objectness_scale", "min_plane_share", "pcl_plane_angle", "sigma_d", "sigma_n", "sigma_c", "sigma_l", "min_plane_area", "min_objectness",
                    "normal_smoothing_size", "max_depth_change_factor", "duplicate_plane_angle")
        if self.boundary_model is not None:
            if not isinstance(self.boundary_model, (str, os.PathLike)) or not os.fspath(self.boundary_model):
                raise TypeError(f"SceneCutConfig.boundary_model must be None, 'geometric' or a model path, got {self.boundary_model!r}")
            object.__setattr__(self, "boundary_model", os.fspath(self.boundary_model))
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name == "boundary_model" or (field.name in ("boundary_fusion_weight", "objectness_scale") and value is None):
                continue
            if field.type in (bool, "bool"):
                if not isinstance(value, bool):
                    raise TypeError(f"SceneCutConfig.{field.name} must be True or False, got {value!r}")
                continue
            # numpy's bool_ is no numbers.Real either
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
                raise TypeError(f"SceneCutConfig.{field.name} must be a finite number, got {value!r}")
            value = float(value) if field.type in (float, "float") else value
            object.__setattr__(self, field.name, value)
            if field.name in positive and value <= 0:
                raise ValueError(f"SceneCutConfig.{field.name} must be positive, got {value}")
            if value < 0:
                raise ValueError(f"SceneCutConfig.{field.name} must not be negative, got {value}")
        for name in ("min_plane_inliers", "min_object_pixels", "max_object_pixels", "min_segment_pixels", "max_plane_candidates", "working_max_pixels", "boundary_quantization"):
            if not float(getattr(self, name)).is_integer():
                raise TypeError(f"SceneCutConfig.{name} must be an integer, got {getattr(self, name)!r}")
            object.__setattr__(self, name, int(getattr(self, name)))
        if not 0 <= self.min_plane_normal_agreement <= 1:
            raise ValueError("SceneCutConfig.min_plane_normal_agreement must lie in [0, 1]")
        if self.working_max_pixels < 64:
            raise ValueError("SceneCutConfig.working_max_pixels must be at least 64")
        if self.boundary_fusion_weight is not None and not 0 <= self.boundary_fusion_weight <= 1:
            raise ValueError("SceneCutConfig.boundary_fusion_weight must lie in [0, 1]")
        if self.boundary_quantization < 2:
            raise ValueError("SceneCutConfig.boundary_quantization must be at least 2")

    def replace(self, **changes) -> "SceneCutConfig":
        """A copy with some parameters changed."""
        return dataclasses.replace(self, **changes)

    def scaled(self, name: str, n_pixels: int) -> int:
        """A pixel-count parameter (``min_plane_inliers``, ``min_object_pixels``, ``max_object_pixels``)
        scaled from the paper's 640×480 to a frame of ``n_pixels`` pixels."""
        return max(1, round(getattr(self, name) * n_pixels / (640 * 480)))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)
