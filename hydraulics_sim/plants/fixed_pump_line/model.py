"""The fixed pump line's compiled model: its parameter layout, its effects and one
backward-Euler step, shared by the step-by-step plant (:mod:`.plant`) and the batched
replay of the gap diagnosis (:mod:`.diagnosis`).

States ``y = (p, omega)``: line pressure [Pa], shaft speed [rad/s]. Inputs per step
``(drive_speed_setpoint [rad/s], load_valve_opening [1], enable [1])``.

Equations (the plant's docstring has the nominal ones):
- Pressure build-up, seed 000 (SAE 2011-01-2278) Eq. (1), rigid volume:
  ``dp/dt = beta_e(p)/V * (Q_p - Q_leak - Q_L - Q_r)`` [Pa/s].
- Throttle, seed 000 Eq. (2) over the density: ``Q_L = Cd A_max u sqrt(2 p / rho)``.
- Ideal pump flow ``Q_p = D omega / (2 pi)`` [m^3/s]; relief ``Q_r = G_r (p - p_c)^+``.
- Drive: ``d omega/dt = (omega_ref - k_d T_load - omega) / tau`` with the pump's ideal
  torque ``T_load = D p / (2 pi)`` [N m].

Effects (each neutral at 0, where it switches the term off exactly):
- ``pump_leakage``: the pump's slipper, piston and port-plate gaps leak laminar,
  ``Q_leak = C_l p`` [m^3/s] (seed 001 sec. 3.2: flow through each gap proportional
  to its pressure difference); the delivered flow is ``Q_p - Q_leak``.
- ``entrained_air``: the bulk modulus of oil with an air volume fraction x at
  atmospheric pressure (Merritt, Hydraulic Control Systems, sec. 2.5; the same law as
  the EP bench's ``entrained_air``), evaluated at the step's start pressure.
- ``drive_speed_droop``: the prime mover's speed falls linearly with its load torque,
  ``k_d`` [rad/s per N m] (seed 001 sec. 4.2.1: servo speed fluctuation linear in load).

Integration: backward Euler in ``p`` with the throttle term linear in ``s = sqrt(p)``,
so each branch of the relief characteristic is a quadratic solved exactly; the drive
lag backward Euler too, with the load torque and ``beta_e`` from the step's start.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from hydraulics_sim.effect import Effect

# parameter vector: the bench file's nominal values, then the effects' parameters
PARAMETERS = ("displacement_m3_per_rev", "line_volume_m3", "bulk_modulus_pa", "density_kg_m3",
              "discharge_coefficient", "load_valve_area_m2", "relief_crack_pa", "relief_gradient_m3_s_pa",
              "drive_time_constant_s", "pump_leakage_coefficient", "air_fraction", "drive_speed_droop")
P = {name: i for i, name in enumerate(PARAMETERS)}
NOMINAL = PARAMETERS[:9]          # the bench file's required, positive values
STATES = ("pump_pressure", "drive_speed")
INPUTS = ("drive_speed_setpoint", "load_valve_opening", "enable")
OUTPUTS = ("pump_pressure", "drive_speed", "pump_flow", "load_flow")   # the sensors, in this order


class PumpLeakage(Effect):
    name = "pump_leakage"
    enters = "line flow balance, seed 001 sec. 3.2: laminar pump leakage C_l p"
    source = "seed 001 sec. 3.2"
    parameters = {"pump_leakage_coefficient": 0.0}


class EntrainedAir(Effect):
    name = "entrained_air"
    enters = "line pressure build-up: pressure-dependent effective bulk modulus"
    source = "Merritt, Hydraulic Control Systems, sec. 2.5"
    parameters = {"air_fraction": 0.0}


class DriveSpeedDroop(Effect):
    name = "drive_speed_droop"
    enters = "drive speed: omega_ref - k_d T_load, seed 001 sec. 4.2.1"
    source = "seed 001 sec. 4.2.1"
    parameters = {"drive_speed_droop": 0.0}


EFFECTS: dict[str, type[Effect]] = {e.name: e for e in (PumpLeakage, EntrainedAir, DriveSpeedDroop)}
AIR_POLYTROPIC_INDEX = 1.4        # adiabatic air in fast pressure changes [1]


def parameter_vector(physics: dict[str, float], effects: dict[str, dict[str, float]] | None = None) -> np.ndarray:
    """The model's parameter vector from nominal values (``NOMINAL`` keys) and effect
    parameters (effect name -> its parameters; missing ones neutral)."""
    p = np.zeros(len(PARAMETERS))
    for name in NOMINAL:
        p[P[name]] = physics[name]
    for name, values in (effects or {}).items():
        for key, value in values.items():
            p[P[key]] = value
    return p


@nb.njit(cache=True)
def effective_bulk_modulus(pressure, p):
    """``beta_e = beta (1 + r) / (1 + r beta / (n p_abs))`` with ``r = x (p0/p_abs)^(1/n)``
    [Pa] (Merritt sec. 2.5); ``x = 0`` gives ``beta``."""
    beta = p[2]
    x = p[10]
    if x <= 0.0:
        return beta
    p_abs = max(pressure + 1.0e5, 1.0e4)
    r = x * (1.0e5 / p_abs) ** (1.0 / AIR_POLYTROPIC_INDEX)
    return beta * (1.0 + r) * p_abs / (p_abs + r * beta / AIR_POLYTROPIC_INDEX)


@nb.njit(cache=True)
def _root(a, b, c):
    """``p = s^2`` for the non-negative root s of ``a s^2 + b s + c = 0``; 0 where
    ``c >= 0`` (an empty line whose net inflow is not positive stays at 0 gauge: the
    model has no cavitation below it)."""
    if c >= 0.0:
        return 0.0
    s = (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
    return max(s, 0.0) ** 2


@nb.njit(cache=True)
def step(y, p, omega_ref, opening, enable, dt, out):
    """Advance ``y = (p, omega)`` by ``dt`` in place; ``out`` (4,) gets the outputs
    (pressure, speed, delivered flow, load flow) at the step's end."""
    if enable < 0.5:
        omega_ref = 0.0
    pressure0 = max(y[0], 0.0)
    displacement = p[0]
    droop = p[11]
    if droop != 0.0:
        omega_ref = max(omega_ref - droop * displacement * pressure0 / (2.0 * math.pi), 0.0)
    tau = p[8]
    omega = (y[1] + dt / tau * omega_ref) / (1.0 + dt / tau)
    q_pump = displacement * omega / (2.0 * math.pi)
    u = min(max(opening, 0.0), 1.0)
    k = p[4] * p[5] * u * math.sqrt(2.0 / p[3])
    c = dt * effective_bulk_modulus(pressure0, p) / p[1]
    leak = c * p[9]
    p1 = _root(1.0 + leak, c * k, -(pressure0 + c * q_pump))
    crack, gradient = p[6], p[7]
    if p1 > crack:   # relief branch: (1 + c C_l + c G) s^2 + c k s - (p0 + c q + c G p_c) = 0
        p1 = _root(1.0 + leak + c * gradient, c * k, -(pressure0 + c * q_pump + c * gradient * crack))
    y[0] = p1
    y[1] = omega
    out[0] = p1
    out[1] = omega
    out[2] = q_pump - p[9] * p1
    out[3] = k * math.sqrt(p1)


@nb.njit(cache=True)
def simulate_batch(y0, inputs, params, dt, out):
    """Replays: ``y0`` (B, 2), ``inputs`` (T, 3) applied over each step, ``params`` (B, P);
    ``out`` (B, T, 4) gets the outputs after each step."""
    y = np.empty(2)
    o = np.empty(4)
    for b in range(params.shape[0]):
        y[0] = y0[b, 0]
        y[1] = y0[b, 1]
        for t in range(inputs.shape[0]):
            step(y, params[b], inputs[t, 0], inputs[t, 1], inputs[t, 2], dt, o)
            for j in range(4):
                out[b, t, j] = o[j]


def rates(y: np.ndarray, p: np.ndarray, omega_ref: float, opening: float, enable: float) -> np.ndarray:
    """The continuous right-hand side ``(dp/dt [Pa/s], d omega/dt [rad/s^2])`` of the
    equations above (the module docstring), with ``beta_e`` at the present pressure: what
    :func:`step` discretises, for the accuracy reference (:func:`reference_simulate`)."""
    pressure = max(float(y[0]), 0.0)
    omega_ref = omega_ref if enable >= 0.5 else 0.0
    displacement = p[0]
    target = max(omega_ref - p[11] * displacement * pressure / (2.0 * math.pi), 0.0)   # droop, seed 001 4.2.1
    q_pump = displacement * float(y[1]) / (2.0 * math.pi)
    u = min(max(opening, 0.0), 1.0)
    q_load = p[4] * p[5] * u * math.sqrt(2.0 * pressure / p[3])                       # seed 000 Eq. (2)
    q_relief = p[7] * max(pressure - p[6], 0.0)
    q_leak = p[9] * pressure                                                         # seed 001 sec. 3.2
    dp = effective_bulk_modulus(pressure, p) / p[1] * (q_pump - q_leak - q_load - q_relief)   # seed 000 Eq. (1)
    if y[0] <= 0.0 and dp < 0.0:   # an empty line stays at 0 gauge, as step() keeps it
        dp = 0.0
    return np.array([dp, (target - float(y[1])) / p[8]])


def reference_simulate(y0: np.ndarray, inputs: np.ndarray, p: np.ndarray, dt: float,
                       rtol: float = 1e-9) -> np.ndarray:
    """The accuracy reference of :func:`step`: ``scipy.integrate.solve_ivp`` (Radau, error
    controlled at ``rtol``) over each output step of ``inputs`` (T, 3), the input held;
    returns the outputs (T, 4) after each step, as :func:`simulate_batch` gives them."""
    from scipy.integrate import solve_ivp

    y = np.array(y0, dtype=float)
    out = np.empty((inputs.shape[0], len(OUTPUTS)))
    atol = np.array([rtol * 1e7, rtol * 100.0])   # [Pa, rad/s]: rtol of a typical 100 bar, 100 rad/s
    for t in range(inputs.shape[0]):
        u = tuple(float(v) for v in inputs[t])
        solution = solve_ivp(lambda _t, x: rates(x, p, *u), (0.0, dt), y, method="Radau", rtol=rtol, atol=atol)
        if not solution.success:
            raise RuntimeError(f"reference: solve_ivp failed at step {t}: {solution.message}")
        y = solution.y[:, -1]
        y[0] = max(y[0], 0.0)
        pressure, omega = float(y[0]), float(y[1])
        opening = min(max(u[1], 0.0), 1.0)
        out[t] = (pressure, omega, p[0] * omega / (2.0 * math.pi) - p[9] * pressure,
                  p[4] * p[5] * opening * math.sqrt(2.0 / p[3]) * math.sqrt(pressure))
    return out
