"""Boundary stage: a per-pixel boundary probability with orientations, from one frame.

Every detector is a callable ``detector(frame, normals) -> BoundaryMap``; the hierarchy stage
only reads the :class:`BoundaryMap`, so a learned model plugs in without other changes.
"""

from importlib import resources

from ._base import DEFAULT_OBJECTNESS_SCALE, BoundaryDetector, BoundaryMap
from .geometric import GeometricBoundaryDetector
from .onnx import OnnxBoundaryDetector

__all__ = ["BoundaryDetector", "BoundaryMap", "GeometricBoundaryDetector", "OnnxBoundaryDetector", "detector_from_config",
           "default_model_path", "DEFAULT_OBJECTNESS_SCALE"]


def default_model_path():
    """The project's own learned RGB-D boundary model, the default detector (``models/boundary_rgbd.onnx``)."""
    return resources.files(__package__).joinpath("models", "boundary_rgbd.onnx")


def detector_from_config(config) -> BoundaryDetector:
    """The detector ``config.boundary_model`` names: None → the shipped learned model, ``"geometric"``, or an ONNX path."""
    name = config.boundary_model
    if name == "geometric":
        return GeometricBoundaryDetector()
    path = default_model_path() if name is None else name
    return OnnxBoundaryDetector(path, fusion_weight=config.boundary_fusion_weight)
