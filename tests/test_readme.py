"""The README's transcripts are what the commands print: its `fds plan paper-static` run, line by line,
numbers aside (they move with the planner's energy and the machine's speed; the words, the layout, the
order of lines and the engine named must not)."""

from __future__ import annotations

import os
import re
import subprocess
import sys

from conftest import TESTS

README = TESTS.parent / "README.md"


def transcript(command: str) -> list[str]:
    """The lines the README shows after ``$ command`` in a console block, up to the next prompt."""
    text = README.read_text(encoding="utf-8")
    for block in re.findall(r"```console\n(.*?)```", text, re.S):
        lines = block.splitlines()
        for i, line in enumerate(lines):
            if line.split("#")[0].strip() == f"$ {command}":
                out = []
                for after in lines[i + 1 :]:
                    if after.startswith("$ "):
                        break
                    out.append(after)
                return out
    raise AssertionError(f"README.md shows no `$ {command}`")


def masked(line: str) -> str:
    return re.sub(r"[-+]?\d+(\.\d+)?", "#", line.rstrip())


def test_readme_fds_plan_transcript_is_what_fds_plan_prints() -> None:
    shown = transcript("fds plan paper-static")
    assert shown, "the README shows no output for `fds plan paper-static`"
    env = {k: v for k, v in os.environ.items() if k != "FDS_KERNEL"}
    proc = subprocess.run(
        [sys.executable, "-m", "fds_core.cli", "plan", "paper-static"],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=TESTS,
    )
    assert proc.returncode == 0, proc.stderr
    printed = proc.stdout.splitlines()
    assert [masked(x) for x in shown] == [masked(x) for x in printed], (
        "README.md's transcript differs from what `fds plan paper-static` prints:\n"
        + "\n".join(shown)
        + "\n--- prints ---\n"
        + proc.stdout
    )
