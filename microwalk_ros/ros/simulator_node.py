"""``simulator``: steps the robot model locked to the wall clock and publishes its state.

Timing runs in a plain thread that sleeps to absolute deadlines (an rclpy timer could
not hold 1 kHz with a recorder running on two cores); rclpy callbacks (commands,
services, parameters) run in the executor and share the simulation under a lock.
"""

from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from ..core.actuation import SquareWave
from ..core.simulation import COMPILE_NOTICE, Simulation
from ..io.config import ConfigError, load_robot
from ..studies.conditions import experiment, variants
from ..studies.effects import parse_effect
from ..studies.experiment import Condition, Numerics
from . import messages, trajectory_cdr
from .commands import (
    CommandError,
    LegTable,
    Limits,
    check_start,
    from_now,
    parse_segments,
    parse_square,
    parse_voltage,
    table_from,
)
from .runtime import declare, qos_profile, report, ros_main

DRIVE_TOPICS = {
    "square": "/microwalk/drive/square",
    "segments": "/microwalk/drive/segments",
    "voltage": "/microwalk/drive/voltage",
}
# Behind the wall clock by more than this, the loop gives the lag up: simulated time goes
# on from where it is, behind the wall clock by that much (counted in /diagnostics as
# `dropped_tick_runs`), instead of computing ever longer ticks that fall further behind.
# A VM can withhold the CPU from a real-time thread for 100-220 ms, a lag caught up in
# about lag / (1 - c) of back-to-back ticks (c, the tick's share of its period).
MAX_LAG_S = 0.25
CATCH_UP_TICKS = 10  # a late tick advances at most this many periods, so none holds the loop for long
COMMAND_QOS = messages.Qos(reliability="reliable", durability="volatile", depth=10)  # accepts latched publishers too


@dataclass(frozen=True)
class Settings:
    """The parameters that define the simulation (changing any rebuilds it)."""

    effects: tuple
    robot: str
    surface: str
    payload_ratio: float
    dofs: str
    n_modes: int
    time_step: float
    seed: int
    initial_x: float
    initial_y: float
    initial_heading: float


def _descriptor(text: str, lo=None, hi=None, integer=False, read_only=False) -> ParameterDescriptor:
    d = ParameterDescriptor(description=text, read_only=read_only)
    if lo is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


PARAMETERS = {
    # name: (default, descriptor text, range)
    "robot": ("proto_80mm", "robot config name or YAML path", None),
    "surface": ("wood", "ground surface: a name from config/surfaces.yaml, or FILE.yaml:NAME", None),
    "payload_ratio": (1.0, "total mass over robot mass", (1.0, 20.0)),
    "dofs": ("5dof", "body degrees of freedom: 5dof or 3dof", None),
    "n_modes": (2, "vibration modes per leg", (1, 8)),
    "time_step": (0.0, "model time step in s; 0 = the robot config's converged step", (0.0, 1e-3)),
    "seed": (-1, "Monte Carlo leg variant seed; -1 = nominal legs", (-1, 2**31 - 1)),
    "effects": ([""], "unmodelled effects added: NAME:param=value,... or module:Class:param=value,...", None),
    "initial_x": (0.0, "initial world x (m)", (-1e3, 1e3)),
    "initial_y": (0.0, "initial world y (m)", (-1e3, 1e3)),
    "initial_heading": (0.0, "initial heading (rad)", (-math.pi, math.pi)),
    "publish_rate": (1000.0, "state publish rate in Hz (simulated time)", (1.0, 5000.0)),
    "real_time_factor": (1.0, "simulated seconds per wall second; 0 = as fast as possible", (0.0, 1000.0)),
    "clock_rate": (250.0, "/clock rate (Hz): every subscriber with use_sim_time wakes at this rate", (1.0, 5000.0)),
    "pose_rate": (
        100.0,
        "rate of the PoseStamped and TwistStamped body topics (Hz); odom carries both at publish_rate",
        (1.0, 5000.0),
    ),
    "foot_twist_rate": (100.0, "rate of the per-foot TwistStamped topics (Hz)", (1.0, 5000.0)),
    "marker_rate": (30.0, "MarkerArray rate (Hz)", (1.0, 200.0)),
    "diagnostics_rate": (1.0, "/diagnostics rate (Hz)", (0.1, 100.0)),
    "max_voltage": (200.0, "commands with |V| above this are rejected", (0.0, 1000.0)),
    "steps_per_request": (1, "model steps advanced by each ~/step call while paused", (1, 10**7)),
    "start_paused": (False, "start paused (advance with ~/step)", None),
    "thread_priority": (
        50,
        "SCHED_FIFO priority of the tick thread, as ros2_control's thread_priority (read at start); "
        "0 = normal scheduling; without the permission the node warns and runs unprioritised",
        (0, 99),
    ),
}
READ_ONLY = ("thread_priority",)
RATES = ("publish_rate", "clock_rate", "pose_rate", "foot_twist_rate", "marker_rate")  # publish_rate first
STRUCTURAL = (
    "effects",
    "robot",
    "surface",
    "payload_ratio",
    "dofs",
    "n_modes",
    "time_step",
    "seed",
    "initial_x",
    "initial_y",
    "initial_heading",
)


class SimulatorNode(Node):
    """The microwalk simulator node; ``start()`` begins stepping in its own thread."""

    def __init__(self, context=None, **overrides) -> None:
        super().__init__(
            "microwalk_simulator",
            context=context,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        for name, (default, text, rng) in PARAMETERS.items():
            integer = isinstance(default, int) and not isinstance(default, bool)
            descriptor = _descriptor(text, *(rng or (None, None)), integer=integer, read_only=name in READ_ONLY)
            declare(self, name, default, descriptor)
        self._lock = threading.RLock()
        self._running = False
        self._paused = bool(self.get_parameter("start_paused").value)
        self._rebuild_requested = False
        self.rejected_commands = 0
        self.last_rejection = ""
        self.tick_thread_priority = 0  # SCHED_FIFO priority in effect (0: normal scheduling)
        self.counts: dict[str, int] = {}
        self.pubs: dict = {}
        self.dropped_commands = 0
        # an accepted change not yet applied: (settings, its time step, the model it was validated with)
        self._pending: tuple | None = None
        settings = self._settings()
        problem = self._check_rates({}, settings)
        if problem:
            raise ValueError(problem)
        try:
            self._build(settings)
        except (ValueError, ConfigError):
            raise
        except Exception as exc:  # noqa: BLE001 - a user's robot file or effect module: one line, exit 2
            raise ValueError(f"{type(exc).__name__}: {exc}") from None
        self._compile()
        self._make_publishers()
        for kind, topic in DRIVE_TOPICS.items():
            msg_type = {"square": Float64MultiArray, "segments": JointTrajectory, "voltage": JointState}[kind]
            handler = getattr(self, f"_on_{kind}")
            # segments arrive as CDR bytes, read with numpy (trajectory_cdr): thousands of points
            # as rclpy objects would hold the interpreter lock the tick thread needs
            self.create_subscription(
                msg_type, topic, self._counting(kind, handler), qos_profile(COMMAND_QOS), raw=kind == "segments"
            )
        self.create_service(Trigger, "~/reset", self._srv_reset)
        self.create_service(SetBool, "~/pause", self._srv_pause)
        self.create_service(Trigger, "~/step", self._srv_step)
        self.add_on_set_parameters_callback(self._on_parameters)
        self._thread = threading.Thread(target=self._loop, name="microwalk-sim", daemon=True)

    def _compile(self) -> None:
        """Compile the kernel before anything is published or the clock starts."""
        log = self.get_logger()
        log.info(COMPILE_NOTICE)
        seconds = self.sim.compile()
        log.info(f"kernels ready in {seconds:.1f} s")

    # ---- configuration ---------------------------------------------------------------
    def _settings(self, changes: dict | None = None) -> Settings:
        values = {n: self.get_parameter(n).value for n in STRUCTURAL}
        values.update(changes or {})
        values["effects"] = tuple(values["effects"])
        return Settings(**values)

    def _make_simulation(self, s: Settings) -> tuple[Simulation, object, list]:
        """Build (and so validate) a simulation; raises ValueError/ConfigError with the field.

        Returns the simulation, the robot config and the parsed effects (parsed once here,
        not per command).
        """
        if s.dofs not in ("5dof", "3dof"):
            raise ValueError(f"dofs must be '5dof' or '3dof', got {s.dofs!r}")
        cfg = load_robot(s.robot)
        num = Numerics(dofs=s.dofs, n_modes=s.n_modes, time_step_s=s.time_step or None)
        params = variants(cfg, 1, s.seed)[0] if s.seed >= 0 else cfg.params
        effects = [parse_effect(e) for e in s.effects if e]
        exp = experiment(
            cfg, Condition(cfg.nominal_frequency_hz, 0.0, s.surface, s.payload_ratio), num, params, effects
        )
        params, run = exp.robot, exp.run
        sim = Simulation(params, run, [SquareWave(0.0, cfg.nominal_frequency_hz)] * params.n_legs)
        sim.path[:3] = (s.initial_x, s.initial_y, s.initial_heading)
        return sim, cfg, effects

    def _build(self, s: Settings, previous: Settings | None = None, built: tuple | None = None) -> None:
        """Build the model of ``s``; with ``previous`` (a change at run time) time goes on.

        A run-time rebuild keeps the simulated time, the planar pose and odometer (unless
        the change sets ``initial_*``, which places the robot there) and the drive (when the
        new model has as many legs and its step resolves it); the robot restarts at rest on
        its feet, since its coordinates are the new model's.
        """
        sim, cfg, effects = built or self._make_simulation(s)
        with self._lock:
            if previous is not None:
                old = self.sim
                sim.time[0] = old.t
                placed = any(
                    getattr(s, k) != getattr(previous, k) for k in ("initial_x", "initial_y", "initial_heading")
                )
                if not placed:
                    sim.path[:] = old.path
                if sim.model.n_legs == old.model.n_legs:
                    try:
                        sim.set_waveforms(old.waveforms)
                    except ValueError as exc:
                        self.get_logger().warning(f"the drive in force cannot run on the new model ({exc}); legs idle")
            self.sim, self.cfg, self.settings, self.effects = sim, cfg, s, effects
            self.legs = messages.leg_names(sim.model.n_legs)
            self.converter = messages.SampleConverter(
                sim.model.n_legs, float(-cfg.params.foot_position_m[0, 2]), cfg.params.foot_position_m
            )
            self.tables: list[LegTable] | None = None
            self._last_footfall = np.full(sim.model.n_legs, -np.inf)
            self._next_due = {}
            self._drive_frequency = cfg.nominal_frequency_hz
            if self.pubs:
                self._make_publishers()  # per-leg topics follow the number of legs

    def limits(self) -> Limits:
        return Limits(max_voltage_v=float(self.get_parameter("max_voltage").value), time_step_s=self.sim.dt)

    def _check_rates(self, changes: dict, settings: Settings, time_step_s: float | None = None) -> str | None:
        """Why the publishing rates cannot hold with the model's step (None: they can)."""
        rate = {n: float(changes.get(n, self.get_parameter(n).value)) for n in RATES}
        if time_step_s is None:
            time_step_s = settings.time_step or load_robot(settings.robot).time_step_s
        step_rate = 1.0 / time_step_s
        for name in RATES:
            if rate[name] > step_rate * (1 + 1e-9):
                return (
                    f"{name} {rate[name]:g} Hz is above the model's step rate {step_rate:g} Hz "
                    f"(time step {time_step_s:g} s): at most one message per step"
                )
        # the other topics go out on publish ticks: above publish_rate they run at publish_rate
        return None

    def _on_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a change as a whole (applied by the tick thread, between ticks).

        Structural changes rebuild the model with simulated time going on; every failure
        of a user's robot file or effect module is a rejection with its reason.
        """
        changes = {p.name: p.value for p in params}
        structural = {k: v for k, v in changes.items() if k in STRUCTURAL}
        try:
            candidate = self._settings(structural)
            time_step = None
            if structural:
                built = self._make_simulation(candidate)  # validated by being built; applied as built
                time_step = built[0].dt
            elif any(k in RATES for k in changes):
                time_step = self._pending[1] if self._rebuild_requested else self.sim.dt
            if time_step is not None:
                problem = self._check_rates(changes, candidate, time_step)
                if problem:
                    return SetParametersResult(successful=False, reason=problem)
        except Exception as exc:  # noqa: BLE001 - a user's robot file or effect module may raise anything
            reason = str(exc) if isinstance(exc, (ValueError, ConfigError)) else f"{type(exc).__name__}: {exc}"
            return SetParametersResult(successful=False, reason=reason)
        if structural:
            self._pending = (candidate, time_step, built)  # one object: the tick thread reads it whole
            self._rebuild_requested = True
        return SetParametersResult(successful=True)

    # ---- commands -----------------------------------------------------------------
    def _counting(self, kind: str, handler):
        """A command callback that also counts commands dropped before it ran.

        A publisher numbers its messages 1, 2, ...; a gap in the numbers reaching the
        callback is commands the subscription's queue (depth 10) overwrote under a flood.
        A number lower than the last one is another publisher (or a restarted one): the
        count starts again from it.
        """
        last: dict[str, int] = {}

        def callback(msg, info) -> None:
            seq = info.get("publication_sequence_number") if isinstance(info, dict) else None
            if seq:
                prev = last.get(kind)
                if prev is not None and seq > prev + 1:
                    self.dropped_commands += seq - prev - 1
                last[kind] = seq
            handler(msg)

        return callback

    def _reject(self, exc: Exception) -> None:
        self.rejected_commands += 1
        self.last_rejection = str(exc)
        self.get_logger().warning(f"command rejected: {exc}", throttle_duration_sec=1.0)

    def _on_square(self, msg: Float64MultiArray) -> None:
        try:
            sim = self.sim  # parsed outside the lock; applied only to the model it was checked on
            waves = [self._through_effects(w, sim) for w in parse_square(msg.data, sim.model.n_legs, self.limits())]
            with self._lock:
                if self.sim is not sim:
                    raise CommandError("square: the model was rebuilt while the command was checked; send it again")
                self.sim.set_waveforms(waves)
                self.tables = None
                self._drive_frequency = max(w.frequency_hz for w in waves)
        except (CommandError, ValueError) as exc:
            self._reject(exc)

    def _through_effects(self, wave: SquareWave, sim: Simulation) -> SquareWave:
        """Drive-side effects (actuator gain, chassis resonance) act on commanded square waves."""
        from dataclasses import replace

        from ..studies.experiment import Experiment, apply_all

        effects = self.effects
        if not effects or wave.amplitude_v == 0:
            return wave
        cond = Condition(wave.frequency_hz, wave.amplitude_v, self.settings.surface, self.settings.payload_ratio)
        out = apply_all(Experiment(sim.model.robot, sim.model.run, cond), effects).condition
        return replace(wave, amplitude_v=out.amplitude_v)

    def _ensure_tables(self) -> list[LegTable]:
        if self.tables is None:
            self.tables = [table_from(w, self.sim.t) for w in self.sim.waveforms]
        return self.tables

    def _apply_tables(self) -> None:
        for tb in self.tables:
            tb.prune(self.sim.t)
        self.sim.set_waveforms([tb.wave() for tb in self.tables])

    def _on_segments(self, data: bytes) -> None:
        try:
            limits, legs = self.limits(), self.legs
            try:
                msg = trajectory_cdr.decode(data)
            except trajectory_cdr.CdrError as exc:
                raise CommandError(f"segments: {exc}") from None
            span = float(np.max(msg.offsets_s)) if len(msg.offsets_s) else 0.0
            start = check_start(msg.stamp_s, self.sim.t, limits, "segments", span)
            per_leg = parse_segments(
                msg.joint_names, start, msg.offsets_s, msg.positions, legs, limits, now_s=self.sim.t
            )
            with self._lock:  # only the tables' update holds the tick thread back
                if self.legs is not legs:
                    raise CommandError("segments: the model was rebuilt while the command was checked; send it again")
                now = self.sim.t
                check_start(start, now, limits, "segments", span)
                tables = self._ensure_tables()
                for leg, (times, volts) in per_leg.items():
                    times, volts = from_now(times, volts, now)
                    tables[leg].replace_from(times[0], times, volts)
                self._apply_tables()
        except (CommandError, ValueError) as exc:
            self._reject(exc)

    def _on_voltage(self, msg: JointState) -> None:
        try:
            limits, legs = self.limits(), self.legs
            stamp = messages.seconds(msg.header.stamp)
            check_start(stamp, self.sim.t, limits, "voltage")
            volts = parse_voltage(msg.name, msg.position, legs, limits)
            with self._lock:
                if self.legs is not legs:
                    raise CommandError("voltage: the model was rebuilt while the command was checked; send it again")
                now = self.sim.t
                start = check_start(stamp, now, limits, "voltage")
                tables = self._ensure_tables()
                for leg, v in volts.items():
                    tables[leg].replace_from(start, np.array([max(start, now)]), np.array([v]))
                self._apply_tables()
        except (CommandError, ValueError) as exc:
            self._reject(exc)

    # ---- services -----------------------------------------------------------------
    def _srv_reset(self, request, response):
        with self._lock:
            self.sim.reset()
            self._next_due = {}
            self.sim.path[:3] = (self.settings.initial_x, self.settings.initial_y, self.settings.initial_heading)
            self._restart_clock = True
        response.success, response.message = True, "reset to the initial pose at t = 0"
        return response

    def pause(self, paused: bool) -> None:
        """Pause or resume stepping; on resume the wall-clock lock restarts from now."""
        self._paused = bool(paused)
        self._restart_clock = True

    @property
    def paused(self) -> bool:
        return self._paused

    def _srv_pause(self, request, response):
        self.pause(request.data)
        response.success, response.message = True, "paused" if self._paused else "running"
        return response

    def _srv_step(self, request, response):
        if not self._paused:
            response.success, response.message = False, "not paused: call ~/pause with data=true first"
            return response
        n = int(self.get_parameter("steps_per_request").value)
        with self._lock:
            self._publish(self.sim.step(n, n))
        response.success, response.message = True, f"advanced {n} steps to t = {self.sim.t:.6f} s"
        return response

    # ---- publishing ---------------------------------------------------------------
    def _make_publishers(self) -> None:
        """Publishers of every topic of the current model; per-leg ones follow its legs.

        A publisher the model no longer needs is retired, not destroyed: this runs on the
        tick thread, and destroying a publisher while the executor builds its wait set
        from it breaks the executor (``InvalidHandle``). A retired one stays advertised,
        silent, and is taken up again if its legs come back; all go with the node.
        """
        retired = getattr(self, "_retired", None)
        if retired is None:
            retired = self._retired = {}
        wanted = {t.name: t for t in messages.simulator_topics(self.sim.model.n_legs)}
        for name in [n for n in self.pubs if n not in wanted and n != "/diagnostics"]:
            retired[name] = self.pubs.pop(name)
        for name, topic in wanted.items():
            if name not in self.pubs:
                if name in retired:
                    self.pubs[name] = retired.pop(name)
                else:
                    cls = messages.message_class(topic.type_name)
                    self.pubs[name] = self.create_publisher(cls, name, qos_profile(topic.qos))
                self.counts.setdefault(name, 0)
        if "/diagnostics" not in self.pubs:
            self.pubs["/diagnostics"] = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            self.counts["/diagnostics"] = 0
        self._next_due: dict[str, float] = {}

    def _due(self, rate_name: str, t: float) -> bool:
        """Whether a topic published at ``rate_name`` is due at simulated time ``t``."""
        period = 1.0 / float(self.get_parameter(rate_name).value)
        nxt = self._next_due.get(rate_name, -1.0)
        if t + 0.5 * self.sim.dt < nxt:
            return False
        self._next_due[rate_name] = nxt + period if nxt + period > t else t + period
        return True

    def _send(self, topic: str, msg) -> None:
        self.pubs[topic].publish(msg)
        self.counts[topic] += 1

    def _publish(self, tr) -> None:
        if len(tr.t) == 0:
            return
        ns = messages.NAMESPACE
        t = float(tr.t[-1])
        for ev in tr.events:  # footfalls: first impact after a quarter period without one
            j = int(ev[1])
            if ev[0] - self._last_footfall[j] > 0.25 / max(self._drive_frequency, 1.0):
                self._send(f"{ns}/contacts", self.converter.contact_event(ev))
            self._last_footfall[j] = ev[0]
        if self._due("clock_rate", t):
            self._send("/clock", messages.clock(t))
        odom, pose, twist = self.converter.body(t, tr.body_pose[-1], tr.body_twist[-1], tr.path[-1])
        self._send(f"{ns}/odom", odom)
        if self._due("pose_rate", t):
            self._send(f"{ns}/pose", pose)
            self._send(f"{ns}/twist", twist)
        self._send(f"{ns}/feet/state", self.converter.feet(t, tr.feet[-1], tr.contact[-1], tr.impulse.sum(axis=0)))
        if self._due("foot_twist_rate", t):
            for leg, ts in zip(self.legs, self.converter.foot_twists(t, tr.feet[-1]), strict=True):
                self._send(f"{ns}/feet/{leg}/twist", ts)
        if self._due("marker_rate", t):
            self._send(f"{ns}/markers", self.converter.markers(t, tr.feet[-1], tr.contact[-1]))

    def _diagnostics(self, stats: dict) -> None:
        st = DiagnosticStatus(name="microwalk_simulator", hardware_id=self.settings.robot)
        behind = stats["target_rtf"] > 0 and stats["achieved_rtf"] < 0.95 * stats["target_rtf"]
        st.level = DiagnosticStatus.WARN if (behind or stats["overruns_last_period"]) else DiagnosticStatus.OK
        st.message = (
            "cannot keep up with the requested real-time factor"
            if behind
            else "step overruns"
            if stats["overruns_last_period"]
            else "running"
        )
        if self._paused:
            st.message = "paused"
        values = {
            **stats,
            "paused": self._paused,
            "tick_thread_priority": self.tick_thread_priority,
            "rejected_commands": self.rejected_commands,
            "last_rejection": self.last_rejection,
        }
        values.update({f"published{k}": v for k, v in self.counts.items()})
        st.values = [KeyValue(key=k, value=f"{v:.6g}" if isinstance(v, float) else str(v)) for k, v in values.items()]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = messages.stamp(self.sim.t)
        self._send("/diagnostics", arr)

    # ---- the real-time loop ----------------------------------------------------------
    def start(self) -> None:
        self._running = True
        self._thread.start()

    def stop(self) -> None:
        """Stop stepping; report what was published (stderr, one JSON line) for loss checks."""
        self._running = False
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._wait_for_acks(1.0)
        import json

        report("simulator: published " + json.dumps(self.counts))

    def _wait_for_acks(self, timeout_s: float) -> None:
        """Let reliable subscribers acknowledge what was published before the process ends."""
        from rclpy.duration import Duration

        t_end = time.monotonic() + timeout_s
        for pub in list(self.pubs.values()):
            left = t_end - time.monotonic()
            if left <= 0 or not self.context.ok():
                return
            try:
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
            except Exception:  # noqa: BLE001 - best effort while shutting down
                return

    def _prioritise(self) -> None:
        """Run the tick thread under SCHED_FIFO, so other processes' work cannot delay a tick.

        With the simulator, driver and recorder sharing two cores, other processes' work
        otherwise delays ticks (``python bench/realtime.py`` counts the overruns). The thread
        sleeps most of each tick, so it leaves the other threads their share.
        """
        priority = int(self.get_parameter("thread_priority").value)
        if priority <= 0:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))  # 0: the calling thread
            self.tick_thread_priority = priority
        except (OSError, AttributeError) as exc:
            self.get_logger().warning(
                f"tick thread runs without real-time priority ({exc}); allow it with "
                "'ulimit -r 99' or limits.conf rtprio, or set thread_priority:=0 to silence this"
            )

    def _loop(self) -> None:
        """The tick thread; a failure in it ends the node (exit 1) rather than leave it silent."""
        try:
            self._run_loop()
        except Exception as exc:  # noqa: BLE001 - reported, then the node stops
            import traceback

            self.get_logger().error(f"the tick thread failed, stopping: {type(exc).__name__}: {exc}")
            report(traceback.format_exc().rstrip())
            self.exit_code = 1
            import rclpy

            rclpy.try_shutdown(context=self.context)

    def _run_loop(self) -> None:
        self._prioritise()
        self._restart_clock = True
        ticks = overruns = dropped = 0
        period_ticks = period_overruns = 0
        worst_lag = worst_lead = 0.0  # over the diagnostics period, at every tick's end (s)
        next_diag = time.monotonic()
        diag_sim0 = self.sim.t
        diag_wall0 = time.monotonic()
        clock_key = None  # (publish_rate, real_time_factor) the deadlines were laid out with
        while self._running and self.context.ok():
            if self._rebuild_requested:
                pending = self._pending
                try:
                    self._build(pending[0], previous=self.settings, built=pending[2])
                except Exception as exc:  # noqa: BLE001 - validated already; keep running regardless
                    self.get_logger().error(f"rebuild failed, keeping the old model: {exc}")
                if self._pending is pending:  # (a change accepted meanwhile is built next)
                    self._rebuild_requested = False
                self._restart_clock = True
            rate = float(self.get_parameter("publish_rate").value)
            rtf = float(self.get_parameter("real_time_factor").value)
            period = 1.0 / rate
            if (rate, rtf) != clock_key:  # new deadlines from here on: simulated time stays continuous
                clock_key = (rate, rtf)
                self._restart_clock = True
            now = time.monotonic()
            if self._restart_clock:
                self._restart_clock = False
                wall0, sim0, tick = now, self.sim.t, 0
                diag_sim0, diag_wall0, period_ticks, period_overruns = self.sim.t, now, 0, 0
                worst_lag = worst_lead = 0.0
            if self._paused:
                if now >= next_diag and self.context.ok():  # still reporting, and saying paused
                    self._diagnostics(self._stats(0.0, rtf, 0.0, ticks, overruns, dropped, 0, 0.0, 0.0, 0.0))
                    next_diag = now + 1.0 / float(self.get_parameter("diagnostics_rate").value)
                self._restart_clock = True
                time.sleep(0.01)
                continue
            tick += 1
            if rtf > 0:
                target = sim0 + tick * period
                steps = int(round((target - self.sim.t) / self.sim.dt))
                steps = min(steps, CATCH_UP_TICKS * max(1, int(round(period / self.sim.dt))))
            else:
                steps = max(1, int(round(period / self.sim.dt)))
            try:
                with self._lock:
                    tr = self.sim.step(max(steps, 0), max(steps, 1)) if steps > 0 else None
                    if tr is not None:
                        self._publish(tr)
            except RuntimeError:  # RCLError and kin: the context went away under us, shutting down
                if self.context.ok():
                    raise
                break
            ticks += 1
            period_ticks += 1
            now = time.monotonic()
            if rtf > 0:
                deadline = wall0 + tick * period / rtf
                lead = rtf * (deadline - now)  # simulated minus wall-clock time now
                worst_lag = max(worst_lag, -lead)
                worst_lead = max(worst_lead, lead)
                if now > deadline + period / rtf:  # a whole tick late: an overrun
                    overruns += 1
                    period_overruns += 1
                    if now - deadline > MAX_LAG_S:  # too far behind to catch up: give the lag up, say so
                        wall0, sim0, tick = now, self.sim.t, 0
                        dropped += 1
                    # otherwise the next tick runs at once and the loop catches up
                elif deadline > now:
                    time.sleep(deadline - now)
            if now >= next_diag and self.context.ok():
                wall = now - diag_wall0
                drift = (self.sim.t - sim0) - rtf * (now - wall0) if rtf > 0 else 0.0
                self._diagnostics(
                    self._stats(
                        (self.sim.t - diag_sim0) / wall if wall > 0 else 0.0,
                        rtf,
                        period_ticks / wall if wall > 0 else 0.0,
                        ticks,
                        overruns,
                        dropped,
                        period_overruns,
                        drift,
                        worst_lag,
                        worst_lead,
                    )
                )
                next_diag = now + 1.0 / float(self.get_parameter("diagnostics_rate").value)
                diag_sim0, diag_wall0, period_ticks, period_overruns = self.sim.t, now, 0, 0
                worst_lag = worst_lead = 0.0

    def _stats(
        self, achieved, target, tick_rate, ticks, overruns, dropped, period_overruns, drift, worst_lag, worst_lead
    ) -> dict:
        return {
            "achieved_rtf": achieved,
            "target_rtf": target,
            "tick_rate_hz": tick_rate,
            "ticks": ticks,
            "overruns": overruns,
            "dropped_tick_runs": dropped,
            "overruns_last_period": period_overruns,
            "sim_time_s": self.sim.t,
            "drift_ms": 1e3 * drift,
            "worst_lag_ms": 1e3 * worst_lag,
            "worst_lead_ms": 1e3 * worst_lead,
            "dropped_commands": self.dropped_commands,
        }


def main(argv: list[str] | None = None) -> int:
    return ros_main(SimulatorNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
