"""Host side of the rig link, without ROS: sensor frames in, command frames out.

Collects the sensor frames of a cycle into one sample (stamped with the kernel
receive time of its last frame), watches the rig's status frame as heartbeat,
counts every rejected frame by kind (a cycle whose frames come out of order or,
where a window is set, spread wider than one cycle is rejected as incomplete: the
sensor frames carry no cycle counter, and a gap of lost frames must not join two
cycles into one sample), and builds command frames that never carry
a command derived from stale or invalid data: when the rig's heartbeat is lost,
or the command given is stale or invalid, the frame carries the safe state.
"""
from __future__ import annotations

import math
from collections import Counter

import can

from hydraulics_can.protocol import RIG_STATUS, STATE_SAFE, Frame, ProtocolError, RigProtocol


class RigLink:
    """Args:
        protocol: the rig protocol.
        heartbeat_timeout_s: rig status older than this -> rig lost [s].
        cycle_window_s: the frames of one cycle arrive within this time of its first frame
            (receive timestamps) [s]; None: no window (lockstep runs, whose timestamps are
            wall-clock times of a simulated bus). The bridge sets it to its cycle period:
            a rig sends a cycle's frames back to back (3 frames: ~0.4 ms at 1 Mbit/s).
    """

    def __init__(self, protocol: RigProtocol, heartbeat_timeout_s: float = 0.05,
                 cycle_window_s: float | None = None) -> None:
        self.protocol = protocol
        self.heartbeat_timeout = heartbeat_timeout_s
        self.status_id = protocol.db.get_message_by_name(RIG_STATUS).frame_id
        self.last_frame_of_cycle = max(protocol.db.get_message_by_name(m).frame_id for m in protocol.sensor_messages)
        self.cycle_window = cycle_window_s
        self.pending: dict[str, float] = {}
        self.pending_since = 0.0     # receive time of the pending cycle's first frame [s]
        self.pending_last_id = -1    # the pending cycle's latest frame id (a cycle's ids ascend)
        self.rejected: Counter[str] = Counter()
        self.error_frames = 0
        self.samples = 0
        self.last_status_time: float | None = None
        self.last_frame_time = 0.0  # receive stamp of the newest frame read (any id) [s]
        self.status_gap_max = 0.0   # longest time between two status frames (receive stamps) [s]
        self.last_status_counter: int | None = None
        self.rig_state: int | None = None
        self.rig_faults = 0
        self.rig_safe_entries = 0    # status frames reporting the rig's safe state after another state
        self.counter = 0
        self.heartbeat_losses = 0
        self._alive = False

    def on_message(self, message: can.Message) -> tuple[float, dict[str, float]] | None:
        """Feed one received frame; returns ``(receive time [s], sample)`` when a cycle's
        sample is complete, else None."""
        if message.is_error_frame:
            self.error_frames += 1
            return None
        self.last_frame_time = max(self.last_frame_time, message.timestamp)
        try:
            if message.arbitration_id == self.status_id:
                self._on_status(message)
                return None
            values = self.protocol.decode_sensors(message.arbitration_id, bytes(message.data))
        except ProtocolError as error:
            self.rejected[error.kind] += 1
            return None
        frame_id = message.arbitration_id
        if self.pending and (frame_id <= self.pending_last_id or (
                self.cycle_window is not None and message.timestamp - self.pending_since > self.cycle_window)):
            # frames were lost between two cycles: the pending one cannot complete
            self.rejected["incomplete_cycle"] += 1
            self.pending = {}
        if not self.pending:
            self.pending_since = message.timestamp
        self.pending.update(values)
        self.pending_last_id = frame_id
        if frame_id == self.last_frame_of_cycle:
            complete = len(self.pending) == len(self.protocol.sensor_signal_names)
            sample, self.pending = self.pending, {}
            if not complete:
                self.rejected["incomplete_cycle"] += 1
                return None
            self.samples += 1
            return message.timestamp, sample
        return None

    def discard_partial_cycle(self) -> None:
        """Forget the frames of a cycle that did not complete (the bus was lost): frames
        after a reconnect belong to a later cycle, and completing the old one with them
        would publish one sample from two cycles (seen in the SocketCAN VM test: a
        sample stamped 1.76 s after its cycle's first frame, vcan0 down and up between)."""
        if self.pending:
            self.rejected["incomplete_cycle"] += 1
            self.pending = {}

    def _on_status(self, message: can.Message) -> None:
        raw = self.protocol.db.get_message_by_name(RIG_STATUS).decode(bytes(message.data))
        counter = int(raw["rig_counter"])
        if self.last_status_counter is not None and counter != (self.last_status_counter + 1) % 16:
            self.rejected["status_counter_jump"] += 1
        self.last_status_counter = counter
        if self.last_status_time is not None:
            # the rig's own silence, by receive stamps (a heartbeat loss without such a gap
            # was this host's lateness in reading the frames, not the rig's)
            self.status_gap_max = max(self.status_gap_max, message.timestamp - self.last_status_time)
        self.last_status_time = message.timestamp
        state = int(raw["rig_state"])
        if state == STATE_SAFE and self.rig_state not in (None, STATE_SAFE):
            # the rig went safe on its own (e.g. its command timeout): between two /diagnostics
            # reports only this count shows a short episode
            self.rig_safe_entries += 1
        self.rig_state = state
        self.rig_faults = int(raw["fault_bits"])

    @property
    def alive(self) -> bool:
        """The rig's state by the latest check of :meth:`rig_alive` (counts no loss)."""
        return self._alive

    def rig_alive(self, now: float, backlog: bool = False) -> bool:
        """Whether the rig's heartbeat is current at ``now`` (wall-clock time, as the
        receive stamps). ``backlog``: frames are still queued unread on the bus: this host
        is behind, and the rig is judged by the receive stamps of the frames read so far (a status
        older than the timeout against the newest frame read: lost; a rig that sends
        sensor frames but no status is still caught). (By the wall clock alone, a stall of
        the reader made a running rig look lost: 28 times in 5 s of a loaded CI run, the
        rig's status frames never more than 29 ms apart.)"""
        last = self.last_status_time
        alive = last is not None and (now - last <= self.heartbeat_timeout
                                      or (backlog and self.last_frame_time - last <= self.heartbeat_timeout))
        if self._alive and not alive:
            self.heartbeat_losses += 1
        self._alive = alive
        return alive

    def command_frame(self, command: dict[str, float] | None, now: float,
                      backlog: bool = False) -> tuple[Frame, bool]:
        """The next command frame and whether it carries the safe state. ``command`` is
        None when the host's command is stale; ``backlog`` as for :meth:`rig_alive`."""
        safe = (command is None or not self.rig_alive(now, backlog)
                or any(not math.isfinite(v) for v in command.values()))
        values = self.protocol.table.safe_command() if safe else command
        try:
            frame = self.protocol.encode_command(values, self.counter)
        except ProtocolError as error:  # an invalid command: count it, send the safe state
            self.rejected[f"command_{error.kind}"] += 1
            frame, safe = self.protocol.encode_command(self.protocol.table.safe_command(), self.counter), True
        self.counter = (self.counter + 1) % 16
        return frame, safe
