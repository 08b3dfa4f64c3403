"""Does a running visualiser refuse other web pages and serve its own?  Standard library only.

    origin_check.py URL [--log FILE] [--viser-version VERSION]

URL is the address a browser opens (``http://127.0.0.1:8080/``, or with ``?token=...``).  With ``--log``
(``-`` for stdin), the token is taken from the server's start-up line (``FDS Planner: ... ?token=...``)
when URL has none, as a user copies it from ``docker logs``.  Three websocket handshakes to URL's host
and port, each with the token when there is one:

1. ``Origin: http://evil.example`` (a page on another site): must be refused with HTTP 403;
2. ``Host: evil.example:PORT`` with that page's own Origin (DNS rebinding): must be refused with HTTP 403;
3. the page's own Origin (URL's scheme, host and port): must be served, "101 Switching Protocols", and
   with ``--viser-version`` (viser's subprotocol) the server's first message too.

Exit status 0 when all three hold, 1 with the reason on stderr when not.
"""

from __future__ import annotations

import base64
import os
import re
import socket
import sys
from urllib.parse import parse_qs, urlencode, urlsplit

EVIL = "http://evil.example"


def fail(msg: str) -> None:
    print(f"origin_check: {msg}", file=sys.stderr)
    sys.exit(1)


def handshake(host: str, port: int, path: str, headers: dict[str, str], version: str | None) -> tuple[str, bytes]:
    """The status line of the server's answer, and the first websocket frame's payload when it switched."""
    lines = [
        f"GET {path} HTTP/1.1",
        *(f"{k}: {v}" for k, v in headers.items()),
        "Upgrade: websocket",
        "Connection: Upgrade",
        f"Sec-WebSocket-Key: {base64.b64encode(os.urandom(16)).decode()}",
        "Sec-WebSocket-Version: 13",
    ]
    if version:
        lines.append(f"Sec-WebSocket-Protocol: viser-v{version}")
    with socket.create_connection((host, port), timeout=20) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode("latin-1"))
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = s.recv(4096)
            if not chunk:
                fail(f"connection closed before the end of the answer: {data[:200]!r}")
            data += chunk
        head, rest = data.split(b"\r\n\r\n", 1)
        status = head.split(b"\r\n", 1)[0].decode("latin-1")
        if not re.match(r"HTTP/1\.1 101\b", status) or not version:
            return status, b""
        while len(rest) < 2:
            chunk = s.recv(4096)
            if not chunk:
                fail("the websocket closed before its first message")
            rest += chunk
        opcode, n = rest[0] & 0x0F, rest[1] & 0x7F
        if opcode == 0x8:
            fail(f"the server closed its own page's websocket: {rest[2:200]!r}")
        return status, rest[:16] if n else b""


def main(argv: list[str]) -> None:
    if not argv or argv[0].startswith("-"):
        fail(__doc__ or "usage")
    url = urlsplit(argv[0])
    opts = dict(zip(argv[1::2], argv[2::2], strict=False))
    if url.scheme not in ("http", "https") or not url.hostname:
        fail(f"not an http URL: {argv[0]!r}")
    port = url.port or (443 if url.scheme == "https" else 80)
    query = parse_qs(url.query)
    token = query.get("token", [None])[-1]
    if token is None and "--log" in opts:
        log = sys.stdin.read() if opts["--log"] == "-" else open(opts["--log"], encoding="utf-8").read()
        found = re.findall(r"FDS Planner: .*?[?&]token=([A-Za-z0-9._~-]+)", log)
        token = found[-1] if found else None
    path = "/" + (f"?{urlencode({'token': token})}" if token else "")
    host_header = url.netloc.rsplit("@", 1)[-1]
    own = f"{url.scheme}://{host_header}"
    version = opts.get("--viser-version")

    status, _ = handshake(url.hostname, port, path, {"Host": host_header, "Origin": EVIL}, version)
    if not status.startswith("HTTP/1.1 403"):
        fail(f"a page at {EVIL} was not refused: {status!r}")
    print(f"Origin {EVIL}: {status}")

    rebound = f"evil.example:{port}"
    status, _ = handshake(url.hostname, port, path, {"Host": rebound, "Origin": f"http://{rebound}"}, version)
    if not status.startswith("HTTP/1.1 403"):
        fail(f"a request for Host {rebound} (DNS rebinding) was not refused: {status!r}")
    print(f"Host {rebound}: {status}")

    status, first = handshake(url.hostname, port, path, {"Host": host_header, "Origin": own}, version)
    if not status.startswith("HTTP/1.1 101"):
        fail(f"the page's own origin {own} was refused: {status!r}" + ("" if token else " (no token given)"))
    what = ", then its first message" if first else ""
    print(f"Origin {own}{' with the token' if token else ''}: {status}{what}")


if __name__ == "__main__":
    main(sys.argv[1:])
