"""Render a picture of every hl-tasks task: scene camera, goal image and a human-view render.

    python -m hl_tasks.render_tasks --out docs/images [--seed 0] [--image-size 256]

Writes ``<out>/<TaskId>.png`` (scene camera | goal image | perspective view) for each task.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import tyro


@dataclass
class Args:
    out: str = "docs/images"
    """folder for the PNG files"""
    seed: int = 0
    """episode seed of every task"""
    image_size: int = 256
    """side of the scene-camera images (the training images are 64x64; same camera pose)"""
    tasks: tuple[str, ...] = ()
    """task ids to render (default: all five)"""


def render_task(env_id: str, seed: int = 0, image_size: int = 256) -> np.ndarray:
    from PIL import Image

    import hl_tasks  # noqa: F401  (registers the tasks)

    env = gym.make(env_id, obs_mode="rgb", render_mode="rgb_array", sensor_configs=dict(width=image_size, height=image_size))
    try:
        env.reset(seed=seed)
        u = env.unwrapped
        scene = u.render_scene_camera(depth=False)["rgb"][0].cpu().numpy()
        goal = u.get_goal_images()["rgb"][0].cpu().numpy()
        human = env.render()[0].cpu().numpy() if hasattr(env.render(), "cpu") else np.asarray(env.render())[0]
        human = np.asarray(Image.fromarray(human).resize((image_size, image_size)))
        gap = np.full((image_size, 4, 3), 255, np.uint8)
        return np.concatenate([scene, gap, goal, gap, human], axis=1)
    finally:
        env.close()


def main(args: Args) -> None:
    from PIL import Image

    import hl_tasks

    os.makedirs(args.out, exist_ok=True)
    for env_id in args.tasks or hl_tasks.TASK_IDS:
        img = render_task(env_id, args.seed, args.image_size)
        path = os.path.join(args.out, f"{env_id}.png")
        Image.fromarray(img).save(path)
        print(f"wrote {path}")


if __name__ == "__main__":
    main(tyro.cli(Args))
