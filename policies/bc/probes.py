"""Three probes that aim the image work of the relocation setting before more data or a wider encoder.

``first-frame``
    What the episode's first frame (64x64 RGB-D, the arm at rest and out of view) tells about the scene:
    a hand-made colour / depth segmentation (the floor: what 64 px allow without learning) and the image encoder
    of the BC models with the ``absolute`` read-out trained on first frames alone (``policies.bc.readout``), both
    scored on the same held-out frames: goal and object position (cm), the sponge's yaw (degrees, modulo a
    half-turn) and the kind.
``closed-loop``
    A trained image model run closed-loop: its read-out of the scene at every step against the simulator's
    state, each episode's error split into its bias (the episode's mean error) and jitter (the spread about it).

Seeds: the first frames come from seeds of no table (30000+ by default); the closed loop runs on the selection seeds
(2000+), never the test seeds.
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import dataclass
from typing import Annotated, Union

import numpy as np
import torch
import tyro

from hl_tasks import geometry as G
from policies.bc import env as E
from policies.bc import readout as R
from policies.train import TrainArgs

GOAL_GREEN_MARGIN = 40
"""a goal-disc pixel's green exceeds its red and blue by this much (0-255); the disc is (80, 206, 80)"""
FLAT_BELOW = 0.005
"""m above the table: the goal disc is flat, the objects stand higher"""
OBJECT_BELOW = 0.12
"""m: the objects are at most 6 cm tall, the resting hand 32 cm above the table"""
COLOURFUL_ABOVE = 50
"""a sponge's mean colour spreads over the channels by more than this (yellow foam, or its green pad when it lies
pad up); the football is white and grey (spread ~2)"""


# ---------------------------------------------------------------------------------------------- first frames
def render_first_frames(env_id: str, seeds: list[int], quiet: bool = False) -> dict[str, np.ndarray]:
    """The scene camera's first frame of each seed: ``rgb`` (N, H, W, 3) uint8, ``depth`` (N, H, W) int16 mm, and
    ``state`` (N, POLICY_STATE_DIM), the policy state with the target's kind."""
    from tqdm import tqdm

    env = E.ControlWrapper(env_id)
    rgb, depth, state = [], [], []
    try:
        for s in tqdm(seeds, desc="first frames", disable=quiet):
            obs = env.reset(int(s))
            rgb.append(obs["rgb"])
            depth.append(obs["depth"])
            state.append(E.policy_state(obs["state"], E.kind_index(obs["target_kind"])).numpy())
    finally:
        env.close()
    return dict(rgb=np.stack(rgb), depth=np.stack(depth), state=np.stack(state).astype(np.float32), seeds=np.asarray(seeds))


def segment_scene(rgb: np.ndarray, depth_mm: np.ndarray, cam: G.CameraGeometry) -> dict:
    """The hand-made estimate of one first frame: the goal disc's centre (green flat pixels), the object's centre
    (pixels 0.5-12 cm above the table, back-projected with their depth), its yaw modulo a half-turn (the long axis
    of those points) and its kind (colourful: sponge; white: football). Positions are NaN where no pixel qualifies."""
    d = G.depth_to_meters(depth_mm)
    h = cam.depth_to_heightmap(d)
    jj, ii = np.meshgrid(np.arange(cam.height), np.arange(cam.width), indexing="ij")
    pts = cam.pixel_to_world(np.stack([ii + 0.5, jj + 0.5], -1), d)
    c = rgb.astype(np.int32)
    goal = (c[..., 1] - np.maximum(c[..., 0], c[..., 2]) > GOAL_GREEN_MARGIN) & (h < FLAT_BELOW) & (d > 0)
    obj = (h >= FLAT_BELOW) & (h < OBJECT_BELOW) & (d > 0)
    out = dict(goal=np.full(2, np.nan), object=np.full(2, np.nan), yaw=np.nan, sponge=False)
    if goal.any():
        out["goal"] = pts[goal][:, :2].mean(0)
    if obj.any():
        p = pts[obj][:, :2]
        out["object"] = p.mean(0)
        q = p - p.mean(0)
        cxx, cyy, cxy = (q[:, 0] ** 2).mean(), (q[:, 1] ** 2).mean(), (q[:, 0] * q[:, 1]).mean()
        out["yaw"] = 0.5 * math.atan2(2 * cxy, cxx - cyy)  # the long side is the sponge's local x
        mean = c[obj].mean(0)
        out["sponge"] = bool(mean.max() - mean.min() > COLOURFUL_ABOVE)
    return out


def half_turn_error(a, b) -> np.ndarray:
    """|a - b| of yaws modulo a half-turn (rad, in [0, pi/2])."""
    return np.abs(G.wrap_half_pi(np.asarray(a) - np.asarray(b)))


def scene_errors(goal, obj_xy, yaw, sponge, state: np.ndarray) -> dict:
    """Errors of estimates (N, 2), (N, 2), (N,), (N,) bool against raw policy states (N, D): median and mean goal
    and object error (cm), the sponges' yaw error (degrees, modulo a half-turn) and the kind accuracy."""
    from hl_tasks.objects import TARGET_KINDS
    from hl_tasks.tasks.base import quat_yaw

    st = torch.as_tensor(state)
    is_sponge = state[:, -len(TARGET_KINDS) + TARGET_KINDS.index("sponge")] > 0.5
    true_yaw = quat_yaw(st[:, E.OBJ_QUAT_SLICE]).numpy()
    ge = 100 * np.linalg.norm(goal - state[:, E.GOAL_SLICE], axis=1)
    oe = 100 * np.linalg.norm(obj_xy - state[:, E.OBJ_XY_SLICE], axis=1)
    ye = np.degrees(half_turn_error(yaw, true_yaw))[is_sponge]

    def stats(x):
        x = x[np.isfinite(x)]
        return dict(median=float(np.median(x)), mean=float(np.mean(x)), p90=float(np.percentile(x, 90)), n=int(len(x)))

    return dict(
        goal_cm=stats(ge),
        object_cm=stats(oe),
        sponge_yaw_deg=stats(ye),
        kind_accuracy=float(np.mean(np.asarray(sponge) == is_sponge)),
        missing=int(np.sum(~np.isfinite(ge)) + np.sum(~np.isfinite(oe))),
    )


def chance_errors(state_train: np.ndarray, state_test: np.ndarray) -> dict:
    """The errors of the best constant guess (the training frames' mean positions, their circular mean yaw, the
    commoner kind): what a read-out at chance scores."""
    from hl_tasks.objects import TARGET_KINDS
    from hl_tasks.tasks.base import quat_yaw

    n = len(state_test)
    yaw = quat_yaw(torch.as_tensor(state_train)[:, E.OBJ_QUAT_SLICE]).numpy()
    mean_yaw = 0.5 * math.atan2(np.sin(2 * yaw).mean(), np.cos(2 * yaw).mean())
    frac = float((state_train[:, -len(TARGET_KINDS) + TARGET_KINDS.index("sponge")] > 0.5).mean())
    return scene_errors(
        np.repeat(state_train[:, E.GOAL_SLICE].mean(0)[None], n, 0),
        np.repeat(state_train[:, E.OBJ_XY_SLICE].mean(0)[None], n, 0),
        np.full(n, mean_yaw),
        np.full(n, frac >= 0.5),
        state_test,
    )


class FirstFrameFamily:
    """The absolute read-out of a BC image model's encoder, trained on first frames (``policies.train.fit``)."""

    name = "bc"
    select_metric = "readout"
    select_mode = "min"

    def __init__(self, frames: dict, train_rows: np.ndarray, val_rows: np.ndarray, path: str, env_id: str, encoder: str):
        from policies.bc.data import camera_input

        self.x = camera_input(frames["rgb"], frames["depth"]).float()
        self.state = torch.as_tensor(frames["state"])
        self.train_rows, self.val_rows = torch.as_tensor(train_rows), torch.as_tensor(val_rows)
        from policies.train.seeds import data_entry

        self.entries = [data_entry(path, env_id, frames["seeds"][train_rows].tolist())]
        self.encoder = encoder
        self.batch_size, self.shift = 64, 0

    def build_model(self):
        from policies.bc.models import BCConfig, BCModel

        m = BCModel(BCConfig(model="bc_cnn", readout="absolute", encoder=self.encoder))
        xs, st = self.x[self.train_rows], self.state[self.train_rows]
        m.set_normalization(st.mean(0), st.std(0), xs.mean((0, 2, 3)), xs.std((0, 2, 3)))
        return m

    def batch(self, step, gen, rng):
        from policies.bc.data import random_shift

        rows = self.train_rows[torch.randint(len(self.train_rows), (self.batch_size,), generator=gen)]
        return dict(x=random_shift(self.x[rows], self.shift, gen), state=self.state[rows])

    def loss(self, model, b):
        aux = R.absolute_loss(model.read_scene(b["x"]), b["state"], model.state_mean, model.state_std)
        return aux, dict(readout=float(aux.detach()))

    def validate(self, model, device):
        with torch.no_grad():
            x, st = self.x[self.val_rows].to(device), self.state[self.val_rows].to(device)
            pred = model.read_scene(x)
            return dict(readout=float(R.absolute_loss(pred, st, model.state_mean, model.state_std)))

    def data_card(self):
        return self.entries


@dataclass
class FirstFrameArgs(TrainArgs):
    """Probe 1 and 2: the first frame's read-out, learned and hand-made."""

    env: str = "HLRelocate-v1"
    frames: int = 2000
    """first frames rendered (seeds ``seed_from`` on); every fifth is held out"""
    seed_from: int = 30000
    """first seed of the frames (clear of the test seeds 1000-1999 and the selection seeds 2000-2999)"""
    encoder: str = "keypoints"
    """the BC image encoder to train (keypoints or conv)"""
    random_shift: int = 0
    """shift each training frame by up to this many pixels"""
    steps: int = 4000
    batch_size: int = 64
    lr: float = 1e-3
    eval_every: int = 1000
    """the held-out frames' read-out loss is logged every this many steps; it chooses nothing (last.pt is scored)"""
    auto_resume: bool = True
    out: str = "runs/probes/first_frame"


def first_frame_probe(args: FirstFrameArgs) -> dict:
    from hl_tasks.objects import TARGET_KINDS
    from policies.train import fit

    os.makedirs(args.out, exist_ok=True)
    cache = os.path.join(args.out, "frames.npz")
    seeds = list(range(args.seed_from, args.seed_from + args.frames))
    frames = None
    if os.path.exists(cache):
        frames = dict(np.load(cache))
        if frames["seeds"].tolist() != seeds:
            raise SystemExit(f"error: {cache} holds other seeds than --seed-from {args.seed_from} --frames {args.frames}")
    if frames is None:
        frames = render_first_frames(args.env, seeds, args.quiet)
        np.savez_compressed(cache, **frames)
    n = len(seeds)
    test = np.arange(n) % 5 == 0
    train_rows, test_rows = np.nonzero(~test)[0], np.nonzero(test)[0]
    st_test = frames["state"][test_rows]

    cam = G.CameraGeometry.scene_camera(frames["rgb"].shape[2], frames["rgb"].shape[1])
    seg = [segment_scene(frames["rgb"][i], frames["depth"][i], cam) for i in test_rows]
    hand = scene_errors(
        np.stack([s["goal"] for s in seg]),
        np.stack([s["object"] for s in seg]),
        np.array([s["yaw"] for s in seg]),
        np.array([s["sponge"] for s in seg]),
        st_test,
    )
    fam = FirstFrameFamily(frames, train_rows, test_rows, cache, args.env, args.encoder)
    fam.batch_size, fam.shift = args.batch_size, args.random_shift
    args.data = [cache]
    fit(fam, args)
    from policies.bc.checkpoint import load_bc

    model, _ = load_bc(os.path.join(args.out, "last.pt"))  # the run's end: nothing is chosen on the scored frames
    with torch.no_grad():
        pred = model.read_scene(fam.x[torch.as_tensor(test_rows)])
        dec = R.decode_absolute(pred, model.state_mean, model.state_std)
    learned = scene_errors(
        dec["goal"].numpy(),
        dec["object"][:, :2].numpy(),
        dec["yaw"].numpy(),
        (dec["kind"].argmax(-1) == TARGET_KINDS.index("sponge")).numpy(),
        st_test,
    )
    summary = dict(
        probe="first_frame",
        env=args.env,
        seeds=[seeds[0], seeds[-1]],
        train_frames=int(len(train_rows)),
        held_out_frames=int(len(test_rows)),
        image_size=int(frames["rgb"].shape[1]),
        metres_per_pixel_at_table=cam.meters_per_pixel_at_table,
        hand_made=hand,
        learned=dict(encoder=args.encoder, steps=args.steps, scored="last.pt", **learned),
        chance=chance_errors(frames["state"][train_rows], st_test),
        command=" ".join(["python -m policies.bc.probes"] + sys.argv[1:]),
    )
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
    return summary


# ---------------------------------------------------------------------------------------------- closed loop
@dataclass
class ClosedLoopArgs:
    """Probe 3: a trained image model's scene read-out along its own closed-loop episodes."""

    ckpt: str
    """a policies.bc.train checkpoint of an image model with a read-out (aux_weight > 0)"""
    env: str = "HLRelocate-v1"
    episodes: int = 20
    seed: int = 2000
    """first seed (the selection seeds 2000-2999; the test seeds stay for the tables)"""
    steps: int = E.EPISODE_STEPS
    """control steps an episode runs (the harness's full episode by default)"""
    out: str = "runs/probes/closed_loop"
    latch: bool = False
    """act as the policy option ``latch=True`` does (the goal, and the object until the first close, from the first
    frame's read-out), and score that read-out"""
    threads: int = 2
    """torch threads of this process (1 when two jobs share the two cores)"""
    quiet: bool = False


QUANTITIES = {"goal": slice(0, 2), "object_xy": slice(2, 4), "object_z": slice(4, 5), "tcp_to_object": slice(5, 8)}
"""slices of the scene features (``policies.bc.env.AUX_INDEX`` order) scored in the closed loop (m)"""
YAW_SIN, YAW_COS = 12, 13
"""the double angle of the yaw relative to the hand in the scene features"""
KIND_FEATURES = slice(14, None)
"""the kind scores in the scene features"""


def estimated_scene(
    model, x: torch.Tensor, proprio: torch.Tensor, first: torch.Tensor | None, readout: torch.Tensor | None = None
) -> torch.Tensor:
    """A model's estimate of the scene features (n, len(AUX_INDEX)) in raw units, whichever its read-out
    (``readout``: the absolute read-out the policy decided from, when it was not the model's own of ``x``)."""
    idx = E.AUX_INDEX
    with torch.no_grad():
        pred = model.read_scene(x, first) if readout is None else readout
        if model.cfg.uses_absolute_readout:
            pred = R.scene_features(pred, proprio, model.state_mean, model.state_std)
    return pred * model.state_std[idx] + model.state_mean[idx]


def bias_and_jitter(errors: np.ndarray) -> dict:
    """One episode's errors (T, d): the length of the mean error (bias), the RMS distance about it (jitter) and the
    RMS error (= sqrt(bias^2 + jitter^2))."""
    b = errors.mean(0)
    return dict(
        bias=float(np.linalg.norm(b)),
        jitter=float(np.sqrt(((errors - b) ** 2).sum(-1).mean())),
        rms=float(np.sqrt((errors**2).sum(-1).mean())),
    )


def closed_loop_probe(args: ClosedLoopArgs) -> dict:
    from tqdm import tqdm

    from hl_tasks.objects import TARGET_KINDS
    from policies.bc.env import ControlWrapper, kind_index, policy_state, proprio
    from policies.train.seeds import TEST_SEEDS

    if any(s in TEST_SEEDS for s in range(args.seed, args.seed + args.episodes)):
        raise SystemExit(
            f"error: seeds {args.seed}-{args.seed + args.episodes - 1} reach the test seeds {TEST_SEEDS.start}-{TEST_SEEDS.stop - 1}, "
            "which only the tables use; probe on the selection seeds (--seed 2000)"
        )
    torch.set_num_threads(args.threads)
    pol = make_policy_from_ckpt(args.ckpt, latch=args.latch)
    if not pol.model.cfg.images or not hasattr(pol.model, "aux"):
        raise SystemExit(f"error: {args.ckpt} holds no image model with a scene read-out (aux_weight > 0)")
    env = ControlWrapper(args.env, max_steps=args.steps)
    per_ep = []
    sponge_col = -len(TARGET_KINDS) + TARGET_KINDS.index("sponge")
    try:
        for ep in tqdm(range(args.episodes), desc="closed loop", disable=args.quiet):
            seed = args.seed + ep
            obs = env.reset(seed)
            pol.reset(env, seed)
            errs = {k: [] for k in (*QUANTITIES, "yaw")}
            kind_ok, success, closed = [], False, False
            phase = {"before the first close": [], "after it": []}
            for _ in range(env.max_steps):
                truth = policy_state(obs["state"], kind_index(obs["target_kind"]))
                dec = pol.act(obs, env)
                x = pol.window[-1][None]
                first = pol.first[None] if pol.model.cfg.uses_first_frame else None
                est = estimated_scene(pol.model, x, proprio(obs["state"])[None], first, pol.readout)[0]
                t = truth[E.AUX_INDEX]
                for k, sl in QUANTITIES.items():
                    errs[k].append((est[sl] - t[sl]).numpy())
                if truth[sponge_col] > 0.5:  # the yaw relative to the hand, modulo a half-turn, from the double angle
                    da = math.atan2(float(est[YAW_SIN]), float(est[YAW_COS])) - math.atan2(float(t[YAW_SIN]), float(t[YAW_COS]))
                    errs["yaw"].append(np.array([0.5 * (np.remainder(da + np.pi, 2 * np.pi) - np.pi)]))
                kind_ok.append(bool((est[KIND_FEATURES].argmax() == t[KIND_FEATURES].argmax()).item()))
                closed = closed or float(dec.action[-1]) < 0
                phase["after it" if closed else "before the first close"].append(errs["object_xy"][-1])
                obs, info, done = env.step(dec.action)
                success = success or info["success"]
                if done:
                    break
            rec = dict(seed=seed, kind=obs["target_kind"], success=bool(success), steps=len(kind_ok))
            for k, v in errs.items():
                if v:
                    rec[k] = bias_and_jitter(np.stack(v))
            rec["kind_accuracy"] = float(np.mean(kind_ok))
            rec["object_xy_rms_by_phase"] = {k: float(np.sqrt((np.stack(v) ** 2).sum(-1).mean())) for k, v in phase.items() if v}
            per_ep.append(rec)
    finally:
        env.close()

    def agg(key):
        rows = [r[key] for r in per_ep if key in r]
        return {m: float(np.mean([r[m] for r in rows])) for m in ("bias", "jitter", "rms")} | dict(episodes=len(rows))

    summary = dict(
        probe="closed_loop",
        ckpt=args.ckpt,
        env=args.env,
        seeds=[args.seed, args.seed + args.episodes - 1],
        readout=pol.model.cfg.readout,
        latch=args.latch,
        success=sum(r["success"] for r in per_ep),
        episodes=len(per_ep),
        metres={k: agg(k) for k in QUANTITIES},
        sponge_yaw_rad=agg("yaw"),
        kind_accuracy=float(np.mean([r["kind_accuracy"] for r in per_ep])),
        object_xy_rms_by_phase={
            k: float(np.mean([r["object_xy_rms_by_phase"][k] for r in per_ep if k in r["object_xy_rms_by_phase"]]))
            for k in ("before the first close", "after it")
            if any(k in r["object_xy_rms_by_phase"] for r in per_ep)
        },
        per_episode=per_ep,
        command=" ".join(["python -m policies.bc.probes"] + sys.argv[1:]),
    )
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
    return summary


def make_policy_from_ckpt(ckpt: str, **opts):
    """The registered BC policy that runs this checkpoint (``opts``: further options of ``BCOptions``)."""
    from policies.bc.checkpoint import load_bc
    from policies.registry import make_policy

    model, _ = load_bc(ckpt)
    return make_policy(model.cfg.model, ckpt=ckpt, **opts)


Probe = Union[
    Annotated[FirstFrameArgs, tyro.conf.subcommand("first-frame")],
    Annotated[ClosedLoopArgs, tyro.conf.subcommand("closed-loop")],
]


def main(args) -> int:
    res = first_frame_probe(args) if isinstance(args, FirstFrameArgs) else closed_loop_probe(args)
    res = {k: v for k, v in res.items() if k != "per_episode"}
    print(json.dumps(res, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Probe, description=__doc__)))

__all__ = ["segment_scene", "scene_errors", "bias_and_jitter", "first_frame_probe", "closed_loop_probe"]
