"""``fit(family, args)``: the training loop every model family plugs into.

The family gives the model, the batches, the loss and the validation; the loop owns seeding, the device,
Adam with warm-up plus cosine (or constant) learning rate, gradient clipping, the exponential moving
average of the weights (the average is what is validated, saved in ``best.pt`` and shipped), periodic
validation, ``metrics.jsonl`` and ``curves.png``, ``last.pt`` (everything a resume needs: weights,
optimizer, EMA, the random states; the schedule is a function of the step) and ``best.pt``, a progress bar
and the checkpoint's card (what it is, the command that made it, its training data with env ids and seed
ranges).

Resuming is exact: training N steps equals training N/2 and resuming for N/2, bit for bit (on the CPU).
"""

from __future__ import annotations

import json
import os
import shlex
import sys
import time
from dataclasses import asdict
from typing import Any, Callable, Protocol

import numpy as np
import torch

from policies.train.args import TrainArgs
from policies.train.checkpoint_io import load_state, save_state
from policies.train.device import resolve_device, to_device
from policies.train.metrics import MetricsLog, plot_curves
from policies.train.schedule import EMA, lr_at
from policies.train.seeds import reserved_in


class Family(Protocol):
    """What a model family supplies to ``fit``.

    ``name``: the family (``bc``, ``predictive``, ``gqcnn``, ``transporter``). ``select_metric`` and
    ``select_mode`` (``min`` or ``max``): the key of ``validate``'s output that chooses ``best.pt``.
    """

    name: str
    select_metric: str
    select_mode: str

    def build_model(self) -> torch.nn.Module:
        """The model, with ``kind`` and ``cfg.to_dict()`` (input normalisation already set from the training split)."""

    def batch(self, step: int, gen: torch.Generator, rng: np.random.Generator) -> Any:
        """Training batch ``step`` drawn with the loop's generators (on the CPU; the loop moves it to the device)."""

    def loss(self, model: torch.nn.Module, batch: Any) -> tuple[torch.Tensor, dict]:
        """The scalar loss to minimise and the numbers to log (floats)."""

    def validate(self, model: torch.nn.Module, device: torch.device) -> dict:
        """Validation numbers of ``model`` (the EMA weights, in eval mode); must hold ``select_metric``."""

    def data_card(self) -> list[dict]:
        """The training data: ``policies.train.seeds.data_entry`` records (path, env id, seed ranges)."""


def clip_gradients(params: list[torch.Tensor], max_norm: float) -> torch.Tensor:
    """Scale the gradients to a global norm of at most ``max_norm`` (0: only measure it); returns the norm before.
    The arithmetic of ``torch.nn.utils.clip_grad_norm_``, without its per-call grouping of the tensors."""
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return torch.zeros(())
    norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads)))
    if max_norm > 0:
        torch._foreach_mul_(grads, (max_norm / (norm + 1e-6)).clamp(max=1.0))
    return norm


def selection_task(family: Family, args: TrainArgs) -> tuple[str, str]:
    """The registered policy that runs the family's checkpoints and the task of ``--select-by rollouts``."""
    policy = getattr(family, "policy_name", None)
    if not policy:
        raise SystemExit(
            f"error: --select-by rollouts is for models that are policies; {family.name} models are not (use --select-by loss)"
        )
    from policies.train.seeds import SELECT_SEEDS, overlap

    envs = sorted({e["env_id"] for e in family.data_card()})
    if not args.select_env and len(envs) != 1:
        raise SystemExit(f"error: --select-by rollouts: the training data holds the tasks {envs}; name one with --select-env")
    env = args.select_env or envs[0]
    seeds = range(SELECT_SEEDS.start, SELECT_SEEDS.start + args.select_episodes)
    if overlap(family.data_card(), env, seeds):
        raise SystemExit(
            f"error: --select-by rollouts: the training data uses selection seeds of {env} ({seeds.start}-{seeds.stop - 1})"
        )
    return policy, env


def _rng_state(gen: torch.Generator, rng: np.random.Generator) -> dict:
    d = dict(gen=gen.get_state(), torch=torch.get_rng_state(), numpy=json.dumps(rng.bit_generator.state))
    if torch.cuda.is_available():
        d["cuda"] = torch.cuda.get_rng_state_all()
    return d


def _set_rng_state(d: dict, gen: torch.Generator, rng: np.random.Generator) -> None:
    gen.set_state(d["gen"])
    torch.set_rng_state(d["torch"])
    rng.bit_generator.state = json.loads(d["numpy"])
    if "cuda" in d and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(d["cuda"])


def command_line() -> str:
    return "python -m " + shlex.join([_module_name()] + sys.argv[1:])


def _module_name() -> str:
    main = sys.modules.get("__main__")
    spec = getattr(main, "__spec__", None)
    return spec.name if spec is not None and spec.name else os.path.basename(sys.argv[0])


def _better(value: float, best: float | None, mode: str) -> bool:
    if value is None or not np.isfinite(value):
        return False
    return best is None or (value < best if mode == "min" else value > best)


def make_card(family: Family, args: TrainArgs, model, step: int, extra: dict | None = None) -> dict:
    return dict(
        family=family.name,
        kind=model.kind,
        step=step,
        command=command_line(),
        args=asdict(args),
        training_data=family.data_card(),
        **(extra or {}),
    )


def save_checkpoint(path: str, model, step: int, card: dict, train_state: dict | None = None) -> None:
    """A checkpoint: the (EMA) weights as ``state_dict``, the config, the card, and for ``last.pt`` the state a
    resume needs. Weights are moved to the CPU, so a file written on a GPU loads anywhere."""
    data = dict(
        kind=model.kind,
        config=model.cfg.to_dict(),
        state_dict={k: v.detach().cpu() for k, v in model.state_dict().items()},
        step=step,
        extra=dict(card=card),
    )
    if train_state is not None:
        data["train_state"] = train_state
    save_state(path, data)


def fit(family: Family, args: TrainArgs, after: Callable | None = None) -> dict:
    """Train ``family`` as ``args`` say; returns the run's result (also written to ``OUT/result.json``): the loop's
    numbers, ``family.result_extras()`` where the family has it, and ``selection``, what ``after(family, args, result)``
    returns (the train CLIs pass ``policies.selection.select_after_training``, which the core cannot import)."""
    from tqdm import tqdm

    from demos.writer import write_json_atomic

    if not args.out:
        raise SystemExit("error: --out is required")
    if args.steps < 1:
        raise SystemExit(f"error: --steps must be at least 1, got {args.steps}")
    if not 0.0 <= args.ema < 1.0:
        raise SystemExit(f"error: --ema must be in [0, 1), got {args.ema}")
    if args.eval_every < 1:
        raise SystemExit(f"error: --eval-every must be at least 1, got {args.eval_every}")
    if args.select_by == "rollouts":
        selection_task(family, args)  # refused before training, not after
    torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)
    warnings = reserved_in(family.data_card())
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)

    model = family.build_model().to(device)
    params = [p for p in model.parameters() if p.requires_grad]
    # foreach: one kernel per step for all tensors (the per-tensor loop costs more than a small model's maths)
    opt = torch.optim.Adam(params, lr=args.lr, weight_decay=args.weight_decay, foreach=True)
    ema = EMA(model, args.ema) if args.ema > 0 else None
    gen = torch.Generator().manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    last_path, best_path = os.path.join(args.out, "last.pt"), os.path.join(args.out, "best.pt")
    log = MetricsLog(os.path.join(args.out, "metrics.jsonl"))
    step, best, best_step = 0, None, None
    if args.auto_resume and os.path.exists(last_path):
        d = load_state(
            last_path, required=("kind", "config", "state_dict", "train_state"), what=f"hl-tasks {family.name} training"
        )
        if d["config"] != model.cfg.to_dict():
            raise SystemExit(f"error: {last_path} holds a model with another config; remove it or use another --out")
        ts = d["train_state"]
        model.load_state_dict(ts["weights"])
        opt.load_state_dict(ts["optimizer"])
        if ema is not None:
            ema.load_state_dict(ts["ema"])
        _set_rng_state(ts["rng"], gen, rng)
        step, best, best_step = int(d["step"]), ts.get("best"), ts.get("best_step")
        log.truncate_after(step)
    elif os.path.exists(last_path):
        raise SystemExit(f"error: {last_path} exists; pass --auto-resume to continue it, or choose another --out")
    else:
        log.truncate_after(0)

    def eval_model():
        if ema is None:
            return model
        ema.sync_buffers(model)
        return ema.model

    bar = tqdm(total=args.steps, initial=step, desc=f"train {family.name}", disable=args.quiet, dynamic_ncols=True)
    t_run, steps_run, train_seconds, acc = time.perf_counter(), 0, 0.0, []
    model.train()
    end = min(args.steps, args.stop_at) if args.stop_at else args.steps
    while step < end:
        t1 = time.perf_counter()
        lr = lr_at(step, args.lr, args.steps, args.schedule, args.warmup, args.min_lr_ratio)
        for g in opt.param_groups:
            g["lr"] = lr
        b = to_device(family.batch(step, gen, rng), device)
        loss, parts = family.loss(model, b)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        gnorm = clip_gradients(params, args.grad_clip)
        opt.step()
        if ema is not None:
            ema.update(model)
        step += 1
        steps_run += 1
        train_seconds += time.perf_counter() - t1
        acc.append(dict(loss=float(loss.detach()), grad_norm=float(gnorm), **parts))
        bar.update(1)
        if step % 50 == 0:
            bar.set_postfix(loss=f"{np.mean([a['loss'] for a in acc[-50:]]):.4f}")
        if step % args.eval_every == 0 or step == end:
            m = eval_model()
            m.eval()
            with torch.no_grad():
                val = family.validate(m, device)
            train_means = {f"train_{k}": float(np.mean([a[k] for a in acc])) for k in acc[0]} if acc else {}
            acc = []
            rec = dict(
                step=step,
                lr=lr,
                **train_means,
                **{f"val_{k}": v for k, v in val.items()},
                seconds=time.perf_counter() - t_run,
                steps_per_second=steps_run / max(train_seconds, 1e-9),
            )
            log.append(rec)
            card = make_card(family, args, m, step, dict(val=val))
            if args.select_by == "rollouts":  # keep each snapshot: the selection rolls them out at the end
                save_checkpoint(os.path.join(args.out, "snapshots", f"step_{step:07d}.pt"), m, step, card)
            score = val.get(family.select_metric)
            if _better(score, best, family.select_mode):
                best, best_step = float(score), step
                save_checkpoint(best_path, m, step, dict(card, selected_by=f"validation {family.select_metric}"))
            train_state = dict(
                weights=model.state_dict(),
                optimizer=opt.state_dict(),
                ema=ema.state_dict() if ema else None,
                rng=_rng_state(gen, rng),
                best=best,
                best_step=best_step,
            )
            save_checkpoint(last_path, m, step, card, train_state)
            plot_curves(log.path, os.path.join(args.out, "curves.png"), family.select_metric)
            model.train()
    bar.close()
    if not os.path.exists(best_path):  # the validation metric was never finite: the last weights are the best known
        save_checkpoint(best_path, eval_model(), step, make_card(family, args, eval_model(), step, dict(selected_by="last")))
    res = dict(
        family=family.name,
        steps=step,
        device=str(device),
        threads=args.threads,
        best_step=best_step,
        best_val=best,
        select_metric=family.select_metric,
        params=sum(p.numel() for p in model.parameters()),
        steps_per_second_this_run=steps_run / train_seconds if train_seconds > 0 else None,
        training_data=family.data_card(),
        warnings=warnings,
        args=asdict(args),
    )
    res["selection"] = after(family, args, res) if after is not None else None  # may choose another best.pt
    if res["selection"]:
        res.update(best_step=res["selection"]["chosen_step"], best_val=None, selected_by="rollouts")
    if hasattr(family, "result_extras"):
        res.update(family.result_extras())
    write_json_atomic(os.path.join(args.out, "result.json"), res)
    return res
