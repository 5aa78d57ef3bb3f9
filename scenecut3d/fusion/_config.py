"""FusionConfig: every parameter of the fused instance map."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from .._validate import boolean, integer, number

__all__ = ["FusionConfig"]


@dataclass(frozen=True)
class FusionConfig:
    """Parameters of :class:`~scenecut3d.fusion.InstanceMap`.

    Parameters
    ----------
    voxel_size : float
        TSDF voxel edge in metres (default 0.01).
    sdf_trunc : float
        TSDF truncation distance in metres (default 0.04, four voxels).
    depth_max : float
        Depth beyond this (metres) is neither integrated nor labelled (default 6; Open3D's 3 m
        default would cut rooms).
    min_weight : float
        The mesh keeps surface whose voxels were integrated with more than this weight (frames; Open3D's
        extraction threshold is strict), the instances' voxel counts and boxes the voxels with at least this
        weight; default 2.
    label_stride : int
        Every ``label_stride``-th pixel in both directions is looked up in the map and votes for
        its segment's instance (default 2: a quarter of the pixels).
    min_points : int
        A segment with fewer looked-up points (after the stride) neither starts an instance nor
        votes; a map instance with fewer visible points counts as not seen (default 40).
    match_iou : float
        Smallest IoU between a segment and a map instance (on the looked-up pixels) for the
        segment to take the instance's id (default 0.25).
    cover : float
        A segment *covers* an instance when it holds at least this share of the instance's
        visible points; a plane segment lying this much inside a coplanar instance joins it
        even when another segment matched it (default 0.5).
    plane_angle_deg, plane_distance : float
        Two planes are coplanar within this angle between their normals (degrees, default 10)
        and this distance of each one's centroid from the other's plane (metres, default 0.05).
    merge_frames : int
        Two instances merge after this many frames in which one segment covered both, and more
        such frames than frames that showed them as separate segments (default 2; 1 for coplanar planes).
    min_frames : int
        The map's summary (:attr:`InstanceMap.instances`, ``instances.json``, the GLB and the mesh's
        ``instance`` labels) leaves out instances seen in fewer frames, the fragments a frame's segmentation
        made once (default 2; 1 keeps all). Their surface takes its neighbours' instance on the mesh; the
        frames' labels (:meth:`InstanceMap.labels_for`, ``labels/*.png``) keep every id. On generated 8-frame
        paths, 2 leaves 15–21 of 45–68 instances (15 true ones), keeps all but one of those with 500 voxels
        or more and raises the 3-D covering by 0.003–0.014; 3 or more starts to drop objects seen late.
    block_resolution : int
        Voxels per edge of the grid's blocks (2 to 16, default 4). The grid allocates, and every frame integrates,
        whole blocks: those of the voxels within ``block_margin`` of the frame's depth along the rays of every
        ``max(1, block_resolution // 2)``-th pixel. Smaller blocks hold fewer voxels of free space around the
        surface but need more rays and more blocks: per 640×480 frame at 1 cm on generated paths, 4 integrates
        1.9–2.1 M voxels (30–33 thousand blocks), 8 integrates 2.9–3.2 M (Open3D's own block search at 8³, every
        fourth pixel's ray within ``sdf_trunc``: 3.5–3.7 M), 2 and 3 need 70–210 thousand blocks, slower to
        activate than the voxels they save.
    block_margin : float or None
        Blocks are allocated where the frame's surface is within this distance (metres, along the depth axis;
        at most ``sdf_trunc``); None (default): half ``sdf_trunc``. Their voxels integrate the full truncated
        distance; the mesh and the instance labels need only the voxels next to the surface (``sdf_trunc``
        instead: 2.3–2.6 M voxels per frame at 4³, the same 3-D covering).
    color : bool
        Integrate the frames' colour (default True). Without it the map holds 16 instead of 28 bytes per voxel,
        the TSDF integration takes about a fifth less time (60 → 49 ms of CPU per 640×480 frame at 1 cm)
        and the mesh, the GLB and ``render(by="color")`` are grey; the mesh's surface, the instances and the
        frames' labels are the same.
    block_count : int or None
        Blocks allocated up front; None (default): three times the first frame's blocks. The grid grows, at least
        doubling, when a frame needs more; a growth copies the whole map (1–3 s for a room at 1 cm).
    """

    voxel_size: float = 0.01
    sdf_trunc: float = 0.04
    depth_max: float = 6.0
    min_weight: float = 2.0
    label_stride: int = 2
    min_points: int = 40
    match_iou: float = 0.25
    cover: float = 0.5
    plane_angle_deg: float = 10.0
    plane_distance: float = 0.05
    merge_frames: int = 2
    min_frames: int = 2
    block_resolution: int = 4
    block_margin: float | None = None
    color: bool = True
    block_count: int | None = None

    def __post_init__(self):
        for name in ("voxel_size", "sdf_trunc", "depth_max", "plane_distance"):
            object.__setattr__(self, name, number(getattr(self, name), name, positive=True))
        object.__setattr__(self, "min_weight", number(self.min_weight, "min_weight", minimum=0.0))
        for name in ("match_iou", "cover"):
            object.__setattr__(self, name, number(getattr(self, name), name, positive=True, maximum=1.0))
        object.__setattr__(self, "plane_angle_deg", number(self.plane_angle_deg, "plane_angle_deg", positive=True,
                                                            maximum=90.0))
        for name in ("label_stride", "min_points", "merge_frames", "min_frames"):
            object.__setattr__(self, name, integer(getattr(self, name), name, minimum=1))
        object.__setattr__(self, "block_resolution", integer(self.block_resolution, "block_resolution", minimum=2))
        if self.block_resolution > 16:
            raise ValueError(f"block_resolution must be <= 16, got {self.block_resolution}")
        if self.block_count is not None:
            object.__setattr__(self, "block_count", integer(self.block_count, "block_count", minimum=1))
        object.__setattr__(self, "color", boolean(self.color, "color"))
        if self.block_margin is not None:
            object.__setattr__(self, "block_margin", number(self.block_margin, "block_margin", positive=True))
            if self.block_margin > self.sdf_trunc:
                raise ValueError(f"block_margin ({self.block_margin} m) must be at most sdf_trunc ({self.sdf_trunc} m)")
        if self.sdf_trunc < self.voxel_size:
            raise ValueError(f"sdf_trunc ({self.sdf_trunc} m) must be at least voxel_size ({self.voxel_size} m)")

    def replace(self, **changes) -> "FusionConfig":
        """A copy with ``changes`` applied (checked as in the constructor)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)
