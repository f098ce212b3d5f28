#!/usr/bin/env bash
# `make image`: SwarmPath's image, with or without a reachable image registry.
#   docker/build-image.sh [TAG] [EXTRAS]     (default swarmpath:latest, no extras; ros2: the ROS 2 bridge's)
# The base is BASE (default python:3.11-slim) if the engine has it or can pull it, else swarmpath-base:bookworm
# made from Debian's packages (docker/base-image.sh); the line it prints says which. Python packages are built
# into docker/wheels by this machine's pip (its own settings and certificates) and installed from there alone.
set -euo pipefail
cd "$(dirname "$0")/.."
tag="${1:-swarmpath:latest}"
extras="${2:-}"
base="${BASE:-python:3.11-slim}"
pip="${PIP:-.venv/bin/pip}"
docker="${DOCKER:-docker}"
if ! "$docker" buildx version >/dev/null 2>&1 && [ -x /usr/bin/docker ] && [ "$docker" = docker ]; then
  docker=/usr/bin/docker  # a client without buildx cannot use BuildKit; Debian's docker.io builds with the engine's
fi
if "$docker" image inspect "$base" >/dev/null 2>&1 || timeout 60 "$docker" pull -q "$base" >/dev/null 2>&1; then
  said="base $base"
else
  wanted="$base"
  base=swarmpath-base:bookworm
  "$docker" image inspect "$base" >/dev/null 2>&1 || DOCKER="$docker" docker/base-image.sh "$base" >/dev/null
  said="base $base, made from Debian's packages ($wanted cannot be pulled: no registry reachable)"
fi
rm -f docker/wheels/*.whl
"$pip" wheel --quiet --disable-pip-version-check --wheel-dir docker/wheels "setuptools>=68" wheel ".${extras:+[$extras]}" \
  2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
DOCKER_BUILDKIT=1 "$docker" build --quiet --network host --build-arg BASE="$base" --build-arg EXTRAS="$extras" \
  --tag "$tag" . >/dev/null
rm -f docker/wheels/*.whl
echo "make image: $tag on $said"
