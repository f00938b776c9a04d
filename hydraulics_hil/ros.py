"""ROS-side helpers shared by the nodes: message conversion, QoS, diagnostics,
and the ``main()`` runner. The only module of hydraulics_hil that imports rclpy."""
from __future__ import annotations

import gc
import math
import os
import signal
import sys
import time
from array import array
from collections.abc import Callable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from hydraulics_hil.paths import check_parameter
from hydraulics_hil.realtime import realtime_from_environment  # noqa: F401 - part of this module's API

# One stamped message per direction per cycle; reliable so that losses are real losses.
# Deep enough for 0.5 s at 1 kHz: a host may stall a process for tens of ms, and the
# sim node publishes the steps it catches up on in one burst.
SIGNAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=500,
                        reliability=ReliabilityPolicy.RELIABLE)
# the writers of the 1 kHz streams: a reader that misses messages (a recorder process
# frozen by the host, its DDS threads too) gets them again on the writer's next heartbeat
# (Fast DDS: every 3 s) from this history, so it holds 5 s. Measured (recorder SIGSTOPped
# for 1.5 s in a 1 kHz stream): depth 500 lost 502 of 4000 messages, 5000 none.
PUBLISH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                         reliability=ReliabilityPolicy.RELIABLE)
# the recorder's readers: the same 5 s, so that a stall of the recorder process (its
# writes go to a thread, see recorder_node) does not overwrite what it has not taken yet
RECORD_QOS = PUBLISH_QOS
# a command stream read for its newest value: a node that falls behind takes the latest
# command, not a backlog of old ones (which would apply each decision late)
LATEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)
DIAGNOSTIC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                            reliability=ReliabilityPolicy.RELIABLE)
# arm / disarm / reset requests: a few, each taken (a late one is judged when it comes)
REQUEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
GRAPH_PERIOD_S = 0.05   # how often a commanded node checks who publishes on its command and arm topics
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"   # rmw's name of a node the graph does not know yet

LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN,
          "error": DiagnosticStatus.ERROR, "stale": DiagnosticStatus.STALE}


def signal_message(names: Sequence[str], values: Sequence[float], stamp) -> JointState:
    """A signal-table message: ``name`` = signal names, ``position`` = SI values."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(names)
    msg.position = [float(v) for v in values]
    return msg


class SignalPublisher:
    """Signal-table messages on one topic with a fixed list of names, for the 1 kHz
    streams: one message is kept and only its stamp and values change (``publish``
    serialises it before it returns), so no list of names is built and checked per
    message (measured: 13.9 -> 2.0 us per message built, 15 signals, warm; 3x that
    between 1 kHz ticks)."""

    def __init__(self, node: Node, topic: str, names: Sequence[str], qos: QoSProfile) -> None:
        self.names = tuple(names)
        self.publisher = node.create_publisher(JointState, topic, qos)
        self.msg = JointState()
        self.msg.name = list(self.names)

    def publish(self, values: Sequence[float], stamp) -> None:
        """``values`` in the order of ``names`` (SI), ``stamp`` a builtin_interfaces Time."""
        if len(values) != len(self.names):
            raise ValueError(f"{len(values)} values for {len(self.names)} signals")
        self.msg.header.stamp = stamp
        self.msg.position = array("d", values)
        self.publisher.publish(self.msg)


def declare_parameters(node: Node, parameters: dict[str, tuple[object, str]]) -> dict[str, object]:
    """Declare ``{name: (default, help)}`` and return the values in force, checked by
    :func:`check_parameter` (ValueError naming the parameter)."""
    for name, (default, _help) in parameters.items():
        node.declare_parameter(name, default)
    values = {name: node.get_parameter(name).value for name in parameters}
    for name, value in values.items():
        check_parameter(name, value)
    return values


def diagnostic_array(node: Node, name: str, level: str, message: str,
                     values: dict[str, object]) -> DiagnosticArray:
    status = DiagnosticStatus(level=LEVELS[level], name=name, message=message,
                              hardware_id=node.get_fully_qualified_name(),
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = node.get_clock().now().to_msg()
    return array


def _print_help(prog: str, description: str, parameters: dict[str, tuple[object, str]]) -> None:
    print(f"usage: {prog} [--ros-args -p NAME:=VALUE ... --params-file FILE.yaml]\n\n{description}\n")
    print("parameters:")
    width = max(len(n) for n in parameters)
    for name, (default, text) in parameters.items():
        print(f"  {name:<{width}}  {text} (default: {default!r})")


def run_node(make_node: Callable[[], Node], description: str,
             parameters: dict[str, tuple[object, str]], args: list[str] | None = None,
             transports: str | None = None) -> int:
    """Standard ``main()``: ``--help``, rclpy init with ROS args, spin, clean stop.

    ``transports``: Fast DDS's builtin transports for this node's participant
    (``FASTDDS_BUILTIN_TRANSPORTS``, e.g. ``UDPv4``) unless the environment sets them.

    Spins with ``rclpy.experimental.EventsExecutor`` (lower CPU and jitter than the
    single-threaded executor at 1 kHz, see ARCHITECTURE.md) and never calls its
    ``spin_until_future_complete`` without a timeout (known hang).
    """
    args = sys.argv if args is None else args
    plain = rclpy.utilities.remove_ros_args(args)
    if any(a in ("-h", "--help") for a in plain[1:]):
        _print_help(plain[0].rsplit("/", 1)[-1], description, parameters)
        return 0
    if len(plain) > 1:
        print(f"unexpected arguments {plain[1:]}; node parameters go after --ros-args "
              f"(see --help)", file=sys.stderr)
        return 2
    from rclpy.experimental import EventsExecutor

    import faulthandler

    stop_requested = []
    building = [True]

    def request_stop(signum, frame):  # noqa: ARG001 - signal handler signature
        stop_requested.append(signum)  # finish the callback in progress, then leave the loop
        if building[0]:
            # nothing runs yet: leave now, not once the node is built (a plant compiling on a
            # cold numba cache took > 10 s to notice a SIGTERM: test_sim_node's SIGTERM test
            # after an edit of plants/ had re-keyed the cache), and without unwinding: a
            # SystemExit raised inside a ctypes callback (llvmlite's object cache, during
            # numba's compile) was printed as "ignored" and the build went on, and one that
            # did unwind out of the compile ended the process in SIGSEGV (exit -11, a CI run
            # of 0fbd4e2). Nothing of the node runs yet: no topic, no file written.
            _leave_if_still_building(signum, frame)
        elif len(stop_requested) == 1:
            # the loop ends at the next return of spin_once (0.1 s) or after the recorder's
            # drain (2 s at most); one that never returns (a hung C call) ends the process
            # from C with the stacks, where the teardown's watchdogs would never start
            faulthandler.dump_traceback_later(LOOP_STOP_BACKSTOP_S, exit=True, file=sys.stderr)

    def _leave_if_still_building(signum, frame):  # noqa: ARG001 - signal handler signature
        if building[0]:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(0)

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    # every thread's stack on SIGQUIT from C, without the GIL: what a process that will not
    # stop was doing, even when the main thread holds the GIL in a hung C call (the launcher
    # and NodeProcess send it before they kill a node that outlived its stop request)
    faulthandler.register(STACKS_SIGNAL, file=sys.stderr, all_threads=True)
    prog = plain[0].rsplit("/", 1)[-1]
    try:
        applied = realtime_from_environment()  # before rclpy.init: the DDS threads inherit it
    except ValueError as error:
        print(f"{prog}: cannot start: {error}", file=sys.stderr)
        return 2
    if applied:
        print(f"{prog}: real-time scheduling: {applied}", file=sys.stderr)
    if transports and "FASTDDS_BUILTIN_TRANSPORTS" not in os.environ:
        os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = transports   # read when rclpy.init creates the participant
        print(f"{prog}: DDS transports: {transports}", file=sys.stderr)
    rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = executor = None
    try:
        try:
            node = make_node()
        except Exception as error:  # noqa: BLE001 - configuration errors: say what, no traceback
            if stop_requested:
                # the exit raised in a ctypes callback broke the compile there instead
                # ("no compiled object yet for <Library ...>"): the stop was asked for
                print(f"{prog}: stopped while starting", file=sys.stderr)
                return 0
            print(f"{prog}: cannot start: {type(error).__name__}: {error}", file=sys.stderr)
            return 2
        building[0] = False
        executor = EventsExecutor()
        executor.add_node(node)
        # everything built so far (rclpy, numpy, scipy, numba, the node) lives as long as
        # the process: out of the collector's sight, a full collection scans only what the
        # loop allocates. Measured without it (`./hil bench loop --realtime 50`, gc
        # callbacks): full collections of 60 ms in the sim node and 9 ms in the controller,
        # i.e. 60 missed 1 ms periods at once.
        gc.freeze()
        while rclpy.ok() and not stop_requested:  # EventsExecutor.spin() does not wake on signals
            executor.spin_once(timeout_sec=0.1)
        drain = getattr(node, "drain_after_stop", None)
        if drain is not None and rclpy.ok():
            # a node that must not lose what is queued for it (the recorder); a second
            # stop request ends the wait
            drain(executor, lambda: len(stop_requested) > 1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # a hang in rclpy's or the DDS layer's teardown must not keep a stopped node alive
        # (a loaded CI run: the controller still there 15 s after SIGINT, killed by the
        # launcher): after SHUTDOWN_TIMEOUT_S the threads' stacks go to stderr and the
        # process leaves, with status 0 once the node itself was destroyed (its own
        # cleanup, e.g. the recorder's bag, done), else 1
        phase = ["stopping the executor"]
        # a node may need longer for its own cleanup (the recorder: the disk's backlog)
        watchdog = _shutdown_watchdog(prog, phase, getattr(node, "teardown_timeout_s", None))
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        phase[0] = "destroying the node"
        if node is not None:
            node.destroy_node()
        phase[0] = "rclpy shutdown"
        rclpy.try_shutdown()
        watchdog.cancel()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    failure = getattr(node, "failure", None)   # a node that could not do its job (the recorder's disk)
    if failure:
        print(f"{prog}: {failure}", file=sys.stderr)
        return 1
    return 0


SHUTDOWN_TIMEOUT_S = 8.0  # a node's teardown after a stop request (normally < 0.1 s)
# a teardown that hangs with the GIL held (the timer thread above can then never run): C's
# watchdog (faulthandler) dumps the stacks and ends the process with status 1 this much later
SHUTDOWN_BACKSTOP_S = 2.0
LOOP_STOP_BACKSTOP_S = 6.0  # a stop request to the end of the executor loop, at most [s]
STACKS_SIGNAL = signal.SIGQUIT  # every thread's stack to stderr (see run_node)


def _shutdown_watchdog(prog: str, phase: list[str], timeout_s: float | None = None):
    """A started timer that ends the process if its teardown hangs (see :func:`run_node`)
    after ``timeout_s`` (default SHUTDOWN_TIMEOUT_S)."""
    import faulthandler
    import os
    import threading

    timeout_s = SHUTDOWN_TIMEOUT_S if timeout_s is None else timeout_s

    def give_up() -> None:
        print(f"{prog}: teardown hung for {timeout_s:g} s in {phase[0]}; thread stacks follow, "
              f"then exit", file=sys.stderr, flush=True)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stderr.flush()
        sys.stdout.flush()
        os._exit(0 if phase[0] == "rclpy shutdown" else 1)

    timer = threading.Timer(timeout_s, give_up)
    timer.daemon = True
    timer.start()
    faulthandler.dump_traceback_later(timeout_s + SHUTDOWN_BACKSTOP_S, exit=True, file=sys.stderr)
    return _Watchdog(timer)


class _Watchdog:
    """The teardown's two watchdogs: the Python timer and faulthandler's C thread."""

    def __init__(self, timer) -> None:
        self.timer = timer

    def cancel(self) -> None:
        import faulthandler

        self.timer.cancel()
        faulthandler.cancel_dump_traceback_later()


class Throttle:
    """At most one log line per ``period_s`` and key, judged before rclpy is called. rclpy's
    own ``throttle_duration_sec`` is judged only after every enabled call has built its
    caller's id (``inspect.getframeinfo``), a fraction of a millisecond throttled or not:
    on a per-message path (a refused command, a rejected sample) that took most of a core
    from a node under a flood of bad messages."""

    def __init__(self, period_s: float = 1.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.period_s = float(period_s)
        self.clock = clock
        self._last: dict[str, float] = {}

    def __call__(self, key: str = "") -> bool:
        """True (log now) at the first call of ``key`` and once ``period_s`` has passed since the last True."""
        now = self.clock()
        if now - self._last.get(key, -math.inf) < self.period_s:
            return False
        self._last[key] = now
        return True


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class CommandGuard:
    """The ROS side of the command path's safety in a node that moves the rig (the sim
    node, the CAN bridge): commands taken whole by their stamp's age
    (:class:`hydraulics_hil.commands.CommandGate`), the arm and reset topics, the check of
    who publishes on the command and arm topics (only ``controller``, a fully qualified
    node name, may), and a /diagnostics report at once on every change of the arm state
    (``report()``).

    Args:
        node: the node; table: the signal table (its ``command``, ``arm``, ``reset`` topics).
        gate, arming: the node's :class:`CommandGate` and :class:`Arming`.
        controller: the only node allowed to command and arm (``/hydraulics_controller``).
        report: called after every arm-state change (the node publishes its diagnostics).
        clock: the gate's clock [s] (monotonic wall clock; a lockstep sim's: its time).
        refusal: the node's own reason not to arm now, or None (the bridge: the rig's state).
        on_reset: called on every reset request.
        fresh_to_arm: arming needs a current valid command (not in lockstep, where the
            first command answers the first sample, which waits for the arming).
    """

    def __init__(self, node: Node, table, gate, arming, controller: str, report: Callable[[], None],
                 clock: Callable[[], float], fresh_to_arm: bool = True,
                 refusal: Callable[[], str | None] | None = None, on_reset: Callable[[], None] | None = None) -> None:
        from std_msgs.msg import Empty, String

        self.node, self.gate, self.arming = node, gate, arming
        self.controller = controller
        self.report = report
        self.clock = clock
        self.fresh_to_arm = fresh_to_arm   # (lockstep: the first command answers the first sample)
        self.node_refusal = refusal        # the node's own reasons not to arm (the bridge: the rig's state)
        self.on_reset_hook = on_reset      # called on every reset request (the bridge passes it to the rig)
        self.topics = (table.topics["command"], table.topics["arm"])
        self.intruders: list[str] = []     # other publishers on the command or arm topic, now
        self.matched_publishers = 0        # writers matched to the command subscription (DDS)
        self.subscription = None           # the command subscription (subscribe_commands)
        self.accepted_stamp_ns = 0         # the stamp of the newest command the gate took
        self.seen_since_reset: set[str] = set()   # every other publisher seen since the last reset
        self.intruders_seen: set[str] = set()
        self.requests: dict[str, int] = {}
        node.create_subscription(String, table.topics["arm"], self.on_arm, REQUEST_QOS)
        node.create_subscription(Empty, table.topics["reset"], self.on_reset, REQUEST_QOS)
        node.create_timer(GRAPH_PERIOD_S, self.check_graph)

    def subscribe_commands(self, callback: Callable[[JointState], None], qos: QoSProfile) -> None:
        """The node's command subscription, with DDS's matched event: a second writer on the
        command topic is known the moment it matches (before its first command comes), not
        only at the next look at the graph."""
        from rclpy.event_handler import SubscriptionEventCallbacks

        self.subscription = self.node.create_subscription(
            JointState, self.topics[0], callback, qos,
            event_callbacks=SubscriptionEventCallbacks(matched=self.on_matched))

    def on_matched(self, status) -> None:
        self.matched_publishers = int(status.current_count)
        self.check_graph()
        if int(status.current_count_change) > 0 and self.arming.armed:
            # a new writer while armed is never the controller's (its writer made the commands
            # that armed this node), even if the graph does not show it yet: e.g. a stray that
            # came as the controller's writer went, the graph still listing the old one
            self.fault("unauthorised_publisher")

    def check_writers(self) -> None:
        """DDS's count of writers matched to the command subscription, at each message: the
        executor may take a new writer's first command before its matched event."""
        count = self.subscription.get_publisher_count() if self.subscription is not None else 0
        if count != self.matched_publishers:
            self.matched_publishers = count
            self.check_graph()

    def on_command(self, msg: JointState, lockstep: bool = False) -> str | None:
        """Validate a command message into the gate; returns why it was refused, or None.
        While a writer other than the controller's is on the topic, every command is refused
        (``unauthorised_publisher``): no message says which writer sent it."""
        self.check_writers()
        if self.intruders:
            return self.gate.refuse("unauthorised_publisher")
        stamp = stamp_ns(msg)
        if lockstep:
            reason = self.gate.update(msg.name, msg.position, self.clock())
        elif stamp == 0:
            return self.gate.refuse("unstamped")
        else:
            age = (self.node.get_clock().now().nanoseconds - stamp) * 1e-9
            reason = self.gate.update(msg.name, msg.position, self.clock(), age)
        if reason is None:
            self.accepted_stamp_ns = stamp
        return reason

    def refusal(self) -> str | None:
        """Why the node may not arm now (None: it may)."""
        if self.intruders:
            return "unauthorised_publisher"
        if self.fresh_to_arm and self.gate.is_stale(self.clock()):
            return "no_valid_command"
        return self.node_refusal() if self.node_refusal is not None else None

    def on_arm(self, msg) -> None:
        from hydraulics_hil.commands import ARM, DISARM

        request = str(msg.data)
        self.requests[request] = self.requests.get(request, 0) + 1
        before = self.arming.transitions
        if request == ARM:
            self.check_graph()   # who publishes, now: not as of the last check
            self.arming.request_arm(self.refusal())
        elif request == DISARM:
            self.arming.disarm()
        else:
            self.arming.refused["unknown_request"] += 1
        if self.arming.transitions != before:
            self.report()

    def on_reset(self, _msg) -> None:
        if self.on_reset_hook is not None:
            self.on_reset_hook()
        if self.arming.reset():
            self.seen_since_reset = set(self.intruders)
            self.node.get_logger().info("latched fault reset: disarmed, waiting for an arm request")
            self.report()

    def check_graph(self) -> None:
        from hydraulics_hil.commands import unauthorised_publishers

        found: list[str] = []
        listed = 0   # writers the graph lists on the command topic
        for topic in self.topics:
            infos = self.node.get_publishers_info_by_topic(topic)
            listed = listed or len(infos)
            found += unauthorised_publishers([(i.node_namespace, i.node_name) for i in infos], self.controller)
        # a writer whose node's name the graph does not know yet (it comes a little after
        # the writer): not allowed to arm meanwhile, and named once it is known
        unresolved = any(UNKNOWN_NODE in name for name in found)
        found = [name for name in found if UNKNOWN_NODE not in name]
        if unresolved and not found:
            found = ["(a writer of a node not known yet)"]
        if self.matched_publishers > listed and not found:
            # matched by DDS, not in the graph yet: a writer whose node is not known by name
            found = [f"({self.matched_publishers} writers matched on {self.topics[0]}, {listed} listed)"]
        self.intruders = sorted(set(found))
        if self.intruders:
            self.seen_since_reset |= {name for name in self.intruders if name.startswith("/")}
            new = set(self.intruders) - self.intruders_seen
            self.intruders_seen |= new
            if new:
                self.node.get_logger().error(f"not the configured controller {self.controller}, but also "
                                             f"publishing on {' / '.join(self.topics)}: {', '.join(sorted(new))}")
            if self.arming.armed:   # whose commands are these? (disarmed: arming is refused meanwhile)
                self.fault("unauthorised_publisher")

    def fault(self, reason: str) -> bool:
        """Latch a fault (and report it at once); True if it was not latched already."""
        if self.arming.fault(reason):
            self.node.get_logger().error(f"safety fault: {reason}; safe state latched until a reset "
                                         f"(publish std_msgs/Empty on the reset topic)")
            self.report()
            return True
        return False

    def summary(self) -> dict[str, object]:
        return {**self.arming.summary(), "authorised_controller": self.controller,
                "other_publishers": ",".join(self.intruders) or "-",
                "other_publishers_since_reset": ",".join(sorted(self.seen_since_reset)) or "-",
                "accepted_command_stamp_ns": self.accepted_stamp_ns,
                **{f"requests_{k}": v for k, v in sorted(self.requests.items())}}
