"""Boundary detectors compared: the hand-crafted one against the learned ONNX model.

For every detector and data set, through the whole pipeline (``SceneCut(SceneCutConfig(boundary_model=...))``):

* *boundary F*: the dataset ODS F-measure of the detector's map (``Segmentation.boundary``, at the
  working resolution) against the ground-truth instance borders subsampled to that resolution
  (``scenecut3d.evaluation.boundary_pr_curve``, tolerance 0.0075 of the diagonal, counts summed
  over the frames before the best threshold is taken);
* *BDS SSC*: the mean swapped segmentation covering of the best horizontal cut of the UCM (one
  level for the whole set, among ``scenecut3d.evaluation.bds.BDS_LEVELS``: the "best dataset scale");
* *SceneCut SSC*: the mean SSC of the pipeline's own tree cut;
* *planes*: the share of ground-truth plane pixels the pipeline labels as a plane, over the set
  (how well Eq. 2 tells surfaces from objects with this detector's calibration);
* *detector ms* and *pipeline ms*: medians, over the 640×480 frames of the first set (after a
  warm-up; the detectors take turns on every frame, so that a change of load hits them alike), of
  the boundary stage and of the whole ``SceneCut()(frame)`` call.

Data sets: the real frames with development labels (``../shared/data/real/index.json`` entries
with ``gt``; skipped when absent) and held-out generated frames
(``scenecut3d.synthetic.randomized.randomized_scene``, seeds 3 000 000 + i, never used in training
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
        from scenecut3d.synthetic.randomized import randomized_scene

        self.id = f"randomized/{seed}"
        self._scene = randomized_scene(seed)[0]

    def frame(self):
        return self._scene.frame()

    def ground_truth(self):
        return self._scene.instances

    def kinds(self):
        return self._scene.kinds


def detectors(model: Path) -> dict:
    """Row name → pipeline configuration."""
    from scenecut3d import SceneCutConfig

    return {
        "hand-crafted (geometric)": SceneCutConfig(boundary_model="geometric"),
        "learned (model alone)": SceneCutConfig(boundary_model=str(model), boundary_fusion_weight=0.0),
        "learned, hand-crafted calibration (objectness 0.25)": SceneCutConfig(boundary_model=str(model), boundary_fusion_weight=0.0,
                                                                              objectness_scale=0.25),
        "learned + depth/normal cues (w = 0.5; the default)": SceneCutConfig(boundary_model=str(model), boundary_fusion_weight=0.5),
    }


def accuracy(config, items) -> dict:
    """Boundary ODS F, BDS SSC (and its level) and SceneCut SSC of one detector over ``items``."""
    from scenecut3d import SceneCut
    from scenecut3d.evaluation.bds import BDS_LEVELS, best_level, horizontal_cut_scores
    from scenecut3d.evaluation import boundary_pr_curve, evaluate

    cut = SceneCut(config)
    counts = 0
    levels, ssc = [], []
    plane_pixels = plane_hits = 0
    for item in items:
        frame, gt = item.frame(), item.ground_truth()
        seg = cut(frame)
        true_planes = np.isin(gt, [i for i, kind in item.kinds().items() if kind == "plane"])
        plane_pixels += int(true_planes.sum())
        plane_hits += int(np.isin(seg.labels[true_planes], [s.id for s in seg.planes]).sum())
        k = seg.hierarchy.factor
        curve = boundary_pr_curve(seg.boundary.strength, np.ascontiguousarray(gt[::k, ::k]), thresholds=49)
        counts = counts + np.stack([curve.n_pred_matched, curve.n_pred, curve.n_gt_matched, curve.n_gt])
        levels.append(horizontal_cut_scores(seg, gt, BDS_LEVELS))
        ssc.append(evaluate(seg.labels, gt)["ssc"])
    precision = counts[0] / np.maximum(counts[1], 1)
    recall = counts[2] / np.maximum(counts[3], 1)
    f = 2 * precision * recall / np.maximum(precision + recall, 1e-12)
    level, curve = best_level(levels, BDS_LEVELS)
    return {"f": float(f.max()), "bds_ssc": max(curve), "bds_level": level, "ssc": float(np.mean(ssc)),
            "planes": plane_hits / max(plane_pixels, 1)}


def timings(configs: dict, frames, repeats: int) -> dict:
    """Name → (median boundary-stage ms, median pipeline ms), the detectors interleaved on every frame and run."""
    from scenecut3d import SceneCut

    cuts = {name: SceneCut(config) for name, config in configs.items()}
    for cut in cuts.values():  # warm-up
        cut(frames[0])
    boundary_ms = {name: [] for name in cuts}
    total_ms = {name: [] for name in cuts}
    for frame in frames:
        for _ in range(repeats):
            for name, cut in cuts.items():
                start = time.perf_counter()
                seg = cut(frame)
                total_ms[name].append(1000 * (time.perf_counter() - start))
                boundary_ms[name].append(1000 * seg.timings["boundary"])
    return {name: (bc.median(boundary_ms[name]), bc.median(total_ms[name])) for name in cuts}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL)
    parser.add_argument("--real-index", type=Path, default=bc.DEFAULT_REAL_INDEX)
    parser.add_argument("--generated", type=int, default=20, help="held-out generated frames")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per 640×480 frame")
    args = parser.parse_args(argv)
    from scenecut3d.datasets import read_index

    sets = {}
    if args.real_index.is_file():
        sets["real (gt_dev)"] = read_index(args.real_index, with_gt=True)
    else:
        print(f"{args.real_index} not found: real frames skipped")
    sets["generated (held out)"] = [_Generated(TEST_SEED0 + i) for i in range(args.generated)]
    configs = detectors(args.model)
    results = {}
    for name, config in configs.items():
        for set_name, items in sets.items():
            results[name, set_name] = accuracy(config, items)
            print(f"{name} / {set_name}: {results[name, set_name]}", flush=True)
    timing_set = next(iter(sets))
    frames = [f for f in (item.frame() for item in sets[timing_set]) if f.shape == (480, 640)]
    ms = timings(configs, frames, args.repeats) if frames else {name: (float("nan"),) * 2 for name in configs}
    header = ["detector"] + [f"{s} {m}" for s in sets for m in ("boundary F", "BDS SSC", "SceneCut SSC", "planes")]
    header += ["detector ms", "pipeline ms"]
    print("\n| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for name in configs:
        row = [name]
        for set_name in sets:
            r = results[name, set_name]
            row += [f"{r['f']:.3f}", f"{r['bds_ssc']:.3f} (@{r['bds_level']:.2f})", f"{r['ssc']:.3f}", f"{r['planes']:.2f}"]
        row += [f"{ms[name][0]:.1f}", f"{ms[name][1]:.0f}"]
        print("| " + " | ".join(row) + " |")
    print(f"\nms: medians over the {len(frames)} 640×480 frames of '{timing_set}' ({args.repeats} runs each, "
          "the detectors interleaved); "
          f"BDS SSC: the best single UCM level for the set (in parentheses).")


if __name__ == "__main__":
    main()
