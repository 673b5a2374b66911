"""Serving a viewer folder on the loopback interface."""

from __future__ import annotations

import functools
import http.server
import os
from pathlib import Path

from ..errors import ArgumentError, FormatError

__all__ = ["make_server", "serve"]


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # one line per request would drown the address
        pass


def make_server(folder, *, port: int = 0, host: str = "127.0.0.1") -> http.server.ThreadingHTTPServer:
    """An HTTP server of ``folder`` on ``host:port`` (port 0: any free one), not yet started."""
    folder = Path(folder)
    if not (folder / "index.html").is_file():
        raise FormatError(f"{folder}: no index.html to serve")
    handler = functools.partial(_Quiet, directory=os.fspath(folder))
    try:
        return http.server.ThreadingHTTPServer((host, port), handler)
    except OSError as exc:
        raise ArgumentError(f"cannot listen on {host}:{port}: {exc.strerror}") from None


def serve(folder, *, port: int = 0, host: str = "127.0.0.1", announce=print) -> None:
    """Serve ``folder`` until interrupted, after announcing its address."""
    server = make_server(folder, port=port, host=host)
    with server:
        try:
            # announced inside the try: a Ctrl-C as soon as the address is out (a script that read it) is
            # the server's normal end too, not an interrupted verb
            announce(f"http://{host}:{server.server_address[1]}/index.html")
            server.serve_forever()
        except KeyboardInterrupt:
            pass
