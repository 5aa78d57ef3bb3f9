"""Export stage (scenecut3d.export): PNG/JSON/PLY/GLB writers, atomic replacement, save_images."""

from __future__ import annotations

import errno
import json
import os
import struct
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import open3d as o3d
import pytest
import trimesh
from PIL import Image

from scenecut3d.export import atomic_path, save_images, segment_name, write_json, write_outputs, write_png
from scenecut3d.frame import read_image


def read_png(path):
    with Image.open(path) as image:
        return image.mode, np.array(image)


def listing(folder):
    return sorted(os.listdir(folder))


# -- round trips -----------------------------------------------------------------------------------


def test_png_round_trips(tmp_path):
    rng = np.random.default_rng(0)
    grey = rng.integers(0, 256, size=(7, 9), dtype=np.uint8)
    rgb = rng.integers(0, 256, size=(7, 9, 3), dtype=np.uint8)
    assert write_png(tmp_path / "grey.png", grey) == tmp_path / "grey.png"
    write_png(str(tmp_path / "rgb.png"), rgb)  # str paths too
    mode, back = read_png(tmp_path / "grey.png")
    assert mode == "L"
    np.testing.assert_array_equal(back, grey)
    mode, back = read_png(tmp_path / "rgb.png")
    assert mode == "RGB"
    np.testing.assert_array_equal(back, rgb)
    assert listing(tmp_path) == ["grey.png", "rgb.png"]


def test_16_bit_label_png_round_trip(tmp_path):
    labels = np.array([[0, 1, 255], [256, 4096, 65535]], dtype=np.uint16)
    write_png(tmp_path / "labels.png", labels)
    back = read_image(tmp_path / "labels.png")  # the package's own reader
    assert back.dtype == np.uint16
    np.testing.assert_array_equal(back, labels)
    mode, _ = read_png(tmp_path / "labels.png")
    assert mode.startswith("I")


@pytest.mark.parametrize("image", [
    np.zeros((4, 4), dtype=np.float32),
    np.zeros((4, 4), dtype=np.int32),
    np.zeros((4, 4, 3), dtype=np.uint16),
    np.zeros(4, dtype=np.uint8),
    np.zeros((2, 4, 4, 3), dtype=np.uint8),
])
def test_png_rejects_other_images(tmp_path, image):
    with pytest.raises(TypeError):
        write_png(tmp_path / "x.png", image)
    assert listing(tmp_path) == []


def test_json_round_trip(tmp_path):
    data = {"name": "täble — top", "n": 3, "planes": [[0.1, -0.9, 0.4, 1.75]], "nested": {"ok": True, "none": None}}
    path = write_json(tmp_path / "summary.json", data)
    assert path == tmp_path / "summary.json"
    assert json.loads(path.read_text(encoding="utf-8")) == data
    assert listing(tmp_path) == ["summary.json"]


def test_writers_replace_an_existing_file(tmp_path):
    write_json(tmp_path / "a.json", {"v": 1})
    write_json(tmp_path / "a.json", {"v": 2})
    assert json.loads((tmp_path / "a.json").read_text()) == {"v": 2}
    write_png(tmp_path / "a.png", np.zeros((2, 2), np.uint8))
    write_png(tmp_path / "a.png", np.full((3, 3), 9, np.uint8))
    np.testing.assert_array_equal(read_png(tmp_path / "a.png")[1], np.full((3, 3), 9))
    assert listing(tmp_path) == ["a.json", "a.png"]


# -- atomicity -------------------------------------------------------------------------------------


@pytest.fixture
def failing_png_save(monkeypatch):
    """PIL's save writes half a file, then fails."""

    def save(self, fp, *args, **kwargs):
        with open(fp, "wb") as f:
            f.write(b"\x89PNG\r\n\x1a\n partial")
        raise OSError("disk full")

    monkeypatch.setattr(Image.Image, "save", save)


def test_failed_png_write_leaves_nothing(tmp_path, failing_png_save):
    with pytest.raises(OSError, match="disk full"):
        write_png(tmp_path / "labels.png", np.zeros((4, 4), np.uint16))
    assert listing(tmp_path) == []


def test_failed_png_write_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "overlay.png"
    write_png(target, np.full((5, 6, 3), 77, np.uint8))
    before = target.read_bytes()

    def save(self, fp, *args, **kwargs):
        with open(fp, "wb") as f:
            f.write(b"partial")
        raise KeyboardInterrupt  # not only Exceptions: an interrupt mid-write is cleaned up too

    monkeypatch.setattr(Image.Image, "save", save)
    with pytest.raises(KeyboardInterrupt):
        write_png(target, np.zeros((5, 6, 3), np.uint8))
    assert target.read_bytes() == before
    assert listing(tmp_path) == ["overlay.png"]


def test_failed_json_write_leaves_nothing_and_keeps_the_old_file(tmp_path, monkeypatch):
    with pytest.raises(TypeError):
        write_json(tmp_path / "new.json", {"bad": object()})  # not JSON-serialisable
    assert listing(tmp_path) == []

    target = tmp_path / "segments.json"
    write_json(target, {"n": 1})
    before = target.read_bytes()

    def dumps(*args, **kwargs):
        raise RuntimeError("serialiser crashed")

    monkeypatch.setattr(json, "dumps", dumps)
    with pytest.raises(RuntimeError, match="serialiser crashed"):
        write_json(target, {"n": 2})
    assert target.read_bytes() == before
    assert listing(tmp_path) == ["segments.json"]


def test_atomic_path_writes_beside_the_target(tmp_path):
    target = tmp_path / "out.bin"
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp != target
        assert not target.exists()
        tmp.write_bytes(b"done")
    assert target.read_bytes() == b"done"
    assert listing(tmp_path) == ["out.bin"]


def test_missing_output_folder_raises_value_error(tmp_path):
    missing = tmp_path / "no" / "such" / "folder"
    with pytest.raises(ValueError, match="does not exist"):
        write_png(missing / "a.png", np.zeros((2, 2), np.uint8))
    with pytest.raises(ValueError, match="does not exist"):
        write_json(missing / "a.json", {})
    assert listing(tmp_path) == []  # nothing created on the way


# -- save_images on a real segmentation ------------------------------------------------------------


def test_save_images_writes_the_three_files(tmp_path, small_segmentation):
    seg = small_segmentation
    folder = tmp_path / "nested" / "out"  # created as needed
    paths = save_images(seg, folder)
    assert set(paths) == {"labels", "overlay", "summary"}
    assert listing(folder) == ["labels.png", "overlay.png", "segments.json"]

    labels = read_image(paths["labels"])
    assert labels.dtype == np.uint16
    np.testing.assert_array_equal(labels, seg.labels)

    mode, overlay = read_png(paths["overlay"])
    assert mode == "RGB" and overlay.shape == (*seg.labels.shape, 3)
    np.testing.assert_array_equal(overlay, seg.overlay())

    summary = json.loads(paths["summary"].read_text(encoding="utf-8"))
    assert len(summary["segments"]) == len(seg) > 1
    assert summary["n_planes"] + summary["n_objects"] == len(seg)
    assert (summary["width"], summary["height"]) == (seg.labels.shape[1], seg.labels.shape[0])
    assert [s["id"] for s in summary["segments"]] == list(range(1, len(seg) + 1))
    ids, counts = np.unique(seg.labels, return_counts=True)
    by_id = dict(zip(ids.tolist(), counts.tolist()))
    assert all(s["pixel_count"] == by_id.get(s["id"], 0) for s in summary["segments"])


def test_save_images_refuses_more_than_16_bit_labels(tmp_path):
    too_many = SimpleNamespace(labels=np.array([[0, 70_000]], dtype=np.int32))
    with pytest.raises(ValueError, match="65535"):
        save_images(too_many, tmp_path)
    assert listing(tmp_path) == []


# -- GLB and PLY exports of a real segmentation ----------------------------------------------------


def glb_json(path):
    """The JSON chunk of a binary glTF file."""
    data = path.read_bytes()
    magic, version, length = struct.unpack("<4sII", data[:12])
    assert (magic, version, length) == (b"glTF", 2, len(data))
    chunk_length, chunk_type = struct.unpack("<I4s", data[12:20])
    assert chunk_type == b"JSON"
    return json.loads(data[20:20 + chunk_length])


def test_glb_has_one_named_node_per_segment(tmp_path, small_segmentation):
    seg = small_segmentation
    path = seg.export(tmp_path / "scene.glb")
    assert path == tmp_path / "scene.glb" and listing(tmp_path) == ["scene.glb"]
    names = {segment_name(s): s for s in seg.segments}
    assert "plane_001" in names and f"object_{seg.objects[0].id:03d}" in names

    gltf = glb_json(path)
    nodes = {n["name"]: n for n in gltf["nodes"]}
    assert set(nodes) == set(names) | {"camera_frame"}
    np.testing.assert_allclose(np.reshape(nodes["camera_frame"]["matrix"], (4, 4)).T, np.diag([1, -1, -1, 1]))
    for name, s in names.items():
        extras = nodes[name]["extras"]
        assert extras["kind"] == s.kind and extras["id"] == s.id and extras["pixel_count"] == s.pixel_count
        if s.kind == "plane":
            np.testing.assert_allclose(extras["plane"], s.plane)
            assert extras["area_m2"] == pytest.approx(s.area)
        else:
            assert "plane" not in extras
    assert gltf["scenes"][0]["extras"]["intrinsics"] == seg.frame.intrinsics.to_dict()

    scene = trimesh.load(path)
    assert isinstance(scene, trimesh.Scene)
    assert set(scene.graph.nodes_geometry) == set(names)
    for s in seg.planes:
        transform, geometry_name = scene.graph[segment_name(s)]
        mesh = scene.geometry[geometry_name]
        assert isinstance(mesh, trimesh.Trimesh) and len(mesh.faces)
        # vertex data in the camera frame, placed in the scene by the glTF axis flip
        np.testing.assert_allclose(transform, np.diag([1.0, -1.0, -1.0, 1.0]))
        assert np.abs(mesh.vertices @ s.plane[:3] + s.plane[3]).max() < 1e-3
        assert (mesh.vertices[:, 2] > 0).all()
        np.testing.assert_array_equal(mesh.visual.vertex_colors.shape, (len(mesh.vertices), 4))


def test_glb_opens_in_open3d(tmp_path, small_segmentation):
    seg = small_segmentation
    path = seg.export(tmp_path / "scene.glb", format="glb")
    mesh = o3d.io.read_triangle_mesh(str(path))
    meshes = {**seg.plane_meshes(), **seg.object_meshes()}
    assert len(mesh.triangles) == sum(len(m.faces) for m in meshes.values()) > 0
    assert mesh.has_vertex_colors()


def test_ply_export_writes_every_segment_and_the_images(tmp_path, small_segmentation):
    seg = small_segmentation
    folder = tmp_path / "segments"
    paths = seg.export(folder, format="ply")
    with_points = [s for s in seg.segments if s.point_count]
    expected = sorted([f"{segment_name(s)}.ply" for s in with_points] + ["labels.png", "overlay.png", "segments.json"])
    assert listing(folder) == expected
    assert set(paths) == {segment_name(s) for s in with_points} | {"labels", "overlay", "summary"}

    np.testing.assert_array_equal(read_image(folder / "labels.png"), seg.labels)
    assert read_image(folder / "labels.png").dtype == np.uint16
    np.testing.assert_array_equal(read_image(folder / "overlay.png"), seg.overlay())
    assert json.loads((folder / "segments.json").read_text(encoding="utf-8")) == json.loads(json.dumps(seg.to_dict()))

    object_meshes = seg.object_meshes()
    for s in with_points:
        path = folder / f"{segment_name(s)}.ply"
        loaded = trimesh.load(path)
        if s.kind == "plane":
            mesh = o3d.io.read_triangle_mesh(str(path))
            vertices = np.asarray(mesh.vertices)
            assert len(mesh.triangles) > 0 and mesh.has_vertex_colors()
            assert np.abs(vertices @ s.plane[:3] + s.plane[3]).max() < 1e-3
            assert len(mesh.triangles) <= 2 * s.point_count  # a quad per measured pixel at most
        elif len(object_meshes[s.id].faces):
            assert isinstance(loaded, trimesh.Trimesh)
            assert len(loaded.faces) == len(object_meshes[s.id].faces)
            assert len(loaded.vertices) <= s.point_count
        else:
            cloud = o3d.io.read_point_cloud(str(path))
            assert len(cloud.points) == s.point_count and cloud.has_colors()
            np.testing.assert_allclose(np.asarray(cloud.points), seg.frame.xyz.reshape(-1, 3)[s.indices], atol=1e-6)


def test_segments_without_faces_are_written_as_points(tmp_path, small_segmentation, monkeypatch):
    seg = small_segmentation
    # objects without triangles become point PLYs
    monkeypatch.setattr(type(seg), "object_meshes", lambda self: {s.id: trimesh.Trimesh() for s in self.objects})
    seg.export(tmp_path, format="ply")
    for s in seg.objects:
        if s.point_count:
            cloud = o3d.io.read_point_cloud(str(tmp_path / f"{segment_name(s)}.ply"))
            assert len(cloud.points) == s.point_count
            assert len(o3d.io.read_triangle_mesh(str(tmp_path / f"{segment_name(s)}.ply")).triangles) == 0


def test_write_outputs_renames_segments_json_last(tmp_path, small_segmentation, monkeypatch):
    renamed = []
    real_replace = os.replace

    def replace(src, dst):
        renamed.append(Path(dst).name)
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    write_outputs(small_segmentation, tmp_path, ply=True, glb=True)
    assert renamed[-1] == "segments.json" and "scene.glb" in renamed
    assert sorted(renamed) == listing(tmp_path)


def test_failed_ply_export_leaves_nothing(tmp_path, small_segmentation, monkeypatch):
    calls = []
    real_export = trimesh.Trimesh.export

    def export(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise OSError("disk full")
        return real_export(self, *args, **kwargs)

    monkeypatch.setattr(trimesh.Trimesh, "export", export)
    with pytest.raises(OSError, match="disk full"):
        small_segmentation.export(tmp_path / "new", format="ply")
    assert listing(tmp_path) == []  # not even the folder


def test_failed_export_keeps_a_finished_folder(tmp_path, small_segmentation, monkeypatch):
    folder = tmp_path / "out"
    write_outputs(small_segmentation, folder)
    before = {name: (folder / name).read_bytes() for name in listing(folder)}

    def save(self, fp, *args, **kwargs):
        with open(fp, "wb") as f:
            f.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(Image.Image, "save", save)  # the label PNG fails after the PLYs and the GLB are complete
    with pytest.raises(OSError, match="disk full"):
        write_outputs(small_segmentation, folder, ply=True, glb=True)
    assert {name: (folder / name).read_bytes() for name in listing(folder)} == before


def test_failed_glb_export_leaves_nothing(tmp_path, small_segmentation, monkeypatch):
    def export(self, *args, **kwargs):
        raise RuntimeError("exporter crashed")

    monkeypatch.setattr(trimesh.Scene, "export", export)
    with pytest.raises(RuntimeError, match="exporter crashed"):
        small_segmentation.export(tmp_path / "scene.glb")
    assert listing(tmp_path) == []


def test_export_rejects_bad_targets(tmp_path, small_segmentation):
    seg = small_segmentation
    with pytest.raises(ValueError, match="format"):
        seg.export(tmp_path / "scene.obj")
    with pytest.raises(ValueError, match="unknown export format 'obj'"):
        seg.export(tmp_path / "out", format="obj")
    with pytest.raises(ValueError, match="does not exist"):
        seg.export(tmp_path / "missing" / "scene.glb")
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="occupied"):
        seg.export(tmp_path / "file", format="ply")
    assert listing(tmp_path) == ["file"]


def test_a_new_ply_export_replaces_the_segment_files_of_an_old_one(tmp_path, small_segmentation):
    (tmp_path / "object_999.ply").write_bytes(b"from an earlier export")
    (tmp_path / "notes.ply").write_bytes(b"the user's")
    small_segmentation.export(tmp_path, format="ply")
    names = listing(tmp_path)
    assert "object_999.ply" not in names and "notes.ply" in names and "plane_001.ply" in names


# -- permissions, durability, error messages -------------------------------------------------------


def write_every_output(folder, segmentation):
    """Every writer's files in ``folder``: the PLY export's, a GLB and a batch summary."""
    from scenecut3d.batch import SUMMARY_FILE, BatchSummary

    write_outputs(segmentation, folder, ply=True, glb=True)
    write_json(folder / SUMMARY_FILE, BatchSummary("data", folder).to_dict())
    return listing(folder)


def test_outputs_get_the_mode_of_the_umask(tmp_path, small_segmentation):
    for umask, mode in [(0o022, 0o644), (0o077, 0o600)]:
        folder = tmp_path / oct(umask)
        folder.mkdir()
        previous = os.umask(umask)
        try:
            names = write_every_output(folder, small_segmentation)
        finally:
            os.umask(previous)
        assert {"labels.png", "overlay.png", "segments.json", "scene.glb", "plane_001.ply",
                "batch_summary.json"} <= set(names)
        assert {name: oct((folder / name).stat().st_mode & 0o777) for name in names} == {name: oct(mode) for name in names}


def test_outputs_are_synced_before_the_rename_and_their_folder_after(tmp_path, small_segmentation, monkeypatch):
    synced = []  # (inode, is a folder, the final names present then)
    real_fsync = os.fsync

    def fsync(fd):
        st = os.fstat(fd)
        synced.append((st.st_ino, os.path.isdir(f"/proc/self/fd/{fd}"), set(listing(tmp_path))))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    names = write_every_output(tmp_path, small_segmentation)
    inodes = {name: (tmp_path / name).stat().st_ino for name in names}
    files = [(ino, present) for ino, is_dir, present in synced if not is_dir]
    folders = [(ino, present) for ino, is_dir, present in synced if is_dir]
    # every file once, while it still had its temporary name
    assert sorted(ino for ino, _ in files) == sorted(inodes.values())
    by_inode = {ino: name for name, ino in inodes.items()}
    assert all(by_inode[ino] not in present for ino, present in files)
    # the folder after each export's renames
    assert [ino for ino, _ in folders] == [tmp_path.stat().st_ino] * 2
    assert "segments.json" in folders[0][1] and "batch_summary.json" in folders[1][1]


@pytest.mark.parametrize("step", ["write", "sync", "rename"])
def test_a_failed_write_names_the_output_and_leaves_no_temporary_file(tmp_path, small_segmentation, monkeypatch,
                                                                      step):
    from scenecut3d import export

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    if step == "write":
        monkeypatch.setattr(export, "_save_json", full)
    elif step == "sync":
        monkeypatch.setattr(os, "fsync", full)
    else:
        monkeypatch.setattr(os, "replace", full)
    folder = tmp_path / "out"
    with pytest.raises(OSError) as error:
        write_outputs(small_segmentation, folder)
    name = "segments.json" if step == "write" else "labels.png"  # the first output to sync or rename
    assert error.value.errno == errno.ENOSPC
    assert error.value.strerror == f"cannot write {name} in {folder}: No space left on device"
    assert listing(tmp_path) == []
    with pytest.raises(OSError, match=r"cannot write s\.json in .*: No space left on device$") as error:
        write_json(tmp_path / "s.json", {})
    assert ".s.json." not in str(error.value) and listing(tmp_path) == []


def test_the_export_recognises_its_own_temporary_files_and_finished_folders(tmp_path):
    """What batch asks of the export: which files a killed writer left behind, and whether a folder is finished."""
    from scenecut3d.export import SUMMARY_FILE, atomic_paths, is_finished, remove_temporary_files

    (tmp_path / "labels.png").write_bytes(b"kept")
    (tmp_path / ".notes.txt").write_text("kept: not a temporary file of the export")
    assert not is_finished(tmp_path)
    with pytest.raises(RuntimeError):
        with atomic_paths([tmp_path / SUMMARY_FILE, tmp_path / "object_001.ply"]) as tmps:
            for tmp in tmps:
                tmp.write_bytes(b"partial")
            leftovers = [tmp.read_bytes() for tmp in tmps]  # as a killed process would leave them
            remove_temporary_files(tmp_path)
            assert not any(tmp.exists() for tmp in tmps) and leftovers == [b"partial", b"partial"]
            raise RuntimeError
    assert sorted(p.name for p in tmp_path.iterdir()) == [".notes.txt", "labels.png"]
    (tmp_path / SUMMARY_FILE).write_text("{}")
    assert is_finished(tmp_path)
