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

import os
import time
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from .. import _native

__all__ = ["VoxelMap"]

#: With an automatic capacity, the grid starts with room for this many times the first frame's blocks.
_AUTO_CAPACITY_FRAMES = 3
#: Threads of the TSDF integration: the cores this process may use.
_THREADS = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
#: Largest box (in blocks) of a frame's block table (int32 entries: 32 MB); a larger frame keeps the hash map.
_MAX_TABLE = 1 << 23
#: Largest box (in blocks) :meth:`VoxelMap.frame_blocks` removes duplicates in by marking (a bit per block: 8 MB).
_MAX_MARK = 1 << 26


class VoxelMap:
    """The grid and its instance field.

    Parameters
    ----------
    voxel_size, sdf_trunc, depth_max : float
        As :class:`~scenecut3d.fusion.FusionConfig`.
    block_resolution : int
        Voxels per block edge.
    block_margin : float or None
        As :class:`~scenecut3d.fusion.FusionConfig` (None: half ``sdf_trunc``).
    color : bool
        Whether the grid holds and integrates the frames' colour.
    block_count : int or None
        Blocks allocated up front; None: three times the first frame's blocks, allocated then.
    """

    def __init__(self, voxel_size: float, sdf_trunc: float, depth_max: float, block_resolution: int = 4,
                 block_count: int | None = None, block_margin: float | None = None, color: bool = True):
        import open3d as o3d
        import open3d.core as o3c

        self.o3c = o3c
        self.voxel = voxel_size
        self.sdf_trunc = sdf_trunc
        self.margin = sdf_trunc / 2 if block_margin is None else block_margin
        self.depth_max = depth_max
        self.res = int(block_resolution)
        self.auto_capacity = block_count is None
        self.color = bool(color)
        attrs = [("tsdf", o3c.float32, 1), ("weight", o3c.float32, 1), ("color", o3c.float32, 3),
                 ("label", o3c.int32, 1), ("votes", o3c.int32, 1)]
        if not self.color:
            del attrs[2]
        self._attributes = tuple(a[0] for a in attrs)
        self.grid = o3d.t.geometry.VoxelBlockGrid(
            attr_names=self._attributes, attr_dtypes=tuple(a[1] for a in attrs),
            attr_channels=tuple(a[2] for a in attrs), voxel_size=voxel_size, block_resolution=self.res,
            block_count=1 if block_count is None else block_count, device=o3c.Device("CPU:0"))
        self.hashmap = self.grid.hashmap()  # shares the grid's hash map (and its growth)
        self._table = None  # the frame's _BlockTable between begin_frame and end_frame
        self._pool, self._pending = None, None  # the thread of integrate_later and its integration still running
        # every allocated block and its buffer index (Open3D's active_buf_indices scans the whole hash map)
        self._keys, self._index = np.zeros((0, 3), np.int32), np.zeros(0, np.int64)

    # -- TSDF -----------------------------------------------------------------------------------
    def _make_room(self, n_blocks: int) -> None:
        """Grow the hash map, if needed, before ``n_blocks`` new blocks are activated.

        Growing rehashes, which moves every block (its cost grows with the map, not with the frame); the map
        grows ahead of need, at least doubling (a few growths over a long sequence).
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

    def frame_blocks(self, depth: np.ndarray, intrinsic: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """(M, 3) int32 coordinates of the blocks a frame integrates at a camera-to-world ``pose``.

        The blocks of the voxels within ``block_margin`` (along the depth axis) of the depth of every
        ``max(1, r // 2)``-th pixel in both directions, sampled at most half a block apart along each ray.
        Open3D's ``compute_unique_block_coordinates`` does this along every fourth pixel's ray (fixed) within
        the integration's truncation distance: too sparse for 4³ blocks (holes) and a band wider than the surface
        needs; this is the same sampling, per axis in float32, in one native pass
        (:func:`scenecut3d._native.frame_blocks`; duplicates removed by marking a dense box of the frame's blocks,
        faster than Open3D's concurrent hash set).
        """
        samples = int(np.ceil(2 * self.margin / (self.res * self.voxel / 2))) + 1
        offsets = np.linspace(-self.margin, self.margin, samples, dtype=np.float32)
        return _native.frame_blocks(np.ascontiguousarray(depth, np.float32), np.asarray(intrinsic, np.float64),
                                    np.asarray(pose, np.float64), self.voxel, self.res, max(1, self.res // 2),
                                    offsets, self.depth_max, _MAX_MARK)

    def allocate(self, blocks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(buffer index, whether just activated) of each of a frame's ``blocks`` (:meth:`frame_blocks`), activating
        those the map lacks.

        The only step that changes the hash map: when it grows, every block moves (the frame's table follows). The
        activated blocks' label channels are zeroed here, their TSDF, weight and colour by :meth:`tsdf_update`
        (Open3D does not promise zeroed buffers).
        """
        self.finish()  # a growing hash map moves every block
        if not len(blocks):
            return np.zeros(0, np.int64), np.zeros(0, bool)
        capacity = self.hashmap.capacity()
        index = self._find(blocks)
        new = index < 0
        self._make_room(int(np.count_nonzero(new)))
        grew = self.hashmap.capacity() != capacity
        if grew:  # every block moved
            self._index = self._hash_find(self._keys)
            index = self._hash_find(blocks)
            if self._table is not None:
                self._table.fill(self)
        if new.any():
            added, _ = self.hashmap.activate(self.o3c.Tensor(np.ascontiguousarray(blocks[new])))
            index[new] = added.numpy()
            self._keys, self._index = np.concatenate([self._keys, blocks[new]]), np.concatenate([self._index, index[new]])
            for name in ("label", "votes"):
                self.grid.attribute(name).numpy()[index[new]] = 0
            if self._table is not None:
                self._table.put(blocks[new], index[new])
        return index, new

    def tsdf_update(self, blocks: np.ndarray, index: np.ndarray, fresh: np.ndarray, depth: np.ndarray,
                    color: np.ndarray, intrinsic: np.ndarray, pose: np.ndarray):
        """A call that integrates a depth (metres; 0 or NaN: none) + colour image at a camera-to-world ``pose`` into its
        allocated ``blocks`` (buffer ``index`` and ``fresh``, the blocks just activated, from :meth:`allocate`).

        The call runs :func:`scenecut3d._native.integrate_tsdf`, Open3D's arithmetic in about half the time of
        the grid's own ``VoxelBlockGrid.integrate`` (the same weights, distances within 1e-6), without the GIL.
        It writes only the TSDF, weight and colour channels, so it may run on another thread while the label
        channels are read and voted on, as long as no block is allocated meanwhile. Its arguments are
        prepared here, on the calling thread.
        """
        grid = self.grid
        arguments = (grid.attribute("tsdf").numpy(), grid.attribute("weight").numpy(),
                     grid.attribute("color").numpy() if self.color else None, np.ascontiguousarray(blocks, np.int32),
                     np.ascontiguousarray(index, np.int64), np.ascontiguousarray(depth, np.float32),
                     np.ascontiguousarray(color, np.uint8) if self.color else None, np.asarray(intrinsic, np.float64),
                     np.linalg.inv(pose), self.voxel, self.sdf_trunc, self.depth_max, _THREADS,
                     np.ascontiguousarray(fresh, np.uint8))
        return lambda: _native.integrate_tsdf(*arguments)

    def integrate_later(self, blocks: np.ndarray, index: np.ndarray, fresh: np.ndarray, depth: np.ndarray,
                        color: np.ndarray, intrinsic: np.ndarray, pose: np.ndarray) -> Future:
        """:meth:`tsdf_update` run on the map's own thread; its future gives the seconds it took.

        Until it is done, :meth:`allocate`, :meth:`labelled_voxels` and :meth:`mesh` wait for it (:meth:`finish`);
        the label channels may be read and voted on meanwhile.
        """
        self.finish()
        call = self.tsdf_update(blocks, index, fresh, depth, color, intrinsic, pose)
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="scenecut3d-tsdf")
        self._pending = self._pool.submit(_timed, call)
        return self._pending

    def finish(self) -> None:
        """Wait for the TSDF integration :meth:`integrate_later` started, if it still runs (raising its error)."""
        if self._pending is not None:
            pending, self._pending = self._pending, None
            pending.result()

    def integrate(self, blocks: np.ndarray, depth: np.ndarray, color: np.ndarray, intrinsic: np.ndarray,
                  pose: np.ndarray) -> None:
        """Integrate a depth (metres; 0 or NaN: none) + colour image at a camera-to-world ``pose`` into its ``blocks``
        (:meth:`frame_blocks`), allocating those the map lacks (:meth:`allocate`, then :meth:`tsdf_update`)."""
        if len(blocks):
            self.tsdf_update(blocks, *self.allocate(blocks), depth, color, intrinsic, pose)()

    def _channel(self, name: str) -> np.ndarray:
        """(capacity, r, r, r) view of an int32 channel (fetched anew: the buffers move when the grid grows)."""
        return self.grid.attribute(name).numpy()[..., 0]

    # -- voxel look-up ----------------------------------------------------------------------------
    def begin_frame(self, blocks: np.ndarray, reach: int) -> None:
        """Answer block look-ups from a table of the map's blocks in the box of a frame's ``blocks`` (and ``reach``
        voxels around it) until :meth:`end_frame`; outside the box, or if the box is too large, the hash map answers."""
        if not len(blocks):
            return
        pad = reach // self.res + 1
        lo = np.array([blocks[:, a].min() for a in range(3)], np.int64) - pad
        hi = np.array([blocks[:, a].max() for a in range(3)], np.int64) + pad
        if np.prod(hi - lo + 1) <= _MAX_TABLE:
            self._table = _BlockTable(lo, hi)
            self._table.fill(self)

    def end_frame(self) -> None:
        """Back to the hash map for block look-ups."""
        self._table = None

    def _hash_find(self, blocks: np.ndarray) -> np.ndarray:
        """Buffer index of each block coordinate (n, 3), -1 where unallocated, from the grid's hash map."""
        if not len(blocks):
            return np.zeros(0, np.int64)  # Open3D refuses to look up no keys
        index, found = self.hashmap.find(self.o3c.Tensor(np.ascontiguousarray(blocks, dtype=np.int32)))
        index = index.numpy().astype(np.int64)
        index[~found.numpy()] = -1
        return index

    def _find(self, blocks: np.ndarray) -> np.ndarray:
        """Buffer index of each block coordinate (n, 3), -1 where unallocated (from the frame's table, if any)."""
        if self._table is None:
            return self._hash_find(blocks)
        index = self._table.find(blocks)
        outside = np.flatnonzero(index == _BlockTable.OUTSIDE)
        if len(outside):
            index[outside] = self._hash_find(blocks[outside])
        return index

    def _flat(self, voxels: np.ndarray) -> np.ndarray:
        """Flat index (block buffer index · r³ + z·r² + y·r + x) of integer voxel coordinates, -1 where unallocated."""
        if not len(voxels):
            return np.zeros(0, np.int64)
        res = self.res
        voxels = voxels.astype(np.int32, copy=False)
        if res & (res - 1):
            blocks = np.floor_divide(voxels, res)
            local = voxels - blocks * res
        else:  # a power of two: the shift and mask are the floor division and its remainder, negatives included
            blocks, local = voxels >> (res.bit_length() - 1), voxels & (res - 1)
        index = self._find(blocks)
        flat = index * res ** 3 + ((local[:, 2] * res + local[:, 1]) * res + local[:, 0])
        flat[index < 0] = -1
        return flat

    def voxels_of(self, points: np.ndarray) -> np.ndarray:
        """Integer (int32) voxel coordinates of world points (the voxel whose centre is nearest)."""
        return np.rint(points / self.voxel).astype(np.int32)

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
            lab, vot = labels.take(flat, mode="clip"), votes.take(flat, mode="clip")  # -1 reads voxel 0, zeroed next
            vot[~ok] = 0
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

    def ray_labels(self, points: np.ndarray, rays: np.ndarray, reach: int) -> tuple[np.ndarray, np.ndarray]:
        """(:meth:`flat_of`, :meth:`labels_at` label without ``corners``) of the points, given their unit ``rays``.

        With a frame's block table (:meth:`begin_frame`), one native pass (:func:`scenecut3d._native.ray_labels`)
        answers the points whose reads stay in the table's box; the hash map the others.
        """
        if self._table is None:
            flat = self.flat_of(points)
            return flat, self.labels_at(points, rays, reach, corners=False, flat=flat)[0]
        table = self._table
        flat, labels = _native.ray_labels(self.grid.attribute("label").numpy(), self.grid.attribute("votes").numpy(),
                                          table.table, table.lo, table.dims, points, rays, reach, self.voxel)
        outside = np.flatnonzero(flat == _BlockTable.OUTSIDE)
        flat[outside] = self.flat_of(points[outside])
        redo = np.flatnonzero(labels < 0)
        labels[redo] = self.labels_at(points[redo], rays[redo], reach, corners=False, flat=flat[redo])[0]
        return flat, labels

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
        self.finish()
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
        """The TSDF's zero level set where the weight exceeds ``min_weight``, an ``open3d.t.geometry.TriangleMesh``
        (None when empty)."""
        self.finish()
        if self.hashmap.size() == 0:
            return None
        mesh = self.grid.extract_triangle_mesh(weight_threshold=min_weight)
        return mesh if mesh.vertex.positions.shape[0] else None

    def block_count(self) -> int:
        return int(self.hashmap.size())


def _timed(call) -> float:
    """Seconds ``call()`` took."""
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


class _BlockTable:
    """The buffer index of every block of the map inside a box (a dense int32 array; -1 where unallocated).

    A frame's many block look-ups (its points, their neighbours along their rays, its votes) are array reads here
    instead of calls into Open3D's hash map (about half the time of the same look-ups there, measured on 640×480
    frames at 1 cm).
    """

    OUTSIDE = -2

    def __init__(self, lo: np.ndarray, hi: np.ndarray):
        self.lo, self.dims = lo, hi - lo + 1
        self.table = np.empty(int(np.prod(self.dims)), np.int32)

    def _codes(self, blocks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x, y, z = (blocks[:, a].astype(np.int64) - self.lo[a] for a in range(3))
        inside = (x >= 0) & (x < self.dims[0]) & (y >= 0) & (y < self.dims[1]) & (z >= 0) & (z < self.dims[2])
        return (x * self.dims[1] + y) * self.dims[2] + z, inside

    def fill(self, voxels: VoxelMap) -> None:
        """Every allocated block of the map inside the box, at its current buffer index."""
        self.table.fill(-1)
        code, inside = self._codes(voxels._keys)
        self.table[code[inside]] = voxels._index[inside]

    def put(self, blocks: np.ndarray, index: np.ndarray) -> None:
        """Newly allocated blocks (all inside the box)."""
        self.table[self._codes(blocks)[0]] = index

    def find(self, blocks: np.ndarray) -> np.ndarray:
        """Buffer index of each block coordinate (n, 3): -1 unallocated, :attr:`OUTSIDE` outside the box."""
        code, inside = self._codes(blocks)
        index = self.table.take(code, mode="clip").astype(np.int64)
        index[~inside] = self.OUTSIDE
        return index
