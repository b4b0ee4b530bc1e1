"""Time-step convergence: forward speed at each time step against a 1 us reference.

    python bench/convergence.py [--duration 5] [--variants 16]
    python bench/convergence.py --robot my_robot.yaml [--frequency F] [--amplitude A] [--variants 4]

The robot configs' time steps are chosen from this table: the largest step whose speed
stays within 2 % of the 1 us run for every listed condition. The Monte Carlo variants
at the end are what ``bench/speed.py`` steps in its batches (``--variants 255`` checks
its whole batch of 256: about 20 minutes per drive on two cores, most of it the 1 us
runs); each drive ends with a line counting the robots within 2 % of their own 1 us run.

The 30 mm robot's flight is chaotic: over the table's 5 s a single robot's mean speed
moves by up to 4 % with the rounding of any step (its 60 V row), which is averaging
noise, not a step error. Its nominal robot and variants are therefore checked again over
a long window (``--long-duration``, default 60 s; about 3 minutes, most of it the 1 us
runs), where that noise has averaged out.
"""

from __future__ import annotations

import argparse

import numpy as np

from microwalk_ros.io.config import load_robot
from microwalk_ros.studies.conditions import batch_speeds, simulate, variants
from microwalk_ros.studies.experiment import Condition, Numerics

CASES = {
    "proto_80mm": (
        [
            Condition(110, 30),
            Condition(120, 30),
            Condition(130, 30),
            Condition(140, 30),
            Condition(140, 45, surface="metal"),
            Condition(130, 30, payload_ratio=1.5),
        ],
        (1e-6, 10e-6, 20e-6, 40e-6),
    ),
    "proto_30mm": ([Condition(1400, 15), Condition(1400, 60)], (1e-6, 5e-6, 10e-6, 20e-6)),
}


# Monte Carlo leg variants (as the batch benchmark steps them): drive, time steps
VARIANT_CASES = [
    (Condition(110, 30), (1e-6, 80e-6, 100e-6, 120e-6)),
    (Condition(130, 30), (1e-6, 50e-6, 80e-6, 100e-6)),
]
# The 30 mm robot over a long window (chaotic flight): drive, time steps
LONG_CASES = [
    (Condition(1400, 15), (1e-6, 10e-6, 20e-6)),
    (Condition(1400, 60), (1e-6, 10e-6, 20e-6)),
]
LONG_VARIANTS = 7
ROWS_UP_TO = 17  # robots printed one row each (the default: the nominal and 16 variants); beyond, counts only
RESOLUTION_MM_S = 0.01  # an error this small counts as converged however slow the robot (video tracks 0.05)


def _cells(steps, speeds) -> str:
    """Each step's speed and its error against the first (the 1 us reference)."""
    ref = speeds[0]
    return "  ".join(
        f"{dt * 1e6:g}us {v:7.3f} ({100 * (v - ref) / ref:+5.1f}%)" for dt, v in zip(steps, speeds, strict=True)
    )


def _row(cfg, cond, steps, duration) -> str:
    num = [Numerics(duration_s=duration, time_step_s=dt) for dt in steps]
    return _cells(steps, [simulate(cfg, cond, n)[0].forward_velocity_mm_s for n in num])


def _variant_lines(cfg, cond, steps, robots, duration) -> None:
    """The robots' speeds at each step against the first (the reference), and how many converge."""
    speeds = {dt: batch_speeds(cfg, [cond], Numerics(duration_s=duration, time_step_s=dt), robots)[0] for dt in steps}
    ref = speeds[steps[0]]
    label = f"{cfg.params.name} {cond.frequency_hz:5g} Hz {cond.amplitude_v:3g} V"
    if len(robots) <= ROWS_UP_TO:
        for i in range(len(robots)):
            row = _cells(steps, [speeds[dt][i] for dt in steps])
            print(f"{label} {'nominal' if i == 0 else f'variant {i - 1}'}: {row}", flush=True)
    for dt in steps[1:]:
        err = speeds[dt] - ref
        rel = 100 * err / ref
        print(
            f"{label} {dt * 1e6:g} us, {len(robots)} robots: {np.sum(abs(rel) < 2)} within 2 %, "
            f"{np.sum((abs(rel) < 2) | (abs(err) < RESOLUTION_MM_S))} within 2 % or {RESOLUTION_MM_S} mm/s; "
            f"median {np.median(rel):+.2f} %, worst {rel[np.argmax(abs(rel))]:+.2f} %, mean speed "
            f"{100 * (speeds[dt].mean() - ref.mean()) / ref.mean():+.2f} %",
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--variants", type=int, default=16, help="Monte Carlo variants beside the nominal robot")
    ap.add_argument(
        "--long-duration",
        type=float,
        default=60.0,
        help=f"window (s) of the 30 mm robot's long check (nominal and {LONG_VARIANTS} variants); 0 skips it",
    )
    ap.add_argument(
        "--robot",
        help="check this robot instead (config name or robot YAML): its nominal drive at the reference step, "
        "half its config's step, the step and twice it, for the nominal robot and its variants",
    )
    ap.add_argument("--frequency", type=float, help="with --robot: drive frequency (Hz); default: nominal")
    ap.add_argument("--amplitude", type=float, help="with --robot: amplitude (V); default: nominal")
    ap.add_argument("--surface", default="wood", help="with --robot: surface name or FILE.yaml:NAME")
    ap.add_argument("--reference", type=float, default=1e-6, help="with --robot: reference time step (s)")
    args = ap.parse_args()
    if args.robot:
        cfg = load_robot(args.robot)
        cond = Condition(
            args.frequency or cfg.nominal_frequency_hz,
            cfg.nominal_amplitude_v if args.amplitude is None else args.amplitude,
            surface=args.surface,
        )
        dt = cfg.time_step_s
        steps = (min(args.reference, dt / 4), dt / 2, dt, 2 * dt)
        _variant_lines(cfg, cond, steps, [cfg.params] + variants(cfg, args.variants, seed=0), args.duration)
        return
    for robot, (conds, steps) in CASES.items():
        cfg = load_robot(robot)
        for cond in conds:
            print(
                f"{robot:11s} {cond.frequency_hz:5g} Hz {cond.amplitude_v:3g} V {cond.surface:5s} "
                f"x{cond.payload_ratio:g}: " + _row(cfg, cond, steps, args.duration),
                flush=True,
            )
    cfg = load_robot("proto_80mm")
    robots = [cfg.params] + variants(cfg, args.variants, seed=0)
    for cond, steps in VARIANT_CASES:
        _variant_lines(cfg, cond, steps, robots, args.duration)
    if args.long_duration > 0:
        cfg = load_robot("proto_30mm")
        robots = [cfg.params] + variants(cfg, LONG_VARIANTS, seed=0)
        for cond, steps in LONG_CASES:
            print(f"proto_30mm over {args.long_duration:g} s:", flush=True)
            _variant_lines(cfg, cond, steps, robots, args.long_duration)


if __name__ == "__main__":
    main()
