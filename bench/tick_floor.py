"""The real-time floor of this machine: a bare 1 kHz loop, no ROS, no model, no other thread.

    python bench/tick_floor.py [--seconds 60] [--work-ms 0.4] [--load 0]

One thread sleeps to absolute 1 ms deadlines, as the simulator's tick thread does, under
SCHED_FIFO when allowed (as root, or with an rtprio limit), and busy-waits ``--work-ms``
of each tick (about what the simulator's tick costs). It counts the ticks that end more
than 1 ms behind their deadline, and the longest the busy-wait took (a thread that was
not run for a while shows it there). ``--load N`` runs N normal-priority busy processes
beside it, as the recorder, the driver and DDS load the machine in ``bench/realtime.py``.
What this loop cannot hold, no node on the machine can: it is the floor under the
simulator's per-tick figures.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import time


def _spin() -> None:
    while True:
        pass


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--work-ms", type=float, default=0.4, help="busy time per 1 ms tick")
    ap.add_argument("--load", type=int, default=0, help="normal-priority busy processes beside the loop")
    args = ap.parse_args()
    hogs = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(args.load)]
    for h in hogs:
        h.start()
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
        policy = "SCHED_FIFO 50"
    except (OSError, AttributeError) as exc:
        policy = f"normal scheduling ({exc})"
    period, work = 1e-3, args.work_ms * 1e-3
    n = int(round(args.seconds / period))
    late, worst_lag, worst_work = 0, 0.0, 0.0
    start = time.monotonic()
    for tick in range(1, n + 1):
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < work:
            pass
        worst_work = max(worst_work, time.perf_counter() - t0)
        now = time.monotonic()
        deadline = start + tick * period
        if now - deadline > period:
            late += 1
        worst_lag = max(worst_lag, now - deadline)
        if deadline > now:
            time.sleep(deadline - now)
    for h in hogs:
        h.terminate()
    print(
        f"{policy}, {args.load} busy processes beside: {n} ticks of {args.work_ms:g} ms work, {late} "
        f"({100 * late / n:.2f} %) ended more than 1 ms late, the worst by {1e3 * worst_lag:.1f} ms; "
        f"the longest {args.work_ms:g} ms of work took {1e3 * worst_work:.1f} ms"
    )


if __name__ == "__main__":
    main()
