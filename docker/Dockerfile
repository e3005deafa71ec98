# pimech service: one uvicorn process per container; scale with replicas.
#
#   scripts/container.sh build          # Docker or Podman, any registry situation
#   docker build -f docker/Dockerfile -t pimech .
#   podman build --format docker --network host -f docker/Dockerfile -t pimech \
#       --build-arg BASE=localhost/debian:bookworm-minbase \
#       --secret id=pip_cert,src=/etc/ssl/certs/ca-certificates.crt --build-arg PIP_CERT=/run/secrets/pip_cert .
#
# BASE: any Debian bookworm image. The official Python slim image brings its
# own Python; on a plain Debian image scripts/bootstrap.sh installs Debian's.
ARG BASE=python:3.11-slim-bookworm
FROM ${BASE}

# PIP_CERT: a CA bundle for pip (a TLS-intercepting network's CA), mounted
# for the install step only, as the build secret pip_cert at
# /run/secrets/pip_cert (Docker BuildKit and Podman alike), or by any other
# mount the builder offers; it is never stored in the image.
ARG PIP_CERT=""
# SOURCE_DIGEST: a digest of the mounted sources (scripts/container.sh passes
# it), so that engines which do not hash bind mounts (Podman) rebuild on change.
ARG SOURCE_DIGEST=""
LABEL org.opencontainers.image.title="pimech" org.opencontainers.image.licenses="MIT" \
      io.pimech.source-digest="${SOURCE_DIGEST}"
ENV DEBIAN_FRONTEND=noninteractive PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 NUMBA_CACHE_DIR=/opt/pimech-numba

# The very set-up the README's commands run (system packages, venv, pip), on a
# copy of the sources that is deleted in the same step: the image keeps the
# installed venv and no sources, build trees, pip or apt caches. Only the
# service's runtime extras; Open3D's CPU-only wheel (no CUDA: 321 MB, not 907 MB). numba's
# compiled kernels and JSON scanner go into NUMBA_CACHE_DIR, owned by the service's user: a
# container starts on them, and does not compile them on its first start.
RUN --mount=type=bind,target=/mnt/pimech-src --mount=type=secret,id=pip_cert,required=false \
    set -eu; echo "sources ${SOURCE_DIGEST:-unknown}"; \
    if [ -z "${PIP_CERT}" ]; then unset PIP_CERT; fi; \
    mkdir -p /tmp/pimech-build/scripts; \
    cp -r /mnt/pimech-src/pyproject.toml /mnt/pimech-src/README.md /mnt/pimech-src/pimech \
        /mnt/pimech-src/service /tmp/pimech-build/; \
    cp /mnt/pimech-src/scripts/bootstrap.sh /tmp/pimech-build/scripts/; \
    PIMECH_VENV=/opt/pimech PIMECH_EXTRAS=service,arrow PIMECH_EDITABLE=0 PIMECH_OPEN3D=open3d-cpu \
        PYTHON=python3 bash /tmp/pimech-build/scripts/bootstrap.sh; \
    apt-get clean; \
    rm -rf /tmp/pimech-build /opt/pimech/.pimech-installed /root/.cache /var/lib/apt/lists/* \
        /var/cache/debconf/*-old /var/log/apt /var/log/dpkg.log /usr/share/doc /usr/share/man /usr/share/info; \
    useradd --system --uid 10001 --user-group --home-dir /var/lib/pimech --create-home pimech; \
    mkdir -p /opt/pimech-numba; chown -R pimech:pimech /opt/pimech-numba; \
    /opt/pimech/bin/python -c "import open3d, pimech, pimech_service.main"

USER pimech
WORKDIR /var/lib/pimech
# The SQLite cache lives in a volume (owned by pimech); PIMECH_CACHE=redis://...
# shares one cache between replicas instead.
VOLUME ["/var/lib/pimech"]
ENV PATH=/opt/pimech/bin:$PATH PIMECH_HOST=0.0.0.0 PIMECH_PORT=8000 \
    PIMECH_CACHE=sqlite:////var/lib/pimech/cache.sqlite3
EXPOSE 8000
# Probes PIMECH_HOST/PIMECH_PORT as `pimech serve` reads them (the same settings).
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-m", "pimech_service.healthcheck"]
STOPSIGNAL SIGTERM
CMD ["pimech", "serve"]
