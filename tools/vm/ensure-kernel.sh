#!/bin/sh
# Make a Debian kernel with vcan available for tools/vm/run-in-vm.sh (idempotent; needs root for apt).
# Installs qemu-system-x86, busybox-static, kmod and cpio if missing, and unpacks the current
# linux-image-amd64 kernel package into $VM_KROOT (default .cache/vm-kernel of the project)
# without running its install scripts (no initramfs build, no systemd/udev upgrade on the host).
# --check: install nothing; exit 0 if all is there, 1 if not.
set -eu
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
KROOT=${VM_KROOT:-$ROOT/.cache/vm-kernel}
if [ "${1:-}" = "--check" ]; then
  command -v qemu-system-x86_64 >/dev/null 2>&1 && [ -x /bin/busybox ] && command -v modinfo >/dev/null 2>&1 \
    && command -v cpio >/dev/null 2>&1 && ls "$KROOT"/boot/vmlinuz-* >/dev/null 2>&1 && exit 0
  exit 1
fi
need=""
command -v qemu-system-x86_64 >/dev/null 2>&1 || need="$need qemu-system-x86"
[ -x /bin/busybox ] && /bin/busybox --list 2>/dev/null | grep -qx switch_root || need="$need busybox-static"
command -v modinfo >/dev/null 2>&1 || need="$need kmod"
command -v cpio >/dev/null 2>&1 || need="$need cpio"
if [ -n "$need" ]; then
  echo "[vm] installing:$need" >&2
  apt-get update -qq >&2
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $need >&2
fi
if ! ls "$KROOT"/boot/vmlinuz-* >/dev/null 2>&1; then
  pkg=$(apt-cache depends linux-image-amd64 | awk '/Depends: linux-image-/{print $2; exit}')
  [ -n "$pkg" ] || { apt-get update -qq >&2; pkg=$(apt-cache depends linux-image-amd64 | awk '/Depends: linux-image-/{print $2; exit}'); }
  echo "[vm] unpacking kernel package $pkg into $KROOT" >&2
  tmp=$(mktemp -d)
  (cd "$tmp" && apt-get download "$pkg" >&2)
  mkdir -p "$KROOT"
  dpkg-deb -x "$tmp"/linux-image-*.deb "$KROOT"
  rm -rf "$tmp"
  depmod -b "$KROOT" "$(ls "$KROOT/lib/modules" | sort -V | tail -1)"
fi
echo "$KROOT"
