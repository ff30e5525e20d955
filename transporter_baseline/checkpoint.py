"""Transporter checkpoints (``state_dict`` + config); shipped names ``transporter`` and
``transporter_goal`` resolve to ``transporter_baseline/checkpoints/<name>.pt``."""

from __future__ import annotations

import os

from policies.checkpoint_io import load_state, resolve_shipped
from transporter_baseline.config import TransporterConfig
from transporter_baseline.model import Transporter

SHIPPED_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "checkpoints")
SHIPPED = ("transporter", "transporter_goal")


def resolve(name_or_path: str) -> str:
    return resolve_shipped(name_or_path, {n: n + ".pt" for n in SHIPPED}, SHIPPED_DIR)


def save(path: str, model: Transporter, optimizer=None, step: int = 0, extra: dict | None = None) -> None:
    """state_dict + config (+ optimizer, step, extra), the same file layout as the predictive models."""
    from policies.predictive.checkpoint import save_checkpoint

    save_checkpoint(path, model, optimizer, step, extra)


def load(name_or_path: str) -> tuple[Transporter, dict]:
    data = load_state(resolve(name_or_path), what="hl-tasks Transporter")
    if data["kind"] != Transporter.kind:
        raise ValueError(f"{name_or_path}: a {data['kind']!r} checkpoint, not a Transporter")
    model = Transporter(TransporterConfig.from_dict(data["config"]))
    model.load_state_dict(data["state_dict"])
    return model.eval(), data
