# One image for every SwarmPath service; docker-compose.yml picks the command.
#   BASE:   any image with Python 3.11 and its venv module (labs: python:3.11-slim from the registry; where no
#           registry is reachable, `make image` makes swarmpath-base:bookworm from Debian's packages)
#   EXTRAS: ros2 for the ROS 2 bridge's image (docker-compose.yml's ros2 service)
# Python packages come from the package registry, or, when `make image` put wheels in docker/wheels (a machine
# whose pip needs its own settings to reach one), from those alone: nothing of the host's pip is copied in.
ARG BASE=python:3.11-slim
FROM ${BASE}
ARG EXTRAS=""
RUN python3 -m venv /opt/swarmpath
ENV PATH=/opt/swarmpath/bin:$PATH PYTHONUNBUFFERED=1
WORKDIR /app
COPY pyproject.toml README.md ./
COPY shared shared
COPY services services
COPY swarmpath swarmpath
COPY scenarios scenarios
RUN --mount=type=bind,source=docker/wheels,target=/wheels \
    if ls /wheels/*.whl >/dev/null 2>&1; then set -- --no-index --find-links /wheels; else set --; fi; \
    pip install --no-cache-dir --disable-pip-version-check "$@" ".${EXTRAS:+[$EXTRAS]}"
