"""Sim node: steps a plant at a fixed rate and publishes its sensor message.

Subscribes the command message, takes it whole or refuses it (every command
signal, finite, in range, not older by its stamp than ``command_timeout_s``:
:class:`hydraulics_hil.commands.CommandGate`), and applies it only while armed:
after an arm request of the authorised controller (``/hydraulics/arm``), while
no other node publishes commands; a command timeout (monotonic wall clock) or an
unauthorised publisher latches the safe state until a reset
(``/hydraulics/reset``). Steps the plant, publishes ``/hydraulics/sensors`` and,
every ``diagnostics_period_s`` and at once on every arm-state change, its health
on ``/diagnostics``.

Real-time mode: a wall-clock timer steps the plant once per period.
Lockstep mode (``lockstep:=true``): the node publishes sample k (stamp k*dt)
and ``/clock``, and advances to k+1 only when a command stamped k*dt arrives,
so a run is deterministic and as fast as the controller answers.
"""
from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from hydraulics_hil.commands import Arming, CommandGate
from hydraulics_hil.loopstats import LoopStats
from hydraulics_hil.paths import load_yaml
from hydraulics_hil.ros import (DIAGNOSTIC_QOS, LATEST_QOS, PUBLISH_QOS, SIGNAL_QOS, CommandGuard, SignalPublisher,
                                declare_parameters, diagnostic_array, run_node)
from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.plants import make_plant

MAX_CATCH_UP = 200  # steps the node may run in one tick to catch up with the wall clock

PARAMETERS = {
    "plant": ("ep_bench", "plant model, a name from hydraulics_sim.plants.PLANTS"),
    "plant_config": ("bench_ep.yaml", "plant parameter file (path, or a file in config/)"),
    "lockstep": (False, "advance one step per command stamped with the last sample's time; publish /clock"),
    "lockstep_subscribers": (1, "lockstep: publish the first sample only once this many subscriptions match the "
                                "sensor topic (the controller's; one more per recorder or monitor), so that none "
                                "misses the start of the run"),
    "rate_hz": (1000.0, "plant step and sensor publishing rate [Hz]"),
    "command_timeout_s": (0.1, "no valid command for this long while armed: safe state, latched until a reset "
                               "[s, wall clock]; a command older than this by its stamp is refused; 0 = never"),
    "authorised_controller": ("/hydraulics_controller", "the only node (fully qualified name) that may command "
                                                         "and arm; any other publisher on the command or arm topic "
                                                         "is refused and reported"),
    "diagnostics_period_s": (1.0, "period of the /diagnostics message [s]"),
    "signals": ("signals.yaml", "signal table file"),
    "dither_amplitude_v": (0.0, "valve amplifier dither added to the commanded valve voltage [V] (0: off)"),
    "dither_frequency_hz": (100.0, "valve amplifier dither frequency [Hz]"),
}


class SimNode(Node):
    """Plant in the loop, driven by a wall-clock timer."""

    def __init__(self) -> None:
        super().__init__("hydraulics_sim")
        cfg = declare_parameters(self, PARAMETERS)
        table = load_signal_table(str(cfg["signals"]))
        self.plant = make_plant(str(cfg["plant"]), load_yaml(str(cfg["plant_config"])))
        self.gate = CommandGate(table, float(cfg["command_timeout_s"]))
        self.arming = Arming()
        self.plant_command_index = [self.gate.names.index(n) for n in self.plant.command_names]
        self.period = 1.0 / float(cfg["rate_hz"])
        # the valve amplifier's dither, as the rig electronics (and the virtual rig) add it to
        # the commanded voltage: generated per plant step, so a stall of the controller
        # cannot hold it at a peak (controller-side dither held by a late command kicked the
        # plate: 10-15 bar spikes in the real-time sim loop)
        self.dither_amplitude = float(cfg["dither_amplitude_v"])
        self.dither_frequency = float(cfg["dither_frequency_hz"])
        if self.dither_amplitude and "valve_voltage" not in self.plant.command_names:
            raise ValueError(f"dither_amplitude_v: plant {cfg['plant']!r} has no valve_voltage command")
        if self.dither_amplitude:
            self._valve = list(self.plant.command_names).index("valve_voltage")
            limits = table.by_name("valve_voltage")
            self._valve_limits = (limits.minimum, limits.maximum)
        self.steps = 0
        self.ticks = 0
        self.stats = LoopStats(self.period)
        self.stale_lockstep_commands = 0
        self.late_ticks = 0      # ticks that had to catch up missed steps
        self.dropped_steps = 0   # steps given up after a stall longer than MAX_CATCH_UP periods
        self._dropped_reported = 0
        self._t0: float | None = None
        self._last_tick: float | None = None
        self.stall_deferrals = 0   # ticks after a stall of this node that applied the safe state unjudged
        self._t0_ns = 0
        self._phase = 0.0  # the grid's shift by the phase lock [s]
        self.publisher = SignalPublisher(self, table.topics["sensors"], self.plant.sensor_names, PUBLISH_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTIC_QOS)
        self.lockstep = bool(cfg["lockstep"])
        self.lockstep_subscribers = int(cfg["lockstep_subscribers"])
        self.guard = CommandGuard(self, table, self.gate, self.arming, str(cfg["authorised_controller"]),
                                  self.on_diagnostics,
                                  (lambda: self.steps * self.period) if self.lockstep else time.monotonic,
                                  fresh_to_arm=not self.lockstep)
        # real time: the newest command only (a backlog would apply old decisions late)
        self.guard.subscribe_commands(self.on_lockstep_command if self.lockstep else self.on_command,
                                      SIGNAL_QOS if self.lockstep else LATEST_QOS)
        if self.lockstep:
            self.clock = self.create_publisher(Clock, "/clock", PUBLISH_QOS)
            self.create_timer(0.1, self.publish_sample)  # repeat sample k until its command arrives
        else:
            self.create_timer(self.period, self.on_tick)
        self.create_timer(float(cfg["diagnostics_period_s"]), self.on_diagnostics)
        mode = "lockstep" if self.lockstep else "real time"
        self.get_logger().info(f"plant {cfg['plant']} at {cfg['rate_hz']} Hz ({mode}), "
                               f"sensors on {table.topics['sensors']}")

    def on_command(self, msg: JointState) -> None:
        reason = self.guard.on_command(msg)
        if reason is not None:
            self.get_logger().warning(f"command refused ({reason}): {dict(zip(msg.name, msg.position))}",
                                      throttle_duration_sec=1.0)

    def command_now(self, now: float, stalled: bool = False) -> tuple[object, bool]:
        """The plant command to apply at ``now`` (the gate's clock) and whether it is live
        (armed and fresh); a command timeout while armed latches the fault first, unless
        this node itself was ``stalled`` (its previous tick more than half the timeout ago):
        then the commands that came meanwhile are still queued behind this tick, so this
        tick applies the safe state and the next one judges."""
        stale = self.gate.is_stale(now)
        if self.arming.armed and stale:
            if stalled:
                self.stall_deferrals += 1
                return self.gate.safe[self.plant_command_index], False
            self.guard.fault("command_timeout")
        live = self.arming.armed and not stale
        return self.gate.current(now, self.arming.armed)[self.plant_command_index], live

    def on_tick(self) -> None:
        """Advance the plant to the wall clock: normally one step; after a scheduling
        stall, the missed steps too (each published, so no sample is lost), at most
        ``MAX_CATCH_UP`` of them; beyond that the plant falls behind and says so."""
        now = time.monotonic()
        self.stats.tick(now)
        stalled = self._last_tick is not None and now - self._last_tick > 0.5 * self.gate.timeout_s
        self._last_tick = now
        if self._t0 is None:
            self._t0 = now
            self._t0_ns = self.get_clock().now().nanoseconds
        # steps due by now: ticks are counted to the nearest period, so a tick that fires
        # a little earlier than the first one did (the first carries start-up latency) is
        # still on time (a floor here published every sample one tick late: +1 ms latency)
        due = int((now - self._t0) / self.period + 0.5) + 1 - self.steps
        if due > MAX_CATCH_UP:
            self.dropped_steps += due - MAX_CATCH_UP
            self._t0 += (due - MAX_CATCH_UP) * self.period
            self.get_logger().warning(
                f"stalled for {due * self.period * 1e3:.0f} ms: {due - MAX_CATCH_UP} steps given up "
                f"({self.dropped_steps} in all), the plant's time (its sample stamps) now "
                f"{self.dropped_steps * self.period:.3f} s behind the wall clock", throttle_duration_sec=5.0)
            due = MAX_CATCH_UP
        if due > 1:
            self.late_ticks += 1
        self.ticks += 1
        if due == 1:
            # keep the sample grid on the ticks' median phase (a slow phase lock, at most
            # 2 us per tick and 1/4 period in all): the stamps stay regular, a sample's stamp
            # is when its tick ran, and (stamp - first stamp) / period stays the step index
            error = (now - self._t0) - self.steps * self.period
            shift = min(max(0.01 * error, -0.002 * self.period), 0.002 * self.period)
            shift = min(max(self._phase + shift, -0.25 * self.period), 0.25 * self.period) - self._phase
            self._phase += shift
            self._t0 += shift
            self._t0_ns += round(shift * 1e9)
        command, live = self.command_now(now, stalled)
        for _ in range(due):
            self.plant.step(self.dithered(command, live), self.period)
            self.steps += 1
            # the state after this step is the plant at the tick that made it due
            stamp = Time(nanoseconds=self._t0_ns + round((self.steps - 1) * self.period * 1e9)).to_msg()
            self.publisher.publish(self.plant.sensors(), stamp)

    def dithered(self, command, live: bool):
        """The plant command of the next step with the amplifier dither (none in the safe state)."""
        if not self.dither_amplitude or not live:
            return command
        u = command.copy()
        dither = self.dither_amplitude * math.sin(2.0 * math.pi * self.dither_frequency * self.steps * self.period)
        u[self._valve] = min(max(u[self._valve] + dither, self._valve_limits[0]), self._valve_limits[1])
        return u

    def sample_stamp_ns(self) -> int:
        return round(self.steps * self.period * 1e9)

    def publish_sample(self) -> None:
        """Lockstep: (re)publish the current sample and /clock at sim time k*dt. Sample 0
        goes out only once ``lockstep_subscribers`` readers match the sensor topic: the
        controller answers the first sample it gets, and a reader that matches this writer
        later misses the start (a loaded CI run: a recorder's bag began at step 773,
        although the graph already listed its subscription)."""
        if self.steps == 0:
            matched = self.publisher.publisher.get_subscription_count()
            if matched < self.lockstep_subscribers:
                # a wrong count stalls the run here: say so (every 2 s while it waits)
                self.get_logger().info(
                    f"lockstep: sample 0 waits for {self.lockstep_subscribers} readers of "
                    f"{self.publisher.publisher.topic_name} ({matched} matched so far; parameter "
                    f"lockstep_subscribers)", throttle_duration_sec=2.0)
                return
            if not self.arming.armed:
                self.get_logger().info(f"lockstep: sample 0 waits for an arm request of "
                                       f"{self.guard.controller} ({self.arming.state})", throttle_duration_sec=2.0)
                return
        stamp = Time(nanoseconds=self.sample_stamp_ns()).to_msg()
        self.clock.publish(Clock(clock=stamp))
        self.publisher.publish(self.plant.sensors(), stamp)

    def on_lockstep_command(self, msg: JointState) -> None:
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp_ns != self.sample_stamp_ns():
            self.stale_lockstep_commands += 1  # an answer to an older sample (or a repeat)
            return
        reason = self.guard.on_command(msg, lockstep=True)
        if reason is not None:
            self.get_logger().warning(f"lockstep command refused ({reason})", throttle_duration_sec=1.0)
        command, live = self.command_now(self.steps * self.period)
        self.plant.step(self.dithered(command, live), self.period)
        self.steps += 1
        self.publish_sample()

    def on_diagnostics(self) -> None:
        now = self.guard.clock()
        stale = self.gate.is_stale(now)
        values = {"steps": self.steps, "late_ticks": self.late_ticks,
                  "dropped_steps": self.dropped_steps, "sim_time_s": round(self.steps * self.period, 6),
                  "behind_wall_clock_s": round(self.dropped_steps * self.period, 6),
                  "ignored_lockstep_commands": self.stale_lockstep_commands,
                  **self.stats.summary(),
                  "commands_accepted": self.gate.accepted, "command_stale": stale,
                  "stall_deferrals": self.stall_deferrals,
                  **self.guard.summary(),
                  **{f"rejected_{k}": v for k, v in sorted(self.gate.rejected.items())}}
        if self.arming.state == "fault":
            level, message = "error", f"FAULT latched ({self.arming.fault_reason}): safe state until a reset"
        elif not self.arming.armed:
            level, message = "warn", "disarmed: safe state, waiting for the controller's arm request"
        elif stale:
            level, message = "error", "no valid command: safe state"
        else:
            level = "warn" if self.gate.rejected else "ok"
            message = "armed: running"
        if self.guard.intruders:
            level = "error"
            message += f"; unauthorised publishers: {', '.join(self.guard.intruders)}"
        if self.dropped_steps > self._dropped_reported:
            # a real-time plant that fell behind: its time no longer tracks the rig's wall clock
            level = "warn" if level == "ok" else level
            message += (f"; fell behind the wall clock: {self.dropped_steps - self._dropped_reported} steps "
                        f"given up since the last report")
            self._dropped_reported = self.dropped_steps
        self.diagnostics.publish(diagnostic_array(self, "hydraulics_sim: plant", level, message, values))


def main(args: list[str] | None = None) -> int:
    return run_node(SimNode, __doc__.strip().splitlines()[0], PARAMETERS, args)


if __name__ == "__main__":
    raise SystemExit(main())
