"""Ray casting (Open3D ``RaycastingScene``) and Lambertian shading of a layout."""

from __future__ import annotations

import numpy as np

from ..sensor import BASELINE_M
from ._appearance import surface_albedo
from .sensors import kinect_depth

class Renderer:
    def __init__(self, layout):
        import open3d as o3d

        self.o3d = o3d
        verts, normals, tris, tri_inst = layout.b.arrays()
        self.tris, self.tri_inst = tris, tri_inst
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            o3d.core.Tensor(verts.astype(np.float32)), o3d.core.Tensor(tris.astype(np.uint32))
        )
        v0, v1, v2 = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
        fn = np.cross(v1 - v0, v2 - v0)
        fn /= np.linalg.norm(fn, axis=1, keepdims=True)
        self.face_n = fn
        self.face_d = -np.einsum("ij,ij->i", fn, v0)
        self.face_n32 = fn.astype(np.float32)
        # per-triangle vertex normals, and which triangles are smooth (not flat-shaded)
        self.tri_normals = normals[tris].astype(np.float32)  # (T, 3, 3)
        self.smooth = np.abs(self.tri_normals - self.face_n32[:, None, :]).max(axis=(1, 2)) > 1e-4

    def cast(self, origin, dirs):
        """Cast (N, 3) float64 world directions from ``origin``.

        Returns (triangle index, -1 where nothing is hit), the exact float64 ray parameter (inf
        where nothing is hit; recomputed from the plane of the triangle hit) and the barycentric uv.
        """
        rays = np.empty((len(dirs), 6), np.float32)
        rays[:, :3] = origin
        rays[:, 3:] = dirs
        ans = self.scene.cast_rays(self.o3d.core.Tensor.from_numpy(rays))
        prim = ans["primitive_ids"].numpy().astype(np.int64)
        hit = np.isfinite(ans["t_hit"].numpy())
        prim[~hit] = -1
        t = np.full(len(dirs), np.inf)
        idx = prim[hit]
        n = self.face_n[idx]
        t[hit] = -(n @ origin + self.face_d[idx]) / np.einsum("ij,ij->i", n, dirs[hit])
        return prim, t, ans["primitive_uvs"].numpy()

    def occluded(self, origins, target):
        """Whether the segments from ``origins`` (N, 3) to the point ``target`` hit anything."""
        rays = np.empty((len(origins), 6), np.float32)
        rays[:, :3] = origins
        np.subtract(target, origins, out=rays[:, 3:], casting="unsafe")
        return self.scene.test_occlusions(self.o3d.core.Tensor.from_numpy(rays), tnear=0.0, tfar=0.999).numpy()


def render(layout, renderer, intr, pose, noise, rng_noise):
    h, w = intr.height, intr.width
    rot, origin = pose[:3, :3], pose[:3, 3]
    xs = (np.arange(w) - intr.cx) / intr.fx
    ys = (np.arange(h) - intr.cy) / intr.fy
    # rays through the integer pixel coordinates, unit z in the camera frame (t is the depth)
    dirs = xs[None, :, None] * rot[:, 0] + ys[:, None, None] * rot[:, 1] + rot[:, 2]
    dirs = dirs.reshape(-1, 3)
    prim, t, uv = renderer.cast(origin, dirs)
    hi = np.flatnonzero(prim >= 0)
    idx = prim[hi]
    inst_prov = np.zeros(h * w, np.int32)
    inst_prov[hi] = renderer.tri_inst[idx]
    clean = np.zeros(h * w)
    clean[hi] = t[hi]

    # surface points and normals (interpolated vertex normals on smooth triangles), facing the camera
    dh = dirs[hi].astype(np.float32)
    pts = (origin + t[hi][:, None] * dirs[hi]).astype(np.float32)
    nrm = renderer.face_n32[idx]
    smooth = np.flatnonzero(renderer.smooth[idx])
    if len(smooth):
        tn = renderer.tri_normals[idx[smooth]]
        bu, bv = uv[hi[smooth], 0:1], uv[hi[smooth], 1:2]
        ns = (1 - bu - bv) * tn[:, 0] + bu * tn[:, 1] + bv * tn[:, 2]
        nrm[smooth] = ns / np.maximum(np.linalg.norm(ns, axis=1, keepdims=True), 1e-12)
    nrm *= np.where(np.einsum("ij,ij->i", nrm, dh) > 0, -1.0, 1.0).astype(np.float32)[:, None]
    lifted = pts + np.float32(1e-3) * nrm

    # albedo per instance
    inst_hit = inst_prov[hi]
    albedo = np.empty((len(pts), 3), np.float32)
    order = np.argsort(inst_hit, kind="stable")
    bounds = np.flatnonzero(np.diff(inst_hit[order])) + 1
    for group in np.split(order, bounds):
        if len(group):
            albedo[group] = surface_albedo(pts[group].astype(np.float64), layout.b.looks[inst_hit[group[0]]])

    # Lambertian shading from point lights (with cast shadows) + ambient
    shade = np.full(len(pts), layout.ambient, np.float32)
    for lpos, power in layout.lights:
        l = lpos.astype(np.float32) - pts
        r = np.sqrt(np.einsum("ij,ij->i", l, l))
        cos = np.einsum("ij,ij->i", nrm, l) / r
        lit = np.flatnonzero(cos > 0)
        free = ~renderer.occluded(lifted[lit], lpos)
        shade[lit[free]] += power * cos[lit[free]] / (1 + (r[lit[free]] / 3.5) ** 2)
    colour = np.zeros((h * w, 3), np.float32)
    colour[hi] = albedo * shade[:, None]
    if noise:
        colour += rng_noise.standard_normal(colour.shape, dtype=np.float32) * np.float32(2.0 / 255.0)
    np.clip(colour, 0, 1, out=colour)
    colour *= 255
    colour8 = np.rint(colour).astype(np.uint8).reshape(h, w, 3)

    if noise:
        projector = origin + rot[:, 0] * BASELINE_M  # the projector sits along the camera's x axis
        depth = kinect_depth(clean, hi, pts, nrm, lambda points: renderer.occluded(points, projector), projector,
                             (h, w), rng_noise, lifted)
    else:
        depth = clean.reshape(h, w)
    return colour8, depth.astype(np.float32), clean.reshape(h, w).astype(np.float32), inst_prov.reshape(h, w)
