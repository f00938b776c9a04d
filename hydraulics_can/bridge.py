"""The CAN bridge without ROS: rig sensor frames -> samples, commands -> rig command frames,
and every safety decision on the way (:class:`Bridge`); ``bridge_node`` is its ROS adapter.

A bus thread takes the rig's frames off the bus as they arrive and hands each complete
sensor sample on at once (``on_sample``), stamped with the kernel receive time of its
last frame. A command goes out as a command frame at once (:meth:`Bridge.request_command`);
the owner's 1 ms tick (:meth:`Bridge.tick`) sends one only when none went out for 1.5
periods (the safe state when commands stopped); a status frame that reports the rig's
fault or E-stop makes the bus thread send the safe frame as soon as it has read the frames
queued with it. Where the interface has a file descriptor
(socketcan, udp_multicast), the bus thread also sends the command frames: it waits in
``select`` on the bus and on a wake-up socket that :meth:`Bridge.request_command` writes
to, so all bus I/O and encoding runs in one thread and the callers only validate. (With
the executor sending, a frame that arrived during a command callback waited for the whole
callback: CPython hands the GIL back to the thread that releases it briefly, e.g. for
``sendto``.) Other interfaces: ``recv`` with a timeout in the bus thread, sends from the
caller.

A command is taken whole or refused (:class:`hydraulics_hil.commands.CommandGate`: every
command signal, finite, in range, not older by its stamp than ``command_timeout_s``). The
bridge arms (:class:`hydraulics_hil.commands.Arming`, requested by the owner) only while
the rig is alive and not in fault (:meth:`Bridge.rig_refusal`); it then sends the rig its
heartbeat asking to arm (HOST_HEARTBEAT) and the commands. A command timeout (monotonic
wall clock), a lost rig heartbeat, the bus lost, a rig fault or E-stop, a jump of the
rig's status counter latch the safe state until a reset (``on_fault``, passed on to the
rig by :meth:`Bridge.on_reset`). The frame carries the safe state of the signal table
whenever the bridge is not armed, the rig's heartbeat is missing, or the command is stale
or invalid: judged per frame, before the tick latches it. Every frame that does not
decode is counted by reason, never fatal. Kernel filters pass only the DBC's rig frames.
On bus errors (interface down, bus-off) it closes the bus and reconnects with backoff.
"""
from __future__ import annotations

import os
import select
import socket
import threading
import time
from collections.abc import Callable

import can

from hydraulics_can.link import RigLink, enlarge_receive_buffer, prefilter_by_id
from hydraulics_can.protocol import HOST_ARM, HOST_IDLE, HOST_RESET, STATE_FAULT, RigProtocol, is_malformed_frame
from hydraulics_hil.commands import Arming, CommandGate

DRAIN_MAX = 64      # frames read in one pass of the bus thread before a due command frame (~20 rig cycles)
MAX_BACKOFF_S = 2.0  # longest wait between reconnect attempts (0.1 s, doubling)
FIRST_BACKOFF_S = 0.1
RESET_S = 0.1        # a reset request goes to the rig in the heartbeats of this long
SEND_TIMEOUT_S = 0.005


def _no_log(level: str, message: str, throttle_s: float) -> None:
    pass


class Bridge:
    """The bridge's state and bus loop.

    Args:
        protocol: the rig protocol (its signal table names the commands and samples).
        interface, channel, bitrate: the python-can bus.
        rate_hz: command frame rate while no command comes [Hz].
        heartbeat_timeout_s: rig status older than this: rig lost, only the safe state [s].
        cycle_window_s: a sensor cycle's frames arrive within this time of its first [s]; None: off.
        command_timeout_s: no valid command for this long while armed: the safe state,
            latched; a command older than this by its stamp is refused [s].
        heartbeat_period_s: period of the host heartbeat frame [s].
        on_sample: ``(receive time [s], {signal: value})`` for each complete sample (bus thread).
        log: ``(level, message, throttle [s])``, level ``info`` or ``error``.
        clock: monotonic wall clock [s] (the gate's, the watchdogs', the reconnect backoff).
        wall_clock: wall-clock time [s], as the bus's receive stamps.
    """

    def __init__(self, protocol: RigProtocol, *, interface: str, channel: str, bitrate: int = 1_000_000,
                 rate_hz: float = 1000.0, heartbeat_timeout_s: float = 0.05, cycle_window_s: float | None = 0.001,
                 command_timeout_s: float = 0.02, heartbeat_period_s: float = 0.01,
                 on_sample: Callable[[float, dict[str, float]], None] | None = None,
                 log: Callable[[str, str, float], None] = _no_log,
                 clock: Callable[[], float] = time.monotonic, wall_clock: Callable[[], float] = time.time) -> None:
        self.protocol = protocol
        self.interface, self.channel, self.bitrate = interface, channel, int(bitrate)
        self.link = RigLink(protocol, heartbeat_timeout_s, cycle_window_s or None)
        self.period = 1.0 / rate_hz
        self.gate = CommandGate(protocol.table, command_timeout_s)
        self.arming = Arming()
        self.on_fault: Callable[[str], object] = self.arming.fault   # the owner's latch (it reports)
        self.on_sample = on_sample or (lambda stamp, values: None)
        self.log = log
        self.clock, self.wall_clock = clock, wall_clock
        self.heartbeat_period = heartbeat_period_s
        self.last_heartbeat = -float("inf")   # when the last host heartbeat frame went out [s, clock]
        self.reset_until = -float("inf")      # the heartbeats ask the rig to reset until then [s, clock]
        self._last_check: float | None = None
        self.ticks = 0
        self.bus: can.BusABC | None = None
        self.reconnects = 0
        self.bus_errors = 0
        self.next_connect = -float("inf")
        self.backoff = FIRST_BACKOFF_S
        self.safe_frames = 0
        self.sent = 0
        self.last_sent = -float("inf")
        self.lock = threading.Lock()  # the link's and the gate's state: bus thread vs callers
        # one command frame at a time, in counter order (a tripped rig makes the bus thread
        # send where the callers send too)
        self.send_lock = threading.Lock()
        self.send_now = False  # the rig's status turned to fault or E-stop: a safe frame at once
        # what the rig's side told while the bridge was armed, for the tick to latch (even if
        # the controller disarmed meanwhile: a lost heartbeat still needs a reset)
        self.faults_while_armed: list[str] = []
        self.armed_seen = -float("inf")   # the last time the bridge was seen armed [s, clock]
        # callers wake the bus thread to send a command frame (where bus_thread_sends:
        # interfaces with a file descriptor)
        self.wake_rx, self.wake_tx = socket.socketpair()
        self.wake_rx.setblocking(False)
        self.wake_tx.setblocking(False)
        self.bus_thread_sends = False
        self.behind = False    # the bus thread's last drain left frames queued (a backlog)
        self.read_up_to = 0.0  # every frame received before this wall-clock time has been read [s]
        self.reader: threading.Thread | None = None
        self.reader_stop = threading.Event()
        self.reader_error: Exception | None = None

    # --- the bus --------------------------------------------------------------------------
    @property
    def rig_ids(self) -> list[int]:
        return [m.frame_id for m in self.protocol.db.messages if m.senders == ["RIG"]]

    def connect(self) -> bool:
        """Open the bus and start its thread; on failure, retry after the backoff (returns whether it opened)."""
        rig_ids = self.rig_ids
        filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in rig_ids]
        try:
            self.bus = can.Bus(interface=self.interface, channel=self.channel, bitrate=self.bitrate,
                               can_filters=filters, receive_own_messages=False)
            enlarge_receive_buffer(self.bus)
            prefilter_by_id(self.bus, rig_ids)   # (udp_multicast: its own frames come back)
            self.reader_error = None
            self.behind = False
            self.reader_stop = threading.Event()
            self.bus_thread_sends = bus_fileno(self.bus) is not None
            loop = self.serve_bus if self.bus_thread_sends else self.read_frames
            self.reader = threading.Thread(target=self.bus_thread, args=(loop, self.bus, self.reader_stop),
                                           name="can_bus", daemon=True)
            self.reader.start()
            self.log("info", f"CAN {self.interface}:{self.channel} open, filters {[hex(i) for i in rig_ids]}", 0.0)
            return True
        except (can.CanError, OSError, ValueError) as error:
            self.bus = None
            self.next_connect = self.clock() + self.backoff
            self.log("error", f"cannot open CAN {self.channel}: {error}; retry in {self.backoff:.1f} s", 5.0)
            self.backoff = min(2 * self.backoff, MAX_BACKOFF_S)
            return False

    def bus_thread(self, loop, bus: can.BusABC, stop: threading.Event) -> None:
        """The bus thread: ``loop(bus, stop)`` (:meth:`serve_bus` or :meth:`read_frames`) at
        the thread's priority, until ``stop`` or a bus error (left in ``reader_error`` for
        the tick to reconnect)."""
        raise_reader_priority()
        try:
            loop(bus, stop)
        except Exception as error:  # noqa: BLE001 - any failure: the tick reconnects, never a silent stall
            if not stop.is_set():
                self.reader_error = error

    def read_frames(self, bus: can.BusABC, stop: threading.Event) -> None:
        """Bus loop of an interface without a file descriptor: frames -> link -> samples
        (the callers send the command frames)."""
        while not stop.is_set():
            message = self.receive(bus, 0.05)
            if message is not None:
                self.on_frame(message)
            if self.send_now:
                self.send_command(bus)

    def serve_bus(self, bus: can.BusABC, stop: threading.Event) -> None:
        """Bus loop of an interface with a file descriptor: frames in (first, when both
        are due) and command frames out."""
        fd = bus_fileno(bus)
        while not stop.is_set():
            ready, _, _ = select.select([fd, self.wake_rx], [], [], 0.05)
            self.drain(bus, fd)
            woken = self.wake_rx in ready
            if woken:
                try:
                    self.wake_rx.recv(4096)   # any number of wake-ups: one frame, the newest command
                except BlockingIOError:
                    pass
            if woken or self.send_now:
                self.send_command(bus)

    def drain(self, bus: can.BusABC, fd: int) -> None:
        """The frames queued on ``fd`` (at most DRAIN_MAX, so that a due command frame is not
        held up), before the next command frame goes out, whose heartbeat check then sees
        the rig's newest status; ``read_up_to`` is the wall-clock time up to which every
        frame received has been read. The heartbeat is judged at that time, not at the
        send's: a preemption between the two is this host's delay, not the rig's silence.
        (One frame per pass, with a command frame between every two, a backlog after a
        stall of this process drained at half the speed.)"""
        for _ in range(DRAIN_MAX):
            checked = self.wall_clock()
            if not select.select([fd], [], [], 0)[0]:
                self.read_up_to, self.behind = checked, False
                return
            message = self.receive(bus, 0)   # (None: a frame dropped by a software filter, or malformed)
            if message is not None:
                self.on_frame(message)
        self.behind = True   # frames still queued: the heartbeat is judged by the stamps read so far

    def receive(self, bus: can.BusABC, timeout: float) -> can.Message | None:
        """The next frame, or None. A frame the interface cannot even hand over (python-can
        refuses e.g. a classic frame of 12 bytes with ValueError) is counted, not a bus
        error: a bus error (CanError, OSError) propagates, and the bus is reopened."""
        try:
            return bus.recv(timeout)
        except Exception as error:  # noqa: BLE001 - sorted below: one bad frame, or the bus
            if not is_malformed_frame(error):
                raise
            with self.lock:
                self.link.rejected["malformed_frame"] += 1
            return None

    def on_frame(self, message: can.Message) -> None:
        self.backoff = FIRST_BACKOFF_S  # frames flow: the next failure starts the backoff afresh
        with self.lock:
            sample = self.link.on_message(message)
            if self.link.events:   # (5,000 frames/s: the rest only when the frame told something)
                self._collect_events()
            if self.link.tripped:
                # the rig reports its fault or E-stop: the safe frame goes out as soon as
                # this pass of the bus is read, not with the next command or tick
                self.link.tripped, self.send_now = False, True
        if sample is not None:
            self.on_sample(*sample)

    def _collect_events(self) -> None:
        """(With ``lock`` held; at every command frame and tick, and for a frame that raised
        an event.) The link's events since the last call, kept if the bridge was armed
        within the heartbeat timeout: a loss is seen a timeout after the rig fell silent,
        and the controller may have disarmed meanwhile (its own sensor timeout)."""
        now = self.clock()
        if self.arming.armed:
            self.armed_seen = now
        events = self.link.take_events()
        if events and now - self.armed_seen <= self.link.heartbeat_timeout:
            self.faults_while_armed += events

    def stop_reader(self) -> None:
        self.reader_stop.set()
        if self.reader is not None and self.reader is not threading.current_thread():
            self.reader.join(timeout=1.0)
        self.reader = None

    def drop_bus(self, error: Exception) -> None:
        self.bus_errors += 1
        self.log("error", f"CAN error: {error}; reconnecting", 1.0)
        self.stop_reader()
        with self.lock:
            self.link.discard_partial_cycle()
        try:
            self.bus.shutdown()
        except Exception:  # noqa: BLE001 - the bus is already broken; nothing more to do
            pass
        self.bus = None
        self.reconnects += 1
        self.next_connect = self.clock() + self.backoff
        self.backoff = min(2 * self.backoff, MAX_BACKOFF_S)  # an interface that opens but fails at once

    def close(self) -> None:
        self.stop_reader()
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None
        self.wake_rx.close()
        self.wake_tx.close()

    # --- the command path -----------------------------------------------------------------
    def rig_refusal(self) -> str | None:
        """Why the bridge may not arm now, by the rig's side (None: it may)."""
        if self.bus is None:
            return "bus_down"
        with self.lock:
            alive = self.link.rig_alive(self.bus_time(), self.behind)
            self._collect_events()
            if not alive:
                return "rig_heartbeat_lost"
            if self.link.rig_state == STATE_FAULT or self.link.rig_estop:
                return "rig_in_fault"
        return None

    def on_reset(self) -> None:
        """A reset request: passed on to the rig in the heartbeats of the next RESET_S (the
        owner resets the bridge's own latch)."""
        self.reset_until = self.clock() + RESET_S

    def bus_time(self) -> float:
        """Wall-clock time as the bus's receive stamps: up to when every frame has been read."""
        return self.read_up_to if self.bus_thread_sends else self.wall_clock()

    def tick(self) -> None:
        """The owner's periodic call (every period): reconnect, latch faults, and keep the
        frames (and the safe state) going when no command came."""
        self.ticks += 1
        if self.bus is not None and self.reader_error is not None:
            self.drop_bus(self.reader_error)
        self.check_faults()
        if self.bus is None:
            if self.clock() >= self.next_connect:
                self.connect()
            return
        if self.clock() - self.last_sent >= 1.5 * self.period:
            self.request_command()

    def check_faults(self) -> str | None:
        """The latches, once per tick: while armed, a command timeout, the rig's heartbeat
        lost, the bus lost; and what the rig's status frames told (its fault or E-stop, a
        jump of its counter). Returns the reason latched now, or None. (The frames
        themselves carry the safe state from the moment a condition holds:
        :meth:`send_command` judges it per frame.)"""
        now = self.clock()
        # after a stall of this process the commands that came meanwhile are still queued
        # behind this tick: its frames carry the safe state meanwhile, the next tick judges
        stalled = self._last_check is not None and now - self._last_check > 0.5 * self.gate.timeout_s
        self._last_check = now
        with self.lock:
            self._collect_events()
            events, self.faults_while_armed = self.faults_while_armed, []
            armed = self.arming.armed
            stale = self.gate.is_stale(now) and not stalled
            lost = self.bus is not None and self.link.last_status_time is not None and not self.link.alive
        if armed:
            reason = ("bus_down" if self.bus is None else "rig_heartbeat_lost" if lost
                      else "command_timeout" if stale else events[0] if events else None)
        else:   # what the rig told while armed, disarmed since (by the controller's request)
            reason = events[0] if events else None
        if reason is not None:
            self.on_fault(reason)
        return reason

    def request_command(self) -> None:
        """A command frame now: by the bus thread where it sends, else from here."""
        if self.bus is None:
            return
        if not self.bus_thread_sends:
            try:
                self.send_command(self.bus)
            except (can.CanError, OSError) as error:
                self.drop_bus(error)
            return
        try:
            self.wake_tx.send(b"\0")
        except BlockingIOError:
            pass   # wake-ups pending already: the bus thread sends the newest command anyway

    def send_command(self, bus: can.BusABC) -> None:
        """One command frame: the gate's command, or the safe state when it is stale,
        invalid, disarmed, or the rig's heartbeat is missing or it reports a fault or
        E-stop. Raises the bus's error."""
        with self.send_lock:
            self.send_now = False
            self._send_command(bus)

    def _send_command(self, bus: can.BusABC) -> None:
        # the bus timestamps are wall-clock (kernel receive time); the bus thread has read
        # every frame received up to read_up_to
        now_bus = self.bus_time()
        now = self.clock()
        beat = None
        with self.lock:
            # the rig's own fault or E-stop as its newest status says: safe at once (the
            # tick latches it)
            live = (self.arming.armed and not self.gate.is_stale(now) and self.link.rig_state != STATE_FAULT
                    and not self.link.rig_estop)
            command = dict(zip(self.gate.names, self.gate.values)) if live else None
            frame, safe = self.link.command_frame(command, now_bus, self.behind)
            self._collect_events()
            if now - self.last_heartbeat >= self.heartbeat_period:
                self.last_heartbeat = now
                state = (HOST_ARM if self.arming.armed and not safe else HOST_RESET if now < self.reset_until
                         else HOST_IDLE)
                beat = self.link.heartbeat_frame(state)
        bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False),
                 timeout=SEND_TIMEOUT_S)
        if beat is not None:
            bus.send(can.Message(arbitration_id=beat.arbitration_id, data=beat.data, is_extended_id=False),
                     timeout=SEND_TIMEOUT_S)
        self.last_sent = now
        self.sent += 1
        self.safe_frames += safe

    # --- the report -----------------------------------------------------------------------
    def report(self) -> tuple[str, str, dict[str, object]]:
        """(level, message, values) of the bridge's state now, for /diagnostics."""
        with self.lock:
            alive = self.bus is not None and self.link.rig_alive(self.bus_time(), self.behind)   # judged now
            self._collect_events()
            stale = self.gate.is_stale(self.clock())
        link = self.link
        values = {"bus_open": self.bus is not None, "rig_alive": alive, "rig_state": link.rig_state,
                  "rig_estop": link.rig_estop, "command_stale": stale, **self.arming.summary(),
                  "rig_faults": link.rig_faults, "samples": link.samples, "frames_sent": self.sent,
                  "lost_rig_cycles": link.lost_cycles,
                  "safe_frames_sent": self.safe_frames, "heartbeat_losses": link.heartbeat_losses,
                  "rig_safe_entries": link.rig_safe_entries,
                  "status_gap_max_ms": round(link.status_gap_max * 1e3, 3),
                  "error_frames": link.error_frames, "bus_errors": self.bus_errors, "reconnects": self.reconnects,
                  **{f"rejected_{k}": v for k, v in sorted(link.rejected.items())},
                  **{f"rejected_command_{k}": v for k, v in sorted(self.gate.rejected.items())}}
        if self.bus is None:
            level, message = "error", "CAN bus down: reconnecting"
        elif not alive:
            level, message = "error", "rig heartbeat lost: sending only the safe state"
        elif self.arming.state == "fault":
            level, message = "error", f"FAULT latched ({self.arming.fault_reason}): safe state until a reset"
        elif link.rig_state == STATE_FAULT or link.rig_estop:
            level, message = "error", "rig in fault or E-stop: safe state until a reset"
        elif not self.arming.armed:
            level, message = "warn", "rig link up, disarmed: safe state, waiting for the controller's arm request"
        elif stale:
            level, message = "error", "no valid command: safe state"
        else:
            level, message = "ok", "rig link up"
        return level, message, values


def bus_fileno(bus: can.BusABC) -> int | None:
    """The bus's file descriptor to wait on, or None where the interface has none."""
    try:
        fd = bus.fileno()
    except (NotImplementedError, AttributeError, OSError):
        return None
    return fd if isinstance(fd, int) and fd >= 0 else None


def raise_reader_priority() -> None:
    """On SCHED_FIFO (``HIL_RT_PRIORITY``), one priority level above the process's other
    threads (executor, DDS) for the calling reader thread: a frame is taken off the socket
    as soon as it arrives instead of waiting for the executor's turn on the core
    (``./hil bench can --realtime 50`` measures the CAN-to-topic latency). Normal
    scheduling: nothing changes."""
    if os.sched_getscheduler(0) != os.SCHED_FIFO:
        return
    level = min(os.sched_getparam(0).sched_priority + 1, os.sched_get_priority_max(os.SCHED_FIFO))
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(level))   # pid 0: this thread only (Linux)
