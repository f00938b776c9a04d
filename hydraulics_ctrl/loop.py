"""The controller node's core, without ROS: sensor validation, staleness, set-point
limits, scenario phases and the cascade (pressure -> angle -> voltage)."""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

from hydraulics_ctrl.angle import Dither, EPModel, ModelBasedAngleController, PIDAngleController
from hydraulics_ctrl.pressure import FlowLossMap, ModelBasedPressureController, PIDPressureController
from hydraulics_hil.signals import SignalTable

REQUIRED = {"pressure": ("pump_pressure", "swash_angle", "drive_speed", "load_flow"),
            "angle": ("swash_angle", "pump_pressure")}


@dataclass
class Phase:
    duration_s: float
    values: dict[str, float]


SETPOINTS = ("pressure_setpoint", "alpha_setpoint", "wheel_torque_setpoint")
PHASE_VALUES = SETPOINTS + ("drive_speed_setpoint", "load_valve_opening", "directional_valve")  # ControlLoop.extra


def load_phases(raw: dict) -> list[Phase]:
    """Scenario phases from a scenario file's mapping (see config/scenario_pressure.yaml),
    checked before anything runs: each phase a mapping with a finite ``duration_s >= 0``
    [s] and finite values of :data:`PHASE_VALUES` only (a misspelt name would otherwise
    stop the controller when its phase came, or, ignored, leave its set point unset).

    Raises:
        ValueError: names the phase (from 1, as the node logs them) and what is wrong.
    """
    phases = []
    entries = raw.get("phases")
    if entries is not None and not isinstance(entries, list):
        raise ValueError(f"scenario phases must be a list of mappings, not {type(entries).__name__}")
    for i, entry in enumerate(entries or [], start=1):
        if not isinstance(entry, dict):
            raise ValueError(f"scenario phase {i} is not a mapping: {entry!r}")
        values = {}
        for key, value in entry.items():
            if key != "duration_s" and key not in PHASE_VALUES:
                raise ValueError(f"scenario phase {i} sets unknown value {key!r}; known: {', '.join(PHASE_VALUES)}")
            try:
                number = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"scenario phase {i}: {key} = {value!r} is not a number") from None
            if not math.isfinite(number):
                raise ValueError(f"scenario phase {i}: {key} = {value!r} is not finite")
            values[key] = number
        duration = values.pop("duration_s", None)
        if duration is None or duration < 0:
            raise ValueError(f"scenario phase {i} needs a duration_s >= 0 [s]: {entry!r}")
        phases.append(Phase(duration, values))
    if not phases:
        raise ValueError("scenario has no phases")
    return phases


class EPCascade:
    """The EP bench's law: pressure -> swash angle -> valve voltage (``pressure`` mode),
    or the angle loop alone (``angle``)."""

    def __init__(self, bench: dict, cfg: dict, table: SignalTable, kind: str, mode: str) -> None:
        self.mode = mode
        self.required = REQUIRED[mode]
        model = EPModel.from_bench(bench)
        dither = Dither(float(cfg["dither_amplitude_v"]), float(cfg["dither_frequency_hz"]))
        command_limits = table.by_name("valve_voltage")
        if kind == "model":
            self.inner = ModelBasedAngleController(
                model, bandwidth=float(cfg["angle_bandwidth_rad_s"]), integral_gain=float(cfg["angle_integral_gain"]),
                setpoint_rate=float(cfg["angle_setpoint_rate"]), u_min=command_limits.minimum,
                u_max=command_limits.maximum, dither=dither)
        else:
            self.inner = PIDAngleController(model.swash_max_angle, kp=float(cfg["angle_kp"]),
                                            ki=float(cfg["angle_ki"]), integration_zone=10.0,
                                            u_min=command_limits.minimum, u_max=command_limits.maximum,
                                            dither=dither)
        p = bench["parameters"]
        used = ("n_pistons", "piston_pitch_radius", "piston_area", "swash_max_angle", "line_volume", "bulk_modulus")
        bad = [f"{k} = {p.get(k)!r}" for k in used
               if not isinstance(p.get(k), (int, float)) or not math.isfinite(p[k]) or not p[k] > 0]
        if bad:   # (a negative line volume made the pressure law's feed-forward push the wrong way)
            raise ValueError(f"bench file: the pressure loop's parameters must be finite and positive: {', '.join(bad)}")
        displacement = 2 * p["n_pistons"] * p["piston_pitch_radius"] * p["piston_area"] * math.tan(p["swash_max_angle"])
        if kind == "model":
            self.outer = ModelBasedPressureController(
                displacement, p["line_volume"], p["bulk_modulus"],
                FlowLossMap((float(cfg["flow_loss_c0"]), float(cfg["flow_loss_c_p"]), float(cfg["flow_loss_c_pw"]))),
                kp=float(cfg["pressure_kp"]), ki=float(cfg["pressure_ki"]),
                setpoint_rate=float(cfg["pressure_setpoint_rate_pa_s"]),
                plate_bandwidth=float(cfg["pressure_plate_bandwidth_rad_s"]))
        else:
            self.outer = PIDPressureController(float(cfg["pressure_pid_kp"]), float(cfg["pressure_pid_ki"]),
                                               integration_zone=math.inf)

    def reset(self) -> None:
        self.inner.reset()
        self.outer.reset()

    def command(self, setpoint: dict[str, float], sensors: dict[str, float], dt: float) -> dict[str, float]:
        if self.mode == "pressure":
            alpha_ref = self.outer.update(setpoint["pressure_setpoint"], sensors, dt)
        else:
            alpha_ref = setpoint["alpha_setpoint"]
        return {"valve_voltage": self.inner.update(alpha_ref, sensors, dt)}


class ControlLoop:
    """One control cycle per :meth:`cycle`. Validates sensor samples against the
    signal table, falls back to the safe command when they are stale, limits set
    points, and runs the configured cascade."""

    def __init__(self, table: SignalTable, cfg: dict, bench: dict) -> None:
        self.table = table
        self.mode = str(cfg["mode"])
        if self.mode not in REQUIRED:
            raise ValueError(f"mode must be one of {sorted(REQUIRED)}, not {self.mode!r}")
        kind = str(cfg["controller"])
        if kind not in ("model", "pid"):
            raise ValueError(f"controller must be 'model' or 'pid', not {kind!r}")
        # the plant's control law (its bench file's plant key): the EP bench's cascade, or
        # the servo pump's pressure control through the motor speed
        plant = str(bench.get("plant", "ep_bench"))
        if plant == "espcs":
            from hydraulics_ctrl.servo_pump import ServoPumpLaw
            self.law = ServoPumpLaw(bench, cfg, table, kind, self.mode)
        elif plant == "ep_bench":
            self.law = EPCascade(bench, cfg, table, kind, self.mode)
        elif plant == "drive_train":
            from hydraulics_ctrl.drive_train import DriveTrainLaw
            self.law = DriveTrainLaw(bench, kind, self.mode)
        else:
            raise ValueError(f"bench file is for plant {plant!r}: the controller has a law for ep_bench, "
                             f"espcs and drive_train only")
        self.limits = {"pressure_setpoint": (float(cfg["pressure_min_pa"]), float(cfg["pressure_max_pa"])),
                       "alpha_setpoint": (float(cfg["alpha_min"]), float(cfg["alpha_max"])),
                       "wheel_torque_setpoint": (float(cfg.get("wheel_torque_min_nm", -1000.0)),
                                                 float(cfg.get("wheel_torque_max_nm", 1000.0)))}
        for name, (low, high) in self.limits.items():
            if not low <= high:   # (a clip into an empty range would hold every set point at one end)
                raise ValueError(f"{name} limits: the lowest {low:g} is above the highest {high:g}")
        # staleness on the caller's clock (the node's monotonic wall clock; lockstep: sim
        # time): the time since the last valid sample arrived, whatever the queues did
        self.timeout_s = float(cfg["sensor_timeout_s"])
        # a sample is refused when it is older than this by its stamp (the rig's measurement
        # time: the bridge's kernel receive stamp) on the wall clock: a queue that delivered
        # it late must not make old data look fresh [s]; 0: not judged
        self.max_age_s = float(cfg.get("sample_max_age_s", 0.0))
        if not (math.isfinite(self.max_age_s) and self.max_age_s >= 0):
            raise ValueError(f"sample_max_age_s = {self.max_age_s!r}: must be a finite number >= 0 (0: off)")
        self.last_sensor_time = -math.inf
        self.extra = {"drive_speed_setpoint": float(cfg["drive_speed_setpoint"]),
                      "load_valve_opening": float(cfg["load_valve_opening"]), "directional_valve": 0.0}
        self.setpoint = {"pressure_setpoint": 0.0, "alpha_setpoint": 0.0, "wheel_torque_setpoint": 0.0}
        self.commands = set(table.names("command"))
        self.sensors: dict[str, float] | None = None
        self.rejected: Counter[str] = Counter()
        self.limited_setpoints = 0
        self.safe = False
        self.safe_entries = 0

    # --- inputs -------------------------------------------------------------
    def on_sensors(self, names, values, now: float, age_s: float | None = None) -> str | None:
        """A sensor message arrived at ``now`` [s]; returns why it was rejected, or None.

        ``age_s``: how old the sample is by its stamp on the wall clock [s] (None: not
        judged, e.g. lockstep, where the stamp is the step's). Older than
        ``sample_max_age_s``: ``stale_sample``; younger than minus it: ``stamp_in_future``
        (a clock is off). A rejected sample leaves the last valid one in force, and the
        sensor timeout then gives the safe state."""
        if age_s is not None and self.max_age_s > 0:
            if not math.isfinite(age_s) or age_s > self.max_age_s:
                return self._reject("stale_sample")
            if age_s < -self.max_age_s:
                return self._reject("stamp_in_future")
        sample = {}
        for name, value in zip(names, values):
            try:
                signal = self.table.by_name(name)
            except KeyError:
                continue  # not ours: ignore, do not reject the rest
            if not math.isfinite(value):
                return self._reject("not_finite")
            if not signal.minimum <= value <= signal.maximum:
                return self._reject("out_of_range")
            sample[name] = float(value)
        missing = [n for n in self.law.required if n not in sample]
        if missing:
            return self._reject("missing_signal")
        self.sensors = sample
        self.last_sensor_time = now
        return None

    def _reject(self, reason: str) -> str:
        self.rejected[reason] += 1
        return reason

    def set_setpoint(self, name: str, value: float) -> bool:
        """Set ``pressure_setpoint`` [Pa] or ``alpha_setpoint`` [1], limited; False if refused."""
        if name not in self.limits or not math.isfinite(value):
            self._reject("bad_setpoint")
            return False
        low, high = self.limits[name]
        if not low <= value <= high:
            self.limited_setpoints += 1
        self.setpoint[name] = min(max(value, low), high)
        return True

    def apply_phase(self, phase: Phase) -> None:
        for name, value in phase.values.items():
            if name in SETPOINTS:
                self.set_setpoint(name, value)
            elif name in self.extra:
                self.extra[name] = value
            else:
                raise ValueError(f"scenario sets unknown value {name!r}")

    # --- one cycle ------------------------------------------------------------
    def stale(self, now: float) -> bool:
        """No valid sample yet, or none for more than the timeout at ``now`` [s]."""
        return self.sensors is None or now - self.last_sensor_time > self.timeout_s

    def cycle(self, now: float, dt: float) -> dict[str, float]:
        """The command for this cycle at ``now`` [s] (by signal name)."""
        if self.stale(now):
            if not self.safe:
                self.safe_entries += 1
                self.law.reset()
            self.safe = True
            return self.table.safe_command()
        self.safe = False
        command = self.law.command(self.setpoint, self.sensors, dt)
        # the scenario's other values, where the plant takes them as commands
        command.update({k: v for k, v in self.extra.items() if k in self.commands})
        command["enable"] = 1.0
        return command
