"""The sim node's logic without ROS: a plant stepped on a wall-clock grid (real time) or one
step per command (lockstep), the command applied only while armed and fresh, and the
stall handling (:class:`PacedPlant`); ``sim_node`` is its ROS adapter.

Real time: each tick of the owner's timer advances the plant to the wall clock: normally
one step; after a scheduling stall, the missed steps too (each one a sample, so none is
lost), at most ``MAX_CATCH_UP`` of them; beyond that the plant gives the steps up and
falls behind the wall clock, and says so. Sample k is stamped on a grid of the period,
kept on the ticks' median phase by a slow phase lock (at most 0.2 % of a period per tick
and 1/4 period in all), so that (stamp - first stamp) / period stays the step index.

A command timeout while armed latches the safe state (``on_fault``), unless this process
itself was stalled (its previous tick more than half the timeout ago): the commands that
came meanwhile are still queued behind this tick, so it applies the safe state and the
next tick judges. The valve amplifier's dither is added per plant step while live, as
the rig electronics add it to the commanded voltage.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from hydraulics_hil.commands import Arming, CommandGate
from hydraulics_hil.loopstats import LoopStats

MAX_CATCH_UP = 200   # steps one tick may run to catch up with the wall clock
PHASE_GAIN = 0.01            # share of the phase error corrected per on-time tick
PHASE_STEP_MAX = 0.002       # largest correction per tick [periods]
PHASE_MAX = 0.25             # largest total shift of the grid [periods]


class PacedPlant:
    """Args:
        plant: a :class:`hydraulics_sim.plants.Plant`.
        gate: the command gate (its names: the signal table's commands).
        period_s: the step and sample period [s].
        dither: (amplitude [V], frequency [Hz], valve voltage limits [V]) or None.
    """

    def __init__(self, plant, gate: CommandGate, period_s: float,
                 dither: tuple[float, float, tuple[float, float]] | None = None) -> None:
        self.plant, self.gate, self.period = plant, gate, period_s
        self.arming = Arming()
        self.on_fault: Callable[[str], object] = self.arming.fault   # the owner's latch (it reports)
        self.command_index = [gate.names.index(n) for n in plant.command_names]
        self.dither = None
        if dither is not None and dither[0]:
            name = getattr(plant, "dither_command", None)
            if name is None:
                raise ValueError("dither: the plant has no valve whose amplifier dithers (dither_command)")
            self.dither = (float(dither[0]), float(dither[1]), list(plant.command_names).index(name), dither[2])
        self.steps = 0
        self.ticks = 0
        # the plant command of the last step, as applied (the gate's decision, dither included)
        self.applied = np.array(gate.safe[self.command_index], dtype=float)
        self.stats = LoopStats(period_s)
        self.late_ticks = 0       # ticks that had to catch up missed steps
        self.dropped_steps = 0    # steps given up after a stall longer than MAX_CATCH_UP periods
        self.stall_deferrals = 0  # ticks after a stall of this process that applied the safe state unjudged
        self.t0: float | None = None   # the grid's origin [s, the owner's monotonic clock]
        self.phase = 0.0          # the grid's shift by the phase lock [s]
        self.phase_ns = 0         # the same, summed in whole nanoseconds (the stamps)
        self._last_tick: float | None = None

    def command_now(self, now: float, stalled: bool = False) -> tuple[np.ndarray, bool]:
        """The plant command to apply at ``now`` (the gate's clock) and whether it is live
        (armed and fresh); a command timeout while armed latches the fault first, unless
        ``stalled`` (see the module's docstring)."""
        stale = self.gate.is_stale(now)
        if self.arming.armed and stale:
            if stalled:
                self.stall_deferrals += 1
                return self.gate.safe[self.command_index], False
            self.on_fault("command_timeout")
        live = self.arming.armed and not stale
        return self.gate.current(now, self.arming.armed)[self.command_index], live

    def due(self, now: float) -> tuple[int, bool]:
        """Real time, at a tick at ``now`` [s, monotonic]: the steps due and whether this
        process was stalled; gives up the steps beyond MAX_CATCH_UP (moving the grid) and
        keeps the grid's phase on an on-time tick."""
        self.stats.tick(now)
        stalled = self._last_tick is not None and now - self._last_tick > 0.5 * self.gate.timeout_s
        self._last_tick = now
        if self.t0 is None:
            self.t0 = now
        # ticks are counted to the nearest period, so a tick that fires a little earlier
        # than the first one did (the first carries start-up latency) is still on time
        due = int((now - self.t0) / self.period + 0.5) + 1 - self.steps
        if due > MAX_CATCH_UP:
            self.dropped_steps += due - MAX_CATCH_UP
            self.t0 += (due - MAX_CATCH_UP) * self.period
            due = MAX_CATCH_UP
        if due > 1:
            self.late_ticks += 1
        self.ticks += 1
        if due == 1:
            error = (now - self.t0) - self.steps * self.period
            shift = min(max(PHASE_GAIN * error, -PHASE_STEP_MAX * self.period), PHASE_STEP_MAX * self.period)
            shift = min(max(self.phase + shift, -PHASE_MAX * self.period), PHASE_MAX * self.period) - self.phase
            self.phase += shift
            self.t0 += shift
            self.phase_ns += round(shift * 1e9)
        return due, stalled

    def run(self, now: float, publish: Callable[[np.ndarray, int], None]) -> int:
        """Real time, one tick at ``now`` [s, monotonic]: the due steps, each followed by
        ``publish(sensors, the time of the tick that made it due on the grid [ns, from the
        first tick, phase lock included])``; returns the number of steps (0 while the grid
        is ahead)."""
        due, stalled = self.due(now)
        command, live = self.command_now(now, stalled)
        for _ in range(max(due, 0)):
            self.step(command, live)
            # the state after this step is the plant at the tick that made it due
            publish(self.plant.sensors(), self.phase_ns + round((self.steps - 1) * self.period * 1e9))
        return max(due, 0)

    def step(self, command: np.ndarray, live: bool) -> None:
        self.applied = np.array(self.dithered(command, live), dtype=float)
        self.plant.step(self.applied, self.period)
        self.steps += 1

    def lockstep(self) -> None:
        """Lockstep: one step with the command the gate holds now (on the sim's clock)."""
        command, live = self.command_now(self.steps * self.period)
        self.step(command, live)

    def dithered(self, command: np.ndarray, live: bool) -> np.ndarray:
        """The plant command of the next step with the amplifier dither (none in the safe state)."""
        if self.dither is None or not live:
            return command
        amplitude, frequency, valve, (low, high) = self.dither
        u = command.copy()
        u[valve] = min(max(u[valve] + amplitude * math.sin(2.0 * math.pi * frequency * self.steps * self.period),
                           low), high)
        return u

    def report(self, now: float) -> tuple[str, str, dict[str, object]]:
        """(level, message, values) for /diagnostics at ``now`` (the gate's clock)."""
        stale = self.gate.is_stale(now)
        values = {"steps": self.steps, "late_ticks": self.late_ticks,
                  "dropped_steps": self.dropped_steps, "sim_time_s": round(self.steps * self.period, 6),
                  "behind_wall_clock_s": round(self.dropped_steps * self.period, 6),
                  **self.stats.summary(),
                  "commands_accepted": self.gate.accepted, "command_stale": stale,
                  "stall_deferrals": self.stall_deferrals, **self.arming.summary(),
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
        return level, message, values
