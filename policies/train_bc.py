"""Train a behaviour-cloning model on converted demos (``python -m policies.bc.convert``).

    python -m policies.train_bc --model bc_state --data runs/bc/relocate --out runs/bc_train/state --steps 20000
    python -m policies.train_bc --model bc_cnn_lstm --data runs/bc/relocate --out runs/bc_train/cnn_lstm --steps 8000
    python -m policies.train_bc --model bc_state --data runs/bc/relocate --out runs/bc_train/state25 --max-episodes 25

Models: bc_state, bc_lstm, bc_transformer, bc_cnn, bc_cnn_lstm, bc_cnn_transformer (``policies.bc.models``).
The study's settings are the defaults: Adam, learning rate 1e-4, batch 32, entropy weight 1e-3, L2
weight 1e-6. Held out: episodes with index % 10 == 0 (their loss is reported every ``--eval-every``
steps). Writes ``OUT/last.pt`` (with the optimizer; ``--auto-resume`` continues it), ``OUT/best.pt``
(lowest held-out error of the mean action, which is what the policy executes; the NLL of
over-confident variances jumps from one evaluation to the next), ``OUT/metrics.jsonl`` and ``OUT/result.json`` (parameters, training batches
per second, losses).
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
import tyro

from policies.bc import env as E
from policies.bc.models import MODELS, BCConfig, BCModel, num_params
from policies.checkpoint_io import load_typed, save_model

SHIPPED_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "checkpoints")
SHIPPED = {"bc_state": "bc_state.pt", "bc_transformer": "bc_transformer.pt", "bc_image": "bc_image.pt"}
"""shipped names: the best MLP on the state, the best state model (a sequence model), the best image model"""


def load_bc(name_or_path: str) -> tuple[BCModel, dict]:
    return load_typed(name_or_path, BCModel, BCConfig, SHIPPED, SHIPPED_DIR, "hl-tasks BC")


@dataclass
class Args:
    model: str
    """one of bc_state, bc_lstm, bc_transformer, bc_cnn, bc_cnn_lstm, bc_cnn_transformer"""
    data: str
    out: str
    steps: int = 20000
    batch_size: int = 32
    lr: float = 1e-4
    ignore_velocities: bool = False
    """drop the joint velocities from the state input (their normalisation makes them zero): cloned policies
    that see them copy the expert's speed instead of its decisions"""
    toggle_weight: float = 1.0
    """draw the rows where the expert's gripper command flips (and the row after) this many times more often
    than the others (1: uniform, the study's setting); the decision to close or open happens in one or two
    states of a demo, and a Gaussian head otherwise explains those labels as noise around keep-open"""
    head_hidden: int = 64
    """width of the head's hidden layer (the latent is half of it)"""
    encoder: str = BCConfig.encoder
    """image models' encoder: keypoints (spatial soft-argmax) or conv (the study's plain CNN)"""
    proprio: bool = BCConfig.proprio
    """image models also see the robot's joint positions and TCP pose (not the object, goal or kind)"""
    aux_weight: float = BCConfig.aux_weight
    """image models: weight of the auxiliary read-out of the goal, object pose and kind from the image
    feature (a training target, never an input; 0: off)"""
    nll_beta: float = BCConfig.nll_beta
    """beta-NLL: weight each action dimension's NLL by its predicted variance^beta (no gradient through the
    weight); 0: the study's plain NLL, 1: the mean learns as under a squared error"""
    first_frame: bool = BCConfig.first_frame
    """image models also see the episode's first image (where the goal is not yet covered by the arm)"""
    hand_camera: bool = BCConfig.hand_camera
    """image models also see the eye-in-hand camera, through an encoder of its own (the episodes must hold its
    images: ``python -m policies.bc.convert --hand-camera``, or ``python -m policies.bc.add_hand_camera``)"""
    fovea: bool = BCConfig.fovea
    """image models also see the fovea, the window of the scene camera's view at 3x the resolution around the TCP,
    through an encoder of its own (the episodes must hold it: ``python -m policies.bc.add_hand_camera --view fovea``)"""
    bottleneck: bool = BCConfig.bottleneck
    """image models: the head sees the auxiliary read-out of the scene state (goal, object, relative vectors, yaw,
    kind) instead of the image feature, beside the robot state (needs --aux-weight > 0)"""
    residual: bool = BCConfig.residual
    """sequence models add their window encoding to the current step's feature (False: the study's form,
    where everything passes through the 32-wide LSTM / transformer)"""
    shift_pixels: int = 0
    """image models: shift each training sample's images by up to this many pixels (random-crop
    augmentation; 0: none)"""
    init: str | None = None
    """start from the weights of another BC checkpoint wherever the names and shapes match (the rest keep
    their initialisation), e.g. a sequence model from the trained single-step model of the same input: with
    ``residual`` the window encoder starts at zero, so step 0 behaves as that model; the normalisation is
    taken from the checkpoint too. A model given a further view (``--fovea``, ``--hand-camera``) that the checkpoint
    lacks keeps the checkpoint's normalisation of its cameras, and with ``--bottleneck`` its read-out layer keeps
    the weights of the checkpoint's features and starts at zero for the new view's, so step 0 behaves as that model"""
    max_episodes: int | None = None
    """train on the first N episode indices of the training split only (the dataset-size study; failed
    conversions among them are skipped, so fewer demos remain: result.json's train_episodes says how many)"""
    eval_every: int = 1000
    eval_batches: int = 20
    seed: int = 0
    threads: int = 1
    auto_resume: bool = False
    quiet: bool = False


def init_weights(model: BCModel, path: str) -> dict:
    """Copy the tensors of checkpoint ``path`` whose names and shapes match ``model``'s; returns which."""
    src, _ = load_bc(path)
    if src.cfg.images != model.cfg.images:
        raise SystemExit(f"error: --init {path} holds a {src.cfg.model} model: its input is not {model.cfg.model}'s")
    own, theirs = model.state_dict(), src.state_dict()
    copied = {k: v for k, v in theirs.items() if k in own and own[k].shape == v.shape}
    if not any(not k.endswith(("_mean", "_std")) for k in copied):
        raise SystemExit(f"error: --init {path} ({src.cfg.model}) shares no weights with {model.cfg.model} of this config")
    grown = {}
    if src.cfg.views < model.cfg.views and model.cfg.extra_views[: src.cfg.views - 1] == src.cfg.extra_views:
        # a further view appended: its channels follow the checkpoint's, its feature follows theirs
        for k in ("image_mean", "image_std"):
            grown[k] = torch.cat([theirs[k], own[k][len(theirs[k]):]])
        if model.cfg.uses_bottleneck and src.cfg.uses_bottleneck and "aux.weight" in theirs:
            w = torch.zeros_like(own["aux.weight"])
            w[:, : theirs["aux.weight"].shape[1]] = theirs["aux.weight"]
            grown["aux.weight"] = w
    own.update(copied)
    own.update(grown)
    model.load_state_dict(own)
    return dict(path=path, model=src.cfg.model, copied=sorted(copied), grown=sorted(grown), kept=sorted(set(own) - set(copied) - set(grown)))


def model_extras(cfg: BCConfig, ds, rows) -> tuple:
    """The robot state beside the images (``proprio``), the auxiliary target (``state``) and the episodes'
    first images (``first``) of a batch: ``BCModel.loss``'s arguments after the input and the action."""
    proprio = ds.proprio(rows) if cfg.uses_proprio else None
    state = ds.states[torch.as_tensor(rows)] if cfg.images and cfg.aux_weight > 0 else None
    first = ds.first_images(rows) if cfg.uses_first_frame else None
    return proprio, state, first


def held_out(index: int) -> bool:
    return index % 10 == 0


@torch.no_grad()
def evaluate_loss(model: BCModel, ds, batches: int, batch_size: int, gen: torch.Generator) -> dict:
    model.eval()
    out = []
    for _ in range(batches):
        rows = torch.randint(len(ds), (batch_size,), generator=gen)
        x, a = ds.batch(rows)
        loss, parts = model.loss(x, a, *model_extras(model.cfg, ds, rows))
        out.append(dict(loss=float(loss), **parts))
    model.train()
    return {k: float(np.mean([o[k] for o in out])) for k in out[0]}


def train(args: Args) -> dict:
    from tqdm import tqdm

    from policies.bc.data import BCDataset, bc_episode_paths, random_shift, read_bc_episode

    if args.model not in MODELS:
        raise SystemExit(f"error: unknown model {args.model!r}; choose from {', '.join(MODELS)}")
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    probe = BCConfig(model=args.model)
    idx = [read_bc_episode(p, load_images=False)["episode_index"] for p in bc_episode_paths(args.data)]
    train_idx = [i for i in idx if not held_out(i)]
    val_idx = [i for i in idx if held_out(i)]
    if args.max_episodes is not None:
        train_idx = train_idx[: args.max_episodes]
    if args.bottleneck and not probe.images:
        raise SystemExit(f"error: --bottleneck is for image models; {args.model} sees the state itself")
    if args.bottleneck and args.aux_weight <= 0:
        raise SystemExit("error: --bottleneck feeds the head the auxiliary read-out of the scene state; it needs --aux-weight > 0")
    if args.hand_camera and not probe.images:
        raise SystemExit(f"error: --hand-camera is for image models; {args.model} sees the state")
    if args.fovea and not probe.images:
        raise SystemExit(f"error: --fovea is for image models; {args.model} sees the state")
    hand = args.hand_camera
    views = BCConfig(model=args.model, hand_camera=hand, fovea=args.fovea).extra_views
    ds = BCDataset(args.data, train_idx, images=probe.images, window=probe.input_window, views=views)
    val = BCDataset(args.data, val_idx, images=probe.images, window=probe.input_window, views=views) if val_idx else None
    cfg = BCConfig(model=args.model, state_dim=ds.states.shape[1], head_hidden=args.head_hidden, latent=args.head_hidden // 2,
                   encoder=args.encoder, proprio=args.proprio, residual=args.residual,
                   aux_weight=args.aux_weight, first_frame=args.first_frame, nll_beta=args.nll_beta,
                   hand_camera=hand, fovea=args.fovea, bottleneck=args.bottleneck)
    model = BCModel(cfg)
    st = ds.states
    if cfg.images:
        sample = ds.image_sample(len(ds) // 2000)
        model.set_normalization(st.mean(0), st.std(0), sample.mean((0, 2, 3)), sample.std((0, 2, 3)))
    else:
        model.set_normalization(st.mean(0), st.std(0))
    if args.ignore_velocities:
        with torch.no_grad():
            model.state_std[E.VELOCITY_SLICE] = 1e6
            model.state_mean[E.VELOCITY_SLICE] = 0.0
    init_from = None
    if args.init:
        init_from = init_weights(model, args.init)
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    os.makedirs(args.out, exist_ok=True)
    last = os.path.join(args.out, "last.pt")
    step, best = 0, float("inf")
    if args.auto_resume and os.path.exists(last):
        m, d = load_bc(last)
        if m.cfg != cfg:
            raise SystemExit(f"error: {last} holds a {m.cfg.model} model with another config; remove it or use another --out")
        model.load_state_dict(m.state_dict())
        opt.load_state_dict(d["optimizer"])
        step, best = int(d["step"]), float(d["extra"].get("best_val_mse", float("inf")))
    gen = torch.Generator().manual_seed(args.seed + step)
    vgen = torch.Generator().manual_seed(12345)
    bar = tqdm(total=args.steps, initial=step, desc=args.model, disable=args.quiet, dynamic_ncols=True)
    t0, s0, ema = time.perf_counter(), step, None
    train_seconds = 0.0
    model.train()
    weights = ds.sampling_weights(args.toggle_weight) if args.toggle_weight != 1.0 else None
    while step < args.steps:
        t1 = time.perf_counter()
        if weights is None:
            rows = torch.randint(len(ds), (args.batch_size,), generator=gen)
        else:
            rows = torch.multinomial(weights, args.batch_size, replacement=True, generator=gen)
        x, a = ds.batch(rows)
        if cfg.images and args.shift_pixels:
            x = random_shift(x, args.shift_pixels, gen)
        loss, parts = model.loss(x, a, *model_extras(cfg, ds, rows))
        opt.zero_grad()
        loss.backward()
        opt.step()
        train_seconds += time.perf_counter() - t1
        step += 1
        lv = float(loss.detach())
        ema = lv if ema is None else 0.99 * ema + 0.01 * lv
        bar.update(1)
        if step % 50 == 0:
            bar.set_postfix(loss=f"{ema:.3f}")
        if step % args.eval_every == 0 or step == args.steps:
            v = evaluate_loss(model, val, args.eval_batches, args.batch_size, vgen) if val is not None else {}
            with open(os.path.join(args.out, "metrics.jsonl"), "a") as f:
                f.write(json.dumps(dict(step=step, train_loss=ema, val=v, seconds=time.perf_counter() - t0)) + "\n")
            vl = v.get("mse", ema)  # the executed action is the mean: select on its error, not on the noisier NLL
            if vl < best:
                best = vl
                save_model(os.path.join(args.out, "best.pt"), model, step=step, extra=dict(val=v))
            save_model(last, model, opt, step, extra=dict(best_val_mse=best, args=asdict(args)))
    bar.close()
    from demos.writer import write_json_atomic

    res = dict(args=asdict(args), model=args.model, initialised_from=init_from, steps=step, params=num_params(model), train_episodes=ds.num_episodes,
               train_samples=len(ds), val_episodes=val.num_episodes if val is not None else 0, best_val_mse=best,
               final_train_loss=ema, batches_per_second_this_run=(step - s0) / train_seconds if train_seconds > 0 else None,
               threads=args.threads)
    write_json_atomic(os.path.join(args.out, "result.json"), res)
    return res


def main(args: Args) -> int:
    res = train(args)
    print(json.dumps({k: res[k] for k in ("model", "steps", "params", "train_episodes", "best_val_mse", "batches_per_second_this_run")}))
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
