"""Evaluate a predictive model (or the CVAE) on a dataset: PSNR and SSIM of its prior rollouts.

    python -m policies.eval_prediction --ckpt predictive --data runs/data/random_test --out runs/eval/predictive.json

``--ckpt`` takes a path, a shipped name (``predictive``, ``cvae``), or ``copy``: the trivial baseline
that predicts every frame to equal I_0 ("nothing moves"). The JSON holds the mean and the
standard error (and a bootstrap 95% interval, ``ci95``) over test examples of: the last frame (``psnr_last``,
``ssim_last``), the average over the predicted frames I_1..I_T (``psnr_seq``, ``ssim_seq``), the mean of each predicted
frame (``per_frame``) and per stage (``per_stage``: approach,
grasp, move, release, each over the frames of that stage). Every example is rolled out
``--samples`` times with z from the learned prior (``--z-mean``: z at the prior's mean instead); metrics
average over the samples. The CVAE
predicts only the last frame, so its sequence and per-stage entries are null. LPIPS is not computed:
it needs pretrained network weights, which cannot be downloaded here. Prediction strips (initial
frame, ground-truth frames, predicted frames) are written as PNG next to the JSON.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass

import numpy as np
import torch
import tyro

from hl_tasks.decomposer import STAGES
from policies.predictive.checkpoint import load_model
from policies.predictive.metrics import psnr, ssim


@dataclass
class Args:
    ckpt: str
    """checkpoint path or shipped name (predictive, cvae)"""
    data: list[str]
    """dataset folders"""
    out: str
    """output JSON file"""
    samples: int = 1
    """rollouts per example"""
    z_mean: bool = False
    """z = the prior's mean (no noise; then one rollout per example suffices) instead of a draw from the prior"""
    max_examples: int = 0
    """0: every usable episode"""
    strips: int = 4
    """prediction strips to write"""
    seed: int = 0
    batch_size: int = 16
    split: str = "test"
    """test: the held-out test episodes (index % 10 == 0); val: the validation episodes (index % 10 == 5);
    all: every usable episode (for a dataset collected only for testing)"""


def _mean_se(x: list[float]) -> dict:
    a = np.asarray(x, dtype=np.float64)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return dict(mean=None, se=None, n=0, ci95=None)
    from policies.stats import bootstrap_mean

    se = float(a.std(ddof=1) / np.sqrt(a.size)) if a.size > 1 else 0.0
    return dict(mean=float(a.mean()), se=se, n=int(a.size), ci95=list(bootstrap_mean(a)))


class CopyFirstFrame:
    """The no-model baseline: I_t = I_0 for every t."""

    kind = "copy"
    cfg = None

    def rollout(self, frame0, s0, a_low, generator=None, **_):
        return frame0[:, None].expand(-1, a_low.shape[1] + 1, -1, -1, -1)


def evaluate(args: Args) -> dict:
    from demos.torch_dataset import KeyframeDataset
    from policies.predictive.batches import batch_of, predict

    model, ck = (CopyFirstFrame(), {}) if args.ckpt == "copy" else load_model(args.ckpt)
    ds = KeyframeDataset(args.data)
    if args.split in ("val", "test"):
        from policies.predictive.batches import split_indices

        ids = split_indices(ds)[1 if args.split == "val" else 2]
    elif args.split == "all":
        ids = list(range(len(ds)))
    else:
        raise SystemExit(f"error: --split must be 'test', 'val' or 'all', got {args.split!r}")
    if not ids:
        raise SystemExit(f"error: the {args.split} split of {args.data} is empty")
    ids = ids[: args.max_examples or None]
    g = torch.Generator().manual_seed(args.seed)
    per = dict(psnr_last=[], ssim_last=[], psnr_seq=[], ssim_seq=[])
    frames = dict(psnr=[], ssim=[])  # (B, T) blocks: the metrics of each predicted frame
    stage_vals = {s: dict(psnr=[], ssim=[]) for s in STAGES}
    strips = []
    for k in range(0, len(ids), args.batch_size):
        b = batch_of(ds, ids[k : k + args.batch_size])
        gt = b["frames"]
        acc = None
        for _ in range(args.samples):
            pred = predict(model, b, g, z_mean=args.z_mean)
            if pred.shape[1] == gt.shape[1]:
                p = psnr(pred[:, 1:], gt[:, 1:])  # (B, T)
                s = ssim(pred[:, 1:], gt[:, 1:])
            else:
                p = psnr(pred[:, -1], gt[:, -1])[:, None]
                s = ssim(pred[:, -1], gt[:, -1])[:, None]
            acc = (p, s) if acc is None else (acc[0] + p, acc[1] + s)
        p, s = acc[0] / args.samples, acc[1] / args.samples
        per["psnr_last"] += p[:, -1].tolist()
        per["ssim_last"] += s[:, -1].tolist()
        if p.shape[1] > 1:
            frames["psnr"].append(p)
            frames["ssim"].append(s)
            per["psnr_seq"] += p.mean(1).tolist()
            per["ssim_seq"] += s.mean(1).tolist()
            fs = b["frame_stage"][:, 1:]
            for si, name in enumerate(STAGES):
                m = (fs == si).float()
                n = m.sum(1)
                ok = n > 0
                stage_vals[name]["psnr"] += ((p * m).sum(1)[ok] / n[ok]).tolist()
                stage_vals[name]["ssim"] += ((s * m).sum(1)[ok] / n[ok]).tolist()
        if len(strips) < args.strips:
            for i in range(min(args.strips - len(strips), gt.shape[0])):
                strips.append((gt[i], pred[i]))
    res = dict(
        ckpt=args.ckpt,
        kind=model.kind,
        config=model.cfg.to_dict() if model.cfg else None,
        step=int(ck.get("step", 0)),
        data=args.data,
        examples=len(ids),
        split=args.split,
        samples=args.samples,
        seed=args.seed,
        z="prior mean" if args.z_mean else "prior sample",
        psnr_last=_mean_se(per["psnr_last"]),
        ssim_last=_mean_se(per["ssim_last"]),
        psnr_seq=_mean_se(per["psnr_seq"]) if per["psnr_seq"] else None,
        ssim_seq=_mean_se(per["ssim_seq"]) if per["ssim_seq"] else None,
        per_stage={n: dict(psnr=_mean_se(v["psnr"]), ssim=_mean_se(v["ssim"])) for n, v in stage_vals.items()}
        if per["psnr_seq"]
        else None,
        per_frame={k: [float(v) for v in torch.cat(frames[k]).mean(0)] for k in ("psnr", "ssim")} if frames["psnr"] else None,
        lpips=None,
        lpips_note="not computed: LPIPS needs pretrained AlexNet/VGG weights, which cannot be downloaded on this machine",
    )
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(res, f, indent=2)
    _write_strips(strips, os.path.splitext(args.out)[0] + "_strips.png")
    return res


def _write_strips(strips, path: str) -> None:
    import imageio.v2 as imageio

    if not strips:
        return
    rows = []
    for gt, pred in strips:
        g = (gt.permute(0, 2, 3, 1).numpy() * 255).astype(np.uint8)
        p = (pred.permute(0, 2, 3, 1).numpy() * 255).astype(np.uint8)
        top = np.concatenate(list(g), axis=1)
        bottom = np.concatenate([np.full_like(g[0], 255)] * (len(g) - len(p)) + list(p), axis=1)
        rows += [top, bottom, np.full((2, top.shape[1], 3), 255, np.uint8)]
    imageio.imwrite(path, np.concatenate(rows, axis=0))


def main(args: Args) -> int:
    r = evaluate(args)
    print(json.dumps({k: r[k] for k in ("examples", "psnr_last", "ssim_last", "psnr_seq", "ssim_seq")}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
