"""Boundary stage: a per-pixel boundary probability with orientations, from one frame.

Every detector is a callable ``detector(frame, normals) -> BoundaryMap``; the hierarchy stage
only reads the :class:`BoundaryMap`, so a learned model plugs in without other changes.
"""

from ._base import BoundaryDetector, BoundaryMap
from .geometric import GeometricBoundaryDetector

__all__ = ["BoundaryDetector", "BoundaryMap", "GeometricBoundaryDetector", "OnnxBoundaryDetector", "detector_from_config"]


def __getattr__(name):
    # onnxruntime is optional: the ONNX detector's module is imported only when asked for.
    if name == "OnnxBoundaryDetector":
        from .onnx import OnnxBoundaryDetector

        return OnnxBoundaryDetector
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def detector_from_config(config) -> BoundaryDetector:
    """The detector ``config.boundary_model`` names: None → the default, ``"geometric"``, or an ONNX path."""
    name = config.boundary_model
    if name is None or name == "geometric":
        return GeometricBoundaryDetector()
    from .onnx import OnnxBoundaryDetector

    return OnnxBoundaryDetector(name, fusion_weight=config.boundary_fusion_weight)
