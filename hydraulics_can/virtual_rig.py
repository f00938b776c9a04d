"""Virtual rig: a stand-in for the rig electronics that speaks a plant's CAN protocol
(its DBC and signal table, e.g. config/ep_bench/rig.dbc) on a CAN bus, backed by one of the
plant models of hydraulics_sim (``--plant``, default the EP bench).

Every 1 ms it takes the frames that came (command and host heartbeat), steps the
plant, and sends the four sensor frames of the cycle (cycle counter, checksum);
every 10 ms its status frame (rolling counter, state, E-stop, fault bits,
checksum). Like a rig controller it applies motion commands only while armed:
it arms on the host's heartbeat asking to (``host_state`` arm) while that
heartbeat is current and a valid command has come; a command timeout, a host
heartbeat timeout, a command with a bad checksum or counter, or the E-stop while
armed latch a fault (the signal table's safe command) until the host's heartbeat
asks for a reset. Frames that do not decode are counted by reason, never fatal.
No ROS.

Run: ``./hil run virtual_rig --interface udp_multicast --channel 239.74.163.2``
(``--plant fixed_pump_line``: the fixed pump line on config/fixed_pump_line/'s protocol)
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

from hydraulics_can.link import prefilter_by_id
from hydraulics_can.protocol import (FAULT_BAD_COMMAND, FAULT_COMMAND_TIMEOUT, FAULT_ESTOP, FAULT_HOST_TIMEOUT,
                                     HOST_ARM, HOST_IDLE, HOST_RESET, STATE_FAULT, STATE_READY, STATE_RUNNING,
                                     ProtocolError, RigProtocol, is_malformed_frame)
from hydraulics_hil.paths import ConfigError, check_parameter, load_yaml
from hydraulics_hil.realtime import realtime_from_environment
from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.plants import PLANTS, make_plant, plant_files

FAULT_BITS = {"command_timeout": FAULT_COMMAND_TIMEOUT, "bad_checksum": FAULT_BAD_COMMAND,
              "bad_counter": FAULT_BAD_COMMAND, "host_timeout": FAULT_HOST_TIMEOUT, "estop": FAULT_ESTOP}


class VirtualRig:
    """Rig logic over a python-can bus; call :meth:`cycle` once per period.

    States: ``ready`` (disarmed, safe command), ``running`` (armed, the host's command),
    ``fault`` (latched, safe command, until a host reset). Timeouts are counted in rig
    cycles: the rig's own clock, as on a rig controller.
    """

    def __init__(self, bus: can.BusABC, plant, protocol: RigProtocol, period_s: float = 1e-3,
                 command_timeout_s: float = 0.05, dither_amplitude_v: float = 0.0,
                 dither_frequency_hz: float = 100.0, host_timeout_s: float = 0.05) -> None:
        self.bus = bus
        self.plant = plant
        self.protocol = protocol
        self.period = period_s
        self.timeout_cycles = max(1, round(command_timeout_s / period_s))
        self.host_timeout_cycles = max(1, round(host_timeout_s / period_s))
        self.command = protocol.table.safe_command()
        self.last_counter: int | None = None
        self.last_host_counter: int | None = None
        self.cycles_without_command = self.timeout_cycles + 1
        self.cycles_without_host = self.host_timeout_cycles + 1
        self.host_state = HOST_IDLE
        self.state = "ready"
        self.fault_reason = ""
        self.faults: Counter[str] = Counter()
        self.estop = False          # the rig's E-stop input (a test or a signal sets it)
        self.rejected: Counter[str] = Counter()
        self.cycles = 0
        self.status_counter = 0
        self.resyncs = 0
        # the valve amplifier's own dither (as rig electronics generate it), added to the
        # commanded voltage: a host stall then cannot freeze the dither at a peak
        self.dither_amplitude = dither_amplitude_v
        self.dither_frequency = dither_frequency_hz
        self.dither_command = getattr(plant, "dither_command", None)
        if dither_amplitude_v and self.dither_command is None:
            raise ValueError("dither: this plant has no valve whose amplifier dithers (dither_command)")
        self.safe_entries = 0
        self._was_safe = True
        # the sensors of the protocol that echo the command applied in the cycle (RIG_SENSORS_5)
        self.echoes = [(echo, command) for echo, command in protocol.table.echoes().items()
                       if echo in protocol.sensor_signal_names]

    @property
    def safe(self) -> bool:
        """Whether the rig applies the safe command (not armed and running)."""
        return self.state != "running"

    def _fault(self, reason: str) -> None:
        if self.state != "fault":
            self.state, self.fault_reason = "fault", reason
            self.faults[reason] += 1

    def read_frames(self) -> None:
        """Drain the receive queue: the newest valid command, the host's heartbeat. A frame
        the bus itself cannot hand over (e.g. a DLC over 8 on a classic bus) is counted."""
        while True:
            try:
                message = self.bus.recv(0.0)
            except Exception as error:  # noqa: BLE001 - one bad frame is counted; a broken bus too, then retried
                self.rejected["malformed_frame" if is_malformed_frame(error) else "bus_error"] += 1
                return
            if message is None:
                return
            if message.is_error_frame:
                self.rejected["error_frame"] += 1
                continue
            if message.arbitration_id == self.protocol.command.frame_id:
                self._on_command(message)
            elif message.arbitration_id == self.protocol.heartbeat.frame_id:
                self._on_heartbeat(message)

    def _on_command(self, message: can.Message) -> None:
        try:
            values, self.last_counter = self.protocol.decode_command(
                message.arbitration_id, bytes(message.data), self.last_counter)
        except ProtocolError as error:
            self.rejected[error.kind] += 1
            if error.kind == "bad_counter":
                self.last_counter = error.counter   # take up the sequence again: but while
            if self.state == "running" and error.kind in ("bad_checksum", "bad_counter"):
                self._fault(error.kind)             # running, only a reset and a new arm go on
            return
        except Exception:  # noqa: BLE001 - never let a frame stop the rig's cycle
            self.rejected["malformed"] += 1
            return
        self.command = values
        self.cycles_without_command = 0

    def _on_heartbeat(self, message: can.Message) -> None:
        try:
            state, counter = self.protocol.decode_heartbeat(message.arbitration_id, bytes(message.data))
        except ProtocolError as error:
            self.rejected[f"heartbeat_{error.kind}"] += 1
            return
        if self.last_host_counter is not None and counter != (self.last_host_counter + 1) % 16:
            self.rejected["heartbeat_counter_jump"] += 1
        self.last_host_counter = counter
        self.host_state = state
        self.cycles_without_host = 0
        if state == HOST_RESET and self.state == "fault":
            self.state, self.fault_reason = "ready", ""

    def update_state(self) -> None:
        """The arming rules, once per cycle after the frames were read."""
        host_ok = self.cycles_without_host <= self.host_timeout_cycles
        command_ok = self.cycles_without_command <= self.timeout_cycles
        if self.state == "running":
            if self.estop:
                self._fault("estop")
            elif not host_ok:
                self._fault("host_timeout")
            elif not command_ok:
                self._fault("command_timeout")
            elif self.host_state == HOST_IDLE:
                self.state = "ready"                 # an orderly disarm
        elif self.state == "ready" and self.host_state == HOST_ARM and host_ok and command_ok and not self.estop:
            self.state = "running"

    def cycle(self) -> None:
        self.read_frames()
        self.cycles_without_command += 1
        self.cycles_without_host += 1
        self.update_state()
        if self.safe and not self._was_safe:
            self.safe_entries += 1
        self._was_safe = self.safe
        command = dict(self.protocol.table.safe_command() if self.safe else self.command)
        if self.dither_amplitude and not self.safe:
            name = self.dither_command
            limits = self.protocol.table.by_name(name)
            dither = self.dither_amplitude * math.sin(2.0 * math.pi * self.dither_frequency * self.cycles * self.period)
            command[name] = min(max(command[name] + dither, limits.minimum), limits.maximum)
        self.plant.step(np.array([command[name] for name in self.plant.command_names]), self.period)
        measured = dict(zip(self.plant.sensor_names, self.plant.sensors()))
        measured.update({echo: command[name] for echo, name in self.echoes})
        for frame in self.protocol.encode_sensors(measured, self.cycles):
            self._send(frame.arbitration_id, frame.data)
        if self.cycles % max(1, round(0.01 / self.period)) == 0:
            self.send_status()
        self.cycles += 1

    def send_status(self) -> None:
        state = {"ready": STATE_READY, "running": STATE_RUNNING, "fault": STATE_FAULT}[self.state]
        faults = FAULT_BITS.get(self.fault_reason, 0) | (FAULT_ESTOP if self.estop else 0)
        frame = self.protocol.encode_status(self.status_counter, state, self.estop, faults,
                                            sum(self.rejected.values()))
        self.status_counter += 1
        self._send(frame.arbitration_id, frame.data)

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
    parser.add_argument("--plant", default="ep_bench", choices=sorted(PLANTS), help="plant model of this 'rig'")
    parser.add_argument("--plant-config", default=None,
                        help="bench file (effects of this 'rig'; default: the plant's, e.g. ep_bench/bench.yaml)")
    parser.add_argument("--signals", default=None, help="signal table (default: the plant's)")
    parser.add_argument("--dbc", default=None, help="DBC of the rig protocol (default: the plant's)")
    parser.add_argument("--effects", default=None, help="comma-separated effects to switch on (default: the file's)")
    parser.add_argument("--rate", type=float, default=1000.0, help="cycle rate [Hz]")
    parser.add_argument("--command-timeout", type=float, default=0.05, help="safe state after this [s]")
    parser.add_argument("--host-timeout", type=float, default=0.05,
                        help="no host heartbeat for this long: safe state, latched [s]")
    parser.add_argument("--dither", type=float, default=None,
                        help="valve amplifier dither amplitude [V] (0: off; default 5 where the plant has a valve)")
    parser.add_argument("--dither-frequency", type=float, default=100.0, help="dither frequency [Hz]")
    args = parser.parse_args(argv)
    try:
        for name, value in (("rate_hz", args.rate), ("command_timeout_s", args.command_timeout),
                            ("host_timeout_s", args.host_timeout),
                            ("dither_amplitude_v", 0.0 if args.dither is None else args.dither),
                            ("dither_frequency_hz", args.dither_frequency)):
            check_parameter(name, value)
        applied = realtime_from_environment()   # HIL_RT_PRIORITY / HIL_CPUS, as the nodes
    except ValueError as error:
        print(f"virtual_rig: cannot start: {error}", file=sys.stderr)
        return 2
    if applied:
        print(f"virtual_rig: real-time scheduling: {applied}", file=sys.stderr)
    try:
        files = plant_files(args.plant)
        config = load_yaml(args.plant_config or files.bench)
        if args.effects is not None:
            if "enabled_effects" not in config:
                raise ValueError(f"--effects: the {args.plant} plant's bench file has no enabled_effects")
            config["enabled_effects"] = [e for e in args.effects.split(",") if e]
        plant = make_plant(args.plant, config)
        protocol = RigProtocol(args.dbc or files.dbc, load_signal_table(args.signals or files.signals))
        missing = [n for n in plant.command_names if n not in protocol.signal_of]
        if missing or set(plant.sensor_names) != set(protocol.sensor_signal_names) - set(protocol.table.echoes()):
            raise ValueError(f"the {args.plant} plant's commands {list(plant.command_names)} and sensors "
                             f"{list(plant.sensor_names)} are not those of the protocol "
                             f"({list(protocol.signal_of)})")
        dithered = getattr(plant, "dither_command", None)
        dither = args.dither if args.dither is not None else 5.0 if dithered else 0.0
        if dither and not dithered:
            raise ValueError(f"--dither: the {args.plant} plant has no valve whose amplifier dithers")
    except (ConfigError, ProtocolError, ValueError, KeyError, TypeError, OSError) as error:
        print(f"virtual_rig: cannot start: {type(error).__name__}: {error}", file=sys.stderr)
        return 2
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    estop = []   # SIGUSR1 presses the E-stop, SIGUSR2 releases it (a test bench's button)
    signal.signal(signal.SIGUSR1, lambda *_: estop.append(True))
    signal.signal(signal.SIGUSR2, lambda *_: estop.append(False))
    # Kernel filters on SocketCAN. Elsewhere python-can filters in software, and then
    # recv(0) returns None at the first frame it filters out although more are queued:
    # on udp_multicast the rig hears its own 3 sensor frames per cycle, so the drain in
    # read_commands stopped early and the commands queued up (measured: applied ~170 ms
    # late, the real-time HIL loop hunting by tens of bar). There, read_commands filters.
    filters = ([{"can_id": i, "can_mask": 0x7FF, "extended": False}
                for i in (protocol.command.frame_id, protocol.heartbeat.frame_id)]
               if args.interface == "socketcan" else None)
    with can.Bus(interface=args.interface, channel=args.channel, bitrate=args.bitrate, can_filters=filters) as bus:
        prefilter_by_id(bus, (protocol.command.frame_id, protocol.heartbeat.frame_id))   # udp_multicast only
        rig = VirtualRig(bus, plant, protocol, 1.0 / args.rate, args.command_timeout, dither,
                         args.dither_frequency, args.host_timeout)
        effects = getattr(getattr(plant, "bench", None), "enabled", ())
        print(f"virtual rig ({args.plant}) on {args.interface}:{args.channel}, effects: {', '.join(effects) or 'none'}",
              flush=True)
        next_time = time.monotonic()
        while not stop:
            if estop:
                rig.estop = estop[-1]
                estop.clear()
            rig.cycle()
            next_time += rig.period
            delay = next_time - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -5 * rig.period:
                # fell behind (a host that stalls the process): resynchronise
                # instead of running a burst of cycles in which no command could arrive,
                # which would trip the command timeout although the host is fine
                next_time = time.monotonic()
                rig.resyncs += 1
    print(f"virtual rig stopped after {rig.cycles} cycles, {rig.resyncs} resyncs after stalls, "
          f"{rig.safe_entries} safe-state entries, faults {dict(rig.faults)}; "
          f"rejected frames: {dict(rig.rejected)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
