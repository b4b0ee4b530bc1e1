"""A live simulation's settings (studies.live): checked without assembling, built, carried across rebuilds."""

from dataclasses import replace

import pytest

from microwalk_ros.core.actuation import SquareWave, tripod
from microwalk_ros.io.config import ConfigError
from microwalk_ros.studies import live

BASE = live.SimulationSettings(
    effects=(),
    robot="proto_80mm",
    surface="wood",
    payload_ratio=1.0,
    dofs="5dof",
    n_modes=2,
    time_step=0.0,
    seed=-1,
    initial_x=0.0,
    initial_y=0.0,
    initial_heading=0.0,
)


@pytest.mark.parametrize(
    "change, error, words",
    [
        ({"dofs": "held"}, ValueError, "dofs must be one of '5dof', '3dof'"),
        ({"robot": "no_such_robot"}, ConfigError, "no_such_robot"),
        ({"surface": "ice"}, ConfigError, "unknown surface 'ice'"),
        ({"effects": ("chassis_mode:frequency_hz=9999",)}, ValueError, "frequency_hz"),
        ({"effects": ("warp_drive:gain=1",)}, ValueError, "warp_drive"),
    ],
)
def test_settings_are_checked_naming_the_field(change, error, words):
    with pytest.raises(error, match=words):
        live.check(replace(BASE, **change))


def test_checking_settings_does_not_assemble_the_model(monkeypatch):
    """The parameter callback checks a change cheaply; the model is assembled once, after it is accepted."""
    import microwalk_ros.core.simulation as simulation

    def no(*_args, **_kwargs):
        raise AssertionError("assembled")

    monkeypatch.setattr(simulation, "assemble", no)
    prepared = live.check(replace(BASE, effects=("tether_drag:pull_per_weight=0.01",), n_modes=3))
    assert [e.name for e, _ in prepared.effects] == ["tether_drag"] and prepared.exp.run.n_modes == 3
    with pytest.raises(AssertionError, match="assembled"):
        live.build(prepared)


def test_a_built_simulation_stands_idle_at_its_initial_pose():
    built = live.build(replace(BASE, initial_x=0.1, initial_y=-0.2, initial_heading=0.5))
    assert list(built.sim.path[:3]) == [0.1, -0.2, 0.5] and built.sim.t == 0.0
    assert all(w.amplitude_v == 0.0 for w in built.sim.waveforms)


def test_a_rebuild_carries_time_path_and_drive_over_unless_the_change_places_the_robot():
    old = live.build(BASE).sim
    old.set_waveforms(tripod(30.0, 120.0))
    old.step(500)
    new = live.build(replace(BASE, surface="metal")).sim
    assert live.carry_over(new, old, placed=False) is None
    assert new.t == old.t and list(new.path) == list(old.path) and new.waveforms == old.waveforms
    placed = live.build(replace(BASE, initial_x=1.0))
    assert replace(BASE, initial_x=1.0).places(BASE) and not replace(BASE, seed=3).places(BASE)
    assert live.carry_over(placed.sim, old, placed=True) is None and placed.sim.path[0] == 1.0


def test_a_drive_the_new_step_cannot_resolve_leaves_the_legs_idle_and_says_why():
    old = live.build(BASE).sim
    old.set_waveforms([SquareWave(30.0, 10_000.0)] * 6)  # resolved at 20 us, not at 100 us
    coarse = live.build(replace(BASE, time_step=1e-4)).sim
    problem = live.carry_over(coarse, old, placed=False)
    assert problem and "cannot be resolved" in problem and coarse.t == old.t


def test_drive_side_effects_act_on_a_commanded_square_wave():
    settings = replace(BASE, effects=("piezo_nonlinearity:alpha_per_v=0.01",))
    built = live.build(settings)
    wave = SquareWave(60.0, 120.0)
    assert live.through_effects(wave, built.sim, settings, built.effects).amplitude_v != 60.0
    assert live.through_effects(wave, built.sim, BASE, []).amplitude_v == 60.0
