"""Who may use a running visualiser: the Host, Origin and token checks on every request.

A visualiser on 127.0.0.1 keeps other machines out, but not other web pages: any page open in the same
browser can open a websocket to ``ws://127.0.0.1:8080`` and read and drive the session.  So, like Jupyter
Server:

* **Host**, on every HTTP request and websocket handshake: a loopback name (``localhost``, ``127.0.0.1``,
  ``[::1]``), the address the server is bound to, or a name given with ``--allow-host``.  A DNS-rebinding
  page reaches the server under its own name (``Host: evil.example:8080``) and is refused.  On a server bound
  to every interface (``0.0.0.0``, ``::``), any IP-address literal is its own address: a rebinding page
  always sends a name, never an address, so address literals stay allowed there.
* **Origin**, on the websocket handshake: none at all (scripts, tests, the bench's clients), the page's own
  origin (the same host and port as ``Host``), a loopback origin on the server's port, or one given with
  ``--allow-origin``.  Browsers always send ``Origin`` on a websocket, so a page elsewhere is refused.
* **Token**, when the server listens beyond loopback (or a token is given): required on the websocket, in the
  query (``?token=...``) or in the cookie that the first page load with the token sets.  A page load without
  it gets a short page that asks for it (status 200 on the start page, so health checks still see the
  server up), and no websocket.
* **Framing**: every page says ``frame-ancestors 'self'`` (plus the ``--allow-origin`` sites): a page framed
  elsewhere would be its own origin and pass the Origin check, under another site's clicks.

This module is the policy only: plain data in, a :class:`Verdict` out.  :mod:`app.viser_adapter` puts it in
front of viser's own request handling.
"""

from __future__ import annotations

import hmac
import html
import ipaddress
import os
import re
import secrets
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from urllib.parse import parse_qs, urlsplit

from .serverlog import ServerLog

LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
#: Names of the token's query parameter and cookie (the cookie's name ends with the port the browser used).
TOKEN_PARAM = "token"
COOKIE_PREFIX = "fds_token"
_TOKEN_RE = re.compile(r"[A-Za-z0-9._~-]{8,512}")
_HOSTNAME_RE = re.compile(r"[a-z0-9_]([a-z0-9_-]*[a-z0-9_])?(\.[a-z0-9_]([a-z0-9_-]*[a-z0-9_])?)*\.?")
_DEFAULT_PORTS = {"http": 80, "https": 443}
#: The kinds of refusal the log counts (see :class:`app.serverlog.ServerLog`).
KIND_HOST = "requests refused for their Host"
KIND_ORIGIN = "websockets refused for their Origin"
KIND_TOKEN = "requests refused for their token"


class AccessError(ValueError):
    """A bad access setting (a flag or its environment variable): the message names it."""


def _shown(value: str, limit: int = 80) -> str:
    """``value`` safe for one log line: control characters escaped, at most ``limit`` characters."""
    text = value if len(value) <= limit else value[:limit] + "..."
    return repr(text)


def is_loopback(host: str) -> bool:
    name = host.strip().strip("[]").lower()
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def is_wildcard(host: str) -> bool:
    return host.strip().strip("[]") in ("", "0.0.0.0", "::")


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


def split_host(value: str) -> tuple[str, int | None] | None:
    """A ``Host`` header as (name, port): the name lower-cased, an IPv6 address without its brackets.

    None when it is not a host name or address with an optional port.
    """
    value = value.strip().lower()
    if value.startswith("["):
        end = value.find("]")
        if end < 0:
            return None
        name, rest = value[1:end], value[end + 1 :]
        if not _is_ip(name) or ":" not in name:
            return None
    else:
        name, sep, rest = value.partition(":")
        rest = sep + rest
        if not name or not (_HOSTNAME_RE.fullmatch(name) or _is_ip(name)):
            return None
    if not rest:
        return name, None
    if not rest.startswith(":") or not rest[1:].isdigit() or not 0 < int(rest[1:]) < 65536:
        return None
    return name, int(rest[1:])


def _netloc(name: str, port: int | None) -> str:
    host = f"[{name}]" if ":" in name else name
    return host if port is None else f"{host}:{port}"


def normalize_origin(value: str) -> str | None:
    """``scheme://host[:port]``, lower-cased, without a default port; None when ``value`` is not one."""
    try:
        parts = urlsplit(value.strip())
        port = parts.port
    except ValueError:
        return None
    if parts.scheme not in _DEFAULT_PORTS or not parts.hostname or parts.username or parts.password:
        return None
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        return None
    netloc = parts.netloc.lower().rsplit("@", 1)[-1]
    host = split_host(netloc)
    if host is None:
        return None
    name, port = host
    if port == _DEFAULT_PORTS[parts.scheme]:
        port = None
    return f"{parts.scheme}://{_netloc(name, port)}"


@dataclass(frozen=True)
class Request:
    """What the checks need of one HTTP request (a websocket handshake is one too)."""

    path: str  # with its query string
    headers: Mapping[str, Sequence[str]]  # lower-case names -> every value given
    peer: str = "?"

    def values(self, name: str) -> Sequence[str]:
        return self.headers.get(name, ())

    @property
    def is_websocket(self) -> bool:
        return any(v.strip().lower() == "websocket" for v in self.values("upgrade"))


@dataclass(frozen=True)
class Verdict:
    """Serve the request (``status is None``, with ``headers`` added to the answer) or answer it instead."""

    status: int | None = None
    body: str = ""
    content_type: str = "text/plain; charset=utf-8"
    headers: Mapping[str, str] = field(default_factory=dict)
    #: Why it was refused, for the log (empty when it is not worth a log line).
    reason: str = ""
    #: The kind of refusal, for counting in the log: a fixed phrase, never a value the client sent.
    kind: str = ""

    @property
    def allowed(self) -> bool:
        return self.status is None


def _split_list(value: str) -> list[str]:
    return [v for v in re.split(r"[,\s]+", value) if v]


@dataclass(frozen=True)
class AccessFlags:
    """The access flags as given on the command line (``--token``, ``--no-token``, ``--allow-origin``,
    ``--allow-host``, ``--token-file``), before their environment variables fill in what is not given."""

    token: str | None = None
    no_token: bool = False
    allow_origins: Sequence[str] = ()
    allow_hosts: Sequence[str] = ()
    token_file: str | None = None


@dataclass(frozen=True)
class AccessPolicy:
    """The access settings of one server; :meth:`decide` applies them to a request."""

    bind_host: str
    port: int
    token: str | None = None
    allow_origins: frozenset[str] = frozenset()  # normalized origins, or {"*"}
    allow_hosts: frozenset[str] = frozenset()  # lower-case names, or {"*"}

    @classmethod
    def build(
        cls,
        host: str,
        port: int,
        *,
        token: str | None = None,
        no_token: bool = False,
        allow_origins: Iterable[str] = (),
        allow_hosts: Iterable[str] = (),
        token_field: str = "--token",
        origin_field: str = "--allow-origin",
        host_field: str = "--allow-host",
    ) -> AccessPolicy:
        """Validate the settings; beyond loopback, a random token unless one is given or ``no_token``."""
        if token is not None and no_token:
            raise AccessError(f"{token_field}: a token and --no-token (or FDS_NO_TOKEN) together")
        if token is not None and not _TOKEN_RE.fullmatch(token):
            raise AccessError(f"{token_field}: must be 8 to 512 characters from A-Z a-z 0-9 . _ ~ - (it goes in a URL)")
        if token is None and not no_token and not is_loopback(host):
            token = secrets.token_urlsafe(24)
        origins: set[str] = set()
        for o in allow_origins:
            norm = "*" if o.strip() == "*" else normalize_origin(o)
            if norm is None:
                raise AccessError(f"{origin_field}: {_shown(o)} is not an origin such as https://fds.example.com")
            origins.add(norm)
        hosts: set[str] = set()
        for h in allow_hosts:
            name = h.strip().lower()
            if name == "*" or _is_ip(name.strip("[]")):
                hosts.add(name.strip("[]"))
                continue
            parsed = split_host(name)
            if parsed is None or parsed[1] is not None:
                raise AccessError(
                    f"{host_field}: {_shown(h)} is not a host name (without a port) such as fds.example.com"
                )
            hosts.add(parsed[0].rstrip("."))
        return cls(host, port, token, frozenset(origins), frozenset(hosts))

    @classmethod
    def from_settings(
        cls, host: str, port: int, flags: AccessFlags = AccessFlags(), environ: Mapping[str, str] | None = None
    ) -> AccessPolicy:
        """The ``flags``, each falling back on its environment variable: ``FDS_TOKEN`` (or ``FDS_TOKEN_FILE``),
        ``FDS_NO_TOKEN``, ``FDS_ALLOW_ORIGINS`` and ``FDS_ALLOW_HOSTS`` (lists separated by commas or spaces).

        ``flags.token_file`` (``--token-file``): a file holding the token, which, unlike ``--token``, other
        users of the machine do not see in ``ps``."""
        token, no_token, token_file = flags.token, flags.no_token, flags.token_file
        allow_origins, allow_hosts = flags.allow_origins, flags.allow_hosts
        env = os.environ if environ is None else environ
        token_field = origin_field = host_field = ""
        if token_file is None and token is None and not no_token and env.get("FDS_TOKEN_FILE"):
            token_file, token_field = env["FDS_TOKEN_FILE"], "FDS_TOKEN_FILE"
        if token_file is not None:
            if token is not None:
                raise AccessError("--token-file: a token file and --token together")
            token, token_field = (
                read_token_file(token_file, token_field or "--token-file"),
                token_field or "--token-file",
            )
        if token is None and not no_token:  # either flag wins over both variables
            if env.get("FDS_TOKEN"):
                token, token_field = env["FDS_TOKEN"], "FDS_TOKEN"
            if env.get("FDS_NO_TOKEN", "").strip().lower() in ("1", "true", "yes"):
                no_token = True
        if not allow_origins and env.get("FDS_ALLOW_ORIGINS"):
            allow_origins, origin_field = _split_list(env["FDS_ALLOW_ORIGINS"]), "FDS_ALLOW_ORIGINS"
        if not allow_hosts and env.get("FDS_ALLOW_HOSTS"):
            allow_hosts, host_field = _split_list(env["FDS_ALLOW_HOSTS"]), "FDS_ALLOW_HOSTS"
        return cls.build(
            host,
            port,
            token=token,
            no_token=no_token,
            allow_origins=allow_origins,
            allow_hosts=allow_hosts,
            token_field=token_field or "--token",
            origin_field=origin_field or "--allow-origin",
            host_field=host_field or "--allow-host",
        )

    # -- the checks ---------------------------------------------------------------------------------------

    def host_allowed(self, name: str) -> bool:
        """May a request name this server ``name`` (a ``Host`` header's name, without its port)?"""
        name = name.rstrip(".")
        if "*" in self.allow_hosts or name in self.allow_hosts or is_loopback(name):
            return True
        bound = self.bind_host.strip().strip("[]").lower()
        if is_wildcard(bound):
            return _is_ip(name)
        return name == bound

    def origin_allowed(self, origin: str, host_header: str) -> bool:
        """May a page at ``origin`` open a websocket to this server, reached as ``host_header``?"""
        norm = normalize_origin(origin)
        if norm is None:  # "null" (a sandboxed frame, a file:// page) or garbage
            return False
        if "*" in self.allow_origins or norm in self.allow_origins:
            return True
        scheme, netloc = norm.split("://", 1)
        host = split_host(host_header)
        if host is not None:
            name, port = host
            if port == _DEFAULT_PORTS[scheme]:
                port = None
            if netloc == _netloc(name, port):  # the page's own origin
                return True
        parsed = split_host(netloc)
        return parsed is not None and is_loopback(parsed[0]) and parsed[1] == self.port

    def token_matches(self, candidate: str | None) -> bool:
        return self.token is not None and candidate is not None and _same(candidate, self.token)

    def cookie_name(self, host_port: int | None) -> str:
        return COOKIE_PREFIX if host_port is None else f"{COOKIE_PREFIX}_{host_port}"

    def decide(self, req: Request) -> Verdict:
        what = "websocket" if req.is_websocket else "request"
        hosts = req.values("host")
        if len(hosts) != 1:
            return _refuse(f"{what} from {req.peer}: {len(hosts)} Host headers", "one Host header, please", KIND_HOST)
        host = split_host(hosts[0])
        if host is None or not self.host_allowed(host[0]):
            return _refuse(
                f"{what} from {req.peer}: Host {_shown(hosts[0])} is not allowed (add the name with --allow-host)",
                f"Host {hosts[0]!r} is not allowed: start the server with --allow-host NAME to serve it",
                KIND_HOST,
            )
        if req.is_websocket:
            origins = req.values("origin")
            if len(origins) > 1:
                return _refuse(
                    f"websocket from {req.peer}: {len(origins)} Origin headers", "one Origin, please", KIND_ORIGIN
                )
            if origins and not self.origin_allowed(origins[0], hosts[0]):
                return _refuse(
                    f"websocket from {req.peer}: Origin {_shown(origins[0])} is not allowed"
                    " (add it with --allow-origin)",
                    f"Origin {origins[0]!r} is not allowed: start the server with --allow-origin ORIGIN to serve it",
                    KIND_ORIGIN,
                )
        if self.token is None:
            return Verdict() if req.is_websocket else Verdict(headers=self.page_headers())
        query = parse_qs(urlsplit(req.path).query).get(TOKEN_PARAM, [])
        given = query[-1] if query else None
        cookie = _cookie_token(req.values("cookie"), self.cookie_name(host[1]), self.token)
        if req.is_websocket:
            if self.token_matches(given) or cookie:
                return Verdict()
            why = "wrong token" if given is not None else "no token"
            return _refuse(
                f"websocket from {req.peer}: {why}", "this server needs its token: open the URL it printed", KIND_TOKEN
            )
        page = self.page_headers()
        if given is not None:
            if not self.token_matches(given):
                return Verdict(
                    403,
                    token_page(wrong=True),
                    "text/html; charset=utf-8",
                    headers=page,
                    reason=f"request from {req.peer}: wrong token",
                    kind=KIND_TOKEN,
                )
            cookie_header = f"{self.cookie_name(host[1])}={self.token}; Path=/; HttpOnly; SameSite=Strict"
            return Verdict(headers={**page, "Set-Cookie": cookie_header})
        if cookie:
            return Verdict(headers=page)
        start_page = urlsplit(req.path).path in ("", "/", "/index.html")
        # The start page answers 200 so that a health check sees the server up; it holds nothing but the form.
        return Verdict(200 if start_page else 403, token_page(), "text/html; charset=utf-8", headers=page)

    def page_headers(self) -> dict[str, str]:
        """Added to every page served: no other site may frame it (a framed page is its own origin, so the
        Origin check would let it through, under someone else's clicks), and its address, which may hold the
        token, is never sent on as a referrer."""
        if "*" in self.allow_origins:
            ancestors = "*"
        else:
            ancestors = " ".join(["'self'", *sorted(self.allow_origins)])
        return {"Content-Security-Policy": f"frame-ancestors {ancestors}", "Referrer-Policy": "no-referrer"}


def read_token_file(path: str, field: str = "--token-file") -> str:
    """The token in the file ``path`` (its first line, without surrounding spaces); AccessError naming ``field``."""
    from fds_core.inputs import InputError, read_bounded

    try:
        text = read_bounded(path, 4096, name=f"{field}: {path}").decode("utf-8")
    except InputError as e:
        raise AccessError(str(e)) from None
    except UnicodeDecodeError:
        raise AccessError(f"{field}: {_shown(path)} is not UTF-8 text") from None
    lines = text.strip().splitlines()
    if not lines:
        raise AccessError(f"{field}: {_shown(path)} is empty")
    return lines[0].strip()


def _refuse(reason: str, body: str, kind: str) -> Verdict:
    return Verdict(403, body + "\n", reason=reason, kind=kind)


def _cookie_token(headers: Sequence[str], cookie: str, token: str) -> bool:
    """Does the cookie named ``cookie`` hold ``token``?  (Browsers send a host's cookies to every port on it;
    each server reads only the one named for the port it is reached on.)"""
    found = False
    for header in headers:
        for pair in header.split(";"):
            name, sep, value = pair.strip().partition("=")
            if sep and name == cookie and _same(value.strip().strip('"'), token):
                found = True
    return found


def _same(given: str, token: str) -> bool:
    """Constant-time comparison, for any characters a header or a query may hold."""
    return hmac.compare_digest(given.encode("utf-8", "surrogatepass"), token.encode("utf-8", "surrogatepass"))


def token_page(wrong: bool = False) -> str:
    note = "<p class=wrong>That token is not this server's.</p>" if wrong else ""
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>FDS Planner</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>body{{font:16px system-ui,sans-serif;max-width:36em;margin:4em auto;padding:0 1em}}
input{{font:inherit;width:100%;box-sizing:border-box;margin:.5em 0}}.wrong{{color:#b00}}</style></head>
<body><h1>FDS Planner</h1>
<p>This server listens beyond this machine's loopback, so it asks for its token. Open the address it printed
when it started (it ends in <code>?token=...</code>; with Docker, see <code>docker logs</code>), or paste the
token here.</p>{note}
<form method="get" action=""><label>Token <input name="{html.escape(TOKEN_PARAM)}" type="password"
autocomplete="off" autofocus required></label><button type="submit">Open</button></form>
</body></html>
"""


class Gate:
    """An :class:`AccessPolicy` in front of a server: decides each request and logs each refusal.

    The log is bounded (:class:`app.serverlog.ServerLog`): refusals are counted by kind (a refused Host, a
    refused Origin, a missing or wrong token), not by the value refused, and of each kind one line is written
    at most every ``quiet`` seconds, with a count of the ones left out, so a page that retries in a loop, or
    sends a new Host each time, cannot fill it.
    """

    def __init__(self, policy: AccessPolicy, log: Callable[[str], None] | None = None, quiet: float = 10.0) -> None:
        self.policy = policy
        self.log = ServerLog(log or _stderr, quiet=quiet)
        self.refused = 0

    @property
    def quiet(self) -> float:
        return self.log.quiet

    @quiet.setter
    def quiet(self, seconds: float) -> None:
        self.log.quiet = seconds

    def __call__(self, req: Request) -> Verdict:
        verdict = self.policy.decide(req)
        if verdict.reason:
            self.refused += 1
            self.log.note(verdict.kind or "refusals", f"fds: refused a {verdict.reason}")
        return verdict


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
