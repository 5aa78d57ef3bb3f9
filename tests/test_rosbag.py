"""ROS 1 and ROS 2 bags (scenecut3d.datasets.rosbag) through batch segmentation.

Every bag is written by the test with rosbags' own writers (ROS 1 ``.bag``, ROS 2 sqlite3 and
mcap) from the generated 320×240 scene, and segmented frames are compared with the same frames
written as PNGs by the package's own writer (:func:`scenecut3d.synthetic.write_scene`).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import json
import multiprocessing
import pickle
import sys

import numpy as np
import pytest
from PIL import Image

pytest.importorskip("rosbags", reason="the ROS bag tests need rosbags: pip install 'scenecut3d[ros]'")

import cv2  # noqa: E402
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from scenecut3d.batch import segment_dataset  # noqa: E402
from scenecut3d.cli import main  # noqa: E402
from scenecut3d.datasets import open_dataset  # noqa: E402
from scenecut3d.datasets.rosbag import BagFrameRef, decode_color, decode_depth, read_bag  # noqa: E402
from scenecut3d.synthetic import write_scene  # noqa: E402

try:
    from rosbags.rosbag2 import StoragePlugin
except ImportError:  # rosbags before 0.10 writes sqlite3 only
    StoragePlugin = None

TS1, TS2 = get_typestore(Stores.ROS1_NOETIC), get_typestore(Stores.ROS2_HUMBLE)
if "tf2_msgs/msg/TFMessage" not in TS1.types:  # Noetic's store lacks tf2_msgs; its definition, as ROS 1 has it
    TS1.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
T0 = 1_700_000_000_123_456_789  # ns
PERIOD = 100_000_000  # 10 Hz
LAYOUTS = ["ros1", "ros2-sqlite3"] + (["ros2-mcap"] if StoragePlugin is not None and hasattr(StoragePlugin, "MCAP") else [])
COLOR, DEPTH, INFO = "/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw", "/camera/color/camera_info"


def stamp_name(stamp):
    return f"{stamp // 10**9}.{stamp % 10**9:09d}"


def depth_mm(scene):
    """The scene's depth as write_scene's 16-bit PNG holds it."""
    return np.clip(np.round(np.nan_to_num(scene.depth.astype(np.float64)) * 1000.0), 0, 65535).astype(np.uint16)


class Bag:
    """Messages to write: ``add(topic, msgtype, stamp, **fields)``; ``write(path, layout)``."""

    def __init__(self):
        self.messages = []

    def add(self, topic, msgtype, stamp, time=None, **fields):
        self.messages.append((topic, msgtype, stamp, stamp if time is None else time, fields))

    def write(self, path, layout):
        ts = TS1 if layout == "ros1" else TS2
        if layout == "ros1":
            writer = Writer1(path)
        elif layout == "ros2-sqlite3":
            writer = Writer2(path, version=8) if StoragePlugin is None else Writer2(path, version=8,
                                                                                    storage_plugin=StoragePlugin.SQLITE3)
        else:
            writer = Writer2(path, version=8, storage_plugin=StoragePlugin.MCAP)
        with writer:
            connections = {}
            for topic, msgtype, stamp, time, fields in sorted(self.messages, key=lambda m: m[3]):
                if topic not in connections:
                    connections[topic] = writer.add_connection(topic, msgtype, typestore=ts)
                msg = build(ts, msgtype, stamp, fields)
                data = ts.serialize_ros1(msg, msgtype) if layout == "ros1" else ts.serialize_cdr(msg, msgtype)
                writer.write(connections[topic], time, data)
        return path


def header(ts, stamp, frame_id="camera_color_optical_frame"):
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    extra = {"seq": 0} if ts is TS1 else {}
    return Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=frame_id, **extra)


def build(ts, msgtype, stamp, fields):
    """A message of ``msgtype`` from convenient fields (see the ``*_fields`` helpers)."""
    types = ts.types
    if msgtype == "tf2_msgs/msg/TFMessage":
        return types[msgtype](transforms=[build(ts, "geometry_msgs/msg/TransformStamped", t["stamp"], t)
                                          for t in fields["transforms"]])
    if msgtype == "geometry_msgs/msg/TransformStamped":
        translation = types["geometry_msgs/msg/Vector3"](*fields["translation"])
        rotation = types["geometry_msgs/msg/Quaternion"](*fields["quaternion"])
        return types[msgtype](header=header(ts, stamp, fields["parent"]), child_frame_id=fields["child"],
                              transform=types["geometry_msgs/msg/Transform"](translation=translation, rotation=rotation))
    if msgtype == "geometry_msgs/msg/PoseStamped":
        pose = types["geometry_msgs/msg/Pose"](position=types["geometry_msgs/msg/Point"](*fields["translation"]),
                                               orientation=types["geometry_msgs/msg/Quaternion"](*fields["quaternion"]))
        return types[msgtype](header=header(ts, stamp, fields["parent"]), pose=pose)
    if msgtype == "sensor_msgs/msg/CameraInfo":
        intr = fields["intrinsics"]
        k = np.array([intr.fx, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1], dtype=np.float64)
        roi = types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        names = ("D", "K", "R", "P") if ts is TS1 else ("d", "k", "r", "p")
        arrays = dict(zip(names, (np.zeros(5), k, np.eye(3).ravel(), np.zeros(12))))
        return types[msgtype](header=header(ts, stamp), height=intr.height, width=intr.width,
                              distortion_model="plumb_bob", binning_x=0, binning_y=0, roi=roi, **arrays)
    if msgtype == "sensor_msgs/msg/CompressedImage":
        return types[msgtype](header=header(ts, stamp, fields.get("frame_id", "camera_color_optical_frame")),
                              format=fields["format"], data=np.frombuffer(fields["data"], dtype=np.uint8))
    image = np.ascontiguousarray(fields["image"])
    big = fields.get("bigendian", False)
    if image.dtype.itemsize > 1:
        image = image.astype(image.dtype.newbyteorder(">" if big else "<"))
    rows = image.reshape(image.shape[0], -1).view(np.uint8)
    pad = fields.get("pad", 0)
    rows = np.concatenate([rows, np.zeros((rows.shape[0], pad), np.uint8)], axis=1)
    return types[msgtype](header=header(ts, stamp, fields.get("frame_id", "camera_color_optical_frame")),
                          height=image.shape[0], width=image.shape[1], encoding=fields["encoding"],
                          is_bigendian=int(big), step=rows.shape[1], data=rows.ravel())


def image(encoding, array, **extra):
    return {"encoding": encoding, "image": array, **extra}


def color_fields(rgb, encoding="rgb8"):
    if encoding == "rgb8":
        return image("rgb8", rgb)
    if encoding == "bgr8":
        return image("bgr8", rgb[:, :, ::-1])
    if encoding == "rgba8":
        return image("rgba8", np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)]))
    if encoding == "bgra8":
        return image("bgra8", np.dstack([rgb[:, :, ::-1], np.full(rgb.shape[:2], 7, np.uint8)]))
    if encoding == "mono8":
        return image("mono8", rgb[:, :, 1])
    ok, data = cv2.imencode(f".{encoding}", rgb[:, :, ::-1])
    assert ok
    return {"format": f"rgb8; {encoding} compressed bgr8", "data": data.tobytes()}


def compressed_depth_fields(depth, encoding="16UC1", quantization=100.0, depth_max=10.0):
    """compressed_depth_image_transport's PNG format: a 12-byte ConfigHeader, then the PNG."""
    if encoding == "16UC1":
        params, png_image = (0.0, 0.0), depth
    else:
        a = quantization * (quantization + 1.0)
        b = 1.0 - a / depth_max
        with np.errstate(divide="ignore", invalid="ignore"):
            inverse = np.where(np.isfinite(depth) & (depth > 0), a / depth + b, 0)
        params, png_image = (a, b), np.clip(inverse, 0, 65535).astype(np.uint16)
    ok, data = cv2.imencode(".png", png_image)
    assert ok
    config = np.array([0], "<i4").tobytes() + np.array(params, "<f4").tobytes()
    return {"format": f"{encoding}; compressedDepth png", "data": config + data.tobytes()}


def mirrored(scene):
    """A second frame: the scene mirrored left-right (the default intrinsics are symmetric)."""
    flip = np.s_[:, ::-1]
    return dataclasses.replace(scene, color=np.ascontiguousarray(scene.color[flip]),
                               depth=np.ascontiguousarray(scene.depth[flip]),
                               instances=np.ascontiguousarray(scene.instances[flip]))


@pytest.fixture(scope="module")
def scenes(small_scene):
    return [small_scene, mirrored(small_scene)]


@pytest.fixture(scope="module")
def png_labels(tmp_path_factory, scenes):
    """Labels of the scenes segmented from a folder of PNGs, by frame index."""
    root = tmp_path_factory.mktemp("pngs")
    for k, scene in enumerate(scenes):
        write_scene(scene, root / "data", f"f{k}")
    summary = segment_dataset(root / "data", root / "out", workers=1)
    assert summary.ok and len(summary.done) == 2
    return [np.asarray(Image.open(root / "out" / f"f{k}" / "labels.png")) for k in range(len(scenes))]


def rgbd_bag(scenes, color="rgb8", depth="16UC1", extra_color=(), extra_depth=(), jitter=3_000_000, info=True):
    """A bag of the scenes, colour stamped every 100 ms, depth ``jitter`` later, plus unpaired stamps."""
    bag = Bag()
    color_type = "sensor_msgs/msg/CompressedImage" if color in ("png", "jpg") else "sensor_msgs/msg/Image"

    def add_depth(scene, stamp):
        mm = depth_mm(scene)
        if depth == "16UC1":
            bag.add(DEPTH, "sensor_msgs/msg/Image", stamp, **image("16UC1", mm))
        elif depth == "32FC1":
            metres = (mm.astype(np.float64) / 1000.0).astype(np.float32)
            metres[mm == 0] = np.nan
            bag.add(DEPTH, "sensor_msgs/msg/Image", stamp, **image("32FC1", metres))
        else:
            bag.add(DEPTH, "sensor_msgs/msg/CompressedImage", stamp, **compressed_depth_fields(mm))

    for k, scene in enumerate(scenes):
        stamp = T0 + k * PERIOD
        bag.add(COLOR, color_type, stamp, **color_fields(scene.color, color))
        add_depth(scene, stamp + jitter)
        if info:
            bag.add(INFO, "sensor_msgs/msg/CameraInfo", stamp, intrinsics=scene.intrinsics)
    for stamp in extra_color:
        bag.add(COLOR, color_type, stamp, **color_fields(scenes[0].color, color))
    for stamp in extra_depth:
        add_depth(scenes[0], stamp)
    return bag


def bag_path(tmp_path, layout, name="recording"):
    return tmp_path / (f"{name}.bag" if layout == "ros1" else name)


# -- the frames of a bag segment as the same frames given as PNGs ----------------------------------

# colour and depth encodings per layout: together every lossless encoding is segmented once
ENCODINGS = {"ros1": ("rgb8", "16UC1"), "ros2-sqlite3": ("bgr8", "32FC1"), "ros2-mcap": ("png", "compressedDepth")}


@pytest.mark.parametrize("layout", LAYOUTS)
def test_bag_frames_segment_as_pngs(tmp_path, layout, scenes, png_labels):
    color, depth = ENCODINGS[layout]
    # one colour message and one depth message with nothing within 20 ms
    path = rgbd_bag(scenes, color, depth, extra_color=[T0 + 5 * PERIOD], extra_depth=[T0 + 7 * PERIOD]).write(
        bag_path(tmp_path, layout), layout)
    seq = open_dataset(path)  # auto-detected: kind, topics, CameraInfo
    assert seq.kind == "bag"
    names = [stamp_name(T0), stamp_name(T0 + PERIOD)]
    assert [f.name for f in seq] == names
    assert seq[0].intrinsics == scenes[0].intrinsics
    assert seq.pairing["color_topic"] == COLOR and seq.pairing["depth_topic"] == DEPTH
    assert seq.pairing["camera_info_topic"] == INFO
    assert (seq.pairing["pairs"], seq.pairing["unpaired_color"], seq.pairing["unpaired_depth"]) == (2, 1, 1)
    summary = segment_dataset(seq, tmp_path / "out", workers=1)
    assert summary.ok and len(summary.done) == 2
    for name, expected in zip(names, png_labels):
        labels = np.asarray(Image.open(tmp_path / "out" / name / "labels.png"))
        np.testing.assert_array_equal(labels, expected)
    data = json.loads((tmp_path / "out" / "batch_summary.json").read_text())
    assert data["pairing"]["unpaired_color"] == 1 and data["pairing"]["pairs"] == 2
    source = json.loads((tmp_path / "out" / names[0] / "segments.json").read_text())["source"]
    assert source["color"] == f"{COLOR} {names[0]}" and source["bag"] == str(path.absolute())
    assert "pose" not in json.loads((tmp_path / "out" / names[0] / "segments.json").read_text())


def test_frames_load_in_spawned_worker_processes(tmp_path, scenes):
    """The references travel to other processes (pickled) and re-open the bag there."""
    path = rgbd_bag(scenes).write(tmp_path / "recording.bag", "ros1")
    seq = read_bag(path)
    ref = pickle.loads(pickle.dumps(seq[1]))
    assert isinstance(ref, BagFrameRef) and ref == seq[1] and ref != seq[0]
    here = seq[1].frame()
    context = multiprocessing.get_context("spawn")  # as the local engine's pool
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=context) as pool:
        there = pool.submit(ref.frame).result()
    np.testing.assert_array_equal(there.xyz, here.xyz)
    np.testing.assert_array_equal(there.color, here.color)


def test_dask_workers_read_the_bag(tmp_path, scenes, png_labels):
    """A Dask worker process with two threads, which share its open bag."""
    distributed = pytest.importorskip("distributed")
    path = rgbd_bag(scenes, "png", "compressedDepth").write(tmp_path / "recording", "ros2-sqlite3")
    with distributed.LocalCluster(n_workers=1, processes=True, threads_per_worker=2, host="127.0.0.1",
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        summary = segment_dataset(path, tmp_path / "out", client=client)
    assert summary.ok and len(summary.done) == 2 and summary.engine.startswith("dask")
    for ref, expected in zip(read_bag(path), png_labels):
        np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "out" / ref.name / "labels.png")), expected)


# -- decoding ---------------------------------------------------------------------------------------


def test_every_encoding_decodes(tmp_path, small_scene):
    rgb, mm = small_scene.color, depth_mm(small_scene)
    metres = (mm.astype(np.float64) / 1000.0).astype(np.float32)
    metres[mm == 0] = np.nan
    bag = Bag()
    for encoding in ("rgb8", "bgr8", "rgba8", "bgra8", "mono8", "png", "jpg"):
        msgtype = "sensor_msgs/msg/CompressedImage" if encoding in ("png", "jpg") else "sensor_msgs/msg/Image"
        bag.add(f"/color/{encoding}", msgtype, T0, **color_fields(rgb, encoding))
    bag.add("/color/padded", "sensor_msgs/msg/Image", T0, **image("rgb8", rgb, pad=5))
    bag.add("/depth/16UC1", "sensor_msgs/msg/Image", T0, **image("16UC1", mm))
    bag.add("/depth/16UC1_big", "sensor_msgs/msg/Image", T0, **image("16UC1", mm, bigendian=True, pad=2))
    bag.add("/depth/32FC1", "sensor_msgs/msg/Image", T0, **image("32FC1", metres))
    bag.add("/depth/compressed16", "sensor_msgs/msg/CompressedImage", T0, **compressed_depth_fields(mm))
    bag.add("/depth/compressed32", "sensor_msgs/msg/CompressedImage", T0, **compressed_depth_fields(metres, "32FC1"))
    path = bag.write(tmp_path / "encodings", "ros2-sqlite3")
    camera = small_scene.intrinsics.to_dict()

    def frame(color, depth):
        (ref,) = read_bag(path, color_topic=color, depth_topic=depth, intrinsics=camera)
        return ref.frame()

    reference = frame("/color/rgb8", "/depth/16UC1")
    np.testing.assert_array_equal(reference.color, rgb)
    for encoding in ("bgr8", "rgba8", "bgra8", "png", "padded"):
        np.testing.assert_array_equal(frame(f"/color/{encoding}", "/depth/16UC1").color, rgb, err_msg=encoding)
    np.testing.assert_array_equal(frame("/color/mono8", "/depth/16UC1").color, np.repeat(rgb[:, :, 1:2], 3, axis=2))
    assert np.abs(frame("/color/jpg", "/depth/16UC1").color.astype(int) - rgb).mean() < 8  # lossy
    for topic in ("/depth/16UC1_big", "/depth/32FC1", "/depth/compressed16"):
        np.testing.assert_array_equal(frame("/color/rgb8", topic).xyz, reference.xyz, err_msg=topic)
    quantised = frame("/color/rgb8", "/depth/compressed32")
    np.testing.assert_array_equal(quantised.valid, reference.valid)
    # inverse-depth quantisation: steps of z² / (q (q + 1)) with q = 100
    valid = reference.valid
    assert np.abs(quantised.depth[valid] - reference.depth[valid]).max() < 0.003


def test_decode_functions_reject_bad_messages():
    msg = TS2.types["sensor_msgs/msg/Image"](header=header(TS2, T0), height=2, width=3, encoding="yuv422",
                                             is_bigendian=0, step=6, data=np.zeros(12, np.uint8))
    with pytest.raises(ValueError, match="unknown colour encoding 'yuv422'"):
        decode_color(msg)
    with pytest.raises(ValueError, match="unknown depth encoding 'yuv422'"):
        decode_depth(msg)
    short = dataclasses.replace(msg, encoding="16UC1", data=np.zeros(5, np.uint8))
    with pytest.raises(ValueError, match="step 6 and 5 bytes"):
        decode_depth(short)
    compressed = TS2.types["sensor_msgs/msg/CompressedImage"](header=header(TS2, T0), format="jpeg",
                                                               data=np.frombuffer(b"not an image", np.uint8))
    with pytest.raises(ValueError, match="cannot decode the compressed colour image"):
        decode_color(compressed, "sensor_msgs/msg/CompressedImage")
    rvl = dataclasses.replace(compressed, format="16UC1; compressedDepth rvl")
    with pytest.raises(ValueError, match="RVL compression is not supported"):
        decode_depth(rvl, "sensor_msgs/msg/CompressedImage")


# -- bad input --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def bag1(tmp_path_factory, scenes):
    return rgbd_bag(scenes).write(tmp_path_factory.mktemp("bag1") / "recording.bag", "ros1")


def test_missing_topic_lists_the_bags_topics(bag1):
    with pytest.raises(ValueError, match=r"no topic '/camera/rgb' \(color_topic, --color-topic\); its topics: "
                                         r"/camera/aligned_depth_to_color/image_raw \(sensor_msgs/msg/Image, 2 messages\); "
                                         r"/camera/color/camera_info \(sensor_msgs/msg/CameraInfo, 2 messages\); "
                                         r"/camera/color/image_raw \(sensor_msgs/msg/Image, 2 messages\)"):
        read_bag(bag1, color_topic="/camera/rgb")
    with pytest.raises(ValueError, match=r"topic '/camera/color/camera_info' \(depth_topic, --depth-topic\).*is "
                                         r"sensor_msgs/msg/CameraInfo"):
        read_bag(bag1, depth_topic=INFO)


def test_ambiguous_topics_need_naming(tmp_path, scenes):
    bag = rgbd_bag(scenes)
    bag.add("/camera/infra1/image_rect_raw", "sensor_msgs/msg/Image", T0, **image("mono8", scenes[0].color[:, :, 0]))
    path = bag.write(tmp_path / "two.bag", "ros1")
    with pytest.raises(ValueError, match=r"2 color image topics \(/camera/color/image_raw, "
                                         r"/camera/infra1/image_rect_raw\): pass color_topic \(--color-topic\)"):
        read_bag(path)
    assert len(read_bag(path, color_topic=COLOR)) == 2


def test_no_pairs_within_the_tolerance(tmp_path, scenes, bag1):
    with pytest.raises(ValueError, match=r"within 1 ms of each other \(the closest are 3 ms apart\)"):
        read_bag(bag1, max_time_difference=0.001)
    assert len(read_bag(bag1, max_time_difference=0.004)) == 2
    with pytest.raises(ValueError, match="max_time_difference must be"):
        read_bag(bag1, max_time_difference=-1)


def test_unknown_encoding(tmp_path, scenes):
    bag = rgbd_bag(scenes[:1])
    bag.add("/camera/color/yuv", "sensor_msgs/msg/Image", T0, **image("yuv422", scenes[0].color[:, :, :2]))
    path = bag.write(tmp_path / "yuv.bag", "ros1")
    assert len(read_bag(path)) == 1  # an unknown encoding is not a candidate colour topic
    with pytest.raises(ValueError, match=r"/camera/color/yuv of .* unknown encoding 'yuv422'; color images must be "
                                         r"rgb8, bgr8, rgba8, bgra8, mono8"):
        read_bag(path, color_topic="/camera/color/yuv")
    with pytest.raises(ValueError, match="in depth encoding '16UC1'; color images must be"):
        read_bag(path, color_topic=DEPTH, depth_topic=COLOR)


def test_camera_from_arguments_and_size_checks(tmp_path, scenes, bag1):
    other = dataclasses.replace(scenes[0].intrinsics, fx=300.0, fy=300.0)
    assert read_bag(bag1, intrinsics=other.to_dict())[0].intrinsics == other
    with pytest.raises(ValueError, match="are 320×240 but the given camera is 640×480"):
        read_bag(bag1, camera="tum_fr1")
    path = rgbd_bag(scenes, info=False).write(tmp_path / "noinfo.bag", "ros1")
    with pytest.raises(ValueError, match=r"no camera for the 320×240 images .*--camera-info-topic, --intrinsics"):
        read_bag(path)


def test_not_a_bag_and_missing_rosbags(tmp_path, monkeypatch, bag1):
    fake = tmp_path / "fake.bag"
    fake.write_bytes(b"#ROSBAG V2.0\nbroken")
    with pytest.raises(ValueError, match="cannot read ROS bag .*fake.bag"):
        read_bag(fake)
    with pytest.raises(ValueError, match="not a ROS bag"):
        read_bag(tmp_path)
    with pytest.raises(ValueError, match="color_topic: options of ROS bags, not of a dataset folder"):
        open_dataset(tmp_path, color_topic=COLOR)
    with pytest.raises(TypeError, match="unexpected keyword argument 'colour_topic'"):
        segment_dataset(bag1, tmp_path / "out", colour_topic=COLOR)
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    with pytest.raises(ImportError, match=r"pip install 'scenecut3d\[ros\]'"):
        read_bag(bag1)


# -- command line -----------------------------------------------------------------------------------


def test_cli_batch_of_a_bag(tmp_path, bag1, capsys):
    out = tmp_path / "out"
    assert main(["batch", str(bag1), "--color-topic", COLOR, "--depth-topic", DEPTH, "--camera-info-topic", INFO,
                 "--max-time-difference", "0.01", "-o", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "2 frames within 10 ms, 0 colour and 0 depth messages unpaired" in stdout
    assert sorted(p.name for p in out.iterdir()) == [stamp_name(T0), stamp_name(T0 + PERIOD), "batch_summary.json"]
    assert main(["batch", str(bag1), "--color-topic", "/nope", "-o", str(out)]) == 2
    assert "no topic '/nope'" in capsys.readouterr().err
    assert main(["batch", str(tmp_path), "--kind", "folder", "--color-topic", COLOR, "-o", str(out)]) == 2


# -- poses ------------------------------------------------------------------------------------------


def quaternion_xyzw(rotation):
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rotation).as_quat()


def rigid(angle, axis, translation):
    from scipy.spatial.transform import Rotation

    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_rotvec(np.asarray(axis, float) / np.linalg.norm(axis) * angle).as_matrix()
    pose[:3, 3] = translation
    return pose


def transform(parent, child, pose, stamp):
    return {"parent": parent, "child": child, "stamp": stamp, "translation": pose[:3, 3].tolist(),
            "quaternion": quaternion_xyzw(pose[:3, :3]).tolist()}


@pytest.mark.parametrize("layout", ["ros1", "ros2-sqlite3"])
def test_poses_from_tf_interpolated_at_the_image_stamps(tmp_path, layout, scenes):
    """map -> odom (static), odom -> base_link (/tf at 0 and 200 ms), base_link -> camera (static)."""
    bag = rgbd_bag(scenes)
    odom, optical = rigid(0.3, [0, 0, 1], [1.0, 2.0, 0.0]), rigid(-np.pi / 2, [1, -1, 1], [0.1, 0.0, 1.2])
    start, end = rigid(0.0, [0, 0, 1], [0, 0, 0]), rigid(0.4, [0, 0, 1], [2.0, 0.0, 0.0])
    bag.add("/tf_static", "tf2_msgs/msg/TFMessage", T0 - PERIOD, transforms=[
        transform("map", "odom", odom, T0 - PERIOD), transform("base_link", "camera_color_optical_frame", optical, T0)])
    for pose, stamp in ((start, T0), (end, T0 + 2 * PERIOD)):
        bag.add("/tf", "tf2_msgs/msg/TFMessage", stamp, transforms=[transform("/odom", "base_link", pose, stamp)])
    for k, scene in enumerate(scenes):  # a camera whose frame the tf tree does not have
        bag.add("/camera/ir/image_raw", "sensor_msgs/msg/Image", T0 + k * PERIOD,
                **image("mono8", scene.color[:, :, 0], frame_id="camera_ir_optical_frame"))
    path = bag.write(bag_path(tmp_path, layout), layout)
    unposed = read_bag(path, color_topic="/camera/ir/image_raw", depth_topic=DEPTH, camera_info_topic=INFO)
    assert [f.pose for f in unposed] == [None, None] and unposed.pairing["poses"] == 0
    seq = read_bag(path, color_topic=COLOR)
    assert seq.pairing["pose_source"] == "/tf, /tf_static" and seq.pairing["poses"] == 2
    np.testing.assert_allclose(seq[0].pose, odom @ start @ optical, atol=1e-9)
    halfway = rigid(0.2, [0, 0, 1], [1.0, 0.0, 0.0])  # 100 ms of 200: half the rotation and the translation
    np.testing.assert_allclose(seq[1].pose, odom @ halfway @ optical, atol=1e-9)
    assert seq[1].world_frame_id == "map" and seq[1].camera_frame_id == "camera_color_optical_frame"
    out = tmp_path / "out"
    assert segment_dataset(seq, out, workers=1, max_frames=1).ok
    pose = json.loads((out / seq[0].name / "segments.json").read_text())["pose"]
    np.testing.assert_allclose(pose["camera_to_world"], seq[0].pose, atol=1e-12)
    assert pose["world_frame_id"] == "map" and pose["camera_frame_id"] == "camera_color_optical_frame"


def test_poses_from_a_pose_topic_and_no_extrapolation(tmp_path, scenes):
    bag = rgbd_bag(scenes)
    first, last = rigid(0.0, [0, 1, 0], [0, 0, 0]), rigid(0.5, [0, 1, 0], [0, 0, 1.0])
    for pose, stamp in ((first, T0 - PERIOD), (last, T0 + PERIOD // 2)):  # the second frame is after the last pose
        bag.add("/camera/pose", "geometry_msgs/msg/PoseStamped", stamp, parent="world",
                translation=pose[:3, 3].tolist(), quaternion=quaternion_xyzw(pose[:3, :3]).tolist())
    path = bag.write(tmp_path / "poses.bag", "ros1")
    assert all(f.pose is None for f in read_bag(path))  # no tf and no pose topic named
    seq = read_bag(path, pose_topic="/camera/pose")
    np.testing.assert_allclose(seq[0].pose, rigid(1 / 3, [0, 1, 0], [0, 0, 2 / 3]), atol=1e-9)
    assert seq[1].pose is None and seq.pairing["poses"] == 1 and seq[0].world_frame_id == "world"
    summary = segment_dataset(seq, tmp_path / "out", workers=1, world_frame=True)
    assert [r.status for r in summary.results] == ["done", "failed"]
    assert "has no camera pose" in summary.failed[0].message
    with pytest.raises(ValueError, match=r"pose_topic, --pose-topic\) .* is sensor_msgs/msg/Image"):
        read_bag(path, pose_topic=COLOR)


def test_cli_fuses_a_posed_bag(tmp_path, capsys):
    """``scenecut3d fuse`` of a bag with a pose topic: the map Python's ``fuse`` makes of the bag's frames."""
    from scenecut3d.fusion import FusionConfig, fuse
    from scenecut3d.synthetic import sequence

    seq = sequence(0, n_frames=3, width=160, height=120)
    bag = rgbd_bag(seq.scenes, jitter=0)
    for k, pose in enumerate(seq.poses):
        bag.add("/camera/pose", "geometry_msgs/msg/PoseStamped", T0 + k * PERIOD, parent="map",
                translation=pose[:3, 3].tolist(), quaternion=quaternion_xyzw(pose[:3, :3]).tolist())
    path = bag.write(tmp_path / "posed.bag", "ros1")
    out = tmp_path / "out"
    args = ["fuse", str(path), "--voxel", "0.03", "--min-frames", "1", "-o", str(out)]
    assert main(args) == 2  # no tf and no pose topic named: every frame unposed
    assert "have no pose" in capsys.readouterr().err
    assert main(args + ["--pose-topic", "/camera/pose"]) == 0
    assert "3 frames fused" in capsys.readouterr().out
    frames = read_bag(path, pose_topic="/camera/pose")
    np.testing.assert_allclose(frames[1].pose, seq.poses[1], atol=1e-9)
    expected = fuse([f.frame() for f in frames], [f.pose for f in frames],
                    config=FusionConfig(voxel_size=0.03, sdf_trunc=0.12, min_frames=1))
    instances = json.loads((out / "instances.json").read_text())
    assert len(instances["instances"]) == len(expected.instances) > 3
    for k in range(3):
        labels = np.asarray(Image.open(out / "labels" / f"{stamp_name(T0 + k * PERIOD)}.png"))
        np.testing.assert_array_equal(labels, expected.labels_for(k))
