"""Export stage: every file the package writes, written atomically.

Each writer writes to a temporary file in the target's folder and renames it into place, so an
interrupted or failed export never leaves a partial file behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["atomic_path", "write_png", "write_json", "save_images"]


@contextlib.contextmanager
def atomic_path(path, suffix: str | None = None):
    """Yield a temporary path beside ``path``; rename it to ``path`` only if the block succeeds."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        raise ValueError(f"output folder does not exist: {str(path.parent)!r}")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_png(path, image: np.ndarray) -> Path:
    """Write an (H, W) uint8/uint16 or (H, W, 3) uint8 image as PNG."""
    from PIL import Image

    image = np.asarray(image)
    if image.dtype not in (np.uint8, np.uint16) or image.ndim not in (2, 3):
        raise TypeError(f"PNG images must be H×W uint8/uint16 or H×W×3 uint8, got {image.dtype} {image.shape}")
    if image.dtype == np.uint16 and image.ndim != 2:
        raise TypeError("16-bit PNG images must be single-channel")
    with atomic_path(path) as tmp:
        Image.fromarray(image).save(tmp, format="PNG")
    return Path(path)


def write_json(path, data) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return Path(path)


def save_images(segmentation, folder) -> dict:
    """Write ``labels.png`` (uint16 segment ids), ``overlay.png`` and ``segments.json`` into ``folder``."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"output folder {str(folder)!r} is occupied by a file")
    folder.mkdir(parents=True, exist_ok=True)
    if segmentation.labels.max() > np.iinfo(np.uint16).max:
        raise ValueError("more than 65535 segments do not fit a 16-bit label PNG")
    return {
        "labels": write_png(folder / "labels.png", segmentation.labels.astype(np.uint16)),
        "overlay": write_png(folder / "overlay.png", segmentation.overlay()),
        "summary": write_json(folder / "segments.json", segmentation.to_dict()),
    }
