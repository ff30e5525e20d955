"""Check an hl-tasks dataset: shapes, dtypes, counts and seeds. Exits non-zero on any problem.

    python -m demos.validate PATH [PATH ...]

PATH is a dataset folder (its episodes, its ManiSkill trajectory files and its manifest are
checked) or one episode file.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field

import h5py
import numpy as np
import tyro

from demos.format import (
    ACTION_DIM,
    BABBLING_SOURCES,
    HL_FIELDS,
    MANIFEST_JSON,
    SOURCES,
    TRAJECTORY_H5,
    TRAJECTORY_JSON,
)
from demos.reader import DatasetError, episode_index_of, episode_paths, load_manifest, read_episode


@dataclass
class Report:
    checked: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def _check_shape(name, arr, dtype, shape, dims, problems, where):
    if str(arr.dtype) != dtype:
        problems.append(f"{where}: {name} has dtype {arr.dtype}, expected {dtype}")
    want = tuple(dims.get(s, s) if isinstance(s, str) else s for s in shape)
    if arr.shape != want:
        problems.append(f"{where}: {name} has shape {arr.shape}, expected {want}")


def validate_episode_file(path: str, report: Report, expected_seed: int | None = None) -> None:
    report.checked += 1
    try:
        ep = read_episode(path)
    except DatasetError as e:
        report.problems.append(str(e))
        return
    p = report.problems
    try:
        idx = episode_index_of(path)
        if idx != ep.episode_index:
            p.append(f"{path}: file name says episode {idx}, the file says {ep.episode_index}")
    except DatasetError:
        pass  # a single file given by a name of the user's choice
    if ep.source not in SOURCES:
        p.append(f"{path}: unknown source {ep.source!r}")
    if expected_seed is not None and ep.seed != expected_seed:
        p.append(f"{path}: seed {ep.seed}, expected {expected_seed} (base seed + episode index)")
    K = ep.hl["keyframe_env_step"].shape[0] if "keyframe_env_step" in ep.hl else -1
    dims = {"T": ep.T, "T+1": ep.T + 1, "K": K, "H": ep.image_size, "W": ep.image_size}
    for key, (dtype, shape) in HL_FIELDS.items():
        name = key.split("/", 1)[1]
        if name not in ep.hl:
            p.append(f"{path}: missing dataset {key}")
            continue
        _check_shape(key, ep.hl[name], dtype, shape, dims, p, path)
    if ep.completed and K != ep.T + 1:
        p.append(f"{path}: completed episode has {K} keyframes, expected T+1 = {ep.T + 1}")
    if not 1 <= K <= ep.T + 1:
        p.append(f"{path}: {K} keyframes outside [1, T+1]")
    if not ep.completed and ep.status == "ok":
        p.append(f"{path}: an incomplete episode must carry a failure status")
    if ep.success and ep.status not in ("ok",) and ep.source not in BABBLING_SOURCES:
        p.append(f"{path}: success with failure status {ep.status!r}")
    if "keyframe_env_step" in ep.hl:
        ks = ep.hl["keyframe_env_step"]
        if np.any(np.diff(ks) < 0) or (len(ks) and (ks[0] < 0 or ks[-1] > ep.num_env_steps)):
            p.append(f"{path}: keyframe_env_step not non-decreasing within [0, {ep.num_env_steps}]")
    with h5py.File(path, "r") as f:
        traj = f["traj"]
        n = traj["actions"].shape[0]
        if traj["actions"].ndim != 2 or traj["actions"].shape[1] != ACTION_DIM:
            p.append(f"{path}: traj/actions has shape {traj['actions'].shape}, expected (N, {ACTION_DIM})")
        for key in ("terminated", "truncated", "success", "fail"):
            if traj[key].shape != (n,) or traj[key].dtype != bool:
                p.append(f"{path}: traj/{key} has shape {traj[key].shape} {traj[key].dtype}, expected ({n},) bool")
        for grp in ("actors", "articulations"):
            for name, ds in traj["env_states"][grp].items():
                if ds.shape[0] != n + 1:
                    p.append(f"{path}: traj/env_states/{grp}/{name} has {ds.shape[0]} rows, expected N+1 = {n + 1}")
        if n and bool(traj["success"][-1]) != ep.success and ep.source not in BABBLING_SOURCES:
            p.append(f"{path}: final traj/success {bool(traj['success'][-1])} differs from the episode's success {ep.success}")


def validate_dataset(path: str, report: Report) -> None:
    try:
        paths = episode_paths(path)
    except DatasetError as e:
        report.problems.append(str(e))
        return
    if not paths:
        report.problems.append(f"{path}: no episode files")
    manifest = load_manifest(path)
    base_seed = manifest.get("seed") if manifest else None
    for ep_path in paths:
        idx = episode_index_of(ep_path)
        validate_episode_file(ep_path, report, None if base_seed is None else base_seed + idx)
    if manifest:
        want = manifest.get("num_episodes")
        if manifest.get("complete") and want is not None and len(paths) != want:
            report.problems.append(f"{path}/{MANIFEST_JSON}: says {want} episodes, found {len(paths)} episode files")
    th5, tjs = os.path.join(path, TRAJECTORY_H5), os.path.join(path, TRAJECTORY_JSON)
    if os.path.exists(th5) != os.path.exists(tjs):
        report.problems.append(f"{path}: {TRAJECTORY_H5} and {TRAJECTORY_JSON} must come together")
    elif os.path.exists(th5):
        try:
            with open(tjs) as f:
                js = json.load(f)
            with h5py.File(th5, "r") as f:
                ids = [e["episode_id"] for e in js["episodes"]]
                if len(ids) != len(paths):
                    report.problems.append(
                        f"{tjs}: {len(ids)} episodes, but {len(paths)} episode files (run python -m demos.merge {path})"
                    )
                for e in js["episodes"]:
                    key = f"traj_{e['episode_id']}"
                    if key not in f:
                        report.problems.append(f"{th5}: missing group {key}")
                    elif f[key]["actions"].shape[0] != e["elapsed_steps"]:
                        report.problems.append(
                            f"{th5}: {key} has {f[key]['actions'].shape[0]} actions, json says {e['elapsed_steps']}"
                        )
        except (OSError, KeyError, ValueError) as e:
            report.problems.append(f"{th5}: cannot read ({type(e).__name__}: {e})")


def validate(path: str) -> Report:
    report = Report()
    if os.path.isdir(path):
        validate_dataset(path, report)
    elif os.path.isfile(path):
        validate_episode_file(path, report)
    else:
        report.problems.append(f"{path}: no such file or folder")
    return report


def main(paths: list[str]) -> int:
    """Validate hl-tasks datasets (folders) or episode files."""
    if not paths:
        print("error: give at least one dataset folder or episode file (python -m demos.validate PATH ...)", file=sys.stderr)
        return 2
    bad = 0
    for path in paths:
        r = validate(path)
        if r.ok:
            print(f"OK   {path}: {r.checked} episode file(s) valid")
        else:
            bad += 1
            print(f"FAIL {path}: {len(r.problems)} problem(s) in {r.checked} episode file(s)")
            for msg in r.problems[:50]:
                print(f"  - {msg}")
            if len(r.problems) > 50:
                print(f"  ... and {len(r.problems) - 50} more")
    return 1 if bad else 0


@dataclass
class Args:
    paths: tyro.conf.Positional[list[str]]
    """dataset folders or episode files to check"""


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__).paths))
