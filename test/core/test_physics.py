"""Physical properties the model must keep beyond the paper's figures."""

from dataclasses import replace

import numpy as np
import pytest
import yaml
from conftest import REPO, speed

from microwalk_ros.core import kernel
from microwalk_ros.core.actuation import SquareWave, tripod
from microwalk_ros.core.kernel.contact import PGS_TOLERANCE
from microwalk_ros.core.robot import GRAVITY_M_S2, RunParams, Surface
from microwalk_ros.core.simulation import Simulation
from microwalk_ros.io.config import load_robot, robot_names, surface
from microwalk_ros.studies.conditions import batch_speeds, experiment, simulate, variants
from microwalk_ros.studies.experiment import Condition, Numerics, drive

WOOD = Surface("wood", 0.59, 0.27)


def test_free_leg_resonates_at_sqrt_k_with_configured_damping(proto_80mm, figure):
    """A held leg rung by an impulse oscillates at the damped natural frequency of Table 3."""
    sim = Simulation(proto_80mm.params, RunParams(WOOD, dofs="held", ground=False, n_modes=1, time_step_s=5e-6))
    j = 0
    sim.v[sim.model.mode_index(j, 1, 0)] = 0.1
    sim.x[sim.model.mode_index(j, 1, 0)] = 0.0
    tr = sim.run(0.05, sample_rate_hz=100_000)
    z = tr.feet[:, j, kernel.F_Z_REL]
    z = z - z[-1000:].mean()
    k = proto_80mm.params.first_mode_stiffness_per_mass[j]
    b = proto_80mm.params.first_mode_damping_per_mass[j]
    zeta = b / (2 * np.sqrt(k))
    peaks = [i for i in range(1, len(z) - 1) if z[i] > z[i - 1] and z[i] >= z[i + 1] and z[i] > 1e-7]
    period = np.mean(np.diff(tr.t[peaks[:4]]))
    omega_d = 2 * np.pi / period
    figure(
        "leg 1 ringing: damped frequency (Hz) and its expected value",
        [omega_d / (2 * np.pi), np.sqrt(k * (1 - zeta**2)) / (2 * np.pi)],
    )
    assert np.sqrt(k) * np.sqrt(1 - zeta**2) == pytest.approx(omega_d, rel=0.01)
    decrement = np.log(z[peaks[0]] / z[peaks[1]])
    zeta_measured = decrement / np.sqrt(4 * np.pi**2 + decrement**2)
    figure("leg 1 ringing: damping ratio and the configured one", [zeta_measured, zeta])
    assert zeta_measured == pytest.approx(zeta, rel=0.03)


def _drop(cfg, height_m, cor=0.59, cof=0.27, duration=0.3, dofs="5dof", adhesion_n=0.0):
    sim = Simulation(cfg.params, RunParams(Surface("s", cor, cof, adhesion_n), dofs=dofs, time_step_s=2e-6))
    vert = int(sim.model.scalars[kernel.S_VERT])
    sim.x[vert] = height_m
    return sim, vert


def test_dropped_foot_rebounds_with_the_configured_restitution(proto_80mm, figure):
    for cor in (0.3, 0.59, 0.9):
        sim, _ = _drop(proto_80mm, 0.2e-3, cor=cor)
        before, after = None, None
        while after is None:
            tr = sim.step(1, 1)
            if tr.contact[0].any():
                j = int(np.argmax(tr.contact[0]))
                before = tr.events[0, 2]
                after = tr.feet[0, j, kernel.F_VZ_GROUND]
        figure(f"rebound ratio at CoR {cor:g}", after / -before)
        assert after / -before == pytest.approx(cor, abs=0.02)


@pytest.mark.parametrize("name", ["wood", "metal"])
def test_table4_s_trapped_robot_measures_its_surface_s_restitution_at_the_feet(proto_80mm, name, figure):
    """Table 4's CoR was measured on the robot trapped to move vertically only, from each leg's
    sudden changes in z velocity (LDV): the model's trapped, driven robot gives its surface's CoR
    back at the feet, within Table 4's spread. The body of a dropped robot, in contrast,
    rebounds on its legs' springs by much the same whatever the surface: a surface's CoR is its
    feet's, not the body's."""
    ground = surface(name)
    sim = Simulation(proto_80mm.params, RunParams(ground, dofs="vertical", time_step_s=20e-6), tripod(30, 130))
    sim.run(0.1)
    ratios = []
    for _ in range(10_000):
        tr = sim.step(1, 1)
        for _t, leg, v_before, _, _ in tr.events:
            if v_before < -5 * sim.model.run.contact.resting_velocity_m_s:  # an impact, not a resting foot
                ratios.append(tr.feet[0, int(leg), kernel.F_VZ_GROUND] / -v_before)
    figure(
        f"{name}: feet's rebound ratio, mean of {len(ratios)} impacts, and Table 4's CoR",
        [np.mean(ratios), ground.coefficient_of_restitution],
    )
    assert len(ratios) >= 20
    spread = yaml.safe_load((REPO / "config" / "surfaces.yaml").read_text())["surfaces"][name]["cor_pm"]
    assert np.mean(ratios) == pytest.approx(ground.coefficient_of_restitution, abs=spread)
    body = []
    for cor in (0.3, 0.9):
        sim, vert = _drop(proto_80mm, 1e-3, cor=cor, dofs="vertical")
        tr = sim.run(0.04, sample_rate_hz=100_000)
        vz = tr.body_twist[:, 1]
        first = int(tr.contact.any(axis=1).argmax())
        after = vz[first:]
        up = int(np.argmax(after > 0))
        body.append(after[up : up + int(np.argmax(after[up:] < 0))].max() / -vz[first])
    figure("a dropped robot's body rebound at foot CoR 0.3 and 0.9", body)
    assert abs(body[0] - body[1]) < 0.1 and min(body) > 0.5


def test_friction_impulse_follows_eq8(proto_80mm):
    """One foot of a held leg (equal effective masses in y and z) hits the ground sliding."""
    for cof, vy in ((0.27, 0.05), (0.27, 0.002), (0.1, -0.05)):
        sim = Simulation(proto_80mm.params, RunParams(Surface("s", 0.5, cof), dofs="held", time_step_s=1e-6))
        m = sim.model
        j = 0
        vz = -0.1
        for i in range(m.n_modes):  # all velocity in the first mode, foot at the ground
            sim.v[m.mode_index(j, 1, i)] = vz if i == 0 else 0.0
            sim.v[m.mode_index(j, 0, i)] = vy if i == 0 else 0.0
        sim.x[m.mode_index(j, 1, 0)] = 1e-9 - m.clearance[j]
        tr = sim.step(1, 1)
        e = tr.events[tr.events[:, 1] == j][0]
        vz_after = tr.feet[0, j, kernel.F_VZ_GROUND]
        vy_after = tr.feet[0, j, kernel.F_VY_GROUND]
        vz0, vy0 = e[2], vy  # velocities at impact (gravity over one step is negligible)
        expected = max(0.0, vy0 - cof * (vz_after - vz0)) if vy0 > 0 else min(0.0, vy0 + cof * (vz_after - vz0))
        assert vy_after == pytest.approx(expected, abs=2e-4)


@pytest.mark.parametrize("adhesion_n", [0.0, 5e-3])
def test_zero_friction_conserves_forward_momentum_and_cannot_walk(proto_80mm, adhesion_n):
    """Adhesion pulls normal to the ground only: it cannot make a frictionless robot walk."""
    sim = Simulation(proto_80mm.params, RunParams(Surface("ice", 0.59, 0.0, adhesion_n)), tripod(30, 120))
    fwd = int(sim.model.scalars[kernel.S_FWD])
    p0 = sim.model.mass_matrix[fwd] @ sim.v
    tr = sim.run(2.0)
    p1 = sim.model.mass_matrix[fwd] @ sim.v
    assert abs(p1 - p0) < 1e-12
    walking = speed(proto_80mm, Condition(120, 30))
    frictionless = speed(proto_80mm, Condition(120, 30, cof=0.0))
    assert abs(frictionless) < 0.01 * abs(walking)
    assert np.all(np.isfinite(tr.body_pose))


@pytest.mark.parametrize("adhesion_n", [0.0, 5e-3])
def test_undriven_robot_comes_to_rest_and_never_gains_energy(proto_80mm, adhesion_n):
    sim, _ = _drop(proto_80mm, 0.3e-3, duration=1.0, adhesion_n=adhesion_n)
    energies = [sim.energy_j()]
    for _ in range(500):
        sim.step(500)
        energies.append(sim.energy_j())
    e = np.array(energies)
    scale = e[0] - e[-1]
    assert np.all(np.diff(e) <= 1e-6 * scale)
    kinetic = 0.5 * sim.v @ sim.model.mass_matrix @ sim.v
    assert kinetic < 1e-6 * scale


def test_adhesion_holds_the_feet_of_a_weakly_driven_robot(proto_80mm):
    """A pull-off force of a third of each foot's load stops the marginal gait (10 V, 130 Hz)
    and changes a stronger one (20 V) relatively less: the voltage-dependent signature
    diagnosis looks for."""
    from microwalk_ros.studies.effects import resolve

    num = Numerics(duration_s=1.5, transient_s=0.4)
    adhesion = [(resolve("foot_adhesion"), {"pulloff_force_mn": 4.0})]

    def mm_s(cond, effects):
        return simulate(proto_80mm, cond, num, effects=effects)[0].forward_velocity_mm_s

    weak, strong = Condition(130, 10), Condition(130, 20)
    free = mm_s(weak, [])
    assert free > 0.2 and mm_s(weak, adhesion) < 0.2 * free
    strong_free = mm_s(strong, [])
    assert abs(mm_s(strong, adhesion) - strong_free) / strong_free < 0.5 * abs(mm_s(weak, adhesion) - free) / free


@pytest.mark.slow
@pytest.mark.parametrize("name", robot_names())
def test_ten_seconds_without_nan_or_penetration(name):
    cfg = load_robot(name)
    cond = Condition(cfg.nominal_frequency_hz, cfg.nominal_amplitude_v)
    duration = 10.0 if name != "mm_scale" else 2.0
    summary, tr = simulate(cfg, cond, Numerics(duration_s=duration))
    slop = 0.2
    assert np.all(np.isfinite(tr.body_pose)) and np.all(np.isfinite(tr.feet))
    assert summary.max_penetration_um <= slop + 0.05


@pytest.mark.slow
@pytest.mark.parametrize(
    "robot,cond,duration_s,pulloff_mn",
    [
        ("proto_80mm", Condition(130, 30), 10.0, 0.0),
        ("proto_30mm", Condition(1400, 15), 10.0, 0.0),
        ("proto_80mm", Condition(110, 30), 10.0, 5.0),
        ("mm_scale", Condition(7000, 10), 3.0, 0.0),
    ],
    ids=["80mm-nominal", "30mm", "80mm-adhesion", "mm-scale"],
)
def test_speed_converges_in_the_time_step(robot, cond, duration_s, pulloff_mn, figure):
    """Halving the config's time step changes the speed by less than 2 %.

    The 80 mm robot at its nominal 130 Hz is the hard case: four feet slide in contact
    almost all the cycle. The 30 mm robot's flight is chaotic, so a 10 s mean speed
    carries about 1 % of sampling noise (10 us against 5 us: +0.6 %; against 1 us, and at
    60 V, in the tests below). With foot adhesion a stance foot is held in tension; if the
    rise it makes within a step (~ dt^2) counted as separation, the robot would walk as if
    its feet did not stick at 20 us and slow to a third at 2 us. The mm-scale robot (30 legs
    at 7 kHz, 1 us) walks ~100 mm/s; 3 s hold 21 000 of its cycles.
    """
    from microwalk_ros.studies.effects import resolve

    cfg = load_robot(robot)
    dt = cfg.time_step_s
    effects = [(resolve("foot_adhesion"), {"pulloff_force_mn": pulloff_mn})] if pulloff_mn else []
    if robot == "mm_scale":  # 30 legs: single robots scatter by 1-2 %; the mean of four is the figure
        robots = [cfg.params] + variants(cfg, 3, seed=0)
        v1 = batch_speeds(cfg, [cond], Numerics(duration_s=duration_s, time_step_s=dt), robots)[0]
        v2 = batch_speeds(cfg, [cond], Numerics(duration_s=duration_s, time_step_s=dt / 2), robots)[0]
        figure(f"each robot's speed at {dt * 1e6:g} us against {dt * 5e5:g} us (relative)", v1 / v2 - 1)
        v1, v2 = v1.mean(), v2.mean()
    else:
        v1 = speed(cfg, cond, Numerics(duration_s=duration_s, time_step_s=dt), effects)
        v2 = speed(cfg, cond, Numerics(duration_s=duration_s, time_step_s=dt / 2), effects)
    figure(f"speed at {dt * 1e6:g} us and {dt * 5e5:g} us (mm/s)", [v1, v2])
    assert v1 == pytest.approx(v2, rel=0.02)


def test_same_seed_same_result(proto_80mm):
    a = variants(proto_80mm, 3, seed=7)
    b = variants(proto_80mm, 3, seed=7)
    c = variants(proto_80mm, 3, seed=8)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.first_mode_stiffness_per_mass, y.first_mode_stiffness_per_mass)
    assert not np.array_equal(a[0].first_mode_stiffness_per_mass, c[0].first_mode_stiffness_per_mass)
    num = Numerics(duration_s=1.0)
    s1, _ = simulate(proto_80mm, Condition(130, 30), num, a[0])
    s2, _ = simulate(proto_80mm, Condition(130, 30), num, b[0])
    assert s1.forward_velocity_mm_s == s2.forward_velocity_mm_s


def test_square_wave_edges_take_effect_at_their_exact_time(proto_80mm):
    """Edges a fraction of a step apart give the response a 50x finer step gives (not rounded)."""
    shift = 0.25 * 20e-6 * 130  # a quarter of a 20 us step, as a fraction of the period

    def foot_z(dt, phase):
        run = RunParams(WOOD, dofs="held", ground=False, time_step_s=dt)
        sim = Simulation(proto_80mm.params, run, [SquareWave(30, 130, phase=phase)] * 6)
        tr = sim.run(0.02, sample_rate_hz=50_000)
        return tr.feet[:, 0, kernel.F_Z_REL]

    coarse, fine = foot_z(20e-6, shift), foot_z(0.4e-6, shift)
    effect = np.max(np.abs(fine - foot_z(0.4e-6, 0.0)))
    assert effect > 1e-7
    assert np.max(np.abs(coarse - fine)) < 0.01 * effect


@pytest.mark.parametrize("frequency_hz", [110.0, 130.0, 140.0, 1400.0, 5000.0])
def test_square_wave_level_at_an_edge_is_the_level_after_it(frequency_hz):
    """At each switching instant the stepper finds, the voltage is already the new level.

    A step that starts on an edge reads the level there and the next edge after it; had
    the two disagreed, the leg would hold the old level for half a period.
    """
    no_table = np.zeros(1)
    for phase in (0.0, 0.5, 0.25, 1.0 / 3.0):
        for duty in (0.5, 0.3):
            par = np.array([30.0, 2.0, frequency_hz, duty, phase])
            t = 0.0
            for _ in range(200):
                edge_s, after_v = kernel.next_switch(kernel.WAVE_SQUARE, par, no_table, no_table, 0, t)
                assert edge_s > t
                assert kernel.voltage(kernel.WAVE_SQUARE, par, no_table, no_table, 0, edge_s) == after_v
                midway = 0.5 * (t + edge_s)
                assert kernel.voltage(kernel.WAVE_SQUARE, par, no_table, no_table, 0, midway) == 4.0 - after_v
                t = edge_s


def test_a_robot_held_by_friction_does_not_creep(proto_80mm):
    """Undriven, pulled forward at half the friction limit, the robot settles and stays put.

    Friction on a foot that stays stuck acts through every step; when its impulse corrected
    only velocities, the robot crept forward by 92 um a second at its configured step.
    What is left grows as about dt^2.5 (0.03 um/s at 20 us, 5 um/s at 80 us: a residual
    motion of the pinned legs that the step excites).
    """
    weight_n = proto_80mm.params.total_mass_kg * GRAVITY_M_S2
    pull_n = 0.5 * WOOD.coefficient_of_friction * weight_n
    run = RunParams(WOOD, time_step_s=proto_80mm.time_step_s, body_force_n=(pull_n, 0.0))
    sim = Simulation(proto_80mm.params, run, [SquareWave(0.0, 130.0)] * proto_80mm.params.n_legs)
    settled = sim.run(1.0, sample_rate_hz=1000.0).path[-1, 0]
    later = sim.run(1.0, sample_rate_hz=1000.0).path[-1, 0]
    assert abs(later - settled) < 0.1e-6  # m, over a second: under 0.05 % of the slowest converged gait


@pytest.mark.parametrize("kind", [kernel.IMPACT, kernel.HELD, kernel.MIXED], ids=["impact", "held", "mixed"])
@pytest.mark.parametrize("friction", [0.0, 0.3, 1.0])
def test_exact_contact_solve_meets_eq7_eq8_and_agrees_with_gauss_seidel(proto_80mm, friction, kind):
    """The active-set contact solve's impulses satisfy restitution (Eq. 7) and the friction
    cone (Eq. 8) exactly, agree with projected Gauss-Seidel, and come again from a kept
    factorization; from any guessed status of the feet; for an impact, for a force held
    over a (coarse) step, and for a mixed solve (each foot's impulse held over its own share
    of the step: an operator that is not symmetric)."""
    from microwalk_ros.core.robot import assemble

    model = assemble(proto_80mm.params, RunParams(Surface("test", 0.5, friction), time_step_s=80e-6))
    rng = np.random.default_rng(7)
    if kind == kernel.MIXED:  # row k: impulse k's effect, held over a share of the step drawn per foot
        share = np.repeat(rng.choice([0.0, 0.3, 0.8, 1.0], model.delassus.shape[1] // 2), 2)
        delassus = model.delassus[kernel.IMPACT] + share[:, None] * (
            model.delassus[kernel.HELD] - model.delassus[kernel.IMPACT]
        )
        assert not np.allclose(delassus, delassus.T, rtol=1e-3, atol=0)
    else:
        delassus = model.delassus[kind]
    n_rows = delassus.shape[0]
    n_legs = n_rows // 2
    inv_diag = 1.0 / np.diag(delassus)
    solved, draws = 0, 200
    for _ in range(draws):
        active = np.flatnonzero(rng.random(n_legs) < 0.6)
        if active.size == 0:
            continue
        active_list = np.zeros(n_legs, dtype=np.int64)
        active_list[: active.size] = active
        vfeet = np.zeros(n_rows)
        vfeet[2 * active] = rng.uniform(-5e-3, 1e-3, active.size)  # normal: approaching up to 5 mm/s
        vfeet[2 * active + 1] = rng.uniform(-3e-3, 3e-3, active.size)
        target = np.zeros(n_legs)
        target[active] = np.where(vfeet[2 * active] < -5e-4, -0.5 * vfeet[2 * active], 0.0)
        workspace = kernel.exact_workspace(n_legs)
        guess = workspace.last
        guess[active] = rng.integers(-1, 4, active.size)  # any guess: off, stuck, sliding, apart
        lam = np.zeros(n_rows)
        if not kernel.exact_contacts(
            active.size, active_list, vfeet, target, delassus, friction, inv_diag, lam, workspace, kind
        ):
            continue
        solved += 1
        after = vfeet + delassus.T @ lam  # delassus[k, i]: row i's velocity change per impulse k
        for j in active:
            l_n, l_t, v_n, v_t = lam[2 * j], lam[2 * j + 1], after[2 * j], after[2 * j + 1]
            assert l_n >= -1e-12 and v_n >= target[j] - 1e-7
            if l_n > 0:
                assert v_n == pytest.approx(target[j], abs=1e-9)  # restitution, or rest (Eq. 7)
            # inside the cone (Eq. 8), to the solver's velocity tolerance on the foot's tangential row
            assert abs(l_t) <= friction * l_n * (1 + 1e-9) + PGS_TOLERANCE * inv_diag[2 * j + 1]
            if abs(l_t) < friction * l_n * (1 - 1e-9):
                assert abs(v_t) < 1e-9  # stuck
            elif friction > 0 and l_n > 0:
                assert v_t * l_t <= 1e-7 * abs(l_t) / inv_diag[2 * j + 1]  # sliding against its friction
        reference = np.zeros(n_rows)
        kernel.gauss_seidel(
            active.size,
            active_list,
            np.zeros(n_legs, np.int8),
            np.zeros(n_rows),
            reference,
            vfeet.copy(),
            target,
            delassus,
            inv_diag,
            friction,
            0.0,
        )
        assert np.max(np.abs(lam - reference) / inv_diag) < 1e-5  # m/s
        again = np.zeros(n_rows)
        kernel.exact_contacts(
            active.size, active_list, vfeet, target, delassus, friction, inv_diag, again, workspace, kind
        )
        np.testing.assert_array_equal(again, lam)
    assert solved >= 0.9 * draws * (1 - 0.4**n_legs)


def test_held_contact_force_acts_through_the_leg_dampers(proto_80mm):
    """A resting foot's impulse, a force held over the step, is what a damped mode makes of it.

    With the body held, each mode is an oscillator of its own: the velocity it gains from a
    unit force held over ``dt`` is the propagator's ``g2`` (Eqs. 4-6, an independent
    closed form), less than the ``dt`` an impulse through ``M^-1`` gives it by about
    ``b dt / 2``, and its displacement ``g1``; the two responses meet as the step shrinks,
    and both are symmetric.
    """
    from microwalk_ros.core.oscillator import propagator
    from microwalk_ros.core.robot import assemble

    for dt in (1e-6, 80e-6):
        model = assemble(proto_80mm.params, RunParams(WOOD, dofs="held", time_step_s=dt))
        for kind in (kernel.IMPACT, kernel.HELD):
            np.testing.assert_allclose(model.delassus[kind], model.delassus[kind].T, rtol=1e-12, atol=0)
        for leg in range(model.n_legs):
            for mode in range(model.n_modes):
                c = model.mode_index(leg, 1, mode)
                mass = model.mass_matrix[c, c]
                k, b = model.mode_par[kernel.MP_K, c], model.mode_par[kernel.MP_B, c]
                g1, g2 = propagator(k, b, dt)[4:]
                held = model.contact_response[kernel.HELD, 2 * leg, c]
                assert held == pytest.approx(g2 / dt / mass, rel=1e-9)
                moved = model.contact_response[kernel.HELD_POSITION, 2 * leg, c]
                assert moved == pytest.approx(g1 / dt / mass, rel=1e-9)
                assert held == pytest.approx((1 - b * dt / 2) / mass, rel=(k + b * b) * dt * dt)
                assert model.contact_response[kernel.IMPACT, 2 * leg, c] == pytest.approx(1 / mass, rel=1e-12)


@pytest.mark.parametrize("name, dt", [("proto_80mm", 80e-6), ("proto_30mm", 20e-6)])
def test_a_force_held_over_a_step_moves_the_free_robot_as_its_equations_integrated_do(name, dt):
    """The held response of the coupled robot (body free, every leg mode) is the motion of ``M x'' + C x' + K x = F``.

    Integrated independently (classical Runge-Kutta, a thousand substeps) from rest with
    each unit impulse spread over the step as a force: the velocity and the position at the
    step's end are the held responses' columns.
    """
    from microwalk_ros.core.robot import assemble, held_force_response

    model = assemble(load_robot(name).params, RunParams(WOOD, time_step_s=dt))
    mass, n_body, n = model.mass_matrix, model.n_body, model.n_coordinates
    modal_mass = np.diag(mass)[n_body:]
    stiffness = np.zeros(n)
    damping = np.zeros(n)
    stiffness[n_body:] = modal_mass * model.mode_par[kernel.MP_K]
    damping[n_body:] = modal_mass * model.mode_par[kernel.MP_B]
    velocity, position = held_force_response(mass, stiffness[n_body:], damping[n_body:], dt)
    minv = np.linalg.inv(mass)
    force = np.eye(n) / dt  # one column per coordinate pushed

    def rate(x, v):
        return v, minv @ (force - stiffness[:, None] * x - damping[:, None] * v)

    x, v = np.zeros((n, n)), np.zeros((n, n))
    h = dt / 1000
    for _ in range(1000):
        k1 = rate(x, v)
        k2 = rate(x + 0.5 * h * k1[0], v + 0.5 * h * k1[1])
        k3 = rate(x + 0.5 * h * k2[0], v + 0.5 * h * k2[1])
        k4 = rate(x + h * k3[0], v + h * k3[1])
        x = x + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    np.testing.assert_allclose(velocity, v, rtol=0, atol=1e-9 * np.abs(velocity).max())
    np.testing.assert_allclose(position, x, rtol=0, atol=1e-9 * np.abs(position).max())


def test_plastic_contact_converges_at_second_order_steps(proto_80mm):
    """With restitution 0 the coarse step keeps the speed within 1 % of 1 us up to 60 us.

    Every contact is then a held force or a plastic landing: before a resting foot's force
    went through the leg dampers (``HELD``), this error was first order, -1.0 / -2.9 /
    -5.2 % at 10 / 25 / 40 us (nominal robot and four variants, 130 Hz / 30 V).
    """
    robots = [proto_80mm.params] + variants(proto_80mm, 2, seed=0)
    cond = [Condition(130, 30, cor=0.0)]
    fine = batch_speeds(proto_80mm, cond, Numerics(duration_s=3.0, time_step_s=1e-6), robots)[0]
    coarse = batch_speeds(proto_80mm, cond, Numerics(duration_s=3.0, time_step_s=60e-6), robots)[0]
    np.testing.assert_allclose(coarse, fine, rtol=0.01)


def test_each_drive_of_a_batch_runs_at_its_own_converged_step(proto_80mm):
    """A batch of drives whose converged steps differ (100 us at 100 Hz, 69 us at 150 Hz)
    gives each drive, to the bit, the speed it has when batched alone: the slow drive is
    not run at the fast one's step."""
    conds = [Condition(100, 30), Condition(150, 30)]
    num = Numerics(duration_s=0.6, transient_s=0.2, fast=True)
    robots = [proto_80mm.params] + variants(proto_80mm, 2, seed=0)
    steps = [proto_80mm.fast_step_s(c.frequency_hz) for c in conds]
    assert steps[0] > 1.4 * steps[1]  # the drives ask for different steps
    together = batch_speeds(proto_80mm, conds, num, robots)
    alone = np.vstack([batch_speeds(proto_80mm, [c], num, robots) for c in conds])
    assert np.array_equal(together, alone)
    at_the_finer = batch_speeds(proto_80mm, conds[:1], replace(num, time_step_s=steps[1]), robots)[0]
    assert not np.array_equal(together[0], at_the_finer)


def test_a_batch_reuses_an_assembled_model_only_for_a_robot_and_run_of_equal_content(proto_80mm):
    """Assembled models are kept by content: an equal copy of a robot is read back with the
    speed a fresh assembly gives, to the bit; a robot differing in one number (its legs 1 %
    stiffer) or a run differing in its step is assembled anew, never served a stale model."""
    from microwalk_ros.core import batch

    robot = proto_80mm.params
    run = RunParams(surface("wood"), time_step_s=BATCH_130HZ_STEP_S)
    waves = [tripod(30, 130)]
    batch._models.clear()
    first = batch.forward_speeds([robot], run, waves, 0.3, 0.1)
    assert len(batch._models) == 1
    copy = replace(robot, first_mode_stiffness_per_mass=robot.first_mode_stiffness_per_mass.copy())
    assert np.array_equal(batch.forward_speeds([copy], run, waves, 0.3, 0.1), first)
    assert len(batch._models) == 1  # read back, not assembled again
    stiffer = replace(robot, first_mode_stiffness_per_mass=1.01 * robot.first_mode_stiffness_per_mass)
    finer = replace(run, time_step_s=0.5 * BATCH_130HZ_STEP_S)
    others = [batch.forward_speeds([r], rp, waves, 0.3, 0.1) for r, rp in ((stiffer, run), (robot, finer))]
    assert len(batch._models) == 3
    assert not np.array_equal(others[0], first) and not np.array_equal(others[1], first)
    batch._models.clear()  # the speed of a robot assembled from nothing
    assert np.array_equal(batch.forward_speeds([copy], run, waves, 0.3, 0.1), first)


BATCH_130HZ_STEP_S = 80e-6  # bench/speed.py's step for the 130 Hz cases
BATCH_110HZ_STEP_S = 100e-6  # and for the 110 Hz ones
BENCH_30MM_STEP_S = 20e-6  # and for the 30 mm robot


def test_a_landing_inside_a_coarse_step_takes_the_impact_a_fine_step_gives(proto_30mm):
    """One 20 us step with a touchdown in it gives the impulses twenty 1 us steps give.

    From the states of a 1 us run of the 30 mm robot (its feet land at 0.1-0.2 m/s while
    the leg springs decelerate them at some 3000 m/s^2), each 20 us interval is stepped
    once at 20 us and twenty times at 1 us. The touchdown, estimated from the end of the
    step alone (its velocity extrapolated back), was missed in two of three landings,
    which then took the impact at the step's end with the velocity left there: the normal
    impulse 3 % off in the median, up to 70 %, and the speed +7.5 % at 20 us. Without the
    slop (0 here) both step sizes land a foot where it reaches the ground.
    """
    fine_step, k = 1e-6, 20
    cond = Condition(1400, 15)
    exp = experiment(proto_30mm, cond, Numerics(time_step_s=fine_step), proto_30mm.params)
    run = replace(exp.run, contact=replace(exp.run.contact, penetration_slop_m=0.0))
    waves = drive(cond, exp.robot.n_legs)
    fine = Simulation(exp.robot, run, waves)
    coarse = Simulation(exp.robot, replace(run, time_step_s=k * fine_step), waves)
    fine.step(200_000)  # past the transient
    errors = []
    for _ in range(2000):
        for name in ("x", "v", "path", "time", "contact_state", "contact_impulse", "wave_state"):
            getattr(coarse, name)[...] = getattr(fine, name)
        by_fine = fine.step(k, k).events
        by_coarse = coarse.step(1, 1).events
        if len(by_fine) == 1 and len(by_coarse) == 1 and by_fine[0, 1] == by_coarse[0, 1]:
            errors.append(abs(by_coarse[0, 3] / by_fine[0, 3] - 1.0))  # normal impulse
    assert len(errors) >= 50
    assert np.quantile(errors, 0.95) < 0.01


@pytest.mark.slow
def test_30mm_robot_converges_at_the_benchmark_step(proto_30mm, figure):
    """bench/speed.py steps the 30 mm robot at 20 us: the mean speed of four robots within 1.5 % of 1 us.

    Its flight is chaotic, so each robot's 10 s mean carries about 1 % of noise; their mean
    is the systematic error.
    """
    robots = [proto_30mm.params] + variants(proto_30mm, 3, seed=0)
    cond = [Condition(1400, 15)]
    fine = batch_speeds(proto_30mm, cond, Numerics(duration_s=10.0, time_step_s=1e-6), robots)[0]
    coarse = batch_speeds(proto_30mm, cond, Numerics(duration_s=10.0, time_step_s=BENCH_30MM_STEP_S), robots)[0]
    figure(
        f"15 V, {BENCH_30MM_STEP_S * 1e6:g} us against 1 us: each robot, then the mean (relative)",
        [*(coarse / fine - 1), coarse.mean() / fine.mean() - 1],
    )
    assert coarse.mean() == pytest.approx(fine.mean(), rel=0.015)


@pytest.mark.slow
def test_30mm_chaotic_drive_converges_over_a_long_window(proto_30mm, figure):
    """At 60 V the 30 mm robot's flight is chaotic: a single robot's mean speed moves by a
    few per cent with the rounding of any step, which is averaging noise, not a step error,
    and differs from one CPU or compiler to the next. So the ensemble is judged: over 30 s
    the mean of four robots at the config's 10 us lies within 1 % of their 1 us mean,
    widened by two standard errors of the robots' own scatter. The benchmark's 20 us step
    is its 15 V case's (``test_30mm_robot_converges_at_the_benchmark_step``); at 60 V it is
    recorded, not asserted: about 2 % fast, with little scatter, on numba 0.68.
    """
    robots = [proto_30mm.params] + variants(proto_30mm, 3, seed=0)
    cond = [Condition(1400, 60)]
    fine = batch_speeds(proto_30mm, cond, Numerics(duration_s=30.0, time_step_s=1e-6), robots)[0]
    for dt in (proto_30mm.time_step_s, BENCH_30MM_STEP_S):
        coarse = batch_speeds(proto_30mm, cond, Numerics(duration_s=30.0, time_step_s=dt), robots)[0]
        figure(
            f"60 V, {dt * 1e6:g} us against 1 us over 30 s: each robot, then the mean (relative)",
            [*(coarse / fine - 1), coarse.mean() / fine.mean() - 1],
        )
        scatter = np.std(coarse / fine - 1, ddof=1) / np.sqrt(len(robots))
        figure(f"60 V, {dt * 1e6:g} us: standard error of the robots' scatter (relative)", scatter)
        if dt == proto_30mm.time_step_s:
            assert coarse.mean() == pytest.approx(fine.mean(), rel=0.01 + 2 * scatter), f"{dt * 1e6:g} us"


@pytest.mark.slow
def test_110hz_drive_converges_at_the_batch_benchmark_step(proto_80mm, figure):
    """bench/speed.py steps the 110 Hz batch at 100 us: five of its robots within 2 % of 1 us.

    (All 256 of the batch: the mean +0.60 %, the worst +0.88 %; at 120 us two were off by
    more than 2 %, up to +6.2 %.)
    """
    robots = [proto_80mm.params] + variants(proto_80mm, 4, seed=0)
    cond = [Condition(110, 30)]
    fine = batch_speeds(proto_80mm, cond, Numerics(duration_s=3.0, time_step_s=1e-6), robots)[0]
    coarse = batch_speeds(proto_80mm, cond, Numerics(duration_s=3.0, time_step_s=BATCH_110HZ_STEP_S), robots)[0]
    figure(f"110 Hz, {BATCH_110HZ_STEP_S * 1e6:g} us against 1 us: each robot (relative)", coarse / fine - 1)
    np.testing.assert_allclose(coarse, fine, rtol=0.02)


@pytest.fixture(scope="module")
def batch_130hz(proto_80mm):
    """The nominal robot and four variants at 130 Hz / 30 V: speeds at 1 us and at the benchmark's step."""
    robots = [proto_80mm.params] + variants(proto_80mm, 4, seed=0)
    cond = [Condition(130, 30)]
    fine = batch_speeds(proto_80mm, cond, Numerics(duration_s=3.0, time_step_s=1e-6), robots)[0]
    coarse = batch_speeds(proto_80mm, cond, Numerics(duration_s=3.0, time_step_s=BATCH_130HZ_STEP_S), robots)[0]
    return fine, coarse


@pytest.mark.slow
def test_nominal_drive_converges_at_the_batch_benchmark_step(batch_130hz, figure):
    """bench/speed.py steps the 130 Hz batch at 80 us: its robots' speeds as a 1 us run gives them.

    Within 2 % or 0.01 mm/s (below what a video tracker resolves), as
    ``bench/convergence.py`` counts the batch: the drive sits on the model's gait
    transition, where near-stalled variants (0.2 mm/s here) move by a few um/s with any
    change of rounding.
    """
    fine, coarse = batch_130hz
    error = np.abs(coarse - fine)
    figure(f"130 Hz, {BATCH_130HZ_STEP_S * 1e6:g} us against 1 us: each robot (mm/s)", coarse - fine)
    assert np.all((error <= 0.02 * np.abs(fine)) | (error <= 0.01))  # mm/s


def test_split_steps_keep_the_mean_speed_at_the_batch_benchmark_step(batch_130hz, figure):
    """The Monte Carlo mean speed (what the paper's error bars are drawn around) at 80 us is
    within 0.5 % of 1 us.

    A landing splits its step; a resting foot's force over the parts takes its share of the
    held response (``kernel.MIXED``); through ``M^-1`` alone the damper's share would be
    missed in every step with a landing.
    """
    fine, coarse = batch_130hz
    figure(
        f"130 Hz, {BATCH_130HZ_STEP_S * 1e6:g} us against 1 us: the mean (relative)", coarse.mean() / fine.mean() - 1
    )
    assert abs(coarse.mean() - fine.mean()) <= 0.005 * fine.mean()


@pytest.mark.slow
def test_the_default_fast_step_converges_at_faster_drives(proto_80mm, figure):
    """simulate and sweep run at the config's fast step: at drives faster than the ones it
    was derived at (the period rule, not the 100 us cap, sets it) five robots' speeds are a
    1 us run's, within 2 % or 0.01 mm/s, and their mean within 1 %."""
    robots = [proto_80mm.params] + variants(proto_80mm, 4, seed=0)
    conds = [Condition(160, 40), Condition(200, 60), Condition(300, 100)]
    for cond in conds:
        dt = proto_80mm.fast_step_s(cond.frequency_hz)
        assert dt < proto_80mm.fast_time_step_s  # the period rule sets it
        fine = batch_speeds(proto_80mm, [cond], Numerics(duration_s=3.0, time_step_s=1e-6), robots)[0]
        fast = batch_speeds(proto_80mm, [cond], Numerics(duration_s=3.0, fast=True), robots)[0]
        figure(
            f"{cond.frequency_hz:g} Hz {cond.amplitude_v:g} V at {dt * 1e6:g} us: against 1 us (relative)",
            fast / fine - 1,
        )
        error = np.abs(fast - fine)
        assert np.all((error <= 0.02 * np.abs(fine)) | (error <= 0.01)), (cond, fast, fine)
        assert fast.mean() == pytest.approx(fine.mean(), rel=0.01)
