#!/usr/bin/env bash
# Idempotent set-up on Debian: system packages, a virtual environment in
# .venv, pimech with its service and dev extras. Sourced by run.sh/test.sh
# and by docker/Dockerfile, so the tested path is the container's path.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

python="${PYTHON:-python3}"
# libusb-1.0-0: without it `import open3d` fails; libgomp1: Open3D's OpenMP;
# libgl1/libegl1: loaded by Open3D's wheel at import time.
system_packages=(libusb-1.0-0 libgomp1 libgl1 libegl1 ca-certificates)
if ! "$python" -c "import venv, ensurepip" >/dev/null 2>&1; then
    system_packages+=(python3 python3-venv)  # Debian splits venv/ensurepip out of python3
fi
if [ "${PIMECH_WITH_REDIS:-0}" = 1 ] && ! command -v redis-server >/dev/null 2>&1; then
    system_packages+=(redis-server redis-tools)
fi
# The browser tests drive Debian's chromium (Playwright with executable_path:
# no browser download); a font so that pages render text.
if [ "${PIMECH_WITH_BROWSER:-0}" = 1 ]; then
    system_packages+=(chromium fonts-dejavu-core)
fi
missing=()
for pkg in "${system_packages[@]}"; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
if [ "${#missing[@]}" -gt 0 ]; then
    sudo=""
    [ "$(id -u)" = 0 ] || sudo="sudo"
    echo "bootstrap: installing ${missing[*]}" >&2
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

venv="${PIMECH_VENV:-.venv}"
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
stamp="$venv/.pimech-installed"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    "$venv/bin/python" -m pip install -q --upgrade pip
    "$venv/bin/python" -m pip install -q -e ".[${PIMECH_EXTRAS:-service,arrow,dask,experiments,dev}]"
    touch "$stamp"
fi
export PATH="$PWD/$venv/bin:$PATH"
