"""Host side of the rig link, without ROS: sensor frames in, command and heartbeat
frames out.

Collects the four sensor frames of a cycle (the same cycle counter, ids ascending,
each with a good checksum) into one sample stamped with the kernel receive time of
its last frame; a cycle with a frame missing, repeated or out of order, with mixed
counters, or (where a window is set) spread wider than one cycle is rejected as
incomplete, so lost or forged frames never make a sample. Watches the rig's status
frame as heartbeat (its checksum and rolling counter checked) and reports what the
host must act on: a rig in fault or E-stop, a jump of the status counter (a lost
or forged status frame). Every frame that does not decode is counted by reason
and never raises. Command frames never carry a command derived from stale or
invalid data: when the rig's heartbeat is lost, or the command given is stale or
invalid, the frame carries the safe state.
"""
from __future__ import annotations

import math
import socket
import struct
import sys
from collections import Counter
from collections.abc import Iterable

import can

from hydraulics_can.protocol import RIG_STATUS, STATE_FAULT, STATE_RUNNING, Frame, ProtocolError, RigProtocol
from hydraulics_hil.signals import CYCLE


class RigLink:
    """Args:
        protocol: the rig protocol.
        heartbeat_timeout_s: rig status older than this -> rig lost [s].
        cycle_window_s: the frames of one cycle arrive within this time of its first frame
            (receive timestamps) [s]; None: no window (lockstep runs, whose timestamps are
            wall-clock times of a simulated bus).
    """

    def __init__(self, protocol: RigProtocol, heartbeat_timeout_s: float = 0.05,
                 cycle_window_s: float | None = None) -> None:
        self.protocol = protocol
        self.heartbeat_timeout = heartbeat_timeout_s
        self.status_id = protocol.db.get_message_by_name(RIG_STATUS).frame_id
        self.sensor_ids = [protocol.db.get_message_by_name(m).frame_id for m in protocol.sensor_messages]
        self.cycle_window = cycle_window_s
        self.pending: dict[str, float] = {}
        self.pending_ids: list[int] = []     # the pending cycle's frame ids, in arrival order
        self.pending_counter = -1            # its cycle counter
        self.pending_since = 0.0             # receive time of its first frame [s]
        self.last_cycle_counter: int | None = None
        self.rejected: Counter[str] = Counter()
        self.error_frames = 0
        self.samples = 0
        self.lost_cycles = 0                 # cycles missing between two samples, by the counter
        # the rig's cycle count, unwrapped from the counter (each sample carries it as CYCLE:
        # the rig's own clock; 16 or more cycles lost at once are read as that count mod 16)
        self.cycle_index = 0
        self.last_status_time: float | None = None
        self.last_frame_time = 0.0  # receive stamp of the newest frame read (any id) [s]
        self.status_gap_max = 0.0   # longest time between two status frames (receive stamps) [s]
        self.last_status_counter: int | None = None
        self.rig_state: int | None = None
        self.rig_estop = False
        self.rig_faults = 0
        self.rig_safe_entries = 0    # status frames reporting a non-running state after running
        self.counter = 0
        self.heartbeat_counter = 0
        self.heartbeat_losses = 0
        self.events: list[str] = []  # what the host must act on, since the owner last took them
        self.tripped = False  # a status frame put the rig into fault or E-stop: a safe frame is due now
        self._alive = False

    def on_message(self, message: can.Message) -> tuple[float, dict[str, float]] | None:
        """Feed one received frame; returns ``(receive time [s], sample)`` when a cycle's
        sample is complete, else None. Never raises: a frame that cannot be used is
        counted in :attr:`rejected` by reason."""
        if message.is_error_frame:
            self.error_frames += 1
            return None
        try:
            data = bytes(message.data)
            if message.arbitration_id == self.status_id:
                self._on_status(message, data)
                self.last_frame_time = max(self.last_frame_time, message.timestamp)
                return None
            values, counter = self.protocol.decode_sensors(message.arbitration_id, data)
        except ProtocolError as error:
            self.rejected[error.kind] += 1
            return None
        except Exception:  # noqa: BLE001 - a frame python-can or cantools cannot take: counted, never fatal
            self.rejected["malformed"] += 1
            return None
        self.last_frame_time = max(self.last_frame_time, message.timestamp)
        return self._on_sensor_frame(message.arbitration_id, message.timestamp, values, counter)

    def _on_sensor_frame(self, frame_id: int, stamp: float, values: dict[str, float],
                         counter: int) -> tuple[float, dict[str, float]] | None:
        if self.pending_ids and (counter != self.pending_counter or frame_id <= self.pending_ids[-1] or (
                self.cycle_window is not None and stamp - self.pending_since > self.cycle_window)):
            # a frame of another cycle (or one repeated or out of order, or too late): the
            # pending cycle cannot complete
            self.rejected["incomplete_cycle"] += 1
            self._clear()
        if not self.pending_ids:
            self.pending_since = stamp
            self.pending_counter = counter
        self.pending.update(values)
        self.pending_ids.append(frame_id)
        if frame_id != self.sensor_ids[-1]:
            return None
        complete = self.pending_ids == self.sensor_ids   # (a cycle whose first frame was lost is not)
        sample = self.pending
        self._clear()
        if not complete:
            self.rejected["incomplete_cycle"] += 1
            return None
        if self.last_cycle_counter is not None:
            lost = (counter - self.last_cycle_counter - 1) % 16
            self.lost_cycles += lost
            self.cycle_index += 1 + lost
        self.last_cycle_counter = counter
        self.samples += 1
        sample[CYCLE] = float(self.cycle_index)
        return stamp, sample

    def _clear(self) -> None:
        self.pending, self.pending_ids = {}, []

    def discard_partial_cycle(self) -> None:
        """Forget the frames of a cycle that did not complete (the bus was lost): frames
        after a reconnect belong to a later cycle."""
        if self.pending_ids:
            self.rejected["incomplete_cycle"] += 1
            self._clear()

    def _on_status(self, message: can.Message, data: bytes) -> None:
        raw = self.protocol.decode_status(message.arbitration_id, data)
        counter = raw["rig_counter"]
        if self.last_status_counter is not None and counter != (self.last_status_counter + 1) % 16:
            self.rejected["status_counter_jump"] += 1
            self.events.append("status_counter_jump")   # a status frame lost or forged
        self.last_status_counter = counter
        if self.last_status_time is not None:
            # the rig's own silence, by receive stamps
            self.status_gap_max = max(self.status_gap_max, message.timestamp - self.last_status_time)
        self.last_status_time = message.timestamp
        state = raw["rig_state"]
        if state != STATE_RUNNING and self.rig_state == STATE_RUNNING:
            self.rig_safe_entries += 1
        if state == STATE_FAULT and self.rig_state != STATE_FAULT:
            self.events.append("rig_fault")
            self.tripped = True
        estop = bool(raw["estop"])
        if estop and not self.rig_estop:
            self.events.append("rig_estop")
            self.tripped = True
        self.rig_state, self.rig_estop, self.rig_faults = state, estop, raw["fault_bits"]

    def take_events(self) -> list[str]:
        """What happened on the rig's side since the last call (and forget it)."""
        events, self.events = self.events, []
        return events

    @property
    def alive(self) -> bool:
        """The rig's state by the latest check of :meth:`rig_alive` (counts no loss)."""
        return self._alive

    def rig_alive(self, now: float, backlog: bool = False) -> bool:
        """Whether the rig's heartbeat is current at ``now`` (wall-clock time, as the
        receive stamps). ``backlog``: frames are still queued unread on the bus: this host
        is behind, and the rig is judged by the receive stamps of the frames read so far (a
        status older than the timeout against the newest frame read: lost; a rig that sends
        sensor frames but no status is still caught)."""
        last = self.last_status_time
        alive = last is not None and (now - last <= self.heartbeat_timeout
                                      or (backlog and self.last_frame_time - last <= self.heartbeat_timeout))
        if self._alive and not alive:
            self.heartbeat_losses += 1
            # (for the owner to latch, even when the rig is back before it looks)
            self.events.append("rig_heartbeat_lost")
        self._alive = alive
        return alive

    def command_frame(self, command: dict[str, float] | None, now: float,
                      backlog: bool = False) -> tuple[Frame, bool]:
        """The next command frame and whether it carries the safe state. ``command`` is
        None when the host must not move the rig (stale, disarmed); ``backlog`` as for
        :meth:`rig_alive`."""
        alive = self.rig_alive(now, backlog)   # judged at every frame, armed or not (a loss is an event)
        safe = command is None or not alive or any(not math.isfinite(v) for v in command.values())
        values = self.protocol.table.safe_command() if safe else command
        try:
            frame = self.protocol.encode_command(values, self.counter)
        except ProtocolError as error:  # an invalid command: count it, send the safe state
            self.rejected[f"command_{error.kind}"] += 1
            frame, safe = self.protocol.encode_command(self.protocol.table.safe_command(), self.counter), True
        self.counter = (self.counter + 1) % 16
        return frame, safe

    def heartbeat_frame(self, host_state: int) -> Frame:
        """The next host heartbeat frame (HOST_IDLE, HOST_ARM or HOST_RESET)."""
        frame = self.protocol.encode_heartbeat(host_state, self.heartbeat_counter)
        self.heartbeat_counter = (self.heartbeat_counter + 1) % 16
        return frame


# python-can's udp_multicast datagram (can.interfaces.udp_multicast.utils.pack_message,
# python-can 4.x): a msgpack map of 11 entries that begins with "timestamp" (a float64)
# and "arbitration_id" (an unsigned int); the id is read at a fixed offset
_UDP_HEAD = b"\x8b\xa9timestamp\xcb"
_UDP_ID_KEY = b"\xaearbitration_id"
_UDP_ID_AT = len(_UDP_HEAD) + 8 + len(_UDP_ID_KEY)


def peek_arbitration_id(datagram: bytes) -> int | None:
    """The CAN id of a python-can ``udp_multicast`` datagram without unpacking it, or
    None when its layout is not the one expected (then the datagram is unpacked whole)."""
    if not (datagram.startswith(_UDP_HEAD) and datagram[len(_UDP_HEAD) + 8:_UDP_ID_AT] == _UDP_ID_KEY):
        return None
    try:
        tag = datagram[_UDP_ID_AT]
        if tag <= 0x7F:                       # positive fixint
            return tag
        size = {0xCC: 1, 0xCD: 2, 0xCE: 4}.get(tag)
        if size is None:
            return None
        return int.from_bytes(datagram[_UDP_ID_AT + 1:_UDP_ID_AT + 1 + size], "big")
    except IndexError:
        return None


def prefilter_by_id(bus: can.BusABC, wanted: Iterable[int], kernel: bool = True) -> bool:
    """On a ``udp_multicast`` bus, drop the datagrams of other CAN ids before python-can
    unpacks them (msgpack into a Message: the costly part). Every process on the group
    hears every frame, its own included (python-can cannot leave them out): the virtual
    rig unpacked its own 5,000 sensor frames/s, the bridge its own 1,100 command frames/s,
    and the fault suite's CAN tap, unpacking all 6,100 frames/s to keep 1,100, fell
    seconds behind (its receive queue full, 59,000 frames dropped in 30 s; none with
    this filter). Other interfaces filter in the kernel (SocketCAN's can_filters) and are
    left as they are. Returns whether the filter was installed; ``bus.prefiltered``
    counts what it dropped."""
    multicast = getattr(bus, "_multicast", None)
    if multicast is None or not callable(getattr(multicast, "recv", None)):
        return False
    keep = frozenset(int(i) for i in wanted)
    # (``kernel``: also the socket filter; the kernel counts what it drops in the socket's
    # drop count, so a reader that watches that count for overflow leaves it out)
    bus.kernel_filter = kernel and _attach_id_filter(getattr(multicast, "_socket", None), keep)
    receive = multicast.recv
    bus.prefiltered = 0

    def recv(timeout: float | None = None):
        while True:
            result = receive(timeout)
            if result is None:
                return None
            can_id = peek_arbitration_id(result[0])
            if can_id is None or can_id in keep:
                return result
            bus.prefiltered += 1
            timeout = 0.0   # the rest of the queue without waiting (BusABC.recv waits out its own timeout)

    multicast.recv = recv
    return True


def id_filter_program(wanted: Iterable[int]) -> list[tuple[int, int, int, int]]:
    """A classic BPF program (``(code, jt, jf, k)`` instructions) for a UDP socket of
    python-can's ``udp_multicast`` bus that drops, in the kernel, the datagrams of the
    layout :func:`peek_arbitration_id` reads whose CAN id is not in ``wanted``; a datagram
    of any other layout, or too short for it, is passed on (python-can then unpacks it,
    or counts it malformed). A socket filter sees the UDP header first: the payload
    begins at offset 8."""
    ids = sorted(set(int(i) for i in wanted))
    at = 8 + _UDP_ID_AT                                  # the id's msgpack tag
    key = 8 + len(_UDP_HEAD) + 8                         # the "arbitration_id" key
    ld_len, ldb, ldh, ldw = 0x80, 0x30, 0x28, 0x20       # BPF_LD|W|LEN, BPF_LD|B/H/W|ABS
    jeq, jgt, jge, ret = 0x15, 0x25, 0x35, 0x06          # BPF_JMP|JEQ/JGT/JGE|K, BPF_RET|K
    code: list[tuple] = [(ld_len, 0, 0, 0), (jge, 0, "accept", at + 5),
                         (ldb, 0, 0, 8), (jeq, 0, "accept", _UDP_HEAD[0]),
                         (ldb, 0, 0, 9), (jeq, 0, "accept", _UDP_HEAD[1]),
                         (ldw, 0, 0, key), (jeq, 0, "accept", int.from_bytes(_UDP_ID_KEY[0:4], "big")),
                         (ldw, 0, 0, key + 4), (jeq, 0, "accept", int.from_bytes(_UDP_ID_KEY[4:8], "big")),
                         (ldb, 0, 0, at),
                         (jeq, "uint16", 0, 0xCD), (jeq, "uint8", 0, 0xCC), (jeq, "uint32", 0, 0xCE),
                         (jgt, "accept", "fixint", 0x7F)]
    for label, load, limit in (("fixint", None, 0x7F), ("uint8", ldb, 0xFF), ("uint16", ldh, 0xFFFF),
                               ("uint32", ldw, 0xFFFFFFFF)):
        code.append(label)
        if load is not None:
            code.append((load, 0, 0, at + 1))
        code += [(jeq, "accept", 0, i) for i in ids if i <= limit]
        code.append((ret, 0, 0, 0))                      # another id: dropped
    code += ["accept", (ret, 0, 0, 0xFFFFFFFF)]
    labels, program = {}, []
    for item in code:
        if isinstance(item, str):
            labels[item] = len(program)
        else:
            program.append(item)
    out = []
    for n, (op, jt, jf, k) in enumerate(program):
        jt, jf = ((labels[j] - n - 1) if isinstance(j, str) else j for j in (jt, jf))
        if not (0 <= jt <= 255 and 0 <= jf <= 255):
            raise ValueError(f"too many CAN ids for one filter program ({len(ids)})")
        out.append((op, jt, jf, k))
    return out


def _attach_id_filter(sock: object, wanted: Iterable[int]) -> bool:
    """Attach :func:`id_filter_program` to ``sock`` (SO_ATTACH_FILTER, Linux); False where
    it cannot be attached (the Python filter of :func:`prefilter_by_id` still applies).
    The frames of the other ids then cost this process nothing: no wake-up, no room in
    its receive buffer."""
    import ctypes

    if not isinstance(sock, socket.socket) or not sys.platform.startswith("linux"):
        return False
    try:
        program = id_filter_program(wanted)
    except ValueError:
        return False
    raw = b"".join(struct.pack("HBBI", *instruction) for instruction in program)
    buffer = ctypes.create_string_buffer(raw, len(raw))
    try:
        sock.setsockopt(socket.SOL_SOCKET, getattr(socket, "SO_ATTACH_FILTER", 26),
                        struct.pack("HL", len(program), ctypes.addressof(buffer)))
    except OSError:
        return False
    return True   # (the kernel copies the program: the buffer may go)


RECEIVE_BUFFER_BYTES = 4 << 20  # ~1 s of frames at 8,000 frames/s (the kernel doubles and caps it)


def enlarge_receive_buffer(bus: can.BusABC) -> None:
    """A larger socket receive buffer, so that a stall of this process does not overflow
    it (socketcan and udp_multicast; other interfaces keep theirs). As root SO_RCVBUFFORCE
    passes net.core.rmem_max."""
    sockets = [getattr(bus, "socket", None)]
    multicast = getattr(bus, "_multicast", None)
    sockets.append(getattr(multicast, "_socket", None))
    for sock in sockets:
        if not isinstance(sock, socket.socket):
            continue
        for option in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
            if option is None:
                continue
            try:
                sock.setsockopt(socket.SOL_SOCKET, option, RECEIVE_BUFFER_BYTES)
                break
            except OSError:
                continue
