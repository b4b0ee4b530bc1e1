"""Diagnosis statistics and effect forms without simulating: spreads, the yardstick, verdict rules, patterns."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import yaml

from microwalk_ros.diagnosis import DiagnosisSettings, measurements
from microwalk_ros.diagnosis.diagnose import (
    EffectResult,
    _Candidates,
    _chi2,
    _covariance,
    _folds,
    _Gap,
    _HeldOut,
    _Null,
    _null_distribution,
    _refusal,
    _spread_redraw,
    _spreads,
    _verdict,
    _yardstick,
)
from microwalk_ros.io.config import load_robot
from microwalk_ros.studies.conditions import experiment
from microwalk_ros.studies.effects import BUILTIN, UnevenLoading, leg_resonance_hz, resolve
from microwalk_ros.studies.experiment import Condition, Numerics


def _write(tmp_path, rows: list[dict]):
    d = tmp_path / "set"
    d.mkdir(exist_ok=True)
    (d / "manifest.yaml").write_text(
        yaml.safe_dump({"format": "microwalk-measurements/1", "robot": "proto_80mm", "surface": "wood"})
    )
    cols = list(rows[0])
    lines = [",".join(cols)] + [",".join(str(r[c]) for c in cols) for r in rows]
    (d / "conditions.csv").write_text("\n".join(lines) + "\n")
    return measurements.load(d)


def test_a_spread_of_a_few_trials_that_agree_by_chance_is_pooled_with_the_sets_typical_one(tmp_path):
    """Three trials agreeing to 0.3 % of a 10 mm/s speed do not make that condition rule the
    chi-square: its spread is pooled towards the set's typical 10 %, and never below the floor."""
    rows = [
        {
            "condition": f"c{i}",
            "frequency_hz": 100 + 10 * i,
            "amplitude_v": 30,
            "velocity_mm_s": 10.0,
            "velocity_std_mm_s": 1.0,
            "n_trials": 3,
        }
        for i in range(5)
    ]
    rows[2]["velocity_std_mm_s"] = 0.03
    mset = _write(tmp_path, rows)
    settings = DiagnosisSettings()
    spread, dof = _spreads(mset, settings)
    assert dof[0] == 2 + settings.spread_prior_trials  # three trials, and the prior's weight
    mean_of_3 = 1.0 / np.sqrt(3.0)  # the mean of three trials: their spread over sqrt(3)
    assert spread[2] > 0.5 * mean_of_3  # pooled up from 0.03 mm/s towards the others' 1 mm/s
    assert spread[0] == pytest.approx(mean_of_3, rel=0.1)  # a typical row keeps about its own spread
    many, _ = _spreads(_write(tmp_path, [{**r, "n_trials": 200} for r in rows]), settings)
    assert many[2] == pytest.approx(settings.rel_floor * 10.0)  # 200 trials: believed, down to the floor
    ranges, _ = _spreads(_write(tmp_path, [{k: v for k, v in r.items() if k != "n_trials"} for r in rows]), settings)
    assert ranges[0] == pytest.approx(1.0, rel=0.1)  # no trial count: the spread is the mean's own


def test_leg_variants_of_a_larger_draw_begin_with_those_of_a_smaller_one():
    """The gap extends its 12 variants to 24 and 48 by simulating only the new ones."""
    from dataclasses import fields

    from microwalk_ros.studies.conditions import variants

    cfg = load_robot("proto_80mm")
    for small, large in zip(variants(cfg, 12, 7), variants(cfg, 48, 7)[:12], strict=True):
        for f in fields(small):
            a, b = getattr(small, f.name), getattr(large, f.name)
            assert np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b, f.name
    assert not np.array_equal(variants(cfg, 13, 7)[12].actuator_gain_m_s2_per_v, cfg.params.actuator_gain_m_s2_per_v)


def _gap(meas, nominal, cov) -> _Gap:
    n = len(meas)
    return _Gap(
        [None] * n,
        meas,
        np.ones(n),
        nominal,
        nominal,
        np.zeros(n),
        cov,
        np.sqrt(np.diag(cov)),
        meas - nominal,
        0.0,
        0.0,
        4,
        _Null(1.0, n, n),
    )


def test_a_robot_without_a_gap_is_not_called_one_against_a_covariance_of_a_few_dozen_variants():
    """Legs that vary far more than the measurement noise, 48 variants, 14 conditions: the
    plain chi-square calls a gap-free robot significant several times too often; against the
    leave-one-out null distribution it keeps near the nominal 1 %; with the noise dominating
    there is nothing to correct."""
    from scipy.stats import chi2 as chi2_dist

    rng = np.random.default_rng(4)
    n_conds, n_variants, trials = 14, 48, 400
    mix = rng.standard_normal((n_conds, 4))  # the legs move the speeds along a few shapes together
    legs = lambda n: mix @ rng.standard_normal((4, n)) + 0.3 * rng.standard_normal((n_conds, n))  # noqa: E731
    noise = np.full(n_conds, 0.2)
    plain, calibrated = 0, 0
    for _ in range(trials):
        mc = legs(n_variants)
        real = legs(1)[:, 0] + rng.standard_normal(n_conds) * noise
        chi2 = _chi2(real - mc.mean(axis=1), _covariance(mc, noise))
        plain += chi2_dist.sf(chi2, n_conds) < 0.01
        calibrated += _null_distribution(mc, noise, 0).p_value(chi2) < 0.01
    assert plain / trials > 0.04  # the plain test's false alarms, several times its 1 %
    assert calibrated / trials < 0.025
    quiet = _null_distribution(legs(n_variants), np.full(n_conds, 30.0), 0)
    assert quiet.inflation < 1.1 and quiet.p_value(n_conds) == pytest.approx(chi2_dist.sf(n_conds, n_conds), rel=0.1)


def test_spreads_from_a_few_trials_each_do_not_raise_false_alarms():
    """Each condition's spread estimated from four trials (with the prior's weight: 7 degrees
    of freedom), 14 conditions, legs comparable to the noise: judged against the spreads as if
    they were known, a gap-free robot is called significant well over 1 % of the time (a
    chi-square against estimated variances is heavier-tailed, as Student's t is); with the
    spreads redrawn in the null distribution it stays near 1 %."""
    rng = np.random.default_rng(11)
    n_conds, n_variants, trials = 14, 48, 400
    mix = rng.standard_normal((n_conds, 3))
    legs = lambda n: 0.15 * (mix @ rng.standard_normal((3, n))) + 0.05 * rng.standard_normal((n_conds, n))  # noqa: E731
    true_noise, dof = np.full(n_conds, 0.2), np.full(n_conds, 7.0)
    known, redrawn = 0, 0
    for _ in range(trials):
        mc = legs(n_variants)
        real = legs(1)[:, 0] + rng.standard_normal(n_conds) * true_noise
        estimated = true_noise * np.sqrt(rng.chisquare(dof) / dof)  # what the set's trials say
        chi2 = _chi2(real - mc.mean(axis=1), _covariance(mc, estimated))
        known += _null_distribution(mc, estimated, 0).p_value(chi2) < 0.01
        redraw = _spread_redraw(estimated, dof, np.zeros(n_conds), 0.0)
        redrawn += _null_distribution(mc, estimated, 0, redraw).p_value(chi2) < 0.01
    assert known / trials > 0.03
    assert redrawn / trials < 0.025


def test_the_yardstick_predicts_a_smooth_gap_and_not_noise(tmp_path):
    """A smooth gap over frequency is carried from the training conditions to the held-out ones
    by the discrepancy process; pure measurement noise is not (it shrinks nothing)."""
    freqs = np.repeat(np.arange(100.0, 160.0, 10.0), 2)
    rows = [
        {"condition": f"c{i}", "frequency_hz": f, "amplitude_v": 20 + 20 * (i % 2), "velocity_mm_s": 1.0}
        for i, f in enumerate(freqs)
    ]
    mset = _write(tmp_path, rows)
    cov = np.eye(len(freqs)) * 0.05**2
    folds = [_HeldOut.of(label, held, cov) for label, held in _folds(mset)]
    nominal = np.full(len(freqs), 2.0)
    smooth = _yardstick(mset, _gap(nominal + 0.02 * (freqs - 100.0), nominal, cov), folds)
    noise = _yardstick(mset, _gap(nominal + np.random.default_rng(0).normal(0, 0.05, len(freqs)), nominal, cov), folds)
    assert smooth["heldout_shrink"] > 0.5
    assert noise["heldout_shrink"] < 0.2


def test_folds_that_carry_no_speed_in_their_training_half_are_dropped(tmp_path):
    """A region whose training conditions all stand still says nothing about an effect."""
    rows = [
        {"condition": f"c{i}", "frequency_hz": f, "amplitude_v": 30, "velocity_mm_s": 1.0}
        for i, f in enumerate(range(100, 190, 10))
    ]
    mset = _write(tmp_path, rows)
    everything = _folds(mset)
    carrying = np.arange(9) >= 3  # below 130 Hz the robot stands still
    kept = _folds(mset, carrying)
    assert [label for label, _ in everything] == ["frequency_hz >= 160", "frequency_hz <= 120"]
    assert [label for label, _ in kept] == ["frequency_hz >= 160"]  # the slow third holds nothing that walks
    assert [label for label, _ in _folds(mset, np.zeros(9, bool))] == ["frequency_hz >= 160", "frequency_hz <= 120"]


def _result(name: str, shrink: float, chi2: float, folds=(0.5, 0.5)) -> EffectResult:
    return EffectResult(name, name, {}, {}, {}, 1.0, 1.0 - shrink, shrink, shrink, 1, list(folds), chi2)


def test_verdict_refuses_an_effect_worse_than_the_robot_alone_the_gain_or_the_yardstick():
    """The best-ranked effect that passes every rule is named; one that fits all conditions
    worse than the robot alone, that the robot's gain beats, or that an effect-free smooth
    correction matches, is refused with the reason, and the next one is taken."""
    gap = _gap(np.ones(3), np.zeros(3), np.eye(3))
    settings = DiagnosisSettings()
    objects = {n: resolve(n) for n in ("tether_drag", "chassis_mode", "leg_damping")}

    def verdict(results, nulls=None, yardstick=None):
        found = _Candidates(results, objects, {}, {})
        return _verdict(True, gap, None, found, None, nulls or {}, settings, 10.0, yardstick, [{"region": "r"}])[0]

    worse = _result("tether_drag", 0.6, 12.0)  # fits all conditions worse than chi2 10 of the robot alone
    good = _result("chassis_mode", 0.5, 2.0, (0.6, 0.7))
    v = verdict([worse, good])
    assert v["effect"] == "chassis_mode" and "no better than the robot alone" in v["refused"][0]["reason"]
    assert verdict([good], nulls={"robot_gain": _result("robot_gain", 0.54, 3.0)})["effect"] == "chassis_mode"
    for name in ("robot_gain", "robot_stiffness"):
        v = verdict([good], nulls={name: _result(name, 0.6, 3.0)})
        assert v["effect"] == "unexplained" and f"{name} alone" in v["reason"] and v["where"] == ["r"]
    v = verdict([good], yardstick={"heldout_shrink": 0.7, "fold_shrinks": [0.7, 0.7]})
    assert v["effect"] == "unexplained" and "smooth correction" in v["reason"]
    assert verdict([good], yardstick={"heldout_shrink": 0.7, "fold_shrinks": [0.6, 0.6]})["effect"] == "chassis_mode"
    assert verdict([_result("leg_damping", 0.2, 1.0)])["effect"] == "unexplained"


def test_an_effect_that_leaves_a_misfit_no_gap_free_robot_makes_is_refused():
    """An effect that predicts the held-out regions but whose fit on all conditions still
    leaves a chi-square far outside what a robot without a gap scores explains part of the
    gap, not the gap: it is refused, and a right one with a small misfit is not."""
    settings = DiagnosisSettings()
    null = _Null(2.0, 6.0, 14)  # a scaled chi-square: 2 x chi2(6)
    partial = _result("leg_damping", 0.8, 200.0)  # 100 scaled: p ~ 3e-19
    why = _refusal(partial, 500.0, {}, None, settings, null)
    assert why is not None and "part of the gap" in why and "chi2 200.0" in why
    assert _refusal(_result("leg_damping", 0.8, 30.0), 500.0, {}, None, settings, null) is None  # p ~ 0.02
    assert _refusal(partial, 500.0, {}, None, replace(settings, misfit_alpha=0.0), null) is None


def test_uneven_loading_spans_the_three_ways_six_feet_can_differ_on_a_rigid_body():
    """Middle, twist and tripod heights: none raises all feet, tilts the body along or across,
    and the three are independent; heights are measured from the lowest foot."""
    p = UnevenLoading.patterns(6)
    lateral = np.array([-1, -1, -1, 1, 1, 1.0])
    forward = np.array([1, 0, -1, -1, 0, 1.0])
    rigid = np.array([np.ones(6), lateral, forward]).T
    residual = p.T - rigid @ np.linalg.lstsq(rigid, p.T, rcond=None)[0]
    assert np.linalg.matrix_rank(residual) == 3  # three patterns a rigid tilt cannot make
    cfg = load_robot("proto_80mm")
    exp = experiment(cfg, Condition(130, 30), Numerics(1.0, 0.3), cfg.params)
    twisted = resolve("uneven_loading").apply(exp, {"middle_height_change_um": 0, "twist_um": 100, "tripod_um": 0})
    h = 1e6 * twisted.robot.foot_clearance_m
    assert h.min() == pytest.approx(0.0) and h[0] - h[2] == pytest.approx(100.0)  # front left over rear left


def test_a_tether_scales_with_the_robot_s_weight_and_a_lossy_ground_damps():
    """The cord's pull is a fraction of the weight (payload included); a ground with
    a loss adds leg damping where a lossless one only softens; leg damping grows with frequency."""
    cfg = load_robot("proto_80mm")
    num = Numerics(1.0, 0.3)
    exp = experiment(cfg, Condition(130, 30), num, cfg.params)
    heavy = replace(exp, run=replace(exp.run, payload_mass_kg=cfg.params.total_mass_kg))
    light_f, heavy_f = (
        resolve("tether_drag").apply(e, {"pull_per_weight": 0.02}).run.body_force_n for e in (exp, heavy)
    )
    assert heavy_f[0] == pytest.approx(2 * light_f[0]) and light_f[0] < 0 and light_f[1] == 0
    f0 = leg_resonance_hz(cfg.params)
    assert 120.0 < f0 < 180.0  # the 80 mm legs' first mode (Table 3)
    at_f0 = replace(exp, condition=Condition(f0, 30))
    ground = resolve("ground_compliance")
    lossless = ground.apply(at_f0, {"stiffness_ratio": 1.0, "loss_at_resonance": 0.0}).robot
    lossy = ground.apply(at_f0, {"stiffness_ratio": 1.0, "loss_at_resonance": 0.5}).robot
    k0, b0 = cfg.params.first_mode_stiffness_per_mass, cfg.params.first_mode_damping_per_mass
    assert np.allclose(lossless.first_mode_stiffness_per_mass, 0.5 * k0)
    assert np.allclose(lossless.first_mode_damping_per_mass, b0)
    series = k0 * (1 + 0.5j) / (2 + 0.5j)  # k k_g / (k + k_g), k_g = k (1 + 0.5 i)
    assert np.allclose(lossy.first_mode_stiffness_per_mass, series.real)
    assert np.allclose(lossy.first_mode_damping_per_mass, b0 + series.imag / (2 * np.pi * f0))
    damping = resolve("leg_damping")
    at = {
        r: damping.apply(replace(exp, condition=Condition(r * f0, 30)), {"scale_at_resonance": 2, "exponent": 1}).robot
        for r in (0.5, 1.0)
    }
    assert np.allclose(at[1.0].first_mode_damping_per_mass, 2 * b0)
    assert np.allclose(at[0.5].first_mode_damping_per_mass, b0)
    small = load_robot("proto_30mm")  # referred to its own resonance: the same bounds stay finite at 1.4 kHz
    assert 5 * leg_resonance_hz(small.params) > 1400.0
    assert set(BUILTIN) >= {"leg_damping", "tether_drag", "ground_compliance", "uneven_loading"}
