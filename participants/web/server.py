"""The participant's web server: uvicorn serving the app in a background thread of the session's
process, on 127.0.0.1 unless told otherwise.

Binding another interface needs a token (generated here when none is given) that every request
must carry; the printed address holds it. The socket is bound here, before uvicorn starts, so a
port in use is a clear error and port 0 (any free port) reports the port it got.
"""

from __future__ import annotations

import ipaddress
import logging
import secrets
import socket
import threading
import time

import uvicorn

from participants.web import DEFAULT_PORT, LOOPBACK
from participants.web.app import make_app
from participants.web.board import Board

START_S = 20.0


class PortError(OSError):
    """The address cannot be bound; the message says which and what to do."""


def is_loopback(host: str) -> bool:
    """Whether `host` names this machine's loopback interface."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def is_unspecified(host: str) -> bool:
    """Whether `host` is the any-interface address (IPv4 or IPv6), which a browser cannot open."""
    try:
        return ipaddress.ip_address(host.strip("[]")).is_unspecified
    except ValueError:
        return False


def new_token() -> str:
    """A per-session access token (URL-safe, 128 bits)."""
    return secrets.token_urlsafe(16)


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host.strip("[]") else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host.strip("[]"), port))
    except OSError as err:
        sock.close()
        raise PortError(f"cannot listen on {host}:{port} ({err.strerror}); choose another port "
                        "(or 0 for any free one)") from err
    sock.listen(64)
    sock.set_inheritable(True)
    return sock


class WebServer:
    """uvicorn serving `board`'s page on `host`:`port` in a daemon thread.

    `token`: required on every request when given; a host other than loopback always has one
    (generated when None). ``url`` is the address to open (with the token)."""

    def __init__(self, board: Board, host: str = LOOPBACK, port: int = DEFAULT_PORT,
                 token: str | None = None) -> None:
        loopback = is_loopback(host)
        if not loopback and token is None:
            token = new_token()
        self.host, self.token = host, token
        self._sock = _bind(host, port)
        self.port = self._sock.getsockname()[1]
        config = uvicorn.Config(make_app(board, token, loopback), log_level="warning", lifespan="off",
                                access_log=False, timeout_graceful_shutdown=1)
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(target=self._serve, name=f"leapt-web-{self.port}", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + START_S
        while not self._server.started and self._thread.is_alive() and time.monotonic() < deadline:
            time.sleep(0.02)
        if not self._server.started:
            self.close()
            raise PortError(f"the web server on {host}:{self.port} did not start within {START_S:g} s")

    def _serve(self) -> None:
        logging.getLogger("uvicorn.error").setLevel(logging.WARNING)
        self._server.run(sockets=[self._sock])

    @property
    def url(self) -> str:
        """The page's address (with ``?token=`` when the server has one)."""
        host = socket.gethostname() if is_unspecified(self.host) else self.host  # every interface: name this machine
        host = f"[{host}]" if ":" in host and not host.startswith("[") else host
        return f"http://{host}:{self.port}/" + (f"?token={self.token}" if self.token else "")

    def close(self) -> None:
        """Stop serving and free the port (idempotent)."""
        self._server.should_exit = True
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=5)
        self._sock.close()
