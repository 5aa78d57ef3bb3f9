"""scenecut3d: joint object-instance and planar-surface segmentation of organized RGB-D frames.

A re-implementation of SceneCut (Pham, Do, Sünderhauf, Reid, ICRA 2018) with a PCL core.
"""

from .config import SceneCutConfig
from .frame import Frame, Intrinsics, as_frame
from .pipeline import SceneCut, segment_pointcloud
from .segmentation import Segment, Segmentation

__version__ = "0.1.0"
__all__ = ["segment_pointcloud", "SceneCut", "SceneCutConfig", "Segmentation", "Segment", "Frame", "Intrinsics", "as_frame"]
