"""Behaviour-cloning models: an encoder of the input, then one Gaussian action head for all.

| name | input | encoder |
|---|---|---|
| ``bc_state`` | state vector | none (normalised state) |
| ``bc_lstm`` | last 5 states | 2-layer LSTM (hidden 32), last output projected back to the state size (+ the current state) |
| ``bc_transformer`` | last 5 states | causal encoder-decoder transformer (d 32, 1 + 1 layers, 2 heads), last token projected back (+ the current state) |
| ``bc_cnn`` | RGB-D image + robot state | CNN (spatial soft-argmax with each map's spread, elongation and peak) to a 128-d feature, robot state appended |
| ``bc_cnn_lstm`` | last 5 images + robot state | the CNN on each, then the LSTM (+ the current feature) |
| ``bc_cnn_transformer`` | last 5 images + robot state | the CNN on each, then the transformer (+ the current feature) |

(The "+" parts and the soft-argmax are ``BCConfig.residual``, ``proprio`` and ``encoder``, and image models are
trained with an auxiliary read-out of the scene state, ``aux_weight``; image models can also see the episode's
first image, ``first_frame``, their head can see the read-out instead of the feature, ``bottleneck``, and any
model can train with beta-NLL, ``nll_beta``: deviations from the study, see docs/bc.md.)

The head is an MLP to a latent and a diagonal Gaussian over the action (mean and log standard
deviation). Loss: ``-log N(a | mu, sigma) - alpha * H(N) + lambda * ||w||^2``. Steps before the
episode start are zero inputs (all-zero rows) and are encoded as zeros. The input normalisation is in
buffers, so ``state_dict`` + config is the whole model (no batch size or window baked in).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from hl_tasks import geometry as G
from policies.bc import env as E
from policies.bc import readout as R

MODELS = ("bc_state", "bc_lstm", "bc_transformer", "bc_cnn", "bc_cnn_lstm", "bc_cnn_transformer")
IMAGE_MODELS = ("bc_cnn", "bc_cnn_lstm", "bc_cnn_transformer")
SEQUENCE_MODELS = ("bc_lstm", "bc_transformer", "bc_cnn_lstm", "bc_cnn_transformer")
LSTM_MODELS = ("bc_lstm", "bc_cnn_lstm")
ENCODERS = ("keypoints", "conv")
REMOVED_OPTIONS = ("hand_camera", "fovea")
"""``BCConfig`` fields of earlier versions (the eye-in-hand camera and the fovea views): ``from_dict`` drops them when
off and refuses a config with one on"""


@dataclass(frozen=True)
class BCConfig:
    model: str = "bc_state"
    state_dim: int = E.POLICY_STATE_DIM
    action_dim: int = E.ACTION_DIM
    window: int = 5
    """steps seen by the sequence models (1 for the others)"""
    obs_steps: int = 1
    """the state MLP (``bc_state``): the last K states side by side, zeros before the episode's start (Diffusion
    Policy's ``n_obs_steps`` = 2, robomimic's frame stacking); with K = 2 it sees how the object moved since the last
    step (a rolling football's velocity, which one state of this setting lacks); 1: the study's single state"""
    head_hidden: int = 64
    latent: int = 32
    lstm_hidden: int = 32
    lstm_layers: int = 2
    d_model: int = 32
    heads: int = 2
    feature: int = 128
    """CNN feature size"""
    encoder: str = "keypoints"
    """image encoder: ``keypoints`` (``KeypointCNN``: convolutions at half resolution, a spatial soft-argmax
    per map with the map's spread, elongation and peak, a linear layer to ``feature``; the soft-argmax is
    robomimic's and Levine et al.'s choice for manipulation) or ``conv`` (``ImageCNN``: four strided
    convolutions and a linear layer, the study's plain CNN)"""
    proprio: bool = True
    """image models also see the robot's own state (the relocation setting: joint positions and TCP pose,
    ``policies.bc.env.PROPRIO_INDEX``; the cube setting: the TCP's position and velocity and the fingers' opening,
    ``policies.bc.cube_env.CUBE_PROPRIO_INDEX``), as robomimic's, Diffusion Policy's and ManiSkill's image policies
    do; the object and the goal (and the target's kind) come from the image only"""
    aux_weight: float = 1.0
    """image models: weight of an auxiliary loss during training, the squared error of a linear read-out
    of the image feature against the scene part of the (normalised) policy state (``policies.bc.env.AUX_INDEX``:
    goal, object position, TCP-to-object and object-to-goal vectors, folded yaw, kind); it teaches the
    encoder where things are (Levine et al. 2016 pretrain their soft-argmax encoder on object poses the
    same way). The policy never sees those numbers; 0 turns it off"""
    first_frame: bool = False
    """image models also see the episode's first image (stacked on the current image's channels): the goal
    disc and the object are in plain view there, while later the arm and the carried object cover the goal
    for much of the episode (a read-out of the goal from the current image alone is off by 2.4-2.7 cm on
    held-out frames, from the two images by 0.3 cm; docs/bc.md)"""
    bottleneck: bool = False
    """image models: the head (and the window encoder of the image-sequence models) sees the auxiliary read-out of
    the scene state (``policies.bc.env.AUX_INDEX``, 16 normalised numbers: goal, object position, TCP-to-object and
    object-to-goal vectors, folded yaw, kind) instead of the 128-d image feature, beside the robot state: the
    state models' input, estimated from the images. The decision can then depend only on where things are, not on
    whatever else in the demo images goes with the expert's action (the causal confusion of de Haan et al. 2019).
    Needs ``aux_weight`` > 0 (which makes the read-out the scene state); off = the study's architecture"""
    residual: bool = True
    """sequence models add the window encoder's projected output to the current step's feature (the output
    layer starts at zero, so training starts from the single-step model); without it the current state reaches
    the head only through the 32-wide LSTM / transformer"""
    image_size: int = G.DEFAULT_IMAGE_SIZE
    image_channels: int = 4
    """channels of the camera's image (RGB-D)"""
    log_std_range: tuple[float, float] = (-4.0, 1.0)
    """bounds of the predicted log standard deviation (normalised action units)"""
    alpha: float = 1e-3
    """entropy weight"""
    nll_beta: float = 0.0
    """beta-NLL (Seitzer et al. 2022): each action dimension's negative log-likelihood is weighted by its
    predicted variance to the power beta, held constant (no gradient). 0 is the plain NLL of the study; with
    1 the mean's gradient is the squared error's, whatever the predicted variance. With the plain NLL the
    mean's gradient is scaled by 1 / sigma^2 (300-3,000 here), so the encoder learns from the dimensions the
    head is most certain of and the auxiliary read-out's gradient is ~1,000 times weaker than the action's"""
    l2: float = 1e-6
    """weight of the squared L2 norm of the weights"""
    gmm_modes: int = 0
    """the head's distribution: 0, one diagonal Gaussian (the study's); K > 0, a mixture of K diagonal Gaussians with
    learned weights (robomimic's GMM policy, its default K = 5), trained by the mixture's negative log-likelihood
    alone (no entropy term, no beta weighting); the policy acts with the most probable mode's mean, so two modes of
    the demos (turn on or stop, close or wait) are not averaged into an action neither takes. Single actions only"""
    chunk: int = 1
    """actions predicted per step (action chunking, Zhao et al. 2023): the head's Gaussian is over the next ``chunk``
    actions of the demo; steps past the demo's end are masked out of the loss. The policy executes the temporal
    ensemble of the overlapping chunks (``policies.bc.chunking``); 1 is the study's single action"""
    readout: str = "relative"
    """image models of the relocation setting, what the auxiliary read-out asks of the image
    (``policies.bc.readout``): ``relative``, the scene part of the policy state whole (hand-relative vectors and
    the yaw relative to the hand included), or ``absolute``, what the image shows by itself (goal, object
    position, the object's absolute yaw as sin / cos 2θ with no yaw loss for footballs, kind); with ``bottleneck``
    the hand-relative features are then computed from that read-out and the robot's own state (needs ``proprio``),
    and the action's loss stops at the read-out: the encoder learns to see the scene, the head to act on what it sees"""
    setting: str = "relocate"
    """``relocate`` (HLRelocate-v1's converted demos: the policy state of ``policies.bc.env``, RGB-D images) or
    ``cube`` (HLCubeToGoal-v1, the study's own setting: its 25-number state, 96x96 RGB; ``policies.bc.cube_env``)"""

    def __post_init__(self):
        if self.model not in MODELS:
            raise ValueError(f"unknown BC model {self.model!r}; choose from {MODELS}")
        if self.encoder not in ENCODERS:
            raise ValueError(f"unknown image encoder {self.encoder!r}; choose from {ENCODERS}")
        if self.chunk < 1:
            raise ValueError(f"chunk must be at least 1, got {self.chunk}")
        if self.obs_steps < 1 or (self.obs_steps > 1 and self.model != "bc_state"):
            raise ValueError(
                f"obs_steps stacks the last states of the state MLP: 1, or more with bc_state (got {self.obs_steps} "
                f"with {self.model}; the sequence models have their window)"
            )
        if self.sequence and self.window < 2:
            raise ValueError(f"a sequence model's window holds at least 2 steps, got {self.window} (1 is the single-step model)")
        if self.lstm_hidden < 1:
            raise ValueError(f"lstm_hidden must be a positive width, got {self.lstm_hidden}")
        if self.gmm_modes < 0:
            raise ValueError(f"gmm_modes must be 0 (one Gaussian) or a number of modes, got {self.gmm_modes}")
        if self.gmm_modes and (self.chunk > 1 or self.nll_beta > 0):
            raise ValueError(
                "gmm_modes > 0 is a mixture over single actions trained by its plain likelihood: "
                f"it takes chunk=1 and nll_beta=0 (got chunk={self.chunk}, nll_beta={self.nll_beta})"
            )
        from policies.bc.cube_env import SETTINGS

        if self.setting not in SETTINGS:
            raise ValueError(f"unknown BC setting {self.setting!r}; choose from {SETTINGS}")
        if self.setting == "cube" and self.images and (self.aux_weight > 0 or self.first_frame or self.bottleneck):
            raise ValueError(
                "aux_weight, first_frame and bottleneck are the relocation setting's (its scene read-out and first frame); "
                "the cube setting's image models see the image (and with proprio the robot's own state)"
            )
        from policies.bc.readout import READOUTS

        if self.readout not in READOUTS:
            raise ValueError(f"unknown read-out {self.readout!r}; choose from {READOUTS}")
        if self.readout != "relative" and self.images and self.aux_weight <= 0:
            raise ValueError(
                f"readout={self.readout!r} is what the auxiliary read-out asks of the image: it needs aux_weight > 0"
            )
        if self.uses_absolute_readout and self.bottleneck and not self.proprio:
            raise ValueError(
                "readout='absolute' with bottleneck=True computes the hand-relative features from the read-out and the "
                "robot's own state: it needs proprio=True"
            )
        if self.bottleneck and self.images and self.aux_weight <= 0:
            raise ValueError("bottleneck=True feeds the head the auxiliary read-out of the scene state: it needs aux_weight > 0")

    @property
    def images(self) -> bool:
        return self.model in IMAGE_MODELS

    @property
    def sequence(self) -> bool:
        return self.model in SEQUENCE_MODELS

    @property
    def uses_proprio(self) -> bool:
        return self.images and self.proprio

    @property
    def proprio_index(self) -> list[int]:
        """the robot's own state in this setting's state vector (``policies.bc.cube_env.proprio_index``)"""
        from policies.bc.cube_env import proprio_index

        return proprio_index(self.setting)

    @property
    def uses_first_frame(self) -> bool:
        return self.images and self.first_frame

    @property
    def uses_bottleneck(self) -> bool:
        return self.images and self.bottleneck

    @property
    def uses_absolute_readout(self) -> bool:
        return self.images and self.readout == "absolute"

    @property
    def input_window(self) -> int:
        return self.window if self.sequence else self.obs_steps

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "BCConfig":
        d = dict(d)
        for key in REMOVED_OPTIONS:  # options of earlier versions: a checkpoint with one of them off is the model without it
            if d.pop(key, False):
                raise ValueError(
                    f"this BC checkpoint was trained with {key}=True, an option removed in the training-skeleton "
                    f"rework (git history at commit 5af99c0 has it); this version cannot run it"
                )
        d["log_std_range"] = tuple(d.get("log_std_range", (-4.0, 1.0)))
        # checkpoints written before these options existed hold the earlier architecture
        d.setdefault("encoder", "conv")
        d.setdefault("proprio", False)
        d.setdefault("residual", False)
        d.setdefault("aux_weight", 0.0)
        d.setdefault("first_frame", False)
        d.setdefault("nll_beta", 0.0)
        d.setdefault("bottleneck", False)
        d.setdefault("chunk", 1)
        d.setdefault("setting", "relocate")
        d.setdefault("readout", "relative")
        d.setdefault("gmm_modes", 0)
        d.setdefault("obs_steps", 1)
        return cls(**d)


class ImageCNN(nn.Module):
    """Four strided convolutions (16, 32, 64, 64 channels; MAGICAL-style, narrower first layers for CPU
    training) and a linear layer to ``feature``."""

    def __init__(self, channels: int, size: int, feature: int):
        super().__init__()
        self.convs = nn.Sequential(
            nn.Conv2d(channels, 16, 5, stride=2, padding=2),
            nn.ReLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(32, 64, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=2, padding=1),
            nn.ReLU(),
        )
        self.fc = nn.Linear(64 * (size // 16) ** 2, feature)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.fc(self.convs(x).flatten(1)))


class KeypointCNN(nn.Module):
    """Three convolutions (16, 16, 32 channels; the first strided, so 32x32 maps for a 64x64 image), then,
    per map, the spatial softmax's moments and its strongest response, and a linear layer to ``feature``.

    Per map: the expected image coordinates (x, y: where, to a fraction of a pixel; Levine et al.'s
    spatial soft-argmax), the spread of the distribution and its elongation as a double angle
    ``((var_x - var_y), 2 cov) / (var_x + var_y)`` (a map that fires on an elongated object says how it is
    turned, modulo a half-turn: the parallel gripper's own symmetry), and the map's maximum before the
    softmax (what is there: a soft-argmax alone says where a feature is even when it is absent)."""

    per_map = 6

    def __init__(self, channels: int, size: int, feature: int, maps: int = 32):
        super().__init__()
        self.convs = nn.Sequential(
            nn.Conv2d(channels, 16, 5, stride=2, padding=2),
            nn.ReLU(),
            nn.Conv2d(16, 16, 3, padding=1),
            nn.ReLU(),
            nn.Conv2d(16, maps, 3, padding=1),
        )
        side = (size + 1) // 2
        lin = torch.linspace(-1.0, 1.0, side)
        gx, gy = lin[None, :].expand(side, side).reshape(-1), lin[:, None].expand(side, side).reshape(-1)
        # the five raw moments' weights as one (5, side * side) matrix: a single product per batch, which costs a
        # fraction of five broadcast products and their sums (and of their backward passes)
        self.register_buffer("moment_weights", torch.stack([gx, gy, gx * gx, gy * gy, gx * gy]), persistent=False)
        self.fc = nn.Linear(self.per_map * maps, feature)

    def keypoints(self, x: torch.Tensor) -> torch.Tensor:
        """(n, maps, 6): x, y, spread, elongation cos / sin of the double angle, peak."""
        h = self.convs(x).flatten(2)  # (n, maps, side * side)
        p = torch.softmax(h, dim=-1)
        mx, my, mxx, myy, mxy = F.linear(p, self.moment_weights).unbind(-1)
        vx = mxx - mx * mx
        vy = myy - my * my
        cxy = mxy - mx * my
        tot = (vx + vy).clamp_min(1e-6)
        peak = h.max(-1).values  # the gradient goes to one maximum (amax would split it over ties, at 3x the cost)
        return torch.stack([mx, my, tot.sqrt(), (vx - vy) / tot, 2 * cxy / tot, peak], dim=-1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.fc(self.keypoints(x).flatten(1)))


class CausalTransformer(nn.Module):
    """Encoder-decoder over a window (decoder input = the same window), causal masks on both sides."""

    def __init__(self, in_dim: int, d_model: int, heads: int, out_dim: int, window: int):
        super().__init__()
        self.inp = nn.Linear(in_dim, d_model)
        pos = torch.arange(window)[:, None] / (10000 ** (torch.arange(0, d_model, 2)[None] / d_model))
        pe = torch.zeros(window, d_model)
        pe[:, 0::2], pe[:, 1::2] = torch.sin(pos), torch.cos(pos)
        self.register_buffer("pe", pe, persistent=False)
        self.tf = nn.Transformer(
            d_model, heads, num_encoder_layers=1, num_decoder_layers=1, dim_feedforward=2 * d_model, dropout=0.0, batch_first=True
        )
        self.out = nn.Linear(d_model, out_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        w = x.shape[1]
        h = self.inp(x) + self.pe[-w:]
        mask = nn.Transformer.generate_square_subsequent_mask(w)
        y = self.tf(h, h, src_mask=mask, tgt_mask=mask, memory_mask=mask)
        return self.out(y[:, -1])


class LSTMEncoder(nn.Module):
    def __init__(self, in_dim: int, hidden: int, layers: int, out_dim: int):
        super().__init__()
        self.lstm = nn.LSTM(in_dim, hidden, num_layers=layers, batch_first=True)
        self.out = nn.Linear(hidden, out_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y, _ = self.lstm(x)  # the state starts at zero for every window: no batch size stored
        return self.out(y[:, -1])


class BCModel(nn.Module):
    kind = "bc"

    def __init__(self, cfg: BCConfig):
        super().__init__()
        self.cfg = cfg
        self.register_buffer("state_mean", torch.zeros(cfg.state_dim))
        self.register_buffer("state_std", torch.ones(cfg.state_dim))
        self.register_buffer("image_mean", torch.zeros(cfg.image_channels))
        self.register_buffer("image_std", torch.ones(cfg.image_channels))
        feat = cfg.feature if cfg.images else cfg.state_dim
        # the read-out of the scene state from the image feature (``aux``): modules draw their initial weights from
        # the seed in the order they are made, and each architecture keeps the order it was measured with
        aux_in, aux_out = feat, (R.ABSOLUTE_DIM if cfg.uses_absolute_readout else len(E.AUX_INDEX))
        step = feat  # the per-step encoding a sequence model's window encoder sees
        if cfg.uses_bottleneck:
            self.aux, step, feat = nn.Linear(aux_in, aux_out), aux_out, len(E.AUX_INDEX)
        if cfg.images:
            cnn = KeypointCNN if cfg.encoder == "keypoints" else ImageCNN
            self.cnn = cnn(cfg.image_channels * (2 if cfg.first_frame else 1), cfg.image_size, cfg.feature)
        if cfg.model in LSTM_MODELS:
            self.seq = LSTMEncoder(step, cfg.lstm_hidden, cfg.lstm_layers, feat)
        elif cfg.model in ("bc_transformer", "bc_cnn_transformer"):
            self.seq = CausalTransformer(step, cfg.d_model, cfg.heads, feat, cfg.window)
        if cfg.sequence and cfg.residual:
            nn.init.zeros_(self.seq.out.weight)
            nn.init.zeros_(self.seq.out.bias)
        head_in = feat * cfg.obs_steps + (len(cfg.proprio_index) if cfg.uses_proprio else 0)
        self.head = nn.Sequential(
            nn.Linear(head_in, cfg.head_hidden), nn.ReLU(), nn.Linear(cfg.head_hidden, cfg.latent), nn.ReLU()
        )
        if cfg.images and cfg.aux_weight > 0 and not cfg.uses_bottleneck:
            self.aux = nn.Linear(aux_in, aux_out)
        out = cfg.action_dim * cfg.chunk * max(1, cfg.gmm_modes)
        self.mu = nn.Linear(cfg.latent, out)
        self.log_std = nn.Linear(cfg.latent, out)
        if cfg.gmm_modes:
            self.mode_logits = nn.Linear(cfg.latent, cfg.gmm_modes)

    def set_normalization(self, state_mean, state_std, image_mean=None, image_std=None) -> None:
        self.state_mean.copy_(torch.as_tensor(state_mean, dtype=torch.float32))
        self.state_std.copy_(torch.as_tensor(state_std, dtype=torch.float32).clamp_min(1e-3))
        if image_mean is not None:
            self.image_mean.copy_(torch.as_tensor(image_mean, dtype=torch.float32))
            self.image_std.copy_(torch.as_tensor(image_std, dtype=torch.float32).clamp_min(1e-3))

    def _features(self, x: torch.Tensor, first: torch.Tensor | None = None) -> torch.Tensor:
        """(n, D) states or (n, C, H, W) images (C = 4, the scene camera's RGB-D; and the episode's first images
        ``first``, (n, C, H, W), with ``cfg.first_frame``) -> (n, F); all-zero inputs (padding) -> zeros."""
        pad = x.flatten(1).abs().sum(1) == 0
        if self.cfg.images:
            c = self.cfg.image_channels
            if x.shape[1] != c:
                raise ValueError(
                    f"{self.cfg.model}: image input has {x.shape[1]} channels, expected {c} (the scene camera's "
                    f"{'RGB' if self.cfg.setting == 'cube' else 'RGB-D'})"
                )
            scene = (x - self.image_mean[:, None, None]) / self.image_std[:, None, None]
            if self.cfg.first_frame:
                scene = torch.cat([scene, (first - self.image_mean[:, None, None]) / self.image_std[:, None, None]], dim=1)
            f = self.cnn(scene)
            if self.cfg.uses_bottleneck:
                f = self.aux(f)
        else:
            f = (x - self.state_mean) / self.state_std
        return f * (~pad).to(f.dtype)[:, None]

    def forward(
        self,
        x: torch.Tensor,
        proprio: torch.Tensor | None = None,
        first: torch.Tensor | None = None,
        readout: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and log standard deviation (n, A) of the action (of a mixture's most probable mode); ``x`` is
        (n, window, ...) for sequence models, (n, obs_steps, D) for a state MLP with ``cfg.obs_steps`` > 1 and (n, ...)
        for the others; ``proprio`` (n, P), the robot's state now (``cfg.proprio_index`` of the state),
        is required by image models with ``cfg.proprio``, and ``first`` (n, C, H, W), the episode's first
        image, by image models with ``cfg.first_frame``. ``readout`` (n, R): single-step models with the absolute
        read-out as the bottleneck decide from this read-out instead of their own of ``x`` (``x`` is then unused)."""
        mu, log_std, _, logits = self._forward(x, proprio, first, readout)
        if logits is None:
            return mu, log_std
        k = logits.argmax(-1)[:, None, None].expand(-1, 1, self.cfg.action_dim)
        A = self.cfg.action_dim
        return mu.view(len(mu), -1, A).gather(1, k)[:, 0], log_std.view(len(mu), -1, A).gather(1, k)[:, 0]

    def _forward(
        self,
        x: torch.Tensor,
        proprio: torch.Tensor | None,
        first: torch.Tensor | None = None,
        readout: torch.Tensor | None = None,
        frame_index: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """Mean, log standard deviation (n, A * chunk, or n, K * A for a mixture of K modes), the current step's
        encoded input (n, F; with ``cfg.bottleneck`` the read-out of the scene state), and the mixture's mode
        logits (n, K; None for one Gaussian). With ``frame_index`` (n, window; sequence models), ``x`` holds the
        distinct frames (U, ...) of the windows (and ``first`` theirs), each encoded once, and the index names each
        window's frames among them (-1: a zero frame before the episode's start; ``BCDataset.shared_frames``)."""
        takes_readout = self.cfg.uses_absolute_readout and self.cfg.uses_bottleneck and not self.cfg.sequence
        if frame_index is not None and not self.cfg.sequence:
            raise ValueError(f"{self.cfg.model}: only sequence models take shared frames (frame_index)")
        if readout is not None and not takes_readout:
            raise ValueError(
                f"{self.cfg.model}: only a single-step model with the absolute read-out as its bottleneck takes a read-out"
            )
        if self.cfg.uses_first_frame and first is None and readout is None:
            raise ValueError(f"{self.cfg.model} with first_frame=True needs the episode's first image (first)")
        if readout is not None:
            now = readout
            f = self._scene(now, proprio)
        elif self.cfg.sequence:
            if frame_index is not None:
                shared = self._features(x, first)
                f = shared[frame_index.clamp_min(0)] * (frame_index >= 0)[..., None].to(shared.dtype)
            else:
                n, w = x.shape[:2]
                fw = None
                if self.cfg.uses_first_frame:
                    fw = first[:, None].expand(n, w, *first.shape[1:]).reshape(n * w, *first.shape[1:])
                f = self._features(x.reshape(n * w, *x.shape[2:]), fw).reshape(n, w, -1)
            now = f[:, -1]
            stop = self.cfg.uses_bottleneck and self.cfg.uses_absolute_readout  # the read-outs, not the encoder, train on
            f = self.seq(f.detach() if stop else f) + (self._scene(now, proprio) if self.cfg.residual else 0.0)
        elif self.cfg.obs_steps > 1:  # the stacked states, side by side
            n, k = x.shape[:2]
            steps = self._features(x.reshape(n * k, *x.shape[2:])).reshape(n, k, -1)
            now, f = steps[:, -1], steps.flatten(1)
        else:
            now = self._features(x, first)
            f = self._scene(now, proprio)
        if self.cfg.uses_proprio:
            if proprio is None:
                raise ValueError(f"{self.cfg.model} with proprio=True needs the robot state (proprio) beside the images")
            idx = self.cfg.proprio_index
            f = torch.cat([f, (proprio - self.state_mean[idx]) / self.state_std[idx]], dim=-1)
        h = self.head(f)
        lo, hi = self.cfg.log_std_range
        logits = self.mode_logits(h) if self.cfg.gmm_modes else None
        return self.mu(h), self.log_std(h).clamp(lo, hi), now, logits

    def _scene(self, now: torch.Tensor, proprio: torch.Tensor | None) -> torch.Tensor:
        """The head's view of the current step's encoding: with the absolute read-out as the bottleneck, the scene
        part of the policy state computed from it and the robot's own state (``policies.bc.readout.scene_features``);
        otherwise the encoding itself."""
        if self.cfg.uses_bottleneck and self.cfg.uses_absolute_readout:  # the encoder learns from the read-out's loss
            return R.scene_features(now.detach(), proprio, self.state_mean, self.state_std)
        return now

    def read_scene(self, x: torch.Tensor, first: torch.Tensor | None = None) -> torch.Tensor:
        """The auxiliary read-out (n, R) of the current images ``x`` (n, C, H, W): normalised numbers in the order of
        ``policies.bc.env.AUX_INDEX`` (``relative``) or ``policies.bc.readout.ABSOLUTE_NAMES`` (``absolute``);
        differentiable (wrap it in ``torch.no_grad`` to read only)."""
        if not hasattr(self, "aux"):
            raise ValueError(f"{self.cfg.model} has no scene read-out (an image model with aux_weight > 0 has one)")
        f = self._features(x, first)
        return f if self.cfg.uses_bottleneck else self.aux(f)

    def loss(
        self,
        x: torch.Tensor,
        a: torch.Tensor,
        proprio: torch.Tensor | None = None,
        state: torch.Tensor | None = None,
        first: torch.Tensor | None = None,
        mask: torch.Tensor | None = None,
        frame_index: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, dict]:
        """Training loss of a batch; ``a`` is (n, A), or (n, chunk, A) with ``mask`` (n, chunk) marking the steps
        inside the demo for chunking models; ``state`` (n, D), the current policy state, is the auxiliary target of
        image models with ``aux_weight`` > 0 (required by them, unused by the others); ``frame_index``: shared
        frames, as in ``_forward``. ``mse`` is the error of the first (executed) action's mean."""
        mu, log_std, now, logits = self._forward(x, proprio, first, frame_index=frame_index)
        if logits is not None:
            fit, nll, ent, parts = self._mixture_terms(mu, log_std, logits, a)
        elif self.cfg.chunk == 1:  # single actions: the study's loss as it was written, without the chunk's weights
            dist = torch.distributions.Normal(mu, log_std.exp())
            nll = -dist.log_prob(a).sum(-1).mean()
            fit = nll if self.cfg.nll_beta == 0 else beta_nll(mu, log_std, a, self.cfg.nll_beta)
            ent = dist.entropy().sum(-1).mean()
            parts = dict(mse=float(F.mse_loss(mu.detach(), a)))
        else:
            fit, nll, ent, parts = self._chunk_terms(mu, log_std, a, mask)
        l2 = sum((p**2).sum() for n, p in self.named_parameters() if p.dim() > 1)
        loss = fit - self.cfg.alpha * ent + self.cfg.l2 * l2
        parts.update(nll=float(nll.detach()), entropy=float(ent.detach()))
        return self._with_aux(loss, parts, now, state)

    def _mixture_terms(self, mu, log_std, logits, a):
        """A mixture's NLL (its fit: no beta weighting), a zero entropy (none in closed form; robomimic's GMM has no
        entropy term either) and the most probable mode's squared error."""
        A = self.cfg.action_dim
        mu, log_std = mu.view(len(mu), -1, A), log_std.view(len(mu), -1, A)
        comp = torch.distributions.Independent(torch.distributions.Normal(mu, log_std.exp()), 1)
        mix = torch.distributions.MixtureSameFamily(torch.distributions.Categorical(logits=logits), comp)
        nll = -mix.log_prob(a).mean()
        k = logits.argmax(-1)[:, None, None].expand(-1, 1, A)
        parts = dict(mse=float(F.mse_loss(mu.gather(1, k)[:, 0].detach(), a)))
        return nll, nll, torch.zeros((), dtype=mu.dtype, device=mu.device), parts

    def _chunk_terms(self, mu, log_std, a, mask):
        """The chunk's NLL (each row's valid steps sharing one sample's weight), entropy and errors."""
        K, A = self.cfg.chunk, self.cfg.action_dim
        a = a.reshape(len(a), K, A)
        w = torch.ones(len(a), K, dtype=mu.dtype, device=mu.device) if mask is None else mask.to(mu.dtype)
        w = w / w.sum(1, keepdim=True).clamp_min(1.0)  # a row's valid steps share one sample's weight
        mu, log_std = mu.reshape(-1, K, A), log_std.reshape(-1, K, A)
        dist = torch.distributions.Normal(mu, log_std.exp())
        nll_steps = -dist.log_prob(a).sum(-1)  # (n, K)
        nll = (nll_steps * w).sum(1).mean()
        if self.cfg.nll_beta == 0:
            fit = nll
        else:
            fit = (beta_nll_terms(mu, log_std, a, self.cfg.nll_beta) * w).sum(1).mean()
        ent = (dist.entropy().sum(-1) * w).sum(1).mean()
        sq = ((mu.detach() - a) ** 2).mean(-1)
        parts = dict(
            mse=float(F.mse_loss(mu[:, 0].detach(), a[:, 0])), chunk_mse=float((sq * (w > 0)).sum() / (w > 0).sum().clamp_min(1))
        )
        return fit, nll, ent, parts

    def _with_aux(self, loss, parts, now, state):
        """The auxiliary read-out's error added to ``loss`` (image models with ``aux_weight`` > 0)."""
        if hasattr(self, "aux"):
            if state is None:
                raise ValueError(f"{self.cfg.model} with aux_weight > 0 needs the policy state as its training target")
            pred = now if self.cfg.uses_bottleneck else self.aux(now)
            if self.cfg.uses_absolute_readout:
                aux = R.absolute_loss(pred, state, self.state_mean, self.state_std)
            else:
                idx = E.AUX_INDEX
                aux = F.mse_loss(pred, (state[:, idx] - self.state_mean[idx]) / self.state_std[idx])
            loss = loss + self.cfg.aux_weight * aux
            parts["aux_mse"] = float(aux.detach())
        return loss, parts

    @torch.no_grad()
    def act(
        self,
        x: torch.Tensor,
        proprio: torch.Tensor | None = None,
        first: torch.Tensor | None = None,
        readout: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The mean action (n, A), or the mean chunk (n, chunk, A) of a chunking model, clipped to the normalised
        action box (``readout``: as in ``forward``)."""
        mu, _ = self(x, proprio, first, readout)
        mu = mu.clamp(-1.0, 1.0)
        return mu if self.cfg.chunk == 1 else mu.reshape(len(mu), self.cfg.chunk, self.cfg.action_dim)


def beta_nll_terms(mu: torch.Tensor, log_std: torch.Tensor, a: torch.Tensor, beta: float) -> torch.Tensor:
    """``beta_nll`` per step of a chunk: (n, K) from (n, K, A) inputs."""
    nll = -torch.distributions.Normal(mu, log_std.exp()).log_prob(a)
    return (nll * (2 * beta * log_std).exp().detach()).sum(-1)


def beta_nll(mu: torch.Tensor, log_std: torch.Tensor, a: torch.Tensor, beta: float) -> torch.Tensor:
    """The negative log-likelihood of ``a`` under N(mu, sigma), each dimension weighted by sigma^(2 beta)
    without gradient (``BCConfig.nll_beta``): summed over dimensions, averaged over the batch."""
    nll = -torch.distributions.Normal(mu, log_std.exp()).log_prob(a)
    return (nll * (2 * beta * log_std).exp().detach()).sum(-1).mean()


def num_params(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


__all__ = ["BCConfig", "BCModel", "MODELS", "IMAGE_MODELS", "SEQUENCE_MODELS", "num_params"]
