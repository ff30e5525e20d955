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
    grasp_cond: bool = False
    """the predictor's conditioning also holds the grasp's poses at every step (``model.normalize_grasp``: where the
    held object was picked and where it is now, computed from s0 and the low-level actions like the transport),
    the predictor's form of the pick and place that condition the CVAE; off = the study's conditioning"""
    direct_path: bool = False
    """the decoder's input is the predictor's output plus a CVAE-style fuse network of [Enc(I_0), z_t, c_{t-1}]
    (``SVGPredictor.direct``, as wide as the CVAE's): beside the recurrent path, the one-shot path from I_0's encoding
    and the step's conditioning that the CVAE decodes its last frame through. Its last layer starts at zero, so a
    model grown with it (``SVGPredictor.grow_direct_path``) first predicts what the model it came from did; off = the
    study's architecture"""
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
    change_weight: float = 0.0
    """extra weight of the pixels that differ from I_0 in the target frame (``networks.weighted_sq_error``:
    each pixel's squared error times 1 + change_weight where the target's mean absolute RGB difference from
    I_0 exceeds ``CHANGE_THRESHOLD``). A moved object covers a few dozen of the 4,096 pixels: with the
    plain sum the loss hardly cares whether it is drawn (0 = the study's loss)"""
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
        d.setdefault("change_weight", 0.0)
        d.setdefault("transport_mask", False)
        d.setdefault("grasp_cond", False)
        d.setdefault("direct_path", False)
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


TRAINING_FIELDS = ("beta", "last_weight", "self_feed", "change_weight", "lr", "batch_size")

PRESETS = {
    "tiny": PredictiveConfig(enc_channels=(8, 16, 16), hidden=16, z_channels=2, batch_size=4),
    "small": PredictiveConfig(enc_channels=(16, 32, 64), hidden=32, z_channels=4, batch_size=16),
    "full": PredictiveConfig(enc_channels=(32, 64, 128), hidden=64, z_channels=8, batch_size=16),
}
