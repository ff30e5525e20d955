"""Predictive-model checkpoints: ``state_dict`` + config + card, never pickled modules.

``load_model(name_or_path)`` takes a path or a shipped name (``predictive``, ``cvae``, ``babbling``: the
registry ``policies.train.zoo``).
"""

from __future__ import annotations

from policies.predictive.config import PredictiveConfig
from policies.predictive.cvae import CVAE
from policies.predictive.model import SVGPredictor
from policies.train.checkpoint_io import load_state
from policies.train.zoo import resolve

KINDS = {"svg": SVGPredictor, "cvae": CVAE}


def load_checkpoint(name_or_path: str, map_location="cpu") -> dict:
    return load_state(resolve(name_or_path), what="hl-tasks predictive", map_location=map_location)


def load_model(name_or_path: str, map_location="cpu"):
    data = load_checkpoint(name_or_path, map_location)
    if data["kind"] not in KINDS:
        raise ValueError(f"{name_or_path}: a {data['kind']!r} checkpoint, not a predictive model ({', '.join(KINDS)})")
    model = KINDS[data["kind"]](PredictiveConfig.from_dict(data["config"]))
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in data["state_dict"].items()})
    model.eval()
    return model, data
