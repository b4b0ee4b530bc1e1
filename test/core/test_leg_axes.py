"""Legs that vibrate in two axes: a forward family of modes at its own frequencies, and
per-mode drive along each axis. Off, the model is the one-axis one to the bit; on (the
80 mm robot), the free foot runs on a loop and the physics still holds. Principal axes
turned from y and z move each family's foot along its own direction; untilted, the model is
the aligned one to the bit."""

from dataclasses import fields, replace

import numpy as np
import pytest
from conftest import REPO, one_axis

from microwalk_ros.core import kernel
from microwalk_ros.core.actuation import tripod
from microwalk_ros.core.calibration import with_free_motion_ratio
from microwalk_ros.core.robot import RunParams, Surface, assemble
from microwalk_ros.core.simulation import Simulation
from microwalk_ros.io.config import ConfigError, load_robot


def _one_axis(cfg):
    """The 80 mm robot with legs as stiff forward as vertically, at the same free z/y of 10."""
    return with_free_motion_ratio(replace(cfg.params, forward_frequency_ratio=None), 10.0)


def _two_axes(cfg, ratio=1.75):
    """The 80 mm robot with legs 1.75 times stiffer forward (a leg 1.75 times wider than thick)."""
    return replace(cfg.params, forward_frequency_ratio=np.full(cfg.params.n_legs, ratio))


def _loop_fill(params, frequency_hz=140.0) -> float:
    """Area leg 1's free foot path (y, z) encloses per cycle over its bounding box (a line: 0; a circle: pi/4).

    The body held, in the air: leg 1 alone, driven near its first mode (138 Hz)."""
    sim = Simulation(params, RunParams(Surface("s", 0.59, 0.27), ground=False, dofs="held"), tripod(30, frequency_hz))
    sim.run(0.2)  # the free leg's transient decays (Q ~ 30)
    per = 200
    tr = sim.run(4 / frequency_hz, sample_rate_hz=per * frequency_hz)
    y, z = tr.feet[:, 0, kernel.F_Y_REL], tr.feet[:, 0, kernel.F_Z_REL]
    area = 0.5 * abs(np.sum(y[:-1] * z[1:] - y[1:] * z[:-1])) / 4
    return area / (np.ptp(y) * np.ptp(z))


def test_ratio_one_and_unit_mode_axes_are_the_one_axis_model_to_the_bit(proto_80mm):
    run = RunParams(Surface("s", 0.59, 0.27), n_modes=2)
    line = _one_axis(proto_80mm)
    base = assemble(line, run)
    same = replace(line, forward_frequency_ratio=np.ones(6), mode_axes=np.ones((2, 2)))
    other = assemble(same, run)
    for f in fields(base):
        a, b = getattr(base, f.name), getattr(other, f.name)
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b), f.name


def test_a_leg_stiffer_forward_moves_its_free_foot_on_a_loop(proto_80mm, figure):
    """The z modes resonate near the drive, the stiffer forward ones do not: their phases
    differ and the foot runs on an ellipse (the paper's pseudo-elliptical trajectories)."""
    line = _loop_fill(_one_axis(proto_80mm))
    loop = _loop_fill(_two_axes(proto_80mm))
    shipped = _loop_fill(proto_80mm.params)
    label = "free foot path area / bounding box at 140 Hz: one axis, forward 1.75x stiffer, the 80 mm robot"
    figure(label, [line, loop, shipped])
    assert line < 0.01
    assert loop > 0.5 and shipped > 0.5


# the two-axes robot, and the same with its legs' principal axes turned 20 deg (its actuation as loaded)
ROBOTS = {
    "two axes": lambda cfg: _two_axes(cfg),
    "turned axes": lambda cfg: replace(_two_axes(cfg), principal_axis_tilt_rad=np.full(6, np.radians(20.0))),
}


@pytest.mark.parametrize("robot", ROBOTS)
def test_two_axes_keep_forward_momentum_without_friction_and_cannot_walk(proto_80mm, robot):
    params = ROBOTS[robot](proto_80mm)
    sim = Simulation(params, RunParams(Surface("ice", 0.59, 0.0)), tripod(30, 120))
    fwd = int(sim.model.scalars[kernel.S_FWD])
    row = sim.model.mass_matrix[fwd]
    p0, c0 = row @ sim.v, row @ sim.x / row[fwd]
    sim.run(1.0)
    assert abs(row @ sim.v - p0) < 1e-12
    # no walking: the centre of mass stays (1 um in 1 s) while the body sways against its legs
    assert abs(row @ sim.x / row[fwd] - c0) < 1e-6


@pytest.mark.parametrize("robot", ROBOTS)
def test_two_axes_an_undriven_robot_comes_to_rest_and_never_gains_energy(proto_80mm, robot):
    params = replace(ROBOTS[robot](proto_80mm), mode_axes=np.array([[1.0, 3.0], [1.0, 0.2]]))
    sim = Simulation(params, RunParams(Surface("s", 0.59, 0.27), time_step_s=2e-6))
    sim.x[int(sim.model.scalars[kernel.S_VERT])] = 0.3e-3
    energies = [sim.energy_j()]
    for _ in range(300):
        sim.step(500)
        energies.append(sim.energy_j())
    e = np.array(energies)
    scale = e[0] - e[-1]
    assert scale > 0 and np.all(np.diff(e) <= 1e-6 * scale)


def test_mode_axes_scale_each_mode_s_drive_along_each_axis(proto_80mm):
    run = RunParams(Surface("s", 0.59, 0.27), n_modes=2)
    base = assemble(proto_80mm.params, run)
    scaled = assemble(replace(proto_80mm.params, mode_axes=np.array([[2.0, 0.0], [0.5, -1.0]])), run)
    gain0, gain1 = base.mode_par[kernel.MP_GAIN], scaled.mode_par[kernel.MP_GAIN]
    n = 2  # modes; columns (2 j + axis) n + i, axis 0 forward
    for j in range(6):
        fwd, vert = slice(2 * j * n, 2 * j * n + n), slice((2 * j + 1) * n, (2 * j + 2) * n)
        assert np.allclose(gain1[fwd], gain0[fwd] * [2.0, 0.0]) and np.allclose(gain1[vert], gain0[vert] * [0.5, -1.0])


def _robot_yaml(tmp_path, legs_extra: str) -> str:
    text = one_axis((REPO / "config" / "robots" / "proto_80mm.yaml").read_text())
    text = text.replace("\nlegs:\n", "\nlegs:\n" + legs_extra, 1)
    path = tmp_path / "two_axes.yaml"
    path.write_text(text)
    return str(path)


def test_robot_yaml_gives_the_forward_frequencies_and_mode_axes(tmp_path, proto_80mm):
    path = _robot_yaml(
        tmp_path,
        '  forward_frequency_ratio: {value: 1.75, unit: "1", source: "derived: width / thickness, 3.5 / 2.0 mm"}\n'
        '  mode_axes:\n    forward: {value: [1, 2], unit: "1", source: "assumed"}\n'
        '    vertical: {value: [1, 0.5], unit: "1", source: "assumed"}\n',
    )
    p = load_robot(path).params
    assert np.array_equal(p.forward_frequency_ratio, np.full(6, 1.75))
    assert np.array_equal(p.mode_axes, [[1.0, 2.0], [1.0, 0.5]])
    # the calibration to the free vertical amplitude counts mode 2's vertical drive
    assert p.actuator_gain_m_s2_per_v[0] != pytest.approx(proto_80mm.params.actuator_gain_m_s2_per_v[0], rel=1e-9)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ('  forward_frequency_ratio: {value: 0, unit: "1"}\n', "forward_frequency_ratio"),
        ('  forward_frequency_ratio: {value: [1, 2], unit: "1"}\n', "6 entries"),
        ('  mode_axes:\n    forward: {value: [1, 2], unit: "1"}\n    vertical: {value: [1], unit: "1"}\n', "vertical"),
        (
            '  mode_axes:\n    forward: {value: [1, .nan], unit: "1"}\n    vertical: {value: [1, 1], unit: "1"}\n',
            "forward",
        ),
        ('  mode_axes:\n    forward: {value: [1], unit: "1"}\n', "vertical"),
        ('  mode_axes:\n    forwards: {value: [1], unit: "1"}\n', "forwards"),
    ],
)
def test_wrong_axes_in_a_robot_yaml_name_the_field(tmp_path, extra, message):
    with pytest.raises(ConfigError, match=message):
        load_robot(_robot_yaml(tmp_path, extra))


def test_a_higher_mode_given_as_a_frequency_ratio_sits_at_that_ratio_on_every_leg(tmp_path, proto_80mm):
    from microwalk_ros.core.robot import mode_parameters

    text = (REPO / "config" / "robots" / "proto_80mm.yaml").read_text()
    line = next(x for x in text.splitlines() if x.strip().startswith("higher_modes:"))
    text = text.replace(line, '  higher_modes: {frequency_ratio: {value: [1.75], unit: "1"}, source: "derived: w / t"}')
    path = tmp_path / "ratio.yaml"
    path.write_text(text)
    k, _, _ = mode_parameters(load_robot(str(path)).params, 2)
    assert np.allclose(np.sqrt(k[:, 1] / k[:, 0]), 1.75)
    assert np.array_equal(k[:, 0], proto_80mm.params.first_mode_stiffness_per_mass)


# Principal bending axes turned from the body's y and z (an oblique section: Fig. 3's
# misaligned strip): each family moves the foot along its own direction, both axes at once.
TILT = np.radians(20.0)


def _turned(cfg, tilt=TILT):
    """The 80 mm robot with every leg's principal axes turned by ``tilt`` (its actuation as loaded)."""
    return replace(cfg.params, principal_axis_tilt_rad=np.full(cfg.params.n_legs, tilt))


def _with_tilt(tmp_path, degrees) -> str:
    """The shipped 80 mm robot YAML with its legs.principal_axis_tilt set to ``degrees`` (a number or text)."""
    lines = (REPO / "config" / "robots" / "proto_80mm.yaml").read_text().splitlines(keepends=True)
    at = next(i for i, x in enumerate(lines) if x.startswith("  principal_axis_tilt:"))
    assert lines[at + 1].strip() == "value: 0"
    lines[at + 1] = lines[at + 1].replace("0", str(degrees))
    path = tmp_path / "turned.yaml"
    path.write_text("".join(lines))
    return str(path)


def test_unturned_principal_axes_are_the_aligned_model_to_the_bit(proto_80mm):
    run = RunParams(Surface("s", 0.59, 0.27), n_modes=2)
    base = assemble(proto_80mm.params, run)
    other = assemble(replace(proto_80mm.params, principal_axis_tilt_rad=np.zeros(6)), run)
    for f in fields(base):
        a, b = getattr(base, f.name), getattr(other, f.name)
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b), f.name
    assert np.array_equal(
        with_free_motion_ratio(proto_80mm.params, 10.0).forward_per_vertical,
        with_free_motion_ratio(
            replace(proto_80mm.params, principal_axis_tilt_rad=np.zeros(6)), 10.0
        ).forward_per_vertical,
    )


@pytest.mark.parametrize(("axis", "direction"), [(1, (np.sin(TILT), np.cos(TILT))), (0, (np.cos(TILT), -np.sin(TILT)))])
def test_each_family_moves_the_foot_along_its_turned_direction(proto_80mm, axis, direction):
    """A kick to one mode coordinate moves the held leg's foot along that family's principal
    direction: the vertical family forward as it rises, the forward family down as it goes
    forward (the difference to an unkicked run: the system is linear in the air)."""
    params = _turned(proto_80mm)
    run = RunParams(Surface("s", 0.59, 0.27), ground=False, dofs="held")
    paths = []
    for kick in (0.0, 0.01):
        sim = Simulation(params, run)
        sim.v[sim.model.mode_index(0, axis, 0)] = kick
        tr = sim.run(0.01, sample_rate_hz=20000.0)
        paths.append(tr.feet[:, 0, [kernel.F_Y_REL, kernel.F_Z_REL]])
    moved = paths[1] - paths[0]
    along = moved @ np.array(direction)
    across = moved @ np.array([direction[1], -direction[0]])
    assert np.max(np.abs(along)) > 1e-6  # the kick moved the foot (metres)
    assert np.max(np.abs(across)) < 1e-9 * np.max(np.abs(along)) + 1e-15


def test_turned_axes_calibrate_to_the_stated_free_ratio_and_amplitude_as_simulated(tmp_path, proto_80mm):
    """Loading a robot with turned axes finds the forward actuation and gain that give the
    config's free z/y (10) and free vertical amplitude (166 um); a simulated held leg, driven
    at the frequency the calibration found its resonance at, shows both. (4 deg: the
    vertical modes alone move the foot forward by tan(tilt) of their rise, and the forward
    ones, out of phase by about a quarter cycle at the vertical resonance, cannot cancel it,
    so a free z/y of 10 needs a tilt below about 6 deg.)"""
    from microwalk_ros.core.calibration import free_vertical_amplitudes, held_foot_columns, resonant_amplitude

    p = load_robot(_with_tilt(tmp_path, 4)).params  # forward 1.39 times stiffer, as shipped
    assert np.allclose(p.principal_axis_tilt_rad, np.radians(4.0))
    k, b, _, gz = held_foot_columns(p, 2)
    _, at_hz = resonant_amplitude(k[0], b[0], p.actuator_gain_m_s2_per_v[0] * gz[0], 30.0)
    sim = Simulation(p, RunParams(Surface("s", 0.59, 0.27), ground=False, dofs="held"), tripod(30, at_hz))
    sim.run(0.3)
    tr = sim.run(10 / at_hz, sample_rate_hz=400 * at_hz)
    y, z = tr.feet[:, 0, kernel.F_Y_REL], tr.feet[:, 0, kernel.F_Z_REL]
    assert 0.5 * np.ptp(z) == pytest.approx(free_vertical_amplitudes(p, 30.0)[0], rel=0.01)
    assert np.mean(free_vertical_amplitudes(p, 30.0)) == pytest.approx(166e-6, rel=1e-6)
    assert np.ptp(z) / np.ptp(y) == pytest.approx(10.0, rel=0.03)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("100", "principal_axis_tilt.*outside its bounds"),
        ("[1, 2]", "6 entries"),
        (".nan", "principal_axis_tilt"),
        ("ten", "number"),
    ],
)
def test_a_wrong_principal_axis_tilt_names_the_field(tmp_path, value, message):
    with pytest.raises(ConfigError, match=message):
        load_robot(_with_tilt(tmp_path, value))


def test_a_free_ratio_turned_axes_cannot_give_is_an_error_naming_the_leg(proto_80mm):
    with pytest.raises(ValueError, match="leg 1: no forward actuation .* free z/y 10 .* 20 deg"):
        with_free_motion_ratio(_turned(proto_80mm), 10.0)


def test_turned_axes_within_fig12_s_bound_walk_the_tripod_backwards(tmp_path, figure):
    """Turned 5 deg (the most Fig. 12's free z/y of 10 allows is 5.7), eight leg variants walk
    the tripod backwards at 130 Hz / 45 V, where the aligned ones walk forward: the forward
    family, now moving the foot down as it goes forward, turns the foot's loop near its
    resonance. Judged on the ensembles' means and their standard errors (chaotic runs)."""
    from microwalk_ros.studies import Condition, Numerics, batch_speeds, variants

    stats = []
    for cfg in (load_robot(REPO / "config" / "robots" / "proto_80mm.yaml"), load_robot(_with_tilt(tmp_path, -5))):
        v = batch_speeds(cfg, [Condition(130.0, 45.0)], Numerics(duration_s=3.0, fast=True), variants(cfg, 8, 1))[0]
        stats.append((v.mean(), v.std(ddof=1) / np.sqrt(len(v))))
    (aligned, se_a), (turned, se_t) = stats
    figure(
        "tripod 130 Hz / 45 V, 8 robots, mm/s: aligned mean and s.e., turned -5 deg mean and s.e.",
        [aligned, se_a, turned, se_t],
    )
    assert turned + 2 * se_t < 0
    assert aligned - turned > 2 * np.hypot(se_a, se_t)
