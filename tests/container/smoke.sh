#!/usr/bin/env bash
# The Docker image, built and run for real: docs/deployment.md's docker commands, run by
# Debian's podman (these machines have no Docker engine and reach no container
# registry).
#
#   bash tests/container/smoke.sh
#
# What it does:
#   1. installs podman, runc, netavark, debootstrap and friends with apt when missing;
#   2. points podman at a throw-away config and storage in a temp dir
#      (CONTAINERS_CONF, CONTAINERS_STORAGE_CONF): runc, fixed ulimits;
#   3. stands in the Dockerfile's base image (python:3.11-slim-bookworm) locally:
#      debootstrap --variant=minbase bookworm with Debian's python3 and
#      python3-venv, imported, plus tests/container/standin/Containerfile (a venv
#      at /usr/local, the host's CA bundle for pip) -- test scaffolding, cached in
#      $FDS_CONTAINER_CACHE (default /var/cache/fds-container) between runs;
#   4. docker build -t fds-planner .   (podman build --pull=never --format docker
#      --network host: see docker() below)
#   5. docker run -p 8080:8080 fds-planner   (detached, named), then checks: HTTP
#      200, a websocket upgrade answered by viser, `podman healthcheck run`, the
#      server's uid is not 0, the presets are installed, the installed versions
#      are exactly constraints.txt, SIGTERM stops it within a few seconds;
#   6. the compiled kernel: a fresh container plans on numba's kernel loaded from
#      the image's cache (nothing compiled), as uid 10001; the first plan's load
#      time and what numba costs the image are reported;
#   7. a scenario from a volume with --scenario, and `fds presets`, as docs/deployment.md says;
#   8. removes every container, image and the temp storage it made.
#
# Skips (exit 0, reason printed) only without root or without apt; with CI=true
# it never skips: it fails instead.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
HERE=$ROOT/tests/container
T_START=$(date +%s)

say() { printf '== container: %s\n' "$*"; }
die() {
    printf 'FAIL container smoke test: %s\n' "$*" >&2
    exit 1
}
skip() {
    if [ "${CI:-}" = true ]; then
        die "$1 (CI=true: the container test never skips)"
    fi
    printf 'SKIP container smoke test: %s\n' "$1"
    exit 0
}
elapsed() { echo "$(($(date +%s) - $1)) s"; }

[ "$(id -u)" = 0 ] || skip "needs root (rootful podman, debootstrap, apt-get), running as uid $(id -u)"
command -v apt-get >/dev/null 2>&1 || skip "needs apt-get to install podman, runc and debootstrap"

# ------------------------------------------- the documented docker commands
# docs/deployment.md's lines, verbatim (the README links there); the test runs each through `docker` below.
DOCS=docs/deployment.md
DOC_BUILD='docker build -t fds-planner .'
DOC_RUN='docker run -p 8080:8080 fds-planner'
# shellcheck disable=SC2016  # the literal text, $PWD unexpanded
DOC_SCENARIO='docker run -p 8080:8080 -v "$PWD/scenes:/scenes:ro" fds-planner serve --scenario /scenes/my-scene.json'
DOC_PRESETS='docker run --rm fds-planner presets'
# shellcheck disable=SC2016
DOC_PLAN='docker run --rm -v "$PWD/scenes:/scenes:ro" fds-planner plan /scenes/my-scene.json --json'
# a class: the token kept on a volume, the students' address printed (issue 25)
DOC_CLASS='docker run -d --name fds-class -p 8080:8080 -v fds-data:/data -e FDS_PUBLIC_URL=http://192.168.1.20:8080 fds-planner'
DOC_RESTART='docker restart fds-class'
DOC_LOGS='docker logs fds-class'
DOC_RM='docker rm -f fds-class'
# replicas behind nginx (deploy/compose.yaml), run by tests/container/compose.sh's functions below
DOC_COMPOSE_UP='docker compose -f deploy/compose.yaml up -d'
DOC_COMPOSE_DOWN='docker compose -f deploy/compose.yaml down'
DOC_COMPOSE_TLS='docker compose -f deploy/compose.yaml -f deploy/compose.tls.yaml up -d'
DOC_LINES=("$DOC_BUILD" "$DOC_RUN" "$DOC_SCENARIO" "$DOC_PRESETS" "$DOC_PLAN" "$DOC_CLASS" "$DOC_RESTART" "$DOC_LOGS"
    "$DOC_RM" "$DOC_COMPOSE_UP" "$DOC_COMPOSE_DOWN" "$DOC_COMPOSE_TLS")
for line in "${DOC_LINES[@]}"; do
    grep -qxF "$line" "$DOCS" || die "$DOCS has no line: $line"
done
# ... and neither it nor the README has a docker command on a line of its own, nor the README one in
# backquotes, that this test does not run.
while IFS= read -r line; do
    printf '%s\n' "${DOC_LINES[@]}" | grep -qxF "$line" || die "'$line' (README.md or $DOCS) is not run by this test"
done < <(grep -hE '^docker ' README.md "$DOCS"; grep -oE '`docker [^`]*`' README.md | tr -d '`')

# One run at a time on a machine: runs in parallel would share the cache, host
# port 8080 and podman's default bridge (each with its own IP allocations).
CACHE=${FDS_CONTAINER_CACHE:-/var/cache/fds-container}
mkdir -p "$CACHE"
exec 9>"$CACHE/lock"
if ! flock -n 9; then
    say "another container smoke test runs on this machine: waiting for it (at most 20 min)"
    flock -w 1200 9 || die "could not lock $CACHE/lock"
fi

# ---------------------------------------------------------------- the tools
PKGS=(podman runc conmon netavark aardvark-dns iptables catatonit slirp4netns uidmap fuse-overlayfs
    debootstrap debian-archive-keyring ca-certificates util-linux tar podman-compose openssl)
missing=()
for p in "${PKGS[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
    say "installing with apt: ${missing[*]}"
    timeout 300 apt-get -o DPkg::Lock::Timeout=240 update -qq || die "apt-get update failed"
    DEBIAN_FRONTEND=noninteractive timeout 600 apt-get -o DPkg::Lock::Timeout=240 install -y -qq --no-install-recommends "${missing[@]}" \
        >/dev/null || die "apt-get install ${missing[*]} failed"
fi
PYTHON=${PYTHON:-python3}
command -v "$PYTHON" >/dev/null 2>&1 || die "no $PYTHON for the probes"
HOST_CA=/etc/ssl/certs/ca-certificates.crt
[ -s "$HOST_CA" ] || die "no $HOST_CA to give the stand-in base"
say "$(podman --version), $(runc --version | head -1)"

# ------------------------------------------------- podman, all in a temp dir
WORK=$(mktemp -d /var/tmp/fds-container.XXXXXX)
export CONTAINERS_CONF=$WORK/containers.conf CONTAINERS_STORAGE_CONF=$WORK/storage.conf
cat >"$CONTAINERS_CONF" <<EOF
[containers]
default_ulimits = ["nofile=20000:20000", "nproc=32768:32768"]

[engine]
runtime = "runc"
cgroup_manager = "cgroupfs"
events_logger = "file"
tmp_dir = "$WORK/libpod"

[network]
network_config_dir = "$WORK/networks"
EOF
cat >"$CONTAINERS_STORAGE_CONF" <<EOF
[storage]
driver = "overlay"
graphroot = "$WORK/storage"
runroot = "$WORK/run"
EOF

# Every podman call is bounded: pm SECONDS ARGS...  Without systemd, podman
# cannot manage a healthcheck's timer and says so on each run and rm; that line
# is dropped (`podman healthcheck run` below runs the check itself).
pm() {
    local t=$1
    shift
    # (9>&-: podman's conmon must not inherit the lock and outlive this script)
    timeout --kill-after=10 "$t" podman "$@" 9>&- 2> >(grep -v 'unable to get systemd connection' >&2)
}
cleanup() {
    local rc=$?
    set +e
    if [ -d "$WORK" ]; then
        pm 60 rm -a -f -t 2 >/dev/null 2>&1
        pm 120 system reset -f >/dev/null 2>&1
        # anything podman left mounted under the temp dir
        findmnt -rn -o TARGET | grep "^$WORK" | sort -r | xargs -r -n1 umount -l 2>/dev/null
        rm -rf "$WORK"
    fi
    if [ "$rc" = 0 ]; then
        say "passed in $(elapsed "$T_START")"
    else
        echo "FAIL container smoke test (exit $rc) after $(elapsed "$T_START")" >&2
    fi
}
trap cleanup EXIT

# ------------------------------------------------- the stand-in base image
# The Dockerfile's base, exactly as it names it, fully qualified the way podman
# stores it, so `build --pull=never` finds it locally.
BASE=$(awk 'toupper($1) == "FROM" { print $2; exit }' Dockerfile)
case $BASE in
*/*) BASE_REF=$BASE ;;
*) BASE_REF=docker.io/library/$BASE ;;
esac
[[ $BASE == python:3.11-slim* ]] || die "Dockerfile's base is $BASE, the stand-in is made for python:3.11-slim*"

MIRROR=${FDS_DEBIAN_MIRROR:-http://deb.debian.org/debian}
ROOTFS_RECIPE="debootstrap --variant=minbase --include=python3,python3-venv bookworm $MIRROR $(uname -m)"
ROOTFS_KEY=$(printf '%s' "$ROOTFS_RECIPE" | sha256sum | cut -c1-16)
STANDIN_KEY=$( (
    echo "$ROOTFS_KEY $BASE_REF"
    cat "$HERE/standin/Containerfile" "$HOST_CA"
) | sha256sum | cut -c1-16)
ROOTFS_TAR=$CACHE/rootfs-bookworm-$ROOTFS_KEY.tar
STANDIN_TAR=$CACHE/standin-$STANDIN_KEY.tar

T=$(date +%s)
if [ -s "$STANDIN_TAR" ]; then
    say "stand-in $BASE_REF from the cache ($STANDIN_TAR)"
    pm 300 load -q -i "$STANDIN_TAR" >/dev/null || die "podman load $STANDIN_TAR failed"
else
    if [ ! -s "$ROOTFS_TAR" ]; then
        say "debootstrap: $ROOTFS_RECIPE (once per machine, about a minute)"
        timeout 900 debootstrap --variant=minbase --include=python3,python3-venv bookworm "$WORK/rootfs" "$MIRROR" \
            >"$WORK/debootstrap.log" 2>&1 || {
            tail -20 "$WORK/debootstrap.log" >&2
            die "debootstrap failed"
        }
        rm -rf "$WORK"/rootfs/var/cache/apt/archives/*.deb "$WORK"/rootfs/var/lib/apt/lists/*
        rm -f "$CACHE"/rootfs-bookworm-*.tar
        tar -C "$WORK/rootfs" -cf "$ROOTFS_TAR.part" . && mv "$ROOTFS_TAR.part" "$ROOTFS_TAR"
        rm -rf "$WORK/rootfs"
    fi
    say "stand-in $BASE_REF: import the debootstrap'd rootfs, then tests/container/standin/Containerfile"
    pm 300 import -q "$ROOTFS_TAR" "localhost/fds-standin-rootfs:$ROOTFS_KEY" >/dev/null || die "podman import failed"
    mkdir -p "$WORK/standin"
    cp "$HERE/standin/Containerfile" "$HOST_CA" "$WORK/standin/"
    pm 600 build -q --pull=never --format docker --build-arg "ROOTFS=localhost/fds-standin-rootfs:$ROOTFS_KEY" \
        -t "$BASE_REF" "$WORK/standin" >/dev/null || die "building the stand-in base failed"
    rm -f "$CACHE"/standin-*.tar
    pm 300 save -q --format docker-archive -o "$STANDIN_TAR.part" "$BASE_REF" && mv "$STANDIN_TAR.part" "$STANDIN_TAR"
    pm 60 rmi "localhost/fds-standin-rootfs:$ROOTFS_KEY" >/dev/null
fi
pm 30 image exists "$BASE_REF" || die "no $BASE_REF after setting up the stand-in"
say "stand-in base ready in $(elapsed "$T")"

# `docker` as docs/deployment.md uses it, on podman.  build: never pulls (the base is the
# stand-in), docker image format (OCI would drop HEALTHCHECK), and the build's RUN
# steps on the host's network (--network host: they resolve names with the host's
# /etc/resolv.conf and connect as the host does; on podman's bridge they depend on
# the machine-wide podman0 bridge, its NAT rules and IP forwarding, which this
# throw-away configuration shares with every other podman user on the machine).
# run: a server (-p given) runs detached under a name; host port 8080 if free,
# else another.
free_port() { "$PYTHON" -c 'import socket; s = socket.socket(); s.bind(("0.0.0.0", 0)); print(s.getsockname()[1])'; }
HOST_PORT=8080
if ! "$PYTHON" -c 'import socket; s = socket.socket(); s.bind(("0.0.0.0", 8080))' 2>/dev/null; then
    HOST_PORT=$(free_port)
    say "host port 8080 is taken here: publishing on $HOST_PORT instead"
fi
NAME=""
docker() {
    local sub=$1
    shift
    case $sub in
    build) pm 900 build --pull=never --format docker --network host "$@" ;;
    restart | rm | logs | stop) pm 120 "$sub" "$@" ;;
    compose) compose "$@" ;;
    run)
        local args=() try
        if [[ " $* " == *" -p "* ]]; then
            # detached under a name in any case: the line's own -d and --name are taken as given
            local given=() skip=""
            for a in "$@"; do
                if [ "$skip" = name ]; then NAME=$a skip="" && continue; fi
                case $a in -d) ;; --name) skip=name ;; *) given+=("$a") ;; esac
            done
            set -- "${given[@]}"
            for try in 1 2 3; do
                args=()
                for a in "$@"; do args+=("${a/#8080:8080/$HOST_PORT:8080}"); done
                # (podman itself, not pm: its stderr must be in the file before grep reads it)
                if timeout --kill-after=10 60 podman run -d --name "$NAME" "${args[@]}" 9>&- >/dev/null 2>"$WORK/run.err"
                then
                    grep -v 'unable to get systemd connection' "$WORK/run.err" >&2 || true
                    return 0
                fi
                grep -v 'unable to get systemd connection' "$WORK/run.err" >&2 || true
                if ! grep -q 'address already in use' "$WORK/run.err" || [ "$try" = 3 ]; then
                    die "podman run failed"
                fi
                # someone took the port since we looked: another one
                pm 30 rm -f "$NAME" >/dev/null 2>&1 || true
                HOST_PORT=$(free_port)
                say "host port taken meanwhile: publishing on $HOST_PORT instead"
            done
        else
            for a in "$@"; do args+=("${a/#8080:8080/$HOST_PORT:8080}"); done
            pm 120 run "${args[@]}"
        fi
        ;;
    *) die "docker $sub: not used by docs/deployment.md" ;;
    esac
}

T=$(date +%s)
say "$DOC_BUILD"
docker build -t fds-planner . >"$WORK/build.log" 2>&1 || {
    tail -40 "$WORK/build.log" >&2
    die "docker build failed"
}
grep -q 'HEALTHCHECK' "$WORK/build.log" || die "the build log shows no HEALTHCHECK step"
if grep -qi 'HEALTHCHECK is not supported' "$WORK/build.log"; then die "HEALTHCHECK dropped by the image format"; fi
say "built in $(elapsed "$T")"

mb() { awk -v b="$1" 'BEGIN { printf "%.0f MB", b / 1e6 }'; }
IMG_SIZE=$(pm 30 image inspect fds-planner --format '{{.Size}}')
BASE_SIZE=$(pm 30 image inspect "$BASE_REF" --format '{{.Size}}')
say "image size: fds-planner $(mb "$IMG_SIZE"), of which the project's layers $(mb $((IMG_SIZE - BASE_SIZE))) over the base ($(mb "$BASE_SIZE"), the stand-in)"

# The image's own settings, as the issue asks for them.
cfg() { pm 30 image inspect fds-planner --format "$1"; }
[ "$(cfg '{{.Config.User}}')" = "10001:10001" ] || die "image user is $(cfg '{{.Config.User}}'), not 10001:10001"
cfg '{{json .Config.ExposedPorts}}' | grep -q '"8080/tcp"' || die "image does not expose 8080"
cfg '{{json .Config.Env}}' | grep -q '"FDS_HOST=0.0.0.0"' || die "image does not set FDS_HOST=0.0.0.0"
cfg '{{json .Config.Env}}' | grep -q '"FDS_PORT=8080"' || die "image does not set FDS_PORT=8080"
cfg '{{json .Config.Healthcheck.Test}}' | grep -q '^\["CMD",' || die "no exec-form HEALTHCHECK in the image"

wait_http() { "$PYTHON" "$HERE/probe.py" http "http://127.0.0.1:$HOST_PORT/" --wait 60; }
# wait_log NAME PATTERN: the container's log shows PATTERN within 30 s (viser answers HTTP before the
# start-up line is printed, so a single look right after wait_http can come too early)
logs_have() {  # NAME PATTERN: the container's log holds PATTERN. The log is read whole first: `logs | grep -q`
    # stops reading at the first match, podman then dies of SIGPIPE mid-write, and pipefail calls that a failure.
    local log
    log=$(pm 30 logs "$1" 2>&1) || true
    grep -q -- "$2" <<<"$log"
}
wait_log() {
    local i
    for i in $(seq 60); do
        logs_have "$1" "$2" && return 0
        sleep 0.5
    done
    return 1
}
stop_with_sigterm() {  # NAME: SIGTERM, then the server stops within its budget and is gone with status 0
    local t0 t1 code log took
    t0=$(date +%s%N)
    pm 30 kill --signal TERM "$1" >/dev/null
    code=$(pm 15 wait "$1") || die "$1 did not stop within 15 s of SIGTERM"
    t1=$(date +%s%N)
    local ms=$(((t1 - t0) / 1000000))
    [ "$code" = 0 ] || die "$1 exited with status $code after SIGTERM"
    # The server's own time from the signal to its last line (its budget is 1 s); podman's kill and wait
    # around it take seconds more on a loaded machine, so the whole round trip is bounded more loosely.
    log=$(pm 30 logs "$1" 2>&1) || true
    took=$(sed -n 's/^FDS Planner stopped (\([0-9.]*\) s)$/\1/p' <<<"$log" | tail -1)
    [ -n "$took" ] || die "$1 did not log its clean stop"
    awk -v t="$took" 'BEGIN { exit !(t <= 1.5) }' || die "$1 took $took s to stop after SIGTERM (budget 1 s)"
    [ "$ms" -le 10000 ] || die "$1 took $ms ms to be gone after SIGTERM"
    say "SIGTERM: $1 stopped in $took s (gone in $ms ms with podman's kill and wait), exit status 0"
}

# ------------------------------------------------------------ the server
T=$(date +%s)
NAME=fds-smoke-serve
say "$DOC_RUN"
docker run -p 8080:8080 fds-planner
wait_http || {
    pm 30 logs "$NAME" >&2
    die "no HTTP 200"
}
VISER_VERSION=$(pm 60 exec "$NAME" python -c 'import viser; print(viser.__version__)')
# The image listens beyond loopback, so its websocket needs the token its start-up line prints (issue 15).
wait_log "$NAME" 'FDS Planner: .*token=' || die "the server's start-up line prints no token"
TOKEN=$(pm 30 logs "$NAME" 2>&1 | sed -n 's/.*FDS Planner: .*[?&]token=\([A-Za-z0-9._~-]*\).*/\1/p' | head -1)
[ -n "$TOKEN" ] || die "the server's start-up line prints no token"
"$PYTHON" "$HERE/probe.py" ws 127.0.0.1 "$HOST_PORT" "$VISER_VERSION" "/?token=$TOKEN" || die "no websocket session with viser"
# More checks of the running server over the network go here, one line each
# ("$PYTHON" "$HERE/<probe>.py" ... 127.0.0.1 "$HOST_PORT" || die "..."):

# Origin/Host checks (issue 15): another site's page and a DNS-rebinding Host get 403; the page's own origin, with the token from the log, is served
pm 30 logs "$NAME" 2>&1 | "$PYTHON" "$HERE/origin_check.py" "http://127.0.0.1:$HOST_PORT/" --log - --viser-version "$VISER_VERSION" || die "the container's server does not refuse other origins (or refuses its own page)"
# One address line, the one to open on this machine (a container knows neither the published port nor the
# machine's address: FDS_PUBLIC_URL says them), and no second banner of viser's without the token.
wait_log "$NAME" "FDS Planner: paper-static at http://localhost:8080/?token=$TOKEN " || die "unexpected startup log"
[ "$(pm 30 logs "$NAME" 2>&1 | grep -c 'localhost:8080')" = 1 ] || die "the address is printed more than once"
logs_have "$NAME" 'FDS_PUBLIC_URL' || die "the log does not say how to print the students' address"
logs_have "$NAME" '(planner: numba;' || {
    pm 30 logs "$NAME" >&2
    die "the server's banner does not name numba's compiled planner"
}

health=$(pm 60 healthcheck run "$NAME" 2>&1) || die "podman healthcheck run: ${health:-unhealthy}"
status=$(pm 30 inspect "$NAME" --format '{{.State.Health.Status}}')
[ "$status" = healthy ] || die "health status is $status"
say "healthcheck: $status"

pid=$(pm 30 inspect "$NAME" --format '{{.State.Pid}}')
uid=$(awk '/^Uid:/ { print $2 }' "/proc/$pid/status")
{ [ -n "$uid" ] && [ "$uid" != 0 ]; } || die "the server runs as uid ${uid:-?} on the host"
cuid=$(pm 30 exec "$NAME" id -u)
[ "$cuid" = 10001 ] || die "the container's user is $cuid, not 10001"
say "the server (pid $pid on the host) runs as uid $uid, not root"

# The presets ship inside the installed package.
want=$(for f in static/presets/*.json; do basename "$f" .json; done | sort)
have=$(pm 60 exec "$NAME" fds presets | awk '{ print $1 }' | sort)
[ "$want" = "$have" ] || die "fds presets in the image lists [$have], the repo has [$want]"
pm 60 exec "$NAME" python -c 'import fds_core, sys; sys.exit("/site-packages/" not in fds_core.__file__)' ||
    die "fds_core is not installed into site-packages (editable or from the source tree?)"
# The visualiser and its data install as fds_planner.app and fds_planner.static: no top-level `app` or
# `static` in site-packages to collide with another project's; `python -m fds_planner.app` is `fds serve`.
pm 60 exec "$NAME" python -c '
import importlib.util, sys
import fds_planner.app.server, fds_planner.static
sys.exit([n for n in ("app", "static") if importlib.util.find_spec(n)] or None)' ||
    die "the image installs a top-level app or static package, or lacks fds_planner.app / fds_planner.static"
pm 60 exec "$NAME" python -m fds_planner.app --help >/dev/null || die "python -m fds_planner.app --help failed"
say "installed as fds_core and fds_planner.{app,static}; python -m fds_planner.app answers"

# The installed distributions are exactly the pinned set (build backend aside).
norm() { tr 'A-Z_' 'a-z-' | sed 's/[[:space:]]//g' | grep -v '^$' | sort; }
pinned=$(grep -v '^#' constraints.txt | grep '==' | grep -viE '^(setuptools|wheel|pip)==' | norm)
installed=$(pm 60 exec "$NAME" pip freeze --exclude fds-planner | norm)
if [ "$pinned" != "$installed" ]; then
    diff <(echo "$pinned") <(echo "$installed") >&2 || true
    die "the image's packages differ from constraints.txt (< pinned, > installed)"
fi
say "installed packages match constraints.txt ($(echo "$installed" | wc -l) pins)"

stop_with_sigterm "$NAME"
pm 30 rm "$NAME" >/dev/null
say "server checks passed in $(elapsed "$T")"

# ------------------------------------------------------------ a class
# docs/deployment.md's class line: the token kept on a volume across a restart and a new container, the
# students' address printed, /healthz counting sessions, a log line per session opened and closed.
T=$(date +%s)
class_token() {  # the token of the last start-up line in the log
    pm 30 logs "$NAME" 2>&1 | sed -n 's/.*FDS Planner: .*[?&]token=\([A-Za-z0-9._~-]*\).*/\1/p' | tail -1
}
health() { "$PYTHON" "$HERE/probe.py" health "http://127.0.0.1:$HOST_PORT/healthz" "$@"; }
say "$DOC_CLASS"
docker run -d --name fds-class -p 8080:8080 -v fds-data:/data -e FDS_PUBLIC_URL=http://192.168.1.20:8080 fds-planner
[ "$NAME" = fds-class ] || die "the class line's --name was not taken"
wait_http || die "no HTTP 200 from the class container"
wait_log "$NAME" 'FDS Planner: paper-static at http://192.168.1.20:8080/?token=' || {
    pm 30 logs "$NAME" >&2
    die "the class container does not print FDS_PUBLIC_URL with its token"
}
TOKEN1=$(class_token)
health --sessions 0 || die "/healthz does not say 0 sessions"
"$PYTHON" "$HERE/probe.py" ws 127.0.0.1 "$HOST_PORT" "$VISER_VERSION" "/?token=$TOKEN1" || die "no session with the class token"
wait_log "$NAME" 'fds: session [0-9]* opened for ' || die "no log line for the session opened"
wait_log "$NAME" 'fds: session [0-9]* closed for ' || die "no log line for the session closed"
say "$DOC_RESTART"
docker restart fds-class >/dev/null
wait_http || die "no HTTP 200 after docker restart"
wait_log "$NAME" 'FDS Planner stopped' || die "no clean stop on docker restart"
for _ in $(seq 60); do [ "$(pm 30 logs "$NAME" 2>&1 | grep -c 'FDS Planner: paper-static at')" -ge 2 ] && break; sleep 0.5; done
[ "$(class_token)" = "$TOKEN1" ] || die "docker restart changed the token ($TOKEN1 -> $(class_token))"
say "$DOC_LOGS"
out=$(docker logs fds-class 2>&1) # (read whole: grep -q would stop podman mid-write, and pipefail fail)
grep -q "token=$TOKEN1" <<<"$out" || die "docker logs does not show the link"
say "$DOC_RM"
docker rm -f fds-class >/dev/null
docker run -d --name fds-class -p 8080:8080 -v fds-data:/data -e FDS_PUBLIC_URL=http://192.168.1.20:8080 fds-planner
wait_http || die "no HTTP 200 from the second class container"
wait_log "$NAME" 'FDS Planner: paper-static at http://192.168.1.20:8080/?token=' || die "no start-up line"
[ "$(class_token)" = "$TOKEN1" ] || die "a new container on the same volume changed the token"
health --sessions 0 || die "/healthz of the second container"
pm 30 rm -f fds-class >/dev/null
pm 30 volume rm fds-data >/dev/null
out=$(pm 60 run --rm -e FDS_MAX_SESSIONS=thirty fds-planner serve 2>&1) && die "FDS_MAX_SESSIONS=thirty was accepted"
grep -q 'FDS_MAX_SESSIONS' <<<"$out" && ! grep -q Traceback <<<"$out" || die "FDS_MAX_SESSIONS=thirty: $out"
say "class checks passed in $(elapsed "$T"): the link kept across a restart and a new container ($TOKEN1)"

# The classroom load test (scripts/classroom.py) when FDS_CLASSROOM_LOAD=1 (or single, or replicas: one of the
# two): 30 students on paper-static and
# narrow-passage, against one container here and against the two replicas behind the proxy below.  It runs
# on the host with the checkout's .venv-test (viser's protocol); figures go to docs/deployment.md, "Sizing".
LOAD_PY=$ROOT/.venv-test/bin/python
LOAD_ARGS=(--students "${FDS_LOAD_STUDENTS:-30}" --seconds "${FDS_LOAD_SECONDS:-60}" --every 5)
classroom_load() {  # single | replicas
    [ -x "$LOAD_PY" ] || die "FDS_CLASSROOM_LOAD=1 needs $LOAD_PY (FDS_TEST_ONLY=install bash scripts/test.sh)"
    local preset pids r
    for preset in paper-static narrow-passage; do
        if [ "$1" = single ]; then
            pm 60 run -d --name fds-load -p "127.0.0.1:$HOST_PORT:8080" -e FDS_TOKEN=classroom-load-token \
                -e "FDS_MAX_SESSIONS=${FDS_LOAD_CAP:-40}" fds-planner serve --scenario "$preset" >/dev/null
            wait_http || die "the load test's container did not answer"
            pids=(--pid "$(pm 30 inspect fds-load --format '{{.State.Pid}}')")
            "$LOAD_PY" scripts/classroom.py "http://127.0.0.1:$HOST_PORT/?token=classroom-load-token" \
                --preset "$preset" "${LOAD_ARGS[@]}" "${pids[@]}" | sed 's/^/== load (one container): /'
            pm 30 rm -f fds-load >/dev/null
        else
            FDS_SCENARIO=$preset compose -f deploy/compose.yaml up -d
            "$PYTHON" "$HERE/probe.py" http "http://127.0.0.1:$HOST_PORT/" --wait 90 >/dev/null || die "no proxy"
            pids=()
            for r in $(replicas); do
                wait_log "$r" "FDS Planner: $preset at" || die "$r did not start on $preset"
                pids+=(--pid "$(pm 30 inspect "$r" --format '{{.State.Pid}}')")
            done
            NAME=$(replicas | head -1)
            "$LOAD_PY" scripts/classroom.py "http://127.0.0.1:$HOST_PORT/?token=$(class_token)" \
                --preset "$preset" "${LOAD_ARGS[@]}" "${pids[@]}" | sed 's/^/== load (2 replicas behind nginx): /'
            compose -f deploy/compose.yaml down
        fi
    done
}
case ${FDS_CLASSROOM_LOAD:-} in 1 | single) classroom_load single ;; esac

# ------------------------------------------------ the compiled kernel
# The image ships numba's cache of the kernel, compiled at build time: a fresh
# container loads it (copied once to a folder the user can write, as numba
# requires) and compiles nothing.  One plan forced onto the kernel in a fresh
# container (kernel_check.py), then the one-off plan as a user runs it.
T=$(date +%s)
out=$(pm 180 run --rm -e FDS_KERNEL=numba --entrypoint python fds-planner -c "$(cat "$HERE/kernel_check.py")") ||
    die "a plan on the compiled kernel failed in a fresh container: $out"
echo "$out" | "$PYTHON" "$HERE/probe.py" kernel || die "the image's planner is not the compiled kernel from its cache"
out=$(pm 120 run --rm fds-planner plan paper-static --json) || die "fds plan paper-static failed in the image"
echo "$out" | "$PYTHON" -c 'import json, sys; r = json.load(sys.stdin); print("a one-off fds plan paper-static in a fresh container: backend %s (its choice), load_ms %.0f, planning %.1f ms" % (r["backend"], r["load_ms"], r["elapsed_ms"]))'
# shellcheck disable=SC2016  # expanded in the container
sizes=$(pm 60 run --rm --entrypoint sh fds-planner -c 'cd "$(python -c "import sysconfig; print(sysconfig.get_paths()[\"purelib\"])")" && du -sk numba llvmlite "$NUMBA_CACHE_DIR"') ||
    die "could not measure the kernel's share of the image"
echo "$sizes" | awk '{ kb[NR] = $1 } END { printf "== container: what the compiled kernel costs the image: numba %.0f MB, llvmlite %.0f MB, its cache %.1f MB\n", kb[1] / 1e3, kb[2] / 1e3, kb[3] / 1e3 }'
say "kernel checks passed in $(elapsed "$T")"

# ------------------------------------------ a scenario from a volume
T=$(date +%s)
mkdir -p "$WORK/readme/scenes"
"$PYTHON" - "$WORK/readme/scenes/my-scene.json" <<'EOF'
import json, sys
sc = json.load(open("static/presets/two-obstacles.json"))
sc["name"] = "smoke-volume-scene"
json.dump(sc, open(sys.argv[1], "w"))
EOF
chmod 755 "$WORK/readme/scenes" && chmod 644 "$WORK/readme/scenes/my-scene.json"
NAME=fds-smoke-scenario
say "$DOC_SCENARIO"
cd "$WORK/readme"
docker run -p 8080:8080 -v "$PWD/scenes:/scenes:ro" fds-planner serve --scenario /scenes/my-scene.json
cd "$ROOT"
wait_http || {
    pm 30 logs "$NAME" >&2
    die "no HTTP 200 with the mounted scenario"
}
wait_log "$NAME" 'FDS Planner: smoke-volume-scene at' || {
    pm 30 logs "$NAME" >&2
    die "the server did not load the mounted scenario"
}
stop_with_sigterm "$NAME"
pm 30 rm "$NAME" >/dev/null

say "$DOC_PRESETS"
out=$(docker run --rm fds-planner presets) || die "docker run --rm fds-planner presets failed"
echo "$out" | grep -q '^paper-static' || die "fds presets printed no paper-static: $out"
say "$DOC_PLAN"
out=$(cd "$WORK/readme" && docker run --rm -v "$PWD/scenes:/scenes:ro" fds-planner plan /scenes/my-scene.json --json) ||
    die "fds plan on the mounted scenario failed"
echo "$out" | "$PYTHON" -c 'import json, sys; r = json.load(sys.stdin); print("plan:", r["scenario"], r["iterations"], "iterations, collision-free:", r["collision_free"]); sys.exit(r["scenario"] != "smoke-volume-scene")' ||
    die "fds plan --json printed: $out"
say "scenario, presets and plan checks passed in $(elapsed "$T")"

# ------------------------------------------------ replicas behind nginx
# deploy/compose.yaml as docs/deployment.md runs it, with podman-compose for `docker compose` and Debian's
# nginx standing in for the official image (tests/container/nginx-standin): two replicas sharing one token,
# the proxy on 127.0.0.1 only, each browser kept on one replica by its cookie, the client's address in the
# replicas' log from X-Forwarded-For, and TLS with a Secure cookie.
T=$(date +%s)
NGINX_REF=localhost/fds-nginx-standin:latest
say "the proxy's stand-in: Debian's nginx on the stand-in base (tests/container/nginx-standin/Containerfile)"
pm 600 build --pull=never --format docker --network host --build-arg "BASE=$BASE_REF" -t "$NGINX_REF" \
    "$HERE/nginx-standin" >"$WORK/nginx-build.log" 2>&1 || {
    tail -20 "$WORK/nginx-build.log" >&2
    die "building the nginx stand-in failed"
}
TLS_PORT=$(free_port)
compose() {  # `docker compose ARGS` on podman-compose, published on this run's ports
    FDS_NGINX_IMAGE=$NGINX_REF FDS_PUBLISH=127.0.0.1:$HOST_PORT FDS_PUBLISH_TLS=127.0.0.1:$TLS_PORT \
        FDS_PUBLIC_URL=http://127.0.0.1:$HOST_PORT FDS_TLS_DIR=$WORK/tls FDS_SCENARIO=${FDS_SCENARIO:-paper-static} \
        timeout --kill-after=10 300 podman-compose "$@" 9>&- >>"$WORK/compose.log" 2>&1 || {
        tail -30 "$WORK/compose.log" >&2
        die "podman-compose $* failed"
    }
}
replicas() { pm 30 ps --format '{{.Names}}' | grep -E '_fds-[0-9]+_' | sort; }
opened() { pm 30 logs "$1" 2>&1 | grep -c 'fds: session [0-9]* opened for ' || true; }
say "$DOC_COMPOSE_UP"
docker compose -f deploy/compose.yaml up -d
mapfile -t REPLICAS < <(replicas)
[ "${#REPLICAS[@]}" = 2 ] || die "compose started ${#REPLICAS[@]} replicas, not 2: ${REPLICAS[*]}"
"$PYTHON" "$HERE/probe.py" http "http://127.0.0.1:$HOST_PORT/" --wait 90 || {
    for r in "${REPLICAS[@]}"; do pm 30 logs "$r" >&2; done
    die "no HTTP 200 through the proxy"
}
for r in "${REPLICAS[@]}"; do wait_log "$r" 'FDS Planner: paper-static at http://127.0.0.1:' || die "$r printed no address"; done
NAME=${REPLICAS[0]} TOKEN1=$(class_token)
NAME=${REPLICAS[1]} TOKEN2=$(class_token)
[ -n "$TOKEN1" ] && [ "$TOKEN1" = "$TOKEN2" ] || die "the replicas serve different tokens ($TOKEN1, $TOKEN2)"
"$PYTHON" "$HERE/origin_check.py" "http://127.0.0.1:$HOST_PORT/?token=$TOKEN1" --viser-version "$VISER_VERSION" ||
    die "through the proxy, other origins are not refused (or its own page is)"
health || die "no /healthz through the proxy"
# one browser (one cookie) stays on one replica; sixteen browsers spread over both
a0=$(opened "${REPLICAS[0]}") b0=$(opened "${REPLICAS[1]}")
for _ in 1 2 3; do
    "$PYTHON" "$HERE/probe.py" ws 127.0.0.1 "$HOST_PORT" "$VISER_VERSION" "/?token=$TOKEN1" "fds_replica=one-browser" >/dev/null ||
        die "no websocket session through the proxy"
done
for _ in $(seq 60); do [ $(($(opened "${REPLICAS[0]}") - a0 + $(opened "${REPLICAS[1]}") - b0)) -ge 3 ] && break; sleep 0.5; done
da=$(($(opened "${REPLICAS[0]}") - a0)) db=$(($(opened "${REPLICAS[1]}") - b0))
{ [ "$da" = 3 ] && [ "$db" = 0 ]; } || { [ "$da" = 0 ] && [ "$db" = 3 ]; } ||
    die "three websockets of one browser went to both replicas ($da and $db)"
a0=$(opened "${REPLICAS[0]}") b0=$(opened "${REPLICAS[1]}")
for i in $(seq 16); do
    "$PYTHON" "$HERE/probe.py" ws 127.0.0.1 "$HOST_PORT" "$VISER_VERSION" "/?token=$TOKEN1" "fds_replica=browser-$i" >/dev/null ||
        die "no websocket session through the proxy"
done
for _ in $(seq 60); do [ $(($(opened "${REPLICAS[0]}") - a0 + $(opened "${REPLICAS[1]}") - b0)) -ge 16 ] && break; sleep 0.5; done
da=$(($(opened "${REPLICAS[0]}") - a0)) db=$(($(opened "${REPLICAS[1]}") - b0))
[ "$da" -gt 0 ] && [ "$db" -gt 0 ] && [ $((da + db)) = 16 ] || die "sixteen browsers: $da and $db sessions on the replicas"
say "sticky: one browser's three websockets on one replica; sixteen browsers as $da + $db"
# the replicas name the client nginx saw (X-Forwarded-For from the trusted proxy), not the proxy itself
log=$(pm 30 logs "${REPLICAS[0]}" 2>&1)
grep -q 'opened for ' <<<"$log" || die "no session log line on ${REPLICAS[0]}"
PROXY=$(pm 30 ps --format '{{.Names}}' | grep -E '_proxy_' | head -1)
PROXY_IP=$(pm 30 inspect "$PROXY" --format '{{range .NetworkSettings.Networks}}{{.IPAddress}} {{end}}' | awk '{ print $1 }')
[ -n "$PROXY_IP" ] || die "no address for the proxy container $PROXY"
grep -q "opened for $PROXY_IP " <<<"$log" && die "the replica logs the proxy's address ($PROXY_IP), not the client's"
say "the replicas log the client's address: $(grep -o 'opened for [^ ]*' <<<"$log" | sort -u | tr '\n' ' ')"
say "$DOC_COMPOSE_DOWN"
docker compose -f deploy/compose.yaml down
case ${FDS_CLASSROOM_LOAD:-} in 1 | replicas) classroom_load replicas ;; esac

# TLS at the proxy: a throw-away self-signed certificate for localhost
mkdir -p "$WORK/tls"
openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=localhost -keyout "$WORK/tls/privkey.pem" \
    -out "$WORK/tls/fullchain.pem" >/dev/null 2>&1 || die "openssl could not make a test certificate"
chmod 644 "$WORK/tls/"*.pem
say "$DOC_COMPOSE_TLS"
docker compose -f deploy/compose.yaml -f deploy/compose.tls.yaml up -d
FDS_PROBE_TOKEN=$TOKEN1 "$PYTHON" "$HERE/probe.py" https-cookie "https://localhost:$TLS_PORT/" "$WORK/tls/fullchain.pem" --wait 90 ||
    die "no Secure token cookie over TLS"
docker compose -f deploy/compose.yaml -f deploy/compose.tls.yaml down
say "replicas behind nginx passed in $(elapsed "$T")"

pm 60 rmi -f fds-planner "$BASE_REF" "$NGINX_REF" >/dev/null
