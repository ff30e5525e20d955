"""Probes of what a BC image model knows (the measurements behind docs/bc.md's first-frame and beta-NLL options).

    python benchmarks/bc_image_probe.py readout --ckpt bc_image [--data runs/bc/relocate_v3]
    python benchmarks/bc_image_probe.py actions --ckpt bc_image
    python benchmarks/bc_image_probe.py localize [--first-frame] [--steps 2000]

``readout``: the trained model's auxiliary read-out of the scene (goal, object position, relative vectors,
folded yaw, kind) on the validation demos (index % 10 == 5), root-mean-square error per quantity beside the
quantity's spread, in the state's units (m, rad). (The closed-loop read-out: ``python -m policies.bc.probes closed-loop``.)
``actions``: the mean action's squared error per dimension on the first 40 training demos and on the
held-out demos, and by episode phase (steps 0-5, 5-15, ... : the moves to the object and to the goal are
5-15 and 30-45).
``localize``: trains a keypoint encoder (``KeypointCNN``) and a linear read-out of the goal and object
positions only (no actions), 120 training demos, and reports the held-out error in cm; ``--first-frame``
gives it the episode's first image too. Seed 0, one thread.
"""

from __future__ import annotations

import argparse
import sys
import time

import torch


def _split(data: str):
    from policies.bc.data import bc_episode_paths, read_bc_episode
    from policies.train.seeds import split_of

    idx = [read_bc_episode(p, load_images=False)["episode_index"] for p in bc_episode_paths(data)]
    return [i for i in idx if split_of(i) == "train"], [i for i in idx if split_of(i) == "val"]


def _extras(m, ds, rows):
    p = ds.proprio(rows) if m.cfg.uses_proprio else None
    first = ds.first_images(rows) if m.cfg.uses_first_frame else None
    return p, first


AUX_NAMES = [
    "goal_x",
    "goal_y",
    "obj_x",
    "obj_y",
    "obj_z",
    "tcp2obj_x",
    "tcp2obj_y",
    "tcp2obj_z",
    "obj2goal_x",
    "obj2goal_y",
    "obj2goal_len",
    "yaw_diff",
    "sin2yaw",
    "cos2yaw",
    "kind_sponge",
    "kind_football",
]


def readout(args) -> None:
    from policies.bc import env as E
    from policies.bc.checkpoint import load_bc
    from policies.bc.data import BCDataset

    m, _ = load_bc(args.ckpt)
    if not hasattr(m, "aux"):
        raise SystemExit(f"error: {args.ckpt} has no auxiliary read-out (an image model trained with aux_weight > 0)")
    _, val = _split(args.data)
    ds = BCDataset(args.data, val[:25], images=True)
    out = []
    with torch.no_grad():
        for k in range(0, len(ds), 256):
            rows = torch.arange(k, min(k + 256, len(ds)))
            x, _ = ds.batch(rows)
            p, first = _extras(m, ds, rows)
            out.append(_readout(m, x, p, first))
    pred, true = torch.cat(out), ds.states[:, E.AUX_INDEX]
    rms, sd = ((pred - true) ** 2).mean(0).sqrt(), true.std(0)
    print(f"{len(ds)} held-out frames of {ds.num_episodes} demos")
    for n, r, s in zip(AUX_NAMES, rms, sd):
        print(f"{n:14s} rms {float(r):.4f}  spread {float(s):.4f}")


def _readout(m, x, p, first):
    """The model's read-out of the scene (n, 16) in the state's units (m, rad, one-hot), whichever its read-out."""
    from policies.bc.probes import estimated_scene

    return estimated_scene(m, x, p, first)


PHASES = ((0, 5), (5, 15), (15, 30), (30, 45), (45, 60), (60, 80), (80, 1000))


def actions(args) -> None:
    from policies.bc.checkpoint import load_bc
    from policies.bc.data import BCDataset

    m, _ = load_bc(args.ckpt)
    tr, val = _split(args.data)
    for name, ids in (("train (first 40 demos)", tr[:40]), ("held out", val)):
        ds = BCDataset(args.data, ids, images=m.cfg.images, window=m.cfg.input_window)
        errs = []
        with torch.no_grad():
            for k in range(0, len(ds), 256):
                rows = torch.arange(k, min(k + 256, len(ds)))
                x, a = ds.batch(rows)
                p, first = _extras(m, ds, rows) if m.cfg.images else (None, None)
                errs.append((m(x, p, first)[0] - a) ** 2)
        e = torch.cat(errs)
        print(f"{name}: {len(ds)} steps; MSE per dimension (x y z rx ry rz gripper):", [round(float(v), 4) for v in e.mean(0)])
        s = ds.step_in_episode
        for lo, hi in PHASES:
            r = (s >= lo) & (s < hi)
            if r.any():
                print(
                    f"  steps {lo}-{hi}: n={int(r.sum())} xy {float(e[r][:, :2].mean()):.4f} z {float(e[r][:, 2].mean()):.4f} "
                    f"rz {float(e[r][:, 5].mean()):.4f} gripper {float(e[r][:, 6].mean()):.4f}"
                )


def localize(args) -> None:
    import torch.nn.functional as F

    from policies.bc.data import BCDataset, image_tensor
    from policies.bc.models import KeypointCNN

    torch.manual_seed(0)
    tr, val = _split(args.data)
    dtr, dva = BCDataset(args.data, tr[:120], images=True), BCDataset(args.data, val[:20], images=True)
    cols = [25, 26, 28, 29]  # goal x, y and object x, y in the state vector
    tm, ts = dtr.states[:, cols].mean(0), dtr.states[:, cols].std(0)
    sample = image_tensor(dtr.rgb[::20].numpy(), dtr.depth[::20].numpy())
    im_m, im_s = sample.mean((0, 2, 3))[:, None, None], sample.std((0, 2, 3))[:, None, None]
    enc = KeypointCNN(8 if args.first_frame else 4, 64, 128)
    head = torch.nn.Linear(128, 4)
    opt = torch.optim.Adam(list(enc.parameters()) + list(head.parameters()), lr=1e-3)

    def run(ds, rows):
        x = (ds.batch(rows)[0] - im_m) / im_s
        if args.first_frame:
            x = torch.cat([x, (ds.first_images(rows) - im_m) / im_s], 1)
        return head(enc(x)), (ds.states[rows][:, cols] - tm) / ts

    t0 = time.time()
    for step in range(1, args.steps + 1):
        p, y = run(dtr, torch.randint(len(dtr), (32,)))
        loss = F.mse_loss(p, y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % max(1, args.steps // 5) == 0 or step == args.steps:
            with torch.no_grad():
                p, y = run(dva, torch.arange(0, len(dva), 7))
                cm = (((p - y) * ts) ** 2).mean(0).sqrt() * 100
            print(
                f"step {step}: held-out rms (cm) goal x {cm[0]:.2f} y {cm[1]:.2f}, object x {cm[2]:.2f} y {cm[3]:.2f} "
                f"({step / (time.time() - t0):.1f} steps/s)",
                flush=True,
            )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("readout", "actions"):
        p = sub.add_parser(name)
        p.add_argument("--ckpt", required=True, help="BC checkpoint path or shipped name")
        p.add_argument("--data", default="runs/bc/relocate_v3")
    p = sub.add_parser("localize")
    p.add_argument("--data", default="runs/bc/relocate_v3")
    p.add_argument("--first-frame", action="store_true")
    p.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    dict(readout=readout, actions=actions, localize=localize)[args.cmd](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
