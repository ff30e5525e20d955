"""Typed configurations of the Transporter networks (stored in every checkpoint)."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class TransporterConfig:
    grid: int = 64
    """heightmap side (pixels) over the 0.4 m workspace: 6.25 mm per pixel at 64"""
    pick_rotations: int = 8
    """gripper yaws scored by the attention module, over pi (parallel jaws are symmetric)"""
    place_rotations: int = 36
    """relative yaws (place - pick) scored by the transport module, over 2 pi (36 as published)"""
    crop: int = 25
    """side (pixels, odd) of the query crop around the pick"""
    width: int = 16
    """channels of the fully convolutional networks"""
    blocks: int = 3
    """residual blocks (dilations 1, 2, 4, 8, ...) per network"""
    features: int = 8
    """channels of the transport's key and query features"""
    goal_conditioned: bool = False
    """goal-split (Seita et al. 2021): goal-image features fused into both streams"""
    lr: float = 1e-3
    batch_size: int = 4

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "TransporterConfig":
        return cls(**d)


PRESETS = {
    "tiny": TransporterConfig(width=8, blocks=2, features=4, pick_rotations=4, place_rotations=8, crop=15, batch_size=2),
    "cpu": TransporterConfig(pick_rotations=6, place_rotations=12),
    "paper": TransporterConfig(
        grid=160, width=64, blocks=6, features=3 * 16, pick_rotations=16, place_rotations=36, crop=65, batch_size=1
    ),
}
"""``cpu`` (the default): 64x64 heightmap (6.25 mm pixels), 6 pick yaws (30 degrees over pi), 12 relative
place yaws (30 degrees), 16-wide networks of 3 dilated residual blocks, 25-pixel query crop, batch 4:
about 0.3 s a step on one core. ``paper``: the published sizes (36 place rotations, 160 px, 64-wide
networks); it builds and runs but is far too slow to train on this CPU."""
