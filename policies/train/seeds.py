"""The one split rule and the one seed rule of the project.

* **Split** (every dataset, by episode index): ``index % 10 == 0`` is the test split (never trained on,
  never used to choose anything), ``index % 10 == 5`` validates during training, the rest train.
* **Seeds** (closed-loop evaluation, per task): published tables use ``TEST_SEEDS`` (1000-1999),
  checkpoint selection uses ``SELECT_SEEDS`` (2000-2999), and no training data of a task comes from them.
  A checkpoint's card records the env ids and seed ranges of its training data; ``policies.evaluate``
  refuses to evaluate it on seeds of that data (``overlap``).
"""

from __future__ import annotations

from typing import Iterable, Literal

TEST_RESIDUE, VAL_RESIDUE = 0, 5
TEST_SEEDS = range(1000, 2000)
SELECT_SEEDS = range(2000, 3000)
RESERVED_SEEDS = range(1000, 3000)

Split = Literal["train", "val", "test"]


def split_of(episode_index: int) -> Split:
    r = int(episode_index) % 10
    return "test" if r == TEST_RESIDUE else "val" if r == VAL_RESIDUE else "train"


def split_positions(indices: Iterable[int]) -> dict[str, list[int]]:
    """Positions (into ``indices``) of the training, validation and test episodes."""
    out: dict[str, list[int]] = {"train": [], "val": [], "test": []}
    for pos, idx in enumerate(indices):
        out[split_of(idx)].append(pos)
    return out


def seed_ranges(seeds: Iterable[int]) -> list[list[int]]:
    """Sorted seeds as inclusive ``[first, last]`` runs: ``[0, 1, 2, 5]`` -> ``[[0, 2], [5, 5]]``."""
    out: list[list[int]] = []
    for s in sorted(set(int(x) for x in seeds)):
        if out and s == out[-1][1] + 1:
            out[-1][1] = s
        else:
            out.append([s, s])
    return out


def in_ranges(seed: int, ranges: list[list[int]]) -> bool:
    return any(lo <= seed <= hi for lo, hi in ranges)


def data_entry(path: str, env_id: str, seeds: Iterable[int]) -> dict:
    """One training-data record of a checkpoint card: folder, task and the seed ranges its episodes used."""
    seeds = list(seeds)
    return dict(path=str(path), env_id=str(env_id), episodes=len(seeds), seeds=seed_ranges(seeds))


def merge_entries(entries: list[dict]) -> list[dict]:
    """One record per (path, env id)."""
    out: dict[tuple, dict] = {}
    for e in entries:
        key = (e["path"], e["env_id"])
        if key in out:
            prev = out[key]
            seeds = [s for lo, hi in prev["seeds"] + e["seeds"] for s in range(lo, hi + 1)]
            out[key] = dict(prev, episodes=prev["episodes"] + e["episodes"], seeds=seed_ranges(seeds))
        else:
            out[key] = dict(e)
    return list(out.values())


def overlap(training_data: list[dict], env_id: str, seeds: Iterable[int]) -> list[int]:
    """The evaluation ``seeds`` of ``env_id`` that the training data (card records) also used."""
    ranges = [r for e in training_data if e.get("env_id") == env_id for r in e.get("seeds", [])]
    return [s for s in seeds if in_ranges(s, ranges)]


def reserved_in(training_data: list[dict]) -> list[str]:
    """Human-readable warnings for training data that uses the reserved test or selection seeds."""
    out = []
    for e in training_data:
        bad = [
            s for lo, hi in e.get("seeds", []) for s in range(max(lo, RESERVED_SEEDS.start), min(hi, RESERVED_SEEDS.stop - 1) + 1)
        ]
        if bad:
            out.append(f"{e['path']} ({e['env_id']}): {len(bad)} episodes use the reserved seeds 1000-2999 (first {bad[0]})")
    return out


def describe_ranges(ranges: list[list[int]]) -> str:
    return ", ".join(f"{lo}-{hi}" if lo != hi else str(lo) for lo, hi in ranges)
