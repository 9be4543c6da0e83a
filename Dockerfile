# hns: head-neck-spine inverse dynamics service.
#   docker build -t hns .
#   docker run --rm -p 8000:8000 -e HNS_WORKERS=2 hns
# Settings are HNS_* environment variables (README, "Settings").

# --- build: a virtual environment with hns and its dependencies -----------------------------
# Debian-based slim image: pin (Pinocchio) ships manylinux wheels, which need glibc.
FROM python:3.11-slim-bookworm AS build
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
# pin's wheels link against the system's OpenMP runtime (libgomp.so.1), which the slim image lacks:
# without it the import check below fails.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libgomp1 \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
RUN python -m venv /opt/venv && /opt/venv/bin/pip install --upgrade pip
COPY pyproject.toml README.md ./
COPY hns_core ./hns_core
COPY service ./service
# A regular (non-editable) install: the venv then holds everything and is copied whole.
RUN /opt/venv/bin/pip install . \
 && /opt/venv/bin/python -c "import service.app, hns_core.dynamics"
# The compiled kernels' cache (numba), made once here by a worker's own warm-up (service/runtime.py),
# outside /src so that it is keyed by the venv's files, whose times COPY --from keeps: a worker then
# loads it instead of compiling ~40 s of CPU. numba writes where it reads its cache and the root is
# read-only at run time, so python -m service copies it into NUMBA_CACHE_DIR (HNS_NUMBA_CACHE_SEED).
RUN cd / && NUMBA_CACHE_DIR=/opt/numba-cache OPENBLAS_NUM_THREADS=1 /opt/venv/bin/python -c \
    "from service.runtime import Runtime; from service.settings import Settings; Runtime(Settings()).warm_up()"

# --- run: the venv and an unprivileged user, nothing else ----------------------------------
FROM python:3.11-slim-bookworm
# The venv's compiled extensions need libgomp.so.1 at run time too (pin).
RUN apt-get update \
 && apt-get install -y --no-install-recommends libgomp1 \
 && rm -rf /var/lib/apt/lists/*
# A fixed numeric UID/GID, and USER by number: Kubernetes' runAsNonRoot can only verify a numeric user.
# Not --system: that range ends at 999, and useradd warns about 10001.
RUN groupadd --gid 10001 hns \
 && useradd --uid 10001 --gid hns --no-create-home --home-dir /nonexistent --shell /usr/sbin/nologin hns
COPY --from=build /opt/venv /opt/venv
COPY --from=build /opt/numba-cache /opt/numba-cache
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    HNS_HOST=0.0.0.0 \
    HNS_PORT=8000 \
    HNS_WORKERS=2 \
    HNS_GRACEFUL_SHUTDOWN_SECONDS=60 \
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    HNS_NUMBA_CACHE_SEED=/opt/numba-cache
USER 10001:10001
WORKDIR /tmp
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/livez' % os.environ.get('HNS_PORT', '8000'), timeout=4)"]
CMD ["python", "-m", "service"]
