"""The rig protocol: DBC and signal table agree, frames round-trip within their
resolution, bad frames are named, the bus has room."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hydraulics_can.protocol import (DEFAULT_RATES, HOST_ARM, HOST_RESET, ProtocolError, RigProtocol, crc8_sae_j1850,
                                     frame_bits, frame_checksum)
from hydraulics_hil.signals import load_signal_table


@pytest.fixture(scope="module")
def protocol():
    return RigProtocol()


def test_every_table_signal_is_on_the_bus_with_its_unit_and_range(protocol):
    table = load_signal_table()
    for signal in table.signals:
        if signal.name in ("applied_drive_speed_setpoint", "applied_load_valve_opening", "rig_cycle"):
            # (rig_cycle: the host link unwraps it from the frames' counter)
            # echoes the sim sends, not the rig: its RIG_SENSORS_5 echoes the amplifier's
            # voltage, the enable and the directional valve only (with enable 1 it applies
            # the rest as commanded)
            assert signal.can is None and signal.name not in protocol.signal_of, signal.name
            continue
        assert signal.name in protocol.signal_of, f"{signal.name} has no CAN mapping"
        message, name = protocol.signal_of[signal.name]
        dbc = protocol.db.get_message_by_name(message).get_signal_by_name(name)
        assert (dbc.unit or "1") == signal.unit
        assert dbc.minimum <= signal.minimum and dbc.maximum >= signal.maximum, signal.name
        # the raw field can represent the whole table range
        lowest = dbc.offset + dbc.scale * (-(2 ** (dbc.length - 1)) if dbc.is_signed else 0)
        highest = dbc.offset + dbc.scale * ((2 ** (dbc.length - 1) - 1) if dbc.is_signed else 2 ** dbc.length - 1)
        assert lowest <= signal.minimum + 1e-12 and highest >= signal.maximum - 1e-12, signal.name
    # and every data signal of the DBC belongs to the table (counters, checksums, status excepted)
    mapped = {v for v in protocol.signal_of.values()}
    for message in protocol.db.messages:
        if message.name.startswith(("RIG_SENSORS", "HOST_COMMAND")):
            for s in message.signals:
                assert (message.name, s.name) in mapped or s.name in (
                    "command_counter", "command_checksum", "sensor_counter", "sensor_checksum"), s.name


def test_resolution_suits_each_signal(protocol):
    lsb = protocol.resolution()
    assert lsb["pump_pressure"] == (1000.0, "Pa")  # 0.01 bar
    assert lsb["swash_angle"][0] <= 2e-5  # rad: 0.006 % of full stroke
    assert lsb["coil_current"][0] <= 1e-4
    assert lsb["valve_voltage"][0] <= 1e-3
    assert lsb["pump_flow"][0] <= 1e-7  # m^3/s: 0.006 l/min


def test_sensor_frames_round_trip_within_half_an_lsb(protocol):
    table = load_signal_table()
    rng = np.random.default_rng(0)
    lsb = protocol.resolution()
    for _ in range(200):
        # (the table's sensors on the bus: the applied-command echoes have no CAN signal)
        values = {s.name: rng.uniform(s.minimum, s.maximum) for s in table.of("sensor") if s.can}
        decoded = {}
        for frame in protocol.encode_sensors(values, counter=11):
            fields, counter = protocol.decode_sensors(frame.arbitration_id, frame.data)
            decoded.update(fields)
            assert counter == 11
        for name, value in values.items():
            assert abs(decoded[name] - value) <= 0.5 * lsb[name][0] + 1e-9 * abs(value), name


def test_command_frame_counter_and_checksum(protocol):
    assert crc8_sae_j1850(b"123456789") == 0x4B  # the standard check value
    command = {"valve_voltage": -3.2, "drive_speed_setpoint": 157.08, "load_valve_opening": 0.4,
               "directional_valve": 0.5, "enable": 1.0}
    last = None
    for counter in range(40):
        frame = protocol.encode_command(command, counter)
        values, last = protocol.decode_command(frame.arbitration_id, frame.data, last)
        assert values["valve_voltage"] == pytest.approx(-3.2, abs=5e-4)
        assert values["enable"] == 1.0
    frame = protocol.encode_command(command, 7)
    with pytest.raises(ProtocolError) as err:
        protocol.decode_command(frame.arbitration_id, frame.data, last_counter=3)
    assert err.value.kind == "bad_counter"
    corrupted = bytearray(frame.data)
    corrupted[2] ^= 0x10
    with pytest.raises(ProtocolError) as err:
        protocol.decode_command(frame.arbitration_id, bytes(corrupted), None)
    assert err.value.kind == "bad_checksum"


@pytest.mark.parametrize("values, kind", [
    ({"valve_voltage": math.nan}, "out_of_range"),
    ({"valve_voltage": 30.0}, "out_of_range"),
    ({"enable": None}, "missing_signal"),
])
def test_a_bad_command_is_never_encoded(protocol, values, kind):
    command = {"valve_voltage": 1.0, "drive_speed_setpoint": 157.08, "load_valve_opening": 0.4,
               "directional_valve": 0.0, "enable": 1.0}
    command.update(values)
    command = {k: v for k, v in command.items() if v is not None}
    with pytest.raises(ProtocolError) as err:
        protocol.encode_command(command, 0)
    assert err.value.kind == kind


def test_malformed_frames_are_named(protocol):
    with pytest.raises(ProtocolError) as err:
        protocol.decode_sensors(0x7FF, bytes(8))
    assert err.value.kind == "unknown_id"
    with pytest.raises(ProtocolError) as err:
        protocol.decode_sensors(0x101, bytes(5))
    assert err.value.kind == "wrong_dlc"
    with pytest.raises(ProtocolError) as err:
        protocol.decode_sensors(0x201, bytes(8))
    assert err.value.kind == "not_sensor_frame"
    # a raw value beyond the table's range (swash angle field at its signed maximum: 0.49 rad),
    # in a frame sealed with the right checksum
    frame = bytearray(protocol.encode_sensors({s.name: 0.0 for s in load_signal_table().of("sensor")})[0].data)
    frame[4], frame[5] = 0xFF, 0x7F
    frame[7] = frame_checksum(0x101, frame[:7])
    with pytest.raises(ProtocolError) as err:
        protocol.decode_sensors(0x101, bytes(frame))
    assert err.value.kind == "out_of_range"


def test_forged_zero_filled_and_misaddressed_frames_fail_their_checksum(protocol):
    """Sensor, status and heartbeat frames carry a CRC-8 over their id and data: a frame of
    zeros, one with a flipped bit, or a valid frame sent under another sensor id is refused."""
    values = {s.name: 0.0 for s in load_signal_table().of("sensor")}
    first, second = protocol.encode_sensors(values, counter=3)[:2]
    for frame_id, data in ((0x101, bytes(8)), (0x101, bytes([first.data[0] ^ 1]) + first.data[1:]),
                           (second.arbitration_id, first.data)):
        with pytest.raises(ProtocolError) as err:
            protocol.decode_sensors(frame_id, data)
        assert err.value.kind == "bad_checksum", (frame_id, data)
    status = protocol.encode_status(5, 2, estop=True, faults=0x80, rejected=7)
    assert protocol.decode_status(status.arbitration_id, status.data) == {
        "rig_counter": 5, "rig_state": 2, "estop": 1, "fault_bits": 0x80, "commands_rejected": 7}
    with pytest.raises(ProtocolError) as err:
        protocol.decode_status(status.arbitration_id, bytes(len(status.data)))
    assert err.value.kind == "bad_checksum"
    with pytest.raises(ProtocolError) as err:
        protocol.decode_status(status.arbitration_id, status.data[:2])   # DLC 2
    assert err.value.kind == "wrong_dlc"
    for state in (HOST_ARM, HOST_RESET):
        beat = protocol.encode_heartbeat(state, 9)
        assert protocol.decode_heartbeat(beat.arbitration_id, beat.data) == (state, 9)
    with pytest.raises(ProtocolError) as err:
        protocol.decode_heartbeat(beat.arbitration_id, bytes([beat.data[0], beat.data[1] ^ 0x40]))
    assert err.value.kind == "bad_checksum"


def test_bus_load_at_the_default_rates_is_below_80_percent(protocol):
    assert frame_bits(8) == 135  # worst-case stuffed 8-byte standard frame
    load = protocol.bus_load(DEFAULT_RATES, bitrate=1.0e6)
    # 5 eight-byte frames per 1 ms cycle (4 sensor frames, the command), the 5-byte echo of
    # the applied command (valve voltage, enable, directional valve), plus the rig's 6-byte
    # status and the host's 2-byte heartbeat at 100 Hz: 79.9 % with worst-case bit stuffing
    # (the echo has no room for the load valve's 12 bits: 6 bytes would be 80.9 %)
    assert frame_bits(5) == 105
    assert load == pytest.approx((5 * 1000 * 135 + 1000 * 105 + 100 * frame_bits(6) + 100 * frame_bits(2)) / 1e6,
                                 rel=1e-9)
    assert load < 0.80


def feed(link, frames):
    """Feed ``(frame, receive time)`` pairs to ``link``; the samples that come out."""
    import can

    out = []
    for frame, t in frames:
        sample = link.on_message(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, timestamp=t,
                                             is_extended_id=False))
        if sample is not None:
            out.append(sample)
    return out


def test_a_cycle_cut_by_a_lost_bus_is_not_completed_by_a_later_one(protocol):
    """Frame 1 of cycle A, then the bus is lost (the bridge reconnects), then frames 2..4
    of cycle B: no sample mixes A's pressures with B's flows; the cut cycle is counted as
    incomplete and B's next full cycle comes through."""
    from hydraulics_can.link import RigLink
    table = protocol.table
    mid = {n: 0.5 * (table.by_name(n).minimum + table.by_name(n).maximum) for n in protocol.sensor_signal_names}
    a = protocol.encode_sensors({**mid, "pump_pressure": 1.0e7}, counter=0)
    b = protocol.encode_sensors({**mid, "pump_pressure": 2.0e7}, counter=5)
    link = RigLink(protocol)
    assert feed(link, [(a[0], 1.0)]) == []
    link.discard_partial_cycle()
    assert feed(link, [(f, 2.0) for f in b[1:]]) == []
    assert link.rejected["incomplete_cycle"] == 2     # A cut by the bus, B's own first frame missing
    b2 = protocol.encode_sensors({**mid, "pump_pressure": 2.0e7}, counter=6)
    done = feed(link, [(f, 3.0) for f in b2])
    assert len(done) == 1 and done[0][1]["pump_pressure"] == pytest.approx(2.0e7, abs=1e3)


def test_lost_or_forged_frames_never_join_two_cycles_into_one_sample(protocol):
    """Cycles A and B (counters 7 and 8) carry different pump pressures and load flows, so a
    mixed sample would show A's pressure with B's flow. (1) A's last frame lost: B alone
    comes out; (2) A's first frame, then B's others (a receive-buffer overflow): nothing,
    with or without a receive-time window (the cycle counters differ); (3) a frame repeated
    inside a cycle (a forged copy): that cycle is refused; (4) a whole cycle passes."""
    from hydraulics_can.link import RigLink
    table = protocol.table
    mid = {n: 0.5 * (table.by_name(n).minimum + table.by_name(n).maximum) for n in protocol.sensor_signal_names}
    a = protocol.encode_sensors({**mid, "pump_pressure": 1.0e7, "load_flow": 0.0}, counter=7)
    b = protocol.encode_sensors({**mid, "pump_pressure": 2.0e7, "load_flow": 1.0e-4}, counter=8)
    assert len(a) == 5   # (the fifth: the echo of the applied command)
    for window in (None, 1e-3):
        link = RigLink(protocol, cycle_window_s=window)
        out = feed(link, [(f, 1e-4 * i) for i, f in enumerate(a[:-1])] + [(f, 1e-3 + 1e-4 * i) for i, f in enumerate(b)])
        assert len(out) == 1 and out[0][1]["pump_pressure"] == pytest.approx(2.0e7, abs=1e3)
        assert out[0][1]["load_flow"] == pytest.approx(1.0e-4, rel=1e-2)
        assert link.rejected["incomplete_cycle"] == 1
        link = RigLink(protocol, cycle_window_s=window)
        assert feed(link, [(a[0], 0.0)] + [(f, 0.040 + 1e-4 * i) for i, f in enumerate(b[1:])]) == []
        assert link.rejected["incomplete_cycle"] == 2   # A, and B without its first frame
    link = RigLink(protocol)
    assert feed(link, [(f, 1e-4 * i) for i, f in enumerate([a[0], a[1], a[1], *a[2:]])]) == []
    out = feed(link, [(f, 2e-4 * i) for i, f in enumerate(b)])
    assert len(out) == 1 and out[0][0] == pytest.approx(8e-4) and link.samples == 1


def test_no_frame_stops_the_link(protocol):
    """Any id, any length, any payload: counted by reason, never raised (a RIG_STATUS frame
    of DLC 2 raised cantools' DecodeError out of the link and dropped the bus)."""
    import can

    from hydraulics_can.link import RigLink
    link = RigLink(protocol)
    rng = np.random.default_rng(5)
    status = protocol.status.frame_id
    frames = [(status, bytes(2)), (status, bytes(6)), (0x101, bytes(3)), (0x7AB, bytes(8)), (0x104, bytes(8))]
    frames += [(int(rng.choice([status, 0x101, 0x102, 0x103, 0x104, 0x201, 0x210])),
                rng.integers(0, 256, int(rng.integers(0, 9)), dtype=np.uint8).tobytes()) for _ in range(500)]
    for frame_id, data in frames:
        assert link.on_message(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False)) is None
    assert link.samples == 0 and link.rig_state is None
    assert sum(link.rejected.values()) >= len(frames) - 5
    assert link.rejected["wrong_dlc"] >= 2 and link.rejected["bad_checksum"] >= 2 and link.rejected["unknown_id"] >= 1


def test_each_sample_carries_the_rigs_cycle_count_unwrapped_across_lost_cycles(protocol):
    """The link counts the rig's cycles from the frames' 4-bit counter: 40 cycles, the
    counter wrapping twice, cycles 7-9 and 30 never arrive: the samples read 0-6, 10-29,
    31-39 (a bag that later lacks some shows where, see recording.on_rig_cycles)."""
    from hydraulics_can.link import RigLink
    table = protocol.table
    mid = {n: 0.5 * (table.by_name(n).minimum + table.by_name(n).maximum) for n in protocol.sensor_signal_names}
    link = RigLink(protocol)
    sent = [k for k in range(40) if k not in (7, 8, 9, 30)]
    frames = [(f, 1e-3 * k + 1e-5 * i) for k in sent for i, f in enumerate(protocol.encode_sensors(mid, counter=k))]
    out = feed(link, frames)
    assert [s[1]["rig_cycle"] for s in out] == [float(k) for k in sent]
    assert link.lost_cycles == 4
