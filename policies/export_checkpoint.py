"""Write the shipped form of a training checkpoint: weights, config and step, no optimizer state.

    python -m policies.export_checkpoint runs/train/pp/last.pt policies/checkpoints/predictive.pt
    python -m policies.export_checkpoint runs/transporter/plain500/last.pt transporter_baseline/checkpoints/transporter.pt
"""

from __future__ import annotations

import os
import sys

from policies.checkpoint_io import load_state, save_state


def export(src: str, dst: str) -> dict:
    data = load_state(src)
    data.pop("optimizer", None)
    save_state(dst, data)
    return data


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    d = export(argv[0], argv[1])
    print(f"{argv[1]}: {d['kind']} at step {d.get('step')}, {os.path.getsize(argv[1]) / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
