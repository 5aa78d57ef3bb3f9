"""Dataset readers (scenecut3d.datasets: read_folder, read_tum, read_icl, open_dataset) and batch segmentation (scenecut3d.batch).

Every dataset is written by the test from the generated 320×240 scene, in the layout of the
reader under test. The robustness tests break real files, kill real processes (a pool worker, a
``scenecut3d batch`` subprocess) and simulate a full disk by making the PNG/JSON writer raise
``ENOSPC``. The Dask engine is tested in ``test_batch_dask.py``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from PIL import Image

from _sequences import depth_png, write_icl
from scenecut3d.batch import SUMMARY_FILE, segment_dataset, segment_frame
from scenecut3d.datasets import CAMERAS, open_dataset, read_folder, read_icl, read_tum
from scenecut3d.datasets import FrameRef, Sequence, associate, read_trajectory_log
from scenecut3d.synthetic import write_scene
from scenecut3d.frame import read_image


def listing(folder):
    return sorted(os.listdir(folder))


def assert_depth(frame, scene, atol):
    """The frame's depth (metres, NaN invalid) is the scene's (0 invalid) within ``atol``."""
    valid = scene.depth > 0
    np.testing.assert_array_equal(frame.valid, valid)
    np.testing.assert_allclose(frame.depth[valid], scene.depth[valid], atol=atol)


def rotation(angle, axis):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return o3d.geometry.get_rotation_matrix_from_axis_angle(axis * angle)


@pytest.fixture(scope="module")
def pairs(tmp_path_factory, small_scene):
    """A folder of three write_scene frames (sidecars, no intrinsics.json)."""
    root = tmp_path_factory.mktemp("pairs")
    for stem in ("f1", "f2", "f10"):
        write_scene(small_scene, root, stem)
    return root


# -- readers ---------------------------------------------------------------------------------------


def test_folder_of_pairs(pairs, small_scene):
    seq = open_dataset(pairs)
    assert seq.kind == "folder" and [f.name for f in seq] == ["f1", "f2", "f10"]  # natural order
    assert seq.poses is None
    frame = seq[0].frame()  # intrinsics and depth scale from the f1.json sidecar
    assert frame.intrinsics == small_scene.intrinsics
    assert_depth(frame, small_scene, 5e-4)


def test_folder_intrinsics_override_sidecars(tmp_path, small_scene):
    write_scene(small_scene, tmp_path, "a")
    (tmp_path / "a.json").unlink()
    with pytest.raises(ValueError, match="640×480"):  # no camera: PrimeSense, which is 640×480
        read_folder(tmp_path)[0].frame()
    (tmp_path / "intrinsics.json").write_text(json.dumps(small_scene.intrinsics.to_dict()))
    assert read_folder(tmp_path)[0].frame().intrinsics == small_scene.intrinsics


def test_icl_folder_with_an_open3d_trajectory(tmp_path, small_scene):
    poses = []
    for k in range(3):
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = rotation(0.1 * k, [0, 1, 0.2]), [0.1 * k, -0.05 * k, 0.02]
        poses.append(pose)
    write_icl(tmp_path, [small_scene] * len(poses), poses, color_ext=".jpg")
    np.testing.assert_allclose(read_trajectory_log(tmp_path / "trajectory.log"), poses, atol=1e-6)
    seq = open_dataset(tmp_path)
    assert seq.kind == "icl" and [f.name for f in seq] == ["00000", "00001", "00002"]
    np.testing.assert_allclose(seq.poses, poses, atol=1e-6)
    frame = seq[2].frame()
    assert frame.intrinsics == small_scene.intrinsics
    assert_depth(frame, small_scene, 5e-4)

    (tmp_path / "depth" / "00002.png").unlink()
    with pytest.raises(ValueError, match="3 poses for 2 frames"):
        read_icl(tmp_path)


def test_tum_sequence(tmp_path, small_scene):
    root = tmp_path / "rgbd_dataset_freiburg2_desk"
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    rgb_t = [10.0, 10.033, 10.066, 10.5]
    depth_t = [10.006, 10.031, 10.09, 10.2]  # 10.066 ↔ 10.09 is 0.024 s apart: no pair; 10.5 has none
    for t in rgb_t:
        Image.fromarray(small_scene.color).save(root / "rgb" / f"{t:.6f}.png")
    for t in depth_t:
        Image.fromarray(depth_png(small_scene, 5000)).save(root / "depth" / f"{t:.6f}.png")
    header = "# color images\n# file: 'rgbd_dataset_freiburg2_desk.bag'\n# timestamp filename\n"
    (root / "rgb.txt").write_text(header + "".join(f"{t:.6f} rgb/{t:.6f}.png\n" for t in rgb_t))
    (root / "depth.txt").write_text(header + "".join(f"{t:.6f} depth/{t:.6f}.png\n" for t in depth_t))
    quat = [0.0, np.sin(0.25), 0.0, np.cos(0.25)]  # qx qy qz qw: 0.5 rad about y
    (root / "groundtruth.txt").write_text("# timestamp tx ty tz qx qy qz qw\n"
                                          + "".join(f"{9.99 + 0.01 * k:.4f} 1.0 2.0 3.0 {' '.join(map(str, quat))}\n"
                                                    for k in range(3)))
    seq = open_dataset(root, intrinsics=small_scene.intrinsics)
    assert seq.kind == "tum"
    assert [f.name for f in seq] == ["10.000000", "10.033000"]
    assert [f.depth.name for f in seq] == ["10.006000.png", "10.031000.png"]
    assert seq[0].depth_scale == 5000
    expected = np.eye(4)
    expected[:3, :3], expected[:3, 3] = rotation(0.5, [0, 1, 0]), [1, 2, 3]
    np.testing.assert_allclose(seq[0].pose, expected, atol=1e-12)
    assert seq[1].pose is None  # the ground truth ends at 10.01 s
    assert_depth(seq[1].frame(), small_scene, 1e-4)

    # the camera from the folder name, TUM's published fr2 calibration
    assert read_tum(root)[0].intrinsics == CAMERAS["tum_fr2"]
    renamed = root.rename(tmp_path / "my_sequence")
    with pytest.raises(ValueError, match="tum_fr1"):
        read_tum(renamed)
    assert read_tum(renamed, camera="tum_fr3")[0].intrinsics == CAMERAS["tum_fr3"]


def test_associate_matches_tums_associate_py():
    rng = np.random.default_rng(3)
    first, second = np.sort(rng.uniform(0, 10, 400)), np.sort(rng.uniform(0, 10, 350))
    # associate.py: every pair closer than max_difference, closest first, each stamp used once
    candidates = sorted((abs(a - b), a, b) for a in first for b in second if abs(a - b) < 0.02)
    free_a, free_b, expected = set(first), set(second), []
    for _, a, b in candidates:
        if a in free_a and b in free_b:
            free_a.remove(a)
            free_b.remove(b)
            expected.append((a, b))
    expected.sort()
    pairs = associate(first, second, 0.02)
    assert len(pairs) == len(expected) > 100
    assert [(first[i], second[j]) for i, j in pairs] == expected
    assert associate([], [1.0]).shape == (0, 2)


@pytest.mark.parametrize("make", ["missing", "file", "empty", "bad_log", "bad_tum"])
def test_unreadable_datasets(tmp_path, make):
    root = tmp_path / "ds"
    if make == "file":
        root.write_text("x")
    elif make != "missing":
        root.mkdir()
    if make == "bad_log":
        (root / "rgb").mkdir()
        (root / "depth").mkdir()
        (root / "trajectory.log").write_text("0 0 1\n1 0 0 0\n0 1 0 0\n")
    if make == "bad_tum":
        (root / "rgb.txt").write_text("10.0 rgb/a.png\nnot-a-time rgb/b.png\n")
        (root / "depth.txt").write_text("")
    with pytest.raises(ValueError, match="ds"):
        open_dataset(root, intrinsics=CAMERAS["primesense"])


# -- batch -----------------------------------------------------------------------------------------


def test_batch_resumes_and_reports_a_corrupt_frame(tmp_path, pairs, small_scene):
    data = tmp_path / "data"
    shutil.copytree(pairs, data)
    (data / "f2_depth.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 40)  # truncated
    out = tmp_path / "out"
    seen = []
    summary = segment_dataset(data, out, on_result=seen.append)
    assert [r.id for r in summary.results] == ["f1", "f2", "f10"]
    assert [r.status for r in summary.results] == ["done", "failed", "done"]
    assert sorted(r.id for r in seen) == ["f1", "f10", "f2"]
    assert not summary.ok and len(summary.done) == 2 and summary.frames_per_second > 0
    assert "f2_depth.png" in summary.failed[0].message
    assert "failed f2: " in summary.report() and "3 frames: 2 segmented, 0 already done, 1 failed" in summary.report()
    assert listing(out) == [SUMMARY_FILE, "f1", "f10"]
    assert listing(out / "f1") == ["labels.png", "overlay.png", "segments.json"]
    labels = read_image(out / "f1" / "labels.png")
    assert labels.shape == small_scene.depth.shape and labels.max() == summary.results[0].n_planes + summary.results[0].n_objects
    report = json.loads((out / SUMMARY_FILE).read_text())
    assert (report["done"], report["failed"], report["frames"]) == (2, 1, 3)
    assert report["results"][1]["status"] == "failed" and "f2_depth.png" in report["results"][1]["message"]

    # resume: finished frames are skipped; the fixed frame is segmented
    shutil.copy(pairs / "f2_depth.png", data / "f2_depth.png")
    stamp = (out / "f1" / "labels.png").stat().st_mtime_ns
    again = segment_dataset(data, out)
    assert [r.status for r in again.results] == ["skipped", "done", "skipped"] and again.ok
    assert (out / "f1" / "labels.png").stat().st_mtime_ns == stamp
    np.testing.assert_array_equal(read_image(out / "f2" / "labels.png"), labels)
    # a frame whose segments.json is missing is not finished
    (out / "f10" / "segments.json").unlink()
    assert [r.status for r in segment_dataset(data, out).results] == ["skipped", "skipped", "done"]
    assert [r.status for r in segment_dataset(data, out, overwrite=True, max_frames=1).results] == ["done"]


def test_batch_with_workers_and_every_format(tmp_path, pairs):
    out = tmp_path / "out"
    summary = segment_dataset(pairs, out, workers=2, ply=True, glb=True, max_frames=2)
    assert summary.ok and [r.id for r in summary.results] == ["f1", "f2"]
    files = listing(out / "f1")
    assert "scene.glb" in files and any(f.startswith("plane_") and f.endswith(".ply") for f in files)
    single = segment_frame(open_dataset(pairs)[0], tmp_path, overwrite=True)
    assert single.status == "done"
    np.testing.assert_array_equal(read_image(tmp_path / "f1" / "labels.png"), read_image(out / "f1" / "labels.png"))


@pytest.mark.parametrize(("options", "message"), [
    ({"workers": 0}, "workers"),
    ({"workers": 1.5}, "workers"),
    ({"max_frames": 0}, "max_frames"),
    ({"kind": "kinect"}, "kind"),
])
def test_batch_rejects_bad_options(tmp_path, pairs, options, message):
    with pytest.raises(ValueError, match=message):
        segment_dataset(pairs, tmp_path / "out", **options)
    assert listing(tmp_path) == []


def test_batch_refuses_an_output_file(tmp_path, pairs):
    (tmp_path / "out").write_text("x")
    with pytest.raises(ValueError, match="occupied"):
        segment_dataset(pairs, tmp_path / "out")


def test_batch_of_a_sequence_takes_no_reader_options(tmp_path, pairs):
    with pytest.raises(ValueError, match="not to a Sequence"):
        segment_dataset(open_dataset(pairs), tmp_path / "out", camera="tum_fr1")
    summary = segment_dataset(open_dataset(pairs), tmp_path / "out", max_frames=1)
    assert [r.id for r in summary.results] == ["f1"]


def test_batch_default_workers(tmp_path, pairs, monkeypatch):
    """One process per core, at most one per 16 frames to segment."""
    from scenecut3d import batch

    # 3 frames: fewer than 16 per process, so they run here
    assert segment_dataset(pairs, tmp_path / "out").engine == "local, 1 process"
    monkeypatch.setattr(batch, "_FRAMES_PER_PROCESS", 1)
    n = min(3, batch.default_workers())
    summary = segment_dataset(pairs, tmp_path / "out2")
    assert summary.ok and summary.engine == ("local, 1 process" if n == 1 else f"local, {n} processes")


# -- robustness ------------------------------------------------------------------------------------


def no_temporary_files(folder: Path) -> bool:
    return not [p for p in folder.rglob(".*")]


def test_every_kind_of_broken_input_fails_alone(tmp_path, small_scene):
    for stem in ("good", "truncated_color", "garbage_color", "vanished_depth", "truncated_depth"):
        write_scene(small_scene, tmp_path / "data", stem)
    data = tmp_path / "data"
    png = (data / "good_color.png").read_bytes()
    (data / "truncated_color_color.png").write_bytes(png[: len(png) // 2])
    (data / "garbage_color_color.png").write_bytes(b"not an image at all" * 8)
    depth = (data / "good_depth.png").read_bytes()
    (data / "truncated_depth_depth.png").write_bytes(depth[: len(depth) // 3])
    dataset = open_dataset(data)
    (data / "vanished_depth_depth.png").unlink()  # listed, then gone (a network share, a cleaner)
    summary = segment_dataset(dataset, tmp_path / "out", workers=1)
    status = {r.id: r.status for r in summary.results}
    assert status == {"garbage_color": "failed", "good": "done", "truncated_color": "failed",
                      "truncated_depth": "failed", "vanished_depth": "failed"}
    for r in summary.failed:
        assert r.id in r.message and "Traceback" not in r.message, r  # the message names the file
    assert listing(tmp_path / "out") == [SUMMARY_FILE, "good"]


def enospc():
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_full_disk_fails_the_frame_it_hits(tmp_path, pairs, monkeypatch):
    from scenecut3d import export

    save_png = export._save_png

    def fill_up_on_f2_overlay(tmp, image):  # labels.png's temporary file is written by then
        if tmp.parent.name == "f2" and tmp.name.startswith(".overlay.png."):
            raise enospc()
        save_png(tmp, image)

    monkeypatch.setattr(export, "_save_png", fill_up_on_f2_overlay)
    summary = segment_dataset(pairs, tmp_path / "out", workers=1)
    assert [r.status for r in summary.results] == ["done", "failed", "done"]
    assert summary.failed[0].message == f"cannot write overlay.png in {tmp_path / 'out' / 'f2'}: No space left on device"
    assert listing(tmp_path / "out") == [SUMMARY_FILE, "f1", "f10"] and no_temporary_files(tmp_path / "out")


def test_a_summary_that_cannot_be_written(tmp_path, pairs, monkeypatch, capsys):
    from scenecut3d import export
    from scenecut3d.cli import main

    out = tmp_path / "out"
    segment_dataset(pairs, out, workers=1, max_frames=1)
    before = (out / SUMMARY_FILE).read_text()
    save_json = export._save_json

    def fill_up_on_the_summary(tmp, data):
        if tmp.name.startswith(f".{SUMMARY_FILE}."):
            raise enospc()
        save_json(tmp, data)

    monkeypatch.setattr(export, "_save_json", fill_up_on_the_summary)
    with pytest.raises(OSError, match=f"3 frames: 2 segmented, 1 already done, 0 failed .*, but cannot write {SUMMARY_FILE} "
                                      f"in {out}: No space left on device") as error:
        segment_dataset(pairs, out, workers=1)
    assert error.value.errno == errno.ENOSPC
    # the frames are finished, the last complete summary stays, nothing is half-written
    assert listing(out) == [SUMMARY_FILE, "f1", "f10", "f2"] and no_temporary_files(out)
    assert (out / SUMMARY_FILE).read_text() == before
    assert main(["batch", str(pairs), "-o", str(out), "--overwrite", "--workers", "1"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err and SUMMARY_FILE in err


@dataclasses.dataclass(frozen=True, eq=False)
class KillsItsProcess(FrameRef):
    """A frame whose reading kills the process reading it, as a segfault or the OOM killer would."""

    def frame(self, **options):
        os.kill(os.getpid(), signal.SIGKILL)


def test_a_frame_that_kills_its_worker_process_fails_alone(tmp_path, pairs):
    refs = open_dataset(pairs)
    fields = {f.name: getattr(refs[1], f.name) for f in dataclasses.fields(refs[1])}
    dataset = Sequence(pairs, "folder", [refs[0], KillsItsProcess(**fields), refs[2]])
    summary = segment_dataset(dataset, tmp_path / "out", workers=2)
    assert [r.status for r in summary.results] == ["done", "failed", "done"]
    assert "worker process died" in summary.failed[0].message
    assert listing(tmp_path / "out") == [SUMMARY_FILE, "f1", "f10"] and no_temporary_files(tmp_path / "out")


def test_a_killed_batch_resumes_and_leaves_nothing_half_written(tmp_path, small_scene):
    from scenecut3d.cli import main

    names = [f"k{i:02d}" for i in range(12)]
    for name in names:
        write_scene(small_scene, tmp_path / "data", name)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "scenecut3d.cli", "batch", str(tmp_path / "data"), "-o", str(out),
                             "--workers", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(list(out.glob("*/segments.json"))) < 2 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the batch and its worker processes
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    finished = {p.parent.name for p in out.glob("*/segments.json")}
    assert 2 <= len(finished) < len(names) and not (out / SUMMARY_FILE).exists()
    for name in finished:  # what the kill left is complete
        json.loads((out / name / "segments.json").read_text(encoding="utf-8"))
        assert read_image(out / name / "labels.png").shape == small_scene.depth.shape
    # what a process killed while writing leaves: temporary files of a frame and of the summary,
    # named as scenecut3d.export.atomic_paths names them
    unfinished = sorted(set(names) - finished)[0]
    (out / unfinished).mkdir(exist_ok=True)
    (out / unfinished / ".labels.png.0f3a9c2e7b1d4a58.png").write_bytes(b"\x89PNG half")
    (out / f".{SUMMARY_FILE}.9b8e7d6c5a4f3e2d.json").write_text('{"dataset": ')

    assert main(["batch", str(tmp_path / "data"), "-o", str(out), "--workers", "1"]) == 0
    report = json.loads((out / SUMMARY_FILE).read_text(encoding="utf-8"))
    assert [r["id"] for r in report["results"]] == names
    assert {r["id"] for r in report["results"] if r["status"] == "skipped"} == finished
    assert {r["id"] for r in report["results"] if r["status"] == "done"} == set(names) - finished
    assert listing(out) == sorted([*names, SUMMARY_FILE]) and no_temporary_files(out)
    labels = [read_image(out / name / "labels.png") for name in names]
    for name, image in zip(names, labels):
        assert listing(out / name) == ["labels.png", "overlay.png", "segments.json"]
        json.loads((out / name / "segments.json").read_text(encoding="utf-8"))
        np.testing.assert_array_equal(image, labels[0])  # every frame is the same scene


@pytest.mark.parametrize(("signum", "status"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["SIGTERM", "SIGINT"])
def test_a_signalled_batch_ends_its_workers_writes_its_summary_and_resumes(tmp_path, small_scene, signum, status):
    psutil = pytest.importorskip("psutil")
    from scenecut3d.cli import main

    names = [f"s{i}" for i in range(6)]
    for name in names:
        write_scene(small_scene, tmp_path / "data", name)
    out = tmp_path / "out"
    # A child inherits an ignored SIGINT (the tests run as a shell's background job, or under nohup), and the
    # batch then rightly leaves it ignored: start the child with the default disposition instead.
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        proc = subprocess.Popen([sys.executable, "-m", "scenecut3d.cli", "batch", str(tmp_path / "data"), "-o", str(out),
                                 "--workers", "2", "--boundary-model", "geometric"], stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, start_new_session=True)
    finally:
        if inherited is not None:  # None: a handler installed outside Python, which stays replaced
            signal.signal(signal.SIGINT, inherited)
    try:
        deadline = time.monotonic() + 120
        # three frames written: the first one's result has reached the batch's process by then
        while len(list(out.glob("*/segments.json"))) < 3 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        children = psutil.Process(proc.pid).children(recursive=True)
        commands = [" ".join(c.cmdline()) for c in children]
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == status, err.decode()
    assert err.decode().endswith("terminated\n" if signum == signal.SIGTERM else "interrupted\n")
    # the two workers and multiprocessing's resource tracker end with it
    assert len(children) == 3 and sum("multiprocessing.resource_tracker" in c for c in commands) == 1
    _, alive = psutil.wait_procs(children, timeout=10)
    assert not alive
    finished = {p.parent.name for p in out.glob("*/segments.json")}
    assert 3 <= len(finished) < len(names)
    report = json.loads((out / SUMMARY_FILE).read_text(encoding="utf-8"))
    assert report["interrupted"] == signal.Signals(signum).name
    listed = {r["id"] for r in report["results"]}
    # a frame written just before the signal may not have reported back: at most one per worker
    assert listed and listed <= finished and len(finished - listed) <= 2
    assert all(r["status"] == "done" for r in report["results"]) and report["frames"] == len(listed)

    assert main(["batch", str(tmp_path / "data"), "-o", str(out), "--workers", "1", "--boundary-model", "geometric"]) == 0
    report = json.loads((out / SUMMARY_FILE).read_text(encoding="utf-8"))
    assert report["interrupted"] is None and [r["id"] for r in report["results"]] == names
    assert {r["id"] for r in report["results"] if r["status"] == "skipped"} == finished
    assert {r["id"] for r in report["results"] if r["status"] == "done"} == set(names) - finished
    assert listing(out) == sorted([*names, SUMMARY_FILE]) and no_temporary_files(out)
