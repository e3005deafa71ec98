#!/usr/bin/env bash
# Build, run and test pimech's container image with Docker or Podman.
#
#   scripts/container.sh build [--base IMAGE] [--mirror URL] [--ca-bundle FILE | --no-ca-bundle] [--tag TAG]
#   scripts/container.sh run   [--port PORT] [--cache URL] [--tag TAG]
#   scripts/container.sh test  [--no-build] [--tag TAG]
#
# The engine: Docker when its daemon answers, else Podman (PIMECH_ENGINE=docker|podman
# to choose). Where the default base image cannot be pulled (no registry), a Debian
# bookworm base is made locally with debootstrap from a Debian archive: --mirror URL,
# else PIMECH_DEBIAN_MIRROR, else the one this machine's apt uses. Builds and runs use
# the host's network.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

DEFAULT_BASE="python:3.11-slim-bookworm"
LOCAL_BASE="localhost/debian:bookworm-minbase"
MIRROR="${PIMECH_DEBIAN_MIRROR:-}"
HOST_CA=/etc/ssl/certs/ca-certificates.crt
CA_IN_BUILD=/run/secrets/pip_cert
tag="localhost/pimech:latest"

die() { echo "container.sh: $*" >&2; exit 2; }
say() { echo "container.sh: $*" >&2; }

engine="${PIMECH_ENGINE:-}"
if [ -z "$engine" ]; then
    if command -v docker >/dev/null 2>&1 && docker info >/dev/null 2>&1; then
        engine=docker
    elif command -v podman >/dev/null 2>&1; then
        engine=podman
    else
        die "neither a Docker daemon nor Podman is available (apt-get install podman runc debootstrap)"
    fi
fi
ce=("$engine")
if [ "$engine" = podman ]; then
    # Two settings some hosts (nested or rootless sandboxes) need and that are
    # harmless elsewhere: runc as the runtime, and no default ulimits to set.
    : "${CONTAINERS_CONF:=$PWD/docker/containers.conf}"
    export CONTAINERS_CONF
    ce+=(--runtime runc)
fi

have_image() { "${ce[@]}" image inspect "$1" >/dev/null 2>&1; }

# The Debian archive this machine's apt uses: the first URI of its deb822 sources, else of
# its one-line ones, that is not the security archive (empty where it has none).
apt_mirror() {
    {
        sed -n 's/^URIs:[[:space:]]*//p' /etc/apt/sources.list.d/*.sources 2>/dev/null || true
        sed -E -n 's/^deb[[:space:]]+(\[[^]]*\][[:space:]]+)?([^[:space:]]+).*/\2/p' \
            /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null || true
    } | tr ' ' '\n' | grep -E '^(https?|file)://' | grep -v -- '-security' | head -n1 || true
}

# The base: the one asked for if it is here or can be pulled; for the default
# base, else a local Debian made with debootstrap.
resolve_base() {
    local base="$1"
    if have_image "$base" || "${ce[@]}" pull -q "$base" >/dev/null 2>&1; then
        echo "$base"; return
    fi
    [ "$base" = "$DEFAULT_BASE" ] || die "cannot pull the base image $base"
    if ! have_image "$LOCAL_BASE"; then
        command -v debootstrap >/dev/null 2>&1 || die "$base cannot be pulled and debootstrap is not installed"
        [ -n "$MIRROR" ] || MIRROR="$(apt_mirror)"
        [ -n "$MIRROR" ] || die "$base cannot be pulled and no Debian archive is known: give --mirror URL"
        say "$base cannot be pulled; making $LOCAL_BASE with debootstrap from $MIRROR"
        local rootfs
        rootfs="$(mktemp -d)"
        debootstrap --variant=minbase bookworm "$rootfs" "$MIRROR" >"$rootfs.log" 2>&1 \
            || { tail -5 "$rootfs.log" >&2; rm -rf "$rootfs" "$rootfs.log"; die "debootstrap failed"; }
        # What a base image does not need: package lists and archives (apt
        # fetches fresh ones), documentation and message translations.
        rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/cache/apt/*.bin "$rootfs"/var/lib/apt/lists/* \
            "$rootfs"/usr/share/doc/* "$rootfs"/usr/share/man/* "$rootfs"/usr/share/info/* "$rootfs"/usr/share/locale/*
        tar -C "$rootfs" -c . | "${ce[@]}" import -q - "$LOCAL_BASE" >/dev/null
        rm -rf "$rootfs" "$rootfs.log"
    fi
    echo "$LOCAL_BASE"
}

# The host's CA bundle differs from certifi's where a network re-signs TLS
# with its own CA: pass it to pip inside the build (mounted, never copied in).
default_ca_bundle() {
    [ -r "$HOST_CA" ] || return 0
    local certifi
    certifi="$(python3 -c 'import pip._vendor.certifi as c; print(c.where())' 2>/dev/null || true)"
    if [ -z "$certifi" ] || ! cmp -s "$HOST_CA" "$certifi"; then echo "$HOST_CA"; fi
}

# A digest of files (.dockerignore lets in the same ones): the requirements' layer is rebuilt when
# pyproject.toml or bootstrap.sh change, pimech's own layer when anything does.
digest_of() {
    find "$@" -type f -not -path '*/__pycache__/*' -print0 | sort -z | xargs -0 sha256sum | sha256sum | cut -c1-16
}
source_digest() { digest_of pyproject.toml README.md pimech service scripts/bootstrap.sh docker/prune.py; }
requirements_digest() { digest_of pyproject.toml scripts/bootstrap.sh; }

cmd_build() {
    local base="$DEFAULT_BASE" ca="auto"
    while [ $# -gt 0 ]; do
        case "$1" in
            --base) base="${2:?--base needs an image}"; shift 2 ;;
            --mirror) MIRROR="${2:?--mirror needs a URL}"; shift 2 ;;
            --ca-bundle) ca="${2:?--ca-bundle needs a file}"; shift 2 ;;
            --no-ca-bundle) ca=""; shift ;;
            --tag) tag="${2:?--tag needs a name}"; shift 2 ;;
            *) die "build: unknown option $1" ;;
        esac
    done
    [ "$ca" = auto ] && ca="$(default_ca_bundle)"
    [ -z "$ca" ] || [ -r "$ca" ] || die "--ca-bundle $ca: no such readable file"
    base="$(resolve_base "$base")"
    local args=(build --network host -f docker/Dockerfile -t "$tag" --build-arg "BASE=$base"
                --build-arg "REQUIREMENTS_DIGEST=$(requirements_digest)" --build-arg "SOURCE_DIGEST=$(source_digest)")
    # A build secret: mounted for the one step that runs pip, in no layer.
    [ -z "$ca" ] || args+=(--secret "id=pip_cert,src=$(readlink -f "$ca")" --build-arg "PIP_CERT=$CA_IN_BUILD")
    # HEALTHCHECK exists only in Docker-format images (OCI drops it).
    [ "$engine" = podman ] && args+=(--format docker)
    say "building $tag on $base with $engine${ca:+ (pip trusts $ca)}"
    local start=$SECONDS previous
    previous="$("${ce[@]}" image inspect --format '{{.Id}}' "$tag" 2>/dev/null || true)"
    "${ce[@]}" "${args[@]}" .
    # The image this build replaced, unless something still uses it.
    if [ -n "$previous" ] && [ "$previous" != "$("${ce[@]}" image inspect --format '{{.Id}}' "$tag")" ]; then
        "${ce[@]}" rmi "$previous" >/dev/null 2>&1 || true
    fi
    # The build stage's images of earlier sources (1.8 GB each): the newest is the cache, the rest go.
    "${ce[@]}" images --filter label=io.pimech.stage=build --format '{{.ID}}' | tail -n +2 \
        | xargs -r "${ce[@]}" rmi >/dev/null 2>&1 || true
    local size
    size="$("${ce[@]}" image inspect --format '{{.Size}}' "$tag")"
    say "built $tag in $((SECONDS - start)) s: $((size / 1000000)) MB"
}

# One replica in the background; the host's network, PIMECH_PORT as the port.
start_replica() {
    local name="$1" port="$2" cache="$3"
    "${ce[@]}" rm -f "$name" >/dev/null 2>&1 || true
    # Podman without systemd cannot schedule the periodic probe and says so; the
    # test runs the image's HEALTHCHECK itself (wait_healthy).
    "${ce[@]}" run -d --name "$name" --network host -e "PIMECH_PORT=$port" -e "PIMECH_CACHE=$cache" \
        -e PIMECH_WORKERS=1 "$tag" 2> >(grep -v 'systemd connection' >&2) >/dev/null
}

cmd_run() {
    local port=8000 cache=""
    while [ $# -gt 0 ]; do
        case "$1" in
            --port) port="${2:?--port needs a number}"; shift 2 ;;
            --cache) cache="${2:?--cache needs a URL}"; shift 2 ;;
            --tag) tag="${2:?--tag needs a name}"; shift 2 ;;
            *) die "run: unknown option $1" ;;
        esac
    done
    have_image "$tag" || die "no image $tag: run scripts/container.sh build first"
    local env=(-e "PIMECH_PORT=$port")
    [ -z "$cache" ] || env+=(-e "PIMECH_CACHE=$cache")
    say "serving http://127.0.0.1:$port (SQLite cache in the volume pimech-cache unless --cache)"
    exec "${ce[@]}" run --rm --name "pimech-$port" --network host -v pimech-cache:/var/lib/pimech "${env[@]}" "$tag"
}

# Wait until the image's own HEALTHCHECK passes (run on demand: Podman has no
# timer without systemd, and Docker's first probe waits for its interval).
wait_healthy() {
    local name="$1" deadline=$((SECONDS + 180))
    while [ $SECONDS -lt $deadline ]; do
        if [ "$("${ce[@]}" inspect --format '{{.State.Running}}' "$name")" != true ]; then
            "${ce[@]}" logs "$name" 2>&1 | tail -20 >&2
            die "test: $name exited before it was healthy"
        fi
        if [ "$engine" = podman ]; then
            "${ce[@]}" healthcheck run "$name" >/dev/null 2>&1 && return 0
        else
            [ "$("${ce[@]}" inspect --format '{{.State.Health.Status}}' "$name")" = healthy ] && return 0
        fi
        sleep 1
    done
    "${ce[@]}" logs "$name" 2>&1 | tail -20 >&2
    die "test: $name not healthy after 180 s"
}

upload_status() {
    curl -s -o /dev/null -w '%{http_code}' -F "file=@examples/obj_000001.ply" "http://127.0.0.1:$1/v1/objects"
}

cleanup_test() {
    "${ce[@]}" rm -f "$@" >/dev/null 2>&1 || true
    redis-cli -h 127.0.0.1 -p 6379 -n 13 flushdb >/dev/null 2>&1 || true
}

cmd_test() {
    local build=1
    while [ $# -gt 0 ]; do
        case "$1" in
            --no-build) build=0; shift ;;
            --tag) tag="${2:?--tag needs a name}"; shift 2 ;;
            *) die "test: unknown option $1" ;;
        esac
    done
    command -v redis-cli >/dev/null 2>&1 || die "test: redis-cli is needed (apt-get install redis-tools)"
    redis-cli -h 127.0.0.1 -p 6379 ping >/dev/null 2>&1 || die "test: no Redis answers on 127.0.0.1:6379"
    if [ "$build" = 1 ] || ! have_image "$tag"; then cmd_build --tag "$tag"; fi
    local cache="redis://127.0.0.1:6379/13" a=pimech-test-a b=pimech-test-b port_a=18431 port_b=18432
    redis-cli -h 127.0.0.1 -p 6379 -n 13 flushdb >/dev/null
    trap 'cleanup_test pimech-test-a pimech-test-b' EXIT
    local start=$SECONDS
    start_replica "$a" "$port_a" "$cache"
    start_replica "$b" "$port_b" "$cache"
    wait_healthy "$a"
    wait_healthy "$b"
    say "two replicas healthy on ports $port_a and $port_b in $((SECONDS - start)) s (health check probes PIMECH_PORT)"

    local first second
    first="$(upload_status "$port_a")"
    second="$(upload_status "$port_b")"
    [ "$first" = 201 ] || die "test: upload to replica A answered $first, not 201"
    [ "$second" = 200 ] || die "test: the same upload to replica B answered $second, not 200 (shared cache)"
    say "upload: 201 on A, 200 from the shared Redis cache on B"
    # The image keeps Plotly's bundle alone (docker/prune.py): the report page still draws.
    local bundle
    bundle="$(curl -s -o /dev/null -w '%{http_code} %{size_download}' "http://127.0.0.1:$port_a/static/plotly.min.js")"
    [ "${bundle% *}" = 200 ] && [ "${bundle#* }" -gt 1000000 ] \
        || die "test: Plotly's bundle answered '$bundle', not 200 and its megabytes"
    say "the report page's Plotly bundle is served (${bundle#* } bytes)"

    local uid
    for name in "$a" "$b"; do
        uid="$("${ce[@]}" exec "$name" sh -c 'awk "/^Uid:/ {print \$2}" /proc/1/status')"
        [ -n "$uid" ] && [ "$uid" != 0 ] || die "test: $name runs as uid '$uid'"
    done
    say "the server runs as uid $uid, not root"
    "${ce[@]}" exec "$a" sh -c 'test ! -e /run/secrets/pip_cert && test ! -d /tmp/pimech-build && test ! -d /var/lib/apt/lists/partial' \
        || die "test: the image keeps build leftovers (a CA bundle, sources or package lists)"
    say "no CA bundle, sources or package lists in the image"

    local t0 code
    t0=$(date +%s.%N)
    "${ce[@]}" stop -t 10 "$a" 2> >(grep -v "systemd connection" >&2) >/dev/null
    local stopped
    stopped="$(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$t0" "$(date +%s.%N)")"
    code="$("${ce[@]}" inspect --format '{{.State.ExitCode}}' "$a")"
    [ "$code" = 0 ] || die "test: replica A exited with $code on SIGTERM (137: killed after the 10 s grace)"
    say "SIGTERM: replica A stopped cleanly in $stopped s"
    say "test passed"
}

case "${1:-}" in
    build) shift; cmd_build "$@" ;;
    run) shift; cmd_run "$@" ;;
    test) shift; cmd_test "$@" ;;
    *) die "usage: scripts/container.sh build|run|test [options]" ;;
esac
