"""Compiled time stepping of the robot: leg modes, rigid body and foot contact.

One step of length ``dt`` (:func:`advance`) does, in order:

1. **Leg modes** (Eqs. 4-6, :mod:`.free_motion`): every mode is propagated exactly over the
   step for the actuation force held constant; a square-wave edge inside the step adds
   the exact response to the force jump from the edge on (:mod:`.drive`).
2. **Body** (Eqs. 9-12, :mod:`.free_motion`): the body and the legs are one mechanical system
   coupled through each mode's participation mass; the body's generalized momentum changes
   by external forces only, so a robot on frictionless ground does not walk.
3. **Contact** (Eqs. 7-8, :mod:`.touchdown`, :mod:`.contact`): a foot landing inside a step
   splits it at its touchdown, so that the impact takes the foot's velocity at that
   instant; restitution (Eq. 7) and Coulomb friction (Eq. 8) are solved over all feet at
   once, exactly by active sets.

The model is data apart from code, as MuJoCo's ``mjModel``/``mjData``: a
:class:`StepModel` of constant arrays, the :class:`StepData` a step moves, the packed
:class:`Drive` and the :class:`Recording` a run writes (:mod:`.layout`).
"""

from . import sources  # noqa: F401  (first: every kernel function's compile cache covers all its sources)
from .batch import advance_batch
from .contact import (
    ExactWorkspace,
    coulomb_bound,
    exact_contacts,
    exact_workspace,
    gauss_seidel,
    restitution_target,
)
from .drive import next_switch, voltage
from .layout import (
    F_HEIGHT,
    F_VY_GROUND,
    F_VY_REL,
    F_VZ_GROUND,
    F_VZ_REL,
    F_Y_REL,
    F_Z_REL,
    HELD,
    HELD_POSITION,
    IMPACT,
    MIXED,
    MP_B,
    MP_G1,
    MP_G2,
    MP_GAIN,
    MP_GRAV,
    MP_K,
    MP_P,
    MP_P_OVER_M,
    MP_PHI11,
    MP_PHI12,
    MP_PHI21,
    MP_PHI22,
    N_FOOT_REC,
    N_MODE_PAR,
    N_SCALARS,
    N_WAVE_PAR,
    P_HEADING,
    P_ODOM,
    P_X,
    P_Y,
    S_ADHESION,
    S_CF,
    S_CR,
    S_DRAG,
    S_DT,
    S_FWD,
    S_G,
    S_GROUND,
    S_SLOP,
    S_VERT,
    S_VREST,
    S_YAW,
    W_AMP,
    W_DUTY,
    W_FREQ,
    W_OFFSET,
    W_PHASE,
    WAVE_SINE,
    WAVE_SQUARE,
    WAVE_TABLE,
    Drive,
    Recording,
    StepData,
    StepModel,
)
from .step import advance

__all__ = [
    "advance",
    "advance_batch",
    "voltage",
    "next_switch",
    "exact_contacts",
    "exact_workspace",
    "gauss_seidel",
    "restitution_target",
    "coulomb_bound",
    "ExactWorkspace",
    "StepModel",
    "StepData",
    "Drive",
    "Recording",
    "F_HEIGHT",
    "F_VY_GROUND",
    "F_VY_REL",
    "F_VZ_GROUND",
    "F_VZ_REL",
    "F_Y_REL",
    "F_Z_REL",
    "N_FOOT_REC",
    "HELD",
    "HELD_POSITION",
    "IMPACT",
    "MIXED",
    "MP_B",
    "MP_G1",
    "MP_G2",
    "MP_GAIN",
    "MP_GRAV",
    "MP_K",
    "MP_P",
    "MP_P_OVER_M",
    "MP_PHI11",
    "MP_PHI12",
    "MP_PHI21",
    "MP_PHI22",
    "N_MODE_PAR",
    "P_HEADING",
    "P_ODOM",
    "P_X",
    "P_Y",
    "S_ADHESION",
    "S_CF",
    "S_CR",
    "S_DRAG",
    "S_DT",
    "S_FWD",
    "S_G",
    "S_GROUND",
    "S_SLOP",
    "S_VERT",
    "S_VREST",
    "S_YAW",
    "N_SCALARS",
    "W_AMP",
    "W_DUTY",
    "W_FREQ",
    "W_OFFSET",
    "W_PHASE",
    "N_WAVE_PAR",
    "WAVE_SINE",
    "WAVE_SQUARE",
    "WAVE_TABLE",
]
