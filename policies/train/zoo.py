"""The checkpoint registry: every shipped checkpoint in one folder (``policies/checkpoints/``), one table
(``SHIPPED``: name, family, what it is, the command that made it, its training data with env ids and seed
ranges) and one way to resolve a name or a path. ``policies.models.load(name_or_path)`` returns the model of
the stored kind; ``python -m policies.train.zoo`` prints the table.

A checkpoint written by the shared loop carries its own card (``extra.card``); for the shipped files made
before the loop existed, the card is this table's entry.
"""

from __future__ import annotations

import os
import sys
from dataclasses import asdict, dataclass, field

CHECKPOINT_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "checkpoints")


@dataclass(frozen=True)
class Shipped:
    name: str
    family: str
    kind: str
    what: str
    command: str
    training_data: list[dict] = field(default_factory=list)
    """``policies.train.seeds.data_entry`` records: path, env_id, episodes, seeds (inclusive ranges)"""
    code: str = "5af99c0"
    """the commit whose code ``command`` ran on (the files made before the shared loop: its trainers' flags)"""

    @property
    def path(self) -> str:
        return os.path.join(CHECKPOINT_DIR, self.name + ".pt")

    def card(self) -> dict:
        return dict(asdict(self), selected_by="(made before the shared loop: see docs/notebook/)")


def _d(path: str, env_id: str, lo: int, hi: int, episodes: int | None = None) -> dict:
    return dict(path=path, env_id=env_id, episodes=episodes if episodes is not None else hi - lo + 1, seeds=[[lo, hi]])


_RANDOM = [
    _d("runs/data/random1000", "HLPickPlaceRandom-v1", 0, 999),
    _d("runs/data/random_bowl600", "HLPickPlaceRandom-v1", 1000, 1599),
    _d("runs/data/random_bowl_centred600", "HLPickPlaceRandom-v1", 2000, 2599),
]
_RELOCATE = [_d("runs/bc/relocate_v3", "HLRelocate-v1", 0, 599)]
_GRASPS = [
    _d("runs/grasps/main", env, 0, 612)
    for env in ("HLPickPlaceRandom-v1", "HLRelocate-v1", "HLRelocateObstacles-v1", "HLPlaceRoundBowl-v1")
]
_ROUND = [_d("runs/demos/round500", "HLPlaceRoundBowl-v1", 0, 499)]

SHIPPED: dict[str, Shipped] = {
    s.name: s
    for s in (
        Shipped(
            "predictive",
            "predictive",
            "svg",
            "the visual predictive model (SVG-LP style, transport source with mask, self-feed, "
            "last frame x10), a chain of fine-tunes on random pick-and-place data",
            "see docs/notebook/predictive.md (runs/train/transport_bowl3_mask)",
            _RANDOM,
        ),
        Shipped(
            "cvae",
            "predictive",
            "cvae",
            "the CVAE baseline (transport source with mask, flips lr+ud), 5,000 steps from scratch",
            "python -m policies.train_predictive --data runs/data/random1000 runs/data/random_bowl600 runs/data/random_bowl_centred600 "
            "--out runs/train/cvae_bowl3_mask --model cvae --transport True --transport-mask True --flips lr+ud --steps 5000",
            _RANDOM,
        ),
        Shipped(
            "babbling",
            "predictive",
            "svg",
            "the predictor trained 800 steps on low-level babbling (the visual-MPC model)",
            "python -m policies.train_predictive --data runs/data/babbling200 --out runs/train/babbling --config small --steps 800",
            [_d("runs/data/babbling200", "HLPickPlaceRandom-v1", 0, 199)],
        ),
        Shipped(
            "foresight",
            "predictive",
            "svg",
            "the shipped predictor fine-tuned 1,000 steps on visual foresight's own data (--policy foresight: its "
            "candidates, then the retreat out of view), half the batches the last candidate and its retreat "
            "(the visual-MPC model with retreat=1)",
            "python -m policies.predictive.train --data runs/data/foresight1000 --out runs/train/foresight --init predictive "
            "--steps 1000 --eval-every 200 --tail 18",
            [_d("runs/data/foresight1000", "HLPickPlaceRandom-v1", 0, 999)] + _RANDOM,
            code="f400106",
        ),
        Shipped(
            "gqcnn",
            "gqcnn",
            "gqcnn",
            "the Dex-Net 2.0-style grasp quality CNN on 613 simulated grasp scenes",
            "python -m policies.gqcnn.train --data runs/grasps/main --out runs/gqcnn/main --steps 4000",
            _GRASPS,
        ),
        Shipped(
            "transporter",
            "transporter",
            "transporter",
            "the Transporter network on 500 oracle demos of the round bowl",
            "python -m transporter_baseline.train --data runs/demos/round500 --out runs/transporter/plain500 --steps 1200",
            _ROUND,
        ),
        Shipped(
            "transporter_goal",
            "transporter",
            "transporter",
            "the goal-conditioned Transporter (goal-split) on the same demos",
            "python -m transporter_baseline.train --data runs/demos/round500 --out runs/transporter/goal500 --goal --steps 1200",
            _ROUND,
        ),
        Shipped(
            "bc_state",
            "bc",
            "bc",
            "the state MLP (bc_state) with robomimic's low-dim recipe for machine-generated data (1024 x 1024, batch "
            "100, 200,000 steps at lr 1e-3, beta-NLL, EMA), training seed 0, the step chosen by rollouts on seeds "
            "2000-2049: Table 1's front row in HLRelocate (92% on seeds 1000-1099)",
            "RECIPE=rm_mg NLL_BETA=1 SEEDS=0 experiments/study2_table1.sh "
            "(then python -m policies.export_checkpoint runs/bc_train/r12_bc_state_rm_mg_s0/best.pt "
            "policies/checkpoints/bc_state.pt)",
            [_d("runs/bc/relocate_state", "HLRelocate-v1", 0, 599)],
            code="71264e2",
        ),
        Shipped(
            "bc_transformer",
            "bc",
            "bc",
            "the state transformer (bc_transformer, residual) on the same demos",
            "see docs/notebook/bc.md (runs/bc_train3/bc_transformer)",
            _RELOCATE,
        ),
        Shipped(
            "bc_image",
            "bc",
            "bc",
            "the image model (bc_cnn, first frame, the absolute scene read-out as its bottleneck, random shift 4 px), "
            "40,000 steps from scratch, the step chosen by rollouts on seeds 2000-2049",
            "SHIFT=4 RUNS=single experiments/study2_relocate_image.sh "
            "(then python -m policies.export_checkpoint runs/bc_train/relocate_cnn_abs_single/best.pt policies/checkpoints/bc_image.pt)",
            [_d("runs/bc/relocate_images", "HLRelocate-v1", 0, 599)],
            code="66562e5",
        ),
    )
}


def resolve(name_or_path: str) -> str:
    """A shipped name or an existing file -> its path; anything else is an error naming the shipped names."""
    if name_or_path in SHIPPED:
        path = SHIPPED[name_or_path].path
        if not os.path.exists(path):
            raise FileNotFoundError(f"shipped checkpoint {name_or_path!r} not found at {path}")
        return path
    if not os.path.exists(name_or_path):
        raise FileNotFoundError(f"checkpoint {name_or_path!r}: no such file (shipped names: {', '.join(SHIPPED)})")
    return name_or_path


def shipped_name_of(path: str) -> str | None:
    ap = os.path.abspath(path)
    return next((n for n, s in SHIPPED.items() if os.path.abspath(s.path) == ap), None)


def card_of(name_or_path: str, data: dict | None = None) -> dict:
    """The card of a checkpoint: its own (``extra.card``, written by the shared loop), else the table's entry for a
    shipped file, else an empty card (a checkpoint that records no training data)."""
    from policies.train.checkpoint_io import load_state

    data = data if data is not None else load_state(resolve(name_or_path))
    card = (data.get("extra") or {}).get("card")
    if card:
        return card
    name = name_or_path if name_or_path in SHIPPED else shipped_name_of(name_or_path)
    return SHIPPED[name].card() if name else {}


def table() -> str:
    rows = ["| name | family | kind | what | training data (env: seeds) | command (at commit) |", "|---|---|---|---|---|---|"]
    for s in SHIPPED.values():
        data = "; ".join(f"{e['env_id']}: {e['seeds'][0][0]}-{e['seeds'][-1][1]}" for e in s.training_data)
        rows.append(f"| `{s.name}` | {s.family} | {s.kind} | {s.what} | {data} | `{s.command}` ({s.code}) |")
    return "\n".join(rows) + "\n"


if __name__ == "__main__":
    sys.stdout.write(table())
