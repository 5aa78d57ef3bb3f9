"""Export stage: every file the package writes, written atomically.

Each writer writes to a temporary file in the target's folder, syncs it to disk and renames it
into place, then syncs the folder, so an interrupted or failed export never leaves a partial file
behind, not even after a power cut. Exports of several files write all of them first and rename
them only when every one is complete, ``segments.json`` last: a folder with a ``segments.json``
holds a finished export. Files get the mode ``open`` gives new files (0o666 less the umask: 0644
under umask 022), and an error names the output it could not write, never its temporary file.

Formats: PNG (labels, overlay), JSON (summary), PLY (one per segment: a mesh when it has faces,
else points; or the whole labelled cloud in one file), GLB (one glTF scene, one node per segment)
and PCD (the organized labelled cloud, ``pcl::PointXYZRGBL``, written by PCL).
"""

from __future__ import annotations

import contextlib
import errno
import functools
import json
import os
import re
import secrets
from pathlib import Path

import numpy as np

from ._validate import rigid_pose

__all__ = ["LABELS_FILE", "OVERLAY_FILE", "SUMMARY_FILE", "SCENE_FILE", "is_finished", "remove_temporary_files",
           "atomic_path", "atomic_paths", "write_png", "write_json", "save_images", "write_outputs",
           "export_segmentation", "write_glb", "write_pcd", "write_ply", "build_scene", "segment_name", "FORMATS",
           "CLOUD_FILE",
           "pose_to_dict", "world_frame_summary", "WORLD_COORDINATES"]

FORMATS = ("glb", "ply", "pcd")

#: The files of an export (:func:`write_outputs`); a folder holding ``SUMMARY_FILE`` holds a finished one.
LABELS_FILE, OVERLAY_FILE, SUMMARY_FILE, SCENE_FILE = "labels.png", "overlay.png", "segments.json", "scene.glb"
CLOUD_FILE = "scene.pcd"

_SEGMENT_FILE = re.compile(r"(plane|object)_\d{3,}\.ply")
# What atomic_paths names its temporary files: ".<name>.<16 hex digits><suffix>".
_TEMPORARY_FILE = re.compile(r"\..+\.[0-9a-f]{16}(\.\w+)?")

# glTF is y-up with the camera looking down -z; the camera frame is y-down, looking down +z.
_CAMERA_TO_GLTF = np.diag([1.0, -1.0, -1.0, 1.0])


def _output_error(path: Path, error: OSError) -> OSError:
    """``error`` (same errno) with a message naming the output ``path``, not a temporary file."""
    message = f"cannot write {path.name} in {os.fspath(path.parent)}: {error.strerror or error}"
    return OSError(error.errno, message) if error.errno else OSError(message)


@contextlib.contextmanager
def _writing(path: Path):
    """Raise an ``OSError`` of the block as :func:`_output_error` of ``path``."""
    try:
        yield
    except OSError as e:
        raise _output_error(path, e) from e


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_paths(paths):
    """Yield temporary paths beside ``paths``; rename them into place, in order, only if the block succeeds.

    Each temporary file is created empty, as ``open`` creates files (mode 0o666 less the umask),
    for the block to write. When it succeeds every file is synced to disk, then all are renamed,
    then their folders are synced: a file in place is complete, even after a power cut. When
    anything fails the temporary files are removed.

    Raises
    ------
    ValueError
        If the folder of a path does not exist.
    OSError
        When a temporary file cannot be created, synced or renamed, naming its output
        (``cannot write segments.json in /out/f1: No space left on device``).
    """
    paths = [Path(p) for p in paths]
    for path in paths:
        if path.parent and not path.parent.exists():
            raise ValueError(f"output folder does not exist: {str(path.parent)!r}")
    tmps = []
    try:
        for path in paths:
            tmp = path.with_name(f".{path.name}.{secrets.token_hex(8)}{path.suffix}")  # see _TEMPORARY_FILE
            with _writing(path):
                # the kernel applies the umask (and a folder's default ACL) to 0o666, as for any new file
                os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            tmps.append(tmp)
        yield list(tmps)
        for tmp, path in zip(tmps, paths):
            with _writing(path):
                _fsync(tmp)
        for tmp, path in zip(tmps, paths):
            with _writing(path):
                os.replace(tmp, path)
    except BaseException:
        for tmp in tmps:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        raise
    for folder, path in {path.parent: path for path in paths}.items():  # each folder with its last file
        with _writing(path):
            try:
                _fsync(folder)
            except OSError as e:
                if e.errno != errno.EINVAL:  # EINVAL: a filesystem that cannot sync folders
                    raise


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it to ``path`` only if the block succeeds."""
    with atomic_paths([path]) as (tmp,):
        yield tmp


def is_finished(folder) -> bool:
    """Whether ``folder`` holds a finished :func:`write_outputs` export (its ``segments.json``)."""
    return (Path(folder) / SUMMARY_FILE).is_file()


def remove_temporary_files(folder) -> None:
    """Remove the temporary files a writer killed mid-write left in ``folder`` (if it exists)."""
    folder = Path(folder)
    if folder.is_dir():
        for path in folder.iterdir():
            if _TEMPORARY_FILE.fullmatch(path.name):
                path.unlink(missing_ok=True)


def _write_files(files: list) -> None:
    """Write ``files``, ``(path, write)`` pairs where ``write(tmp)`` writes one, through :func:`atomic_paths`.

    An ``OSError`` of a ``write`` names its output, as those of :func:`atomic_paths` do.
    """
    with atomic_paths([path for path, _ in files]) as tmps:
        for tmp, (path, write) in zip(tmps, files):
            with _writing(path):
                write(tmp)


def _check_png(image) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype not in (np.uint8, np.uint16) or image.ndim not in (2, 3):
        raise TypeError(f"PNG images must be H×W uint8/uint16 or H×W×3 uint8, got {image.dtype} {image.shape}")
    if image.dtype == np.uint16 and image.ndim != 2:
        raise TypeError("16-bit PNG images must be single-channel")
    return image


def _save_png(tmp: Path, image: np.ndarray) -> None:
    from PIL import Image

    Image.fromarray(image).save(tmp, format="PNG")


def _save_json(tmp: Path, data) -> None:
    tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")


def _save_bytes(tmp: Path, data: bytes) -> None:
    tmp.write_bytes(data)


def write_png(path, image: np.ndarray) -> Path:
    """Write an (H, W) uint8/uint16 or (H, W, 3) uint8 image as PNG."""
    image = _check_png(image)
    _write_files([(Path(path), functools.partial(_save_png, image=image))])
    return Path(path)


def write_json(path, data) -> Path:
    """Write ``data`` as indented UTF-8 JSON."""
    _write_files([(Path(path), functools.partial(_save_json, data=data))])
    return Path(path)


def segment_name(segment) -> str:
    """``plane_003`` / ``object_012``: the segment's node name in GLB files and file stem in PLY exports."""
    return f"{segment.kind}_{segment.id:03d}"


def _segment_geometry(segmentation) -> dict:
    """Segment id → ``trimesh.Trimesh`` (when it has faces) or ``trimesh.PointCloud`` (its valid points), or None."""
    import trimesh

    meshes = {**segmentation.plane_meshes(), **segmentation.object_meshes()}
    xyz = segmentation.frame.xyz.reshape(-1, 3)
    rgb = segmentation.frame.color.reshape(-1, 3)
    out = {}
    for s in segmentation.segments:
        mesh = meshes.get(s.id)
        if mesh is not None and len(mesh.faces):
            out[s.id] = mesh
        elif s.point_count:
            colors = np.concatenate([rgb[s.indices], np.full((s.point_count, 1), 255, np.uint8)], axis=1)
            out[s.id] = trimesh.PointCloud(xyz[s.indices].astype(np.float64), colors=colors)
        else:
            out[s.id] = None
    return out


def build_scene(segmentation):
    """The segmentation as a ``trimesh.Scene``: one node per segment, named by :func:`segment_name`.

    Planes are their :meth:`~scenecut3d.Segmentation.plane_meshes`, objects their
    :meth:`~scenecut3d.Segmentation.object_meshes`; a segment without faces is its points, one
    without valid points an empty node. Each node's metadata (glTF ``extras``) is the segment's
    entry of :meth:`~scenecut3d.Segmentation.to_dict` (``segments.json``): id, kind, counts,
    colour, centroid, boxes, and for planes ``plane`` ``[a, b, c, d]``, ``area_m2`` and ``rms_m``.
    Vertex data, plane equations and boxes are in the camera frame (metres; x right, y down,
    z forward); the segment nodes hang under a node ``camera_frame`` that turns them into glTF's
    y-up, looking-down-−z convention, so viewers show the scene upright. The scene's metadata is
    the rest of that summary: conventions, version, image size, intrinsics, depth scale, source
    files and config.
    """
    return _build_scene(segmentation, _segment_geometry(segmentation), segmentation.to_dict())


def _build_scene(segmentation, geometry: dict, summary: dict, scene_node=("camera_frame", _CAMERA_TO_GLTF)):
    """:func:`build_scene` from the segments' geometry and the segmentation's ``to_dict()``, computed once;
    the segment nodes hang under ``scene_node``, a (name, matrix) pair."""
    import trimesh

    if all(g is None for g in geometry.values()):
        raise ValueError("cannot build a GLB scene: no segment has a valid point")
    scene = trimesh.Scene()
    summary = dict(summary)
    entries = summary.pop("segments")
    scene.metadata.update(summary)
    parent, matrix = scene_node
    scene.graph.update(frame_to=parent, frame_from=scene.graph.base_frame, matrix=matrix)
    for s, entry in zip(segmentation.segments, entries):
        name = segment_name(s)
        if geometry[s.id] is None:
            scene.graph.update(frame_to=name, frame_from=parent, metadata=entry)
        else:
            scene.add_geometry(geometry[s.id], node_name=name, geom_name=name, parent_node_name=parent,
                               metadata=entry)
    return scene


def write_glb(segmentation, path) -> Path:
    """Write :func:`build_scene` as a binary glTF (``.glb``) file."""
    path = Path(path)
    _write_files([(path, functools.partial(_save_bytes, data=build_scene(segmentation).export(file_type="glb")))])
    return path


def _segment_ply(segmentation, segment, geometry, rotation=None) -> bytes:
    """The PLY of one segment, with vertex normals: a mesh's from its faces (trimesh's; they face the
    camera), a point segment's :meth:`~scenecut3d.Segmentation.point_normals` (turned by
    ``rotation`` when the geometry was moved out of the camera frame)."""
    import trimesh

    if isinstance(geometry, trimesh.Trimesh):
        return geometry.export(file_type="ply", vertex_normal=True)
    normals = segmentation.point_normals().reshape(-1, 3)[segment.indices]
    if rotation is not None:
        normals = normals @ np.asarray(rotation, dtype=np.float32).T
    # a Trimesh without faces: trimesh writes vertex normals for Trimesh objects only
    points = trimesh.Trimesh(vertices=geometry.vertices, faces=np.zeros((0, 3), np.int64),
                             vertex_colors=geometry.colors, process=False)
    points.vertex_normals = normals
    return points.export(file_type="ply", vertex_normal=True)


def _save_pcd(tmp: Path, segmentation, compressed: bool, pose=None) -> None:
    from . import _pcd

    frame = segmentation.frame
    xyz, viewpoint = frame.xyz, {}
    if pose is not None:  # world-frame points, the camera's pose as the VIEWPOINT
        entry = pose_to_dict(pose)
        x, y, z, w = entry["quaternion_xyzw"]
        matrix = np.asarray(entry["camera_to_world"])
        xyz = (frame.xyz.astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]).astype(np.float32)
        viewpoint = {"origin": entry["translation_m"], "orientation": [w, x, y, z]}
    _pcd.write_pcd_xyzrgbl(os.fspath(tmp), xyz, frame.color, segmentation.labels.astype(np.uint32),
                           compressed=compressed, **viewpoint)


def _save_open3d_cloud(tmp: Path, cloud) -> None:
    import open3d as o3d

    if not o3d.t.io.write_point_cloud(os.fspath(tmp), cloud):
        raise OSError(f"Open3D could not write the {tmp.suffix} file")


def write_pcd(segmentation, path, *, compressed: bool = True, pose=None) -> Path:
    """Write the labelled frame as one organized PCD file, through PCL's ``PCDWriter``.

    ``pcl::PointXYZRGBL`` points, ``width`` × ``height`` the image's, pixel ``(v, u)`` point
    ``v * width + u``: ``x y z`` in the camera frame (metres; NaN where the depth is invalid),
    ``rgba`` the pixel's colour and ``label`` its segment id (:attr:`~scenecut3d.Segmentation.labels`,
    also where the depth is invalid; 0 unassigned). ``binary_compressed`` unless ``compressed`` is
    False (``binary``). With ``pose`` (camera-to-world 4×4) the points are in the world frame and
    the camera's pose is the VIEWPOINT (PCL's ``sensor_origin_`` and ``sensor_orientation_``),
    which :meth:`scenecut3d.Frame.from_pcd` undoes. PCL's ``pcl::io::loadPCDFile``,
    :func:`scenecut3d.frame.read_pcd` and ``open3d.t.io.read_point_cloud`` (which keeps the NaN
    points, in order, names the field ``label`` and ignores the VIEWPOINT) read it back.
    """
    path = Path(path)
    _write_files([(path, functools.partial(_save_pcd, segmentation=segmentation, compressed=bool(compressed),
                                           pose=None if pose is None else rigid_pose(pose)))])
    return path


def write_ply(segmentation, path) -> Path:
    """Write the labelled frame as one binary PLY point cloud.

    Its valid points, in row-major pixel order (those of
    :meth:`~scenecut3d.Segmentation.to_open3d`): ``x y z`` (camera frame, metres), ``nx ny nz``
    (:meth:`~scenecut3d.Segmentation.point_normals`), ``red green blue`` (8-bit) and ``labels``
    (int, the segment id), written by Open3D (``open3d.t.io.read_point_cloud`` reads ``labels`` back).
    """
    import open3d as o3d

    path = Path(path)
    cloud = segmentation.to_open3d()
    # 8-bit colours, which PLY readers expect (Open3D writes float colours as float properties)
    cloud.point.colors = o3d.core.Tensor(np.ascontiguousarray(segmentation.frame.color[segmentation.frame.valid]))
    _write_files([(path, functools.partial(_save_open3d_cloud, cloud=cloud))])
    return path


def write_outputs(segmentation, folder, *, ply: bool = False, glb: bool = False, pcd: bool = False, pose=None,
                  world_frame: bool = False) -> dict:
    """Write a segmentation's files into ``folder`` (created if needed), all or none.

    Always ``labels.png`` (uint16 segment ids), ``overlay.png`` (:meth:`~scenecut3d.Segmentation.overlay`)
    and ``segments.json`` (:meth:`~scenecut3d.Segmentation.to_dict`); with ``ply`` also one
    ``plane_003.ply`` / ``object_012.ply`` per segment (binary PLY with vertex colours and normals:
    its mesh when it has faces, else its points; none for a segment without valid points); with
    ``glb`` also ``scene.glb`` (:func:`write_glb`); with ``pcd`` also ``scene.pcd`` (the organized
    labelled cloud, :func:`write_pcd`; with ``world_frame`` in the world frame, the pose as its
    VIEWPOINT). Every file is complete before any is renamed into
    place, ``segments.json`` last; after a failure nothing new is left (a folder this call created
    is removed again). A PLY export removes the segment PLYs of an earlier one that it does not
    replace.

    With ``pose`` (the camera-to-world 4×4, or :func:`pose_to_dict`'s dict) ``segments.json``
    (and the GLB's scene metadata) has it under ``"pose"``; with ``world_frame`` too, the geometry
    of ``segments.json``, the PLYs and the GLB is in the world frame
    (:func:`world_frame_summary` lists what moves; the GLB's segment nodes hang under a node
    ``world_frame`` with the world's axes instead of ``camera_frame``).

    Returns
    -------
    dict of str to Path
        Every segment's name (with ``ply``), ``"glb"`` (with ``glb``), ``"pcd"`` (with ``pcd``), ``"labels"``,
        ``"overlay"``, ``"summary"``: the files, in the order they were renamed into place.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"output folder {str(folder)!r} is occupied by a file")
    if segmentation.labels.max() > np.iinfo(np.uint16).max:
        raise ValueError("more than 65535 segments do not fit a 16-bit label PNG")
    files = {}
    summary = segmentation.to_dict()
    geometry = _segment_geometry(segmentation) if ply or glb else None
    scene_node = ("camera_frame", _CAMERA_TO_GLTF)
    if world_frame and pose is None:
        raise ValueError("world-frame outputs need the camera's pose")
    if pose is not None:
        summary, geometry, scene_node = _posed_outputs(segmentation, summary, geometry, pose, world_frame)
    # the camera-to-world matrix the world-frame outputs are moved by (None: camera frame)
    world_pose = rigid_pose(pose["camera_to_world"] if isinstance(pose, dict) else pose) if world_frame else None
    if ply:
        for s in segmentation.segments:
            if geometry[s.id] is not None:
                files[segment_name(s)] = (folder / f"{segment_name(s)}.ply",
                                          functools.partial(_save_bytes, data=_segment_ply(
                                              segmentation, s, geometry[s.id], None if world_pose is None else world_pose[:3, :3])))
    if glb:
        files["glb"] = (folder / SCENE_FILE,
                        functools.partial(_save_bytes, data=_build_scene(segmentation, geometry, summary,
                                                                       scene_node).export(file_type="glb")))
    if pcd:
        files["pcd"] = (folder / CLOUD_FILE, functools.partial(_save_pcd, segmentation=segmentation, compressed=True,
                                                               pose=world_pose))
    files["labels"] = (folder / LABELS_FILE, functools.partial(_save_png, image=segmentation.labels.astype(np.uint16)))
    files["overlay"] = (folder / OVERLAY_FILE, functools.partial(_save_png, image=segmentation.overlay()))
    files["summary"] = (folder / SUMMARY_FILE, functools.partial(_save_json, data=summary))

    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    try:
        _write_files(list(files.values()))
    except BaseException:
        if created:
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise
    if ply:
        written = {path.name for path, _ in files.values()}
        for stale in folder.iterdir():
            if _SEGMENT_FILE.fullmatch(stale.name) and stale.name not in written:
                stale.unlink()
    return {name: path for name, (path, _) in files.items()}


def save_images(segmentation, folder) -> dict:
    """Write ``labels.png`` (uint16 segment ids), ``overlay.png`` and ``segments.json`` into ``folder``."""
    return write_outputs(segmentation, folder)


def export_segmentation(segmentation, path, format: str | None = None):
    """Write a segmentation as one file (GLB scene, labelled PLY or PCD cloud) or a folder of files.

    Parameters
    ----------
    segmentation : Segmentation
    path : str or path-like
        A file ending in ``.glb``, ``.ply`` or ``.pcd``: that one file. Anything else (a path
        ending in a separator, without one of those suffixes, or an existing folder): the folder of
        a :func:`write_outputs` export.
    format : {"glb", "ply", "pcd"}, optional
        Inferred from a file's suffix (and must agree with it); required for a folder.
        Files: ``"glb"`` :func:`write_glb`, ``"ply"`` :func:`write_ply` (the whole labelled cloud
        with normals), ``"pcd"`` :func:`write_pcd` (the organized labelled cloud); their folder
        must exist. Folders (created if needed): ``"ply"`` one PLY per segment, ``"pcd"``
        ``scene.pcd``, each with the label image, the overlay and the JSON summary; ``"glb"``
        writes a GLB file at the path, as it always has.

    Returns
    -------
    Path or dict of str to Path
        The file, or every file of the folder export.

    Examples
    --------
    >>> import os, tempfile
    >>> from scenecut3d import SceneCut
    >>> from scenecut3d.synthetic import default_scene
    >>> seg = SceneCut()(default_scene().frame())
    >>> out = tempfile.mkdtemp()
    >>> seg.export(os.path.join(out, "scene.ply")).name, seg.export(os.path.join(out, "scene.pcd")).name
    ('scene.ply', 'scene.pcd')
    >>> sorted(seg.export(os.path.join(out, "segments"), format="pcd"))
    ['labels', 'overlay', 'pcd', 'summary']
    """
    text = os.fspath(path)
    path = Path(path)
    suffix = path.suffix.lower().lstrip(".")
    is_file = suffix in FORMATS and not text.endswith(("/", os.sep)) and not path.is_dir()
    if format is None:
        if not is_file:
            raise ValueError(f"cannot tell the export format of {text!r}: give a .glb, .ply or .pcd file, or a folder "
                             "with format='ply' (one PLY per segment) or format='pcd'")
        format = suffix
    if format not in FORMATS:
        raise ValueError(f"unknown export format {format!r}: expected one of {', '.join(FORMATS)}")
    if is_file and suffix != format:
        raise ValueError(f"format {format!r} does not match the file {text!r}: name it .{format}, or leave format out")
    if format == "glb":
        return write_glb(segmentation, path)
    if is_file:
        return write_ply(segmentation, path) if format == "ply" else write_pcd(segmentation, path)
    return write_outputs(segmentation, path, ply=format == "ply", pcd=format == "pcd")


# -- camera poses and world-frame exports ----------------------------------------------------------

#: What ``segments.json`` says of its quantities when written in the world frame (``write_outputs(world_frame=True)``).
WORLD_COORDINATES = {
    "frame": "world", "units": "m", "x": "world x", "y": "world y", "z": "world z",
    "transformed": "centroid_m, bounds_m (of the transformed points), oriented_box center and rotation, plane; "
                   "pixel counts, colours, box_2d, area_m2, rms_m and the intrinsics are unchanged",
    "plane": "a x + b y + c z + d = 0 in the world frame, unit normal (a, b, c) toward the camera",
    "box_2d": "[x0, y0, x1, y1] pixel columns x and rows y, x1 and y1 exclusive: labels[y0:y1, x0:x1]",
    "oriented_box": "points p = center + rotation @ q with |q_i| <= extent_i / 2; rotation's columns are the box axes",
}

# The scene node the GLB's segment nodes hang under, and its matrix: in the world frame, the world's own axes.
_WORLD_NODE = ("world_frame", np.eye(4))


def pose_to_dict(pose, **frames) -> dict:
    """A camera-to-world pose as ``segments.json``'s ``"pose"``.

    Parameters
    ----------
    pose : (4, 4) array_like
        Camera-to-world rigid transform: ``p_world = R p_camera + t`` (``R`` orthonormal within 1e-4;
        it is replaced by the nearest rotation).
    **frames : str
        Further entries, such as ``world_frame_id`` and ``camera_frame_id`` of a ROS bag.

    Returns
    -------
    dict
        ``camera_to_world`` (the 4×4, as rows), ``translation_m`` ``t`` and ``quaternion_xyzw``
        (of ``R``, ``w >= 0``), then ``frames``.

    Examples
    --------
    >>> import numpy as np
    >>> pose_to_dict(np.diag([-1.0, -1.0, 1.0, 1.0]))["quaternion_xyzw"]
    [0.0, 0.0, 1.0, 0.0]
    """
    from scipy.spatial.transform import Rotation

    matrix = rigid_pose(pose)
    quaternion = Rotation.from_matrix(matrix[:3, :3]).as_quat()
    quaternion = quaternion if quaternion[3] >= 0 else -quaternion
    return {"camera_to_world": matrix.tolist(), "translation_m": matrix[:3, 3].tolist(),
            "quaternion_xyzw": [float(v) + 0.0 for v in quaternion], **frames}


def world_frame_summary(segmentation, summary: dict, pose) -> dict:
    """``summary`` (:meth:`~scenecut3d.Segmentation.to_dict`) with its geometry in the world frame of ``pose``.

    Moved by the camera-to-world ``pose`` (``p -> R p + t``): every segment's ``centroid_m``,
    ``bounds_m`` (the axis-aligned box of its transformed points), ``oriented_box`` ``center`` and
    ``rotation`` (``R @ rotation``; ``extent`` unchanged) and ``plane`` (normal ``R n``, offset
    ``d - (R n) . t``); ``coordinates`` becomes :data:`WORLD_COORDINATES`. Pixel counts,
    colours, ``box_2d``, ``area_m2``, ``rms_m`` and the intrinsics do not change.
    """
    matrix = rigid_pose(pose)
    rotation, translation = matrix[:3, :3], matrix[:3, 3]
    xyz = segmentation.frame.xyz.reshape(-1, 3)
    segments = []
    for s, entry in zip(segmentation.segments, summary["segments"]):
        entry = dict(entry)
        if entry.get("centroid_m") is not None:
            entry["centroid_m"] = (rotation @ np.asarray(entry["centroid_m"]) + translation).tolist()
        if entry.get("bounds_m") is not None and s.point_count:
            points = xyz[s.indices].astype(np.float64) @ rotation.T + translation
            entry["bounds_m"] = {"min": points.min(axis=0).tolist(), "max": points.max(axis=0).tolist()}
        if entry.get("oriented_box") is not None:
            box = entry["oriented_box"]
            entry["oriented_box"] = {**box, "center": (rotation @ np.asarray(box["center"]) + translation).tolist(),
                                     "rotation": (rotation @ np.asarray(box["rotation"])).tolist()}
        if entry.get("plane") is not None:
            normal = rotation @ np.asarray(entry["plane"][:3])
            entry["plane"] = [*normal.tolist(), float(entry["plane"][3] - normal @ translation)]
        segments.append(entry)
    return {**summary, "coordinates": dict(WORLD_COORDINATES), "segments": segments}


def _posed_outputs(segmentation, summary: dict, geometry, pose, world_frame: bool):
    """What :func:`write_outputs` writes with a ``pose``: the summary with ``"pose"``, and in the world
    frame (``world_frame``) the summary, the segments' geometry and the GLB's parent node moved by it."""
    entry = pose if isinstance(pose, dict) else pose_to_dict(pose)
    matrix = rigid_pose(entry["camera_to_world"])
    scene_node = ("camera_frame", _CAMERA_TO_GLTF)
    if world_frame:
        summary = world_frame_summary(segmentation, summary, matrix)
        if geometry is not None:
            geometry = {k: None if g is None else g.copy().apply_transform(matrix) for k, g in geometry.items()}
        scene_node = _WORLD_NODE
    return {**summary, "pose": entry}, geometry, scene_node
