"""Serving a site folder on 127.0.0.1 (``strata serve``, the tests and the benchmark): ``http.server`` in a thread."""

from __future__ import annotations

import functools
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

TYPES = {".js": "text/javascript", ".mjs": "text/javascript", ".glb": "model/gltf-binary", ".vert": "text/plain",
         ".frag": "text/plain", ".glsl": "text/plain"}


class _Quiet(SimpleHTTPRequestHandler):
    def guess_type(self, path):
        return TYPES.get(Path(path).suffix.lower()) or super().guess_type(path)

    def log_message(self, format, *args):
        pass

    def end_headers(self):
        self.send_header("Cache-Control", "no-store")
        super().end_headers()


def make_server(folder: Path, port: int = 0, host: str = "127.0.0.1") -> ThreadingHTTPServer:
    """An HTTP server for ``folder`` bound to ``host:port`` (port 0: any free one); call ``serve_forever``."""
    server = ThreadingHTTPServer((host, port), functools.partial(_Quiet, directory=str(folder)))
    server.daemon_threads = True
    return server


class Served:
    """``with Served(folder) as url:`` — the folder served from a background thread for the block's duration."""

    def __init__(self, folder: Path, port: int = 0):
        self.server = make_server(folder, port)
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def __enter__(self) -> str:
        self.thread.start()
        return f"http://127.0.0.1:{self.server.server_address[1]}/"

    def __exit__(self, *exc) -> None:
        self.server.shutdown()
        self.server.server_close()
        self.thread.join()
