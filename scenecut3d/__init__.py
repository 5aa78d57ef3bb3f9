"""scenecut3d: joint object-instance and planar-surface segmentation of organized RGB-D frames.

A re-implementation of SceneCut (Pham, Do, Sünderhauf, Reid, ICRA 2018) with a PCL core.

The public names are loaded on first use (PEP 562): ``import scenecut3d`` imports neither numpy nor
the pipeline's libraries (higra, OpenCV, SciPy, ONNX Runtime); ``scenecut3d.SceneCut`` or
``from scenecut3d import SceneCut`` imports what that name needs.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time __getattr__ imports these on first use
    from .config import SceneCutConfig
    from .frame import DepthScaleWarning, Frame, Intrinsics, as_frame
    from .fusion import InstanceMap, fuse
    from .pipeline import SceneCut, segment_pointcloud
    from .segmentation import Segment, Segmentation

try:
    __version__ = version("scenecut3d")
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"
__all__ = ["segment_pointcloud", "SceneCut", "SceneCutConfig", "Segmentation", "Segment", "Frame", "Intrinsics", "as_frame",
           "DepthScaleWarning", "fuse", "InstanceMap"]

# public name -> the submodule that defines it
_LAZY = {
    "SceneCutConfig": "config",
    "DepthScaleWarning": "frame", "Frame": "frame", "Intrinsics": "frame", "as_frame": "frame",
    "SceneCut": "pipeline", "segment_pointcloud": "pipeline",
    "Segment": "segmentation", "Segmentation": "segmentation",
    "fuse": "fusion", "InstanceMap": "fusion",
}


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is not None:
        value = getattr(importlib.import_module(f".{module}", __name__), name)
        globals()[name] = value  # once: later lookups do not come here
        return value
    if not name.startswith("__"):
        # a submodule, as ``scenecut3d.pipeline`` after a bare ``import scenecut3d`` (the eager imports gave these)
        try:
            return importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as e:
            if e.name != f"{__name__}.{name}":
                raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
