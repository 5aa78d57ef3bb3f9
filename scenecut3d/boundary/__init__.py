"""Boundary stage: a per-pixel boundary probability with orientations, from one frame.

Every detector is a callable ``detector(frame, normals) -> BoundaryMap``; the hierarchy stage
only reads the :class:`BoundaryMap`, so a learned model plugs in without other changes.
"""

from ._base import BoundaryDetector, BoundaryMap
from .geometric import GeometricBoundaryDetector

__all__ = ["BoundaryDetector", "BoundaryMap", "GeometricBoundaryDetector"]
