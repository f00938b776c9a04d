"""Real-time scheduling of a process from the environment (no ROS: the virtual rig uses it too)."""
from __future__ import annotations


def realtime_from_environment() -> str:
    """Real-time scheduling for a 1 kHz node on a test bench, from the environment:
    ``HIL_RT_PRIORITY`` (1-99: SCHED_FIFO at that priority; unset or 0: normal) and
    ``HIL_CPUS`` (comma-separated CPU numbers to pin the process to) and ``HIL_NICE``
    (-20..19: the nice value under normal scheduling, e.g. for a stand-in of hardware
    that must keep its rate without adding real-time load to the host). Applied to the
    calling thread before rclpy starts its threads, so they inherit it. Returns what was
    applied (for the log). Raises ValueError for a bad value or a refusal by the kernel
    (no CAP_SYS_NICE / RLIMIT_RTPRIO)."""
    import os

    applied = []
    cpus = os.environ.get("HIL_CPUS", "").strip()
    if cpus:
        try:
            wanted = {int(c) for c in cpus.split(",")}
            os.sched_setaffinity(0, wanted)
        except (ValueError, OSError) as error:
            raise ValueError(f"HIL_CPUS={cpus!r}: {error}") from None
        applied.append(f"CPUs {sorted(wanted)}")
    nice = os.environ.get("HIL_NICE", "").strip()
    if nice:
        try:
            value = int(nice)
            if not -20 <= value <= 19:
                raise ValueError("must be -20..19")
            os.setpriority(os.PRIO_PROCESS, 0, value)
        except (ValueError, OSError) as error:
            raise ValueError(f"HIL_NICE={nice!r}: {error}") from None
        applied.append(f"nice {value}")
    priority = os.environ.get("HIL_RT_PRIORITY", "").strip()
    if priority and priority != "0":
        try:
            level = int(priority)
            if not 1 <= level <= 99:
                raise ValueError("must be 1-99")
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(level))
        except (ValueError, OSError) as error:
            raise ValueError(f"HIL_RT_PRIORITY={priority!r}: {error}") from None
        applied.append(f"SCHED_FIFO {level}")
    return ", ".join(applied)


def lower_thread_priority() -> str:
    """On SCHED_FIFO, the calling thread one priority level below the process's other
    threads (at least 1); normal scheduling: nothing. For a thread whose bursts may wait,
    e.g. the recorder's disk writer: closing a bag part is ~30 ms of CPU at once, and at
    the loop's own priority FIFO does not preempt it, so the controller and the bridge on
    the other core waited (measured: the bridge's 20 ms command timeout latched in 2 of 4
    14 s runs of ``./hil launch hil-virtual-espcs --realtime 50``, each 0.7-1.4 s after a
    part began). Returns what was applied."""
    import os

    if os.sched_getscheduler(0) != os.SCHED_FIFO:
        return ""
    level = max(os.sched_getparam(0).sched_priority - 1, os.sched_get_priority_min(os.SCHED_FIFO))
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(level))   # pid 0: this thread only (Linux)
    return f"SCHED_FIFO {level}"
