"""The kernel's arrays by name: one robot's constant model, its state, its drive and its record.

As MuJoCo's ``mjModel`` and ``mjData``: :class:`StepModel` holds what a run never
changes (assembled by :func:`microwalk_ros.core.robot.assemble`), :class:`StepData` what a
step moves, :class:`Drive` the packed waveforms (:func:`microwalk_ros.core.actuation.pack`)
and :class:`Recording` the samples a run writes. They are named tuples of numpy arrays, so
that numba compiles field access to the same code as a positional tuple's. The work arrays
a step uses internally are named the same way, beside the functions that use them.

Coordinates: body DOFs first (a subset of forward, vertical, pitch, roll, yaw; small
angles, so the mass matrix is constant), then the modes of leg j, axis a (0 = forward y,
1 = vertical z), mode i at ``n_body + (2 j + a) n_modes + i``: one column of ``mode_par``
per mode coordinate. Family a moves the foot along its own direction, the leg's principal
bending axes (``MP_DIR_Y``, ``MP_DIR_Z``), turned from y and z when the section is oblique.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# numba's fast-math flags for every kernel function: all but reassociation. With "reassoc"
# the same inputs gave different numbers (by chaos, visibly so within a second at 80 us)
# in a process that compiled the kernel and in one that loaded it from numba's cache: the
# order a vectorised loop sums in is then not fixed by the code. Without it a run's
# numbers follow from its inputs alone, whichever process computes them (a sweep on a
# Dask cluster and on local processes agree to the bit).
FASTMATH = {"nnan", "ninf", "nsz", "arcp", "contract", "afn"}

# Rows of StepModel.mode_par (one column per mode coordinate)
MP_K, MP_B, MP_GAIN, MP_GRAV, MP_P_OVER_M, MP_P = 0, 1, 2, 3, 4, 5
MP_PHI11, MP_PHI12, MP_PHI21, MP_PHI22, MP_G1, MP_G2 = 6, 7, 8, 9, 10, 11
# the foot's forward (y) and vertical (z) motion per unit of the coordinate: its family's
# direction, the leg's principal bending axes
MP_DIR_Y, MP_DIR_Z = 12, 13
N_MODE_PAR = 14

# Entries of StepModel.scalars
S_DT, S_G, S_DRAG, S_CR, S_CF, S_VREST, S_SLOP, S_GROUND, S_VERT, S_YAW, S_FWD, S_ADHESION = range(12)
N_SCALARS = 12

# Waveform kinds (Drive.kind) and Drive.par columns
WAVE_SQUARE, WAVE_SINE, WAVE_TABLE = 0, 1, 2
W_AMP, W_OFFSET, W_FREQ, W_DUTY, W_PHASE = 0, 1, 2, 3, 4
N_WAVE_PAR = 5

# StepData.wave_state columns: per leg, the voltage now, the next switching time (-inf
# forces a re-read of the waveform) and the voltage after it
WS_NOW, WS_NEXT_T, WS_NEXT_V = 0, 1, 2

# Foot record columns (Recording.feet)
F_Y_REL, F_Z_REL, F_VY_REL, F_VZ_REL, F_HEIGHT, F_VY_GROUND, F_VZ_GROUND = range(7)
N_FOOT_REC = 7

# StepData.path: world x, world y, heading, forward odometry
P_X, P_Y, P_HEADING, P_ODOM = 0, 1, 2, 3

# Which contact response a solve uses (the leading axis of contact_response and delassus):
# an impact's (an impulse at an instant) or a force's held over the configured step; and
# (contact_response only) the position change a held force makes
IMPACT, HELD, HELD_POSITION = 0, 1, 2
# A solve whose impulses act over part of the step (a split at a touchdown), or that mixes
# impacts and held forces: its operator is assembled for that solve alone, never kept
MIXED = -1


class StepModel(NamedTuple):
    """What a run never changes: one robot on one surface at one time step."""

    mode_par: np.ndarray  # (N_MODE_PAR, columns): stiffness, damping, gain, ... and propagators over dt
    mode_leg: np.ndarray  # (columns,) int64: the leg of each mode coordinate
    jac_t: np.ndarray  # (body DOFs, columns): each mode's base velocity per body velocity, transposed
    a_eff_inv: np.ndarray  # (body DOFs, body DOFs): the body's implicit step matrix over dt, inverted
    body_mass: np.ndarray  # (body DOFs, body DOFs): the rigid-body block of the mass matrix
    qb_grav: np.ndarray  # (body DOFs,): generalized gravity force on the body
    foot_jz: np.ndarray  # (legs, body DOFs): foot height per body coordinate (Eqs. 14, 16)
    foot_jy: np.ndarray  # (legs, body DOFs): foot forward position per body coordinate
    clearance: np.ndarray  # (legs,): foot height above ground at rest on its legs, undeflected
    contact_response: np.ndarray  # (IMPACT/HELD/HELD_POSITION, contact rows, coordinates)
    delassus: np.ndarray  # (IMPACT/HELD, contact rows, contact rows): row velocity per unit impulse
    scalars: np.ndarray  # (N_SCALARS,): time step, gravity, drag, CoR, CoF, tolerances, DOF indices
    dof_map: np.ndarray  # (body DOFs,) int64: which of the five body coordinates each one is


class Drive(NamedTuple):
    """One waveform per leg, packed (kinds WAVE_*, parameters W_*, piecewise-constant tables)."""

    kind: np.ndarray  # (legs,) int64
    par: np.ndarray  # (legs, N_WAVE_PAR)
    table_t: np.ndarray  # (legs, table length): breakpoint times (s)
    table_v: np.ndarray  # (legs, table length): voltage from each breakpoint on (V)
    table_n: np.ndarray  # (legs,) int64: breakpoints in use


class StepData(NamedTuple):
    """What a step moves: time, state, path, the drive's phase and the contacts' memory."""

    time: np.ndarray  # (1,): seconds
    x: np.ndarray  # (coordinates,): generalized positions
    v: np.ndarray  # (coordinates,): generalized velocities
    path: np.ndarray  # (4,): P_X, P_Y, P_HEADING, P_ODOM
    wave_state: np.ndarray  # (legs, 3): WS_NOW, WS_NEXT_T, WS_NEXT_V
    contact_state: np.ndarray  # (legs,) int8: 1 if the foot touched the ground in the last step
    lam_warm: np.ndarray  # (contact rows,): each foot's last (normal, friction) impulse, the warm start


class Recording(NamedTuple):
    """Samples written every ``record_every`` steps, and the touchdown events of a run."""

    t: np.ndarray  # (samples,)
    body_pose: np.ndarray  # (samples, 5): forward, vertical, pitch, roll, yaw (0 where not a DOF)
    body_twist: np.ndarray  # (samples, 5)
    path: np.ndarray  # (samples, 4)
    feet: np.ndarray  # (samples, legs, N_FOOT_REC)
    contact: np.ndarray  # (samples, legs) int8
    impulse: np.ndarray  # (samples, legs, 2): contact impulse (normal, friction) since the last sample
    voltage: np.ndarray  # (samples, legs)
    events: np.ndarray  # (capacity, 5): time, leg, approach velocity, normal and friction impulse
    event_count: np.ndarray  # (1,) int64
