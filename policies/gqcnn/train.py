"""Train the GQ-CNN on a generated grasp dataset; report held-out classification accuracy.

    python -m policies.gqcnn.train --data runs/grasps/main --out runs/gqcnn/main --steps 6000
    python -m policies.gqcnn.train --data runs/grasps/main --out runs/gqcnn/main --steps 6000 --auto-resume

Split by scene (all grasps of a scene on one side): test = scene % 10 == 0, validation = scene % 10 == 5,
training = the rest. The input statistics (depth-crop and gripper-depth mean and standard deviation)
come from the training split and are saved in the checkpoint. Augmentation: the crop turned by a
half turn and/or mirrored across the grasp axis (a parallel-jaw grasp is unchanged by both) and
Gaussian depth noise. Writes ``OUT/last.pt`` (with the optimizer, for ``--auto-resume``),
``OUT/best.pt`` (best validation accuracy), ``OUT/metrics.jsonl`` and ``OUT/result.json``
(test accuracy of ``best.pt``, with its precision and recall).
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
import tyro

from policies.gqcnn.network import GQCNN, PRESETS, load_model, save_checkpoint


@dataclass
class Args:
    data: str
    """grasp dataset folder (python -m policies.gqcnn.generate)"""
    out: str
    preset: str = "dexnet"
    """network size: dexnet (the published widths) or tiny (tests)"""
    steps: int = 6000
    batch_size: int = 64
    lr: float = 3e-4
    weight_decay: float = 5e-4
    """L2 on the weights, as Dex-Net's 0.0005"""
    depth_noise: float = 0.001
    """standard deviation (m) of the Gaussian noise added to training crops"""
    eval_every: int = 500
    seed: int = 0
    threads: int = 1
    auto_resume: bool = False
    quiet: bool = False


def split_of(scene: np.ndarray) -> np.ndarray:
    """0 train, 1 validation, 2 test, by scene index."""
    s = np.asarray(scene) % 10
    return np.where(s == 0, 2, np.where(s == 5, 1, 0))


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
    model.eval()
    q = model.quality(crops, depth)
    pred = q >= 0.5
    y = labels.bool()
    tp = int((pred & y).sum())
    fp = int((pred & ~y).sum())
    fn = int((~pred & y).sum())
    tn = int((~pred & ~y).sum())
    n = max(1, len(y))
    loss = float(F.binary_cross_entropy(q.clamp(1e-6, 1 - 1e-6), y.float())) if len(y) else 0.0
    return dict(accuracy=(tp + tn) / n, precision=tp / max(1, tp + fp), recall=tp / max(1, tp + fn),
                balanced_accuracy=0.5 * (tp / max(1, tp + fn) + tn / max(1, tn + fp)), loss=loss, n=len(y),
                positive_rate=float(y.float().mean()) if len(y) else 0.0)


def train(args: Args) -> dict:
    from tqdm import tqdm

    from policies.gqcnn.generate import load_dataset

    torch.set_num_threads(args.threads)
    if args.preset not in PRESETS:
        raise SystemExit(f"error: unknown preset {args.preset!r}; choose from {sorted(PRESETS)}")
    data = load_dataset(args.data)
    split = split_of(data["scene"])
    crops = torch.as_tensor(data["crops"], dtype=torch.float32)
    depth = torch.as_tensor(data["gripper_depth"], dtype=torch.float32)
    labels = torch.as_tensor(data["labels"].astype(np.int64))
    idx = {k: torch.as_tensor(np.nonzero(split == i)[0]) for i, k in enumerate(("train", "val", "test"))}
    if len(idx["train"]) == 0:
        raise SystemExit(f"error: {args.data}: no training grasps (every scene is in the validation or test split)")
    os.makedirs(args.out, exist_ok=True)
    tr = idx["train"]
    model = GQCNN(PRESETS[args.preset])
    model.set_normalization(float(crops[tr].mean()), float(crops[tr].std()), float(depth[tr].mean()), float(depth[tr].std().clamp_min(1e-4)))
    opt = torch.optim.Adam(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    step, best_acc = 0, -1.0
    last = os.path.join(args.out, "last.pt")
    if args.auto_resume and os.path.exists(last):
        m, d = load_model(last)
        model.load_state_dict(m.state_dict())
        opt.load_state_dict(d["optimizer"])
        step, best_acc = int(d["step"]), float(d["extra"].get("best_val_accuracy", -1.0))
    gen = torch.Generator().manual_seed(args.seed + step)
    metrics_path = os.path.join(args.out, "metrics.jsonl")
    sub = lambda k: (crops[idx[k]], depth[idx[k]], labels[idx[k]])  # noqa: E731
    bar = tqdm(total=args.steps, initial=step, desc="GQ-CNN", disable=args.quiet, dynamic_ncols=True)
    t0, steps0 = time.perf_counter(), step
    ema = None
    while step < args.steps:
        model.train()
        b = tr[torch.randint(len(tr), (args.batch_size,), generator=gen)]
        x = augment(crops[b], gen, args.depth_noise)
        loss = F.cross_entropy(model(x, depth[b]), labels[b])
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        ema = float(loss) if ema is None else 0.98 * ema + 0.02 * float(loss)
        bar.update(1)
        bar.set_postfix(loss=f"{ema:.3f}")
        if step % args.eval_every == 0 or step == args.steps:
            val = evaluate_split(model, *sub("val")) if len(idx["val"]) else {}
            rec = dict(step=step, train_loss=ema, val=val, seconds=time.perf_counter() - t0)
            with open(metrics_path, "a") as f:
                f.write(json.dumps(rec) + "\n")
            acc = val.get("accuracy", -ema)
            if acc > best_acc:
                best_acc = acc
                save_checkpoint(os.path.join(args.out, "best.pt"), model, step=step, extra=dict(val=val))
            save_checkpoint(last, model, opt, step, extra=dict(best_val_accuracy=best_acc, args=asdict(args)))
    bar.close()
    best, _ = load_model(os.path.join(args.out, "best.pt"))
    res = dict(args=asdict(args), steps=step, train_grasps=len(tr), val_grasps=len(idx["val"]), test_grasps=len(idx["test"]),
               test=evaluate_split(best, *sub("test")) if len(idx["test"]) else {}, best_val_accuracy=best_acc,
               params=sum(p.numel() for p in model.parameters()),
               steps_per_second_this_run=(step - steps0) / max(1e-9, time.perf_counter() - t0))
    from demos.writer import write_json_atomic

    write_json_atomic(os.path.join(args.out, "result.json"), res)
    return res


def main(args: Args) -> int:
    res = train(args)
    print(json.dumps({k: res[k] for k in ("steps", "train_grasps", "test_grasps", "test", "params")}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
