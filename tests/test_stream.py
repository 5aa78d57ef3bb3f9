"""SceneCut.stream: input order, every input kind, bounded read-ahead, errors naming their frame, no
threads left behind, and results equal to one-at-a-time calls. Small generated frames keep it fast."""

from __future__ import annotations

import itertools
import threading

import numpy as np
import open3d as o3d
import pytest

from scenecut3d import Frame, SceneCut
from scenecut3d.synthetic import generate_scene, write_scene

W, H = 160, 120


@pytest.fixture(scope="module")
def scenes():
    return [generate_scene(seed, W, H) for seed in range(4)]


@pytest.fixture(scope="module")
def cut():
    return SceneCut()


@pytest.fixture(scope="module")
def one_at_a_time(cut, scenes):
    return [cut(scene.frame()) for scene in scenes]


def stream_threads() -> list:
    return [t for t in threading.enumerate() if t.name.startswith("scenecut3d-stream")]


def same(a, b) -> bool:
    return (np.array_equal(a.labels, b.labels) and [s.kind for s in a.segments] == [s.kind for s in b.segments]
            and np.array_equal(a.scores.node_score, b.scores.node_score))


def test_results_in_input_order_equal_one_at_a_time(cut, scenes, one_at_a_time):
    frames = [scene.frame() for scene in scenes] * 2  # 8 frames, 2 workers: several rounds in flight
    results = list(cut.stream(frames, workers=2))
    assert len(results) == len(frames)
    for k, seg in enumerate(results):
        assert same(seg, one_at_a_time[k % len(scenes)]), f"frame {k} differs from its one-at-a-time segmentation"
    assert not any(same(one_at_a_time[0], seg) for seg in one_at_a_time[1:])  # the order check can fail
    assert not stream_threads()


def test_frames_streamed_start_no_thread_of_their_own(cut, scenes, one_at_a_time, monkeypatch):
    """One at a time, a frame runs some stages on a second thread; streamed, its frames overlap
    already, and each is segmented in its worker's thread alone (a second thread per frame would add
    its memory, not speed)."""
    import scenecut3d.pipeline as pipeline

    started = []
    real = pipeline.ThreadPoolExecutor

    def counting(*args, **kwargs):
        started.append(threading.current_thread().name)
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "ThreadPoolExecutor", counting)
    assert same(cut(scenes[0].frame()), one_at_a_time[0]) and len(started) == 1
    results = list(cut.stream([scene.frame() for scene in scenes], workers=2))
    assert len(started) == 1
    assert all(same(r, e) for r, e in zip(results, one_at_a_time))


def test_a_failing_stage_run_in_the_workers_thread_names_its_frame(cut, scenes, monkeypatch):
    import scenecut3d.pipeline as pipeline

    class Failure(RuntimeError):
        pass

    def fail(*args, **kwargs):
        raise Failure("PCL failed")

    monkeypatch.setattr(pipeline, "propose_planes", fail)
    with pytest.raises(Failure, match="frame 0 of the stream: PCL failed"):
        list(cut.stream([scene.frame() for scene in scenes], workers=2))
    assert not stream_threads()


def test_every_input_kind_in_one_stream(cut, scenes, one_at_a_time):
    s0, s1, s2, s3 = scenes
    depth_mm = np.round(s2.depth * 1000).astype(np.uint16)
    legacy = o3d.geometry.RGBDImage.create_from_color_and_depth(
        o3d.geometry.Image(s2.color), o3d.geometry.Image(depth_mm), depth_scale=1000.0, depth_trunc=1e6,
        convert_rgb_to_intensity=False)
    tensor = o3d.t.geometry.RGBDImage(o3d.t.geometry.Image(s3.color), o3d.t.geometry.Image(np.round(s3.depth * 1000).astype(np.uint16)))
    items = [s0.frame(), (s1.color, s1.depth), legacy, tensor]
    results = list(cut.stream(items, s0.intrinsics, workers=2))
    expected = [cut(item, s0.intrinsics) for item in items]
    assert [r.labels.shape for r in results] == [(H, W)] * 4
    assert all(same(r, e) for r, e in zip(results, expected))
    assert same(results[0], one_at_a_time[0])
    assert isinstance(results[1].frame, Frame) and results[2].frame.intrinsics == s0.intrinsics


def test_reads_no_further_ahead_than_the_buffer(cut, scenes):
    pulled = []

    def endless():
        for k in itertools.count():
            pulled.append(k)
            yield scenes[k % len(scenes)].frame()

    buffer = 3
    stream = cut.stream(endless(), workers=2, buffer=buffer)
    assert not pulled  # lazy: nothing read before the first result is asked for
    for k, _ in zip(range(6), stream):
        assert len(pulled) <= k + buffer, f"{len(pulled)} frames read when result {k} was yielded"
        assert len(pulled) >= k + 1
    stream.close()  # leaving an endless stream early stops its threads
    assert not stream_threads()
    assert len(pulled) <= 6 + buffer - 1


def test_error_names_its_frame_and_ends_the_stream_cleanly(cut, scenes, one_at_a_time):
    pulled = []

    def frames():
        for k in range(6):
            pulled.append(k)
            if k == 2:
                yield (scenes[0].color, scenes[0].depth[:-1])  # mismatched sizes
            else:
                yield scenes[k % len(scenes)].frame()

    stream = cut.stream(frames(), workers=2, buffer=2)
    assert same(next(stream), one_at_a_time[0])
    assert same(next(stream), one_at_a_time[1])
    with pytest.raises(ValueError, match=r"^frame 2 of the stream: ") as info:
        next(stream)
    assert info.value.frame_index == 2
    assert len(pulled) <= 4  # frame 3 at most was read beyond the failing one
    with pytest.raises(StopIteration):
        next(stream)
    assert not stream_threads()


def test_error_of_the_input_itself_is_named_and_stops_cleanly(cut, scenes):
    def frames():
        yield scenes[0].frame()
        raise OSError(5, "cannot read the camera")

    results = []
    with pytest.raises(OSError) as info:
        for seg in cut.stream(frames(), workers=2):
            results.append(seg)
    assert info.value.frame_index == 1 and "raised by frame 1 of the stream" in info.value.__notes__
    assert len(results) == 1 and results[0].labels.shape == (H, W)  # the frame before it still came
    assert not stream_threads()


def test_arguments_are_checked_when_the_stream_is_made(cut):
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="workers must be a positive integer"):
            cut.stream([], workers=bad)
        with pytest.raises(ValueError, match="buffer must be a positive integer"):
            cut.stream([], buffer=bad)
    assert list(cut.stream([])) == []
    with pytest.raises(TypeError, match="frames must be an iterable of frames, got int"):
        cut.stream(42)


def test_batch_in_one_process_runs_the_stream_and_fails_a_bad_frame_alone(tmp_path, scenes, cut, monkeypatch):
    from PIL import Image

    from scenecut3d import _stream, batch

    data = tmp_path / "data"
    for k, scene in enumerate(scenes):
        write_scene(scene, data, f"f{k}")
    Image.fromarray(np.full_like(scenes[1].color, 7)).save(data / "f1_color.png")  # the pipeline below fails on it
    (data / "f2_depth.png").write_bytes(b"not a png")  # cannot be read at all

    def pipeline(config):
        def segment(frame):
            if (frame.color == 7).all():
                raise ValueError("the test's failing frame")
            return cut(frame)
        return segment

    streamed = []
    original = _stream.segment_stream

    def recording(segment, frames, workers, buffer):
        for result in original(segment, frames, workers, buffer):
            streamed.append(result[0].name)
            yield result

    monkeypatch.setattr(batch, "_pipeline", pipeline)
    monkeypatch.setattr(_stream, "segment_stream", recording)
    summary = batch.segment_dataset(data, tmp_path / "out", workers=1)
    assert {r.id: (r.status, r.message) for r in summary.results if r.status == "failed"}.keys() == {"f1", "f2"}
    assert {r.id: r.status for r in summary.results} == {"f0": "done", "f1": "failed", "f2": "failed", "f3": "done"}
    assert next(r.message for r in summary.results if r.id == "f1") == "the test's failing frame"
    assert streamed == ["f0", "f1", "f3"]  # in order; f2 never reached the stream
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [batch.SUMMARY_FILE, "f0", "f3"]
    for k in (0, 3):
        labels = np.asarray(Image.open(tmp_path / "out" / f"f{k}" / "labels.png"))
        frame = Frame.from_files(data / f"f{k}_color.png", data / f"f{k}_depth.png", scenes[k].intrinsics)
        assert np.array_equal(labels, cut(frame).labels)
    assert not stream_threads()


def test_stream_benchmark_smoke(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "stream.py"
    proc = subprocess.run([sys.executable, str(script), "--frames", "1", "--rounds", "1", "--workers", "2",
                           "--memory-frames", "4", "--memory-every", "2", "--out", str(tmp_path)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "SceneCut.stream vs one frame at a time" in proc.stdout and "Resident memory while streaming" in proc.stdout
    report = json.loads((tmp_path / "stream.json").read_text())
    assert report["rates"]["summary"]["stream_over_one_at_a_time"] > 0
    assert [k for k, _ in report["memory"]["trace"]] == [2, 4] and report["memory"]["peak_mb"] > 100
