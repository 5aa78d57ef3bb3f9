#!/usr/bin/env python3
"""Fused-map quality and cost: generated camera paths with exact ids, and the ICL-NUIM living room.

Generated sequences (``scenecut3d.synthetic.sequence(seed, n_frames)``), per sequence:

* **per-frame SSC**: mean over frames of the swapped segmentation covering of the frame's own
  segmentation (the baseline the map has to beat);
* **3D covering**: the same covering in 3-D, of the true instances by the map's, over the
  labelled mesh's vertices (each vertex's true instance: the room surface nearest to it, within
  3 cm; vertices farther away are void);
* **id consistency**: for each true instance seen in at least two frames (with 0.2 % of the
  pixels or more), the share of those frames in which the global id most of its pixels carry is
  the id it carries most often; the mean over instances;
* **cost**: median ms per frame of fusion alone (``InstanceMap.integrate``; its TSDF integration runs on a
  thread of its own, on into the next frame's segmentation) and of the
  segmentation in the same run, and their ratio; fusion's CPU time per frame (all threads, the TSDF's
  included; on a shared machine steadier than the wall clock), from a second pass fusing the same
  segmentations back to back; also the mean (which a slow frame, such as one that grows the voxel
  grid, raises) and both per part;
* **pipeline** (``--pipeline-rounds``): wall ms per frame of the whole job on the same sequences,
  segmentation alone (``SceneCut.stream``) against fusion one frame at a time and streamed
  (``InstanceMap.stream``, as ``fuse`` and the CLI run it); the difference is what fusion adds.

``--icl PATH`` also fuses the ICL-NUIM living room (every ``--stride``-th frame) into
``benchmarks/results/fusion_icl/`` and writes ``docs/fusion_livingroom.png``: for its first and
middle frame, the colour image beside the labelled mesh rendered from that frame's pose.

    python3 benchmarks/fusion.py [--seeds 1000,1001,1002] [--frames 8] [--size 640x480] [--voxel 0.01]
    python3 benchmarks/fusion.py --icl ../shared/data/synthetic/iclnuim_livingroom1 --stride 4 --no-generated
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import bench_common  # noqa: F401  (sets OPENBLAS_NUM_THREADS before numpy)
import numpy as np

from bench_common import DEFAULT_OUT, REPO, median, print_table, write_json

from scenecut3d import SceneCut
from scenecut3d.evaluation import swapped_segmentation_covering
from scenecut3d.fusion import FusionConfig, InstanceMap, render
from scenecut3d.synthetic import sequence


#: The parts of a frame's fusion time (InstanceMap.timings): the frame's blocks, the look-up, the wait for the last
#: frame's TSDF integration, the allocation of the frame's new blocks, its association and votes; and its TSDF
#: integration, on a thread of its own beside them and the next frame's work.
PARTS = ("blocks", "lookup", "wait", "allocate", "associate", "vote", "tsdf")


def id_consistency(fused: InstanceMap, truth: list, min_share: float = 0.002) -> tuple[float, dict]:
    """Mean over true instances (seen in >= 2 frames) of the share of frames carrying their majority id."""
    carried = {}
    for k, gt in enumerate(truth):
        labels = fused.labels_for(k)
        min_pixels = min_share * gt.size
        for t in np.unique(gt):
            if not t:
                continue
            mask = gt == t
            if mask.sum() < min_pixels:
                continue
            ids = labels[mask]
            ids = ids[ids > 0]
            carried.setdefault(int(t), []).append(int(np.bincount(ids).argmax()) if len(ids) else 0)
    per_instance = {}
    for t, ids in carried.items():
        if len(ids) < 2:
            continue
        values, counts = np.unique([i for i in ids if i] or [0], return_counts=True)
        majority = values[counts.argmax()]
        per_instance[t] = float(np.mean([i == majority and i != 0 for i in ids]))
    return (float(np.mean(list(per_instance.values()))) if per_instance else float("nan")), per_instance


def run_generated(seed: int, n_frames: int, width: int, height: int, config: FusionConfig, cut: SceneCut) -> dict:
    seq = sequence(seed, n_frames, width, height)
    fused = InstanceMap(config)
    ssc, seg_times, segmentations = [], [], []
    for scene in seq.scenes:
        frame = scene.frame()
        start = time.perf_counter()
        seg = cut(frame)
        seg_times.append(time.perf_counter() - start)
        ssc.append(swapped_segmentation_covering(seg.labels, scene.instances))
        segmentations.append(seg)
        fused.integrate(seg, scene.pose)  # its TSDF integration runs on into the next frame's segmentation
    # fusion's CPU time (all threads, the TSDF's included): the same segmentations fused again back to back,
    # after the first frame (which allocates the grid)
    again = InstanceMap(config)
    again.integrate(segmentations[0], seq.poses[0])
    again._finish_tsdf()
    start = time.process_time()
    for seg, pose in zip(segmentations[1:], seq.poses[1:]):
        again.integrate(seg, pose)
    again._finish_tsdf()
    fusion_cpu = (time.process_time() - start) / max(len(segmentations) - 1, 1)
    mesh = fused.mesh()  # None until some surface holds min_weight
    covering = float("nan") if mesh is None else swapped_segmentation_covering(
        mesh.vertex_attributes["instance"][None, :], seq.instances_at(mesh.vertices)[None, :])
    consistency, per_instance = id_consistency(fused, seq.instances)
    fused_ssc = [swapped_segmentation_covering(fused.labels_for(k), s.instances) for k, s in enumerate(seq.scenes)]
    fusion_times = [t["fusion"] for t in fused.timings]
    worst = sorted(per_instance.items(), key=lambda kv: kv[1])[:3]
    return {"seed": seed, "frames": n_frames, "size": f"{width}x{height}", "true_instances": len(seq.kinds),
            "map_instances": len(fused.instances),
            "map_instances_3plus_frames": sum(len(i.frames) >= 3 for i in fused.instances),
            "per_frame_ssc": float(np.mean(ssc)), "fused_per_frame_ssc": float(np.mean(fused_ssc)),
            "covering_3d": float(covering), "id_consistency": consistency,
            "least_consistent": {seq.names[t]: v for t, v in worst},
            "fusion_ms": 1000 * median(fusion_times), "fusion_mean_ms": 1000 * float(np.mean(fusion_times)),
            "fusion_cpu_ms": 1000 * fusion_cpu,
            "segmentation_ms": 1000 * median(seg_times), "mesh_vertices": 0 if mesh is None else len(mesh.vertices),
            "parts_ms": {k: 1000 * median([t[k] for t in fused.timings]) for k in PARTS},
            "parts_mean_ms": {k: 1000 * float(np.mean([t[k] for t in fused.timings])) for k in PARTS}}


def run_pipeline(seeds: list, n_frames: int, width: int, height: int, config: FusionConfig, cut: SceneCut,
                 rounds: int) -> dict:
    """Wall time per frame, medians of ``rounds`` interleaved rounds over the generated sequences (one map each):
    segmentation alone (``SceneCut.stream``), fusion with segmentation one frame at a time (``integrate``) and
    streamed (``InstanceMap.stream``: the next frames segmented while one is integrated)."""
    paths = [sequence(seed, n_frames, width, height) for seed in seeds]
    n = sum(len(p.frames) for p in paths)

    def segment_only():
        for path in paths:
            list(cut.stream(path.frames))

    def segment_one_at_a_time():
        for path in paths:
            for frame in path.frames:
                cut(frame)

    def one_at_a_time():
        for path in paths:
            fused = InstanceMap(config, segmenter=cut)
            for frame, pose in zip(path.frames, path.poses):
                fused.integrate(frame, pose)
            fused._finish_tsdf()  # the last frame's TSDF integration, still running

    def streamed():
        for path in paths:
            fused = InstanceMap(config, segmenter=cut)
            list(fused.stream(path.frames, path.poses))
            fused._finish_tsdf()

    runs = {"segmentation alone (stream)": segment_only, "segmentation alone, one frame at a time": segment_one_at_a_time,
            "fusion, one frame at a time": one_at_a_time,
            "fusion, streamed": streamed}
    times = {name: [] for name in runs}
    segment_only()  # warm-up
    for _ in range(rounds):
        for name, run in runs.items():
            start = time.perf_counter()
            run()
            times[name].append((time.perf_counter() - start) / n * 1e3)
    return {"frames": n, "rounds": rounds, "ms_per_frame": {name: median(t) for name, t in times.items()},
            "runs_ms": times}


def half_size(image: np.ndarray) -> np.ndarray:
    """The picture at half its width and height (Lanczos), to keep docs/ small."""
    from PIL import Image

    h, w = image.shape[:2]
    return np.asarray(Image.fromarray(image).resize((w // 2, h // 2), Image.LANCZOS))


def run_icl(path: Path, stride: int, max_frames: int | None, config: FusionConfig, cut: SceneCut, out: Path,
            picture: Path) -> dict:
    from scenecut3d.datasets import open_dataset
    from scenecut3d.export import write_png

    refs = open_dataset(path).frames[::stride][:max_frames]
    fused = InstanceMap(config)
    seg_times = []
    for ref in refs:
        frame = ref.frame()
        start = time.perf_counter()
        seg = cut(frame)
        seg_times.append(time.perf_counter() - start)
        fused.integrate(seg, ref.pose, name=ref.name)
    fused.export(out)
    # for two frames: the colour image beside the labelled map rendered from that frame's pose
    rows = []
    for k in (0, len(refs) // 2):
        rows.append(np.concatenate([refs[k].frame().color, render(fused, refs[k].pose, 640, 480)], axis=1))
    write_png(picture, half_size(np.concatenate(rows, axis=0)))
    big = sorted(fused.instances, key=lambda i: -i.voxel_count)[:12]
    return {"frames": len(refs), "stride": stride, "instances": len(fused.instances),
            "planes": sum(i.kind == "plane" for i in fused.instances),
            "fusion_ms": 1000 * median([t["fusion"] for t in fused.timings]),
            "fusion_mean_ms": 1000 * float(np.mean([t["fusion"] for t in fused.timings])),
            "segmentation_ms": 1000 * median(seg_times), "blocks": fused._voxels.block_count(),
            "capacity": fused._voxels.grid.hashmap().capacity(),
            "parts_ms": {k: 1000 * median([t[k] for t in fused.timings]) for k in PARTS},
            "largest": [{"id": i.id, "kind": i.kind, "voxels": i.voxel_count, "frames": len(i.frames),
                         "plane": None if i.plane is None else np.round(i.plane, 3).tolist(),
                         "centroid": np.round(i.centroid, 2).tolist()} for i in big],
            "output": str(out), "picture": str(picture)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="1000,1001,1002", help="generated sequences' seeds (default %(default)s)")
    parser.add_argument("--frames", type=int, default=8, help="frames per generated sequence (default %(default)s)")
    parser.add_argument("--size", default="640x480", help="generated frame size (default %(default)s)")
    parser.add_argument("--voxel", type=float, default=0.01, help="voxel size in metres (default %(default)s)")
    parser.add_argument("--no-generated", action="store_true", help="skip the generated sequences")
    parser.add_argument("--pipeline-rounds", type=int, default=2,
                        help="rounds of the pipeline table on the generated sequences (0: none; default %(default)s)")
    parser.add_argument("--icl", type=Path, help="ICL-NUIM living room folder to fuse and picture")
    parser.add_argument("--stride", type=int, default=1, help="ICL: every STRIDE-th frame (default 1)")
    parser.add_argument("--max-frames", type=int, help="ICL: at most this many frames")
    parser.add_argument("--picture", type=Path, default=REPO / "docs" / "fusion_livingroom.png")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.lower().split("x"))
    config = FusionConfig(voxel_size=args.voxel, sdf_trunc=4 * args.voxel)
    cut = SceneCut()
    results = {"config": config.to_dict(), "generated": [], "icl": None}
    if not args.no_generated:
        for seed in (int(s) for s in args.seeds.split(",")):
            results["generated"].append(run_generated(seed, args.frames, width, height, config, cut))
            r = results["generated"][-1]
            print(f"seed {seed}: covering {r['covering_3d']:.3f} vs per-frame SSC {r['per_frame_ssc']:.3f}, "
                  f"id consistency {r['id_consistency']:.3f}, fusion {r['fusion_ms']:.0f} ms "
                  f"(segmentation {r['segmentation_ms']:.0f} ms)", flush=True)
        rows = [[r["seed"], r["true_instances"], r["map_instances"], r["map_instances_3plus_frames"],
                 f"{r['per_frame_ssc']:.3f}", f"{r['fused_per_frame_ssc']:.3f}", f"{r['covering_3d']:.3f}",
                 f"{r['id_consistency']:.3f}", r["mesh_vertices"], f"{r['fusion_ms']:.0f}", f"{r['fusion_mean_ms']:.0f}",
                 f"{r['fusion_cpu_ms']:.0f}",
                 f"{r['segmentation_ms']:.0f}", f"{r['fusion_ms'] / r['segmentation_ms']:.2f}"] for r in results["generated"]]
        print_table(f"generated sequences, {args.frames} frames of {args.size}, voxel {args.voxel} m",
                    ["seed", "true inst.", "map inst.", "map inst. ≥3 frames", "per-frame SSC", "fused per-frame SSC",
                     "3D covering", "id consistency", "mesh vertices", "fusion ms", "fusion mean ms", "fusion CPU ms",
                     "segmentation ms",
                     "ratio"], rows)
        print_table("fusion time per frame by part, median / mean ms", ["seed", *PARTS],
                    [[r["seed"], *(f"{r['parts_ms'][k]:.0f} / {r['parts_mean_ms'][k]:.0f}" for k in PARTS)]
                     for r in results["generated"]])
    if not args.no_generated and args.pipeline_rounds > 0:
        seeds = [int(s) for s in args.seeds.split(",")]
        results["pipeline"] = r = run_pipeline(seeds, args.frames, width, height, config, cut, args.pipeline_rounds)
        ms = r["ms_per_frame"]
        baseline = {"fusion, one frame at a time": ms["segmentation alone, one frame at a time"],
                    "fusion, streamed": ms["segmentation alone (stream)"]}
        print_table(f"the whole pipeline, {r['frames']} generated frames, wall ms per frame",
                    ["run", "ms / frame", "beyond segmentation alone (run the same way)"],
                    [[name, f"{v:.0f}", f"{v - baseline[name]:+.0f}" if name in baseline else ""] for name, v in ms.items()],
                    f"medians of {r['rounds']} interleaved rounds; a new map per sequence (its first frame allocates the grid)")
    if args.icl is not None:
        results["icl"] = run_icl(args.icl, args.stride, args.max_frames, config, cut, args.out / "fusion_icl", args.picture)
        r = results["icl"]
        print(f"\nICL living room: {r['frames']} frames (stride {r['stride']}), {r['instances']} instances "
              f"({r['planes']} planes), fusion {r['fusion_ms']:.0f} ms/frame (mean {r['fusion_mean_ms']:.0f}; "
              + ", ".join(f"{k} {v:.0f}" for k, v in r["parts_ms"].items()) + f"), segmentation {r['segmentation_ms']:.0f} ms")
        print_table("largest instances", ["id", "kind", "voxels", "frames", "plane", "centroid"],
                    [[i["id"], i["kind"], i["voxels"], i["frames"], i["plane"], i["centroid"]] for i in r["largest"]])
        print(f"wrote {r['output']} and {r['picture']}")
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "fusion.json", results)
    print(f"wrote {args.out / 'fusion.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
