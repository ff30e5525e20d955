"""Action-conditioned stochastic video prediction (SVG-LP family) and the CVAE last-frame baseline."""

from policies.predictive.config import PRESETS, PredictiveConfig
from policies.predictive.cvae import CVAE
from policies.predictive.model import SVGPredictor

__all__ = ["PRESETS", "PredictiveConfig", "SVGPredictor", "CVAE"]
