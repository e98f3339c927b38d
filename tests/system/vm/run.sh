#!/usr/bin/env bash
# Run a command on real SocketCAN: natively where the kernel has vcan, else in the cached VM.
#
#   tests/system/vm/run.sh COMMAND [ARG...]
#
# The command runs in the current directory with the current PATH and a vcan0 that is up.
# In the VM (qemu, software emulation) the host's root file system is the guest's, under a
# throwaway tmpfs overlay, so the project and its virtual environment are there unchanged.
# Exit status: the command's. RAILOBS_VM=1 forces the VM, RAILOBS_VM=0 forbids it.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
(($#)) || { echo "usage: $0 COMMAND [ARG...]" >&2; exit 2; }

native_vcan() {
    ip link show vcan0 >/dev/null 2>&1 && return 0
    { modprobe vcan && ip link add dev vcan0 type vcan && ip link set up vcan0; } >/dev/null 2>&1
}

if [[ "${RAILOBS_VM:-auto}" != 1 ]] && native_vcan; then
    echo "vm/run.sh: this kernel has vcan: running natively" >&2
    exec "$@"
fi
if [[ "${RAILOBS_VM:-auto}" == 0 ]]; then
    echo "vm/run.sh: no vcan on this kernel and RAILOBS_VM=0" >&2
    exit 1
fi

CACHE="$("$HERE/build.sh")"
# Numba caches machine code per CPU, and compiling in the emulated guest takes ~10x longer
# (over a minute for the observers): compile here for a generic x86-64, which the guest
# runs too, so that the guest loads that from __pycache__ (through the overlay) instead.
export NUMBA_CPU_NAME=generic
python="$(dirname "$(command -v "$1")")/python"
if [[ -x "$python" ]] && "$python" -c 'import railobs' 2>/dev/null; then
    "$python" -c 'import railobs.observers.ekf_pe'
fi
SHARE="$(mktemp -d "${TMPDIR:-/var/tmp}/railobs-vm.XXXXXX")"
trap 'rm -rf "$SHARE"' EXIT
{
    echo "export PATH=$(printf %q "$PATH") HOME=$(printf %q "$HOME") LANG=C.UTF-8"
    echo "export RAILOBS_IN_VM=1 PYTHONDONTWRITEBYTECODE=1 NUMBA_CPU_NAME=generic"
    echo "cd $(printf %q "$PWD")"
    printf '%q ' "$@"
    echo
} > "$SHARE/command.sh"

echo "vm/run.sh: booting the VM (qemu, software emulation) for: $*" >&2
started=$(date +%s)
timeout --foreground "${RAILOBS_VM_TIMEOUT_S:-2400}" qemu-system-x86_64 \
    -accel tcg,thread=multi -cpu max -m 3G -smp 2 -nographic -no-reboot \
    -kernel "$CACHE/vmlinuz" -initrd "$CACHE/initrd.gz" \
    -append "console=ttyS0 quiet loglevel=3 panic=-1" \
    -virtfs local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap \
    -virtfs "local,path=$SHARE,mount_tag=out,security_model=none" \
    </dev/null || true
echo "vm/run.sh: VM done in $(( $(date +%s) - started )) s" >&2
if [[ ! -f "$SHARE/exit-code" ]]; then
    echo "vm/run.sh: the VM ended without the command's exit status" >&2
    exit 1
fi
exit "$(cat "$SHARE/exit-code")"
