"""The HIL loop in lockstep: virtual rig <-CAN (the plant's DBC, python-can virtual bus)->
the bridge's link core (:class:`~hydraulics_can.link.RigLink`) -> a command source, one
rig cycle per step. The rig's plant is the one its bench file is for (``plant`` key,
default the EP bench); the command source is the controller core
(:class:`~hydraulics_ctrl.loop.ControlLoop`, the EP bench's) with a set-point scenario,
or, for any plant, the plant's open-loop identification scenario (``--open-loop S``).

The same code paths as the real-time setup ``./hil launch hil-virtual`` except
DDS and the wall clock: deterministic and as fast as the machine allows, so the
recording is exactly what the rig's plant saw (a real-time loop whose host
stalls it is not one a replay can follow). Writes a CSV in the csvio convention (row k: sensors after rig cycle k,
the command the rig applies in cycle k+1, decoded from its frame).

    ./hil run lockstep_hil OUT.csv [--effects a,b] [--scenario scenario_gap_demo.yaml]
    ./hil run lockstep_hil OUT.csv --plant-config fixed_pump_line/bench.yaml --open-loop 14
"""
from __future__ import annotations

import argparse
import sys
import uuid
from typing import Protocol

import can
import numpy as np

from hydraulics_can.link import RigLink
from hydraulics_can.protocol import HOST_ARM, RigProtocol
from hydraulics_can.virtual_rig import VirtualRig
from hydraulics_ctrl.loop import ControlLoop, load_phases
from hydraulics_ctrl.open_loop import OpenLoopCommands
from hydraulics_hil.csvio import fail, unwritable, write_csv
from hydraulics_hil.paths import ConfigError, load_node_parameters, load_yaml
from hydraulics_hil.signals import SignalTable, load_signal_table
from hydraulics_sim.plants import make_plant, plant_files, plant_of


CONTROLLED = ("ep_bench", "espcs", "drive_train")   # plants the controller core has a law for (hydraulics_ctrl.loop)


class CommandSource(Protocol):
    """What answers the rig's samples in the lockstep loop."""

    duration_s: float

    def on_sample(self, values: dict[str, float], now: float) -> None: ...
    def command(self, now: float, dt: float) -> dict[str, float]: ...


class ScenarioController:
    """The controller core with a set-point scenario (config/scenario_*.yaml), phase by phase."""

    def __init__(self, table: SignalTable, controller: str, scenario: str, overrides: dict | None = None) -> None:
        cfg = load_node_parameters(controller)
        cfg.update({"dither_amplitude_v": 0.0, **(overrides or {})})
        self.loop = ControlLoop(table, cfg, load_yaml(str(cfg["bench_config"])))
        self.phases = load_phases(load_yaml(scenario))
        self.duration_s = sum(p.duration_s for p in self.phases)
        self.phase, self.phase_end = -1, 0.0

    def on_sample(self, values: dict[str, float], now: float) -> None:
        self.loop.on_sensors(list(values), list(values.values()), now)

    def command(self, now: float, dt: float) -> dict[str, float]:
        while self.phase < len(self.phases) - 1 and now >= self.phase_end - 1e-12:
            self.phase += 1
            self.phase_end += self.phases[self.phase].duration_s
            self.loop.apply_phase(self.phases[self.phase])
        return self.loop.cycle(now, dt)


class OpenLoopScenario:
    """A plant's identification scenario (:class:`~hydraulics_ctrl.open_loop.OpenLoopCommands`)
    from cycle 0, then its safe command."""

    def __init__(self, plant: str, table: SignalTable, duration_s: float, dt: float, seed: int = 0) -> None:
        self.commands = OpenLoopCommands.for_plant(plant, table, duration_s, dt, seed)
        self.duration_s = self.commands.duration_s

    def on_sample(self, values: dict[str, float], now: float) -> None:
        pass

    def command(self, now: float, dt: float) -> dict[str, float]:
        return dict(zip(self.commands.names, (float(v) for v in self.commands.at(now))))


def run(rig_config: dict, scenario: str = "scenario_gap_demo.yaml", controller: str = "controller.yaml",
        dt: float = 1e-3, overrides: dict | None = None, interface: str = "virtual", channel: str | None = None,
        duration_s: float | None = None, open_loop_s: float | None = None, seed: int = 0) -> dict[str, np.ndarray]:
    """Run the scenario (or its first ``duration_s``) through the lockstep HIL loop on a
    python-can bus (default: a private ``virtual`` one; ``socketcan``/``vcan0`` in the
    SocketCAN VM tests, with the kernel filters the bridge and the rig use); returns
    the recorded columns. ``open_loop_s``: the plant's own identification scenario of
    that length (seed ``seed``) instead of the controller and ``scenario``.

    Raises:
        ValueError: the bench file's plant is unknown, or has no controller here and no
            ``open_loop_s`` was asked for.
    """
    plant = plant_of(rig_config, "rig config")
    files = plant_files(plant)
    table = load_signal_table(files.signals)
    protocol = RigProtocol(files.dbc, table)
    if open_loop_s is not None:
        source: CommandSource = OpenLoopScenario(plant, table, open_loop_s, dt, seed)
    elif plant == "ep_bench":
        source = ScenarioController(table, controller, scenario, overrides)
    elif plant in CONTROLLED:
        # the controller core's law for this plant, designed on the plant's own bench file
        # (its nominal values: the rig's effects are what a controller is not told)
        source = ScenarioController(table, controller, scenario,
                                    {"bench_config": files.bench, "signals": files.signals, **(overrides or {})})
    else:
        raise ValueError(f"the controller core has no law for the {plant} plant; it runs its open-loop "
                         "scenario (open_loop_s, --open-loop S)")
    steps = int(round((duration_s or source.duration_s) / dt))
    names = protocol.sensor_signal_names
    rig_plant = make_plant(plant, rig_config)
    commands = tuple(rig_plant.command_names)
    rows = np.full((steps, len(names)), np.nan)
    applied = np.empty((steps, len(commands)))
    channel = channel or f"lockstep-hil-{uuid.uuid4().hex[:8]}"
    counter = None
    rig_ids = sorted({protocol.db.get_message_by_name(m).frame_id for m in protocol.sensor_messages}
                     | {protocol.db.get_message_by_name("RIG_STATUS").frame_id})
    rig_filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False}
                   for i in (protocol.command.frame_id, protocol.heartbeat.frame_id)]
    host_filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in rig_ids]
    with can.Bus(interface=interface, channel=channel, can_filters=rig_filters) as rig_bus, \
            can.Bus(interface=interface, channel=channel, can_filters=host_filters) as host_bus:
        rig = VirtualRig(rig_bus, rig_plant, protocol, period_s=dt)
        link = RigLink(protocol)
        frame, _ = link.command_frame(None, 0.0)
        host_bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
        heartbeat_every = max(1, round(0.01 / dt))   # the host's heartbeat at 100 Hz, asking the rig to arm
        for k in range(steps):
            now = k * dt
            if k % heartbeat_every == 0:
                beat = link.heartbeat_frame(HOST_ARM)
                host_bus.send(can.Message(arbitration_id=beat.arbitration_id, data=beat.data, is_extended_id=False))
            rig.cycle()
            values = {}
            while (message := host_bus.recv(0.0)) is not None:
                sample = link.on_message(message)
                if sample is not None:   # the cycle's sensor frames are in
                    values = sample[1]
            rows[k] = [values.get(n, np.nan) for n in names]
            if values:
                source.on_sample(values, now)
            command = source.command(now, dt)
            frame, _safe = link.command_frame(command, link.last_status_time or 0.0)
            host_bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
            decoded, counter = protocol.decode_command(frame.arbitration_id, frame.data, counter)
            applied[k] = [decoded[n] for n in commands]
        if rig.rejected or link.rejected:
            raise RuntimeError(f"frames rejected: rig {dict(rig.rejected)}, host {dict(link.rejected)}")
    columns = {"time": np.arange(steps) * dt}
    columns.update({n: rows[:, j] for j, n in enumerate(names)})
    columns.update({n: applied[:, j] for j, n in enumerate(commands)})
    return columns


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="lockstep_hil", description=__doc__.splitlines()[0])
    parser.add_argument("output", help="CSV to write")
    parser.add_argument("--plant-config", default="ep_bench/bench.yaml", help="the virtual rig's bench file")
    parser.add_argument("--effects", default=None, help="comma-separated effects of the rig (default: the file's)")
    parser.add_argument("--scenario", default="scenario_gap_demo.yaml",
                        help="the controller's set-point scenario (EP bench)")
    parser.add_argument("--open-loop", type=float, default=None, metavar="S",
                        help="instead: the plant's open-loop identification scenario of S seconds (any plant)")
    parser.add_argument("--seed", type=int, default=0, help="the open-loop scenario's seed")
    args = parser.parse_args(argv)
    problem = unwritable(args.output)
    if problem:
        return fail("lockstep_hil", f"cannot write {args.output}: {problem}")
    try:
        config = load_yaml(args.plant_config)
        if args.effects is not None:
            config["enabled_effects"] = [e for e in args.effects.split(",") if e]
        columns = run(config, args.scenario, open_loop_s=args.open_loop, seed=args.seed)
        write_csv(columns, args.output, plant_files(plant_of(config, args.plant_config)).signals)
    except (ConfigError, ValueError, KeyError, OSError, RuntimeError) as error:
        return fail("lockstep_hil", error)
    print(f"{args.output}: {columns['time'].size} samples of the lockstep HIL loop "
          f"(rig effects: {', '.join(config.get('enabled_effects') or []) or 'none'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
