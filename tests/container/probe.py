"""Probes for tests/container/smoke.sh, standard library only (runs on any python3).

    probe.py http URL [--wait SECONDS]
        GET URL until it answers 200 (retrying while the server starts or answers 5xx, up to
        SECONDS); prints the status and the page's <title>.
    probe.py health URL [--sessions N]
        GET URL (the server's /healthz): status "ok" and, with --sessions, N live sessions (waited for).
    probe.py https-cookie URL CAFILE [--wait SECONDS]
        Over TLS (CAFILE verifies the certificate): URL's /healthz answers, and URL with ?token=$FDS_PROBE_TOKEN
        sets the token's cookie with Secure.
    probe.py kernel  < OUTPUT
        Reads what kernel_check.py printed in a container (a plan's JSON, then
        the cache's), prints the first plan's backend and load time, and holds
        when the plan ran on numba's kernel loaded from the image's cache
        (nothing compiled) as uid 10001.
    probe.py ws HOST PORT VERSION [PATH [COOKIE]]
        Opens a websocket on PATH (default /), with COOKIE as its Cookie header if given,
        with the subprotocol viser-vVERSION, as viser's
        own client does; requires "101 Switching Protocols", a correct
        Sec-WebSocket-Accept, the viser subprotocol echoed, and the server's
        first message (viser sends the client its scene and GUI on connect),
        then sends a camera report (a session opens) and closes cleanly.

Exit status 0 when the check holds, 1 (with the reason on stderr) when not.
"""

from __future__ import annotations

import base64
import hashlib
import os
import re
import socket
import struct
import sys
import time
import urllib.error
import urllib.request

WS_GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"


def fail(msg: str) -> None:
    print(f"probe: {msg}", file=sys.stderr)
    sys.exit(1)


def http(url: str, wait: float) -> None:
    deadline = time.monotonic() + wait
    last = "no answer"
    while True:
        try:
            with urllib.request.urlopen(url, timeout=5) as r:
                body = r.read().decode("utf-8", "replace")
                if r.status != 200:
                    fail(f"{url}: HTTP {r.status}")
                m = re.search(r"<title>(.*?)</title>", body, re.S | re.I)
                print(f"HTTP {r.status} from {url}, {len(body)} bytes, title {m.group(1).strip() if m else None!r}")
                return
        except urllib.error.HTTPError as e:
            if e.code < 500:
                fail(f"{url}: HTTP {e.code}")
            last = f"HTTP {e.code}"  # a proxy whose servers are still starting (502, 503): not up yet
        except OSError as e:
            last = str(e)
        if time.monotonic() > deadline:
            fail(f"{url}: no HTTP answer within {wait:g} s ({last})")
        time.sleep(0.5)


def recv_exact(s: socket.socket, n: int) -> bytes:
    buf = b""
    while len(buf) < n:
        chunk = s.recv(n - len(buf))
        if not chunk:
            fail("connection closed mid-frame")
        buf += chunk
    return buf


def read_frame(s: socket.socket) -> tuple[int, bytes]:
    b0, b1 = recv_exact(s, 2)
    opcode, n = b0 & 0x0F, b1 & 0x7F
    if b1 & 0x80:
        fail("server sent a masked frame")
    if n == 126:
        (n,) = struct.unpack("!H", recv_exact(s, 2))
    elif n == 127:
        (n,) = struct.unpack("!Q", recv_exact(s, 8))
    return opcode, recv_exact(s, n)


# A browser's first camera report, msgpack-encoded (app.wsclient.camera_message()): viser opens a client's
# session on it, so the server logs the session opened, and closed when the probe leaves.
CAMERA = bytes.fromhex(
    "8aa474797065b356696577657243616d6572614d657373616765a47778797a94cb3ff0000000000000cb000000000000"
    "0000cb0000000000000000cb0000000000000000a8706f736974696f6e93cb4014000000000000cbc014000000000000"
    "cb4020000000000000a3666f76cb3ff0000000000000a46e656172cb3f847ae147ae147ba3666172cb408f4000000000"
    "00ac696d6167655f686569676874cd02d0ab696d6167655f7769647468cd0500a76c6f6f6b5f617493cb401400000000"
    "0000cb4014000000000000cb0000000000000000ac75705f646972656374696f6e93cb0000000000000000cb00000000"
    "00000000cb3ff0000000000000"
)


def send_frame(s: socket.socket, payload: bytes, opcode: int = 0x2) -> None:
    """One masked client frame (payloads under 64 kB)."""
    mask = os.urandom(4)
    masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    n = len(payload)
    head = bytes([0x80 | opcode, 0x80 | n]) if n < 126 else bytes([0x80 | opcode, 0x80 | 126]) + struct.pack("!H", n)
    s.sendall(head + mask + masked)


def send_close(s: socket.socket) -> None:
    payload = struct.pack("!H", 1000)
    mask = os.urandom(4)
    masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    s.sendall(bytes([0x88, 0x80 | len(payload)]) + mask + masked)


def ws(host: str, port: int, version: str, path: str = "/", cookie: str = "") -> None:
    key = base64.b64encode(os.urandom(16)).decode()
    proto = f"viser-v{version}"
    request = (
        f"GET {path} HTTP/1.1\r\n"
        f"Host: {host}:{port}\r\n"
        "Upgrade: websocket\r\n"
        "Connection: Upgrade\r\n"
        f"Sec-WebSocket-Key: {key}\r\n"
        "Sec-WebSocket-Version: 13\r\n"
        f"Sec-WebSocket-Protocol: {proto}\r\n" + (f"Cookie: {cookie}\r\n" if cookie else "") + "\r\n"
    )
    with socket.create_connection((host, port), timeout=20) as s:
        s.sendall(request.encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = s.recv(4096)
            if not chunk:
                fail(f"connection closed before the handshake's end: {head!r}")
            head += chunk
        head, rest = head.split(b"\r\n\r\n", 1)
        lines = head.decode("latin-1").split("\r\n")
        status = lines[0]
        headers = {k.strip().lower(): v.strip() for k, v in (ln.split(":", 1) for ln in lines[1:] if ":" in ln)}
        if not re.match(r"HTTP/1\.1 101\b", status):
            fail(f"websocket upgrade refused: {status!r}")
        accept = base64.b64encode(hashlib.sha1((key + WS_GUID).encode()).digest()).decode()
        if headers.get("sec-websocket-accept") != accept:
            fail(f"bad Sec-WebSocket-Accept: {headers.get('sec-websocket-accept')!r}")
        if headers.get("sec-websocket-protocol") != proto:
            fail(f"subprotocol not echoed: {headers.get('sec-websocket-protocol')!r}, wanted {proto!r}")
        print(f"{status}; subprotocol {proto}")

        # Whatever arrived with the handshake's end belongs to the first frame.
        class Buffered:
            def __init__(self, sock: socket.socket, pre: bytes) -> None:
                self.sock, self.pre = sock, pre

            def recv(self, n: int) -> bytes:
                if self.pre:
                    out, self.pre = self.pre[:n], self.pre[n:]
                    return out
                return self.sock.recv(n)

        bs = Buffered(s, rest)
        opcode, payload = read_frame(bs)  # type: ignore[arg-type]
        if opcode == 0x8:
            code = struct.unpack("!H", payload[:2])[0] if len(payload) >= 2 else None
            fail(f"viser closed the websocket: {code} {payload[2:].decode('utf-8', 'replace')!r}")
        if opcode not in (0x1, 0x2) or not payload:
            fail(f"unexpected first frame: opcode {opcode}, {len(payload)} bytes")
        print(f"first message from viser: {'binary' if opcode == 2 else 'text'}, {len(payload)} bytes")
        # a session: the camera report, then the scene it sends for a moment
        send_frame(s, CAMERA)
        s.settimeout(0.2)
        deadline = time.monotonic() + 1.5
        while time.monotonic() < deadline:
            try:
                if not s.recv(65536):
                    break
            except TimeoutError:
                continue
        send_close(s)


def kernel(text: str) -> None:
    import json

    lines = [ln for ln in text.splitlines() if ln.startswith("{")]
    if len(lines) < 2:
        fail(f"kernel_check.py printed no plan and cache report: {text!r}")
    plan, info = json.loads(lines[-2]), json.loads(lines[-1])
    print(
        f"first plan in a fresh container: backend {plan['backend']}, load_ms {plan['load_ms']:.0f} (process start"
        f" to plan: numba imported, its cache copied and loaded), planning {plan['elapsed_ms']:.1f} ms;"
        f" {info['image_entries']} cache files in {info['image_cache']}, used from {info['used_cache']}"
        f" by uid {info['uid']}"
    )
    bad = []
    if plan["backend"] != "numba":
        bad.append(f"backend {plan['backend']}")
    if info["compiled"]:
        bad.append(f"compiled in the container: {info['compiled']}")
    if info["uid"] != 10001:
        bad.append(f"uid {info['uid']}")
    if bad:
        fail("; ".join(bad))


def health(url: str, sessions: int | None, wait: float = 30.0) -> None:
    """GET the health endpoint: HTTP 200, JSON with status "ok" and the live sessions (``sessions`` of them, when
    given; polled up to ``wait`` seconds for the count, as a session closes in the background)."""
    import json

    deadline = time.monotonic() + wait
    while True:
        try:
            with urllib.request.urlopen(url, timeout=5) as r:
                info = json.loads(r.read())
        except (OSError, ValueError) as e:
            fail(f"{url}: {e}")
        if info.get("status") != "ok" or not isinstance(info.get("sessions"), int):
            fail(f"{url}: not a health answer: {info!r}")
        if sessions is None or info["sessions"] == sessions:
            print(f"health: {info}")
            return
        if time.monotonic() > deadline:
            fail(f"{url}: {info['sessions']} sessions, not {sessions}")
        time.sleep(0.5)


def https_cookie(url: str, cafile: str, wait: float) -> None:
    """Over TLS, with the certificate ``cafile``: the page at ``url`` with the token from the log of the server
    behind it must answer 200 and set the token's cookie ``Secure``."""
    import ssl

    ctx = ssl.create_default_context(cafile=cafile)
    deadline = time.monotonic() + wait
    last = "no answer"
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(url + "healthz", timeout=5, context=ctx) as r:
                r.read()
            break
        except OSError as e:
            last = str(e)
            time.sleep(0.5)
    else:
        fail(f"{url}: no TLS answer within {wait:g} s ({last})")
    token = os.environ.get("FDS_PROBE_TOKEN", "")
    with urllib.request.urlopen(f"{url}?token={token}", timeout=10, context=ctx) as r:
        cookies = r.headers.get_all("Set-Cookie") or []
        body = r.read()
    ours = [c for c in cookies if c.startswith("fds_token")]
    if not ours:
        fail(f"{url}: no token cookie over TLS (Set-Cookie: {cookies!r}; {body[:100]!r})")
    if not all("secure" in [p.strip().lower() for p in c.split(";")] for c in ours):
        fail(f"{url}: the token cookie is not Secure over TLS: {ours!r}")
    print(f"TLS: HTTP {r.status}, token cookie {ours[0].split('=', 1)[0]} with Secure")


def main(argv: list[str]) -> None:
    if len(argv) >= 3 and argv[0] == "https-cookie":
        https_cookie(argv[1], argv[2], float(argv[argv.index("--wait") + 1]) if "--wait" in argv else 30.0)
    elif len(argv) >= 2 and argv[0] == "health":
        health(argv[1], int(argv[argv.index("--sessions") + 1]) if "--sessions" in argv else None)
    elif len(argv) >= 2 and argv[0] == "http":
        wait = float(argv[argv.index("--wait") + 1]) if "--wait" in argv else 0.0
        http(argv[1], wait)
    elif argv == ["kernel"]:
        kernel(sys.stdin.read())
    elif len(argv) in (4, 5, 6) and argv[0] == "ws":
        ws(argv[1], int(argv[2]), *argv[3:])
    else:
        fail(__doc__ or "usage")


if __name__ == "__main__":
    main(sys.argv[1:])
