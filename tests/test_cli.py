"""Command line (scenecut3d.cli), run as real subprocesses on generated files.

Every subprocess pays for importing the package (about a second), so the session fixture starts
all of them at once and the tests read their results.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
import trimesh

from scenecut3d.cli import main
from scenecut3d.synthetic import write_scene
from scenecut3d.frame import read_image

CLI = (sys.executable, "-m", "scenecut3d.cli")


@dataclass
class Run:
    returncode: int
    stdout: str
    stderr: str


@dataclass
class CliSession:
    root: Path
    inputs: dict
    runs: dict


def _launch(commands: dict, cwd: Path) -> dict:
    env = dict(os.environ, MPLBACKEND="Agg")
    procs = {name: subprocess.Popen(argv, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for name, argv in commands.items()}
    runs = {}
    for name, proc in procs.items():
        try:
            out, err = proc.communicate(timeout=180)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
        runs[name] = Run(proc.returncode, out, err)
    return runs


@pytest.fixture(scope="session")
def cli(tmp_path_factory, small_scene):
    root = tmp_path_factory.mktemp("cli")
    inputs = write_scene(small_scene, root / "in", "f")
    inputs["intrinsics"] = str(root / "in" / "intrinsics.json")
    Path(inputs["intrinsics"]).write_text(json.dumps(small_scene.intrinsics.to_dict()), encoding="utf-8")
    inputs["bad_png"] = str(root / "in" / "broken.png")
    Path(inputs["bad_png"]).write_bytes(b"\x89PNG\r\n\x1a\n" + b"not really a PNG" * 4)
    inputs["output_file"] = str(root / "in" / "occupied")
    Path(inputs["output_file"]).write_text("a file, not a folder")
    # a folder of three frames, the second with a corrupt depth image
    for stem in ("a", "b", "c"):
        write_scene(small_scene, root / "dataset", stem)
    (root / "dataset" / "b_depth.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 32)

    def segment(out, color=inputs["color"], depth=inputs["depth"], intrinsics=inputs["intrinsics"]):
        return [*CLI, "segment", "--color", color, "--depth", depth, "--intrinsics", intrinsics, "-o", str(root / out)]

    commands = {
        "help": [*CLI, "--help"],
        "demo_help": [*CLI, "demo", "--help"],
        "segment_help": [*CLI, "segment", "--help"],
        "demo": [*CLI, "demo", "-o", str(root / "demo")],
        "segment": segment("segmented"),
        "batch": [*CLI, "batch", str(root / "dataset"), "-o", str(root / "batch_out")],
        "missing_depth": segment("out_missing", depth=str(root / "in" / "nowhere_depth.png")),
        "unreadable_png": segment("out_unreadable", color=inputs["bad_png"]),
        "bad_depth_scale": [*segment("out_badscale"), "--depth-scale", "abc"],
    }
    console = shutil.which("scenecut3d")
    if console:
        commands["console_help"] = [console, "segment", "--help"]
    return CliSession(root, inputs, _launch(commands, root))


def assert_one_line_error(run, *needles):
    assert run.returncode == 2, run
    assert "Traceback" not in run.stderr, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


# -- help ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "expected"), [
    ("help", ["usage: scenecut3d", "demo", "segment"]),
    ("demo_help", ["usage: scenecut3d demo", "--output", "--boundary-model PATH"]),
    ("segment_help", ["usage: scenecut3d segment", "--color", "--depth", "--intrinsics", "--camera", "--depth-scale",
                      "--ply", "--glb", "tum_fr1", "--boundary-model PATH"]),
])
def test_help(cli, name, expected):
    run = cli.runs[name]
    assert run.returncode == 0, run
    assert run.stderr == ""
    for text in expected:
        assert text in run.stdout


def test_console_script(cli):
    if "console_help" not in cli.runs:
        pytest.skip("the scenecut3d console script is not on PATH")
    run = cli.runs["console_help"]
    assert run.returncode == 0, run
    assert "usage: scenecut3d segment" in run.stdout and "--intrinsics" in run.stdout


# -- demo and segment ------------------------------------------------------------------------------


def check_outputs(folder: Path, shape, extra=()):
    assert sorted(p.name for p in folder.iterdir()) == sorted(["labels.png", "overlay.png", "segments.json", *extra])
    labels = read_image(folder / "labels.png")
    assert labels.dtype == np.uint16 and labels.shape == shape
    overlay = read_image(folder / "overlay.png")
    assert overlay.dtype == np.uint8 and overlay.shape == (*shape, 3)
    summary = json.loads((folder / "segments.json").read_text(encoding="utf-8"))
    assert (summary["height"], summary["width"]) == shape
    assert len(summary["segments"]) == summary["n_planes"] + summary["n_objects"] > 1
    assert set(np.unique(labels).tolist()) - {0} == {s["id"] for s in summary["segments"]}
    return labels, summary


def segment_files(summary):
    return [f"{s['kind']}_{s['id']:03d}.ply" for s in summary["segments"] if s["point_count"]]


def test_demo(cli):
    run = cli.runs["demo"]
    assert run.returncode == 0, run
    summary = json.loads((cli.root / "demo" / "segments.json").read_text(encoding="utf-8"))
    labels, summary = check_outputs(cli.root / "demo", (480, 640), ["scene.glb", *segment_files(summary)])
    assert summary["n_planes"] >= 2 and summary["n_objects"] >= 2
    scene = trimesh.load(cli.root / "demo" / "scene.glb")
    assert set(scene.graph.nodes_geometry) == {f"{s['kind']}_{s['id']:03d}" for s in summary["segments"] if s["point_count"]}
    for s in summary["segments"]:
        if s["kind"] == "plane":
            mesh = o3d.io.read_triangle_mesh(str(cli.root / "demo" / f"plane_{s['id']:03d}.ply"))
            assert np.abs(np.asarray(mesh.vertices) @ s["plane"][:3] + s["plane"][3]).max() < 1e-3
    assert f"wrote {len(segment_files(summary))} segment PLY files" in run.stdout
    assert "SSC" in run.stdout
    assert f"{summary['n_planes']} planes, {summary['n_objects']} objects in a 640×480 frame" in run.stdout


def test_segment_files(cli, small_scene):
    run = cli.runs["segment"]
    assert run.returncode == 0, run
    labels, summary = check_outputs(cli.root / "segmented", small_scene.depth.shape)
    assert summary["intrinsics"] == small_scene.intrinsics.to_dict()
    assert "wrote labels" in run.stdout


def test_segment_every_format(cli, small_scene, tmp_path, capsys):
    out = tmp_path / "segmented_all"
    assert main([*segment_args(cli, out), "--ply", "--glb"]) == 0
    summary = json.loads((out / "segments.json").read_text(encoding="utf-8"))
    assert f"wrote {len(segment_files(summary))} segment PLY files" in capsys.readouterr().out
    labels, _ = check_outputs(out, small_scene.depth.shape, ["scene.glb", *segment_files(summary)])
    ids, counts = np.unique(labels, return_counts=True)
    pixels = dict(zip(ids.tolist(), counts.tolist()))
    for s in summary["segments"]:
        assert s["pixel_count"] == pixels.get(s["id"], 0)
        path = out / f"{s['kind']}_{s['id']:03d}.ply"
        if s["point_count"]:
            geometry = trimesh.load(path)
            if s["kind"] == "plane":  # a quad (two triangles) per measured pixel at most
                assert 0 < len(geometry.faces) <= 2 * s["point_count"]
            else:  # an object mesh or cloud has a vertex per point at most
                assert 0 < len(geometry.vertices) <= s["point_count"]


# -- batch -----------------------------------------------------------------------------------------


def test_batch_goes_on_after_a_corrupt_frame(cli, small_scene):
    run = cli.runs["batch"]
    assert run.returncode == 3, run
    out = cli.root / "batch_out"
    assert sorted(p.name for p in out.iterdir()) == ["a", "batch_summary.json", "c"]
    for frame in ("a", "c"):
        check_outputs(out / frame, small_scene.depth.shape)
    assert "scenecut3d batch: frame b failed:" in run.stderr and "b_depth.png" in run.stderr
    assert "Traceback" not in run.stderr and "segmenting" not in run.stderr  # no progress bar without a terminal
    assert "3 frames: 2 segmented, 0 already done, 1 failed" in run.stdout
    summary = json.loads((out / "batch_summary.json").read_text(encoding="utf-8"))
    assert [(r["id"], r["status"]) for r in summary["results"]] == [("a", "done"), ("b", "failed"), ("c", "done")]


def test_batch_help(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["batch", "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for text in ["usage: scenecut3d batch", "dataset", "--output", "--workers", "--progress", "--camera", "tum_fr3",
                 "rgb.txt", "trajectory.log", "3 (batch)", "--engine {local,dask}", "--scheduler ADDRESS",
                 "scenecut3d[dask]", "--boundary-model PATH"]:
        assert text in out


@pytest.mark.parametrize(("dataset", "extra", "needle"), [
    ("nowhere", [], "nowhere"),
    ("empty", [], "empty"),
    ("dataset", ["--workers", "0"], "workers"),
    ("dataset", ["--depth-scale", "-1"], "depth_scale"),
    ("dataset", ["--camera", "tum_fr1", "--intrinsics", "k.json"], "not allowed with"),
    ("dataset", ["--engine", "local", "--scheduler", "tcp://127.0.0.1:8786"], "needs the dask engine"),
    ("dataset", ["--boundary-model", "nowhere.onnx"], "nowhere.onnx"),
])
def test_batch_bad_dataset_or_options(cli, tmp_path, capsys, dataset, extra, needle):
    (tmp_path / "empty").mkdir()
    root = tmp_path if dataset != "dataset" else cli.root
    argv = ["batch", str(root / dataset), "-o", str(tmp_path / "out"), *extra]
    if needle == "not allowed with":
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        code, err = exit_info.value.code, capsys.readouterr().err
    else:
        code, err = run_main(argv, capsys)
        assert err.count("\n") == 1
    assert code == 2 and needle in err
    assert not (tmp_path / "out").exists()


def test_batch_progress_and_resume(cli, tmp_path, capsys):
    out = tmp_path / "out"
    (tmp_path / "data").mkdir()
    for stem in ("a", "c"):
        for suffix in ("_color.png", "_depth.png", ".json"):
            shutil.copy(cli.root / "dataset" / f"{stem}{suffix}", tmp_path / "data")
    assert main(["batch", str(tmp_path / "data"), "-o", str(out), "--progress", "--max-frames", "1"]) == 0
    captured = capsys.readouterr()
    assert "frame/s" in captured.err and "1/1" in captured.err
    assert main(["batch", str(tmp_path / "data"), "-o", str(out)]) == 0
    assert "2 frames: 1 segmented, 1 already done, 0 failed" in capsys.readouterr().out


# -- errors ----------------------------------------------------------------------------------------


def test_missing_depth_file(cli):
    assert_one_line_error(cli.runs["missing_depth"], "nowhere_depth.png")
    assert not (cli.root / "out_missing").exists()


def test_unreadable_png(cli):
    assert_one_line_error(cli.runs["unreadable_png"], "broken.png")
    assert not (cli.root / "out_unreadable").exists()


def test_bad_arguments_subprocess(cli):
    run = cli.runs["bad_depth_scale"]
    assert run.returncode == 2, run
    assert "usage: scenecut3d segment" in run.stderr and "--depth-scale" in run.stderr
    assert "Traceback" not in run.stderr
    assert not (cli.root / "out_badscale").exists()


def run_main(argv, capsys):
    code = main(argv)
    return code, capsys.readouterr().err


def segment_args(cli, out, **overrides):
    files = {"color": cli.inputs["color"], "depth": cli.inputs["depth"], "intrinsics": cli.inputs["intrinsics"], **overrides}
    return ["segment", "--color", files["color"], "--depth", files["depth"], "--intrinsics", files["intrinsics"], "-o", str(out)]


def test_missing_intrinsics_file(cli, tmp_path, capsys):
    code, err = run_main(segment_args(cli, tmp_path / "o", intrinsics=str(tmp_path / "nowhere.json")), capsys)
    assert code == 2 and err.count("\n") == 1 and "nowhere.json" in err


def test_binary_intrinsics_file_is_named(cli, tmp_path, capsys):
    code, err = run_main(segment_args(cli, tmp_path / "o", intrinsics=cli.inputs["labels"]), capsys)
    assert code == 2 and "f_labels.png" in err


def test_output_that_is_a_file(cli, capsys):
    code, err = run_main(segment_args(cli, cli.inputs["output_file"]), capsys)
    assert code == 2 and "occupied" in err


@pytest.mark.parametrize("argv", [
    [],
    ["frobnicate"],
    ["segment"],
    ["segment", "--color", "c.png", "--depth", "d.png", "-o", "out"],  # no camera
    ["segment", "--color", "c.png", "--depth", "d.png", "--camera", "primesense", "--intrinsics", "k.json", "-o", "out"],
    ["segment", "--color", "c.png", "--depth", "d.png", "--camera", "kinect", "-o", "out"],
    ["segment", "--color", "c.png", "--depth", "d.png", "--camera", "primesense"],  # no output
    ["segment", "--color", "c.png", "--depth", "d.png", "--camera", "primesense", "-o", "out", "--depth-scale", "x"],
    ["demo", "--no-such-option"],
])
def test_bad_arguments(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert "usage: scenecut3d" in capsys.readouterr().err


def test_invalid_values_exit_2_with_a_message(cli, tmp_path, capsys):
    color, depth = cli.inputs["color"], cli.inputs["depth"]
    assert main(["segment", "--color", color, "--depth", depth, "--intrinsics", cli.inputs["intrinsics"],
                 "--depth-scale", "-5", "-o", str(tmp_path / "a")]) == 2
    assert "depth_scale" in capsys.readouterr().err
    # the PrimeSense camera is 640×480; the files are 320×240
    assert main(["segment", "--color", color, "--depth", depth, "--camera", "primesense", "-o", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "640×480" in err
    # a colour image given as depth
    assert main(["segment", "--color", color, "--depth", color, "--intrinsics", cli.inputs["intrinsics"],
                 "-o", str(tmp_path / "c")]) == 2
    assert "f_color.png" in capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == []


@pytest.mark.parametrize("command", ["segment", "demo"])
def test_a_missing_boundary_model_is_named(cli, tmp_path, capsys, command):
    argv = segment_args(cli, tmp_path / "o") if command == "segment" else ["demo", "-o", str(tmp_path / "o")]
    code, err = run_main([*argv, "--boundary-model", str(tmp_path / "nowhere.onnx")], capsys)
    assert code == 2 and err.count("\n") == 1 and "nowhere.onnx" in err
    assert not (tmp_path / "o").exists()


def test_the_shipped_model_is_the_default_and_geometric_is_a_choice(cli, tmp_path, capsys):
    from scenecut3d.boundary import default_model_path

    assert main([*segment_args(cli, tmp_path / "m"), "--boundary-model", str(default_model_path())]) == 0
    np.testing.assert_array_equal(read_image(tmp_path / "m" / "labels.png"),
                                  read_image(cli.root / "segmented" / "labels.png"))
    assert main([*segment_args(cli, tmp_path / "g"), "--boundary-model", "geometric"]) == 0
    assert (read_image(tmp_path / "g" / "labels.png") != read_image(cli.root / "segmented" / "labels.png")).any()


# -- metric scale ------------------------------------------------------------------------------------


def test_version(capsys):
    import importlib.metadata

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"scenecut3d {importlib.metadata.version('scenecut3d')}"


@pytest.fixture(scope="module")
def tum_frame(tmp_path_factory):
    """A 640×480 plane 2.5 m from the camera (TUM fr2 calibration) as a TUM depth PNG (1/5000 m)."""
    from scenecut3d.datasets.sequences import CAMERAS

    k, root = CAMERAS["tum_fr2"], tmp_path_factory.mktemp("tum")
    u, v = np.meshgrid(np.arange(k.width), np.arange(k.height))
    n = np.array([0.2, -0.3, -1.0]) / np.linalg.norm([0.2, -0.3, -1.0])
    depth = -2.5 / (((u - k.cx) / k.fx) * n[0] + ((v - k.cy) / k.fy) * n[1] + n[2])
    from PIL import Image

    Image.fromarray(np.round(depth * 5000).astype(np.uint16)).save(root / "depth.png")
    Image.fromarray(np.full((k.height, k.width, 3), 128, np.uint8)).save(root / "rgb.png")
    (root / "k.json").write_text(json.dumps({**k.to_dict(), "depth_scale": 5000}))
    return root


@pytest.mark.parametrize("camera", [["--camera", "tum_fr2"], ["--intrinsics", "k.json"]])
def test_segment_takes_the_depth_scale_of_the_camera_or_intrinsics_file(tum_frame, tmp_path, capsys, camera):
    if camera[0] == "--intrinsics":
        camera = ["--intrinsics", str(tum_frame / "k.json")]
    code, err = run_main(["segment", "--color", str(tum_frame / "rgb.png"), "--depth", str(tum_frame / "depth.png"),
                          *camera, "--strict", "-o", str(tmp_path / "o")], capsys)
    assert code == 0 and err == ""
    planes = [s for s in json.loads((tmp_path / "o" / "segments.json").read_text())["segments"] if s["kind"] == "plane"]
    assert len(planes) == 1 and abs(planes[0]["plane"][3] - 2.5) < 0.01  # metres: the plane is 2.5 m away


def test_segment_warns_in_one_line_and_strict_refuses(cli, tmp_path, capsys):
    code, err = run_main([*segment_args(cli, tmp_path / "w"), "--depth-scale", "1"], capsys)
    assert code == 0
    assert err.count("\n") == 1 and err.startswith("scenecut3d segment: warning: ")
    assert "median valid depth" in err and "1000 (millimetres" in err and "--depth-scale" in err
    code, err = run_main([*segment_args(cli, tmp_path / "s"), "--depth-scale", "1", "--strict"], capsys)
    assert code == 2 and err.count("\n") == 1 and "error" in err and "median valid depth" in err
    assert not (tmp_path / "s").exists()


def test_segment_warns_about_8_bit_depth(cli, tmp_path, capsys):
    from PIL import Image

    depth8 = tmp_path / "depth8.png"
    Image.fromarray((read_image(cli.inputs["depth"]) // 256).astype(np.uint8)).save(depth8)
    code, err = run_main([*segment_args(cli, tmp_path / "o", depth=str(depth8)), "--strict"], capsys)
    assert code == 2 and "depth8.png' is 8-bit" in err and "16-bit" in err


def test_batch_warns_per_frame_and_strict_fails_the_frame(cli, small_scene, tmp_path, capsys):
    dataset = tmp_path / "ds"
    write_scene(small_scene, dataset, "a")
    code, err = run_main(["batch", str(dataset), "-o", str(tmp_path / "w"), "--depth-scale", "1"], capsys)
    assert code == 0
    assert [line for line in err.splitlines() if "warning" in line] == [
        line for line in err.splitlines() if line.startswith("scenecut3d batch: warning: ") and "a_depth.png" in line]
    assert "scenecut3d batch: warning: " in err
    code, err = run_main(["batch", str(dataset), "-o", str(tmp_path / "s"), "--depth-scale", "1", "--strict"], capsys)
    assert code == 3 and "frame a failed" in err and "median valid depth" in err
    summary = json.loads((tmp_path / "s" / "batch_summary.json").read_text())
    assert "median valid depth" in json.dumps(summary)
