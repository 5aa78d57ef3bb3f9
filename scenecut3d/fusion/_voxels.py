"""The voxel map: Open3D's ``VoxelBlockGrid`` (TSDF + colour) with a per-voxel instance vote.

Two extra attribute channels of the grid hold the instance field: ``label`` (int32, the instance
the voxel votes for; 0 none) and ``votes`` (int32, its support). Each frame gives every voxel it
labels one vote, its points' majority; a vote for the stored label adds one, a vote for another
label takes one away and replaces the label when the support reaches zero (Boyer and Moore's
majority vote, so a voxel's label is the majority of its frames' whenever one has a majority).
Being grid attributes, they move with their blocks when the grid's hash map grows.

References
----------
R. S. Boyer, J. S. Moore, "MJRTY — A Fast Majority Vote Algorithm", in Automated Reasoning, 1991.
"""

from __future__ import annotations

import numpy as np

__all__ = ["VoxelMap"]

#: With an automatic capacity, the grid starts with room for this many times the first frame's blocks.
_AUTO_CAPACITY_FRAMES = 3


class VoxelMap:
    """The grid and its instance field.

    Parameters
    ----------
    voxel_size, sdf_trunc, depth_max : float
        As :class:`~scenecut3d.fusion.FusionConfig`.
    block_resolution : int
        Voxels per block edge.
    block_count : int or None
        Blocks allocated up front; None: three times the first frame's blocks, allocated then.
    """

    def __init__(self, voxel_size: float, sdf_trunc: float, depth_max: float, block_resolution: int = 8,
                 block_count: int | None = None):
        import open3d as o3d
        import open3d.core as o3c

        self.o3d, self.o3c = o3d, o3c
        self.voxel = voxel_size
        self.trunc_voxels = sdf_trunc / voxel_size
        self.depth_max = depth_max
        self.res = int(block_resolution)
        self.auto_capacity = block_count is None
        self.grid = o3d.t.geometry.VoxelBlockGrid(
            attr_names=("tsdf", "weight", "color", "label", "votes"),
            attr_dtypes=(o3c.float32, o3c.float32, o3c.float32, o3c.int32, o3c.int32),
            attr_channels=(1, 1, 3, 1, 1), voxel_size=voxel_size, block_resolution=self.res,
            block_count=1 if block_count is None else block_count, device=o3c.Device("CPU:0"))
        self.hashmap = self.grid.hashmap()  # shares the grid's hash map (and its growth)

    # -- TSDF -----------------------------------------------------------------------------------
    def _make_room(self, n_blocks: int) -> None:
        """Grow the hash map, if needed, before ``VoxelBlockGrid.integrate`` activates ``n_blocks`` blocks.

        Open3D's activation asks for room for all the blocks it is given, new or not, and makes it by
        rehashing, which moves every block (its cost grows with the map, not with the frame); the map grows
        here instead, ahead of that, at least doubling (a few growths over a long sequence).
        """
        size, capacity = self.hashmap.size(), self.hashmap.capacity()
        need = size + n_blocks
        if size == 0 and self.auto_capacity:
            target = max(need, _AUTO_CAPACITY_FRAMES * n_blocks)
        elif need > capacity:
            target = max(need, 2 * capacity)
        else:
            return
        if target > capacity:
            self.hashmap.reserve(target)

    def integrate(self, depth: np.ndarray, color: np.ndarray, intrinsic: np.ndarray, pose: np.ndarray) -> None:
        """Integrate a depth (metres, 0 invalid) + colour image at a camera-to-world ``pose``.

        The frame's blocks are those Open3D's ``compute_unique_block_coordinates`` finds along the rays of every
        fourth pixel within the truncation distance. New blocks get no label: the grid does not initialise the extra
        channels.
        """
        o3d, o3c = self.o3d, self.o3c
        if not ((depth > 0) & (depth <= self.depth_max)).any():
            return  # nothing to integrate (Open3D raises when no block is touched)
        depth_image = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(depth[:, :, None], dtype=np.float32)))
        color_image = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(color, dtype=np.float32) / 255.0))
        k = o3c.Tensor(intrinsic, o3c.float64)
        extrinsic = o3c.Tensor(np.linalg.inv(pose), o3c.float64)
        blocks = self.grid.compute_unique_block_coordinates(depth_image, k, extrinsic, 1.0, self.depth_max,
                                                            self.trunc_voxels)
        if blocks.shape[0] == 0:
            return
        _, existed = self.hashmap.find(blocks)
        existed = existed.numpy()
        self._make_room(blocks.shape[0])
        self.grid.integrate(blocks, depth_image, color_image, k, extrinsic, 1.0, self.depth_max, self.trunc_voxels)
        if not existed.all():
            index, _ = self.hashmap.find(o3c.Tensor(np.ascontiguousarray(blocks.numpy()[~existed])))
            index = index.numpy().astype(np.int64)
            self._channel("label")[index] = 0
            self._channel("votes")[index] = 0

    def _channel(self, name: str) -> np.ndarray:
        """(capacity, r, r, r) view of an int32 channel (fetched anew: the buffers move when the grid grows)."""
        return self.grid.attribute(name).numpy()[..., 0]

    # -- voxel look-up ----------------------------------------------------------------------------
    def _flat(self, voxels: np.ndarray) -> np.ndarray:
        """Flat index (block buffer index · r³ + z·r² + y·r + x) of integer voxel coordinates, -1 where unallocated."""
        if not len(voxels):
            return np.zeros(0, np.int64)
        res = self.res
        blocks = np.floor_divide(voxels, res)
        local = voxels - blocks * res
        index, found = self.hashmap.find(self.o3c.Tensor(np.ascontiguousarray(blocks, dtype=np.int32)))
        index, found = index.numpy().astype(np.int64), found.numpy()
        flat = index * res ** 3 + local[:, 2] * res * res + local[:, 1] * res + local[:, 0]
        flat[~found] = -1
        return flat

    def voxels_of(self, points: np.ndarray) -> np.ndarray:
        """Integer voxel coordinates of world points (the voxel whose centre is nearest)."""
        return np.rint(points / self.voxel).astype(np.int64)

    def flat_of(self, points: np.ndarray) -> np.ndarray:
        """Flat index of the voxel of each world point (:meth:`voxels_of`), -1 where unallocated."""
        return self._flat(self.voxels_of(points))

    def labels_at(self, points: np.ndarray, rays: np.ndarray | None = None, reach: int = 0, corners: bool = True,
                  flat: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(label, votes) of the voxel of each world point (0, 0 where it has none).

        Where the point's voxel is allocated but unlabelled, the labelled shell of a surface (about
        a voxel thick) may lie beside it: with ``corners``, the best-supported label of the 8
        voxels around the point; then, given unit viewing ``rays``, the voxels up to ``reach``
        voxels in front of and behind it along its ray, nearest first (depth noise moves a point
        along its ray). ``flat``: the points' :meth:`flat_of`, when known.
        """
        labels, votes = self._channel("label").reshape(-1), self._channel("votes").reshape(-1)

        def read(flat):
            ok = flat >= 0
            lab, vot = np.zeros(len(flat), np.int32), np.zeros(len(flat), np.int32)
            lab[ok], vot[ok] = labels[flat[ok]], votes[flat[ok]]
            lab[vot <= 0] = 0
            return lab, vot, ok

        out_l, out_v, allocated = read(self.flat_of(points) if flat is None else flat)
        missing = np.flatnonzero((out_l == 0) & allocated)
        if corners and len(missing):
            base = np.floor(points[missing] / self.voxel).astype(np.int64)
            for corner in np.ndindex(2, 2, 2):
                lab, vot, _ = read(self._flat(base + np.array(corner)))
                better = (lab > 0) & (vot > out_v[missing])
                out_l[missing[better]], out_v[missing[better]] = lab[better], vot[better]
        for step in [s * sign for s in range(1, reach + 1) for sign in (1, -1)] if rays is not None else ():
            missing = missing[out_l[missing] == 0]  # the unlabelled only lose members
            if not len(missing):
                break
            lab, vot, _ = read(self.flat_of(points[missing] + step * self.voxel * rays[missing]))
            out_l[missing], out_v[missing] = lab, vot
        return out_l, out_v

    def vote(self, flat: np.ndarray, labels: np.ndarray, root: np.ndarray) -> None:
        """One vote per voxel for the majority label of the points (voxel :meth:`flat_of` ``flat``) in it.

        ``root`` maps stored labels to their current instance (merged instances vote as one); points with
        label 0 or no voxel do not vote.
        """
        ok = (labels > 0) & (flat >= 0)
        flat, labels = flat[ok], labels[ok].astype(np.int64)
        if not len(flat):
            return
        # the majority label of each voxel's points (the smallest label among equally many)
        span = int(labels.max()) + 1
        pairs, counts = np.unique(flat * span + labels, return_counts=True)  # sorted by voxel, then label
        voxel, label = np.divmod(pairs, span)
        starts = np.flatnonzero(np.r_[True, voxel[1:] != voxel[:-1]])
        group = np.cumsum(np.r_[True, voxel[1:] != voxel[:-1]]) - 1
        top = np.flatnonzero(counts == np.maximum.reduceat(counts, starts)[group])
        top = top[np.r_[True, group[top[1:]] != group[top[:-1]]]]
        voxel, label = voxel[top], label[top].astype(np.int32)
        stored_l, stored_v = self._channel("label").reshape(-1), self._channel("votes").reshape(-1)
        current, support = root[stored_l[voxel]], stored_v[voxel]
        same = (current == label) | (support <= 0)
        stored_l[voxel] = np.where(same, label, current)
        stored_v[voxel] = np.where(same, np.maximum(support, 0) + 1, support - 1)

    # -- whole map --------------------------------------------------------------------------------
    def labelled_voxels(self, min_weight: float) -> tuple[np.ndarray, np.ndarray]:
        """World centres (V, 3) and labels (V,) of every labelled voxel integrated with at least ``min_weight``."""
        hashmap, res = self.hashmap, self.res
        if hashmap.size() == 0:
            return np.zeros((0, 3)), np.zeros(0, np.int32)
        index = hashmap.active_buf_indices().numpy().astype(np.int64)
        keys = hashmap.key_tensor().numpy()[index].astype(np.int64)
        labels = self._channel("label")[index].reshape(len(index), -1)
        votes = self._channel("votes")[index].reshape(len(index), -1)
        weight = self.grid.attribute("weight").numpy()[index].reshape(len(index), -1)
        block, local = np.nonzero((labels > 0) & (votes > 0) & (weight >= max(min_weight, 1e-6)))
        z, rest = np.divmod(local, res * res)
        y, x = np.divmod(rest, res)
        voxels = keys[block] * res + np.stack([x, y, z], axis=1)
        return voxels * self.voxel, labels[block, local]

    def mesh(self, min_weight: float):
        """The TSDF's zero level set as an ``open3d.t.geometry.TriangleMesh`` (None when empty)."""
        if self.hashmap.size() == 0:
            return None
        mesh = self.grid.extract_triangle_mesh(weight_threshold=min_weight)
        return mesh if mesh.vertex.positions.shape[0] else None

    def block_count(self) -> int:
        return int(self.hashmap.size())
