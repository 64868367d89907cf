# One image for every service of docker-compose.yml (plant, flight-computer, rig).
#
# The project is installed into a virtual environment (/opt/hilrig) from wheels built from
# this checkout on the host (scripts/docker_image.sh puts them in build/docker-wheels/), so the
# build needs no network.  Without those wheels (a fresh clone built by `docker compose up`)
# pip installs the checkout and its dependencies from the package index instead.
#
# BASE_IMAGE: any image with Python 3.11 and its venv module: python:3.11-slim (default, for
# hosts with an image registry) or a local Debian bookworm base (scripts/docker_base.sh).
ARG BASE_IMAGE=python:3.11-slim

FROM ${BASE_IMAGE} AS install
COPY . /src
RUN python3 -m venv /opt/hilrig \
 && if ls /src/build/docker-wheels/hilrig-*.whl >/dev/null 2>&1; then \
        /opt/hilrig/bin/pip install --no-cache-dir --no-index \
            --find-links /src/build/docker-wheels hilrig; \
    else \
        /opt/hilrig/bin/pip install --no-cache-dir /src; \
    fi \
 && /opt/hilrig/bin/python -c "import plant_sim, flight_computer, bus, scripts.cli"
# numba compiles the plant once here (its cache lands in the venv), not at every node start
RUN /opt/hilrig/bin/rig simulate --scenario probe --duration 0.2 --json >/dev/null

FROM ${BASE_IMAGE}
COPY --from=install /opt/hilrig /opt/hilrig
ENV PATH=/opt/hilrig/bin:$PATH \
    LANG=C.UTF-8 \
    PYTHONUNBUFFERED=1
# rig.runs_dir is "runs" (relative): run directories land in /hilrig/runs (the compose volume)
WORKDIR /hilrig
CMD ["rig", "up", "--help"]
