"""Legs that vibrate in two axes: a forward family of modes at its own frequencies, and
per-mode drive along each axis. Off, the model is the one-axis one to the bit; on (the
80 mm robot), the free foot runs on a loop and the physics still holds."""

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


def test_two_axes_keep_forward_momentum_without_friction_and_cannot_walk(proto_80mm):
    params = _two_axes(proto_80mm)
    sim = Simulation(params, RunParams(Surface("ice", 0.59, 0.0)), tripod(30, 120))
    fwd = int(sim.model.scalars[kernel.S_FWD])
    row = sim.model.mass_matrix[fwd]
    p0, c0 = row @ sim.v, row @ sim.x / row[fwd]
    sim.run(1.0)
    assert abs(row @ sim.v - p0) < 1e-12
    # no walking: the centre of mass stays (1 um in 1 s) while the body sways against its legs
    assert abs(row @ sim.x / row[fwd] - c0) < 1e-6


def test_two_axes_an_undriven_robot_comes_to_rest_and_never_gains_energy(proto_80mm):
    params = replace(_two_axes(proto_80mm), mode_axes=np.array([[1.0, 3.0], [1.0, 0.2]]))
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
