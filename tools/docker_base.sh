#!/bin/sh
# Build a local Debian bookworm base image with Python 3.11 and venv, without an image registry:
#   debootstrap --variant=minbase --include=python3,python3-venv bookworm DIR
#   tar -C DIR -c . | docker import - NAME
# Usage: tools/docker_base.sh [NAME]          (default hilrig-base:bookworm)
# An image of that name that already exists is kept (remove it to rebuild).
# Needs root, debootstrap (apt-get install debootstrap) and a running Docker engine.
set -eu
name="${1:-hilrig-base:bookworm}"
if docker image inspect "$name" >/dev/null 2>&1; then
    echo "docker_base: $name exists, kept"
    exit 0
fi
command -v debootstrap >/dev/null || { echo "docker_base: debootstrap missing (apt-get install debootstrap)" >&2; exit 2; }
dir="$(mktemp -d "${TMPDIR:-/tmp}/hilrig-base.XXXXXX")"
trap 'rm -rf "$dir"' EXIT
debootstrap --variant=minbase --include=python3,python3-venv bookworm "$dir" >"$dir.log" 2>&1 \
    || { tail -20 "$dir.log" >&2; rm -f "$dir.log"; exit 1; }
rm -f "$dir.log"
rm -rf "$dir/var/cache/apt/archives/"*.deb "$dir/var/lib/apt/lists/"*
tar -C "$dir" -c . | docker import --change 'ENV LANG=C.UTF-8' - "$name" >/dev/null
echo "docker_base: built $name ($("$dir/usr/bin/python3" --version 2>/dev/null || echo python3))"
