#!/bin/sh
# Usage: tools/vm/run-in-vm.sh 'shell command'
# Runs the command as root in a stock Debian kernel (which has vcan) booted under QEMU over this
# machine's / (read-only, 9p), with no network device, in the current directory; prints its output
# and exits with its status (125: the VM reported none). The kernel comes from ensure-kernel.sh.
# Software emulation (TCG): this host's /dev/kvm cannot run a stock kernel.
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
KROOT=$("$HERE/ensure-kernel.sh")
KVER=$(ls "$KROOT/lib/modules" | sort -V | tail -1)
INITRD="$KROOT/initramfs-$KVER.gz"
[ -f "$INITRD" ] || "$HERE/mkinitramfs.sh" "$KVER" "$INITRD" "$KROOT"
[ -d /lib/modules ] || mkdir -p /lib/modules   # bind-mount target inside the guest
OUT=$(mktemp -d "${TMPDIR:-/tmp}/hil-vm.XXXXXX")
trap 'rm -rf "$OUT"' EXIT
printf '%s\n' "$*" > "$OUT/cmd.sh"
pwd > "$OUT/cwd"
timeout "${VM_TIMEOUT:-900}" qemu-system-x86_64 -accel tcg,thread=multi -M pc -cpu max -smp "${VM_CPUS:-2}" \
  -m "${VM_MEM:-1536M}" -nographic -nodefaults -no-user-config -serial stdio -nic none -no-reboot \
  -kernel "$KROOT/boot/vmlinuz-$KVER" -initrd "$INITRD" \
  -virtfs local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap \
  -virtfs local,path="$OUT",mount_tag=out,security_model=none \
  -append "console=ttyS0 quiet loglevel=3 panic=-1 rdinit=/init vm_init=$HERE/guest-init.sh vm_out=$OUT vm_kroot=$KROOT" \
  < /dev/null > "$OUT/console" 2>&1 || true
cat "$OUT/log" 2>/dev/null || { echo "[vm] no output; console:"; tail -20 "$OUT/console"; }
exit "$(cat "$OUT/rc" 2>/dev/null || echo 125)"
