#!/usr/bin/env python3
"""How long a SCHED_FIFO task is held off its CPU, and by whom: the kernel or the host.

    sudo python3 tools/rt_stall_probe.py [--seconds 5] [--cpu 1] [--priority 50] [--sleep-ms 0]

A FIFO loop pinned to one CPU reads the monotonic clock and lists the gaps over 2 ms,
with how far the CPU's ``steal`` in ``/proc/stat`` (the time the hypervisor of a virtual
machine gave the vCPU to others) rose across each gap. ``--sleep-ms 0`` (the default): a
busy loop. On a kernel with the fair server (Linux >= 6.12: a deadline server that runs
starved normal tasks, by default 50 ms in every 1 s on each CPU) it loses ~50 ms about
once a second, whatever its priority, with no steal: a real-time node that saturates a
CPU is stalled that long. ``--sleep-ms 1``: the loop sleeps 1 ms per turn, as a 1 kHz
node does, and so never starves the CPU; a gap with steal is the host's. Run it beside
busy processes (two ``yes``) to see either. Ends with one JSON line.
"""
from __future__ import annotations

import argparse
import json
import os
import time


def steal_ticks(cpu: int) -> int:
    """The CPU's steal so far [clock ticks]."""
    with open("/proc/stat") as f:
        for line in f:
            if line.startswith(f"cpu{cpu} "):
                return int(line.split()[8])
    raise RuntimeError(f"no cpu{cpu} in /proc/stat")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--cpu", type=int, default=1)
    parser.add_argument("--priority", type=int, default=50)
    parser.add_argument("--sleep-ms", type=float, default=0.0, help="sleep per turn (0: busy loop)")
    args = parser.parse_args()
    os.sched_setaffinity(0, {args.cpu})
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.priority))
    tick_ms = 1e3 / os.sysconf("SC_CLK_TCK")
    pause = args.sleep_ms * 1e-3
    end = time.monotonic() + args.seconds
    last, steal_last = time.monotonic(), steal_ticks(args.cpu)
    steal_start = steal_last
    gaps: list[tuple[float, float]] = []   # (gap [ms], steal across it [ms])
    while (now := time.monotonic()) < end:
        steal = steal_ticks(args.cpu)   # (~30 us a read: far below the 2 ms of a gap)
        if now - last - pause > 0.002:
            gaps.append(((now - last - pause) * 1e3, (steal - steal_last) * tick_ms))
        steal_last = steal
        if pause:
            time.sleep(pause)
        last = now
    kind = f"sleeping {args.sleep_ms:g} ms per turn" if pause else "busy loop"
    stolen = [g for g, s in gaps if s >= 2 * tick_ms]
    print(f"FIFO {args.priority} {kind} on CPU {args.cpu} for {args.seconds:g} s: {len(gaps)} gaps over 2 ms, "
          f"max {max((g for g, _ in gaps), default=0.0):.1f} ms, {sum(g for g, _ in gaps):.0f} ms in all; "
          f"{len(stolen)} of them with the host's steal; steal on the CPU {(steal_ticks(args.cpu) - steal_start) * tick_ms:.0f} ms")
    for gap, steal in gaps[:20]:
        print(f"  gap {gap:7.1f} ms   steal across it {steal:5.0f} ms")
    print(json.dumps({"gaps_over_2ms": len(gaps), "max_gap_ms": round(max((g for g, _ in gaps), default=0.0), 1),
                      "lost_ms_per_s": round(sum(g for g, _ in gaps) / args.seconds, 1),
                      "gaps_with_host_steal": len(stolen)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
