"""Controller node: sensor message in, command message out at a fixed rate.

By default each sensor sample is answered at once (``trigger: sensor``: the rate is
the sensor rate, the latency only transport and compute; a rejected sample's answer
comes from the last valid one, or is the safe state after the timeout); the node's
own timer keeps the command going (safe state included) when samples stop.

Pressure mode runs the cascade pressure -> swash angle -> valve voltage; angle
mode only the inner loop. With a servo pump's bench file (``bench_config:=espcs/bench.yaml``,
``signals:=espcs/signals.yaml``) it controls the rodless chamber's pressure through the
motor speed (:class:`hydraulics_ctrl.servo_pump.ServoPumpLaw`: ``pid`` or ``model``, the
compound control). Set points come from ``/hydraulics/setpoint``
(JointState with ``pressure_setpoint`` [Pa] or ``alpha_setpoint`` [1]) and from
an optional scenario file. Missing or stale sensor data for longer than
``sensor_timeout_s`` puts the command into the safe state of the signal table
(valve neutral, minimum displacement, rig disabled) and says so on
``/diagnostics``; NaN or out-of-range sensor values are rejected and counted, and so
is a sample older by its stamp than ``sample_max_age_s`` (a late delivery must not make
old data look fresh: its command would reach the valve as if it were new). The
sensor topic is read for its newest sample only (a backlog of old samples must not
keep the loop alive after the plant died), and staleness is the monotonic wall-clock
time since the last valid sample. While it controls, the node asks the plant side to
arm (``/hydraulics/arm``, every 0.1 s and at once on recovery) and disarms it when it
goes to its safe state or stops. In real time it can wait, in the safe state, for the
readers of its topics (``start_subscribers``, ``start_sensor_subscribers``: a recorder)
before it takes its first sample, and says "control starts:" when it does.
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hydraulics_ctrl.loop import ControlLoop, load_phases
from hydraulics_hil.commands import ARM, ARM_PERIOD_S, DISARM
from hydraulics_hil.loopstats import LoopStats, SequenceCounter
from hydraulics_hil.paths import load_yaml
from hydraulics_hil.ros import (DIAGNOSTIC_QOS, LATEST_QOS, PUBLISH_QOS, REQUEST_QOS, SIGNAL_QOS,
                                SignalPublisher, Throttle, declare_parameters, diagnostic_array, run_node)
from hydraulics_hil.signals import load_signal_table

PARAMETERS = {
    "mode": ("pressure", "pressure (cascade) or angle (inner loop only)"),
    "controller": ("model", "model (model-based) or pid (baseline)"),
    "rate_hz": (1000.0, "command rate [Hz]"),
    "trigger": ("sensor", "sensor: a cycle as soon as a valid sample arrives (lowest latency; the timer only "
                          "stands in when samples stop), timer: cycles on the node's own timer"),
    "lockstep": (False, "answer each sensor sample with a command stamped with its time (sim node lockstep)"),
    "lockstep_subscribers": (1, "lockstep: answer the first sample only once this many subscriptions match the "
                                "command topic (the sim's; one more per recorder or monitor), so that none misses a command"),
    "bench_config": ("ep_bench/bench.yaml", "bench file with the unit's nominal parameters"),
    "scenario": ("", "scenario file with set-point phases; empty: set points from the topic"),
    "sensor_timeout_s": (0.02, "no valid sensor data for this long -> safe state [s, wall clock]"),
    "sample_max_age_s": (0.02, "real time: a sensor sample older than this by its stamp (the bridge stamps the "
                               "kernel receive time of the rig's frames) is refused as stale_sample, whenever it "
                               "arrived [s, wall clock]; 0: not judged (a sim node that fell behind the wall "
                               "clock stamps its plant time)"),
    "auto_arm": (True, "ask the plant side (sim node, bridge) to arm while controlling; false: never"),
    "diagnostics_period_s": (1.0, "period of /diagnostics [s]"),
    "pressure_min_pa": (0.0, "lowest accepted pressure set point [Pa]"),
    "pressure_max_pa": (3.0e7, "highest accepted pressure set point [Pa]"),
    "alpha_min": (0.0, "lowest displacement set point [1]"),
    "alpha_max": (1.0, "highest displacement set point [1]"),
    "wheel_torque_min_nm": (-1000.0, "drive train: lowest wheel torque set point (braking) [N m]"),
    "wheel_torque_max_nm": (1000.0, "drive train: highest wheel torque set point [N m]"),
    "dither_amplitude_v": (5.0, "dither on the valve voltage [V]"),
    "dither_frequency_hz": (100.0, "dither frequency [Hz]"),
    "angle_bandwidth_rad_s": (20.0, "model-based angle loop bandwidth [rad/s]"),
    "angle_integral_gain": (3.0, "model-based angle loop integral gain [A/s]"),
    "angle_setpoint_rate": (20.0, "displacement set-point rate limit [1/s]"),
    "angle_kp": (1.0, "PID angle loop proportional gain [V]"),
    "angle_ki": (100.0, "PID angle loop integral gain [V/s]"),
    "pressure_kp": (1.0e-7, "model-based pressure PI proportional gain [1/Pa]"),
    "pressure_ki": (2.0e-7, "model-based pressure PI integral gain [1/(Pa s)]"),
    "pressure_plate_bandwidth_rad_s": (12.0, "inner loop bandwidth in the pressure reference model [rad/s]"),
    "pressure_pid_kp": (2.0e-8, "PID pressure loop proportional gain [1/Pa]"),
    "pressure_pid_ki": (1.0e-6, "PID pressure loop integral gain [1/(Pa s)]"),
    "pressure_setpoint_rate_pa_s": (1.0e9, "pressure set-point rate limit [Pa/s] (1e9: none in effect)"),
    "flow_loss_c0": (1.09e-7, "flow loss map constant [m^3/s]"),
    "flow_loss_c_p": (1.68e-12, "flow loss map pressure slope [m^3/(s Pa)]"),
    "flow_loss_c_pw": (0.0, "flow loss map pressure*speed term [m^3/(s Pa rad/s)]"),
    "drive_speed_setpoint": (157.08, "drive speed command when no scenario sets it [rad/s]"),
    "load_valve_opening": (0.4, "load valve command when no scenario sets it [1]"),
    "speed_kp": (1.2e-4, "servo pump (espcs): pressure PI proportional gain [rad/s per Pa]"),
    "speed_ki": (9.0e-4, "servo pump (espcs): pressure PI integral gain [rad/s per Pa s]"),
    "pressure_ramp_pa_s": (5.0e6, "servo pump (espcs): the pressure reference's rate limit [Pa/s]"),
    "leakage_adapt_per_s": (0.0, "servo pump (espcs), model controller: rate of the adaptive leakage estimate [1/s]"),
    "signals": ("ep_bench/signals.yaml", "signal table file (espcs/signals.yaml for the servo pump)"),
    "start_subscribers": (0, "real time: take no sensor sample (stay in the safe state, arm nothing) until this many "
                             "subscriptions match the command topic (the bridge's and a recorder's), so the bag "
                             "holds the run from its start"),
    "start_sensor_subscribers": (0, "real time: ... and this many the sensor topic (this node's own and a recorder's)"),
    "start_wait_s": (10.0, "real time: start after this long anyway, with a warning, if they have not matched "
                           "[s, wall clock from the node's start]"),
    "start_hold_s": (0.0, "real time: once they matched, stay in the safe state this much longer, so the bag "
                          "begins with the plant at rest for that long [s, wall clock]"),
}


class ControllerNode(Node):
    """Thin adapter over :class:`hydraulics_ctrl.loop.ControlLoop`."""

    def __init__(self) -> None:
        super().__init__("hydraulics_controller")
        self.throttle = Throttle(1.0)   # log lines on the sample path (see Throttle)
        cfg = declare_parameters(self, PARAMETERS)
        self.table = load_signal_table(str(cfg["signals"]))
        self.loop = ControlLoop(self.table, cfg, load_yaml(str(cfg["bench_config"])))
        self.phases = load_phases(load_yaml(str(cfg["scenario"]))) if cfg["scenario"] else []
        self.phase_index = -1
        self.phase_start: float | None = None
        self.period = 1.0 / float(cfg["rate_hz"])
        self.names = self.table.names("command")
        self.publisher = SignalPublisher(self, self.table.topics["command"], self.names, PUBLISH_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTIC_QOS)
        self.lockstep = bool(cfg["lockstep"])
        self.lockstep_subscribers = int(cfg["lockstep_subscribers"])
        self.create_subscription(JointState, self.table.topics["sensors"],
                                 self.on_lockstep_sensors if self.lockstep else self.on_sensors,
                                 SIGNAL_QOS if self.lockstep else LATEST_QOS)
        self.arm_publisher = self.create_publisher(String, self.table.topics["arm"], REQUEST_QOS)
        self.auto_arm = bool(cfg["auto_arm"])
        self._was_safe = True
        if self.auto_arm:
            self.create_timer(ARM_PERIOD_S, self.on_arm_timer)
        self.create_subscription(JointState, self.table.topics["setpoint"], self.on_setpoint, SIGNAL_QOS)
        if not self.lockstep:
            self.create_timer(self.period, self.on_tick)
        self._last_stamp_ns: int | None = None
        self.create_timer(float(cfg["diagnostics_period_s"]), self.on_diagnostics)
        self.cycles = 0
        self.stats = LoopStats(self.period)
        # a hole longer than the sensor timeout is the plant side's outage (stopped or
        # restarted: the safe state came), not samples lost on the way
        self.sensor_sequence = SequenceCounter(outage_after=max(1, round(float(cfg["sensor_timeout_s"]) / self.period)))
        self._sample_stamp_ns: int | None = None
        self._new_sample = False
        self._last_answer_stamp_ns = 0   # publish stamp of the command that answered the last sample [ns]
        self._first_stamp_ns: int | None = None
        if str(cfg["trigger"]) not in ("sensor", "timer"):
            raise ValueError(f"trigger must be 'sensor' or 'timer', not {cfg['trigger']!r}")
        self.sensor_triggered = str(cfg["trigger"]) == "sensor"
        self._last_sample_cycle = 0.0   # when a sample last triggered a cycle [s, monotonic]
        self._last_tick: float | None = None
        self.get_logger().info(f"{cfg['controller']} {cfg['mode']} control at {cfg['rate_hz']} Hz"
                               + (f", scenario {cfg['scenario']}" if self.phases else ""))
        self.start_subscribers = int(cfg["start_subscribers"])
        self.start_sensor_subscribers = int(cfg["start_sensor_subscribers"])
        self.start_deadline = time.monotonic() + float(cfg["start_wait_s"])
        self.start_hold_s = float(cfg["start_hold_s"])
        self._matched_at: float | None = None   # when the readers matched [s, monotonic]
        self._matched = ""                       # who they were, for the "control starts:" line
        self.started = self.lockstep   # (lockstep waits on its own: lockstep_subscribers)

    def readers_matched(self) -> bool:
        """Real time, before the first sample is taken: whether ``start_subscribers``
        readers match the command topic and ``start_sensor_subscribers`` the sensor topic,
        or ``start_wait_s`` has passed (then a warning says so), and ``start_hold_s`` more
        (the bag's rest at its start, where the diagnosis reads the initial state). Until
        then the loop has no sensors: its commands are the safe state and nothing is armed,
        so a rig that runs free (a real one, the virtual rig) stays disabled and at rest
        while the recorder's readers match, and the bag begins before the loop does."""
        if self.started:
            return True
        now = time.monotonic()
        if self._matched_at is None:
            commands = self.publisher.publisher.get_subscription_count()
            sensors = self.count_subscribers(self.table.topics["sensors"])
            if commands < self.start_subscribers or sensors < self.start_sensor_subscribers:
                if now < self.start_deadline:
                    self.get_logger().info(f"control waits for {self.start_subscribers} readers of the commands and "
                                           f"{self.start_sensor_subscribers} of the sensors ({commands} and {sensors} "
                                           f"matched so far; parameters start_subscribers, start_sensor_subscribers)",
                                           throttle_duration_sec=2.0)
                    return False
                self.get_logger().warning(f"starting with {commands} of {self.start_subscribers} readers of the "
                                          f"commands and {sensors} of {self.start_sensor_subscribers} of the sensors "
                                          f"matched after start_wait_s: a recorder not yet matched misses the start "
                                          f"of the run")
            self._matched_at = now
            self._matched = f"{commands} readers of the commands, {sensors} of the sensors"
        if now - self._matched_at < self.start_hold_s:
            return False
        self.started = True
        # (the launcher counts --duration from this line: config/setups.yaml, start)
        self.get_logger().info(f"control starts: {self._matched} after {self.start_hold_s:g} s at rest")
        return True

    def on_sensors(self, msg: JointState) -> None:
        # (rclpy's EventsExecutor cannot pass message info: a (msg, info) callback fails with
        # "SystemError: null argument"; losses are counted from the samples' stamps, which
        # the sim node sets to its step times)
        if not self.readers_matched():
            return   # (the timer's cycles send the safe state meanwhile)
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self._first_stamp_ns is None:
            self._first_stamp_ns = stamp_ns
        # the sim's stamps: a 1 ms grid shifted by its phase lock by < 1/4 period
        self.sensor_sequence.update(round((stamp_ns - self._first_stamp_ns) / (self.period * 1e9)))
        age_s = (self.get_clock().now().nanoseconds - stamp_ns) * 1e-9   # (the node's ROS clock)
        reason = self.loop.on_sensors(msg.name, msg.position, time.monotonic(), age_s)
        if reason is None:
            self._sample_stamp_ns = stamp_ns
            self._new_sample = True
        elif self.throttle("rejected"):
            self.get_logger().warning(f"sensor message rejected ({reason})")
        if self.sensor_triggered:
            # a rejected sample drives its cycle too (from the last valid data, safe after the
            # timeout): left to the timer, the executor served 1 kHz of rejected samples and a
            # 1 kHz timer, fell behind, and the timeout in cycles came late in time
            self._last_sample_cycle = time.monotonic()
            self.run_cycle()

    def on_lockstep_sensors(self, msg: JointState) -> None:
        """Lockstep: one control cycle per new sample, the command carries the sample's stamp."""
        if self.cycles == 0 and self.publisher.publisher.get_subscription_count() < self.lockstep_subscribers:
            # the sim repeats its first sample until a command comes: wait for the command
            # topic's readers to match (a CI run: a recorder matched only after the whole
            # 2 s loop had run, and its bag held no command)
            return
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp_ns == self._last_stamp_ns:
            return  # a repeat of the sample already answered
        self._last_stamp_ns = stamp_ns
        start = time.monotonic()
        sim_time = stamp_ns * 1e-9
        reason = self.loop.on_sensors(msg.name, msg.position, sim_time)
        if reason and self.throttle("rejected"):
            self.get_logger().warning(f"sensor message rejected ({reason})")
        self.advance_scenario(sim_time)
        command = self.loop.cycle(sim_time, self.period)
        self.publisher.publish([command[n] for n in self.names], msg.header.stamp)
        self.cycles += 1
        self.stats.compute.append(time.monotonic() - start)

    def on_setpoint(self, msg: JointState) -> None:
        for name, value in zip(msg.name, msg.position):
            if not self.loop.set_setpoint(name, value) and self.throttle("setpoint"):
                self.get_logger().warning(f"set point {name}={value} refused")

    def advance_scenario(self, now: float) -> None:
        if not self.phases or self.loop.sensors is None:
            return
        if self.phase_start is None or (self.phase_index < len(self.phases) - 1
                                        and now - self.phase_start >= self.phases[self.phase_index].duration_s):
            self.phase_index += 1
            self.phase_start = now
            self.loop.apply_phase(self.phases[self.phase_index])
            self.get_logger().info(f"scenario phase {self.phase_index + 1}/{len(self.phases)}")

    def on_tick(self) -> None:
        """The samples drive the cycles; the timer stands in, at its full rate, once they
        stopped for 1.5 periods. (Measured from the last sample-triggered cycle, not from
        the last cycle: from the last cycle, every other tick was skipped and the stand-in
        ran at half the rate, 2 ms periods through every start-up and every sensor outage.)"""
        now = time.monotonic()
        stalled = self._last_tick is not None and now - self._last_tick > 0.5 * self.loop.timeout_s
        self._last_tick = now
        if self.sensor_triggered and now - self._last_sample_cycle < 1.5 * self.period:
            return
        if stalled:
            # this node itself stalled: the samples that came meanwhile are still queued behind
            # this tick; the next cycle judges them (a safe state from its own stall would
            # disarm the plant for nothing)
            return
        self.run_cycle()

    def run_cycle(self) -> None:
        """One control cycle. Only the first cycle computed from a sample that arrived since
        the last one counts in the sensor-to-command latency (the stand-in cycles after the
        samples stopped put the outage, 1..20 ms per cycle, into the latency figures)."""
        from_sample, self._new_sample = self._new_sample, False
        start = time.monotonic()
        self.stats.tick(start)
        self.advance_scenario(start)
        command = self.loop.cycle(start, self.period)
        now = self.get_clock().now()
        self.publisher.publish([command[n] for n in self.names], now.to_msg())
        self.cycles += 1
        changed = self.loop.safe != self._was_safe
        if changed:
            self._was_safe = self.loop.safe
            if self.auto_arm:   # no longer in control: disarm; back in control: arm at once
                self.request(DISARM if self.loop.safe else ARM)
        self.stats.compute.append(time.monotonic() - start)
        if from_sample:
            self._last_answer_stamp_ns = now.nanoseconds
        if changed:
            self.on_diagnostics()   # the safe state (ERROR) or its end reported at once, not at the next period
        if not self.loop.safe and self._sample_stamp_ns is not None and from_sample:
            # sensor-to-command latency: the sample's time at the sim to this command's publication
            self.stats.latency.append((now.nanoseconds - self._sample_stamp_ns) * 1e-9)

    def request(self, what: str) -> None:
        self.arm_publisher.publish(String(data=what))

    def on_arm_timer(self) -> None:
        """While in control (lockstep: from the start, the sim's sample 0 waits for it),
        repeat the arm request: a plant side that was reset or restarted arms again."""
        if self.lockstep or (self.cycles > 0 and not self.loop.safe):
            self.request(ARM)

    def destroy_node(self) -> None:
        if self.auto_arm:
            self.request(DISARM)
        super().destroy_node()

    def on_diagnostics(self) -> None:
        values = {"cycles": self.cycles, "safe_state": self.loop.safe, "safe_entries": self.loop.safe_entries,
                  "last_sample_command_stamp_ns": self._last_answer_stamp_ns,
                  **self.stats.summary(), "sensor_messages": self.sensor_sequence.received,
                  "lost_sensor_messages": self.sensor_sequence.lost,
                  "sensor_outages": self.sensor_sequence.outages,
                  "sensor_outage_samples": self.sensor_sequence.outage_messages,
                  "limited_setpoints": self.loop.limited_setpoints,
                  **{f"rejected_{k}": v for k, v in sorted(self.loop.rejected.items())},
                  **{k: round(v, 6) for k, v in self.loop.setpoint.items()}}
        stale = self.loop.safe
        message = "sensor data missing or stale: safe state" if stale else "controlling"
        self.diagnostics.publish(diagnostic_array(self, "hydraulics_ctrl: controller",
                                                  "error" if stale else "ok", message, values))


# DDS over UDP only, as the bridge's: a write into the shared-memory port of a reader whose
# process stopped or died can wait for the port's health check with the GIL held, and the
# safe command with it (a CI run: 4.0 s from the killed sim's last sample to the safe command)
DDS_TRANSPORTS = "UDPv4"


def main(args: list[str] | None = None) -> int:
    return run_node(ControllerNode, __doc__.strip().splitlines()[0], PARAMETERS, args, transports=DDS_TRANSPORTS)


if __name__ == "__main__":
    raise SystemExit(main())
