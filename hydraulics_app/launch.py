"""``./hil launch SETUP``: start a whole setup from config/setups.yaml and supervise it.

Each node runs as its own process. The launcher prints where the bag goes,
stops every node cleanly on Ctrl-C (or after ``--duration``), and exits
non-zero naming the node if one dies. This is the project's stand-in for
``ros2 launch``, which PyPI does not publish.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time

from hydraulics_app.executables import EXECUTABLES
from hydraulics_app.processes import dump_stacks_and_kill
from hydraulics_hil.paths import ConfigError, config_dir, load_yaml

UP_TIMEOUT_S = 60.0  # --duration runs from here on even if a node has not said a word yet
REALTIME_NODES = ("sim_node", "controller_node", "open_loop_node", "can_bridge", "virtual_rig")  # they apply HIL_RT_PRIORITY
# with --realtime the recorder runs on SCHED_FIFO too, at the loop's priority: a task of the
# same FIFO priority never preempts the loop's (it waits for its turn), and neither the
# rest of the machine nor the loop can starve it. On normal scheduling, beside the FIFO
# loop's ~1.6 of 2 cores and two busy processes, it kept 9.6 s of a run; 10 below the
# loop, beside hil-virtual's rig, bridge and controller (~1.9 cores), it kept 12,830 of
# ~38,000 messages in 20 s; at the same priority 36,181 (every one of 19,159 samples)
PRIORITY_NODES = (*REALTIME_NODES, "recorder")
# --loop-timeout S: every watchdog of the loop at S, by node (each node's own defaults are
# 20-50 ms, below the 50-100 ms a loaded host of this kind holds a process off at times)
LOOP_TIMEOUT_ARGS = {
    "virtual_rig": ("--command-timeout", "{s}", "--host-timeout", "{s}"),
    "can_bridge": ("-p", "command_timeout_s:={s}", "-p", "heartbeat_timeout_s:={s}"),
    "controller_node": ("-p", "sensor_timeout_s:={s}", "-p", "sample_max_age_s:={s}"),
    "sim_node": ("-p", "command_timeout_s:={s}"),
}


def _is_zero(text: str) -> bool:
    try:
        return float(text) == 0.0
    except ValueError:
        return False


def build(setup: dict, values: dict[str, str], loop_timeout_s: float = 0.0) -> list[list[str]]:
    """The setup's node commands; ``loop_timeout_s`` > 0: every watchdog of the loop at it."""
    commands = []
    for node in setup["nodes"]:
        exe, *args = [str(part).format(**values) for part in node]
        if exe not in EXECUTABLES:
            raise ConfigError(f"setups.yaml: unknown executable {exe!r}; known: {', '.join(EXECUTABLES)}")
        if loop_timeout_s > 0 and exe in LOOP_TIMEOUT_ARGS:
            extra = [part.format(s=f"{loop_timeout_s:g}") for part in LOOP_TIMEOUT_ARGS[exe]]
            # a watchdog the setup switches off (``-p key:=0.0``) stays off
            off = {part.split(":=")[0] for part in args if ":=" in part and _is_zero(part.split(":=", 1)[1])}
            extra = [x for pair in zip(extra[::2], extra[1::2]) if pair[1].split(":=")[0] not in off for x in pair]
            if extra and extra[0] == "-p" and "--ros-args" not in args:
                extra.insert(0, "--ros-args")
            args += extra   # (after the node's own: a later -p wins, as does a later option)
        commands.append([sys.executable, "-m", "hydraulics_app.run", exe, *args])
    return commands


def _forward(name: str, process: subprocess.Popen, spoke: threading.Event, started: threading.Event,
             start_line: str | None) -> None:
    """A node's output lines to this process's stdout, each after the node's name (as
    ``ros2 launch`` does); ``spoke`` is set at its first line, ``started`` at the first
    line holding ``start_line`` (the setup's ``start``)."""
    for line in process.stdout:
        spoke.set()
        if start_line is not None and start_line in line:
            started.set()
        sys.stdout.write(f"[{name}] {line}")
        sys.stdout.flush()
    spoke.set()


def main(argv: list[str] | None = None) -> int:
    setups = load_yaml("setups.yaml")["setups"]
    parser = argparse.ArgumentParser(prog="./hil launch", description=__doc__.splitlines()[0])
    parser.add_argument("setup", choices=sorted(setups))
    parser.add_argument("--bag", default=time.strftime("recordings/%Y%m%d_%H%M%S"), help="bag directory to create")
    parser.add_argument("--interface", default="socketcan", help="python-can interface (hil setups)")
    parser.add_argument("--channel", default="vcan0", help="CAN channel (hil setups)")
    parser.add_argument("--rig-effects", default=None,
                        help="effects of the virtual rig, comma-separated (default: the bench file's)")
    parser.add_argument("--scenario", default=None,
                        help="the controller's scenario file (default: the setup's own, else scenario_pressure.yaml)")
    parser.add_argument("--plant-config", default="",
                        help="fixed-pump: the sim node's bench file (e.g. a copy with an effect on, as a rig "
                             "the diagnosis is not told of; default: the plant's own)")
    parser.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0: run until Ctrl-C)")
    parser.add_argument("--realtime", type=int, default=0, metavar="PRIORITY",
                        help="run the 1 kHz loop nodes (sim, controller, bridge) SCHED_FIFO at this priority "
                             "(1-99; needs root or an rtprio limit); measured here: p99 period jitter 1.6 -> 0.4 ms")
    parser.add_argument("--loop-timeout", type=float, default=0.0, metavar="S",
                        help="every watchdog of the loop (the rig's, the bridge's, the controller's, the sim's) at S "
                             "seconds instead of the nodes' own 20-50 ms (0.1 rides through the 50-100 ms hold-offs "
                             "of a loaded virtual machine)")
    args = parser.parse_args(argv)
    if not args.loop_timeout >= 0:
        parser.error("--loop-timeout must be >= 0")
    setup = setups[args.setup]
    rig_effects = args.rig_effects
    if rig_effects is None:
        rig_effects = ",".join(load_yaml("ep_bench/bench.yaml").get("enabled_effects") or [])
    values = {"config": str(config_dir()), "bag": args.bag, "interface": args.interface, "channel": args.channel,
              "rig_effects": rig_effects, "scenario": args.scenario or setup.get("scenario", "scenario_pressure.yaml"),
              "plant_config": args.plant_config}
    commands = build(setup, values, args.loop_timeout)
    start = setup.get("start") or {}
    if start and (start.get("node") not in {command[3] for command in commands} or not start.get("line")):
        print(f"setups.yaml: setup {args.setup}'s start {start} does not name one of its nodes and a line",
              file=sys.stderr)
        return 2
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    print(f"setup {args.setup}: {setup.get('description', '')}\nrecording to {args.bag}", flush=True)
    if not args.realtime and "can_bridge" in {command[3] for command in commands}:
        # (hil-virtual-espcs, 14 s on this 2-core host, the bridge's round trip from the
        # command to its echo: 2 ms with --realtime 50; without, 0-55 ms idle and 20-260 ms
        # beside one busy process, the pressure loop then hunting to 13.2 MPa for 8)
        print("warning: a HIL loop on normal scheduling: anything else the host runs delays its commands "
              "by tens of ms; --realtime 50 runs the loop on SCHED_FIFO", flush=True)
    # the recorder first, and the rest only once its readers exist (it says "recording"),
    # so that the bag begins with the loop's start
    commands.sort(key=lambda command: command[3] != "recorder")
    processes: list[tuple[str, subprocess.Popen]] = []
    spoke: dict[str, threading.Event] = {}
    # the setup's start: the node and the line it says when the run begins (the plant's
    # first step); without one, the run begins when every node has said its first line
    started = threading.Event()
    died = None
    forwarders: list[threading.Thread] = []
    for command in commands:
        env = dict(os.environ)
        if args.realtime and command[3] in PRIORITY_NODES:
            env["HIL_RT_PRIORITY"] = str(args.realtime)
        name = command[3]
        process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        processes.append((name, process))
        spoke[name] = threading.Event()
        start_line = str(start["line"]) if start and start.get("node") == name else None
        forwarders.append(threading.Thread(target=_forward, args=(name, process, spoke[name], started, start_line),
                                           daemon=True))
        forwarders[-1].start()
        if name == "recorder":
            while not spoke[name].wait(0.1) and process.poll() is None and not stop:
                pass
    # --duration counts from the setup's start (the sim's first step waits until the
    # recorder and the controller match its sensor topic: the bag holds the whole run), or
    # from when every node is up (has said its first line: importing rclpy and numba's
    # cache takes seconds on a loaded host)
    end, launched = None, time.monotonic()
    while not stop and died is None and (end is None or time.monotonic() < end):
        for name, process in processes:
            if process.poll() is not None:
                died = (name, process.returncode)
                break
        up = started.is_set() if start else all(e.is_set() for e in spoke.values())
        if end is None and args.duration > 0 and (up or time.monotonic() - launched > UP_TIMEOUT_S):
            end = time.monotonic() + args.duration
        time.sleep(0.1)
    for _name, process in reversed(processes):
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    codes = {}
    for name, process in processes:
        try:
            codes[name] = process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            dump_stacks_and_kill(process)
            codes[name] = process.returncode
    for forwarder in forwarders:   # the last lines (a killed node's stacks) before the verdict
        forwarder.join(timeout=2.0)
    if died is not None:
        print(f"node {died[0]} died (exit status {died[1]}); stopped the others", file=sys.stderr)
        return 1
    failed = {n: c for n, c in codes.items() if c != 0}
    if failed:
        print(f"nodes did not stop cleanly: {failed}", file=sys.stderr)
        return 1
    print(f"stopped; bag: {args.bag}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
