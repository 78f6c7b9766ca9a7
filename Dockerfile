# Grasp Explorer in a container (see README.md, "Docker"):
#   docker build -t grasp-explorer .
#   docker run --rm -p 127.0.0.1:8000:8000 grasp-explorer      # then open the URL `docker logs` shows:
#                                                               # http://127.0.0.1:8000/?token=...
# The server listens on 0.0.0.0 inside the container, so it requires an access token: a random one,
# printed at start, or your own with -e GRASP_EXPLORER_TOKEN=... (only /api/health needs none).
#
# No Docker engine runs in CI, so tests/test_dockerfile.py lints this file with hadolint and
# replays it: it copies what the COPY steps copy, runs the RUN steps in a fresh venv (all but
# the one that creates the user, which starts with `groupadd` and is skipped), then starts the
# CMD and runs the HEALTHCHECK against it. Keep to the instructions that replay understands:
# FROM, RUN, WORKDIR, COPY (files and folders of the build context), ENV, USER, EXPOSE,
# HEALTHCHECK and CMD, with exec-form (JSON) CMD and HEALTHCHECK.
FROM python:3.11-slim

# The unprivileged user the server runs as (fixed ids, so volumes and policies can name them).
# Keep it the only RUN step that starts with groupadd/useradd: the replay skips it.
RUN groupadd --gid 10001 grasp \
 && useradd --uid 10001 --gid 10001 --create-home --shell /usr/sbin/nologin grasp

# The package and its presets (models/ is installed as package data). The sources stay
# root-owned and read-only to the server's user. Every package, pip and setuptools included, at
# the exact version of the lock that `make test` installs and tests (constraints.txt; README,
# "Reproducible installs"); the package builds with that setuptools (no build isolation).
WORKDIR /app
COPY pyproject.toml README.md constraints.txt ./
COPY server/ server/
COPY frontend/ frontend/
COPY models/ models/
RUN pip install --no-cache-dir -c constraints.txt pip setuptools \
 && pip install --no-cache-dir --no-build-isolation -c constraints.txt .

# One BLAS thread per process (the engine's matrices are small; threads only contend),
# and logs straight to `docker logs`.
ENV OPENBLAS_NUM_THREADS=1 \
    PYTHONUNBUFFERED=1

USER 10001:10001

# 8000: the explorer page, its websocket relay and the REST API (/api, docs at /docs).
# 8080: Viser's own server (its page and websocket, reached directly).
EXPOSE 8000 8080

# Slim images have no curl: ask the API with Python's urllib (any error or non-200 status exits 1),
# directly: no proxy for loopback, whatever HTTP_PROXY Docker passes into the container. /api/health
# needs no token.
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-I", "-c", "import sys, urllib.request as u; r = u.build_opener(u.ProxyHandler({})).open('http://127.0.0.1:8000/api/health', timeout=4); sys.exit(0 if r.status == 200 else 1)"]

# The container's own interface is 0.0.0.0 so that `docker run -p` reaches it; to keep the
# server local to the host, publish on loopback: -p 127.0.0.1:8000:8000. Reached under another
# name than 127.0.0.1/localhost (the host's address or DNS name), add --allow-host NAME.
CMD ["grasp-explorer", "serve", "--host", "0.0.0.0", "--viser-port", "8080"]
