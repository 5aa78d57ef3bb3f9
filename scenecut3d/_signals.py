"""The exception SIGTERM raises during a batch, in a module light enough for the CLI to import at start-up."""

from __future__ import annotations

import signal

__all__ = ["Terminated"]


class Terminated(SystemExit):
    """SIGTERM during :func:`~scenecut3d.batch.segment_dataset`, raised in its (main) thread; exit status 143 (128 + SIGTERM)."""

    def __init__(self):
        super().__init__(128 + signal.SIGTERM)
