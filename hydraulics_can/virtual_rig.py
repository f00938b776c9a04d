"""Virtual rig: a stand-in for the rig electronics that speaks config/rig.dbc on a
CAN bus, backed by the plant model of hydraulics_sim.

Every 1 ms it takes the newest valid command frame, steps the plant, and sends
the three sensor frames; every 10 ms its status frame (rolling counter, state,
fault bits). Like a rig controller it goes to its safe state (the signal
table's safe command: valve neutral, drive stopped) when no valid command has
arrived for ``command_timeout_s``, and counts rejected frames. No ROS.

Run: ``./hil run virtual_rig --interface udp_multicast --channel 239.74.163.2``
"""
from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections import Counter

import can
import numpy as np

from hydraulics_can.protocol import RIG_STATUS, STATE_RUNNING, STATE_SAFE, ProtocolError, RigProtocol
from hydraulics_hil.paths import check_parameter, load_yaml
from hydraulics_hil.realtime import realtime_from_environment
from hydraulics_sim.models.layout import INPUTS
from hydraulics_sim.plants import make_plant

FAULT_COMMAND_TIMEOUT = 1 << 4
FAULT_BAD_COMMAND = 1 << 5


class VirtualRig:
    """Rig logic over a python-can bus; call :meth:`cycle` once per period."""

    def __init__(self, bus: can.BusABC, plant, protocol: RigProtocol, period_s: float = 1e-3,
                 command_timeout_s: float = 0.05, dither_amplitude_v: float = 0.0,
                 dither_frequency_hz: float = 100.0) -> None:
        self.bus = bus
        self.plant = plant
        self.protocol = protocol
        self.period = period_s
        self.timeout_cycles = max(1, round(command_timeout_s / period_s))
        self.command = protocol.table.safe_command()
        self.last_counter: int | None = None
        self.cycles_without_command = self.timeout_cycles + 1
        self.rejected: Counter[str] = Counter()
        self.cycles = 0
        self.status_counter = 0
        self.bad_command_seen = False
        self.resyncs = 0
        # the valve amplifier's own dither (as rig electronics generate it), added to the
        # commanded voltage: a host stall then cannot freeze the dither at a peak
        self.dither_amplitude = dither_amplitude_v
        self.dither_frequency = dither_frequency_hz
        self.safe_entries = 0
        self._was_safe = True

    @property
    def safe(self) -> bool:
        return self.cycles_without_command > self.timeout_cycles

    def read_commands(self) -> None:
        """Drain the receive queue; keep the newest valid command."""
        while (message := self.bus.recv(0.0)) is not None:
            if message.is_error_frame or message.arbitration_id != self.protocol.command.frame_id:
                continue
            try:
                values, self.last_counter = self.protocol.decode_command(
                    message.arbitration_id, bytes(message.data), self.last_counter)
            except ProtocolError as error:
                self.rejected[error.kind] += 1
                self.bad_command_seen = True
                if error.kind == "bad_counter":  # resynchronise on the next frame
                    self.last_counter = None
                continue
            self.command = values
            self.cycles_without_command = 0

    def cycle(self) -> None:
        self.read_commands()
        self.cycles_without_command += 1
        if self.safe and not self._was_safe:
            self.safe_entries += 1
        self._was_safe = self.safe
        command = dict(self.protocol.table.safe_command() if self.safe else self.command)
        if self.dither_amplitude and not self.safe:
            limits = self.protocol.table.by_name("valve_voltage")
            dither = self.dither_amplitude * math.sin(2.0 * math.pi * self.dither_frequency * self.cycles * self.period)
            command["valve_voltage"] = min(max(command["valve_voltage"] + dither, limits.minimum), limits.maximum)
        self.plant.step(np.array([command[name] for name in INPUTS]), self.period)
        measured = dict(zip(self.plant.sensor_names, self.plant.sensors()))
        for frame in self.protocol.encode_sensors(measured):
            self._send(frame.arbitration_id, frame.data)
        if self.cycles % max(1, round(0.01 / self.period)) == 0:
            self.send_status()
        self.cycles += 1

    def send_status(self) -> None:
        message = self.protocol.db.get_message_by_name(RIG_STATUS)
        faults = (FAULT_COMMAND_TIMEOUT if self.safe else 0) | (FAULT_BAD_COMMAND if self.bad_command_seen else 0)
        data = message.encode({"rig_counter": self.status_counter % 16,
                               "rig_state": STATE_SAFE if self.safe else STATE_RUNNING, "estop": 0,
                               "fault_bits": faults, "commands_rejected": min(sum(self.rejected.values()), 65535)})
        self.status_counter += 1
        self.bad_command_seen = False
        self._send(message.frame_id, data)

    def _send(self, arbitration_id: int, data: bytes) -> None:
        try:
            self.bus.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False), timeout=0.01)
        except can.CanError:
            self.rejected["send_failed"] += 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="virtual_rig", description=__doc__.splitlines()[0])
    parser.add_argument("--interface", default="socketcan", help="python-can interface (socketcan, udp_multicast, virtual)")
    parser.add_argument("--channel", default="vcan0")
    parser.add_argument("--bitrate", type=int, default=1_000_000)
    parser.add_argument("--plant-config", default="bench_ep.yaml", help="bench file (effects of this 'rig')")
    parser.add_argument("--effects", default=None, help="comma-separated effects to switch on (default: the file's)")
    parser.add_argument("--rate", type=float, default=1000.0, help="cycle rate [Hz]")
    parser.add_argument("--command-timeout", type=float, default=0.05, help="safe state after this [s]")
    parser.add_argument("--dither", type=float, default=5.0, help="valve amplifier dither amplitude [V] (0: off)")
    parser.add_argument("--dither-frequency", type=float, default=100.0, help="dither frequency [Hz]")
    args = parser.parse_args(argv)
    try:
        for name, value in (("rate_hz", args.rate), ("command_timeout_s", args.command_timeout),
                            ("dither_amplitude_v", args.dither), ("dither_frequency_hz", args.dither_frequency)):
            check_parameter(name, value)
        applied = realtime_from_environment()   # HIL_RT_PRIORITY / HIL_CPUS, as the nodes
    except ValueError as error:
        print(f"virtual_rig: cannot start: {error}", file=sys.stderr)
        return 2
    if applied:
        print(f"virtual_rig: real-time scheduling: {applied}", file=sys.stderr)
    config = load_yaml(args.plant_config)
    if args.effects is not None:
        config["enabled_effects"] = [e for e in args.effects.split(",") if e]
    plant = make_plant("ep_bench", config)
    protocol = RigProtocol()
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    # Kernel filters on SocketCAN. Elsewhere python-can filters in software, and then
    # recv(0) returns None at the first frame it filters out although more are queued:
    # on udp_multicast the rig hears its own 3 sensor frames per cycle, so the drain in
    # read_commands stopped early and the commands queued up (measured: applied ~170 ms
    # late, the real-time HIL loop hunting by tens of bar). There, read_commands filters.
    filters = ([{"can_id": protocol.command.frame_id, "can_mask": 0x7FF, "extended": False}]
               if args.interface == "socketcan" else None)
    with can.Bus(interface=args.interface, channel=args.channel, bitrate=args.bitrate, can_filters=filters) as bus:
        rig = VirtualRig(bus, plant, protocol, 1.0 / args.rate, args.command_timeout, args.dither,
                         args.dither_frequency)
        print(f"virtual rig on {args.interface}:{args.channel}, effects: {', '.join(plant.bench.enabled) or 'none'}",
              flush=True)
        next_time = time.monotonic()
        while not stop:
            rig.cycle()
            next_time += rig.period
            delay = next_time - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -5 * rig.period:
                # fell behind (this VM stalls processes for up to ~0.17 s): resynchronise
                # instead of running a burst of cycles in which no command could arrive,
                # which would trip the command timeout although the host is fine
                next_time = time.monotonic()
                rig.resyncs += 1
    print(f"virtual rig stopped after {rig.cycles} cycles, {rig.resyncs} resyncs after stalls, "
          f"{rig.safe_entries} safe-state entries; "
          f"rejected frames: {dict(rig.rejected)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
