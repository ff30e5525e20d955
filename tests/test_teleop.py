"""Browser teleop: the JSON API over real HTTP, a crash-safe save, and the page in headless Chromium."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from demos.reader import episode_paths, read_episode
from demos.validate import validate

ENV = dict(os.environ, OMP_NUM_THREADS="1")


class Server:
    def __init__(self, out, env_id="HLRelocate-v1", seed=0):
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-u",
                "-m",
                "hl_tasks.teleop",
                "--env",
                env_id,
                "--out",
                str(out),
                "--port",
                "0",
                "--seed",
                str(seed),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=ENV,
        )
        deadline = time.time() + 180
        self.url = None
        lines = []
        while time.time() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            m = re.search(r"open (http://127\.0\.0\.1:\d+)/", line)
            if m:
                self.url = m.group(1)
                break
        assert self.url, "server did not start:\n" + "".join(lines)

    def request(self, method, path, body=None, raw=None):
        data = raw if raw is not None else (json.dumps(body).encode() if body is not None else None)
        req = urllib.request.Request(self.url + path, data=data, method=method, headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(req, timeout=60) as r:
                return r.status, r.read()
        except urllib.error.HTTPError as e:
            return e.code, e.read()

    def json(self, method, path, body=None, raw=None):
        status, data = self.request(method, path, body, raw)
        return status, json.loads(data)

    def wait_done(self, timeout=180):
        deadline = time.time() + timeout
        while time.time() < deadline:
            _, st = self.json("GET", "/api/state")
            if st["phase"] == "done":
                return st
            time.sleep(0.3)
        raise AssertionError("execution did not finish")

    def kill(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(30)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.kill()


def oracle_pixels(env_id, seed, size=256):
    """Pick and place pixels (and closing angles) of the oracle action, through the camera helpers."""
    import gymnasium as gym

    import hl_tasks  # noqa: F401
    from hl_tasks import geometry as G
    from hl_tasks.oracles import oracle_action
    from hl_tasks.teleop.session import yaw_to_closing_angle

    env = gym.make(env_id, obs_mode="none")
    env.reset(seed=seed)
    a = oracle_action(env)
    env.close()
    cam = G.CameraGeometry.scene_camera(size)
    (pu, pv), (qu, qv) = a.to_pixels(cam)
    return [pu, pv, yaw_to_closing_angle(cam, (pu, pv), a.pick_theta)], [
        qu,
        qv,
        yaw_to_closing_angle(cam, (qu, qv), a.place_theta),
    ]


def test_api_rejects_bad_requests_and_keeps_serving(tmp_path):
    srv = Server(tmp_path / "ds")
    try:
        status, page = srv.request("GET", "/")
        assert status == 200 and b"hl-tasks teleop" in page
        status, st = srv.json("GET", "/api/state")
        assert status == 200 and st["phase"] == "ready" and st["env_id"] == "HLRelocate-v1"
        eid = st["episode_id"]
        assert srv.request("GET", "/api/image/current.png")[1][:4] == b"\x89PNG"
        assert srv.json("POST", "/api/execute", raw=b"{not json")[0] == 400
        assert srv.json("POST", "/api/execute", raw=b"[1, 2]")[0] == 400
        assert srv.json("POST", "/api/execute", {"pick": [1, 2, 0], "place": [3, 4, 0]})[0] == 400  # no episode id
        code, err = srv.json("POST", "/api/execute", {"episode_id": "nope", "pick": [1, 2, 0], "place": [3, 4, 0]})
        assert code == 404 and "unknown episode id" in err["error"]
        code, err = srv.json("POST", "/api/execute", {"episode_id": eid, "pick": [300, 20, 0], "place": [30, 40, 0]})
        assert code == 422 and "outside the 256x256 image" in err["error"]
        code, err = srv.json("POST", "/api/execute", {"episode_id": eid, "pick": [10, "a", 0], "place": [30, 40, 0]})
        assert code == 400 and "three numbers" in err["error"]
        code, err = srv.json("POST", "/api/execute", {"episode_id": eid, "pick": [128, 128, 0], "place": [1, 1, 0]})
        assert code == 422 and "outside the workspace" in err["error"]
        assert srv.json("POST", "/api/save", {"episode_id": eid})[0] == 409
        assert srv.json("POST", "/api/nowhere", {})[0] == 404
        assert srv.json("GET", "/api/image/nothing.png")[0] == 404
        # a valid execute, then a second one while the first runs
        pick, place = oracle_pixels("HLRelocate-v1", 0)
        assert srv.json("POST", "/api/execute", {"episode_id": eid, "pick": pick, "place": place})[0] == 200
        code, err = srv.json("POST", "/api/execute", {"episode_id": eid, "pick": pick, "place": place})
        assert code == 409
        st = srv.wait_done()
        assert st["result"]["success"], st["result"]
        assert srv.json("POST", "/api/next", {"episode_id": eid})[0] == 409  # unsaved action
        assert srv.request("GET", "/api/image/keyframe_20.png")[0] == 200
        assert srv.proc.poll() is None  # still serving
    finally:
        srv.stop()


def test_saves_survive_a_killed_server_and_a_restart_appends(tmp_path):
    out = tmp_path / "ds"
    srv = Server(out)
    try:
        _, st = srv.json("GET", "/api/state")
        pick, place = oracle_pixels("HLRelocate-v1", st["seed"])
        assert srv.json("POST", "/api/execute", {"episode_id": st["episode_id"], "pick": pick, "place": place})[0] == 200
        srv.wait_done()
        code, saved = srv.json("POST", "/api/save", {"episode_id": st["episode_id"]})
        assert code == 200 and saved["episode_index"] == 0 and saved["success"]
        # next episode: start executing, then kill the server mid-action
        _, st = srv.json("GET", "/api/state")
        assert st["seed"] == 1
        pick, place = oracle_pixels("HLRelocate-v1", 1)
        assert srv.json("POST", "/api/execute", {"episode_id": st["episode_id"], "pick": pick, "place": place})[0] == 200
        time.sleep(1.0)
    finally:
        srv.kill()
    assert validate(str(out)).ok
    assert [os.path.basename(p) for p in episode_paths(str(out))] == ["ep_000000.h5"]
    srv = Server(out)
    try:
        _, st = srv.json("GET", "/api/state")
        assert st["seed"] == 1 and st["saved_in_dataset"] == 1
        pick, place = oracle_pixels("HLRelocate-v1", 1)
        srv.json("POST", "/api/execute", {"episode_id": st["episode_id"], "pick": pick, "place": place})
        srv.wait_done()
        code, saved = srv.json("POST", "/api/save", {"episode_id": st["episode_id"]})
        assert code == 200 and saved["episode_index"] == 1
    finally:
        srv.stop()
    rep = validate(str(out))
    assert rep.ok, rep.problems
    eps = [read_episode(p, load_images=False) for p in episode_paths(str(out))]
    assert [e.source for e in eps] == ["teleop", "teleop"] and [e.seed for e in eps] == [0, 1]


@pytest.mark.skipif(
    shutil.which("chromium") is None, reason="Debian's chromium is not installed (make setup installs it as root)"
)
def test_browser_click_pick_and_place_then_save(tmp_path):
    from playwright.sync_api import sync_playwright

    out = tmp_path / "browser"
    env_id = "HLPlaceRoundBowl-v1"
    srv = Server(out, env_id=env_id, seed=0)
    try:
        pick, place = oracle_pixels(env_id, 0)
        with sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=shutil.which("chromium"),
                headless=True,
                args=[
                    "--no-sandbox",
                    "--disable-gpu",
                    "--disable-background-networking",
                    "--disable-component-update",
                    "--disable-sync",
                    "--no-first-run",
                ],
            )
            page = browser.new_page(viewport={"width": 1100, "height": 900})
            page.goto(srv.url + "/")
            page.wait_for_function("document.getElementById('status').textContent.startsWith('ready')", timeout=60000)
            box = page.locator("#view").bounding_box()
            k = box["width"] / 256.0

            def drag(pt):
                x, y = box["x"] + pt[0] * k, box["y"] + pt[1] * k
                page.mouse.move(x, y)
                page.mouse.down()
                page.mouse.move(x + 25 * np.cos(pt[2]), y + 25 * np.sin(pt[2]), steps=4)
                page.mouse.up()

            drag(pick)
            drag(place)
            page.click("#execute")
            page.wait_for_function("document.getElementById('status').textContent.startsWith('solved')", timeout=180000)
            page.wait_for_timeout(800)
            shot = tmp_path / "teleop.png"  # docs/images/teleop.png is this screenshot, copied by hand
            page.screenshot(path=str(shot), full_page=True)
            assert shot.stat().st_size > 10_000
            page.keyboard.press("s")
            page.wait_for_function("document.getElementById('saved').textContent === '1'", timeout=60000)
            browser.close()
    finally:
        srv.stop()
    rep = validate(str(out))
    assert rep.ok, rep.problems
    (ep_path,) = episode_paths(str(out))
    ep = read_episode(ep_path)
    assert ep.source == "teleop" and ep.success and ep.status == "ok"
    assert ep.rgb.shape == (21, 64, 64, 3)
