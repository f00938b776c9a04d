"""The rig protocol: DBC and signal table agree, frames round-trip within their
resolution, bad frames are named, the bus has room."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hydraulics_can.protocol import (DEFAULT_RATES, ProtocolError, RigProtocol, crc8_sae_j1850, frame_bits)
from hydraulics_hil.signals import load_signal_table


@pytest.fixture(scope="module")
def protocol():
    return RigProtocol()


def test_every_table_signal_is_on_the_bus_with_its_unit_and_range(protocol):
    table = load_signal_table()
    for signal in table.signals:
        assert signal.name in protocol.signal_of, f"{signal.name} has no CAN mapping"
        message, name = protocol.signal_of[signal.name]
        dbc = protocol.db.get_message_by_name(message).get_signal_by_name(name)
        assert (dbc.unit or "1") == signal.unit
        assert dbc.minimum <= signal.minimum and dbc.maximum >= signal.maximum, signal.name
        # the raw field can represent the whole table range
        lowest = dbc.offset + dbc.scale * (-(2 ** (dbc.length - 1)) if dbc.is_signed else 0)
        highest = dbc.offset + dbc.scale * ((2 ** (dbc.length - 1) - 1) if dbc.is_signed else 2 ** dbc.length - 1)
        assert lowest <= signal.minimum + 1e-12 and highest >= signal.maximum - 1e-12, signal.name
    # and every data signal of the DBC belongs to the table (counters, checksum, status excepted)
    mapped = {v for v in protocol.signal_of.values()}
    for message in protocol.db.messages:
        if message.name.startswith(("RIG_SENSORS", "HOST_COMMAND")):
            for s in message.signals:
                assert (message.name, s.name) in mapped or s.name in ("command_counter", "command_checksum"), s.name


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
        values = {s.name: rng.uniform(s.minimum, s.maximum) for s in table.of("sensor")}
        decoded = {}
        for frame in protocol.encode_sensors(values):
            decoded.update(protocol.decode_sensors(frame.arbitration_id, frame.data))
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
    # a raw value beyond the table's range (swash angle field at its signed maximum: 0.49 rad)
    frame = bytearray(protocol.encode_sensors({s.name: 0.0 for s in load_signal_table().of("sensor")})[0].data)
    frame[4], frame[5] = 0xFF, 0x7F
    with pytest.raises(ProtocolError) as err:
        protocol.decode_sensors(0x101, bytes(frame))
    assert err.value.kind == "out_of_range"


def test_bus_load_at_the_default_rates_is_below_70_percent(protocol):
    assert frame_bits(8) == 135  # worst-case stuffed 8-byte standard frame
    load = protocol.bus_load(DEFAULT_RATES, bitrate=1.0e6)
    # 4 eight-byte frames per 1 ms cycle plus two 100 Hz heartbeats
    assert load == pytest.approx((4 * 1000 + 2 * 100) * 135 / 1e6, rel=1e-9)
    assert load < 0.70


def test_a_cycle_cut_by_a_lost_bus_is_not_completed_by_a_later_one(protocol):
    """Frame 1 of cycle A, then the bus is lost (the bridge reconnects), then frames 2
    and 3 of cycle B: no sample mixes A's pressures with B's flows; the cut cycle is
    counted as incomplete and B's next full cycle comes through."""
    import can

    from hydraulics_can.link import RigLink
    table = protocol.table
    mid = {n: 0.5 * (table.by_name(n).minimum + table.by_name(n).maximum) for n in protocol.sensor_signal_names}
    a = protocol.encode_sensors({**mid, "pump_pressure": 1.0e7})
    b = protocol.encode_sensors({**mid, "pump_pressure": 2.0e7})
    link = RigLink(protocol)

    def feed(frame, t):
        return link.on_message(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, timestamp=t,
                                           is_extended_id=False))

    assert feed(a[0], 1.0) is None
    link.discard_partial_cycle()
    assert [feed(f, 2.0) for f in b[1:]] == [None] * (len(b) - 1)
    assert link.rejected["incomplete_cycle"] == 2     # A cut by the bus, B's own first frame missing
    done = [s for s in (feed(f, 3.0) for f in b) if s is not None]
    assert len(done) == 1 and done[0][1]["pump_pressure"] == pytest.approx(2.0e7, abs=1e3)


def test_lost_frames_between_cycles_never_join_two_cycles_into_one_sample(protocol):
    """The sensor frames carry no cycle counter. Frames lost between cycle A and cycle B
    must not let A's first frame and B's later frames make one sample: (1) B's first
    frame after A's first two (A's last lost): its id does not ascend, A is dropped;
    (2) A's first frame, then a receive-buffer overflow, then B's last two frames (ids
    ascend): the window on the receive stamps drops A. Cycles A and B carry different
    pump pressures, so a mixed sample would show A's pressure with B's stamp."""
    import can

    from hydraulics_can.link import RigLink
    table = protocol.table
    mid = {n: 0.5 * (table.by_name(n).minimum + table.by_name(n).maximum) for n in protocol.sensor_signal_names}
    a = protocol.encode_sensors({**mid, "pump_pressure": 1.0e7, "load_flow": 0.0})
    b = protocol.encode_sensors({**mid, "pump_pressure": 2.0e7, "load_flow": 1.0e-4})
    assert len(a) == 3

    def run(link, frames):
        out = []
        for frame, t in frames:
            sample = link.on_message(can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                                                 timestamp=t, is_extended_id=False))
            if sample is not None:
                out.append(sample)
        return out

    # (1) A1 A2 [A3 lost] B1 B2 B3: B alone comes out, A counted incomplete (with or without a window)
    for window in (None, 1e-3):
        link = RigLink(protocol, cycle_window_s=window)
        out = run(link, [(a[0], 0.0), (a[1], 1e-4), (b[0], 1e-3), (b[1], 1.1e-3), (b[2], 1.2e-3)])
        assert len(out) == 1 and out[0][1]["pump_pressure"] == pytest.approx(2.0e7, abs=1e3)
        assert out[0][1]["load_flow"] == pytest.approx(1.0e-4, rel=1e-2)
        assert link.rejected["incomplete_cycle"] == 1
    # (2) A1 [A2 A3 B1 lost: a 40 ms overflow] B2 B3: with the window nothing comes out
    gap = [(a[0], 0.0), (b[1], 0.040), (b[2], 0.0401)]
    link = RigLink(protocol, cycle_window_s=1e-3)
    assert run(link, gap) == [] and link.rejected["incomplete_cycle"] == 2   # A, and B without its first frame
    # without a window (lockstep runs) this is the case the window exists for: a mixed sample
    mixed = run(RigLink(protocol), gap)
    assert len(mixed) == 1 and mixed[0][1]["pump_pressure"] == pytest.approx(1.0e7, abs=1e3)
    assert mixed[0][1]["load_flow"] == pytest.approx(1.0e-4, rel=1e-2)
    # a whole cycle within the window passes
    link = RigLink(protocol, cycle_window_s=1e-3)
    out = run(link, [(f, 2e-4 * i) for i, f in enumerate(b)])
    assert len(out) == 1 and out[0][0] == pytest.approx(4e-4) and not link.rejected
