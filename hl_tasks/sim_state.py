"""The env state of every control step, read straight from SAPIEN into one preallocated array.

``env.unwrapped.get_state_dict()`` builds a dictionary of batched tensors through ManiSkill's
wrappers (about 1 ms a call on the CPU, as much as five physics sub-steps). A collector records it
at every control step, so ``StateLog`` reads the same numbers from the SAPIEN objects (CPU
simulation, one sub-environment) into rows of one float32 buffer: bit for bit the values of
``get_state_dict()`` (a test compares them on recorded episodes), in a few microseconds.
"""

from __future__ import annotations

import numpy as np


def state_numpy(env) -> dict:
    """``env.get_state_dict()`` of a one-sub-environment env as ``{group: {name: (D,) float32}}``."""
    s = env.unwrapped.get_state_dict()
    return {grp: {k: v[0].cpu().numpy().copy() for k, v in d.items()} for grp, d in s.items()}


def _actor_reader(actor):
    """(D,) state of a ManiSkill Actor: pose p, q, linear and angular velocity (zeros unless dynamic)."""
    entity = actor._objs[0]
    if actor.px_body_type == "dynamic":
        body = actor._bodies[0]

        def read(row):
            p = entity.pose
            row[0:3], row[3:7], row[7:10], row[10:13] = p.p, p.q, body.linear_velocity, body.angular_velocity

    else:

        def read(row):
            p = entity.pose
            row[0:3], row[3:7], row[7:13] = p.p, p.q, 0.0

    return 13, read


def _articulation_reader(art):
    """(D,) state of a ManiSkill Articulation: root pose, root velocities, qpos, qvel (padded to max_dof)."""
    px_art = art._objs[0]
    root = art.root._objs[0]
    dof = art.max_dof

    def read(row):
        p = root.entity_pose
        row[0:3], row[3:7] = p.p, p.q
        row[7:10], row[10:13] = root.linear_velocity, root.angular_velocity
        q, v = px_art.qpos, px_art.qvel
        row[13 : 13 + len(q)] = q
        row[13 + dof : 13 + dof + len(v)] = v

    return 13 + 2 * dof, read


class StateLog:
    """The env states of one episode, ``append()``-ed once per control step (and once at the start).

    Falls back to ``get_state_dict()`` when the fast path does not apply (GPU simulation, several
    sub-environments, or a controller with its own state); ``stacked()`` gives the states in the
    form the episode writer takes either way.
    """

    def __init__(self, env, capacity: int = 1024):
        self.env = env
        u = env.unwrapped
        scene = u.scene
        self.fast = (not scene.gpu_sim_enabled) and u.num_envs == 1 and not _controller_has_state(u)
        self._dicts: list[dict] = []
        self._n = 0
        if not self.fast:
            return
        self._fields = []  # (group, name, start, stop)
        self._readers = []
        col = 0
        reg = scene.state_dict_registry
        for actor in reg.actors.values():
            if actor.px_body_type == "static":  # as get_sim_state: static actors are not part of the state
                continue
            width, read = _actor_reader(actor)
            self._fields.append(("actors", actor.name, col, col + width))
            self._readers.append((col, col + width, read))
            col += width
        for art in reg.articulations.values():
            width, read = _articulation_reader(art)
            self._fields.append(("articulations", art.name, col, col + width))
            self._readers.append((col, col + width, read))
            col += width
        self._buf = np.zeros((capacity, col), np.float32)

    def __len__(self) -> int:
        return self._n if self.fast else len(self._dicts)

    def append(self) -> None:
        if not self.fast:
            self._dicts.append(state_numpy(self.env))
            return
        if self._n == len(self._buf):
            self._buf = np.concatenate([self._buf, np.zeros_like(self._buf)])
        row = self._buf[self._n]
        for a, b, read in self._readers:
            read(row[a:b])
        self._n += 1

    def stacked(self) -> dict:
        """``{group: {name: (N, D) float32}}``, the layout of ``traj/env_states`` in the episode file."""
        if not self.fast:
            groups = self._dicts[0].keys() if self._dicts else ()
            return {
                g: {k: np.stack([s[g][k] for s in self._dicts]).astype(np.float32) for k in self._dicts[0][g]} for g in groups
            }
        out: dict = {}
        for grp, name, a, b in self._fields:
            out.setdefault(grp, {})[name] = self._buf[: self._n, a:b].copy()
        return out

    def freeze(self) -> "StackedStates":
        """The states as plain arrays, without the env (what an episode record carries, and pickles)."""
        return StackedStates(self.stacked())


class StackedStates:
    """Recorded env states ``{group: {name: (N, D) float32}}``; the episode writer takes it as it takes a StateLog."""

    def __init__(self, arrays: dict):
        self.arrays = arrays

    def __len__(self) -> int:
        return next((len(v) for d in self.arrays.values() for v in d.values()), 0)

    def stacked(self) -> dict:
        return self.arrays


def _controller_has_state(u) -> bool:
    state = u.agent.get_controller_state()
    return any(len(v) > 0 for v in state.values()) if isinstance(state, dict) else len(state) > 0
