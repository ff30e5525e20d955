"""The state of a teleop session: one env, the current episode, and what the person did with it.

A teleop episode is one pick-and-place from the episode's reset state, like every episode of the
dataset format (one high-level example per episode). The person clicks pick and place on the view
image, the action runs through the same decomposer and motion-planned executor as
``collect_demos``; then they save it (``source: teleop``), undo it (back to the episode's start, to try
again), or discard it (next episode). All methods are thread-safe; one execution runs at a time.
"""

from __future__ import annotations

import io
import os
import threading
import time
import traceback
from dataclasses import dataclass

import numpy as np

from demos.format import MANIFEST_JSON
from demos.merge import write_maniskill_trajectory
from demos.reader import episode_paths, read_episode
from demos.writer import EpisodeRecord, write_episode, write_json_atomic
from hl_tasks import geometry as G
from hl_tasks.actions import ActionError, HighLevelAction


class TeleopError(Exception):
    """A request that cannot be served; ``status`` is the HTTP status to answer with."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status
        self.message = message


def _plain(text: str) -> str:
    """A task-card section as plain text: markdown marks dropped, list items one per line."""
    out: list[str] = []
    for line in text.replace("**", "").replace("``", "").splitlines():
        line = line.strip()
        if not line:
            continue
        if line.startswith("-") or not out:
            out.append(line)
        else:
            out[-1] += " " + line
    return "\n".join(out)


def png_bytes(img: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(img, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def closing_angle_to_yaw(cam: G.CameraGeometry, uv, angle: float) -> float:
    """Gripper yaw (base frame) whose fingers close along the image direction ``angle``.

    ``angle`` is measured in the image from the +u axis (right) towards +v (down), in radians.
    """
    uv = np.asarray(uv, dtype=np.float64)
    d = np.array([np.cos(angle), np.sin(angle)])
    a, b = cam.pixel_to_table(np.stack([uv, uv + 5.0 * d]))
    c = (b - a)[:2]
    c /= np.linalg.norm(c)
    return float(np.arctan2(c[0], -c[1]))  # closing direction is (sin yaw, -cos yaw)


def yaw_to_closing_angle(cam: G.CameraGeometry, uv, yaw: float) -> float:
    uv = np.asarray(uv, dtype=np.float64)
    p = cam.pixel_to_table(uv[None])[0]
    q = p + 0.03 * np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    (uq, vq), _ = cam.world_to_pixel(q)
    return float(np.arctan2(vq - uv[1], uq - uv[0]))


@dataclass
class SessionConfig:
    env_id: str
    out: str
    seed: int = 0
    image_size: int = 256
    """side of the view image shown on the page"""
    data_image_size: int = G.DEFAULT_IMAGE_SIZE
    """side of the keyframe images saved in the dataset"""
    T: int = 20


class TeleopSession:
    def __init__(self, cfg: SessionConfig):
        from hl_tasks.collection import CollectConfig, EpisodeCollector

        self.cfg = cfg
        os.makedirs(cfg.out, exist_ok=True)
        self.collector = EpisodeCollector(
            CollectConfig(cfg.env_id, "oracle", cfg.data_image_size, cfg.T, view_camera_size=cfg.image_size),
            source="teleop",
        )
        self.env = self.collector.env
        self.lock = threading.RLock()
        self.phase = "ready"  # ready | executing | done
        self.episode_counter = 0
        self.episode_id = ""
        self.seed = cfg.seed
        self.record: EpisodeRecord | None = None
        self.result: dict | None = None
        self.progress_steps = 0
        self.version = 0
        self.images: dict[str, bytes] = {}
        self.saved: list[str] = []
        self._worker: threading.Thread | None = None
        existing = episode_paths(cfg.out) if os.path.isdir(os.path.join(cfg.out, "episodes")) else []
        seeds = [read_episode(p, load_images=False).seed for p in existing]
        self.next_index = (max(int(os.path.basename(p)[3:9]) for p in existing) + 1) if existing else 0
        self.next_seed = max([cfg.seed - 1] + seeds) + 1
        self.saved_before = len(existing)
        self._write_manifest()
        self._new_episode(self.next_seed)

    # ------------------------------------------------------------------ episodes
    @property
    def base(self):
        return self.env.unwrapped

    def view_camera(self) -> G.CameraGeometry:
        return self.base.scene_camera_geometry(G.VIEW_CAMERA_UID)

    def _render_view(self) -> np.ndarray:
        return self.base.render_scene_camera(depth=False, camera_uid=G.VIEW_CAMERA_UID)["rgb"][0].cpu().numpy()

    def _new_episode(self, seed: int) -> None:
        self.seed = seed
        self.next_seed = max(self.next_seed, seed + 1)
        self.episode_counter += 1
        self.episode_id = f"{self.episode_counter}-{seed}"
        self.env.reset(seed=seed)
        self.record, self.result, self.progress_steps = None, None, 0
        self.phase = "ready"
        self.images = {
            "current": png_bytes(self._render_view()),
            "goal": png_bytes(self.base.render_goal_view()["rgb"][0].cpu().numpy()),
        }
        self.version += 1

    def _check_episode(self, episode_id) -> None:
        if episode_id is None:
            raise TeleopError(400, "missing 'episode_id'")
        if str(episode_id) != self.episode_id:
            raise TeleopError(404, f"unknown episode id {episode_id!r}; the current episode is {self.episode_id!r}")

    def _check_not_executing(self) -> None:
        if self.phase == "executing":
            raise TeleopError(409, "an action is executing; wait for it to finish")

    # ------------------------------------------------------------------ state
    def state(self) -> dict:
        with self.lock:
            doc = (type(self.base).__doc__ or "").strip()
            success_text = doc.split("**Success Conditions:**", 1)[-1].strip() if "**Success Conditions:**" in doc else ""
            task_text = doc.split("**Randomizations:**", 1)[0].replace("**Task Description:**", "")
            return dict(
                env_id=self.cfg.env_id,
                episode_id=self.episode_id,
                seed=self.seed,
                phase=self.phase,
                steps=1 if self.record is not None else 0,
                progress_env_steps=self.progress_steps,
                task=_plain(task_text),
                success_condition=_plain(success_text),
                image_size=self.cfg.image_size,
                version=self.version,
                result=self.result,
                saved_this_session=len(self.saved),
                saved_in_dataset=self.saved_before + len(self.saved),
                out=os.path.abspath(self.cfg.out),
            )

    def image(self, name: str) -> bytes:
        with self.lock:
            if name not in self.images:
                raise TeleopError(404, f"no image {name!r}; have {sorted(self.images)}")
            return self.images[name]

    # ------------------------------------------------------------------ actions
    def parse_action(self, body: dict) -> HighLevelAction:
        cam = self.view_camera()
        pts = []
        for key in ("pick", "place"):
            v = body.get(key)
            if (
                not isinstance(v, (list, tuple))
                or len(v) != 3
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
            ):
                raise TeleopError(400, f"'{key}' must be [u, v, angle] (three numbers), got {v!r}")
            u, vv, ang = map(float, v)
            if not all(np.isfinite([u, vv, ang])):
                raise TeleopError(400, f"'{key}' has non-finite numbers: {v!r}")
            if not (0 <= u < cam.width and 0 <= vv < cam.height):
                raise TeleopError(422, f"'{key}' pixel ({u:.1f}, {vv:.1f}) is outside the {cam.width}x{cam.height} image")
            pts.append((u, vv, ang))
        (pu, pv, pa), (qu, qv, qa) = pts
        yaw_pick = closing_angle_to_yaw(cam, (pu, pv), pa)
        yaw_place = closing_angle_to_yaw(cam, (qu, qv), qa)
        try:
            a = HighLevelAction.from_pixels((pu, pv), yaw_pick, (qu, qv), yaw_place, cam)
            a.validate()
        except ActionError as e:
            raise TeleopError(422, str(e)) from e
        return a

    def execute(self, body: dict) -> dict:
        with self.lock:
            self._check_episode(body.get("episode_id"))
            self._check_not_executing()
            if self.record is not None:
                raise TeleopError(409, "this episode already has its pick-and-place: save, undo or discard it first")
            action = self.parse_action(body)
            self.phase = "executing"
            self.progress_steps = 0
            self.version += 1
            self._worker = threading.Thread(target=self._run, args=(action,), daemon=True)
            self._worker.start()
            return dict(accepted=True, episode_id=self.episode_id, action_base=action.to_array().tolist())

    def _run(self, action: HighLevelAction) -> None:
        def on_step(a, out, _orig=self.collector._on_step):
            _orig(a, out)
            self.progress_steps += 1

        self.collector.executor.on_step = on_step
        try:
            rec = self.collector.collect(self.next_index, self.seed, action=action, reset=False)
            keyframes = {f"keyframe_{k}": png_bytes(img) for k, img in enumerate(rec.hl["rgb"])}
            current = png_bytes(self._render_view())
            with self.lock:
                self.record = rec
                self.images.update(keyframes)
                self.images["current"] = current
                self.result = dict(
                    status=rec.status,
                    success=rec.success,
                    completed=rec.completed,
                    message=rec.meta.get("message", ""),
                    keyframes=len(keyframes),
                    env_steps=rec.meta.get("env_steps"),
                    seconds=round(rec.meta.get("seconds", 0.0), 2),
                )
        except Exception as e:  # report to the page, keep serving
            with self.lock:
                self.result = dict(
                    status="error",
                    success=False,
                    completed=False,
                    message=f"{type(e).__name__}: {e}",
                    trace=traceback.format_exc(limit=3),
                )
        finally:
            self.collector.executor.on_step = self.collector._on_step
            with self.lock:
                self.phase = "done"
                self.version += 1

    def wait_idle(self, timeout: float = 300.0) -> None:
        t = self._worker
        if t is not None:
            t.join(timeout)

    def save(self, body: dict) -> dict:
        with self.lock:
            self._check_episode(body.get("episode_id"))
            self._check_not_executing()
            if self.record is None or self.result is None or self.result.get("status") == "error":
                raise TeleopError(409, "nothing to save: execute a pick-and-place first")
            rec = self.record
            rec.episode_index = self.next_index
            path = write_episode(self.cfg.out, rec)
            self.saved.append(path)
            self.next_index += 1
            write_maniskill_trajectory(self.cfg.out, source_desc="hl-tasks browser teleop")
            self._write_manifest()
            out = dict(saved=path, episode_index=rec.episode_index, success=rec.success)
            self._new_episode(self.next_seed)
            return out

    def undo(self, body: dict) -> dict:
        with self.lock:
            self._check_episode(body.get("episode_id"))
            self._check_not_executing()
            counter = self.episode_counter
            self._new_episode(self.seed)  # back to the episode's start: the same seed
            self.episode_counter = counter
            return dict(episode_id=self.episode_id, seed=self.seed)

    def discard(self, body: dict) -> dict:
        with self.lock:
            self._check_episode(body.get("episode_id"))
            self._check_not_executing()
            self._new_episode(self.next_seed)
            return dict(episode_id=self.episode_id, seed=self.seed)

    def next_episode(self, body: dict) -> dict:
        with self.lock:
            self._check_episode(body.get("episode_id"))
            self._check_not_executing()
            if self.record is not None:
                raise TeleopError(409, "the executed pick-and-place is not saved: save or discard it first")
            self._new_episode(self.next_seed)
            return dict(episode_id=self.episode_id, seed=self.seed)

    def _write_manifest(self) -> None:
        n = len(episode_paths(self.cfg.out)) if os.path.isdir(os.path.join(self.cfg.out, "episodes")) else 0
        write_json_atomic(
            os.path.join(self.cfg.out, MANIFEST_JSON),
            dict(
                source="teleop",
                env_id=self.cfg.env_id,
                episodes_found=n,
                image_size=self.cfg.data_image_size,
                T=self.cfg.T,
                updated=time.strftime("%Y-%m-%dT%H:%M:%S"),
            ),
        )

    def close(self) -> None:
        self.wait_idle(60)
        self.collector.close()
