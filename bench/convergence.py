"""Time-step convergence: forward speed at each time step against a 1 us reference.

    python bench/convergence.py [--duration 5]

The robot configs' time steps are chosen from this table: the largest step whose speed
stays within 2 % of the 1 us run for every listed condition. The Monte Carlo variants
at the end are what ``bench/speed.py`` steps in its batches.
"""

from __future__ import annotations

import argparse

from microwalk_ros.io.config import load_robot
from microwalk_ros.studies.conditions import Condition, Numerics, simulate, variants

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
VARIANT_CASES = [(Condition(110, 30), (1e-6, 50e-6, 80e-6)), (Condition(130, 30), (1e-6, 20e-6, 25e-6, 40e-6))]
N_VARIANTS = 16


def _row(cfg, cond, steps, duration, robot=None) -> str:
    ref = None
    row = []
    for dt in steps:
        v = simulate(cfg, cond, Numerics(duration_s=duration, time_step_s=dt), robot)[0].forward_velocity_mm_s
        ref = v if ref is None else ref
        row.append(f"{dt * 1e6:g}us {v:7.3f} ({100 * (v - ref) / ref:+5.1f}%)")
    return "  ".join(row)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=5.0)
    args = ap.parse_args()
    for robot, (conds, steps) in CASES.items():
        cfg = load_robot(robot)
        for cond in conds:
            print(
                f"{robot:11s} {cond.frequency_hz:5g} Hz {cond.amplitude_v:3g} V {cond.surface:5s} "
                f"x{cond.payload_ratio:g}: " + _row(cfg, cond, steps, args.duration),
                flush=True,
            )
    cfg = load_robot("proto_80mm")
    for cond, steps in VARIANT_CASES:
        for i, variant in enumerate(variants(cfg, N_VARIANTS, seed=0)):
            print(
                f"proto_80mm variant {i} {cond.frequency_hz:5g} Hz {cond.amplitude_v:3g} V: "
                + _row(cfg, cond, steps, args.duration, variant),
                flush=True,
            )


if __name__ == "__main__":
    main()
