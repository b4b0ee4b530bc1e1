"""Robots and surfaces of one's own: what a user's YAML may say, what it does, and its errors."""

import os
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, one_axis

from microwalk_ros.cli.main import main
from microwalk_ros.core import kernel
from microwalk_ros.core.actuation import tripod
from microwalk_ros.core.modes import leg_modes
from microwalk_ros.core.robot import GRAVITY_M_S2, RunParams, mode_parameters
from microwalk_ros.core.simulation import Simulation
from microwalk_ros.diagnosis.measurements import load as load_set
from microwalk_ros.io.config import load_robot, load_surfaces, surface
from microwalk_ros.studies.conditions import simulate, variants
from microwalk_ros.studies.experiment import Condition, Numerics

PAPER_ROBOT = (REPO / "config" / "robots" / "proto_80mm.yaml").read_text()
BEAM_THEORY = next(line for line in PAPER_ROBOT.splitlines(keepends=True) if "higher_modes:" in line)


def own_robot(tmp_path: Path, higher_modes: str, name: str = "own.yaml") -> Path:
    """The paper's 80 mm robot with the second mode a user measured."""
    path = tmp_path / name
    path.write_text(PAPER_ROBOT.replace(BEAM_THEORY, higher_modes))
    return path


def edit(path: Path, text: str) -> None:
    """Rewrite a file as an editor would, a moment later (timestamps may be a few ms coarse)."""
    before = path.stat().st_mtime_ns
    path.write_text(text)
    os.utime(path, ns=(before + 10_000_000, before + 10_000_000))


def ring(params, leg: int, mode: int) -> tuple[float, float]:
    """Damped angular frequency and damping ratio of one held leg's vertical mode, rung by an impulse."""
    run = RunParams(load_surfaces()["wood"], dofs="held", ground=False, n_modes=3, time_step_s=2e-6)
    sim = Simulation(params, run)
    sim.run(0.3, sample_rate_hz=1000)  # settle under the leg's own weight first
    sim.v[sim.model.mode_index(leg, 1, mode)] += 0.1
    tr = sim.run(0.02, sample_rate_hz=500_000)
    z = tr.feet[:, leg, kernel.F_Z_REL]
    z = z - np.median(z[-2000:])
    peaks = [i for i in range(1, len(z) - 1) if z[i] > z[i - 1] and z[i] >= z[i + 1] and z[i] > 1e-9]
    omega_d = 2 * np.pi / np.mean(np.diff(tr.t[peaks[:4]]))
    decrement = np.log(z[peaks[0]] / z[peaks[1]])
    return omega_d, decrement / np.sqrt(4 * np.pi**2 + decrement**2)


def test_measured_higher_modes_set_the_legs_resonances(tmp_path):
    """A second mode given per leg (frequency and damping ratio, as an LDV sweep measures them)
    is where the held leg rings; the third, not given, keeps beam theory's ratio to the first;
    Monte Carlo variants scale the measured mode with the first."""
    path = own_robot(
        tmp_path,
        "  higher_modes:\n"
        "    frequency: {value: [[700, 720, 740, 760, 780, 800]], unit: Hz, source: LDV sweep}\n"
        "    damping_ratio: {value: [0.03], unit: '1', source: LDV sweep}\n",
    )
    own, paper = load_robot(path).params, load_robot("proto_80mm").params
    k, b, _ = mode_parameters(own, 3)
    k_paper, _, _ = mode_parameters(paper, 3)
    assert np.sqrt(k[:, 1]) / (2 * np.pi) == pytest.approx([700, 720, 740, 760, 780, 800])
    assert b[:, 1] == pytest.approx(2 * 0.03 * np.sqrt(k[:, 1]))
    assert k[:, 2] == pytest.approx(k_paper[:, 2])  # beyond the given modes: beam theory
    assert k[:, 1] != pytest.approx(k_paper[:, 1], rel=0.05)
    omega_d, zeta = ring(own, leg=3, mode=1)
    assert omega_d == pytest.approx(2 * np.pi * 760 * np.sqrt(1 - 0.03**2), rel=0.01)
    assert zeta == pytest.approx(0.03, rel=0.05)
    variant = variants(load_robot(path), 1, seed=3)[0]
    scale = variant.first_mode_stiffness_per_mass / own.first_mode_stiffness_per_mass
    assert scale != pytest.approx(np.ones(6))
    assert variant.higher_mode_stiffness_per_mass[:, 0] == pytest.approx(
        own.higher_mode_stiffness_per_mass[:, 0] * scale
    )


def test_higher_modes_by_stiffness_and_damping_per_mass_as_table_3_gives_them(tmp_path):
    path = own_robot(
        tmp_path,
        "  higher_modes:\n"
        "    stiffness: {value: [2.0e4], unit: kN/m/kg, source: measured}\n"
        "    damping: {value: [900], unit: Ns/m/kg, source: measured}\n",
    )
    k, b, _ = mode_parameters(load_robot(path).params, 2)
    assert k[:, 1] == pytest.approx(np.full(6, 2.0e7)) and b[:, 1] == pytest.approx(np.full(6, 900.0))


def test_the_forward_over_vertical_ratio_may_be_measured_per_leg(tmp_path):
    """Fig. 12's ratio is an average over the legs measured; a leg's own ratio sets its foot's path
    (a one-axis leg's foot moves on a line, its z/y the same at every drive)."""
    path = tmp_path / "ratios.yaml"
    line = next(x for x in PAPER_ROBOT.splitlines() if "vertical_over_forward:" in x)
    text = one_axis(PAPER_ROBOT).replace(line, "  vertical_over_forward: {value: [10, 10, 5, 10, 10, 20], unit: '1'}")
    path.write_text(text)
    run = RunParams(load_surfaces()["wood"], dofs="held", ground=False, time_step_s=10e-6)
    sim = Simulation(load_robot(path).params, run, tripod(30.0, 120.0))
    sim.run(0.3)
    tr = sim.run(0.2, sample_rate_hz=20_000)
    swing = np.ptp(tr.feet[:, :, kernel.F_Y_REL], axis=0) / np.ptp(tr.feet[:, :, kernel.F_Z_REL], axis=0)
    assert 1 / swing == pytest.approx([10, 10, 5, 10, 10, 20], rel=1e-6)


def test_feet_may_stand_out_by_pair(tmp_path, capsys):
    """A wider middle pair (legs 2 and 5) stands where the config puts it; a list of the wrong length names the pair."""
    path = tmp_path / "wide.yaml"
    path.write_text(PAPER_ROBOT.replace("{value: 35.9, unit: mm,", "{value: [35.9, 45.0, 35.9], unit: mm,"))
    feet = load_robot(path).params.foot_position_m
    assert feet[:, 0] == pytest.approx(1e-3 * np.array([-35.9, -45.0, -35.9, 35.9, 45.0, 35.9]))
    edit(path, PAPER_ROBOT.replace("{value: 35.9, unit: mm,", "{value: [35.9, 45.0], unit: mm,"))
    assert main(["simulate", "--robot", str(path), "--duration", "0.1"]) == 2
    assert "legs.lateral: value must have 3 entries (one per pair), got 2" in capsys.readouterr().err


def with_masses(tmp_path: Path, modal, pulse, participation, unit: str = "kg") -> Path:
    """The paper's 80 mm robot with its legs' effective masses given (as from FEA) instead of beam theory's."""
    entry = "  effective_masses:\n" + "".join(
        f"    {key}: {{value: {[float(x) for x in values]}, unit: {unit}, source: FEA}}\n"
        for key, values in (("modal", modal), ("pulse", pulse), ("participation", participation))
    )
    path = tmp_path / "fea.yaml"
    path.write_text(PAPER_ROBOT.replace(BEAM_THEORY, BEAM_THEORY + entry))
    return path


def test_effective_masses_from_the_config_replace_beam_theory(tmp_path, capsys):
    """Beam theory's own masses given in the config reproduce the run exactly; others set the
    leg's sag under its own weight (g p / m k per mode); a mode without masses cannot run."""
    paper = load_robot("proto_80mm")
    beam = leg_modes(2, paper.params.leg_beam_mass_kg, paper.params.foot_mass_kg)
    same = load_robot(with_masses(tmp_path, beam.modal_mass_kg, beam.pulse_mass_kg, beam.participation_mass_kg))
    cond, num = Condition(120, 30), Numerics(duration_s=0.6, transient_s=0.2)
    assert simulate(same, cond, num)[0] == simulate(paper, cond, num)[0]
    modal, participation = 1.3 * beam.modal_mass_kg, 0.9 * beam.participation_mass_kg
    fea = load_robot(with_masses(tmp_path, modal, beam.pulse_mass_kg, participation)).params
    run = RunParams(load_surfaces()["wood"], dofs="held", ground=False, time_step_s=10e-6)
    sim = Simulation(fea, run)
    sim.run(0.5)
    k, _, _ = mode_parameters(fea, 2)
    sag = -GRAVITY_M_S2 * np.sum(participation / modal / k[0])
    assert sim.run(0.01).feet[-1, 0, kernel.F_Z_REL] == pytest.approx(sag, rel=1e-3)
    assert sag != pytest.approx(
        -GRAVITY_M_S2 * np.sum(beam.participation_mass_kg / beam.modal_mass_kg / k[0]), rel=0.05
    )
    path = with_masses(tmp_path, modal, beam.pulse_mass_kg, participation)
    assert main(["simulate", "--robot", str(path), "--modes", "3", "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "gives effective masses for 2 mode(s); n_modes 3" in err and len(err.strip().splitlines()) == 1


def test_effective_masses_that_claim_more_than_the_leg_are_refused(tmp_path, capsys):
    paper = load_robot("proto_80mm").params
    beam = leg_modes(2, paper.leg_beam_mass_kg, paper.foot_mass_kg)
    path = with_masses(tmp_path, beam.modal_mass_kg, beam.pulse_mass_kg, 1.4 * beam.participation_mass_kg)
    assert main(["simulate", "--robot", str(path), "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "legs.effective_masses: the modes carry participation^2 / modal" in err
    assert f"not less than the leg's mass ({paper.leg_mass_kg * 1e3:.4g} g" in err


def test_a_leg_beam_given_by_its_layers_is_its_mass(tmp_path, capsys):
    """rho A L over the layers (Eqs. 1-3 scale with it): a PLA frame with its PZT strip weighs what
    the sum says, and the robot runs as the same robot given that mass."""
    start = PAPER_ROBOT.index("  beam:")
    end = PAPER_ROBOT.index("\n", PAPER_ROBOT.index("    density:", start)) + 1
    layers = PAPER_ROBOT[start:end]
    assert "value: [3.5, 3.2]" in layers and "value: [0.62, 7.8]" in layers
    layered = tmp_path / "layered.yaml"
    layered.write_text(PAPER_ROBOT)
    beam_kg = 27.9e-3 * (3.5e-3 * 2.0e-3 * 620 + 3.2e-3 * 0.48e-3 * 7800)
    assert load_robot(layered).params.leg_beam_mass_kg == pytest.approx(beam_kg, rel=1e-12)
    mass_line = f"  leg_beam: {{value: {beam_kg!r}, unit: kg, source: x}}\n"
    by_mass = tmp_path / "by_mass.yaml"
    by_mass.write_text(PAPER_ROBOT.replace(layers, "").replace("mass:\n", "mass:\n" + mass_line, 1))
    cond, num = Condition(120, 30), Numerics(duration_s=0.6, transient_s=0.2)
    assert simulate(load_robot(layered), cond, num)[0].forward_velocity_mm_s == pytest.approx(
        simulate(load_robot(by_mass), cond, num)[0].forward_velocity_mm_s, rel=1e-9
    )
    both = tmp_path / "both.yaml"
    both.write_text(PAPER_ROBOT.replace("mass:\n", "mass:\n" + mass_line, 1))
    assert main(["simulate", "--robot", str(both), "--duration", "1"]) == 2
    assert "mass: needs exactly one of 'leg_beam' (a mass) or legs.beam" in capsys.readouterr().err
    edit(layered, layered.read_text().replace("value: [0.62, 7.8]", "value: [0.62, 7.8, 1.0]"))
    assert main(["simulate", "--robot", str(layered), "--duration", "1"]) == 2
    assert "legs.beam.width: value lists 2 layers, another field 3" in capsys.readouterr().err


@pytest.mark.parametrize(
    "change,needle",
    [
        (("variation:", "variaton:"), "<top>: unknown field 'variaton'; allowed: format, name"),
        (
            ("{value: 35.9, unit: mm,", "{value: 35.9, units: mm,"),
            "legs.lateral: unknown field 'units'; allowed: value",
        ),
        (("actuator:\n", "actuator:\n  gain: {value: 1, unit: m/s^2/V, source: x}\n"), "exactly one of 'gain'"),
        (("  calibration:\n", "  calibraton:\n"), "actuator: unknown field 'calibraton'"),
        ((BEAM_THEORY, "  higher_modes:\n    frequncy: {value: [800], unit: Hz}\n"), "unknown field 'frequncy'"),
        (
            (BEAM_THEORY, "  higher_modes:\n    damping_ratio: {value: [0.1], unit: '1'}\n"),
            "one of 'frequency', 'frequency_ratio' or 'stiffness'",
        ),
        (
            (BEAM_THEORY, "  higher_modes:\n    frequency: {value: [[800, 800, 800, 100, 800, 800]], unit: Hz}\n"),
            "mode 2 of leg 4 must lie above mode 1",
        ),
        ((BEAM_THEORY, "  higher_modes:\n    frequency: {value: [[800, 800]], unit: Hz}\n"), "6 numbers (one per leg)"),
        (
            (
                BEAM_THEORY,
                "  higher_modes:\n    frequency: {value: [800, 2400], unit: Hz}\n"
                "    damping_ratio: {value: [0.1], unit: '1'}\n",
            ),
            "damping_ratio: value lists 1 modes, frequency 2",
        ),
    ],
)
def test_a_misspelt_or_inconsistent_robot_field_is_one_line_naming_it(tmp_path, capsys, change, needle):
    """A misspelt optional field is an error, not ignored (``units: mm`` would read a length in metres)."""
    path = tmp_path / "bad.yaml"
    text = PAPER_ROBOT.replace(*change)
    assert text != PAPER_ROBOT
    path.write_text(text)
    assert main(["simulate", "--robot", str(path), "--duration", "0.1"]) == 2
    out, err = capsys.readouterr()
    assert needle in err and err.startswith(f"microwalk: error: {path}: "), err
    assert len(err.strip().splitlines()) == 1 and "forward velocity" not in out


SURFACES = """format: microwalk-surfaces/1
surfaces:
  rubber: {cof: 0.9, cor: 0.3, source: "five sliding tests, LDV drop"}
"""


def test_a_surfaces_file_of_ones_own_works_in_simulate_and_in_measurement_sets(tmp_path, capsys):
    (tmp_path / "lab.yaml").write_text(SURFACES)
    rubber = surface(f"{tmp_path / 'lab.yaml'}:rubber")
    assert (rubber.coefficient_of_friction, rubber.coefficient_of_restitution) == (0.9, 0.3)
    args = ["simulate", "--duration", "0.6", "--transient", "0.2", "--json"]
    assert main([*args, "--surface", f"{tmp_path / 'lab.yaml'}:rubber"]) == 0
    on_rubber = capsys.readouterr().out
    assert main(args) == 0
    assert on_rubber != capsys.readouterr().out  # another ground, another gait
    mset = tmp_path / "set"
    mset.mkdir()
    (mset / "lab.yaml").write_text(SURFACES)
    (mset / "manifest.yaml").write_text(
        "format: microwalk-measurements/1\nrobot: proto_80mm\nsurface: lab.yaml:rubber\n"
    )
    (mset / "conditions.csv").write_text(
        "condition,frequency_hz,amplitude_v,velocity_mm_s,surface\na,110,30,3,\nb,120,30,3,wood\n"
    )
    loaded = load_set(mset)  # the file is read from the set, wherever the tool runs
    assert loaded.surface == f"{(mset / 'lab.yaml').resolve()}:rubber"
    assert [r.condition.surface for r in loaded.rows] == [loaded.surface, "wood"]
    assert surface(loaded.surface) == rubber


def test_an_edited_surfaces_file_is_read_again(tmp_path):
    """The simulator node's surface parameter may name a file the user is still tuning."""
    path = tmp_path / "lab.yaml"
    path.write_text(SURFACES)
    assert surface(f"{path}:rubber").coefficient_of_friction == 0.9
    edit(path, SURFACES.replace("cof: 0.9", "cof: 0.8"))  # the same size
    assert surface(f"{path}:rubber").coefficient_of_friction == 0.8


@pytest.mark.parametrize(
    "text,needle",
    [
        (SURFACES.replace("cor: 0.3", "cor: 1.5"), "surfaces.rubber: surface 'rubber': coefficient_of_restitution"),
        (SURFACES.replace("cof: 0.9", "cof: -0.1"), "coefficient_of_friction must be >= 0"),
        (SURFACES.replace("cof: 0.9, ", ""), "surfaces.rubber: needs 'cof'"),
        (SURFACES.replace("cor: 0.3", "cor: high"), "cor must be a finite number, got 'high'"),
        (
            SURFACES.replace("source:", "adhesion: 1, source:"),
            "unknown field 'adhesion'; allowed: cof, cor, adhesion_mn",
        ),
        (SURFACES.replace("surfaces/1", "surfaces/2"), "format must be 'microwalk-surfaces/1'"),
        (SURFACES.replace("rubber:", "felt:"), "unknown surface 'rubber' in"),
    ],
)
def test_a_bad_surfaces_file_is_one_line_naming_the_field(tmp_path, capsys, text, needle):
    path = tmp_path / "lab.yaml"
    path.write_text(text)
    assert main(["simulate", "--surface", f"{path}:rubber", "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1, err


def test_unknown_surfaces_point_to_the_shipped_ones_and_to_a_file_of_ones_own(tmp_path, capsys):
    assert main(["simulate", "--surface", "ice", "--duration", "0.1"]) == 2
    assert "known: metal, wood, or FILE.yaml:NAME" in capsys.readouterr().err
    assert main(["simulate", "--surface", f"{tmp_path / 'none.yaml'}:ice", "--duration", "0.1"]) == 2
    assert "none.yaml: no such surfaces file" in capsys.readouterr().err


def test_the_data_sheet_shows_what_the_model_derives(capsys):
    """`microwalk robot`: the 80 mm legs' resonances are Table 3's, the calibrated gain gives
    the paper's 166 um free deflection near resonance (the legs' mean), four feet carry the
    resting robot (Fig. 11) and their loads add up to its weight."""
    import json

    assert main(["robot", "proto_80mm", "--json"]) == 0
    sheet = json.loads(capsys.readouterr().out)
    k = np.array([752.0, 752.0, 678.0, 740.0, 1195.0, 645.0]) * 1e3
    assert np.array(sheet["modes"]["frequency_hz"])[:, 0] == pytest.approx(np.sqrt(k) / (2 * np.pi))
    assert sheet["modes"]["higher_modes"] == "beam theory"
    assert np.mean(sheet["free_foot_amplitude_um"]["at_resonance"]) == pytest.approx(166, rel=0.01)
    assert sheet["resting"]["feet_carrying"] == 4
    cfg = load_robot("proto_80mm")
    stiffness, _, masses = mode_parameters(cfg.params, 2)
    compliance = (1.0 / (masses.modal_mass_kg * stiffness)).sum(axis=1)  # tip deflection per newton
    ground_force = 1e-6 * np.array(sheet["resting"]["load_deflection_um"]) / compliance
    assert ground_force.sum() == pytest.approx(cfg.params.total_mass_kg * GRAVITY_M_S2, rel=0.01)
    assert main(["robot", "proto_80mm", "--modes", "3"]) == 0
    table = capsys.readouterr().out
    assert "f3 Hz" in table and "4 of 6 feet carrying it" in table


@pytest.mark.parametrize("name", ["proto_80mm", "proto_30mm", "mm_scale"])
def test_every_shipped_robot_is_driven_near_its_legs_resonance(name):
    """The paper drives near resonance; a config whose nominal drive is far from its legs'
    first mode has a wrong stiffness or drive (mm_scale's stiffness was a tenth of its source's)."""
    from microwalk_ros.studies.datasheet import datasheet

    sheet = datasheet(load_robot(name))
    assert sheet.nominal_frequency_hz == pytest.approx(np.mean(sheet.resonant_frequency_hz), rel=0.25)


def test_the_data_sheet_of_a_robot_of_ones_own_names_its_measured_modes(tmp_path, capsys):
    path = own_robot(tmp_path, "  higher_modes:\n    frequency: {value: [800], unit: Hz, source: LDV}\n")
    assert main(["robot", str(path)]) == 0
    out = capsys.readouterr().out
    assert "higher modes from measured" in out and "    800 " in out
    assert main(["robot", str(path), "--modes", "0"]) == 2
    assert "--modes must be an integer from 1 to 8, got 0" in capsys.readouterr().err


def test_the_data_sheet_says_how_masses_gain_and_forward_actuation_were_derived(capsys):
    assert main(["robot", "proto_30mm"]) == 0
    text = capsys.readouterr().out
    assert "derived: actuator gain" in text and "laminate theory" in text and "1 passive beam(s)" in text
    assert main(["robot", "proto_80mm"]) == 0
    text = capsys.readouterr().out
    assert "rho A L over its layers" in text and "calibrated to a 166 um free amplitude at 30 V" in text
    assert "for the free z/y 10 (every leg)" in text
