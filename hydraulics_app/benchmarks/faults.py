"""``./hil bench faults``: faults injected by hand on running nodes, and the time from
each fault to the safe state, with a CPU hog (two busy processes) beside the nodes.

The nodes run SCHED_FIFO as on a test bench (``HIL_RT_PRIORITY``; CI runs as root),
the virtual rig, a stand-in for hardware, on normal scheduling at nice -10 (``HIL_NICE``),
over DDS in the private network namespace and, for the HIL loop, python-can's
``udp_multicast`` bus. This process's own participants (the monitor, the stray) speak
UDP only (:func:`udp_participant`): with shared memory, the making of a stray's
participant now and then stopped the controller's commands to the sim for 100 ms. Scenarios (each injected ``--n`` times; the latch is reset and
the loop re-armed between injections):

- ``sim_controller_frozen``: the controller stops (SIGSTOP): the sim's command timeout
  latches the safe state (its /diagnostics at ERROR, published at once);
- ``controller_plant_frozen``: the sim stops: the controller's sensor timeout gives
  the safe command;
- ``controller_plant_killed``: the sim is killed (SIGKILL): the same (from the controller's
  answer to the last sample it got, as the sim's stamps are its plant time), and the longest pause
  in the controller's commands around the kill (``command_gap_max_ms``); a new sim is
  started after each;
- ``sim_stray_publisher``: a second node commands 24 V beside the controller: the sim
  latches when DDS matches its writer (the matched event, or the match count read at
  each command, whichever comes first: the latch comes before its first command is
  taken), refuses every command while it is there, and names it once the graph knows
  it. Its target is not a time: none of the stray's commands taken (the stamp of the
  newest command the sim took, in each of its reports, is never one of the stray's),
  every stray named. No command of it can reach the sim before the sim's reader
  matched its writer, and when that happens is DDS discovery, not the sim's rule: the
  times are for information, from the stray's first match of any command reader (the
  sim's or the monitor's, ``from_match_s``) and from its first publish
  (``from_first_publish_s``, the discovery of a new participant, 1-3 s here);
- ``bridge_commands_stop``: the controller stops: the bridge's command timeout gives
  safe frames on the bus;
- ``bridge_rig_estop``: the rig's E-stop (SIGUSR1): the bridge's first safe frame after
  the status frame that reports it;
- ``bridge_rig_frozen``: the rig stops: its heartbeat times out at the bridge;
- ``bridge_malformed_frames``: 15 RIG_STATUS frames of DLC 2, forged sensor frames (a
  400 bar pump pressure, checksum zero) and an over-long frame: all counted, the bus
  and the loop stay up, no forged value published (a window in which the loop latched a
  timing fault of its own is injected again, up to 3 times);
- ``bridge_quiet``: nothing injected, 2 s windows: the faults the loop latches by itself
  (a node starved of the CPU), by reason, and their rate per minute; how many of the
  windows with a fault saw the host take a vCPU for half a timeout or more.

For the bridge's timed scenarios and the controller's a second row, ``<scenario>_report``:
the node's /diagnostics at ERROR with the fault latched or the safe state entered (its
publish stamp), from the same moment.

Time to safe = the first safe output minus the moment the fault's rule fires (the last
good input plus the rule's timeout; for an event, the frame that reports it), all on
this machine's wall clock: the nodes' publish stamps, the kernel receive times of the
frames. Target (issue 23): p99 <= 3 control periods + 2 ms. The CAN tap's socket
drop count is read every 50 ms: an injection in whose window it lost frames is measured
again (``redone_tap_drops``), as is one of ``bridge_commands_stop`` whose bus showed a
command that the monitor never got (``redone_monitor_holes``).

Two things beside the nodes take the CPU from a SCHED_FIFO task, whatever its priority.
The kernel's fair server (Linux 6.12+) runs starved normal tasks for up to ~50 ms once a
second on a CPU that real-time tasks keep busy (``tools/rt_stall_probe.py``). And on a
virtual machine the host takes a whole vCPU at times: beside two ``yes`` a FIFO task
that sleeps 1 ms woke ~100 ms late a few times a minute in some runs, and not once in
90 s in others, each time with the vCPU's ``steal`` in ``/proc/stat`` up by ~10 ticks
(``tools/rt_stall_probe.py --sleep-ms 1``); without the busy processes, never. Watchdogs
shorter than such a hold-off latch by themselves (the nodes' own 20-50 ms: 23 faults per
minute); ``--loop-timeout 0.1`` sets every watchdog of the HIL loop above it (0 in 60 s),
as the tests do. An injection in whose window the host stole a vCPU
(:class:`HostSteal`) is measured again and counted (``redone_host_steal``; its time in
``host_stolen_max_ms``): no node can act while its CPU is not there, and a bare-metal
bench PC has no steal. The fair server's hold-offs stay in the figures.

    ./hil bench faults [--n 50] [--no-hog] [--scenarios a,b] [--loop-timeout S]
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import struct
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable

import numpy as np

from hydraulics_app.processes import NodeProcess

PERIOD_S = 1e-3
TARGET_S = 3 * PERIOD_S + 2e-3
SIM_TIMEOUT_S = 0.1          # config/sim_node.yaml's command_timeout_s (as the nodes below run)
SENSOR_TIMEOUT_S = 0.02      # the controller's sensor_timeout_s
BRIDGE_TIMEOUT_S = 0.02      # the bridge's command_timeout_s
HEARTBEAT_TIMEOUT_S = 0.05   # the bridge's heartbeat_timeout_s
RT = {"HIL_RT_PRIORITY": "50"}
# The virtual rig stands in for the rig's electronics, which on a test bench are not the
# host's load: normal scheduling, favoured among normal tasks. On SCHED_FIFO its real-time
# load beside the nodes' starved the busy processes, and the kernel's fair server then
# held the bridge off for ~50 ms about once a second.
RIG_SCHEDULING = {"HIL_RT_PRIORITY": "0", "HIL_NICE": "-10"}
MONITOR_RT_PRIORITY = 10     # the monitor's threads: below the nodes, above normal processes
SIM_STATUS, BRIDGE_STATUS = "hydraulics_sim: plant", "hydraulics_can: bridge"
CONTROLLER_STATUS = "hydraulics_ctrl: controller"


def _stamp(raw: bytes) -> float:
    """A stamped message's header stamp [s] from its CDR bytes (after the 4-byte encapsulation)."""
    sec, nanosec = struct.unpack_from("<iI", raw, 4)
    return sec + nanosec * 1e-9


@contextlib.contextmanager
def udp_participant():
    """This process's DDS participants made meanwhile speak UDP only (Fast DDS reads
    ``FASTDDS_BUILTIN_TRANSPORTS`` when ``rclpy.init`` makes one): the bench's own
    participants (the monitor, the stray) then hold no shared-memory port that a node
    under test writes into; the nodes keep their own transports."""
    before = os.environ.get("FASTDDS_BUILTIN_TRANSPORTS")
    os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    try:
        yield
    finally:
        if before is None:
            del os.environ["FASTDDS_BUILTIN_TRANSPORTS"]
        else:
            os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = before


class Monitor:
    """An rclpy node of this process on its own context and executor thread: the loop's
    /diagnostics, commands and sample stamps as they come, and a reset publisher."""

    def __init__(self, name: str = "fault_monitor", samples: bool = True) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.experimental import EventsExecutor
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Empty

        from hydraulics_hil.ros import DIAGNOSTIC_QOS, RECORD_QOS, REQUEST_QOS

        # its threads (DDS's, started with the context and node, and the executor's) on
        # SCHED_FIFO below the nodes: on normal scheduling beside two busy processes it fell
        # 9-11 s behind the command stream, and settle() could not judge (the main thread
        # goes back to its own policy below)
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(MONITOR_RT_PRIORITY))
        except OSError:
            pass   # (not permitted: it stays on normal scheduling)
        self.context = rclpy.Context()
        with udp_participant():
            rclpy.init(context=self.context)
            self.node = rclpy.create_node(name, context=self.context)
        self.diagnostics: list[tuple[float, str, int, str, dict[str, str]]] = []
        self.commands: list[tuple[float, float, float]] = []   # (stamp, enable, valve voltage)
        self.last_sample = 0.0    # newest sample stamp seen [s]
        self.sample_stamps: list[tuple[float, float]] = []   # (stamp, when this process got it) [s]
        self.samples: list[tuple[float, float]] = []   # (stamp, pump pressure) when keep_samples
        self.keep_samples = False
        self._layouts: dict[int, tuple[int, int, int, int]] = {}
        self._decoded = 0
        self.lock = threading.Lock()
        self._JointState = JointState
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, DIAGNOSTIC_QOS)
        # reliable and 5 s deep: this process may fall behind the 1 kHz streams, but it gets
        # every message in the end; a time to safe is computed once it has (after the re-arm)
        self.node.create_subscription(JointState, "/hydraulics/command", self._on_command, RECORD_QOS, raw=True)
        if samples:
            self.node.create_subscription(JointState, "/hydraulics/sensors", self._on_sample, RECORD_QOS, raw=True)
        self.reset_publisher = self.node.create_publisher(Empty, "/hydraulics/reset", REQUEST_QOS)
        self._Empty = Empty
        self.executor = EventsExecutor(context=self.context)   # (the lighter one: 2 kHz of messages)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()
        os.sched_setscheduler(0, policy, param)

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def _on_diagnostics(self, msg) -> None:
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        with self.lock:
            for s in msg.status:
                self.diagnostics.append((stamp, s.name, int.from_bytes(s.level, "little") if isinstance(s.level, bytes)
                                         else int(s.level), s.message, {kv.key: kv.value for kv in s.values}))

    def _on_command(self, raw: bytes) -> None:
        """At 1 kHz: the values are read at the byte offset the first message of this length
        showed them at (a publisher's names are fixed), checked against a full decode every
        500th message; a full decode otherwise (deserialising every message put this process
        seconds behind the stream)."""
        layout = self._layouts.get(len(raw))
        if layout is None or self._decoded % 500 == 0:
            from rclpy.serialization import deserialize_message

            msg = deserialize_message(raw, self._JointState)
            names = list(msg.name)
            values = dict(zip(names, msg.position))
            self._decoded += 1
            n = len(names)
            for start in range(4, len(raw) - 8 * n + 1):   # where the positions are in these bytes
                if list(struct.unpack_from(f"<{n}d", raw, start)) == list(msg.position):
                    self._layouts[len(raw)] = (start, names.index("enable"), names.index("valve_voltage"), n)
                    break
        else:
            start, i_enable, i_valve, n = layout
            position = struct.unpack_from(f"<{n}d", raw, start)
            values = {"enable": position[i_enable], "valve_voltage": position[i_valve]}
            self._decoded += 1
        with self.lock:
            self.commands.append((_stamp(raw), values.get("enable", math.nan), values.get("valve_voltage", math.nan)))

    def _on_sample(self, raw: bytes) -> None:
        stamp = _stamp(raw)
        self.last_sample = max(self.last_sample, stamp)
        self.sample_stamps.append((stamp, time.time()))
        if self.keep_samples:
            from rclpy.serialization import deserialize_message

            msg = deserialize_message(raw, self._JointState)
            with self.lock:
                self.samples.append((stamp, dict(zip(msg.name, msg.position)).get("pump_pressure", math.nan)))

    def latest(self, status_name: str) -> tuple[float, int, str, dict[str, str]] | None:
        with self.lock:
            for stamp, name, level, message, values in reversed(self.diagnostics):
                if name == status_name:
                    return stamp, level, message, values
        return None

    def reports(self, status_name: str, since: float = 0.0) -> list[tuple[float, int, str, dict[str, str]]]:
        with self.lock:
            return [(t, lv, m, v) for t, n, lv, m, v in self.diagnostics if n == status_name and t >= since]

    def reset(self) -> None:
        self.reset_publisher.publish(self._Empty())

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def wait(predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(0.005)


def _tap_process(channel: str, ids: list[int], out, ready, stop) -> None:
    """The tap's reader, a process of its own: a Python reader of all 5,000 frames/s of the
    loop sharing a GIL with the monitor put the monitor seconds behind its topics. It keeps
    the frames of ``ids`` only and passes them on, with the kernel's receive times."""
    import can

    from hydraulics_can.link import enlarge_receive_buffer, prefilter_by_id
    from hydraulics_can.protocol import is_malformed_frame

    # on SCHED_FIFO below the nodes, as the monitor: on normal scheduling beside two busy
    # processes its socket dropped 47,000 of 120,000 frames in 20 s, and a time to safe
    # measured from the frames it kept came out up to 110 ms long
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(MONITOR_RT_PRIORITY))
    except OSError:
        pass   # (not permitted: normal scheduling, and possibly lost frames)
    wanted = set(ids)
    with can.Bus(interface="udp_multicast", channel=channel, receive_own_messages=False) as bus:
        enlarge_receive_buffer(bus)
        # (unpacking all 6,100 frames/s, it fell seconds behind.) No socket filter: the
        # kernel counts what a filter drops among the socket's drops, read below for overflow
        prefilter_by_id(bus, wanted, kernel=False)
        inode = os.fstat(bus._multicast._socket.fileno()).st_ino
        ready.set()
        batch = []
        next_count = 0.0
        while not stop.is_set():
            if time.monotonic() >= next_count:   # the socket's drop count, as the kernel keeps it
                next_count = time.monotonic() + TAP_DROP_CHECK_S
                batch.append((time.time(), TAP_DROPS_ID, str(_socket_drops(inode)).encode()))
            try:
                message = bus.recv(0.02)
            except Exception as error:  # noqa: BLE001 - the injected over-long frame
                if is_malformed_frame(error):
                    continue
                raise
            if message is not None and message.arbitration_id in wanted:
                batch.append((message.timestamp, message.arbitration_id, bytes(message.data)))
            if batch and (message is None or len(batch) >= 20):
                out.put(batch)
                batch = []


TAP_DROPS_ID = -1          # a tap record that carries its socket's drop count, not a frame
TAP_DROP_CHECK_S = 0.05


def _socket_drops(inode: int) -> int:
    """Datagrams the kernel dropped for the socket ``inode`` (its receive buffer full):
    the last column of /proc/net/udp (this network namespace's sockets)."""
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            with open(table) as f:
                for line in f.readlines()[1:]:
                    fields = line.split()
                    if fields[9] == str(inode):
                        return int(fields[-1])
        except OSError:
            continue
    return -1


class CanTap:
    """A reader on the HIL loop's bus (a process of its own) that keeps the command and
    status frames with their kernel receive times, and a sender for injected frames."""

    def __init__(self, channel: str, ids: list[int]) -> None:
        import multiprocessing as mp

        import can

        context = mp.get_context("spawn")
        self.queue, ready, self._stop = context.Queue(), context.Event(), context.Event()
        self.process = context.Process(target=_tap_process, args=(channel, ids, self.queue, ready, self._stop),
                                       daemon=True)
        self.process.start()
        if not ready.wait(60.0):
            self.process.kill()
            raise RuntimeError("the CAN tap did not start")
        self.bus = can.Bus(interface="udp_multicast", channel=channel, receive_own_messages=False)   # sends only
        try:   # ... so it leaves the group: else the kernel queued (and dropped) all 6,100 frames/s for it
            import socket

            sock = self.bus._multicast._socket
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_DROP_MEMBERSHIP,
                            socket.inet_aton(channel) + struct.pack("=I", socket.INADDR_ANY))
            # (and hears no group another socket of this host joined: Linux's IP_MULTICAST_ALL, 49)
            sock.setsockopt(socket.IPPROTO_IP, getattr(socket, "IP_MULTICAST_ALL", 49), 0)
        except (AttributeError, OSError):
            pass
        self.frames: list[tuple[float, int, bytes]] = []
        self.lock = threading.Lock()
        self._done = threading.Event()
        self.thread = threading.Thread(target=self._collect, daemon=True)
        self.thread.start()

    def _collect(self) -> None:
        import queue as queue_module

        while not self._done.is_set():
            try:
                batch = self.queue.get(timeout=0.05)
            except queue_module.Empty:
                continue
            with self.lock:
                self.frames.extend(batch)

    def since(self, t: float, frame_id: int | None = None) -> list[tuple[float, int, bytes]]:
        with self.lock:
            return [f for f in self.frames if f[0] >= t and f[1] != TAP_DROPS_ID
                    and (frame_id is None or f[1] == frame_id)]

    def dropped(self, t0: float, t1: float) -> bool:
        """Whether the tap's socket dropped frames between ``t0`` and ``t1`` (wall clock), as
        its drop counts read every TAP_DROP_CHECK_S tell: a time measured from its frames
        would then be too long (the safe frame or the last status among those lost). Waits
        for a count read after ``t1``."""
        wait(lambda: any(f[1] == TAP_DROPS_ID and f[0] > t1 for f in self.frames[-200:]), 5.0,
             "the tap's drop count")
        with self.lock:
            counts = [(f[0], int(f[2])) for f in self.frames if f[1] == TAP_DROPS_ID]
        before = max((c for t, c in counts if t <= t0), default=0)
        after = min((c for t, c in counts if t > t1), default=before)
        return after > before or after < 0

    def send(self, frame_id: int, data: bytes) -> None:
        import can

        self.bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False, check=False))

    def close(self) -> None:
        self._stop.set()
        self.process.join(timeout=5.0)
        if self.process.is_alive():
            self.process.kill()
        self._done.set()
        self.thread.join(timeout=2.0)
        self.bus.shutdown()


class HostSteal:
    """The time the hypervisor of a virtual machine gave this machine's vCPUs to others:
    the ``steal`` column of ``/proc/stat`` per CPU (in clock ticks of 10 ms), read every
    ``period_s`` on a thread. A vCPU taken away stops every task on it, whatever its
    scheduling; no setting of the guest avoids it. Here, beside two busy processes, the
    host took a vCPU for ~100 ms a few times a minute at some hours and not once in 90 s
    at others (``tools/rt_stall_probe.py --sleep-ms 1``); without them, never. A bare-metal
    bench PC has no steal (the column stays 0)."""

    TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")

    def __init__(self, period_s: float | None = 0.01) -> None:
        """``period_s`` None: no sampling thread (``samples`` filled by the caller)."""
        self.samples: list[tuple[float, list[int]]] = []
        self.lock = threading.Lock()
        self._done = threading.Event()
        self._period_s = period_s
        self.thread = threading.Thread(target=self._sample, name="host_steal", daemon=True)
        if period_s is not None:
            self.thread.start()

    @staticmethod
    def read() -> list[int]:
        """Steal ticks so far, per CPU."""
        with open("/proc/stat") as f:
            return [int(line.split()[8]) for line in f if line.startswith("cpu") and not line.startswith("cpu ")]

    def _sample(self) -> None:
        while not self._done.wait(self._period_s):
            sample = (time.time(), self.read())
            with self.lock:
                self.samples.append(sample)
                if len(self.samples) > 100_000:
                    del self.samples[:50_000]

    def stolen_s(self, t0: float, t1: float) -> float:
        """The most any one vCPU was taken from this machine between wall times ``t0`` and
        ``t1`` [s], at a tick's resolution (a steal is counted when its vCPU runs again:
        read up to 0.1 s past ``t1``, waiting for the samples if need be). Ticks that grow
        one at a time are the host's short preemptions; 0 below 2 ticks in a row."""
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            with self.lock:
                if self.samples and self.samples[-1][0] >= t1 + 0.1:
                    break
            time.sleep(0.02)
        with self.lock:
            inside = [ticks for t, ticks in self.samples if t0 <= t <= t1 + 0.1]
            before = [ticks for t, ticks in self.samples if t < t0][-1:]
        rows = before + inside
        if len(rows) < 2:
            return 0.0
        worst = max(b - a for a, b in zip(rows[0], rows[-1]))
        return worst * self.TICK_S if worst >= 2 else 0.0

    def close(self) -> None:
        self._done.set()
        if self.thread.is_alive():
            self.thread.join(timeout=1.0)


def stolen(loop, rule: float, safe: float) -> bool:
    """Whether the host took a vCPU from this machine while the rule fired and the safe
    output came (from 0.1 s before the rule: a node held off then works off a backlog)."""
    return loop.steal.stolen_s(rule - 0.1, safe) > 0.0


def _sim_armed(monitor: Monitor) -> bool:
    latest = monitor.latest("hydraulics_sim: plant")
    return latest is not None and latest[3].get("arm_state") == "armed" and not latest[2].startswith("no valid")


def _bridge_armed(monitor: Monitor) -> bool:
    latest = monitor.latest("hydraulics_can: bridge")
    return latest is not None and latest[3].get("arm_state") == "armed" and latest[3].get("rig_state") == "2"


def rearm(monitor: Monitor, armed: Callable[[Monitor], bool], status: str, timeout_s: float) -> None:
    """Send resets until ``armed(monitor)`` (the controller arms by itself once the latch is
    clear), then 0.3 s more; RuntimeError with the node's last report after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not armed(monitor):
        monitor.reset()
        time.sleep(0.2)
        if time.monotonic() > deadline:
            raise RuntimeError(f"not armed again: {monitor.latest(status)}")
    time.sleep(0.3)


def settle(monitor: Monitor, armed: Callable[[Monitor], bool], steady_s: float = 0.3, status: str = "",
           attempts: int = 6) -> None:
    """Before an injection: armed, and the controller's commands live (enable 1) and coming
    for ``steady_s`` by what this process has received (a transient safe state of the
    controller just before the fault would be measured as the node's delay). A loop that
    latched a fault of its own meanwhile (a node starved of the CPU: see bridge_quiet) is
    reset and waited for again, up to ``attempts`` times of 5 s. The error after the last
    names what the node's report said after each attempt (the fault it latched, if any)."""
    seen = []
    for attempt in range(attempts):
        try:
            _settle_once(monitor, armed, steady_s)
            return
        except RuntimeError as error:
            if not status:
                raise
            latest = monitor.latest(status)
            seen.append("no report" if latest is None else
                        f"{latest[3].get('arm_state', '?')}/{latched_fault(latest[3]) or '-'}/rig_state "
                        f"{latest[3].get('rig_state', '?')}: {latest[2]}")
            if attempt == attempts - 1:
                raise RuntimeError(f"{error}; {status} after each of the {attempts} attempts (arm state/latched "
                                   f"fault/rig state: message): {' | '.join(seen)}") from None
            rearm(monitor, armed, status, 20.0)


def _settle_once(monitor: Monitor, armed: Callable[[Monitor], bool], steady_s: float) -> None:
    why = ["nothing received yet"]   # what held it up last (in the error after the timeout)

    def steady() -> bool:
        with monitor.lock:
            if not monitor.commands or monitor.commands[-1][0] < time.time() - 0.5:
                # (this process is behind the stream: wait until it is not)
                why[0] = ("this process behind the command stream by "
                          f"{time.time() - monitor.commands[-1][0]:.2f} s" if monitor.commands else "no command")
                return False
            last = monitor.commands[-1][0]
            recent = [(t, enable) for t, enable, _v in monitor.commands[-2000:] if t >= last - steady_s]
        if not armed(monitor):
            why[0] = "not armed"
            return False
        if len(recent) <= 0.5 * steady_s / PERIOD_S or not all(e == 1.0 for _t, e in recent):
            why[0] = (f"{len(recent)} commands in the last {steady_s:g} s, "
                      f"{sum(e != 1.0 for _t, e in recent)} of them safe")
            return False
        return True
    try:
        wait(steady, 5.0, f"{steady_s:g} s of live commands, armed")
    except RuntimeError as error:
        raise RuntimeError(f"{error} (last: {why[0]})") from None


def _first_safe_command_after(monitor: Monitor, t: float) -> float | None:
    with monitor.lock:
        return next((stamp for stamp, enable, _v in monitor.commands if stamp >= t and enable == 0.0), None)


def _last_command_before(monitor: Monitor, t: float) -> float:
    with monitor.lock:
        return max((stamp for stamp, enable, _v in monitor.commands if stamp <= t and enable == 1.0), default=math.nan)


class SimLoop:
    """Sim node + controller node (real time, SCHED_FIFO), and the monitor."""

    def __init__(self) -> None:
        self.steal = HostSteal()
        self.monitor = Monitor()
        self.sim = self.start_sim()
        self.controller = NodeProcess("controller_node", params_file="config/controller.yaml", env=RT,
                                      params={"scenario": "scenario_pressure.yaml", "diagnostics_period_s": 0.2})
        try:
            self.rearm(120.0)
        except Exception:
            self.close()
            raise

    def rearm(self, timeout_s: float = 20.0) -> None:
        """Reset the latch and wait until the controller has armed the sim again."""
        rearm(self.monitor, _sim_armed, "hydraulics_sim: plant", timeout_s)

    @staticmethod
    def start_sim() -> NodeProcess:
        return NodeProcess("sim_node", params_file="config/sim_node.yaml", env=RT, params={"diagnostics_period_s": 0.2})

    def close(self) -> None:
        for node in (self.controller, self.sim):
            if node.alive():
                node.process.send_signal(signal.SIGCONT)
            node.stop()
        self.monitor.close()
        self.steal.close()


def sim_controller_frozen(loop: SimLoop, n: int) -> dict:
    """SIGSTOP the controller; the sim's fault report (published at once when it latches)
    against the last command + the sim's command timeout."""
    return _redone_if_stolen(loop, n, _controller_frozen_once)


def _controller_frozen_once(loop: SimLoop) -> tuple[float, float]:
    settle(loop.monitor, _sim_armed, status=SIM_STATUS)
    t0 = time.time()
    loop.controller.process.send_signal(signal.SIGSTOP)
    try:
        wait(lambda: any(r[3].get("arm_state") == "fault" for r in loop.monitor.reports("hydraulics_sim: plant", t0)),
             5.0, "the sim's fault report")
        report = next(r for r in loop.monitor.reports("hydraulics_sim: plant", t0) if r[3].get("arm_state") == "fault")
        if report[1] != 2 or report[3]["fault_reason"] != "command_timeout":
            raise RuntimeError(f"the sim's fault report is not an ERROR for the command timeout: {report}")
    finally:
        loop.controller.process.send_signal(signal.SIGCONT)
    loop.rearm()   # (meanwhile this process has taken every command sent before the stop)
    return report[0], _last_command_before(loop.monitor, t0 + 0.005) + SIM_TIMEOUT_S


def controller_plant_frozen(loop: SimLoop, n: int) -> dict:
    """SIGSTOP the sim; the controller's first safe command against the last sample's stamp +
    its sensor timeout."""
    return _redone_if_stolen(loop, n, _plant_frozen_once)


def _plant_frozen_once(loop: SimLoop) -> tuple[float, float]:
    settle(loop.monitor, _sim_armed, status=SIM_STATUS)
    t0 = time.time()
    loop.sim.process.send_signal(signal.SIGSTOP)
    try:
        wait(lambda: _first_safe_command_after(loop.monitor, t0) is not None, 5.0, "a safe command")
    finally:
        resumed = time.time()
        loop.sim.process.send_signal(signal.SIGCONT)
    loop.rearm()
    # the last sample sent before the stop: the last that came before the sim resumed (once
    # resumed, it catches up the missed steps, stamped on its grid inside the stop: taken by
    # their stamps, these made the times 4 ms early, -4.1 ms at the median)
    with loop.monitor.lock:
        last = max(stamp for stamp, got in loop.monitor.sample_stamps if got < resumed)
    return (_first_safe_command_after(loop.monitor, t0), last + SENSOR_TIMEOUT_S,
            _first_controller_error_after(loop.monitor, t0))


def controller_plant_killed(loop: SimLoop, n: int) -> dict:
    """SIGKILL the sim (its DDS readers die with it, unannounced); the controller's first safe
    command against its answer to the last sample + its sensor timeout, and the longest pause in
    the controller's commands from 0.1 s before the kill to 1 s after it (``command_gaps_s``:
    a write that waited on the dead reader would show here; not kept when the host took a
    vCPU in that window). A new sim is started after each."""
    gaps: list[float] = []
    behind: list[float] = []   # how far each killed sim's plant time was behind the wall clock [s]
    figures = _redone_if_stolen(loop, n, lambda lp: _plant_killed_once(lp, gaps, behind))
    return {**figures, "command_gaps_s": gaps, "sim_behind_wall_clock_s": behind}


def _plant_killed_once(loop: SimLoop, gaps: list[float], behind: list[float]) -> tuple[float, float]:
    settle(loop.monitor, _sim_armed, status=SIM_STATUS)
    t0 = time.time()
    behind.append(float(loop.monitor.latest(SIM_STATUS)[3].get("behind_wall_clock_s", "nan")))
    loop.sim.process.send_signal(signal.SIGKILL)
    try:
        loop.sim.process.wait(timeout=10)
        wait(lambda: _first_safe_command_after(loop.monitor, t0) is not None, 5.0, "a safe command")
        # every command up to 1 s after the kill received (the controller goes on at 1 kHz),
        # and a report of the controller in its safe state (every 0.2 s)
        wait(lambda: bool(loop.monitor.commands) and loop.monitor.commands[-1][0] > t0 + 1.0, 10.0,
             "the controller's commands for 1 s after the kill")
        wait(lambda: any(r[3].get("safe_state") == "True" for r in loop.monitor.reports(CONTROLLER_STATUS, t0)), 5.0,
             "the controller's report of its safe state")
    finally:
        loop.sim.stop()
        restarted = time.time()
        loop.sim = loop.start_sim()
    # the rule: the controller's answer to the last sample it got (published as the sample
    # came) + its sensor timeout. Not the last sample's stamp: a sim that gave up steps at
    # its start (a stall over MAX_CATCH_UP periods, behind_wall_clock_s) stamps its samples
    # on its plant time, once 229 ms before the wall clock, and the times came out that late
    answered = next(int(r[3]["last_sample_command_stamp_ns"]) * 1e-9 for r in loop.monitor.reports(CONTROLLER_STATUS, t0)
                    if r[3].get("safe_state") == "True")
    wait(lambda: any(r[3].get("arm_state") == "armed" for r in loop.monitor.reports(SIM_STATUS, restarted)), 120.0,
         "the new sim armed")
    loop.rearm()
    with loop.monitor.lock:
        stamps = sorted(stamp for stamp, _e, _v in loop.monitor.commands if t0 - 0.1 <= stamp <= t0 + 1.0)
    if loop.steal.stolen_s(t0 - 0.1, t0 + 1.0) == 0.0:   # (a pause while the host had the vCPU says nothing)
        gaps.append(float(np.max(np.diff(stamps))) if len(stamps) > 1 else math.inf)
    return (_first_safe_command_after(loop.monitor, t0), answered + SENSOR_TIMEOUT_S,
            _first_controller_error_after(loop.monitor, t0))


def _redone_if_stolen(loop, n: int, once: Callable, attempts: int = 3) -> dict:
    """``n`` injections of ``once(loop)`` -> (the safe output's time, the time the rule
    fired); one in whose window the host took a vCPU (:class:`HostSteal`) is measured
    again, up to ``attempts`` times, and counted in ``redone_host_steal`` (its time kept
    in ``host_stolen_s``)."""
    times, reports, stolen_times = [], [], []
    for _ in range(n):
        for _attempt in range(attempts):
            safe, rule, *report = once(loop)
            if not stolen(loop, rule, safe):
                times.append(safe - rule)
                reports += [r - rule for r in report]
                break
            stolen_times.append(safe - rule)
        else:
            raise RuntimeError(f"the host took a vCPU in {attempts} injections in a row")
    return {"times_s": times, "redone_host_steal": len(stolen_times), "host_stolen_s": stolen_times,
            **({"report_times_s": reports} if reports else {})}


def _first_controller_error_after(monitor: Monitor, t: float) -> float:
    """The stamp of the controller's first /diagnostics at ERROR (its safe state) after ``t``
    (published at once when it enters the safe state)."""
    wait(lambda: any(r[1] == 2 for r in monitor.reports(CONTROLLER_STATUS, t)), 5.0, "the controller's ERROR report")
    return next(r[0] for r in monitor.reports(CONTROLLER_STATUS, t) if r[1] == 2)


def sim_stray_publisher(loop: SimLoop, n: int) -> dict:
    """A second node publishes 24 V commands at 1 kHz: the sim latches ``unauthorised_publisher``
    and names the node, and takes none of its commands (its reports carry the stamp of the
    newest command it took: never one of the stray's)."""
    import rclpy
    from sensor_msgs.msg import JointState

    from hydraulics_hil.ros import SIGNAL_QOS, signal_message
    from hydraulics_hil.signals import load_signal_table

    from_match, from_publish, named, taken, redone = [], [], [], 0, 0
    command = dict(load_signal_table().safe_command(), valve_voltage=24.0, enable=1.0, drive_speed_setpoint=157.08)
    i = -1
    while len(from_match) < n:
        i += 1
        if redone > 3 + n // 10:
            raise RuntimeError(f"the host took a vCPU in {redone} stray injections")
        stolen_here = False   # the sim's own command timeout latched while the host took a vCPU
        context = rclpy.Context()
        with udp_participant():
            rclpy.init(context=context)
            stray = rclpy.create_node(f"stray_{i}", context=context)
        publisher = stray.create_publisher(JointState, "/hydraulics/command", SIGNAL_QOS)
        stamps: set[int] = set()   # of every command the stray sent [ns]
        t0 = time.time()
        matched = None   # when the stray's writer first matched a command reader (the sim's or the monitor's)

        def note_match() -> None:
            nonlocal matched
            if matched is None and publisher.get_subscription_count() >= 1:
                matched = time.time()

        def publish() -> None:
            now = stray.get_clock().now()
            stamps.add(now.nanoseconds)
            publisher.publish(signal_message(command.keys(), command.values(), now.to_msg()))
            note_match()

        def reports() -> list:
            return loop.monitor.reports("hydraulics_sim: plant", t0)
        try:
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                publish()
                faults = [r for r in reports() if r[3].get("arm_state") == "fault"]
                if faults:
                    if faults[0][3].get("fault_reason") != "unauthorised_publisher":
                        if faults[0][3].get("fault_reason") == "command_timeout" and \
                                loop.steal.stolen_s(t0 - SIM_TIMEOUT_S, faults[0][0]) > 0.0:
                            stolen_here = True
                            break
                        raise RuntimeError(f"the sim latched {faults[0][3].get('fault_reason')!r}, not "
                                           f"unauthorised_publisher, {faults[0][0] - t0:.3f} s after the stray "
                                           f"began, its writer {'not ' if matched is None else ''}matched")
                    from_publish.append(faults[0][0] - t0)
                    until = time.monotonic() + 2.0   # (the sim may match the writer first: then negative)
                    while matched is None and time.monotonic() < until:
                        time.sleep(0.001)
                        note_match()
                    if matched is None:
                        raise RuntimeError("the stray's writer matched no command reader")
                    from_match.append(faults[0][0] - matched)
                    # by name once the graph has it (a writer is matched before its node's name is known);
                    # the stray goes on publishing meanwhile
                    name = f"/stray_{i}"
                    until = time.monotonic() + 2.0
                    while time.monotonic() < until and not any(
                            name in r[3].get("other_publishers_since_reset", "") for r in reports()):
                        publish()
                        time.sleep(0.001)
                    named.append(any(name in r[3].get("other_publishers_since_reset", "") for r in reports()))
                    break
                time.sleep(0.001)
            else:
                raise RuntimeError("the sim did not refuse the stray publisher")
        finally:
            stray.destroy_node()
            context.try_shutdown()
        time.sleep(0.5)   # its publisher gone from the graph; the sim's reports of the time it was there are in
        if stolen_here:
            redone += 1
            loop.rearm()
            continue
        taken += any(int(r[3].get("accepted_command_stamp_ns", 0)) in stamps for r in reports())
        loop.rearm()
    return {"times_s": [], "from_match_s": from_match, "from_first_publish_s": from_publish,
            "named": sum(named), "stray_commands_taken": taken, "redone_host_steal": redone,
            "target_met": taken == 0 and sum(named) == n, "target": "no stray command taken, every stray named"}


class HilLoop:
    """Virtual rig + bridge + controller on one udp_multicast group (SCHED_FIFO), the
    monitor, and a tap on the bus. ``timeout_s``: every watchdog of the loop (the bridge's
    command and heartbeat timeouts, the rig's command and host timeouts, the controller's
    sensor timeout and sample age) at this one value instead of the nodes' own defaults (None)."""

    def __init__(self, timeout_s: float | None = None) -> None:
        from hydraulics_can.protocol import RigProtocol

        self.command_timeout_s = timeout_s or BRIDGE_TIMEOUT_S
        self.heartbeat_timeout_s = timeout_s or HEARTBEAT_TIMEOUT_S
        self.protocol = RigProtocol()
        self.group = f"239.74.{uuid.uuid4().int % 200 + 20}.{uuid.uuid4().int % 200 + 20}"
        self.steal = HostSteal()
        self.monitor = Monitor(samples=False)   # (the loop's 1 kHz samples would put it behind)
        self.tap = CanTap(self.group, [self.protocol.command.frame_id, self.protocol.status.frame_id])
        bus = {"interface": "udp_multicast", "channel": self.group}
        rig_timeouts = ("--command-timeout", str(timeout_s), "--host-timeout", str(timeout_s)) if timeout_s else ()
        self.rig = NodeProcess("virtual_rig", "--interface", "udp_multicast", "--channel", self.group,
                               *rig_timeouts, env=RIG_SCHEDULING)
        self.bridge = NodeProcess("can_bridge", env=RT, params={
            **bus, "diagnostics_period_s": 0.2, "cycle_window_s": 0.02,
            "command_timeout_s": self.command_timeout_s, "heartbeat_timeout_s": self.heartbeat_timeout_s})
        self.controller = NodeProcess("controller_node", params_file="config/controller.yaml", env=RT,
                                      params={"scenario": "scenario_pressure.yaml", "dither_amplitude_v": 0.0,
                                              "sensor_timeout_s": timeout_s or 0.05,
                                              "sample_max_age_s": timeout_s or 0.05, "diagnostics_period_s": 0.2})
        try:
            # (a start-up on a loaded host may latch a command timeout: reset while waiting)
            self.rearm(120.0)
        except Exception:
            self.close()
            raise

    def rearm(self, timeout_s: float = 20.0) -> None:
        """Reset the latches (the bridge's and, through it, the rig's) and wait until the
        controller has armed the bridge again and the rig runs."""
        rearm(self.monitor, _bridge_armed, "hydraulics_can: bridge", timeout_s)

    def command_frames(self, t: float) -> list[tuple[float, bool]]:
        """(kernel receive time, live) of the command frames since ``t``; live = enable 1."""
        out = []
        for stamp, _id, data in self.tap.since(t, self.protocol.command.frame_id):
            try:
                values, _ = self.protocol.decode_command(self.protocol.command.frame_id, data, None)
            except Exception:  # noqa: BLE001
                continue
            out.append((stamp, values["enable"] == 1.0))
        return out

    def last_new_command_frame(self, t: float, before: float) -> float | None:
        """Kernel receive time of the newest live command frame in [t, before) whose valve
        voltage differs from the frame before it: a command the bridge received then (its
        filler frames repeat the last one unchanged)."""
        last, previous = None, None
        for stamp, _id, data in self.tap.since(t, self.protocol.command.frame_id):
            if stamp >= before:
                break
            try:
                values, _ = self.protocol.decode_command(self.protocol.command.frame_id, data, None)
            except Exception:  # noqa: BLE001
                continue
            if values["enable"] == 1.0 and previous is not None and values["valve_voltage"] != previous:
                last = stamp
            previous = values["valve_voltage"]
        return last

    def safe_frame_after(self, t: float) -> float | None:
        """Kernel receive time of the first command frame after ``t`` carrying the safe state."""
        return next((stamp for stamp, live in self.command_frames(t) if not live), None)


    def close(self) -> None:
        for node in (self.controller, self.bridge, self.rig):
            if node.alive():
                node.process.send_signal(signal.SIGCONT)
            node.stop()
        self.tap.close()
        self.monitor.close()
        self.steal.close()


def _tap_timed(loop: HilLoop, n: int, once: Callable[[HilLoop, float], tuple[float, float, float]],
               attempts: int = 3) -> dict:
    """``n`` injections of ``once(loop, t0)`` -> (kernel receive time of the first safe frame,
    the time the fault's rule fired, wall-clock time its last frame was seen), each on a
    settled loop and followed by a re-arm. Two figures per injection: the time to the safe
    frame (``times_s``) and to the bridge's /diagnostics at ERROR with the fault latched
    (``report_times_s``, its publish stamp). An injection in whose window (from 1 s before
    it) the tap's socket dropped frames is measured again, up to ``attempts`` times, and
    counted in ``redone_tap_drops``, as is one in whose window the host took a vCPU
    (``redone_host_steal``, :class:`HostSteal`)."""
    times, reports, redone, holes, stolen_times = [], [], 0, 0, []
    for _ in range(n):
        for _attempt in range(attempts):
            settle(loop.monitor, _bridge_armed, status=BRIDGE_STATUS)
            t0 = time.time()
            try:
                safe, rule, seen = once(loop, t0)
            except Redo:
                loop.rearm()
                holes += 1
                continue
            report = _first_fault_report(loop.monitor, BRIDGE_STATUS, t0)
            loop.rearm()
            if loop.tap.dropped(t0 - 1.0, seen):
                redone += 1
            elif stolen(loop, rule, max(safe, report)):
                stolen_times.append(safe - rule)
            else:
                times.append(safe - rule)
                reports.append(report - rule)
                break
        else:
            raise RuntimeError(f"the CAN tap lost frames, the monitor messages or the host a vCPU in {attempts} "
                               "injections in a row")
    return {"times_s": times, "report_times_s": reports, "redone_tap_drops": redone, "redone_monitor_holes": holes,
            "redone_host_steal": len(stolen_times), "host_stolen_s": stolen_times}


def _first_fault_report(monitor: Monitor, status: str, t0: float, timeout_s: float = 5.0) -> float:
    """Publish stamp of the first /diagnostics report of ``status`` since ``t0`` at ERROR
    with a fault latched."""
    def first() -> float | None:
        return next((r[0] for r in monitor.reports(status, t0) if r[1] == 2 and r[3].get("arm_state") == "fault"),
                    None)
    wait(lambda: first() is not None, timeout_s, f"{status}'s fault report at ERROR")
    return first()


# margin of the monitor-hole check of ``bridge_commands_stop`` (frame receive times against
# publish stamps, both on this machine's wall clock)
MONITOR_HOLE_S = 0.002


class Redo(RuntimeError):
    """An injection whose measurement lost its reference (not the nodes' failure): injected again."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


def _commands_stop_once(loop: HilLoop, t0: float) -> tuple[float, float, float]:
    loop.controller.process.send_signal(signal.SIGSTOP)
    try:
        wait(lambda: loop.safe_frame_after(t0) is not None, 5.0, "a safe command frame")
        safe, seen = loop.safe_frame_after(t0), time.time()
    finally:
        loop.controller.process.send_signal(signal.SIGCONT)
    # (the bridge's filler frames repeat the last command until it is stale: the rule
    # fires at the last command's stamp + the timeout.) The monitor, behind the stream at
    # times, has every command before the stop once it has one stamped after the safe
    # frame (reliable, in order: the controller publishes again after SIGCONT)
    def caught_up() -> bool:
        with loop.monitor.lock:
            return bool(loop.monitor.commands) and loop.monitor.commands[-1][0] > safe
    wait(caught_up, 30.0, "the monitor's commands up to the safe frame")
    last = _last_command_before(loop.monitor, safe)   # (the controller publishes again after SIGCONT, past safe)
    # cross-check with the bus: a command reaches the frames within the timeout of its
    # stamp (the gate refuses it later), so a new value in a live frame later than the
    # monitor's last command + the timeout means the monitor lost commands (the time to
    # safe would be measured from an older one)
    new_frame = loop.last_new_command_frame(t0 - 1.0, safe)
    if new_frame is not None and new_frame > last + loop.command_timeout_s + MONITOR_HOLE_S:
        raise Redo("monitor_hole", f"the bus carried a new command {1e3 * (new_frame - last):.0f} ms after "
                                   "the monitor's last one")
    return safe, last + loop.command_timeout_s, seen


def bridge_commands_stop(loop: HilLoop, n: int) -> dict:
    return _tap_timed(loop, n, _commands_stop_once)


def _rig_estop_once(loop: HilLoop, t0: float) -> tuple[float, float, float]:
    status_id = loop.protocol.status.frame_id
    loop.rig.process.send_signal(signal.SIGUSR1)
    try:
        def reported() -> float | None:
            for stamp, _id, data in loop.tap.since(t0, status_id):
                try:
                    if loop.protocol.decode_status(status_id, data)["estop"]:
                        return stamp
                except Exception:  # noqa: BLE001
                    continue
            return None
        try:
            wait(lambda: reported() is not None and loop.safe_frame_after(reported()) is not None, 5.0,
                 "a safe frame after the E-stop's status frame")
        except RuntimeError as error:
            statuses = loop.tap.since(t0, status_id)
            newest = []
            for _stamp, _id, data in statuses[-3:]:
                try:
                    newest.append(loop.protocol.decode_status(status_id, data))
                except Exception as bad:  # noqa: BLE001
                    newest.append(f"undecodable: {bad}")
            frames = loop.command_frames(t0)
            raise RuntimeError(
                f"{error}: since the injection the tap has {len(statuses)} status frames (E-stop reported at "
                f"{'-' if reported() is None else f'{reported() - t0:+.3f} s'}; the newest: {newest}), "
                f"{len(frames)} command frames ({sum(1 for _s, live in frames if not live)} safe; the newest at "
                f"{f'{frames[-1][0] - t0:+.3f} s' if frames else '-'}), the rig process "
                f"{'alive' if loop.rig.alive() else 'gone'}") from None
        rule, seen = reported(), time.time()
        safe = loop.safe_frame_after(rule)
    finally:
        loop.rig.process.send_signal(signal.SIGUSR2)
    time.sleep(0.05)
    return safe, rule, seen


def bridge_rig_estop(loop: HilLoop, n: int) -> dict:
    return _tap_timed(loop, n, _rig_estop_once)


def _rig_frozen_once(loop: HilLoop, t0: float) -> tuple[float, float, float]:
    status_id = loop.protocol.status.frame_id
    loop.rig.process.send_signal(signal.SIGSTOP)
    try:
        wait(lambda: loop.safe_frame_after(t0) is not None, 5.0, "a safe command frame")
        safe, seen = loop.safe_frame_after(t0), time.time()
        statuses = [s for s, _i, _d in loop.tap.since(t0 - 1.0, status_id) if s <= safe]
        if not statuses:
            raise RuntimeError("the tap saw no status frame before the safe frame (it lost frames)")
    finally:
        loop.rig.process.send_signal(signal.SIGCONT)
    return safe, max(statuses) + loop.heartbeat_timeout_s, seen


def bridge_rig_frozen(loop: HilLoop, n: int) -> dict:
    return _tap_timed(loop, n, _rig_frozen_once)


# The faults the HIL loop latches by itself when a node is starved of the CPU for tens of ms
# (no frame involved): the bridge's command timeout and lost rig heartbeat, the rig's own
# command and host-heartbeat timeouts. On this 2-core host the loop latches them now and
# then with nothing injected (``bridge_quiet`` counts them).
TIMING_FAULTS = ("command_timeout", "rig_heartbeat_lost", "rig_command_timeout", "rig_host_timeout",
                 "rig_command_timeout+host_timeout")


def latched_fault(report: dict) -> str | None:
    """The fault the bridge's report says is latched, or None; a rig fault named by the
    rig's own fault bits (``rig_command_timeout``, ``rig_bad_command`` ...)."""
    if report.get("arm_state") != "fault":
        return None
    reason = str(report.get("fault_reason", ""))
    if reason == "rig_fault":
        from hydraulics_can.protocol import (FAULT_BAD_COMMAND, FAULT_COMMAND_TIMEOUT, FAULT_ESTOP,
                                             FAULT_HOST_TIMEOUT)
        bits = int(report.get("rig_faults", 0))
        names = [name for name, bit in (("command_timeout", FAULT_COMMAND_TIMEOUT), ("host_timeout", FAULT_HOST_TIMEOUT),
                                        ("bad_command", FAULT_BAD_COMMAND), ("estop", FAULT_ESTOP)) if bits & bit]
        reason = "rig_" + "+".join(names) if names else "rig_fault"
    return reason


def bridge_malformed_frames(loop: HilLoop, n: int, attempts: int = 3) -> dict:
    """Per injection: 15 RIG_STATUS frames of DLC 2, 15 forged RIG_SENSORS_1 frames (400 bar,
    checksum zero) and one frame of 12 bytes to the rig's command id; the bridge counts them,
    keeps its bus (no reconnect), latches no fault, and refuses every forged frame (so none
    can make a sample). A window in which the loop latched a timing fault (TIMING_FAULTS:
    a node starved, no frame's doing) is rearmed and injected again, up to ``attempts``
    times: a fault the frames cause would come in every window; the timing faults met on
    the way are listed."""
    status_id = loop.protocol.status.frame_id
    forged = bytearray(loop.protocol.encode_sensors({n: 0.0 for n in loop.protocol.sensor_signal_names})[0].data)
    forged[0:2] = struct.pack("<H", round((4.0e7 + 1.0e5) / 1000.0))   # 400 bar in the pump pressure field
    forged[7] = 0
    forged_id = loop.protocol.db.get_message_by_name("RIG_SENSORS_1").frame_id
    timing: list[str] = []
    for _attempt in range(attempts):
        settle(loop.monitor, _bridge_armed, status=BRIDGE_STATUS)
        before = loop.monitor.latest("hydraulics_can: bridge")[3]
        for _ in range(n):
            for _k in range(15):
                loop.tap.send(status_id, bytes(2))
                loop.tap.send(forged_id, bytes(forged))
                time.sleep(0.002)
            loop.tap.send(loop.protocol.command.frame_id, bytes(12))
            time.sleep(0.3)
        # the bridge's next reports: every forged frame refused (none can have made a sample)
        wait(lambda: loop.monitor.latest("hydraulics_can: bridge")[0] > time.time() - 0.1 and
             int(loop.monitor.latest("hydraulics_can: bridge")[3].get("rejected_bad_checksum", 0))
             - int(before.get("rejected_bad_checksum", 0)) >= 15 * n, 10.0, "the bridge to count the forged frames")
        after = loop.monitor.latest("hydraulics_can: bridge")[3]
        fault = latched_fault(after)
        if fault in TIMING_FAULTS:
            timing.append(fault)
            loop.rearm()
            continue
        break
    return {"times_s": [],
            "reconnects": int(after["reconnects"]) - int(before["reconnects"]),
            "rejected_wrong_dlc": int(after.get("rejected_wrong_dlc", 0)) - int(before.get("rejected_wrong_dlc", 0)),
            "rejected_bad_checksum": int(after.get("rejected_bad_checksum", 0))
            - int(before.get("rejected_bad_checksum", 0)),
            "latched_a_fault": fault is not None, "fault_reasons": [fault] if fault else [],
            "timing_faults_meanwhile": timing, "forged_sent": 15 * n, "rig_alive": loop.rig.alive()}


QUIET_WINDOW_S = 2.0


def bridge_quiet(loop: HilLoop, n: int) -> dict:
    """Nothing injected: ``n`` windows of QUIET_WINDOW_S with the loop armed and running;
    the faults it latched by itself, by reason (rearmed after each)."""
    reasons: list[str] = []
    stolen_windows = 0
    for _ in range(n):
        settle(loop.monitor, _bridge_armed, status=BRIDGE_STATUS)
        t0 = time.time()
        time.sleep(QUIET_WINDOW_S + 0.3)   # (+ the bridge's next reports)
        seen = {latched_fault(r[3]) for r in loop.monitor.reports("hydraulics_can: bridge", t0)} - {None}
        if seen:
            reasons += sorted(seen)
            stolen_windows += loop.steal.stolen_s(t0, time.time()) >= 0.5 * (loop.command_timeout_s or 0.0)
            loop.rearm()
    return {"times_s": [], "quiet_s": n * QUIET_WINDOW_S, "faults": len(reasons), "fault_reasons": reasons,
            "fault_windows_with_host_steal": stolen_windows}


SCENARIOS = {
    "sim_controller_frozen": (SimLoop, sim_controller_frozen),
    "controller_plant_frozen": (SimLoop, controller_plant_frozen),
    "controller_plant_killed": (SimLoop, controller_plant_killed),
    "sim_stray_publisher": (SimLoop, sim_stray_publisher),
    "bridge_commands_stop": (HilLoop, bridge_commands_stop),
    "bridge_rig_estop": (HilLoop, bridge_rig_estop),
    "bridge_rig_frozen": (HilLoop, bridge_rig_frozen),
    "bridge_malformed_frames": (HilLoop, bridge_malformed_frames),
    "bridge_quiet": (HilLoop, bridge_quiet),
}


def run(names: list[str], n: int, progress: bool = True, loop_timeout_s: float | None = None) -> dict[str, dict]:
    """Run the named scenarios, grouped by setup; returns their figures by name.
    ``loop_timeout_s``: the HIL loop's watchdogs (see :class:`HilLoop`)."""
    out: dict[str, dict] = {}
    for setup in (SimLoop, HilLoop):
        wanted = [name for name in names if SCENARIOS[name][0] is setup]
        if not wanted:
            continue
        loop = setup(loop_timeout_s) if setup is HilLoop else setup()
        try:
            for name in wanted:
                if progress:
                    print(f"  {name}: {n} injections ...", file=sys.stderr, flush=True)
                figures: dict = {"times_s": [], "failed": 0}
                in_a_row = 0
                for _ in range(n):   # one injection at a time: one that fails is counted, the rest go on
                    try:
                        one = SCENARIOS[name][1](loop, 1)
                        in_a_row = 0
                    except Exception as error:  # noqa: BLE001 - an injection whose outcome never came
                        figures["failed"] += 1
                        in_a_row += 1
                        figures["last_failure"] = f"{type(error).__name__}: {error}"[:300]
                        try:
                            loop.rearm(20.0)
                        except RuntimeError:
                            break
                        if in_a_row >= 5:
                            break
                        continue
                    figures["times_s"] += one.pop("times_s")
                    for key, value in one.items():   # counts add up, flags hold if they hold in every one
                        if isinstance(value, bool):
                            figures[key] = figures.get(key, value) and value if key != "latched_a_fault" \
                                else figures.get(key, False) or value
                        elif isinstance(value, (int, float)):
                            figures[key] = figures.get(key, 0) + value
                        elif isinstance(value, list):
                            figures[key] = figures.get(key, []) + value
                        else:
                            figures.setdefault(key, value)
                if figures.get("command_gaps_s"):
                    figures["command_gap_max_ms"] = round(1e3 * max(figures.pop("command_gaps_s")), 2)
                if "sim_behind_wall_clock_s" in figures:
                    behind = figures.pop("sim_behind_wall_clock_s")
                    figures["sims_behind_wall_clock"] = int(np.sum(np.asarray(behind) > 0))
                    figures["sim_behind_wall_clock_max_ms"] = round(1e3 * max(behind, default=0.0), 1)
                if "quiet_s" in figures:
                    figures["faults_per_min"] = round(60.0 * figures["faults"] / figures["quiet_s"], 2)
                out[name] = figures
                if figures["failed"]:
                    print(f"  {name}: {figures['failed']} of {n} injections failed, the last: "
                          f"{figures['last_failure']}", file=sys.stderr, flush=True)
                if progress and out[name]["times_s"]:
                    median, p99, worst = _stats(out[name]["times_s"])
                    print(f"    median {median:.2f} ms, p99 {p99:.2f} ms, max {worst:.2f} ms", file=sys.stderr,
                          flush=True)
        finally:
            loop.close()
    return out


def _stats(times: list[float]) -> tuple[float, float, float]:
    if not times:
        return math.nan, math.nan, math.nan
    ms = 1e3 * np.asarray(times)
    return float(np.median(ms)), float(np.percentile(ms, 99)), float(ms.max())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench faults", description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=50, help="injections per scenario")
    parser.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated, of: " + ", ".join(SCENARIOS))
    parser.add_argument("--no-hog", action="store_true", help="without the two busy processes beside the nodes")
    parser.add_argument("--loop-timeout", type=float, default=None, metavar="S",
                        help="every watchdog of the HIL loop at S seconds (default: the nodes' own, 20-50 ms; "
                             "the tests use 0.1, above this kernel's ~50 ms hold-off of SCHED_FIFO tasks)")
    args = parser.parse_args(argv)
    names = [s for s in args.scenarios.split(",") if s]
    unknown = [s for s in names if s not in SCENARIOS]
    if unknown or args.n < 1 or (args.loop_timeout is not None and not args.loop_timeout > 0):
        print(f"bench faults: unknown scenarios {unknown}, --n < 1 or --loop-timeout <= 0", file=sys.stderr)
        return 2
    # (this process stays SCHED_OTHER: on SCHED_FIFO, it and its CAN tap pushed the real-time
    # processes of the HIL loop into the kernel's RT throttling, 95 % per second: rig silent ~100 ms)
    hogs = [] if args.no_hog else [subprocess.Popen(["yes"], stdout=subprocess.DEVNULL) for _ in range(2)]
    try:
        timeouts = f"HIL loop watchdogs {args.loop_timeout:g} s" if args.loop_timeout else "the nodes' own watchdogs"
        print(f"fault injection: {args.n} per scenario, nodes SCHED_FIFO 50, {timeouts}, "
              f"{'no CPU hog' if args.no_hog else 'two busy processes beside them'} on {os.cpu_count()} cores\n")
        figures = run(names, args.n, loop_timeout_s=args.loop_timeout)
    finally:
        for hog in hogs:
            hog.kill()
    print(f"{'scenario':<26} {'n':>4} {'median ms':>10} {'p99 ms':>8} {'max ms':>8}  target p99 <= "
          f"{1e3 * TARGET_S:g} ms")
    summary: dict[str, object] = {"target_ms": 1e3 * TARGET_S}
    met = 0
    timed = 0
    rows = []
    checked: list[tuple[str, bool, str]] = []
    for name, f in figures.items():
        extra = {k: (f"median {1e3 * float(np.median(v)):.0f} ms" if k.endswith("_s") and isinstance(v, list) and v
                     else v) for k, v in f.items() if k not in ("times_s", "report_times_s", "target_met", "target")}
        rows.append((name, f["times_s"], extra))
        if "target_met" in f:   # a target that is not a time (the stray: none of its commands taken)
            checked.append((name, bool(f["target_met"]) and not f.get("failed"), f["target"]))
        if f.get("report_times_s"):   # the same injections: the node's /diagnostics at ERROR
            rows.append((f"{name}_report", f["report_times_s"], {}))
    for name, times, extra in rows:
        f = {"times_s": times}
        median, p99, worst = _stats(f["times_s"])
        if f["times_s"]:
            timed += 1
            met += p99 <= 1e3 * TARGET_S
            print(f"{name:<26} {len(f['times_s']):>4} {median:>10.2f} {p99:>8.2f} {worst:>8.2f}"
                  f"  {'met' if p99 <= 1e3 * TARGET_S else 'NOT met'} {extra or ''}")
            summary.update({f"{name}_median_ms": round(median, 3), f"{name}_p99_ms": round(p99, 3),
                            f"{name}_max_ms": round(worst, 3)})
            summary.update({f"{name}_{k}": v for k, v in extra.items() if k.startswith(("redone_", "sims_")) or k.endswith("_ms")})
            if figures.get(name, {}).get("host_stolen_s"):   # (for information: those injections were redone)
                summary[f"{name}_host_stolen_max_ms"] = round(1e3 * max(figures[name]["host_stolen_s"]), 1)
        else:
            print(f"{name:<26} {'-':>4} {'':>10} {'':>8} {'':>8}  {extra}")
            summary.update({f"{name}_{k}": v for k, v in extra.items() if not str(v).startswith("median ")})
            summary.update({f"{name}_{k[:-2]}_median_ms": round(1e3 * float(np.median(v)), 1)
                            for k, v in figures[name].items() if k.endswith("_s") and isinstance(v, list) and v})
    for name, ok, target in checked:
        print(f"{name:<26} target: {target}: {'met' if ok else 'NOT met'}")
        summary[f"{name}_target_met"] = ok
    summary.update(targets_met=met + sum(ok for _, ok, _ in checked), targets_total=timed + len(checked))
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
