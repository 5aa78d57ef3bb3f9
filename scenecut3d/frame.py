"""Input stage: one organized RGB-D frame, from Open3D, numpy arrays or image files.

A :class:`Frame` is the H×W grid of back-projected points (metres, NaN where the depth is invalid),
the H×W×3 ``uint8`` colour and the pinhole :class:`Intrinsics`. Pixel ``(v, u)`` of every array is
pixel ``(v, u)`` of the input images: nothing is reordered or dropped, and no depth is truncated.

A point is valid when its three coordinates are finite and its depth is at least
:data:`MIN_DEPTH_M`; every other point is stored as (NaN, NaN, NaN). What each kind of bad input
gives is listed in ``docs/robustness.md``.
"""

from __future__ import annotations

import json
import math
import os
import sys
import warnings
from dataclasses import dataclass, field

import numpy as np

from ._validate import MAX_PIXELS, positive_integer, positive_number

__all__ = ["Intrinsics", "Frame", "as_frame", "reduction_factor", "upsample", "read_intrinsics", "read_json_object", "read_image", "DepthScaleWarning",
           "MIN_DEPTH_M", "MAX_PIXELS", "PLAUSIBLE_MEDIAN_DEPTH_M", "MIN_VALID_SHARE"]

#: Smallest valid depth (1 µm): nearer depth is invalid, like zero, so that no stage divides by ~0.
MIN_DEPTH_M = 1e-6
#: Largest frame, in pixels (2**28, e.g. 16384×16384): the native core indexes pixels with int.
#: Largest |fx|, |fy|, |cx|, |cy| accepted, in pixels: larger values overflow float32 pixel arithmetic.
MAX_INTRINSIC = 1e9
#: Range of the median valid depth of a plausible indoor frame, in metres; outside it the depth scale is likely wrong.
PLAUSIBLE_MEDIAN_DEPTH_M = (0.1, 20.0)
#: Smallest plausible share of pixels with valid depth.
MIN_VALID_SHARE = 0.05
#: Depth scales named when the median depth is implausible: raw units per metre, and whose they are.
_KNOWN_SCALES = ((1.0, "metres"), (1000.0, "millimetres: NYU, Kinect, RealSense"), (5000.0, "TUM"))
#: Open3D's default ``depth_trunc`` (m) of ``RGBDImage.create_from_color_and_depth``.
_OPEN3D_DEPTH_TRUNC = 3.0
#: Share of invalid pixels, with the depth ending just below 3 m, that betrays Open3D's default truncation.
_TRUNCATED_INVALID_SHARE = 0.2


class DepthScaleWarning(UserWarning):
    """Depth that is likely in the wrong units or has lost its range: an implausible median depth, few
    valid pixels, an 8-bit image, or an Open3D ``RGBDImage`` truncated at 3 m. With ``strict=True``
    the same finding is a ``ValueError``."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera intrinsics.

    A pixel ``(u, v)`` (column, row; integer coordinates at pixel centres, as Open3D's
    ``create_from_rgbd_image``) with depth ``z`` back-projects to
    ``((u - cx) z / fx, (v - cy) z / fy, z)``.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self):
        for name in ("width", "height"):
            object.__setattr__(self, name, positive_integer(getattr(self, name), f"intrinsics {name}"))
        for name in ("fx", "fy", "cx", "cy"):
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_, str, bytes)):
                raise TypeError(f"intrinsics {name} must be a number, got {value!r}")
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise TypeError(f"intrinsics {name} must be a number, got {value!r}") from None
            if not math.isfinite(value):
                raise ValueError(f"intrinsics {name} must be finite, got {value}")
            if abs(value) > MAX_INTRINSIC:
                raise ValueError(f"intrinsics {name} must be at most {MAX_INTRINSIC:g} pixels in magnitude, got {value}")
            object.__setattr__(self, name, value)
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")

    @classmethod
    def primesense(cls) -> "Intrinsics":
        """Open3D's ``PinholeCameraIntrinsicParameters.PrimeSenseDefault``: 640×480, f = 525, c = (319.5, 239.5)."""
        from ._cameras import CAMERA_TABLE

        return cls(*CAMERA_TABLE["primesense"][0])

    @classmethod
    def from_open3d(cls, intrinsic) -> "Intrinsics":
        """From an ``open3d.camera.PinholeCameraIntrinsic``."""
        fx, fy = intrinsic.get_focal_length()
        cx, cy = intrinsic.get_principal_point()
        return cls(intrinsic.width, intrinsic.height, fx, fy, cx, cy)

    def to_open3d(self):
        """As an ``open3d.camera.PinholeCameraIntrinsic``."""
        import open3d as o3d

        return o3d.camera.PinholeCameraIntrinsic(self.width, self.height, self.fx, self.fy, self.cx, self.cy)

    @property
    def matrix(self) -> np.ndarray:
        """The 3×3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict:
        return {"width": self.width, "height": self.height, "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy}


def read_json_object(path, what: str) -> dict:
    """The JSON object in a file; ``ValueError`` naming ``what`` and the file if it is unreadable or not an object."""
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except OSError as e:
        raise ValueError(f"cannot read {what} {os.fspath(path)!r}: {e.strerror or e}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{what} {os.fspath(path)!r} is not valid JSON: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{what} {os.fspath(path)!r} must hold a JSON object")
    return data


def read_intrinsics(path_or_dict) -> Intrinsics:
    """Read intrinsics from a JSON file or a dict.

    Accepted layouts:

    * flat ``{"width", "height", "fx", "fy", "cx", "cy"}`` (the layout of ``index.json`` files);
    * Open3D's ``{"width", "height", "intrinsic_matrix": [9 numbers, column-major]}``, written by
      ``open3d.io.write_pinhole_camera_intrinsic``;
    * Open3D's ``PinholeCameraParameters`` (``{"class_name", "extrinsic", "intrinsic": {...}}``,
      written by ``open3d.io.write_pinhole_camera_parameters``): its ``intrinsic``;
    * ROS ``CameraInfo``: ``{"width", "height", "K" or "k": [9 numbers, row-major]}``.

    Other keys (``depth_scale``, distortion) are ignored.
    """
    if isinstance(path_or_dict, dict):
        return _parse_intrinsics(path_or_dict, "intrinsics dict")
    source = os.fspath(path_or_dict)
    return _parse_intrinsics(read_json_object(source, "intrinsics file"), source)


def _parse_intrinsics(data: dict, source: str) -> Intrinsics:
    """:func:`read_intrinsics` of a loaded JSON object; ``source`` names it in errors."""
    if isinstance(data.get("intrinsic"), dict):
        data = data["intrinsic"]
    try:
        if "intrinsic_matrix" in data:
            return _from_matrix(data["intrinsic_matrix"], data["width"], data["height"], f"{source}: intrinsic_matrix",
                                column_major=True)
        for key in ("K", "k"):
            if key in data:
                return _from_matrix(data[key], data["width"], data["height"], f"{source}: {key}")
        return Intrinsics(*(data[key] for key in ("width", "height", "fx", "fy", "cx", "cy")))
    except KeyError as e:
        raise ValueError(f"{source}: missing intrinsics field {e.args[0]!r}") from None


def _from_matrix(k, width, height, name: str, column_major: bool = False) -> Intrinsics:
    """Intrinsics from a camera matrix K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (3×3 or 9 numbers)."""
    order = "column-major" if column_major else "row-major"
    try:
        k = np.asarray(k, dtype=float).reshape(3, 3)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 9 numbers ({order}) or 3×3, got {k!r}") from None
    if column_major:
        k = k.T
    if k[0, 1] != 0 or k[1, 0] != 0 or (k[2] != (0.0, 0.0, 1.0)).any():
        raise ValueError(f"{name} must be a pinhole camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] "
                         f"({order}, no skew), got {k.tolist()}")
    return Intrinsics(width, height, k[0, 0], k[1, 1], k[0, 2], k[1, 2])


def read_image(path) -> np.ndarray:
    """Read a colour or depth image into a numpy array, keeping its bit depth (16-bit PNG stays uint16)."""
    from PIL import Image, UnidentifiedImageError

    path = os.fspath(path)
    try:
        with Image.open(path) as image:
            image.load()
            if image.mode in ("I;16", "I;16B", "I;16L"):
                return np.array(image, dtype=np.uint16)
            if image.mode == "I":
                return np.array(image).astype(np.int64).clip(0, 65535).astype(np.uint16)
            if image.mode not in ("L", "RGB", "F"):
                image = image.convert("RGB")
            return np.array(image)
    except FileNotFoundError:
        raise ValueError(f"image file not found: {path!r}") from None
    except (UnidentifiedImageError, OSError, SyntaxError) as e:
        raise ValueError(f"cannot read image {path!r}: {e}") from None


def _as_array(value, name: str) -> np.ndarray:
    try:
        return np.asarray(value)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name} must be an array, got {type(value).__name__} ({e})") from None


def _check_size(shape: tuple, name: str) -> None:
    """Refuse an empty image or one of more than MAX_PIXELS pixels, before anything is allocated for it."""
    h, w = (int(shape[0]), int(shape[1])) if len(shape) >= 2 else (0, 0)
    if h == 0 or w == 0:
        raise ValueError(f"{name} is empty (shape {tuple(shape)})")
    if h * w > MAX_PIXELS:
        raise ValueError(f"{name} is {w}×{h} = {h * w} pixels; at most {MAX_PIXELS} (2**28) are supported")


def _colour_to_uint8(color) -> np.ndarray:
    color = _as_array(color, "colour")
    if color.ndim == 2:
        color = np.repeat(color[:, :, None], 3, axis=2)
    if color.ndim != 3 or color.shape[2] not in (3, 4):
        raise ValueError(f"colour must be H×W, H×W×3 or H×W×4, got shape {color.shape}")
    _check_size(color.shape, "colour")
    color = color[:, :, :3]
    if color.dtype == np.uint8:
        return np.ascontiguousarray(color)
    if color.dtype == np.uint16:
        return np.ascontiguousarray((color >> 8).astype(np.uint8))
    if np.issubdtype(color.dtype, np.floating):
        if not np.isfinite(color).all():
            raise ValueError("colour contains NaN or infinite values")
        if color.min() < 0 or color.max() > 1:
            raise ValueError("floating-point colour must lie in [0, 1]")
        return np.ascontiguousarray(np.round(color * 255).astype(np.uint8))
    raise TypeError(f"colour must be uint8, uint16 or float in [0, 1], got dtype {color.dtype}")


def _depth_to_metres(depth, depth_scale) -> tuple[np.ndarray, float]:
    """(H, W) float32 metres, NaN where invalid (zero, NaN, ±inf, below MIN_DEPTH_M or beyond float32), and the scale used."""
    depth = _as_array(depth, "depth")
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[:, :, 0]
    if depth.ndim != 2:
        raise ValueError(f"depth must be H×W, got shape {depth.shape}")
    if depth.dtype == bool or not (np.issubdtype(depth.dtype, np.integer) or np.issubdtype(depth.dtype, np.floating)):
        raise TypeError(f"depth must be an integer or floating-point array, got dtype {depth.dtype}")
    _check_size(depth.shape, "depth")
    if depth_scale is None:
        depth_scale = 1000.0 if np.issubdtype(depth.dtype, np.integer) else 1.0
    depth_scale = positive_number(depth_scale, "depth_scale")
    finite = np.isfinite(depth)
    if (depth[finite] < 0).any():
        raise ValueError("depth contains negative values")
    with np.errstate(over="ignore", under="ignore"):
        # Division in float64 first: a large raw depth over a small scale can be in range as metres.
        metres = (depth.astype(np.float64) / depth_scale).astype(np.float32)
    metres[~np.isfinite(metres) | (metres < MIN_DEPTH_M)] = np.nan
    return metres, depth_scale


def _report(message: str, strict: bool) -> None:
    """A :class:`DepthScaleWarning`, or a ``ValueError`` if ``strict``."""
    if strict:
        raise ValueError(message)
    # point the warning at the first caller outside the package
    frame, level, package = sys._getframe(), 1, os.path.dirname(__file__)
    while frame.f_back is not None and frame.f_code.co_filename.startswith(package):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, DepthScaleWarning, stacklevel=level)


def _check_plausible(metres: np.ndarray, dtype: np.dtype, depth_scale: float, strict: bool, source: str) -> None:
    """Report depth implausible for an indoor sensor: 8-bit, a median valid depth outside
    :data:`PLAUSIBLE_MEDIAN_DEPTH_M`, or fewer than :data:`MIN_VALID_SHARE` valid pixels."""
    if dtype == np.uint8 or dtype == np.int8:
        _report(f"{source} is 8-bit: depth must be 16-bit or float; an 8-bit PNG has lost its range "
                "(save depth as a 16-bit PNG)", strict)
        return
    valid = np.isfinite(metres)
    share = valid.mean()
    median = float(np.median(metres[valid]))
    low, high = PLAUSIBLE_MEDIAN_DEPTH_M
    if not low <= median <= high:
        raw = median * depth_scale
        fits = [f"{scale:g} ({who}; median {raw / scale:.2g} m)" for scale, who in _KNOWN_SCALES
                if scale != depth_scale and low <= raw / scale <= high]
        cause = f"is the depth scale {' or '.join(fits)}?" if fits else "is this a depth image?"
        _report(f"{source}: median valid depth {median:.4g} m with depth scale {depth_scale:g} (raw units per metre) "
                f"is implausible for an indoor sensor ({low:g}-{high:g} m): {cause} "
                "pass the right scale (--depth-scale N, or depth_scale=N)", strict)
    elif share < MIN_VALID_SHARE:
        _report(f"{source}: only {share:.1%} of the pixels have valid depth (at least {MIN_VALID_SHARE:.0%} expected): "
                "is it the frame's depth image, registered to the colour image and not truncated?", strict)


@dataclass(eq=False)
class Frame:
    """An organized RGB-D frame.

    Attributes
    ----------
    xyz : (H, W, 3) float32
        Camera-frame points in metres (x right, y down, z forward); NaN where the depth is invalid.
        A point given with a non-finite coordinate or a depth below :data:`MIN_DEPTH_M` (zero,
        behind the camera) is stored as NaN: such pixels have no point.
    color : (H, W, 3) uint8
        RGB colour of every pixel.
    intrinsics : Intrinsics
        The pinhole camera that produced ``xyz``.
    source : dict
        What it was made from, as far as known: ``depth_scale`` (the raw depth units per metre it
        was divided by) and ``color``/``depth`` (absolute paths of the image files). Empty for a
        frame built from points.
    """

    xyz: np.ndarray
    color: np.ndarray
    intrinsics: Intrinsics
    source: dict = field(default_factory=dict)

    def __post_init__(self):
        xyz, color = self.xyz, self.color
        if not isinstance(self.intrinsics, Intrinsics):
            raise TypeError(f"intrinsics must be an Intrinsics, got {type(self.intrinsics).__name__}")
        if not isinstance(xyz, np.ndarray) or xyz.dtype != np.float32 or xyz.ndim != 3 or xyz.shape[2] != 3:
            raise TypeError("xyz must be an H×W×3 float32 array")
        if not isinstance(color, np.ndarray) or color.dtype != np.uint8 or color.shape != xyz.shape:
            raise TypeError(f"color must be a uint8 array of shape {xyz.shape}")
        if xyz.shape[:2] != (self.intrinsics.height, self.intrinsics.width):
            raise ValueError(
                f"frame is {xyz.shape[1]}×{xyz.shape[0]} but the intrinsics are "
                f"{self.intrinsics.width}×{self.intrinsics.height}"
            )
        _check_size(xyz.shape, "frame")
        xyz = np.ascontiguousarray(xyz)
        with np.errstate(invalid="ignore"):
            invalid = ~(np.isfinite(xyz).all(axis=2) & (xyz[:, :, 2] >= MIN_DEPTH_M))
        if invalid.any() and not np.isnan(xyz[invalid]).all():
            xyz = xyz.copy()  # the caller's array is left as it was
            xyz[invalid] = np.nan
        self.xyz = xyz
        self.color = np.ascontiguousarray(color)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W)."""
        return self.xyz.shape[:2]

    @property
    def depth(self) -> np.ndarray:
        """(H, W) float32 depth in metres, NaN where invalid."""
        return self.xyz[:, :, 2]

    @property
    def valid(self) -> np.ndarray:
        """(H, W) bool: pixels with a valid point (finite coordinates, depth >= MIN_DEPTH_M)."""
        return np.isfinite(self.xyz[:, :, 2])

    # -- constructors ------------------------------------------------------------------------------

    @classmethod
    def from_arrays(cls, color, depth, intrinsics=None, depth_scale: float | None = None, *,
                    strict: bool = False) -> "Frame":
        """Build a frame from colour and depth arrays.

        Parameters
        ----------
        color : (H, W, 3) uint8, (H, W, 4), (H, W) grey, uint16 or float in [0, 1]
        depth : (H, W) integer or float array
            Zero, NaN, infinite values and depth below :data:`MIN_DEPTH_M` (after ``depth_scale``)
            are invalid depth; negative values are refused.
        intrinsics : Intrinsics, optional
            Or an Open3D intrinsic, a dict or JSON path (:func:`read_intrinsics`), or a 3×3 camera
            matrix K (numpy array or nested list; the size is the images'). Defaults to
            :meth:`Intrinsics.primesense` (640×480 only).
        depth_scale : float, optional
            Raw units per metre: ``depth_metres = depth / depth_scale``, for integer and floating-point
            depth alike. Defaults to 1000 (millimetres: NYU, Kinect, RealSense) for integer depth and
            1 for floating-point depth, which is then metres. TUM uses 5000.
        strict : bool
            Refuse implausible depth (``ValueError``) instead of warning.

        Warns
        -----
        DepthScaleWarning
            8-bit depth, a median valid depth outside :data:`PLAUSIBLE_MEDIAN_DEPTH_M` (likely a
            wrong ``depth_scale``), or fewer than :data:`MIN_VALID_SHARE` valid pixels.

        Raises
        ------
        TypeError
            Arrays of an unusable dtype, a non-numeric ``depth_scale`` or intrinsics of an unusable type.
        ValueError
            Empty images or more than :data:`MAX_PIXELS` pixels, shapes that do not match each other or
            the intrinsics, negative depth, a non-positive ``depth_scale``, no valid pixel at all, or
            (``strict``) implausible depth. docs/robustness.md lists every case.
        """
        return cls._build(color, depth, intrinsics, depth_scale, strict, "depth")

    @classmethod
    def _build(cls, color, depth, intrinsics, depth_scale, strict: bool, source: str) -> "Frame":
        """:meth:`from_arrays`, naming the depth ``source`` in reports of implausible depth."""
        depth = _as_array(depth, "depth")
        depth_m, depth_scale = _depth_to_metres(depth, depth_scale)
        color8 = _colour_to_uint8(color)
        if color8.shape[:2] != depth_m.shape:
            raise ValueError(f"colour is {color8.shape[1]}×{color8.shape[0]} but depth is {depth_m.shape[1]}×{depth_m.shape[0]}: "
                             "depth must be registered to colour (one depth per colour pixel, as RealSense's "
                             "rs.align or Azure Kinect's depth_image_to_color_camera give)")
        if intrinsics is None:
            intrinsics = Intrinsics.primesense()
            if depth_m.shape != (intrinsics.height, intrinsics.width):
                raise ValueError(
                    f"no intrinsics given and the frame is {depth_m.shape[1]}×{depth_m.shape[0]}; the default "
                    "(Open3D's PrimeSense) is 640×480: pass the camera's intrinsics"
                )
        elif not isinstance(intrinsics, Intrinsics):
            intrinsics = _intrinsics_from_any(intrinsics, depth_m.shape)
        if depth_m.shape != (intrinsics.height, intrinsics.width):
            raise ValueError(
                f"depth is {depth_m.shape[1]}×{depth_m.shape[0]} but the intrinsics are {intrinsics.width}×{intrinsics.height}"
            )
        frame = cls(backproject(depth_m, intrinsics), color8, intrinsics, {"depth_scale": float(depth_scale)})
        if not frame.valid.any():
            raise ValueError(f"depth has no valid pixel (all zero, NaN, infinite or below {MIN_DEPTH_M:g} m, "
                             "or back-projected beyond float32 by the intrinsics)")
        _check_plausible(frame.depth, depth.dtype, depth_scale, strict, source)
        return frame

    @classmethod
    def from_files(cls, color_path, depth_path, intrinsics=None, depth_scale: float | None = None, *,
                   strict: bool = False) -> "Frame":
        """Read a colour image (8-bit) and a depth image (16-bit PNG, raw units) from disk.

        ``intrinsics``, ``depth_scale`` and ``strict`` as :meth:`from_arrays`; warnings and errors
        about implausible depth name the depth file.
        """
        color, depth = read_image(color_path), read_image(depth_path)
        source = f"depth image {os.fspath(depth_path)!r}"
        if depth.ndim == 3:
            raise ValueError(f"{source} has {depth.shape[2]} channels; expected a single-channel image")
        frame = cls._build(color, depth, intrinsics, depth_scale, strict, source)
        frame.source.update(color=os.path.abspath(color_path), depth=os.path.abspath(depth_path))
        return frame

    @classmethod
    def from_open3d(cls, rgbd, intrinsics=None, depth_scale: float | None = None, *, strict: bool = False) -> "Frame":
        """From an ``open3d.geometry.RGBDImage`` or an ``open3d.t.geometry.RGBDImage``.

        A legacy ``RGBDImage`` already holds depth in metres (Open3D divided by its ``depth_scale``
        and zeroed everything beyond ``depth_trunc``, 3 m by default: create it with
        ``depth_trunc=float('inf')`` to keep far pixels, and ``convert_rgb_to_intensity=False`` to
        keep colour, or use :meth:`from_files`); one that looks made with those defaults is a
        :class:`DepthScaleWarning` (``ValueError`` if ``strict``). A tensor ``RGBDImage`` holds raw
        depth, divided by ``depth_scale`` (default 1000 for integer depth, 1 for float depth, as
        :meth:`from_arrays`). ``intrinsics`` defaults to Open3D's PrimeSense camera (640×480,
        f = 525, c = (319.5, 239.5)).
        """
        import open3d as o3d

        if isinstance(rgbd, o3d.geometry.RGBDImage):
            color, depth = np.asarray(rgbd.color), np.asarray(rgbd.depth)
            _check_open3d_defaults(color, depth, strict)
        elif isinstance(rgbd, o3d.t.geometry.RGBDImage):
            color = rgbd.color.as_tensor().cpu().numpy()
            depth = rgbd.depth.as_tensor().cpu().numpy()
        else:
            raise TypeError(f"expected an open3d RGBDImage, got {type(rgbd).__name__}")
        if color.ndim < 2 or depth.ndim < 2 or color.size == 0 or depth.size == 0:
            raise ValueError("the RGBDImage is empty")
        return cls.from_arrays(color, depth, intrinsics, depth_scale, strict=strict)

    def reduced(self, factor: int) -> "Frame":
        """The frame at 1/``factor`` resolution: every ``factor``-th point (depth is never averaged
        across discontinuities), the colour averaged over each ``factor``×``factor`` block, and
        intrinsics scaled so that reduced pixel (u, v) is full pixel (factor·u, factor·v)."""
        import cv2

        factor = positive_integer(factor, "factor")
        if factor == 1:
            return self
        h, w = self.shape
        hh, ww = -(-h // factor), -(-w // factor)
        padded = np.pad(self.color, ((0, hh * factor - h), (0, ww * factor - w), (0, 0)), mode="edge")
        color = cv2.resize(padded, (ww, hh), interpolation=cv2.INTER_AREA)
        k = self.intrinsics
        intrinsics = Intrinsics(ww, hh, k.fx / factor, k.fy / factor, k.cx / factor, k.cy / factor)
        return Frame(np.ascontiguousarray(self.xyz[::factor, ::factor]), color, intrinsics, dict(self.source))

    def to_open3d_point_cloud(self, mask: np.ndarray | None = None):
        """The valid points (optionally only where ``mask``) as an ``open3d.geometry.PointCloud``, in row-major pixel order."""
        import open3d as o3d

        if mask is not None:
            mask = np.asarray(mask)
            if mask.dtype != bool or mask.shape != self.shape:
                raise ValueError(f"mask must be a bool array of shape {self.shape}, got {mask.dtype} {mask.shape}")
        keep = self.valid if mask is None else (self.valid & mask)
        cloud = o3d.geometry.PointCloud()
        cloud.points = o3d.utility.Vector3dVector(self.xyz[keep].astype(np.float64))
        cloud.colors = o3d.utility.Vector3dVector(self.color[keep].astype(np.float64) / 255.0)
        return cloud


def reduction_factor(shape: tuple[int, int], max_pixels: int) -> int:
    """Smallest integer k such that the k-fold reduced image has at most ``max_pixels`` pixels."""
    h, w = shape
    k = max(1, int(math.floor(math.sqrt(h * w / max_pixels))))
    while math.ceil(h / k) * math.ceil(w / k) > max_pixels:
        k += 1
    return k


def upsample(image: np.ndarray, k: int, shape: tuple[int, int]) -> np.ndarray:
    """Nearest-neighbour k-fold enlargement of an image reduced by :func:`reduction_factor`, cropped to ``shape``."""
    if k == 1:
        return image
    return np.repeat(np.repeat(image, k, axis=0), k, axis=1)[: shape[0], : shape[1]]


def backproject(depth_m: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """H×W depth in metres (NaN invalid) → H×W×3 float32 points, NaN where invalid."""
    h, w = depth_m.shape
    u = (np.arange(w, dtype=np.float32) - np.float32(intrinsics.cx)) / np.float32(intrinsics.fx)
    v = (np.arange(h, dtype=np.float32) - np.float32(intrinsics.cy)) / np.float32(intrinsics.fy)
    xyz = np.empty((h, w, 3), dtype=np.float32)
    with np.errstate(over="ignore", invalid="ignore"):  # overflowing points become invalid in Frame
        xyz[:, :, 0] = depth_m * u[None, :]
        xyz[:, :, 1] = depth_m * v[:, None]
    xyz[:, :, 2] = depth_m
    return xyz


def _check_open3d_defaults(color: np.ndarray, depth: np.ndarray, strict: bool) -> None:
    """Report a legacy RGBDImage made with ``create_from_color_and_depth``'s defaults: grey intensity
    colour, and depth truncated at 3 m (the largest valid depth within 1 % below 3 m and at least
    :data:`_TRUNCATED_INVALID_SHARE` of the pixels invalid)."""
    found, fixes = [], []
    if color.ndim == 2 and np.issubdtype(color.dtype, np.floating):
        found.append("its colour is grey intensity")
        fixes.append("convert_rgb_to_intensity=False")
    if np.issubdtype(depth.dtype, np.floating) and depth.size:
        valid = np.isfinite(depth) & (depth >= MIN_DEPTH_M)
        invalid_share = 1 - valid.mean()
        if valid.any() and invalid_share >= _TRUNCATED_INVALID_SHARE \
                and 0.99 * _OPEN3D_DEPTH_TRUNC <= depth[valid].max() <= _OPEN3D_DEPTH_TRUNC:
            found.append(f"its depth ends at {_OPEN3D_DEPTH_TRUNC:g} m with {invalid_share:.0%} of the pixels invalid "
                         "(the default depth_trunc)")
            fixes.append("depth_trunc=float('inf')")
    if found:
        _report(f"the Open3D RGBDImage looks made with create_from_color_and_depth's defaults: {' and '.join(found)}; "
                f"create it with {', '.join(fixes)}", strict)


def _is_3x3(value) -> bool:
    try:
        return np.shape(value) == (3, 3)
    except ValueError:  # ragged nested lists
        return False


def _intrinsics_from_any(intrinsics, shape: tuple[int, int] | None = None) -> Intrinsics:
    """:class:`Intrinsics` from what the user has; a bare 3×3 K takes its size from ``shape`` (H, W)."""
    if isinstance(intrinsics, Intrinsics):
        return intrinsics
    if isinstance(intrinsics, dict) or isinstance(intrinsics, (str, os.PathLike)):
        return read_intrinsics(intrinsics)
    if hasattr(intrinsics, "get_focal_length") and hasattr(intrinsics, "get_principal_point"):
        return Intrinsics.from_open3d(intrinsics)
    if isinstance(intrinsics, (np.ndarray, list, tuple)) and _is_3x3(intrinsics):
        if shape is None:
            raise ValueError("a bare 3×3 camera matrix K has no image size: pass Intrinsics(width, height, fx, fy, cx, cy) "
                             "or a dict with width, height and K")
        return _from_matrix(intrinsics, shape[1], shape[0], "camera matrix K")
    raise TypeError(f"cannot use {type(intrinsics).__name__} as intrinsics")


def as_frame(data, intrinsics=None, depth_scale: float | None = None, *, strict: bool = False) -> Frame:
    """Turn what the user has into a :class:`Frame`.

    ``data`` is a :class:`Frame`, an Open3D ``RGBDImage`` (legacy or tensor), or a ``(color, depth)``
    pair of arrays or of image paths. Anything else is a ``TypeError``; bad arrays, files or
    intrinsics raise as in :meth:`Frame.from_arrays` (docs/robustness.md lists every case), and
    implausible depth is a :class:`DepthScaleWarning`, or a ``ValueError`` if ``strict``.
    """
    if isinstance(data, Frame):
        return data
    if isinstance(data, (tuple, list)) and len(data) == 2:
        color, depth = data
        if isinstance(color, (str, os.PathLike)) and isinstance(depth, (str, os.PathLike)):
            return Frame.from_files(color, depth, intrinsics, depth_scale, strict=strict)
        return Frame.from_arrays(color, depth, intrinsics, depth_scale, strict=strict)
    type_name = type(data).__module__ + "." + type(data).__name__
    if type_name.startswith("open3d"):
        return Frame.from_open3d(data, intrinsics, depth_scale, strict=strict)
    raise TypeError(
        f"cannot segment a {type(data).__name__}: pass an open3d RGBDImage, a (color, depth) pair or a scenecut3d.Frame"
    )
