"""Merge converted-demo folders into one training folder, by symbolic links.

    python -m policies.bc.convert --src runs/demos/relocate_s3000 --out runs/bc/relocate_s3000 --index-offset 3000
    python -m policies.bc.merge --out runs/bc/relocate_v4 --src runs/bc/relocate_v3 runs/bc/relocate_s3000
    python -m policies.bc.train --model bc_cnn --data runs/bc/relocate_v4 ...

``policies.bc.train`` and ``BCDataset`` read one folder; this links every episode of each ``--src`` folder into
``OUT/episodes/`` (nothing is copied, so the sources must stay where they are) and writes
``OUT/manifest.json`` with the sources and their counts. Episodes are named by their index, so two sources
holding the same index are refused with both files named (convert one of them with ``--index-offset``).
The split by episode index (``policies.train.seeds``: index % 10 == 5 validates, index % 10 == 0 is the test
split) is the same in every source, so it survives the merge. Running it again with
more sources, or after a source grew, adds the new links and keeps the old ones.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass

import tyro


@dataclass
class Args:
    out: str
    """the merged folder (created; links already there are kept)"""
    src: tuple[str, ...]
    """converted-demo folders (``policies.bc.convert``, or other merged folders)"""


def run(args: Args, log=print) -> dict:
    from demos.writer import write_json_atomic
    from policies.bc.data import BCDataError, bc_episode_paths, link_episodes, read_bc_episode

    if not args.src:
        raise SystemExit("error: name at least one --src folder")
    out_abs = os.path.abspath(args.out)
    sources = []
    try:
        for s in args.src:
            if os.path.abspath(s) == out_abs:
                raise SystemExit(f"error: --src {s} is the output folder")
            n = link_episodes(s, args.out)
            ok = sum(read_bc_episode(p, load_images=False)["success"] for p in bc_episode_paths(s))
            sources.append(dict(folder=os.path.abspath(s), episodes=n, successes=int(ok)))
            log(f"{s}: {n} episodes linked ({ok} successful)")
    except BCDataError as e:
        raise SystemExit(f"error: {e}") from e
    man_path = os.path.join(args.out, "manifest.json")
    if os.path.exists(man_path):  # an earlier merge into OUT: keep the sources this call did not name
        with open(man_path) as f:
            named = {s["folder"] for s in sources}
            sources = [s for s in json.load(f).get("sources", []) if s["folder"] not in named] + sources
    total = len(bc_episode_paths(args.out))
    man = dict(kind="merged", sources=sources, episodes=total)
    write_json_atomic(man_path, man)
    log(json.dumps(dict(episodes=total, successes=sum(s["successes"] for s in sources))))
    return man


def main(args: Args) -> int:
    run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
