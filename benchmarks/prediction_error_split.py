"""Where a model's last-frame error lies: on the pixels the pick-and-place changed, or on the rest.

    python benchmarks/prediction_error_split.py predictive cvae --data runs/data/random1000

Per model, over the test split (one prior rollout per example, seed 0, as ``policies.eval_prediction``):
the last frame's squared error summed over the pixels whose true last frame differs from I_0 (mean
absolute RGB difference above 0.1: the object's start and place) and over the others (the static
scene), each divided by the number of all pixels, so the two add up to the last frame's MSE. The same for
SSIM's shortfall, 1 - SSIM: summed over the 11 x 11 windows that hold a changed pixel and over the others,
each divided by the number of all windows (the two add up to 1 - the last frame's SSIM). Then the last frame's
PSNR / SSIM by the episode's outcome (the collection's status: ``ok``, ``grasp_missed``, ...).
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
    import torch.nn.functional as F

    from demos.reader import read_episode
    from demos.torch_dataset import KeyframeDataset
    from policies.predictive.batches import batch_of, predict, split_indices
    from policies.predictive.checkpoint import load_model
    from policies.predictive.metrics import WINDOW, psnr, ssim_map

    ds = KeyframeDataset(a.data)
    ids = split_indices(ds)[2]
    if not ids:
        raise SystemExit(f"error: the test split of {a.data} is empty")
    print(f"{len(ids)} test examples; squared error of the last frame per pixel of the image (changed: |I_T - I_0| > {CHANGED})")
    status = [read_episode(ds.paths[i], load_images=False).status for i in ids]
    for name in a.ckpts:
        model, _ = load_model(name)
        g = torch.Generator().manual_seed(0)
        changed = static = frac = s_changed = s_static = s_frac = 0.0
        n = n_win = 0
        per = []  # (psnr, ssim) of each example's last frame
        for k in range(0, len(ids), a.batch_size):
            b = batch_of(ds, ids[k : k + a.batch_size])
            with torch.no_grad():
                pred = predict(model, b, g)
            y, x0 = b["frames"][:, -1], b["frames"][:, 0]
            ch = ((y - x0).abs().mean(1, keepdim=True) > CHANGED).expand_as(y)
            e = (pred[:, -1] - y) ** 2
            changed += float(e[ch].sum())
            static += float(e[~ch].sum())
            frac += float(ch.float().sum())
            n += y.numel()
            loss = 1 - ssim_map(pred[:, -1], y)  # (B, 3, h, w), one value per window and channel
            win = (F.max_pool2d(ch[:, :1].float(), WINDOW, stride=1) > 0).expand_as(loss)  # windows holding a changed pixel
            s_changed += float(loss[win].sum())
            s_static += float(loss[~win].sum())
            s_frac += float(win.float().sum())
            n_win += loss.numel()
            per += list(zip(psnr(pred[:, -1], y).tolist(), (1 - loss).flatten(1).mean(1).tolist()))  # SSIM: the map's mean
        print(
            f"{name}: MSE {(changed + static) / n:.6f} = changed {changed / n:.6f} + static {static / n:.6f} "
            f"(changed pixels: {100 * frac / n:.1f}% of the image); 1 - SSIM {(s_changed + s_static) / n_win:.4f} = "
            f"changed windows {s_changed / n_win:.4f} + static {s_static / n_win:.4f} ({100 * s_frac / n_win:.1f}% of the windows)"
        )
        for st in sorted(set(status)):
            v = [p for p, s_ in zip(per, status) if s_ == st]
            print(
                f"  {st}: {len(v)} examples, last frame PSNR {sum(p for p, _ in v) / len(v):.2f}, SSIM {sum(q for _, q in v) / len(v):.3f}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
