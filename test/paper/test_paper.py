"""Validation against the paper's stated results (``microwalk_ros.studies.facts``), with its own ranges.

Each check of the registry is a test. The shipped configs were fitted on the checks of
``facts.SHIPPED_TRAINED`` (their sources say how); every other check is a prediction.
Where the model misses one, the test stays and is an expected failure with the cause
found: that gap is information (the sim-to-real diagnosis uses it), not something to
tune away. A check whose verdict sits within a few per cent of its threshold is not an
assertion either way: it is recorded, and expected to fail without being strict.
"""

import numpy as np
import pytest

from microwalk_ros.io.config import load_robot
from microwalk_ros.studies.experiment import Condition, Numerics
from microwalk_ros.studies.facts import CHECKS, SHIPPED_TRAINED, speed

pytestmark = pytest.mark.slow  # (pytest -m "not slow": the fast tests alone)

MISSES = {
    "body_bounce_30mm.footfalls": "with the laminate-theory gain (6.7 um free at 15 V) the 30 mm robot hops once "
    "every drive cycle (1.0 footfalls per leg and cycle, airborne 94 %), not for several cycles between impacts",
    "body_bounce_30mm.first_peak": "the body hops at the drive: its body-z spectrum peaks at the drive's harmonics "
    "(2800 Hz), not in the measured 50-100 Hz band; flights that long need more leg amplitude than laminate theory "
    "with typical PZT-5A constants gives",
    "yz_motion_ratio_80mm.trend": "the model's speed peaks near the measured ratio (2.41, 2.54, 2.05 mm/s at free "
    "z/y 20, 10, 5) instead of rising on to 5; the paper also notes 'a more pronounced local optimum'",
    "impact_every_cycle_80mm": "leg 3, the least damped (zeta 0.09), strikes 1.2 times a drive cycle: its foot "
    "rebounds once within some stances; legs 1, 4, 6 strike once",
    "restitution_trend": "only the highest CoR slows the model (2.92, 2.98, 2.60 mm/s at CoR 0.2, 0.5, 0.9): "
    "feet come to rest by repeated bounces within each stance whatever the CoR",
    "payload_80mm.slows": "payload speeds the model up (2.75, 4.39, 4.27 mm/s at mass ratio 1, 1.5, 2): it "
    "follows its four feet (payload_80mm.four_feet), and the load brings the middle feet (150 um clearance) down",
    "payload_80mm.four_feet": "four feet speed up with payload (2.75, 4.35, 4.06 mm/s at mass ratio 1, 1.5, 2): "
    "unloaded they strike about once a cycle; from ratio 1.5 on they never leave the ground (contact duty 1.0, "
    "no impact) and the robot is carried by friction alone under the legs' vibrating normal force (why that "
    "walks faster than striking is not established); six feet slow (payload_80mm.six_feet)",
    "reverse_motion": "every leg in phase at 60 Hz hops backwards at -0.11 mm/s, not faster than -0.5",
    "reverse_motion.tripod": "no tripod drive of the four walks backwards (0.08, 15.2, 0.09, 3.1 mm/s at "
    "250/1000 Hz, 15/45 V), nor any of 24 from 50 to 800 Hz at 15, 30, 45 V: the free foot's loop runs the "
    "same way at every frequency (signed area > 0 from 100 to 300 Hz), because one force drives a leg's "
    "vertical and forward modes with one sign and the vertical one, lower in frequency, always lags the "
    "forward one (their phase difference stays between -180 and 0 degrees); "
    "reversing needs a mode whose forward motion has the other sign. Legs whose principal axes are turned "
    "(legs.principal_axis_tilt; the forward family then moves the foot down as it goes forward) do reverse: at "
    "-5 deg, within the 5.7 deg Fig. 12's free z/y of 10 allows, eight robots walk backwards at 130 Hz / 45 V "
    "(-0.91 mm/s, s.e. 0.23; aligned +0.35), not at this check's 250 or 1000 Hz; the shipped config is aligned, "
    "as the paper does not say where its misaligned strip sits",
}
EDGES = {
    "friction_threshold.below": "on the threshold: 1.50 mm/s at CoF 0.05 against half of 3.02 at 0.3",
    "speed_30mm_15v": "on the range's edge: the mean of eight robots 4.17 mm/s (spread 0.24) against 2.2-4.1",
    "speed_30mm_60v": "on the range's edge: the mean of eight robots 11.1 mm/s (spread 1.4) against 12-26",
}


def _case(name: str):
    if name in MISSES:
        return pytest.param(name, marks=pytest.mark.xfail(reason=MISSES[name], strict=True, raises=AssertionError))
    if name in EDGES:
        return pytest.param(name, marks=pytest.mark.xfail(reason=EDGES[name], strict=False, raises=AssertionError))
    return name


def test_every_listed_miss_and_edge_names_a_check():
    assert set(MISSES) <= set(CHECKS) and set(EDGES) <= set(CHECKS)
    assert not set(MISSES) & set(SHIPPED_TRAINED), "a check the configs were fitted on cannot be an expected miss"


@pytest.mark.parametrize("name", [_case(n) for n in CHECKS])
def test_paper_check(name, figure):
    check = CHECKS[name]
    value = check.measure(load_robot(check.robot))
    role = "trained" if name in SHIPPED_TRAINED else "predicted"
    figure(f"{name} ({role}): {check.claim}", value)
    assert check.holds(value), f"{check.claim}: model {np.round(np.asarray(value, dtype=float), 3).tolist()}"


def test_in_phase_hopping_speed_is_not_a_time_step_artefact(proto_80mm, figure):
    """Every leg driven together below the first resonance hops the body; the same speed at half the step."""
    cond = Condition(60, 30, gait="in_phase")
    v = speed(proto_80mm, cond, Numerics(duration_s=2.0))
    v_half = speed(proto_80mm, cond, Numerics(duration_s=2.0, time_step_s=0.5 * proto_80mm.time_step_s))
    figure("in-phase gait at 60 Hz / 30 V, the config's step and half it (mm/s)", [v, v_half])
    assert abs(v - v_half) < 0.05 * max(abs(v_half), 0.1)
