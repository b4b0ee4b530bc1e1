"""Seeded Monte Carlo leg-to-leg variation.

The paper's error bars come from "ten simulations with randomly generated individual
leg spring constants and motion amplitudes". Each variant scales every leg's first-mode
stiffness, damping and actuator gain by an independent factor ``1 + std * N(0, 1)``
(clipped to stay positive), and measured higher modes with the first (beam theory's
follow it anyway); the same seed gives the same variants.
"""

from __future__ import annotations

import numpy as np

from .robot import RobotParams

MIN_SCALE = 0.2


def leg_variants(
    robot: RobotParams,
    n_variants: int,
    seed: int,
    stiffness_rel_std: float,
    damping_rel_std: float,
    gain_rel_std: float,
) -> list[RobotParams]:
    """``n_variants`` copies of ``robot`` with randomly scaled leg parameters."""
    if n_variants < 1:
        raise ValueError(f"n_variants must be >= 1, got {n_variants}")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_variants):
        scales = [
            np.clip(1.0 + std * rng.standard_normal(robot.n_legs), MIN_SCALE, None)
            for std in (stiffness_rel_std, damping_rel_std, gain_rel_std)
        ]
        out.append(robot.with_legs(*scales))
    return out
