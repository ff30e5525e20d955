"""Typed configurations of the predictive models (stored in every checkpoint)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from hl_tasks import geometry as G

_CENTER = tuple(float(v) for v in (G.WORKSPACE_CENTER_WORLD - G.ROBOT_BASE_XYZ[:2]))


@dataclass(frozen=True)
class PredictiveConfig:
    image_size: int = 64
    enc_channels: tuple[int, ...] = (32, 64, 128)
    """encoder widths; each halves the resolution (64 -> 8 with three)"""
    hidden: int = 96
    """channels of the convolutional-LSTM predictor, prior and posterior"""
    z_channels: int = 8
    """channels of the latent z_t (a map at the feature resolution)"""
    action_dim: int = 5
    state_dim: int = 5
    high_action_dim: int = 6
    xy_center: tuple[float, float] = _CENTER
    """workspace centre in the base frame: gripper positions are fed as (xy - centre) / xy_scale"""
    xy_scale: float = float(G.WORKSPACE_HALF_EXTENT[0])
    delta_scale: float = 0.05
    """low-level displacements are fed divided by this (metres, radians)"""
    transport: bool = False
    """a third compositing source for the decoder: I_0 with the grasped object's pixels moved rigidly with the
    gripper since it closed, and a window around where they are now (``policies.predictive.transport``);
    off = the study's architecture"""
    transport_mask: bool = False
    """with ``transport``: the window also masks out the transported pixels that look like the table, so only
    the grasped object is moved (``Transport(mask_objects=True)``); no parameters"""
    beta: float = 1.0
    """weight of KL(posterior || prior) against the squared error summed over pixels and frames (SVG-LP's
    1e-4 is against the error averaged over pixels: 1e-4 x 64 x 64 x 3 is about 1; far smaller, the KL is
    free, the posterior carries the future and rollouts from the learned prior fail)"""
    last_weight: float = 1.0
    """weight of the last predicted frame's squared error (1 = the study's plain sum over frames). The planner
    scores only the last frame; above 1 the training spends more of the model on it (predictor only)"""
    self_feed: bool = False
    """training feeds the predictor and the learned prior the encoding of the model's own previous prediction,
    as the rollout does at test time, instead of the true previous frame (teacher forcing, the study's
    training); the posterior still sees the true frames. The last frame of a test rollout is predicted from
    19 predicted frames, a state teacher-forced training never visits (predictor only)"""
    lr: float = 5e-4
    batch_size: int = 16

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "PredictiveConfig":
        d = dict(d)
        d["enc_channels"] = tuple(d["enc_channels"])
        if "xy_center" in d:
            d["xy_center"] = tuple(d["xy_center"])
        d.setdefault("self_feed", False)
        d.setdefault("transport", False)
        d.setdefault("transport_mask", False)
        for k in REMOVED_FIELDS:  # options of earlier versions, all off in the checkpoints that still load
            if d.pop(k, None):
                raise ValueError(
                    f"a predictive checkpoint with {k} on: removed in the training-skeleton rework (the code is at commit 5af99c0)"
                )
        return cls(**d)

    def architecture(self) -> dict:
        """The fields that shape the network (the others only weight the loss or set the optimiser)."""
        d = self.to_dict()
        for k in TRAINING_FIELDS:
            d.pop(k)
        return d

    @property
    def feat_size(self) -> int:
        return self.image_size // (2 ** len(self.enc_channels))


TRAINING_FIELDS = ("beta", "last_weight", "self_feed", "lr", "batch_size")
REMOVED_FIELDS = ("grasp_cond", "direct_path", "change_weight")

PRESETS = {
    "tiny": PredictiveConfig(enc_channels=(8, 16, 16), hidden=16, z_channels=2, batch_size=4),
    "small": PredictiveConfig(enc_channels=(16, 32, 64), hidden=32, z_channels=4, batch_size=16),
    "full": PredictiveConfig(enc_channels=(32, 64, 128), hidden=64, z_channels=8, batch_size=16),
}
