"""Robot and run parameters, and their assembly into the arrays the kernel steps.

Axes follow the paper: x lateral (to the right), y forward, z up. Legs are numbered
around the body from the front left: left side front to rear ``1..n``, right side rear
to front ``n+1..2n``; for six legs 1 = front left, 3 = rear left, 5 = middle right, so
the paper's tripod is legs 1, 3, 5 against 2, 4, 6.

Body coordinates (small angles, Eqs. 13-16): forward ``y``, vertical ``z``, pitch
(about x, nose up positive), roll (about y), yaw (about z, counter-clockwise positive).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from . import kernel
from .modes import LegModes, leg_modes
from .oscillator import propagators

GRAVITY_M_S2 = 9.80665
BODY_COORDINATES = ("forward", "vertical", "pitch", "roll", "yaw")
# "vertical": the body moves up and down only, as Table 4's restitution test traps the robot
DOF_SETS = {"5dof": (0, 1, 2, 3, 4), "3dof": (0, 1, 2), "vertical": (1,), "held": ()}
DofSet = Literal["5dof", "3dof", "vertical", "held"]


@dataclass(frozen=True)
class Surface:
    """Ground contact coefficients (Table 4)."""

    name: str
    coefficient_of_restitution: float
    coefficient_of_friction: float
    adhesion_force_n: float = 0.0  # pull-off force per foot; 0 in the paper's model

    def __post_init__(self) -> None:
        if not self.adhesion_force_n >= 0.0:
            raise ValueError(f"surface {self.name!r}: adhesion_force_n must be >= 0, got {self.adhesion_force_n}")
        if not 0.0 <= self.coefficient_of_restitution <= 1.0:
            raise ValueError(
                f"surface {self.name!r}: coefficient_of_restitution must be in [0, 1], "
                f"got {self.coefficient_of_restitution}"
            )
        if self.coefficient_of_friction < 0.0:
            raise ValueError(
                f"surface {self.name!r}: coefficient_of_friction must be >= 0, got {self.coefficient_of_friction}"
            )


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of one robot, SI units throughout.

    Per-leg arrays have one entry per leg in the numbering above.
    """

    name: str
    chassis_mass_kg: float
    chassis_size_m: tuple[float, float, float]  # lateral, forward, vertical extent
    leg_beam_mass_kg: float
    foot_mass_kg: float
    foot_position_m: np.ndarray  # (legs, 3): lateral, forward, vertical from the body origin
    first_mode_stiffness_per_mass: np.ndarray  # (legs,) k, 1/s^2 (Table 3 x 1e3)
    first_mode_damping_per_mass: np.ndarray  # (legs,) b, 1/s
    actuator_gain_m_s2_per_v: np.ndarray  # (legs,) first vertical mode, modal accel per volt
    forward_per_vertical: np.ndarray  # (legs,) signed y/z actuation ratio (paper: |z/y| = 10)
    foot_clearance_m: np.ndarray  # (legs,) fabrication offset of each foot above the others
    drag_coefficient_kg_m: float = 0.0  # c_d of Eq. 12
    # measured higher modes (2, 3, ...): (legs, given modes); modes beyond them follow beam theory
    higher_mode_stiffness_per_mass: np.ndarray | None = None  # None: beam theory
    higher_mode_damping_per_mass: np.ndarray | None = None  # None: the first mode's damping ratio
    # (3, modes) kg: modal (m_imp), pulse (m_pls) and participation masses of modes 1, 2, ... (e.g.
    # from FEA); None: from the mode shapes of a clamped beam with its foot (Eqs. 1-3)
    effective_masses_kg: np.ndarray | None = None
    # (2, given modes): each mode's forward (y) and vertical (z) actuation relative to the
    # leg's: forward in units of the leg's forward_per_vertical, vertical of its gain. None:
    # every mode along the leg's one axis (a straight foot path); modes beyond those given too
    mode_axes: np.ndarray | None = None
    # (legs,) the forward (y) bending frequencies over the vertical (z) ones, every mode: a
    # rectangular leg bends at frequencies in proportion to its extent in the bending plane,
    # so width / thickness when it bends vertically through its thickness. None: 1 (a leg as
    # stiff forward as vertically, whose free foot runs on a line)
    forward_frequency_ratio: np.ndarray | None = None
    # (legs,) rad: how far the leg's principal bending axes are turned from the body's
    # forward (y) and vertical (z), positive turning the thickness-bending direction forward
    # (a strip bonded off the section's axes, Fig. 3's misaligned actuator, makes the
    # section's principal axes oblique). The vertical family then moves the foot along
    # (sin, cos), the forward family along (cos, -sin): two modes with their own signed y and
    # z participation. None: 0, each family along its own axis
    principal_axis_tilt_rad: np.ndarray | None = None

    @property
    def n_legs(self) -> int:
        return int(self.foot_position_m.shape[0])

    @property
    def leg_mass_kg(self) -> float:
        return self.leg_beam_mass_kg + self.foot_mass_kg

    @property
    def total_mass_kg(self) -> float:
        return self.chassis_mass_kg + self.n_legs * self.leg_mass_kg

    def with_legs(self, stiffness_scale=None, damping_scale=None, gain_scale=None) -> RobotParams:
        """A copy with per-leg first-mode parameters scaled (Monte Carlo leg variation)."""
        k = self.first_mode_stiffness_per_mass * (1.0 if stiffness_scale is None else np.asarray(stiffness_scale))
        b = self.first_mode_damping_per_mass * (1.0 if damping_scale is None else np.asarray(damping_scale))
        g = self.actuator_gain_m_s2_per_v * (1.0 if gain_scale is None else np.asarray(gain_scale))
        hk, hb = self.higher_mode_stiffness_per_mass, self.higher_mode_damping_per_mass
        if hk is not None and stiffness_scale is not None:
            hk = hk * np.asarray(stiffness_scale)[:, None]
        if hb is not None and damping_scale is not None:
            hb = hb * np.asarray(damping_scale)[:, None]
        return replace(
            self,
            first_mode_stiffness_per_mass=k,
            first_mode_damping_per_mass=b,
            actuator_gain_m_s2_per_v=g,
            higher_mode_stiffness_per_mass=hk,
            higher_mode_damping_per_mass=hb,
        )


@dataclass(frozen=True)
class ContactSettings:
    """Numerical contact settings; all are tolerances, not physics."""

    # Impacts slower than the resting threshold are plastic (no Zeno bounces). A foot
    # already resting takes no restitution at any speed (its approach in a step is what its
    # held force would have stopped; kernel), so the threshold need not grow with the step.
    resting_velocity_m_s: float = 0.5e-3
    penetration_slop_m: float = 0.2e-6  # penetration left uncorrected

    def __post_init__(self) -> None:
        for name in ("resting_velocity_m_s", "penetration_slop_m"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"contact {name} must be >= 0, got {getattr(self, name)}")


MIN_TIME_STEP_S = 1e-8  # a hundredth of the 1 us step every converged step is measured against
MAX_TIME_STEP_S = 1e-2  # a hundred steps a second: no drive the model resolves is slower


def time_step_error(time_step_s: float) -> str | None:
    """Why the model cannot take steps of ``time_step_s``, or None: callers put their field's name before it."""
    if MIN_TIME_STEP_S <= time_step_s <= MAX_TIME_STEP_S:
        return None
    return f"must be within {MIN_TIME_STEP_S:g}-{MAX_TIME_STEP_S:g} s, got {time_step_s:g}"


@dataclass(frozen=True)
class RunParams:
    """What is simulated: the environment and the numerics."""

    surface: Surface
    payload_mass_kg: float = 0.0
    payload_size_m: tuple[float, float, float] | None = None  # None: the chassis footprint
    dofs: DofSet = "5dof"
    ground: bool = True
    n_modes: int = 2
    time_step_s: float = 10e-6
    contact: ContactSettings = field(default_factory=ContactSettings)
    body_force_n: tuple[float, float] = (0.0, 0.0)  # external (forward, vertical) force on the body, e.g. a tether

    def __post_init__(self) -> None:
        if self.dofs not in DOF_SETS:
            raise ValueError(f"dofs must be one of {sorted(DOF_SETS)}, got {self.dofs!r}")
        if self.n_modes < 1:
            raise ValueError(f"n_modes must be >= 1, got {self.n_modes}")
        problem = time_step_error(self.time_step_s)
        if problem:
            raise ValueError(f"time_step_s {problem}")
        if self.payload_mass_kg < 0:
            raise ValueError(f"payload_mass_kg must be >= 0, got {self.payload_mass_kg}")


def box_inertia(mass_kg: float, size_m: tuple[float, float, float]) -> np.ndarray:
    """Principal inertia (pitch about x, roll about y, yaw about z) of a uniform box."""
    a, b, c = size_m  # lateral, forward, vertical
    return mass_kg / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])


def body_jacobians(foot_position_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Foot velocity per body velocity in all five body coordinates (Eqs. 14, 16).

    Rows are legs; columns forward, vertical, pitch, roll, yaw. Small angles: ``omega x r``.
    """
    x, y, z = foot_position_m[:, 0], foot_position_m[:, 1], foot_position_m[:, 2]
    zeros, ones = np.zeros_like(x), np.ones_like(x)
    forward = np.stack([ones, zeros, -z, zeros, x], axis=1)
    vertical = np.stack([zeros, ones, y, -x, zeros], axis=1)
    return forward, vertical


@dataclass
class Model:
    """Assembled arrays of one robot for the kernel, plus what is needed to read them."""

    robot: RobotParams
    run: RunParams
    dof_map: np.ndarray
    mass_matrix: np.ndarray
    mode_par: np.ndarray
    mode_leg: np.ndarray
    mode_jac: np.ndarray
    a_eff_inv: np.ndarray
    body_mass: np.ndarray  # rigid-body block of the mass matrix
    qb_grav: np.ndarray
    foot_jz: np.ndarray
    foot_jy: np.ndarray
    clearance: np.ndarray
    # (kernel.IMPACT, HELD or HELD_POSITION, contact rows, coordinates): velocity change per
    # unit impulse (an impact's, a held force's), and a held force's position change
    contact_response: np.ndarray
    delassus: np.ndarray  # (kernel.IMPACT or HELD, contact rows, contact rows)
    scalars: np.ndarray
    stiffness_per_mass: np.ndarray  # (legs, modes)
    damping_per_mass: np.ndarray  # (legs, modes)
    modal_mass_kg: np.ndarray  # (modes,)
    participation_mass_kg: np.ndarray  # (modes,)

    @functools.cached_property
    def step_model(self) -> kernel.StepModel:
        """The kernel's view of this model: its constant arrays by name (shared, not copied)."""
        return kernel.StepModel(
            mode_par=self.mode_par,
            mode_leg=self.mode_leg,
            jac_t=np.ascontiguousarray(self.mode_jac.T),  # body coordinate by column: contiguous over the columns
            a_eff_inv=self.a_eff_inv,
            body_mass=self.body_mass,
            qb_grav=self.qb_grav,
            foot_jz=self.foot_jz,
            foot_jy=self.foot_jy,
            clearance=self.clearance,
            contact_response=self.contact_response,
            delassus=self.delassus,
            scalars=self.scalars,
            dof_map=self.dof_map,
        )

    @property
    def n_body(self) -> int:
        return len(self.dof_map)

    @property
    def n_legs(self) -> int:
        return self.robot.n_legs

    @property
    def n_modes(self) -> int:
        return self.run.n_modes

    @property
    def n_coordinates(self) -> int:
        return self.mass_matrix.shape[0]

    def mode_index(self, leg: int, axis: int, mode: int) -> int:
        """Generalized coordinate of mode ``mode`` of leg ``leg``, axis 0 = y, 1 = z."""
        return self.n_body + (2 * leg + axis) * self.n_modes + mode

    def energy_j(self, x: np.ndarray, v: np.ndarray) -> float:
        """Kinetic + elastic + gravitational energy (gravity linear: small angles)."""
        kinetic = 0.5 * v @ self.mass_matrix @ v
        q = x[self.n_body :]
        m = self.mode_par[kernel.MP_P] / self.mode_par[kernel.MP_P_OVER_M]
        elastic = 0.5 * np.sum(m * self.mode_par[kernel.MP_K] * q * q)
        grav_force = np.concatenate([self.qb_grav, m * self.mode_par[kernel.MP_GRAV]])
        return float(kinetic + elastic - grav_force @ x)


def mode_parameters(robot: RobotParams, n_modes: int) -> tuple[np.ndarray, np.ndarray, object]:
    """Per-leg stiffness and damping per mass of every mode, and the mode shapes' masses.

    Higher modes the robot gives (measured, like Table 3's first) are taken as they are;
    those beyond follow Euler-Bernoulli frequency ratios of the leg with its foot from the
    first mode. A higher mode without a given damping has the first mode's damping ratio.
    """
    shapes = leg_masses(robot, n_modes)
    k1 = np.asarray(robot.first_mode_stiffness_per_mass, dtype=float)
    b1 = np.asarray(robot.first_mode_damping_per_mass, dtype=float)
    omega1 = np.sqrt(k1)
    zeta1 = b1 / (2 * omega1)
    k = np.empty((robot.n_legs, n_modes))
    b = np.empty((robot.n_legs, n_modes))
    k[:, 0], b[:, 0] = k1, b1
    given_k, given_b = robot.higher_mode_stiffness_per_mass, robot.higher_mode_damping_per_mass
    n_given = 0 if given_k is None else given_k.shape[1]
    for i in range(1, n_modes):
        if i <= n_given:
            k[:, i] = given_k[:, i - 1]
        else:
            k[:, i] = k1 * shapes.frequency_ratio[i] ** 2
        if given_b is not None and i <= given_b.shape[1]:
            b[:, i] = given_b[:, i - 1]
        else:
            b[:, i] = 2 * zeta1 * np.sqrt(k[:, i])
    return k, b, shapes


def forward_frequency_ratios(robot: RobotParams) -> np.ndarray:
    """(legs,): each leg's forward over vertical bending frequencies (1 when the robot gives none)."""
    if robot.forward_frequency_ratio is None:
        return np.ones(robot.n_legs)
    ratio = np.broadcast_to(np.asarray(robot.forward_frequency_ratio, dtype=float), (robot.n_legs,))
    if not np.all(np.isfinite(ratio) & (ratio > 0)):
        raise ValueError(f"robot {robot.name!r}: forward_frequency_ratio must be finite and > 0, got {ratio}")
    return np.array(ratio)


def principal_axis_tilts(robot: RobotParams) -> np.ndarray:
    """(legs,) rad: each leg's principal bending axes turned from the body's y and z (0 when the robot gives none)."""
    if robot.principal_axis_tilt_rad is None:
        return np.zeros(robot.n_legs)
    tilt = np.broadcast_to(np.asarray(robot.principal_axis_tilt_rad, dtype=float), (robot.n_legs,))
    if not np.all(np.isfinite(tilt) & (np.abs(tilt) < np.pi / 2)):
        raise ValueError(f"robot {robot.name!r}: principal_axis_tilt_rad must be finite and within +-pi/2, got {tilt}")
    return np.array(tilt)


def family_directions(robot: RobotParams) -> np.ndarray:
    """(legs, 2 families, 2): the foot's forward (y) and vertical (z) motion per unit modal coordinate.

    Family 0 bends the leg through its width (the forward family), family 1 through its
    thickness (the vertical one); with the principal axes turned by ``tilt`` they move the
    foot along ``(cos, -sin)`` and ``(sin, cos)``: orthonormal, so the modes stay uncoupled
    in the mass matrix.
    """
    tilt = principal_axis_tilts(robot)
    c, s = np.cos(tilt), np.sin(tilt)
    return np.stack([np.stack([c, -s], axis=1), np.stack([s, c], axis=1)], axis=1)


def mode_axis_scales(robot: RobotParams, n_modes: int) -> np.ndarray:
    """(2, n_modes): each mode's forward and vertical actuation relative to the leg's (1: as the leg's).

    Modes driven along different directions and resonating at different frequencies move
    the free foot on a loop (the paper's pseudo-elliptical trajectories), not a line.
    """
    scales = np.ones((2, n_modes))
    if robot.mode_axes is not None:
        axes = np.asarray(robot.mode_axes, dtype=float)
        if axes.ndim != 2 or axes.shape[0] != 2 or not np.all(np.isfinite(axes)):
            raise ValueError(f"robot {robot.name!r}: mode_axes must be finite, (2, modes): forward and vertical rows")
        given = min(n_modes, axes.shape[1])
        scales[:, :given] = axes[:, :given]
    return scales


def leg_masses(robot: RobotParams, n_modes: int) -> LegModes:
    """The effective masses of the first ``n_modes`` leg modes: the robot's own, or beam theory's (Eqs. 1-3).

    Beam theory's eigenvalues are kept either way: they set the frequencies of the higher
    modes the robot does not give.
    """
    shapes = leg_modes(n_modes, robot.leg_beam_mass_kg, robot.foot_mass_kg)
    given = robot.effective_masses_kg
    if given is None:
        return shapes
    if given.shape[1] < n_modes:
        raise ValueError(
            f"robot {robot.name!r} gives effective masses for {given.shape[1]} mode(s); "
            f"n_modes {n_modes} needs them for every mode (n_modes <= {given.shape[1]})"
        )
    return LegModes(shapes.beta, *(np.array(given[row, :n_modes]) for row in range(3)))


def held_force_response(
    mass: np.ndarray, stiffness: np.ndarray, damping: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and position change at the end of ``dt`` per unit impulse of a generalized force held over it.

    ``(1/dt) int_0^dt exp(A s) ds B`` of ``M x'' + C x' + K x = F``, with the diagonal
    ``stiffness`` K and ``damping`` C of the leg modes (Eqs. 4-6), the coordinates after the
    body's (whose rows of K and C are zero): for a small step ``M^-1 - (dt/2) M^-1 C M^-1``.
    A contact force held over a step and applied at its end as an impulse through ``M^-1``
    (an impact's response) misses what the leg dampers take, during the step, of the
    velocity it gives: ``b dt / 2`` of every impulse, an error first order in the step (the
    80 mm robot's speed -5 % at 40 us, restitution 0).
    The position change (for a small step ``(dt/2) M^-1``) keeps a stuck foot in place: half
    the velocity response times ``dt`` let a robot held by friction creep by ``b a dt^2``.
    Both are symmetric, as ``M``, ``C`` and ``K`` are (reciprocity).
    """
    from scipy.linalg import expm, matrix_balance

    n = mass.shape[0]
    n_body = n - len(stiffness)
    minv = np.linalg.inv(mass)
    system = np.zeros((3 * n, 3 * n))  # state (x, v) and the held force
    system[:n, n : 2 * n] = np.eye(n)
    system[n : 2 * n, n_body:n] = -minv[:, n_body:] * stiffness
    system[n : 2 * n, n + n_body : 2 * n] = -minv[:, n_body:] * damping
    system[n : 2 * n, 2 * n :] = minv
    # balanced first: positions, velocities and forces differ by ~omega dt in scale, which
    # makes the unbalanced exponential 10-30x dearer; the scaling is by powers of two (exact)
    balanced, (scale, _) = matrix_balance(system * dt, permute=False, separate=True)
    response = expm(balanced)[: 2 * n, 2 * n :] * (scale[: 2 * n, None] / scale[None, 2 * n :]) / dt
    out = []
    for rigid, exact in ((0.5 * dt * minv, response[:n]), (minv, response[n:])):
        # what the leg modes' springs and dampers take: M (rigid - exact) M. Its body rows and
        # columns are zero (they act inside the robot: the body's generalized momentum
        # changes by external forces only); made so exactly, and symmetric
        taken = mass @ (rigid - exact) @ mass
        taken = 0.5 * (taken + taken.T)
        taken[:n_body] = 0.0
        taken[:, :n_body] = 0.0
        out.append(rigid - minv @ taken @ minv)
    position, velocity = out
    return velocity, position


def assemble(robot: RobotParams, run: RunParams) -> Model:
    """Build the constant matrices of the small-angle model (Eqs. 4-6, 9-12)."""
    n_legs, n_modes, dt = robot.n_legs, run.n_modes, run.time_step_s
    dofs = np.array(DOF_SETS[run.dofs], dtype=np.int64)
    n_body = len(dofs)
    k, b, shapes = mode_parameters(robot, n_modes)
    m_mode = shapes.modal_mass_kg
    p_mode = shapes.participation_mass_kg
    pulse_ratio = shapes.pulse_mass_kg[0] / shapes.pulse_mass_kg  # Eq. 3, relative to mode 1
    axes = mode_axis_scales(robot, n_modes)
    directions = family_directions(robot)  # (legs, family, y/z)

    # Rigid-body mass matrix in all five coordinates: chassis + payload boxes, legs as
    # point masses at their feet (the same points their modal momentum acts at).
    jf_all, jv_all = body_jacobians(robot.foot_position_m)
    mb = np.zeros((5, 5))
    chassis_inertia = box_inertia(robot.chassis_mass_kg, robot.chassis_size_m)
    payload_size = run.payload_size_m or robot.chassis_size_m
    payload_inertia = box_inertia(run.payload_mass_kg, payload_size)
    m_rigid = robot.chassis_mass_kg + run.payload_mass_kg
    mb[0, 0] = mb[1, 1] = m_rigid
    mb[2:, 2:] = np.diag(chassis_inertia + payload_inertia)
    for j in range(n_legs):
        mb += robot.leg_mass_kg * (np.outer(jf_all[j], jf_all[j]) + np.outer(jv_all[j], jv_all[j]))
    qb_grav_all = -GRAVITY_M_S2 * mb[1]  # generalized weight: -g dz/dq summed over masses
    qb_grav_all[0] += run.body_force_n[0]  # external forces at the body origin (not a moment)
    qb_grav_all[1] += run.body_force_n[1]
    mb_sel = mb[np.ix_(dofs, dofs)]
    jf, jv = jf_all[:, dofs], jv_all[:, dofs]

    n_cols = 2 * n_legs * n_modes
    mode_par = np.zeros((n_cols, kernel.N_MODE_PAR))
    mode_leg = np.zeros(n_cols, dtype=np.int64)
    mode_jac = np.zeros((n_cols, n_body))
    # the forward family: the same mode shapes at its own frequencies, the same damping ratios
    ratio = forward_frequency_ratios(robot)[:, None]
    k_axis = (k * ratio**2, k) if robot.forward_frequency_ratio is not None else (k, k)
    b_axis = (b * ratio, b) if robot.forward_frequency_ratio is not None else (b, b)
    props = [propagators(ka, ba, dt) for ka, ba in zip(k_axis, b_axis, strict=True)]  # (legs, modes, 6) each
    for j in range(n_legs):
        for axis in (0, 1):
            for i in range(n_modes):
                c = (2 * j + axis) * n_modes + i
                gain = robot.actuator_gain_m_s2_per_v[j] * pulse_ratio[i]
                gain *= robot.forward_per_vertical[j] * axes[0, i] if axis == 0 else axes[1, i]
                mode_par[c, kernel.MP_K] = k_axis[axis][j, i]
                mode_par[c, kernel.MP_B] = b_axis[axis][j, i]
                mode_par[c, kernel.MP_GAIN] = gain
                dy, dz = directions[j, axis]
                mode_par[c, kernel.MP_GRAV] = -GRAVITY_M_S2 * p_mode[i] / m_mode[i] * dz
                mode_par[c, kernel.MP_DIR_Y] = dy
                mode_par[c, kernel.MP_DIR_Z] = dz
                mode_par[c, kernel.MP_P_OVER_M] = p_mode[i] / m_mode[i]
                mode_par[c, kernel.MP_P] = p_mode[i]
                mode_par[c, kernel.MP_PHI11 : kernel.MP_G2 + 1] = props[axis][j, i]
                mode_leg[c] = j
                mode_jac[c] = dy * jf[j] + dz * jv[j]

    n = n_body + n_cols
    mass = np.zeros((n, n))
    mass[:n_body, :n_body] = mb_sel
    for c in range(n_cols):
        g = n_body + c
        mass[g, g] = m_mode[c % n_modes]
        mass[:n_body, g] = mass[g, :n_body] = mode_par[c, kernel.MP_P] * mode_jac[c]

    a_eff = mb_sel * dt
    for c in range(n_cols):
        pc = mode_par[c, kernel.MP_P]
        a_eff -= pc * mode_par[c, kernel.MP_P_OVER_M] * mode_par[c, kernel.MP_G2] * np.outer(mode_jac[c], mode_jac[c])
    a_eff_inv = np.linalg.inv(a_eff) if n_body else np.zeros((0, 0))

    # Contact rows: 2j normal (z), 2j+1 tangential (y); Delassus operator G M^-1 G^T.
    contact_rows = np.zeros((2 * n_legs, n))
    for j in range(n_legs):
        contact_rows[2 * j, :n_body] = jv[j]
        contact_rows[2 * j + 1, :n_body] = jf[j]
        for axis in (0, 1):
            cols = n_body + (2 * j + axis) * n_modes + np.arange(n_modes)
            contact_rows[2 * j, cols] = directions[j, axis, 1]
            contact_rows[2 * j + 1, cols] = directions[j, axis, 0]
    # An impact acts at an instant (M^-1); a resting foot's force is held over the step
    modal_mass = np.diag(mass)[n_body:]
    held_velocity, held_position = held_force_response(
        mass, modal_mass * mode_par[:, kernel.MP_K], modal_mass * mode_par[:, kernel.MP_B], dt
    )
    responses = [np.linalg.inv(mass), held_velocity, held_position]  # kernel.IMPACT, HELD, HELD_POSITION
    contact_response = np.stack([contact_rows @ r for r in responses])  # row k: R G^T column k (R symmetric)
    delassus = contact_response[: kernel.HELD + 1] @ contact_rows.T

    def index_of(coordinate: int) -> int:
        hits = np.flatnonzero(dofs == coordinate)
        return int(hits[0]) if len(hits) else -1

    scalars = np.zeros(kernel.N_SCALARS)
    scalars[kernel.S_DT] = dt
    scalars[kernel.S_G] = GRAVITY_M_S2
    scalars[kernel.S_DRAG] = robot.drag_coefficient_kg_m
    scalars[kernel.S_CR] = run.surface.coefficient_of_restitution
    scalars[kernel.S_CF] = run.surface.coefficient_of_friction
    scalars[kernel.S_ADHESION] = run.surface.adhesion_force_n
    scalars[kernel.S_VREST] = run.contact.resting_velocity_m_s
    scalars[kernel.S_SLOP] = run.contact.penetration_slop_m
    scalars[kernel.S_GROUND] = 1.0 if run.ground else 0.0
    scalars[kernel.S_VERT] = index_of(1)
    scalars[kernel.S_YAW] = index_of(4)
    scalars[kernel.S_FWD] = index_of(0)

    return Model(
        robot=robot,
        run=run,
        dof_map=dofs,
        mass_matrix=mass,
        mode_par=np.ascontiguousarray(mode_par.T),  # (parameter, column): contiguous per parameter
        mode_leg=mode_leg,
        mode_jac=np.ascontiguousarray(mode_jac),
        a_eff_inv=np.ascontiguousarray(a_eff_inv),
        body_mass=np.ascontiguousarray(mb_sel),
        qb_grav=np.ascontiguousarray(qb_grav_all[dofs]),
        foot_jz=np.ascontiguousarray(jv),
        foot_jy=np.ascontiguousarray(jf),
        clearance=np.asarray(robot.foot_clearance_m, dtype=float).copy(),
        contact_response=np.ascontiguousarray(contact_response),
        delassus=np.ascontiguousarray(delassus),
        scalars=scalars,
        stiffness_per_mass=k,
        damping_per_mass=b,
        modal_mass_kg=m_mode,
        participation_mass_kg=p_mode,
    )
