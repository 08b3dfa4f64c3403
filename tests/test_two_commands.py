"""The README's two commands from one clone at the same time.

With the first command's server running from its ``.venv``, the second command's install step
(``scripts/test.sh``'s, into its own ``.venv-test``) must leave that environment exactly as it was, and the
server must go on working: a real websocket client switches its preset and saves the scenario, as a
browser tab would.  Everything runs for real in a copy of this tree: the README's install line, the
server process, the test command's install step, viser's wire protocol over loopback.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import threading
from pathlib import Path
from typing import Any

from conftest import TESTS
from support import expect, free_port, wait_for
from wire import WireClient

ROOT = TESTS.parent
SERVE = " && .venv/bin/fds serve"


def readme_main_command() -> str:
    """The README's first command, as printed (``... && .venv/bin/fds serve``)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Two commands", 1)[1].split("\n## ", 1)[0]
    lines = [ln for ln in re.findall(r"```bash\n(.*?)```", section, re.S)[0].splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].endswith(SERVE), lines
    return lines[0]


def snapshot(venv: Path) -> dict[str, tuple[int, int]]:
    """Every file of a venv: (size, mtime in ns), by path."""
    out = {}
    for dirpath, _, files in os.walk(venv):
        for f in files:
            p = Path(dirpath) / f
            if "__pycache__" in p.parts:  # the server's own imports may write bytecode
                continue
            st = p.lstat()
            out[str(p.relative_to(venv))] = (st.st_size, st.st_mtime_ns)
    return out


def saved_scenario(client: WireClient) -> dict[str, Any]:
    """Click *Save: scenario* (the View panel's button group) and read back the file the server sends."""
    save = client.wait_for(
        lambda m: (
            m.get("type") == "GuiButtonGroupMessage"
            and m["props"]["label"] == "Save"
            and "scenario" in m["props"]["options"]
        )
    )
    before = {m["transfer_uuid"] for m in client.all() if m.get("type") == "FileTransferStartDownload"}
    client.send({"type": "GuiUpdateMessage", "uuid": save["uuid"], "updates": {"value": "scenario"}})
    start = client.wait_for(lambda m: m.get("type") == "FileTransferStartDownload" and m["transfer_uuid"] not in before)
    tid = start["transfer_uuid"]

    def parts() -> dict[int, bytes]:
        return {
            m["part_index"]: m["content"]
            for m in client.all()
            if m.get("type") == "FileTransferPart" and m["transfer_uuid"] == tid
        }

    expect(lambda: len(parts()) == start["part_count"], 30, "the saved file")
    got = parts()
    body = b"".join(got[i] for i in range(start["part_count"]))
    out: dict[str, Any] = json.loads(body)
    return out


def test_the_test_command_leaves_the_running_servers_environment_alone(tmp_path: Path) -> None:
    clone = tmp_path / "clone"
    shutil.copytree(
        ROOT,
        clone,
        ignore=shutil.ignore_patterns(
            ".venv*", ".git", "__pycache__", "*.egg-info", "build", ".*_cache", ".hypothesis", "reproduction"
        ),
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith(("VIRTUAL_ENV", "FDS_"))}
    install = readme_main_command()[: -len(SERVE)]
    subprocess.run(["bash", "-c", install], cwd=clone, env=env, check=True, capture_output=True, timeout=1200)
    venv = clone / ".venv"
    # Every documented command works after it: fds reproduce's figures need matplotlib (the report extra).
    figures = "from fds_core.reproduce import require_figures; require_figures()"
    subprocess.run([str(venv / "bin" / "python"), "-c", figures], cwd=clone, env=env, check=True, timeout=120)
    port = free_port()
    server = subprocess.Popen(
        [str(venv / "bin" / "fds"), "serve", "--port", str(port)],
        cwd=clone,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert server.stdout is not None
        lines: list[str] = []
        threading.Thread(target=lambda: lines.extend(server.stdout or ()), daemon=True).start()
        started = wait_for(lambda: server.poll() is not None or any(ln.startswith("FDS Planner:") for ln in lines), 120)
        assert started and server.poll() is None, f"the server did not start: {lines}"
        banner = next(ln for ln in lines if ln.startswith("FDS Planner:"))
        assert banner.startswith("FDS Planner: paper-static at http://") and f":{port}" in banner, banner
        assert "(planner: numba;" in banner, banner  # the main command installs the fast extra
        before = snapshot(venv)

        # The test command's install step, in the same clone, while the server runs.
        step = subprocess.run(
            ["bash", "scripts/test.sh"],
            cwd=clone,
            env={**env, "FDS_TEST_ONLY": "install"},
            capture_output=True,
            text=True,
            timeout=1800,
        )
        assert step.returncode == 0, step.stdout + step.stderr
        assert "== install (.venv-test" in step.stdout and ": ok (" in step.stdout, step.stdout
        assert (clone / ".venv-test" / "bin" / "pytest").exists()
        after = snapshot(venv)
        changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
        assert not changed, f"the test command changed the main command's .venv: {changed[:10]}"

        # The server still works: a tab switches the preset, and the scenario it saves is that preset.
        client = WireClient(port)
        try:
            dropdown = client.wait_for(
                # the Preset menu (Draw's shape menu offers "rectangle" too)
                lambda m: (
                    m.get("type") == "GuiDropdownMessage"
                    and {"rectangle", "paper-static"} <= set(m["props"]["options"])
                )
            )
            client.send({"type": "GuiUpdateMessage", "uuid": dropdown["uuid"], "updates": {"value": "rectangle"}})
            # viser runs callbacks in a thread pool: the save may overtake the switch, so ask until it has landed
            saved: list[dict[str, Any]] = []
            wait_for(lambda: saved.append(saved_scenario(client)) or saved[-1]["name"] == "rectangle", 60, 0.5)
            sc = saved[-1]
            assert sc["name"] == "rectangle", sc["name"]
            preset = json.loads((ROOT / "static" / "presets" / "rectangle.json").read_text(encoding="utf-8"))
            assert [o["type"] for o in sc["obstacles"]] == [o["type"] for o in preset["obstacles"]]
            errors = [m for m in client.all() if "no preset or file named" in json.dumps(m, default=repr)]
            assert not errors, errors[:1]
        finally:
            client.close()
        assert server.poll() is None, "the server stopped"
    finally:
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
