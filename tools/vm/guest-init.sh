#!/bin/sh
# PID 1 in the VM, from the host's read-only root: mount what a test needs, run the command
# the host left in the out directory, store its exit status there, power off.
export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root PYTHONDONTWRITEBYTECODE=1
mount -t proc proc /proc; mount -t sysfs sys /sys; mount -t tmpfs tmpfs /run; mkdir -p /dev/shm; mount -t tmpfs tmpfs /dev/shm 2>/dev/null
mkdir -p /run/tmp; export TMPDIR=/run/tmp
arg() { sed -n "s/.*$1=\([^ ]*\).*/\1/p" /proc/cmdline; }
OUT=$(arg vm_out); KROOT=$(arg vm_kroot)
mount --bind "$KROOT/lib/modules" /lib/modules
modprobe 9pnet_virtio; mount -t 9p -o trans=virtio,version=9p2000.L,rw,msize=512000 out "$OUT"
ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo  # DDS discovery (no NIC: -nic none)
cd "$(cat "$OUT/cwd")" 2>/dev/null || cd /
sh "$OUT/cmd.sh" < /dev/null > "$OUT/log" 2>&1
echo $? > "$OUT/rc"
cd /; sync; umount "$OUT"
/bin/busybox poweroff -f 2>/dev/null || echo o > /proc/sysrq-trigger
while :; do sleep 1; done
