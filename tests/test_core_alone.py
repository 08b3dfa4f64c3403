"""``fds_core`` without its optional parts: the core never imports the app and plans with viser absent; a
missing part is named, with the command that installs it, in one line.

The visualiser registers its parts as entry points (``pyproject.toml``, group ``fds_planner.app``); ``fds
serve`` finds them there, and says in one line how to install what is missing when they cannot load.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import TESTS

from fds_core import cli

#: Run first in the child interpreter: any import of viser then fails, as if it were not installed.
NO_VISER = "import sys\nsys.modules['viser'] = None\n"


def _python(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", NO_VISER + code], capture_output=True, text=True, timeout=300, cwd=str(TESTS)
    )


def test_every_core_module_imports_and_fds_plan_json_works_without_viser() -> None:
    code = """
import importlib, pkgutil
import fds_core
names = [m.name for m in pkgutil.walk_packages(fds_core.__path__, "fds_core.")]
for name in names:
    importlib.import_module(name)
loaded = [m for m, mod in sys.modules.items() if mod is not None]
assert not [m for m in loaded if m.split(".")[0] in ("app", "viser") or m.startswith("fds_planner")], "the app"
print(len(names), file=sys.stderr)
from fds_core.cli import main
sys.exit(main(["plan", "paper-static", "--json"]))
"""
    out = _python(code)
    assert out.returncode == 0, out.stderr
    assert int(out.stderr.strip().splitlines()[-1]) >= 15, "every module of fds_core was imported"
    doc = json.loads(out.stdout)
    assert doc["scenario"] == "paper-static" and doc["collision_free"] is True
    assert (doc["T"], doc["step"], doc["l0"]) == (0.2, 0.05, 1.0)


def test_fds_serve_without_viser_says_what_to_install_in_one_line() -> None:
    out = _python("from fds_core.cli import main\nsys.exit(main(['serve', '--port', '0']))")
    assert out.returncode == 2, out.stderr
    err = out.stderr.strip()
    assert "\n" not in err and "Traceback" not in err, err
    assert "the visualiser cannot start: viser is not installed" in err and "pip install viser" in err, err


def test_fds_serve_without_the_app_registered_says_it_is_not_installed(monkeypatch, capsys) -> None:
    import importlib.metadata

    monkeypatch.setattr(importlib.metadata, "entry_points", lambda **kw: [])
    assert cli.main(["serve", "--port", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "fds: error: fds serve: the visualiser is not installed (in a checkout: pip install .)"


@pytest.mark.parametrize("name", ["serve", "bench"])
def test_the_app_registers_its_parts(name: str) -> None:
    part = cli.app_part(name, f"fds {name}")
    assert callable(part) and part.__module__ in (f"fds_planner.app.{'server' if name == 'serve' else name}",)


def test_fds_reproduce_without_matplotlib_names_both_install_commands_in_one_line(tmp_path) -> None:
    argv = ["reproduce", "--out", str(tmp_path)]
    code = f"sys.modules['matplotlib'] = None\nfrom fds_core.cli import main\nsys.exit(main({argv!r}))"
    out = _python(code)
    assert out.returncode == 2, out.stderr
    err = out.stderr.strip()
    assert "\n" not in err and "Traceback" not in err, err
    assert err == (
        "fds: error: fds reproduce (its figures) needs matplotlib, which is not installed: pip install matplotlib"
        " (in a checkout: pip install '.[report]')"
    )
    assert not list(tmp_path.iterdir()), "nothing written"
