"""docs/deployment.md's proxy blocks are the deploy files' text, so the container test that runs the files
(tests/container/smoke.sh, with podman-compose and nginx) runs what the page shows; and the compose file
publishes the proxy alone, on loopback unless told otherwise."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "deployment.md"
NGINX_FILES = ("nginx.conf", "nginx-tls.conf", "fds-proxy.inc")


def _lines(text: str) -> list[str]:
    """The configuration's lines, without comments, blank lines or indentation."""
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            out.append(re.sub(r"\s+", " ", line))
    return out


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", DOC.read_text(encoding="utf-8"), re.S | re.M)


def test_every_nginx_block_is_a_deploy_file() -> None:
    files = {name: _lines((ROOT / "deploy" / name).read_text(encoding="utf-8")) for name in NGINX_FILES}
    blocks = _blocks("nginx")
    assert len(blocks) == len(NGINX_FILES)
    shown = set()
    for block in blocks:
        match = [name for name, lines in files.items() if lines == _lines(block)]
        assert match, f"this nginx block of {DOC.name} is no deploy file's text:\n{block}"
        shown.update(match)
    assert shown == set(NGINX_FILES)


def test_the_proxy_passes_the_host_with_its_port() -> None:
    inc = _lines((ROOT / "deploy" / "fds-proxy.inc").read_text(encoding="utf-8"))
    assert "proxy_set_header Host $http_host;" in inc
    assert not any("$host;" in line for line in inc)
    assert any(
        line.startswith("proxy_cookie_flags ~ secure")
        for line in _lines((ROOT / "deploy" / "nginx-tls.conf").read_text())
    )


def _services(text: str) -> dict[str, str]:
    """deploy/compose.yaml's top-level blocks and its services' blocks, by name, as text (no YAML parser is
    among the project's dependencies)."""
    parts: dict[str, str] = {}
    top = name = ""
    for line in text.splitlines():
        if m := re.match(r"^(\S[^:]*):", line):
            top = name = m.group(1)
        elif top == "services" and (m := re.match(r"^  (\S[^:]*):", line)):
            name = m.group(1)
        parts[name] = parts.get(name, "") + line + "\n"
    return parts


def test_compose_publishes_the_proxy_only_and_on_loopback() -> None:
    text = (ROOT / "deploy" / "compose.yaml").read_text(encoding="utf-8")
    blocks = _services(text)
    replicas = [name for name in blocks if re.fullmatch(r"fds-\d+", name)]
    assert len(replicas) >= 2 and all(blocks[n].strip() == f"{n}: *fds" for n in replicas)
    template = blocks["x-fds"]
    assert "ports:" not in template, "the replicas publish a port past the proxy"
    assert "FDS_TOKEN_FILE: /data/token" in template and "- fds-data:/data" in template
    assert re.findall(r"^\s*ports:\n\s*- (.*)$", text, re.M) == ['"${FDS_PUBLISH:-127.0.0.1:8080}:80"']
    upstream = _lines((ROOT / "deploy" / "nginx.conf").read_text(encoding="utf-8"))
    assert [f"server {name}:8080;" for name in replicas] == [ln for ln in upstream if ln.startswith("server fds-")]
    assert "FDS_TRUSTED_PROXIES: proxy" in template  # the proxy service, by its name


def test_the_docs_warn_podman_users_about_the_health_check() -> None:
    text = " ".join(DOC.read_text(encoding="utf-8").split())
    assert "podman build --format docker" in text and "HEALTHCHECK" in text
