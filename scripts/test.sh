#!/usr/bin/env bash
# The project's test command: makes its own virtual environment, installs the
# project with its test extras, then runs the linters, the type checker, the
# container smoke test and pytest.
# Usage: bash scripts/test.sh [pytest args...]
set -euo pipefail
cd "$(dirname "$0")/.."

VENV="${FDS_VENV:-.venv}"
if [ ! -x "$VENV/bin/python" ]; then
    echo "== creating $VENV"
    python3 -m venv "$VENV"
fi
PY="$VENV/bin/python"
echo "== installing fds-planner[test]"
"$PY" -m pip install -q --disable-pip-version-check -e ".[test]"

# The browser tests drive Debian's Chromium (never a downloaded browser).
if ! command -v chromium >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "== installing Debian's chromium for the browser tests"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
    else
        echo "== chromium is missing and cannot be installed here (needs root and apt): browser tests will skip"
    fi
fi

echo "== ruff"
"$VENV/bin/ruff" check .
"$VENV/bin/ruff" format --check .
echo "== mypy"
"$VENV/bin/mypy"
echo "== hadolint"
"$VENV/bin/hadolint" --failure-threshold warning Dockerfile tests/container/standin/Containerfile
# The Docker image built and run for real (podman; needs root and apt, else it says why and skips).
echo "== container smoke test"
bash tests/container/smoke.sh
echo "== pytest"
"$PY" -m pytest -q "$@"
