"""Transporter checkpoints (``state_dict`` + config); shipped names ``transporter`` and
``transporter_goal`` resolve to ``transporter_baseline/checkpoints/<name>.pt``."""

from __future__ import annotations

import os

from policies.checkpoint_io import load_state, save_state
from transporter_baseline.config import TransporterConfig
from transporter_baseline.model import Transporter

SHIPPED_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "checkpoints")
SHIPPED = ("transporter", "transporter_goal")


def resolve(name_or_path: str) -> str:
    if name_or_path in SHIPPED:
        path = os.path.join(SHIPPED_DIR, name_or_path + ".pt")
        if not os.path.exists(path):
            raise FileNotFoundError(f"shipped checkpoint {name_or_path!r} not found at {path}")
        return path
    if not os.path.exists(name_or_path):
        raise FileNotFoundError(f"checkpoint {name_or_path!r}: no such file (shipped names: {list(SHIPPED)})")
    return name_or_path


def save(path: str, model: Transporter, optimizer=None, step: int = 0, extra: dict | None = None) -> None:
    data = dict(kind=model.kind, config=model.cfg.to_dict(), state_dict=model.state_dict(), step=step, extra=extra or {})
    if optimizer is not None:
        data["optimizer"] = optimizer.state_dict()
    save_state(path, data)


def load(name_or_path: str) -> tuple[Transporter, dict]:
    data = load_state(resolve(name_or_path), what="hl-tasks Transporter")
    if data["kind"] != Transporter.kind:
        raise ValueError(f"{name_or_path}: a {data['kind']!r} checkpoint, not a Transporter")
    model = Transporter(TransporterConfig.from_dict(data["config"]))
    model.load_state_dict(data["state_dict"])
    return model.eval(), data
