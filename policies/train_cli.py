"""What every trainer's command line shares: build the family, fit it with checkpoint selection by rollouts
(``policies.selection``, which the shared core may not import: this module sits on top of the pipeline, beside the
train CLIs), print the run's headline numbers."""

from __future__ import annotations

import json

from policies.train import TrainArgs, fit


def run_cli(family_cls, args: TrainArgs, keys: tuple[str, ...]) -> int:
    """A train CLI's main: build the family, fit it with checkpoint selection, print ``keys`` of the result."""
    from policies.selection import select_after_training

    res = fit(family_cls(args), args, after=select_after_training)
    print(json.dumps({k: res.get(k) for k in keys}, default=str))
    return 0
