#!/usr/bin/env bash
# A base image for SwarmPath's Dockerfile made from Debian's own packages, for a machine that reaches no image
# registry: a minimal bookworm (Python 3.11) from this machine's apt sources, imported as IMAGE.
#   docker/base-image.sh [IMAGE]      (default swarmpath-base:bookworm; needs root, mmdebstrap and docker)
set -euo pipefail
image="${1:-swarmpath-base:bookworm}"
command -v mmdebstrap >/dev/null || { echo "docker/base-image.sh: needs mmdebstrap (apt-get install mmdebstrap)" >&2; exit 2; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
mmdebstrap --quiet --variant=minbase --include=python3,python3-venv,ca-certificates bookworm "$work/rootfs.tar"
"${DOCKER:-docker}" import --change 'ENV LANG=C.UTF-8' --change 'CMD ["python3"]' "$work/rootfs.tar" "$image" >/dev/null
echo "$image: Debian bookworm from this machine's apt sources ($("${DOCKER:-docker}" run --rm --network host "$image" python3 --version))"
