"""What the pick-and-places of a random dataset did to the objects (the counts behind RESULTS' round 8).

    python benchmarks/placement_stats.py runs/data/random1000 runs/data/random_bowl600

Per dataset and per picked kind (the object nearest the pick point, within 5 cm of it): episodes, held
grasps (status ``ok``), how far the held object moved after the release began (median, and the share
beyond 3 cm: a football that rolls away), and how many episodes ended with it inside a bowl's inner
footprint when it had started outside. Read from the episodes' recorded simulator states; no simulation.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict

import numpy as np

RELEASE = 3  # index of the release stage in ``frame_stage``


def _stats(path: str) -> dict:
    import h5py

    from demos.reader import episode_paths
    from hl_tasks import geometry as G
    from hl_tasks.objects import BOWL_KINDS, OBJECT_SPECS

    rows = defaultdict(lambda: dict(episodes=0, held=0, rolls=[], into_bowl=0))
    for p in episode_paths(path):
        with h5py.File(p, "r") as f:
            if f.attrs["source"] != "random":
                continue
            actors = {k: f["traj/env_states/actors"][k][:, :2] for k in f["traj/env_states/actors"] if k != "goal_site"}
            pick = G.base_to_world(np.r_[f["hl/action_base"][:2], 0.0])[:2]
            near = {k: float(np.linalg.norm(xy[0] - pick)) for k, xy in actors.items()}
            kind = min(near, key=near.get)
            if near[kind] > 0.05 or kind in BOWL_KINDS:
                continue
            r = rows[kind]
            r["episodes"] += 1
            if f.attrs["status"] != "ok":
                continue
            r["held"] += 1
            stage = f["hl/frame_stage"][:]
            release_step = int(f["hl/keyframe_env_step"][int(np.argmax(stage == RELEASE)) - 1])
            xy = actors[kind]
            r["rolls"].append(float(np.linalg.norm(xy[-1] - xy[release_step])))
            for b in BOWL_KINDS:
                if b in actors:
                    inner = OBJECT_SPECS[b].inner_half_extent[0]
                    d0, d1 = np.linalg.norm(xy[0] - actors[b][-1]), np.linalg.norm(xy[-1] - actors[b][-1])
                    r["into_bowl"] += int(d0 > inner and d1 < inner)
    out = {}
    for kind, r in sorted(rows.items()):
        rolls = np.asarray(r["rolls"])
        out[kind] = dict(
            episodes=r["episodes"],
            held=r["held"],
            into_bowl=r["into_bowl"],
            roll_median_cm=round(float(np.median(rolls)) * 100, 2) if len(rolls) else None,
            roll_over_3cm=round(float((rolls > 0.03).mean()), 3) if len(rolls) else None,
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="+", help="dataset folders (hl-tasks format)")
    args = ap.parse_args(argv)
    res = {d: _stats(d) for d in args.data}
    for d, per in res.items():
        print(d)
        print("  kind      episodes  held  into a bowl  roll after release: median cm, share > 3 cm")
        for kind, s in per.items():
            print(
                f"  {kind:9s} {s['episodes']:8d} {s['held']:5d} {s['into_bowl']:12d}  {s['roll_median_cm']!s:>8}  {s['roll_over_3cm']!s:>6}"
            )
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
