#!/usr/bin/env bash
# Run a command while busy loops keep the host's cores occupied, as on a developer's machine
# that is doing other work: the way to check that a test holds whatever the host's load.
#
#   scripts/under-load.sh HOGS COMMAND [ARG...]
#
# HOGS busy loops run at normal priority (0: none) and end with the command, however it ends.
# Exit status: the command's.
set -euo pipefail
(($# >= 2)) || { echo "usage: $0 HOGS COMMAND [ARG...]" >&2; exit 2; }
hogs=$1
shift
pids=()
stop_hogs() { ((${#pids[@]})) && kill "${pids[@]}" 2>/dev/null; wait 2>/dev/null || true; }
trap stop_hogs EXIT
for ((i = 0; i < hogs; i++)); do
    (while :; do :; done) &
    pids+=($!)
done
echo "under-load.sh: $hogs busy loop(s) beside: $* (load average $(cut -d' ' -f1-3 /proc/loadavg))" >&2
status=0
"$@" || status=$?
echo "under-load.sh: done, exit $status (load average $(cut -d' ' -f1-3 /proc/loadavg))" >&2
exit "$status"
