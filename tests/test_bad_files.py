"""Bad scenario files: ``fds plan FILE`` exits 2 with one line on stderr naming the field, never a traceback.

Each file in ``tests/bad_scenarios/`` is listed in ``expected.json`` with the substrings its error
message must contain (the offending field, and for some the reason).
"""

from __future__ import annotations

import json
import subprocess
from concurrent.futures import ThreadPoolExecutor

import pytest
from conftest import BAD_DIR, assert_usage_error, run_fds

from fds_core.cli import main
from fds_core.scenario import MAX_FILE_BYTES, ScenarioError, load_scenario

EXPECTED: dict[str, list[str]] = json.loads((BAD_DIR / "expected.json").read_text())
FILES = sorted(p.name for p in BAD_DIR.glob("*.json") if p.name != "expected.json")


def test_every_bad_file_has_an_expectation():
    assert len(FILES) >= 30
    assert set(FILES) == set(EXPECTED)
    assert all(EXPECTED[f] and all(isinstance(s, str) and s for s in EXPECTED[f]) for f in FILES)


class _Proc:
    """The outcome of an in-process ``fds`` run, shaped like ``subprocess.CompletedProcess``."""

    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.mark.parametrize("name", FILES)
def test_fds_plan_rejects_bad_file(name, capsys):
    """``fds plan FILE`` through the command's own entry point, in this process (fast)."""
    code = main(["plan", str(BAD_DIR / name), "--json"])
    out, err = capsys.readouterr()
    assert_usage_error(_Proc(code, out, err), *EXPECTED[name])


# One file of every kind of failure, through a real interpreter: exit status and stderr as a user sees them.
SUBPROCESS_SAMPLE = [
    "circle_negative_radius.json",
    "start_outside_bounds.json",
    "polygon_star.json",
    "unknown_obstacle_field.json",
    "bad_obstacle_type.json",
    "nan_token.json",
    "empty.json",
    "binary_bytes.json",
    "not_json_text.json",
    "deeply_nested.json",
]


@pytest.fixture(scope="module")
def cli_results() -> dict[str, subprocess.CompletedProcess[str]]:
    def one(name: str) -> subprocess.CompletedProcess[str]:
        return run_fds("plan", str(BAD_DIR / name), "--json")

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(zip(SUBPROCESS_SAMPLE, pool.map(one, SUBPROCESS_SAMPLE), strict=True))


@pytest.mark.parametrize("name", SUBPROCESS_SAMPLE)
def test_fds_plan_subprocess_rejects_bad_file(name, cli_results):
    assert name in EXPECTED
    assert_usage_error(cli_results[name], *EXPECTED[name])


@pytest.mark.parametrize("name", FILES)
def test_load_scenario_raises_one_line_scenario_error(name):
    with pytest.raises(ScenarioError) as e:
        load_scenario(str(BAD_DIR / name))
    msg = str(e.value)
    assert "\n" not in msg
    for needle in EXPECTED[name]:
        assert needle in msg


def test_missing_file(tmp_path):
    missing = tmp_path / "nowhere.json"
    assert_usage_error(run_fds("plan", str(missing)), "nowhere.json")


def test_directory(tmp_path):
    assert_usage_error(run_fds("plan", str(tmp_path)), str(tmp_path), "folder")


def test_file_over_one_megabyte(tmp_path):
    """A valid scenario padded with whitespace past the size cap: refused before it is parsed."""
    text = json.dumps({"bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 10}, "start": [0, 0], "goal": [10, 10]})
    big = tmp_path / "big.json"
    big.write_text(text + " " * (MAX_FILE_BYTES + 1 - len(text)))
    assert big.stat().st_size > MAX_FILE_BYTES
    assert_usage_error(run_fds("plan", str(big)), "big.json", "larger")
    # the same scenario just under the cap is fine
    ok = tmp_path / "ok.json"
    ok.write_text(text + " " * (MAX_FILE_BYTES - 100 - len(text)))
    proc = run_fds("plan", str(ok), "--nodes", "5", "--max-iterations", "3", "--json")
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(proc.stdout)["path"]) == 5
