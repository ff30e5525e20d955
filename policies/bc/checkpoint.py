"""Behaviour-cloning checkpoints; shipped names ``bc_state``, ``bc_transformer`` and ``bc_image`` (the registry
``policies.train.zoo``)."""

from __future__ import annotations

from policies.bc.models import BCConfig, BCModel
from policies.train.checkpoint_io import load_typed


def load_bc(name_or_path: str) -> tuple[BCModel, dict]:
    return load_typed(name_or_path, BCModel, BCConfig, "hl-tasks BC")
