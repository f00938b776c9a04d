"""A rig's CAN protocol (a plant's config/<plant>/rig.dbc; the EP bench's is the default)
mapped onto its signal table.

Encoding and decoding are cantools'; this module adds what a rig link needs on
top: which frames carry which table signals; the rolling counters and the
CRC-8 checksums (over the frame id and the data, so that a frame valid under
one id is not valid under another) of the sensor, status, command and heartbeat
frames; validation of every received frame (unknown id, wrong length, bad
checksum or counter, values outside the table's range); and the bus load of a
set of frame rates. No ROS imports.
"""
from __future__ import annotations

from dataclasses import dataclass

import can
import cantools

from hydraulics_hil.paths import config_file
from hydraulics_hil.signals import SignalTable, load_signal_table

COMMAND_MESSAGE = "HOST_COMMAND"
HOST_HEARTBEAT = "HOST_HEARTBEAT"
RIG_STATUS = "RIG_STATUS"
# RIG_STATUS.rig_state (config/ep_bench/rig.dbc: 0 off, 1 ready, 2 running, 3 safe state, 4 fault)
STATE_READY, STATE_RUNNING, STATE_SAFE = 1, 2, 3
STATE_FAULT = 4
# HOST_HEARTBEAT.host_state (config/ep_bench/rig.dbc)
HOST_IDLE, HOST_ARM, HOST_RESET = 0, 1, 2
# RIG_STATUS.fault_bits
FAULT_COMMAND_TIMEOUT, FAULT_BAD_COMMAND, FAULT_HOST_TIMEOUT, FAULT_ESTOP = 1 << 4, 1 << 5, 1 << 6, 1 << 7
COUNTER = "command_counter"
CHECKSUM = "command_checksum"
SENSOR_COUNTER = "sensor_counter"
# default rates [Hz]: five sensor frames (the fifth: the applied command's echo) and the
# command at the 1 kHz loop rate, heartbeats at 100 Hz
DEFAULT_RATES = {"RIG_SENSORS_1": 1000.0, "RIG_SENSORS_2": 1000.0, "RIG_SENSORS_3": 1000.0,
                 "RIG_SENSORS_4": 1000.0, "RIG_SENSORS_5": 1000.0, COMMAND_MESSAGE: 1000.0, RIG_STATUS: 100.0,
                 HOST_HEARTBEAT: 100.0}


class ProtocolError(Exception):
    """A frame that must not be used. ``kind`` names the reason (counted on /diagnostics)."""

    def __init__(self, kind: str, message: str, counter: int | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.counter = counter   # bad_counter: the frame's own counter (to resynchronise on)


def _crc8_table(poly: int = 0x1D) -> tuple[int, ...]:
    """The byte-wise lookup table of the MSB-first CRC-8 with polynomial ``poly``."""
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_TABLE = _crc8_table()


def frame_checksum(frame_id: int, data: bytes) -> int:
    """The checksum byte of a frame with ``data`` (all bytes before the checksum): CRC-8 SAE
    J1850 over the frame id (low byte, high byte) and ``data`` (the id as the data id of an
    end-to-end profile: a frame sealed for one id fails the check under another)."""
    return crc8_sae_j1850(bytes((frame_id & 0xFF, (frame_id >> 8) & 0xFF)) + bytes(data))


def crc8_sae_j1850(data: bytes) -> int:
    """CRC-8 SAE J1850 (poly 0x1D, init 0xFF, final XOR 0xFF); check value of b"123456789" is 0x4B.
    Table-driven (one lookup per byte: the bridge computes it for every command frame)."""
    crc = 0xFF
    for byte in data:
        crc = _CRC8_TABLE[crc ^ byte]
    return crc ^ 0xFF


def is_malformed_frame(error: BaseException) -> bool:
    """Whether a receive error of python-can is one frame that cannot be taken (a classic
    frame of 12 bytes, a datagram that does not unpack), not a broken bus: ValueError or
    TypeError from the Message, or udp_multicast's CanOperationError raised from one."""
    if isinstance(error, (ValueError, TypeError)):
        return True
    cause = error.__cause__ or error.__context__
    return isinstance(error, can.CanOperationError) and cause is not None and not isinstance(cause, OSError)


def frame_bits(payload_bytes: int, extended: bool = False) -> int:
    """Worst-case bits on the wire of a classic CAN data frame, bit stuffing included
    (Davis et al., "Controller Area Network (CAN) schedulability analysis", 2007):
    ``g + 8 s + 13 + floor((g + 8 s - 1) / 4)`` with g = 34 (11-bit id) or 54 (29-bit)."""
    g = 54 if extended else 34
    return g + 8 * payload_bytes + 13 + (g + 8 * payload_bytes - 1) // 4


@dataclass(frozen=True)
class Frame:
    arbitration_id: int
    data: bytes


class RigProtocol:
    """The DBC plus the signal table.

    Args:
        dbc: DBC file (path, or a file in config/).
        table: the signal table (default: config/ep_bench/signals.yaml).

    Raises:
        ProtocolError: (kind ``config``) the table and the DBC disagree.
    """

    def __init__(self, dbc: str = "ep_bench/rig.dbc", table: SignalTable | None = None) -> None:
        self.table = table or load_signal_table()
        self.db = cantools.database.load_file(str(config_file(dbc)))
        self.by_id = {m.frame_id: m for m in self.db.messages}
        self.signal_of: dict[str, tuple[str, str]] = {}
        for signal in self.table.signals:
            if signal.can is None:
                continue
            message_name, signal_name = signal.can.split(".")
            try:
                dbc_signal = self.db.get_message_by_name(message_name).get_signal_by_name(signal_name)
            except KeyError as exc:
                raise ProtocolError("config", f"{signal.name}: {signal.can} is not in {dbc}") from exc
            if (dbc_signal.unit or "1") != signal.unit:
                raise ProtocolError("config", f"{signal.name}: unit {signal.unit!r} in the table, "
                                              f"{dbc_signal.unit!r} in {dbc}")
            self.signal_of[signal.name] = (message_name, signal_name)
        self.sensor_messages = sorted({self.signal_of[s.name][0] for s in self.table.of("sensor")
                                       if s.name in self.signal_of})
        self.command = self.db.get_message_by_name(COMMAND_MESSAGE)
        self.ids = sorted(self.by_id)
        self.sensor_signal_names = tuple(n for n, (m, _s) in self.signal_of.items() if m in self.sensor_messages)
        # per frame, what decoding checks for each of its table signals (looked up once here,
        # not per frame): (table name, DBC signal, accepted range with half an LSB of rounding,
        # the table's range to clip to)
        self._checks: dict[str, list[tuple[str, str, float, float, float, float]]] = {}
        for name, (message_name, signal_name) in self.signal_of.items():
            signal = self.table.by_name(name)
            lsb = float(self.db.get_message_by_name(message_name).get_signal_by_name(signal_name).scale)
            self._checks.setdefault(message_name, []).append(
                (name, signal_name, signal.minimum - 0.5 * lsb, signal.maximum + 0.5 * lsb,
                 signal.minimum, signal.maximum))

        # per sensor frame, its table signals in order: (DBC name, table name, DBC range)
        table_name = {ms: n for n, ms in self.signal_of.items()}
        self._sensor_layout = [(message, [(sig.name, table_name[(message.name, sig.name)], sig.minimum, sig.maximum)
                                          for sig in message.signals if (message.name, sig.name) in table_name])
                               for message in map(self.db.get_message_by_name, self.sensor_messages)]
        self.status = self.db.get_message_by_name(RIG_STATUS)
        self.heartbeat = self.db.get_message_by_name(HOST_HEARTBEAT)

    # --- host side ------------------------------------------------------------------
    def encode_command(self, values: dict[str, float], counter: int) -> Frame:
        """The command frame for table-named ``values`` (every command signal needed).

        Raises:
            ProtocolError: a value is missing, not finite or outside the signal's range
                (such a command is never sent).
        """
        fields = {}
        for signal in self.table.of("command"):
            value = values.get(signal.name)
            if value is None:
                raise ProtocolError("missing_signal", f"command lacks {signal.name}")
            if not signal.in_range(float(value)):
                raise ProtocolError("out_of_range", f"command {signal.name}={value} outside "
                                                    f"[{signal.minimum}, {signal.maximum}] {signal.unit}")
            fields[self.signal_of[signal.name][1]] = float(value)
        fields[COUNTER] = counter % 16
        return self._sealed(self.command, fields, CHECKSUM)

    def _sealed(self, message, fields: dict[str, float], checksum: str) -> Frame:
        """``message`` encoded from ``fields``, its last byte the checksum."""
        data = bytearray(message.encode({**fields, checksum: 0}))
        data[-1] = frame_checksum(message.frame_id, data[:-1])
        return Frame(message.frame_id, bytes(data))

    def _opened(self, arbitration_id: int, data: bytes, kinds, what: str) -> tuple[object, dict]:
        """The DBC message of a received frame of one of the ``kinds`` of messages (``what``
        they are) and its fields, after the id, length and checksum checks.

        Raises:
            ProtocolError: unknown_id, wrong_dlc, not_<what>_frame, bad_checksum, malformed.
        """
        message = self._message(arbitration_id, data)
        if message.name not in kinds:
            raise ProtocolError(f"not_{what}_frame", f"frame 0x{arbitration_id:X} ({message.name}) is no {what} frame")
        if frame_checksum(arbitration_id, data[:-1]) != data[-1]:
            raise ProtocolError("bad_checksum", f"{message.name}: checksum 0x{data[-1]:02X} is wrong")
        try:
            return message, message.decode(bytes(data), decode_choices=False, scaling=True)
        except Exception as error:  # noqa: BLE001 - whatever cantools raises, the frame is unusable
            raise ProtocolError("malformed", f"{message.name}: {error}") from None

    def decode_sensors(self, arbitration_id: int, data: bytes) -> tuple[dict[str, float], int]:
        """Table-named sensor values of one sensor frame and its cycle counter.

        Raises:
            ProtocolError: unknown_id, wrong_dlc, not_sensor_frame, bad_checksum, out_of_range.
        """
        message, raw = self._opened(arbitration_id, data, self.sensor_messages, "sensor")
        return self._checked(message.name, raw), int(raw[SENSOR_COUNTER])

    def decode_status(self, arbitration_id: int, data: bytes) -> dict[str, int]:
        """The fields of a RIG_STATUS frame (``rig_counter``, ``rig_state``, ``estop``,
        ``fault_bits``, ``commands_rejected``), as integers.

        Raises:
            ProtocolError: unknown_id, wrong_dlc, not_status_frame, bad_checksum.
        """
        _message, raw = self._opened(arbitration_id, data, (RIG_STATUS,), "status")
        return {k: int(v) for k, v in raw.items() if k != "status_checksum"}

    def decode_heartbeat(self, arbitration_id: int, data: bytes) -> tuple[int, int]:
        """``(host_state, host_counter)`` of a HOST_HEARTBEAT frame.

        Raises:
            ProtocolError: unknown_id, wrong_dlc, not_heartbeat_frame, bad_checksum.
        """
        _message, raw = self._opened(arbitration_id, data, (HOST_HEARTBEAT,), "heartbeat")
        return int(raw["host_state"]), int(raw["host_counter"])

    def encode_heartbeat(self, host_state: int, counter: int) -> Frame:
        """The host's heartbeat: its state (HOST_IDLE, HOST_ARM, HOST_RESET) and counter."""
        return self._sealed(self.heartbeat, {"host_counter": counter % 16, "host_state": host_state},
                            "heartbeat_checksum")

    def encode_status(self, counter: int, state: int, estop: bool = False, faults: int = 0,
                      rejected: int = 0) -> Frame:
        """The rig's status frame (the rig side: the virtual rig)."""
        return self._sealed(self.status, {"rig_counter": counter % 16, "rig_state": state, "estop": int(estop),
                                          "fault_bits": faults & 0xFFFF, "commands_rejected": min(rejected, 65535)},
                            "status_checksum")

    def _checked(self, message_name: str, raw: dict) -> dict[str, float]:
        """Table-named values of a decoded frame, each within the table's range (half an
        LSB of rounding allowed, then clipped)."""
        values = {}
        for name, signal_name, low, high, minimum, maximum in self._checks[message_name]:
            value = float(raw[signal_name])
            if not low <= value <= high:
                raise ProtocolError("out_of_range", f"{name}={value} {self.table.by_name(name).unit} outside "
                                                    f"[{minimum}, {maximum}]")
            values[name] = min(max(value, minimum), maximum)
        return values

    # --- rig side (virtual rig) --------------------------------------------------------
    def encode_sensors(self, values: dict[str, float], counter: int = 0) -> list[Frame]:
        """The sensor frames of one cycle for table-named ``values`` (clipped to the DBC's
        range, as a transducer saturates), each with the cycle ``counter`` and its checksum."""
        frames = []
        for message, fields in self._sensor_layout:
            raw = {dbc: min(max(float(values[name]), low), high) for dbc, name, low, high in fields}
            raw[SENSOR_COUNTER] = counter % 16
            frames.append(self._sealed(message, raw, "sensor_checksum"))
        return frames

    def decode_command(self, arbitration_id: int, data: bytes, last_counter: int | None) -> tuple[dict[str, float], int]:
        """Table-named command values and the frame's counter.

        Raises:
            ProtocolError: unknown_id, wrong_dlc, not_command_frame, bad_checksum, bad_counter
                (the counter must advance by one, modulo 16), out_of_range.
        """
        message, raw = self._opened(arbitration_id, data, (COMMAND_MESSAGE,), "command")
        counter = int(raw[COUNTER])
        if last_counter is not None and counter != (last_counter + 1) % 16:
            raise ProtocolError("bad_counter", f"command counter {counter} after {last_counter}", counter)
        return self._checked(message.name, raw), counter

    # --- both --------------------------------------------------------------------------
    def _message(self, arbitration_id: int, data: bytes):
        message = self.by_id.get(arbitration_id)
        if message is None:
            raise ProtocolError("unknown_id", f"unknown frame id 0x{arbitration_id:X}")
        if data is None or len(data) != message.length:
            raise ProtocolError("wrong_dlc", f"{message.name}: {len(data)} bytes, expected {message.length}")
        return message

    def bus_load(self, rates: dict[str, float] | None = None, bitrate: float = 1.0e6) -> float:
        """Fraction of a classic CAN bus at ``bitrate`` [bit/s] the frames at ``rates`` [Hz] use."""
        rates = DEFAULT_RATES if rates is None else rates
        bits = sum(rate * frame_bits(self.db.get_message_by_name(name).length,
                                     self.db.get_message_by_name(name).is_extended_frame)
                   for name, rate in rates.items())
        return bits / bitrate

    def resolution(self) -> dict[str, tuple[float, str]]:
        """LSB of each table signal on the bus, with its unit."""
        out = {}
        for name, (message_name, signal_name) in self.signal_of.items():
            signal = self.db.get_message_by_name(message_name).get_signal_by_name(signal_name)
            out[name] = (float(signal.scale), signal.unit or "1")
        return out

    def __repr__(self) -> str:
        return f"RigProtocol({len(self.db.messages)} frames, bus load {100 * self.bus_load():.1f} %)"
