"""Shared fixtures: generated synthetic scenes (never files from outside the repository).

Everything is session-scoped and lazy: a fixture costs nothing until a test asks for it.

* ``scene`` / ``frame``: ``generate_scene(0)`` at the paper's 640×480, and its :class:`Frame`.
* ``small_scene`` / ``small_frame``: ``generate_scene(0, 320, 240)`` and its :class:`Frame`
  (what the fast unit tests use; 320×240 is also the pipeline's working resolution).
* ``small_normals``: PCL normals of ``small_frame`` with the config's default parameters.
* ``small_segmentation``: ``SceneCut()(small_frame)``.

Treat the returned objects as read-only (they are shared by every test of the session).
"""

from __future__ import annotations

import threading
import time

import pytest

from scenecut3d.config import SceneCutConfig
from scenecut3d.synthetic import generate_scene
from scenecut3d.geometry import estimate_normals

SEED = 0
SMALL_SIZE = (320, 240)  # width, height


@pytest.fixture(scope="session")
def scene():
    """The 640×480 synthetic scene of seed 0 (ground truth in ``.instances``, ``.planes``, ``.names``)."""
    return generate_scene(SEED)


@pytest.fixture(scope="session")
def frame(scene):
    return scene.frame()


@pytest.fixture(scope="session")
def small_scene():
    """The synthetic scene of seed 0 rendered at 320×240."""
    return generate_scene(SEED, *SMALL_SIZE)


@pytest.fixture(scope="session")
def small_frame(small_scene):
    return small_scene.frame()


@pytest.fixture(scope="session")
def small_normals(small_frame):
    """(240, 320, 3) float32 normals of ``small_frame`` (NaN where undefined), as the pipeline computes them."""
    config = SceneCutConfig()
    normals, _ = estimate_normals(small_frame.xyz, max_depth_change_factor=config.max_depth_change_factor,
                                  smoothing_size=config.normal_smoothing_size)
    return normals


@pytest.fixture(scope="session")
def small_segmentation(small_frame):
    """The default pipeline's segmentation of ``small_frame``."""
    from scenecut3d import SceneCut

    return SceneCut()(small_frame)


@pytest.fixture
def ticks_during():
    """``ticks_during(call, repeats, margin)``: how often a Python ticker thread ran inside the calls.

    A native call that holds the GIL leaves no tick strictly inside its window (``margin`` seconds
    in from either end), so a positive count shows the GIL was released.
    """

    def count(call, repeats: int = 1, margin: float = 0.002) -> int:
        ticks, stop = [], threading.Event()

        def ticker():
            while not stop.is_set():
                ticks.append(time.perf_counter())
                time.sleep(0.001)

        thread = threading.Thread(target=ticker)
        thread.start()
        try:
            windows = []
            for _ in range(repeats):
                start = time.perf_counter()
                call()
                windows.append((start, time.perf_counter()))
        finally:
            stop.set()
            thread.join()
        return sum(1 for t in ticks for s, e in windows if s + margin < t < e - margin)

    return count
