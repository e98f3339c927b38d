#!/usr/bin/env bash
# Build the gateway image with podman from Debian's packages and this checkout, and let its
# build run the gateway's self-check. `make docker-check`.
set -euo pipefail
cd "$(dirname "$0")/.."
for tool in podman debootstrap; do
    command -v "$tool" >/dev/null || {
        if [[ $(id -u) -eq 0 ]]; then
            DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
                podman debootstrap >/dev/null
        else
            echo "docker-check: needs $tool (Debian packages podman, debootstrap)" >&2
            exit 1
        fi
    }
done
started=$(date +%s)
bash docker/build-base.sh
rm -rf dist && mkdir -p dist
# Every wheel the image needs, fetched here with this machine's index settings: the build
# itself then installs offline.
.venv/bin/python -m pip wheel --quiet -c constraints.txt -w dist ./railobs ./sim ./service
podman build --isolation=chroot --format docker --network=host \
    -t localhost/railobs:latest -f docker/Containerfile .
podman image inspect localhost/railobs:latest --format '{{.Config.User}} {{.Size}}'
echo "docker-check: image built and self-checked in $(( $(date +%s) - started )) s"
