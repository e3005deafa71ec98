# pimech service: one uvicorn process per container; scale with replicas.
# Build from the repository root:  docker build -f docker/Dockerfile -t pimech .
FROM python:3.11-slim-bookworm

ENV DEBIAN_FRONTEND=noninteractive PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    PIMECH_VENV=/opt/pimech/.venv PIMECH_EXTRAS=service PYTHON=python3.11
WORKDIR /opt/pimech
COPY pyproject.toml README.md ./
COPY pimech ./pimech
COPY service ./service
COPY scripts ./scripts
COPY examples ./examples
# The very same set-up the README's commands run (system packages, venv, pip).
RUN bash scripts/bootstrap.sh && rm -rf /var/lib/apt/lists/* /root/.cache \
    && useradd --system --uid 10001 --home-dir /var/lib/pimech --create-home pimech

USER pimech
ENV PATH=/opt/pimech/.venv/bin:$PATH PIMECH_HOST=0.0.0.0 PIMECH_PORT=8000 \
    PIMECH_CACHE=sqlite:////var/lib/pimech/cache.sqlite3
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=3s --start-period=60s --retries=3 \
    CMD python -c "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=2).status != 200)"
CMD ["pimech", "serve"]
