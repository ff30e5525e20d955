"""The torch device of a run, and moving batches to it."""

from __future__ import annotations

import torch


def resolve_device(name: str = "auto") -> torch.device:
    """``auto``: CUDA when present, else the CPU; ``cuda`` without a GPU is an error that says so."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise SystemExit(
            "error: --device cuda, but torch finds no CUDA device (this torch build or machine has none); use --device cpu or auto"
        )
    if name not in ("cpu", "cuda"):
        raise SystemExit(f"error: unknown device {name!r}; choose auto, cpu or cuda")
    return torch.device(name)


def to_device(batch, device: torch.device):
    """Tensors (in dicts, lists and tuples, at any depth) moved to ``device``; anything else unchanged."""
    if isinstance(batch, torch.Tensor):
        return batch.to(device, non_blocking=True)
    if isinstance(batch, dict):
        return {k: to_device(v, device) for k, v in batch.items()}
    if isinstance(batch, (list, tuple)):
        return type(batch)(to_device(v, device) for v in batch)
    return batch
