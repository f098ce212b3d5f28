# One image for every SwarmPath service; docker-compose.yml picks the command.
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY shared shared
COPY services services
COPY swarmpath swarmpath
COPY scenarios scenarios
RUN pip install --no-cache-dir .
