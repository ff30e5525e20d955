"""Atomic checkpoint files: a dict of tensors and plain data (``state_dict`` + config + progress),
never pickled modules; read back with ``weights_only=True``."""

from __future__ import annotations

import os

import torch


def save_state(path: str, data: dict) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + ".tmp"
    torch.save(data, tmp)
    os.replace(tmp, path)


def save_model(path: str, model, optimizer=None, step: int = 0, extra: dict | None = None) -> None:
    """A model with ``kind`` and a ``cfg.to_dict()`` as a checkpoint: weights, config, step, optional optimizer."""
    data = dict(kind=model.kind, config=model.cfg.to_dict(), state_dict=model.state_dict(), step=step, extra=extra or {})
    if optimizer is not None:
        data["optimizer"] = optimizer.state_dict()
    save_state(path, data)


def load_state(path: str, required=("kind", "config", "state_dict"), what: str = "hl-tasks", map_location="cpu") -> dict:
    if not os.path.exists(path):
        raise FileNotFoundError(f"checkpoint {path!r}: no such file")
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:
        raise ValueError(f"{path}: not a readable checkpoint ({type(e).__name__}: {e})") from e
    missing = [k for k in required if k not in data]
    if missing:
        raise ValueError(f"{path}: missing {missing}; not an {what} checkpoint")
    return data


def load_typed(name_or_path: str, model_cls, config_cls, what: str, map_location="cpu"):
    """A model of ``model_cls`` (with ``kind``) built from ``config_cls.from_dict`` and its weights (float16
    weights are cast back to float32), in eval mode, and the checkpoint's dict; ``name_or_path`` is a shipped
    name (``policies.train.zoo``) or a file."""
    from policies.train.zoo import resolve

    data = load_state(resolve(name_or_path), what=what, map_location=map_location)
    if data["kind"] != model_cls.kind:
        raise ValueError(f"{name_or_path}: a {data['kind']!r} checkpoint, not a {what} one")
    model = model_cls(config_cls.from_dict(data["config"]))
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in data["state_dict"].items()})
    model.eval()
    return model, data
