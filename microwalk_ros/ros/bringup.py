"""``bringup``: simulator, driver and recorder together for a while, then the speed walked.

``ros2 launch`` is not available everywhere, so this starts the three nodes as separate
processes (separate interpreters: no shared GIL), waits ``--duration`` seconds, stops
them with SIGINT (the recorder closes its bag), and prints where the bag went and the
speed the robot walked, from the recorded odometry. The simulator starts paused and runs
once the recorder has subscribed, so the bag holds everything it published. ``launch/microwalk.launch.py`` does
the same on a full ROS 2 install.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

from .runtime import local_dds_defaults


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as every error here
        print(f"bringup: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _signal_name(number: int) -> str:
    try:
        return signal.Signals(number).name
    except ValueError:
        return f"signal {number}"


def _ros_args(params: dict) -> list[str]:
    out = ["--ros-args"]
    for k, v in params.items():
        out += ["-p", f"{k}:={v}"]
    return out


def odometry_speed(bag: Path, skip_s: float = 0.5) -> tuple[float, int]:
    """Forward speed (mm/s) along the recorded path after ``skip_s``, and how many odometry messages the bag holds."""
    import numpy as np
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message

    from ..io.bag import read_messages
    from .messages import seconds

    t, s = [], []
    for topic, _, _, data in read_messages(bag):
        if topic == "/microwalk/odom":
            m = deserialize_message(data, Odometry)
            t.append(seconds(m.header.stamp))
            s.append((m.pose.pose.position.x, m.pose.pose.position.y))
    if len(t) < 2:
        return float("nan"), len(t)
    n = len(t)
    t, s = np.array(t), np.array(s)
    keep = t >= t[0] + min(skip_s, 0.5 * (t[-1] - t[0]))
    t, s = t[keep], s[keep]
    dist = np.sum(np.hypot(*np.diff(s, axis=0).T) * np.sign(np.diff(s[:, 0]) + 1e-30))
    return 1e3 * dist / (t[-1] - t[0]), n


class _Control:
    """One rclpy node for the whole run, un-pausing the simulator and pausing it again.

    The pause client is discovered once, before the run starts, so the simulator runs for
    ``--duration``, not for ``--duration`` plus a new node's discovery at the stop. rclpy's
    own signal handlers stay off: Ctrl-C stops ``bringup`` as any Python program.
    """

    def __init__(self) -> None:
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        from std_srvs.srv import SetBool

        self._rclpy = rclpy
        self._request = SetBool.Request
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("microwalk_bringup")
        self._pause = self.node.create_client(SetBool, "/microwalk_simulator/pause")

    def set_paused(self, paused: bool) -> bool:
        """Call the simulator's ~/pause service."""
        if not self._pause.wait_for_service(timeout_sec=30.0):
            print("bringup: error: the simulator's ~/pause service did not appear", file=sys.stderr)
            return False
        fut = self._pause.call_async(self._request(data=paused))
        self._rclpy.spin_until_future_complete(self.node, fut, timeout_sec=10.0)
        return bool(fut.done() and fut.result().success)

    def start_when_recorded(self, procs: dict, timeout_s: float) -> bool:
        """Wait until the recorder subscribes to the simulator's topics, then un-pause the simulator.

        The simulator starts paused, so the bag holds every message it publishes.
        """
        t_end = time.monotonic() + timeout_s
        topics = ("/microwalk/odom", "/microwalk/feet/state", "/clock")
        t_say = time.monotonic() + 30.0
        while time.monotonic() < t_end:
            if time.monotonic() > t_say:
                print("bringup: still waiting for the simulator and the recorder to start", file=sys.stderr)
                t_say += 30.0
            if any(p.poll() is not None for p in procs.values()):
                print("bringup: error: a node exited during start-up", file=sys.stderr)
                return False
            if all(self.node.count_subscribers(t) >= 1 for t in topics) and self._pause.service_is_ready():
                break
            self._rclpy.spin_once(self.node, timeout_sec=0.1)
        else:
            print(f"bringup: error: the recorder did not subscribe within {timeout_s:g} s", file=sys.stderr)
            return False
        time.sleep(0.5)  # let the recorder finish matching every topic
        return self.set_paused(False)

    def pause_before_stop(self) -> None:
        """Pause the simulator and give the recorder time to write what is in flight."""
        self.set_paused(True)
        time.sleep(1.0)

    def close(self) -> None:
        self.node.destroy_node()
        self._rclpy.try_shutdown()


# The nodes' start-up: seconds when the kernels are cached; a simulator that has to compile
# them itself (an unwritable numba cache) takes minutes.
START_TIMEOUT_S = 600.0


def compile_first(robot: str) -> None:
    """Compile the kernels here, before any node starts, so no clock starts on a compile."""
    from ..core.simulation import COMPILE_NOTICE
    from ..io.config import load_robot
    from ..studies.conditions import compile_kernels

    print(f"bringup: {COMPILE_NOTICE}", file=sys.stderr, flush=True)
    seconds = compile_kernels(load_robot(robot))
    print(f"bringup: kernels ready in {seconds:.1f} s", file=sys.stderr, flush=True)


def check(args: argparse.Namespace, out: Path) -> str | None:
    """What is wrong with the options, found before any node starts (None: nothing)."""
    from ..core.actuation import SquareWave, resolution_error
    from ..io.config import ConfigError, load_robot, surface
    from .commands import CommandError, Limits, check_square
    from .simulator_node import PARAMETERS

    rtf_max = PARAMETERS["real_time_factor"][2][1]
    volt_max = PARAMETERS["max_voltage"][0]  # the simulator rejects a drive above it
    bounds = [
        ("--duration", args.duration, args.duration > 0, "> 0"),
        ("--frequency", args.frequency, args.frequency > 0, "> 0 Hz"),
        ("--amplitude", args.amplitude, 0 <= args.amplitude <= volt_max, f"in [0, {volt_max:g}] V"),
        (
            "--real-time-factor",
            args.real_time_factor,
            0 <= args.real_time_factor <= rtf_max,
            f"in [0, {rtf_max:g}] (0: as fast as possible)",
        ),
    ]
    for name, value, ok, allowed in bounds:
        if not ok or value != value or value == float("inf"):
            return f"{name} must be finite and {allowed}, got {value:g}"
    try:
        cfg = load_robot(args.robot)
        surface(args.surface)
    except ConfigError as exc:
        return str(exc)
    problem = resolution_error(SquareWave, args.frequency, cfg.time_step_s)
    if problem:
        return f"--frequency {problem}, {cfg.params.name}'s time step"
    try:  # the drive the driver will publish passes the simulator's own check
        check_square(
            args.amplitude,
            0.0,
            args.frequency,
            0.5,
            0.0,
            Limits(volt_max, cfg.time_step_s),
            "bringup",
            ("--amplitude", "offset", "--frequency", "duty", "phase"),
        )
    except CommandError as exc:
        return str(exc).removeprefix("bringup: ")
    if out.is_dir() and any(out.iterdir()):
        return f"{out} exists and is not empty"
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"--out {out}: cannot create its directory ({exc.strerror or exc})"
    if out.exists() and not out.is_dir():
        return f"--out {out}: is a file, not a bag directory"
    return None


def main(argv: list[str] | None = None) -> int:
    ap = _Parser(prog="bringup", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default="proto_80mm", help="robot config name or path to a robot YAML")
    ap.add_argument("--surface", default="wood", help="surface: a name from config/surfaces.yaml, or FILE.yaml:NAME")
    ap.add_argument("--frequency", type=float, default=130.0, help="drive frequency (Hz, > 0)")
    ap.add_argument("--amplitude", type=float, default=30.0, help="square-wave amplitude (V, 0 to max_voltage)")
    ap.add_argument("--duration", type=float, default=10.0, help="wall-clock seconds to run (> 0)")
    ap.add_argument("--real-time-factor", type=float, default=1.0, help="1 = real time, 0 = as fast as possible")
    ap.add_argument("--out", type=Path, default=None, help="bag directory (default: ./microwalk_<time>)")
    args = ap.parse_args(argv)
    out = args.out or Path(f"microwalk_{datetime.now().strftime('%Y_%m_%d-%H_%M_%S')}")
    problem = check(args, out)
    if problem:
        print(f"bringup: error: {problem}", file=sys.stderr)
        return 2
    compile_first(args.robot)
    local_dds_defaults()  # for this process's own node and the nodes it starts
    env = dict(os.environ)
    py = [sys.executable, "-m"]
    control = _Control()  # before the nodes: its DDS participant is discovered while they start
    procs = {
        "recorder": subprocess.Popen(
            py + ["microwalk_ros.ros.recorder_node"] + _ros_args({"output": str(out)}), env=env
        ),
    }
    procs["simulator"] = subprocess.Popen(
        py
        + ["microwalk_ros.ros.simulator_node"]
        + _ros_args(
            {
                "robot": args.robot,
                "surface": args.surface,
                "real_time_factor": args.real_time_factor,
                "start_paused": True,
            }
        ),
        env=env,
    )
    procs["driver"] = subprocess.Popen(
        py + ["microwalk_ros.ros.driver_node"] + _ros_args({"frequency": args.frequency, "amplitude": args.amplitude}),
        env=env,
    )
    code = 0
    try:
        if not control.start_when_recorded(procs, timeout_s=START_TIMEOUT_S):
            code = 1
        t_end = time.monotonic() + args.duration if code == 0 else 0
        while time.monotonic() < t_end:
            for name, p in procs.items():
                if p.poll() is not None:
                    print(f"bringup: error: {name} exited early with code {p.returncode}", file=sys.stderr)
                    code = 1
                    t_end = 0
            time.sleep(0.01)
    except KeyboardInterrupt:
        pass
    finally:
        if procs["simulator"].poll() is None:
            try:
                control.pause_before_stop()
            except Exception as exc:  # noqa: BLE001 - stopping goes on regardless
                print(f"bringup: could not pause the simulator before stopping: {exc}", file=sys.stderr)
        control.close()
        for name in ("driver", "simulator", "recorder"):
            if procs[name].poll() is None:
                procs[name].send_signal(signal.SIGINT)
        for name, p in procs.items():
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                print(f"bringup: error: the {name} did not stop within 20 s of SIGINT; killed", file=sys.stderr)
                p.kill()
                p.wait()
                code = code or 1
            else:
                if p.returncode < 0:  # a crash (a signal), which a clean stop never gives
                    print(f"bringup: error: the {name} ended by {_signal_name(-p.returncode)}", file=sys.stderr)
                    code = code or 1
    if not (out / "metadata.yaml").exists():
        print(f"bringup: error: no bag was closed at {out}", file=sys.stderr)
        return 1
    print(f"bag: {out.resolve()}")
    if code:
        return code
    speed, n = odometry_speed(out)
    if n < 2:
        print(f"bringup: error: the bag holds {n} odometry messages: the simulator published nothing", file=sys.stderr)
        return 1
    print(
        f"robot {args.robot} at {args.frequency:g} Hz, {args.amplitude:g} V on {args.surface}: "
        f"walked {speed:.3f} mm/s ({n} odometry messages)"
    )
    return code or procs["recorder"].returncode or 0


if __name__ == "__main__":
    raise SystemExit(main())
