"""The accuracy reference of a plant with limit stops: ``scipy.integrate.solve_ivp`` (Radau)
over each output step, inputs held, with the stops as a hybrid system
(:class:`StopIntegrator`); a plant's ``reference_simulate`` drives it step by step.

Within an output step a pair (position, velocity state) that the plant holds on a stop at
the start of an interval is frozen there (its rates and Jacobian rows 0, a velocity into
the stop removed) until the acceleration (for a first-order stop, without a velocity
state: the rate) that it would have off the stop turns outwards, a solve_ivp event; a
free pair's reaching a stop is an event too, where it is set onto it and its velocity
into it removed (inelastic contact). Integrated through instead, a body resting on its
stop while its net force crosses zero is a sliding mode that Radau resolves with steps
of ~1e-11 s. A pair released ``sliding_releases`` times in one output step (its net force
off the stop hovers at zero) is held to the end of that step; the next step's start
decides afresh, so it leaves the stop at most one output step late.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

MAX_STOP_EVENTS = 1000   # contacts and releases in one output step before the integrator gives up
SLIDING_RELEASES = 3     # releases of one pair in one output step after which it is held there
ON_STOP_TOLERANCE = 1e-12   # a pair this close to a stop (share of its travel) is set onto it
PROBE_INSIDE = 1e-9      # how far inside a stop (share of the travel) the outward rate is probed


class StopIntegrator:
    """Args:
        rhs: ``rhs(t, x, u, p, out)``, the plant's right-hand side.
        jacobian: ``jacobian(t, x, u, p, f0, jac, scratch1, scratch2)`` at ``f0 = rhs(x)``.
        held_on_stop: ``held_on_stop(x, dx, p, k)``: whether pair ``k`` stays on its stop.
        p: the parameter vector.
        pairs: per stop pair, ``(position index, velocity index, lower stop, upper stop)``.
        first_order: per pair, whether it has no velocity state (released by its rate).
        dt: output step [s]; rtol, atol: Radau's tolerances.
    """

    def __init__(self, rhs: Callable, jacobian: Callable, held_on_stop: Callable, p: np.ndarray,
                 pairs: Sequence[tuple[int, int, float, float]], first_order: Sequence[bool], n_states: int,
                 dt: float, rtol: float, atol: np.ndarray | float) -> None:
        self.rhs, self.jacobian_of, self.held_on_stop = rhs, jacobian, held_on_stop
        self.p, self.pairs, self.first_order = p, list(pairs), list(first_order)
        self.dt, self.rtol, self.atol = dt, rtol, atol
        self.dy = np.empty(n_states)
        self.free = np.empty(n_states)
        self.probe = np.empty(n_states)
        self.jac = np.empty((n_states, n_states))
        self.scratch = np.empty((3, n_states))

    def step(self, y: np.ndarray, u: np.ndarray, step_start: float) -> np.ndarray:
        """The state one output step after ``y`` under the held input ``u`` (``step_start``:
        the step's time [s], for messages). Each output step runs on its own time axis
        [0, dt] (the model is autonomous): a restart 5e-15 s after an event late in a run
        was below what solve_ivp resolves of t there."""
        t, t_end = 0.0, self.dt
        released: set[int] = set()
        releases = [0] * len(self.pairs)
        sliding: set[int] = set()
        for _ in range(MAX_STOP_EVENTS):
            held = self.held_pairs(t, y, u, released, sliding)
            t, y, fired = self.solve_interval(t, t_end, y, u, held, sliding, step_start)
            released = set()
            if fired is None:
                break
            kind, pair, side = fired
            if kind == "contact":   # onto the stop at rest (inelastic; held_pairs then decides)
                i_x, i_v, lo, hi = self.pairs[pair]
                y[i_x] = hi if side > 0 else lo
                y[i_v] = 0.0   # (also a residue outward: a rod on its stop at 1.4e-27 m/s, pulled back
                # in, met the stop again at once, 1000 times in one output step)
            else:
                released = {pair}
                releases[pair] += 1
                if releases[pair] >= SLIDING_RELEASES:
                    sliding.add(pair)
                    released = set()
            if t_end - t <= 1e-12 * self.dt:
                break
        else:
            raise RuntimeError(f"reference: more than {MAX_STOP_EVENTS} stop contacts and releases in the "
                               f"output step at t = {step_start:.4f} s")
        return y

    def held_pairs(self, t: float, state: np.ndarray, u: np.ndarray, released: set[int],
                   sliding: set[int]) -> list[tuple[int, int]]:
        """Pairs that the plant holds at ``state`` (those just released excepted) or that
        slide on a stop, each as (index, side: -1 lower stop, +1 upper). A pair within
        ON_STOP_TOLERANCE of its travel of a stop is set onto it first, its velocity into
        the stop removed (a plate released at the end of one output step, 1.6e-24 rad off
        its stop and heading back, stalled Radau in the next)."""
        for k, (i_x, i_v, lo, hi) in enumerate(self.pairs):
            if k in released:
                continue
            tol = ON_STOP_TOLERANCE * (hi - lo)
            if state[i_x] >= hi - tol or state[i_x] <= lo + tol:
                side = 1 if state[i_x] >= hi - tol else -1
                state[i_x] = hi if side > 0 else lo
                if self.first_order[k] or side * state[i_v] > 0.0:
                    state[i_v] = 0.0
        self.rhs(t, state, u, self.p, self.dy)
        held = []
        for k, (i_x, _i_v, lo, hi) in enumerate(self.pairs):
            on_stop = state[i_x] >= hi or state[i_x] <= lo
            if k not in released and (self.held_on_stop(state, self.dy, self.p, k) or (k in sliding and on_stop)):
                held.append((k, 1 if state[i_x] >= hi else -1))
        return held

    def outward_rate(self, t: float, state: np.ndarray, u: np.ndarray, k: int, side: int) -> float:
        """Pair ``k``'s acceleration (rate) off its stop, positive outwards: the right-hand
        side with its position a hair inside the stop (the plant then lets it move)."""
        i_x, i_v, lo, hi = self.pairs[k]
        self.probe[:] = state
        self.probe[i_x] -= side * PROBE_INSIDE * (hi - lo)
        self.rhs(t, self.probe, u, self.p, self.free)
        return -side * (self.free[i_x] if self.first_order[k] else self.free[i_v])

    def solve_interval(self, t0: float, t1: float, state: np.ndarray, u: np.ndarray, held: list[tuple[int, int]],
                       sliding: set[int], step_start: float) -> tuple[float, np.ndarray, tuple | None]:
        """Radau from ``t0`` to ``t1`` or the first event: (time reached, state there, the
        event as (``contact`` | ``release``, pair, side) or None)."""
        from scipy.integrate import solve_ivp

        frozen = [i for k, _ in held for i in self.pairs[k][:2]]
        dy, jac, scratch, p = self.dy, self.jac, self.scratch, self.p

        def fun(t, x, u):
            self.rhs(t, x, u, p, dy)
            dy[frozen] = 0.0
            return dy.copy()

        def jacobian(t, x, u):
            self.rhs(t, x, u, p, scratch[0])
            self.jacobian_of(t, x, u, p, scratch[0], jac, scratch[1], scratch[2])
            jac[frozen, :] = 0.0
            return jac.copy()

        events, meaning = [], []
        for k, (i_x, _i_v, lo, hi) in enumerate(self.pairs):
            side = dict(held).get(k)
            if side is not None and k in sliding:
                continue   # held to the end of the output step
            if side is not None:
                events.append(lambda t, x, u, k=k, side=side: self.outward_rate(t, x, u, k, side))
                events[-1].direction = 1.0
                meaning.append(("release", k, side))
            else:
                for bound, sign in ((lo, 1.0), (hi, -1.0)):
                    events.append(lambda t, x, u, i_x=i_x, bound=bound, sign=sign: sign * (x[i_x] - bound))
                    events[-1].direction = -1.0
                    meaning.append(("contact", k, -1 if sign > 0 else 1))
        for event in events:
            event.terminal = True
        sol = solve_ivp(fun, (t0, t1), state, method="Radau", rtol=self.rtol, atol=self.atol, args=(u,),
                        jac=jacobian, first_step=min(self.dt / 4, t1 - t0), events=events)
        if sol.status < 0:
            raise RuntimeError(f"solve_ivp failed {t0 * 1e3:.6f} ms into the output step at "
                               f"t = {step_start:.4f} s: {sol.message}")
        fired = next((meaning[j] for j, te in enumerate(sol.t_events) if te.size), None) if sol.status == 1 else None
        return sol.t[-1], sol.y[:, -1].copy(), fired
