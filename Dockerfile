# FDS Planner: the visualiser (`fds serve`) in an image.
#   docker build -t fds-planner .
#   docker run -p 8080:8080 fds-planner
# then open the address it prints.  For a class (a link that survives restarts):
#   docker run -d -p 8080:8080 -v fds-data:/data -e FDS_PUBLIC_URL=http://ADDRESS:8080 fds-planner
# See docs/deployment.md.
FROM python:3.11-slim-bookworm

# No .pyc files written at run time (the code is read-only for the user below),
# unbuffered logs, no pip cache or upgrade nag in the layers.
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# numba's cache of the compiled planner kernel, filled below at build time: a
# fresh container loads the kernel from it (~0.5 s) instead of compiling it (~12 s).
# Owned by root and read-only for the user below; fds_core copies it to a folder of
# the user's on first use, since numba only uses a cache folder it can write to.
ENV NUMBA_CACHE_DIR=/opt/fds-planner/numba-cache

# Install the project itself (not editable) with its `fast` extra (numba, the
# compiled kernel) from the pinned set in constraints.txt.  PIP_CONSTRAINT carries
# the pins into pip's isolated build of the wheel too, so the build backend is
# pinned as well.  Then compile the kernel into NUMBA_CACHE_DIR: the installed
# kernel's (python -P: not the sources' in this folder, numba's cache is per file
# path), as the ones the container runs.  The sources are
# removed afterwards: the installed packages (fds_core, and fds_planner.app and
# fds_planner.static with the presets) are all that runs.
WORKDIR /tmp/fds-src
COPY constraints.txt pyproject.toml README.md ./
COPY fds_core ./fds_core
COPY app ./app
COPY static ./static
RUN PIP_CONSTRAINT=/tmp/fds-src/constraints.txt \
        pip install --no-cache-dir -c constraints.txt ".[fast]" \
    && python -P -c "from fds_core import backend; s = backend.load(); assert s, 'no kernel'; print(f'kernel compiled in {s:.1f} s')" \
    && chmod -R a+rX,go-w "$NUMBA_CACHE_DIR" \
    && fds presets \
    && rm -rf /tmp/fds-src \
    && mkdir -p /data && chown 10001:10001 /data && chmod 700 /data

# Run as an unprivileged numeric user: no account needed, nothing owned by it in
# the image, so it cannot modify the installed code.
WORKDIR /
ENV HOME=/tmp
USER 10001:10001

# Listen on every interface of the container, on 8080 (the port to publish).
# The token is kept in /data/token, created on the first start: mount a volume on
# /data (owned by the user above; a new named volume takes that from the image) and
# every later container serves the same link.  FDS_TOKEN, --token or --no-token win.
ENV FDS_HOST=0.0.0.0 \
    FDS_PORT=8080 \
    FDS_TOKEN_FILE=/data/token
EXPOSE 8080

# Healthy when the server answers /healthz (its live sessions, as JSON) on its own
# port; python's standard library only, no curl in the image.  (podman: build with
# --format docker, or the OCI format drops this line without a word.)
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:' + os.environ.get('FDS_PORT', '8080') + '/healthz', timeout=3)"]

# `fds` is PID 1 and handles SIGTERM itself (docker stop returns at once).
# Any other fds command runs in place of `serve`:
#   docker run --rm fds-planner presets
#   docker run --rm fds-planner plan paper-static
ENTRYPOINT ["fds"]
CMD ["serve"]
