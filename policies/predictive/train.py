"""Train the action-conditioned video predictor (``--model svg``) or the CVAE baseline (``--model cvae``) with
the shared loop.

    python -m policies.predictive.train --data runs/data/random1000 --out runs/train/predictive
    python -m policies.predictive.train --data runs/data/random1000 --out runs/train/cvae --model cvae --flips lr+ud
    python -m policies.predictive.train --data runs/data/babbling1000 --out runs/train/babbling --no-transport --no-transport-mask --no-self-feed --last-weight 1
    python -m policies.predictive.train --data runs/data/random1000 --out runs/train/finetune --init predictive --steps 1000
    python -m policies.predictive.train ... --auto-resume     # continue OUT/last.pt

Split by episode index (``policies.train.seeds``): index % 10 == 5 validates (PSNR and SSIM of prior rollouts,
the last frame's PSNR chooses ``best.pt``), index % 10 == 0 is the test split (``policies.eval_prediction``),
the rest train. The defaults are the shipped models' settings: the small preset, the transport source with
its mask, and for the predictor the last frame weighted 10x and self-feed training.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import torch
import tyro

from policies.predictive.augment import flip_batch
from policies.predictive.batches import batch_of, split_indices, validate
from policies.predictive.config import PRESETS, PredictiveConfig
from policies.train import TrainArgs
from policies.train.seeds import data_entry, merge_entries
from policies.train_cli import fit_selected, run_cli


@dataclass
class Args(TrainArgs):
    model: Literal["svg", "cvae"] = "svg"
    """svg: the stochastic video predictor (the study's model); cvae: the one-shot CVAE baseline"""
    config: Literal["tiny", "small", "full"] = "small"
    """network size preset (``policies.predictive.config.PRESETS``)"""
    steps: int = 5000
    batch_size: int = 16
    lr: float = 5e-4
    warmup: int = 200
    grad_clip: float = 100.0
    eval_every: int = 250
    last_weight: float = 10.0
    """weight of the last frame's error in the predictor's loss (1: the study's plain sum over frames)"""
    self_feed: bool = True
    """train the predictor on its own previous predictions, as it rolls out at test time (False: teacher forcing)"""
    transport: bool = True
    """give the decoder I_0 moved with the grasp as a third source (``PredictiveConfig.transport``)"""
    transport_mask: bool = True
    """with the transport source: move only the transported pixels that do not look like the table"""
    flips: Literal["none", "lr", "lr+ud"] = "none"
    """mirror augmentation (``policies.predictive.augment``): each example flipped left-right (and, for the CVAE
    only, up-down) with probability 1/2, its actions mirrored with it"""
    init: str | None = None
    """checkpoint (path or shipped name) whose weights start the training (fine-tuning); a model without the
    transport source is grown with it"""
    val_examples: int = 64
    """validation episodes rolled out per evaluation"""
    tail: int = 0
    """the predictor only: > 0 trains half the batches on each episode's last ``tail`` steps as episodes of their
    own, and validates on those. ``--tail 18`` on ``--policy foresight`` data is the query of ``visual_mpc --opt
    retreat=1`` (one candidate of 15 steps and the 3-step retreat, from any frame), which the whole episodes
    (two candidates, then the retreat) never start from"""


class PredictiveFamily:
    name = "predictive"
    select_metric = "psnr_last"
    select_mode = "max"

    def __init__(self, args: Args):
        from demos.torch_dataset import KeyframeDataset

        flips = [] if args.flips == "none" else args.flips.split("+")
        if args.model == "svg" and "ud" in flips:
            raise SystemExit(
                "error: --flips lr+ud is for the CVAE: the predictor draws the arm, whose up-down mirror image "
                "would come from the top of the view; use --flips lr"
            )
        if not args.data:
            raise SystemExit("error: --data needs at least one dataset folder")
        if args.tail and args.model != "svg":
            raise SystemExit("error: --tail is for the predictor (--model svg): the CVAE predicts from a whole pick-and-place")
        self.args, self.flips = args, flips
        self.ds = KeyframeDataset(args.data)
        self.train_ids, val_ids, _ = split_indices(self.ds)
        if not self.train_ids:
            raise SystemExit(f"error: no training episodes in {args.data}")
        self.val_ids = val_ids[: args.val_examples] or self.train_ids[: min(8, len(self.train_ids))]
        svg_only = dict(last_weight=args.last_weight, self_feed=args.self_feed) if args.model == "svg" else {}
        self.cfg = replace(
            PRESETS[args.config],
            lr=args.lr,
            batch_size=args.batch_size,
            transport=args.transport,
            transport_mask=args.transport_mask,
            **svg_only,
        )
        self.entries = merge_entries([data_entry(d, env, [seed]) for d, env, seed in self.ds.origins])

    def result_extras(self) -> dict:
        return dict(
            model=self.args.model,
            train_episodes=len(self.train_ids),
            val_episodes=len(self.val_ids),
            skipped_episodes=self.ds.skipped,
        )

    def build_model(self):
        from policies.predictive.cvae import CVAE
        from policies.predictive.model import SVGPredictor

        model = (SVGPredictor if self.args.model == "svg" else CVAE)(self.cfg)
        if self.args.init:
            self._init(model)
        return model

    def _init(self, model) -> None:
        from policies.predictive.checkpoint import load_checkpoint
        from policies.predictive.networks import CompositingDecoder

        init = load_checkpoint(self.args.init)
        init_cfg = PredictiveConfig.from_dict(init["config"])
        same = (
            replace(init_cfg, transport=self.cfg.transport, transport_mask=self.cfg.transport_mask).architecture()
            == self.cfg.architecture()
        )
        if init["kind"] != model.kind or not same:
            raise SystemExit(
                f"error: --init {self.args.init} is a {init['kind']} with another architecture; use the --config and options it had"
            )
        if init_cfg.transport and not self.cfg.transport:
            raise SystemExit(f"error: --init {self.args.init} has the transport source; train with --transport")
        sd = init["state_dict"]
        if self.cfg.transport and not init_cfg.transport:
            sd = CompositingDecoder.grow_state_dict(sd, model.state_dict())
        model.load_state_dict(sd)

    def batch(self, step: int, gen: torch.Generator, rng: np.random.Generator) -> dict:
        n = self.args.batch_size
        ids = rng.choice(self.train_ids, size=n, replace=len(self.train_ids) < n).tolist()
        b = batch_of(self.ds, ids, self.args.tail if self.args.tail and rng.random() < 0.5 else 0)
        for fl in self.flips:
            b = flip_batch(b, fl, torch.from_numpy(rng.random(n) < 0.5))
        return b

    def loss(self, model, b: dict):
        if model.kind == "svg":
            out = model(b["frames"], b["s0"], b["a_low"])
        else:
            out = model(b["frames"], a_high=torch.nan_to_num(b["a_high"]))
        return out["loss"], dict(mse=float(out["mse"].detach()), kl=float(out["kl"].detach()))

    def validate(self, model, device: torch.device) -> dict:
        return validate(model, self.ds, self.val_ids, device=device, tail=self.args.tail)

    def data_card(self) -> list[dict]:
        return self.entries


def train(args: Args) -> dict:
    return fit_selected(PredictiveFamily(args), args)


def main(args: Args) -> int:
    return run_cli(
        train,
        args,
        ("model", "steps", "params", "train_episodes", "best_step", "best_val", "steps_per_second_this_run"),
    )


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
