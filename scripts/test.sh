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
echo "== installing fds-planner[test,bench]"
# bench: numba (the compiled kernel, so its tests run) and scipy (the L-BFGS optimum) too.
"$PY" -m pip install -q --disable-pip-version-check -e ".[test,bench]"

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
# Known vulnerabilities in the pinned runtime closure (the versions the Docker image installs).  pip-audit asks
# PyPI's per-release JSON (or OSV); where neither answers, nothing is audited and the step says so plainly,
# failing only when FDS_AUDIT_REQUIRED=1.  A vulnerability found always fails.
echo "== pip-audit (constraints.txt)"
audit_log="$(mktemp)"
if "$VENV/bin/pip-audit" -r constraints.txt --no-deps --disable-pip --strict --progress-spinner off >"$audit_log" 2>&1; then
    grep -v "encouraged to fully hash\|pip-compile" "$audit_log" || true
elif grep -q "known vulnerabilit" "$audit_log"; then
    cat "$audit_log"
    exit 1
elif grep -q "could not be audited\|ConnectionError\|NameResolutionError\|Max retries exceeded" "$audit_log"; then
    echo "== pip-audit: NOT AUDITED: no vulnerability data reachable from this machine:"
    grep -m 3 "could not be audited\|Error" "$audit_log" | cut -c1-200
    [ "${FDS_AUDIT_REQUIRED:-0}" != 1 ] || exit 1
else
    cat "$audit_log"
    exit 1
fi
rm -f "$audit_log"
# The Docker image built and run for real (podman; needs root and apt, else it says why and skips).
echo "== container smoke test"
bash tests/container/smoke.sh
echo "== pytest"
"$PY" -m pytest -q "$@"
