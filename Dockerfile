# One image for every SwarmPath service; docker-compose.yml picks the command.
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY shared shared
COPY services services
COPY swarmpath swarmpath
COPY scenarios scenarios
# EXTRAS=ros2: the ROS 2 bridge's image (docker-compose.yml's ros2 service)
ARG EXTRAS=""
RUN pip install --no-cache-dir ".${EXTRAS:+[$EXTRAS]}"
