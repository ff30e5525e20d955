"""Train the GQ-CNN on a generated grasp dataset (``python -m policies.gqcnn.generate``) with the shared loop;
report held-out classification accuracy.

    python -m policies.gqcnn.train --data runs/grasps/main --out runs/gqcnn/main --steps 6000
    python -m policies.gqcnn.train --data runs/grasps/main --out runs/gqcnn/main --steps 6000 --auto-resume

Split by scene (all grasps of a scene on one side, ``policies.train.seeds``): test = scene % 10 == 0,
validation = scene % 10 == 5 (its accuracy chooses ``best.pt``), training = the rest. The input statistics
(depth-crop and gripper-depth mean and standard deviation) come from the training split and are saved in the
checkpoint. Augmentation: the crop turned by a half turn and/or mirrored across the grasp axis (a parallel-jaw
grasp is unchanged by both) and Gaussian depth noise. ``OUT/result.json`` holds the test accuracy of ``best.pt``
with its precision and recall.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
import tyro

from policies.gqcnn.network import GQCNN, PRESETS, load_model
from policies.train import TrainArgs
from policies.train.seeds import data_entry, merge_entries, split_of
from policies.train_cli import fit_selected, run_cli


@dataclass
class Args(TrainArgs):
    preset: str = "dexnet"
    """network size: dexnet (the published widths) or tiny (tests)"""
    steps: int = 6000
    batch_size: int = 64
    lr: float = 3e-4
    weight_decay: float = 5e-4
    """L2 on the weights, as Dex-Net's 0.0005"""
    eval_every: int = 500
    depth_noise: float = 0.001
    """standard deviation (m) of the Gaussian noise added to training crops"""


def augment(crops: torch.Tensor, gen: torch.Generator, noise: float) -> torch.Tensor:
    n = len(crops)
    turn = torch.rand(n, generator=gen) < 0.5
    mirror = torch.rand(n, generator=gen) < 0.5
    x = crops.clone()
    x[turn] = torch.flip(x[turn], dims=(-1, -2))
    x[mirror] = torch.flip(x[mirror], dims=(-2,))
    if noise > 0:
        x = x + noise * torch.randn(x.shape, generator=gen)
    return x


@torch.no_grad()
def evaluate_split(model: GQCNN, crops: torch.Tensor, depth: torch.Tensor, labels: torch.Tensor) -> dict:
    q = model.quality(crops, depth).cpu()
    pred = q >= 0.5
    y = labels.bool().cpu()
    tp = int((pred & y).sum())
    fp = int((pred & ~y).sum())
    fn = int((~pred & y).sum())
    tn = int((~pred & ~y).sum())
    n = max(1, len(y))
    loss = float(F.binary_cross_entropy(q.clamp(1e-6, 1 - 1e-6), y.float())) if len(y) else 0.0
    return dict(
        accuracy=(tp + tn) / n,
        precision=tp / max(1, tp + fp),
        recall=tp / max(1, tp + fn),
        balanced_accuracy=0.5 * (tp / max(1, tp + fn) + tn / max(1, tn + fp)),
        loss=loss,
        n=len(y),
        positive_rate=float(y.float().mean()) if len(y) else 0.0,
    )


class GQCNNFamily:
    name = "gqcnn"
    select_metric = "accuracy"
    select_mode = "max"

    def __init__(self, args: Args):
        from policies.gqcnn.scenes import load_dataset

        if args.preset not in PRESETS:
            raise SystemExit(f"error: unknown preset {args.preset!r}; choose from {sorted(PRESETS)}")
        if len(args.data) != 1:
            raise SystemExit(f"error: --data takes one grasp dataset folder (got {len(args.data)})")
        self.args = args
        data = load_dataset(args.data[0])
        split = np.array([split_of(s) for s in data["scene"]])
        self.crops = torch.as_tensor(data["crops"], dtype=torch.float32)
        self.depth = torch.as_tensor(data["gripper_depth"], dtype=torch.float32)
        self.labels = torch.as_tensor(data["labels"].astype(np.int64))
        self.idx = {k: torch.as_tensor(np.nonzero(split == k)[0]) for k in ("train", "val", "test")}
        if len(self.idx["train"]) == 0:
            raise SystemExit(f"error: {args.data[0]}: no training grasps (every scene is in the validation or test split)")
        scenes = {}
        for env, seed in zip(data["env_id"], data["seed"]):
            scenes.setdefault(str(env), set()).add(int(seed))
        self.entries = merge_entries([data_entry(args.data[0], env, sorted(seeds)) for env, seeds in scenes.items()])

    policy_name = "gqcnn"
    """the registered policy that runs this family's checkpoints (``--select-by rollouts --select-env TASK``)"""
    select_eval_kwargs = dict(max_steps=1)
    """one pick-and-place an episode, as in the picking study"""

    def sub(self, k: str):
        i = self.idx[k]
        return self.crops[i], self.depth[i], self.labels[i]

    def result_extras(self) -> dict:
        """The held-out numbers of ``best.pt`` (the loop has written it)."""
        best, _ = load_model(os.path.join(self.args.out, "best.pt"))
        test = evaluate_split(best, *self.sub("test")) if len(self.idx["test"]) else {}
        return dict(
            train_grasps=len(self.idx["train"]), val_grasps=len(self.idx["val"]), test_grasps=len(self.idx["test"]), test=test
        )

    def build_model(self) -> GQCNN:
        tr = self.idx["train"]
        model = GQCNN(PRESETS[self.args.preset])
        c, d = self.crops[tr], self.depth[tr]
        model.set_normalization(float(c.mean()), float(c.std()), float(d.mean()), float(d.std().clamp_min(1e-4)))
        return model

    def batch(self, step: int, gen: torch.Generator, rng: np.random.Generator) -> dict:
        tr = self.idx["train"]
        b = tr[torch.randint(len(tr), (self.args.batch_size,), generator=gen)]
        return dict(x=augment(self.crops[b], gen, self.args.depth_noise), d=self.depth[b], y=self.labels[b])

    def loss(self, model: GQCNN, b: dict):
        loss = F.cross_entropy(model(b["x"], b["d"]), b["y"])
        return loss, {}

    def validate(self, model: GQCNN, device: torch.device) -> dict:
        if len(self.idx["val"]) == 0:
            return {}
        c, d, y = self.sub("val")
        return evaluate_split(model, c.to(device), d.to(device), y)

    def data_card(self) -> list[dict]:
        return self.entries


def train(args: Args) -> dict:
    return fit_selected(GQCNNFamily(args), args)


def main(args: Args) -> int:
    return run_cli(train, args, ("steps", "train_grasps", "test_grasps", "test", "params", "best_step"))


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
