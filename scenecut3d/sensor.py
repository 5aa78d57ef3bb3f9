"""Depth-sensor model: the Kinect-type structured-light camera the pipeline and the generators assume.

The pipeline widens its plane tolerances by the sensor's axial noise and turns depth into
disparity with the nominal baseline; the scene generators simulate the same sensor.

References
----------
.. [1] C. V. Nguyen, S. Izadi and D. Lovell, "Modeling Kinect sensor noise for improved 3D
   reconstruction and tracking," 3DIMPVT 2012 (Eq. 5: the axial noise).
.. [2] K. Khoshelham and S. O. Elberink, "Accuracy and resolution of Kinect depth data for indoor
   mapping applications," Sensors 12(2), 2012 (baseline, disparity step).
"""

from __future__ import annotations

import numpy as np

__all__ = ["BASELINE_M", "DISPARITY_FOCAL_PX", "DISPARITY_STEP_PX", "MIXED_PIXEL_STEP", "RANGE_M", "axial_noise", "reliable_depth"]

#: Projector–camera baseline (m), along the camera's +x axis.
BASELINE_M = 0.075
#: Focal length (px) of the disparity sensor, whatever the colour image's resolution.
DISPARITY_FOCAL_PX = 575.0
#: Disparity quantisation step (px): 1/8 sub-pixel.
DISPARITY_STEP_PX = 1.0 / 8.0
#: Working range (m): nearer or farther, the sensor gives no depth.
RANGE_M = (0.4, 8.0)
#: Relative depth step between neighbouring pixels beyond which both are taken for a depth edge's
#: mixed pixels: 5 % of the depth, twice the disparity quantisation step at the range's far end
#: (0.0029 z² m, 2.3 % of 8 m).
MIXED_PIXEL_STEP = 0.05


def axial_noise(z):
    """Axial depth noise σ(z) = 0.0012 + 0.0019 (z − 0.4)² m at depth ``z`` m ([1]_, Eq. 5).

    Examples
    --------
    >>> from scenecut3d.sensor import axial_noise
    >>> round(float(axial_noise(0.4)), 4), round(float(axial_noise(2.4)), 4)
    (0.0012, 0.0088)
    """
    return 0.0012 + 0.0019 * (np.asarray(z) - 0.4) ** 2


def reliable_depth(depth: np.ndarray, max_step: float = MIXED_PIXEL_STEP) -> np.ndarray:
    """(H, W) bool: pixels with a depth that no 4-neighbour's depth differs from by more than
    ``max_step`` × the smaller of the two depths (float32, as numpy computes it).

    A depth sensor's pixels along a depth edge mix foreground and background ("flying pixels") and its
    shadows leave holes: neither is a surface point one can trust to size or fit a region. A hole
    beside a pixel is no step. One native pass (``scenecut3d._native``), without the GIL.

    Examples
    --------
    >>> import numpy as np
    >>> from scenecut3d.sensor import reliable_depth
    >>> depth = np.array([[1.0, 1.01, 2.0, np.nan]], dtype=np.float32)
    >>> reliable_depth(depth).tolist()
    [[True, False, False, False]]
    """
    from . import _native

    return _native.reliable_depth(np.ascontiguousarray(depth, dtype=np.float32), max_step)
