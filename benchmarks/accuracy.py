"""Accuracy of scenecut3d and its competitors on any dataset: SSC, SC, F-region, F-op and seconds per frame.

Datasets (``--dataset SPEC``, repeatable; see ``scenecut3d.evaluation.load_dataset``): by default the
synthetic set (seeds 1000..1000+M-1, exact ground truth) and the real frames of
``../shared/data/real/index.json`` that have development labels (skipped when absent).
``--nyu PATH`` evaluates the official 654-frame NYU Depth v2 test split of
``nyu_depth_v2_labeled.mat`` instead (Gupta et al.'s 560×425 crop unless ``--nyu-full-frame``)
and prints the result in the layout of the SceneCut paper's Table I.

Methods (``--methods``; ``scenecut3d.evaluation.baselines``): scenecut3d, pcl, fh, open3d_ransac_dbscan, bds,
lccp, and ``scenecut3d_model`` (the pipeline with the ONNX boundary model at the path in the
environment variable ``SCENECUT3D_BOUNDARY_MODEL``, fused as ``SceneCutConfig`` says) when it is set. ``bds`` is one horizontal cut of scenecut3d's own UCM at the level, among 0.02..0.90, that
maximises the mean SSC over the set (an oracle on the labels: the paper's "BDS" row).

Object-level measures (``scenecut3d.evaluation.object_metrics``: Hungarian one-to-one matching of object masks,
Overlap and Boundary F, %75; the OSD/OCID protocol of UOIS-Net-3D and UCN) are reported beside SSC, with the
predicted and labelled object counts per frame. What is an object: scenecut3d's segments of kind "object";
pcl's clusters (labels above its P planes; the planes are not objects); every label except 0 of the other
methods (they have no plane/object kinds; bds labels every pixel, so all its regions are objects); in the
ground truth the instances typed "object" (frames whose dataset has no kinds, e.g. NYU, get no object scores).
The default sets add ``osd_mosd``, the 8 OSD frames of ``../shared/data/real/osd_mosd`` scored on the dataset's
own labels (``label_mosd/``: 1-9 the table, a plane; 10·k+j part j of object k), when present.

Prints a table per run (means over frames, median seconds per frame), writes every frame's scores
to ``accuracy.json``, a plot to ``accuracy.png`` and, for the real development frames, label
overlays. Asserts nothing.

Usage::

    python3 benchmarks/accuracy.py [--quick] [--methods ...] [--dataset SPEC ...] [--nyu PATH] [--out DIR]
"""

from __future__ import annotations

import bench_common as bc  # first: sets OPENBLAS_NUM_THREADS before numpy is imported

import argparse  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

MODEL_ENV = "SCENECUT3D_BOUNDARY_MODEL"
ALL_METHODS = ("scenecut3d", "pcl", "fh", "open3d_ransac_dbscan", "bds", "lccp") + (("scenecut3d_model",) if os.environ.get(MODEL_ENV) else ())
# (full default, --quick) for the settings --quick shrinks.
SETTINGS = {"synthetic": (20, 3), "real_limit": (None, 1), "osd_limit": (None, 1)}

# The SceneCut paper's Table I (654 NYU test frames): method -> (use depth, learning, surface, object, SSC, F region).
TABLE_I = [
    ("Silberman et al. [12]", None, (True, True, True, True), 61.10, None),
    ("LCCP [24]", "lccp", (True, False, False, True), 57.60, None),
    ("Graph-based Segmentation [19]", "fh", (False, False, False, True), 56.56, 62.42),
    ("Connected Components [10]", "pcl", (True, False, True, True), 51.34, 55.93),
    ("SceneCut", "scenecut3d", (True, True, True, True), 75.08, 80.28),
    ("BDS horizontal cut", "bds", (True, True, False, True), 74.72, 80.19),
    ("Open3D RANSAC + DBSCAN (not in the paper)", "open3d_ransac_dbscan", (True, False, True, True), None, None),
]


#: Object measures averaged over frames (per frame first, as in the literature).
OBJECT_MEANS = ("overlap_precision", "overlap_recall", "overlap_f", "boundary_precision", "boundary_recall",
                "boundary_f", "share_75", "n_pred_objects", "n_gt_objects")

# ------------------------------------------------------------------------------------------------
# Evaluation


class Runner:
    """Every requested method on one frame; bds as metrics at every level of BDS_LEVELS."""

    def __init__(self, names):
        from scenecut3d.evaluation.baselines import SceneCutMethod, make_method

        self.names = list(names)
        self.pipeline = SceneCutMethod() if ("scenecut3d" in names or "bds" in names) else None
        self.methods = {n: make_method(n) for n in names if n not in ("scenecut3d", "bds", "scenecut3d_model")}
        if "scenecut3d_model" in names:
            from scenecut3d import SceneCutConfig

            self.model_pipeline = SceneCutMethod(SceneCutConfig(boundary_model=os.environ[MODEL_ENV]))

    def __call__(self, frame, gt, gt_objects=None) -> tuple[dict, dict, object]:
        """(scores, labels, segmentation): scores[method] = metrics + seconds (+ ``objects``, the object metrics,
        when ``gt_objects`` is given), scores['bds_levels'] = metrics at every level; labels[method] = the label
        image; the scenecut3d Segmentation (None if not run)."""
        from scenecut3d.evaluation.bds import BDS_LEVELS
        from scenecut3d.evaluation import evaluate

        scores, labels = {}, {}
        seg = None
        for name in self.names:
            if name == "bds":
                continue
            if name in ("scenecut3d", "scenecut3d_model"):
                result, seconds = bc.timed((self.pipeline if name == "scenecut3d" else self.model_pipeline).segment, frame)
                seg = result if name == "scenecut3d" else seg
                labels[name] = result.labels
                scores[name] = {**evaluate(result.labels, gt), "seconds": seconds, "planes": len(result.planes),
                                "n_objects": len(result.objects),
                                "objects": object_scores(result.labels, gt, [s.id for s in result.objects], gt_objects)}
            elif name == "pcl":  # labels 0 unassigned, 1..P planes, P+1.. object clusters
                (labels[name], planes), seconds = bc.timed(self.methods[name].segment, frame)
                ids = np.unique(labels[name])
                scores[name] = {**evaluate(labels[name], gt), "seconds": seconds,
                                "objects": object_scores(labels[name], gt, ids[ids > len(planes)], gt_objects)}
            else:  # no plane/object kinds: every label but 0 (unassigned) is an object
                labels[name], seconds = bc.timed(self.methods[name], frame)
                scores[name] = {**evaluate(labels[name], gt), "seconds": seconds,
                                "objects": object_scores(labels[name], gt, None, gt_objects)}
        if "bds" in self.names:
            if seg is None:
                seg, seconds = bc.timed(self.pipeline.segment, frame)
            else:
                seconds = scores["scenecut3d"]["seconds"]
            levels, cut_times = [], []
            for level in BDS_LEVELS:
                cut, t = bc.timed(seg.hierarchy.horizontal_cut, level)
                levels.append(evaluate(cut, gt))
                cut_times.append(t)
            scores["bds_levels"] = levels
            scores["bds_seconds"] = seconds + bc.median(cut_times)
        return scores, labels, seg


def object_scores(labels, gt, pred_objects, gt_objects) -> dict | None:
    """``object_metrics`` as a dict; None without ground-truth kinds (``gt_objects`` None)."""
    from scenecut3d.evaluation import object_metrics

    return None if gt_objects is None else object_metrics(labels, gt, pred_objects, gt_objects)._asdict()


def gt_object_ids(item) -> list[int] | None:
    """Ground-truth instances of kind "object"; None when the dataset has no kinds."""
    kinds = item.kinds() if hasattr(item, "kinds") else {}
    return [k for k, v in kinds.items() if v == "object"] if kinds else None


class MOSDItem:
    """An ``osd_mosd`` frame of the real index scored on the dataset's own mOSD labels.

    ``label_mosd/NNNN.png`` (uint16): 0 no point (void), 1..9 parts of the supporting table, 10·k + j part j of
    object k. Ground truth: the table (every label 1..9) is instance 1, a plane; object k (every label with
    ``label // 10 == k``, k >= 2) is instance k, an object.
    """

    def __init__(self, entry, labels: Path):
        self.entry, self.labels = entry, labels
        self.id = entry.id

    def frame(self):
        return self.entry.frame()

    def ground_truth(self) -> np.ndarray:
        from scenecut3d.frame import read_image

        raw = read_image(self.labels).astype(np.int64)
        if ((raw >= 10) & (raw < 20)).any():
            raise ValueError(f"{self.labels}: labels 10..19 are not in the mOSD convention")
        return np.where(raw >= 10, raw // 10, np.minimum(raw, 1)).astype(np.int32)

    def kinds(self) -> dict[int, str]:
        return {int(k): "plane" if k == 1 else "object" for k in np.unique(self.ground_truth()) if k}


def mosd_items(index: Path) -> list[MOSDItem]:
    """The ``osd_mosd/`` entries of the real index that have a ``label_mosd/`` image."""
    from scenecut3d.datasets import read_index

    folder = index.parent / "osd_mosd" / "label_mosd"
    if not folder.is_dir():
        return []
    out = []
    for entry in read_index(index):
        if entry.id.startswith("osd_mosd/"):
            labels = folder / f"{entry.id.split('/', 1)[1]}.png"
            if labels.is_file():
                out.append(MOSDItem(entry, labels))
    return out


def run_set(name: str, items, runner: Runner, overlay_dir: Path | None, limit: int | None = None) -> dict:
    """Evaluate a set; pick the BDS level maximising mean SSC; write overlays when ``overlay_dir``."""
    from scenecut3d.evaluation.bds import BDS_LEVELS, best_level
    from scenecut3d.labels import tint_labels

    from scenecut3d.evaluation import object_metrics

    rows, kept, bds_cuts = [], [], []
    items = list(items)[:limit] if limit else list(items)
    for item in items:
        gt = item.ground_truth()
        if gt is None:
            print(f"  {name}: {item.id} has no ground truth, skipped")
            continue
        try:
            frame = item.frame()
        except ValueError as e:  # e.g. a frame without any valid depth
            print(f"  {name}: {item.id} skipped: {e}")
            continue
        if gt.shape != frame.shape:
            print(f"  {name}: {item.id}: ground truth {gt.shape} does not match the frame {frame.shape}, skipped")
            continue
        gt_objects = gt_object_ids(item)
        scores, labels, seg = runner(frame, gt, gt_objects)
        if "bds" in runner.names and gt_objects is not None:  # its object scores once the set's level is known
            bds_cuts.append((len(rows), seg.hierarchy, gt, gt_objects))
        if overlay_dir is not None:
            # scenecut3d: its own overlay (planes pale and striped, objects saturated); others: a tint per label
            images = {m: seg.overlay() if m == "scenecut3d" and seg is not None else tint_labels(frame.color, lab)
                      for m, lab in labels.items()}
            images["gt"] = tint_labels(frame.color, gt)
            bc.write_overlays(overlay_dir, item.id, images)
            if "bds" in runner.names:  # what the BDS overlay needs once the set's level is known
                kept.append((item.id, seg.hierarchy, frame.color))
        rows.append({"id": item.id, **scores})
        print(f"  {name}: {item.id}  ssc " + "  ".join(f"{m} {scores[m]['ssc']:.3f}" for m in runner.names if m in scores),
              flush=True)
    result = {"name": name, "frames": rows}
    if rows and "bds" in runner.names:
        level, curve = best_level([r["bds_levels"] for r in rows], BDS_LEVELS)
        best = BDS_LEVELS.index(level)
        for r in rows:
            r["bds"] = {**r["bds_levels"][best], "seconds": r.pop("bds_seconds"), "objects": None}
            r["bds_ssc_by_level"] = [lv["ssc"] for lv in r.pop("bds_levels")]
        for i, hierarchy, gt, gt_objects in bds_cuts:  # a cut labels every pixel: all its regions are objects
            rows[i]["bds"]["objects"] = object_metrics(hierarchy.horizontal_cut(level), gt, None, gt_objects)._asdict()
        for frame_id, hierarchy, color in kept:
            bc.write_overlays(overlay_dir, frame_id, {"bds": tint_labels(color, hierarchy.horizontal_cut(level))})
        result.update(bds_level=level, bds_mean_ssc_by_level=dict(zip(BDS_LEVELS, curve)))
    return result


def summarise(result: dict, names) -> dict:
    frames = result["frames"]
    out = {m: {k: float(np.mean([f[m][k] for f in frames])) for k in bc.METRICS} for m in names}
    ref = "pcl" if "pcl" in names else None
    for m in names:
        out[m]["seconds"] = bc.median(f[m]["seconds"] for f in frames)
        out[m]["ssc_over_pcl"] = bc.ratio(out[m]["ssc"], out[ref]["ssc"]) if ref else None
        scored = [f[m]["objects"] for f in frames if f[m].get("objects") is not None]
        out[m]["objects"] = None if not scored else {
            **{k: float(np.mean([o[k] for o in scored])) for k in OBJECT_MEANS},
            "frames": len(scored),
            "median_ratio": bc.median(o["n_pred_objects"] / o["n_gt_objects"] for o in scored if o["n_gt_objects"]),
        }
    return out


# ------------------------------------------------------------------------------------------------
# Printing and plotting


def method_label(m: str, s: dict) -> str:
    return f"{m} (level {s['bds_level']:.2f})" if m == "bds" else m


def print_accuracy(sets: list[dict], names) -> None:
    rows = []
    for s in sets:
        for m in names:
            v = s["summary"][m]
            rows.append([f"{s['name']} ({len(s['frames'])})", method_label(m, s), *(f"{v[k]:.3f}" for k in bc.METRICS),
                         f"{v['ssc_over_pcl']:.2f}x" if v["ssc_over_pcl"] is not None else "", f"{v['seconds']:.3f}"])
    bc.print_table("Accuracy (mean over frames; s/frame is the median)",
                   ["set (frames)", "method", *(bc.METRIC_NAMES[k] for k in bc.METRICS), "SSC/pcl", "s/frame"], rows,
                   "bds: one horizontal UCM cut per set at the level maximising mean SSC over that set "
                   "(an oracle on the labels); its s/frame = pipeline call + one cut")


def print_objects(sets: list[dict], names) -> None:
    rows = []
    for s in sets:
        for m in names:
            v = s["summary"][m]
            o = v["objects"]
            if o is None:
                rows.append([f"{s['name']} ({len(s['frames'])})", method_label(m, s), f"{v['ssc']:.3f}", *["-"] * 10])
                continue
            rows.append([f"{s['name']} ({o['frames']})", method_label(m, s), f"{v['ssc']:.3f}",
                         *(f"{o[k]:.3f}" for k in ("overlap_f", "boundary_f", "share_75", "overlap_precision",
                                                    "overlap_recall", "boundary_precision", "boundary_recall")),
                         f"{o['n_pred_objects']:.1f}", f"{o['n_gt_objects']:.1f}", f"{o['median_ratio']:.2f}x"])
    bc.print_table("Objects (OSD/OCID protocol: Hungarian matching of object masks; means over frames)",
                   ["set (frames)", "method", "SSC", "Overlap F", "Boundary F", "%75", "Ov P", "Ov R", "Bd P", "Bd R",
                    "pred obj/frame", "gt obj/frame", "median pred/gt"], rows,
                   "objects: scenecut3d its 'object' segments, pcl its clusters (not its planes), other methods every "
                   "label but 0 (bds: every region); ground truth the instances typed 'object'; GT void not scored; "
                   "boundary tolerance ceil(0.003 x diagonal) px; %75 = share of true objects matched at F > 0.75")


def print_object_counts(result: dict, names) -> None:
    frames = [f for f in result["frames"] if any(f[m].get("objects") for m in names)]
    if not frames:
        return
    rows = []
    for f in frames:
        o = {m: f[m].get("objects") for m in names}
        gt_n = next(v["n_gt_objects"] for v in o.values() if v)
        rows.append([f["id"], gt_n, *(f"{v['n_pred_objects']} ({v['overlap_f']:.2f}/{v['boundary_f']:.2f})" if v else "-"
                                      for v in o.values())])
    bc.print_table(f"Per-frame objects, {result['name']} set: predicted objects (Overlap F / Boundary F)",
                   ["frame", "gt objects", *names], rows)


def print_per_frame(result: dict, names) -> None:
    rows = [[f["id"], *(f"{f[m]['ssc']:.3f}" for m in names), f"{f[names[0]]['n_gt']}"] for f in result["frames"]]
    extra = ["scenecut3d segs"] if "scenecut3d" in names else []
    if extra:
        for row, f in zip(rows, result["frames"]):
            row.append(f"{f['scenecut3d']['n_segments']}")
    bc.print_table(f"Per-frame SSC, {result['name']} set", ["frame", *names, "gt regions", *extra], rows)


def print_table_i(s: dict, names) -> None:
    def tick(b):
        return "yes" if b else "no"

    rows = []
    for label, m, flags, paper_ssc, paper_fr in TABLE_I:
        ours = s["summary"].get(m) if m in names else None
        if m == "bds" and ours is not None:
            label = f"{label} ({s['bds_level']:.2f})"
        rows.append([label, *map(tick, flags),
                     f"{100 * ours['ssc']:.2f}" if ours else "-", f"{100 * ours['fr']:.2f}" if ours else "-",
                     f"{paper_ssc:.2f}" if paper_ssc is not None else "-", f"{paper_fr:.2f}" if paper_fr is not None else "-"])
    bc.print_table(f"Table I layout: {s['name']} ({len(s['frames'])} frames)",
                   ["Method", "Use depth", "Learning", "Surface", "Object", "SSC", "F region", "paper SSC", "paper F region"],
                   rows, "SSC and F region in %, means over the frames; 'paper' columns: SceneCut (ICRA 2018) Table I, "
                   "654 NYU test frames (its LCCP and Silberman rows are quoted from their papers); '-' = not run here")


def plot_accuracy(sets: list[dict], names, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    detail = next((s for s in sets if s["name"] == "real" and s["frames"]), None)
    fig, axes = plt.subplots(1, 2, figsize=(14, 4.9), gridspec_kw={"width_ratios": [1, 2.4]})
    width = 0.8 / len(names)
    for i, m in enumerate(names):
        x = np.arange(len(sets)) + (i - (len(names) - 1) / 2) * width
        axes[0].bar(x, [s["summary"][m]["ssc"] for s in sets], width, label=m)
    axes[0].set_xticks(np.arange(len(sets)), [f"{s['name']} ({len(s['frames'])})" for s in sets])
    axes[0].set_ylabel("mean SSC")
    axes[0].set_ylim(0, 1)
    axes[0].set_title("Mean SSC per set")
    handles, legend_labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, legend_labels, loc="upper center", ncol=len(names), frameon=False, fontsize=9)
    if detail:
        for i, m in enumerate(names):
            x = np.arange(len(detail["frames"])) + (i - (len(names) - 1) / 2) * width
            axes[1].bar(x, [f[m]["ssc"] for f in detail["frames"]], width, label=m)
        axes[1].set_xticks(np.arange(len(detail["frames"])), [f["id"] for f in detail["frames"]], rotation=35,
                           ha="right", fontsize=8)
        level = f" (bds level {detail['bds_level']:.2f})" if "bds" in names else ""
        axes[1].set_title(f"Per-frame SSC, real development frames{level}")
    else:
        for i, m in enumerate(names):
            x = np.arange(len(sets)) + (i - (len(names) - 1) / 2) * width
            axes[1].bar(x, [s["summary"][m]["fr"] for s in sets], width, label=m)
        axes[1].set_xticks(np.arange(len(sets)), [f"{s['name']} ({len(s['frames'])})" for s in sets])
        axes[1].set_title("Mean F-region per set")
    axes[1].set_ylim(0, 1)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ------------------------------------------------------------------------------------------------


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dataset", action="append", metavar="SPEC",
                   help="a dataset instead of the defaults (repeatable): synthetic[:SEEDS], nyu:PATH, nyu-crop:PATH, "
                        "index:PATH, folder:PATH, a path to an index.json or a folder")
    p.add_argument("--nyu", metavar="PATH", help="nyu_depth_v2_labeled.mat: the 654 test frames, Table I layout")
    p.add_argument("--nyu-full-frame", action="store_true", help="with --nyu: 640x480 frames instead of the 560x425 crop")
    p.add_argument("--synthetic", type=int, help="default datasets: synthetic frames, seeds 1000..1000+M-1 [20]")
    p.add_argument("--real-index", default=str(bc.DEFAULT_REAL_INDEX),
                   help="default datasets: index.json of the real frames [../shared/data/real/index.json from the repo root]")
    p.add_argument("--real-limit", type=int, help="default datasets: at most this many real frames [all]")
    p.add_argument("--osd-limit", type=int, help="default datasets: at most this many osd_mosd frames, 0 for none [all]")
    p.add_argument("--limit", type=int, help="at most this many frames of every --dataset / --nyu set [all]")
    p.add_argument("--overlays", action=argparse.BooleanOptionalAction, default=None,
                   help="write label overlays [on for the real development frames only]")


def finish_arguments(args) -> None:
    for name, (full, quick) in SETTINGS.items():
        if getattr(args, name, None) is None:
            setattr(args, name, quick if args.quick else full)
    args.synthetic = max(1, args.synthetic)
    if args.quick and args.limit is None and (args.dataset or args.nyu):
        args.limit = 2


def datasets(args) -> list[tuple[str, list, bool]]:
    """(name, items, overlays) of every set to evaluate."""
    from scenecut3d.datasets import NYUDepthV2, read_index
    from scenecut3d.evaluation import load_dataset
    from scenecut3d.synthetic import synthetic_dataset

    if args.nyu:
        nyu = NYUDepthV2(args.nyu, "test", crop=not args.nyu_full_frame)
        name = "NYU test" + ("" if args.nyu_full_frame else " (560x425 crop)")
        return [(name, list(nyu)[:args.limit] if args.limit else list(nyu), bool(args.overlays))]
    if args.dataset:
        out = []
        for spec in args.dataset:
            items = load_dataset(spec, with_gt=True)
            out.append((spec, items[:args.limit] if args.limit else items, bool(args.overlays)))
        return out
    out = [("synthetic", synthetic_dataset(range(1000, 1000 + args.synthetic)), bool(args.overlays))]
    index = Path(args.real_index)
    if index.is_file():
        items = read_index(index, with_gt=True)
        out.append(("real", items[:args.real_limit] if args.real_limit else items, args.overlays is not False))
        mosd = mosd_items(index)
        if mosd and args.osd_limit != 0:
            out.append(("osd_mosd", mosd[:args.osd_limit] if args.osd_limit else mosd, args.overlays is not False))
    else:
        print(f"  real set skipped: no index at {index}")
    return out


def run(args, out: Path) -> list[dict]:
    """The accuracy benchmark with parsed arguments; returns the evaluated sets."""
    runner = Runner(args.methods)
    sets = []
    for name, items, overlays in datasets(args):
        overlay_dir = None
        if overlays:
            overlay_dir = out / "overlays"
            overlay_dir.mkdir(parents=True, exist_ok=True)
        s = run_set(name, items, runner, overlay_dir)
        if s["frames"]:
            s["summary"] = summarise(s, args.methods)
            sets.append(s)
        else:
            print(f"  {name}: no frame with ground truth")
    if sets:
        print_accuracy(sets, args.methods)
        print_objects(sets, args.methods)
        for s in sets:
            if s["name"] == "real":
                print_per_frame(s, args.methods)
            if not s["name"].startswith("synthetic"):
                print_object_counts(s, args.methods)
        if args.nyu:
            print_table_i(sets[0], args.methods)
        plot_accuracy(sets, args.methods, out / "accuracy.png")
        print(f"\nplot: {out / 'accuracy.png'}" + (f"; overlays: {out / 'overlays'}" if (out / "overlays").is_dir() else ""))
    return sets


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Defaults in brackets are the full run's; --quick shrinks those not given explicitly.")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 3 synthetic frames, 1 real, 1 osd_mosd (or 2 of each --dataset)")
    p.add_argument("--methods", default=",".join(ALL_METHODS), help=f"comma-separated methods [{','.join(ALL_METHODS)}]")
    add_arguments(p)
    p.add_argument("--out", default=str(bc.DEFAULT_OUT), help="folder for the JSON, plot and overlays [benchmarks/results/]")
    args = p.parse_args(argv)
    finish_arguments(args)
    args.methods = bc.parse_methods(args.methods, ALL_METHODS)
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = bc.environment()
    bc.print_environment(env)
    try:
        sets = run(args, out)
    except (ValueError, ImportError) as e:  # a dataset that cannot be read
        print(f"error: {e}", file=sys.stderr)
        return 2
    bc.write_json(out / "accuracy.json", {"environment": env, "settings": vars(args), "sets": sets})
    print(f"per-frame results: {out / 'accuracy.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
