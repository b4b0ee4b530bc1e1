"""The ROS 2 system over real DDS: simulator, driver, recorder and player nodes.

Every test runs on a DDS domain of its own with discovery limited to this host; node
processes are started and stopped by the test, in-process nodes get their own context.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
import rclpy.node
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from rosproc import call, client, fresh_domain, node_env, spin_until, start_node, stop_node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from microwalk_ros.io.bag import read_messages, repair
from microwalk_ros.io.config import load_robot
from microwalk_ros.ros import messages
from microwalk_ros.ros.driver_node import DriverNode
from microwalk_ros.ros.simulator_node import SimulatorNode
from microwalk_ros.studies.conditions import simulate
from microwalk_ros.studies.experiment import Condition, Numerics

pytestmark = pytest.mark.slow  # (pytest -m "not slow": the fast tests alone)

TRIPOD_130 = [x for j in range(6) for x in (30.0, 0.0, 130.0, 0.5, 0.0 if j % 2 == 0 else 0.5)]
RAW_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)


def _published_counts(stderr: str) -> dict:
    """The simulator's count line. Several processes share the stderr, so another's partial
    line may come before it on the same line: look for it anywhere."""
    key = "simulator: published "
    assert key in stderr, f"the simulator did not report what it published; its stderr:\n{stderr}"
    return json.JSONDecoder().raw_decode(stderr, stderr.index(key) + len(key))[0]


def _spin(ex, predicate, timeout):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if predicate():
            return True
        ex.spin_once(timeout_sec=0.02)
    return predicate()


def test_stamps_of_accumulated_simulated_time_never_go_back():
    """Simulated time is a sum of float steps, often a hair below a whole second: its stamp
    must carry the rounded nanoseconds into the seconds (1.9999999999 s is 2 s, not 1 s)."""
    assert (messages.stamp(1.9999999999).sec, messages.stamp(1.9999999999).nanosec) == (2, 0)
    assert (messages.duration(0.9999999996).sec, messages.duration(0.9999999996).nanosec) == (1, 0)
    t, previous = 0.0, -1.0
    for _ in range(150_000):  # 3 s in the 80 mm robot's 20 us steps
        t += 20e-6
        st = messages.stamp(t)
        assert 0 <= st.nanosec < 1_000_000_000
        s = messages.seconds(st)
        assert abs(s - t) <= 1e-9 and s > previous
        previous = s


def test_bag_times_replay_to_the_nanosecond():
    """A log time since the epoch keeps its last nanosecond on the player's /clock (a float of
    seconds would round it to about 0.2 us)."""
    t_ns = 1_765_000_000_123_456_789
    st = messages.stamp_ns(t_ns)
    assert (st.sec, st.nanosec) == (1_765_000_000, 123_456_789)
    assert (messages.stamp_ns(2_000_000_000).sec, messages.stamp_ns(2_000_000_000).nanosec) == (2, 0)
    assert messages.stamp(t_ns * 1e-9).nanosec != 123_456_789  # what the float path gave


def test_a_report_line_is_one_write_so_processes_sharing_stderr_do_not_split_it(monkeypatch):
    """The nodes bringup starts share one stderr; a line written in two parts let another
    process's line land inside it. With ``PYTHONUNBUFFERED`` (set on this machine) stderr
    writes through, and ``print`` makes two writes, the text and the newline; ``report``
    must make one, buffered or not."""
    import io

    from microwalk_ros.ros.runtime import report

    class Raw(io.RawIOBase):
        def __init__(self):
            self.chunks = []

        def writable(self):
            return True

        def write(self, b):
            self.chunks.append(bytes(b))
            return len(b)

    def unbuffered(raw):  # as Python opens stderr under PYTHONUNBUFFERED or -u
        return io.TextIOWrapper(raw, encoding="utf-8", write_through=True)

    def line_buffered(raw):  # as it opens it otherwise
        return io.TextIOWrapper(io.BufferedWriter(raw), encoding="utf-8", line_buffering=True)

    line = "simulator: published " + json.dumps({f"/microwalk/feet/leg{j}/twist": 10**6 for j in range(6)})
    printed = Raw()
    print(line, file=unbuffered(printed), flush=True)
    assert len(printed.chunks) == 2  # how the simulator's count line was written before
    for wrap in (unbuffered, line_buffered):
        reported = Raw()
        monkeypatch.setattr(sys, "stderr", wrap(reported))
        report(line)
        assert reported.chunks == [(line + "\n").encode()], wrap.__name__


def test_a_failure_found_while_stopping_is_the_exit_code():
    """The recorder finds loss only when it stops (its counts against the simulator's): a node's
    ``exit_code`` set in ``stop()`` must be what the process exits with."""
    script = (
        "import rclpy, rclpy.node\n"
        "from microwalk_ros.ros.runtime import ros_main\n"
        "class Stopper(rclpy.node.Node):\n"
        "    def __init__(self):\n"
        "        super().__init__('stopper')\n"
        "        self.create_timer(0.2, lambda: rclpy.try_shutdown())\n"
        "    def stop(self):\n"
        "        self.exit_code = 3\n"
        "raise SystemExit(ros_main(Stopper, ['stopper']))\n"
    )
    r = subprocess.run([sys.executable, "-c", script], env=node_env(fresh_domain()), capture_output=True, timeout=60)
    assert r.returncode == 3, r.stderr


def test_driven_simulator_walks_at_the_library_speed(context):
    """Simulator and driver nodes in one executor, as fast as possible: the library's speed."""
    sim = SimulatorNode(context=context, real_time_factor=0.0, publish_rate=200.0, start_paused=True)
    drv = DriverNode(context=context, frequency=130.0, amplitude=30.0)
    ex = SingleThreadedExecutor(context=context)
    for n in (sim, drv):
        ex.add_node(n)
    try:
        sim.start()
        assert _spin(ex, lambda: sim.sim.waveforms[0].amplitude_v == 30.0, 30), "driver command never arrived"
        sim.pause(False)
        assert _spin(ex, lambda: sim.sim.t > 4.0, 120)
        sim.pause(True)
        node_speed = sim.sim.path[3] / sim.sim.t * 1e3
    finally:
        sim.stop()
        for n in (sim, drv):
            n.destroy_node()
    lib, _ = simulate(load_robot("proto_80mm"), Condition(130, 30), Numerics(duration_s=4.0, transient_s=0.0))
    assert node_speed == pytest.approx(lib.forward_velocity_mm_s, rel=0.05)


def test_bad_commands_are_rejected_while_the_simulation_goes_on(context):
    sim = SimulatorNode(context=context, real_time_factor=0.0, publish_rate=200.0)
    probe = rclpy.create_node("probe", context=context)
    square = probe.create_publisher(Float64MultiArray, "/microwalk/drive/square", 10)
    volt = probe.create_publisher(JointState, "/microwalk/drive/voltage", 10)
    seg = probe.create_publisher(JointTrajectory, "/microwalk/drive/segments", 10)
    ex = SingleThreadedExecutor(context=context)
    for n in (sim, probe):
        ex.add_node(n)
    try:
        sim.start()
        assert _spin(
            ex,
            lambda: (
                sim.count_subscribers("/microwalk/drive/square") >= 1
                and probe.count_subscribers("/microwalk/drive/square") >= 1
            ),
            20,
        )
        square.publish(Float64MultiArray(data=TRIPOD_130))
        assert _spin(ex, lambda: sim.sim.waveforms[0].amplitude_v == 30.0, 20)
        bad = []
        nan = list(TRIPOD_130)
        nan[0] = float("nan")
        bad.append((square, Float64MultiArray(data=nan), "finite"))
        bad.append((square, Float64MultiArray(data=TRIPOD_130[:-1]), "5 values"))
        neg = list(TRIPOD_130)
        neg[2] = -5.0
        bad.append((square, Float64MultiArray(data=neg), "frequency_hz must be > 0"))
        fast = list(TRIPOD_130)
        fast[2] = 1e6
        bad.append((square, Float64MultiArray(data=fast), "cannot be resolved"))
        bad.append((volt, JointState(name=["leg9"], position=[10.0]), "unknown leg"))
        bad.append((volt, JointState(name=["leg1"], position=[5000.0]), "|voltage|"))
        bad.append((volt, JointState(name=["leg1", "leg2"], position=[1.0]), "positions for 2 names"))
        stale = JointTrajectory(joint_names=["leg1"], points=[JointTrajectoryPoint(positions=[10.0])])
        stale.header.stamp.sec = 0
        stale.header.stamp.nanosec = 1000  # long past once the simulation has run a while
        future = JointTrajectory(joint_names=["leg1"], points=[JointTrajectoryPoint(positions=[10.0])])
        future.header.stamp.sec = 10_000
        assert _spin(ex, lambda: sim.sim.t > 0.5, 30)
        bad.append((seg, stale, "stale timestamp"))
        bad.append((seg, future, "ahead of"))
        for i, (pub, msg, reason) in enumerate(bad):
            t_before = sim.sim.t
            pub.publish(msg)
            assert _spin(ex, lambda i=i: sim.rejected_commands == i + 1, 10), reason
            assert reason in sim.last_rejection
            assert _spin(ex, lambda t=t_before: sim.sim.t > t + 0.05, 10)  # still stepping
            assert sim.sim.waveforms[0].amplitude_v == 30.0  # the last valid command holds
    finally:
        sim.stop()
        sim.destroy_node()
        probe.destroy_node()


def test_segments_give_exact_edges(context):
    """Look-ahead segments switch the voltage at their timestamps, not at message arrival."""
    sim = SimulatorNode(context=context, real_time_factor=0.0, publish_rate=100.0, start_paused=True)
    probe = rclpy.create_node("probe", context=context)
    seg = probe.create_publisher(JointTrajectory, "/microwalk/drive/segments", 10)
    ex = SingleThreadedExecutor(context=context)
    for n in (sim, probe):
        ex.add_node(n)
    try:
        sim.start()
        assert _spin(ex, lambda: probe.count_subscribers("/microwalk/drive/segments") >= 1, 20)
        msg = JointTrajectory(joint_names=["leg1", "leg2"])
        for k, (dt, v) in enumerate(((0.0123457, 20.0), (0.0200001, -20.0))):
            p = JointTrajectoryPoint(positions=[v, -v])
            p.time_from_start.nanosec = int(dt * 1e9)
            msg.points.append(p)
            del k
        seg.publish(msg)
        assert _spin(ex, lambda: sim.rejected_commands > 0 or sim.tables is not None, 10)
        assert sim.rejected_commands == 0, sim.last_rejection
        tr = sim.sim.step(int(0.03 / sim.sim.dt), 1)
        leg1 = tr.voltage[:, 0]
        first_on = tr.t[leg1 == 20.0][0]
        assert first_on - 0.0123457 < sim.sim.dt + 1e-12 and first_on >= 0.0123457
    finally:
        sim.stop()
        sim.destroy_node()
        probe.destroy_node()


def test_runtime_parameters_validated_as_a_whole(context, tmp_path):
    sim = SimulatorNode(context=context, real_time_factor=0.0)
    lab = tmp_path / "lab.yaml"
    lab.write_text("format: microwalk-surfaces/1\nsurfaces:\n  rubber: {cof: 0.9, cor: 0.3, source: measured}\n")
    try:
        from rclpy.parameter import Parameter

        res = sim.set_parameters([Parameter("robot", value="no_such_robot")])
        assert not res[0].successful and "unknown robot" in res[0].reason
        res = sim.set_parameters([Parameter("dofs", value="7dof")])
        assert not res[0].successful and "dofs" in res[0].reason
        res = sim.set_parameters([Parameter("payload_ratio", value=0.5)])
        assert not res[0].successful
        res = sim.set_parameters([Parameter("surface", value="metal")])
        assert res[0].successful
        res = sim.set_parameters([Parameter("surface", value=f"{lab}:rubber")])  # a surfaces file of one's own
        assert res[0].successful
        lab.write_text(lab.read_text().replace("cor: 0.3", "cor: 1.3"))  # edited: read again when set again
        stat = lab.stat()
        os.utime(lab, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
        res = sim.set_parameters([Parameter("surface", value=f"{lab}:rubber")])
        assert not res[0].successful and "surfaces.rubber: surface 'rubber': coefficient_of_rest" in res[0].reason
        res = sim.set_parameters([Parameter("thread_priority", value=10)])  # read at start only
        assert not res[0].successful and "read-only" in res[0].reason
    finally:
        sim.destroy_node()


def test_invalid_config_at_startup_exits_nonzero_naming_the_field():
    domain = fresh_domain()
    proc = start_node("simulator_node", domain, {"robot": "no_such_robot"})
    code, _, err = stop_node(proc, sig=None, timeout=60)
    assert code == 2 and "unknown robot 'no_such_robot'" in err


def _run_and_count():
    """The simulator in its own process, counted from this one for 12 s after start-up."""
    domain = fresh_domain()
    sim = start_node("simulator_node", domain)
    counts: dict[str, int] = {}
    diags = []
    rates = {
        "/microwalk/odom": 1000.0,
        "/microwalk/feet/state": 1000.0,
        "/clock": 250.0,
        "/microwalk/pose": 100.0,
        "/microwalk/feet/leg1/twist": 100.0,
        "/microwalk/markers": 30.0,
    }
    try:
        with client(domain) as (node, ctx):
            for name in rates:
                counts[name] = 0
                cls = messages.message_class(dict((t.name, t.type_name) for t in messages.simulator_topics(6))[name])
                qos = (
                    QoSProfile(depth=10000, reliability=ReliabilityPolicy.BEST_EFFORT) if name == "/clock" else RAW_QOS
                )

                def cb(data, name=name):
                    counts[name] += 1

                node.create_subscription(cls, name, cb, qos, raw=True)

            def on_diag(msg):
                diags.append((time.monotonic(), {kv.key: kv.value for kv in msg.status[0].values}))

            node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
            assert spin_until(node, ctx, lambda: counts["/microwalk/odom"] > 0, 90), "simulator never published"
            names = dict(node.get_topic_names_and_types())
            for t in ("/microwalk/twist", "/microwalk/contacts", "/microwalk/feet/leg6/twist", "/diagnostics"):
                assert t in names, t
            spin_until(node, ctx, lambda: len(diags) >= 2, 10)
            c0 = dict(counts)
            t0 = time.monotonic()
            spin_until(node, ctx, lambda: False, 12.0)
            wall = time.monotonic() - t0
    finally:
        stop_node(sim)
    steady = [(w, d) for w, d in diags if w >= t0]  # reports from the measured window, after start-up
    return rates, counts, c0, wall, steady


def test_topics_rates_and_real_time(figure):
    """Separate processes: the documented topics at their rates, ticks and time locked to the wall clock."""
    rates, counts, c0, wall, steady = _run_and_count()
    for name, rate in rates.items():
        measured = (counts[name] - c0[name]) / wall
        figure(f"{name} rate (Hz)", measured)
        assert measured == pytest.approx(rate, rel=0.08), name
    (w0, first), (w1, last) = steady[0], steady[-1]
    ticks = int(last["ticks"]) - int(first["ticks"])
    sim_span = float(last["sim_time_s"]) - float(first["sim_time_s"])
    expected = sim_span * 1000.0
    figure("ticks that happened, share", ticks / expected)
    figure("ticks that overran their period, share", (int(last["overruns"]) - int(first["overruns"])) / max(ticks, 1))
    figure("real-time factor", sim_span / (w1 - w0))
    assert ticks >= 0.99 * expected
    assert sim_span / (w1 - w0) == pytest.approx(1.0, abs=0.01)


@pytest.mark.xfail(
    reason="measured on this 2-core VM with the tick thread under SCHED_FIFO (python bench/realtime.py, "
    "with the recorder): 0.02-4.5 % of the ticks end more than 1 ms behind the wall clock, the worst by "
    "1.5-26 ms a minute, caught up within tens of ticks, none lost. No node can hold it here: a bare "
    "SCHED_FIFO loop, no ROS, no other thread, 0.4 ms of work a tick (python bench/tick_floor.py) has 0.05-0.55 "
    "% of its ticks more than 1 ms late on the idle machine and 0.56 % beside two busy processes, the worst by "
    "7-12 ms: the VM's CPU is taken away for milliseconds",
    strict=False,
    raises=AssertionError,
)
def test_simulated_time_stays_within_1ms_of_wall_time(figure):
    """At every tick's end, simulated time is within 1 ms of the wall clock (the worst of each report period)."""
    _, _, _, _, steady = _run_and_count()
    figure("worst lag of each report period (ms)", [float(d["worst_lag_ms"]) for _, d in steady])
    if os.geteuid() == 0:  # root may use SCHED_FIFO: the node must have taken its default priority
        assert all(d["tick_thread_priority"] == "50" for _, d in steady)
    assert max(float(d["worst_lead_ms"]) for _, d in steady) < 1.0  # never ahead by more than a tick
    assert max(float(d["worst_lag_ms"]) for _, d in steady) < 1.0


def test_recorder_bag_holds_every_message_and_player_replays_it(tmp_path):
    domain = fresh_domain()
    bag = tmp_path / "bag"
    rec = start_node("recorder_node", domain, {"output": str(bag), "discovery_period": 0.2})
    sim = start_node("simulator_node", domain, {"start_paused": True})
    try:
        with client(domain) as (node, ctx):
            square = node.create_publisher(Float64MultiArray, "/microwalk/drive/square", LATCHED)
            assert spin_until(node, ctx, lambda: node.count_subscribers("/microwalk/drive/square") >= 2, 90)
            square.publish(Float64MultiArray(data=TRIPOD_130))
            time.sleep(1.5)  # the recorder discovers the simulator's topics
            assert spin_until(node, ctx, lambda: node.count_subscribers("/microwalk/odom") >= 1, 30)
            call(node, ctx, SetBool, "/microwalk_simulator/pause", SetBool.Request(data=False))
            spin_until(node, ctx, lambda: False, 5.0)
            call(node, ctx, SetBool, "/microwalk_simulator/pause", SetBool.Request(data=True))
            time.sleep(1.0)
    finally:
        _, _, sim_err = stop_node(sim)
        rc, _, rec_err = stop_node(rec, sig=signal.SIGTERM)  # a clean close on SIGTERM too
    published = _published_counts(sim_err)
    assert rc == 0, rec_err
    assert "no message lost" in rec_err
    recorded: dict[str, int] = {}
    order = []
    first_odom_ns = None
    for topic, _, t, data in read_messages(bag):
        recorded[topic] = recorded.get(topic, 0) + 1
        if topic == "/microwalk/odom":
            order.append(data)
            if first_odom_ns is None:
                first_odom_ns = t  # where the player's time line starts
    assert published["/microwalk/odom"] > 3000
    for topic, n in published.items():
        if n and topic != "/diagnostics":
            assert recorded.get(topic, 0) == n, topic
    # reported while paused too: one may be published as the node stops, and not delivered
    assert recorded["/diagnostics"] >= published["/diagnostics"] - 1
    # the independent reader sees the same bag
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types["/microwalk/odom"] == "nav_msgs/msg/Odometry"
        odom = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages() if c.topic == "/microwalk/odom"]
    xs = [m.pose.pose.position.x for m in odom]
    assert xs[-1] > xs[0]
    stamps = [messages.seconds(m.header.stamp) for m in odom]
    assert min(np.diff(stamps)) > 0, "simulated time went backwards"
    # replay: a subscriber receives the same messages in the same order
    received, clock_ns = [], []
    with client(domain) as (node, ctx):
        node.create_subscription(Odometry, "/microwalk/odom", lambda m: received.append(m), RAW_QOS, raw=True)
        node.create_subscription(
            Clock, "/clock", lambda m: clock_ns.append(m.clock.sec * 1_000_000_000 + m.clock.nanosec), 1000
        )
        player = start_node(
            "player_node",
            domain,
            {
                "bag": str(bag),
                "topics": "['/microwalk/odom']",
                "rate": 4.0,
                "wait_for_subscribers": 1,
                "clock": True,
                "clock_rate": 100.0,
            },
        )
        try:
            spin_until(node, ctx, lambda: len(received) >= len(order) or player.poll() is not None, 120)
            spin_until(node, ctx, lambda: len(received) >= len(order), 5)
        finally:
            _, _, perr = stop_node(player)
    assert received == order, perr
    # /clock runs on the bag's time line in whole 10 ms steps from its first log time, to the nanosecond
    assert len(clock_ns) > 10 and min(np.diff(clock_ns)) > 0
    assert all((c - first_odom_ns) % 10_000_000 == 0 for c in clock_ns)


def test_killed_recorder_bag_is_repaired(tmp_path):
    domain = fresh_domain()
    bag = tmp_path / "killed"
    rec = start_node("recorder_node", domain, {"output": str(bag), "chunk_size": 16384, "discovery_period": 0.2})
    sim = start_node("simulator_node", domain)
    try:
        with client(domain) as (node, ctx):
            assert spin_until(node, ctx, lambda: node.count_publishers("/microwalk/odom") >= 1, 90)
            time.sleep(4.0)
    finally:
        stop_node(rec, sig=signal.SIGKILL)
        stop_node(sim)
    assert not (bag / "metadata.yaml").exists()
    counts = repair(bag)
    assert counts["/microwalk/odom"] > 500
    assert sum(1 for _ in read_messages(bag)) == sum(counts.values())


def test_player_rejects_a_corrupt_bag_quickly(tmp_path):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "bad_0.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 100)
    t0 = time.monotonic()
    proc = start_node("player_node", fresh_domain(), {"bag": str(bad)})
    code, _, err = stop_node(proc, sig=None, timeout=60)
    assert code == 2 and "truncated" in err and "bag repair" in err
    assert time.monotonic() - t0 < 60


@pytest.mark.parametrize(
    "module, params, message",
    [
        ("driver_node", {"mode": "sweep", "sweep_values": "[]"}, "sweep_values must be a non-empty list"),
        ("driver_node", {"phases": "[]"}, "phases must hold one value per leg (6)"),
        ("simulator_node", {"effects": "[]", "robot": "nope"}, "unknown robot 'nope'"),
        ("recorder_node", {"topics": "[]"}, "topics must name at least one topic"),
        ("recorder_node", {"output": "{file}/bag"}, "cannot create the bag (Not a directory)"),
        ("player_node", {"bag": "{bag}", "start_offset": 5.0}, "start_offset must be in [0, 0.010] s"),
        ("player_node", {"bag": "{bag}", "topics": "[]", "start_offset": -1.0}, "start_offset must be in [0,"),
        ("simulator_node", {"n_modes": 99}, "Parameter n_modes out of range. Min: 1, Max: 8"),
        ("driver_node", {"frequency": "abc"}, "'frequency' to 'abc' of type 'STRING', expecting type 'DOUBLE'"),
        ("simulator_node", {"params-file": "{file}"}, "Couldn't parse params file"),
        ("recorder_node", {"output": "{file}"}, "is a file; a bag is a directory"),
        ("simulator_node", {"robot": "{tmp}"}, "is a directory, not a YAML file"),
        ("simulator_node", {"effects": "['broken_mod:Cls']"}, "this module is broken"),
        ("driver_node", {"frequency": -5}, "frequency must be > 0, got -5"),  # an integer for a double
        ("simulator_node", {"publish_rate": 2000, "time_step": 0.001}, "above the model's step rate"),
    ],
)
def test_bad_start_up_parameters_are_one_line_exit_2(tmp_path, module, params, message):
    """Every node's start-up parameters are checked: an empty list given as ``:=[]`` (which
    rclpy stores untyped and used to raise ParameterUninitializedException on) reaches the
    node's own checks, an unwritable bag and a start offset past the bag's end are named."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from microwalk_ros.io.bag import BagWriter

    (tmp_path / "file").write_text("")
    (tmp_path / "broken_mod.py").write_text("raise RuntimeError('this module is broken')\n")
    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic("/note", "std_msgs/msg/String")
        for k in range(2):
            bag.write("/note", serialize_message(String(data=str(k))), 1_000_000_000 + k * 10_000_000)
    params = {k: str(v).format(file=tmp_path / "file", bag=tmp_path / "bag", tmp=tmp_path) for k, v in params.items()}
    if "params-file" in params:  # an unreadable --params-file: rcl fails to initialise
        (tmp_path / "file").write_text("microwalk_simulator:\n  ros__parameters:\n    robot: [1, 2\n")
        argv = [
            sys.executable,
            "-m",
            f"microwalk_ros.ros.{module}",
            "--ros-args",
            "--params-file",
            params["params-file"],
        ]
        proc = subprocess.Popen(argv, env=node_env(fresh_domain()), stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    else:
        proc = start_node(module, fresh_domain(), params, cwd=tmp_path)
    code, _, err = stop_node(proc, sig=None, timeout=120)
    lines = [line for line in err.splitlines() if "error:" in line]  # rcl may log its own [ERROR] line first
    assert code == 2 and len(lines) == 1 and message in lines[0] and "Traceback" not in err, err


def test_bringup_runs_the_system_and_reports_the_speed(tmp_path):
    """The README's main command: simulator, driver and recorder; the bag holds everything published."""
    import subprocess
    import sys

    from rosproc import node_env

    bag = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "microwalk_ros.ros.bringup", "--duration", "3", "--out", str(bag)],
        env=node_env(fresh_domain()),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert f"bag: {bag.resolve()}" in r.stdout and "walked" in r.stdout
    speed = float(r.stdout.split("walked ")[1].split()[0])
    assert speed > 0
    published = _published_counts(r.stderr)
    from rclpy.serialization import deserialize_message

    recorded: dict[str, int] = {}
    odom_stamps = []
    for topic, _, _, data in read_messages(bag):
        recorded[topic] = recorded.get(topic, 0) + 1
        if topic == "/microwalk/odom":
            odom_stamps.append(messages.seconds(deserialize_message(data, Odometry).header.stamp))
    assert published["/microwalk/odom"] >= 2500
    assert recorded["/microwalk/odom"] == published["/microwalk/odom"]
    # --duration is how long the robot runs: the stop's pause is not delayed by a discovery
    simulated_s = odom_stamps[-1] - odom_stamps[0]
    assert simulated_s <= 3.0 + 1.0, simulated_s


@pytest.mark.parametrize(
    "options, message",
    [
        (["--robot", "nope"], "unknown robot 'nope'; known: mm_scale, proto_30mm, proto_80mm"),
        (["--surface", "ice"], "unknown surface 'ice'; known: metal, wood"),
        (["--frequency", "-1"], "--frequency must be finite and > 0 Hz, got -1"),
        (["--frequency", "20000"], "--frequency 20000 Hz cannot be resolved with time step 2e-05 s"),
        (["--amplitude", "500"], "--amplitude must be finite and in [0, 200] V, got 500"),
        (["--real-time-factor", "5000"], "--real-time-factor must be finite and in [0, 1000]"),
        (["--duration", "x"], "argument --duration: invalid float value: 'x'"),
    ],
)
def test_bringup_rejects_bad_options_before_any_node_starts(tmp_path, capsys, options, message):
    """A bad option ends in one line and exit 2 before any node starts: no bag is begun (an
    unknown robot used to run the system, record an empty bag and print a NaN speed)."""
    from microwalk_ros.ros import bringup

    bag = tmp_path / "run"
    try:
        code = bringup.main([*options, "--out", str(bag)])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("bringup: error: ") and message in err, err
    assert not bag.exists()


class _ContextGoneInCallback(rclpy.node.Node):
    """A node whose timer callback is running when the context shuts down — what SIGINT or
    SIGTERM does from rclpy's signal thread while the executor is inside a callback."""

    def __init__(self, shut_down: bool = True) -> None:
        super().__init__("microwalk_race")
        self.shut_down = shut_down
        self.create_timer(0.01, self._tick)

    def _tick(self) -> None:
        if self.shut_down:
            self.context.shutdown()
            self.get_topic_names_and_types()  # fails: the context is gone
        else:
            from rclpy._rclpy_pybind11 import RCLError

            raise RCLError("a real rcl failure")


def test_a_shutdown_racing_a_callback_is_a_clean_exit():
    """A node's main exits 0 when the signal lands inside a callback, but an rcl failure
    while the context is alive still surfaces."""
    from rclpy._rclpy_pybind11 import RCLError

    from microwalk_ros.ros.runtime import ros_main

    assert ros_main(_ContextGoneInCallback, ["test"]) == 0
    with pytest.raises(RCLError, match="a real rcl failure"):
        ros_main(_ContextGoneInCallback, ["test"], shut_down=False)


def test_a_recorder_that_records_nothing_fails(tmp_path):
    rec = start_node("recorder_node", fresh_domain(), {"output": str(tmp_path / "empty"), "discovery_period": 0.2})
    time.sleep(4.0)
    code, _, err = stop_node(rec)
    assert code == 1 and "nothing was recorded" in err, err


def test_the_recorder_s_loss_count_is_exact_and_a_lagging_take_is_no_loss():
    """Counts taken while the recorder lags behind the simulator's reports are not loss;
    a topic one publisher numbers is counted from its numbers; a real deficit is loss."""
    from types import SimpleNamespace

    from microwalk_ros.ros.recorder_node import RecorderNode

    def fake(received, snapshots, sequences, publishers):
        r = SimpleNamespace(
            received=received,
            _snapshots=snapshots,
            sequences=sequences,
            publishers_seen=publishers,
            subs=dict.fromkeys(received),
            bag=SimpleNamespace(
                _topics={t: SimpleNamespace(qos=SimpleNamespace(durability="volatile")) for t in received}
            ),
        )
        r._numbered = lambda: RecorderNode._numbered(r)
        return r

    # 1000 a second on /a and /b; each report taken 0.3 s late, so its received counts run
    # 300 ahead of what was published by it; everything arrived in the end
    pubs = [{"/a": 1000 * k, "/b": 1000 * k} for k in range(1, 6)]
    recvs = [{"/a": 1000 * k + 300, "/b": 1000 * k + 300} for k in range(1, 6)]
    lagging = fake({"/a": 5000, "/b": 5000}, list(zip(pubs, recvs, strict=True)), {"/a": [1, 5000]}, {"/a": 1, "/b": 2})
    assert RecorderNode.losses(lagging) == {} and RecorderNode.sequence_losses(lagging) == {}
    # 7 of /a's numbers never arrived; /b (two publishers) stopped arriving after report 2
    recvs = [{"/a": 1000 * k + 300, "/b": min(1000 * k, 2000) + 300} for k in range(1, 6)]
    lossy = fake({"/a": 4993, "/b": 2300}, list(zip(pubs, recvs, strict=True)), {"/a": [1, 5000]}, {"/a": 1, "/b": 2})
    assert RecorderNode.sequence_losses(lossy) == {"/a": 7}
    assert RecorderNode.losses(lossy) == {"/b": 1000}  # 2000 published from report 2 to 4, less the margin


def test_a_late_recorder_counts_what_it_missed_from_each_publishers_first_message(tmp_path):
    """The simulator publishes before the recorder subscribes: those messages are loss too."""
    domain = fresh_domain()
    sim = start_node("simulator_node", domain)
    rec = None
    try:
        with client(domain) as (node, ctx):
            assert spin_until(node, ctx, lambda: node.count_publishers("/microwalk/odom") >= 1, 90)
            time.sleep(2.0)  # published, unrecorded
            rec = start_node("recorder_node", domain, {"output": str(tmp_path / "late"), "discovery_period": 0.2})
            assert spin_until(node, ctx, lambda: node.count_subscribers("/microwalk/odom") >= 1, 60)
            time.sleep(2.0)
    finally:
        code, _, err = stop_node(rec) if rec else (None, "", "")
        stop_node(sim)
    assert code == 1 and "LOST" in err and "/microwalk/odom" in err.split("LOST")[1], err


def test_a_full_disk_closes_the_bag_and_counts_the_loss(tmp_path):
    """The recorder on a 3 MiB file system fills it: closed readable, loss counted, exit 1."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    domain = fresh_domain()
    try:
        rec = start_node("recorder_node", domain, {"output": str(mnt / "bag"), "discovery_period": 0.2})
        sim = start_node("simulator_node", domain)
        try:
            with client(domain) as (node, ctx):
                assert spin_until(node, ctx, lambda: node.count_subscribers("/microwalk/odom") >= 1, 90)
                time.sleep(6.0)  # about 1.3 MB/s: the disk fills
        finally:
            code, _, err = stop_node(rec)
            stop_node(sim)
        assert code == 1 and "writing the bag failed" in err and "LOST" in err, err
        assert (mnt / "bag" / "metadata.yaml").exists()
        kept = sum(1 for _ in read_messages(mnt / "bag"))
        meta = yaml.safe_load((mnt / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert kept > 1000 and meta["message_count"] == kept
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)
