"""Batch segmentation on Dask (scenecut3d.batch, engine="dask"): a real two-worker LocalCluster, real files.

The cluster is started once for the module (two worker processes, one thread each, loopback, no
dashboard); a worker is killed with SIGKILL in the middle of a batch and the nanny restarts it.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sys

import numpy as np
import pytest

from scenecut3d import batch
from scenecut3d.batch import SUMMARY_FILE, segment_dataset
from scenecut3d.cli import main
from scenecut3d.config import SceneCutConfig
from scenecut3d.synthetic import generate_scene, write_scene
from scenecut3d.frame import read_image

FRAMES = [f"s{seed}_{copy}" for seed in range(3) for copy in range(4)]


def listing(folder):
    return sorted(os.listdir(folder))


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """Twelve 320×240 frames: three generated scenes, four copies each."""
    root = tmp_path_factory.mktemp("frames")
    for seed in range(3):
        scene = generate_scene(seed, 320, 240)
        for copy in range(4):
            write_scene(scene, root, f"s{seed}_{copy}")
    return root


@pytest.fixture(scope="module")
def local_labels(frames, tmp_path_factory):
    """Every frame's labels.png from the local engine, in this process."""
    out = tmp_path_factory.mktemp("local")
    assert segment_dataset(frames, out, workers=1).ok
    return {name: read_image(out / name / "labels.png") for name in FRAMES}


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        yield cluster, client


def worker_pipelines():
    """Run on a worker: the identity of every pipeline it has built, by configuration."""
    return {key: id(pipeline) for key, pipeline in batch._pipelines.items()}


def check_outputs(out, names, labels):
    assert listing(out) == sorted([*names, SUMMARY_FILE])  # one folder per frame, no temporary file
    for name in names:
        assert listing(out / name) == ["labels.png", "overlay.png", "segments.json"]
        json.loads((out / name / "segments.json").read_text(encoding="utf-8"))
        np.testing.assert_array_equal(read_image(out / name / "labels.png"), labels[name])


def test_a_killed_worker_loses_no_frame_and_repeats_none(cluster, frames, local_labels, tmp_path):
    cluster, client = cluster
    pids = client.run(os.getpid)
    killed = []

    def kill_a_busy_worker(result):
        busy = [worker for worker, keys in client.processing().items() if keys and worker in pids]
        if not killed and busy:
            os.kill(pids[busy[0]], signal.SIGKILL)
            killed.append(busy[0])

    summary = segment_dataset(frames, tmp_path / "out", client=client, on_result=kill_a_busy_worker)
    assert killed
    # the killed worker's frames were scheduled again, on a worker that lives
    processing = [key for key, start, finish, *_ in cluster.scheduler.transition_log
                  if finish == "processing" and str(key).startswith("scenecut3d-frame-")]
    assert len(processing) > len(set(processing))
    assert [r.id for r in summary.results] == FRAMES
    assert [r.status for r in summary.results] == ["done"] * len(FRAMES), summary.report()
    assert summary.engine == f"dask {cluster.scheduler_address}, 2 workers"
    check_outputs(tmp_path / "out", FRAMES, local_labels)
    report = json.loads((tmp_path / "out" / SUMMARY_FILE).read_text(encoding="utf-8"))
    assert [r["id"] for r in report["results"]] == FRAMES and report["done"] == len(FRAMES)

    # every worker (the restarted one too) built one pipeline, kept for the next batch
    client.wait_for_workers(2)
    before = client.run(worker_pipelines)
    again = segment_dataset(frames, tmp_path / "again", client=client, max_frames=6)
    assert again.ok and len(again.done) == 6
    assert all(len(p) == 1 for p in before.values()) and client.run(worker_pipelines) == before


def test_scheduler_address_resume_and_a_corrupt_frame(cluster, frames, local_labels, tmp_path):
    cluster, _ = cluster
    data = tmp_path / "data"
    shutil.copytree(frames, data)
    (data / "s1_0_depth.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 40)
    seen = []
    summary = segment_dataset(data, tmp_path / "out", scheduler=cluster.scheduler_address, on_result=seen.append)
    assert sorted(r.id for r in seen) == sorted(FRAMES)
    assert [r.id for r in summary.failed] == ["s1_0"] and "s1_0_depth.png" in summary.failed[0].message
    assert len(summary.done) == len(FRAMES) - 1 and summary.frames_per_second > 0
    check_outputs(tmp_path / "out", [f for f in FRAMES if f != "s1_0"], local_labels)

    shutil.copy(frames / "s1_0_depth.png", data / "s1_0_depth.png")
    again = segment_dataset(data, tmp_path / "out", scheduler=cluster.scheduler_address)
    assert [(r.id, r.status) for r in again.results if r.status != "skipped"] == [("s1_0", "done")]
    check_outputs(tmp_path / "out", FRAMES, local_labels)


def test_a_pipeline_the_workers_cannot_build_stops_the_batch_at_once(cluster, frames, tmp_path):
    _, client = cluster
    config = SceneCutConfig(boundary_model=str(tmp_path / "nowhere.onnx"))
    with pytest.raises(ValueError, match="nowhere.onnx"):
        segment_dataset(frames, tmp_path / "out", client=client, config=config)
    assert not (tmp_path / "out").exists()


def test_a_local_cluster_for_the_run_from_the_command_line(frames, local_labels, tmp_path, capsys):
    pytest.importorskip("distributed")
    assert main(["batch", str(frames), "-o", str(tmp_path / "out"), "--engine", "dask", "--workers", "1",
                 "--max-frames", "2"]) == 0
    assert "2 frames: 2 segmented, 0 already done, 0 failed" in capsys.readouterr().out
    check_outputs(tmp_path / "out", FRAMES[:2], local_labels)


def test_an_unreachable_scheduler_is_an_error(frames, tmp_path, capsys):
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code = main(["batch", str(frames), "-o", str(tmp_path / "out"), "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "cannot connect to the Dask scheduler at tcp://127.0.0.1:9" in err


def test_without_distributed_the_dask_engine_says_what_to_install(frames, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'scenecut3d\[dask\]'"):
        segment_dataset(frames, tmp_path / "out", engine="dask")
    assert main(["batch", str(frames), "-o", str(tmp_path / "out"), "--engine", "dask"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'scenecut3d[dask]'" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("options", "message"), [
    ({"engine": "spark"}, "unknown engine 'spark'"),
    ({"engine": "local", "scheduler": "tcp://127.0.0.1:8786"}, "needs the dask engine"),
    ({"scheduler": "tcp://127.0.0.1:8786", "client": object()}, "not both"),
    ({"scheduler": "tcp://127.0.0.1:8786", "workers": 2}, "workers sizes"),
])
def test_bad_engine_options(frames, tmp_path, options, message):
    with pytest.raises(ValueError, match=message):
        segment_dataset(frames, tmp_path / "out", **options)
    assert not (tmp_path / "out").exists()
