"""The paper's stated results as checks on the model: what each claims, how the model is measured.

Each :class:`Check` cites a result of ``data/paper_facts.yaml`` (its ``fact`` id), says
in words what must hold, measures the model under the paper's condition and judges it.
Checks with a ``target`` range can train an identification (:mod:`.identify`); every
other check is then a prediction. ``test/paper`` asserts each; ``microwalk facts``
prints the table.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

from ..core import kernel
from ..core.actuation import SquareWave
from ..core.robot import RunParams
from ..core.simulation import Simulation
from ..io.config import RobotConfig, load_robot, surface
from .conditions import batch_speeds, simulate, variants
from .experiment import Condition, Numerics

FACTS_FILES = (  # a source tree's, or a pip install's (setup.py's data_files)
    Path(__file__).resolve().parents[2] / "data" / "paper_facts.yaml",
    Path(sys.prefix) / "share" / "microwalk_ros" / "data" / "paper_facts.yaml",
)
SPEED_S = 3.0  # simulated seconds of a speed (the first 0.5 s a transient)
OUT_OF_REACH_M = 5e-3  # a raised foot's clearance in Fig. 11's four-feet robot: 30x the 80 mm foot's free swing


@lru_cache(maxsize=1)
def paper_results() -> dict[str, dict]:
    """The results of ``data/paper_facts.yaml`` by id."""
    path = next((p for p in FACTS_FILES if p.is_file()), None)
    if path is None:
        raise FileNotFoundError(f"no paper_facts.yaml (looked in {', '.join(map(str, FACTS_FILES))})")
    return {r["id"]: r for r in yaml.safe_load(path.read_text())["results"]}


def speed(cfg: RobotConfig, cond: Condition, num: Numerics | None = None, effects=()) -> float:
    """Forward speed (mm/s) of one condition on the config's nominal robot (with ``effects``)."""
    return simulate(cfg, cond, num or Numerics(duration_s=SPEED_S), effects=effects)[0].forward_velocity_mm_s


@dataclass(frozen=True)
class Check:
    """One stated result of the paper, as the model is judged on it."""

    name: str  # unique: the fact id, and what of it where a fact says several things
    fact: str  # the id in data/paper_facts.yaml
    robot: str  # the shipped robot it is stated for
    claim: str  # what must hold, in words
    measure: Callable[[RobotConfig], object]  # the model's value(s)
    holds: Callable[[object], bool]
    target: tuple[float, float] | None = None  # the paper's range for every value (a check that can train)

    def distance(self, value) -> float:
        """How far ``value`` lies from the target range: mean squared offset from its centre in half-widths."""
        if self.target is None:
            raise ValueError(f"check {self.name!r} states a trend, not a range: it cannot train an identification")
        lo, hi = self.target
        v = np.atleast_1d(np.asarray(value, dtype=float))
        if not np.all(np.isfinite(v)):
            return float("inf")
        return float(np.mean(((v - 0.5 * (lo + hi)) / (0.5 * (hi - lo))) ** 2))


def _in(lo: float, hi: float) -> Callable[[object], bool]:
    return lambda v: bool(np.all((lo <= np.asarray(v)) & (np.asarray(v) <= hi)))


def _free_amplitude(cfg: RobotConfig) -> float:
    """Held robot, no ground, 60 V peak to peak square wave swept about each leg's resonance: mean peak (um)."""
    amps, run = [], RunParams(surface("wood"), dofs="held", ground=False)
    for j in range(cfg.params.n_legs):
        f = np.sqrt(cfg.params.first_mode_stiffness_per_mass[j]) / (2 * np.pi)
        best = 0.0
        for ff in np.linspace(0.8 * f, 1.1 * f, 13):
            sim = Simulation(cfg.params, run, [SquareWave(30, ff)] * cfg.params.n_legs)
            tr = sim.run(0.15, sample_rate_hz=20_000)
            z = tr.feet[tr.t > 0.1, j, kernel.F_Z_REL]
            best = max(best, 0.5 * (z.max() - z.min()) * 1e6)
        amps.append(best)
    return float(np.mean(amps))


def _free_ratio(cfg: RobotConfig) -> float:
    """Leg 1 held, free, at its 138 Hz resonance: foot z over y, peak to peak."""
    sim = Simulation(cfg.params, RunParams(surface("wood"), dofs="held", ground=False), [SquareWave(30, 138)] * 6)
    tr = sim.run(0.15, sample_rate_hz=20_000)
    keep = tr.t > 0.1
    return float(np.ptp(tr.feet[keep, 0, kernel.F_Z_REL]) / np.ptp(tr.feet[keep, 0, kernel.F_Y_REL]))


def _axial_trend(cfg: RobotConfig) -> np.ndarray:
    """Fig. 12 (140 Hz, metal): Monte Carlo mean and spread of five robots at free z/y 20, 10, 5."""
    robots = [cfg.params] + variants(cfg, 4, seed=0)
    conds = [Condition(140, 30, surface="metal", vertical_over_forward=r) for r in (20.0, 10.0, 5.0)]
    s = batch_speeds(cfg, conds, Numerics(duration_s=2.0), robots)
    return np.array([s.mean(axis=1), s.std(axis=1)])


def _rises_beyond_spread(v) -> bool:
    mean, spread = np.asarray(v)
    return bool(np.all(np.diff(mean) > spread[1:]))


def _voltage(cfg: RobotConfig, n_modes: int) -> np.ndarray:
    num = Numerics(duration_s=SPEED_S, n_modes=n_modes)
    return np.array([speed(cfg, Condition(140, v, surface="metal"), num) for v in range(15, 46, 5)])


def _has_inner_maximum(v) -> bool:
    v = np.asarray(v)
    return any(v[i] > v[i - 1] and v[i] > v[i + 1] for i in range(1, len(v) - 1))


def _one_and_two_modes(cfg: RobotConfig) -> np.ndarray:
    return np.array([_voltage(cfg, 1), _voltage(cfg, 2)])


def _differ(v) -> bool:
    one, two = np.asarray(v)
    return bool(np.max(np.abs(one - two)) > 0.25 * np.max(np.abs(two)))


def _ensemble_speeds(cfg: RobotConfig, cond: Condition) -> np.ndarray:
    """Speeds (mm/s) of the nominal robot and seven leg variants: a chaotic flight is judged by its ensemble."""
    robots = [cfg.params] + variants(cfg, 7, seed=3)
    return batch_speeds(cfg, [cond], Numerics(duration_s=4.0), robots)[0]


def _mean_in(lo: float, hi: float) -> Callable[[object], bool]:
    return lambda v: bool(lo <= float(np.mean(v)) <= hi)


def _body_bounce(cfg: RobotConfig, what: str) -> float:
    summary, _ = simulate(cfg, Condition(1400, 15), Numerics(duration_s=4.0 if what == "peak" else 2.0))
    return {
        "peak": summary.body_z_first_peak_hz,
        "airborne": summary.airborne_fraction,
        "impacts": float(np.mean(summary.impacts_per_cycle)),
    }[what]


def _impacts_80mm(cfg: RobotConfig) -> np.ndarray:
    """Footfalls per drive cycle of the feet that carry the robot (contact duty > 5 %), 130 Hz / 30 V."""
    summary, _ = simulate(cfg, Condition(130, 30), Numerics(duration_s=2.0))
    return np.array([n for n, c in zip(summary.impacts_per_cycle, summary.contact_duty, strict=True) if c > 0.05])


def _feet_carrying(cfg: RobotConfig) -> np.ndarray:
    """Feet in contact at rest, unloaded and at mass ratio 2."""
    out = []
    for ratio in (1.0, 2.0):
        payload = (ratio - 1) * cfg.params.total_mass_kg
        run = RunParams(surface("wood"), payload_mass_kg=payload, time_step_s=cfg.time_step_s)
        tr = Simulation(cfg.params, run).run(0.5, sample_rate_hz=2000)
        out.append(int(tr.contact[-100:].any(axis=0).sum()))
    return np.array(out)


def fig11_robots(cfg: RobotConfig) -> dict[str, RobotConfig]:
    """Fig. 11's two simulated robots: four feet (the feet the config raises never reach the ground) and six.

    The paper bounds its measured payload curve by these two "under nominal gravity load";
    the config's own robot, whose raised feet come down under load, lies between them.
    """
    raised = cfg.params.foot_clearance_m > 0
    return {
        "four feet": replace(cfg, params=replace(cfg.params, foot_clearance_m=np.where(raised, OUT_OF_REACH_M, 0.0))),
        "six feet": replace(cfg, params=replace(cfg.params, foot_clearance_m=np.zeros(cfg.params.n_legs))),
    }


def _four_and_six(cfg: RobotConfig) -> np.ndarray:
    robots = fig11_robots(cfg)
    return np.array([speed(robots[n], Condition(130, 30)) for n in ("six feet", "four feet")])


def _payload_speeds(cfg: RobotConfig) -> np.ndarray:
    """Speeds (mm/s) at mass ratio 1, 1.5, 2 (130 Hz / 30 V, wood)."""
    return np.array([speed(cfg, Condition(130, 30, payload_ratio=p)) for p in (1.0, 1.5, 2.0)])


def _slower_each_time(v) -> bool:
    return bool(v[0] > v[1] > v[2] > 0)


def _variation(cfg: RobotConfig) -> float:
    nominal = speed(cfg, Condition(130, 30))
    mc = [
        simulate(cfg, Condition(130, 30), Numerics(duration_s=SPEED_S), r)[0].forward_velocity_mm_s
        for r in variants(cfg, 10, seed=1)
    ]
    return float(np.mean(mc) / nominal - 1)


def _checks() -> list[Check]:
    r = paper_results()
    wood = r["speed_80mm_wood_near_resonance"]["measured_range_mm_s"]
    lo15, hi15 = r["speed_30mm_15v"]["measured_range_mm_s"]
    lo60, hi60 = r["speed_30mm_60v"]["measured_range_mm_s"]
    peak = r["body_bounce_30mm"]["first_fft_peak_hz_range"]
    deflection = r["free_vertical_deflection_80mm"]["value_um"]
    ratio = r["yz_motion_ratio_80mm"]["z_over_y"]
    return [
        Check(
            "free_vertical_deflection_80mm", "free_vertical_deflection_80mm", "proto_80mm",
            f"a held leg's foot swings ~{deflection} um (half peak to peak) at 60 V near resonance (within 15 %)",
            _free_amplitude, _in(0.85 * deflection, 1.15 * deflection), (0.85 * deflection, 1.15 * deflection),
        ),
        Check(
            "yz_motion_ratio_80mm", "yz_motion_ratio_80mm", "proto_80mm",
            f"a held leg's free foot moves {ratio}x more vertically than forward at resonance (within 5 %)",
            _free_ratio, _in(0.95 * ratio, 1.05 * ratio), (0.95 * ratio, 1.05 * ratio),
        ),
        Check(
            "yz_motion_ratio_80mm.trend", "yz_motion_ratio_80mm", "proto_80mm",
            "Fig. 12: more axial motion (z/y 20, 10, 5) walks faster; the mean of five robots rises by more "
            "than its spread each time",
            _axial_trend, _rises_beyond_spread,
        ),
        Check(
            "speed_80mm_wood_near_resonance", "speed_80mm_wood_near_resonance", "proto_80mm",
            f"Fig. 9: on wood at 30 V, 110/120/130/140 Hz, each speed within {wood[0]}-{wood[1]} mm/s",
            lambda cfg: np.array([speed(cfg, Condition(f, 30)) for f in (110, 120, 130, 140)]), _in(*wood),
            tuple(wood),
        ),
        Check(
            "speed_30mm_15v", "speed_30mm_15v", "proto_30mm",
            f"1400 Hz / 15 V: the mean of the nominal robot and 7 leg variants within {lo15}-{hi15} mm/s",
            lambda cfg: _ensemble_speeds(cfg, Condition(1400, 15)), _mean_in(lo15, hi15), (lo15, hi15),
        ),
        Check(
            "speed_30mm_60v", "speed_30mm_60v", "proto_30mm",
            f"1400 Hz / 60 V: the mean of the nominal robot and 7 leg variants within {lo60}-{hi60} mm/s",
            lambda cfg: _ensemble_speeds(cfg, Condition(1400, 60)), _mean_in(lo60, hi60), (lo60, hi60),
        ),
        Check(
            "body_bounce_30mm.airborne", "body_bounce_30mm", "proto_30mm",
            "the body stays in the air for several leg cycles: airborne over half the time",
            lambda cfg: _body_bounce(cfg, "airborne"), lambda v: v > 0.5,
        ),
        Check(
            "body_bounce_30mm.footfalls", "body_bounce_30mm", "proto_30mm",
            "several leg cycles between foot impacts: under 0.5 footfalls per leg and drive cycle",
            lambda cfg: _body_bounce(cfg, "impacts"), lambda v: v < 0.5,
        ),
        Check(
            "body_bounce_30mm.first_peak", "body_bounce_30mm", "proto_30mm",
            f"Figs. 7-8: the body-z spectrum's first peak within {peak[0]}-{peak[1]} Hz",
            lambda cfg: _body_bounce(cfg, "peak"), _in(*peak), tuple(peak),
        ),
        Check(
            "impact_every_cycle_80mm", "impact_every_cycle_80mm", "proto_80mm",
            "at 130 Hz / 30 V at least four feet carry the robot and each strikes once a drive cycle (+-0.1)",
            _impacts_80mm, lambda v: len(v) >= 4 and bool(np.all(np.abs(np.asarray(v) - 1.0) <= 0.1)),
        ),
        Check(
            "friction_threshold.below", "friction_threshold", "proto_80mm",
            "Fig. 13: at CoF 0.05 the robot walks under half its speed at 0.3 (120 Hz / 30 V)",
            lambda cfg: np.array([speed(cfg, Condition(120, 30, cof=c)) for c in (0.05, 0.3)]),
            lambda v: v[0] < 0.5 * v[1],
        ),
        Check(
            "friction_threshold.above", "friction_threshold", "proto_80mm",
            "Fig. 13: over CoF 0.3, 0.6, 1.0 the speed varies by under 15 % of its mean",
            lambda cfg: np.array([speed(cfg, Condition(120, 30, cof=c)) for c in (0.3, 0.6, 1.0)]),
            lambda v: np.ptp(v) < 0.15 * np.mean(v),
        ),
        Check(
            "restitution_trend", "restitution_trend", "proto_80mm",
            "Fig. 13: lower restitution walks faster (CoR 0.2 > 0.5 > 0.9, 120 Hz / 30 V)",
            lambda cfg: np.array([speed(cfg, Condition(120, 30, cor=c)) for c in (0.2, 0.5, 0.9)]),
            lambda v: v[0] > v[1] > v[2],
        ),
        Check(
            "voltage_local_maximum_80mm", "voltage_local_maximum_80mm", "proto_80mm",
            "Fig. 10: with two modes, speed over 15-45 V (140 Hz, metal) has a local maximum",
            lambda cfg: _voltage(cfg, 2), _has_inner_maximum,
        ),
        Check(
            "voltage_local_maximum_80mm.one_mode", "voltage_local_maximum_80mm", "proto_80mm",
            "Fig. 10: with the first mode alone the trend differs (somewhere by over a quarter of the two-mode "
            "curve's largest speed)",
            _one_and_two_modes, _differ,
        ),
        Check(
            "payload_80mm.slows", "payload_80mm", "proto_80mm",
            "Fig. 11: payload slows the robot (mass ratio 1 > 1.5 > 0; 2 below 1)",
            _payload_speeds, lambda v: v[0] > v[1] > 0 and v[2] < v[0],
        ),
        Check(
            "payload_80mm.six_feet", "payload_80mm", "proto_80mm",
            "Fig. 11's six-feet simulation: payload slows it, and it still walks (mass ratio 1 > 1.5 > 2 > 0)",
            lambda cfg: _payload_speeds(fig11_robots(cfg)["six feet"]), _slower_each_time,
        ),
        Check(
            "payload_80mm.four_feet", "payload_80mm", "proto_80mm",
            "Fig. 11's four-feet simulation (the raised feet out of reach): payload slows it, and it still walks "
            "(mass ratio 1 > 1.5 > 2 > 0)",
            lambda cfg: _payload_speeds(fig11_robots(cfg)["four feet"]), _slower_each_time,
        ),
        Check(
            "payload_80mm.own_mass", "payload_80mm", "proto_80mm",
            "carrying its own mass (ratio 2) the robot still walks: over a tenth of its unloaded speed",
            lambda cfg: np.array([speed(cfg, Condition(130, 30, payload_ratio=p)) for p in (2.0, 1.0)]),
            lambda v: v[0] > 0.1 * v[1],
        ),
        Check(
            "payload_80mm.feet", "payload_80mm", "proto_80mm",
            "Fig. 11: the six-feet simulation walks faster than the four-feet one, both forward",
            _four_and_six, lambda v: v[0] > v[1] > 0,
        ),
        Check(
            "unloaded_feet_in_contact", "payload_80mm", "proto_80mm",
            "Fig. 11 text: four feet carry the unloaded robot, six at mass ratio 2",
            _feet_carrying, lambda v: list(v) == [4, 6],
        ),
        Check(
            "reverse_motion", "reverse_motion", "proto_80mm",
            "the robot can walk backwards: every leg in phase at 60 Hz / 30 V under -0.5 mm/s",
            lambda cfg: speed(cfg, Condition(60, 30, gait="in_phase"), Numerics(duration_s=2.0)), lambda v: v < -0.5,
        ),
        Check(
            "reverse_motion.tripod", "reverse_motion", "proto_80mm",
            "the tripod gait itself walks backwards (under -0.05 mm/s) at 250 or 1000 Hz, 15 or 45 V",
            lambda cfg: np.array(
                [speed(cfg, Condition(f, a), Numerics(duration_s=2.0)) for f in (250, 1000) for a in (15, 45)]
            ),
            lambda v: float(np.min(v)) < -0.05,
        ),
        Check(
            "leg_variation_effect", "leg_variation_effect", "proto_80mm",
            "leg variation changes the mean speed by under 10 % (10 draws, 130 Hz / 30 V)",
            _variation, lambda v: abs(v) < 0.10,
        ),
    ]  # fmt: skip


CHECKS: dict[str, Check] = {c.name: c for c in _checks()}
# what loading a config fits (io.config): the first-mode gain on the free deflection
# (actuator.calibration), each leg's forward actuation on the free ratio (vertical_over_forward)
CALIBRATED = ("free_vertical_deflection_80mm", "yz_motion_ratio_80mm")
# the checks the shipped configs were fitted on (their sources say how); all others are predictions
SHIPPED_TRAINED = CALIBRATED + ("speed_80mm_wood_near_resonance",)  # legs.forward_frequency_ratio, identify


@dataclass(frozen=True)
class Outcome:
    """A check's verdict on one robot."""

    check: Check
    value: object
    holds: bool
    role: str  # "trained" (the fit saw it) or "predicted"

    def as_dict(self) -> dict:
        return {
            "check": self.check.name,
            "fact": self.check.fact,
            "robot": self.check.robot,
            "claim": self.check.claim,
            "model": np.asarray(self.value, dtype=float).round(4).tolist(),
            "holds": self.holds,
            "role": self.role,
        }


def evaluate(
    names: list[str] | None = None,
    robots: dict[str, RobotConfig] | None = None,
    trained: tuple[str, ...] = SHIPPED_TRAINED,
) -> list[Outcome]:
    """Judge the model on the named checks (all by default) with ``robots`` by name (default: the shipped ones).

    ``trained``: the checks the robots were fitted on (the shipped configs' by default).
    """
    robots = dict(robots or {})
    out = []
    for name in list(CHECKS) if names is None else names:
        if name not in CHECKS:
            raise ValueError(f"no check {name!r}; known: {', '.join(CHECKS)}")
        check = CHECKS[name]
        if check.robot not in robots:
            robots[check.robot] = load_robot(check.robot)
        cfg = robots[check.robot]
        value = check.measure(cfg)
        role = "trained" if name in trained else "predicted"
        out.append(Outcome(check, value, bool(check.holds(value)), role))
    return out
