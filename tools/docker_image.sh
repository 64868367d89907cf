#!/bin/sh
# Build the rig image (Dockerfile) from this checkout, with no network inside the build:
# the project and every dependency are built or fetched as wheels on the host first
# (docker/wheels/deps, docker/wheels/hilrig), then installed into the image's venv from there.
# Usage: tools/docker_image.sh [BASE_IMAGE] [TAG]
#   BASE_IMAGE  default python:3.11-slim; hilrig-base:bookworm from tools/docker_base.sh
#   TAG         default hilrig:latest (the image docker-compose.yml runs)
# PYTHON (default: the checkout's .venv/bin/python, else python3.11) must be Python 3.11,
# the image's Python, so the compiled wheels match it.
set -eu
root="$(cd "$(dirname "$0")/.." && pwd)"
base="${1:-python:3.11-slim}"
tag="${2:-hilrig:latest}"
if [ -z "${PYTHON:-}" ]; then
    if [ -x "$root/.venv/bin/python" ]; then PYTHON="$root/.venv/bin/python"; else PYTHON=python3.11; fi
fi
wheels="$root/docker/wheels"
mkdir -p "$root/build"
rm -rf "$root/build/wheels" "$wheels/deps/"*.whl "$wheels/hilrig/"*.whl
"$PYTHON" -m pip wheel -q -w "$root/build/wheels" "$root" 2>"$root/build/pip-wheel.log" \
    || { grep -v '^WARNING: Location' "$root/build/pip-wheel.log" >&2; exit 1; }
mv "$root/build/wheels/"hilrig-*.whl "$wheels/hilrig/"
mv "$root/build/wheels/"*.whl "$wheels/deps/"
# the classic builder: an engine without BuildKit/buildx (Debian's 20.10) builds this file too
log="$root/build/docker-build.log"
old="$(docker image inspect -f '{{.Id}}' "$tag" 2>/dev/null || true)"
DOCKER_BUILDKIT=0 docker build --build-arg "BASE_IMAGE=$base" -t "$tag" "$root" >"$log" 2>&1 \
    || { tail -30 "$log" >&2; exit 1; }
# the image this tag named before is not kept (each holds its own copy of the venv)
if [ -n "$old" ] && [ "$old" != "$(docker image inspect -f '{{.Id}}' "$tag")" ]; then
    docker rmi "$old" >/dev/null 2>&1 || true
fi
echo "docker_image: built $tag from $base (log: build/docker-build.log)"
