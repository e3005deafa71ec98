#!/usr/bin/env bash
# Idempotent set-up on Debian: system packages, a virtual environment in
# .venv, pimech with its extras. Sourced by run.sh/test.sh and run by
# docker/Dockerfile, so the tested path is the container's path.
#
# Environment: PYTHON (interpreter), PIMECH_VENV (default .venv),
# PIMECH_EXTRAS, PIMECH_EDITABLE=0 (a plain install, for images),
# PIMECH_OPEN3D=open3d-cpu (Open3D's CPU-only wheel: the same module, a
# third of the size), PIMECH_PROJECT=0 (with open3d-cpu: the requirements
# only, pimech installed later, as the image's own layer),
# PIMECH_WITH_REDIS/BROWSER/CONTAINER=1 (test tools).
# pip itself honours PIP_CERT (a CA bundle) and PIP_INDEX_URL.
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
# The container test (scripts/container.sh): Podman with runc, and debootstrap
# for a local Debian base image where no registry can be reached.
if [ "${PIMECH_WITH_CONTAINER:-0}" = 1 ] && ! docker info >/dev/null 2>&1; then
    system_packages+=(podman runc debootstrap)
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
extras="${PIMECH_EXTRAS:-service,arrow,client,dask,experiments,dev}"
open3d="${PIMECH_OPEN3D:-open3d}"
# The stamp names the Open3D distribution installed: another one asked for reinstalls.
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] || [ "$(cat "$stamp")" != "$open3d" ]; then
    # pip compiles each installed module to bytecode one after another (28 of a fresh venv's 71 s
    # here); they are compiled once everything is installed, on every core, instead.
    pip=("$venv/bin/python" -m pip install -q --no-compile)
    "${pip[@]}" --upgrade pip
    editable=(-e)
    [ "${PIMECH_EDITABLE:-1}" = 1 ] || editable=()
    # open3d and open3d-cpu both write the package open3d/: never both. Removing the other one
    # removes files they share, so the one asked for is then installed afresh.
    other=open3d-cpu
    [ "$open3d" = open3d ] || other=open3d
    fresh=()
    if "$venv/bin/python" -m pip show "$other" >/dev/null 2>&1; then
        "$venv/bin/python" -m pip uninstall -q -y "$other"
        fresh=(--force-reinstall --no-deps "$open3d")
    fi
    if [ "$open3d" = open3d ]; then
        [ "${PIMECH_PROJECT:-1}" = 1 ] || { echo "bootstrap: PIMECH_PROJECT=0 needs PIMECH_OPEN3D=open3d-cpu" >&2; exit 2; }
        "${pip[@]}" "${editable[@]}" ".[$extras]"
        [ "${#fresh[@]}" = 0 ] || "${pip[@]}" "${fresh[@]}"
    else
        # Another wheel of the same module: the project's requirements with
        # open3d replaced; that wheel without the requirements it declares for
        # Jupyter notebooks (ipywidgets, nbformat: Open3D's notebook viewer,
        # which pimech never imports); then pimech without re-resolving.
        mapfile -t requirements < <("$venv/bin/python" - "$extras" "$open3d" <<'PY'
import re, sys, tomllib
project = tomllib.load(open("pyproject.toml", "rb"))["project"]
extras, wheel = sys.argv[1].split(","), sys.argv[2]
for requirement in project["dependencies"] + [r for e in extras for r in project["optional-dependencies"][e]]:
    print(re.sub(r"^open3d(?=[<>=!~ ;]|$)", wheel, requirement))
PY
        )
        wheel=() others=()
        for requirement in "${requirements[@]}"; do
            case "$requirement" in "$open3d"*) wheel+=("$requirement") ;; *) others+=("$requirement") ;; esac
        done
        "${pip[@]}" --no-deps ${fresh[@]:+--force-reinstall} "${wheel[@]}"
        mapfile -t -O "${#others[@]}" others < <("$venv/bin/python" - "$open3d" <<'PY'
import sys
from importlib.metadata import requires
from pip._vendor.packaging.requirements import Requirement
for requirement in map(Requirement, requires(sys.argv[1]) or []):
    if requirement.name not in {"ipywidgets", "nbformat"} and (
            requirement.marker is None or requirement.marker.evaluate({"extra": ""})):
        print(requirement)
PY
        )
        "${pip[@]}" "${others[@]}"
        [ "${PIMECH_PROJECT:-1}" = 0 ] || "${pip[@]}" --no-deps "${editable[@]}" .
    fi
    # As pip's own step, a file that does not compile is left to fail where it is imported.
    "$venv/bin/python" -m compileall -q -j 0 \
        "$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')" >/dev/null 2>&1 || true
    echo "$open3d" > "$stamp"
fi
# numba compiles pimech's kernels once per install (tens of seconds), into its
# cache: here, not in the first service start or the first large conversion. A no-op when cached.
[ "${PIMECH_PROJECT:-1}" = 0 ] || "$venv/bin/python" -c "from pimech import poseio; poseio.load_kernels()" 2>/dev/null \
    || echo "bootstrap: numba's kernels not compiled now (they compile on first use)" >&2
case "$venv" in /*) ;; *) venv="$PWD/$venv" ;; esac
export PATH="$venv/bin:$PATH"
