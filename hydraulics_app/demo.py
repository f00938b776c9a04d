"""The main job (``./hil demo``): the sim-to-rig gap story end to end.

1. The HIL loop: virtual rig (the EP bench with a *hidden* effect and sensor
   noise switched on) <-CAN (config/ep_bench/rig.dbc)-> the bridge's link core <-> the
   controller core, on config/scenario_gap_demo.yaml, in lockstep over a
   python-can virtual bus (:mod:`hydraulics_can.lockstep_hil`), recorded as the
   rig's CSV. ``--realtime`` runs ``./hil launch hil-virtual`` instead (separate
   processes over udp_multicast and DDS, in real time): on a machine that stalls
   processes for tens of ms (virtual machines do), such a recording is not one a replay
   can follow (the rig's plant pauses while the host clock runs on).
2. The pure sim loop on the same scenario (``./hil launch sim``: sim node and
   controller node as separate processes, real time), recorded to a bag.
3. Both bags to CSV; the closed loops compared block by block.
4. The gap diagnosis of the rig recording against the sim's configuration
   (which was never told the hidden effect): prints the headline (where, which
   effect, how far the gap shrank) and writes the HTML report.

``./hil demo --plant espcs`` tells the same story on the servo pump of seed 001 (the
ESPCS: its own DBC, its compound pressure control, a hidden pump leakage or accumulator
pre-charge error; :func:`espcs_demo`).

``./hil demo --loop-only`` runs the earlier closed-loop pressure demo:
starts the sim node (EP pump bench, seed 002) and the controller node
(model-based pressure control: flow feed-forward in the spirit of seed 001 over
the inverse-EP-map angle loop) as separate processes, runs the pressure
scenario in lockstep (deterministic, as fast as the two processes answer each
other), watches the topics from this process, and prints per phase how well
the pressure is held. With ``--controller pid`` the baseline runs instead.
Later issues add the CAN rig, recording and the gap report.
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time

import numpy as np

from hydraulics_ctrl.loop import load_phases
from hydraulics_hil.paths import config_file, load_node_parameters, load_yaml

BAR = 1e5
PERIOD_S = 1e-3
# --realtime: every watchdog of the HIL loop (launch --loop-timeout), above the 50-100 ms
# hold-offs of a loaded virtual machine (at the nodes' own 20-50 ms, a run latched the
# rig's host timeout 2 s in and recorded a pump at rest for 26 s)
REALTIME_LOOP_TIMEOUT_S = 0.1
# and the loop's nodes on SCHED_FIFO where this process may (as on a test bench): on normal
# scheduling the Python virtual rig fell behind its 1 kHz 611 times in 26 s, and a 0.1 s gap
# of its status frames latched the bridge's heartbeat fault
REALTIME_PRIORITY = 50


def start(exe: str, *ros_args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hydraulics_app.run", exe, "--ros-args", *ros_args])


def stop(process: subprocess.Popen) -> int:
    if process.poll() is None:
        process.send_signal(2)
    try:
        return process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()
        return process.wait()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="./hil demo", description=__doc__.splitlines()[0])
    parser.add_argument("--loop-only", action="store_true", help="only the lockstep closed-loop pressure demo")
    parser.add_argument("--scenario", default=None, help="controller scenario file")
    parser.add_argument("--controller", default="model", choices=("model", "pid"))
    parser.add_argument("--hidden-effect", default="entrained_air",
                        help="effect switched on in the virtual rig only ('random': drawn, printed at the end)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the rig's sensor noise (and of --hidden-effect random): the same seed, the "
                             "same rig recording and diagnosis; another seed, another noise realisation (the "
                             "lockstep loop; a --realtime recording also depends on the host's timing)")
    parser.add_argument("--out", default="runs/demo", help="where bags, CSVs and the report go")
    parser.add_argument("--realtime", action="store_true",
                        help="the HIL loop as separate real-time processes over udp_multicast (see above)")
    parser.add_argument("--plant", default="ep_bench", choices=("ep_bench", "espcs"),
                        help="espcs: the same story on the servo pump of seed 001 (hidden effect: pump_leakage "
                             "or precharge_error)")
    args = parser.parse_args(argv)
    if args.plant == "espcs":
        if args.loop_only or args.realtime:
            parser.error("--plant espcs: the gap story only (its HIL loop in lockstep, its sim loop in real time)")
        return espcs_demo(args)
    if not args.loop_only:
        return gap_demo(args)
    args.scenario = args.scenario or "scenario_pressure.yaml"

    import rclpy
    from sensor_msgs.msg import JointState

    from hydraulics_hil.ros import SIGNAL_QOS

    phases = load_phases(load_yaml(args.scenario))
    duration = sum(p.duration_s for p in phases)
    bench = load_yaml("ep_bench/bench.yaml")
    print("hydraulics_hil demo: closed-loop pressure control of the EP pump bench")
    print(f"  scenario {config_file(args.scenario)} ({duration:.0f} s), controller: {args.controller}")
    print(f"  bench {config_file('ep_bench/bench.yaml')}, effects on: {', '.join(bench.get('enabled_effects', []))}")
    print(f"  isolation: {os.environ.get('HIL_ISOLATION', 'none')}, ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')}")
    sim = start("sim_node", "-p", "lockstep:=true", "-p", "lockstep_subscribers:=2")  # controller + this monitor
    ctrl = start("controller_node", "--params-file", str(config_file("controller.yaml")),
                 "-p", f"scenario:={args.scenario}", "-p", "lockstep:=true", "-p", f"controller:={args.controller}")
    rclpy.init()
    node = rclpy.create_node("hydraulics_demo")
    samples: dict[int, dict[str, float]] = {}

    def on_sensors(msg: JointState) -> None:
        k = round((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9) / PERIOD_S)
        samples[k] = dict(zip(msg.name, msg.position))

    node.create_subscription(JointState, "/hydraulics/sensors", on_sensors, SIGNAL_QOS)
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    wall_start = time.monotonic()
    last_report = 0.0
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and (not samples or max(samples) * PERIOD_S < duration):
            if sim.poll() is not None or ctrl.poll() is not None:
                print("a node died: sim_node" if sim.poll() is not None else "a node died: controller_node",
                      file=sys.stderr)
                return 1
            executor.spin_once(timeout_sec=0.05)
            if samples and time.monotonic() - last_report > 2.0:
                last_report = time.monotonic()
                print(f"  ... sim time {max(samples) * PERIOD_S:5.1f} s of {duration:.0f} s", flush=True)
        if not samples or max(samples) * PERIOD_S < duration:
            print("the loop did not finish the scenario within 300 s", file=sys.stderr)
            return 1
    finally:
        codes = stop(ctrl), stop(sim)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    wall = time.monotonic() - wall_start
    steps = np.array(sorted(samples))
    t = steps * PERIOD_S
    pressure = np.array([samples[k]["pump_pressure"] for k in steps])
    tan_max = math.tan(bench["parameters"]["swash_max_angle"])
    alpha = np.tan([samples[k]["swash_angle"] for k in steps]) / tan_max
    flow = np.array([samples[k]["pump_flow"] for k in steps])
    print(f"\n{'phase':<7}{'time s':>12}{'set bar':>9}{'load':>6}{'p mean bar':>12}{'band MPa':>10}"
          f"{'alpha':>7}{'Q l/min':>9}")
    begin, worst = 0.0, None
    # a phase changes the values it names, the others hold (ControlLoop.apply_phase)
    held = {"load_valve_opening": float(load_node_parameters("controller.yaml")["load_valve_opening"])}
    for i, phase in enumerate(phases, 1):
        held.update(phase.values)
        end = begin + phase.duration_s
        window = (t >= max(begin, end - 0.5)) & (t < end)   # the settled window, inside the phase
        target = held.get("pressure_setpoint")   # none yet (an angle scenario): no pressure band
        row = f"{i:<7}{begin:>5.1f}-{end:<6.1f}"
        if not window.any():
            print(f"{row}{'-':>9}{held['load_valve_opening']:>6.2f}   (no samples)")
        else:
            set_text, band_text = f"{'-':>9}", f"{'-':>10}"
            if target is not None:
                band = float(np.max(np.abs(pressure[window] - target)))
                worst = band if worst is None else max(worst, band)
                set_text, band_text = f"{target / BAR:>9.1f}", f"{band / 1e6:>10.4f}"
            print(f"{row}{set_text}{held['load_valve_opening']:>6.2f}{np.mean(pressure[window]) / BAR:>12.2f}"
                  f"{band_text}{np.mean(alpha[window]):>7.3f}{np.mean(flow[window]) * 6e4:>9.1f}")
        begin = end
    print(f"\n{steps.size} of {steps[-1] + 1} samples seen, {duration:.0f} s of sim time in {wall:.1f} s wall "
          f"(lockstep, {steps[-1] / wall:.0f} steps/s across the two processes).")
    if worst is not None:
        print(f"pressure band over the settled windows (last 0.5 s of each phase): +-{worst / 1e6:.4f} MPa "
              f"(seed 001 reports +-0.12 MPa with PID and +-0.037 MPa with its compensation)")
    return 0 if codes == (0, 0) else 1


def espcs_demo(args) -> int:
    """``./hil demo --plant espcs``: the same story on the servo pump of seed 001. The
    virtual rig (the ESPCS with one more effect, hidden, and white transducer noise) is
    controlled over its CAN protocol (config/espcs/rig.dbc) by the compound pressure
    control, in lockstep; the sim loop runs in real time (``./hil launch espcs``); the
    rig's recording is diagnosed against the bench file."""
    from pathlib import Path

    from hydraulics_app import launch
    from hydraulics_app.rig_recordings import add_noise
    from hydraulics_can.lockstep_hil import run as run_hil
    from hydraulics_can.protocol import RigProtocol
    from hydraulics_hil.csvio import bag_to_table, write_csv
    from hydraulics_hil.signals import load_signal_table
    from hydraulics_sim.diagnosis import DiagnosisError, diagnose
    from hydraulics_sim.plants.espcs.model import EFFECTS

    signals, scenario = "espcs/signals.yaml", args.scenario or "espcs/scenario_gap_demo.yaml"
    duration = sum(p.duration_s for p in load_phases(load_yaml(scenario)))
    bench = load_yaml("espcs/bench.yaml")
    sim_effects = list(bench.get("enabled_effects") or [])
    choices = [n for n in EFFECTS if n not in sim_effects]
    rng = np.random.default_rng(args.seed)
    requested = "pump_leakage" if args.hidden_effect == "entrained_air" else args.hidden_effect   # (the EP default)
    hidden = str(rng.choice(choices)) if requested == "random" else requested
    if hidden not in choices or args.seed < 0:
        print(f"--hidden-effect must be one of {', '.join(choices)} or random (and --seed >= 0)", file=sys.stderr)
        return 2
    out = Path(args.out) / time.strftime("espcs_%Y%m%d_%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    # the hidden effect at 1.5-2.5x the bench file's typical size
    size = float(rng.uniform(1.5, 2.5))
    rig = dict(bench, enabled_effects=sim_effects + [hidden],
               effects={**bench["effects"], hidden: {k: v * size for k, v in bench["effects"][hidden].items()}})
    print("hydraulics_hil demo, servo pump (seed 001): why do the sim and the rig disagree?")
    print(f"  scenario {config_file(scenario)} ({duration:.0f} s); sim effects: {', '.join(sim_effects)}")
    print(f"  the virtual rig has one more effect on, hidden from the diagnosis: {hidden} at {size:.2f}x the "
          f"bench file's size; transducer noise 0.02 % of range, seed {args.seed}\n")
    started = time.monotonic()
    print("[1/4] HIL loop: virtual rig <-CAN (config/espcs/rig.dbc, virtual bus)-> link -> compound pressure "
          "control, lockstep, recording", flush=True)
    protocol = RigProtocol("espcs/rig.dbc", load_signal_table(signals))
    tables = {"rig": add_noise(run_hil(rig, scenario), 2e-4, args.seed, protocol)}
    print("[2/4] sim loop: sim node <-DDS-> controller node on the same scenario, real time, recording", flush=True)
    code = launch.main(["espcs", "--bag", str(out / "sim"), "--scenario", scenario, "--duration", f"{duration + 1:.1f}"])
    if code != 0:
        return code
    print("[3/4] bag -> CSV", flush=True)
    tables["sim"] = bag_to_table(out / "sim", signals=signals)
    for name in ("rig", "sim"):
        write_csv(tables[name], out / f"{name}.csv", signals)
        print(f"  {out / (name + '.csv')}: {tables[name]['time'].size} samples")
    _compare_loops(tables["rig"], tables["sim"], 3.0, "cylinder_pressure_1")
    print("[4/4] gap diagnosis of the rig recording (the sim configuration only; the hidden effect is not told)",
          flush=True)
    try:
        result = diagnose(out / "rig.csv", "espcs/bench.yaml")
    except DiagnosisError as error:
        print(f"diagnosis: {error}", file=sys.stderr)
        return 1
    report = result.write_report(out / "report")
    print("\n" + result.headline())
    named = result.outcome["named"]
    right = named[:1] == [hidden]
    print(f"\nhidden effect: {hidden} at {size:.2f}x; the diagnosis named {', '.join(named) or 'nothing'} "
          f"({'right' if right else 'not the hidden one'})")
    print(f"report: {report}\nrecordings: {out / 'rig.csv'}, {out / 'sim'} (bag); "
          f"{time.monotonic() - started:.0f} s in all")
    if not right:
        print(f"demo: the diagnosis did not name the hidden effect {hidden} first", file=sys.stderr)
        return 1
    return 0


def gap_demo(args) -> int:
    from pathlib import Path

    from hydraulics_app import launch
    from hydraulics_hil.csvio import bag_to_table, write_csv
    from hydraulics_sim.diagnosis import DiagnosisError, diagnose
    from hydraulics_sim.plants.ep_bench.effects import EFFECTS

    scenario = args.scenario or "scenario_gap_demo.yaml"
    duration = sum(p.duration_s for p in load_phases(load_yaml(scenario)))
    bench = load_yaml("ep_bench/bench.yaml")
    sim_effects = list(bench.get("enabled_effects") or [])
    if args.seed < 0:
        print(f"--seed must be >= 0, got {args.seed}", file=sys.stderr)
        return 2
    rng = np.random.default_rng(args.seed)
    choices = [n for n, c in EFFECTS.items() if c.kind == "model" and n not in sim_effects]
    hidden = str(rng.choice(choices)) if args.hidden_effect == "random" else args.hidden_effect
    if hidden not in choices:
        print(f"--hidden-effect must be one of {', '.join(choices)} or random", file=sys.stderr)
        return 2
    out = Path(args.out) / time.strftime("%Y%m%d_%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    group = np.random.default_rng()   # not the seed's: concurrent runs must not share a CAN bus
    channel = f"239.74.{group.integers(1, 250)}.{group.integers(1, 250)}"
    print("hydraulics_hil demo: why do the sim and the rig disagree?")
    print(f"  scenario {config_file(scenario)} ({duration:.0f} s); sim effects: {', '.join(sim_effects)}")
    print(f"  the virtual rig has one more effect switched on, hidden from the diagnosis"
          f"{'' if args.hidden_effect == 'random' else ': ' + hidden}; sensor noise seed {args.seed} (--seed)")
    print(f"  isolation: {os.environ.get('HIL_ISOLATION', 'none')}, ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')}\n")
    started = time.monotonic()
    rig_effects = sim_effects + [hidden, "sensor_noise"]
    tables = {}
    if args.realtime:
        print("[1/4] HIL loop: virtual rig <-CAN-> bridge <-DDS-> controller, real time, recording", flush=True)
        code = launch.main(["hil-virtual", "--interface", "udp_multicast", "--channel", channel,
                            "--bag", str(out / "rig"), "--scenario", scenario, "--duration", f"{duration + 3:.1f}",
                            "--rig-effects", ",".join(rig_effects), "--loop-timeout", f"{REALTIME_LOOP_TIMEOUT_S:g}",
                            *(["--realtime", str(REALTIME_PRIORITY)] if may_use_fifo(REALTIME_PRIORITY) else [])])
        if code != 0:
            return code
        tables["rig"] = bag_to_table(out / "rig")
        why = untrusted_rig_recording(tables["rig"], bridge_samples(out / "rig"))
        if why:
            write_csv(tables["rig"], out / "rig.csv")
            print(f"\nthe rig recording cannot be trusted for a diagnosis: {why}\n  recording: {out / 'rig.csv'} "
                  f"(bag {out / 'rig'})", file=sys.stderr)
            return 1
    else:
        from hydraulics_can.lockstep_hil import run as run_hil
        print("[1/4] HIL loop: virtual rig <-CAN (DBC, virtual bus)-> link -> controller, lockstep, recording",
              flush=True)
        rig_config = dict(bench, enabled_effects=rig_effects, sensor_seed=args.seed)
        tables["rig"] = run_hil(rig_config, scenario)
    print("[2/4] sim loop: sim node <-DDS-> controller on the same scenario, recording", flush=True)
    code = launch.main(["sim", "--bag", str(out / "sim"), "--scenario", scenario, "--duration", f"{duration + 3:.1f}"])
    if code != 0:
        return code
    print("[3/4] bags -> CSV", flush=True)
    tables["sim"] = bag_to_table(out / "sim")
    for name in ("rig", "sim"):
        write_csv(tables[name], out / f"{name}.csv")
        print(f"  {out / (name + '.csv')}: {tables[name]['time'].size} samples")
    _compare_loops(tables["rig"], tables["sim"])
    print("[4/4] gap diagnosis of the rig recording (the sim configuration only; the hidden effect is not told)",
          flush=True)
    try:
        result = diagnose(out / "rig.csv", "ep_bench/bench.yaml", time_base="index" if args.realtime else "stamps")
    except DiagnosisError as error:
        print(f"diagnosis: {error}", file=sys.stderr)
        return 1
    report = result.write_report(out / "report")
    print("\n" + result.headline())
    named = result.outcome["named"]
    right = named[:1] == [hidden]
    print(f"\nhidden effect: {hidden}; the diagnosis named {', '.join(named) or 'nothing'} "
          f"({'right' if right else 'not the hidden one'})")
    print(f"report: {report}\nsummary: {report.with_name('summary.json')}\n"
          f"recordings: {out / 'rig.csv'}, {out / 'sim'} (bag); {time.monotonic() - started:.0f} s in all")
    if not right:   # the demonstration failed: a script running it must see that
        print(f"demo: the diagnosis did not name the hidden effect {hidden} first", file=sys.stderr)
        return 1
    return 0


def may_use_fifo(priority: int) -> bool:
    """Whether this process may put nodes on SCHED_FIFO at ``priority`` (root, or an rtprio limit)."""
    import resource

    soft, _hard = resource.getrlimit(resource.RLIMIT_RTPRIO)
    return os.geteuid() == 0 or soft == resource.RLIM_INFINITY or soft >= priority


def bridge_samples(bag) -> int | None:
    """The number of samples the bridge had published by its last report in ``bag`` (its
    /diagnostics), or None without one."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    from hydraulics_hil.bag import read_raw

    published = None
    for topic, _type, _t, raw in read_raw(bag):
        if topic == "/diagnostics":
            for status in deserialize_message(raw, DiagnosticArray).status:
                if status.name == "hydraulics_can: bridge":
                    values = {kv.key: kv.value for kv in status.values}
                    published = int(values.get("samples", published or 0))
    return published


def untrusted_rig_recording(columns: dict, published: int | None = None, least_running: float = 0.95,
                            least_kept: float = 0.99) -> str:
    """Why a real-time recording of the rig is not one to diagnose from, or "". The bag must
    hold at least ``least_kept`` of the ``published`` samples the bridge reported (a recorder
    held off the CPU loses samples, and a replay by sample index would join what is left).
    By the rig's echo of its enable (RIG_SENSORS_5), from the first sample it ran on, the
    share of samples it ran must be at least ``least_running`` (a rig that latched a fault
    applied its safe command meanwhile: a pump at rest, whatever the controller commanded)."""
    recorded = int(np.asarray(columns["time"]).size)
    if published and recorded < least_kept * published:
        return (f"the bag holds {recorded} samples of the {published} the bridge had published by its last report "
                f"({100 * recorded / published:.1f} %): the recorder did not keep up (run the loop with --realtime "
                f"where the host allows it), and a replay cannot join the rest")
    enable = np.asarray(columns.get("applied_enable", []), dtype=float)
    if enable.size == 0 or not np.isfinite(enable).any():
        return "it has no echo of the rig's enable (applied_enable): whether the rig ran is unknown"
    running = enable > 0.5
    if not running.any():
        return "the rig never ran (its echoed enable stayed 0: it was never armed)"
    first = int(np.argmax(running))
    share = float(np.mean(running[first:]))
    if share < least_running:
        t = np.asarray(columns["time"], dtype=float)
        stopped = first + int(np.argmax(~running[first:]))
        return (f"the rig ran in only {100 * share:.1f} % of its samples from its first run on (it left its running "
                f"state {t[stopped] - t[0]:.2f} s into the recording: a latched fault, see the virtual rig's and the "
                f"bridge's lines above); at least {100 * least_running:.0f} % needed")
    return ""


def _compare_loops(rig: dict, sim: dict, block_s: float = 4.0, signal: str = "pump_pressure") -> None:
    """Closed loop against closed loop: mean ``signal`` (a pressure) per block (time from
    each recording's first sample)."""
    print(f"  closed loops compared, mean {signal.replace('_', ' ')} per {block_s:g} s block [bar]:")
    t_r, t_s = rig["time"] - rig["time"][0], sim["time"] - sim["time"][0]
    end = min(t_r[-1], t_s[-1])
    rows = []
    for b in range(int(end // block_s)):
        m_r = (t_r >= b * block_s) & (t_r < (b + 1) * block_s)
        m_s = (t_s >= b * block_s) & (t_s < (b + 1) * block_s)
        rows.append((np.mean(rig[signal][m_r]) / BAR, np.mean(sim[signal][m_s]) / BAR))
    print("    block " + "".join(f"{b:>8}" for b in range(len(rows))))
    print("    rig   " + "".join(f"{r:>8.1f}" for r, _ in rows))
    print("    sim   " + "".join(f"{s:>8.1f}" for _, s in rows))


if __name__ == "__main__":
    sys.exit(main())
