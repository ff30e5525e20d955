"""Export episodes of a dataset as a contact sheet (PNG) and an animation (GIF, or MP4).

    python -m demos.export DIR --out DIR/preview [--episodes 0 1 2] [--format gif|mp4]

The contact sheet has one row per episode: the keyframes I_0..I_T and then the goal image,
with a green (success) or red (failure) bar on the left.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import Literal

import numpy as np
import tyro

from demos.reader import DatasetError, episode_paths, read_episode


def contact_sheet(episodes, scale: int = 1) -> np.ndarray:
    rows = []
    width = max(len(e.rgb) for e in episodes) + 1
    for e in episodes:
        h, w = e.rgb.shape[1:3]
        tiles = list(e.rgb) + [e.hl["goal_rgb"]]
        tiles += [np.full((h, w, 3), 255, np.uint8)] * (width - len(tiles))
        bar = np.zeros((h, 4, 3), np.uint8)
        bar[...] = (40, 180, 60) if e.success else (200, 40, 40)
        sep = np.full((h, 1, 3), 255, np.uint8)
        row = np.concatenate([bar] + [x for t in tiles for x in (t, sep)], axis=1)
        rows.append(row)
        rows.append(np.full((1, row.shape[1], 3), 255, np.uint8))
    sheet = np.concatenate(rows, axis=0)
    if scale > 1:
        sheet = sheet.repeat(scale, 0).repeat(scale, 1)
    return sheet


@dataclass
class Args:
    dataset: tyro.conf.Positional[str]
    """dataset folder"""
    out: str = ""
    """output folder (default: DATASET/preview)"""
    episodes: tuple[int, ...] = ()
    """episode indices to export (default: the first 8)"""
    format: Literal["gif", "mp4"] = "gif"
    """animation format"""
    scale: int = 2
    """pixel upscaling of the images"""
    fps: int = 4


def main(args: Args) -> int:
    import imageio.v2 as imageio

    try:
        paths = episode_paths(args.dataset)
        by_index = {int(os.path.basename(p)[3:9]): p for p in paths}
        chosen = list(args.episodes) or sorted(by_index)[:8]
        missing = [i for i in chosen if i not in by_index]
        if missing:
            raise DatasetError(f"{args.dataset}: no episodes {missing}")
        eps = [read_episode(by_index[i]) for i in chosen]
    except DatasetError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    out = args.out or os.path.join(args.dataset, "preview")
    os.makedirs(out, exist_ok=True)
    sheet = contact_sheet(eps, args.scale)
    sheet_path = os.path.join(out, "contact_sheet.png")
    imageio.imwrite(sheet_path, sheet)
    frames = []
    for e in eps:
        goal = e.hl["goal_rgb"]
        for f in e.rgb:
            frames.append(np.concatenate([f, np.full((f.shape[0], 2, 3), 255, np.uint8), goal], axis=1))
    frames = [f.repeat(args.scale, 0).repeat(args.scale, 1) for f in frames]
    anim_path = os.path.join(out, f"episodes.{args.format}")
    if args.format == "gif":
        imageio.mimsave(anim_path, frames, duration=1.0 / args.fps, loop=0)
    else:
        imageio.mimsave(anim_path, frames, fps=args.fps, macro_block_size=1)
    print(f"wrote {sheet_path} and {anim_path} ({len(eps)} episodes)")
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
