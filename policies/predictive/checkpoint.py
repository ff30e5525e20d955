"""Checkpoints: ``state_dict`` + config + training progress, never pickled modules.

``load_model(name_or_path)`` takes a path or a shipped name: ``predictive``, ``cvae`` and ``babbling``
resolve to ``policies/checkpoints/<name>.pt``. ``python -m policies.export_checkpoint`` writes the
small shipped form (weights and config, no optimizer state).
"""

from __future__ import annotations

import os

from policies.checkpoint_io import load_state, resolve_shipped, save_model
from policies.predictive.config import PredictiveConfig
from policies.predictive.cvae import CVAE
from policies.predictive.model import SVGPredictor

KINDS = {"svg": SVGPredictor, "cvae": CVAE}
SHIPPED_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "checkpoints")
SHIPPED = {"predictive": "predictive.pt", "cvae": "cvae.pt", "babbling": "babbling.pt"}
"""``predictive``: trained on random pick-and-place data; ``cvae``: the CVAE baseline on the same data;
``babbling``: the same predictor trained on low-level babbling (the visual MPC model)."""


def resolve(name_or_path: str) -> str:
    return resolve_shipped(name_or_path, SHIPPED, SHIPPED_DIR)


save_checkpoint = save_model


def load_checkpoint(name_or_path: str, map_location="cpu") -> dict:
    return load_state(resolve(name_or_path), what="hl-tasks predictive", map_location=map_location)


def load_model(name_or_path: str, map_location="cpu"):
    data = load_checkpoint(name_or_path, map_location)
    cls = KINDS[data["kind"]]
    model = cls(PredictiveConfig.from_dict(data["config"]))
    model.load_state_dict(data["state_dict"])
    model.eval()
    return model, data
