"""Head-to-head speed and results of the kernel against the kernel of an earlier revision, in one process.

    python bench/kernel_ab.py --base REV [--case 130hz] [--turns 16]
    python bench/kernel_ab.py --base REV --case all --turns 4

This VM's speed drifts by up to 2x within minutes, so two kernels timed in separate runs,
even alternating processes, can differ by more than any change to them. Here both
kernels live in one process (the revision's kernel, a package ``core/kernel/`` or the
single file ``core/kernel.py`` it once was, imported under another name) and are stepped
in alternating turns on the same robot and drive; each side's best and median turn and the
ratios are printed, and whether the two sides' states and records are identical to the
bit. A single-file kernel took its arrays as 37 positional arguments: it is called
through an adapter from today's named structures (``StepModel``, ``Drive``, ``StepData``,
``Recording``); a batch kernel that stepped every robot of a batch alike took one step
count, and is given that of the (uniform) batch here; a revision whose ``StepModel`` has
other fields gets its own built from today's by name. Both sides compile without numba's
cache, in this process.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import inspect
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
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


def _local(text: str) -> str:
    """A kernel source as a module of its own: the model core by absolute import, compiled without cache."""
    text = text.replace("from ..oscillator import", "from microwalk_ros.core.oscillator import")
    text = text.replace("from .oscillator import", "from microwalk_ros.core.oscillator import")
    return text.replace("cache=True", "cache=False")  # a temporary copy: nothing to cache against


def _import_package(name: str, sources: dict[str, str], workdir: Path):
    package = workdir / name
    package.mkdir()
    for file, text in sources.items():
        (package / file).write_text(_local(text))
    if str(workdir) not in sys.path:
        sys.path.insert(0, str(workdir))
    return importlib.import_module(name)


def kernel_at(revision: str, workdir: Path):
    """The kernel of ``revision`` (``WORKTREE``: the files as they are), imported under a name of its own."""
    if revision == "WORKTREE":
        files = sorted((ROOT / "microwalk_ros/core/kernel").glob("*.py"))
        return _import_package("kernel_current", {p.name: p.read_text() for p in files}, workdir)

    def show(path: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", "show", f"{revision}:{path}"], cwd=ROOT, capture_output=True, text=True)

    listing = show("microwalk_ros/core/kernel/")  # a package: "tree REV:path" and its entries
    if listing.returncode == 0 and listing.stdout.startswith("tree"):
        names = [n for n in listing.stdout.splitlines()[1:] if n.endswith(".py")]
        sources = {n: show(f"microwalk_ros/core/kernel/{n}").stdout for n in names}
        module = _import_package("kernel_base", sources, workdir)
        uniform = _uniform_steps(module)
        if module.StepModel._fields != current_kernel.StepModel._fields:
            module = FieldsByNameKernel(module)
        return UniformStepsKernel(module) if uniform else module
    source = show("microwalk_ros/core/kernel.py")
    if source.returncode:
        raise SystemExit(f"kernel_ab: cannot read the kernel at {revision!r}: {source.stderr.strip()}")
    path = workdir / "kernel_base.py"
    path.write_text(_local(source.stdout))
    spec = importlib.util.spec_from_file_location("kernel_base", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not hasattr(module, "HELD"):
        raise SystemExit(
            f"kernel_ab: the kernel at {revision!r} predates the held contact response "
            "(contact_response and delassus gained a leading axis); choose a later revision"
        )
    return PositionalKernel(module)


def _uniform_steps(module) -> bool:
    """Whether a kernel's ``advance_batch`` takes one step count for the whole batch."""
    return inspect.signature(module.advance_batch.py_func).parameters["n_steps"].annotation == "int"


def _one(counts: np.ndarray) -> int:
    if len(set(counts.tolist())) != 1:
        raise SystemExit("kernel_ab: the base kernel steps a batch alike; give its robots one time step")
    return int(counts[0])


class FieldsByNameKernel:
    """A package kernel whose ``StepModel`` has other fields than today's: built from today's by name."""

    def __init__(self, module) -> None:
        self.module = module

    def __getattr__(self, name: str):
        return getattr(self.module, name)

    def StepModel(self, *fields):  # noqa: N802 - stands in for the class
        named = dict(zip(current_kernel.StepModel._fields, fields, strict=True))
        return self.module.StepModel(**{f: named[f] for f in self.module.StepModel._fields})


class UniformStepsKernel:
    """A package kernel whose ``advance_batch`` took one step count and mark for the batch."""

    def __init__(self, module) -> None:
        self.module = module

    def __getattr__(self, name: str):
        return getattr(self.module, name)

    def advance_batch(self, n_steps, model, drive, data, marks, mark):
        return self.module.advance_batch(_one(n_steps), model, drive, data, marks, _one(mark))


class PositionalKernel:
    """A single-file kernel (``advance`` of 37 positional arrays) behind today's interface."""

    def __init__(self, module) -> None:
        self.module = module

    def __getattr__(self, name: str):
        return getattr(current_kernel, name)  # the layout and constants are today's

    def advance(self, n_steps, record_every, model, drive, data, rec):
        return self.module.advance(
            n_steps, record_every, data.time, data.x, data.v, data.path, model.mode_par, model.mode_leg,
            np.ascontiguousarray(model.jac_t.T), model.a_eff_inv, model.body_mass, model.qb_grav, model.foot_jz,
            model.foot_jy, model.clearance, model.contact_response, model.delassus, model.scalars, drive.kind,
            drive.par, drive.table_t, drive.table_v, drive.table_n, data.wave_state, rec.t, rec.body_pose,
            rec.body_twist, rec.path, rec.feet, rec.contact, rec.impulse, rec.voltage, rec.events, rec.event_count,
            model.dof_map, data.contact_state, data.lam_warm,
        )  # fmt: skip

    def advance_batch(self, n_steps, model, drive, data, marks, mark):
        return self.module.advance_batch(
            _one(n_steps), data.time, data.x, data.v, data.path, model.mode_par, model.mode_leg,
            np.ascontiguousarray(model.jac_t.transpose(0, 2, 1)), model.a_eff_inv, model.body_mass, model.qb_grav,
            model.foot_jz, model.foot_jy, model.clearance, model.contact_response, model.delassus, model.scalars,
            drive.kind, drive.par, drive.table_t, drive.table_v, drive.table_n, data.wave_state, model.dof_map,
            data.contact_state, data.lam_warm, marks, _one(mark),
        )  # fmt: skip


def _in_turn(kernels: dict, turn: int) -> list:
    """The sides in the order of this turn, alternating, so that the order is not what differs."""
    sides = list(kernels.items())
    return sides if turn % 2 == 0 else sides[::-1]


def turns(case: tuple, kernels: dict, n_turns: int) -> tuple[dict[str, list[float]], dict[str, list[np.ndarray]]]:
    """Robot-seconds per second of each kernel, turn by turn, and each side's results (to compare to the bit)."""
    name, (frequency_hz, amplitude_v), time_step_s, seconds, n_batch = case
    cfg = load_robot(name)
    run = RunParams(surface("wood"), time_step_s=time_step_s)
    rates: dict[str, list[float]] = {side: [] for side in kernels}
    results: dict[str, list[np.ndarray]] = {side: [] for side in kernels}
    if n_batch:
        robots = variants(cfg, n_batch, seed=0)
        waves = [tripod(amplitude_v, frequency_hz)] * n_batch
        for module in kernels.values():  # compile
            batch_module.kernel = module
            batch_module.forward_speeds(robots[:2], run, waves[:2], 0.01, 0.0)
        for turn in range(n_turns):
            for side, module in _in_turn(kernels, turn):
                batch_module.kernel = module
                t0 = time.perf_counter()
                speeds = batch_module.forward_speeds(robots, run, waves, seconds, 0.0)
                rates[side].append(n_batch * seconds / (time.perf_counter() - t0))
                results[side].append(speeds)
        return rates, results
    every = max(1, round(1e-3 / time_step_s))
    sims = {}
    for side, module in kernels.items():
        simulation_module.kernel = module
        sim = simulation_module.Simulation(cfg.params, run, tripod(amplitude_v, frequency_hz))
        sim.step(int(round(0.3 / time_step_s)), every)  # compile, and past the start-up
        sims[side] = sim
    n_steps = int(round(seconds / time_step_s))
    for turn in range(n_turns):
        for side, module in _in_turn(kernels, turn):
            simulation_module.kernel = module
            t0 = time.perf_counter()
            record = sims[side].step(n_steps, every)
            rates[side].append(seconds / (time.perf_counter() - t0))
            results[side] += [record.body_pose, record.feet, record.impulse, record.events]
    for side, sim in sims.items():
        results[side] += [sim.x, sim.v, sim.path]
    return rates, results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", required=True, help="git revision whose kernel is the baseline")
    ap.add_argument("--case", choices=[*sorted(CASES), "all"], default="130hz", help="robot and drive (default 130hz)")
    ap.add_argument("--turns", type=int, default=16, help="turns per kernel (default 16)")
    args = ap.parse_args()
    if args.turns < 1:
        raise SystemExit(f"kernel_ab: --turns must be >= 1, got {args.turns}")
    names = sorted(CASES) if args.case == "all" else [args.case]
    with tempfile.TemporaryDirectory() as workdir:
        kernels = {"base": kernel_at(args.base, Path(workdir)), "current": kernel_at("WORKTREE", Path(workdir))}
        try:
            for name in names:
                compare(name, kernels, args.turns)
        finally:
            simulation_module.kernel = batch_module.kernel = current_kernel


def compare(name: str, kernels: dict, n_turns: int) -> None:
    """Time both kernels on one case and print the ratios and whether their results are identical."""
    case = CASES[name]
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS if case[4] else 1)
    rates, results = turns(case, kernels, n_turns)
    unit = "robot-s/s" if case[4] else "x real time"
    for side, values in rates.items():
        print(f"{side:8s} best {max(values):6.1f}, median {statistics.median(values):6.1f} {unit}")
    best = max(rates["current"]) / max(rates["base"])
    median = statistics.median(rates["current"]) / statistics.median(rates["base"])
    same = all(
        a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
        for a, b in zip(results["base"], results["current"], strict=True)
    )
    print(f"current / base ({name}, {n_turns} turns each): {best:.3f} (bests), {median:.3f} (medians)")
    print(f"results ({name}): {'identical to the bit' if same else 'DIFFER'}", flush=True)


if __name__ == "__main__":
    main()
