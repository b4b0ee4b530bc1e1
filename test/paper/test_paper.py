"""Validation against the paper's stated results, with its own measured ranges as tolerances.

Where the model, with the physically derived parameters of config/robots, does not meet
a figure, the test stays and is marked xfail with the reason: that gap is information
(the sim-to-real diagnosis uses it), not something to tune away.
"""

from dataclasses import replace

import numpy as np
import pytest
import yaml
from conftest import REPO, speed

from microwalk_ros.core import kernel
from microwalk_ros.core.actuation import SquareWave
from microwalk_ros.core.robot import RunParams
from microwalk_ros.core.simulation import Simulation
from microwalk_ros.io.config import surface
from microwalk_ros.studies.conditions import simulate, variants
from microwalk_ros.studies.experiment import Condition, Numerics

pytestmark = pytest.mark.slow  # (pytest -m "not slow": the fast tests alone)

FACTS = yaml.safe_load((REPO / "data" / "paper_facts.yaml").read_text())
RESULTS = {r["id"]: r for r in FACTS["results"]}


def test_free_vertical_amplitude_80mm_at_60v_near_resonance(proto_80mm, figure):
    """Held robot, no ground, 60 V peak-to-peak square wave at each leg's resonance."""
    target = RESULTS["free_vertical_deflection_80mm"]["value_um"]
    amps = []
    for j in range(6):
        f = np.sqrt(proto_80mm.params.first_mode_stiffness_per_mass[j]) / (2 * np.pi)
        best = 0.0
        for ff in np.linspace(0.8 * f, 1.1 * f, 13):
            sim = Simulation(
                proto_80mm.params, RunParams(surface("wood"), dofs="held", ground=False), [SquareWave(30, ff)] * 6
            )
            tr = sim.run(0.15, sample_rate_hz=20_000)
            z = tr.feet[tr.t > 0.1, j, kernel.F_Z_REL]
            best = max(best, 0.5 * (z.max() - z.min()) * 1e6)
        amps.append(best)
    figure("free vertical amplitude, mean of the six legs (um)", np.mean(amps))
    assert np.mean(amps) == pytest.approx(target, rel=0.15)


def test_vertical_over_forward_ratio_is_ten(proto_80mm, figure):
    sim = Simulation(
        proto_80mm.params, RunParams(surface("wood"), dofs="held", ground=False), [SquareWave(30, 138)] * 6
    )
    tr = sim.run(0.15, sample_rate_hz=20_000)
    keep = tr.t > 0.1
    z = np.ptp(tr.feet[keep, 0, kernel.F_Z_REL])
    y = np.ptp(tr.feet[keep, 0, kernel.F_Y_REL])
    figure("free foot z/y", z / y)
    assert z / y == pytest.approx(RESULTS["yz_motion_ratio_80mm"]["z_over_y"], rel=0.05)


def test_more_axial_motion_walks_faster(proto_80mm, figure):
    """Fig. 12 (140 Hz, metal): "given a fixed vertical motion, an increase in axial motion is
    correlated with an increase in the robot's forward velocity". The Monte Carlo mean of five
    robots at z/y ratios 20, 10 and 5 rises by more than its spread each time."""
    from microwalk_ros.studies.conditions import batch_speeds

    robots = [proto_80mm.params] + variants(proto_80mm, 4, seed=0)
    conds = [Condition(140, 30, surface="metal", vertical_over_forward=r) for r in (20.0, 10.0, 5.0)]
    speeds = batch_speeds(proto_80mm, conds, Numerics(duration_s=2.0), robots)
    mean, spread = speeds.mean(axis=1), speeds.std(axis=1)
    figure("speed at z/y 20, 10, 5, mean of 5 robots (mm/s)", mean)
    assert np.all(np.diff(mean) > spread[1:])


@pytest.mark.xfail(
    reason="30 mm actuator gain is derived by L^2/t^2 scaling from the 80 mm calibration (the paper "
    "states no 30 mm leg amplitude); with it the body flies most of the time and walks ~15 mm/s, "
    "about 4x the measured 2.2-4.1 mm/s",
    strict=True,
    raises=AssertionError,
)
def test_speed_30mm_15v(proto_30mm, figure):
    lo, hi = RESULTS["speed_30mm_15v"]["measured_range_mm_s"]
    v = speed(proto_30mm, Condition(1400, 15))
    figure("30 mm speed at 1400 Hz / 15 V (mm/s)", v)
    assert lo <= v <= hi


@pytest.mark.xfail(
    reason="same derived 30 mm gain: ~55 mm/s at 60 V against 12-26 mm/s measured", strict=True, raises=AssertionError
)
def test_speed_30mm_60v(proto_30mm, figure):
    lo, hi = RESULTS["speed_30mm_60v"]["measured_range_mm_s"]
    v = speed(proto_30mm, Condition(1400, 60))
    figure("30 mm speed at 1400 Hz / 60 V (mm/s)", v)
    assert lo <= v <= hi


@pytest.mark.xfail(
    reason="in range at 110 and 120 Hz (3.3, 2.6 mm/s) but 0.9 and 0.2 mm/s at 130 and 140 Hz, where the four "
    "loaded feet of the 80 mm model no longer leave the ground (contact duty ~1): the measured ~3 mm/s holds to 140 Hz",
    strict=True,
    raises=AssertionError,
)
def test_speed_80mm_wood_30v_near_resonance(proto_80mm, figure):
    v = np.array([speed(proto_80mm, Condition(f, 30)) for f in (110, 120, 130, 140)])
    figure("speed on wood at 30 V, 110/120/130/140 Hz (mm/s)", v)
    assert np.all((2.0 <= v) & (v <= 4.5))


def test_speed_80mm_same_order_as_measured(proto_80mm, figure):
    """Weaker than the paper's range, but a real check: mean over 110-140 Hz, same sign and order."""
    v = np.mean([speed(proto_80mm, Condition(f, 30)) for f in (110, 120, 130, 140)])
    figure("mean speed on wood at 30 V over 110-140 Hz (mm/s)", v)
    assert 0.3 * 3.0 <= v <= 3.0 * 3.0
    assert 2.0 <= speed(proto_80mm, Condition(110, 30)) <= 4.5


def test_30mm_body_stays_airborne_for_several_leg_cycles(proto_30mm, figure):
    summary, tr = simulate(proto_30mm, Condition(1400, 15), Numerics(duration_s=2.0))
    figure("30 mm airborne fraction", summary.airborne_fraction)
    figure("30 mm footfalls per drive cycle, mean of the legs", np.mean(summary.impacts_per_cycle))
    # footfalls are fewer than one per drive cycle: the body is in the air between them
    assert np.mean(summary.impacts_per_cycle) < 0.5
    assert summary.airborne_fraction > 0.5


@pytest.mark.xfail(
    reason="the derived 30 mm gain throws the body too high: its first body-z spectral peak is "
    "below 50 Hz (long flights), not in the measured 50-100 Hz band",
    strict=True,
    raises=AssertionError,
)
def test_30mm_body_z_first_fft_peak_in_50_100_hz(proto_30mm, figure):
    lo, hi = RESULTS["body_bounce_30mm"]["first_fft_peak_hz_range"]
    summary, _ = simulate(proto_30mm, Condition(1400, 15), Numerics(duration_s=4.0))
    figure("30 mm first body-z spectral peak (Hz)", summary.body_z_first_peak_hz)
    assert lo <= summary.body_z_first_peak_hz <= hi


def test_80mm_foot_impact_every_actuation_cycle(proto_80mm, figure):
    summary, _ = simulate(proto_80mm, Condition(130, 30), Numerics(duration_s=2.0))
    loaded = [i for i, c in enumerate(summary.contact_duty) if c > 0.05]
    figure("80 mm footfalls per drive cycle, legs 1-6", summary.impacts_per_cycle)
    assert len(loaded) >= 4
    for i in loaded:
        assert summary.impacts_per_cycle[i] == pytest.approx(1.0, abs=0.1)


@pytest.mark.xfail(
    reason="in this model low friction lets stance feet slip in the phase that would drag the body "
    "back, so speed rises as CoF falls (3.5 mm/s at 0.05-0.1 against 2.5 at 0.3); the paper's Fig. 13 shows a "
    "drop below 0.1. Only at CoF = 0 does speed vanish (momentum)",
    strict=True,
    raises=AssertionError,
)
def test_friction_below_0p1_cuts_speed_by_more_than_half(proto_80mm, figure):
    nominal = speed(proto_80mm, Condition(120, 30, cof=0.3))
    low = speed(proto_80mm, Condition(120, 30, cof=0.05))
    figure("speed at CoF 0.05 and 0.3, 120 Hz / 30 V (mm/s)", [low, nominal])
    assert low < 0.5 * nominal


def test_friction_above_0p3_has_little_influence(proto_80mm, figure):
    v = [speed(proto_80mm, Condition(120, 30, cof=c)) for c in (0.3, 0.6, 1.0)]
    figure("speed at CoF 0.3, 0.6, 1.0 (mm/s)", v)
    assert max(v) - min(v) < 0.15 * np.mean(v)


@pytest.mark.xfail(
    reason="the model's speed rises slightly with CoR (2.44, 2.57, 2.59 mm/s at 0.2, 0.5, 0.9): "
    "feet come to rest by repeated bounces within each stance whatever CoR",
    strict=True,
    raises=AssertionError,
)
def test_lower_restitution_gives_higher_speed(proto_80mm, figure):
    v = [speed(proto_80mm, Condition(120, 30, cor=c)) for c in (0.2, 0.5, 0.9)]
    figure("speed at CoR 0.2, 0.5, 0.9 (mm/s)", v)
    assert v[0] > v[1] > v[2]


def _voltage_trend(cfg, n_modes):
    volts = np.arange(15, 46, 5)
    return volts, np.array(
        [speed(cfg, Condition(140, v, surface="metal"), Numerics(duration_s=3.0, n_modes=n_modes)) for v in volts]
    )


@pytest.mark.xfail(
    reason="the model's speed rises monotonically with voltage at 140 Hz on metal above 20 V (0 to 7.4 mm/s "
    "over 20-45 V) with one or two modes alike; no local maximum appears",
    strict=True,
    raises=AssertionError,
)
def test_two_mode_model_has_a_local_speed_maximum_in_voltage(proto_80mm, figure):
    _, v = _voltage_trend(proto_80mm, 2)
    figure("two modes, metal, 140 Hz, 15-45 V (mm/s)", v)
    inner = [i for i in range(1, len(v) - 1) if v[i] > v[i - 1] and v[i] > v[i + 1]]
    assert inner


@pytest.mark.xfail(
    reason="one mode and two give nearly the same trend at 140 Hz on metal (0.00, 0.00, 0.00, 0.41, 2.59, 4.80, "
    "7.11 against 0.00, 0.00, 0.05, 0.62, 2.61, 4.89, 7.36 mm/s at 15-45 V): the beam-theory second mode (~1000 Hz, "
    "7.3x the first) changes a held foot's free motion at 140 Hz by under 1 %; the paper's one-mode curve follows "
    "'a completely different trajectory'",
    strict=True,
    raises=AssertionError,
)
def test_one_mode_model_trend_in_voltage_differs_from_two_modes(proto_80mm, figure):
    """Fig. 10: with the first mode alone the speed-voltage trend differs from the two-mode one.
    'Differs': at some voltage by more than a quarter of the two-mode curve's largest speed."""
    _, two = _voltage_trend(proto_80mm, 2)
    _, one = _voltage_trend(proto_80mm, 1)
    figure("one mode, metal, 140 Hz, 15-45 V (mm/s)", one)
    assert np.max(np.abs(one - two)) > 0.25 * np.max(np.abs(two))


def test_payload_slows_the_robot(proto_80mm, figure):
    v = [speed(proto_80mm, Condition(130, 30, payload_ratio=r)) for r in (1.0, 1.5, 2.0)]
    figure("speed at mass ratio 1, 1.5, 2 (mm/s)", v)
    assert v[0] > v[1] > 0 and v[2] < v[0]


@pytest.mark.xfail(
    reason="static sag of the four loaded legs at mass ratio 2 (188 um with the beam-theory stiffness m_eff k) "
    "exceeds the 166 um free amplitude, so feet stay in contact and speed falls to ~1 % of unloaded "
    "(0.004 against 0.90 mm/s; 0.06 at ratio 1.5); the paper's robot carries more than its own mass at a useful speed",
    strict=True,
    raises=AssertionError,
)
def test_payload_twice_own_mass_still_walks_forward(proto_80mm, figure):
    loaded, unloaded = speed(proto_80mm, Condition(130, 30, payload_ratio=2.0)), speed(proto_80mm, Condition(130, 30))
    figure("speed at mass ratio 2 and unloaded (mm/s)", [loaded, unloaded])
    assert loaded > 0.1 * unloaded


def test_four_and_six_loaded_feet_bracket(proto_80mm, figure):
    """Fig. 11: the 6-feet simulation lies above the 4-feet one (clearances of legs 2, 5)."""

    six = replace(proto_80mm, params=replace(proto_80mm.params, foot_clearance_m=np.zeros(6)))
    four = proto_80mm
    v6 = speed(six, Condition(130, 30))
    v4 = speed(four, Condition(130, 30))
    figure("speed with six and with four loaded feet (mm/s)", [v6, v4])
    assert v6 > v4 > 0


def test_uneven_loading_only_four_feet_carry_unloaded(proto_80mm, figure):
    """Fig. 11 text: unloaded, four feet carry the robot; more feet join under payload."""
    from microwalk_ros.core.robot import RunParams

    for ratio, carrying in ((1.0, 4), (2.0, 6)):
        payload = (ratio - 1) * proto_80mm.params.total_mass_kg
        run = RunParams(surface("wood"), payload_mass_kg=payload, time_step_s=proto_80mm.time_step_s)
        sim = Simulation(proto_80mm.params, run)
        tr = sim.run(0.5, sample_rate_hz=2000)
        figure(f"feet carrying the robot at mass ratio {ratio:g}", int(tr.contact[-100:].any(axis=0).sum()))
        assert int(tr.contact[-100:].any(axis=0).sum()) == carrying


def test_reverse_walking_exists(proto_80mm, figure):
    """'The robot is able to move in the reverse direction as indicated by simulation' (Robot Velocity).

    The paper names no condition. In this model the tripod drive never reverses (the
    expected failure below); every leg driven together below the first resonance makes
    the body hop (airborne a quarter of the time), and it hops backwards. Not a time-step
    artefact: the speed is the same at half the step.
    """
    cond = Condition(60, 30, gait="in_phase")
    v = speed(proto_80mm, cond, Numerics(duration_s=2.0))
    v_half = speed(proto_80mm, cond, Numerics(duration_s=2.0, time_step_s=0.5 * proto_80mm.time_step_s))
    figure("in-phase gait at 60 Hz / 30 V, the config's step and half it (mm/s)", [v, v_half])
    assert v < -0.5 and v_half < -0.5
    assert abs(v - v_half) < 0.05 * abs(v_half)
    assert speed(proto_80mm, Condition(60, 30), Numerics(duration_s=2.0)) > 0  # the tripod, same drive: forward


@pytest.mark.xfail(
    reason="the tripod gait does not reverse: it stalls at 15-25 V, 140 Hz, metal (0.00-0.05 mm/s), and none of "
    "78 tripod drives over 60-1200 Hz at 15-45 V on wood, nor 414 over 60-1500 Hz at 15, 30 and 45 V with duty 0.25, "
    "0.5 and 0.75, walks backwards faster than 0.0001 mm/s: with one forward/vertical ratio shared by both modes "
    "the foot moves on a line; only the in-phase (hopping) gait reverses",
    strict=True,
    raises=AssertionError,
)
def test_tripod_gait_walks_backwards_for_some_drive(proto_80mm, figure):
    speeds = [speed(proto_80mm, Condition(f, a), Numerics(duration_s=2.0)) for f in (250, 1000) for a in (15, 45)]
    figure("tripod at 250 / 1000 Hz, 15 / 45 V (mm/s)", speeds)
    assert min(speeds) < -0.05


def test_leg_variation_changes_mean_speed_by_less_than_ten_percent(proto_80mm, figure):
    nominal = speed(proto_80mm, Condition(130, 30))
    mc = [
        simulate(proto_80mm, Condition(130, 30), Numerics(duration_s=3.0), r)[0].forward_velocity_mm_s
        for r in variants(proto_80mm, 10, seed=1)
    ]
    figure("mean of 10 leg draws against the nominal robot, relative", np.mean(mc) / nominal - 1)
    assert abs(np.mean(mc) - nominal) < 0.10 * abs(nominal)
