"""Argument checks shared by every module: each raises a TypeError (wrong kind) or a ValueError
(wrong value) that names the argument and what it got."""

from __future__ import annotations

import numbers
import operator

import numpy as np

#: Largest image the package accepts (2**28 pixels); the native core indexes pixels with int32.
MAX_PIXELS = 1 << 28


def boolean(value, name: str) -> bool:
    """``value`` as a bool; only ``True``/``False`` (and numpy's) are accepted."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def number(value, name: str, *, positive: bool = False, minimum: float | None = None,
           maximum: float | None = None) -> float:
    """``value`` as a finite float, optionally > 0 and within [``minimum``, ``maximum``]; bools are refused."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if positive and value <= 0:
        raise ValueError(f"{name} must be positive, got {value}")
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {value}")
    return value


def positive_number(value, name: str) -> float:
    """``value`` as a finite float > 0: a ``TypeError`` for a non-number, else a ``ValueError``
    ("must be a positive number")."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive number, got {value}")
    return value


def positive_integer(value, name: str) -> int:
    """``value`` as an int >= 1; anything else (0, a bool, 2.0, "2") is a ``ValueError`` ("must be a
    positive integer"), the size and count arguments' contract."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def integer(value, name: str, minimum: int | None = 0) -> int:
    """``value`` as an int (anything with ``__index__``), at least ``minimum``; bools are refused."""
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be an integer, got bool")
    try:
        value = operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}") from None
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return value


def image_shape(array: np.ndarray, name: str, channels: int | None, shape: tuple[int, int] | None = None) -> None:
    """Refuse an array that is not (H, W) (``channels`` None) or (H, W, channels), is larger than
    :data:`MAX_PIXELS`, or is not ``shape`` (the frame's (H, W)) when given."""
    expected = "(H, W)" if channels is None else f"(H, W, {channels})"
    ok = array.ndim == 2 if channels is None else array.ndim == 3 and array.shape[2] == channels
    if not ok:
        raise ValueError(f"{name} must have shape {expected}, got {array.shape}")
    if array.shape[0] * array.shape[1] > MAX_PIXELS:
        raise ValueError(f"{name} has {array.shape[0] * array.shape[1]} pixels; at most {MAX_PIXELS} (2**28) are supported")
    if shape is not None and tuple(array.shape[:2]) != tuple(shape):
        raise ValueError(f"{name} is {array.shape[1]}×{array.shape[0]} but xyz is {shape[1]}×{shape[0]}")


def float_image(value, name: str, channels: int | None = 3, shape: tuple[int, int] | None = None) -> np.ndarray:
    """``value`` as a C-contiguous float32 (H, W[, channels]) array; any real floating dtype is accepted."""
    if hasattr(value, "xyz") and hasattr(value, "intrinsics"):
        raise TypeError(f"{name} must be an array, got a Frame")
    array = np.asarray(value)
    if array.dtype == object or not np.issubdtype(array.dtype, np.floating):
        raise TypeError(f"{name} must be a floating-point array, got dtype {array.dtype}")
    image_shape(array, name, channels, shape)
    return np.ascontiguousarray(array, dtype=np.float32)


#: Largest deviation of a pose's rotation from orthonormal, and of its last row from (0, 0, 0, 1).
RIGID_TOLERANCE = 1e-4


def rigid_pose(value, name: str = "pose") -> np.ndarray:
    """``value`` as a (4, 4) float64 rigid transform, its rotation snapped to the nearest exact one.

    Poses read from text (a ``trajectory.log``'s few digits) are orthonormal to about 1e-6 only;
    anything further than :data:`RIGID_TOLERANCE` from a rotation and translation is refused.
    """
    try:
        matrix = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a 4×4 matrix of numbers, got {type(value).__name__}") from None
    if matrix.shape != (4, 4):
        raise ValueError(f"{name} must be a 4×4 matrix, got shape {matrix.shape}")
    if not np.isfinite(matrix).all():
        raise ValueError(f"{name} has NaN or infinite entries")
    if not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0], atol=RIGID_TOLERANCE):
        raise ValueError(f"{name} is not a rigid transform: its last row is {matrix[3].tolist()}, not [0, 0, 0, 1]")
    rotation = matrix[:3, :3]
    error = np.abs(rotation.T @ rotation - np.eye(3)).max()
    if error > RIGID_TOLERANCE or np.linalg.det(rotation) <= 0:
        raise ValueError(f"{name} is not a rigid transform: its rotation part is not orthonormal with determinant +1 "
                         f"(|RᵀR - I| = {error:.2g}, det {np.linalg.det(rotation):.3g}); scaled, sheared or mirrored "
                         "poses are refused (is it world-to-camera, or a projection matrix?)")
    u, _, vt = np.linalg.svd(rotation)
    matrix[:3, :3], matrix[3] = u @ vt, [0.0, 0.0, 0.0, 1.0]
    return matrix
