#!/usr/bin/env bash
# A minimal Debian (bookworm) with python3, from Debian's packages, imported as a podman image.
# No registry base image is pulled. Idempotent: an existing image is kept.
set -euo pipefail
IMAGE="${RAILOBS_BASE_IMAGE:-localhost/railobs-base:bookworm}"
if podman image exists "$IMAGE"; then
    echo "$IMAGE exists"
    exit 0
fi
root="$(mktemp -d "${TMPDIR:-/var/tmp}/railobs-base.XXXXXX")"
trap 'rm -rf "$root"' EXIT
debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates,passwd \
    bookworm "$root" http://deb.debian.org/debian >/dev/null
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
tar -C "$root" -c . | podman import --change 'CMD ["/bin/bash"]' - "$IMAGE" >/dev/null
echo "$IMAGE built"
