# Two pimech replicas sharing one Redis cache: docker compose -f docker/compose.yaml up
services:
  redis:
    image: redis:7-alpine
    command: ["redis-server", "--save", "", "--appendonly", "no"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
  pimech:
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        BASE: ${PIMECH_BASE:-python:3.11-slim-bookworm}
    environment:
      PIMECH_CACHE: redis://redis:6379/0
      PIMECH_WORKERS: "2"
      PIMECH_MAX_UPLOAD_MB: "256"
    depends_on:
      redis:
        condition: service_healthy
    stop_grace_period: 10s
    deploy:
      replicas: 2
    ports:
      - "8000-8001:8000"
