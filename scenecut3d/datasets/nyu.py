"""NYU Depth v2, labeled set: ``nyu_depth_v2_labeled.mat`` (Silberman et al., ECCV 2012).

The file is MATLAB v7.3, i.e. HDF5 (read with ``h5py``, an optional dependency: ``pip install h5py``).
MATLAB stores arrays column-major, so h5py sees every dimension reversed:

============  ==========================  =======  =====================================
dataset       h5py shape                  dtype    per frame, after transposing
============  ==========================  =======  =====================================
images        (N, 3, 640, 480)            uint8    (480, 640, 3) RGB
depths        (N, 640, 480)               float32  (480, 640) metres, holes filled
rawDepths     (N, 640, 480)               float32  (480, 640) metres, 0 = no depth
labels        (N, 640, 480)               uint16   (480, 640) class, 0 = unlabeled
instances     (N, 640, 480)               uint8    (480, 640) instance within its class
============  ==========================  =======  =====================================

Ground truth for class-agnostic segmentation (SceneCut, Table I): every distinct
``(label, instance)`` pair with ``label > 0`` is one region; ``label == 0`` is void (0).

Camera: the NYU toolbox's colour intrinsics ``fx = 518.8579, fy = 519.4696, cx = 325.5824,
cy = 253.7362`` are used by the toolbox (``rgb_plane2rgb_world``) with MATLAB's 1-based pixel
coordinates, so for 0-based pixel centres, as :class:`~scenecut3d.frame.Intrinsics` has them,
the principal point is ``(324.5824, 252.7362)``.

The crop of Gupta et al. (ECCV 2014), 560×425, removes the frame's white border: rows 45..469 and
columns 40..599 (0-based; MATLAB ``46:470, 41:600``), which makes ``cx = 284.5824, cy = 207.7362``.
These are exactly the intrinsics that reproduce the point clouds the SceneCut authors distribute with
their code for NYU frames (560×425), and the shift agrees with aligning the ground-truth label
borders of those frames with their colour edges.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from ..frame import Frame, Intrinsics

__all__ = ["NYUDepthV2", "NYUItem", "NYU_INTRINSICS", "NYU_CROP", "NYU_CROP_INTRINSICS", "N_LABELED", "nyu_split",
           "instance_ground_truth"]

#: Frames in the labeled set.
N_LABELED = 1449
_HEIGHT, _WIDTH = 480, 640
#: The NYU toolbox colour camera for the full 640×480 frame, principal point for 0-based pixels.
NYU_INTRINSICS = Intrinsics(_WIDTH, _HEIGHT, 518.8579, 519.4696, 325.5824 - 1.0, 253.7362 - 1.0)
#: Gupta et al.'s crop as (rows, columns) slices of the 480×640 frame: 425×560.
NYU_CROP = (slice(45, 470), slice(40, 600))
#: The camera of the cropped frame.
NYU_CROP_INTRINSICS = Intrinsics(NYU_CROP[1].stop - NYU_CROP[1].start, NYU_CROP[0].stop - NYU_CROP[0].start,
                                 NYU_INTRINSICS.fx, NYU_INTRINSICS.fy,
                                 NYU_INTRINSICS.cx - NYU_CROP[1].start, NYU_INTRINSICS.cy - NYU_CROP[0].start)

_LAYOUT = {"images": (3, _WIDTH, _HEIGHT), "depths": (_WIDTH, _HEIGHT), "labels": (_WIDTH, _HEIGHT),
           "instances": (_WIDTH, _HEIGHT)}


@lru_cache(maxsize=1)
def _test_indices() -> tuple[int, ...]:
    text = resources.files(__package__).joinpath("nyu_test_split.txt").read_text(encoding="utf-8")
    return tuple(int(line) for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#"))


def nyu_split(name: str = "test") -> list[int]:
    """1-based indices (ascending) of an official split of the labeled set.

    ``"test"``: the 654 test frames (``testNdxs`` of NYU's ``splits.mat``, shipped with the package
    as ``nyu_test_split.txt``); ``"train"``: the other 795 (``trainNdxs``); ``"all"``: 1..1449.
    """
    if name == "test":
        return list(_test_indices())
    if name == "train":
        test = set(_test_indices())
        return [i for i in range(1, N_LABELED + 1) if i not in test]
    if name == "all":
        return list(range(1, N_LABELED + 1))
    raise ValueError(f"split must be 'test', 'train', 'all' or a list of 1-based indices, got {name!r}")


def instance_ground_truth(labels: np.ndarray, instances: np.ndarray) -> np.ndarray:
    """(H, W) int32 regions from NYU's class and instance maps.

    Every distinct ``(label, instance)`` pair with ``label > 0`` becomes one region, numbered
    1..K in increasing order of (label, instance); pixels with ``label == 0`` are 0 (void).
    """
    labels, instances = np.asarray(labels), np.asarray(instances)
    if labels.shape != instances.shape or labels.ndim != 2:
        raise ValueError(f"labels and instances must be two images of the same shape, got {labels.shape} and {instances.shape}")
    key = labels.astype(np.int64) * (1 << 32) + instances.astype(np.int64)
    out = np.zeros(labels.shape, np.int32)
    labelled = labels > 0
    if labelled.any():
        _, region = np.unique(key[labelled], return_inverse=True)
        out[labelled] = region.reshape(-1).astype(np.int32) + 1
    return out


def _as_indices(split) -> list[int]:
    if isinstance(split, str):
        return nyu_split(split)
    try:
        indices = [int(i) for i in split]
    except (TypeError, ValueError):
        raise TypeError(f"split must be 'test', 'train', 'all' or a list of 1-based indices, got {split!r}") from None
    if any(i != j for i, j in zip(indices, split)):
        raise TypeError("split indices must be integers")
    if any(i < 1 for i in indices):
        raise ValueError(f"split indices are 1-based (MATLAB), got {min(indices)}")
    return indices


@dataclass(frozen=True, eq=False)
class NYUItem:
    """One frame of the labeled set: ``id`` ``"nyu/NNNN"``, ``index`` 1-based."""

    dataset: "NYUDepthV2"
    index: int

    @property
    def id(self) -> str:
        return f"nyu/{self.index:04d}"

    def frame(self) -> Frame:
        """The frame (depth in metres: ``depths``, or ``rawDepths`` with ``raw_depth=True``; cropped with ``crop=True``)."""
        color, depth = self.dataset._read(self.index, ("images", self.dataset._depth_name))
        return Frame.from_arrays(color, depth, self.dataset.intrinsics, depth_scale=1.0)

    def ground_truth(self) -> np.ndarray:
        """(H, W) int32 instance regions (see :func:`instance_ground_truth`), 0 = void."""
        labels, instances = self.dataset._read(self.index, ("labels", "instances"))
        return instance_ground_truth(labels, instances)

    def class_labels(self) -> np.ndarray:
        """(H, W) uint16 NYU class of every pixel (894 classes; 0 = unlabeled)."""
        return self.dataset._read(self.index, ("labels",))[0]

    def kinds(self) -> dict[int, str]:
        """NYU has no plane/object annotation: always empty."""
        return {}


class NYUDepthV2:
    """The labeled NYU Depth v2 frames of one split, as a sequence of items with ``.id``, ``.frame()``, ``.ground_truth()``.

    Parameters
    ----------
    path : str or PathLike
        ``nyu_depth_v2_labeled.mat`` (2.8 GB; opened lazily, read frame by frame).
    split : "test" (default), "train", "all" or a list of 1-based indices
        "test" is the official 654-frame test split (SceneCut's Table I), shipped with the package.
        A file with fewer frames than the split asks for (a subset in the same layout) keeps the
        indices it has, with a warning.
    crop : bool
        Gupta et al.'s 560×425 crop (rows 45..469, columns 40..599) instead of the 640×480 frame.
    raw_depth : bool
        Use ``rawDepths`` (0 = no depth) instead of the hole-filled ``depths``.

    Examples
    --------
    The labelled set is a 2.8 GB download, so this example is not run:

    >>> nyu = NYUDepthV2("nyu_depth_v2_labeled.mat", crop=True)      # doctest: +SKIP
    >>> len(nyu), nyu[0].id                                          # doctest: +SKIP
    (654, 'nyu/0001')
    >>> frame, gt = nyu[0].frame(), nyu[0].ground_truth()            # doctest: +SKIP
    """

    def __init__(self, path, split="test", *, crop: bool = False, raw_depth: bool = False):
        self.path = os.fspath(path)
        self.crop = bool(crop)
        self.raw_depth = bool(raw_depth)
        self._depth_name = "rawDepths" if self.raw_depth else "depths"
        self._file = None
        self._pid = None
        f = self._open()
        n = self._check_layout(f)
        indices = _as_indices(split)
        kept = [i for i in indices if i <= n]
        if len(kept) < len(indices):
            warnings.warn(f"{self.path!r} holds {n} frames: {len(indices) - len(kept)} of the {len(indices)} requested "
                          f"indices are beyond it and skipped (the full labeled set has {N_LABELED})", stacklevel=2)
        self.indices = kept
        self.n_frames = n

    @property
    def intrinsics(self) -> Intrinsics:
        return NYU_CROP_INTRINSICS if self.crop else NYU_INTRINSICS

    # -- file access -------------------------------------------------------------------------------

    def _open(self):
        if self._file is not None and self._pid == os.getpid():
            return self._file
        try:
            import h5py
        except ImportError:
            raise ImportError("reading nyu_depth_v2_labeled.mat needs h5py: pip install 'scenecut3d[evaluation]'") from None
        try:
            self._file = h5py.File(self.path, "r")
        except FileNotFoundError:
            raise ValueError(f"NYU file not found: {self.path!r}") from None
        except OSError as e:
            raise ValueError(f"cannot read {self.path!r} as HDF5 (MATLAB v7.3): {e}") from None
        self._pid = os.getpid()
        return self._file

    def _check_layout(self, f) -> int:
        names = dict(_LAYOUT)
        names[self._depth_name] = (_WIDTH, _HEIGHT)
        n = None
        for name, shape in names.items():
            if name not in f:
                raise ValueError(f"{self.path!r} has no dataset {name!r}: not nyu_depth_v2_labeled.mat")
            d = f[name]
            if not hasattr(d, "shape") or len(d.shape) != len(shape) + 1 or tuple(d.shape[1:]) != shape:
                raise ValueError(f"{self.path!r}: dataset {name!r} has shape {getattr(d, 'shape', None)}, expected "
                                 f"(N, {', '.join(map(str, shape))}) as MATLAB's {'×'.join(map(str, shape[::-1]))}×N")
            if n is None:
                n = d.shape[0]
            elif d.shape[0] != n:
                raise ValueError(f"{self.path!r}: dataset {name!r} has {d.shape[0]} frames, 'images' has {n}")
        return int(n)

    def _read(self, index: int, names) -> list[np.ndarray]:
        f = self._open()
        out = []
        for name in names:
            a = np.asarray(f[name][index - 1])
            a = a.transpose(2, 1, 0) if a.ndim == 3 else a.T
            if self.crop:
                a = a[NYU_CROP]
            out.append(np.ascontiguousarray(a))
        return out

    def close(self) -> None:
        if self._file is not None and self._pid == os.getpid():
            self._file.close()
        self._file = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_file"] = state["_pid"] = None  # h5py handles do not pickle; reopened on use
        return state

    # -- sequence ----------------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [NYUItem(self, k) for k in self.indices[i]]
        return NYUItem(self, self.indices[i])

    def __iter__(self):
        return (NYUItem(self, k) for k in self.indices)

    def __repr__(self) -> str:
        return (f"NYUDepthV2({self.path!r}, {len(self)} frames, crop={self.crop}, "
                f"depth={self._depth_name!r})")
