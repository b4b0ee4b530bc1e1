"""Scaling of a sweep on a Dask cluster: one worker against two, and the local processes.

    python bench/cluster.py [--conditions 8] [--mc 4] [--duration 10] [--diagnose]

Runs the same sweep (the 80 mm robot over a frequency range, Monte Carlo leg variants, the
fast step, no result cache) on a ``distributed.LocalCluster`` of one worker process, of
two, and on two local forked processes, in one session, and prints each wall time and
the ratios: the speed-up from one worker to two, and the cluster's cost against local
processes. Each worker loads the compiled kernels before the clock starts (a warm-up
sweep). The cluster binds to 127.0.0.1 only.

With ``--diagnose``, also one diagnosis (a 12-condition blind-benchmark set with a hidden
tether, no result cache) in this process, its batches on both cores, against its fits side
by side on two Dask workers; the two reports must agree but for their time.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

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


def _diagnose_times(client) -> dict:
    from microwalk_ros.diagnosis import DiagnosisSettings, benchmark, diagnose, measurements

    with tempfile.TemporaryDirectory() as tmp:
        benchmark.generate(Path(tmp), 1, seed=5, n_conditions=12, labels=["tether_drag"])
        mset = measurements.load(Path(tmp) / "set00")
        settings = DiagnosisSettings(cache=False)
        diagnose(replace(mset, rows=mset.rows[:2]), settings=settings)  # warm-up: the kernels loaded here
        reports, times = {}, {}
        for name, runner in (("in-process", None), ("dask 2", DaskExecutor(client=client))):
            t0 = time.perf_counter()
            reports[name] = diagnose(mset, settings=settings, runner=runner)
            times[f"diagnose {name}"] = time.perf_counter() - t0
    same = [json.dumps({k: v for k, v in r.items() if k != "seconds"}, sort_keys=True) for r in reports.values()]
    print(f"diagnose: the two reports {'agree' if same[0] == same[1] else 'DIFFER'}")
    return times


def main() -> None:
    from distributed import Client, LocalCluster

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--conditions", type=int, default=8)
    ap.add_argument("--mc", type=int, default=4)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--diagnose", action="store_true", help="also time one diagnosis here and on two workers")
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
            if args.diagnose and workers == 2:
                diagnosed = _diagnose_times(client)
    times["local 2"] = _timed(cfg, conds, num, args.mc, LocalExecutor(2))
    for name, t in times.items():
        print(
            f"{name:8s} {runs} runs of {args.duration:g} s: {t:6.2f} s wall, {runs * args.duration / t:6.1f} robot-s/s"
        )
    print(f"one to two workers: x{times['dask 1'] / times['dask 2']:.2f}")
    print(f"two Dask workers against two local processes: x{times['local 2'] / times['dask 2']:.2f}")
    if args.diagnose:
        for name, t in diagnosed.items():
            print(f"{name:22s} {t:6.1f} s wall")


if __name__ == "__main__":
    main()
