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
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ..core.actuation import tripod_phases
from . import messages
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
}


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
        self.add_on_set_parameters_callback(self._on_parameters)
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
        if not (isinstance(v["legs"], int) and v["legs"] >= 2 and v["legs"] % 2 == 0):
            raise ValueError(f"legs must be an even number >= 2, got {v['legs']!r}")
        for name in ("frequency", "amplitude", "offset", "duty", "dwell", "lookahead", "republish_period"):
            if not math.isfinite(float(v[name])):
                raise ValueError(f"{name} must be finite")
        if not v["frequency"] > 0:
            raise ValueError(f"frequency must be > 0 Hz, got {v['frequency']}")
        if v["amplitude"] < 0:
            raise ValueError(f"amplitude must be >= 0 V, got {v['amplitude']}")
        if not 0 < v["duty"] < 1:
            raise ValueError(f"duty must be in (0, 1), got {v['duty']}")
        if not v["dwell"] > 0 or not v["lookahead"] > 0 or not v["republish_period"] > 0:
            raise ValueError("dwell, lookahead and republish_period must be > 0 s")
        if v["output"] == "segments" and v["lookahead"] <= v["republish_period"]:
            raise ValueError("lookahead must exceed republish_period, or edges would be missed")
        phases = list(v["phases"])
        if phases != [0.0] and len(phases) != v["legs"]:
            raise ValueError(f"phases must hold one value per leg ({v['legs']}), or be [0.0] for the tripod gait")
        if v["mode"] == "sweep":
            vals = list(v["sweep_values"])
            if not vals or not all(math.isfinite(x) for x in vals):
                raise ValueError("sweep_values must be a non-empty list of finite numbers")
            if v["sweep_variable"] == "frequency" and min(vals) <= 0:
                raise ValueError("sweep_values: frequencies must be > 0 Hz")
            if v["sweep_variable"] == "amplitude" and min(vals) < 0:
                raise ValueError("sweep_values: amplitudes must be >= 0 V")

    def _on_parameters(self, params: list[Parameter]) -> SetParametersResult:
        try:
            self._check(self._values({p.name: p.value for p in params}))
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._last_key = None  # publish the change at the next tick
        if any(p.name in ("mode", "sweep_values", "sweep_variable", "dwell") for p in params):
            self.sweep_start = None
        return SetParametersResult(successful=True)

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

    def segments(self, freq, amp, off, duty, phases) -> JointTrajectory:
        """Every switching instant of every leg over the look-ahead window, as trajectory points."""
        start = self.now_s()
        end = start + float(self.get_parameter("lookahead").value)
        edges = {start}
        for p in phases:
            for n in range(math.floor(start * freq - p) - 1, math.ceil(end * freq - p) + 1):
                for frac in (0.0, duty):
                    te = (n + frac + p) / freq
                    if start < te < end:
                        edges.add(te)
        times = sorted(edges)
        msg = JointTrajectory()
        msg.header.stamp = messages.stamp(start)
        msg.joint_names = messages.leg_names(len(phases))
        for i, te in enumerate(times):
            pt = JointTrajectoryPoint()
            volts = []
            probe = 0.5 * (te + times[i + 1]) if i + 1 < len(times) else te + 0.25 / freq * min(duty, 1 - duty)
            for p in phases:
                s = (probe * freq - p) % 1.0
                volts.append(off + (amp if s < duty else -amp))
            pt.positions = volts
            dt = te - start
            pt.time_from_start = messages.duration(dt)
            msg.points.append(pt)
        return msg


def main(argv: list[str] | None = None) -> int:
    return ros_main(DriverNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
