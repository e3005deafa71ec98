#!/usr/bin/env bash
# Set everything up (first run), then analyse the sample model the repository
# ships (until the HTTP service lands, this is the main job).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/bootstrap.sh
exec pimech analyze "${1:-examples/obj_000001.ply}" --json
