"""Real-time figures of the ROS system: simulator + driver + recorder for a minute.

    python bench/realtime.py [--seconds 60]

Starts the three nodes as separate processes as `bringup` does (the simulator paused
until the recorder has subscribed, and paused again a second before the stop, so the bag
can hold everything it published), lets them run, stops them with SIGINT, and reports
from the recorded /diagnostics: publish ticks against the 1 kHz schedule, the drift of
simulated time from the wall clock (sampled at each report, and its worst at any tick's
end), the achieved real-time factor, overruns; the CPU each process used; and the
recorder's message counts against what the simulator published.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rclpy.serialization import deserialize_message

from microwalk_ros.io.bag import read_messages
from microwalk_ros.ros.bringup import pause_before_stop, start_when_recorded


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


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
    cpu0 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
    t0 = time.monotonic()
    time.sleep(args.seconds)
    wall = time.monotonic() - t0
    cpu = {n: (cpu_seconds(p.pid) - cpu0[n]) / wall for n, p in procs.items()}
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
    for topic, _, _, data in read_messages(bag):
        recorded[topic] = recorded.get(topic, 0) + 1
        if topic == "/diagnostics":
            st = deserialize_message(data, DiagnosticArray).status[0]
            diags.append({kv.key: kv.value for kv in st.values})
    steady = diags[5:]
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


if __name__ == "__main__":
    main()
