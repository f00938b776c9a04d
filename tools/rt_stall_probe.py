#!/usr/bin/env python3
"""How long a SCHED_FIFO task that keeps a CPU busy is held off it by the kernel.

    sudo python3 tools/rt_stall_probe.py [--seconds 5] [--cpu 1] [--priority 50]

A FIFO busy loop pinned to one CPU reads the monotonic clock and lists the gaps over
2 ms. On a kernel with the fair server (Linux >= 6.12: a deadline server that runs
starved normal tasks, by default 50 ms in every 1 s on each CPU) the loop loses ~50 ms
about once a second, whatever its priority: a real-time node that saturates a CPU is
stalled that long, which trips a 20 ms watchdog. Ends with one JSON line.
"""
from __future__ import annotations

import argparse
import json
import os
import time


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--cpu", type=int, default=1)
    parser.add_argument("--priority", type=int, default=50)
    args = parser.parse_args()
    os.sched_setaffinity(0, {args.cpu})
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.priority))
    end = time.monotonic() + args.seconds
    last = time.monotonic()
    gaps: list[float] = []
    while (now := time.monotonic()) < end:
        if now - last > 0.002:
            gaps.append((now - last) * 1e3)
        last = now
    print(f"FIFO {args.priority} busy loop on CPU {args.cpu} for {args.seconds:g} s: {len(gaps)} gaps over 2 ms, "
          f"max {max(gaps, default=0.0):.1f} ms, {sum(gaps):.0f} ms in all")
    print(json.dumps({"gaps_over_2ms": len(gaps), "max_gap_ms": round(max(gaps, default=0.0), 1),
                      "lost_ms_per_s": round(sum(gaps) / args.seconds, 1)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
