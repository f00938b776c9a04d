"""CAN bridge node: rig sensor frames -> sensor topic, command topic -> rig command frames.

A bus thread takes the rig's frames off the bus as they arrive and publishes
each complete sensor sample at once, stamped with the kernel receive time of
its last frame. A command from the topic goes out as a command frame at once;
the 1 ms timer sends one only when none went out for 1.5 periods (the safe
state when commands stopped). Where the interface has a file descriptor
(socketcan, udp_multicast), the bus thread also sends the command frames: it
waits in ``select`` on the bus and on a wake-up socket that the executor's
callbacks write to, so all bus I/O and encoding runs in one thread and the
executor's callbacks only validate. (With the executor sending, a frame that
arrived during a command callback waited for the whole callback: CPython hands
the GIL back to the thread that releases it briefly, e.g. for ``sendto``.)
Other interfaces: ``recv`` with a timeout in the bus thread, sends from the
executor. The command topic is read for its newest message only (depth 1), and a
command is taken whole or refused (:class:`hydraulics_hil.commands.CommandGate`:
every command signal, finite, in range, not older by its stamp than
``command_timeout_s``). The bridge arms on the authorised controller's arm
request while nobody else publishes commands, its commands are fresh and the
rig is alive and not in fault; it then sends the rig its heartbeat asking to
arm (HOST_HEARTBEAT, 100 Hz) and the controller's commands. A command timeout
(monotonic wall clock), a lost rig heartbeat, a rig fault or E-stop, a jump of
the rig's status counter or an unauthorised publisher while armed latch the
safe state until a reset (``/hydraulics/reset``, passed on to the rig). The
frame carries the safe state of the signal table whenever the bridge is not
armed, the rig's heartbeat is missing, or the command is stale or invalid.
Every frame that does not decode is counted by reason, never fatal. Kernel
filters pass only the DBC's rig frames. On bus errors (interface down, bus-off)
it closes the bus and reconnects with backoff; all of it is counted on
``/diagnostics``, which is also published at once on every arm-state change.
"""
from __future__ import annotations

import os
import select
import socket
import threading
import time

import can
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState

from hydraulics_can.link import RigLink, enlarge_receive_buffer, prefilter_by_id
from hydraulics_can.protocol import HOST_ARM, HOST_IDLE, HOST_RESET, STATE_FAULT, RigProtocol, is_malformed_frame
from hydraulics_hil.commands import Arming, CommandGate
from hydraulics_hil.ros import (DIAGNOSTIC_QOS, LATEST_QOS, PUBLISH_QOS, CommandGuard, SignalPublisher,
                                declare_parameters, diagnostic_array, run_node)
from hydraulics_hil.signals import load_signal_table

PARAMETERS = {
    "interface": ("socketcan", "python-can interface: socketcan, udp_multicast, virtual, ..."),
    "channel": ("vcan0", "CAN channel (e.g. vcan0, can0, or a multicast group for udp_multicast)"),
    "bitrate": (1000000, "bit rate [bit/s] (where the interface sets it)"),
    "rate_hz": (1000.0, "bridge cycle and command frame rate [Hz]"),
    "heartbeat_timeout_s": (0.05, "rig status older than this: rig lost, only the safe state is sent [s]"),
    "cycle_window_s": (0.001, "a sensor cycle's frames arrive within this time of its first (kernel stamps), "
                               "else it is rejected as incomplete: lost frames must not join two cycles [s]; 0: off"),
    "command_timeout_s": (0.02, "no valid command for this long while armed: the safe state, latched until a "
                                "reset [s, wall clock]; a command older than this by its stamp is refused"),
    "authorised_controller": ("/hydraulics_controller", "the only node (fully qualified name) that may command "
                                                         "and arm; any other publisher on the command or arm topic "
                                                         "is refused and reported"),
    "heartbeat_period_s": (0.01, "period of the host heartbeat frame to the rig [s]"),
    "diagnostics_period_s": (1.0, "period of /diagnostics [s]"),
    "dbc": ("rig.dbc", "DBC file of the rig protocol"),
}
DRAIN_MAX = 64      # frames read in one pass of the bus thread before a due command frame (~20 rig cycles)
MAX_BACKOFF_S = 2.0  # longest wait between reconnect attempts (0.1 s, doubling)
RESET_S = 0.1        # a reset request goes to the rig in the heartbeats of this long


class BridgeNode(Node):
    def __init__(self) -> None:
        super().__init__("hydraulics_can_bridge")
        self.cfg = declare_parameters(self, PARAMETERS)
        self.table = load_signal_table()
        self.protocol = RigProtocol(str(self.cfg["dbc"]), self.table)
        self.link = RigLink(self.protocol, float(self.cfg["heartbeat_timeout_s"]),
                            float(self.cfg["cycle_window_s"]) or None)
        self.period = 1.0 / float(self.cfg["rate_hz"])
        self.gate = CommandGate(self.table, float(self.cfg["command_timeout_s"]))
        self.arming = Arming()
        self.heartbeat_period = float(self.cfg["heartbeat_period_s"])
        self.last_heartbeat = 0.0   # when the last host heartbeat frame went out [s, monotonic]
        self.reset_until = 0.0      # the heartbeats ask the rig to reset until then [s, monotonic]
        self._last_check: float | None = None
        self.ticks = 0
        self.bus: can.BusABC | None = None
        self.reconnects = 0
        self.bus_errors = 0
        self.next_connect = 0.0
        self.backoff = 0.1
        self.safe_frames = 0
        self.sent = 0
        self.last_sent = 0.0
        self.lock = threading.Lock()  # the link's and the gate's state: bus thread vs executor
        # the executor wakes the bus thread to send a command frame (where
        # bus_thread_sends: interfaces with a file descriptor)
        self.wake_rx, self.wake_tx = socket.socketpair()
        self.wake_rx.setblocking(False)
        self.wake_tx.setblocking(False)
        self.bus_thread_sends = False
        self.behind = False   # the bus thread's last drain left frames queued (a backlog)
        self.read_up_to = 0.0  # every frame received before this wall-clock time has been read [s]
        self.reader: threading.Thread | None = None
        self.reader_stop = threading.Event()
        self.reader_error: Exception | None = None
        self.publisher = SignalPublisher(self, self.table.topics["sensors"], self.link.protocol.sensor_signal_names,
                                         PUBLISH_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTIC_QOS)
        self.guard = CommandGuard(self, self.table, self.gate, self.arming, str(self.cfg["authorised_controller"]),
                                  self.on_diagnostics, time.monotonic, refusal=self.rig_refusal,
                                  on_reset=self.on_reset)
        # newest command only: when this node falls behind, a backlog of commands would
        # reach the rig late
        self.guard.subscribe_commands(self.on_command, LATEST_QOS)
        self.create_timer(self.period, self.on_tick)
        self.create_timer(float(self.cfg["diagnostics_period_s"]), self.on_diagnostics)
        self.connect()

    def connect(self) -> None:
        rig_ids = [m.frame_id for m in self.protocol.db.messages if m.senders == ["RIG"]]
        filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in rig_ids]
        try:
            self.bus = can.Bus(interface=str(self.cfg["interface"]), channel=str(self.cfg["channel"]),
                               bitrate=int(self.cfg["bitrate"]), can_filters=filters, receive_own_messages=False)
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
            self.get_logger().info(f"CAN {self.cfg['interface']}:{self.cfg['channel']} open, "
                                   f"filters {[hex(i) for i in rig_ids]}")
        except (can.CanError, OSError, ValueError) as error:
            self.bus = None
            self.next_connect = time.monotonic() + self.backoff
            self.get_logger().error(f"cannot open CAN {self.cfg['channel']}: {error}; retry in {self.backoff:.1f} s",
                                    throttle_duration_sec=5.0)
            self.backoff = min(2 * self.backoff, MAX_BACKOFF_S)

    def bus_thread(self, loop, bus: can.BusABC, stop: threading.Event) -> None:
        """The bus thread: ``loop(bus, stop)`` (:meth:`serve_bus` or :meth:`read_frames`) at
        the thread's priority, until ``stop`` or a bus error (left in ``reader_error`` for
        the executor to reconnect)."""
        raise_reader_priority()
        try:
            loop(bus, stop)
        except Exception as error:  # noqa: BLE001 - any failure: the executor reconnects, never a silent stall
            if not stop.is_set():
                self.reader_error = error

    def read_frames(self, bus: can.BusABC, stop: threading.Event) -> None:
        """Bus loop of an interface without a file descriptor: frames -> link -> sensor
        topic (the executor sends the command frames)."""
        while not stop.is_set():
            message = self.receive(bus, 0.05)
            if message is not None:
                self.on_frame(message)

    def serve_bus(self, bus: can.BusABC, stop: threading.Event) -> None:
        """Bus loop of an interface with a file descriptor: frames in (first, when both
        are due) and command frames out."""
        fd = bus_fileno(bus)
        while not stop.is_set():
            ready, _, _ = select.select([fd, self.wake_rx], [], [], 0.05)
            self.drain(bus, fd)
            if self.wake_rx in ready:
                try:
                    self.wake_rx.recv(4096)   # any number of wake-ups: one frame, the newest command
                except BlockingIOError:
                    pass
                self.send_command(bus)

    def drain(self, bus: can.BusABC, fd: int) -> None:
        """The frames queued on ``fd`` (at most DRAIN_MAX, so that a due command frame is not
        held up), before the next command frame goes out, whose heartbeat check then sees
        the rig's newest status; ``read_up_to`` is the wall-clock time up to which every
        frame received has been read. The heartbeat is judged at that time, not at the
        send's: a preemption between the two is this host's delay, not the rig's silence
        (judged at the send, a loaded run saw a running rig lost, its status frames never
        more than 25 ms apart). (One frame per pass, with a command frame between every
        two, a backlog after a stall of this process drained at half the speed.)"""
        for _ in range(DRAIN_MAX):
            checked = time.time()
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
        self.backoff = 0.1  # frames flow: the next failure starts the backoff afresh
        with self.lock:
            sample = self.link.on_message(message)
        if sample is not None:
            stamp, values = sample
            self.publisher.publish([values[n] for n in self.publisher.names],
                                   Time(nanoseconds=int(stamp * 1e9)).to_msg())

    def stop_reader(self) -> None:
        self.reader_stop.set()
        if self.reader is not None and self.reader is not threading.current_thread():
            self.reader.join(timeout=1.0)
        self.reader = None

    def drop_bus(self, error: Exception) -> None:
        self.bus_errors += 1
        self.get_logger().error(f"CAN error: {error}; reconnecting", throttle_duration_sec=1.0)
        self.stop_reader()
        with self.lock:
            self.link.discard_partial_cycle()
        try:
            self.bus.shutdown()
        except Exception:  # noqa: BLE001 - the bus is already broken; nothing more to do
            pass
        self.bus = None
        self.reconnects += 1
        self.next_connect = time.monotonic() + self.backoff
        self.backoff = min(2 * self.backoff, MAX_BACKOFF_S)  # an interface that opens but fails at once

    def on_command(self, msg: JointState) -> None:
        with self.lock:
            reason = self.guard.on_command(msg)
        if reason:
            self.get_logger().warning(f"command refused ({reason})", throttle_duration_sec=1.0)
        elif self.bus is not None:
            self.request_command()  # at once

    def rig_refusal(self) -> str | None:
        """Why the bridge may not arm now, by the rig's side (None: it may)."""
        if self.bus is None:
            return "bus_down"
        with self.lock:
            if not self.link.rig_alive(self.bus_time(), self.behind):
                return "rig_heartbeat_lost"
            if self.link.rig_state == STATE_FAULT or self.link.rig_estop:
                return "rig_in_fault"
        return None

    def on_reset(self) -> None:
        self.reset_until = time.monotonic() + RESET_S   # the rig's latch too

    def bus_time(self) -> float:
        """Wall-clock time as the bus's receive stamps: up to when every frame has been read."""
        return self.read_up_to if self.bus_thread_sends else time.time()

    def on_tick(self) -> None:
        self.ticks += 1
        if self.bus is not None and self.reader_error is not None:
            self.drop_bus(self.reader_error)
        self.check_faults()
        if self.bus is None:
            if time.monotonic() >= self.next_connect:
                self.connect()
            return
        if time.monotonic() - self.last_sent >= 1.5 * self.period:
            self.request_command()  # no command came: keep the frames (and the safe state) going

    def check_faults(self) -> None:
        """The latches of the executor side, once per tick: while armed, a command timeout,
        the rig's heartbeat lost, the bus lost; and what the rig's status frames told (its
        fault or E-stop, a jump of its counter). (The frames themselves carry the safe state
        from the moment a condition holds: :meth:`send_command` judges it per frame.)"""
        now = time.monotonic()
        # after a stall of this node the commands that came meanwhile are still queued behind
        # this tick: its frames carry the safe state meanwhile, the next tick judges
        stalled = self._last_check is not None and now - self._last_check > 0.5 * self.gate.timeout_s
        self._last_check = now
        with self.lock:
            events = self.link.take_events()
            armed = self.arming.armed
            stale = self.gate.is_stale(now) and not stalled
            lost = self.bus is not None and self.link.last_status_time is not None and not self.link.alive
        if not armed:
            return
        reason = ("bus_down" if self.bus is None else "rig_heartbeat_lost" if lost
                  else "command_timeout" if stale else events[0] if events else None)
        if reason is not None:
            self.guard.fault(reason)

    def request_command(self) -> None:
        """A command frame now: by the bus thread where it sends, else from here."""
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
        """One command frame: the topic's command, or the safe state when it is stale,
        invalid, or the rig's heartbeat is missing. Raises the bus's error."""
        # the bus timestamps are wall-clock (kernel receive time); the bus thread has read
        # every frame received up to read_up_to
        now_bus = self.bus_time()
        now = time.monotonic()
        beat = None
        with self.lock:
            # the rig's own fault or E-stop as its newest status says: safe at once (the
            # executor latches it on its next tick)
            live = (self.arming.armed and not self.gate.is_stale(now) and self.link.rig_state != STATE_FAULT
                    and not self.link.rig_estop)
            command = dict(zip(self.gate.names, self.gate.values)) if live else None
            frame, safe = self.link.command_frame(command, now_bus, self.behind)
            if now - self.last_heartbeat >= self.heartbeat_period:
                self.last_heartbeat = now
                state = (HOST_ARM if self.arming.armed and not safe else HOST_RESET if now < self.reset_until
                         else HOST_IDLE)
                beat = self.link.heartbeat_frame(state)
        bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False),
                 timeout=0.005)
        if beat is not None:
            bus.send(can.Message(arbitration_id=beat.arbitration_id, data=beat.data, is_extended_id=False),
                     timeout=0.005)
        self.last_sent = now
        self.sent += 1
        self.safe_frames += safe

    def on_diagnostics(self) -> None:
        with self.lock:
            alive = self.bus is not None and self.link.rig_alive(self.bus_time(), self.behind)   # judged now
            stale = self.gate.is_stale(time.monotonic())
        values = {"bus_open": self.bus is not None, "rig_alive": alive, "rig_state": self.link.rig_state,
                  "rig_estop": self.link.rig_estop, "command_stale": stale, **self.guard.summary(),
                  "rig_faults": self.link.rig_faults, "samples": self.link.samples, "frames_sent": self.sent,
                  "lost_rig_cycles": self.link.lost_cycles,
                  "safe_frames_sent": self.safe_frames, "heartbeat_losses": self.link.heartbeat_losses,
                  "rig_safe_entries": self.link.rig_safe_entries,
                  "status_gap_max_ms": round(self.link.status_gap_max * 1e3, 3),
                  "error_frames": self.link.error_frames, "bus_errors": self.bus_errors, "reconnects": self.reconnects,
                  **{f"rejected_{k}": v for k, v in sorted(self.link.rejected.items())},
                  **{f"rejected_command_{k}": v for k, v in sorted(self.gate.rejected.items())}}
        if self.bus is None:
            level, message = "error", "CAN bus down: reconnecting"
        elif not alive:
            level, message = "error", "rig heartbeat lost: sending only the safe state"
        elif self.arming.state == "fault":
            level, message = "error", f"FAULT latched ({self.arming.fault_reason}): safe state until a reset"
        elif self.link.rig_state == STATE_FAULT or self.link.rig_estop:
            level, message = "error", "rig in fault or E-stop: safe state until a reset"
        elif not self.arming.armed:
            level, message = "warn", "rig link up, disarmed: safe state, waiting for the controller's arm request"
        elif stale:
            level, message = "error", "no valid command: safe state"
        else:
            level, message = "ok", "rig link up"
        if self.guard.intruders:
            level = "error"
            message += f"; unauthorised publishers: {', '.join(self.guard.intruders)}"
        self.diagnostics.publish(diagnostic_array(self, "hydraulics_can: bridge", level, message, values))

    def destroy_node(self) -> None:
        self.stop_reader()
        if self.bus is not None:
            self.bus.shutdown()
        self.wake_rx.close()
        self.wake_tx.close()
        super().destroy_node()


def bus_fileno(bus: can.BusABC) -> int | None:
    """The bus's file descriptor to wait on, or None where the interface has none."""
    try:
        fd = bus.fileno()
    except (NotImplementedError, AttributeError, OSError):
        return None
    return fd if isinstance(fd, int) and fd >= 0 else None


def raise_reader_priority() -> None:
    """On SCHED_FIFO (``HIL_RT_PRIORITY``), one priority level above the node's other
    threads (executor, DDS) for the calling reader thread: a frame is taken off the
    socket as soon as it arrives instead of waiting for the executor's turn on the core.
    (``./hil bench can --realtime 50``: CAN-to-topic median 0.17-0.18 ms without it,
    0.13-0.14 ms with it, 2-3 runs each.) Normal scheduling: nothing changes."""
    if os.sched_getscheduler(0) != os.SCHED_FIFO:
        return
    level = min(os.sched_getparam(0).sched_priority + 1, os.sched_get_priority_max(os.SCHED_FIFO))
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(level))   # pid 0: this thread only (Linux)


def main(args: list[str] | None = None) -> int:
    return run_node(BridgeNode, __doc__.strip().splitlines()[0], PARAMETERS, args)


if __name__ == "__main__":
    raise SystemExit(main())
