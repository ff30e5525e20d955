"""Browser teleop: a local web server with a page to click pick and place on the camera image.

    python -m hl_tasks.teleop --env HLPlaceRoundBowl-v1 --out runs/teleop [--port 8765] [--seed 0] [--image-size 256]

It listens on 127.0.0.1 only, unless ``--host`` says otherwise. The JSON API is documented in
docs/teleop.md; the page (``GET /``) uses nothing else, so scripts can drive teleop too.
"""

from __future__ import annotations

import json
import os
import sys
import threading
from dataclasses import dataclass
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import urlparse

import tyro

from hl_tasks.teleop.session import SessionConfig, TeleopError, TeleopSession

MAX_BODY = 64 * 1024


@dataclass
class Args:
    env: str = "HLPlaceRoundBowl-v1"
    """task id"""
    out: str = "runs/teleop"
    """dataset folder (appended to when it exists)"""
    port: int = 8765
    """TCP port (0 picks a free one)"""
    host: str = "127.0.0.1"
    """address to listen on; anything but 127.0.0.1 exposes the robot to the network"""
    seed: int = 0
    """seed of the first episode (a restart continues after the highest saved seed)"""
    image_size: int = 256
    """side of the view image shown on the page (same camera pose as the 64x64 data images)"""
    data_image_size: int = 64
    """side of the keyframe images saved in the dataset"""


def make_handler(session: TeleopSession):
    page = resources.files("hl_tasks.teleop").joinpath("page.html").read_bytes()

    class Handler(BaseHTTPRequestHandler):
        server_version = "hl-tasks-teleop/1"

        def log_message(self, fmt, *args):  # quiet: one line per error only
            pass

        def _send(self, status: int, body: bytes, ctype: str) -> None:
            self.send_response(status)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def _json(self, status: int, data: dict) -> None:
            self._send(status, json.dumps(data).encode(), "application/json")

        def _error(self, status: int, message: str) -> None:
            self._json(status, dict(error=message, status=status))

        def do_GET(self):
            path = urlparse(self.path).path
            try:
                if path in ("/", "/index.html"):
                    return self._send(200, page, "text/html; charset=utf-8")
                if path == "/api/state":
                    return self._json(200, session.state())
                if path.startswith("/api/image/"):
                    name = path[len("/api/image/") :].removesuffix(".png")
                    return self._send(200, session.image(name), "image/png")
                self._error(404, f"no such resource: {path}")
            except TeleopError as e:
                self._error(e.status, e.message)
            except Exception as e:  # never let a request kill the server
                self._error(500, f"{type(e).__name__}: {e}")

        def do_POST(self):
            path = urlparse(self.path).path
            routes = {
                "/api/execute": session.execute,
                "/api/save": session.save,
                "/api/undo": session.undo,
                "/api/discard": session.discard,
                "/api/next": session.next_episode,
            }
            try:
                if path not in routes:
                    raise TeleopError(404, f"no such endpoint: POST {path}")
                n = int(self.headers.get("Content-Length") or 0)
                if n > MAX_BODY:
                    raise TeleopError(413, f"request body of {n} bytes is over {MAX_BODY}")
                raw = self.rfile.read(n) if n else b""
                try:
                    body = json.loads(raw or b"{}")
                except (json.JSONDecodeError, UnicodeDecodeError) as e:
                    raise TeleopError(400, f"malformed JSON: {e}") from e
                if not isinstance(body, dict):
                    raise TeleopError(400, "the request body must be a JSON object")
                self._json(200, routes[path](body))
            except TeleopError as e:
                self._error(e.status, e.message)
            except Exception as e:
                self._error(500, f"{type(e).__name__}: {e}")

        def do_PUT(self):
            self._error(HTTPStatus.METHOD_NOT_ALLOWED, "use GET or POST")

        do_DELETE = do_PATCH = do_PUT

    return Handler


def serve(args: Args, ready: threading.Event | None = None) -> None:
    import hl_tasks

    if args.env not in hl_tasks.TASK_IDS:
        raise SystemExit(f"error: unknown env id {args.env!r}; choose one of {', '.join(hl_tasks.TASK_IDS)}")
    if args.host != "127.0.0.1":
        print(f"warning: listening on {args.host}: anyone who can reach it can drive the robot", file=sys.stderr)
    session = TeleopSession(SessionConfig(args.env, args.out, args.seed, args.image_size, args.data_image_size))
    httpd = ThreadingHTTPServer((args.host, args.port), make_handler(session))
    httpd.daemon_threads = True
    host, port = httpd.server_address[:2]
    print(f"hl-tasks teleop for {args.env}: open http://{host}:{port}/  (saving to {os.path.abspath(args.out)})", flush=True)
    if ready is not None:
        ready.set()
    try:
        httpd.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        httpd.server_close()
        session.close()


def main() -> None:
    serve(tyro.cli(Args, description=__doc__))


if __name__ == "__main__":
    main()
