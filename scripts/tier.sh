#!/usr/bin/env bash
# Run one tier of `make test` and say how long it took.
#
#   scripts/tier.sh NAME COMMAND [ARG...]
#
# Exit status: the command's.
set -uo pipefail
name=$1
shift
started=$(date +%s)
"$@"
status=$?
echo "== tier $name: $(($(date +%s) - started)) s, $( ((status)) && echo "FAILED ($status)" || echo passed)"
exit "$status"
