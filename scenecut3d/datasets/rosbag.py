"""ROS 1 and ROS 2 bags, read with ``rosbags`` (no ROS install): colour and depth topics paired by stamp.

:func:`read_bag` reads a ROS 1 ``.bag`` file or a ROS 2 bag folder (``metadata.yaml`` with sqlite3
or mcap storage) into a :class:`~scenecut3d.datasets.sequences.Sequence` of :class:`BagFrameRef`,
which :func:`~scenecut3d.datasets.sequences.open_dataset` and :mod:`scenecut3d.batch` take like
any other dataset (``scenecut3d batch recording.bag -o out/``). Needs the optional extra:
``pip install 'scenecut3d[ros]'``.

Messages
--------
* colour: ``sensor_msgs/Image`` in ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8`` or ``mono8``, or
  ``sensor_msgs/CompressedImage`` (JPEG or PNG, any ``format`` without ``compressedDepth``);
* depth, registered to colour (one depth per colour pixel): ``sensor_msgs/Image`` in ``16UC1``
  (millimetres) or ``32FC1`` (metres), as REP 118 defines them, or ``compressed_depth_image_transport``'s
  PNG ``sensor_msgs/CompressedImage`` (``format`` ``"16UC1; compressedDepth png"``, or ``32FC1``
  quantised as inverse depth);
* intrinsics: the first ``sensor_msgs/CameraInfo`` of ``camera_info_topic``: its ``K`` (row-major
  3×3); the ``intrinsics`` or ``camera`` argument replaces it;
* poses: ``geometry_msgs/PoseStamped`` of ``pose_topic`` (the colour camera's pose in the message's
  frame), else ``tf2_msgs/TFMessage`` topics (``/tf``, ``/tf_static``): the transform from the
  colour images' ``header.frame_id`` to the root of its tf tree. Either is interpolated at each
  colour stamp (linear in translation, spherical in rotation), with no extrapolation: a frame
  outside the recorded poses has none.

Pairing
-------
Colour and depth messages are paired by ``header.stamp`` as :func:`~scenecut3d.datasets.tum.associate`
pairs TUM's lists: closest pairs first, each message used once, at most ``max_time_difference``
apart (default 20 ms). Each pair is a frame named by the colour stamp, ``"<sec>.<nanosec>"``
(``1700000000.123456789``); the messages left unpaired are counted in the sequence's
:attr:`BagSequence.pairing` (which ``batch`` reports).

Topics
------
A topic left out is found when the bag has exactly one topic of its kind: one colour image topic
and one depth image topic (told by their first message's encoding), a ``camera_info`` beside the
colour topic (or the bag's only ``CameraInfo`` topic). Otherwise the ``ValueError`` lists the
bag's topics and types.

Depth scale: the ``depth_scale`` argument, else the ``intrinsics`` file's ``depth_scale``, else the
encoding's unit (1000 for ``16UC1``, 1 for ``32FC1``); the camera table's depth scales are those of
image files and do not apply.

Workers
-------
A :class:`BagFrameRef` is small and picklable: the bag's path, the two topics and the messages'
times. Its :meth:`~BagFrameRef.frame` opens the bag (kept open per process, for the next frame)
and reads just those two messages. The images are not carried in the reference: a sequence of
them would hold the whole recording in memory and every task would carry megabytes through
the process pool or the Dask scheduler; read by path, workers need the bag on a filesystem they
share, as for the other layouts.
"""

from __future__ import annotations

import collections
import contextlib
import os
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validate import positive_number
from ..frame import Frame, Intrinsics
from .sequences import FrameRef, Sequence, _as_intrinsics, _check_scale, camera_intrinsics
from .tum import associate

__all__ = ["read_bag", "is_bag", "BagFrameRef", "BagSequence", "pairing_report", "decode_color", "decode_depth",
           "BAG_OPTIONS", "COLOR_ENCODINGS", "DEPTH_ENCODINGS", "DEFAULT_MAX_TIME_DIFFERENCE", "ROS_INSTALL"]

ROS_INSTALL = "pip install 'scenecut3d[ros]'"
#: The keyword arguments of :func:`read_bag` that only bags take (``open_dataset``'s and ``segment_dataset``'s ``**options``).
BAG_OPTIONS = ("color_topic", "depth_topic", "camera_info_topic", "pose_topic", "max_time_difference")
#: Largest stamp difference (s) of a paired colour and depth message, by default.
DEFAULT_MAX_TIME_DIFFERENCE = 0.02
#: ``sensor_msgs/Image`` colour encodings read: channels of ``uint8``.
COLOR_ENCODINGS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}
#: ``sensor_msgs/Image`` depth encodings read, with their unit as a depth scale (raw units per metre, REP 118).
DEPTH_ENCODINGS = {"16UC1": 1000.0, "32FC1": 1.0}

_IMAGE, _COMPRESSED = "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"
_CAMERA_INFO, _TF, _POSE = "sensor_msgs/msg/CameraInfo", "tf2_msgs/msg/TFMessage", "geometry_msgs/msg/PoseStamped"
# compressed_depth_image_transport's ConfigHeader before the PNG: int32 format, float32 depthParam[2].
_DEPTH_HEADER_BYTES = 12
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# Bags kept open per process for BagFrameRef.frame(), and the lock serialising reads of them.
_MAX_OPEN_BAGS = 4
_open_bags: collections.OrderedDict = collections.OrderedDict()
_open_bags_lock = threading.Lock()


def _rosbags():
    try:
        import rosbags.highlevel
        import rosbags.typesys
    except ImportError as e:
        raise ImportError(f"reading ROS bags needs the rosbags package, which is not installed: {ROS_INSTALL}") from e
    return rosbags


def is_bag(path) -> bool:
    """Whether ``path`` is a ROS 1 bag (a ``.bag`` file) or a ROS 2 bag (a folder with ``metadata.yaml``)."""
    path = Path(path)
    return (path.is_file() and path.suffix == ".bag") or (path.is_dir() and (path / "metadata.yaml").is_file())


def _open(path: Path):
    """An open ``AnyReader`` of the bag at ``path`` (``ValueError`` naming it when it cannot be read)."""
    rosbags = _rosbags()
    if not is_bag(path):
        raise ValueError(f"not a ROS bag: {os.fspath(path)!r} (expected a .bag file or a ROS 2 bag folder with metadata.yaml)")
    # A ROS 2 bag without message definitions (sqlite3 bags before Iron) is read with Humble's types.
    reader = rosbags.highlevel.AnyReader([path], default_typestore=rosbags.typesys.get_typestore(
        rosbags.typesys.Stores.ROS2_HUMBLE))
    try:
        reader.open()
    except Exception as e:  # noqa: BLE001 - rosbags raises its own error classes (and OSErrors) for bad bags
        raise ValueError(f"cannot read ROS bag {os.fspath(path)!r}: {e}") from None
    return reader


def _stamp(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _stamp_name(stamp: int) -> str:
    seconds, nanoseconds = divmod(stamp, 1_000_000_000)
    return f"{seconds}.{nanoseconds:09d}"


def _encoding(msgtype: str, msg) -> str:
    return msg.encoding if msgtype == _IMAGE else msg.format


def _kind(msgtype: str, encoding: str) -> str | None:
    """``"color"``, ``"depth"`` or None (not read) for an image message's encoding (Image) or format (CompressedImage)."""
    if msgtype == _COMPRESSED:
        return "depth" if "compresseddepth" in encoding.lower() else "color"
    if encoding in COLOR_ENCODINGS:
        return "color"
    return "depth" if encoding in DEPTH_ENCODINGS else None


def _rows(msg, channels: int, itemsize: int) -> np.ndarray:
    """An Image message's pixel bytes as (H, W * channels * itemsize) uint8, without the rows' padding."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    row = w * channels * itemsize
    if h <= 0 or w <= 0:
        raise ValueError(f"image message is {w}×{h}")
    if step < row or data.size < h * step:
        raise ValueError(f"image message of {w}×{h} {msg.encoding} has step {step} and {data.size} bytes; "
                         f"expected a step of at least {row} and {h} × step bytes")
    return data[: h * step].reshape(h, step)[:, :row]


def _decode_png(data: np.ndarray, what: str) -> np.ndarray:
    import cv2

    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        raise ValueError(f"cannot decode the {what}: not a valid image")
    return image


def decode_color(msg, msgtype: str = _IMAGE) -> np.ndarray:
    """A colour message's image: (H, W, 3) RGB or (H, W) grey ``uint8``.

    Parameters
    ----------
    msg : sensor_msgs/Image or sensor_msgs/CompressedImage
        As ``rosbags`` deserialises it; encodings :data:`COLOR_ENCODINGS`, or a JPEG or PNG.
    msgtype : str
        ``"sensor_msgs/msg/Image"`` or ``"sensor_msgs/msg/CompressedImage"``.
    """
    import cv2

    if msgtype == _COMPRESSED:
        image = _decode_png(np.asarray(msg.data, dtype=np.uint8), f"compressed colour image (format {msg.format!r})")
        if image.dtype != np.uint8:
            raise ValueError(f"compressed colour image (format {msg.format!r}) is {image.dtype}, expected 8-bit")
        if image.ndim == 2:
            return image
        return cv2.cvtColor(image, cv2.COLOR_BGRA2RGB if image.shape[2] == 4 else cv2.COLOR_BGR2RGB)
    if msg.encoding not in COLOR_ENCODINGS:
        raise ValueError(f"unknown colour encoding {msg.encoding!r}: expected one of {', '.join(COLOR_ENCODINGS)}")
    channels = COLOR_ENCODINGS[msg.encoding]
    pixels = _rows(msg, channels, 1).reshape(int(msg.height), int(msg.width), channels)
    if channels == 1:
        return pixels[:, :, 0].copy()
    rgb = pixels[:, :, :3] if msg.encoding.startswith("rgb") else pixels[:, :, 2::-1]
    return np.ascontiguousarray(rgb)


def decode_depth(msg, msgtype: str = _IMAGE) -> tuple[np.ndarray, float]:
    """A depth message's raw image and its unit: ((H, W) uint16 or float32, raw units per metre).

    ``16UC1`` is millimetres (1000), ``32FC1`` metres (1; NaN where invalid);
    ``compressed_depth_image_transport``'s PNG format decodes to the same (its ``32FC1`` from the
    quantised inverse depth, as its decoder does).
    """
    if msgtype == _COMPRESSED:
        fmt = msg.format
        encoding = fmt.split(";")[0].strip()
        if "rvl" in fmt.lower():
            raise ValueError(f"compressed depth format {fmt!r}: RVL compression is not supported, only PNG")
        if encoding not in DEPTH_ENCODINGS:
            raise ValueError(f"unknown compressed depth encoding {encoding!r} (format {fmt!r}): expected one of "
                             f"{', '.join(DEPTH_ENCODINGS)}")
        data = np.asarray(msg.data, dtype=np.uint8)
        # The ConfigHeader precedes the PNG; some old publishers wrote 16UC1 without it.
        offset = _DEPTH_HEADER_BYTES if data[_DEPTH_HEADER_BYTES:_DEPTH_HEADER_BYTES + 8].tobytes() == _PNG_SIGNATURE else 0
        if offset == 0 and data[:8].tobytes() != _PNG_SIGNATURE:
            raise ValueError(f"compressed depth (format {fmt!r}) is not a PNG after its 12-byte header")
        image = _decode_png(data[offset:], f"compressed depth (format {fmt!r})")
        if image.dtype != np.uint16 or image.ndim != 2:
            raise ValueError(f"compressed depth (format {fmt!r}) is a {image.dtype} image of shape {image.shape}, "
                             "expected single-channel 16-bit")
        if encoding == "16UC1":
            return image, DEPTH_ENCODINGS["16UC1"]
        if offset == 0:
            raise ValueError(f"compressed depth (format {fmt!r}) has no header with its quantisation parameters")
        quant_a, quant_b = np.frombuffer(data[4:12].tobytes(), dtype="<f4")
        with np.errstate(divide="ignore"):
            metres = (quant_a / (image.astype(np.float32) - quant_b)).astype(np.float32)
        metres[image == 0] = np.nan
        return metres, DEPTH_ENCODINGS["32FC1"]
    if msg.encoding not in DEPTH_ENCODINGS:
        raise ValueError(f"unknown depth encoding {msg.encoding!r}: expected one of {', '.join(DEPTH_ENCODINGS)}")
    dtype = np.dtype(np.uint16 if msg.encoding == "16UC1" else np.float32).newbyteorder(">" if msg.is_bigendian else "<")
    raw = _rows(msg, 1, dtype.itemsize).copy().view(dtype).reshape(int(msg.height), int(msg.width))
    return raw.astype(dtype.newbyteorder("=")), DEPTH_ENCODINGS[msg.encoding]


@dataclass(frozen=True, eq=False, kw_only=True)
class BagFrameRef(FrameRef):
    """One colour + depth message pair of a bag (:class:`FrameRef`; ``color`` and ``depth`` are the bag's path).

    Attributes
    ----------
    color_topic, depth_topic : str
    color_time, depth_time : int
        The messages' times in the bag (ns), by which they are read.
    color_stamp, depth_stamp : int
        Their ``header.stamp`` (ns); ``name`` is the colour stamp as ``"<sec>.<nanosec>"``.
    camera_frame_id : str
        The colour images' ``header.frame_id``.
    world_frame_id : str or None
        The frame ``pose`` maps into (the tf tree's root, or the pose topic's ``header.frame_id``).
    """

    color_topic: str = ""
    depth_topic: str = ""
    color_time: int = 0
    depth_time: int = 0
    color_stamp: int = 0
    depth_stamp: int = 0
    camera_frame_id: str = ""
    world_frame_id: str | None = None

    @property
    def bag(self) -> Path:
        return Path(self.color)

    def frame(self, strict: bool = False) -> Frame:
        """Read the two messages from the bag and build the :class:`~scenecut3d.Frame` (``ValueError`` naming them)."""
        what = f"frame {self.name} of {os.fspath(self.bag)!r}"
        color_msg, color_type = _read_message(self.bag, self.color_topic, self.color_time, self.color_stamp)
        depth_msg, depth_type = _read_message(self.bag, self.depth_topic, self.depth_time, self.depth_stamp)
        try:
            color = decode_color(color_msg, color_type)
            depth, _ = decode_depth(depth_msg, depth_type)
        except ValueError as e:
            raise ValueError(f"{what}: {e}") from None
        source = f"depth message {self.depth_topic} {_stamp_name(self.depth_stamp)} of {os.fspath(self.bag)!r}"
        frame = Frame._build(color, depth, self.intrinsics, self.depth_scale, strict, source)
        frame.source.update(bag=os.path.abspath(self.bag), color=f"{self.color_topic} {_stamp_name(self.color_stamp)}",
                            depth=f"{self.depth_topic} {_stamp_name(self.depth_stamp)}")
        return frame


class BagSequence(Sequence):
    """The frames of a bag (:class:`Sequence` of :class:`BagFrameRef`, ``kind`` ``"bag"``).

    Attributes
    ----------
    pairing : dict
        ``color_topic``, ``depth_topic``, ``camera_info_topic``, ``pose_source``, ``max_time_difference_s``,
        ``color_messages``, ``depth_messages``, ``pairs``, ``unpaired_color``, ``unpaired_depth``
        and ``poses`` (frames with a pose).
    """

    def __init__(self, root, frames=(), pairing=None):
        super().__init__(root, "bag", frames)
        self.pairing = dict(pairing or {})

    def pairing_report(self) -> str:
        """:func:`pairing_report` of :attr:`pairing`."""
        return pairing_report(self.pairing)


def pairing_report(pairing: dict) -> str:
    """One line for people of a :attr:`BagSequence.pairing`: messages, pairs, unpaired, poses."""
    p = pairing
    line = (f"bag: {p['color_topic']} ({p['color_messages']} messages) and {p['depth_topic']} ({p['depth_messages']}): "
            f"{p['pairs']} frames within {p['max_time_difference_s'] * 1000:g} ms, {p['unpaired_color']} colour and "
            f"{p['unpaired_depth']} depth messages unpaired")
    if p.get("pose_source"):
        line += f"; {p['poses']} of {p['pairs']} frames posed from {p['pose_source']}"
    return line


def _read_message(bag: Path, topic: str, time: int, stamp: int):
    """The message of ``topic`` logged at ``time`` (ns) with header stamp ``stamp``, and its type, from a per-process open bag."""
    key = os.path.abspath(bag)
    with _open_bags_lock:
        reader = _open_bags.pop(key, None)
        if reader is None:
            reader = _open(Path(key))
            while len(_open_bags) >= _MAX_OPEN_BAGS:
                _open_bags.popitem(last=False)[1].close()
        _open_bags[key] = reader  # most recently used last
        connections = [c for c in reader.connections if c.topic == topic]
        try:
            raws = [(c.msgtype, raw) for c, _, raw in reader.messages(connections, start=time, stop=time + 1)]
        except Exception as e:  # noqa: BLE001 - rosbags' own errors for a damaged bag
            raise ValueError(f"cannot read {topic} at {_stamp_name(stamp)} from {os.fspath(bag)!r}: {e}") from None
    for msgtype, raw in raws:
        msg = reader.deserialize(raw, msgtype)
        if _stamp(msg.header) == stamp:
            return msg, msgtype
    raise ValueError(f"{os.fspath(bag)!r} has no {topic} message stamped {_stamp_name(stamp)} at bag time {time} "
                     "(was the bag changed after it was read?)")


def _topic_list(reader) -> str:
    return "; ".join(f"{name} ({info.msgtype}, {info.msgcount} messages)" for name, info in sorted(reader.topics.items()))


def _topics_of(reader, msgtypes) -> list[str]:
    return sorted(name for name, info in reader.topics.items() if info.msgtype in msgtypes)


def _check_topic(reader, bag: Path, topic: str, option: str, msgtypes) -> None:
    info = reader.topics.get(topic)
    if info is None:
        raise ValueError(f"bag {os.fspath(bag)!r} has no topic {topic!r} ({option}); its topics: {_topic_list(reader)}")
    if info.msgtype not in msgtypes:
        raise ValueError(f"topic {topic!r} ({option}) of {os.fspath(bag)!r} is {info.msgtype}, expected "
                         f"{' or '.join(msgtypes)}")


def _scan_images(reader, topic: str) -> tuple[str, list]:
    """The topic's type and (bag time, header stamp, encoding, frame id) of each of its messages."""
    out, msgtype = [], reader.topics[topic].msgtype
    connections = [c for c in reader.connections if c.topic == topic]
    for connection, time, raw in reader.messages(connections):
        msg = reader.deserialize(raw, connection.msgtype)
        out.append((time, _stamp(msg.header), _encoding(msgtype, msg), msg.header.frame_id))
    return msgtype, out


def _first_kind(reader, topic: str) -> str | None:
    connections = [c for c in reader.connections if c.topic == topic]
    for connection, _, raw in reader.messages(connections):
        return _kind(connection.msgtype, _encoding(connection.msgtype, reader.deserialize(raw, connection.msgtype)))
    return None


def _choose_images(reader, bag: Path, color_topic, depth_topic) -> tuple[str, str]:
    images = (_IMAGE, _COMPRESSED)
    for topic, option in ((color_topic, "color_topic, --color-topic"), (depth_topic, "depth_topic, --depth-topic")):
        if topic is not None:
            _check_topic(reader, bag, topic, option, images)
    if color_topic is None or depth_topic is None:
        kinds = {topic: _first_kind(reader, topic) for topic in _topics_of(reader, images)
                 if topic not in (color_topic, depth_topic)}
        chosen = []
        for topic, kind, option in ((color_topic, "color", "color_topic (--color-topic)"),
                                    (depth_topic, "depth", "depth_topic (--depth-topic)")):
            if topic is None:
                candidates = [t for t, k in kinds.items() if k == kind]
                if len(candidates) != 1:
                    found = f"{len(candidates)} {kind} image topics ({', '.join(candidates)})" if candidates else f"no {kind} image topic"
                    raise ValueError(f"bag {os.fspath(bag)!r} has {found}: pass {option}; its topics: {_topic_list(reader)}")
                topic = candidates[0]
            chosen.append(topic)
        color_topic, depth_topic = chosen
    if color_topic == depth_topic:
        raise ValueError(f"the colour and depth topics are both {color_topic!r}")
    return color_topic, depth_topic


def _check_encodings(bag: Path, topic: str, msgtype: str, messages: list, kind: str) -> float:
    """The unit (raw units per metre) of a topic's messages, checking that each is of ``kind``."""
    units = set()
    for _, stamp, encoding, _ in messages:
        found = _kind(msgtype, encoding)
        if found != kind:
            known = ", ".join(COLOR_ENCODINGS if kind == "color" else DEPTH_ENCODINGS)
            got = f"{found} encoding" if found else "unknown encoding"
            raise ValueError(f"{topic} of {os.fspath(bag)!r} has a message ({_stamp_name(stamp)}) in {got} {encoding!r}; "
                             f"{kind} images must be {known}" + (" or a CompressedImage" if kind == "color" else
                                                                  " or a compressedDepth PNG"))
        if kind == "depth":
            units.add(DEPTH_ENCODINGS.get(encoding.split(";")[0].strip()))
    if len(units) > 1:
        raise ValueError(f"{topic} of {os.fspath(bag)!r} mixes 16UC1 and 32FC1 depth")
    return units.pop() if units else 1.0


def _camera_info(reader, bag: Path, topic, color_topic: str, depth_topic: str) -> tuple[str | None, Intrinsics | None]:
    """The CameraInfo topic used and the intrinsics of its first message (None, None without one)."""
    if topic is not None:
        _check_topic(reader, bag, topic, "camera_info_topic, --camera-info-topic", (_CAMERA_INFO,))
    else:
        infos = _topics_of(reader, (_CAMERA_INFO,))
        siblings = [f"{t.rsplit('/', 1)[0]}/camera_info" for t in (color_topic, depth_topic)]
        topic = next((t for t in siblings if t in infos), infos[0] if len(infos) == 1 else None)
        if topic is None:
            return None, None
    connections = [c for c in reader.connections if c.topic == topic]
    for connection, _, raw in reader.messages(connections):
        msg = reader.deserialize(raw, connection.msgtype)
        k = np.asarray(msg.k if hasattr(msg, "k") else msg.K, dtype=float)
        try:
            if k.shape != (9,):
                raise ValueError(f"K has {k.size} values, expected 9")
            return topic, Intrinsics(int(msg.width), int(msg.height), k[0], k[4], k[2], k[5])
        except (TypeError, ValueError) as e:
            raise ValueError(f"bad CameraInfo on {topic} of {os.fspath(bag)!r} (an uncalibrated camera?): {e}; "
                             "pass intrinsics or a camera (--intrinsics, --camera)") from None
    return None, None


class _Track:
    """Poses over time: ``at(t)`` interpolates translation linearly and rotation by slerp, never extrapolates."""

    def __init__(self, times, translations, quaternions):
        from scipy.spatial.transform import Rotation, Slerp

        times = np.asarray(times, dtype=np.int64)
        order = np.argsort(times, kind="stable")
        times, keep = np.unique(times[order][::-1], return_index=True)  # the last of equal times
        order = order[::-1][keep]
        self.times = times
        self.translations = np.asarray(translations, dtype=float)[order]
        self.rotations = Rotation.from_quat(np.asarray(quaternions, dtype=float)[order])
        self.slerp = Slerp((times - times[0]) * 1e-9, self.rotations) if len(times) > 1 else None

    def at(self, t: int) -> np.ndarray | None:
        if not self.times[0] <= t <= self.times[-1]:
            return None
        pose = np.eye(4)
        if self.slerp is None:
            pose[:3, :3], pose[:3, 3] = self.rotations[0].as_matrix(), self.translations[0]
            return pose
        k = min(int(np.searchsorted(self.times, t, side="right")) - 1, len(self.times) - 2)
        w = (t - self.times[k]) / (self.times[k + 1] - self.times[k])
        pose[:3, :3] = self.slerp([(t - self.times[0]) * 1e-9]).as_matrix()[0]
        pose[:3, 3] = (1 - w) * self.translations[k] + w * self.translations[k + 1]
        return pose


def _vector(v) -> list:
    return [v.x, v.y, v.z]


def _quaternion(q) -> list:
    return [q.x, q.y, q.z, q.w]


def _pose_track(reader, bag: Path, topic: str) -> tuple[_Track, str]:
    _check_topic(reader, bag, topic, "pose_topic, --pose-topic", (_POSE,))
    times, translations, quaternions, frames = [], [], [], set()
    for connection, _, raw in reader.messages([c for c in reader.connections if c.topic == topic]):
        msg = reader.deserialize(raw, connection.msgtype)
        times.append(_stamp(msg.header))
        translations.append(_vector(msg.pose.position))
        quaternions.append(_quaternion(msg.pose.orientation))
        frames.add(msg.header.frame_id)
    if not times:
        raise ValueError(f"pose topic {topic!r} of {os.fspath(bag)!r} has no messages")
    return _Track(times, translations, quaternions), ",".join(sorted(frames))


class _PoseTopic:
    """A PoseStamped topic's poses: the colour camera's, whatever the image's frame id."""

    def __init__(self, track: _Track, world: str):
        self.track, self.world = track, world

    def pose(self, frame: str, t: int) -> np.ndarray | None:
        return self.track.at(t)

    def root(self, frame: str) -> str:
        return self.world


class _TfTree:
    """The transforms of a bag's ``tf2_msgs/TFMessage`` topics: each child frame's parent and its track."""

    def __init__(self, reader, bag: Path):
        samples = collections.defaultdict(list)  # child -> [(time, translation, quaternion)]
        parents = {}
        for topic in _topics_of(reader, (_TF,)):
            static = "static" in topic
            for connection, _, raw in reader.messages([c for c in reader.connections if c.topic == topic]):
                for transform in reader.deserialize(raw, connection.msgtype).transforms:
                    child, parent = transform.child_frame_id.lstrip("/"), transform.header.frame_id.lstrip("/")
                    if parents.setdefault(child, parent) != parent:
                        raise ValueError(f"the tf tree of {os.fspath(bag)!r} gives frame {child!r} two parents, "
                                         f"{parents[child]!r} and {parent!r}")
                    # a static transform holds at every time
                    stamp = -1 if static else _stamp(transform.header)
                    samples[child].append((stamp, _vector(transform.transform.translation),
                                           _quaternion(transform.transform.rotation)))
        self.parents, self.tracks, self.static = parents, {}, set()
        for child, values in samples.items():
            dynamic = [v for v in values if v[0] != -1]
            if not dynamic:
                self.static.add(child)
                dynamic = [(0, *values[-1][1:])]
            self.tracks[child] = _Track(*zip(*dynamic))

    def root(self, frame: str) -> str:
        seen = set()
        while frame in self.parents and frame not in seen:
            seen.add(frame)
            frame = self.parents[frame]
        return frame

    def pose(self, frame: str, t: int) -> np.ndarray | None:
        """``frame``-to-root at ``t`` (ns); None for a frame not in the tree, in a cycle, or where a
        transform on the way is not known at ``t``."""
        if frame not in self.parents:
            return None
        pose, seen = np.eye(4), set()
        while frame in self.parents:
            if frame in seen:
                return None
            seen.add(frame)
            track = self.tracks[frame]
            step = track.at(track.times[0] if frame in self.static else t)
            if step is None:
                return None
            pose = step @ pose
            frame = self.parents[frame]
        return pose


def read_bag(path, *, color_topic: str | None = None, depth_topic: str | None = None,
             camera_info_topic: str | None = None, pose_topic: str | None = None,
             max_time_difference: float = DEFAULT_MAX_TIME_DIFFERENCE, intrinsics=None, camera: str | None = None,
             depth_scale: float | None = None) -> BagSequence:
    """The colour + depth frames of a ROS 1 ``.bag`` or a ROS 2 bag folder (see the module documentation).

    Parameters
    ----------
    path : str or path-like
    color_topic, depth_topic : str, optional
        ``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage`` topics; found when the bag has
        one of each kind.
    camera_info_topic : str, optional
        ``sensor_msgs/CameraInfo`` topic of the colour camera; default the ``camera_info`` beside
        the colour (or depth) topic, else the bag's only one.
    pose_topic : str, optional
        ``geometry_msgs/PoseStamped`` of the colour camera; default the tf topics, if any.
    max_time_difference : float
        Largest ``header.stamp`` difference (s) of a colour and a depth message paired into a frame.
    intrinsics, camera : optional
        Replace the CameraInfo intrinsics, as for :func:`~scenecut3d.datasets.folder.read_folder`.
        Without either nor a CameraInfo, 640×480 frames get Open3D's PrimeSense camera.
    depth_scale : float, optional
        Raw depth units per metre; default the ``intrinsics`` file's, else the encoding's unit.

    Returns
    -------
    BagSequence
        One :class:`BagFrameRef` per pair, in stamp order, with its pose where known.

    Raises
    ------
    ImportError
        Without ``rosbags`` (``pip install 'scenecut3d[ros]'``).
    ValueError
        An unreadable bag; a missing, ambiguous or wrongly typed topic (the message lists the
        bag's topics and types); an unknown encoding; no pair within ``max_time_difference``; bad
        CameraInfo intrinsics; images of another size than the intrinsics.
    """
    bag = Path(path)
    max_time_difference = positive_number(max_time_difference, "max_time_difference")
    if intrinsics is not None and camera is not None:
        raise ValueError("give intrinsics or a camera name, not both")
    given, file_scale = _as_intrinsics(intrinsics)
    if camera is not None:
        given = camera_intrinsics(camera)
    scale = None if depth_scale is None else _check_scale(depth_scale, "argument")
    with contextlib.closing(_open(bag)) as reader:
        color_topic, depth_topic = _choose_images(reader, bag, color_topic, depth_topic)
        color_type, colors = _scan_images(reader, color_topic)
        depth_type, depths = _scan_images(reader, depth_topic)
        _check_encodings(bag, color_topic, color_type, colors, "color")
        unit = _check_encodings(bag, depth_topic, depth_type, depths, "depth")
        info_topic, info_intrinsics = (None, None) if given is not None else _camera_info(
            reader, bag, camera_info_topic, color_topic, depth_topic)
        poses, pose_source = None, None
        if pose_topic is not None:
            poses, pose_source = _PoseTopic(*_pose_track(reader, bag, pose_topic)), pose_topic
        elif _topics_of(reader, (_TF,)):
            poses, pose_source = _TfTree(reader, bag), ", ".join(_topics_of(reader, (_TF,)))
    if not colors or not depths:
        raise ValueError(f"bag {os.fspath(bag)!r} has no messages on {color_topic if not colors else depth_topic}")
    pairs = associate(np.array([m[1] for m in colors]) * 1e-9, np.array([m[1] for m in depths]) * 1e-9,
                      max_time_difference)
    if not len(pairs):
        gap = min(abs(c[1] - d[1]) for c in colors[:1000] for d in depths[:1000]) * 1e-9
        raise ValueError(f"bag {os.fspath(bag)!r}: no {color_topic} and {depth_topic} messages stamped within "
                         f"{max_time_difference * 1000:g} ms of each other (the closest are {gap * 1000:.3g} ms apart): "
                         "pass a larger max_time_difference (--max-time-difference, in seconds), or check the topics")
    cam = given or info_intrinsics
    size = _first_size(bag, color_topic, colors[pairs[0][0]])
    if cam is None:
        cam = Intrinsics.primesense()
        if size != (cam.width, cam.height):
            raise ValueError(f"no camera for the {size[0]}×{size[1]} images of {os.fspath(bag)!r} (no CameraInfo "
                             "topic; Open3D's default camera is 640×480 only): pass camera_info_topic, intrinsics or "
                             "a camera (--camera-info-topic, --intrinsics, --camera)")
    elif size != (cam.width, cam.height):
        source = f"CameraInfo on {info_topic}" if given is None else "the given camera"
        raise ValueError(f"the images of {color_topic} in {os.fspath(bag)!r} are {size[0]}×{size[1]} but {source} is "
                         f"{cam.width}×{cam.height}")
    frame_scale = next(s for s in (scale, file_scale, unit) if s is not None)
    frames, posed = [], 0
    names = set()
    for i, j in pairs:
        (c_time, c_stamp, _, frame_id), (d_time, d_stamp, _, _) = colors[i], depths[j]
        name = _stamp_name(c_stamp)
        if name in names:  # two colour messages of one stamp: the first makes the frame
            continue
        names.add(name)
        pose = None if poses is None else poses.pose(frame_id.lstrip("/"), c_stamp)
        posed += pose is not None
        world_id = None if pose is None else poses.root(frame_id.lstrip("/"))
        frames.append(BagFrameRef(
            dataset=bag.absolute().name, name=name, color=bag, depth=bag, intrinsics=cam, depth_scale=frame_scale,
            pose=pose, timestamp=c_stamp * 1e-9, color_topic=color_topic, depth_topic=depth_topic, color_time=c_time,
            depth_time=d_time, color_stamp=c_stamp, depth_stamp=d_stamp, camera_frame_id=frame_id, world_frame_id=world_id))
    pairing = {"color_topic": color_topic, "depth_topic": depth_topic, "camera_info_topic": info_topic,
               "pose_source": pose_source, "max_time_difference_s": max_time_difference,
               "color_messages": len(colors), "depth_messages": len(depths), "pairs": len(frames),
               "unpaired_color": len(colors) - len(frames), "unpaired_depth": len(depths) - len(frames),
               "poses": posed}
    return BagSequence(bag, frames, pairing)


def _first_size(bag: Path, topic: str, message) -> tuple[int, int]:
    time, stamp = message[0], message[1]
    msg, msgtype = _read_message(bag, topic, time, stamp)
    image = decode_color(msg, msgtype)
    return image.shape[1], image.shape[0]
