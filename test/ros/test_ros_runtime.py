"""Run-time parameter changes on a running simulator: never a freeze, a leap, a rewind or a crash.

The node runs locked to the wall clock (real-time factor 1) in this process, stepped by
its own thread; the test changes a parameter through the node's parameter interface
(what ``ros2 param set`` calls) and watches simulated time and the published topics.
"""

from __future__ import annotations

import re
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosproc import fresh_domain
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from microwalk_ros.ros.simulator_node import SimulatorNode

pytestmark = pytest.mark.slow  # (pytest -m "not slow": the fast tests alone)


@pytest.fixture
def running():
    """A real-time simulator node and an executor spinning it from the test."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    sim = SimulatorNode(context=ctx, thread_priority=0)
    probe = rclpy.create_node("probe", context=ctx)
    diags: list[dict] = []
    probe.create_subscription(
        DiagnosticArray, "/diagnostics", lambda m: diags.append({kv.key: kv.value for kv in m.status[0].values}), 10
    )
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(sim)
    ex.add_node(probe)

    def spin(seconds: float) -> None:
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.02)

    sim.start()
    spin(1.0)
    yield sim, spin, diags
    sim.stop()
    sim.destroy_node()
    probe.destroy_node()
    rclpy.shutdown(context=ctx)


def _advance_over(sim, spin, seconds: float) -> tuple[float, float]:
    """Simulated and wall seconds that pass while spinning ``seconds``."""
    t0, w0 = sim.sim.t, time.monotonic()
    spin(seconds)
    return sim.sim.t - t0, time.monotonic() - w0


def _set(sim, name: str, value):
    return sim.set_parameters([Parameter(name, value=value)])[0]


@pytest.mark.parametrize(
    ("name", "value", "rate"),
    [("real_time_factor", 0.5, 0.5), ("real_time_factor", 2.0, 2.0), ("publish_rate", 500.0, 1.0)],
)
def test_a_rate_change_keeps_simulated_time_continuous(running, name, value, rate, figure):
    """After the change simulated time runs at the new factor from where it was: no silence, no leap."""
    sim, spin, _ = running
    spin(2.0)  # deadlines laid out a while ago: a change computed from the old start would leap
    before = sim.sim.t
    assert _set(sim, name, value).successful
    spin(0.1)
    jump = sim.sim.t - before
    sim_s, wall_s = _advance_over(sim, spin, 1.5)
    figure(f"{name} -> {value}: simulated s per wall s after the change", sim_s / wall_s)
    figure(f"{name} -> {value}: simulated s in the 0.1 s after the change", jump)
    assert jump < 0.1 * rate * 3 + 0.05, "simulated time leapt"
    assert sim_s / wall_s == pytest.approx(rate, rel=0.2), "simulated time froze or ran at the old rate"


def test_a_structural_change_keeps_time_and_pose_and_never_rewinds(running):
    sim, spin, _ = running
    assert _set(sim, "real_time_factor", 4.0).successful
    spin(1.0)
    t_before = sim.sim.t
    assert _set(sim, "surface", "metal").successful
    spin(0.5)
    assert sim.sim.t >= t_before, "simulated time went back on a structural change"
    assert sim.settings.surface == "metal"


def test_another_number_of_legs_rebuilds_the_per_leg_publishers(running):
    """mm_scale has 30 legs: its foot topics appear and stepping goes on."""
    sim, spin, _ = running
    t_before = sim.sim.t
    assert _set(sim, "robot", "mm_scale").successful
    spin(2.0)
    assert sim.sim.model.n_legs == 30
    assert "/microwalk/feet/leg30/twist" in sim.pubs
    assert sim.counts["/microwalk/feet/leg30/twist"] > 0, "the new legs' topics were never published"
    assert sim.sim.t > t_before
    assert sim._thread.is_alive()
    assert _set(sim, "robot", "proto_80mm").successful
    spin(1.0)
    assert "/microwalk/feet/leg7/twist" not in sim.pubs and sim.sim.model.n_legs == 6
    assert sim._thread.is_alive()
    for robot in ("mm_scale", "proto_80mm", "mm_scale", "proto_80mm"):  # the executor spins on through each
        assert _set(sim, "robot", robot).successful
        spin(0.3)
    assert sim._thread.is_alive() and sim.sim.model.n_legs == 6


def _tripod(volts: float, hz: float) -> Float64MultiArray:
    return Float64MultiArray(data=[x for j in range(6) for x in (volts, 0.0, hz, 0.5, 0.5 * (j % 2))])


def _switch(sim, command) -> tuple[float, float]:
    """Apply ``command`` between two ticks; returns the steps before and after and checks the state went on."""
    with sim._lock:
        before, x, v = sim.sim.dt, sim.sim.x.copy(), sim.sim.v.copy()
        command()
        assert (sim.sim.x == x).all() and (sim.sim.v == v).all(), "the robot was restarted"
        return before, sim.sim.dt


def test_the_step_follows_the_drive_and_the_state_goes_on(running):
    """``time_step`` 0: each square drive runs at its longest converged step, voltage tables at the
    config's; a change of the drive, the rates or a fixed ``time_step`` keeps the robot moving."""
    sim, spin, diags = running
    cfg, period = sim.cfg, 1e-3  # the publish period
    idle = sim.sim.dt
    assert idle > 2 * cfg.time_step_s, "the idle robot steps at the reference step, not the fast one"
    assert period / idle == pytest.approx(round(period / idle), abs=1e-9), "the step does not divide the period"
    _switch(sim, lambda: sim._on_square(_tripod(30.0, 110.0)))
    spin(1.5)
    walking = sim.sim.path[3]
    assert walking > 0 and float(diags[-1]["time_step_s"]) == pytest.approx(sim.sim.dt)
    step_110, step_400 = _switch(sim, lambda: sim._on_square(_tripod(30.0, 400.0)))
    assert step_400 < step_110 <= cfg.fast_step_s(110.0)
    assert step_400 <= cfg.fast_step_s(400.0)
    fastest = 0.2 / cfg.time_step_s / 4  # a square resolvable only near the reference step
    _, step_top = _switch(sim, lambda: sim._on_square(_tripod(10.0, fastest)))
    assert sim.rejected_commands == 0 and step_top <= 1 / (4 * fastest)
    _, step_table = _switch(sim, lambda: sim._on_voltage(JointState(name=["leg1"], position=[5.0])))
    assert step_table == cfg.time_step_s and sim.rejected_commands == 0
    _switch(sim, lambda: sim._on_square(_tripod(30.0, 110.0)))
    spin(0.5)
    assert sim.sim.dt == step_110
    assert _set(sim, "publish_rate", 750.0).successful
    assert (1 / 750.0) / sim.sim.dt == pytest.approx(round((1 / 750.0) / sim.sim.dt), abs=1e-9)
    with sim._lock:
        x, path = sim.sim.x.copy(), sim.sim.path.copy()
        assert _set(sim, "time_step", 50e-6).successful
        assert sim.sim.dt == 50e-6 and (sim.sim.x == x).all() and (sim.sim.path == path).all()
    spin(1.0)
    assert sim.sim.dt == 50e-6 and sim.sim.path[3] > walking, "the robot stopped walking"
    assert _set(sim, "time_step", 0.0).successful and sim.sim.dt > 50e-6
    assert sim._thread.is_alive()


def test_a_failing_robot_file_or_effect_module_is_a_rejection_with_its_reason(running, tmp_path, monkeypatch):
    sim, spin, _ = running
    folder = tmp_path / "robot.yaml"
    folder.mkdir()
    res = _set(sim, "robot", str(folder))
    assert not res.successful and res.reason
    res = _set(sim, "robot", str(tmp_path))
    assert not res.successful and res.reason
    (tmp_path / "broken_effect.py").write_text("raise RuntimeError('this module is broken')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    res = _set(sim, "effects", ["broken_effect:Thing"])
    assert not res.successful and "broken" in res.reason
    t = sim.sim.t
    spin(0.3)
    assert sim.sim.t > t and sim._thread.is_alive()


def test_an_integer_for_a_double_parameter_is_taken_as_a_double(running):
    """What ``ros2 param set /microwalk_simulator real_time_factor 2`` sends: an INTEGER."""
    sim, spin, _ = running
    assert _set(sim, "real_time_factor", 2).successful
    assert sim.get_parameter("real_time_factor").value == 2.0
    res = _set(sim, "publish_rate", 99999)
    assert not res.successful  # and still judged: above the declared range


def test_a_publish_rate_above_the_step_rate_is_rejected(running):
    sim, _, _ = running
    step, res = sim.set_parameters([Parameter("time_step", value=1e-3), Parameter("publish_rate", value=5000.0)])
    assert step.successful
    assert not res.successful and "step rate" in res.reason
    res = _set(sim, "clock_rate", 5000.0)
    assert not res.successful and "step rate" in res.reason


def test_a_step_too_long_for_the_robot_s_own_drive_is_rejected_naming_the_field(running):
    sim, spin, _ = running
    res = sim.set_parameters_atomically([Parameter("robot", value="proto_30mm"), Parameter("time_step", value=1e-3)])
    assert not res.successful and res.reason.startswith("time_step:") and "1400 Hz" in res.reason
    assert sim.settings.robot == "proto_80mm" and sim.get_parameter("time_step").value == 0.0
    t = sim.sim.t
    spin(0.3)
    assert sim.sim.t > t and sim._thread.is_alive()


def test_extreme_slow_motion_waits_for_a_change_and_what_cannot_be_taken_is_rejected(running):
    """A real-time factor of 1e-300 puts the next tick ages away: the tick thread waits in slices,
    so it keeps reporting, takes the next change at once and stops when asked; a step the model
    cannot take is a rejection naming the field, not a crash of the tick thread, and a setting
    read only at start is refused rather than accepted and ignored."""
    sim, spin, diags = running
    assert _set(sim, "real_time_factor", 1e-300).successful
    spin(0.3)
    t_slow, n = sim.sim.t, len(diags)
    spin(2.5)
    assert sim.sim.t - t_slow < 0.002 and sim._thread.is_alive()
    assert len(diags) >= n + 2 and float(diags[-1]["target_rtf"]) == 1e-300, "no diagnostics in slow motion"
    assert _set(sim, "real_time_factor", 1.0).successful
    sim_s, wall_s = _advance_over(sim, spin, 1.0)
    assert sim_s / wall_s == pytest.approx(1.0, rel=0.3), "the change back was not taken"
    res = _set(sim, "start_paused", True)  # read at start: ~/pause pauses a running node
    assert not res.successful and "read-only" in res.reason and not sim._paused
    res = _set(sim, "time_step", 1e-300)
    assert not res.successful and res.reason.startswith("time_step must be 0") and "1e-08" in res.reason
    t = sim.sim.t
    spin(0.3)
    assert sim.sim.t > t and sim._thread.is_alive()
    assert _set(sim, "real_time_factor", 1e-300).successful
    spin(0.3)
    started = time.monotonic()
    sim.stop()
    assert time.monotonic() - started < 3.0 and not sim._thread.is_alive(), "a slow-motion wait held the stop"


def test_diagnostics_go_on_while_paused_and_say_so(running):
    sim, spin, diags = running
    sim.pause(True)
    spin(0.5)
    n = len(diags)
    spin(2.5)
    assert len(diags) >= n + 2, "no diagnostics while paused"
    assert diags[-1]["paused"] == "True"
    sim.pause(False)
    spin(2.5)
    assert diags[-1]["paused"] == "False"
    assert float(diags[-1]["achieved_rtf"]) > 0.8, "the first report after pausing says it cannot keep up"


@pytest.mark.parametrize(
    ("name", "value", "reason"),
    [
        ("phases", [float("nan")] * 6, "phases must be finite"),
        ("amplitude", 1e6, "amplitude + |offset| must be <= 200 V"),
        ("offset", -1e6, "amplitude + |offset| must be <= 200 V"),
        ("frequency", -5.0, "frequency must be > 0"),
        ("duty", 1.0, "duty must be in (0, 1)"),
    ],
)
def test_the_driver_refuses_what_the_simulator_would_reject(context, name, value, reason):
    from microwalk_ros.ros.driver_node import DriverNode

    drv = DriverNode(context=context)
    try:
        res = drv.set_parameters([Parameter(name, value=value)])[0]
        assert not res.successful and reason in res.reason, res.reason
    finally:
        drv.destroy_node()
    with pytest.raises(ValueError, match=re.escape(reason)):
        DriverNode(context=context, **{name: value})


def test_a_new_republish_period_is_taken_and_senseless_driver_settings_are_refused(context):
    """The driver's timer follows its republish_period (it kept the one it started with);
    a period that only spins, a look-ahead the simulator refuses and a typo'd leg count are
    refused naming the parameter."""
    from microwalk_ros.ros.driver_node import DriverNode

    drv = DriverNode(context=context, use_sim_time=False, republish_period=0.05)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(drv)

    def published_over(seconds: float) -> int:
        n0, t_end = drv.published, time.monotonic() + seconds
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.01)
        return drv.published - n0

    try:
        fast = published_over(1.0)
        assert drv.set_parameters([Parameter("republish_period", value=0.25)])[0].successful
        published_over(0.3)
        slow = published_over(1.0)
        assert fast >= 12 and slow <= 6, (fast, slow)
        for name, value, reason in (
            ("republish_period", 1e-300, "republish_period must be within 0.001-3600 s"),
            ("legs", 10**6, "legs must be an even number from 2 to 1000"),
        ):
            res = drv.set_parameters([Parameter(name, value=value)])[0]
            assert not res.successful and reason in res.reason, res.reason
        res = drv.set_parameters_atomically([Parameter("output", value="segments"), Parameter("lookahead", value=60.0)])
        assert not res.successful and "lookahead must be <= 10 s" in res.reason
    finally:
        ex.remove_node(drv)
        drv.destroy_node()


def test_segments_the_simulator_could_not_absorb_are_refused_with_the_alternative(context):
    from microwalk_ros.ros.driver_node import DriverNode

    drv = DriverNode(context=context)
    try:
        res = drv.set_parameters_atomically([Parameter("output", value="segments"), Parameter("frequency", value=1e5)])
        assert not res.successful and "output:=square" in res.reason
    finally:
        drv.destroy_node()


def test_segment_points_hold_the_kernels_level_from_each_edge(context):
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    from microwalk_ros.core.actuation import SquareWave, level
    from microwalk_ros.ros.driver_node import DriverNode

    drv = DriverNode(context=context, output="segments", frequency=130.0, amplitude=30.0)
    try:
        data = drv.segments(130.0, 30.0, 0.0, 0.5, [0.0, 0.5, 0.0, 0.5, 0.0, 0.5])
    finally:
        drv.destroy_node()
    msg = deserialize_message(data, JointTrajectory)  # rclpy reads the driver's own CDR
    assert list(msg.joint_names) == [f"leg{i}" for i in range(1, 7)]
    times = [p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in msg.points]
    assert times[0] == 0.0 and len(times) == round(0.2 * 130 * 2)  # every edge of the 0.2 s look-ahead from t = 0
    for t, p in zip(times[1:], msg.points[1:], strict=True):
        assert round(t * 260) == pytest.approx(t * 260, abs=1e-6)  # on an edge instant
        assert p.positions[0] == level(SquareWave(30.0, 130.0), round(t * 260) / 260)  # (t: whole ns)
        assert p.positions[1] == -p.positions[0]


def _collect_diagnostics(node, into: list) -> None:
    """Every /diagnostics report the node receives, as a dict of its values."""
    node.create_subscription(
        DiagnosticArray, "/diagnostics", lambda m: into.append({kv.key: kv.value for kv in m.status[0].values}), 10
    )


def test_a_segments_driver_near_the_highest_frequency_keeps_the_simulator_on_time(figure):
    """Separate processes, real time: a 12 kHz tripod as segments (96 000 points a second)."""
    from rosproc import client, spin_until, start_node, stop_node

    domain = fresh_domain()
    sim = start_node("simulator_node", domain)
    drv = start_node("driver_node", domain, {"output": "segments", "frequency": 12000.0, "amplitude": 30.0})
    diags = []
    try:
        with client(domain) as (node, ctx):
            _collect_diagnostics(node, diags)
            assert spin_until(node, ctx, lambda: len(diags) >= 2, 90)
            n0 = len(diags)
            spin_until(node, ctx, lambda: len(diags) >= n0 + 8, 20)
    finally:
        stop_node(drv)
        stop_node(sim)
    steady = diags[n0:]
    rtf = [float(d["achieved_rtf"]) for d in steady]
    figure("real-time factor per second under 12 kHz segments", rtf)
    rejected = int(steady[-1]["rejected_commands"])
    figure("rejected commands", rejected)
    # a message is stale only when all its 0.2 s of look-ahead has passed: a VM stalling the
    # driver that long may cost one or two; a driver that cannot keep up loses most (160)
    assert rejected <= 8, steady[-1]["last_rejection"]
    assert sum(rtf) / len(rtf) > 0.9


def test_a_giant_segments_message_does_not_freeze_the_tick_thread(figure):
    """100 000 valid points in one message: parsed beside the tick thread, not inside its lock."""
    from rosproc import client, spin_until, start_node, stop_node
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from microwalk_ros.ros import messages

    domain = fresh_domain()
    sim = start_node("simulator_node", domain)
    diags = []
    try:
        with client(domain) as (node, ctx):
            _collect_diagnostics(node, diags)
            pub = node.create_publisher(JointTrajectory, "/microwalk/drive/segments", 10)
            assert spin_until(node, ctx, lambda: len(diags) >= 3 and pub.get_subscription_count() >= 1, 90)
            msg = JointTrajectory(joint_names=messages.leg_names(6))
            n = 100_000
            for k in range(n):
                p = JointTrajectoryPoint(positions=[30.0 if k % 2 else -30.0] * 6)
                p.time_from_start = messages.duration(1e-4 * k)
                msg.points.append(p)
            n0 = len(diags)
            pub.publish(msg)
            spin_until(node, ctx, lambda: len(diags) >= n0 + 4, 20)
    finally:
        stop_node(sim)
    after = diags[n0:]
    worst = max(float(d["worst_lag_ms"]) for d in after)
    figure("worst tick lag (ms) in the 4 s after a 100 000-point segments message", worst)
    assert int(after[-1]["rejected_commands"]) == 0, after[-1]["last_rejection"]
    assert worst < 250, "the tick thread froze"


def test_a_failing_tick_thread_stops_the_node_with_exit_code_1():
    """A node whose stepping died would otherwise stay up, publish nothing and exit 0."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=fresh_domain())
    sim = SimulatorNode(context=ctx, thread_priority=0)
    try:

        def broken(*_):
            raise FloatingPointError("the model blew up")

        sim.sim.step = broken
        sim.start()
        t_end = time.monotonic() + 10
        while ctx.ok() and time.monotonic() < t_end:
            time.sleep(0.05)
        assert not ctx.ok(), "the node kept running without its tick thread"
        assert sim.exit_code == 1
    finally:
        sim.stop()
        sim.destroy_node()
        rclpy.try_shutdown(context=ctx)
