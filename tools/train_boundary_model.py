"""Train the learned boundary detector and export it as ONNX.

Generate → train → export, from a fixed seed, on the CPU:

1. ``generate``: domain-randomised frames (``scenecut3d.synthetic.randomized.training_sample``) at
   the pipeline's working resolution, written as ``.npz`` files under ``--data`` by several
   processes (seeds 1 000 000 + i for training, 2 000 000 + i for validation); files already
   there are kept, so an interrupted run resumes.
2. ``train``: the inputs are ``scenecut3d.boundary.onnx.encode_inputs`` of each frame (the
   function the detector runs), a small U-Net (:func:`build_model`) learns the instance borders
   with class-balanced BCE + dice on random crops; the checkpoint with the best boundary ODS F
   on the validation frames is kept.
3. ``export``: that checkpoint as ONNX (opset 17, dynamic H and W, sigmoid output) with the
   ``scenecut3d`` metadata the detector reads (inputs, per-channel mean/std, stride).

    pip install -e '.[train]'
    python tools/train_boundary_model.py                       # the committed recipe (about 30 min on 2 cores)
    python tools/train_boundary_model.py --smoke --out /tmp/m.onnx   # about 10 s
    python tools/train_boundary_model.py --seed 1 --out /tmp/m1.onnx # another seed on the same frames
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "scenecut3d" / "boundary" / "models" / "boundary_rgbd.onnx"
DEFAULT_DATA = Path("/tmp/scenecut3d_boundary_data")
TRAIN_SEED0, VAL_SEED0 = 1_000_000, 2_000_000
INPUTS = "rgb+disparity+valid+normals"
STRIDE = 16
SEED = 0


# ------------------------------------------------------------------------------------------------
# Data


def _write_sample(path: Path, seed: int) -> None:
    from scenecut3d.synthetic.randomized import training_sample

    s = training_sample(seed)
    k = s.intrinsics
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, color=s.color, depth_mm=np.round(s.depth * 1000).astype(np.uint16),
             normals=s.normals.astype(np.float16), instances=s.instances.astype(np.int32),
             intrinsics=np.array([k.width, k.height, k.fx, k.fy, k.cx, k.cy]))
    os.replace(tmp, path)


def _write_range(folder: str, seeds: list[int]) -> None:
    for seed in seeds:
        path = Path(folder) / f"{seed}.npz"
        if not path.exists():
            _write_sample(path, seed)


def _one_thread() -> None:
    import cv2

    cv2.setNumThreads(1)  # one generating process per core


def generate(folder: Path, seed0: int, count: int, workers: int) -> list[Path]:
    """Write the frames of seeds ``seed0 .. seed0 + count - 1`` into ``folder`` (missing ones only)."""
    folder.mkdir(parents=True, exist_ok=True)
    seeds = list(range(seed0, seed0 + count))
    missing = [s for s in seeds if not (folder / f"{s}.npz").exists()]
    if missing and workers == 1:
        _write_range(str(folder), missing)
    elif missing:
        chunks = [missing[i::workers * 8] for i in range(workers * 8)]
        with ProcessPoolExecutor(workers, initializer=_one_thread) as pool:
            list(pool.map(_write_range, [str(folder)] * len(chunks), chunks))
    return [folder / f"{s}.npz" for s in seeds]


def load_sample(path: Path):
    """(inputs (C, H, W) float32, instances (H, W) int32) of one stored frame, encoded as the detector encodes it."""
    from scenecut3d.boundary.onnx import encode_inputs
    from scenecut3d.frame import Frame, Intrinsics

    with np.load(path) as z:
        w, h, fx, fy, cx, cy = z["intrinsics"]
        intrinsics = Intrinsics(int(w), int(h), float(fx), float(fy), float(cx), float(cy))
        frame = Frame.from_arrays(z["color"], z["depth_mm"], intrinsics, depth_scale=1000.0)
        x = encode_inputs(frame, z["normals"].astype(np.float32), INPUTS)
        instances = z["instances"]
    return x.astype(np.float32), instances


# ------------------------------------------------------------------------------------------------
# Model


def build_model(width: tuple[int, ...] = (16, 32, 48, 64), in_channels: int = 8, seed: int = SEED):
    """The boundary network: a U-Net over strides 2, 4, 8, 16 whose stride-2 logits are upsampled bilinearly."""
    import torch
    from torch import nn
    from torch.nn import functional as F

    def conv(cin, cout, stride=1, dilation=1):
        return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, dilation, dilation, bias=False),
                             nn.BatchNorm2d(cout), nn.ReLU(inplace=True))

    class BoundaryNet(nn.Module):
        def __init__(self):
            super().__init__()
            c = width
            self.stem = nn.Sequential(conv(in_channels, c[0], stride=2), conv(c[0], c[0]))
            self.down = nn.ModuleList(
                nn.Sequential(conv(c[i], c[i + 1], stride=2), conv(c[i + 1], c[i + 1], dilation=2 if i == len(c) - 2 else 1))
                for i in range(len(c) - 1))
            self.lateral = nn.ModuleList(nn.Conv2d(c[i + 1], c[i], 1) for i in range(len(c) - 1))
            self.up = nn.ModuleList(conv(c[i], c[i]) for i in range(len(c) - 1))
            self.head = nn.Conv2d(c[0], 1, 1)

        def forward(self, x):
            skips = [self.stem(x)]
            for down in self.down:
                skips.append(down(skips[-1]))
            y = skips.pop()
            for i in reversed(range(len(self.up))):
                skip = skips.pop()
                y = F.interpolate(self.lateral[i](y), size=skip.shape[2:], mode="bilinear", align_corners=False)
                y = self.up[i](y + skip)
            return F.interpolate(self.head(y), size=x.shape[2:], mode="bilinear", align_corners=False)

    torch.manual_seed(seed)
    return BoundaryNet()


# ------------------------------------------------------------------------------------------------
# Training


def channel_statistics(paths, count: int = 200) -> tuple[list[float], list[float]]:
    """Per-channel mean and standard deviation of the encoded inputs over the first ``count`` frames."""
    total, total2, n = 0.0, 0.0, 0
    for path in paths[:count]:
        x = load_sample(path)[0].astype(np.float64)
        x = x.reshape(len(x), -1)
        total = total + x.sum(axis=1)
        total2 = total2 + (x * x).sum(axis=1)
        n += x.shape[1]
    mean = total / n
    std = np.sqrt(np.maximum(total2 / n - mean * mean, 1e-12))
    return [round(float(v), 5) for v in mean], [round(float(max(v, 1e-3)), 5) for v in std]


def _crops(frames, rng, batch: int, crop: tuple[int, int], mirror_shift: float):
    """One training batch: random crops (mirrored left-right half of the time) of random preloaded frames.

    ``frames`` hold normalised inputs; mirroring negates the normals' x, which is ``-x + mirror_shift`` normalised.
    """
    ch, cw = crop
    xs, ts, ks = [], [], []
    for i in rng.choice(len(frames), size=batch):
        x, target, known = frames[i]
        h, w = target.shape
        y0, x0 = rng.integers(0, max(h - ch, 0) + 1), rng.integers(0, max(w - cw, 0) + 1)
        rows, cols = slice(y0, y0 + ch), slice(x0, x0 + cw)
        x, target, known = x[:, rows, cols].astype(np.float32), target[rows, cols], known[rows, cols]
        if target.shape != crop:  # a frame smaller than the crop: padded, the padding not judged
            pad = ((0, ch - target.shape[0]), (0, cw - target.shape[1]))
            x, target, known = np.pad(x, ((0, 0), *pad)), np.pad(target, pad), np.pad(known, pad)
        if rng.random() < 0.5:
            x, target, known = x[:, :, ::-1].copy(), target[:, ::-1], known[:, ::-1]
            x[NORMAL_X] = mirror_shift - x[NORMAL_X]  # a mirrored camera sees mirrored normals
        xs.append(x)
        ts.append(target)
        ks.append(known)
    return np.stack(xs), np.stack(ts)[:, None].astype(np.float32), np.stack(ks)[:, None].astype(np.float32)


NORMAL_X = 5  # channel of the normals' x component in INPUTS


def boundary_loss(logits, target, known):
    """Class-balanced binary cross-entropy (positives and negatives weigh half each) plus dice, over known pixels."""
    import torch
    from torch.nn import functional as F

    positives = (target * known).sum()
    negatives = ((1 - target) * known).sum()
    weight = known * (target * 0.5 / positives.clamp(min=1) + (1 - target) * 0.5 / negatives.clamp(min=1))
    bce = (F.binary_cross_entropy_with_logits(logits, target, reduction="none") * weight).sum()
    p = torch.sigmoid(logits) * known
    dice = 1 - (2 * (p * target).sum() + 1) / (p.sum() + (target * known).sum() + 1)
    return bce + dice


def validation_f(net, samples, mean, std, thresholds: int = 25) -> float:
    """Dataset ODS F of the network's boundary map over ``samples`` (counts summed over frames)."""
    import torch

    from scenecut3d.evaluation import boundary_pr_curve

    matched_p = total_p = matched_r = total_r = 0
    net.eval()
    with torch.no_grad():
        for x, instances in samples:
            h, w = instances.shape
            ph, pw = -h % STRIDE, -w % STRIDE
            xin = np.pad((x - mean) / std, ((0, 0), (0, ph), (0, pw)), mode="reflect")
            p = torch.sigmoid(net(torch.from_numpy(xin[None].astype(np.float32))))[0, 0, :h, :w].numpy()
            curve = boundary_pr_curve(p, instances, thresholds=thresholds)
            matched_p, total_p = matched_p + curve.n_pred_matched, total_p + curve.n_pred
            matched_r, total_r = matched_r + curve.n_gt_matched, total_r + curve.n_gt
    net.train()
    precision = matched_p / np.maximum(total_p, 1)
    recall = matched_r / np.maximum(total_r, 1)
    f = 2 * precision * recall / np.maximum(precision + recall, 1e-12)
    return float(f.max())


def train(train_paths, val_paths, *, steps: int, batch: int, crop: tuple[int, int], width, lr: float,
          eval_every: int, seed: int = SEED, log=print):
    """Train from ``seed`` (the initial weights and the crops); returns (best network, mean, std, history)."""
    import copy

    import torch

    from scenecut3d.synthetic.randomized import border_target

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    start = time.time()
    mean, std = channel_statistics(train_paths)
    mean_a, std_a = np.array(mean, np.float32)[:, None, None], np.array(std, np.float32)[:, None, None]
    frames = []
    for path in train_paths:
        x, instances = load_sample(path)
        frames.append((((x - mean_a) / std_a).astype(np.float16), border_target(instances), instances > 0))
    mirror_shift = -2 * mean[NORMAL_X] / std[NORMAL_X]
    log(f"encoded {len(frames)} training frames ({time.time() - start:.0f} s)")
    val = [load_sample(path) for path in val_paths]
    net = build_model(width, in_channels=len(mean), seed=seed)
    optimizer = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=lr, total_steps=steps, pct_start=0.05)
    best, best_f, history = None, -1.0, []
    start, running = time.time(), 0.0
    for step in range(1, steps + 1):
        x, target, known = (torch.from_numpy(a) for a in _crops(frames, rng, batch, crop, mirror_shift))
        loss = boundary_loss(net(x), target, known)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        schedule.step()
        running += float(loss.detach())
        if step % eval_every == 0 or step == steps:
            f = validation_f(net, val, mean_a, std_a)
            history.append({"step": step, "loss": running / eval_every, "val_f": f, "seconds": time.time() - start})
            log(f"step {step}/{steps}  loss {running / eval_every:.4f}  val ODS F {f:.4f}  {time.time() - start:.0f} s")
            running = 0.0
            if f > best_f:
                best, best_f = copy.deepcopy(net), f
    return best.eval(), mean, std, history


# ------------------------------------------------------------------------------------------------
# Export


#: The libraries the frames and the training depend on (textures decoded and resized by OpenCV from
#: scikit-image's images, depth filtered by SciPy, the network by PyTorch): another release of any of them
#: gives other frames or weights, so the model's note names the ones it was made with.
LIBRARIES = ("numpy", "opencv-python-headless", "opencv-python", "scikit-image", "scipy", "torch", "onnx")


def environment() -> str:
    """``name version`` of each of :data:`LIBRARIES` that is installed, with Python's and the machine's."""
    import platform
    from importlib import metadata

    found = []
    for name in LIBRARIES:
        try:
            found.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            continue
    return ", ".join([f"Python {platform.python_version()}", *found, platform.machine()])


def export(net, mean, std, out: Path, note: str) -> None:
    """Write the network (sigmoid output) as ONNX with the detector's metadata."""
    import onnx
    import torch

    from scenecut3d.boundary.onnx import METADATA_KEY

    out.parent.mkdir(parents=True, exist_ok=True)
    model = torch.nn.Sequential(net, torch.nn.Sigmoid()).eval()
    tmp = out.with_suffix(".tmp.onnx")
    torch.onnx.export(model, torch.zeros(1, len(mean), 64, 64), tmp, input_names=["input"], output_names=["boundary"],
                      dynamic_axes={"input": {2: "height", 3: "width"}, "boundary": {2: "height", 3: "width"}},
                      opset_version=17, dynamo=False)
    proto = onnx.load(tmp)
    # Measured after training (benchmarks/boundary.py, README): fused with the depth/normal cues at 0.5 it beats
    # the hand-crafted detector on SSC and on the share of plane pixels labelled planes (alone: SSC only);
    # objectness_scale 0.02 is its crisp map's calibration of Eq. 7 (a sweep on generated scenes).
    meta = {"inputs": INPUTS, "mean": mean, "std": std, "stride": STRIDE, "logits": False, "fusion_weight": 0.5,
            "objectness_scale": 0.02}
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps(meta)
    proto.doc_string = note
    onnx.checker.check_model(proto)
    onnx.save(proto, out)
    tmp.unlink()


# ------------------------------------------------------------------------------------------------


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="folder of the generated frames (kept between runs)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--train-frames", type=int, default=3000)
    parser.add_argument("--val-frames", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2, help="generating processes")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--eval-every", type=int, default=250)
    parser.add_argument("--seed", type=int, default=SEED,
                        help="the initial weights' and the crops' seed [%(default)s]; the frames are the same for "
                             "every seed. Compare training recipes over several seeds: the seed alone moves the real "
                             "frames' Overlap F by about 0.03, and so do other releases of the libraries the model's "
                             "note names (benchmarks/README)")
    parser.add_argument("--smoke", action="store_true", help="a tiny configuration that runs in seconds")
    args = parser.parse_args(argv)
    width, crop, lr = (16, 32, 48, 64), (160, 224), 3e-3
    if args.smoke:
        args.train_frames, args.val_frames, args.steps, args.batch, args.eval_every = 2, 1, 2, 2, 2
        width, crop = (4, 4, 4, 4), (64, 64)
    import torch

    torch.set_num_threads(2)
    t0 = time.time()
    train_paths = generate(args.data / "train", TRAIN_SEED0, args.train_frames, args.workers)
    val_paths = generate(args.data / "val", VAL_SEED0, args.val_frames, args.workers)
    print(f"data: {len(train_paths)} training + {len(val_paths)} validation frames in {args.data} ({time.time() - t0:.0f} s)")
    t1 = time.time()
    net, mean, std, history = train(train_paths, val_paths, steps=args.steps, batch=args.batch, crop=crop, width=width,
                                    lr=lr, eval_every=args.eval_every, seed=args.seed)
    best = max(history, key=lambda h: h["val_f"])
    params = sum(p.numel() for p in net.parameters())
    print(f"trained in {time.time() - t1:.0f} s; {params} parameters; best validation ODS F {best['val_f']:.4f} at step {best['step']}")
    note = (f"scenecut3d boundary model: tools/train_boundary_model.py (seed {args.seed}, {args.train_frames} frames, "
            f"{args.steps} steps of {args.batch}), validation ODS F {best['val_f']:.4f} at step {best['step']}; "
            f"made with {environment()}")
    export(net, mean, std, args.out, note)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    sys.exit(main())
