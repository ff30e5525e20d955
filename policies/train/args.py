"""The flags every trainer shares (``python -m <family>.train --help`` lists them first).

A family's ``Args`` dataclass inherits from ``TrainArgs``, redefines the defaults that are its own (its
paper's learning rate and batch size, say) and appends its extras.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal


@dataclass
class TrainArgs:
    data: list[str] = field(default_factory=list)
    """dataset folder(s)"""
    out: str = ""
    """output folder: last.pt, best.pt, metrics.jsonl, curves.png, result.json"""
    steps: int = 10000
    """optimisation steps"""
    batch_size: int = 32
    """samples per optimisation step"""
    lr: float = 1e-4
    """peak learning rate (after the warm-up)"""
    schedule: Literal["cosine", "constant"] = "cosine"
    """learning-rate schedule after the warm-up: cosine decay to ``lr * min_lr_ratio`` at ``--steps``, or constant"""
    warmup: int = 500
    """steps of linear warm-up from 0 to ``lr`` (0: none)"""
    min_lr_ratio: float = 0.0
    """the cosine schedule ends at ``lr`` times this"""
    weight_decay: float = 0.0
    """Adam's L2 penalty on the weights"""
    grad_clip: float = 10.0
    """clip the gradient's global norm to this (0: no clipping)"""
    ema: float = 0.999
    """decay of the exponential moving average of the weights (0: off). The average is what is validated,
    saved in best.pt and shipped; its decay ramps up as min(ema, (1 + step) / (10 + step))"""
    eval_every: int = 1000
    """validate (the EMA weights), log and write last.pt every this many steps, and at the end"""
    select_by: Literal["loss", "rollouts"] = "loss"
    """how best.pt is chosen: by the family's validation metric, or (policies only) by closed-loop
    success on the selection seeds 2000+ of each saved snapshot (``--select-episodes`` each)"""
    select_episodes: int = 20
    """episodes per snapshot with ``--select-by rollouts``"""
    select_last: int = 4
    """``--select-by rollouts`` compares the last this many snapshots (one per ``--eval-every``)"""
    select_env: str | None = None
    """task of the selection rollouts (default: the training data's task, when it has one)"""
    seed: int = 0
    device: Literal["auto", "cpu", "cuda"] = "auto"
    """auto: CUDA when present, else the CPU; random draws are made on the CPU either way, so a seed gives the
    same batches and noise on every device"""
    threads: int = 1
    """CPU threads for torch"""
    stop_at: int | None = None
    """end this run after step K as an interrupted one would (a job with a wall-time limit); the schedule still
    runs to ``--steps``, and ``--auto-resume`` continues"""
    auto_resume: bool = False
    """continue from OUT/last.pt when it exists (weights, optimizer, schedule, EMA, random states), else start"""
    quiet: bool = False
    """no progress bar"""
