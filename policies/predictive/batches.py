"""Batches, predictions and validation numbers of the predictive models (the trainer's and the evaluators')."""

from __future__ import annotations

import torch

from policies.predictive.metrics import psnr, ssim


def batch_of(ds, ids, tail: int = 0) -> dict:
    """Episodes ``ids`` of a ``KeyframeDataset`` stacked; ``tail`` > 0: each one's last ``tail`` steps as an
    episode of their own (``tail_of``)."""
    items = [ds[i] for i in ids]
    b = {k: torch.stack([it[k] for it in items]) for k in ("frames", "s0", "states", "a_low", "a_high", "frame_stage")}
    return tail_of(b, tail) if tail else b


def tail_of(b: dict, tail: int) -> dict:
    """The last ``tail`` low-level steps of each episode in batch ``b`` as episodes of their own, starting from the
    frame and gripper state before them. On ``foresight`` data (two candidates, then the retreat) ``tail=18`` is
    the last candidate and its retreat: the query ``visual_mpc --opt retreat=1`` makes from any frame."""
    T = b["a_low"].shape[1]
    if not 0 < tail < T:
        raise ValueError(f"tail {tail}: must be between 1 and the episodes' {T - 1} steps")
    start = T - tail
    return dict(
        b,
        frames=b["frames"][:, start:],
        s0=b["states"][:, start],
        states=b["states"][:, start:],
        a_low=b["a_low"][:, start:],
        frame_stage=b["frame_stage"][:, start:],
    )


def predict(model, b, generator=None, z_mean: bool = False):
    """Predicted frames (B, T+1 or 1, 3, H, W) from I_0 and the actions, z drawn from the prior (``z_mean``: the
    prior's mean, zero noise: the predictor's learned prior mean at every step, the CVAE's z = 0)."""
    f0 = b["frames"][:, 0]
    if model.kind == "copy":
        return model.rollout(f0, b["s0"], b["a_low"], generator=generator)
    if model.kind == "svg":
        noise = f0.new_zeros(f0.shape[0], b["a_low"].shape[1], model.cfg.z_channels, model.F, model.F) if z_mean else None
        return model.rollout(f0, b["s0"], b["a_low"], noise=noise, generator=generator)
    noise = f0.new_zeros(f0.shape[0], model.cfg.z_channels, model.F, model.F) if z_mean else None
    return model.predict_last(f0, torch.nan_to_num(b["a_high"]), noise=noise, generator=generator)[:, None]


@torch.no_grad()
def validate(model, ds, ids, bs: int = 16, device: torch.device | str = "cpu", tail: int = 0) -> dict:
    """PSNR and SSIM of prior rollouts on episodes ``ids`` (noise from a fixed seed, drawn on the CPU): the last
    frame, and the sequence average for the predictor; ``tail`` > 0: on each episode's last ``tail`` steps."""
    from policies.train.device import to_device

    was_training = model.training
    model.eval()
    g = torch.Generator().manual_seed(1234)
    pl, sl, ps = [], [], []
    for k in range(0, len(ids), bs):
        b = to_device(batch_of(ds, ids[k : k + bs], tail), device)
        pred = predict(model, b, g)
        gt = b["frames"]
        pl.append(psnr(pred[:, -1], gt[:, -1]).cpu())
        sl.append(ssim(pred[:, -1], gt[:, -1]).cpu())
        if pred.shape[1] == gt.shape[1]:
            ps.append(psnr(pred[:, 1:], gt[:, 1:]).mean(1).cpu())
    model.train(was_training)
    out = dict(psnr_last=float(torch.cat(pl).mean()), ssim_last=float(torch.cat(sl).mean()))
    out["psnr_seq"] = float(torch.cat(ps).mean()) if ps else float("nan")
    return out


def split_indices(ds) -> tuple[list[int], list[int], list[int]]:
    """Training, validation and test positions in ``ds`` by the project's split rule (``policies.train.seeds``)."""
    from demos.reader import episode_index_of
    from policies.train.seeds import split_positions

    sp = split_positions(episode_index_of(p) for p in ds.paths)
    return sp["train"], sp["val"], sp["test"]
