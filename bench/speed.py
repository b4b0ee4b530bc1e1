"""Speed benchmark: simulated seconds per wall-clock second at converged time steps.

    python bench/speed.py [--seconds 10] [--batch 256] [--repeat 5]

* one robot, 2 modes, 5DOF, one thread, recording at 1 kHz (what the ROS simulator
  publishes): the real-time factor, for each case in ``CASES``;
* a batch of Monte Carlo variants of proto_80mm on all cores: robot-seconds per second.

Each case runs at a time step whose forward speed is within 2 % of a 1 us run at that
condition, for the nominal robot and the batch's 255 Monte Carlo variants
(``python bench/convergence.py --variants 255``, figures in ``CASES``): all of them at
110 Hz / 100 us (the batch's mean speed +0.60 %, the worst +0.88 %; at 120 us two are
off by more); at 130 Hz / 80 us 255 of the 256 within 2 % or 0.01 mm/s (254 within 2 %),
the batch's mean speed -0.31 %, variant 60 (2.14 mm/s) the one outside, by -2.04 %.
The 80 mm robot's nominal 130 Hz / 30 V drive sits on the model's gait transition
(four feet sliding), where the speed converges more slowly than at 110 Hz. The first call of
each kernel compiles it (numba, cached on disk); compile time is excluded by a warm-up
run. Each figure is measured ``--repeat`` times and the best and the
median are printed: on a shared virtual machine other tenants only ever slow a run down,
so the best is the machine's speed (as ``timeit`` reports) and the median what a user
typically sees.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable

import numba

from microwalk_ros.core.actuation import tripod
from microwalk_ros.core.batch import forward_speeds
from microwalk_ros.core.robot import RunParams
from microwalk_ros.core.simulation import Simulation
from microwalk_ros.io.config import load_robot, surface
from microwalk_ros.studies.conditions import variants

# robot, drive (Hz, V), time step (s), its speed error against 1 us (bench/convergence.py)
CASES = [
    ("proto_80mm", (110.0, 30.0), 100e-6, "+0.6 %, all 256 robots within 2 % (the worst +0.9 %)"),
    ("proto_80mm", (130.0, 30.0), 80e-6, "-0.2 %, 255 of the 256 robots within 2 % or 0.01 mm/s"),
    ("proto_30mm", (1400.0, 15.0), 20e-6, "+0.9 %, the nominal robot and 31 variants within 2 % (10 s)"),
]
BATCH_CASES = CASES[:2]  # the batches run proto_80mm variants at these cases' drives and steps


def single(name: str, drive: tuple[float, float], time_step_s: float, seconds: float) -> float:
    cfg = load_robot(name)
    run = RunParams(surface("wood"), time_step_s=time_step_s)
    sim = Simulation(cfg.params, run, tripod(drive[1], drive[0]))
    every = max(1, round(1e-3 / time_step_s))
    sim.step(every, every)  # compile / warm up
    n = int(round(seconds / time_step_s))
    t0 = time.perf_counter()
    sim.step(n, every)
    return seconds / (time.perf_counter() - t0)


def batch(case: tuple, n_robots: int, seconds: float) -> float:
    name, (frequency_hz, amplitude_v), time_step_s, _ = case
    cfg = load_robot(name)
    run = RunParams(surface("wood"), time_step_s=time_step_s)
    robots = variants(cfg, n_robots, seed=0)
    waves = [tripod(amplitude_v, frequency_hz)] * n_robots
    forward_speeds(robots[:2], run, waves[:2], 0.01, 0.0)  # compile / warm up
    t0 = time.perf_counter()
    forward_speeds(robots, run, waves, seconds, 0.5)
    return n_robots * seconds / (time.perf_counter() - t0)


def repeated(measure: Callable[[], float], repeat: int) -> str:
    rates = [measure() for _ in range(repeat)]
    return f"best {max(rates):6.1f}, median {statistics.median(rates):6.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per robot")
    ap.add_argument("--batch", type=int, default=256, help="Monte Carlo variants in the batch")
    ap.add_argument("--repeat", type=int, default=5, help="measurements per figure (best and median)")
    args = ap.parse_args()
    print(f"cores: {os.cpu_count()}, numba threads: {numba.get_num_threads()}")
    numba.set_num_threads(1)
    for name, drive, dt, error in CASES:
        figure = repeated(lambda a=(name, drive, dt): single(*a, args.seconds), args.repeat)
        print(
            f"{name} {drive[0]:g} Hz {drive[1]:g} V, dt {dt * 1e6:g} us ({error} vs 1 us): "
            f"real-time factor {figure} (one thread)",
            flush=True,
        )
    numba.set_num_threads(os.cpu_count() or 1)
    for case in BATCH_CASES:
        figure = repeated(lambda c=case: batch(c, args.batch, args.seconds), args.repeat)
        name, drive, dt, _ = case
        print(
            f"{name} batch of {args.batch} variants, {drive[0]:g} Hz {drive[1]:g} V, dt {dt * 1e6:g} us: "
            f"robot-seconds per second {figure} ({numba.get_num_threads()} threads)",
            flush=True,
        )


if __name__ == "__main__":
    main()
