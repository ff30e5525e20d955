"""Train the action-conditioned video predictor (``--model svg``) or the CVAE baseline (``--model cvae``).

    python -m policies.train_predictive --data runs/data/random800 --out runs/train/predictive [--config small]
    python -m policies.train_predictive --data runs/data/babbling400 --out runs/train/babbling
    python -m policies.train_predictive --data runs/data/random800 --out runs/train/finetune --init runs/train/babbling/last.pt
    python -m policies.train_predictive --data runs/data/random800 --out runs/train/lastw --init predictive --last-weight 10
    python -m policies.train_predictive --data runs/data/random800 --out runs/train/cvae --model cvae
    python -m policies.train_predictive --data runs/data/random800 --out runs/train/transport --init predictive --transport True
    python -m policies.train_predictive --data runs/data/random800 --out runs/train/cvae_flips --model cvae --flips lr+ud
    python -m policies.train_predictive ... --resume    # continue from OUT/last.pt

Every ``--val-every`` steps: validation PSNR/SSIM of prior rollouts (last frame, and the sequence
average for the predictor) on the validation episodes (index % 10 == 5; index % 10 == 0 is the test split, see ``split_indices``), a row in ``OUT/log.csv``,
``OUT/last.pt`` (state_dict + config + optimizer + step) and ``OUT/loss.png``.
"""

from __future__ import annotations

import csv
import os
import sys
import time
from dataclasses import asdict, dataclass, replace
from typing import Literal

import numpy as np
import torch
import tyro

from policies.predictive.checkpoint import load_checkpoint, save_checkpoint
from policies.predictive.augment import flip_batch
from policies.predictive.config import PRESETS, PredictiveConfig
from policies.predictive.cvae import CVAE
from policies.predictive.metrics import psnr, ssim
from policies.predictive.model import SVGPredictor
from policies.predictive.networks import CompositingDecoder


@dataclass
class Args:
    data: list[str]
    """dataset folders (hl-tasks format)"""
    out: str
    """output folder (checkpoints, log.csv, loss.png)"""
    model: Literal["svg", "cvae"] = "svg"
    config: Literal["tiny", "small", "full"] = "small"
    steps: int = 3000
    """total optimisation steps"""
    batch_size: int | None = None
    lr: float | None = None
    last_weight: float | None = None
    """weight of the last frame's error in the predictor's loss (default: the config's, 1)"""
    self_feed: bool | None = None
    """train the predictor on its own previous predictions, as it rolls out at test time (default: the
    config's, off: teacher forcing)"""
    change_weight: float | None = None
    """extra loss weight of the target pixels that differ from I_0 (``PredictiveConfig.change_weight``;
    default: the config's, 0)"""
    transport: bool | None = None
    """give the decoder I_0 moved with the grasp as a third source (``PredictiveConfig.transport``; default:
    the config's, off). With ``--init`` of a model without it, the model is grown (``grow_state_dict``)"""
    transport_mask: bool | None = None
    """with the transport source: move only the transported pixels that do not look like the table
    (``PredictiveConfig.transport_mask``; default: the config's, off). ``--init`` of a model without it is allowed
    (no parameters change)"""
    flips: Literal["none", "lr", "lr+ud"] = "none"
    """mirror augmentation (``policies.predictive.augment``): each example flipped left-right (and, for the
    CVAE only, up-down) with probability 1/2, its actions mirrored with it"""
    seed: int = 0
    resume: bool = False
    """continue from OUT/last.pt (an error when there is none)"""
    auto_resume: bool = False
    """continue from OUT/last.pt when it exists, else start (for restartable background jobs)"""
    grasp_cond: bool | None = None
    """condition the predictor on the grasp's poses too (``PredictiveConfig.grasp_cond``; default: the config's,
    off). ``--init`` of a model without it grows it (``SVGPredictor.grow_grasp_cond``: the new inputs start at zero)"""
    direct_path: bool | None = None
    """add the CVAE's fuse network over [Enc(I_0), z_t, c_{t-1}] to the predictor's output (``PredictiveConfig.direct_path``;
    default: the config's, off). ``--init`` of a model without it grows it (``SVGPredictor.grow_direct_path``: the new
    network's output starts at zero)"""
    init: str | None = None
    """checkpoint whose weights start the training (fine-tuning)"""
    val_every: int = 250
    val_examples: int = 64
    threads: int = 2
    quiet: bool = False


TEST_RESIDUE, VAL_RESIDUE = 0, 5


def split_indices(ds) -> tuple[list[int], list[int], list[int]]:
    """Training, validation and test positions in ``ds``, by episode index modulo 10.

    Episodes with index % 10 == 0 are the held-out test split (never trained on, never used to choose
    anything); index % 10 == 5 validate during training; the other 80% train.
    """
    from demos.reader import episode_index_of

    res = [episode_index_of(p) % 10 for p in ds.paths]
    test = [i for i, r in enumerate(res) if r == TEST_RESIDUE]
    val = [i for i, r in enumerate(res) if r == VAL_RESIDUE]
    train = [i for i, r in enumerate(res) if r not in (TEST_RESIDUE, VAL_RESIDUE)]
    return train, val, test


def batch_of(ds, ids) -> dict:
    items = [ds[i] for i in ids]
    return {k: torch.stack([it[k] for it in items]) for k in ("frames", "s0", "a_low", "a_high", "frame_stage")}


def predict(model, b, generator=None, z_mean: bool = False):
    """Predicted frames (B, T+1 or 1, 3, H, W) from I_0 and the actions, z drawn from the prior (``z_mean``: the
    prior's mean, zero noise: the predictor's learned prior mean at every step, the CVAE's z = 0)."""
    f0 = b["frames"][:, 0]
    if model.kind == "copy":
        return model.rollout(f0, b["s0"], b["a_low"], generator=generator)
    if model.kind == "svg":
        noise = f0.new_zeros(f0.shape[0], b["a_low"].shape[1], model.cfg.z_channels, model.F, model.F) if z_mean else None
        return model.rollout(f0, b["s0"], b["a_low"], noise=noise, generator=generator)
    noise = f0.new_zeros(f0.shape[0], model.cfg.z_channels, model.F, model.F) if z_mean else None
    return model.predict_last(f0, torch.nan_to_num(b["a_high"]), noise=noise, generator=generator)[:, None]


@torch.no_grad()
def validate(model, ds, ids, bs: int = 16) -> dict:
    model.eval()
    g = torch.Generator().manual_seed(1234)
    pl, sl, ps = [], [], []
    for k in range(0, len(ids), bs):
        b = batch_of(ds, ids[k:k + bs])
        pred = predict(model, b, g)
        gt = b["frames"]
        pl.append(psnr(pred[:, -1], gt[:, -1]))
        sl.append(ssim(pred[:, -1], gt[:, -1]))
        if pred.shape[1] == gt.shape[1]:
            ps.append(psnr(pred[:, 1:], gt[:, 1:]).mean(1))
    model.train()
    out = dict(val_psnr_last=float(torch.cat(pl).mean()), val_ssim_last=float(torch.cat(sl).mean()))
    out["val_psnr_seq"] = float(torch.cat(ps).mean()) if ps else float("nan")
    return out


def plot(log_path: str, png: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(log_path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    s = [int(r["step"]) for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    ax[0].plot(s, [float(r["train_mse"]) for r in rows])
    ax[0].set_yscale("log")
    ax[0].set_xlabel("step")
    ax[0].set_ylabel("train per-pixel MSE")
    ax[1].plot(s, [float(r["val_psnr_last"]) for r in rows], label="last frame")
    if rows[0]["val_psnr_seq"] != "nan":
        ax[1].plot(s, [float(r["val_psnr_seq"]) for r in rows], label="sequence")
    ax[1].set_xlabel("step")
    ax[1].set_ylabel("val PSNR (dB)")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)


def train(args: Args) -> dict:
    from demos.torch_dataset import KeyframeDataset

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)
    flips = [] if args.flips == "none" else args.flips.split("+")
    if args.model == "svg" and "ud" in flips:
        raise SystemExit("error: --flips lr+ud is for the CVAE: the predictor draws the arm, whose up-down mirror image "
                         "would come from the top of the view; use --flips lr")
    if args.model == "cvae" and args.grasp_cond:
        raise SystemExit("error: --grasp-cond is the predictor's: the CVAE is conditioned on the pick and place themselves")
    if args.model == "cvae" and args.direct_path:
        raise SystemExit("error: --direct-path is the predictor's: it adds the CVAE's own fuse network to the predictor")
    ds = KeyframeDataset(args.data)
    train_ids, val_ids, _ = split_indices(ds)
    if not train_ids:
        raise SystemExit(f"error: no training episodes in {args.data}")
    val_ids = val_ids[: args.val_examples] or train_ids[: min(8, len(train_ids))]
    cfg = PRESETS[args.config]
    overrides = {k: v for k, v in (("batch_size", args.batch_size), ("lr", args.lr), ("last_weight", args.last_weight),
                                                 ("self_feed", args.self_feed), ("transport", args.transport),
                                                 ("change_weight", args.change_weight),
                                                 ("transport_mask", args.transport_mask), ("grasp_cond", args.grasp_cond),
                                                 ("direct_path", args.direct_path)) if v is not None}
    cfg = replace(cfg, **overrides)
    last = os.path.join(args.out, "last.pt")
    if args.auto_resume and os.path.exists(last):
        args = replace(args, resume=True)
    step = 0
    state = None
    if args.resume:
        if not os.path.exists(last):
            raise SystemExit(f"error: --resume but no {last}")
        state = load_checkpoint(last)
        cfg = PredictiveConfig.from_dict(state["config"])
        changed = {k: v for k, v in overrides.items() if getattr(cfg, k) != v}
        if changed:
            raise SystemExit(f"error: --resume continues {last} with its own settings; {changed} differ from them")
        step = int(state["step"])
    model = (SVGPredictor if args.model == "svg" else CVAE)(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    if state is not None:
        model.load_state_dict(state["state_dict"])
        opt.load_state_dict(state["optimizer"])
    elif args.init:
        init = load_checkpoint(args.init)
        init_cfg = PredictiveConfig.from_dict(init["config"])
        sd = init["state_dict"]
        grow = cfg.transport and not init_cfg.transport  # a model without the transport source, grown
        grow_grasp = cfg.grasp_cond and not init_cfg.grasp_cond
        grow_direct = cfg.direct_path and not init_cfg.direct_path
        if init_cfg.grasp_cond and not cfg.grasp_cond:
            raise SystemExit(f"error: --init {args.init} is conditioned on the grasp; train with --grasp-cond True")
        if init_cfg.direct_path and not cfg.direct_path:
            raise SystemExit(f"error: --init {args.init} has the direct path; train with --direct-path True")
        if init["kind"] != model.kind or replace(init_cfg, transport=cfg.transport, transport_mask=cfg.transport_mask,
                                                 grasp_cond=cfg.grasp_cond, direct_path=cfg.direct_path).architecture() != cfg.architecture():
            raise SystemExit(f"error: --init {args.init} is a {init['kind']} with another architecture; use --config matching it")
        if not grow and init_cfg.transport != cfg.transport:
            raise SystemExit(f"error: --init {args.init} has the transport source; train with --transport True")
        sd = CompositingDecoder.grow_state_dict(sd, model.state_dict()) if grow else sd
        sd = SVGPredictor.grow_grasp_cond(sd, model.state_dict()) if grow_grasp else sd
        model.load_state_dict(SVGPredictor.grow_direct_path(sd, model.state_dict()) if grow_direct else sd)
    log_path = os.path.join(args.out, "log.csv")
    fields = ["step", "train_loss", "train_mse", "train_kl", "val_psnr_last", "val_ssim_last", "val_psnr_seq", "seconds", "seq_per_s"]
    if not args.resume or not os.path.exists(log_path):
        with open(log_path, "w", newline="") as f:
            csv.writer(f).writerow(fields)
    rng = np.random.default_rng(args.seed + step)
    from tqdm import tqdm

    bar = tqdm(total=args.steps, initial=step, desc=f"train {args.model}", disable=args.quiet, dynamic_ncols=True)
    t0, seen, acc = time.time(), 0, []
    model.train()
    result = {}
    while step < args.steps:
        ids = rng.choice(train_ids, size=cfg.batch_size, replace=len(train_ids) < cfg.batch_size).tolist()
        b = batch_of(ds, ids)
        for fl in flips:
            b = flip_batch(b, fl, torch.from_numpy(rng.random(len(ids)) < 0.5))
        if model.kind == "svg":
            out = model(b["frames"], b["s0"], b["a_low"])
        else:
            out = model(b["frames"], a_high=torch.nan_to_num(b["a_high"]))
        opt.zero_grad(set_to_none=True)
        out["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 100.0)
        opt.step()
        step += 1
        seen += cfg.batch_size
        acc.append((out["loss"].item(), out["mse"].item(), out["kl"].item()))
        bar.update(1)
        bar.set_postfix(mse=f"{out['mse'].item():.4f}")
        if step % args.val_every == 0 or step == args.steps:
            v = validate(model, ds, val_ids)
            el = time.time() - t0
            row = dict(step=step, train_loss=np.mean([a[0] for a in acc]), train_mse=np.mean([a[1] for a in acc]),
                       train_kl=np.mean([a[2] for a in acc]), **v, seconds=el, seq_per_s=seen / el)
            acc = []
            with open(log_path, "a", newline="") as f:
                csv.writer(f).writerow([row[k] for k in fields])
            save_checkpoint(last, model, opt, step, extra=dict(args=asdict(args), train_episodes=len(train_ids),
                                                               val_episodes=len(val_ids), **v))
            plot(log_path, os.path.join(args.out, "loss.png"))
            result = row
    bar.close()
    return result


def main(args: Args) -> int:
    r = train(args)
    print(f"done: {r}")
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
