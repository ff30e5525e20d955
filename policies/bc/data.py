"""Converted BC episodes: reading them, and the torch dataset of (input window, action) pairs.

A sample at step ``t`` of an episode is the observation at ``t`` (``window = 1``) or the observations
``t - window + 1 .. t``, zero-padded before the episode start (the sequence models), and the action
of the expert at ``t``. Observations are the state vector, or the scene camera's RGB-D image (RGB / 255 and
depth in metres, 4 channels).
"""

from __future__ import annotations

import os

import h5py
import numpy as np
import torch

from demos.control_episode import CONTROL_FORMAT as BC_FORMAT  # the file layout: demos.control_episode


class BCDataError(RuntimeError):
    """A converted episode that is missing, unreadable or not in the BC format (named in the message)."""


def _images_of(path: str, t) -> dict:
    """The scene camera's frames of an open episode's ``traj`` group: ``rgb``, and ``depth`` where it was recorded."""
    if "rgb" not in t:
        raise BCDataError(f"{path}: converted without images (--images)")
    return dict(rgb=t["rgb"][()], **({"depth": t["depth"][()]} if "depth" in t else {}))


def read_bc_images(path: str) -> dict:
    """Only the camera frames of a converted episode (``read_bc_episode``'s image entries)."""
    try:
        with h5py.File(path, "r") as f:
            return _images_of(path, f["traj"])
    except BCDataError:
        raise
    except (OSError, KeyError, ValueError) as e:
        raise BCDataError(f"{path}: cannot read converted episode ({type(e).__name__}: {e})") from e


def read_bc_episode(path: str, load_images: bool = True) -> dict:
    """A converted episode as a dict; ``load_images`` reads the scene camera's frames (``rgb``, ``depth``)."""
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != BC_FORMAT:
                raise BCDataError(f"{path}: not a converted BC episode (format {f.attrs.get('format')!r})")
            t = f["traj"]
            d = dict(
                attrs=dict(f.attrs),
                actions=t["actions"][()],
                expert_actions=t["expert_actions"][()],
                obs=t["obs"][()],
                is_obj_at_goal=t["is_obj_at_goal"][()],
                success_steps=t["success"][()],
            )
            if load_images:
                d.update(_images_of(path, t))
    except BCDataError:
        raise
    except (OSError, KeyError, ValueError) as e:
        raise BCDataError(f"{path}: cannot read converted episode ({type(e).__name__}: {e})") from e
    n = len(d["actions"])
    if d["obs"].shape[0] != n + 1:
        raise BCDataError(f"{path}: {n} actions but {d['obs'].shape[0]} observations (expected {n + 1})")
    d.update(
        episode_index=int(d["attrs"]["episode_index"]),
        success=bool(d["attrs"]["success"]),
        num_steps=n,
        seed=int(d["attrs"]["seed"]),
        target_kind=_target_kind(path, d["attrs"]),
    )
    return d


def _target_kind(path: str, attrs: dict) -> str:
    """The relocated object's kind: the ``target_kind`` attribute, or (episodes converted before it was
    written) the ``target`` of the source demo the ``source`` attribute names."""
    kind = attrs.get("target_kind")
    if kind is not None:
        return str(kind)
    from demos.reader import DatasetError, read_episode

    src = str(attrs.get("source", ""))
    try:
        kind = read_episode(src, load_images=False).meta.get("target")
    except (DatasetError, OSError, KeyError) as e:
        raise BCDataError(
            f"{path}: no target_kind attribute, and its source demo {src!r} cannot be read ({e}); convert it again"
        ) from e
    if kind is None:
        raise BCDataError(f"{path}: no target_kind attribute, and its source demo {src!r} names no target")
    return str(kind)


def bc_episode_paths(folder: str) -> list[str]:
    from demos.reader import DatasetError, episode_paths

    try:
        return episode_paths(folder)
    except DatasetError as e:
        raise BCDataError(str(e)) from e


def link_episodes(src: str, out: str) -> int:
    """Symlink the episodes of converted folder ``src`` into ``out/episodes/``; returns how many. A link that is
    already there to the same file is kept; another file of the same name (the same episode index) is refused."""
    from demos.format import EPISODES_DIR

    os.makedirs(os.path.join(out, EPISODES_DIR), exist_ok=True)
    n = 0
    for p in bc_episode_paths(src):
        dst = os.path.join(out, EPISODES_DIR, os.path.basename(p))
        if os.path.lexists(dst):
            if os.path.realpath(dst) != os.path.realpath(p):
                raise BCDataError(
                    f"{dst} already holds {os.path.realpath(dst)}, so {p} (the same episode index) cannot be "
                    "linked; convert one of the two collections with another --index-offset"
                )
        else:
            os.symlink(os.path.abspath(p), dst)
        n += 1
    return n


def rgb_tensor(rgb) -> torch.Tensor:
    """(..., H, W, 3) uint8 -> (..., 3, H, W) float32 in [0, 1]."""
    return torch.as_tensor(np.asarray(rgb)).float().div_(255.0).movedim(-1, -3)


def image_tensor(rgb: np.ndarray, depth_mm: np.ndarray) -> torch.Tensor:
    """(..., H, W, 3) uint8 and (..., H, W) int16 mm -> (..., 4, H, W) float32 (RGB in [0, 1], depth in m)."""
    x = rgb_tensor(rgb)
    d = torch.as_tensor(depth_mm.astype(np.float32) / 1000.0).unsqueeze(-3)
    return torch.cat([x, d], dim=-3)


def camera_input(rgb, depth) -> torch.Tensor:
    """An image model's input from the scene camera's frames (``image_tensor``): (..., 4, H, W)."""
    return image_tensor(rgb, depth)


def random_shift(x: torch.Tensor, pad: int, gen: torch.Generator, groups: torch.Tensor | None = None) -> torch.Tensor:
    """Each sample's image(s) shifted by up to ``pad`` pixels in x and y, the border replicated (the random-crop
    augmentation of robomimic's and Diffusion Policy's image policies, as in DrQ). ``x`` is (n, C, H, W) or
    (n, window, C, H, W); the frames of one window share their shift, and so do the samples of one group when
    ``groups`` (n,) is given (the shared frames of one run, ``BCDataset.shared_frames``). ``pad`` 0 returns ``x``
    unchanged."""
    if pad <= 0:
        return x
    n, (h, w) = x.shape[0], x.shape[-2:]
    if groups is None:
        d = torch.randint(-pad, pad + 1, (n, 2), generator=gen)
    else:
        d = torch.randint(-pad, pad + 1, (int(groups.max()) + 1, 2), generator=gen)[groups]
    rows = (torch.arange(h)[None] + d[:, :1]).clamp(0, h - 1)  # (n, H)
    cols = (torch.arange(w)[None] + d[:, 1:]).clamp(0, w - 1)  # (n, W)
    lead = [1] * (x.dim() - 4)  # the window axis, if any
    r = rows.view(n, *lead, 1, h, 1).expand(*x.shape[:-2], h, w)
    x = torch.gather(x, -2, r)
    c = cols.view(n, *lead, 1, 1, w).expand(*x.shape[:-2], h, w)
    return torch.gather(x, -1, c)


class BCDataset(torch.utils.data.Dataset):
    """Every step of the given successful episodes: ``(x, action)``; ``x`` is (window, D) states or
    (window, 4, H, W) images (``window`` 1 for single-step models, without the window axis)."""

    def __init__(
        self,
        folder: str,
        indices: list[int] | None = None,
        images: bool = False,
        window: int = 1,
        max_episodes: int | None = None,
    ):
        from policies.bc.cube_env import setting_of

        paths = bc_episode_paths(folder)
        eps = []
        for p in paths:
            e = read_bc_episode(p, load_images=False)
            if not e["success"]:
                continue  # a demo the converter could not reproduce is no demonstration
            if indices is not None and e["episode_index"] not in indices:
                continue
            if images:
                e.update(read_bc_images(p))
                if setting_of(str(e["attrs"]["env_id"])) == "cube":
                    e.pop("depth", None)  # RGB only in this setting: its depth is never held (2.2 GB for 2,400 demos)
            eps.append(e)
            if max_episodes is not None and len(eps) >= max_episodes:
                break
        if not eps:
            raise BCDataError(f"{folder}: no successful converted episodes in the selection")
        settings = {setting_of(str(e["attrs"]["env_id"])) for e in eps}
        if len(settings) > 1:
            raise BCDataError(f"{folder}: episodes of both BC settings ({sorted(settings)}); keep one task's demos a folder")
        self.setting = settings.pop()
        self.images, self.window = images, window
        self.episode_index = [e["episode_index"] for e in eps]
        # the label is the expert's action (the executed one carries the DART noise)
        self.actions = torch.as_tensor(np.concatenate([e["expert_actions"] for e in eps]), dtype=torch.float32)
        # observation before each action (the last observation of an episode has no action)
        from policies.bc.env import kind_index, policy_state

        obs = np.concatenate([e["obs"][:-1] for e in eps])
        if self.setting == "cube":  # the study's state vector as it is
            self.states = torch.as_tensor(obs, dtype=torch.float32)
        else:
            kinds = np.concatenate([np.full(len(e["actions"]), kind_index(e["target_kind"])) for e in eps])
            self.states = policy_state(obs, kinds)
        if images:
            self.rgb = torch.as_tensor(np.concatenate([e["rgb"][:-1] for e in eps]))
            self.depth = None if self.setting == "cube" else torch.as_tensor(np.concatenate([e["depth"][:-1] for e in eps]))
        starts = np.cumsum([0] + [len(e["actions"]) for e in eps])
        self.step_in_episode = torch.as_tensor(np.concatenate([np.arange(len(e["actions"])) for e in eps]))
        g = self.actions[:, -1]
        changed = torch.zeros(len(g), dtype=torch.bool)
        changed[1:] = (g[1:] != g[:-1]) & (self.step_in_episode[1:] > 0)
        # rows where the expert's gripper command flips (the first "close" at the grasp, the first "open" at
        # the release), and the row after: a few states of a 70-step demo, which decide the task
        self.gripper_toggle = changed.clone()
        self.gripper_toggle[1:] |= changed[:-1] & (self.step_in_episode[1:] > 0)
        self.num_episodes = len(eps)
        self._starts = starts
        self.last_row = torch.as_tensor(np.repeat(starts[1:] - 1, [len(e["actions"]) for e in eps]))
        """the row of each row's episode's last action"""

    def sampling_weights(self, toggle_weight: float) -> torch.Tensor:
        """Per-row sampling weights: ``toggle_weight`` for the gripper-toggle rows, 1 for the others."""
        w = torch.ones(len(self))
        w[self.gripper_toggle] = float(toggle_weight)
        return w

    def __len__(self) -> int:
        return len(self.actions)

    def _obs(self, rows: torch.Tensor) -> torch.Tensor:
        if self.images and self.setting == "cube":
            from policies.bc.cube_env import cube_image_input

            return cube_image_input(self.rgb[rows].numpy())
        if self.images:
            return camera_input(self.rgb[rows].numpy(), self.depth[rows].numpy())
        return self.states[rows]

    def image_sample(self, every: int) -> torch.Tensor:
        """The images (n, C, H, W) of every ``every``-th row (input normalisation statistics)."""
        if not self.images:
            raise BCDataError("image_sample needs a dataset loaded with images")
        return self._obs(torch.arange(0, len(self), max(1, int(every))))

    def batch(self, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Inputs and actions of dataset rows (a batch at once: faster than per-item indexing)."""
        rows = torch.as_tensor(rows)
        if self.window == 1:
            return self._obs(rows), self.actions[rows]
        offs = torch.arange(-self.window + 1, 1)
        src = rows[:, None] + offs[None]
        valid = offs[None] >= -self.step_in_episode[rows][:, None]
        x = self._obs(src.clamp_min(0).reshape(-1))
        x = x.reshape(len(rows), self.window, *x.shape[1:])
        x = x * valid.reshape(len(rows), self.window, *([1] * (x.dim() - 2))).to(x.dtype)  # zeros before the start
        return x, self.actions[rows]

    def frames(self, rows) -> torch.Tensor:
        """The observations (n, ...) of dataset rows, without a window: states or camera frames."""
        return self._obs(torch.as_tensor(rows))

    def shared_frames(self, rows, runs) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The windows of ``rows`` with each frame held once per run: ``runs`` (n,) names the run of each row (the
        rows of a run are consecutive steps of one demo, whose windows overlap). Returns the dataset rows (U,) of the
        distinct frames, each window's index (n, window) into them (-1 before the episode's start: a zero frame, as
        ``batch`` pads) and the run (U,) of each frame. ``frames`` of the rows and the index give ``batch``'s
        windows."""
        rows, runs = torch.as_tensor(rows), torch.as_tensor(runs)
        offs = torch.arange(-self.window + 1, 1)
        src = rows[:, None] + offs[None]
        valid = offs[None] >= -self.step_in_episode[rows][:, None]
        key = runs[:, None] * len(self) + src.clamp_min(0)  # a frame is shared within its run only
        distinct, inverse = torch.unique(key[valid], return_inverse=True)
        index = torch.full(src.shape, -1, dtype=torch.long)
        index[valid] = inverse
        return distinct % len(self), index, distinct // len(self)

    def runs_of(self, starts: torch.Tensor, length: int) -> torch.Tensor:
        """Runs (m, length) of consecutive rows from each start row, wrapping around to its demo's first step at
        the demo's end, so that every row of a demo is in as many runs as any other when starts are drawn
        uniformly."""
        starts = torch.as_tensor(starts)
        step = self.step_in_episode[starts]
        first = starts - step
        n = self.last_row[starts] - first + 1
        return first[:, None] + (step[:, None] + torch.arange(length)[None]) % n[:, None]

    def chunk_actions(self, rows, chunk: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The expert's next ``chunk`` actions from each row, (n, chunk, A), and the mask (n, chunk) of those inside the
        row's episode (past its end the last action is repeated and masked out)."""
        rows = torch.as_tensor(rows)
        idx = rows[:, None] + torch.arange(chunk)[None]
        end = self.last_row[rows][:, None]
        return self.actions[torch.minimum(idx, end)], idx <= end

    def first_images(self, rows) -> torch.Tensor:
        """The first image (n, 4, H, W) of the episode of each row (``BCConfig.first_frame``)."""
        if not self.images:
            raise BCDataError("first_images needs a dataset loaded with images")
        rows = torch.as_tensor(rows)
        return self._obs(rows - self.step_in_episode[rows])

    def proprio(self, rows) -> torch.Tensor:
        """The robot's own state at dataset rows (the current step of each window): (n, 16) in the relocation
        setting, (n, 7) in the cube setting (``policies.bc.cube_env.proprio_index``)."""
        from policies.bc.cube_env import proprio_index

        return self.states[torch.as_tensor(rows)][:, proprio_index(self.setting)]

    def __getitem__(self, i):
        x, a = self.batch(torch.as_tensor([i]))
        return x[0], a[0]
