#!/bin/sh
# A small initramfs (static busybox + the virtio/9p modules of kernel KVER under KROOT) whose
# init mounts the host's / over 9p read-only and switches to the guest script named on the
# kernel command line (vm_init=). Usage: mkinitramfs.sh KVER OUT.gz KROOT
set -eu
KVER=$1; OUT=$2; KROOT=$3
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
mkdir -p "$W/bin" "$W/dev" "$W/proc" "$W/sys" "$W/newroot" "$W/lib/modules/$KVER"
cp /bin/busybox "$W/bin/busybox"
for m in virtio virtio_ring virtio_pci_modern_dev virtio_pci_legacy_dev virtio_pci netfs fscache 9pnet 9pnet_virtio 9p; do
  f=$(modinfo -b "$KROOT" -k "$KVER" -n "$m" 2>/dev/null) || continue   # some are built in
  case "$f" in (builtin*|"") continue;; esac
  rel=${f#"$KROOT"}; mkdir -p "$W$(dirname "$rel")"; cp "$f" "$W$rel"
done
cp "$KROOT/lib/modules/$KVER"/modules.order "$KROOT/lib/modules/$KVER"/modules.builtin* "$W/lib/modules/$KVER/" 2>/dev/null || true
depmod -b "$W" "$KVER"
cat > "$W/init" <<'INIT'
#!/bin/busybox sh
B=/bin/busybox
$B mount -t proc proc /proc; $B mount -t sysfs sys /sys; $B mount -t devtmpfs dev /dev
for m in virtio_pci 9pnet_virtio 9p; do $B modprobe $m 2>/dev/null; done
$B mount -t 9p -o trans=virtio,version=9p2000.L,ro,cache=loose,msize=512000 hostroot /newroot || { echo "vm: cannot mount the host root"; $B poweroff -f; }
NEXT=$($B sed -n 's/.*vm_init=\([^ ]*\).*/\1/p' /proc/cmdline)
$B mount --move /dev /newroot/dev
$B umount /proc /sys
exec $B switch_root /newroot "$NEXT"
INIT
chmod +x "$W/init"
(cd "$W" && find . | cpio -o -H newc --quiet | gzip -1) > "$OUT"
