"""scenecut3d: joint object-instance and planar-surface segmentation of organized RGB-D frames.

A re-implementation of SceneCut (Pham, Do, Sünderhauf, Reid, ICRA 2018) with a PCL core.
"""

from importlib.metadata import PackageNotFoundError, version

from .config import SceneCutConfig
from .frame import DepthScaleWarning, Frame, Intrinsics, as_frame
from .pipeline import SceneCut, segment_pointcloud
from .segmentation import Segment, Segmentation

try:
    __version__ = version("scenecut3d")
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"
__all__ = ["segment_pointcloud", "SceneCut", "SceneCutConfig", "Segmentation", "Segment", "Frame", "Intrinsics", "as_frame",
           "DepthScaleWarning"]
