"""The HIL loop in lockstep: virtual rig <-CAN (config/rig.dbc, python-can virtual bus)->
the bridge's link core (:class:`~hydraulics_can.link.RigLink`) -> the controller core
(:class:`~hydraulics_ctrl.loop.ControlLoop`) with a scenario, one rig cycle per step.

The same code paths as the real-time setup ``./hil launch hil-virtual`` except
DDS and the wall clock: deterministic and as fast as the machine allows, so the
recording is exactly what the rig's plant saw (a real-time loop whose host
stalls it is not one a replay can follow). Writes a CSV in the csvio convention (row k: sensors after rig cycle k,
the command the rig applies in cycle k+1, decoded from its frame).

    ./hil run lockstep_hil OUT.csv [--effects a,b] [--scenario scenario_gap_demo.yaml]
"""
from __future__ import annotations

import argparse
import sys
import uuid

import can
import numpy as np

from hydraulics_can.link import RigLink
from hydraulics_can.protocol import HOST_ARM, RigProtocol
from hydraulics_can.virtual_rig import VirtualRig
from hydraulics_ctrl.loop import ControlLoop, load_phases
from hydraulics_hil.csvio import fail, unwritable, write_csv
from hydraulics_hil.paths import ConfigError, load_node_parameters, load_yaml
from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.plants.ep_bench.layout import INPUTS
from hydraulics_sim.plants import make_plant


def run(rig_config: dict, scenario: str = "scenario_gap_demo.yaml", controller: str = "controller.yaml",
        dt: float = 1e-3, overrides: dict | None = None, interface: str = "virtual", channel: str | None = None,
        duration_s: float | None = None) -> dict[str, np.ndarray]:
    """Run the scenario (or its first ``duration_s``) through the lockstep HIL loop on a
    python-can bus (default: a private ``virtual`` one; ``socketcan``/``vcan0`` in the
    SocketCAN VM tests, with the kernel filters the bridge and the rig use); returns
    the recorded columns."""
    table = load_signal_table()
    protocol = RigProtocol()
    cfg = load_node_parameters(controller)
    cfg.update({"dither_amplitude_v": 0.0, **(overrides or {})})
    loop = ControlLoop(table, cfg, load_yaml(str(cfg["bench_config"])))
    phases = load_phases(load_yaml(scenario))
    steps = int(round((duration_s or sum(p.duration_s for p in phases)) / dt))
    names = protocol.sensor_signal_names
    rows = np.full((steps, len(names)), np.nan)
    applied = np.empty((steps, len(INPUTS)))
    channel = channel or f"lockstep-hil-{uuid.uuid4().hex[:8]}"
    phase, phase_end, counter = -1, 0.0, None
    rig_ids = sorted({protocol.db.get_message_by_name(m).frame_id for m in protocol.sensor_messages}
                     | {protocol.db.get_message_by_name("RIG_STATUS").frame_id})
    rig_filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False}
                   for i in (protocol.command.frame_id, protocol.heartbeat.frame_id)]
    host_filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in rig_ids]
    with can.Bus(interface=interface, channel=channel, can_filters=rig_filters) as rig_bus, \
            can.Bus(interface=interface, channel=channel, can_filters=host_filters) as host_bus:
        rig = VirtualRig(rig_bus, make_plant("ep_bench", rig_config), protocol, period_s=dt)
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
                if sample is not None:   # the cycle's three sensor frames are in
                    values = sample[1]
            rows[k] = [values.get(n, np.nan) for n in names]
            if values:
                loop.on_sensors(list(values), list(values.values()), now)
            while phase < len(phases) - 1 and now >= phase_end - 1e-12:
                phase += 1
                phase_end += phases[phase].duration_s
                loop.apply_phase(phases[phase])
            command = loop.cycle(now, dt)
            frame, _safe = link.command_frame(command, link.last_status_time or 0.0)
            host_bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
            decoded, counter = protocol.decode_command(frame.arbitration_id, frame.data, counter)
            applied[k] = [decoded[n] for n in INPUTS]
        if rig.rejected or link.rejected:
            raise RuntimeError(f"frames rejected: rig {dict(rig.rejected)}, host {dict(link.rejected)}")
    columns = {"time": np.arange(steps) * dt}
    columns.update({n: rows[:, j] for j, n in enumerate(names)})
    columns.update({n: applied[:, j] for j, n in enumerate(INPUTS)})
    return columns


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="lockstep_hil", description=__doc__.splitlines()[0])
    parser.add_argument("output", help="CSV to write")
    parser.add_argument("--plant-config", default="bench_ep.yaml", help="the virtual rig's bench file")
    parser.add_argument("--effects", default=None, help="comma-separated effects of the rig (default: the file's)")
    parser.add_argument("--scenario", default="scenario_gap_demo.yaml")
    args = parser.parse_args(argv)
    problem = unwritable(args.output)
    if problem:
        return fail("lockstep_hil", f"cannot write {args.output}: {problem}")
    try:
        config = load_yaml(args.plant_config)
        if args.effects is not None:
            config["enabled_effects"] = [e for e in args.effects.split(",") if e]
        columns = run(config, args.scenario)
        write_csv(columns, args.output)
    except (ConfigError, ValueError, KeyError, OSError) as error:
        return fail("lockstep_hil", error)
    print(f"{args.output}: {columns['time'].size} samples of the lockstep HIL loop "
          f"(rig effects: {', '.join(config.get('enabled_effects') or []) or 'none'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
