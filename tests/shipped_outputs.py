"""The output of every shipped checkpoint on a fixed input (``tests/test_train.py`` compares it with the recorded
``tests/data/shipped_outputs.json``; ``python tests/shipped_outputs.py`` records it again after a deliberate change)."""

from __future__ import annotations

import json
import os
import sys

import torch

REF = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "shipped_outputs.json")


def fixed_output(name: str) -> list[float]:
    from policies.models import load

    model, _ = load(name)
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        if model.kind == "bc":
            cfg = model.cfg
            if cfg.images:
                x = torch.rand(
                    2,
                    *((cfg.input_window,) if cfg.sequence else ()),
                    cfg.image_channels,
                    cfg.image_size,
                    cfg.image_size,
                    generator=g,
                )
            else:
                x = torch.randn(2, *((cfg.input_window,) if cfg.sequence else ()), cfg.state_dim, generator=g)
            from policies.bc import env as E

            p = torch.randn(2, len(E.PROPRIO_INDEX), generator=g) if cfg.uses_proprio else None
            first = (
                torch.rand(2, cfg.image_channels, cfg.image_size, cfg.image_size, generator=g) if cfg.uses_first_frame else None
            )
            mu, log_std = model(x, p, first)
            out = torch.cat([mu.flatten(), log_std.flatten()])
        elif model.kind in ("svg", "cvae"):
            from policies.predictive.batches import predict

            f0 = torch.rand(2, 3, 64, 64, generator=g)
            s0 = torch.rand(2, 5, generator=g)
            a = torch.rand(2, 20, 5, generator=g) * 0.01
            ah = torch.rand(2, 6, generator=g)
            pred = predict(model, dict(frames=f0[:, None], s0=s0, a_low=a, a_high=ah), torch.Generator().manual_seed(1))
            out = pred[:, -1].flatten()[::97]
        elif model.kind == "gqcnn":
            c = model.cfg.crop_size
            out = model.quality(torch.rand(4, 1, c, c, generator=g) * 0.05 + 0.6, torch.rand(4, generator=g) * 0.05 + 0.6)
        elif model.kind == "transporter":
            n = model.cfg.grid
            x = torch.rand(4, n, n, generator=g)
            goal = torch.rand(4, n, n, generator=g) if model.cfg.goal_conditioned else None
            out = model.pick_logits(x[None], goal[None] if goal is not None else None).flatten()[::211]
        else:
            raise ValueError(model.kind)
    return [round(float(v), 5) for v in out]


def main() -> int:
    from policies.train.zoo import SHIPPED

    ref = {name: fixed_output(name) for name in SHIPPED}
    os.makedirs(os.path.dirname(REF), exist_ok=True)
    with open(REF, "w") as f:
        json.dump(ref, f, indent=0)
    print(f"wrote {REF}: {', '.join(ref)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
