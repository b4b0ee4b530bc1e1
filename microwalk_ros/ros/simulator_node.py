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
from ..core.realtime import TickClock
from ..core.simulation import COMPILE_NOTICE, Simulation
from ..core.summary import footfall_gap_s
from ..io.config import ConfigError
from ..studies import live
from ..studies.live import SimulationSettings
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
MAX_SLEEP_S = 0.05  # the longest the tick thread sleeps without looking at its parameters and a stop
CATCH_UP_TICKS = 10  # a late tick advances at most this many periods, so none holds the loop for long
COMMAND_QOS = messages.Qos(reliability="reliable", durability="volatile", depth=10)  # accepts latched publishers too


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
    "time_step": (
        0.0,
        "model time step in s; 0 = the longest converged step for the drive in force (it follows the drive, "
        "dividing the publish period; voltage tables run at the robot config's time_step); else at least 1e-8 s",
        (0.0, 1e-3),
    ),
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
READ_ONLY = ("thread_priority", "start_paused")  # read at start (pause and resume with ~/pause)
RATES = ("publish_rate", "clock_rate", "pose_rate", "foot_twist_rate", "marker_rate")  # publish_rate first
STRUCTURAL = SimulationSettings.names()  # changing any rebuilds the simulation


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
        self._checked = None  # (settings, live.Prepared) of the last structural change accepted
        self.rejected_commands = 0
        self.last_rejection = ""
        self.tick_thread_priority = 0  # SCHED_FIFO priority in effect (0: normal scheduling)
        self.counts: dict[str, int] = {}
        self.pubs: dict = {}
        self.dropped_commands = 0
        # an accepted change not yet applied: (settings, its time step, the model it was validated with)
        self._pending: tuple | None = None
        settings = self._settings()
        try:
            prepared = live.check(settings)
            problem = self._check_rates({}, prepared.exp.run.time_step_s)
            if problem:
                raise ValueError(problem)
            self._build(settings, live.build(prepared))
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
        self.add_on_set_parameters_callback(self._on_parameters)  # validates
        self.add_post_set_parameters_callback(self._after_parameters)  # applies
        self._thread = threading.Thread(target=self._loop, name="microwalk-sim", daemon=True)

    def _compile(self) -> None:
        """Compile the kernel before anything is published or the clock starts."""
        log = self.get_logger()
        log.info(COMPILE_NOTICE)
        seconds = self.sim.compile()
        log.info(f"kernels ready in {seconds:.1f} s")

    # ---- configuration ---------------------------------------------------------------
    def _settings(self, changes: dict | None = None) -> SimulationSettings:
        values = {n: self.get_parameter(n).value for n in STRUCTURAL}
        values.update(changes or {})
        values["effects"] = tuple(values["effects"])
        return SimulationSettings(**values)

    def _build(self, settings: SimulationSettings, built: live.Built, previous: SimulationSettings | None = None):
        """Take ``built`` as the simulation; with ``previous`` (a change at run time) its run goes on.

        A run-time rebuild keeps the simulated time, the planar pose and odometer (unless
        the change sets ``initial_*``, which places the robot there) and the drive (when the
        new model has as many legs and its step resolves it): :func:`live.carry_over`.
        """
        sim, cfg, effects = built
        with self._lock:
            waves = sim.waveforms if previous is None else self.sim.waveforms
            step = live.time_step_for(cfg, settings, waves, self._rates())
            if previous is not None:
                problem = live.carry_over(sim, self.sim, settings.places(previous), step)
                if problem:
                    self.get_logger().warning(f"the drive in force cannot run on the new model ({problem}); legs idle")
            else:
                sim.set_waveforms(waves, time_step_s=step)
            self.sim, self.cfg, self.settings, self.effects = sim, cfg, settings, effects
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
        """What commands are checked against: the voltage bound and the shortest step the node runs at."""
        step = live.reference_step(self.cfg, self.settings)
        return Limits(max_voltage_v=float(self.get_parameter("max_voltage").value), time_step_s=step)

    def _rates(self, changes: dict | None = None) -> list[float]:
        """The topics' rates (publish_rate first), with ``changes`` not yet in force."""
        return [float((changes or {}).get(n, self.get_parameter(n).value)) for n in RATES]

    def _set_drive(self, sim: Simulation, waves: list) -> None:
        """Drive ``sim`` (the simulation in force, the lock held) with ``waves`` at their live step."""
        sim.set_waveforms(waves, time_step_s=live.time_step_for(self.cfg, self.settings, waves, self._rates()))

    def _restep(self) -> None:
        """Run the drive in force at its live step now (after the rates or ``time_step`` changed).

        The state goes on; a fixed ``time_step`` too long for the drive idles the legs, as a
        rebuild does.
        """
        sim = self.sim
        sim.model_at(live.time_step_for(self.cfg, self.settings, sim.waveforms, self._rates()))  # unlocked
        with self._lock:
            try:
                self._set_drive(self.sim, self.sim.waveforms)
                return
            except ValueError as exc:
                problem = exc
            try:
                self._set_drive(self.sim, [SquareWave(0.0, self.cfg.nominal_frequency_hz)] * self.sim.model.n_legs)
            except ValueError as exc:  # not even the idle drive: the step stays as it was
                self.get_logger().error(f"the new step cannot run this robot ({exc}); keeping {self.sim.dt:g} s")
                return
            self.get_logger().warning(f"the drive in force cannot run at the new step ({problem}); legs idle")
            self.tables = None

    def _check_rates(self, changes: dict, time_step_s: float) -> str | None:
        """Why the publishing rates cannot hold with the model's step (None: they can)."""
        rate = dict(zip(RATES, self._rates(changes), strict=True))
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
        """Validate a change as a whole, cheaply: the model is built after it is accepted.

        A structural change is checked without assembling its model (:func:`live.check`:
        the robot file, the effects parsed and applied, the DOFs), and the publishing
        rates against its step; every failure of a user's robot file or effect module is
        a rejection with its reason.
        """
        changes = {p.name: p.value for p in params}
        structural = {k: v for k, v in changes.items() if k in STRUCTURAL}
        try:
            candidate = self._settings(structural)
            time_step = None
            if structural:
                prepared = live.check(candidate)
                self._checked = (candidate, prepared)  # the post-set callback builds from it, unchecked again
                time_step = prepared.exp.run.time_step_s
            elif any(k in RATES for k in changes):
                time_step = self._pending[1] if self._rebuild_requested else self.limits().time_step_s
            if time_step is not None:
                problem = self._check_rates(changes, time_step)
                if problem:
                    return SetParametersResult(successful=False, reason=problem)
        except Exception as exc:  # noqa: BLE001 - a user's robot file or effect module may raise anything
            reason = str(exc) if isinstance(exc, (ValueError, ConfigError)) else f"{type(exc).__name__}: {exc}"
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _after_parameters(self, params: list[Parameter]) -> None:
        """Apply an accepted change: a structural one builds its model for the tick thread to take
        between ticks; a change of the step alone, or of the rates, resteps the model in force."""
        if not any(p.name in STRUCTURAL for p in params):
            if any(p.name in RATES for p in params) and not self._rebuild_requested:
                self._restep()  # the live step divides the publish period and serves every rate
            return
        settings = self._settings()
        checked = self._checked
        self._checked = None
        if not self._rebuild_requested and settings.only_the_step_differs(self.settings):
            with self._lock:
                self.settings = settings
            self._restep()
            return
        try:
            built = live.build(checked[1] if checked is not None and checked[0] == settings else settings)
        except Exception as exc:  # noqa: BLE001 - checked already: keep running on the old model regardless
            self.get_logger().error(f"the accepted change cannot be built, keeping the old model: {exc}")
            return
        built.sim.model_at(live.time_step_for(built.cfg, settings, self.sim.waveforms, self._rates()))  # unlocked
        # one object: the tick thread reads it whole
        self._pending = (settings, live.reference_step(built.cfg, settings), built)
        self._rebuild_requested = True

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
            sim.model_at(live.time_step_for(self.cfg, self.settings, waves, self._rates()))  # assembled unlocked
            with self._lock:
                if self.sim is not sim:
                    raise CommandError("square: the model was rebuilt while the command was checked; send it again")
                self._set_drive(self.sim, waves)
                self.tables = None
                self._drive_frequency = max(w.frequency_hz for w in waves)
        except (CommandError, ValueError) as exc:
            self._reject(exc)

    def _through_effects(self, wave: SquareWave, sim: Simulation) -> SquareWave:
        return live.through_effects(wave, sim, self.settings, self.effects)

    def _ensure_tables(self) -> list[LegTable]:
        if self.tables is None:
            self.tables = [table_from(w, self.sim.t) for w in self.sim.waveforms]
        return self.tables

    def _apply_tables(self) -> None:
        for tb in self.tables:
            tb.prune(self.sim.t)
        self._set_drive(self.sim, [tb.wave() for tb in self.tables])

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
        gap = footfall_gap_s(self._drive_frequency)
        for ev in tr.events:  # footfalls: the first impact of each bounce sequence
            j = int(ev[1])
            if ev[0] - self._last_footfall[j] > gap:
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
            "dropped_commands": self.dropped_commands,
            "paused": self._paused,
            "tick_thread_priority": self.tick_thread_priority,
            "time_step_s": self.sim.dt,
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

    def _take_pending(self) -> None:
        """Between ticks: switch to the model an accepted change built (simulated time goes on)."""
        pending = self._pending
        try:
            self._build(pending[0], pending[2], previous=self.settings)
        except Exception as exc:  # noqa: BLE001 - validated already; keep running regardless
            self.get_logger().error(f"rebuild failed, keeping the old model: {exc}")
        if self._pending is pending:  # (a change accepted meanwhile is taken next)
            self._rebuild_requested = False
        self._restart_clock = True

    def _rtf(self) -> float:
        return float(self.get_parameter("real_time_factor").value)

    def _run_loop(self) -> None:
        self._prioritise()
        clock = TickClock(CATCH_UP_TICKS, MAX_LAG_S)
        self._restart_clock = True
        next_diag = time.monotonic()
        clock_key = None  # (publish_rate, real_time_factor) the deadlines were laid out with
        while self._running and self.context.ok():
            if self._rebuild_requested:
                self._take_pending()
            rate = float(self.get_parameter("publish_rate").value)
            rtf = self._rtf()
            period = 1.0 / rate
            if (rate, rtf) != clock_key:  # new deadlines from here on: simulated time stays continuous
                clock_key = (rate, rtf)
                self._restart_clock = True
            now = time.monotonic()
            if self._restart_clock:
                self._restart_clock = False
                clock.restart(now, self.sim.t)
            if self._paused:
                if now >= next_diag and self.context.ok():  # still reporting, and saying paused
                    self._diagnostics(clock.paused_figures(self.sim.t, rtf))
                    next_diag = now + 1.0 / float(self.get_parameter("diagnostics_rate").value)
                self._restart_clock = True
                time.sleep(0.01)
                continue
            steps = clock.steps(self.sim.t, self.sim.dt, period, rtf)
            try:
                with self._lock:
                    tr = self.sim.step(max(steps, 0), max(steps, 1)) if steps > 0 else None
                    if tr is not None:
                        self._publish(tr)
            except RuntimeError:  # RCLError and kin: the context went away under us, shutting down
                if self.context.ok():
                    raise
                break
            now = time.monotonic()
            next_tick = now + clock.ticked(now, self.sim.t, period, rtf)
            while True:  # to the next tick, in slices: a slow motion's long wait still sees changes and a stop
                if now >= next_diag and self.context.ok():
                    self._diagnostics(clock.figures(now, self.sim.t, rtf))
                    next_diag = now + 1.0 / float(self.get_parameter("diagnostics_rate").value)
                left = next_tick - now
                if left <= 0 or not self._running or self._paused or self._rebuild_requested:
                    break
                if left > MAX_SLEEP_S and (float(self.get_parameter("publish_rate").value), self._rtf()) != clock_key:
                    break  # new deadlines at the loop's top
                time.sleep(max(min(left, next_diag - now, MAX_SLEEP_S), 0.0))
                now = time.monotonic()


def main(argv: list[str] | None = None) -> int:
    return ros_main(SimulatorNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
