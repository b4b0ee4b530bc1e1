"""Real-time figures of the ROS system: simulator + driver + recorder for a minute.

    python bench/realtime.py [--seconds 60]

Starts the three nodes as separate processes as `bringup` does (the simulator paused
until the recorder has subscribed, and paused again a second before the stop, so the bag
can hold everything it published), lets them run, stops them with SIGINT, and reports
from the recorded /diagnostics: publish ticks against the 1 kHz schedule, the drift of
simulated time from the wall clock (sampled at each report, and its worst at any tick's
end), the achieved real-time factor, overruns; the CPU each process used; and the
recorder's message counts against what the simulator published; and the CPU time the
hypervisor stole from this virtual machine (``/proc/stat``'s steal) in each report's
period, against whether that period had a tick end more than 1 ms late.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from bisect import bisect_left, bisect_right
from pathlib import Path

from rclpy.serialization import deserialize_message

from microwalk_ros.io.bag import read_messages
from microwalk_ros.ros.bringup import pause_before_stop, start_when_recorded


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def steal_jiffies() -> int | None:
    """CPU time, over all vCPUs, the hypervisor ran other guests while this VM wanted to run."""
    fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
    return int(fields[8]) if fields[0] == "cpu" and len(fields) > 8 else None


class StealSampler(threading.Thread):
    """``(time_ns, steal jiffies)`` every 50 ms, on the clock the recorder stamps messages with."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.samples: list[tuple[int, int]] = []
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.wait(0.05):
            jiffies = steal_jiffies()
            if jiffies is None:
                return
            self.samples.append((time.time_ns(), jiffies))

    def stolen_ms(self, t0_ns: int, t1_ns: int) -> float:
        """Steal between the last sample at or before ``t0_ns`` and the first at or after ``t1_ns``."""
        times = [t for t, _ in self.samples]
        i, k = max(0, bisect_right(times, t0_ns) - 1), min(len(times) - 1, bisect_left(times, t1_ns))
        return (self.samples[k][1] - self.samples[i][1]) * 1e3 / os.sysconf("SC_CLK_TCK") if k > i else 0.0


def main() -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    env = dict(
        os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "61")
    )
    bag = Path(tempfile.mkdtemp(prefix="microwalk-rt-")) / "bag"
    py = [sys.executable, "-m"]
    procs = {
        "recorder": subprocess.Popen(
            py + ["microwalk_ros.ros.recorder_node", "--ros-args", "-p", f"output:={bag}"],
            env=env,
            stderr=subprocess.PIPE,
            text=True,
        ),
    }
    time.sleep(1.0)
    procs["simulator"] = subprocess.Popen(
        py + ["microwalk_ros.ros.simulator_node", "--ros-args", "-p", "start_paused:=true"],
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    procs["driver"] = subprocess.Popen(
        py + ["microwalk_ros.ros.driver_node"], env=env, stderr=subprocess.PIPE, text=True
    )
    os.environ.update(env)  # the start and stop helpers' own nodes join the same domain
    if not start_when_recorded(procs, timeout_s=120.0):
        raise SystemExit("the recorder did not subscribe to the simulator")
    time.sleep(5.0)  # settle: the first diagnostics reports are skipped anyway
    steal = StealSampler()
    steal.start()
    cpu0 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
    t0 = time.monotonic()
    time.sleep(args.seconds)
    wall = time.monotonic() - t0
    cpu = {n: (cpu_seconds(p.pid) - cpu0[n]) / wall for n, p in procs.items()}
    steal.stop.set()
    pause_before_stop()
    errs = {}
    for name in ("driver", "simulator", "recorder"):
        procs[name].send_signal(signal.SIGINT)
        errs[name] = procs[name].communicate(timeout=30)[1]
    published = json.loads(
        next(x for x in errs["simulator"].splitlines() if x.startswith("simulator: published ")).split("published ", 1)[
            1
        ]
    )
    diags, recorded = [], {}
    for topic, _, log_ns, data in read_messages(bag):
        recorded[topic] = recorded.get(topic, 0) + 1
        if topic == "/diagnostics":
            st = deserialize_message(data, DiagnosticArray).status[0]
            diags.append({kv.key: kv.value for kv in st.values} | {"log_ns": log_ns})
    running = [d for d in diags if d.get("paused") != "True"]  # reports while paused say 0
    steady = running[5:]
    ticks = int(steady[-1]["ticks"]) - int(steady[0]["ticks"])
    sim_span = float(steady[-1]["sim_time_s"]) - float(steady[0]["sim_time_s"])
    print(f"window: {sim_span:.1f} s simulated over {len(steady)} diagnostics reports")
    print(
        f"publish ticks: {ticks} of {sim_span * 1000:.0f} scheduled at 1 kHz ({100 * ticks / (sim_span * 1000):.2f} %)"
    )
    overruns = int(steady[-1]["overruns"]) - int(steady[0]["overruns"])
    print(f"overruns (ticks ending a period or more behind the wall clock): {overruns} ({100 * overruns / ticks:.2f}%)")
    sampled = max(abs(float(d["drift_ms"])) for d in steady)
    print(f"drift of simulated from wall time, sampled once a report: max |{sampled:.3f}| ms")
    print(
        f"drift at every tick's end: worst lag {max(float(d['worst_lag_ms']) for d in steady[1:]):.3f} ms, "
        f"worst lead {max(float(d['worst_lead_ms']) for d in steady[1:]):.3f} ms; reports whose worst lag stayed "
        f"within 1 ms: {sum(float(d['worst_lag_ms']) < 1.0 for d in steady[1:])} of {len(steady) - 1}"
    )
    print(
        f"achieved real-time factor: {min(float(d['achieved_rtf']) for d in steady):.4f} to "
        f"{max(float(d['achieved_rtf']) for d in steady):.4f}"
    )
    print("CPU (cores): " + ", ".join(f"{n} {c:.2f}" for n, c in cpu.items()))
    lost = {t: n - recorded.get(t, 0) for t, n in published.items() if n != recorded.get(t, 0)}
    print(
        f"messages: simulator published {sum(published.values())}, bag holds "
        f"{sum(recorded.get(t, 0) for t in published)} of them; differences {lost or 'none'}"
    )
    print(f"recorder: {errs['recorder'].strip().splitlines()[-1]}")
    periods = [
        (float(d["worst_lag_ms"]) >= 1.0, steal.stolen_ms(p["log_ns"], d["log_ns"]))
        for p, d in zip(steady[:-1], steady[1:], strict=True)
        if steal.samples and steal.samples[0][0] <= p["log_ns"] and d["log_ns"] <= steal.samples[-1][0]
    ]
    if periods:
        late = [ms for is_late, ms in periods if is_late]
        other = [ms for is_late, ms in periods if not is_late]
        print(
            f"CPU stolen by the hypervisor (/proc/stat steal, both vCPUs) in the {len(periods)} report periods it "
            f"covers: {sum(late) + sum(other):.0f} ms; periods with a tick over 1 ms late: "
            f"{sum(ms > 0 for ms in late)} of {len(late)} had steal ({sum(late):.0f} ms); the others "
            f"{sum(ms > 0 for ms in other)} of {len(other)} ({sum(other):.0f} ms)"
        )


if __name__ == "__main__":
    main()
