"""Train a behaviour-cloning model on converted demos (``python -m policies.bc.convert``), with the shared loop.

    python -m policies.bc.train --model bc_state --data runs/bc/relocate --out runs/bc_train/state
    python -m policies.bc.train --model bc_cnn_lstm --data runs/bc/relocate --out runs/bc_train/cnn_lstm --steps 40000
    python -m policies.bc.train --model bc_state --data runs/bc/relocate --out runs/bc_train/state --select-by rollouts
    python -m policies.bc.train ... --auto-resume      # continue OUT/last.pt

Models: bc_state, bc_lstm, bc_transformer, bc_cnn, bc_cnn_lstm, bc_cnn_transformer (``policies.bc.models``).
The study's loss and batch size are the defaults (Gaussian NLL minus 1e-3 times the entropy plus 1e-6 times
the L2 of the weights, batch 32); the shared loop adds the warm-up and cosine schedule and the EMA of the
weights. Split by episode index (``policies.train.seeds``): index % 10 == 5 validates (the error of the mean
action, which is what the policy executes, chooses ``best.pt`` unless ``--select-by rollouts``), index % 10 == 0
is the test split, the rest train.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
import tyro

from policies.bc import env as E
from policies.bc.data import random_shift
from policies.bc.models import LSTM_MODELS, MODELS, BCConfig, BCModel
from policies.train import TrainArgs
from policies.train.seeds import data_entry, merge_entries, split_of
from policies.train_cli import fit_selected, run_cli


@dataclass
class Args(TrainArgs):
    model: str = "bc_state"
    """one of bc_state, bc_lstm, bc_transformer, bc_cnn, bc_cnn_lstm, bc_cnn_transformer"""
    steps: int = 40000
    batch_size: int = 32
    lr: float = 1e-3
    eval_every: int = 5000
    ema: float = 0.9999
    """decay of the weights' moving average (Diffusion Policy's cap; measured against 0.999 on the relocate demos:
    82% against 60-75% closed-loop success on selection seeds, docs/notebook/training.md)"""
    select_episodes: int = 50
    select_last: int = 3
    head_hidden: int = 256
    """width of the head's hidden layer (the latent is half of it; the study's is 64)"""
    ignore_velocities: bool = True
    """drop the joint velocities from the state input (their normalisation makes them zero): cloned policies
    that see them copy the expert's speed instead of its decisions (the relocation setting; the cube setting's
    state is the study's, used whole)"""
    toggle_weight: float = 10.0
    """draw the rows where the expert's gripper command flips (and the row after) this many times more often
    than the others (1: uniform, the study's setting); the decision to close or open happens in one or two
    states of a demo, and a Gaussian head otherwise explains those labels as noise around keep-open"""
    encoder: str = BCConfig.encoder
    """image models' encoder: keypoints (spatial soft-argmax) or conv (the study's plain CNN)"""
    proprio: Literal["auto", "on", "off"] = "auto"
    """image models also see the robot's own state (not the object, goal or kind): the joint positions and TCP pose
    (relocation setting), the TCP's position and velocity and the fingers' opening (cube setting). auto: on in the
    relocation setting, off in the cube setting (the study's image models see the frame alone; on is what the anchors'
    image policies do)"""
    aux_weight: float = BCConfig.aux_weight
    """image models: weight of the auxiliary read-out of the goal, object pose and kind from the image
    feature (a training target, never an input; 0: off); the relocation setting only"""
    nll_beta: float = BCConfig.nll_beta
    """beta-NLL: weight each action dimension's NLL by its predicted variance^beta (no gradient through the
    weight); 0: the study's plain NLL, 1: the mean learns as under a squared error"""
    first_frame: bool = BCConfig.first_frame
    """image models also see the episode's first image (where the goal is not yet covered by the arm)"""
    bottleneck: bool = BCConfig.bottleneck
    """image models: the head sees the auxiliary read-out of the scene state (goal, object, relative vectors, yaw,
    kind) instead of the image feature, beside the robot state (needs --aux-weight > 0)"""
    readout: str = BCConfig.readout
    """image models: what the auxiliary read-out asks of the image: relative (the policy state's scene part, the
    hand-relative vectors and yaw included) or absolute (goal, object position, the object's own yaw as sin / cos 2θ,
    no yaw loss for footballs, kind; with --bottleneck the hand-relative features are computed from it and the
    robot's state)"""
    residual: bool = BCConfig.residual
    """sequence models add their window encoding to the current step's feature (False: the study's form)"""
    window: int = BCConfig.window
    """sequence models: the steps they see, the current one included (the study's 5; Diffusion Policy's image
    policies see 2 observations)"""
    lstm_hidden: int = BCConfig.lstm_hidden
    """bc_lstm / bc_cnn_lstm: the width of each of the LSTM's two layers (the study's 32; robomimic's image BC-RNN
    has 1,000)"""
    obs_steps: int = 1
    """bc_state sees its last K states side by side (Diffusion Policy's n_obs_steps); 1: the study's single state"""
    gmm_modes: int = 0
    """the head's distribution: 0, one Gaussian; K > 0, a mixture of K Gaussians (robomimic's GMM policy, K = 5 there),
    acting with the most probable mode's mean"""
    latent: int | None = None
    """width of the head's second layer (default: half of --head-hidden; robomimic's MLP is 1024 x 1024)"""
    chunk: int = 1
    """actions predicted per step (action chunking; the policy executes their temporal ensemble); 1: single actions"""
    random_shift: int = 0
    """image models: shift each training image by up to this many pixels (border replicated), the random-crop
    augmentation of robomimic's and Diffusion Policy's image policies; 0: off"""
    run_length: int = 1
    """sequence models: draw each batch as batch_size / K runs of K consecutive steps of one demo (wrapping around
    at its end, so every step is drawn as often as with independent windows), each frame encoded once a run and
    shared by the overlapping windows that hold it: K = 4 with 5-frame windows encodes 64 frames a batch of 32
    instead of 160 (robomimic's BC-RNN likewise trains on runs of consecutive steps); 1: independent windows, the
    study's batches"""
    max_episodes: int | None = None
    """train on the first N successful demos of the training split only (the dataset-size study)"""
    val_batches: int = 20
    """validation batches (of --batch-size rows, drawn with a fixed seed) per evaluation"""


class BCFamily:
    name = "bc"
    select_metric = "mse"
    select_mode = "min"

    def __init__(self, args: Args):
        from policies.bc.data import BCDataset, bc_episode_paths, read_bc_episode

        if args.model not in MODELS:
            raise SystemExit(f"error: unknown model {args.model!r}; choose from {', '.join(MODELS)}")
        if len(args.data) != 1:
            raise SystemExit(
                f"error: --data takes one converted folder (got {len(args.data)}); join several with python -m policies.bc.merge"
            )
        try:  # the options' combinations, checked before the data is read
            probe = BCConfig(
                model=args.model,
                chunk=args.chunk,
                nll_beta=args.nll_beta,
                gmm_modes=args.gmm_modes,
                obs_steps=args.obs_steps,
                window=args.window,
                lstm_hidden=args.lstm_hidden,
                readout=args.readout,
                encoder=args.encoder,
                proprio=args.proprio != "off",
                aux_weight=args.aux_weight,
                bottleneck=args.bottleneck,
            )
        except ValueError as e:
            raise SystemExit(f"error: {e}") from None
        if args.latent is not None and args.latent < 1:
            raise SystemExit(f"error: --latent must be a positive width, got {args.latent}")
        if args.random_shift < 0:
            raise SystemExit(f"error: --random-shift must be >= 0 pixels, got {args.random_shift}")
        if args.random_shift and not probe.images:
            raise SystemExit(f"error: --random-shift augments images; {args.model} sees the state itself")
        if args.window != BCConfig.window and not probe.sequence:
            raise SystemExit(f"error: --window is the sequence models' history; {args.model} sees one step")
        if args.lstm_hidden != BCConfig.lstm_hidden and args.model not in LSTM_MODELS:
            raise SystemExit(f"error: --lstm-hidden is the LSTM's width; {args.model} has no LSTM")
        if args.run_length < 1:
            raise SystemExit(f"error: --run-length must be >= 1 step, got {args.run_length}")
        if args.run_length > 1 and not probe.sequence:
            raise SystemExit(f"error: --run-length shares the frames of overlapping windows; {args.model} sees one step")
        if args.batch_size % args.run_length:
            raise SystemExit(
                f"error: --batch-size {args.batch_size} is not a whole number of runs of --run-length {args.run_length}"
            )
        if args.bottleneck and not probe.images:
            raise SystemExit(f"error: --bottleneck is for image models; {args.model} sees the state itself")
        if args.bottleneck and args.aux_weight <= 0:
            raise SystemExit(
                "error: --bottleneck feeds the head the auxiliary read-out of the scene state; it needs --aux-weight > 0"
            )
        from policies.bc.readout import READOUTS

        if args.readout not in READOUTS:
            raise SystemExit(f"error: unknown --readout {args.readout!r}; choose from {', '.join(READOUTS)}")
        if args.readout != "relative" and not probe.images:
            raise SystemExit(f"error: --readout is what an image model reads from its image; {args.model} sees the state itself")
        self.args = args
        folder = args.data[0]
        eps = [read_bc_episode(p, load_images=False) for p in bc_episode_paths(folder)]
        self.entries = merge_entries([data_entry(folder, e["attrs"]["env_id"], [e["seed"]]) for e in eps])
        idx = [e["episode_index"] for e in eps]
        train_idx = [i for i in idx if split_of(i) == "train"]
        val_idx = [i for i in idx if split_of(i) == "val"]
        # the first N successful training demos (failed conversions are no demos)
        self.ds = BCDataset(folder, train_idx, images=probe.images, window=probe.input_window, max_episodes=args.max_episodes)
        self.val = BCDataset(folder, val_idx, images=probe.images, window=probe.input_window) if val_idx else None
        cube = self.ds.setting == "cube"
        if cube and (args.first_frame or args.bottleneck or args.readout != "relative"):
            raise SystemExit(
                "error: --first-frame, --bottleneck and --readout are options of the relocation setting, not of HLCubeToGoal-v1"
            )
        image_size = self.ds.rgb.shape[1] if probe.images else BCConfig.image_size
        self.cfg = BCConfig(
            model=args.model,
            setting=self.ds.setting,
            state_dim=self.ds.states.shape[1],
            action_dim=self.ds.actions.shape[1],
            image_size=image_size,
            image_channels=3 if cube else BCConfig.image_channels,
            head_hidden=args.head_hidden,
            latent=args.latent or args.head_hidden // 2,
            encoder=args.encoder,
            proprio=(not cube) if args.proprio == "auto" else args.proprio == "on",
            residual=args.residual,
            aux_weight=0.0 if cube else args.aux_weight,
            first_frame=args.first_frame,
            nll_beta=args.nll_beta,
            bottleneck=args.bottleneck,
            readout=args.readout,
            chunk=args.chunk,
            gmm_modes=args.gmm_modes,
            obs_steps=args.obs_steps,
            window=args.window,
            lstm_hidden=args.lstm_hidden,
        )
        self.weights = self.ds.sampling_weights(args.toggle_weight) if args.toggle_weight != 1.0 else None

    def result_extras(self) -> dict:
        return dict(
            model=self.cfg.model,
            train_episodes=self.ds.num_episodes,
            train_samples=len(self.ds),
            val_episodes=self.val.num_episodes if self.val is not None else 0,
        )

    def build_model(self) -> BCModel:
        model = BCModel(self.cfg)
        st = self.ds.states
        if self.cfg.images:
            sample = self.ds.image_sample(max(1, len(self.ds) // 2000))
            model.set_normalization(st.mean(0), st.std(0), sample.mean((0, 2, 3)), sample.std((0, 2, 3)))
        else:
            model.set_normalization(st.mean(0), st.std(0))
        if self.args.ignore_velocities and self.cfg.setting == "relocate":
            with torch.no_grad():
                model.state_std[E.VELOCITY_SLICE] = 1e6
                model.state_mean[E.VELOCITY_SLICE] = 0.0
        return model

    def _rows_batch(self, ds, rows, runs=None) -> dict:
        """The batch of dataset ``rows``; with ``runs`` (the run of each row), the windows' frames held once a run
        (``BCDataset.shared_frames``): ``x`` the distinct frames, ``frame_index`` the windows, ``frame_run`` each
        frame's run."""
        cfg = self.cfg
        frame_index = frame_run = None
        if runs is None:
            x, a = ds.batch(rows)
            first = ds.first_images(rows) if cfg.uses_first_frame else None
        else:
            frame_rows, frame_index, frame_run = ds.shared_frames(rows, runs)
            x, a = ds.frames(frame_rows), ds.actions[torch.as_tensor(rows)]
            first = ds.first_images(frame_rows) if cfg.uses_first_frame else None
        mask = None
        if cfg.chunk > 1:
            a, mask = ds.chunk_actions(rows, cfg.chunk)
        return dict(
            x=x,
            a=a,
            mask=mask,
            proprio=ds.proprio(rows) if cfg.uses_proprio else None,
            state=ds.states[torch.as_tensor(rows)] if cfg.images and cfg.aux_weight > 0 else None,
            first=first,
            frame_index=frame_index,
            frame_run=frame_run,
        )

    def _draw(self, n: int, gen: torch.Generator) -> torch.Tensor:
        if self.weights is None:
            return torch.randint(len(self.ds), (n,), generator=gen)
        return torch.multinomial(self.weights, n, replacement=True, generator=gen)

    def batch(self, step: int, gen: torch.Generator, rng: np.random.Generator) -> dict:
        n, k = self.args.batch_size, self.args.run_length
        if k == 1:
            b = self._rows_batch(self.ds, self._draw(n, gen))
        else:
            rows = self.ds.runs_of(self._draw(n // k, gen), k)
            b = self._rows_batch(self.ds, rows.flatten(), torch.arange(n // k).repeat_interleave(k))
        if self.args.random_shift:
            b["x"] = random_shift(b["x"], self.args.random_shift, gen, groups=b["frame_run"])
        return b

    def loss(self, model: BCModel, b: dict):
        return model.loss(b["x"], b["a"], b["proprio"], b["state"], b["first"], b["mask"], b.get("frame_index"))

    def validate(self, model: BCModel, device: torch.device) -> dict:
        from policies.train.device import to_device

        if self.val is None:
            return {}
        g = torch.Generator().manual_seed(12345)
        out = []
        for _ in range(self.args.val_batches):
            rows = torch.randint(len(self.val), (self.args.batch_size,), generator=g)
            loss, parts = self.loss(model, to_device(self._rows_batch(self.val, rows), device))
            out.append(dict(loss=float(loss), **parts))
        return {k: float(np.mean([o[k] for o in out])) for k in out[0]}

    def data_card(self) -> list[dict]:
        return self.entries

    @property
    def policy_name(self) -> str:
        """the registered policy that runs this family's checkpoints (``--select-by rollouts``)"""
        return self.cfg.model


def train(args: Args) -> dict:
    return fit_selected(BCFamily(args), args)


def main(args: Args) -> int:
    return run_cli(
        train,
        args,
        ("model", "steps", "params", "train_episodes", "best_step", "best_val", "steps_per_second_this_run", "selection"),
    )


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
