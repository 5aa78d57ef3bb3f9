"""Boundary detectors compared: the hand-crafted one against the learned ONNX model.

For every detector and data set, through the whole pipeline (``SceneCut(SceneCutConfig(boundary_model=...))``):

* *boundary F*: the dataset ODS F-measure of the detector's map (``Segmentation.boundary``, at the
  working resolution) against the ground-truth instance borders subsampled to that resolution
  (``scenecut3d.evaluation.boundary_pr_curve``, tolerance 0.0075 of the diagonal, counts summed
  over the frames before the best threshold is taken);
* *BDS SSC*: the mean swapped segmentation covering of the best horizontal cut of the UCM (one
  level for the whole set, among ``scenecut3d.baselines.BDS_LEVELS``: the "best dataset scale");
* *SceneCut SSC*: the mean SSC of the pipeline's own tree cut;
* *detector ms* and *pipeline ms*: medians, over the 640×480 real frames (after a warm-up), of
  the boundary stage and of the whole ``SceneCut()(frame)`` call.

Data sets: the real frames with development labels (``../shared/data/real/index.json`` entries
with ``gt``; skipped when absent) and held-out generated frames
(``scenecut3d.datasets.randomized.randomized_scene``, seeds 3 000 000 + i, never used in training
or validation). Prints a markdown table.

Usage::

    python3 benchmarks/boundary.py [--model PATH] [--generated 20] [--repeats 3]
"""

from __future__ import annotations

import bench_common as bc  # first: sets OPENBLAS_NUM_THREADS before numpy is imported

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

DEFAULT_MODEL = bc.REPO / "scenecut3d" / "boundary" / "models" / "boundary_rgbd.onnx"
TEST_SEED0 = 3_000_000


class _Generated:
    """A held-out randomised frame as a dataset item."""

    def __init__(self, seed: int):
        from scenecut3d.datasets.randomized import randomized_scene

        self.id = f"randomized/{seed}"
        self._scene = randomized_scene(seed)[0]

    def frame(self):
        return self._scene.frame()

    def ground_truth(self):
        return self._scene.instances


def detectors(model: Path) -> dict:
    """Row name → pipeline configuration."""
    from scenecut3d import SceneCutConfig

    return {
        "hand-crafted (geometric)": SceneCutConfig(boundary_model="geometric"),
        "learned (model alone)": SceneCutConfig(boundary_model=str(model), boundary_fusion_weight=0.0),
        "learned + depth/normal cues (w = 0.5)": SceneCutConfig(boundary_model=str(model), boundary_fusion_weight=0.5),
    }


def measure(config, items, repeats: int) -> dict:
    """Boundary ODS F, BDS SSC, SceneCut SSC, and median ms at 640×480 of one detector over ``items``."""
    from scenecut3d import SceneCut
    from scenecut3d.baselines import BDS_LEVELS, best_level, horizontal_cut_scores
    from scenecut3d.evaluation import boundary_pr_curve, evaluate

    cut = SceneCut(config)
    counts = None
    levels, ssc, boundary_ms, total_ms = [], [], [], []
    for item in items:
        frame, gt = item.frame(), item.ground_truth()
        seg = cut(frame)
        k = seg.hierarchy.factor
        curve = boundary_pr_curve(seg.boundary.strength, np.ascontiguousarray(gt[::k, ::k]), thresholds=49)
        frame_counts = np.stack([curve.n_pred_matched, curve.n_pred, curve.n_gt_matched, curve.n_gt])
        counts = frame_counts if counts is None else counts + frame_counts
        levels.append(horizontal_cut_scores(seg, gt, BDS_LEVELS))
        ssc.append(evaluate(seg.labels, gt)["ssc"])
        if frame.shape == (480, 640):
            for _ in range(repeats):
                start = time.perf_counter()
                timed = cut(frame)
                total_ms.append(1000 * (time.perf_counter() - start))
                boundary_ms.append(1000 * timed.timings["boundary"])
    precision = counts[0] / np.maximum(counts[1], 1)
    recall = counts[2] / np.maximum(counts[3], 1)
    f = 2 * precision * recall / np.maximum(precision + recall, 1e-12)
    level, curve = best_level(levels, BDS_LEVELS)
    return {"f": float(f.max()), "bds_ssc": max(curve), "bds_level": level, "ssc": float(np.mean(ssc)),
            "boundary_ms": bc.median(boundary_ms), "total_ms": bc.median(total_ms)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL)
    parser.add_argument("--real-index", type=Path, default=bc.DEFAULT_REAL_INDEX)
    parser.add_argument("--generated", type=int, default=20, help="held-out generated frames")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per 640×480 real frame")
    args = parser.parse_args(argv)
    from scenecut3d.datasets import read_index

    sets = {}
    if args.real_index.is_file():
        sets["real (gt_dev)"] = read_index(args.real_index, with_gt=True)
    else:
        print(f"{args.real_index} not found: real frames skipped")
    sets["generated (held out)"] = [_Generated(TEST_SEED0 + i) for i in range(args.generated)]
    results = {}
    for name, config in detectors(args.model).items():
        for set_name, items in sets.items():
            results[name, set_name] = measure(config, items, args.repeats if set_name.startswith("real") else 0)
            print(f"{name} / {set_name}: {results[name, set_name]}", flush=True)
    header = ["detector"] + [f"{s} {m}" for s in sets for m in ("boundary F", "BDS SSC", "SceneCut SSC")]
    header += ["detector ms", "pipeline ms"]
    timing_set = next(iter(sets))
    print("\n| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for name in detectors(args.model):
        row = [name]
        for set_name in sets:
            r = results[name, set_name]
            row += [f"{r['f']:.3f}", f"{r['bds_ssc']:.3f} (@{r['bds_level']:.2f})", f"{r['ssc']:.3f}"]
        r = results[name, timing_set]
        row += [f"{r['boundary_ms']:.1f}", f"{r['total_ms']:.0f}"]
        print("| " + " | ".join(row) + " |")
    print(f"\nms: medians over the 640×480 frames of '{timing_set}' ({args.repeats} runs each); "
          f"BDS SSC: the best single UCM level for the set (in parentheses).")


if __name__ == "__main__":
    main()
