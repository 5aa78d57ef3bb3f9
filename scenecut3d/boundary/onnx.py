"""A boundary detector that runs any ONNX edge model (HED, PiDiNet, COB, the project's own) with onnxruntime.

The model contract (``docs/boundary_models.md``):

* one input, ``N×C×H×W`` float32, H and W dynamic (or padded to a multiple of ``stride``);
  its C channels are the groups of ``inputs`` (see :func:`encode_inputs`), each channel then
  normalised as ``(x - mean[c]) / std[c]``;
* a boundary output ``N×1×h×w`` (or ``N×h×w``, or ``N×K×h×w`` with ``output_channel``), a probability
  or, with ``logits``, a logit; ``h×w`` may be the input's size or a fraction of it (it is resized);
* optionally an orientation output: 1 channel of radians (the direction across the edge, from
  the +u axis) or 2 channels ``(cos 2θ, sin 2θ)``.

Preprocessing defaults come from the model's metadata (key ``"scenecut3d"``, a JSON object with
any of the constructor's keyword names), then from the constructor's keywords.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np

from ..frame import Frame
from .._validate import boolean, integer, number
from ._base import DEFAULT_OBJECTNESS_SCALE, BoundaryMap, nan_to_num_inplace, orientation_of
from .hha import hha_encoding

__all__ = ["OnnxBoundaryDetector", "encode_inputs", "CHANNEL_GROUPS", "METADATA_KEY"]

METADATA_KEY = "scenecut3d"
CHANNEL_GROUPS = {"rgb": 3, "depth": 1, "disparity": 1, "valid": 1, "normals": 3, "hha": 3}
_SETTINGS = ("inputs", "mean", "std", "bgr", "stride", "logits", "output", "output_channel", "orientation_output", "fusion_weight",
             "objectness_scale")
DEFAULT_FUSION_WEIGHT = 0.5


def input_groups(inputs: str) -> tuple[str, ...]:
    """The channel groups of an ``inputs`` string such as ``"rgb+hha"``, checked."""
    if not isinstance(inputs, str):
        raise TypeError(f"inputs must be a string such as 'rgb+depth', got {inputs!r}")
    groups = tuple(g.strip().lower() for g in inputs.split("+"))
    unknown = [g for g in groups if g not in CHANNEL_GROUPS]
    if unknown or not groups:
        raise ValueError(f"unknown input channel group(s) {unknown} in {inputs!r}; known: {' '.join(CHANNEL_GROUPS)}")
    if len(set(groups)) != len(groups):
        raise ValueError(f"input channel groups repeat in {inputs!r}")
    return groups


def encode_inputs(frame: Frame, normals: np.ndarray, inputs: str, bgr: bool = False) -> np.ndarray:
    """The raw (C, H, W) float32 input channels of a model, before mean/std normalisation.

    Parameters
    ----------
    frame : Frame
    normals : (H, W, 3) float array
        The frame's normals, NaN where undefined (only read by ``normals`` and ``hha``).
    inputs : str
        Channel groups joined by ``+``, in order:

        ``rgb``
            colour, 0–255 (``bgr=True`` gives blue, green, red);
        ``depth``
            z in metres, 0 without depth;
        ``disparity``
            1 / z in 1/m, 0 without depth;
        ``valid``
            1 with depth, 0 without;
        ``normals``
            the normal's x, y, z in the camera frame, 0 where undefined;
        ``hha``
            Gupta et al.'s horizontal disparity, height above ground, angle with gravity, 0–255
            (:func:`scenecut3d.boundary.hha.hha_encoding`).
    bgr : bool

    Examples
    --------
    >>> from scenecut3d.synthetic import generate_scene
    >>> from scenecut3d.geometry import estimate_normals
    >>> frame = generate_scene(0, 160, 120).frame()
    >>> encode_inputs(frame, estimate_normals(frame)[0], "rgb+depth").shape
    (4, 120, 160)
    """
    groups = input_groups(inputs)
    normals = np.asarray(normals)
    if normals.shape != frame.xyz.shape:
        raise ValueError(f"normals must have the frame's shape {frame.xyz.shape}, got {normals.shape}")
    valid = frame.valid
    depth = np.where(valid, frame.depth, 0.0).astype(np.float32)
    # Each group is written into its channels of one array (no per-channel copies and stack).
    x = np.empty((sum(CHANNEL_GROUPS[g] for g in groups),) + frame.shape, dtype=np.float32)
    start = 0
    for group in groups:
        out = x[start : start + CHANNEL_GROUPS[group]]
        start += len(out)
        if group == "rgb":
            color = frame.color[..., ::-1] if bgr else frame.color
            out[:] = np.moveaxis(color, 2, 0)
        elif group == "depth":
            out[0] = depth
        elif group == "disparity":
            out[0] = np.where(valid, 1.0 / np.where(valid, depth, 1.0), 0.0)
        elif group == "valid":
            out[0] = valid
        elif group == "normals":
            if normals.dtype == np.float32:
                out[:] = np.moveaxis(normals, 2, 0)
                nan_to_num_inplace(out)
            else:  # NaN and ±inf replaced in the normals' own precision, as before the cast
                out[:] = np.moveaxis(np.nan_to_num(normals, nan=0.0), 2, 0)
        else:
            out[:] = np.moveaxis(hha_encoding(frame, normals), 2, 0)
    return x


def _onnxruntime():
    try:
        import onnxruntime
    except ImportError as e:
        raise ImportError("OnnxBoundaryDetector (the default boundary detector) needs onnxruntime: "
                          "pip install onnxruntime (or boundary_model='geometric')") from e
    return onnxruntime


class OnnxBoundaryDetector:
    """Boundary probability from an ONNX edge model, optionally fused with the geometric cues.

    Parameters
    ----------
    path : path-like
        The ``.onnx`` file.
    inputs : str, optional
        The model's input channel groups (:func:`encode_inputs`), e.g. ``"rgb"``, ``"rgb+depth"``,
        ``"rgb+hha"``. Default: the model's metadata, else ``"rgb"``.
    mean, std : sequence of float, optional
        Per-channel normalisation in the units of :func:`encode_inputs` (colour 0–255), one per
        channel. Default: metadata, else 0 and 1. A PyTorch ImageNet model:
        ``mean=(123.675, 116.28, 103.53), std=(58.395, 57.12, 57.375)``.
    bgr : bool, optional
        Colour channels in blue-green-red order (Caffe models such as HED). Default False.
    stride : int, optional
        The input is reflect-padded to a multiple of this, the output cropped back. Default 1.
    logits : bool, optional
        The boundary output is a logit: a sigmoid is applied. Default False; a probability
        output outside [0, 1] raises a ``ValueError`` that suggests ``logits=True``.
    output : str or int, optional
        Name or index of the boundary output (fused or a side output). Default: the first.
    output_channel : int, optional
        Channel of a multi-channel boundary output (required when it has more than one).
    orientation_output : str or int, optional
        Name or index of an orientation output; otherwise orientations come from the map's gradient.
    tile_size : int, optional
        Run the model on tiles of at most this many pixels square (a multiple of ``stride``),
        for large frames; each tile gives its central part, ``tile_overlap`` pixels from its edges.
    tile_overlap : int
    fusion_weight : float, optional
        ``w`` in [0, 1]: ``p = 1 - (1 - p_model)(1 - w p_geometric)``, ``p_geometric`` the
        probability from depth jumps, depth holes and normal bends alone
        (:meth:`GeometricBoundaryDetector.discontinuity_probability`). 0: the model's map alone.
        Default: the model's metadata, else 0.5 (a colour-only model does not see depth).
    objectness_scale : float, optional
        The model's calibration of Eq. 7 (``SceneCutConfig.objectness_scale``), used when the
        config leaves it None. Default: the model's metadata, else
        :data:`~scenecut3d.boundary.DEFAULT_OBJECTNESS_SCALE` (the hand-crafted detector's 0.25).
    providers : sequence of str, optional
        onnxruntime execution providers; default ``("CPUExecutionProvider",)``.
    threads : int, optional
        onnxruntime intra-op threads, default 1: the pipeline keeps the other cores busy (PCL's
        plane proposals run beside this stage, :meth:`SceneCut.stream` runs frames side by side),
        and for a model this small a second, spinning thread doubles the CPU time of a run
        (15 → 30 ms at 320×240) for little gain; the output does not depend on it.

    Examples
    --------
    >>> from scenecut3d import SceneCut
    >>> from scenecut3d.boundary import default_model_path
    >>> from scenecut3d.synthetic import default_scene
    >>> detector = OnnxBoundaryDetector(default_model_path(), threads=1)   # the shipped model
    >>> detector.inputs, detector.objectness_scale                        # from its metadata
    ('rgb+disparity+valid+normals', 0.02)
    >>> seg = SceneCut(boundary_detector=detector)(default_scene().frame())
    """

    def __init__(self, path, *, inputs=None, mean=None, std=None, bgr=None, stride=None, logits=None, output=None,
                 output_channel=None, orientation_output=None, tile_size=None, tile_overlap: int = 32,
                 fusion_weight=None, objectness_scale=None, providers=None, threads=None):
        ort = _onnxruntime()
        if not isinstance(path, (str, os.PathLike)):
            raise TypeError(f"path must be a path to an .onnx file, got {type(path).__name__}")
        self.path = Path(path)
        if not self.path.is_file():
            raise ValueError(f"boundary model {os.fspath(self.path)!r} does not exist or is not a file")
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1 if threads is None else integer(threads, "threads", minimum=1)
        # The memory pattern plans one block per input shape and keeps it; frames of a stream then each hold one
        # (about 6 MB at 320×240 with two at once), at no gain in time (measured).
        options.enable_mem_pattern = False
        try:
            self.session = ort.InferenceSession(os.fspath(self.path), options,
                                                providers=list(providers or ("CPUExecutionProvider",)))
        except Exception as e:  # onnxruntime raises its own exception types for unreadable models
            raise ValueError(f"cannot load boundary model {os.fspath(self.path)!r}: {e}") from e

        settings = self._metadata()
        given = dict(inputs=inputs, mean=mean, std=std, bgr=bgr, stride=stride, logits=logits, output=output,
                     output_channel=output_channel, orientation_output=orientation_output, fusion_weight=fusion_weight,
                     objectness_scale=objectness_scale)
        settings.update({k: v for k, v in given.items() if v is not None})
        self.inputs = settings.get("inputs", "rgb")
        self.groups = input_groups(self.inputs)
        n_channels = sum(CHANNEL_GROUPS[g] for g in self.groups)
        self.mean = self._per_channel(settings.get("mean", 0.0), n_channels, "mean")
        self.std = self._per_channel(settings.get("std", 1.0), n_channels, "std")
        if not (self.std > 0).all():
            raise ValueError(f"std must be positive, got {self.std.tolist()}")
        self.bgr = boolean(settings.get("bgr", False), "bgr")
        self.stride = integer(settings.get("stride", 1), "stride", minimum=1)
        self.logits = boolean(settings.get("logits", False), "logits")
        self.output_channel = settings.get("output_channel")
        if self.output_channel is not None:
            self.output_channel = integer(self.output_channel, "output_channel", minimum=None)

        model_inputs = self.session.get_inputs()
        if len(model_inputs) != 1:
            raise ValueError(f"boundary model must have one input, {os.fspath(self.path)!r} has {len(model_inputs)}")
        self.input_name = model_inputs[0].name
        shape = model_inputs[0].shape
        if len(shape) != 4:
            raise ValueError(f"boundary model input must be N×C×H×W, {os.fspath(self.path)!r} takes shape {shape}")
        if isinstance(shape[1], int) and shape[1] != n_channels:
            raise ValueError(f"boundary model takes {shape[1]} channels but inputs={self.inputs!r} gives {n_channels}")
        self.output_names = [o.name for o in self.session.get_outputs()]
        self.output = self._output_name(settings.get("output", 0), "output")
        orientation = settings.get("orientation_output")
        self.orientation_output = None if orientation is None else self._output_name(orientation, "orientation_output")

        self.tile_size = None if tile_size is None else integer(tile_size, "tile_size", minimum=1)
        self.tile_overlap = int(tile_overlap)
        if self.tile_size is not None:
            if self.tile_size % self.stride:
                raise ValueError(f"tile_size {self.tile_size} must be a multiple of the stride {self.stride}")
            if not 0 <= self.tile_overlap < self.tile_size // 2:
                raise ValueError(f"tile_overlap must lie in [0, tile_size / 2), got {tile_overlap}")
        self.fusion_weight = number(settings.get("fusion_weight", DEFAULT_FUSION_WEIGHT), "fusion_weight", minimum=0.0, maximum=1.0)
        self.objectness_scale = number(settings.get("objectness_scale", DEFAULT_OBJECTNESS_SCALE), "objectness_scale",
                                       positive=True, maximum=1.0)
        self._geometric = None
        if self.fusion_weight > 0:
            from .geometric import GeometricBoundaryDetector

            self._geometric = GeometricBoundaryDetector()

    def _metadata(self) -> dict:
        text = self.session.get_modelmeta().custom_metadata_map.get(METADATA_KEY)
        if text is None:
            return {}
        try:
            settings = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"metadata {METADATA_KEY!r} of {os.fspath(self.path)!r} is not JSON: {e}") from e
        if not isinstance(settings, dict) or not set(settings) <= set(_SETTINGS):
            raise ValueError(f"metadata {METADATA_KEY!r} of {os.fspath(self.path)!r} must be an object with keys among {_SETTINGS}")
        return settings

    @staticmethod
    def _per_channel(value, n: int, name: str) -> np.ndarray:
        array = np.asarray(value, dtype=np.float32).reshape(-1)
        if array.size == 1:
            array = np.repeat(array, n)
        if array.size != n or not np.isfinite(array).all():
            raise ValueError(f"{name} must be one finite number or {n} (one per input channel), got {np.asarray(value).tolist()}")
        return array.reshape(n, 1, 1)

    def _output_name(self, which, what: str) -> str:
        if isinstance(which, str):
            if which not in self.output_names:
                raise ValueError(f"{what} {which!r} is not an output of the model (outputs: {self.output_names})")
            return which
        if isinstance(which, bool) or not isinstance(which, int) or not -len(self.output_names) <= which < len(self.output_names):
            raise ValueError(f"{what} index {which!r} out of range for the model's {len(self.output_names)} outputs")
        return self.output_names[which]

    # -- inference --------------------------------------------------------------------------------

    def _run(self, x: np.ndarray) -> list[np.ndarray]:
        """Run the model on one (C, h, w) array; outputs resized to (k, h, w) each."""
        h, w = x.shape[1:]
        ph, pw = -h % self.stride, -w % self.stride
        if ph or pw:
            mode = "reflect" if ph < h and pw < w else "edge"
            x = np.pad(x, ((0, 0), (0, ph), (0, pw)), mode=mode)
        names = [self.output] + ([self.orientation_output] if self.orientation_output else [])
        try:
            outputs = self.session.run(names, {self.input_name: x[None]})
        except Exception as e:  # onnxruntime's own error types
            raise ValueError(f"boundary model {os.fspath(self.path)!r} failed on a {w}×{h} input: {e}") from e
        maps = []
        for name, y in zip(names, outputs):
            y = np.asarray(y, dtype=np.float32)
            if y.ndim == 3:
                y = y[:, None]
            if y.ndim != 4 or y.shape[0] != 1:
                raise ValueError(f"output {name!r} of the boundary model must be N×h×w or N×K×h×w, got {y.shape}")
            y = y[0]
            full = (h + ph, w + pw)
            if y.shape[1:] != full:
                if abs(y.shape[1] * full[1] - y.shape[2] * full[0]) > max(full) * 1.5:
                    raise ValueError(f"output {name!r} is {y.shape[2]}×{y.shape[1]}, not proportional to the {full[1]}×{full[0]} input")
                y = np.stack([cv2.resize(c, (full[1], full[0]), interpolation=cv2.INTER_LINEAR) for c in y])
            maps.append(y[:, :h, :w])
        return maps

    def _run_tiled(self, x: np.ndarray) -> list[np.ndarray]:
        h, w = x.shape[1:]
        if self.tile_size is None or (h <= self.tile_size and w <= self.tile_size):
            return self._run(x)
        step = self.tile_size - 2 * self.tile_overlap
        result = None
        for y0 in range(0, h, step):
            for x0 in range(0, w, step):
                ya, yb = max(0, y0 - self.tile_overlap), min(h, y0 + step + self.tile_overlap)
                xa, xb = max(0, x0 - self.tile_overlap), min(w, x0 + step + self.tile_overlap)
                tiles = self._run(x[:, ya:yb, xa:xb])
                if result is None:
                    result = [np.zeros((t.shape[0], h, w), dtype=np.float32) for t in tiles]
                core_y, core_x = slice(y0, min(h, y0 + step)), slice(x0, min(w, x0 + step))
                for out, tile in zip(result, tiles):
                    out[:, core_y, core_x] = tile[:, y0 - ya : min(h, y0 + step) - ya, x0 - xa : min(w, x0 + step) - xa]
        return result

    def predict(self, frame: Frame, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The model's own (H, W) boundary probability and orientation (None without an orientation output)."""
        x = encode_inputs(frame, normals, self.inputs, self.bgr)  # a new float32 array: normalised in place
        x -= self.mean
        x /= self.std
        maps = self._run_tiled(x)
        boundary = maps[0]
        if boundary.shape[0] > 1 and self.output_channel is None:
            raise ValueError(f"boundary output {self.output!r} has {boundary.shape[0]} channels: choose one with output_channel")
        channel = 0 if self.output_channel is None else self.output_channel
        if not -boundary.shape[0] <= channel < boundary.shape[0]:
            raise ValueError(f"output_channel {channel} out of range for {boundary.shape[0]} channels")
        p = boundary[channel]
        if not np.isfinite(p).all():
            raise ValueError(f"boundary model {os.fspath(self.path)!r} produced non-finite values")
        if self.logits:
            p = 1.0 / (1.0 + np.exp(-p))
        elif p.min() < -1e-3 or p.max() > 1 + 1e-3:
            raise ValueError(f"boundary model output spans [{p.min():.3g}, {p.max():.3g}], not a probability: "
                             "pass logits=True if it is a logit")
        orientation = None
        if self.orientation_output is not None:
            o = maps[1]
            if o.shape[0] == 1:
                orientation = o[0]
            elif o.shape[0] == 2:
                orientation = 0.5 * np.arctan2(o[1], o[0])
            else:
                raise ValueError(f"orientation output must have 1 (radians) or 2 (cos 2θ, sin 2θ) channels, got {o.shape[0]}")
            if not np.isfinite(orientation).all():
                raise ValueError(f"boundary model {os.fspath(self.path)!r} produced non-finite orientations")
        return np.clip(p, 0.0, 1.0).astype(np.float32), orientation

    def __call__(self, frame: Frame, normals: np.ndarray) -> BoundaryMap:
        learned, orientation = self.predict(frame, normals)
        cues = {"learned": learned}
        strength = learned
        if self._geometric is not None:
            geometric, geometric_cues = self._geometric.discontinuity_probability(frame, normals)
            cues.update(geometric_cues, geometric=geometric)
            strength = 1.0 - (1.0 - learned) * (1.0 - self.fusion_weight * geometric)
        if orientation is None:
            orientation = orientation_of(strength)
        elif self._geometric is not None:
            # where the geometric cue dominates the fused map, its edges are not the model's
            orientation = np.where(learned >= self.fusion_weight * geometric, orientation, orientation_of(strength))
        return BoundaryMap(strength, orientation, cues)

    def __repr__(self) -> str:
        return f"OnnxBoundaryDetector({os.fspath(self.path)!r}, inputs={self.inputs!r}, fusion_weight={self.fusion_weight})"
