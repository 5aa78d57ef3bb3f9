"""Start-up cost: ``import scenecut3d`` and ``scenecut3d --help`` load no heavy module (names load on first use).

Each probe is a fresh interpreter, as a new user's is, and reports the modules it loaded; the tests
assert on those, never on time.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

import scenecut3d

# What the pipeline, the boundary detectors and the writers use; none belongs at start-up.
HEAVY = ("numpy", "scipy", "open3d", "cv2", "higra", "onnxruntime", "trimesh", "torch", "matplotlib", "PIL", "tqdm",
         "dask", "distributed", "skimage", "h5py", "rerun", "rosbags", "scenecut3d._native")

REPORT = "import sys; print(' '.join(sorted(sys.modules)))"

PROBES = {
    "import": "import scenecut3d\n" + REPORT,
    "help": "import contextlib\nfrom scenecut3d.cli import main\nwith contextlib.suppress(SystemExit):\n"
            "    main(['--help'])\n" + REPORT,
    "subcommand help": "import contextlib\nfrom scenecut3d.cli import main\nfor command in ('demo', 'segment', 'batch'):\n"
                       "    with contextlib.suppress(SystemExit):\n        main([command, '--help'])\n" + REPORT,
    "version": "import contextlib\nfrom scenecut3d.cli import main\nwith contextlib.suppress(SystemExit):\n"
               "    main(['--version'])\n" + REPORT,
}


def _heavy(modules: set) -> set:
    return {m for m in modules if any(m == h or m.startswith(h + ".") for h in HEAVY)}


@pytest.fixture(scope="module")
def loaded() -> dict:
    """Probe name → (stdout lines before the report, the set of modules loaded), all probes run at once."""
    procs = {name: subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for name, code in PROBES.items()}
    result = {}
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, f"{name}: {err}"
        *printed, report = out.rstrip("\n").split("\n")
        result[name] = (printed, set(report.split()))
    return result


@pytest.mark.parametrize("probe", list(PROBES))
def test_start_up_imports_nothing_heavy(loaded, probe):
    printed, modules = loaded[probe]
    assert "scenecut3d" in modules
    assert not _heavy(modules)


def test_import_loads_no_submodule_but_the_package(loaded):
    _, modules = loaded["import"]
    assert {m for m in modules if m.startswith("scenecut3d.")} == set()


def test_help_still_prints_the_commands_and_cameras(loaded):
    help_text = "\n".join(loaded["help"][0])
    assert "usage: scenecut3d" in help_text and "{demo,segment,batch,fuse}" in help_text
    assert "--camera {primesense,tum_fr1,tum_fr2,tum_fr3}" in "\n".join(loaded["subcommand help"][0])
    assert loaded["version"][0] == [f"scenecut3d {scenecut3d.__version__}"]


def test_lazy_names_resolve_and_are_listed():
    from scenecut3d import config, frame, fusion, pipeline, segmentation

    home = {"SceneCutConfig": config, "DepthScaleWarning": frame, "Frame": frame, "Intrinsics": frame,
            "as_frame": frame, "SceneCut": pipeline, "segment_pointcloud": pipeline, "Segment": segmentation,
            "Segmentation": segmentation, "fuse": fusion, "InstanceMap": fusion}
    assert set(scenecut3d.__all__) == set(home)
    for name, module in home.items():
        assert getattr(scenecut3d, name) is getattr(module, name)
        assert name in dir(scenecut3d)
    assert "__version__" in dir(scenecut3d)
    namespace = {}
    exec("from scenecut3d import *", namespace)
    assert set(scenecut3d.__all__) <= set(namespace)


def test_submodules_are_attributes_and_unknown_names_are_not():
    code = ("import scenecut3d\n"
            "assert scenecut3d.pipeline.SceneCut is scenecut3d.SceneCut\n"
            "assert scenecut3d.boundary.BoundaryMap is not None\n"
            "assert not hasattr(scenecut3d, 'no_such_name')\n"
            "try:\n    scenecut3d.no_such_name\nexcept AttributeError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "module 'scenecut3d' has no attribute 'no_such_name'"


def test_cli_camera_choices_are_the_datasets_cameras():
    from scenecut3d._cameras import CAMERA_NAMES
    from scenecut3d.cli import build_parser
    from scenecut3d.datasets.sequences import CAMERA_DEPTH_SCALES, CAMERAS
    from scenecut3d.frame import Intrinsics

    assert list(CAMERAS) == list(CAMERA_DEPTH_SCALES) == list(CAMERA_NAMES)
    assert CAMERAS["primesense"] == Intrinsics.primesense()
    segment = build_parser()._subparsers._group_actions[0].choices["segment"]
    camera = next(a for a in segment._actions if "--camera" in a.option_strings)
    assert list(camera.choices) == list(CAMERA_NAMES)


def test_terminated_is_one_class_for_the_cli_and_the_batch():
    from scenecut3d import batch, cli

    assert cli.Terminated is batch.Terminated
    assert isinstance(batch.Terminated(), SystemExit) and batch.Terminated().code == 143


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the process's memory map (/proc/self/maps)")
def test_segmenting_loads_pcl_common_alone_until_a_pcl_method_runs():
    """The segmentation core builds PCL's normals and planes from PCL's headers and links PCL's common
    library alone; PCL's feature and segmentation libraries (and what they link) come with
    scenecut3d._pcl_methods, when PCL's edges, connected components or LCCP run."""
    code = (
        "import re, scenecut3d\n"
        "from scenecut3d.geometry import estimate_normals, organized_connected_components\n"
        "from scenecut3d.synthetic import generate_scene\n"
        "def loaded():\n"
        "    return sorted(set(re.findall(r'libpcl_[a-z_]+', open('/proc/self/maps').read())))\n"
        "frame = generate_scene(0, 160, 120).frame()\n"
        "seg = scenecut3d.SceneCut()(frame)\n"
        "print(len(seg.segments), *loaded(), sep=',')\n"
        "organized_connected_components(frame.xyz, estimate_normals(frame.xyz)[0])\n"
        "print(*loaded(), sep=',')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    before, after = (line.split(",") for line in proc.stdout.splitlines()[-2:])
    assert int(before[0]) > 0  # the frame was segmented: normals and PCL's plane proposals ran
    assert before[1:] == ["libpcl_common"]
    assert {"libpcl_common", "libpcl_features", "libpcl_segmentation"} <= set(after)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the process's memory map (/proc/self/maps)")
def test_segmenting_loads_no_pcd_io_until_a_pcd_file_is_written(tmp_path):
    """The segmentation core links no PCL I/O (nor the VTK and OpenNI libraries it loads): they come
    with scenecut3d._pcd, when a PCD file is read or written."""
    code = (
        "import scenecut3d\n"
        "from scenecut3d.export import write_outputs\n"
        "from scenecut3d.synthetic import generate_scene\n"
        "def loaded():\n"
        "    maps = open('/proc/self/maps').read()\n"
        "    return [name for name in ('libpcl_io', 'libvtk', 'libOpenNI') if name in maps]\n"
        "seg = scenecut3d.SceneCut()(generate_scene(0, 160, 120).frame())\n"
        "print(*loaded(), sep=',')\n"
        f"write_outputs(seg, {str(tmp_path)!r}, pcd=True)\n"
        "print(*loaded(), sep=',')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    before, after = proc.stdout.splitlines()[-2:]
    assert before == ""
    assert "libpcl_io" in after.split(",")
    assert (tmp_path / "scene.pcd").is_file()
