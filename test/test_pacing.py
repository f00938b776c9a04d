"""The sim node's pacing (hydraulics_sim.pacing.PacedPlant), without ROS and on the test's
own clock: one step per on-time tick on a regular grid; after a stall every missed step
is run (no sample lost) up to MAX_CATCH_UP, the rest given up and counted; the command
applied only while armed and fresh, the safe state at once when it goes stale, the latch
on the next tick (deferred once after a stall of the process itself); the valve dither
only while live. The plant is a recorder of the commands it is stepped with."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hydraulics_hil.commands import CommandGate
from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.pacing import MAX_CATCH_UP, PHASE_MAX, PacedPlant

PERIOD = 1e-3
TIMEOUT = 0.1


class RecordingPlant:
    """Steps = commands recorded; its sensor reading is its step count."""

    command_names = ("valve_voltage", "enable")
    dither_command = "valve_voltage"   # the valve amplifier dithers its voltage
    sensor_names = ("steps",)

    def __init__(self) -> None:
        self.commands: list[np.ndarray] = []

    def step(self, command: np.ndarray, dt: float) -> None:
        assert dt == PERIOD
        self.commands.append(np.array(command))

    def sensors(self) -> np.ndarray:
        return np.array([float(len(self.commands))])


def paced(dither=None) -> tuple[PacedPlant, RecordingPlant, list]:
    plant = RecordingPlant()
    p = PacedPlant(plant, CommandGate(load_signal_table(), TIMEOUT), PERIOD, dither)
    faults: list[str] = []
    p.on_fault = lambda reason: (faults.append(reason), p.arming.fault(reason))
    return p, plant, faults


def run(p: PacedPlant, now: float, out: list) -> int:
    return p.run(now, lambda sensors, offset_ns: out.append((int(sensors[0]), offset_ns)))


def command(p: PacedPlant, now: float, volts: float = 6.0) -> None:
    values = {s.name: s.safe for s in p.gate.signals}
    values.update(valve_voltage=volts, enable=1.0)
    assert p.gate.update(list(values), list(values.values()), now, 0.0) is None


def test_on_time_ticks_give_one_step_each_on_a_regular_grid():
    p, plant, _ = paced()
    out: list = []
    rng = np.random.default_rng(1)
    ticks = 5.0 + PERIOD * np.arange(2000) + rng.uniform(-0.2, 0.2, 2000) * PERIOD   # jitter of +-0.2 period
    for t in ticks:
        assert run(p, float(t), out) == 1
    counts, offsets = zip(*out)
    assert list(counts) == list(range(1, 2001))
    steps = np.asarray(offsets) / (PERIOD * 1e9)
    # the grid: k periods plus the phase lock's shift, never more than PHASE_MAX of a period
    assert np.all(np.abs(steps - np.arange(2000)) <= PHASE_MAX + 1e-9)
    assert p.late_ticks == 0 and p.dropped_steps == 0


def test_a_stall_runs_every_missed_step_and_gives_up_only_beyond_the_catch_up():
    p, plant, _ = paced()
    out: list = []
    t = 10.0
    for _ in range(100):
        run(p, t, out)
        t += PERIOD
    t += 49 * PERIOD                       # 50 periods since the last tick
    assert run(p, t, out) == 50            # the 49 missed and this one
    assert p.late_ticks == 1 and p.dropped_steps == 0
    t += 599 * PERIOD + PERIOD             # 600 periods
    assert run(p, t, out) == MAX_CATCH_UP
    assert p.dropped_steps == 600 - MAX_CATCH_UP
    t += PERIOD
    assert run(p, t, out) == 1             # on time again, on the moved grid
    counts = [c for c, _ in out]
    assert counts == list(range(1, len(out) + 1))   # every step a sample, in order
    steps = np.rint(np.asarray([o for _, o in out]) / (PERIOD * 1e9))
    assert np.array_equal(np.diff(steps), np.ones(len(out) - 1))   # stamps without a hole
    level, message, values = p.report(t)
    assert values["dropped_steps"] == 400 and values["behind_wall_clock_s"] == pytest.approx(0.4)


def test_the_command_applies_while_armed_and_fresh_then_the_safe_state_at_once_and_the_latch():
    p, plant, faults = paced()
    out: list = []
    t = 1.0
    run(p, t, out)
    assert plant.commands[-1][1] == 0.0          # disarmed: the safe state
    command(p, t)
    assert p.arming.request_arm(None)
    for _ in range(int(TIMEOUT / PERIOD)):       # fresh for the timeout
        t += PERIOD
        run(p, t, out)
        assert plant.commands[-1][0] == 6.0 and plant.commands[-1][1] == 1.0
    assert not faults
    t += 2 * PERIOD                              # stale: the latch and the safe state in the same tick
    run(p, t, out)
    assert faults == ["command_timeout"] and p.arming.state == "fault"
    assert plant.commands[-1][0] == 0.0 and plant.commands[-1][1] == 0.0
    command(p, t)                                # a fresh command: still safe until a reset and a new arm
    t += PERIOD
    run(p, t, out)
    assert plant.commands[-1][1] == 0.0
    level, message, _ = p.report(t)
    assert level == "error" and "command_timeout" in message


def test_after_a_stall_of_its_own_the_safe_state_applies_and_the_next_tick_judges():
    p, plant, faults = paced()
    out: list = []
    t = 1.0
    command(p, t)
    assert p.arming.request_arm(None)
    run(p, t, out)
    t += 3 * TIMEOUT                             # this process frozen for three timeouts
    run(p, t, out)
    assert p.stall_deferrals == 1 and not faults
    assert all(c[1] == 0.0 for c in plant.commands[1:])   # every step of the catch-up safe
    command(p, t, 5.0)                           # the command that was queued behind the stall
    t += PERIOD
    run(p, t, out)
    assert not faults and plant.commands[-1][0] == 5.0 and plant.commands[-1][1] == 1.0
    # a stall with no command behind it: the tick after latches
    t += 3 * TIMEOUT
    run(p, t, out)
    t += PERIOD
    run(p, t, out)
    assert faults == ["command_timeout"]


def test_the_dither_rides_on_the_live_command_only_and_within_the_valve_limits():
    amplitude, frequency = 0.5, 100.0
    p, plant, _ = paced(dither=(amplitude, frequency, (-24.0, 24.0)))
    out: list = []
    t = 1.0
    command(p, t, 23.8)
    assert p.arming.request_arm(None)
    for _ in range(40):
        run(p, t, out)
        t += PERIOD
    valve = np.array([c[0] for c in plant.commands])
    k = np.arange(valve.size)
    expected = np.minimum(23.8 + amplitude * np.sin(2 * math.pi * frequency * k * PERIOD), 24.0)
    np.testing.assert_allclose(valve, expected, atol=1e-12)
    assert valve.max() == 24.0                   # clipped at the amplifier's limit
    p.arming.disarm()
    run(p, t, out)
    assert plant.commands[-1][0] == 0.0          # the safe state carries no dither
