#!/usr/bin/env bash
# Set everything up (first run), then lint, type-check and run the test suite.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
PIMECH_WITH_REDIS=1 PIMECH_WITH_BROWSER=1 PIMECH_WITH_CONTAINER=1 source scripts/bootstrap.sh

# The Redis tests talk to a real server on 127.0.0.1:6379; start one if none answers.
if ! redis-cli -h 127.0.0.1 -p 6379 ping >/dev/null 2>&1; then
    redis-server --daemonize yes --bind 127.0.0.1 --port 6379 --save "" --appendonly no \
        --dir /tmp --logfile /tmp/pimech-redis.log
    for _ in $(seq 50); do redis-cli -h 127.0.0.1 -p 6379 ping >/dev/null 2>&1 && break; sleep 0.1; done
fi

ruff check pimech service tests benchmarks scripts experiments
# The project's own modules compiled once, on every core: where PYTHONDONTWRITEBYTECODE is set (as
# on this machine) no process caches them, and each of the suite's hundreds of interpreters would
# compile them from source again (0.25 s of CPU each to import the service and the CLI).
python -m compileall -q -j 0 pimech service tests benchmarks experiments >/dev/null
mypy
# The slowest 20 tests are listed at the end. The fast lane: bash scripts/test.sh -m "not slow".
python -m pytest -n "${PIMECH_TEST_WORKERS:-2}" --dist worksteal -q --durations=20 "$@"
# The memory bounds (pytest-memray's limit_memory) count allocations only in a run memray tracks;
# the rest of the suite runs untracked (tests/conftest.py skips them there). Exit 5: none selected.
# Its -m comes last, so it wins over one given to the script: the fast lane bounds memory too.
python -m pytest -n "${PIMECH_TEST_WORKERS:-2}" -q --memray --hide-memray-summary "$@" -m limit_memory || [ $? = 5 ]
