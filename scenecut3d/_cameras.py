"""The known cameras (the CLI's ``--camera``): the one table of their names, calibrations and depth scales.

Plain numbers, so that the CLI can list the names without importing numpy;
:data:`scenecut3d.datasets.sequences.CAMERAS` and
:data:`~scenecut3d.datasets.sequences.CAMERA_DEPTH_SCALES` are built from it.
"""

from __future__ import annotations

__all__ = ["CAMERA_TABLE", "CAMERA_NAMES"]

#: name -> ((width, height, fx, fy, cx, cy), raw depth units per metre). Published calibrations (TUM RGB-D
#: "file formats" page: ROS default, fr1, fr2, fr3 colour cameras); "primesense" is Open3D's
#: ``PrimeSenseDefault`` (:meth:`scenecut3d.Intrinsics.primesense`). TUM's PNGs are 1/5000 m, PrimeSense's millimetres.
CAMERA_TABLE = {
    "primesense": ((640, 480, 525.0, 525.0, 319.5, 239.5), 1000.0),
    "tum_fr1": ((640, 480, 517.3, 516.5, 318.6, 255.3), 5000.0),
    "tum_fr2": ((640, 480, 520.9, 521.0, 325.1, 249.7), 5000.0),
    "tum_fr3": ((640, 480, 535.4, 539.2, 320.1, 247.6), 5000.0),
}
#: The names of :data:`CAMERA_TABLE`, in order.
CAMERA_NAMES = tuple(CAMERA_TABLE)
