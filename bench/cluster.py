"""Scaling of a sweep on a Dask cluster: one worker against two, and the local processes.

    python bench/cluster.py [--conditions 8] [--mc 4] [--duration 10]

Runs the same sweep (the 80 mm robot over a frequency range, Monte Carlo leg variants, the
fast step, no result cache) on a ``distributed.LocalCluster`` of one worker process, of
two, and on two local forked processes, in one session, and prints each wall time and
the ratios: the speed-up from one worker to two, and the cluster's cost against local
processes. Each worker loads the compiled kernels before the clock starts (a warm-up
sweep). The cluster binds to 127.0.0.1 only.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from microwalk_ros.io.config import load_robot
from microwalk_ros.studies.executor import DaskExecutor, LocalExecutor
from microwalk_ros.studies.experiment import Condition, Numerics
from microwalk_ros.studies.sweep import grid, run_sweep


def _timed(cfg, conds, num, mc, runner) -> float:
    run_sweep(cfg, conds[:2], num, 1, 0, progress=False, runner=runner)  # warm-up: every worker's kernels
    t0 = time.perf_counter()
    run_sweep(cfg, conds, num, mc, 0, progress=False, runner=runner)
    return time.perf_counter() - t0


def main() -> None:
    from distributed import Client, LocalCluster

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--conditions", type=int, default=8)
    ap.add_argument("--mc", type=int, default=4)
    ap.add_argument("--duration", type=float, default=10.0)
    args = ap.parse_args()
    cfg = load_robot("proto_80mm")
    conds = grid(Condition(110, 30), [("frequency", np.linspace(105, 140, args.conditions))])
    num = Numerics(duration_s=args.duration, transient_s=0.5, fast=True)
    runs = len(conds) * (args.mc + 1)
    times = {}
    for workers in (1, 2):
        with (
            LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
            ) as cluster,
            Client(cluster) as client,
        ):
            times[f"dask {workers}"] = _timed(cfg, conds, num, args.mc, DaskExecutor(client=client))
    times["local 2"] = _timed(cfg, conds, num, args.mc, LocalExecutor(2))
    for name, t in times.items():
        print(
            f"{name:8s} {runs} runs of {args.duration:g} s: {t:6.2f} s wall, {runs * args.duration / t:6.1f} robot-s/s"
        )
    print(f"one to two workers: x{times['dask 1'] / times['dask 2']:.2f}")
    print(f"two Dask workers against two local processes: x{times['local 2'] / times['dask 2']:.2f}")


if __name__ == "__main__":
    main()
