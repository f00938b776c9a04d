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

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from hydraulics_hil.commands import CommandGate
from hydraulics_hil.paths import load_yaml
from hydraulics_hil.ros import (DIAGNOSTIC_QOS, LATEST_QOS, PUBLISH_QOS, SIGNAL_QOS, CommandGuard, SignalPublisher,
                                Throttle, declare_parameters, diagnostic_array, run_node)
from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.pacing import MAX_CATCH_UP, PacedPlant
from hydraulics_sim.plants import make_plant, plant_files

PARAMETERS = {
    "plant": ("ep_bench", "plant model, a name from hydraulics_sim.plants.PLANTS"),
    "plant_config": ("", "plant parameter file (path, or a file in config/); empty: the plant's own "
                         "(ep_bench/bench.yaml, fixed_pump_line/bench.yaml)"),
    "lockstep": (False, "advance one step per command stamped with the last sample's time; publish /clock"),
    "lockstep_subscribers": (1, "lockstep: publish the first sample only once this many subscriptions match the "
                                "sensor topic (the controller's; one more per recorder or monitor), so that none "
                                "misses the start of the run"),
    "start_subscribers": (0, "real time: the plant's first step waits until this many subscriptions match the "
                             "sensor topic (the controller's and a recorder's: 2), so that a recording begins "
                             "with the run; 0 = start at once"),
    "start_wait_s": (10.0, "real time: start after this long anyway, with a warning, if they have not matched "
                           "[s, wall clock]"),
    "rate_hz": (1000.0, "plant step and sensor publishing rate [Hz]"),
    "command_timeout_s": (0.1, "no valid command for this long while armed: safe state, latched until a reset "
                               "[s, wall clock]; a command older than this by its stamp is refused; 0 = never"),
    "authorised_controller": ("/hydraulics_controller", "the only node (fully qualified name) that may command "
                                                         "and arm; any other publisher on the command or arm topic "
                                                         "is refused and reported"),
    "diagnostics_period_s": (1.0, "period of the /diagnostics message [s]"),
    "signals": ("", "signal table file; empty: the plant's own (signals.yaml, fixed_pump_line/signals.yaml)"),
    "dither_amplitude_v": (0.0, "valve amplifier dither added to the plant's dithered command (the EP bench's "
                                "valve voltage) [V] (0: off)"),
    "dither_frequency_hz": (100.0, "valve amplifier dither frequency [Hz]"),
}


class SimNode(Node):
    """Plant in the loop: the ROS adapter of :class:`hydraulics_sim.pacing.PacedPlant`."""

    def __init__(self) -> None:
        super().__init__("hydraulics_sim")
        self.throttle = Throttle(1.0)   # log lines on the command path (see Throttle)
        cfg = declare_parameters(self, PARAMETERS)
        files = plant_files(str(cfg["plant"]))
        table = load_signal_table(str(cfg["signals"]) or files.signals)
        plant = make_plant(str(cfg["plant"]), load_yaml(str(cfg["plant_config"]) or files.bench))
        self.period = 1.0 / float(cfg["rate_hz"])
        dither = None
        if float(cfg["dither_amplitude_v"]):
            if getattr(plant, "dither_command", None) is None:
                raise ValueError(f"dither_amplitude_v: plant {cfg['plant']!r} has no valve whose amplifier dithers")
            limits = table.by_name(plant.dither_command)
            dither = (float(cfg["dither_amplitude_v"]), float(cfg["dither_frequency_hz"]),
                      (limits.minimum, limits.maximum))
        self.paced = PacedPlant(plant, CommandGate(table, float(cfg["command_timeout_s"])), self.period, dither)
        self.plant, self.gate, self.arming = plant, self.paced.gate, self.paced.arming
        self.stale_lockstep_commands = 0
        self._dropped_reported = 0
        self._t0_ns = 0   # the ROS clock at the first tick [ns]
        # with each sample, the command applied in its step, where the table has an
        # applied_<command> sensor for it (the diagnosis replays what the plant got)
        echoes = {command: echo for echo, command in table.echoes().items()}
        echo = [(i, echoes[n]) for i, n in enumerate(plant.command_names) if n in echoes]
        self.echo_index = np.array([i for i, _ in echo], dtype=int)
        self.publisher = SignalPublisher(self, table.topics["sensors"],
                                         (*plant.sensor_names, *(name for _, name in echo)), PUBLISH_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTIC_QOS)
        self.lockstep = bool(cfg["lockstep"])
        self.lockstep_subscribers = int(cfg["lockstep_subscribers"])
        self.start_subscribers = int(cfg["start_subscribers"])
        self.start_deadline = time.monotonic() + float(cfg["start_wait_s"])
        self.guard = CommandGuard(self, table, self.gate, self.arming, str(cfg["authorised_controller"]),
                                  self.on_diagnostics,
                                  (lambda: self.paced.steps * self.period) if self.lockstep else time.monotonic,
                                  fresh_to_arm=not self.lockstep)
        self.paced.on_fault = self.guard.fault   # (logs and reports at once)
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

    @property
    def steps(self) -> int:
        return self.paced.steps

    def on_command(self, msg: JointState) -> None:
        reason = self.guard.on_command(msg)
        if reason is not None and reason != "unauthorised_publisher" and self.throttle("refused"):
            # (the guard names an unauthorised writer once)
            self.get_logger().warning(f"command refused ({reason}): {dict(zip(msg.name, msg.position))}")

    def subscribers_matched(self) -> bool:
        """Real time, before the first step: whether ``start_subscribers`` readers match
        the sensor topic, or ``start_wait_s`` has passed (then a warning says so)."""
        matched = self.publisher.publisher.get_subscription_count()
        if matched >= self.start_subscribers:
            return True
        if time.monotonic() < self.start_deadline:
            self.get_logger().info(f"the first step waits for {self.start_subscribers} readers of "
                                   f"{self.publisher.publisher.topic_name} ({matched} matched so far; parameter "
                                   f"start_subscribers)", throttle_duration_sec=2.0)
            return False
        self.get_logger().warning(f"starting with {matched} of {self.start_subscribers} readers of "
                                  f"{self.publisher.publisher.topic_name} matched after start_wait_s: a recorder "
                                  f"not yet matched misses the start of the run")
        self.start_subscribers = 0
        return True

    def on_tick(self) -> None:
        """Advance the plant to the wall clock (:meth:`PacedPlant.run`), each sample published."""
        if self.paced.t0 is None:
            if not self.subscribers_matched():
                return
            self._t0_ns = self.get_clock().now().nanoseconds
            # the launcher counts --duration from this line (config/setups.yaml: start)
            self.get_logger().info(f"first step: {self.publisher.publisher.get_subscription_count()} readers of "
                                   f"{self.publisher.publisher.topic_name} matched")
        dropped = self.paced.dropped_steps
        self.paced.run(time.monotonic(), self.publish_at)
        if self.paced.dropped_steps > dropped:
            self.get_logger().warning(
                f"stalled: {self.paced.dropped_steps - dropped} steps given up beyond {MAX_CATCH_UP} "
                f"({self.paced.dropped_steps} in all), the plant's time (its sample stamps) now "
                f"{self.paced.dropped_steps * self.period:.3f} s behind the wall clock", throttle_duration_sec=5.0)

    def publish_at(self, sensors, offset_ns: int) -> None:
        self.publisher.publish(self.with_echo(sensors), Time(nanoseconds=self._t0_ns + offset_ns).to_msg())

    def with_echo(self, sensors):
        """A sample's values: the plant's sensors, then the echo of the command applied in its step."""
        return np.concatenate((sensors, self.paced.applied[self.echo_index]))

    def sample_stamp_ns(self) -> int:
        return round(self.paced.steps * self.period * 1e9)

    def publish_sample(self) -> None:
        """Lockstep: (re)publish the current sample and /clock at sim time k*dt. Sample 0
        goes out only once ``lockstep_subscribers`` readers match the sensor topic: the
        controller answers the first sample it gets, and a reader that matches this writer
        later misses the start (a loaded CI run: a recorder's bag began at step 773,
        although the graph already listed its subscription)."""
        if self.paced.steps == 0:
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
        self.publisher.publish(self.with_echo(self.plant.sensors()), stamp)

    def on_lockstep_command(self, msg: JointState) -> None:
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp_ns != self.sample_stamp_ns():
            self.stale_lockstep_commands += 1  # an answer to an older sample (or a repeat)
            return
        reason = self.guard.on_command(msg, lockstep=True)
        if reason is not None and reason != "unauthorised_publisher" and self.throttle("refused"):
            self.get_logger().warning(f"lockstep command refused ({reason})")
        self.paced.lockstep()
        self.publish_sample()

    def on_diagnostics(self) -> None:
        level, message, values = self.paced.report(self.guard.clock())
        values.update({"ignored_lockstep_commands": self.stale_lockstep_commands, **self.guard.summary()})
        if self.guard.intruders:
            level = "error"
            message += f"; unauthorised publishers: {', '.join(self.guard.intruders)}"
        if self.paced.dropped_steps > self._dropped_reported:
            # a real-time plant that fell behind: its time no longer tracks the rig's wall clock
            level = "warn" if level == "ok" else level
            message += (f"; fell behind the wall clock: {self.paced.dropped_steps - self._dropped_reported} steps "
                        f"given up since the last report")
            self._dropped_reported = self.paced.dropped_steps
        self.diagnostics.publish(diagnostic_array(self, "hydraulics_sim: plant", level, message, values))


def main(args: list[str] | None = None) -> int:
    return run_node(SimNode, __doc__.strip().splitlines()[0], PARAMETERS, args)


if __name__ == "__main__":
    raise SystemExit(main())
