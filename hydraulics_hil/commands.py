"""The command path's safety core, shared by every node that acts on a command (sim
node, CAN bridge; the virtual rig has the same rules on the bus side). No ROS.

:class:`CommandGate`: a command message is whole or refused. It carries every
command signal of the signal table exactly once, each finite and in range, and
is not older by its stamp than the timeout; anything else is rejected and
counted by reason, and no signal keeps a value from an earlier message. The
gate's clock is the receiver's monotonic wall clock.

:class:`Arming`: motion commands are applied only while armed. A node arms on an
explicit arm request while it may (its conditions hold: the authorised
controller alone commands, commands and heartbeats are current); any fault,
timeout or E-stop disarms it and latches until a reset. Disarmed = the signal
table's ``safe`` values.
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence

import numpy as np

from hydraulics_hil.signals import SignalTable

# arm topic requests (std_msgs/String data) and their CAN counterparts (HOST_HEARTBEAT.host_state)
ARM, DISARM, RESET = "arm", "disarm", "reset"
REQUESTS = (ARM, DISARM, RESET)
ARM_PERIOD_S = 0.1   # the controller repeats its arm request at this period while it controls


class CommandGate:
    """Validated, time-limited command state.

    Args:
        table: the signal table; its ``command`` signals define the layout.
        timeout_s: a command is stale this long after the last good one was made, by its
            stamp (or arrived, for a message without one) [s]: a delivery delay does not
            lengthen the time a command drives the rig; a message older than this by its
            stamp is refused; ``0``: never stale.
    """

    def __init__(self, table: SignalTable, timeout_s: float) -> None:
        self.signals = table.of("command")
        self.names = tuple(s.name for s in self.signals)
        self._index = {name: i for i, name in enumerate(self.names)}
        self.safe = np.array([s.safe for s in self.signals], dtype=float)
        self.values = self.safe.copy()
        self.timeout_s = float(timeout_s)
        if not math.isfinite(self.timeout_s):   # (NaN compares false: it would never be stale)
            raise ValueError(f"command timeout {timeout_s!r} s: must be a finite number (0: never stale)")
        self.last_good_time: float | None = None
        self.rejected: Counter[str] = Counter()
        self.accepted = 0

    def update(self, names: Sequence[str], values: Sequence[float], now: float,
               age_s: float | None = None) -> str | None:
        """Take a command message whole, or refuse it; returns None or why it was refused.

        Args:
            names, values: the message's signal names and SI values.
            now: the receiver's monotonic clock [s].
            age_s: how old the message is by its stamp against the receiver's clock [s];
                None: the caller has no stamp to judge (lockstep, where the stamp is the
                step's). Older than the timeout: ``stale`` (a queue held it back: acting
                on it would apply an old decision as if it were new); younger than minus
                the timeout: ``stamp_in_future`` (the sender's clock is off).
        """
        if age_s is not None and self.timeout_s > 0:
            if not math.isfinite(age_s) or age_s > self.timeout_s:
                return self._reject("stale")
            if age_s < -self.timeout_s:
                return self._reject("stamp_in_future")
        if len(names) != len(values):
            return self._reject("length_mismatch")
        if len(names) != len(self.names):
            known = [n for n in names if n in self._index]
            if len(set(known)) < len(known):
                return self._reject("duplicate_signal")
            if len(known) < len(names):
                return self._reject("unknown_signal")
            return self._reject("missing_signal")   # partial: no signal may keep an older value
        new = np.empty(len(self.names))
        seen = [False] * len(self.names)
        for name, value in zip(names, values):
            i = self._index.get(name)
            if i is None:
                return self._reject("unknown_signal")
            if seen[i]:
                return self._reject("duplicate_signal")
            seen[i] = True
            value = float(value)
            if not math.isfinite(value):
                return self._reject("not_finite")
            signal = self.signals[i]
            if not signal.minimum <= value <= signal.maximum:
                return self._reject("out_of_range")
            new[i] = value
        self.values = new
        self.accepted += 1
        # fresh from when it was made: a command delivered 60 ms late on a loaded host stayed
        # good for the whole timeout after its arrival (the bridge's safe frame came 113 ms
        # after the stamp + timeout); a stamp in the future shortens nothing
        self.last_good_time = now - max(0.0, age_s or 0.0)
        return None

    def _reject(self, reason: str) -> str:
        self.rejected[reason] += 1
        return reason

    def refuse(self, reason: str) -> str:
        """Count a message refused before it reached :meth:`update` (e.g. ``unstamped``)."""
        return self._reject(reason)

    def is_stale(self, now: float) -> bool:
        """No good command yet, or none for longer than the timeout at ``now`` [s, monotonic]."""
        if self.timeout_s <= 0:
            return self.last_good_time is None
        return self.last_good_time is None or now - self.last_good_time > self.timeout_s

    def current(self, now: float, armed: bool = True) -> np.ndarray:
        """The command to act on at ``now``: the last good one while armed and fresh, else
        the safe state."""
        return self.values if armed and not self.is_stale(now) else self.safe

    def value(self, command: np.ndarray, name: str) -> float:
        return float(command[self._index[name]])


class Arming:
    """The arm / fault latch of a node that moves the rig.

    States: ``disarmed`` (safe values applied; an arm request may arm it),
    ``armed`` (the gate's commands applied), ``fault`` (safe values; latched: arm
    requests are refused until :meth:`reset`). Every transition is counted and the
    reason of the last fault kept, for /diagnostics.
    """

    def __init__(self) -> None:
        self.state = "disarmed"
        self.fault_reason = ""
        self.faults: Counter[str] = Counter()
        self.refused: Counter[str] = Counter()
        self.arms = 0
        self.transitions = 0   # a node publishes its diagnostics at once when this changes

    @property
    def armed(self) -> bool:
        return self.state == "armed"

    def request_arm(self, refusal: str | None) -> bool:
        """An arm request; ``refusal``: why it may not arm now (None: it may). Returns
        whether the node is armed after it."""
        if self.state == "armed":
            return True
        if self.state == "fault":
            self.refused["latched_fault"] += 1
            return False
        if refusal is not None:
            self.refused[refusal] += 1
            return False
        self.state = "armed"
        self.arms += 1
        self.transitions += 1
        return True

    def disarm(self) -> None:
        """An orderly disarm (the controller's request): no latch."""
        if self.state == "armed":
            self.state = "disarmed"
            self.transitions += 1

    def fault(self, reason: str) -> bool:
        """A fault while armed (or disarmed: it still latches). Returns True if this call
        latched it (it was not in ``fault`` already)."""
        if self.state == "fault":
            return False
        self.state = "fault"
        self.fault_reason = reason
        self.faults[reason] += 1
        self.transitions += 1
        return True

    def reset(self) -> bool:
        """Clear a latched fault (to ``disarmed``: a new arm request is needed)."""
        if self.state != "fault":
            return False
        self.state = "disarmed"
        self.transitions += 1
        return True

    def summary(self) -> dict[str, object]:
        return {"arm_state": self.state, "fault_reason": self.fault_reason, "arms": self.arms,
                **{f"faults_{k}": v for k, v in sorted(self.faults.items())},
                **{f"arm_refused_{k}": v for k, v in sorted(self.refused.items())}}


def unauthorised_publishers(publishers: Sequence[tuple[str, str]], allowed: str) -> list[str]:
    """The fully qualified names of ``publishers`` (``(namespace, name)`` pairs, as the ROS
    graph lists them) other than ``allowed`` (e.g. ``/hydraulics_controller``)."""
    out = []
    for namespace, name in publishers:
        full = (namespace.rstrip("/") + "/" + name) if namespace not in ("", "/") else "/" + name
        if full != allowed:
            out.append(full)
    return sorted(set(out))
