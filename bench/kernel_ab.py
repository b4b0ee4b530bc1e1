"""Head-to-head speed of the kernel against the kernel of an earlier revision, in one process.

    python bench/kernel_ab.py --base REV [--case 130hz] [--turns 16]

This VM's speed drifts by up to 2x within minutes, so two kernels timed in separate runs,
even alternating processes, can differ by more than any change to them. Here both
kernels live in one process (the revision's ``core/kernel.py`` imported under another name)
and are stepped in alternating turns on the same robot and drive; each side's best and
median turn and the ratios are printed. The revision's kernel must take the same
arguments as today's (``advance``, ``advance_batch``): the comparison is of the step, not
of the code around it. Each side's robot starts from the same state after a warm-up run,
which also compiles it (into ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numba
import speed  # bench/speed.py, beside this script: its cases' converged time steps

import microwalk_ros.core.batch as batch_module
import microwalk_ros.core.simulation as simulation_module
from microwalk_ros.core import kernel as current_kernel
from microwalk_ros.core.actuation import tripod
from microwalk_ros.core.robot import RunParams
from microwalk_ros.io.config import load_robot, surface
from microwalk_ros.studies.conditions import variants

ROOT = Path(__file__).resolve().parents[1]
_P110, _P130, _P30 = (case[:3] for case in speed.CASES)  # robot, drive (Hz, V), converged time step (s)
# name: robot, drive, time step, simulated seconds per turn, batch size (0: one robot)
CASES = {
    "110hz": (*_P110, 1.5, 0),
    "130hz": (*_P130, 0.5, 0),
    "30mm": (*_P30, 0.3, 0),
    "batch130": (*_P130, 1.0, 256),
}


def kernel_at(revision: str, workdir: Path):
    """The kernel module of ``revision``, imported under a name of its own."""
    source = subprocess.run(
        ["git", "show", f"{revision}:microwalk_ros/core/kernel.py"], cwd=ROOT, capture_output=True, text=True
    )
    if source.returncode:
        raise SystemExit(f"kernel_ab: cannot read the kernel at {revision!r}: {source.stderr.strip()}")
    text = source.stdout.replace("from .oscillator import", "from microwalk_ros.core.oscillator import")
    text = text.replace("cache=True", "cache=False")  # a temporary file: nothing to cache against
    path = workdir / "kernel_base.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("kernel_base", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not hasattr(module, "HELD"):
        raise SystemExit(
            f"kernel_ab: the kernel at {revision!r} predates the held contact response "
            "(contact_response and delassus gained a leading axis); choose a later revision"
        )
    return module


def turns(case: tuple, kernels: dict, n_turns: int) -> dict[str, list[float]]:
    """Robot-seconds per second of each kernel, turn by turn."""
    name, (frequency_hz, amplitude_v), time_step_s, seconds, n_batch = case
    cfg = load_robot(name)
    run = RunParams(surface("wood"), time_step_s=time_step_s)
    rates: dict[str, list[float]] = {side: [] for side in kernels}
    if n_batch:
        robots = variants(cfg, n_batch, seed=0)
        waves = [tripod(amplitude_v, frequency_hz)] * n_batch
        for module in kernels.values():  # compile
            batch_module.kernel = module
            batch_module.forward_speeds(robots[:2], run, waves[:2], 0.01, 0.0)
        for _ in range(n_turns):
            for side, module in kernels.items():
                batch_module.kernel = module
                t0 = time.perf_counter()
                batch_module.forward_speeds(robots, run, waves, seconds, 0.0)
                rates[side].append(n_batch * seconds / (time.perf_counter() - t0))
        return rates
    every = max(1, round(1e-3 / time_step_s))
    sims = {}
    for side, module in kernels.items():
        simulation_module.kernel = module
        sim = simulation_module.Simulation(cfg.params, run, tripod(amplitude_v, frequency_hz))
        sim.step(int(round(0.3 / time_step_s)), every)  # compile, and past the start-up
        sims[side] = sim
    n_steps = int(round(seconds / time_step_s))
    for _ in range(n_turns):
        for side, module in kernels.items():
            simulation_module.kernel = module
            t0 = time.perf_counter()
            sims[side].step(n_steps, every)
            rates[side].append(seconds / (time.perf_counter() - t0))
    return rates


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", required=True, help="git revision whose kernel is the baseline")
    ap.add_argument("--case", choices=sorted(CASES), default="130hz", help="robot and drive (default 130hz)")
    ap.add_argument("--turns", type=int, default=16, help="turns per kernel (default 16)")
    args = ap.parse_args()
    if args.turns < 1:
        raise SystemExit(f"kernel_ab: --turns must be >= 1, got {args.turns}")
    case = CASES[args.case]
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS if case[4] else 1)
    with tempfile.TemporaryDirectory() as workdir:
        kernels = {"base": kernel_at(args.base, Path(workdir)), "current": current_kernel}
        try:
            rates = turns(case, kernels, args.turns)
        finally:
            simulation_module.kernel = batch_module.kernel = current_kernel
    unit = "robot-s/s" if case[4] else "x real time"
    for side, values in rates.items():
        print(f"{side:8s} best {max(values):6.1f}, median {statistics.median(values):6.1f} {unit}")
    best = max(rates["current"]) / max(rates["base"])
    median = statistics.median(rates["current"]) / statistics.median(rates["base"])
    print(f"current / base ({args.case}, {args.turns} turns each): {best:.3f} (bests), {median:.3f} (medians)")


if __name__ == "__main__":
    main()
