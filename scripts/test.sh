#!/usr/bin/env bash
# The project's test command: makes its own virtual environment (.venv-test, never the .venv that the
# README's first command installs, so the two can run side by side), installs the project with its test
# extras, then runs the linters, the type checker, the container smoke test and pytest.
#
#   bash scripts/test.sh [pytest args...]
#
# Every step runs and reports, whatever an earlier one did; the script ends with a one-line summary and
# exits 1 if any step failed.  FDS_VENV picks another venv; FDS_TEST_ONLY="install pytest" runs only the
# steps named (install chromium ruff mypy hadolint audit container pytest).
set -uo pipefail
cd "$(dirname "$0")/.."

VENV="${FDS_VENV:-.venv-test}"
PY="$VENV/bin/python"
T_ALL=$(date +%s)
FAILED=()
STEPS=0

# step ID NAME COMMAND...: run it, say how it went and how long it took, remember a failure.
step() {
    local id=$1 name=$2 t0 rc
    shift 2
    if [ -n "${FDS_TEST_ONLY:-}" ] && [[ " ${FDS_TEST_ONLY//,/ } " != *" $id "* ]]; then
        return 0
    fi
    STEPS=$((STEPS + 1))
    echo "== $name"
    t0=$(date +%s)
    "$@"
    rc=$?
    if [ "$rc" = 0 ]; then
        echo "== $name: ok ($(($(date +%s) - t0)) s)"
    else
        echo "== $name: FAILED (exit $rc, $(($(date +%s) - t0)) s)"
        FAILED+=("$name")
    fi
    return 0
}

install_project() {
    if [ ! -x "$PY" ]; then
        echo "creating $VENV"
        python3 -m venv "$VENV" || return 1
    fi
    # test: pytest, playwright, linters; bench: numba (the compiled kernel, so its tests run), scipy (the
    # L-BFGS optimum); peers: OMPL's planners (pip only warns while a pyproject.toml has no such extra).
    "$PY" -m pip install -q --disable-pip-version-check -e ".[test,bench,peers]"
}

# The browser tests drive Debian's Chromium (never a downloaded browser).
need_chromium() {
    if command -v chromium >/dev/null 2>&1; then
        echo "$(command -v chromium) is there"
    elif [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "installing Debian's chromium for the browser tests"
        timeout 300 apt-get -o DPkg::Lock::Timeout=240 update -qq &&
            DEBIAN_FRONTEND=noninteractive timeout 900 apt-get -o DPkg::Lock::Timeout=240 install -y -qq chromium >/dev/null
    else
        echo "chromium is missing and cannot be installed here (needs root and apt): browser tests will skip"
    fi
}

ruff_both() {
    local rc=0
    "$VENV/bin/ruff" check . || rc=1
    "$VENV/bin/ruff" format --check . || rc=1
    return "$rc"
}

# Known vulnerabilities in the pinned runtime closure (the versions the Docker image installs).  pip-audit asks
# PyPI's per-release JSON (or OSV); where neither answers, nothing is audited and the step says so plainly,
# failing only when FDS_AUDIT_REQUIRED=1.  A vulnerability found always fails.
audit() {
    local log rc=0
    log="$(mktemp)"
    if "$VENV/bin/pip-audit" -r constraints.txt --no-deps --disable-pip --strict --progress-spinner off >"$log" 2>&1; then
        grep -v "encouraged to fully hash\|pip-compile" "$log" || true
    elif grep -q "known vulnerabilit" "$log"; then
        cat "$log"
        rc=1
    elif grep -q "could not be audited\|ConnectionError\|NameResolutionError\|Max retries exceeded" "$log"; then
        echo "NOT AUDITED: no vulnerability data reachable from this machine:"
        grep -m 3 "could not be audited\|Error" "$log" | cut -c1-200
        [ "${FDS_AUDIT_REQUIRED:-0}" != 1 ] || rc=1
    else
        cat "$log"
        rc=1
    fi
    rm -f "$log"
    return "$rc"
}

step install "install ($VENV: fds-planner[test,bench,peers], editable)" install_project
step chromium "chromium" need_chromium
step ruff "ruff" ruff_both
step mypy "mypy" "$VENV/bin/mypy"
step hadolint "hadolint" "$VENV/bin/hadolint" --failure-threshold warning Dockerfile tests/container/standin/Containerfile
step audit "pip-audit (constraints.txt)" audit
# The Docker image built and run for real (podman; needs root and apt, else it says why and skips).
step container "container smoke test" bash tests/container/smoke.sh
step pytest "pytest" "$PY" -m pytest -q "$@"

took=$(($(date +%s) - T_ALL))
if [ "${#FAILED[@]}" -gt 0 ]; then
    summary=$(printf '%s; ' "${FAILED[@]}")
    echo "== FAILED ${#FAILED[@]} of $STEPS steps in $took s: ${summary%; }"
    exit 1
fi
echo "== passed: all $STEPS steps in $took s"
