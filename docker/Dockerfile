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

# ---------------------------------------------------------------- build stage
# The very set-up the README's commands run (system packages, venv, pip), then
# what the service never loads is pruned; the final stage below takes the venv
# and nothing else of this one (no pip, sources, apt lists, compilers, or the
# Mesa drivers that Debian's libGL packages pull in).
FROM ${BASE} AS build
# Marks this stage's image, so that scripts/container.sh keeps only the newest (the build cache).
LABEL io.pimech.stage="build"

# PIP_CERT: a CA bundle for pip (a TLS-intercepting network's CA), mounted
# for the install step only, as the build secret pip_cert at
# /run/secrets/pip_cert (Docker BuildKit and Podman alike), or by any other
# mount the builder offers; it is never stored in the image.
ARG PIP_CERT=""
ENV DEBIAN_FRONTEND=noninteractive PYTHONDONTWRITEBYTECODE=1 PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 NUMBA_CACHE_DIR=/opt/pimech-numba

# 1. The requirements: only the service's runtime extras, Open3D's CPU-only wheel (no CUDA). This
# layer is rebuilt only when what decides them changes (REQUIREMENTS_DIGEST: pyproject.toml and
# bootstrap.sh), not with every change of pimech's sources.
ARG REQUIREMENTS_DIGEST=""
RUN --mount=type=bind,target=/mnt/pimech-src --mount=type=secret,id=pip_cert,required=false \
    set -eu; echo "requirements ${REQUIREMENTS_DIGEST:-unknown}"; \
    if [ -z "${PIP_CERT}" ]; then unset PIP_CERT; fi; \
    mkdir -p /tmp/pimech-build/scripts; \
    cp /mnt/pimech-src/pyproject.toml /mnt/pimech-src/README.md /tmp/pimech-build/; \
    cp /mnt/pimech-src/scripts/bootstrap.sh /tmp/pimech-build/scripts/; \
    PIMECH_VENV=/opt/pimech PIMECH_EXTRAS=service,arrow PIMECH_EDITABLE=0 PIMECH_OPEN3D=open3d-cpu \
        PIMECH_PROJECT=0 PYTHON=python3 bash /tmp/pimech-build/scripts/bootstrap.sh; \
    rm -rf /tmp/pimech-build

# 2. pimech itself (SOURCE_DIGEST), its numba kernels compiled into NUMBA_CACHE_DIR (a container
# starts on them, and does not compile them on its first start), then the venv pruned to what the
# service loads: docker/prune.py uninstalls what only Open3D's web viewer needs and keeps Plotly's
# bundle alone. The rest the service never loads (measured, MB): Open3D's GUI resources (42), its
# TensorFlow and PyTorch ops (35) and ML/notebook/example trees (8); pyarrow's Flight, S3, GCS
# and Azure libraries and their modules (76: pimech reads Arrow IPC and Parquet), C++
# headers, tests; every package's tests; pip and setuptools (24). libGL and libEGL (glvnd's
# dispatchers, which Open3D links) are kept apart: the final stage takes them without the Mesa
# stack (LLVM, z3, ICU, DRI drivers: 190 MB), which only a GL context would load, and pimech
# creates none.
ARG SOURCE_DIGEST=""
RUN --mount=type=bind,target=/mnt/pimech-src --mount=type=secret,id=pip_cert,required=false \
    set -eu; echo "sources ${SOURCE_DIGEST:-unknown}"; \
    if [ -z "${PIP_CERT}" ]; then unset PIP_CERT; fi; \
    mkdir -p /tmp/pimech-build; \
    cp -r /mnt/pimech-src/pyproject.toml /mnt/pimech-src/README.md /mnt/pimech-src/pimech \
        /mnt/pimech-src/service /tmp/pimech-build/; \
    /opt/pimech/bin/python -m pip install -q --no-deps /tmp/pimech-build; \
    /opt/pimech/bin/python -c "from pimech import poseio; poseio.load_kernels()"; \
    /opt/pimech/bin/python /mnt/pimech-src/docker/prune.py --extras service,arrow; \
    rm -rf /tmp/pimech-build; \
    site="$(/opt/pimech/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"; \
    cd "$site/open3d"; rm -rf resources open3d_tf_ops.so open3d_torch_ops.so _ml3d examples labextension \
        nbextension agent_skills; \
    cd "$site/pyarrow"; rm -rf include tests libarrow_flight.so* libarrow_s3.so* libarrow_gcs.so* \
        libarrow_azure.so* _flight.*.so _s3fs.*.so _gcsfs.*.so _azurefs.*.so flight.py; \
    cd /; \
    find "$site" -depth -type d -name tests -path "*/site-packages/*/tests" -prune -exec rm -rf {} +; \
    /opt/pimech/bin/python -m pip uninstall -q -y pip setuptools; \
    multiarch="$(python3 -c 'import sysconfig; print(sysconfig.get_config_var("MULTIARCH"))')"; \
    mkdir -p /opt/pimech-gl; \
    cp -aL "/usr/lib/$multiarch"/libGL.so.1 "/usr/lib/$multiarch"/libEGL.so.1 "/usr/lib/$multiarch"/libGLX.so.0 \
        "/usr/lib/$multiarch"/libGLdispatch.so.0 /opt/pimech-gl/; \
    rm -f /opt/pimech/.pimech-installed

# ---------------------------------------------------------------- final stage
FROM ${BASE}
ARG SOURCE_DIGEST=""
LABEL org.opencontainers.image.title="pimech" org.opencontainers.image.licenses="MIT" \
      io.pimech.source-digest="${SOURCE_DIGEST}"
ENV DEBIAN_FRONTEND=noninteractive PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/opt/pimech-numba LD_LIBRARY_PATH=/opt/pimech-gl

# The runtime's system packages only: Debian's Python where the base has none (the venv's
# interpreter), libusb (Open3D imports it), OpenMP, X11's client library (libGLX's), CA certificates.
RUN set -eu; \
    packages="libusb-1.0-0 libgomp1 libx11-6 ca-certificates"; \
    command -v python3 >/dev/null 2>&1 || packages="$packages python3"; \
    apt-get update -qq; \
    apt-get install -y -qq --no-install-recommends $packages >/dev/null; \
    apt-get clean; \
    rm -rf /var/lib/apt/lists/* /var/cache/debconf/*-old /var/log/apt /var/log/dpkg.log /usr/share/doc \
        /usr/share/man /usr/share/info; \
    useradd --system --uid 10001 --user-group --home-dir /var/lib/pimech --create-home pimech
COPY --from=build /opt/pimech /opt/pimech
COPY --from=build /opt/pimech-gl /opt/pimech-gl
COPY --from=build --chown=10001:10001 /opt/pimech-numba /opt/pimech-numba
# Everything pruned above was never loaded: the service, pyarrow's readers and Open3D (as pimech
# loads it) import here, without the Mesa stack, and the report page's Plotly bundle is there.
RUN /opt/pimech/bin/python -c "import pyarrow.ipc, pyarrow.parquet, pimech_service.main; \
from pimech._open3d import load_open3d; from pimech.view import plotly_js_path; \
load_open3d(); assert plotly_js_path().is_file(), plotly_js_path()"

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
