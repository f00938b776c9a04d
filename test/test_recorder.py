"""Recorder node: a lockstep closed loop recorded to MCAP, read back with rosbags
and rclpy's deserializer; an existing bag is never overwritten."""
from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from hydraulics_hil.bag import BagError, BagWriter, bag_parts, read_raw
from hydraulics_hil.loopstats import sample_indices
from hydraulics_hil.ros import SIGNAL_QOS

from nodes import NodeProcess, spin_until


@pytest.mark.slow
def test_recorded_loop_reads_back_complete(tmp_path):
    bag = tmp_path / "loop"
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("recorder_test", context=context)
    last = []
    node.create_subscription(JointState, "/hydraulics/sensors",
                             lambda m: last.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9), SIGNAL_QOS)
    try:
        with NodeProcess("recorder", params={"output": str(bag)}) as recorder:
            # the recorder subscribes to a topic once it sees it; the sim's first sample waits
            # for 3 matched sensor readers (controller, recorder, this test), the controller's
            # first command for 2 (sim, recorder): CI runs without them began the bag at step 41
            with NodeProcess("sim_node", params={"lockstep": True, "lockstep_subscribers": 3}):
                with NodeProcess("controller_node", params_file="config/controller.yaml",
                                 params={"scenario": "scenario_pressure.yaml", "lockstep": True,
                                         "lockstep_subscribers": 2}):
                    assert spin_until(node, lambda: last and last[-1] > 2.0, timeout=90.0), recorder.output
            spin_until(node, lambda: False, timeout=1.0)
        assert recorder.process.returncode == 0, recorder.output
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    stamps = {}
    commands = 0
    for topic, msgtype, _t, raw in read_raw(bag):
        if topic == "/hydraulics/sensors":
            msg = deserialize_message(raw, JointState)
            stamps[round((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9) * 1000)] = msg
        elif topic == "/hydraulics/command":
            commands += 1
    steps = np.array(sorted(stamps))
    # every lockstep sample from 0 up to the last one made it into the bag
    assert steps[-1] >= 2000 and np.array_equal(steps, np.arange(steps[-1] + 1))
    assert commands >= steps[-1]
    assert "pump_pressure" in stamps[steps[-1]].name
    with BagWriter(tmp_path / "other") as writer:
        writer.add_topic("/x", "sensor_msgs/msg/JointState")
    # CSV export: one row per sample, SI units in the header, commands joined; and back
    from hydraulics_hil.csvio import bag_to_table, read_csv, write_csv
    columns = bag_to_table(bag)
    assert columns["time"].size == steps.size
    assert np.allclose(np.diff(columns["time"]), 1e-3)
    assert np.array_equal(columns["pump_pressure"], [stamps[k].position[list(stamps[k].name).index("pump_pressure")]
                                                     for k in steps])
    assert np.nanmax(columns["enable"]) == 1.0
    write_csv(columns, tmp_path / "loop.csv")
    again = read_csv(tmp_path / "loop.csv")
    assert set(again) == set(columns) and all(np.array_equal(again[k], columns[k], equal_nan=True) for k in columns)
    assert open(tmp_path / "loop.csv").readline().startswith("time [s],pump_pressure [Pa]")
    # replay through the sim: the recorded commands reproduce the recorded (lockstep) run exactly
    from hydraulics_hil.paths import load_yaml
    from hydraulics_sim.replay import replay
    bench = load_yaml("ep_bench/bench.yaml")
    simulated = replay(columns, bench)
    for name in ("pump_pressure", "swash_angle", "pump_flow"):
        assert np.array_equal(simulated[name], columns[name]), name
    assert np.array_equal(replay(columns, bench)["pump_pressure"], simulated["pump_pressure"])
    other = replay(columns, bench, effects=["entrained_air"])
    assert not np.array_equal(other["pump_pressure"], columns["pump_pressure"])
    broken = dict(columns)
    broken["valve_voltage"] = columns["valve_voltage"].copy()
    broken["valve_voltage"][5] = np.nan
    with pytest.raises(ValueError, match="NaN commands"):
        replay(broken, bench)
    # play it back at a quarter of the (lockstep, faster than real time) recording's speed:
    # the same messages, in four times the recorded span
    played = []
    recorded = [deserialize_message(raw, JointState) for _t, _m, _ts, raw in read_raw(bag, ["/hydraulics/sensors"])]
    stamps_ns = [t for _t, _m, t, _raw in read_raw(bag, ["/hydraulics/sensors"])]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("player_test", context=context)
    node.create_subscription(JointState, "/replayed/sensors", lambda m: played.append(m), SIGNAL_QOS)
    try:
        with NodeProcess("player", params={"bag": str(bag), "rate": 0.25, "wait_for_subscriber_s": 20.0,
                                           "remap": '["/hydraulics/sensors:=/hydraulics/replayed/sensors"]'
                                           .replace("/hydraulics/replayed", "/replayed")}) as player:
            spin_until(node, lambda: len(played) > 0, timeout=30.0)
            start = __import__("time").monotonic()
            spin_until(node, lambda: len(played) >= len(recorded), timeout=60.0)
            wall = __import__("time").monotonic() - start
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert len(played) == len(recorded), player.output
    assert all(list(a.position) == list(b.position) for a, b in zip(played, recorded))
    span = (stamps_ns[-1] - stamps_ns[0]) * 1e-9
    assert wall == pytest.approx(span / 0.25, rel=0.25)
    # as fast as possible, with /clock from the bag's time for sim-time consumers
    from rosgraph_msgs.msg import Clock

    from hydraulics_hil.recorder_node import message_stamp_ns
    fast, clock = [], []
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("player_fast_test", context=context)
    # raw messages on the EventsExecutor, decoded afterwards: decoding each on arrival, this
    # process kept 721 of 2059 in a ci run on a slow VM (its 500-message history overwritten)
    node.create_subscription(JointState, "/hydraulics/sensors", fast.append, SIGNAL_QOS, raw=True)
    node.create_subscription(Clock, "/clock", clock.append, SIGNAL_QOS, raw=True)
    try:
        with NodeProcess("player", params={"bag": str(bag), "fast": True, "wait_for_subscriber_s": 20.0}) as player:
            spin_until(node, lambda: len(fast) > 0, timeout=30.0, events=True)
            start = __import__("time").monotonic()
            # done when the player's /clock reaches the bag's end (messages lost to a stall of this
            # process never arrive, so waiting for all of them would time out instead)
            spin_until(node, lambda: clock and message_stamp_ns(clock[-1]) >= stamps_ns[-1], timeout=60.0,
                       events=True)
            fast_wall = __import__("time").monotonic() - start
            spin_until(node, lambda: len(fast) >= len(recorded), timeout=1.0, events=True)
            # it leaves by itself after the end (linger_s, 1 s), with status 0: it used to stay
            assert player.process.wait(timeout=30) == 0, player.output
            assert "done: exiting" in player.output, player.output
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    fast = [deserialize_message(raw, JointState) for raw in fast]
    clock = [message_stamp_ns(raw) for raw in clock]
    # what arrives is the recording, in order (a stamp-ordered subsequence of it). All of it
    # arrives unless this process stalls for longer than its 500-message history: a stall of
    # 100-170 ms at ~8,000 messages/s overflows it (seen: 1642 of 2019), so only most is asserted
    by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): list(m.position) for m in recorded}
    keys = [(m.header.stamp.sec, m.header.stamp.nanosec) for m in fast]
    assert keys == sorted(keys)   # (a lockstep sim repeats a sample while it waits: stamps may repeat)
    assert all(by_stamp[k] == list(m.position) for k, m in zip(keys, fast))
    assert len(fast) >= 0.5 * len(recorded)
    # the player's /clock reaches the bag's end, in order as received but for a few: in two
    # fresh-clone runs of .ci/run (one idle, one beside two busy processes) the list this
    # reader got was not sorted and its last element was 125-150 ms short of the end (not
    # reproduced in 3 runs since, each ~4,070 clocks in order); the player publishes them in
    # order and repeats the end for linger_s
    assert max(clock) >= stamps_ns[-1]
    assert int(np.sum(np.diff(clock) < 0)) <= max(1, len(clock) // 100), "the /clock arrived out of order"
    assert fast_wall < 0.5 * span / 0.25   # far faster than the quarter-speed run
    # a truncated bag: a clear error that names the file, no traceback
    broken = tmp_path / "broken"
    broken.mkdir()
    for item in bag_parts(bag)[0].iterdir():   # the first part of the split recording
        data = item.read_bytes()
        (broken / item.name).write_bytes(data[: len(data) // 2] if item.suffix == ".mcap" else data)
    bad = NodeProcess("player", params={"bag": str(broken)})
    assert bad.process.wait(timeout=30) == 2
    bad.stop()
    assert "cannot read bag" in bad.output and str(broken) in bad.output and "Traceback" not in bad.output
    # asked to, it plays what is readable of the damaged bag and says what it skipped
    skipped = []
    kept = list(read_raw(broken, partial=True, skipped=skipped))
    assert len(skipped) == 1 and skipped[0][0] == str(broken) and skipped[0][1] == len(kept)
    with pytest.raises(BagError, match="refusing to overwrite"):
        BagWriter(bag)
    with pytest.raises(BagError, match="cannot read bag"):
        list(read_raw(tmp_path / "no_such_bag"))


def test_split_recording_and_sigkill_durability(tmp_path):
    """The recorder splits into complete parts (1 s here); after SIGKILL every part but
    the one being written reads back, so only that part is lost. Reading the killed
    recording without ``partial`` names the damaged part; with it, the readable parts come
    back, and the sim's samples in them run on without a hole across the part boundaries."""
    import signal

    bag = tmp_path / "split"
    recorder = NodeProcess("recorder", params={"output": str(bag), "split_duration_s": 1.0})
    recorder.wait_for("recording ")
    with NodeProcess("sim_node", params={"command_timeout_s": 5.0}):
        # three parts closed (each a complete bag with its metadata) and the next one being
        # written: observed events (killed between closing a part and opening the next, a
        # loaded run saw three parts and no fourth)
        def written() -> tuple[int, int]:
            parts = list(bag.glob("part_*"))
            complete = sum((p / "metadata.yaml").exists() for p in parts)
            return complete, len(parts) - complete

        deadline = time.monotonic() + 120.0
        while (not (written()[0] >= 3 and written()[1] >= 1)
               and time.monotonic() < deadline and recorder.alive()):
            time.sleep(0.05)
        recorder.process.send_signal(signal.SIGKILL)
        recorder.process.wait(timeout=10)
        recorder.stop()
    parts = sorted(p.name for p in bag.iterdir())
    assert len(parts) >= 4, parts   # three complete ones and the one being written
    with pytest.raises(BagError, match=r"cannot read bag .*part_\d{4}"):
        list(read_raw(bag))
    skipped = []
    readable = list(read_raw(bag, ["/hydraulics/sensors"], partial=True, skipped=skipped))
    assert len(skipped) == 1 and skipped[0][0].endswith(parts[-1])   # only the part being written is lost
    received = [t for _topic, _m, t, _raw in readable]
    assert received == sorted(received) and len(received) > 100
    # no sample lost across the part boundaries: the sim's 1 ms sample stamps run on without a hole
    steps = sample_indices([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                            for m in (deserialize_message(raw, JointState) for _t, _m, _ts, raw in readable)])
    assert np.array_equal(np.diff(steps), np.ones(len(steps) - 1)), "a sample is missing between parts"


def test_split_by_size_gives_complete_parts_in_order(tmp_path):
    """Split by payload size (sqlite3 storage here): every part is a complete bag of at
    most the limit plus one message, and reading the set gives every message in order."""
    from hydraulics_hil.bag import SplitBagWriter

    payload = bytes(1000)
    with SplitBagWriter(tmp_path / "sized", storage="sqlite3", max_bytes=10_000) as writer:
        writer.add_topic("/x", "std_msgs/msg/ByteMultiArray")
        for k in range(95):
            writer.write("/x", 1_000_000 * k, payload)
    parts = bag_parts(tmp_path / "sized")
    assert len(parts) == 10 and all((p / "metadata.yaml").exists() for p in parts)
    stamps = [t for _topic, _type, t, _raw in read_raw(tmp_path / "sized")]
    assert stamps == [1_000_000 * k for k in range(95)]


def test_a_stop_request_takes_what_is_still_queued(tmp_path):
    """SIGINT right after a burst of 450 commands (less than the depth of 500 the
    publisher keeps for a reliable reader): every one is in the bag, the recorder first
    takes its queue (a ci run: 348 commands short at the end of ten minutes). And the
    stamp the drain compares is read right from the CDR bytes of each recorded type."""
    import time

    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from hydraulics_hil.recorder_node import message_stamp_ns

    for msg in (JointState(), DiagnosticArray(), Clock()):
        stamp = msg.clock if isinstance(msg, Clock) else msg.header.stamp
        stamp.sec, stamp.nanosec = 1_797_584_128, 999_999_937
        assert message_stamp_ns(serialize_message(msg)) == 1_797_584_128_999_999_937
    bag = tmp_path / "burst"
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("recorder_burst_test", context=context)
    publisher = node.create_publisher(JointState, "/hydraulics/command", SIGNAL_QOS)
    try:
        with NodeProcess("recorder", params={"output": str(bag)}) as recorder:
            assert spin_until(node, lambda: publisher.get_subscription_count() >= 1, timeout=30.0), recorder.output
            spin_until(node, lambda: False, timeout=0.5)   # the reader's side of the match settles
            start = time.time_ns() - 1_000_000_000
            for k in range(450):
                msg = JointState(name=["valve_voltage"], position=[float(k)])
                msg.header.stamp = Time(sec=(start + k * 1_000_000) // 1_000_000_000,
                                        nanosec=(start + k * 1_000_000) % 1_000_000_000)
                publisher.publish(msg)
            assert recorder.stop() == 0, recorder.output
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    values = [deserialize_message(raw, JointState).position[0] for _t, _m, _ts, raw in read_raw(bag)]
    assert values == [float(k) for k in range(450)]


@pytest.mark.soak
def test_a_minute_at_the_default_rates_loses_nothing(tmp_path):
    """Sim + controller at 1 kHz recorded for a minute with the default 5 s parts (the ten
    minutes of issue 6 are ``./hil bench recorder``'s). Losses are judged against what the
    senders say they sent, so a slow host that makes fewer samples is no failure and one
    lost message is: every sensor sample after the bag's first second is in the bag (the
    sim's 1 ms sample stamps have no hole; the first second, the subscription matching the
    running stream, is reported apart), and every command the controller reports on
    /diagnostics as published between its first and last report in the bag is in it."""
    from hydraulics_app.benchmarks.recorder import run

    seconds = 60.0
    figures = run(seconds, bag=tmp_path / "minute", progress=False)
    assert figures["recorder_exit"] == 0, figures
    assert figures["lost_sensor_samples"] == 0 and figures["sensor_holes"] == 0, figures
    assert figures["commands_published_in_span"] > 0 and figures["lost_command_msgs"] == 0, figures
    # the bag covers the run: the sim's span plus the steps it gave up after stalls (its
    # stamps lag the wall clock by those), less the start-up of the recorder and the stop
    assert figures["span_s"] + 1e-3 * figures["sim_dropped_steps"] >= seconds - 5.0, figures
    assert figures["parts"] >= figures["span_s"] // 5.0, figures   # 5 s parts of the recorder's time


def in_process_recorder(bag):
    """A RecorderNode writing ``bag`` in this process on its own context (so a test can patch
    its bag writer), and a second context for the test's publisher: ``(contexts, recorder,
    executor)``, the executor not spun yet."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from hydraulics_hil.recorder_node import RecorderNode

    contexts = [rclpy.Context(), rclpy.Context()]
    for context in contexts:
        rclpy.init(context=context)
    recorder = RecorderNode(context=contexts[0], parameter_overrides=[Parameter("output", value=str(bag))])
    executor = SingleThreadedExecutor(context=contexts[0])
    executor.add_node(recorder)
    return contexts, recorder, executor


def test_a_disk_stall_loses_no_message(tmp_path, monkeypatch):
    """The bag's disk stalls for 1.5 s (writeback throttling on a loaded host; a ci run
    lost 50 sensor samples in ten minutes) while 1 kHz messages keep coming: every one is
    in the bag. The recorder takes messages off DDS on its executor and writes them from
    a writer thread, so a stall of the disk does not hold the DDS reader's queue, which
    keeps only a bounded history (0.5 s here before)."""
    import threading
    import time

    from builtin_interfaces.msg import Time
    import hydraulics_hil.bag as bagmodule

    write = bagmodule.BagWriter.write
    stalled = []

    def slow_write(self, topic, timestamp_ns, raw):
        if self.count == 300 and not stalled:
            stalled.append(time.monotonic())
            time.sleep(1.5)
        write(self, topic, timestamp_ns, raw)

    monkeypatch.setattr(bagmodule.BagWriter, "write", slow_write)
    bag = tmp_path / "stall"
    contexts, recorder, executor = in_process_recorder(bag)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinning = threading.Thread(target=spin, daemon=True)
    spinning.start()
    node = rclpy.create_node("recorder_stall_test", context=contexts[1])
    publisher = node.create_publisher(JointState, "/hydraulics/sensors", SIGNAL_QOS)
    n = 3000
    try:
        assert spin_until(node, lambda: publisher.get_subscription_count() >= 1, timeout=30.0)
        spin_until(node, lambda: False, timeout=0.5)
        start, t0 = time.monotonic(), time.time_ns()
        for k in range(n):
            msg = JointState(name=["pump_pressure"], position=[float(k)])
            msg.header.stamp = Time(sec=(t0 + k * 1_000_000) // 1_000_000_000,
                                    nanosec=(t0 + k * 1_000_000) % 1_000_000_000)
            publisher.publish(msg)
            time.sleep(max(0.0, start + (k + 1) * 1e-3 - time.monotonic()))
        time.sleep(0.5)
        stop.set()
        spinning.join(timeout=5.0)
        recorder.drain_after_stop(executor, lambda: False)
    finally:
        recorder.destroy_node()
        node.destroy_node()
        for context in contexts:
            rclpy.shutdown(context=context)
    assert stalled, "the disk stall was not injected"
    values = [deserialize_message(raw, JointState).position[0]
              for _t, _m, _ts, raw in read_raw(bag, ["/hydraulics/sensors"])]
    assert values == [float(k) for k in range(n)], f"{n - len(values)} of {n} lost"


@pytest.mark.slow
def test_a_frozen_recorder_process_loses_no_sample(tmp_path, ros_node):
    """The host freezes the recorder process for 1.5 s (SIGSTOP: its DDS threads too) while
    the real-time sim node publishes at 1 kHz: after it goes on, the sim's writer sends it
    what it missed from its history on the next heartbeat (Fast DDS: within 3 s), so the
    sim's 1 ms sample stamps run on without a hole. With a writer history of 500 (0.5 s at
    1 kHz) a freeze of 1.5 s lost ~500 samples. The test follows the sim's own stamps (its
    sample time), not the wall clock: the freeze falls 2 s of samples into the recording,
    and the recording runs on for 4 s of samples after it."""
    import signal

    latest: list[int] = [0]   # the newest sample stamp this process has seen [ns]

    def on_sample(raw: bytes) -> None:
        msg = deserialize_message(raw, JointState)
        latest[0] = max(latest[0], msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)

    ros_node.create_subscription(JointState, "/hydraulics/sensors", on_sample, SIGNAL_QOS, raw=True)
    bag = tmp_path / "frozen"
    with NodeProcess("recorder", params={"output": str(bag)}) as recorder:
        recorder.wait_for("recording ")
        with NodeProcess("sim_node", params={"command_timeout_s": 30.0}):
            assert spin_until(ros_node, lambda: latest[0] > 0, timeout=120.0, events=True), "no sample"
            first = latest[0]
            assert spin_until(ros_node, lambda: latest[0] >= first + 2_000_000_000, timeout=120.0, events=True)
            frozen_at = latest[0]
            recorder.process.send_signal(signal.SIGSTOP)
            spin_until(ros_node, lambda: False, timeout=1.5, events=True)
            recorder.process.send_signal(signal.SIGCONT)
            thawed_at = latest[0]
            assert spin_until(ros_node, lambda: latest[0] >= thawed_at + 4_000_000_000, timeout=120.0, events=True)
            recorder.stop()
        assert recorder.process.returncode == 0, recorder.output
    stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                       for m in (deserialize_message(raw, JointState)
                                 for _t, _m, _ts, raw in read_raw(bag, ["/hydraulics/sensors"]))])
    # the freeze lies inside the recording, by the sim's stamps
    assert stamps.min() < frozen_at - 1_000_000_000 and stamps.max() > thawed_at + 2_000_000_000, \
        (stamps.min(), frozen_at, thawed_at, stamps.max())
    steps = sample_indices(stamps)
    assert np.array_equal(np.unique(steps), np.arange(steps[0], steps[-1] + 1)), \
        f"{steps[-1] - steps[0] + 1 - np.unique(steps).size} samples missing"


def test_a_failing_disk_stops_the_recorder_and_says_why(tmp_path, monkeypatch):
    """The disk fills up after 200 messages: the recorder stops itself (its context shut
    down, so run_node leaves its loop and exits 1) and names the bag and the error; the
    messages written before are in the bag."""
    import errno
    import time

    import hydraulics_hil.bag as bagmodule

    write = bagmodule.BagWriter.write

    def full_disk(self, topic, timestamp_ns, raw):
        if self.count >= 200:
            raise OSError(errno.ENOSPC, "No space left on device")
        write(self, topic, timestamp_ns, raw)

    monkeypatch.setattr(bagmodule.BagWriter, "write", full_disk)
    bag = tmp_path / "full"
    contexts, recorder, executor = in_process_recorder(bag)
    node = rclpy.create_node("recorder_full_disk_test", context=contexts[1])
    publisher = node.create_publisher(JointState, "/hydraulics/sensors", SIGNAL_QOS)
    try:
        deadline = time.monotonic() + 30.0
        k = 0
        while contexts[0].ok() and time.monotonic() < deadline:
            publisher.publish(JointState(name=["pump_pressure"], position=[float(k)]))
            k += 1
            executor.spin_once(timeout_sec=0.001)
        assert not contexts[0].ok(), "the recorder kept running on a full disk"
    finally:
        recorder.destroy_node()
        node.destroy_node()
        for context in contexts:
            context.try_shutdown()
    assert recorder.failure is not None and "No space left on device" in recorder.failure
    assert str(bag) in recorder.failure and "after 200 messages" in recorder.failure
    assert k > 200
    kept = [deserialize_message(raw, JointState).position[0] for _t, _m, _ts, raw in read_raw(bag)]
    assert len(kept) == 200 and kept == [kept[0] + i for i in range(200)]   # (sent before the match: not seen)
