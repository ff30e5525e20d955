"""One generator that carried an episode's process history into the episode, reseeded with the episode's seed.

The motion planner's inverse kinematics (mplib 0.1.1, ``Planner.IK``) restarts from random joint configurations that
pinocchio draws with the C library's ``rand()``: one process-wide generator that every earlier episode has advanced.
An episode with a given seed could then plan differently as the first episode of a process than as the fifth, and a
rerun in a fresh process could part from the recorded episode. (It was not what parted the two perfect_mpc reruns of
docs/notebook/planning.md: those parted as first episodes of their processes.) ``seed_native_rng`` reseeds
that generator at the start of each episode: every task of the pack calls it on a seeded ``reset`` (the tasks' base
class), so the collectors, the harness, the converters and the benchmarks all get it.
Python's, NumPy's and torch's own generators are left alone: a training process that runs selection rollouts keeps
its random streams. Episodes recorded before the reseed (2026-12-18) drew other restarts, so where the IK fallback ran
a rerun need not repeat them.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools


@functools.lru_cache(maxsize=1)
def _libc():
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name) if name else ctypes.CDLL(None)
    except OSError:  # no C library to load (an unusual platform): nothing draws from it either
        return None


def seed_native_rng(seed: int) -> None:
    """Reseed the C library's ``rand()`` (what mplib's IK restarts draw from) with ``seed`` (taken modulo 2**32)."""
    libc = _libc()
    if libc is not None:
        libc.srand(ctypes.c_uint(int(seed) % 2**32))


__all__ = ["seed_native_rng"]
