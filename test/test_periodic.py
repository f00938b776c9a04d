"""The frequency-domain judgement of a periodic effect (hydraulics_sim.diagnosis.periodic):
a speed ripple ``omega (1 + a sin(k theta))`` on a shaft whose sim runs a fraction of a per
cent off the rig's speed, under coloured sensor noise."""
import numpy as np
import pytest

from hydraulics_sim.diagnosis import periodic

DT = 1e-3
ORDER = 9.0


def speed_profile(seconds: float = 24.0) -> np.ndarray:
    """A drive held at 100, 150 and 190 rad/s in turn, 4 s each, with 0.5 s ramps [rad/s]."""
    t = np.arange(int(round(seconds / DT))) * DT
    levels = np.array([100.0, 150.0, 190.0])
    k = (t // 4.0).astype(int)
    level, before = levels[k % 3], levels[(k - 1) % 3]
    ramp = np.clip((t % 4.0) / 0.5, 0.0, 1.0)
    return before + (level - before) * ramp


def rippled(speed: np.ndarray, amplitude: float) -> np.ndarray:
    """The shaft speed with the ripple on its own shaft angle (the integral of its speed)."""
    theta = np.cumsum(speed) * DT
    return speed * (1.0 + amplitude * np.sin(ORDER * theta))


def coloured(n: int, std: float, corner_hz: float, rng: np.random.Generator) -> np.ndarray:
    """First-order low-pass noise of standard deviation ``std`` (an anti-alias filter's)."""
    alpha = np.exp(-2 * np.pi * corner_hz * DT)
    e = rng.standard_normal(n) * std * np.sqrt(1 - alpha ** 2)
    out = np.empty(n)
    out[0] = e[0]
    for i in range(1, n):
        out[i] = alpha * out[i - 1] + e[i]
    return out


def rig_and_replays(rig_amplitude: float, rng: np.random.Generator, speed_error: float = 0.003):
    """One channel, the drive speed: the rig's (its ripple at ``rig_amplitude``, coloured
    and white noise), and the sim's replays without and with the bench file's ripple (a =
    0.01) at a speed ``speed_error`` off the rig's."""
    speed = speed_profile()
    rig = rippled(speed, rig_amplitude) + coloured(speed.size, 0.3, 200.0, rng) + 0.1 * rng.standard_normal(speed.size)
    sim_speed = speed * (1.0 + speed_error)
    return rig[:, None], sim_speed[:, None], rippled(sim_speed, 0.01)[:, None], speed


def test_a_ripple_out_of_phase_with_the_sims_is_found_at_its_size_by_its_line():
    """The rig's ripple at 1.5x the bench file's, the sim 0.3 % fast: over 24 s at order 9
    its ripple's phase runs 0.003 x 150 x 24 x 9 = 97 rad away from the rig's. Fitted in
    time (least squares of the residual on the sim's ripple), the size reads near 0; the
    line's power does not care about phase and gives 1.5 within 10 %."""
    rig, off, on, speed = rig_and_replays(0.015, np.random.default_rng(3))
    keep = np.arange(speed.size) * DT >= 0.5
    line = periodic.judge(rig, off, on, rig[:, 0], keep, ORDER, DT, ("drive_speed",), "drive_speed")
    assert line["present"], line["text"]
    assert line["ratio"] > 20 * periodic.PRESENT_RATIO
    assert line["scale"] == pytest.approx(1.5, rel=0.1)
    # the same size read in time: the projection of the residual on the sim's ripple
    ripple, residual = (on - off)[keep, 0], (rig - off)[keep, 0]
    assert abs(ripple @ residual / (ripple @ ripple)) < 0.3


def test_no_ripple_reads_the_background_under_coloured_noise():
    """Without a ripple, coloured noise whose corner (200 Hz) sits near the line (135-257
    Hz over the profile) leaves the line's power at the background's within its spread."""
    ratios = []
    for seed in range(4):
        rig, off, on, speed = rig_and_replays(0.0, np.random.default_rng(seed))
        line = periodic.judge(rig, off, on, rig[:, 0], np.ones(speed.size, bool), ORDER, DT,
                              ("drive_speed",), "drive_speed")
        assert not line["present"], line["text"]
        ratios.append(line["ratio"])
    assert 0.6 < min(ratios) and max(ratios) < 1.6, ratios


def test_a_small_ripple_is_present_and_a_speed_that_never_settles_is_not_judged():
    """A ripple at 0.3x the bench file's (0.3 % of speed, 0.45 rad/s at 150 rad/s, under
    0.3 rad/s of coloured noise) is still a line; a drive whose speed swings +-70 rad/s
    at 2 Hz leaves no window in which the line stays in its bin: not judged."""
    rig, off, on, speed = rig_and_replays(0.003, np.random.default_rng(5))
    line = periodic.judge(rig, off, on, rig[:, 0], np.ones(speed.size, bool), ORDER, DT, ("drive_speed",),
                          "drive_speed")
    assert line["present"] and line["scale"] == pytest.approx(0.3, rel=0.2), line
    t = np.arange(speed.size) * DT
    sweep = 130.0 + 70.0 * np.sin(2 * np.pi * 2.0 * t)
    swept = rippled(sweep, 0.01)[:, None]
    line = periodic.judge(swept, sweep[:, None], swept, swept[:, 0], np.ones(t.size, bool), ORDER, DT,
                          ("drive_speed",), "drive_speed")
    assert line["ratio"] is None and not line["present"], line["text"]
    assert "not judged" in line["text"]
