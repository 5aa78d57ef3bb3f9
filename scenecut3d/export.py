"""Export stage: every file the package writes, written atomically.

Each writer writes to a temporary file in the target's folder, syncs it to disk and renames it
into place, then syncs the folder, so an interrupted or failed export never leaves a partial file
behind, not even after a power cut. Exports of several files write all of them first and rename
them only when every one is complete, ``segments.json`` last: a folder with a ``segments.json``
holds a finished export. Files get the mode ``open`` gives new files (0o666 less the umask: 0644
under umask 022), and an error names the output it could not write, never its temporary file.

Formats: PNG (labels, overlay), JSON (summary), PLY (one per segment: a mesh when it has faces,
else points) and GLB (one glTF scene, one node per segment).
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

__all__ = ["LABELS_FILE", "OVERLAY_FILE", "SUMMARY_FILE", "SCENE_FILE", "is_finished", "remove_temporary_files",
           "atomic_path", "atomic_paths", "write_png", "write_json", "save_images", "write_outputs",
           "export_segmentation", "write_glb", "build_scene", "segment_name", "FORMATS"]

FORMATS = ("glb", "ply")

#: The files of an export (:func:`write_outputs`); a folder holding ``SUMMARY_FILE`` holds a finished one.
LABELS_FILE, OVERLAY_FILE, SUMMARY_FILE, SCENE_FILE = "labels.png", "overlay.png", "segments.json", "scene.glb"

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


def _build_scene(segmentation, geometry: dict, summary: dict):
    """:func:`build_scene` from the segments' geometry and the segmentation's ``to_dict()``, computed once."""
    import trimesh

    if all(g is None for g in geometry.values()):
        raise ValueError("cannot build a GLB scene: no segment has a valid point")
    scene = trimesh.Scene()
    summary = dict(summary)
    entries = summary.pop("segments")
    scene.metadata.update(summary)
    scene.graph.update(frame_to="camera_frame", frame_from=scene.graph.base_frame, matrix=_CAMERA_TO_GLTF)
    for s, entry in zip(segmentation.segments, entries):
        name = segment_name(s)
        if geometry[s.id] is None:
            scene.graph.update(frame_to=name, frame_from="camera_frame", metadata=entry)
        else:
            scene.add_geometry(geometry[s.id], node_name=name, geom_name=name, parent_node_name="camera_frame",
                               metadata=entry)
    return scene


def write_glb(segmentation, path) -> Path:
    """Write :func:`build_scene` as a binary glTF (``.glb``) file."""
    path = Path(path)
    _write_files([(path, functools.partial(_save_bytes, data=build_scene(segmentation).export(file_type="glb")))])
    return path


def write_outputs(segmentation, folder, *, ply: bool = False, glb: bool = False) -> dict:
    """Write a segmentation's files into ``folder`` (created if needed), all or none.

    Always ``labels.png`` (uint16 segment ids), ``overlay.png`` (:meth:`~scenecut3d.Segmentation.overlay`)
    and ``segments.json`` (:meth:`~scenecut3d.Segmentation.to_dict`); with ``ply`` also one
    ``plane_003.ply`` / ``object_012.ply`` per segment (binary PLY with vertex colours: its mesh
    when it has faces, else its points; none for a segment without valid points); with ``glb``
    also ``scene.glb`` (:func:`write_glb`). Every file is complete before any is renamed into
    place, ``segments.json`` last; after a failure nothing new is left (a folder this call created
    is removed again). A PLY export removes the segment PLYs of an earlier one that it does not
    replace.

    Returns
    -------
    dict of str to Path
        Every segment's name (with ``ply``), ``"glb"`` (with ``glb``), ``"labels"``,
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
    if ply:
        for s in segmentation.segments:
            if geometry[s.id] is not None:
                files[segment_name(s)] = (folder / f"{segment_name(s)}.ply",
                                          functools.partial(_save_bytes, data=geometry[s.id].export(file_type="ply")))
    if glb:
        files["glb"] = (folder / SCENE_FILE,
                        functools.partial(_save_bytes, data=_build_scene(segmentation, geometry, summary).export(file_type="glb")))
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
    """Write a segmentation as a GLB scene or a folder of PLY files.

    Parameters
    ----------
    segmentation : Segmentation
    path : str or path-like
        A ``.glb`` file, or the folder of a PLY export.
    format : {"glb", "ply"}, optional
        ``"glb"``: :func:`write_glb` (the folder must exist). ``"ply"``: :func:`write_outputs` with
        one PLY per segment, plus the label image, the overlay and the JSON summary. Inferred from
        a ``.glb`` suffix; required otherwise.

    Returns
    -------
    Path or dict of str to Path
        The GLB file, or every file of the PLY export.
    """
    if format is None:
        if Path(path).suffix.lower() != ".glb":
            raise ValueError(f"cannot tell the export format of {os.fspath(path)!r}: pass format='glb' or format='ply'")
        format = "glb"
    if format not in FORMATS:
        raise ValueError(f"unknown export format {format!r}: expected one of {', '.join(FORMATS)}")
    if format == "glb":
        return write_glb(segmentation, path)
    return write_outputs(segmentation, path, ply=True)
