"""What every trainer's command line shares: fit a family with checkpoint selection by rollouts
(``policies.selection``, which the shared core may not import: this module sits on top of the pipeline, beside the
train CLIs), and print the run's headline numbers."""

from __future__ import annotations

import json

from policies.train import TrainArgs, fit


def fit_selected(family, args: TrainArgs) -> dict:
    """``policies.train.fit`` with ``--select-by rollouts`` carried out at the end (a no-op with ``--select-by loss``)."""
    from policies.selection import select_after_training

    return fit(family, args, after=select_after_training)


def run_cli(train, args: TrainArgs, keys: tuple[str, ...]) -> int:
    """A train CLI's main: ``train(args)`` (the family's), then ``keys`` of its result as one JSON line."""
    res = train(args)
    print(json.dumps({k: res.get(k) for k in keys}, default=str))
    return 0
