#!/usr/bin/env bash
# Build (once) and cache a throwaway Linux VM whose kernel has vcan, from Debian's packages.
#
#   tests/system/vm/build.sh          -> prints the cache folder
#
# The cache ($RAILOBS_VM_CACHE, default ~/.cache/railobs-vm) keeps the unpacked
# kernel, its modules and the initramfs; a second call finds them and does nothing.
# The guest runs the host's own root file system (read-only 9p, with a tmpfs
# overlay), so the host's Python, virtual environment, project and can-utils
# are the guest's too. docs/vcan.md says why and how.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
CACHE="${RAILOBS_VM_CACHE:-$HOME/.cache/railobs-vm}"
HOST_PACKAGES=(qemu-system-x86 busybox-static cpio kmod can-utils iproute2)
MODULES=(virtio_ring virtio virtio_pci_legacy_dev virtio_pci_modern_dev virtio_pci netfs fscache
         9pnet 9pnet_virtio 9p overlay can can-raw can-bcm can-dev vcan)

missing=()
for package in "${HOST_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed" \
        || missing+=("$package")
done
if ((${#missing[@]})); then
    if [[ $(id -u) -ne 0 ]]; then
        echo "vm/build.sh: needs Debian packages ${missing[*]} (run as root, or apt-get install them)" >&2
        exit 1
    fi
    echo "vm/build.sh: installing ${missing[*]}" >&2
    apt-get update -qq >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" \
        > "${TMPDIR:-/tmp}/railobs-vm-apt.log" 2>&1 \
        || { cat "${TMPDIR:-/tmp}/railobs-vm-apt.log" >&2; exit 1; }
fi

if [[ -f "$CACHE/initrd.gz" && -f "$CACHE/vmlinuz" && "$CACHE/init" -nt "$HERE/init" ]]; then
    echo "$CACHE"
    exit 0
fi

mkdir -p "$CACHE"
cd "$CACHE"
# Only the one kernel linux-image-amd64 depends on: a wildcard would pull every version.
kernel_package="$(apt-cache depends linux-image-amd64 | awk '/Depends: linux-image-[0-9]/ {print $2; exit}')"
if [[ ! -d kernel ]]; then
    echo "vm/build.sh: fetching $kernel_package" >&2
    rm -f linux-image-*.deb
    apt-get download "$kernel_package" >&2
    dpkg -x linux-image-*.deb kernel.partial
    mv kernel.partial kernel
    rm -f linux-image-*.deb
fi
version="$(ls kernel/lib/modules | head -1)"
cp "kernel/boot/vmlinuz-$version" vmlinuz

rm -rf initramfs && mkdir -p initramfs/{bin,modules,proc,sys,dev,host,upper,root,out}
cp /bin/busybox initramfs/bin/busybox
for module in "${MODULES[@]}"; do
    file="$(find "kernel/lib/modules/$version" -name "$module.ko*" | head -1)"
    [[ -n "$file" ]] || { echo "vm/build.sh: kernel $version has no module $module" >&2; exit 1; }
    cp "$file" initramfs/modules/
done
printf '%s\n' "${MODULES[@]}" > initramfs/modules/order
cp "$HERE/init" initramfs/init
chmod +x initramfs/init
(cd initramfs && find . | cpio -o -H newc --quiet | gzip -1) > initrd.gz.partial
mv initrd.gz.partial initrd.gz
cp "$HERE/init" init
echo "$CACHE"
