"""Input stage: one organized RGB-D frame, from Open3D, numpy arrays, image files or an organized
point cloud (a PCD file, an H×W×3 array of points, an Open3D point cloud).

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
from typing import NamedTuple

import numpy as np

from ._validate import MAX_PIXELS, positive_integer, positive_number

__all__ = ["Intrinsics", "Frame", "as_frame", "reduction_factor", "upsample", "read_intrinsics", "read_json_object", "read_image", "DepthScaleWarning",
           "MIN_DEPTH_M", "MAX_PIXELS", "PLAUSIBLE_MEDIAN_DEPTH_M", "MIN_VALID_SHARE", "PCDFile", "read_pcd",
           "fit_pinhole", "PinholeFit", "MAX_PINHOLE_RESIDUAL_PX"]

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
#: Largest RMS distance (pixels) between a cloud's pixels and its points projected through its pinhole
#: camera: beyond it the cloud is not one camera's image grid (a PCL or Open3D cloud made from depth
#: projects back to within ~1e-4 px).
MAX_PINHOLE_RESIDUAL_PX = 1.0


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


class PCDFile(NamedTuple):
    """A PCD file as PCL reads it (:func:`read_pcd`).

    Attributes
    ----------
    points : (H, W) structured array
        One named field per PCD field (``x``, ``y``, ``z``, ``rgb`` or ``rgba`` as packed ``uint32``
        or ``float32``, ``label``, …), in the file's types; an unorganized cloud is (1, N).
    origin : (3,) float64
        The VIEWPOINT translation: the sensor's position in the cloud's frame.
    orientation : (4,) float64
        The VIEWPOINT rotation as a quaternion (w, x, y, z).
    """

    points: np.ndarray
    origin: np.ndarray
    orientation: np.ndarray

    @property
    def organized(self) -> bool:
        """Whether the cloud has an image grid (height > 1)."""
        return self.points.shape[0] > 1


def read_pcd(path) -> PCDFile:
    """Read a PCD file (ascii, binary or binary_compressed; any fields) with PCL's ``PCDReader``.

    Padding fields (``_``) are left out. ``ValueError`` when the file is missing or PCL cannot read it.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> from scenecut3d.frame import read_pcd
    >>> path = os.path.join(tempfile.mkdtemp(), "two.pcd")
    >>> _ = open(path, "w").write("VERSION 0.7\\nFIELDS x y z label\\nSIZE 4 4 4 4\\nTYPE F F F U\\nCOUNT 1 1 1 1\\n"
    ...                          "WIDTH 2\\nHEIGHT 1\\nVIEWPOINT 0 0 0 1 0 0 0\\nPOINTS 2\\nDATA ascii\\n"
    ...                          "0.1 0.2 1.5 7\\nnan nan nan 0\\n")
    >>> cloud = read_pcd(path)
    >>> cloud.points.shape, cloud.points["label"].tolist(), cloud.organized
    ((1, 2), [[7, 0]], False)
    """
    from . import _pcd

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"PCD file not found: {path!r}")
    raw = _pcd.read_pcd(path)
    h, w, step = raw["height"], raw["width"], raw["point_step"]
    data = raw["data"]
    if h * w * step != data.size:
        raise ValueError(f"PCD file {path!r}: {data.size} bytes of points for {w}×{h} points of {step} bytes")
    order = ">" if raw["is_bigendian"] else "<"
    names, formats, offsets = [], [], []
    for name, offset, code, count in raw["fields"]:
        if name == "_" or name in names:
            continue
        if not code:
            raise ValueError(f"PCD file {path!r}: field {name!r} has a type numpy does not know")
        names.append(name)
        formats.append((order + code, (count,)) if count > 1 else order + code)
        offsets.append(offset)
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": max(step, 1)})
    points = data.view(dtype).reshape(h, w) if step else np.zeros((h, w), dtype)
    return PCDFile(points, np.array(raw["origin"][:3], dtype=np.float64), np.array(raw["orientation"], dtype=np.float64))


def _pcd_color(points: np.ndarray, source: str) -> np.ndarray:
    """(H, W, 3) uint8 colour of a PCD cloud: its packed ``rgb``/``rgba`` field (PCL's layout, 0x00RRGGBB in
    four bytes of either type) or separate ``r``, ``g``, ``b`` fields."""
    names = points.dtype.names
    for name in ("rgb", "rgba"):
        if name in names and points.dtype[name].itemsize == 4 and points.dtype[name].shape == ():
            packed = np.ascontiguousarray(points[name]).view(np.uint32)
            if points.dtype[name].byteorder == ">":
                packed = packed.byteswap()
            return np.stack([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255], axis=-1).astype(np.uint8)
    if all(c in names for c in "rgb"):
        return _colour_to_uint8(np.stack([points[c] for c in "rgb"], axis=-1))
    raise ValueError(f"{source} has no colour (fields {' '.join(names)}): scenecut3d needs PointXYZRGB or "
                     "PointXYZRGBA points (an rgb or rgba field)")


def _rotation(quaternion) -> np.ndarray:
    """3×3 rotation of a unit quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(quaternion, dtype=np.float64) / np.linalg.norm(quaternion)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


class PinholeFit(NamedTuple):
    """What :func:`fit_pinhole` finds: the camera and how far the points are from it, in pixels."""

    intrinsics: "Intrinsics"
    rms_px: float
    max_px: float


def all_finite(vectors: np.ndarray) -> np.ndarray:
    """(…) bool: which of the (…, 3) vectors (an image's pixels, rows of points) have three finite values.

    ``np.isfinite(vectors).all(axis=-1)``, which numpy reduces over the 3-long axis twenty times slower.
    """
    return np.isfinite(vectors[..., 0]) & np.isfinite(vectors[..., 1]) & np.isfinite(vectors[..., 2])


def _projection_ratios(xyz: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, ...]:
    """Column ``u``, row ``v``, ``x / z`` and ``y / z`` (float64) of every valid pixel."""
    v, u = np.nonzero(valid)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = xyz[:, :, 2].astype(np.float64)
        return u, v, (xyz[:, :, 0] / z)[valid], (xyz[:, :, 1] / z)[valid]


def _reprojection(ratios, fx, fy, cx, cy) -> tuple[float, float]:
    """RMS and largest distance (pixels) between each valid pixel and its point projected through the camera."""
    u, v, a, b = ratios
    squared = (fx * a + (cx - u)) ** 2 + (fy * b + (cy - v)) ** 2
    return float(np.sqrt(squared.mean())), float(np.sqrt(squared.max()))


def fit_pinhole(xyz: np.ndarray, valid: np.ndarray | None = None) -> PinholeFit:
    """The pinhole camera that best projects an organized cloud's points onto their pixels.

    Least squares on the valid pixels, each axis on its own: ``u = fx · x / z + cx`` over the
    columns ``u`` and ``v = fy · y / z + cy`` over the rows ``v``. The residual is the distance
    between each pixel and its projected point.

    Parameters
    ----------
    xyz : (H, W, 3) float array
        Points in the camera frame (x right, y down, z forward).
    valid : (H, W) bool, optional
        The pixels to use; by default those with finite points at ``z >= MIN_DEPTH_M``.

    Raises
    ------
    ValueError
        Fewer than two distinct valid columns or rows (nothing to fit), or points that do not
        grow with the pixel coordinates (x not to the right or y not down: named as such when
        the points fit a mirrored camera).

    Examples
    --------
    >>> from scenecut3d.frame import Intrinsics, backproject, fit_pinhole
    >>> import numpy as np
    >>> k = Intrinsics(64, 48, 52.5, 52.5, 31.5, 23.5)
    >>> fit = fit_pinhole(backproject(np.full((48, 64), 2.0, np.float32), k))
    >>> round(fit.intrinsics.fx, 3), round(fit.intrinsics.cy, 3), fit.rms_px < 1e-3
    (52.5, 23.5, True)
    """
    xyz = np.asarray(xyz)
    h, w = xyz.shape[:2]
    if valid is None:
        with np.errstate(invalid="ignore"):
            valid = all_finite(xyz) & (xyz[:, :, 2] >= MIN_DEPTH_M)
    ratios = _projection_ratios(xyz, valid)
    u, v, a, b = ratios
    params = []
    for pixel, ratio, axis, names in ((u, a, "columns", ("fx", "cx", "x", "right")),
                                      (v, b, "rows", ("fy", "cy", "y", "down"))):
        if len(pixel) < 2 or pixel.min() == pixel.max():
            raise ValueError(f"cannot recover the camera from the points: the valid points lie in {len(np.unique(pixel))} "
                             f"of the {axis}; pass intrinsics")
        dr, dp = ratio - ratio.mean(), pixel - pixel.mean()
        spread = float(dr @ dr)
        focal = float(dr @ dp) / spread if spread > 0 else 0.0
        if not focal > 0:
            misfit = float(np.sqrt(np.mean((dp - focal * dr) ** 2)))
            if misfit <= MAX_PINHOLE_RESIDUAL_PX:  # a mirrored axis, else no projection at all
                raise ValueError(f"the points' {names[2]}/z falls along the {axis} (fitted {names[0]} = {focal:.4g}): "
                                 f"the camera frame is x right, y down, z forward (PCL's and Open3D's); a cloud in "
                                 f"another convention (OpenGL's y up, z backward; ROS's x forward) must be rotated into it")
            raise ValueError(f"not a pinhole projection of its pixels: the points' {names[2]}/z does not follow the {axis} "
                             f"({misfit:.3g} px (RMS) from the best line); are the points stored in pixel order?")
        params += [focal, float(pixel.mean() - focal * ratio.mean())]
    fx, cx, fy, cy = params
    rms, largest = _reprojection(ratios, fx, fy, cx, cy)
    return PinholeFit(Intrinsics(w, h, fx, fy, cx, cy), rms, largest)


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
        was divided by) and ``color``/``depth`` (absolute paths of the image files). For a frame
        read from a cloud (:meth:`from_points`, :meth:`from_pcd`): ``cloud`` (the PCD file),
        ``intrinsics`` (``"fitted"`` to the points or ``"given"``), ``pinhole_rms_px`` and
        ``pinhole_max_px`` (how far, in pixels, the points project from their pixels through
        :attr:`intrinsics`) and ``viewpoint`` (a PCD VIEWPOINT the points were moved out of). Empty
        for a frame built directly.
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
            invalid = ~(all_finite(xyz) & (xyz[:, :, 2] >= MIN_DEPTH_M))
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
    def from_points(cls, xyz, color, intrinsics=None, depth_scale: float | None = None, *, strict: bool = False) -> "Frame":
        """Build a frame from an organized cloud: H×W×3 points and their H×W×3 colour.

        The depth of each pixel is its point's z. Without ``intrinsics`` the camera is recovered
        from the points (:func:`fit_pinhole`), and a cloud whose points are not a pinhole
        projection of their pixels is refused; given ``intrinsics`` are used as they are (their
        size must be the cloud's), and points far from them are a warning. Either way
        :attr:`source` records where the camera came from (``"intrinsics": "fitted"`` or
        ``"given"``) and the reprojection residual (``pinhole_rms_px``, ``pinhole_max_px``).

        Parameters
        ----------
        xyz : (H, W, 3) float array
            Points in the camera frame (x right, y down, z forward; metres unless ``depth_scale``
            says otherwise), row-major by pixel; NaN, infinite points and points at
            z < :data:`MIN_DEPTH_M` are invalid pixels.
        color : (H, W, 3) uint8, (H, W, 4), (H, W) grey, uint16 or float in [0, 1]
        intrinsics : optional
            As :meth:`from_arrays`.
        depth_scale : float, optional
            Coordinate units per metre (default 1: metres, PCL's and Open3D's unit).
        strict : bool
            Refuse implausible depth, and points far from the given ``intrinsics``, instead of warning.

        Raises
        ------
        TypeError
            Non-numeric points, colour of an unusable dtype.
        ValueError
            Shapes that are not H×W×3 or do not match, no valid point, or (without ``intrinsics``)
            points that are not a pinhole projection of their pixels (RMS residual above
            :data:`MAX_PINHOLE_RESIDUAL_PX`, named with its likely causes).

        Examples
        --------
        >>> from scenecut3d import Frame
        >>> from scenecut3d.synthetic import default_scene
        >>> scene = default_scene().frame()
        >>> frame = Frame.from_points(scene.xyz, scene.color)
        >>> round(frame.intrinsics.fx, 2), frame.source["intrinsics"], frame.source["pinhole_rms_px"] < 0.01
        (525.0, 'fitted', True)
        """
        return cls._from_cloud(xyz, color, intrinsics, depth_scale, strict, "the cloud", {})

    @classmethod
    def from_pcd(cls, path, intrinsics=None, depth_scale: float | None = None, *, strict: bool = False) -> "Frame":
        """Read an organized PCD file (PointXYZRGB or PointXYZRGBA; ascii, binary or binary_compressed)
        with PCL's reader.

        Pixel ``(v, u)`` is point ``v * width + u``, as PCL's grabbers write them: in the camera's
        optical frame (x right, y down, z forward, this package's camera frame), in metres, NaN
        where the sensor has no depth (``pcl::io::OpenNI2Grabber::convertToXYZRGBPointCloud``:
        ``z = depth · 0.001``, ``x = (u - cx) z / fx``, ``y = (v - cy) z / fy``). A VIEWPOINT other than
        the identity is the sensor's pose in the cloud's frame, and the points are moved into the
        sensor's frame first. The camera is recovered from the points unless ``intrinsics`` are
        given, as :meth:`from_points`; :attr:`source` also holds the file (``cloud``).

        Raises
        ------
        ValueError
            A missing or unreadable file, a cloud without colour, an unorganized cloud (height 1:
            the pipeline works on the image grid) and every case of :meth:`from_points`.
        """
        path = os.fspath(path)
        cloud = read_pcd(path)
        source = f"PCD file {path!r}"
        h, w = cloud.points.shape
        if not cloud.organized:
            raise ValueError(f"{source} is an unorganized cloud ({w} points, height 1): scenecut3d segments the image "
                             "grid of one camera frame, which an unorganized cloud has lost (as after a voxel filter, "
                             "a crop or a merge); use the organized cloud the sensor gave (height > 1)")
        names = cloud.points.dtype.names
        missing = [c for c in "xyz" if c not in names]
        if missing:
            raise ValueError(f"{source} has no {' '.join(missing)} field (fields {' '.join(names)})")
        xyz = np.stack([cloud.points[c] for c in "xyz"], axis=-1)
        if not np.issubdtype(xyz.dtype, np.floating):
            xyz = xyz.astype(np.float64)
        color = _pcd_color(cloud.points, source)
        meta = {"cloud": os.path.abspath(path)}
        rotation = _rotation(cloud.orientation)
        if cloud.origin.any() or not np.allclose(rotation, np.eye(3)):
            with np.errstate(invalid="ignore"):
                xyz = (xyz.astype(np.float64) - cloud.origin) @ rotation  # p_sensor = R^T (p - t)
            meta["viewpoint"] = {"origin": cloud.origin.tolist(), "orientation_wxyz": cloud.orientation.tolist()}
        return cls._from_cloud(xyz, color, intrinsics, depth_scale, strict, source, meta)

    @classmethod
    def _from_cloud(cls, xyz, color, intrinsics, depth_scale, strict: bool, source: str, meta: dict) -> "Frame":
        """:meth:`from_points`, naming the cloud ``source`` in errors and adding ``meta`` to :attr:`source`."""
        xyz = _as_array(xyz, "xyz")
        if xyz.ndim != 3 or xyz.shape[2] != 3:
            raise ValueError(f"{source}: points must be H×W×3 (an organized cloud), got shape {xyz.shape}")
        if xyz.dtype == bool or not (np.issubdtype(xyz.dtype, np.floating) or np.issubdtype(xyz.dtype, np.integer)):
            raise TypeError(f"{source}: points must be a floating-point array, got dtype {xyz.dtype}")
        _check_size(xyz.shape, source)
        color8 = _colour_to_uint8(color)
        if color8.shape[:2] != xyz.shape[:2]:
            raise ValueError(f"{source}: colour is {color8.shape[1]}×{color8.shape[0]} but the points are "
                             f"{xyz.shape[1]}×{xyz.shape[0]}")
        depth_scale = 1.0 if depth_scale is None else positive_number(depth_scale, "depth_scale")
        with np.errstate(over="ignore", invalid="ignore"):
            if depth_scale != 1 or xyz.dtype != np.float32:
                xyz = (xyz.astype(np.float64) / depth_scale).astype(np.float32)
            valid = all_finite(xyz) & (xyz[:, :, 2] >= MIN_DEPTH_M)
        if not valid.any():
            finite = all_finite(xyz)
            behind = finite.any() and np.median(xyz[finite][:, 2]) < 0
            raise ValueError(f"{source} has no valid point (every point NaN, infinite or at z < {MIN_DEPTH_M:g} m)"
                             + (": its points are behind the camera (z < 0); the camera frame is x right, y down, z "
                                "forward, and a cloud in OpenGL's convention (y up, z backward) must be flipped: "
                                "xyz * (1, -1, -1)" if behind else ""))
        h, w = valid.shape
        if intrinsics is None:
            try:
                fit = fit_pinhole(xyz, valid)
            except ValueError as e:
                raise ValueError(f"{source}: {e}") from None
            k = fit.intrinsics
            if not fit.rms_px <= MAX_PINHOLE_RESIDUAL_PX:
                raise ValueError(
                    f"{source} is not a pinhole projection of its pixels: through the best-fitting camera (fx {k.fx:.1f}, "
                    f"fy {k.fy:.1f}, cx {k.cx:.1f}, cy {k.cy:.1f}) its points land {fit.rms_px:.3g} px (RMS; largest "
                    f"{fit.max_px:.3g} px) from their pixels, at most {MAX_PINHOLE_RESIDUAL_PX:g} px allowed. Likely: a "
                    "cloud transformed out of the camera frame (into a map or robot frame), a lens-distortion model, "
                    "or points not stored in pixel order; pass the camera's intrinsics to use it anyway")
            intrinsics, how, rms, largest = k, "fitted", fit.rms_px, fit.max_px
        else:
            intrinsics = _intrinsics_from_any(intrinsics, (h, w))
            if (intrinsics.height, intrinsics.width) != (h, w):
                raise ValueError(f"{source} is {w}×{h} but the intrinsics are {intrinsics.width}×{intrinsics.height}")
            k = intrinsics
            rms, largest = _reprojection(_projection_ratios(xyz, valid), k.fx, k.fy, k.cx, k.cy)
            how = "given"
            if not rms <= MAX_PINHOLE_RESIDUAL_PX:
                message = (f"{source}: its points land {rms:.3g} px (RMS; largest {largest:.3g} px) from their pixels "
                           "through the given intrinsics: are they this camera's, and the points in its frame?")
                if strict:
                    raise ValueError(message)
                warnings.warn(message, UserWarning, stacklevel=3)
        frame = cls(xyz, color8, intrinsics, {"depth_scale": depth_scale, **meta, "intrinsics": how,
                                              "pinhole_rms_px": rms, "pinhole_max_px": largest})
        _check_plausible(frame.depth, np.dtype(np.float32), depth_scale, strict, source)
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

        An ``open3d.geometry.PointCloud`` or ``open3d.t.geometry.PointCloud`` must be organized:
        one point per pixel, row by row, NaN where invalid, with colours. Open3D keeps no width
        and height, so the ``intrinsics`` are required and give them (their width × height must
        be the number of points); the points are used as :meth:`from_points` uses them, and
        ``depth_scale`` is their units per metre (default 1).
        """
        import open3d as o3d

        if isinstance(rgbd, (o3d.geometry.PointCloud, o3d.t.geometry.PointCloud)):
            return cls._from_open3d_cloud(rgbd, intrinsics, depth_scale, strict)
        if isinstance(rgbd, o3d.geometry.RGBDImage):
            color, depth = np.asarray(rgbd.color), np.asarray(rgbd.depth)
            _check_open3d_defaults(color, depth, strict)
        elif isinstance(rgbd, o3d.t.geometry.RGBDImage):
            color = rgbd.color.as_tensor().cpu().numpy()
            depth = rgbd.depth.as_tensor().cpu().numpy()
        else:
            raise TypeError(f"expected an open3d RGBDImage or PointCloud, got {type(rgbd).__name__}")
        if color.ndim < 2 or depth.ndim < 2 or color.size == 0 or depth.size == 0:
            raise ValueError("the RGBDImage is empty")
        return cls.from_arrays(color, depth, intrinsics, depth_scale, strict=strict)

    @classmethod
    def _from_open3d_cloud(cls, cloud, intrinsics, depth_scale, strict: bool) -> "Frame":
        """:meth:`from_open3d` of an ``open3d.geometry.PointCloud`` or ``open3d.t.geometry.PointCloud``."""
        import open3d as o3d

        if isinstance(cloud, o3d.t.geometry.PointCloud):
            what = "open3d.t.geometry.PointCloud"
            positions = cloud.point.positions.cpu().numpy() if "positions" in cloud.point else np.zeros((0, 3))
            color = cloud.point.colors.cpu().numpy() if "colors" in cloud.point else None
        else:
            what = "open3d.geometry.PointCloud"
            positions = np.asarray(cloud.points)
            color = np.asarray(cloud.colors) if cloud.has_colors() else None
        n = len(positions)
        if intrinsics is None:
            raise ValueError(f"an {what} keeps no width and height, so its image grid is unknown: pass the intrinsics "
                             f"of the camera (width × height = its {n} points, stored row by row with NaN for invalid "
                             "pixels, as create_from_rgbd_image(..., project_valid_depth_only=False) gives them), or "
                             "read the organized PCD file with scenecut3d.Frame.from_pcd, which recovers the camera")
        intrinsics = _intrinsics_from_any(intrinsics)
        h, w = intrinsics.height, intrinsics.width
        if n != h * w:
            raise ValueError(f"the {what} has {n} points but the intrinsics are {w}×{h} = {h * w} pixels: an organized "
                             "cloud has one point per pixel (NaN where invalid); was it made with "
                             "project_valid_depth_only=True or read with remove_nan_points=True?")
        if color is None or len(color) != n:
            raise ValueError(f"the {what} has no colours: scenecut3d needs one colour per point")
        return cls._from_cloud(positions.reshape(h, w, 3), color.reshape(h, w, -1), intrinsics, depth_scale, strict,
                               f"the {what}", {})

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
        padded = self.color
        if (hh * factor, ww * factor) != (h, w):
            padded = np.pad(padded, ((0, hh * factor - h), (0, ww * factor - w), (0, 0)), mode="edge")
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


#: Element types OpenCV's nearest-neighbour resize copies as they are.
_CV_TYPES = (np.uint8, np.int8, np.uint16, np.int16, np.int32, np.float32, np.float64)


def upsample(image: np.ndarray, k: int, shape: tuple[int, int]) -> np.ndarray:
    """Nearest-neighbour k-fold enlargement of an image reduced by :func:`reduction_factor`, cropped to ``shape``."""
    if k == 1:
        return image
    h, w = image.shape[:2]
    if image.dtype in _CV_TYPES and (image.ndim == 2 or (image.ndim == 3 and image.shape[2] > 1)):
        # pixel (v, u) ← (v // k, u // k), as np.repeat along both axes; in C++ without the GIL, 5 times as fast
        import cv2

        return cv2.resize(image, (w * k, h * k), interpolation=cv2.INTER_NEAREST)[: shape[0], : shape[1]]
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

    ``data`` is a :class:`Frame`, an Open3D ``RGBDImage`` (legacy or tensor), a ``(color, depth)``
    pair of arrays or of image paths, the path of an organized ``.pcd`` file
    (:meth:`Frame.from_pcd`), an ``(xyz, color)`` pair of numpy arrays, H×W×3 floating-point points
    and an H×W×3 (or ×4) colour image, 8- or 16-bit or floating-point in [0, 1]
    (:meth:`Frame.from_points`; told from ``(color, depth)`` by the second array's channels: depth
    has one), or an organized Open3D ``PointCloud`` (legacy or
    tensor, with ``intrinsics``; :meth:`Frame.from_open3d`). Anything else is a ``TypeError``; bad
    arrays, files or intrinsics raise as in :meth:`Frame.from_arrays` (docs/robustness.md lists
    every case), and implausible depth is a :class:`DepthScaleWarning`, or a ``ValueError`` if ``strict``.
    """
    if isinstance(data, Frame):
        return data
    if isinstance(data, (str, os.PathLike)):
        if os.fspath(data).lower().endswith(".pcd"):
            return Frame.from_pcd(data, intrinsics, depth_scale, strict=strict)
        raise ValueError(f"cannot segment {os.fspath(data)!r}: a single file must be an organized .pcd cloud; "
                         "pass colour and depth images as a (color, depth) pair")
    if isinstance(data, (tuple, list)) and len(data) == 2:
        first, second = data
        if isinstance(first, (str, os.PathLike)) and isinstance(second, (str, os.PathLike)):
            return Frame.from_files(first, second, intrinsics, depth_scale, strict=strict)
        if _is_points_and_colour(first, second):
            return Frame.from_points(first, second, intrinsics, depth_scale, strict=strict)
        return Frame.from_arrays(first, second, intrinsics, depth_scale, strict=strict)
    type_name = type(data).__module__ + "." + type(data).__name__
    if type_name.startswith("open3d"):
        return Frame.from_open3d(data, intrinsics, depth_scale, strict=strict)
    raise TypeError(
        f"cannot segment a {type(data).__name__}: pass an open3d RGBDImage or organized PointCloud, a (color, depth) "
        "or (xyz, color) pair, a .pcd path or a scenecut3d.Frame"
    )


def _is_points_and_colour(first, second) -> bool:
    """Whether a pair is (xyz, color) rather than (color, depth): H×W×3 floating-point points and an
    H×W×3 or H×W×4 colour image (8- or 16-bit, or floating-point in [0, 1]). Depth has one
    channel, so no (color, depth) pair that :meth:`Frame.from_arrays` accepts is taken for one."""
    if not (isinstance(first, np.ndarray) and isinstance(second, np.ndarray)):
        return False
    if not (first.ndim == 3 and first.shape[2] == 3 and np.issubdtype(first.dtype, np.floating)
            and second.ndim == 3 and second.shape[2] in (3, 4) and second.shape[:2] == first.shape[:2]):
        return False
    if second.dtype in (np.uint8, np.uint16):
        return True
    return bool(np.issubdtype(second.dtype, np.floating) and second.size and 0 <= np.nanmin(second)
                and np.nanmax(second) <= 1)
