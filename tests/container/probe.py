"""Probes for tests/container/smoke.sh, standard library only (runs on any python3).

    probe.py http URL [--wait SECONDS]
        GET URL until it answers 200 (retrying while the server starts, up to
        SECONDS); prints the status and the page's <title>.
    probe.py kernel  < OUTPUT
        Reads what kernel_check.py printed in a container (a plan's JSON, then
        the cache's), prints the first plan's backend and load time, and holds
        when the plan ran on numba's kernel loaded from the image's cache
        (nothing compiled) as uid 10001.
    probe.py ws HOST PORT VERSION [PATH]
        Opens a websocket on PATH (default /) with the subprotocol viser-vVERSION, as viser's
        own client does; requires "101 Switching Protocols", a correct
        Sec-WebSocket-Accept, the viser subprotocol echoed, and the server's
        first message (viser sends the client its scene and GUI on connect),
        then closes cleanly.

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
            fail(f"{url}: HTTP {e.code}")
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


def send_close(s: socket.socket) -> None:
    payload = struct.pack("!H", 1000)
    mask = os.urandom(4)
    masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    s.sendall(bytes([0x88, 0x80 | len(payload)]) + mask + masked)


def ws(host: str, port: int, version: str, path: str = "/") -> None:
    key = base64.b64encode(os.urandom(16)).decode()
    proto = f"viser-v{version}"
    request = (
        f"GET {path} HTTP/1.1\r\n"
        f"Host: {host}:{port}\r\n"
        "Upgrade: websocket\r\n"
        "Connection: Upgrade\r\n"
        f"Sec-WebSocket-Key: {key}\r\n"
        "Sec-WebSocket-Version: 13\r\n"
        f"Sec-WebSocket-Protocol: {proto}\r\n"
        "\r\n"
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


def main(argv: list[str]) -> None:
    if len(argv) >= 2 and argv[0] == "http":
        wait = float(argv[argv.index("--wait") + 1]) if "--wait" in argv else 0.0
        http(argv[1], wait)
    elif argv == ["kernel"]:
        kernel(sys.stdin.read())
    elif len(argv) in (4, 5) and argv[0] == "ws":
        ws(argv[1], int(argv[2]), *argv[3:])
    else:
        fail(__doc__ or "usage")


if __name__ == "__main__":
    main(sys.argv[1:])
