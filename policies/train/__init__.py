"""The one training loop of every model family, and what it shares: configs, schedule, EMA, device,
the split and seed rules, checkpoints and their cards, metrics and plots.

A family (``policies.bc``, ``policies.predictive``, ``policies.gqcnn``, ``transporter_baseline``) supplies a
``Family`` (its model, batches, loss and validation) and a thin ``train.py`` CLI whose arguments extend
``TrainArgs``; ``fit(family, args)`` does the rest.
"""

from policies.train.args import TrainArgs
from policies.train.loop import Family, fit

__all__ = ["Family", "TrainArgs", "fit"]
