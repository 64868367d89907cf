# One image for every service of docker-compose.yml (plant, flight-computer, telemetry, rig).
#
# The project is installed into a virtual environment (/opt/hilrig) from wheels built from
# this checkout on the host (tools/docker_image.sh puts the dependencies' wheels in
# docker/wheels/deps/ and the project's in docker/wheels/hilrig/), so the build needs no
# network; the dependencies' layer stays cached while they do not change.  Without those
# wheels (a fresh clone built by `docker compose up`) pip installs the checkout and its
# dependencies from the package index instead.
#
# BASE_IMAGE: any image with Python 3.11 and its venv module: python:3.11-slim (default, for
# hosts with an image registry) or a local Debian bookworm base (tools/docker_base.sh).
ARG BASE_IMAGE=python:3.11-slim

FROM ${BASE_IMAGE} AS install
COPY docker/wheels/deps/ /wheels/
RUN python3 -m venv /opt/hilrig \
 && if ls /wheels/*.whl >/dev/null 2>&1; then \
        /opt/hilrig/bin/pip install --no-cache-dir --no-index --no-deps /wheels/*.whl; \
    fi
COPY . /src
RUN if ls /src/docker/wheels/hilrig/hilrig-*.whl >/dev/null 2>&1; then \
        /opt/hilrig/bin/pip install --no-cache-dir --no-index --find-links /wheels \
            /src/docker/wheels/hilrig/hilrig-*.whl; \
    else \
        /opt/hilrig/bin/pip install --no-cache-dir /src; \
    fi \
 && /opt/hilrig/bin/python -c "import plant_sim, flight_computer, bus.telemetry.node, scripts.cli"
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
