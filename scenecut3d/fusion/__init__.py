"""One fused 3-D map of object instances and planar surfaces, with ids that hold across frames.

:func:`fuse` (or :class:`InstanceMap` frame by frame, for live use) segments every posed RGB-D
frame, integrates it into an Open3D ``VoxelBlockGrid`` (TSDF + colour) whose voxels also vote for
an instance, and associates each frame's segments with the map's instances by their overlap with
the map seen from that frame (and, for planes, their plane equations); instances are born,
merged when frames show two of them as one surface, and typed plane/object by vote.
:meth:`InstanceMap.export` writes the labelled mesh, a GLB scene, ``instances.json`` and every
frame's labels in the map's ids. ``scenecut3d fuse SEQUENCE -o OUT`` does it for a posed dataset.
"""

from ._config import FusionConfig
from ._map import InstanceMap, fuse
from ._outputs import Instance, build_scene, render, write_map

__all__ = ["fuse", "InstanceMap", "FusionConfig", "Instance", "write_map", "build_scene", "render"]
