"""Rerun recordings (scenecut3d.recording, ``--rerun`` on ``segment`` and ``batch``), read back with rerun's own reader.

Every recording is written by the package from generated scenes and read with
``rerun.chunk.RrdReader``; its entities, images, annotation context, point clouds, plane outlines,
pinhole and poses are compared with the segmentation (or the batch's files) that made it. The
``rerun rrd verify`` command, when rerun's CLI is installed, checks the files too.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from PIL import Image

rr = pytest.importorskip("rerun", reason="needs rerun-sdk: pip install 'scenecut3d[viz]'")
from rerun.chunk import RrdReader  # noqa: E402

from _sequences import write_icl  # noqa: E402
from scenecut3d import SceneCut  # noqa: E402
from scenecut3d.batch import segment_dataset  # noqa: E402
from scenecut3d.cli import main  # noqa: E402
from scenecut3d.datasets import open_dataset  # noqa: E402
from scenecut3d.labels import segment_palette  # noqa: E402
from scenecut3d.recording import Recorder, batch_result_logger, record  # noqa: E402
from scenecut3d.synthetic import generate_scene, write_scene  # noqa: E402

SIZE = (160, 120)  # width, height: fast, and big enough for planes and objects


# -- reading a recording back ------------------------------------------------------------------------

def read_recording(path) -> dict:
    """Entity path → list of rows ``{"frame": int or None (static), "stamp": ns or None, component: value}``.

    Values are Python objects (``row["Points3D:positions"]``: list of [x, y, z]); image buffers
    (``...:buffer``) are numpy uint8 arrays.
    """
    entities: dict = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n not in ("rerun.controls.RowId", "log_time")]
        for i in range(batch.num_rows):
            row = {"frame": None, "stamp": None}
            for name in names:
                column = batch.column(name)
                if name == "frame":
                    row["frame"] = column[i].as_py()
                elif name == "stamp":
                    row["stamp"] = column.cast("int64")[i].as_py()
                elif name.endswith(":buffer"):
                    cell = column[i]
                    row[name] = None if not cell.is_valid else np.asarray(cell.values.flatten())
                else:
                    row[name] = column[i].as_py()
            entities.setdefault(chunk.entity_path.lstrip("/"), []).append(row)
    for rows in entities.values():
        rows.sort(key=lambda r: -1 if r["frame"] is None else r["frame"])
    return entities


def at(entities: dict, entity: str, component: str, frame: int | None):
    """The value of ``component`` logged at ``frame`` (None: static), unwrapped from its one-element batch."""
    values = [r[component] for r in entities.get(entity, []) if r["frame"] == frame and r.get(component) is not None]
    assert len(values) == 1, f"{entity} {component} at {frame}: {len(values)} values"
    value = values[0]
    return value[0] if isinstance(value, list) and len(value) == 1 and not component.endswith(":positions") else value


def image(entities: dict, entity: str, archetype: str, frame: int, dtype) -> np.ndarray:
    fmt = at(entities, entity, f"{archetype}:format", frame)
    buffer = at(entities, entity, f"{archetype}:buffer", frame)
    pixels = buffer.view(dtype).reshape(fmt["height"], fmt["width"], -1)
    return pixels[:, :, 0] if pixels.shape[2] == 1 else pixels


def annotations(entities: dict, frame: int) -> dict:
    """Class id → (label, (r, g, b)) of the annotation context at ``frame``."""
    context = at(entities, "world/camera", "AnnotationContext:context", frame)
    return {c["class_id"]: (c["class_description"]["info"]["label"],
                            tuple((c["class_description"]["info"]["color"] >> s) & 255 for s in (24, 16, 8)))
            for c in context}


def cleared(entities: dict, entity: str, frame: int) -> bool:
    return any(r["frame"] == frame and any(k.startswith("Clear:") for k in r) for r in entities.get(entity, []))


def no_temporary_files(folder: Path) -> bool:
    return not [p.name for p in folder.iterdir() if p.name.startswith(".")]


# -- fixtures --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def scenes():
    return [generate_scene(seed, *SIZE) for seed in range(3)]


@pytest.fixture(scope="module")
def segmentations(scenes):
    cut = SceneCut()
    return [cut(scene.frame()) for scene in scenes]


def rotation(angle, axis):
    return o3d.geometry.get_rotation_matrix_from_axis_angle(np.asarray(axis, float) / np.linalg.norm(axis) * angle)


def poses(n):
    out = []
    for k in range(n):
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = rotation(0.2 * k + 0.1, [0.3, 1, 0.1]), [0.5 * k, -0.1 * k, 1.0 + 0.05 * k]
        out.append(pose)
    return out


def check_frame(entities: dict, index: int, frame, labels: np.ndarray, segments: list, point_counts: dict):
    """The images, pinhole, annotation context and point clouds of frame ``index`` against its inputs."""
    np.testing.assert_array_equal(image(entities, "world/camera/image/segmentation", "SegmentationImage", index, np.uint16),
                                  labels)
    np.testing.assert_array_equal(image(entities, "world/camera/image/color", "Image", index, np.uint8),
                                  frame.color)
    depth = image(entities, "world/camera/image/depth", "DepthImage", index, np.float32)
    np.testing.assert_array_equal(depth, np.nan_to_num(frame.depth, nan=0.0))
    assert at(entities, "world/camera/image/depth", "DepthImage:meter", index) == 1.0
    k = frame.intrinsics
    # column-major 3×3: fx 0 0 | 0 fy 0 | cx cy 1
    np.testing.assert_allclose(at(entities, "world/camera/image", "Pinhole:image_from_camera", index),
                               [k.fx, 0, 0, 0, k.fy, 0, k.cx, k.cy, 1], rtol=1e-6)
    assert at(entities, "world/camera/image", "Pinhole:resolution", index) == [k.width, k.height]
    palette = segment_palette(max(s_id for s_id, _ in segments) + 1)
    assert annotations(entities, index) == {s_id: (f"{kind} {s_id}", tuple(int(c) for c in palette[s_id]))
                                           for s_id, kind in segments}
    xyz = frame.xyz.reshape(-1, 3)
    for s_id, kind in segments:
        entity = f"world/camera/segments/{kind}_{s_id:03d}"
        positions = np.array(at(entities, entity, "Points3D:positions", index), dtype=np.float32).reshape(-1, 3)
        assert len(positions) == point_counts[s_id]
        valid = np.flatnonzero((labels.ravel() == s_id) & frame.valid.ravel())
        np.testing.assert_array_equal(positions, xyz[valid])
        assert at(entities, entity, "Points3D:class_ids", index) == s_id


# -- the recorder ----------------------------------------------------------------------------------

def test_a_recording_of_one_segmentation(tmp_path, segmentations):
    seg = segmentations[0]
    path = record([seg], tmp_path / "one.rrd")
    assert path == tmp_path / "one.rrd" and no_temporary_files(tmp_path)
    assert rr.bindings.check_for_rrd_footer(str(path))  # finished, not cut short
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    entities = read_recording(path)
    names = {f"world/camera/segments/{s.kind}_{s.id:03d}" for s in seg.segments}
    outlines = {f"{name}/outline" for name in names if "/plane_" in name}
    assert set(entities) >= {"world", "world/camera", "world/camera/image", "world/camera/image/color",
                             "world/camera/image/depth", "world/camera/image/segmentation"} | names | outlines
    assert {e for e in entities if "/segments/" in e} == names | outlines
    assert seg.planes and seg.objects
    check_frame(entities, 0, seg.frame, seg.labels, [(s.id, s.kind) for s in seg.segments],
                {s.id: s.point_count for s in seg.segments})
    # no pose: the world is the camera frame (x right, y down, z forward)
    assert at(entities, "world", "ViewCoordinates:xyz", None) == [3, 2, 5]  # Right, Down, Forward
    assert "world/camera_path" not in entities
    assert not any("Transform3D:translation" in r for r in entities["world/camera"])
    for s in seg.planes:
        check_outline(entities, 0, s.id, s.plane, seg.frame.xyz.reshape(-1, 3)[s.indices])


def check_outline(entities: dict, index: int, segment_id: int, plane, points: np.ndarray):
    """The plane's outline: a closed convex polygon on its plane around all its points, its corners among them."""
    strip = np.array(at(entities, f"world/camera/segments/plane_{segment_id:03d}/outline", "LineStrips3D:strips", index))
    assert len(strip) >= 4
    np.testing.assert_allclose(strip[0], strip[-1])
    normal, offset = np.asarray(plane[:3]), plane[3]
    assert np.abs(strip @ normal + offset).max() < 1e-5
    projected = points - (points @ normal + offset)[:, None] * normal
    corners = strip[:-1]
    nearest = np.linalg.norm(projected[None, :, :] - corners[:, None, :], axis=2).min(axis=1)
    assert nearest.max() < 1e-5  # every corner is a projected point
    # every projected point is inside: on the inner side of each edge (the polygon turns one way)
    edges = np.diff(strip, axis=0)
    turn = np.sign(np.cross(edges, np.roll(edges, -1, axis=0)) @ normal)
    assert (turn == turn[0]).all()
    inside = np.cross(edges[:, None, :], projected[None, :, :] - corners[:, None, :]) @ normal * turn[0]
    assert inside.min() > -1e-6


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_a_sequence_has_poses_stamps_a_path_and_clears_what_ends(tmp_path, segmentations):
    trajectory = poses(3)
    stamps = [1305031102.175304, 1305031102.211214, 1305031102.243211]
    # most segments first: segments of frame 0 end in a later frame
    frames = sorted(segmentations, key=len, reverse=True)
    assert len(frames[0]) > len(frames[2])
    a, b, c = frames
    path = tmp_path / "seq.rrd"
    with Recorder(path, point_colors="segment") as recorder:
        # out of order, as a batch's frames finish; frame 2 has no pose
        recorder.log(1, b, trajectory[1], timestamp=stamps[1])
        recorder.log(0, a, trajectory[0], timestamp=stamps[0])
        recorder.log(2, c, timestamp=stamps[2])
    entities = read_recording(path)
    for k in (0, 1):
        np.testing.assert_allclose(at(entities, "world/camera", "Transform3D:translation", k), trajectory[k][:3, 3], atol=1e-6)
        # column-major, as rerun stores matrices
        np.testing.assert_allclose(np.reshape(at(entities, "world/camera", "Transform3D:mat3x3", k), (3, 3)).T,
                                   trajectory[k][:3, :3], atol=1e-6)
    # frame 2 has no pose: the camera's transform is cleared there
    assert any(r["frame"] == 2 and "Transform3D:translation" in r and r["Transform3D:translation"] in (None, [])
               for r in entities["world/camera"])
    path_strip = at(entities, "world/camera_path", "LineStrips3D:strips", None)
    np.testing.assert_allclose(path_strip, [p[:3, 3] for p in trajectory[:2]], atol=1e-6)
    assert "world" not in entities  # posed: the world's axes are the trajectory's, not the camera's
    for k, seg in enumerate(frames):
        rows = [r for r in entities["world/camera/image/segmentation"] if r["frame"] == k]
        assert len(rows) == 1 and abs(rows[0]["stamp"] - stamps[k] * 1e9) < 1e3  # nanoseconds
        check_frame(entities, k, seg.frame, seg.labels, [(s.id, s.kind) for s in seg.segments],
                    {s.id: s.point_count for s in seg.segments})
        # point_colors="segment": the points take their class colour
        assert all("Points3D:colors" not in r or r["Points3D:colors"] is None
                   for e, rows in entities.items() if "/segments/" in e for r in rows)
    # a segment of frame k that frame k + 1 lacks is cleared at k + 1, and only then
    names = lambda seg: {f"world/camera/segments/{s.kind}_{s.id:03d}" for s in seg.segments}  # noqa: E731
    n_ended = 0
    for k in (0, 1):
        ended = names(frames[k]) - names(frames[k + 1])
        kept = names(frames[k + 1])
        assert all(cleared(entities, e, k + 1) for e in ended)
        assert not any(cleared(entities, e, k + 1) for e in kept)
        n_ended += len(ended)
    assert n_ended


def test_a_stream_is_recorded_frame_by_frame(tmp_path, scenes, segmentations):
    path = tmp_path / "stream.rrd"
    with Recorder(path) as recorder:
        for k, seg in enumerate(SceneCut().stream(scene.frame() for scene in scenes)):
            recorder.log(k, seg)
    entities = read_recording(path)
    for k, seg in enumerate(segmentations):
        np.testing.assert_array_equal(image(entities, "world/camera/image/segmentation", "SegmentationImage", k, np.uint16),
                                      seg.labels)


def test_a_point_stride_keeps_every_nth_row_and_column(tmp_path, segmentations):
    seg = segmentations[0]
    entities = read_recording(record([seg], tmp_path / "sparse.rrd", point_stride=3))
    rows, columns = np.divmod(np.arange(seg.labels.size), seg.labels.shape[1])
    kept = (rows % 3 == 0) & (columns % 3 == 0)
    total = 0
    for s in seg.segments:
        positions = at(entities, f"world/camera/segments/{s.kind}_{s.id:03d}", "Points3D:positions", 0)
        expected = seg.frame.xyz.reshape(-1, 3)[s.indices[kept[s.indices]]]
        np.testing.assert_array_equal(np.array(positions, dtype=np.float32).reshape(-1, 3), expected)
        total += len(positions)
        if s.kind == "plane":  # the outline still goes round every point
            check_outline(entities, 0, s.id, s.plane, seg.frame.xyz.reshape(-1, 3)[s.indices])
    assert 0 < total < sum(s.point_count for s in seg.segments) / 8


def test_a_failed_recording_leaves_no_file(tmp_path, segmentations):
    path = tmp_path / "out.rrd"
    record(segmentations[:1], path)
    before = path.read_bytes()
    with pytest.raises(KeyboardInterrupt):
        with Recorder(path) as recorder:
            recorder.log(0, segmentations[1])
            assert any(p.name.startswith(".out.rrd.") for p in tmp_path.iterdir())  # streaming into a temporary file
            raise KeyboardInterrupt
    assert path.read_bytes() == before and no_temporary_files(tmp_path)  # the earlier recording stays as it was
    recorder = Recorder(tmp_path / "aborted.rrd")
    recorder.log(0, segmentations[0])
    recorder.abort()
    assert not (tmp_path / "aborted.rrd").exists() and no_temporary_files(tmp_path)
    with pytest.raises(ValueError, match="aborted"):
        recorder.close()
    with pytest.raises(ValueError, match="closed"):
        recorder.log(1, segmentations[0])
    # a bad frame in the middle: nothing is written
    with pytest.raises(ValueError, match="4×4"):
        record(segmentations, tmp_path / "bad.rrd", poses=[np.eye(4), np.eye(3), np.eye(4)])
    assert not (tmp_path / "bad.rrd").exists() and no_temporary_files(tmp_path)


@pytest.mark.parametrize("call, error, message", [
    (lambda r, seg: r.log(0, seg.labels), TypeError, "must be a Segmentation"),
    (lambda r, seg: r.log(-1, seg), ValueError, "frame_index must be >= 0"),
    (lambda r, seg: r.log(1.5, seg), TypeError, "frame_index must be an integer"),
    (lambda r, seg: r.log(0, seg, np.diag([2.0, 2.0, 2.0, 1.0])), ValueError, "rigid transform"),
    (lambda r, seg: r.log(0, seg, np.full((4, 4), np.nan)), ValueError, "has NaN or infinite entries"),
    (lambda r, seg: r.log(0, seg, np.eye(4) + np.eye(4)[3:].T @ np.ones((1, 4))), ValueError, "last row"),
    (lambda r, seg: r.log(0, seg, "pose"), TypeError, "4×4 matrix of numbers"),
    (lambda r, seg: r.log(0, seg, timestamp=float("inf")), ValueError, "timestamp must be finite"),
    (lambda r, seg: r.log_outputs(0, "/nonexistent/folder", seg.frame), ValueError, "cannot read the segmentation"),
])
def test_bad_arguments_are_named(tmp_path, segmentations, call, error, message):
    recorder = Recorder(tmp_path / "r.rrd")
    with pytest.raises(error, match=message):
        call(recorder, segmentations[0])
    recorder.abort()


def test_bad_paths_and_options(tmp_path, segmentations):
    with pytest.raises(ValueError, match="ends in .rrd"):
        Recorder(tmp_path / "out.txt")
    (tmp_path / "folder.rrd").mkdir()
    with pytest.raises(ValueError, match="is a folder"):
        Recorder(tmp_path / "folder.rrd")
    with pytest.raises(ValueError, match="point_colors"):
        Recorder(tmp_path / "a.rrd", point_colors="rainbow")
    with pytest.raises(ValueError, match="point_stride must be a positive integer"):
        Recorder(tmp_path / "a.rrd", point_stride=0)
    with pytest.raises(ValueError, match="2 poses for 1 segmentations"):
        record(segmentations[:1], tmp_path / "a.rrd", poses=poses(2))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder.rrd"]


def test_without_rerun_the_message_says_what_to_install(tmp_path, monkeypatch, capsys, segmentations):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'scenecut3d\[viz\]'"):
        Recorder(tmp_path / "a.rrd")
    code = main([*segment_args(tmp_path, generate_scene(0, *SIZE)), "-o", str(tmp_path / "out"),
                 "--rerun", str(tmp_path / "a.rrd")])
    assert code == 1 and "pip install 'scenecut3d[viz]'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and not (tmp_path / "a.rrd").exists()  # checked before any work


# -- the command line ------------------------------------------------------------------------------

def segment_args(tmp_path: Path, scene) -> list:
    """``scenecut3d segment`` options for ``scene`` written into ``tmp_path/in``."""
    files = write_scene(scene, tmp_path / "in", "f")
    (tmp_path / "K.json").write_text(json.dumps(scene.intrinsics.to_dict()))
    return ["segment", "--color", files["color"], "--depth", files["depth"], "--intrinsics", str(tmp_path / "K.json")]


def rrd_verify(path: Path):
    """``rerun rrd verify PATH`` when rerun's CLI is installed (it ships in the rerun-sdk wheel)."""
    try:
        import rerun_cli  # noqa: F401
    except ImportError:
        pytest.skip("rerun-sdk without its CLI (rerun_cli)")
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    return subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], capture_output=True, text=True,
                          timeout=120, env=env)


def test_segment_rerun(tmp_path, scenes, capsys):
    path = tmp_path / "rec" / "seg.rrd"  # its folder is created
    assert main([*segment_args(tmp_path, scenes[0]), "-o", str(tmp_path / "out"), "--rerun", str(path)]) == 0
    assert f"wrote rerun recording: {path}" in capsys.readouterr().out
    labels = np.asarray(Image.open(tmp_path / "out" / "labels.png"))
    summary = json.loads((tmp_path / "out" / "segments.json").read_text())
    entities = read_recording(path)
    frame = open_dataset(tmp_path / "in")[0].frame()
    check_frame(entities, 0, frame, labels, [(s["id"], s["kind"]) for s in summary["segments"]],
                {s["id"]: s["point_count"] for s in summary["segments"]})
    verified = rrd_verify(path)
    assert verified.returncode == 0 and "verified without error" in verified.stdout + verified.stderr, verified


@pytest.mark.parametrize("workers", [1, 2])
def test_batch_rerun_records_every_frame_with_its_pose(tmp_path, scenes, capsys, workers):
    """Frames segmented in this process (1) or in worker processes (2) are recorded here from their files."""
    root = tmp_path / "icl"
    trajectory = poses(3)
    write_icl(root, scenes, trajectory)
    out, path = tmp_path / "out", tmp_path / "out" / "seq.rrd"  # inside the batch's folder
    assert main(["batch", str(root), "-o", str(out), "--workers", str(workers), "--rerun", str(path)]) == 0
    assert f"wrote rerun recording: {path}" in capsys.readouterr().out
    entities = read_recording(path)
    sequence = open_dataset(root)
    for k, ref in enumerate(sequence):
        labels = np.asarray(Image.open(out / ref.name / "labels.png"))
        summary = json.loads((out / ref.name / "segments.json").read_text())
        check_frame(entities, k, ref.frame(), labels, [(s["id"], s["kind"]) for s in summary["segments"]],
                    {s["id"]: s["point_count"] for s in summary["segments"]})
        np.testing.assert_allclose(at(entities, "world/camera", "Transform3D:translation", k), trajectory[k][:3, 3], atol=1e-5)
        np.testing.assert_allclose(np.reshape(at(entities, "world/camera", "Transform3D:mat3x3", k), (3, 3)).T,
                                   trajectory[k][:3, :3], atol=1e-5)
        frame = ref.frame()
        for s in summary["segments"]:
            if s["kind"] == "plane":  # on segments.json's plane
                points = frame.xyz.reshape(-1, 3)[np.flatnonzero((labels.ravel() == s["id"]) & frame.valid.ravel())]
                check_outline(entities, k, s["id"], s["plane"], points)
    np.testing.assert_allclose(at(entities, "world/camera_path", "LineStrips3D:strips", None),
                               [p[:3, 3] for p in trajectory], atol=1e-5)
    if workers == 2:
        return
    # a finished batch run again records every (skipped) frame the same way
    again = tmp_path / "again.rrd"
    assert main(["batch", str(root), "-o", str(out), "--rerun", str(again)]) == 0
    assert "0 segmented, 3 already done" in capsys.readouterr().out
    strip = lambda e: at(e, "world/camera_path", "LineStrips3D:strips", None)  # noqa: E731
    repeated = read_recording(again)
    assert set(repeated) == set(entities) and strip(repeated) == strip(entities)
    for k in range(3):
        np.testing.assert_array_equal(image(repeated, "world/camera/image/segmentation", "SegmentationImage", k, np.uint16),
                                      image(entities, "world/camera/image/segmentation", "SegmentationImage", k, np.uint16))
    assert rrd_verify(again).returncode == 0


def test_batch_logger_skips_failed_and_unreadable_frames(tmp_path, scenes):
    root = tmp_path / "icl"
    write_icl(root, scenes, poses(3))
    (root / "depth" / "00001.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 40)  # truncated: the frame fails
    out = tmp_path / "out"
    sequence = open_dataset(root)
    segment_dataset(sequence, out, max_frames=1)
    (out / sequence[0].name / "segments.json").write_text("{")  # frame 0, skipped now, cannot be read back
    path = tmp_path / "r.rrd"
    with Recorder(path) as recorder, pytest.warns(RuntimeWarning, match="frame 00000 is not in the recording"):
        summary = segment_dataset(sequence, out, on_result=batch_result_logger(recorder, sequence, out))
    assert [r.status for r in summary.results] == ["skipped", "failed", "done"]
    entities = read_recording(path)
    assert [r["frame"] for r in entities["world/camera/image/segmentation"]] == [2]


def test_outputs_written_in_the_world_frame_record_as_those_in_the_camera_frame(tmp_path, scenes):
    import inspect

    if "world_frame" not in inspect.signature(segment_dataset).parameters:
        pytest.skip("segment_dataset has no world_frame")
    root = tmp_path / "icl"
    write_icl(root, scenes[:2], poses(2))
    sequence = open_dataset(root)
    recordings = []
    for world_frame in (False, True):
        out, path = tmp_path / f"out_{world_frame}", tmp_path / f"{world_frame}.rrd"
        with Recorder(path) as recorder:
            segment_dataset(sequence, out, world_frame=world_frame, on_result=batch_result_logger(recorder, sequence, out))
        recordings.append(read_recording(path))
    camera, world = recordings
    outlines = sorted(e for e in camera if e.endswith("/outline"))
    assert outlines and outlines == sorted(e for e in world if e.endswith("/outline"))
    for entity in outlines:
        strips = [{r["frame"]: r["LineStrips3D:strips"] for r in rows[entity] if r.get("LineStrips3D:strips")}
                  for rows in (camera, world)]
        assert strips[0].keys() == strips[1].keys()
        for k in strips[0]:
            np.testing.assert_allclose(strips[1][k], strips[0][k], atol=1e-4)

