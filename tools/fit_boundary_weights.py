"""Fit the weights of the default boundary detector on the project's synthetic scenes.

Class-balanced logistic regression of "this pixel touches an instance border" on the detector's
cue features (``scenecut3d.boundary.geometric.cue_features``), on generated 640×480 scenes at
the pipeline's working resolution (``SceneCutConfig.working_max_pixels``); a second fit on the
depth and normal cues alone gives the "discontinuity" model that learned colour maps are fused with.
Writes ``scenecut3d/boundary/geometric_weights.json`` and prints the fit on held-out scenes.

    python tools/fit_boundary_weights.py                 # the committed weights
    python tools/fit_boundary_weights.py --train 4 --test 2 --out /tmp/w.json   # a quick check
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from scenecut3d import SceneCutConfig
from scenecut3d.boundary.geometric import CUE_NAMES, GEOMETRIC_CUE_NAMES, boundary_cues, cue_features
from scenecut3d.synthetic.randomized import border_target
from scenecut3d.synthetic import generate_scene
from scenecut3d.geometry import estimate_normals
from scenecut3d.frame import reduction_factor

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "scenecut3d" / "boundary" / "geometric_weights.json"


def scene_samples(seed: int, rng: np.random.Generator, negatives_per_positive: int = 3):
    """Cue features and border targets of one scene, at the pipeline's working resolution."""
    scene = generate_scene(seed)
    frame = scene.frame()
    config = SceneCutConfig()
    factor = reduction_factor(frame.shape, config.working_max_pixels)
    work = frame.reduced(factor)
    normals, _ = estimate_normals(work, max_depth_change_factor=config.max_depth_change_factor,
                                  smoothing_size=config.normal_smoothing_size)
    features = cue_features(boundary_cues(work, normals)).reshape(-1, len(CUE_NAMES))
    instances = scene.instances[::factor, ::factor]
    target = border_target(instances).ravel()
    known = (instances > 0).ravel()
    positive = np.flatnonzero(target)
    negative = np.flatnonzero(~target & known)
    negative = rng.choice(negative, size=min(len(negative), negatives_per_positive * len(positive)), replace=False)
    index = np.concatenate([positive, negative])
    return features[index], target[index]


def fit(x: np.ndarray, y: np.ndarray, l2: float = 1e-3):
    weight = np.where(y, 0.5 / y.sum(), 0.5 / (~y).sum())

    def loss(params):
        w, b = params[:-1], params[-1]
        z = x @ w + b
        # Balanced binary cross-entropy, log(1 + e^z) computed stably.
        value = (weight * (np.logaddexp(0, z) - y * z)).sum() + l2 * (w @ w)
        p = 1 / (1 + np.exp(-z))
        grad_z = weight * (p - y)
        return value, np.append(x.T @ grad_z + 2 * l2 * w, grad_z.sum())

    result = minimize(loss, np.zeros(x.shape[1] + 1), jac=True, method="L-BFGS-B")
    return result.x[:-1], result.x[-1]


def balanced_accuracy(x, y, w, b):
    predicted = x @ w + b > 0
    return 0.5 * (predicted[y].mean() + (~predicted[~y]).mean())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--train", type=int, default=24, help="training scenes (seeds 1000..)")
    parser.add_argument("--test", type=int, default=8, help="held-out scenes (seeds 5000..)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    train = [scene_samples(1000 + i, rng) for i in range(args.train)]
    test = [scene_samples(5000 + i, rng) for i in range(args.test)]
    x, y = np.concatenate([t[0] for t in train]), np.concatenate([t[1] for t in train])
    xt, yt = np.concatenate([t[0] for t in test]), np.concatenate([t[1] for t in test])
    models = {}
    for model, names in (("full", CUE_NAMES), ("discontinuity", GEOMETRIC_CUE_NAMES)):
        columns = [CUE_NAMES.index(name) for name in names]
        w, b = fit(x[:, columns], y)
        print(f"{model}: {len(y)} training pixels; balanced accuracy train {balanced_accuracy(x[:, columns], y, w, b):.3f}, "
              f"held-out {balanced_accuracy(xt[:, columns], yt, w, b):.3f}")
        for name, value in zip(names, w):
            print(f"  {name:14s} {value:+.3f}")
        print(f"  {'bias':14s} {b:+.3f}")
        models[model] = {"features": list(names), "weights": [round(float(v), 5) for v in w], "bias": round(float(b), 5)}
    args.out.write_text(json.dumps(models["full"] | {
        "discontinuity": models["discontinuity"],
        "note": f"fitted by tools/fit_boundary_weights.py --train {args.train} --test {args.test} "
                "(class-balanced logistic regression on synthetic scenes)",
    }, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    sys.exit(main())
