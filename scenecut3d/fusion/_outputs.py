"""What a fused map gives: its instances, the labelled mesh, the GLB scene, pictures, and the files."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Instance", "summarise", "write_map", "build_scene", "render", "MESH_FILE", "SCENE_FILE",
           "INSTANCES_FILE", "LABELS_FOLDER"]

#: The files of :func:`write_map`: the labelled mesh, the GLB scene, the summary and the per-frame label images' folder.
MESH_FILE, SCENE_FILE, INSTANCES_FILE, LABELS_FOLDER = "mesh.ply", "scene.glb", "instances.json", "labels"

WORLD = {"frame": "the poses' world frame (camera-to-world poses as given)", "units": "metres",
         "plane": "a x + b y + c z + d = 0 in the world frame, unit normal (a, b, c) toward the camera that first saw it"}


@dataclass(eq=False)
class Instance:
    """One instance of a fused map (world frame, metres).

    Attributes
    ----------
    id : int
    kind : {"plane", "object"}
        The majority, weighted by points, of the kinds of the segments it was seen as.
    frames : tuple of int
        Indices of the frames a segment of it was seen in.
    voxel_count, vertex_count : int
        Labelled voxels (integrated with at least the config's ``min_weight``) and mesh vertices.
    centroid : (3,) float64 or None
        Mean of its voxel centres; None without voxels (all of them voted over by later frames).
    bounds : (2, 3) float64 or None
        Axis-aligned box (min, max) of its voxel centres.
    oriented_box : OrientedBox or None
        As :meth:`scenecut3d.Segmentation.oriented_boxes`, of its voxel centres.
    plane : (4,) float64 or None
        Planes: the least-squares plane of its voxel centres within two voxels of it (iterated from
        its segments' plane).
    """

    id: int
    kind: str
    frames: tuple
    voxel_count: int
    vertex_count: int
    centroid: np.ndarray | None
    bounds: np.ndarray | None
    oriented_box: object
    plane: np.ndarray | None

    def __repr__(self) -> str:
        return f"Instance(id={self.id}, {self.kind}, {len(self.frames)} frames, {self.voxel_count} voxels)"

    def to_dict(self) -> dict:
        """JSON-ready values (``instances.json``)."""
        def floats(a):
            return None if a is None else np.asarray(a, dtype=float).tolist()

        return {"id": self.id, "kind": self.kind, "frames_seen": len(self.frames), "frames": list(self.frames),
                "voxel_count": self.voxel_count, "vertex_count": self.vertex_count, "centroid": floats(self.centroid),
                "aabb": None if self.bounds is None else {"min": floats(self.bounds[0]), "max": floats(self.bounds[1])},
                "oriented_box": None if self.oriented_box is None else self.oriented_box.to_dict(),
                "plane": floats(self.plane)}


def _oriented_box(points: np.ndarray):
    """Open3D's box of the points' hull when they span 3-D, else their axis-aligned box (identity rotation)."""
    import open3d as o3d

    from ..segmentation import OrientedBox

    lo, hi = points.min(axis=0), points.max(axis=0)
    if len(points) >= 4 and np.linalg.matrix_rank(points[:64] - points.mean(axis=0), tol=1e-6) == 3:
        try:
            box = o3d.geometry.OrientedBoundingBox.create_from_points(o3d.utility.Vector3dVector(points))
            return OrientedBox(np.asarray(box.center), np.asarray(box.extent), np.asarray(box.R))
        except RuntimeError:  # Qhull on (nearly) flat points
            pass
    return OrientedBox((lo + hi) / 2, hi - lo, np.eye(3))


def _plane_of(points: np.ndarray, start: np.ndarray | None, viewpoint, inlier_distance: float) -> np.ndarray | None:
    """Least-squares plane of the points within ``inlier_distance`` of the plane ``start`` (its
    segments' plane), refitted three times on those within that distance of the last fit (voxels
    of a surface's rim and of touching objects would tilt a plain fit); normal toward ``viewpoint``."""
    if len(points) < 3:
        return None
    plane = start
    if plane is None:
        mean = points.mean(axis=0)
        normal = np.linalg.svd(points - mean, full_matrices=False)[2][2]
        plane = np.array([*normal, -normal @ mean])
    for _ in range(3):
        near = points[np.abs(points @ plane[:3] + plane[3]) <= inlier_distance]
        if len(near) < 3:
            break
        mean = near.mean(axis=0)
        normal = np.linalg.svd(near - mean, full_matrices=False)[2][2]
        plane = np.array([*normal, -normal @ mean])
    if viewpoint is not None and plane[:3] @ viewpoint + plane[3] < 0:
        plane = -plane
    return plane


def _fill(labels: np.ndarray, faces: np.ndarray, rounds: int = 16) -> np.ndarray:
    """Give unlabelled vertices the smallest label of their labelled neighbours on the mesh, up to ``rounds``
    edges away.

    Votes label only the voxels that frames' sampled points fell in; surface between them (seen
    at a stride, or interpolated by the TSDF) takes its neighbours' instance. The smallest, not any: Open3D
    extracts the mesh in parallel, in an order that changes from run to run.
    """
    labels = labels.copy()
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges = np.concatenate([edges, edges[:, ::-1]])
    unset = np.iinfo(labels.dtype).max
    for _ in range(rounds):
        open_edges = edges[(labels[edges[:, 0]] == 0) & (labels[edges[:, 1]] > 0)]
        if not len(open_edges):
            break
        smallest = np.full(len(labels), unset, labels.dtype)
        np.minimum.at(smallest, open_edges[:, 0], labels[open_edges[:, 1]])
        reached = smallest != unset
        labels[reached] = smallest[reached]
    return labels


def summarise(fused):
    """(labelled trimesh or None, list of Instance) of an :class:`InstanceMap` now."""
    import trimesh

    cfg, registry = fused.config, fused._registry
    shown = np.zeros(len(registry.root), bool)  # the instances seen in at least min_frames frames
    shown[[gid for gid, record in registry.records.items() if len(record.frames) >= cfg.min_frames]] = True
    centres, labels = fused._voxels.labelled_voxels(cfg.min_weight)
    labels = registry.resolve(labels)
    t_mesh = fused._voxels.mesh(cfg.min_weight)
    mesh, vertex_labels = None, np.zeros(0, np.int32)
    if t_mesh is not None:
        vertices = t_mesh.vertex.positions.numpy().astype(np.float64)
        faces = t_mesh.triangle.indices.numpy().astype(np.int64)
        colors = np.clip(t_mesh.vertex.colors.numpy(), 0, 1) * 255 if "colors" in t_mesh.vertex else \
            np.full((len(vertices), 3), 200.0)
        vertex_labels = registry.resolve(fused._voxels.labels_at(vertices)[0])
        vertex_labels = _fill(np.where(shown[vertex_labels], vertex_labels, 0), faces)
        colors = np.concatenate([np.rint(colors).astype(np.uint8), np.full((len(vertices), 1), 255, np.uint8)], axis=1)
        mesh = trimesh.Trimesh(vertices, faces, vertex_colors=colors, process=False)
        mesh.vertex_attributes["instance"] = vertex_labels.astype(np.int32)

    order = np.argsort(labels, kind="stable")
    vertex_counts = np.bincount(vertex_labels, minlength=len(registry.root))
    instances = []
    for gid, record in sorted(registry.records.items()):
        if not shown[gid]:
            continue
        lo = np.searchsorted(labels[order], gid, side="left")
        hi = np.searchsorted(labels[order], gid, side="right")
        points = centres[order[lo:hi]]
        if len(points):
            centroid, bounds = points.mean(axis=0), np.stack([points.min(axis=0), points.max(axis=0)])
            box = _oriented_box(points)
            plane = _plane_of(points, record.plane(), record.viewpoint, 2 * cfg.voxel_size) if record.kind == "plane" else None
        else:
            centroid = bounds = box = plane = None
        instances.append(Instance(gid, record.kind, tuple(sorted(record.frames)), len(points), int(vertex_counts[gid]),
                                  centroid, bounds, box, plane))
    return mesh, instances


def instance_colors(ids: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 colour of each instance id (:func:`scenecut3d.labels.segment_palette`; 0 grey)."""
    from ..labels import segment_palette

    ids = np.asarray(ids, dtype=np.int64)
    palette = segment_palette(int(ids.max(initial=0)) + 1)
    out = palette[ids]
    out[ids == 0] = 160
    return out


def labelled_mesh(fused):
    """The mesh with instance colours (the PLY's): vertex colour from the instance id, ``instance`` attribute kept."""
    mesh = fused.mesh()
    if mesh is None:
        return None
    ids = mesh.vertex_attributes["instance"]
    colors = np.concatenate([instance_colors(ids), np.full((len(ids), 1), 255, np.uint8)], axis=1)
    mesh.visual.vertex_colors = colors
    return mesh


def _face_labels(mesh) -> np.ndarray:
    """Each face's instance: the label two or three of its vertices share, else its first vertex's."""
    ids = mesh.vertex_attributes["instance"][mesh.faces]
    out = ids[:, 0].copy()
    out[ids[:, 1] == ids[:, 2]] = ids[ids[:, 1] == ids[:, 2], 1]
    return out


def build_scene(fused):
    """A ``trimesh.Scene`` with one node per instance with faces (``plane_003``, ``object_012``).

    Objects are their part of the fused surface (fused colours); planes that part projected onto
    their fitted plane. Each node's ``extras`` is its ``instances.json`` entry; world coordinates.
    """
    import trimesh

    from ..export import segment_name

    mesh = fused.mesh()
    if mesh is None:
        raise ValueError("cannot build a GLB scene: the map has no surface yet")
    faces_of = _face_labels(mesh)
    scene = trimesh.Scene()
    scene.metadata.update({"coordinates": dict(WORLD), "voxel_size": fused.config.voxel_size})
    for instance in fused.instances:
        faces = np.flatnonzero(faces_of == instance.id)
        if not len(faces):
            continue
        part = mesh.submesh([faces], append=True, repair=False)
        if instance.kind == "plane" and instance.plane is not None:
            normal, d = instance.plane[:3], instance.plane[3]
            part.vertices = part.vertices - np.outer(part.vertices @ normal + d, normal)
        name = segment_name(instance)
        scene.add_geometry(part, node_name=name, geom_name=name, metadata=instance.to_dict())
    return scene


def render(fused, pose: np.ndarray | None = None, width: int = 640, height: int = 480, *, by: str = "instance"
           ) -> np.ndarray:
    """(H, W, 3) uint8 picture of the labelled mesh from a camera-to-world ``pose`` (x right, y down, z forward).

    Open3D's ``RaycastingScene`` casts one ray per pixel (no display or GPU needed); faces are
    shaded by their normal. ``by="instance"`` colours by instance, ``"color"`` by fused colour.
    The default pose looks at the mesh's centre from above one corner of its bounding box.
    """
    import open3d as o3d

    if by not in ("instance", "color"):
        raise ValueError(f"by must be 'instance' or 'color', got {by!r}")
    mesh = fused.mesh()
    if mesh is None:
        raise ValueError("cannot render an empty map")
    if pose is None:
        pose = overview_pose(mesh.bounds)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    f = 0.9 * width
    u, v = np.meshgrid(np.arange(width), np.arange(height))
    dirs = np.stack([(u - (width - 1) / 2) / f, (v - (height - 1) / 2) / f, np.ones_like(u, dtype=float)], axis=-1)
    dirs = dirs.reshape(-1, 3) @ pose[:3, :3].T
    rays = np.concatenate([np.broadcast_to(pose[:3, 3], dirs.shape), dirs], axis=1).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    prim = hit["primitive_ids"].numpy().astype(np.int64)
    ok = np.isfinite(hit["t_hit"].numpy())
    image = np.full((height * width, 3), 255.0)
    if ok.any():
        faces = prim[ok]
        if by == "instance":
            base = instance_colors(_face_labels(mesh)[faces]).astype(float)
        else:
            base = mesh.visual.vertex_colors[mesh.faces[faces, 0], :3].astype(float)
        normals = mesh.face_normals[faces]
        shade = 0.35 + 0.65 * np.abs(np.einsum("ij,ij->i", normals, dirs[ok] / np.linalg.norm(dirs[ok], axis=1, keepdims=True)))
        image[ok] = base * shade[:, None]
    return np.clip(image, 0, 255).astype(np.uint8).reshape(height, width, 3)


def overview_pose(bounds: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """A camera-to-world pose looking at the centre of ``bounds`` (2, 3) from outside one top corner.

    ``up`` is the world's up direction (default +z).
    """
    lo, hi = np.asarray(bounds[0], float), np.asarray(bounds[1], float)
    centre, size = (lo + hi) / 2, hi - lo
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float) / np.linalg.norm(up)
    horizontal = np.ones(3) - np.abs(up)
    eye = centre + 0.9 * np.linalg.norm(size) * (0.8 * horizontal / np.linalg.norm(horizontal) + 0.9 * up)
    forward = centre - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([right, down, forward], axis=1)
    pose[:3, 3] = eye
    return pose


def _save_bytes(tmp: Path, data: bytes) -> None:
    tmp.write_bytes(data)


def _save_png(tmp: Path, image: np.ndarray) -> None:
    from PIL import Image

    Image.fromarray(image).save(tmp, format="PNG")


def _save_json(tmp: Path, data) -> None:
    import json

    tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")


def write_map(fused, folder) -> dict:
    """Write a fused map into ``folder`` (created if needed), all files or none.

    Files: ``mesh.ply`` (binary PLY, world coordinates: per-vertex ``instance`` id and the
    instance's colour), ``scene.glb`` (:func:`build_scene`), ``labels/<frame name>.png`` (uint16,
    every frame's labels in the map's ids, :meth:`InstanceMap.labels_for`) and ``instances.json``
    (conventions, config, frame names and every :meth:`Instance.to_dict`), written last through
    :func:`scenecut3d.export.atomic_paths`.

    Returns
    -------
    dict of str to Path
    """
    from .. import __version__
    from ..export import atomic_paths

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"output folder {str(folder)!r} is occupied by a file")
    if not len(fused):
        raise ValueError("nothing to export: no frame was integrated")
    mesh = labelled_mesh(fused)
    if mesh is None:
        raise ValueError("nothing to export: the map has no surface (are the depths within depth_max and the poses right?)")
    if len(fused._registry.root) > np.iinfo(np.uint16).max:
        raise ValueError("more than 65535 instances do not fit the 16-bit label images")
    files = {}
    files["mesh"] = (folder / MESH_FILE, functools.partial(_save_bytes, data=mesh.export(file_type="ply")))
    files["glb"] = (folder / SCENE_FILE, functools.partial(_save_bytes, data=build_scene(fused).export(file_type="glb")))
    names = fused.frame_names()
    for k, name in enumerate(names):
        files[f"labels/{name}"] = (folder / LABELS_FOLDER / f"{name}.png",
                                   functools.partial(_save_png, image=fused.labels_for(k).astype(np.uint16)))
    summary = {"coordinates": dict(WORLD), "scenecut3d_version": __version__, "config": fused.config.to_dict(),
               "intrinsics": None if fused.intrinsics is None else fused.intrinsics.to_dict(), "frames": names,
               "n_planes": sum(i.kind == "plane" for i in fused.instances),
               "n_objects": sum(i.kind == "object" for i in fused.instances),
               "instances": [i.to_dict() for i in fused.instances]}
    files["instances"] = (folder / INSTANCES_FILE, functools.partial(_save_json, data=summary))
    (folder / LABELS_FOLDER).mkdir(parents=True, exist_ok=True)
    with atomic_paths([path for path, _ in files.values()]) as tmps:
        for tmp, (_, write) in zip(tmps, files.values()):
            write(tmp)
    return {name: path for name, (path, _) in files.items()}
