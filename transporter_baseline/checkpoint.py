"""Transporter checkpoints (``state_dict`` + config + card); shipped names ``transporter`` and
``transporter_goal`` (the registry ``policies.train.zoo``)."""

from __future__ import annotations

from policies.train.checkpoint_io import load_typed
from transporter_baseline.config import TransporterConfig
from transporter_baseline.model import Transporter


def load(name_or_path: str) -> tuple[Transporter, dict]:
    return load_typed(name_or_path, Transporter, TransporterConfig, "hl-tasks Transporter")
