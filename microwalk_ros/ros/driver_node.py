"""``driver``: square-wave actuation for the simulator, fixed or swept, changeable at run time.

By default the driver publishes a waveform *description* (``/microwalk/drive/square``,
latched and repeated every ``republish_period``); the simulator places every edge at its
exact simulated instant. With ``output: segments`` it publishes timestamped look-ahead
segments (``/microwalk/drive/segments``) instead. ``mode: sweep`` steps through
``sweep_values`` of ``sweep_variable`` (frequency or amplitude), ``dwell`` simulated
seconds each, as the paper's experiments did.
"""

from __future__ import annotations

import math

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory

from ..core.actuation import SquareWave, levels, tripod_phases
from . import messages, trajectory_cdr
from .commands import DEFAULT_MAX_VOLTAGE_V, CommandError, Limits, check_square
from .runtime import declare, qos_profile, ros_main

LATCHED = messages.Qos(reliability="reliable", durability="transient_local", depth=1)
PARAMETERS = {
    "legs": (6, "number of legs driven"),
    "frequency": (130.0, "drive frequency (Hz)"),
    "amplitude": (30.0, "square-wave amplitude (V)"),
    "offset": (0.0, "square-wave offset (V)"),
    "duty": (0.5, "fraction of the period at offset + amplitude"),
    "phases": ([0.0], "per-leg phase (fraction of a period); [0.0] = the tripod gait"),
    "mode": ("fixed", "fixed or sweep"),
    "sweep_variable": ("frequency", "frequency or amplitude"),
    "sweep_values": ([100.0, 120.0, 140.0], "values stepped through in sweep mode"),
    "dwell": (5.0, "simulated seconds per sweep value"),
    "output": ("square", "square (waveform description) or segments (timestamped look-ahead)"),
    "lookahead": (0.2, "segments: simulated seconds covered by each message"),
    "republish_period": (0.05, "seconds between messages (simulated time)"),
    "max_voltage": (DEFAULT_MAX_VOLTAGE_V, "drives with amplitude + |offset| above this are refused (the simulator's)"),
    "time_step": (0.0, "the simulator's time step (s) to check frequencies against; 0 = leave it to the simulator"),
}
# segments carry every switching edge as a trajectory point; 96 000 a second (a 12 kHz
# tripod, near the simulator's highest frequency) hold real time on two cores, and a
# configuration past this bound is a mistake (use square, whose edges the simulator places)
MAX_SEGMENT_POINTS_PER_S = 200_000.0
MAX_LEGS = 1000  # a command for more is a typo (mm_scale, the largest shipped robot, has 30)
REPUBLISH_PERIOD_S = (1e-3, 3600.0)  # a timer faster than the simulator's 1 kHz ticks only spins
DRIVE_NAMES = ("amplitude", "offset", "frequency", "duty", "phases")


class DriverNode(Node):
    def __init__(self, context=None, **overrides) -> None:
        overrides.setdefault("use_sim_time", True)
        super().__init__(
            "microwalk_driver",
            context=context,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        for name, (default, text) in PARAMETERS.items():
            declare(self, name, default, ParameterDescriptor(description=text))
        self._check(self._values())
        self.add_on_set_parameters_callback(self._on_parameters)  # validates
        self.add_post_set_parameters_callback(self._after_parameters)  # applies
        self.square_pub = self.create_publisher(Float64MultiArray, "/microwalk/drive/square", qos_profile(LATCHED))
        self.segments_pub = self.create_publisher(JointTrajectory, "/microwalk/drive/segments", 10)
        self.sweep_start: float | None = None
        self.published = 0
        self._last_key = None
        self.timer = self.create_timer(float(self.get_parameter("republish_period").value), self._tick)
        self._tick()  # at once: a latched description reaches a simulator that has not started its clock

    def _values(self, changes: dict | None = None) -> dict:
        v = {n: self.get_parameter(n).value for n in PARAMETERS}
        v.update(changes or {})
        return v

    @staticmethod
    def _check(v: dict) -> None:
        """Raise ValueError naming the parameter when a set of values is invalid."""
        if v["mode"] not in ("fixed", "sweep"):
            raise ValueError(f"mode must be 'fixed' or 'sweep', got {v['mode']!r}")
        if v["output"] not in ("square", "segments"):
            raise ValueError(f"output must be 'square' or 'segments', got {v['output']!r}")
        if v["sweep_variable"] not in ("frequency", "amplitude"):
            raise ValueError(f"sweep_variable must be 'frequency' or 'amplitude', got {v['sweep_variable']!r}")
        if not (isinstance(v["legs"], int) and 2 <= v["legs"] <= MAX_LEGS and v["legs"] % 2 == 0):
            raise ValueError(f"legs must be an even number from 2 to {MAX_LEGS}, got {v['legs']!r}")
        for name in ("dwell", "lookahead", "republish_period", "max_voltage", "time_step"):
            if not math.isfinite(float(v[name])):
                raise ValueError(f"{name} must be finite")
        if not v["dwell"] > 0 or not v["lookahead"] > 0 or not v["republish_period"] > 0:
            raise ValueError("dwell, lookahead and republish_period must be > 0 s")
        if v["max_voltage"] < 0 or v["time_step"] < 0:
            raise ValueError("max_voltage and time_step must be >= 0")
        lo, hi = REPUBLISH_PERIOD_S
        if not lo <= v["republish_period"] <= hi:
            raise ValueError(f"republish_period must be within {lo:g}-{hi:g} s, got {v['republish_period']:g}")
        horizon = Limits().horizon_s
        if v["output"] == "segments" and v["lookahead"] > horizon:
            raise ValueError(
                f"lookahead must be <= {horizon:g} s: the simulator refuses segments further ahead, got "
                f"{v['lookahead']:g}"
            )
        if v["output"] == "segments" and v["lookahead"] <= v["republish_period"]:
            raise ValueError("lookahead must exceed republish_period, or edges would be missed")
        phases = list(v["phases"])
        if phases != [0.0] and len(phases) != v["legs"]:
            raise ValueError(f"phases must hold one value per leg ({v['legs']}), or be [0.0] for the tripod gait")
        if v["mode"] == "sweep":
            vals = list(v["sweep_values"])
            if not vals or not all(math.isfinite(x) for x in vals):
                raise ValueError("sweep_values must be a non-empty list of finite numbers")
        limits = Limits(float(v["max_voltage"]), float(v["time_step"]) or None)
        drives = [(float(v["frequency"]), float(v["amplitude"]))]
        if v["mode"] == "sweep":
            drives = [(x, drives[0][1]) if v["sweep_variable"] == "frequency" else (drives[0][0], x) for x in vals]
        for freq, amp in drives:
            for p in phases:
                try:  # the simulator's own check of a square-wave drive
                    check_square(
                        amp, float(v["offset"]), freq, float(v["duty"]), float(p), limits, "driver", DRIVE_NAMES
                    )
                except CommandError as exc:
                    where = " (a sweep value)" if v["mode"] == "sweep" else ""
                    raise ValueError(f"{str(exc).removeprefix('driver: ')}{where}") from None
            if v["output"] == "segments":
                n_phase = len(
                    {round(float(p) % 1.0, 12) for p in phases}
                    | {round((float(p) + float(v["duty"])) % 1.0, 12) for p in phases}
                )
                per_s = freq * n_phase * float(v["lookahead"]) / float(v["republish_period"])
                if per_s > MAX_SEGMENT_POINTS_PER_S:
                    raise ValueError(
                        f"segments at {freq:g} Hz would carry {per_s:.0f} points a second (more than "
                        f"{MAX_SEGMENT_POINTS_PER_S:.0f}): shorten lookahead, lengthen republish_period, "
                        "or use output:=square, whose edges the simulator places itself"
                    )

    def _on_parameters(self, params: list[Parameter]) -> SetParametersResult:
        try:
            self._check(self._values({p.name: p.value for p in params}))
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._last_key = None  # publish the change at the next tick
        if any(p.name in ("mode", "sweep_values", "sweep_variable", "dwell") for p in params):
            self.sweep_start = None
        return SetParametersResult(successful=True)

    def _after_parameters(self, params: list[Parameter]) -> None:
        """Apply an accepted change: a new republish period restarts the timer at it."""
        for p in params:
            if p.name == "republish_period":
                self.timer.timer_period_ns = int(round(float(p.value) * 1e9))

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def current(self) -> tuple[float, float, float, float, np.ndarray]:
        """(frequency, amplitude, offset, duty, phases) in force now, sweep included."""
        v = self._values()
        freq, amp = float(v["frequency"]), float(v["amplitude"])
        if v["mode"] == "sweep":
            if self.sweep_start is None:
                self.sweep_start = self.now_s()
            k = min(int((self.now_s() - self.sweep_start) / float(v["dwell"])), len(v["sweep_values"]) - 1)
            value = float(v["sweep_values"][k])
            freq, amp = (value, amp) if v["sweep_variable"] == "frequency" else (freq, value)
        phases = np.array(v["phases"], dtype=float)
        if list(phases) == [0.0]:
            phases = tripod_phases(int(v["legs"]))
        return freq, amp, float(v["offset"]), float(v["duty"]), phases

    def _tick(self) -> None:
        freq, amp, off, duty, phases = self.current()
        if self.get_parameter("output").value == "square":
            msg = Float64MultiArray()
            msg.layout.dim = [
                MultiArrayDimension(label="legs", size=len(phases), stride=5 * len(phases)),
                MultiArrayDimension(label="amplitude_v,offset_v,frequency_hz,duty,phase", size=5, stride=5),
            ]
            msg.data = [float(x) for p in phases for x in (amp, off, freq, duty, p)]
            self.square_pub.publish(msg)
        else:
            self.segments_pub.publish(self.segments(freq, amp, off, duty, phases))
        self.published += 1

    def segments(self, freq, amp, off, duty, phases) -> bytes:
        """Every switching instant of every leg over the look-ahead window, as a JointTrajectory's CDR.

        Each point holds every leg's level from its instant on, as the simulator's kernel
        evaluates the square wave there (right-continuous at an edge). The bytes are built
        with numpy (trajectory_cdr) and published raw: one rclpy object per point cost
        about 25 us, and as many again to read on the simulator's side.
        """
        start = self.now_s()
        end = start + float(self.get_parameter("lookahead").value)
        phases = np.asarray(phases, dtype=float)
        n = np.arange(math.floor(start * freq - phases.max()) - 1, math.ceil(end * freq - phases.min()) + 2)
        edges = (n[:, None, None] + np.array([0.0, duty])[None, :, None] + phases[None, None, :]) / freq
        edges = edges.ravel()
        times = np.unique(np.concatenate([[start], edges[(edges > start) & (edges < end)]]))
        waves = [SquareWave(amp, freq, off, duty, float(p) % 1.0) for p in phases]
        volts = np.stack([levels(w, times) for w in waves], axis=1)
        return trajectory_cdr.encode(start, messages.leg_names(len(phases)), times - start, volts)


def main(argv: list[str] | None = None) -> int:
    return ros_main(DriverNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
