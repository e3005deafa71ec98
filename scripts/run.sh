#!/usr/bin/env bash
# Set everything up (first run), then run the service on the embedded SQLite
# cache the CLI uses too (~/.cache/pimech/reports.sqlite3; PIMECH_CACHE=redis://...
# to share one between machines).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/bootstrap.sh
exec pimech serve --host "${PIMECH_HOST:-127.0.0.1}" --port "${PIMECH_PORT:-8000}" "$@"
