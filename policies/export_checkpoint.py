"""Write the shipped form of a training checkpoint: weights (the EMA weights of the shared loop), config, step and
card, no optimizer or resume state.

    python -m policies.export_checkpoint runs/train/pp/best.pt policies/checkpoints/predictive.pt
    python -m policies.export_checkpoint runs/transporter/plain500/best.pt policies/checkpoints/transporter.pt
    python -m policies.export_checkpoint --half runs/gqcnn/main/best.pt policies/checkpoints/gqcnn.pt

``--half`` stores floating-point weights as float16 (half the size; loaders cast them back to float32).
"""

from __future__ import annotations

import os
import sys

from policies.train.checkpoint_io import load_state, save_state


def export(src: str, dst: str, half: bool = False) -> dict:
    data = load_state(src)
    data.pop("optimizer", None)
    data.pop("train_state", None)
    if half:
        data["state_dict"] = {k: v.half() if v.is_floating_point() else v for k, v in data["state_dict"].items()}
        data["stored_as"] = "float16"
    save_state(dst, data)
    return data


def main(argv: list[str]) -> int:
    half = "--half" in argv
    argv = [a for a in argv if a != "--half"]
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    d = export(argv[0], argv[1], half=half)
    print(f"{argv[1]}: {d['kind']} at step {d.get('step')}, {os.path.getsize(argv[1]) / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
