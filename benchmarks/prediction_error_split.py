"""Where a model's last-frame error lies: on the pixels the pick-and-place changed, or on the rest.

    python benchmarks/prediction_error_split.py predictive cvae --data runs/data/random1000

Per model, over the test split (one prior rollout per example, seed 0, as ``policies.eval_prediction``):
the last frame's squared error summed over the pixels whose true last frame differs from I_0 (mean
absolute RGB difference above 0.1: the object's start and place) and over the others (the static
scene), each divided by the number of all pixels, so the two add up to the last frame's MSE.
"""

from __future__ import annotations

import argparse
import sys

CHANGED = 0.1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("ckpts", nargs="+", help="checkpoint paths or shipped names")
    ap.add_argument("--data", nargs="+", default=["runs/data/random1000"], help="dataset folder(s)")
    ap.add_argument("--batch-size", type=int, default=25)
    a = ap.parse_args(argv)

    import torch

    from demos.torch_dataset import KeyframeDataset
    from policies.predictive.checkpoint import load_model
    from policies.train_predictive import batch_of, predict, split_indices

    ds = KeyframeDataset(a.data)
    ids = split_indices(ds)[2]
    if not ids:
        raise SystemExit(f"error: the test split of {a.data} is empty")
    print(f"{len(ids)} test examples; squared error of the last frame per pixel of the image (changed: |I_T - I_0| > {CHANGED})")
    for name in a.ckpts:
        model, _ = load_model(name)
        g = torch.Generator().manual_seed(0)
        changed = static = frac = 0.0
        n = 0
        for k in range(0, len(ids), a.batch_size):
            b = batch_of(ds, ids[k:k + a.batch_size])
            with torch.no_grad():
                pred = predict(model, b, g)
            y, x0 = b["frames"][:, -1], b["frames"][:, 0]
            ch = ((y - x0).abs().mean(1, keepdim=True) > CHANGED).expand_as(y)
            e = (pred[:, -1] - y) ** 2
            changed += float(e[ch].sum())
            static += float(e[~ch].sum())
            frac += float(ch.float().sum())
            n += y.numel()
        print(f"{name}: MSE {(changed + static) / n:.6f} = changed {changed / n:.6f} + static {static / n:.6f} "
              f"(changed pixels: {100 * frac / n:.1f}% of the image)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
