"""Small ONNX boundary models built at test time with ``onnx.helper`` (no weights from anywhere else).

Every builder writes the model to ``path`` and returns the path; ``metadata`` (a dict) is stored
under the ``"scenecut3d"`` key that :class:`scenecut3d.boundary.OnnxBoundaryDetector` reads.
"""

from __future__ import annotations

import json

import numpy as np

onnx = __import__("pytest").importorskip("onnx", reason="building test models needs the onnx package (dev extra)")
from onnx import TensorProto, helper, numpy_helper  # noqa: E402

OPSET = 17


def _save(path, nodes, inputs, outputs, initializers=(), metadata=None):
    graph = helper.make_graph(nodes, "test_model", inputs, outputs, [numpy_helper.from_array(v, k) for k, v in initializers])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = 8
    if metadata is not None:
        helper.set_model_props(model, {"scenecut3d": json.dumps(metadata)})
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def _input(channels):
    return helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, channels, None, None])


def _output(name, channels=1):
    return helper.make_tensor_value_info(name, TensorProto.FLOAT, [1, channels, None, None])


def sobel_model(path, channels=3, metadata=None):
    """``tanh(8 |∇ mean_c(x)| / 255)`` with a fixed 3×3 Sobel convolution: a probability in [0, 1)."""
    k = np.array([[-1, 0, 1], [-2, 0, 2], [-1, 0, 1]], np.float32) / 8
    w = np.zeros((2, channels, 3, 3), np.float32)
    w[0, :], w[1, :] = k / channels / 255, k.T / channels / 255
    nodes = [helper.make_node("Conv", ["x", "w"], ["g"], pads=[1, 1, 1, 1]),
             helper.make_node("Mul", ["g", "g"], ["g2"]),
             helper.make_node("ReduceSum", ["g2", "axes"], ["s"], keepdims=1),
             helper.make_node("Sqrt", ["s"], ["m"]),
             helper.make_node("Mul", ["m", "gain"], ["mg"]),
             helper.make_node("Tanh", ["mg"], ["edges"])]
    return _save(path, nodes, [_input(channels)], [_output("edges")],
                 [("w", w), ("axes", np.array([1], np.int64)), ("gain", np.array(8, np.float32))], metadata)


def channel_model(path, channels, channel, metadata=None):
    """Output = input channel ``channel`` after normalisation (a probability or a logit, as the caller declares)."""
    nodes = [helper.make_node("Slice", ["x", "start", "end", "axis"], ["edges"])]
    return _save(path, nodes, [_input(channels)], [_output("edges")],
                 [("start", np.array([channel], np.int64)), ("end", np.array([channel + 1], np.int64)),
                  ("axis", np.array([1], np.int64))], metadata)


def two_output_model(path, metadata=None):
    """Outputs ``side`` = channel 0 and ``fused`` = channel 1 of a 3-channel input (after normalisation)."""
    nodes = [helper.make_node("Slice", ["x", "s0", "e0", "axis"], ["side"]),
             helper.make_node("Slice", ["x", "s1", "e1", "axis"], ["fused"])]
    return _save(path, nodes, [_input(3)], [_output("side"), _output("fused")],
                 [("s0", np.array([0], np.int64)), ("e0", np.array([1], np.int64)), ("s1", np.array([1], np.int64)),
                  ("e1", np.array([2], np.int64)), ("axis", np.array([1], np.int64))], metadata)


def multi_channel_model(path, metadata=None):
    """One 3-channel output: the input itself."""
    return _save(path, [helper.make_node("Identity", ["x"], ["edges"])], [_input(3)], [_output("edges", 3)], (), metadata)


def stride_model(path, stride=3, metadata=None):
    """Mean of the channels through SpaceToDepth/DepthToSpace(``stride``): fails unless H and W are multiples of it."""
    nodes = [helper.make_node("ReduceMean", ["x"], ["m"], axes=[1], keepdims=1),
             helper.make_node("SpaceToDepth", ["m"], ["s"], blocksize=stride),
             helper.make_node("DepthToSpace", ["s"], ["edges"], blocksize=stride)]
    return _save(path, nodes, [_input(3)], [_output("edges")], (), metadata)


def half_resolution_model(path, metadata=None):
    """Channel 0 averaged over 2×2 blocks: an output at half the input's resolution."""
    nodes = [helper.make_node("Slice", ["x", "start", "end", "axis"], ["c"]),
             helper.make_node("AveragePool", ["c"], ["edges"], kernel_shape=[2, 2], strides=[2, 2])]
    return _save(path, nodes, [_input(3)], [_output("edges")],
                 [("start", np.array([0], np.int64)), ("end", np.array([1], np.int64)), ("axis", np.array([1], np.int64))],
                 metadata)


def oriented_model(path, metadata=None):
    """Outputs ``edges`` = channel 0 and ``orientation`` = channels 1-2 read as (cos 2θ, sin 2θ)."""
    nodes = [helper.make_node("Slice", ["x", "s0", "e0", "axis"], ["edges"]),
             helper.make_node("Slice", ["x", "s1", "e1", "axis"], ["orientation"])]
    return _save(path, nodes, [_input(3)], [_output("edges"), _output("orientation", 2)],
                 [("s0", np.array([0], np.int64)), ("e0", np.array([1], np.int64)), ("s1", np.array([1], np.int64)),
                  ("e1", np.array([3], np.int64)), ("axis", np.array([1], np.int64))], metadata)
